"""The planned command governor (issue 6) in the 1 ms loop of issue 5 (fast mode only)."""

from __future__ import annotations

import numpy as np
import pytest

from refgov._core import run_loop
from refgov.command import RT_MAX_ITER, core_governor, design_command_governor, simulate_rust
from refgov.rt import design, impulse_train, run
from refgov.stage import StageParams

U_LIM = 6.0


@pytest.fixture(scope="module")
def setup():
    cl, rows = design()
    return cl, rows, design_command_governor(cl, U_LIM, admissible=rows)


@pytest.fixture(scope="module")
def simulated_and_looped(ideal_loop):
    """The closed-loop simulation and the 1 ms loop on the ideal stage of one command governor
    design, both at the real-time budget, after the same 100 N impulse (400 samples)."""

    def both(cl, cg, budget=RT_MAX_ITER):
        w = impulse_train(400, 100.0)
        want = simulate_rust(cl, cg, w, max_iter=budget)
        got = ideal_loop(cl, w, governor=core_governor(cg, max_iter=budget))
        return want, got

    return both


def test_ideal_stage_matches_simulate_command(setup, simulated_and_looped):
    """Ideal stage, lag-compensated velocity (exact for the rigid body): the loop computes
    what the closed-loop simulation computes, sample by sample.

    On the design without certification and untightened limit rows, every row a penalty
    (solver "penalty"; the bounds solver keeps the bounds exactly instead), at 10 iterations:
    there the budget-limited iterate's first output lies beyond the limit and the clamp makes
    both loops apply exactly -6 N. (At 3-8 iterations it does not: the unfinished solve gives
    -0.48 N in one loop and -6 N in the other at sample 2, from states 1.7e-21 apart.) With the
    rows tightened (the certified default) the real-time iterate is applied as it is, and it is
    not continuous in the state (the active set of an unfinished solve): states that differ by
    1e-21 end up to 1e-7 m apart (9e-8 m at 10 iterations, where a solve ends converged at its
    10th iteration in one loop and at the budget in the other; 1.2e-8 m at the real-time 5
    with the lean design, 3e-14 m with the 21-variable one), checked below to 1e-7 m."""
    cl, rows, _ = setup
    # The design before issue 11's real-time defaults (64 ms, rest and tail band rows, every
    # limit row at box_weight): its budget-limited iterates are the ones clamped to -6 N.
    before = {"horizon_s": 64e-3, "rest_weight": None, "tail_band": True}
    cg = design_command_governor(
        cl, U_LIM, admissible=rows, certify=False, hard_margin=0.0, solver="penalty", **before
    )
    want, got = simulated_and_looped(cl, cg, budget=10)
    np.testing.assert_allclose(got["y"], want["y"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["r"], want["r"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(got["u"], want["u"], rtol=0, atol=1e-5)
    np.testing.assert_array_equal(got["alpha"], want["iterations"])  # iterations logged
    np.testing.assert_array_equal(got["status"], want["status"])
    assert np.all(np.abs(got["u"]) <= U_LIM * (1 + 1e-9))
    assert np.array_equal(got["u"], got["u_cmd"])  # nothing clipped in the loop


def test_ideal_stage_certified_governor_settles_as_in_simulation(setup, simulated_and_looped):
    """The certified default design: at the full budget (60 iterations, every solve converged)
    the loop computes the simulation's positions (7.7e-14 m apart with the lean design); at the
    real-time budget to the 1e-7 m of the unfinished solve's discontinuity (see above: with the
    lean design both loops' 5-iteration solves stop at the budget at sample 30, 0.17 N apart
    from states 1e-20 apart, and the positions end 1.2e-8 m apart; 3 iterations 1e-14 m, 4
    1.1e-8 m, 6 1.2e-12 m)."""
    cl, _, cg = setup
    want, got = simulated_and_looped(cl, cg, budget=60)
    np.testing.assert_allclose(got["y"], want["y"], rtol=0, atol=1e-12)
    want, got = simulated_and_looped(cl, cg)
    np.testing.assert_allclose(got["y"], want["y"], rtol=0, atol=1e-7)
    assert np.all(np.abs(got["u"]) <= U_LIM * (1 + 1e-9))


@pytest.mark.parametrize("method", ["command_rt", "command"])
def test_experiment_stage_never_exceeds_the_limit_and_beats_proposed2(method):
    """Emulated experiment's stage (friction, ripple, gain 0.97, flexible mode, 1 nm encoder,
    noise, 100 us delay): |u| within the limit at every sample, settled, faster than the
    paper's Proposed 2 on the same stage."""
    exp = StageParams.experiment()
    c = run(method, exp, duration=1.0).control
    assert c["samples_above_limit"] == 0
    assert c["max_abs_u"] <= U_LIM * (1 + 1e-9)
    assert c["settling_s"] is not None
    p2 = run("proposed2", exp, duration=1.0).control
    assert c["settling_s"] < 0.75 * p2["settling_s"], (c["settling_s"], p2["settling_s"])


def test_run_loop_rejects_another_governor_type(setup):
    cl, _, _ = setup
    k = cl.controller
    with pytest.raises(TypeError, match="governor"):
        run_loop({}, k.ac, k.bc, k.cc, k.dc, np.zeros(3), governor=object())
