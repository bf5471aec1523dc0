"""Every limit in the real-time loop (refgov rt), the design bundle (refgov design) and the
loop's governor state: the force-rate state u_{k-1} travels in the controller's state."""

from __future__ import annotations

import json

import numpy as np
import pytest

from refgov._core import simulate
from refgov.cli import main
from refgov.constraints import trace_quantities
from refgov.deploy import load_design, read_design
from refgov.design import build_governor
from refgov.rt import design, run
from refgov.stage import StageParams

COMBINED = {"stroke": 72e-6, "v_max": 7.5e-3, "du_max": 2.0}


def test_loop_carries_u_prev_like_the_simulation(ideal_loop) -> None:
    """With a force-rate limit the controller's last state is u_{k-1}: on the ideal stage with
    the exact velocity estimate, the Rust loop's governor sees the simulation's state (same
    references and positions to 1e-12 m, outputs to 1e-9 N) and the rate limit holds in both.
    A 50 um reference step: ungoverned, the PID's output would jump far above 2 N/sample."""
    cl, rows = design(du_max=2.0)
    assert cl.n == 5 and cl.extra["u_prev"] == 4 and cl.controller.n == 3
    n = 400
    w = np.zeros(n)
    r_star = np.full(n, 50e-6)
    want = simulate(**cl.sim_blocks(), w=w, r_star=r_star, governor=build_governor(cl, rows))
    got = ideal_loop(cl, w, governor=build_governor(cl, rows), r_star=r_star)
    for key, atol in (("r", 1e-12), ("y", 1e-12), ("u", 1e-9)):  # m, m, N
        np.testing.assert_allclose(got[key], want[key], rtol=0, atol=atol)
    # The simulation's last state column is u_{k-1}, the applied output one sample earlier.
    np.testing.assert_allclose(np.asarray(want["x"])[1:, -1], want["u"][:-1], atol=1e-12)
    du = np.diff(np.concatenate([[0.0], got["u"]]))
    assert np.max(np.abs(du)) <= 2.0 * (1 + 1e-9)
    assert np.max(np.abs(du)) > 1.9  # the limit is active
    ungoverned = simulate(**cl.sim_blocks(), w=w, r_star=r_star)
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], ungoverned["u"]])))) > 10.0


@pytest.mark.parametrize(
    "kw",
    [COMBINED, {"stroke": 72e-6}, {"v_max": 7.5e-3}, {"du_max": 2.0}, {"u_min": -4.0}],
    ids=str,
)
@pytest.mark.parametrize("velocity", ["difference", "compensated"])
def test_rt_loop_keeps_every_limit_on_the_ideal_stage(kw: dict, velocity: str) -> None:
    """Proposed 2 in the Rust loop (simulated time, the CLI's impulse of 100 N) on the ideal
    stage: 0 samples over any limit, judged on the logged true positions, velocities and
    forces (the stroke on the exact parabola between samples)."""
    res = run("proposed2", StageParams.ideal(), duration=0.6, velocity=velocity, **kw)
    lim = res.info["limits"]
    cons = res.info["constraints"]
    assert lim["samples_over_u_lim"] == 0
    lo, hi = (-6.0, 6.0) if "u_min" not in kw else (kw["u_min"], 6.0)
    u = res.trace["u"]
    assert np.min(u) >= lo * (1 + 1e-9) and np.max(u) <= hi * (1 + 1e-9)
    xp = np.column_stack([res.trace["pos_true"], res.trace["vel_true"]])
    cl, _ = design(**kw)
    q = trace_quantities(cl.plant, xp, u, res.trace["w"])
    for name, key, qk in (
        ("stroke", "samples_over_stroke", "stroke_between"),
        ("v_max", "samples_over_v_max", "v"),
        ("du_max", "samples_over_du_max", "du"),
    ):
        if cons.get(name) is None:
            assert lim[key] is None
            continue
        assert lim[key] == 0, (name, lim)
        assert np.max(np.abs(q[qk])) <= kw[name] * (1 + 1e-9)
    assert np.max(np.abs(res.trace["pos_true"])) > 50e-6  # the impulse did move the stage


def _rt_argv(*extra: str) -> list[str]:
    return [
        "rt",
        "--seconds",
        "0.3",
        "--python-seconds",
        "0",
        "--stage",
        "ideal",
        "--fifo",
        "0",
        "--no-mlock",
        "--no-pin",
        "--dma-latency-us",
        "-1",
        "--no-floor",
        *extra,
    ]


def test_cli_rt_takes_the_limit_flags(tmp_path, capsys) -> None:
    """`refgov rt --stroke 72e-6 --v-max 7.5e-3 --du-max 2`: the JSON names the limits and
    reports the constrained maxima and counts of the run (real time on a shared machine can
    miss periods, which the governor's one-sample model does not cover: the counts are
    reported, not asserted; the simulated-time test above asserts them)."""
    out = tmp_path / "rt.json"
    argv = _rt_argv("--stroke", "72e-6", "--v-max", "7.5e-3", "--du-max", "2", "--json", str(out))
    assert main(argv) == 0
    doc = json.loads(out.read_text())
    assert doc["constraints"]["stroke"] == 72e-6 and doc["constraints"]["du_max"] == 2.0
    for key in ("max_abs_u", "max_abs_stroke", "max_abs_v", "max_abs_du"):
        assert doc["limits"][key] is not None
    for key in ("samples_over_stroke", "samples_over_v_max", "samples_over_du_max"):
        assert isinstance(doc["limits"][key], int)
    assert "samples over u / stroke / v / du" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--stroke", "60e-6"], "--stroke: 60 um cannot be kept"),
        (["--v-max", "5e-3"], "7.143 mm/s"),
        (["--du-max", "-1"], "--du-max: must be a positive"),
        (["--u-lim=2,1"], "--u-lim"),
    ],
)
def test_cli_rt_refuses_bad_or_impossible_limits(argv, message, capsys) -> None:
    assert main(_rt_argv(*argv)) == 2
    assert message in capsys.readouterr().err


def test_cli_rt_design_and_limit_flags_are_exclusive(tmp_path, capsys) -> None:
    assert main(["rt", "--design", str(tmp_path / "x.rgov"), "--stroke", "72e-6"]) == 2
    assert "--stroke: not with --design" in capsys.readouterr().err


def test_design_bundle_with_limits(tmp_path, capsys) -> None:
    """`refgov design` with the limit flags: the bundle holds the augmented loop (n = 5) and
    the rows of every limit; the LIMITS section holds u_lim, the provenance names the rest;
    the loaded governor decides like the in-memory one."""
    path = tmp_path / "b.rgov"
    argv = ["design", "--stroke", "72e-6", "--v-max", "7.5e-3", "--du-max", "2"]
    assert main([*argv, "--out", str(path)]) == 0
    text = capsys.readouterr().out
    assert "samples over u / stroke / v / du: 0 / 0 / 0 / 0" in text
    info = read_design(path)
    cl, rows = design(**COMBINED)
    assert info["n"] == 5 and info["rows"] == rows.rows
    prov = info["provenance"]
    assert prov["stroke"] == "7.2e-05" and prov["du_max"] == "2.0" and "u_prev_state" in prov
    gov = load_design(path)
    ref = build_governor(cl, rows)
    w = np.zeros(300)
    w[0] = 100.0
    a = simulate(**cl.sim_blocks(), w=w, governor=gov)
    b = simulate(**cl.sim_blocks(), w=w, governor=ref)
    np.testing.assert_array_equal(a["r"], b["r"])
