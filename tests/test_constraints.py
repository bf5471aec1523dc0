"""The constraint description (refgov.constraints): augmented loop, outputs, least peaks."""

from __future__ import annotations

import numpy as np
import pytest

from refgov._core import simulate
from refgov.constraints import (
    Constraints,
    InfeasibleConstraint,
    augment,
    check_feasible,
    least_peaks,
    outputs,
    trace_quantities,
)
from refgov.models import ParameterError, paper_loop

PAPER = paper_loop()


def test_defaults_are_the_paper() -> None:
    c = Constraints()
    assert c.u_bounds == (-6.0, 6.0) and c.active() == ["u"] and c.is_paper
    assert augment(PAPER, c) is PAPER
    o = outputs(PAPER, c)
    assert o.names == ("u",)
    np.testing.assert_array_equal(o.cz[0], PAPER.l)
    assert o.dz[0] == PAPER.d and o.ez[0] == 0.0


@pytest.mark.parametrize(
    "kw, param",
    [
        ({"u_lim": -1.0}, "u_lim"),
        ({"u_lim": (1.0, 2.0)}, "u_lim"),
        ({"stroke": 0.0}, "stroke"),
        ({"v_max": float("nan")}, "v_max"),
        ({"du_max": "x"}, "du_max"),
    ],
)
def test_bad_limits_name_the_parameter(kw: dict, param: str) -> None:
    with pytest.raises(ParameterError) as err:
        Constraints(**kw)
    assert err.value.param == param


def test_du_needs_the_augmented_loop() -> None:
    with pytest.raises(ParameterError, match="augment"):
        outputs(PAPER, Constraints(du_max=2.0))


def test_augmented_loop_carries_u_prev_through_the_rust_simulation() -> None:
    """The extra controller state is u_{k-1}: the Rust simulation carries it unchanged and the
    outputs' du row equals the measured difference of the applied outputs."""
    cons = Constraints(stroke=72e-6, v_max=7.5e-3, du_max=2.0)
    cl = augment(PAPER, cons)
    assert cl.n == PAPER.n + 1 and cl.extra["u_prev"] == cl.n - 1
    w = np.zeros(300)
    w[0] = 100.0
    a = simulate(**PAPER.sim_blocks(), w=w, r_star=0.0)
    b = simulate(**cl.sim_blocks(), w=w, r_star=0.0)
    np.testing.assert_allclose(b["u"], a["u"], rtol=1e-12, atol=1e-12)
    x = np.asarray(b["x"])
    np.testing.assert_allclose(x[1:, -1], b["u"][:-1], rtol=1e-12, atol=1e-12)
    o = outputs(cl, cons)
    z = o.values(x, np.asarray(b["r"]))
    q = trace_quantities(cl.plant, x[:, :2], b["u"], w)
    np.testing.assert_allclose(z[:, o.names.index("du")], q["du"], atol=1e-9)
    np.testing.assert_allclose(z[:, o.names.index("v")], q["v"], atol=1e-15)
    np.testing.assert_allclose(z[:, o.names.index("stroke")], q["stroke"], atol=1e-15)


def test_stroke_mid_row_bounds_the_parabola() -> None:
    """The Bernstein row is never below the true intersample peak and at most |F| Ts^2/(8 M)
    above it (random states and forces)."""
    cons = Constraints(stroke=72e-6)
    o = outputs(PAPER, cons)
    mid = o.names.index("stroke_mid")
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2000, PAPER.n)) * np.array([5e-5, 5e-3, 1e-5, 1e-5])
    r = rng.normal(size=2000) * 1e-5
    u = x @ PAPER.l + PAPER.d * r
    q = trace_quantities(PAPER.plant, x[:, :2], u, np.zeros(2000))
    b1 = o.values(x, r)[:, mid]
    # The Bernstein hull of each interval: y(0), b1, y(1) (the rigid body's parabola at Ts).
    y1 = x[:, 0] + x[:, 1] * 1e-3 + u * 1e-6 / 28.0
    hull = np.maximum(np.maximum(np.abs(q["stroke"]), np.abs(b1)), np.abs(y1))
    assert np.all(hull >= q["stroke_between"] - 1e-18)
    gap = hull - q["stroke_between"]
    assert np.all(gap <= np.abs(u) * 1e-6 / (8 * 14.0) + 1e-18)
    assert o.stroke_margin == pytest.approx(6.0 * 1e-6 / (8 * 14.0))


def test_least_peaks_match_facts() -> None:
    """FACTS.md: 7.14 mm/s after the impulse; least position peak 63.1 um with full braking,
    70.1 um with 2 N/sample, 80.3 um with 1 N/sample (the certified figures are at most the
    Bernstein margin 0.054 um above)."""
    w = 100.0
    v = least_peaks(PAPER.plant, Constraints(v_max=5e-3), w)["v"]
    assert v.peak == pytest.approx(100.0 * 1e-3 / 14.0, rel=1e-6)
    for du, want in ((None, 63.1e-6), (2.0, 70.1e-6), (1.0, 80.3e-6)):
        lp = least_peaks(PAPER.plant, Constraints(stroke=1e-3, du_max=du), w, names=["stroke"])
        assert want - 0.06e-6 <= lp["stroke"].peak <= want + 0.11e-6, (du, lp["stroke"].peak)


def test_check_feasible_refuses_with_the_figure() -> None:
    with pytest.raises(InfeasibleConstraint) as err:
        check_feasible(PAPER.plant, Constraints(stroke=60e-6), 100.0)
    assert err.value.flag == "--stroke" and err.value.least == pytest.approx(63.1e-6, abs=0.1e-6)
    with pytest.raises(InfeasibleConstraint) as err:
        check_feasible(PAPER.plant, Constraints(v_max=5e-3), 100.0)
    assert err.value.flag == "--v-max" and err.value.least == pytest.approx(7.142857e-3, rel=1e-5)
    peaks = check_feasible(PAPER.plant, Constraints(stroke=72e-6, v_max=7.5e-3, du_max=2.0), 100.0)
    assert all(p.feasible for p in peaks.values())


# ---------------------------------------------------------------------------------------------
# The scalar governor keeps every limit (forward simulation), the bound, the CLI


from refgov import cli  # noqa: E402
from refgov.admissible import interval  # noqa: E402
from refgov.design import build_governor  # noqa: E402
from refgov.study import StudyParams, _admissible, _time_optimal, limit_report  # noqa: E402

COMBINED = {"stroke": 72e-6, "v_max": 7.5e-3, "du_max": 2.0}


def _violations(cl, tr, w, cons) -> dict:
    rep = limit_report(cl, np.asarray(tr["x"]), np.asarray(tr["u"]), w, cons)
    return {k: v for k, v in rep.items() if k.startswith("samples_over") and v}


@pytest.mark.parametrize(
    "kw", [COMBINED, {"v_max": 7.5e-3}, {"du_max": 2.0}, {"stroke": 72e-6}], ids=str
)
def test_scalar_governor_keeps_every_limit(kw: dict) -> None:
    """The paper's case (impulse 100 N, 1 ms): Proposed 2 keeps every limit at every sample and
    the stroke between samples; and from random admissible states (w = 0) for kappa + 200
    samples."""
    params = StudyParams(**kw)
    cons = params.constraints()
    cl = augment(PAPER, cons)
    raw, rows = _admissible(cl, params)
    w = np.zeros(1000)
    w[0] = 100.0
    gov = build_governor(cl, rows)
    tr = simulate(**cl.sim_blocks(), w=w, r_star=0.0, governor=gov)
    assert _violations(cl, tr, w, cons) == {}
    # Random states in the admissible set: the set is convex and symmetric about the origin,
    # so lambda x_k (|lambda| <= 1) of the response's admissible states, plus noise, accepted
    # when R(x) is not empty.
    xs = np.asarray(tr["x"])
    pool = [x for x in xs if interval(rows, x)[0] <= interval(rows, x)[1]]
    assert len(pool) > 100
    rng = np.random.default_rng(7)
    n_s = raw.kappa + 200
    found = 0
    for _ in range(1000):
        x0 = pool[rng.integers(len(pool))] * rng.uniform(-1.0, 1.0)
        x0 = x0 * (1.0 + 0.2 * rng.standard_normal(cl.n))
        lo, hi = interval(rows, x0)
        if lo > hi:
            continue
        found += 1
        gov = build_governor(cl, rows, r0=float(np.clip(0.0, lo, hi)))
        tr0 = simulate(
            **cl.sim_blocks(),
            w=np.zeros(n_s),
            r_star=0.0,
            governor=gov,
            xp0=x0[:2],
            xc0=x0[2:],
        )
        v = _violations(cl, tr0, np.zeros(n_s), cons)
        if cons.du_max is not None:
            # the first sample's rate is against u_{-1} = x0[-1] (the state), not 0
            q = trace_quantities(
                cl.plant,
                np.asarray(tr0["x"])[:, :2],
                tr0["u"],
                np.zeros(n_s),
                u_prev0=float(x0[-1]),
            )
            assert np.max(np.abs(q["du"])) <= cons.du_max * (1 + 1e-9)
            v.pop("samples_over_du_max", None)
        assert v == {}, (x0, v)
        # never "inadmissible" (3): from a state of the set every step stays in it
        assert not np.any(np.asarray(tr0["status"]) == 3)
        if found >= 100:
            break
    assert found >= 100


def test_bound_with_limits_matches_facts() -> None:
    """FACTS.md: |u| <= 6, stroke 72 um, 7.5 mm/s, 2 N/sample: between 41 and 42 ms."""
    p = PAPER.plant
    params = StudyParams(**COMBINED)
    # The study's cached call (the CLI test below reuses it): time_optimal(..., constraints=).
    res = _time_optimal(PAPER, params)
    assert 0.041 <= res.settling_s <= 0.042
    # its witness keeps every limit
    xp = np.zeros((len(res.u) + 1, 2))
    w = np.zeros(len(res.u))
    w[0] = 100.0
    for k in range(len(res.u)):
        xp[k + 1] = p.ap @ xp[k] + p.bp * (res.u[k] + w[k])
    q = trace_quantities(p, xp[:-1], res.u, w)
    assert np.max(q["stroke_between"]) <= 72e-6 * (1 + 1e-6)
    assert np.max(np.abs(q["v"])) <= 7.5e-3 * (1 + 1e-6)
    assert np.max(np.abs(q["du"])) <= 2.0 * (1 + 1e-6)


@pytest.mark.parametrize(
    "argv, flag, figure",
    [
        (["--stroke", "60e-6"], "--stroke", "63.1"),
        (["--v-max", "5e-3"], "--v-max", "7.14"),
        (["--stroke", "72e-6", "--du-max", "0.5"], "--stroke", None),
    ],
)
def test_reproduce_refuses_impossible_limits(argv, flag, figure, capsys) -> None:
    assert cli.main(["reproduce", *argv]) == 2
    err = capsys.readouterr().err
    assert f"error: {flag}:" in err and "cannot be kept" in err
    if figure is not None:
        assert figure in err


def test_reproduce_bad_flags_exit_2(capsys) -> None:
    for argv in (["--stroke", "-1"], ["--du-max", "nan"], ["--impulse-width", "1.5e-3"]):
        assert cli.main(["reproduce", *argv]) == 2
        assert "error: --" in capsys.readouterr().err


def test_reproduce_combined_json_and_traces(tmp_path, capsys) -> None:
    """`refgov reproduce --stroke 72e-6 --v-max 7.5e-3 --du-max 2`: the JSON reports every
    method's constrained maxima and counts; the traces hold every method's u and r."""
    import json

    js, npz = tmp_path / "r.json", tmp_path / "t.npz"
    argv = ["reproduce", "--stroke", "72e-6", "--v-max", "7.5e-3", "--du-max", "2"]
    assert cli.main([*argv, "--duration", "1", "--json", str(js), "--traces", str(npz)]) == 0
    # horizon 3 < the force-reversal time 12 N / 2 N per sample: the table says so
    assert "note: --horizon 3 is below the force-reversal time" in capsys.readouterr().out
    doc = json.loads(js.read_text())
    assert 0.041 <= doc["time_optimal_s"] <= 0.042
    assert doc["least_peaks"]["stroke"]["peak"] == pytest.approx(70.1e-6, abs=0.1e-6)
    tr = np.load(npz)
    for key, m in doc["methods"].items():
        for q in ("max_abs_u", "max_abs_stroke", "max_abs_v", "max_abs_du"):
            assert q in m
        u = tr[f"{key}_u"]
        assert u.shape == (1000,) and tr[f"{key}_r"].shape == (1000,)
        if m["max_abs_u"] is not None:
            assert m["max_abs_u"] == pytest.approx(float(np.max(np.abs(u))))
    p2 = doc["methods"]["proposed2"]
    assert p2["samples_over_u_lim"] == 0 and p2["samples_over_stroke"] == 0
    assert p2["samples_over_v_max"] == 0 and p2["samples_over_du_max"] == 0
    assert p2["max_abs_stroke"] <= 72e-6


def test_constant_cg_holds_a_finite_reference_when_the_stroke_breaks(tmp_path) -> None:
    """The textbook one-constant-reference CG cannot keep a 72 um stroke after the impulse:
    once the stroke is broken no reference reaches it this sample (the current sample's
    interval is (inf, -inf)). It holds its previous reference and the broken samples are
    counted, with no non-finite value anywhere (it used to take r = -inf and diverge)."""
    import json
    import warnings

    js = tmp_path / "r.json"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no inf / NaN arithmetic in the run
        assert (
            cli.main(["reproduce", "--stroke", "72e-6", "--duration", "1", "--json", str(js)]) == 0
        )
    m = json.loads(js.read_text())["methods"]["command_constant"]
    assert m["held_samples"] >= 1 and m["samples_over_stroke"] >= 1
    assert m["max_abs_u"] <= 6.0 * (1 + 1e-9)
    assert np.isfinite(m["max_abs_stroke"]) and m["max_abs_stroke"] < 80e-6
    assert m["settling_s"] is not None
