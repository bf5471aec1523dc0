"""The paper's study (Table I) and the metrics it rests on (refgov.study, refgov.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from refgov import simulate
from refgov.metrics import evaluate, intersample_error, settling_time
from refgov.models import Controller, Plant, build_closed_loop, paper_loop
from refgov.optimal import time_optimal_settling
from refgov.study import StudyParams, run_study

TOL_U = 1 + 1e-9


@pytest.fixture(scope="module")
def study():
    return run_study()


def _settle(study, key: str) -> float | None:
    return study.methods[key].metrics.settling_s


def test_conventional1_matches_the_paper(study) -> None:
    s = _settle(study, "conventional1")
    assert s == pytest.approx(0.177, rel=0.05)
    assert study.methods["conventional1"].metrics.max_abs_u == pytest.approx(8.17, abs=0.01)


def test_conventional2_clipping_matches_the_paper(study) -> None:
    res = study.methods["conventional2"]
    assert res.metrics.settling_s == pytest.approx(0.185, rel=0.05)
    assert res.metrics.max_abs_u <= 6.0
    assert np.max(np.abs(res.trace["u_cmd"])) > 6.0  # the limit was active


def test_proposed1_settles_within_4_to_10_ms(study) -> None:
    s = _settle(study, "proposed1")
    assert s is not None and 0.004 <= s <= 0.010
    # Unconstrained: the controller output is far beyond the limit (paper Fig. 3(d)).
    assert study.methods["proposed1"].metrics.max_abs_u > 50.0


def test_proposed2_keeps_the_limit_without_clipping_and_settles_fast(study) -> None:
    res = study.methods["proposed2"]
    u, u_cmd = np.asarray(res.trace["u"]), np.asarray(res.trace["u_cmd"])
    np.testing.assert_array_equal(u, u_cmd)  # nothing clipped the loop
    assert np.all(np.abs(u) <= 6.0 * TOL_U)
    s = res.metrics.settling_s
    assert s is not None and s <= 0.100
    assert s < _settle(study, "conventional2")
    # The fallback is used right after the impulse (the admissible set is empty there).
    status = np.asarray(res.trace["status"])
    assert 1 <= int(np.sum(status == 1)) <= 20
    assert np.all(status[:2] == [0, 1])


def test_literal_eq_22_and_positive_only_fail(study) -> None:
    for key in ("proposed2_literal", "proposed2_positive_only", "proposed2_fallback_rbar"):
        m = study.methods[key].metrics
        assert m.settling_s is None, key
        assert m.max_abs_u > 6.0 * TOL_U, key
    # Holding the reference when no alpha is admissible overshoots the limit.
    assert study.methods["proposed2_fallback_hold"].metrics.max_abs_u > 6.0 * TOL_U


def test_variants_are_reported(study) -> None:
    keys = set(study.methods)
    assert {
        "conventional2_backcalc",
        "conventional2_conditional",
        "proposed2_literal",
        "proposed2_positive_only",
        "proposed2_fallback_hold",
        "proposed2_fallback_rbar",
        "proposed2_srg",
    } <= keys
    for key in ("conventional2_backcalc", "conventional2_conditional"):
        assert study.methods[key].metrics.max_abs_u <= 6.0
        assert study.methods[key].metrics.settling_s is not None
    j = study.to_json()
    assert j["kappa"] == study.raw.kappa
    assert j["rows"] == {"raw": study.raw.raw_count, "pruned": study.rows.rows}


# --- issue 6: the time-optimal bound and the command governors --------------------------------

COMMAND_KEYS = ("command", "command_rt", "command_constant")


def _assert_governed_within_limit(st, key: str) -> None:
    """|u| <= u_lim (1 + 1e-9) at every sample, and u is the PID's own output L x + D r (the
    governor only chose r: nothing clipped the loop)."""
    res, cl = st.methods[key], st.loop
    u, x, r = (np.asarray(res.trace[k]) for k in ("u", "x", "r"))
    assert np.all(np.abs(u) <= st.params.u_lim * TOL_U), key
    np.testing.assert_allclose(u, x @ cl.l + cl.d * r, rtol=1e-12, atol=1e-9)
    assert res.extra["samples_over_limit"] == 0 and res.extra["clipped"] is False


def test_time_optimal_bound_is_reported_and_is_a_lower_bound(study) -> None:
    b = study.time_optimal_s
    assert b is not None and b > 0.0 and study.bound_note is None
    p = study.loop.plant
    assert b == time_optimal_settling(p.ap, p.bp, p.cp, 100.0, 6.0, 1e-6, 1e-3)
    assert 0.035 <= b <= 0.042  # docs/beyond.md: 39.08 ms; FACTS.md's 42 ms asks for rest
    # The witness keeps the limit and settles within one sample above the bound.
    wit = study.witness_metrics()
    assert wit.max_abs_u <= 6.0 * TOL_U
    assert wit.settling_s is not None and b <= wit.settling_s <= b + study.params.ts
    # No method that keeps the limit settles faster than the bound.
    for key, res in study.methods.items():
        m = res.metrics
        if m.settling_s is not None and m.max_abs_u <= 6.0 * TOL_U:
            assert m.settling_s >= b * (1 - 1e-9), key
    # Proposed 1 ignores the limit and is faster than any limited input could be.
    assert _settle(study, "proposed1") < b


def test_command_governor_keeps_the_limit_and_settles_near_the_bound(study) -> None:
    b = study.time_optimal_s
    for key in COMMAND_KEYS:
        _assert_governed_within_limit(study, key)
    for key in ("command", "command_rt"):
        s = _settle(study, key)
        assert s is not None and s <= 1.2 * b, key
        assert s < _settle(study, "proposed2")
        assert study.methods[key].extra["max_iterations"] <= (60 if key == "command" else 10)
    # The real-time budget is actually binding somewhere (otherwise the two would be one).
    assert study.methods["command_rt"].extra["budget_samples"] > 0
    # One constant reference: within the limit, but slow (the paper's governor class).
    s_const = _settle(study, "command_constant")
    assert s_const is not None and s_const > 2.0 * b
    assert study.methods["command_constant"].extra["fallback_samples"] >= 1


def test_ratio_to_bound_is_consistent(study) -> None:
    j = study.to_json()
    b = j["time_optimal_s"]
    assert b == study.time_optimal_s and j["time_optimal"]["settling_s"] == b
    assert j["time_optimal"]["samples"] == study.bound.samples
    assert set(COMMAND_KEYS) <= set(j["methods"])
    for key, m in j["methods"].items():
        if m["settling_s"] is None:
            assert m["ratio_to_bound"] is None, key
        else:
            assert m["ratio_to_bound"] == pytest.approx(m["settling_s"] / b, rel=1e-12), key
            assert m["ratio_to_bound"] == study.ratio_to_bound(key)
    # The classic scalar governor appears once, under its study key.
    assert "proposed2_srg" in j["methods"] and "srg" not in j["methods"]


def test_beyond_false_skips_bound_and_command_governors() -> None:
    st = run_study(StudyParams(duration=0.3), variants=False, beyond=False)
    assert not set(COMMAND_KEYS) & set(st.methods)
    j = st.to_json()
    assert j["time_optimal_s"] is None and j["time_optimal"] is None
    assert all(m["ratio_to_bound"] is None for m in j["methods"].values())


# Other stages, loops, impulses and limits: Proposed 2 never exceeds u_lim and beats
# Conventional 2 whenever the limit is active; the command governors keep the limit and the
# planned one settles within 1.2 x that case's own bound (measured: at most 1.15).
PARAMS = [
    {"mass": 50.0},
    {"mass": 3.0},
    {"pole_hz": 20.0},
    {"pole_hz": 6.0},
    {"impulse": 300.0},
    {"impulse": 40.0},
    {"impulse": -100.0},
    {"u_lim": 3.0},
    {"u_lim": 10.0},
    {"mass": 5.0, "pole_hz": 20.0, "u_lim": 4.0},
]


@pytest.mark.parametrize("kw", PARAMS, ids=lambda kw: ",".join(f"{k}={v:g}" for k, v in kw.items()))
def test_other_parameter_sets(kw: dict) -> None:
    st = run_study(StudyParams(**kw), variants=False)
    u_lim = st.params.u_lim
    p2 = st.methods["proposed2"]
    c2 = st.methods["conventional2"]
    assert np.all(np.abs(p2.trace["u"]) <= u_lim * TOL_U)
    np.testing.assert_array_equal(p2.trace["u"], p2.trace["u_cmd"])
    assert p2.metrics.settling_s is not None
    limit_active = np.max(np.abs(c2.trace["u_cmd"])) > u_lim
    if limit_active:
        c2s = math.inf if c2.metrics.settling_s is None else c2.metrics.settling_s
        assert p2.metrics.settling_s < c2s
    b = st.time_optimal_s
    assert b is not None and b > 0.0
    for key in COMMAND_KEYS:
        _assert_governed_within_limit(st, key)
    for key in ("command", "command_rt"):
        s = st.methods[key].metrics.settling_s
        assert s is not None and b * (1 - 1e-9) <= s <= 1.2 * b, key


# --- metrics ---------------------------------------------------------------------------------


def _impulse_run(duration_s: float = 0.4):
    cl = paper_loop()
    w = np.zeros(int(round(duration_s / cl.ts)))
    w[0] = 100.0
    return cl, w, simulate(**cl.sim_blocks(), w=w)


def test_rigid_body_parabola_is_exact_between_samples() -> None:
    cl, w, out = _impulse_run()
    xp = out["x"][:, :2]
    force = out["u"] + w
    t, e = intersample_error(cl.plant, xp, force, 0.0, sub=10)
    # The path at the sample instants is the sampled output.
    np.testing.assert_allclose(e[::10], -out["y"], rtol=1e-12, atol=1e-18)
    # Against the general exact-ZOH path of the same plant given as a continuous model.
    general = Plant.from_continuous([[0, 1], [0, 0]], [0, 1 / 14.0], [1, 0], cl.ts)
    _, e2 = intersample_error(general, xp, force, 0.0, sub=10)
    np.testing.assert_allclose(e, e2, rtol=1e-9, atol=1e-15)


def test_settling_time_definition() -> None:
    cl, w, out = _impulse_run()
    xp, force = out["x"][:, :2], out["u"] + w
    s = settling_time(cl.plant, xp, force, tol=1e-6)
    # Brute force on a very fine grid: the last instant with |e| >= tol.
    t, e = intersample_error(cl.plant, xp, force, 0.0, sub=2000)
    brute = t[np.nonzero(np.abs(e) >= 1e-6)[0][-1]]
    assert s == pytest.approx(brute, abs=cl.ts / 2000 * 1.01)
    # The general plant (sub-grid + interpolation) agrees closely.
    general = Plant.from_continuous([[0, 1], [0, 0]], [0, 1 / 14.0], [1, 0], cl.ts)
    assert settling_time(general, xp, force, sub=200) == pytest.approx(s, abs=cl.ts / 100)
    # Sample resolution is a different, coarser number.
    s_samp = settling_time(cl.plant, xp, force, intersample=False)
    assert s_samp != s and abs(s_samp - s) <= cl.ts
    # A tight band is never reached within a short run: None.
    assert settling_time(cl.plant, xp[:100], force[:100]) is None
    # A band never left: 0.
    assert settling_time(cl.plant, xp, force, tol=1.0) == 0.0


def test_evaluate_reports_peak_error_and_max_u() -> None:
    cl, w, out = _impulse_run()
    m = evaluate(cl.plant, out, w)
    assert m.max_abs_u == pytest.approx(np.max(np.abs(out["u"])))
    # The intersample peak is at least the sampled one and close to it.
    assert np.max(np.abs(out["y"])) <= m.peak_error_m <= np.max(np.abs(out["y"])) * 1.001
    assert set(m.as_dict()) == {"settling_s", "peak_error_m", "max_abs_u"}


def test_a_stage_with_a_resonance_goes_through_the_same_path() -> None:
    # Collocated 150 Hz mode on top of the rigid body: P(s) = 1/(M s^2) + 0.3/(s^2 + ...).
    m, ts, wr, zr = 14.0, 1e-3, 2 * np.pi * 150.0, 0.05
    num = np.polyadd([1.0, 2 * zr * wr, wr**2], [0.3 * m, 0.0, 0.0])
    den = np.polymul([m, 0.0, 0.0], [1.0, 2 * zr * wr, wr**2])
    cl = build_closed_loop(Plant.from_transfer_function(num, den, ts), Controller.pid(m, 10, ts))
    st = run_study(StudyParams(), variants=False, loop=cl)
    assert st.loop.n == 6 and st.raw.kappa > 0
    p2, c2 = st.methods["proposed2"], st.methods["conventional2"]
    assert np.all(np.abs(p2.trace["u"]) <= 6.0 * TOL_U)
    assert p2.metrics.settling_s is not None and c2.metrics.settling_s is not None
    assert p2.metrics.settling_s < c2.metrics.settling_s
    # The command governors keep the limit on this stage too. The planned one (60 iterations)
    # settles within 1.2 x the bound (measured 1.05); the 10-iteration real-time setting
    # settles only after 2.6 s here (budget exhausted in most samples, bursts at the limit;
    # docs/reproduce.md).
    b = st.time_optimal_s
    assert b is not None and b > 0.0
    for key in COMMAND_KEYS:
        _assert_governed_within_limit(st, key)
    s = st.methods["command"].metrics.settling_s
    assert s is not None and s <= 1.2 * b
