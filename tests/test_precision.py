"""Certified single precision (docs/precision.md): the f32 governor's decisions, applied to the
true loop simulated in f64, never take |u| beyond u_lim, on the paper's case and on every
parameter set of the study tests (tests/test_study.py, tests/test_command_compare.py and the
model parameters of the robustness sweep, tests/test_rt_robustness.py: mass mismatch, impulse,
beta, horizon), and the rounded design passes the exact re-check.

Measured (settling [ms] with the f64 / f32 governor, largest tightening of a row [N]):
paper's case 93.79 / 94.27 ms, 1.5e-4 N (2.5e-5 of u_lim) on the i = 0 rows.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import pytest

from refgov._core import GovernorF32, simulate
from refgov.admissible import admissible_set
from refgov.metrics import evaluate
from refgov.models import Controller, Plant, build_closed_loop, paper_loop, rigid_body
from refgov.precision import (
    build_governor_f32,
    settling_cost,
    state_box,
    tightening_table,
    verify_f32,
)

TOL_U = 1.0 + 1e-9
INVALID, GUARANTEE_NONE = 2, 2


@dataclass(frozen=True)
class Case:
    """One design and the true loop it runs in (SI units)."""

    mass: float = 14.0
    pole_hz: float = 10.0
    u_lim: float = 6.0
    impulse: float = 100.0
    horizon: int = 3
    beta: float = 10.0
    true_mass: float | None = None  # the plant the loop really has (model error)
    extra: dict = field(default_factory=dict)


# tests/test_study.py PARAMS, tests/test_command_compare.py CASES, and the model parameters of
# the robustness sweep (refgov.robustness.default_cases(quick=True)).
CASES = {
    "paper": Case(),
    "study_mass50": Case(mass=50.0),
    "study_mass3": Case(mass=3.0),
    "study_pole20": Case(pole_hz=20.0),
    "study_pole6": Case(pole_hz=6.0),
    "study_impulse300": Case(impulse=300.0),
    "study_impulse40": Case(impulse=40.0),
    "study_impulse-100": Case(impulse=-100.0),
    "study_ulim3": Case(u_lim=3.0),
    "study_ulim10": Case(u_lim=10.0),
    "study_m5_p20_u4": Case(mass=5.0, pole_hz=20.0, u_lim=4.0),
    "compare_impulse50": Case(impulse=50.0),
    "compare_impulse150": Case(impulse=150.0),
    "compare_ulim4": Case(u_lim=4.0),
    "compare_mass28": Case(mass=28.0),
    "robust_mass-0.3": Case(true_mass=14.0 * 0.7),
    "robust_mass+0.3": Case(true_mass=14.0 * 1.3),
    "robust_impulse25": Case(impulse=25.0),
    "robust_impulse400": Case(impulse=400.0),
    "robust_beta0.1": Case(beta=0.1),
    "robust_beta100": Case(beta=100.0),
    "robust_horizon1": Case(horizon=1),
    "robust_horizon10": Case(horizon=10),
}


@functools.cache
def _rows(mass: float, pole_hz: float, u_lim: float):
    """The loop and its admissible set (shared by the cases that differ only elsewhere)."""
    cl = paper_loop(mass, pole_hz)
    return cl, admissible_set(cl, u_lim)[1]


def _design(case: Case):
    cl, rows = _rows(case.mass, case.pole_hz, case.u_lim)
    box = state_box(cl, rows, case.impulse, horizon=case.horizon, beta=case.beta)
    gov = build_governor_f32(cl, rows, box, horizon=case.horizon, beta=case.beta)
    return cl, rows, gov


def _true_blocks(cl, case: Case) -> dict:
    blocks = cl.sim_blocks()
    if case.true_mass is not None:
        p = rigid_body(case.true_mass, cl.ts)
        blocks.update(ap=p.ap, bp=p.bp, cp=p.cp)
    return blocks


@pytest.mark.parametrize("name", list(CASES))
def test_f32_governor_keeps_the_limit_in_the_true_loop(name: str) -> None:
    case = CASES[name]
    cl, rows, gov = _design(case)
    check = verify_f32(rows, gov)
    assert check["ok"], check
    w = np.zeros(3000)
    w[0] = case.impulse
    tr = simulate(**_true_blocks(cl, case), w=w, r_star=0.0, governor=gov)
    u = np.asarray(tr["u"])
    assert np.count_nonzero(np.abs(u) > case.u_lim * TOL_U) == 0, np.max(np.abs(u))
    status, guarantee = np.asarray(tr["status"]), np.asarray(tr["guarantee"])
    # Every state stayed in the certified box and every decision keeps at least the current
    # sample's rows, which is what bounds u here (and this is what the f32 rows certify).
    assert np.count_nonzero(status == INVALID) == 0
    assert np.count_nonzero(guarantee == GUARANTEE_NONE) == 0
    # The applied reference is an f32 value and u is the PID's own output (no clipping).
    r = np.asarray(tr["r"])
    np.testing.assert_array_equal(r, r.astype(np.float32).astype(float))
    np.testing.assert_array_equal(u, tr["u_cmd"])
    met = evaluate(cl.plant, tr, w, 0.0, tol=1e-6)
    assert met.settling_s is not None


def test_paper_case_tightening_and_settling_cost() -> None:
    cl, rows, gov = _design(CASES["paper"])
    table = tightening_table(rows, gov)
    assert [t["step"] for t in table] == list(range(rows.kappa + 1))
    worst = max(t["max_relative"] for t in table)
    # Small against the limit (measured 2.5e-5 of u_lim on the i = 0 rows) but not zero.
    assert 1e-7 < worst < 1e-3
    assert table[0]["max_tightening"] == pytest.approx(worst * 6.0)
    cost = settling_cost(cl, rows, gov, 100.0)
    s64, s32 = cost["f64"]["settling_s"], cost["f32"]["settling_s"]
    # Measured 93.79 vs 94.27 ms: the tightening costs about half a millisecond here.
    assert s64 == pytest.approx(0.0938, abs=5e-4)
    assert s64 <= s32 <= 1.02 * s64
    assert cost["f32"]["max_abs_u"] <= 6.0


def test_a_stage_with_a_resonance_keeps_the_limit_in_f32() -> None:
    # tests/test_study.py's 150 Hz collocated mode: six states through the same path.
    m, ts, wr, zr = 14.0, 1e-3, 2 * np.pi * 150.0, 0.05
    num = np.polyadd([1.0, 2 * zr * wr, wr**2], [0.3 * m, 0.0, 0.0])
    den = np.polymul([m, 0.0, 0.0], [1.0, 2 * zr * wr, wr**2])
    cl = build_closed_loop(Plant.from_transfer_function(num, den, ts), Controller.pid(m, 10, ts))
    _, rows = admissible_set(cl, 6.0)
    gov = build_governor_f32(cl, rows, state_box(cl, rows, 100.0))
    assert verify_f32(rows, gov)["ok"]
    w = np.zeros(3000)
    w[0] = 100.0
    tr = simulate(**cl.sim_blocks(), w=w, r_star=0.0, governor=gov)
    assert np.count_nonzero(np.abs(tr["u"]) > 6.0 * TOL_U) == 0
    assert np.count_nonzero(np.asarray(tr["status"]) == INVALID) == 0


def test_guarantees_hold_for_the_true_state_on_random_states() -> None:
    """Whatever the f32 step labels "all_future" (or "current_sample") keeps every (or the
    current) f64 design row at the true f64 state, not only at its f32 rounding."""
    cl, rows, gov = _design(CASES["paper"])
    h, g, m = rows.governor_rows()
    box = np.asarray(gov.x_box, dtype=float)
    rng = np.random.default_rng(7)
    seen = set()
    for k in range(3000):
        x = box * rng.uniform(-1, 1, cl.n) * [1e-3, 1e-2, 0.1, 1.0][k % 4]
        d = gov.step(x, float(rng.uniform(-1e-3, 1e-3)))
        seen.add(d.guarantee)
        checked = {"all_future": len(g), "current_sample": rows.q, "none": 0}[d.guarantee]
        slack = m[:checked] - h[:checked] @ x - g[:checked] * d.r
        scale = np.abs(h[:checked]) @ np.abs(x) + np.abs(g[:checked] * d.r) + m[:checked]
        assert np.all(slack >= -1e-14 * scale), (k, slack.min())
    assert seen == {"all_future", "current_sample"}


def test_state_outside_the_box_and_bad_values_are_invalid_input() -> None:
    cl, rows, gov = _design(CASES["paper"])
    box = np.asarray(gov.x_box, dtype=float)
    d = gov.step(0.5 * box, 0.0)
    assert d.status != "invalid_input"
    r_held = d.r
    for x in (1.01 * box * np.array([1, 0, 0, 0]), np.full(4, np.nan), np.array([0, np.inf, 0, 0])):
        d = gov.step(x, 0.0)
        assert (d.status, d.guarantee, d.r, d.alpha) == ("invalid_input", "none", r_held, 0.0)
    d = gov.step(np.zeros(4), 1e300)  # beyond f32: rounds to inf
    assert d.status == "invalid_input"
    with pytest.raises(ValueError, match="x"):
        gov.step(np.zeros(3), 0.0)


def test_construction_errors_are_one_line_value_errors() -> None:
    cl = paper_loop()
    _, rows = admissible_set(cl, 6.0)
    h, g, m = rows.governor_rows()
    args = (cl.a, cl.b, cl.c, h, g, m)
    with pytest.raises(ValueError, match="x_box: expected 4 entries, got 3"):
        GovernorF32(*args, np.ones(3), current_rows=2)
    with pytest.raises(ValueError, match="x_box"):
        GovernorF32(*args, np.array([1e-3, 1e-2, 0.0, 1e-7]), current_rows=2)
    with pytest.raises(ValueError, match="too large for single precision"):
        GovernorF32(*args, np.full(4, 1e6), current_rows=2)
    with pytest.raises(ValueError, match="f32_margin"):
        state_box(cl, rows, 100.0, margin=0.0)
    with pytest.raises(ValueError, match="impulse"):
        state_box(cl, rows, 0.0)


def test_verify_f32_catches_an_untightened_design() -> None:
    """The exact re-check can fail: certified for a small box, the same rows checked against
    a governor certified for a box 1000 x smaller do not cover the larger states."""
    cl, rows, gov = _design(CASES["paper"])
    small = build_governor_f32(cl, rows, np.asarray(gov.x_box, dtype=float) * 1e-3)
    assert verify_f32(rows, small)["ok"]

    class Swapped:
        """The small governor's rows with the large governor's box."""

        x_box = gov.x_box
        margin = small.margin

        @staticmethod
        def rows_f32():
            return small.rows_f32()

    res = verify_f32(rows, Swapped())  # type: ignore[arg-type]
    assert not res["ok"] and res["failures"] > 0 and res["min_spare"] < 0


# --- refgov design --precision f32 -----------------------------------------------------------


def test_cli_design_f32_bundle_loads_and_decides_like_the_design(
    tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    from refgov import cli, deploy

    out_file = tmp_path / "p2_f32.rgb"
    gold = tmp_path / "p2_f32.gold"
    code = cli.main(["design", "--precision", "f32", "--out", str(out_file), "--golden", str(gold)])
    out, err = capsys.readouterr()
    assert code == 0, err
    info = deploy.read_design(out_file)
    assert info["precision"] == "f32" and info["design_id"] in out
    assert "f32: rows certified" in out and "exact re-check ok" in out
    assert "0 samples over u_lim" in out
    # Every real is binary32 in the file; the f32 bundle is about half the f64 one.
    types = {name: ty for name, ty, _ in info["sections"]}
    assert types["h"] == types["a"] == types["x_box"] == "f32" and "f64" not in types.values()
    f64_len = len(deploy.design().bundle)
    assert info["length"] < 0.6 * f64_len
    loaded = deploy.load_design(out_file)
    assert isinstance(loaded, GovernorF32)
    d = deploy.design(precision="f32")
    assert d.design_id == info["design_id"]
    rec = deploy.read_golden(gold)["records"]
    mem = d.fresh_governor()
    code_of = {"admissible": 0, "fallback": 1, "invalid_input": 2, "inadmissible": 3}
    for x, r_star, r, status in zip(rec["x"], rec["r_star"], rec["r"], rec["status"], strict=True):
        a, b = mem.step(x, float(r_star)), loaded.step(x, float(r_star))
        assert (a.r, a.alpha, a.r_opt, a.status) == (b.r, b.alpha, b.r_opt, b.status)
        assert a.r == r and code_of[a.status] == status


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--precision", "f16"], "--precision"),
        (["--governor", "command", "--precision", "f32"], "--precision"),
        (["--f32-margin", "2"], "--f32-margin"),
        (["--precision", "f32", "--f32-margin", "-1"], "--f32-margin"),
        (["--precision", "f32", "--f32-travel", "-1"], "--f32-travel"),
        (["--precision", "f32", "--f32-margin", "1e9"], "single precision"),
    ],
)
def test_cli_design_f32_bad_flags_one_line_exit_2(
    argv: list[str], needle: str, tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    from refgov import cli

    code = cli.main(["design", "--out", str(tmp_path / "x.rgb"), *argv])
    _, err = capsys.readouterr()
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "x.rgb").exists()
