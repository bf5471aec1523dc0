"""The time-optimal bound (refgov.optimal): value, witness, monotonicity, argument checks."""

from __future__ import annotations

import numpy as np
import pytest

from refgov.models import rigid_body
from refgov.optimal import time_optimal, time_optimal_settling

PLANT = rigid_body(14.0, 1e-3)


@pytest.fixture(scope="module")
def default_result():
    return time_optimal(PLANT.ap, PLANT.bp, PLANT.cp, 100.0, 6.0)


def _witness_settling(u: np.ndarray, impulse: float, tol: float) -> float:
    """Settling time of the witness input on a fine intersample grid, from scratch."""
    mass, ts = 14.0, 1e-3
    pos, vel, last = 0.0, 0.0, 0.0
    for k, uk in enumerate(np.concatenate([u, np.zeros(200)])):
        acc = (uk + (impulse if k == 0 else 0.0)) / mass
        tau = np.linspace(0.0, ts, 2001)
        y = pos + vel * tau + 0.5 * acc * tau**2
        bad = np.nonzero(np.abs(y) >= tol)[0]
        if bad.size:
            last = k * ts + tau[bad[-1]]
        pos, vel = pos + vel * ts + 0.5 * acc * ts**2, vel + acc * ts
    return last


def test_default_bound_matches_double_integrator_physics(default_result):
    # Braking 100 N x 1 ms (v0 = 7.14 mm/s) at 6 N and returning takes 41 ms if the stage must be
    # at rest when it enters the band (FACTS.md's 42 ms at sample resolution); entering the 2 um
    # wide band moving and stopping inside it saves about 2 ms.
    r = default_result
    assert 0.0385 < r.settling_s < 0.0395
    assert r.samples == 40
    assert r.inner_settling_s is not None
    assert r.settling_s <= r.inner_settling_s < r.settling_s + 2e-4


def test_witness_is_admissible_causal_and_settles(default_result):
    r = default_result
    assert np.max(np.abs(r.u)) <= 6.0 * (1 + 1e-9)
    assert r.u[0] == 0.0  # the controller cannot see the impulse during its own sample
    # The relaxed witness is kept in the band at 4 points per interval: between them it may
    # graze the band edge, by far less than 1 %.
    assert _witness_settling(r.u, 100.0, 1.01e-6) < r.inner_settling_s + 1e-3
    assert _witness_settling(r.u, 100.0, 0.9e-6) > r.settling_s


def test_rest_at_settling_variant_is_facts_42ms():
    t = time_optimal(PLANT.ap, PLANT.bp, PLANT.cp, 100.0, 6.0, tail=0, inner=False).settling_s
    assert 0.0405 < t < 0.0415
    analytic_v0 = 100.0 * 1e-3 / 14.0
    a = 6.0 / 14.0
    x_stop = 0.5 * 100.0 / 14.0 * 1e-6 + analytic_v0**2 / (2 * a)
    # 1 sample of impulse + braking + bang-bang return over x_stop (band entered at rest).
    assert t == pytest.approx(1e-3 + analytic_v0 / a + 2 * np.sqrt(x_stop / a), abs=1.5e-3)


def test_bound_decreases_with_the_limit_and_grows_with_the_impulse():
    def bound(impulse: float, u_lim: float) -> float:
        kw = {"inner": False, "frac_iters": 3}
        return time_optimal(PLANT.ap, PLANT.bp, PLANT.cp, impulse, u_lim, **kw).settling_s

    t6, t12, t_big = bound(50.0, 6.0), bound(50.0, 12.0), bound(100.0, 12.0)
    assert t12 < t6
    assert t12 < t_big


def test_no_disturbance_settles_at_once():
    assert time_optimal_settling(PLANT.ap, PLANT.bp, PLANT.cp, 0.0, 6.0) == 0.0


@pytest.mark.parametrize("name,kw", [("u_lim", {"u_lim": 0.0}), ("tol", {"tol": -1.0})])
def test_bad_arguments_are_named(name, kw):
    args = {"u_lim": 6.0, "tol": 1e-6} | kw
    with pytest.raises(ValueError, match=name):
        time_optimal_settling(PLANT.ap, PLANT.bp, PLANT.cp, 100.0, args["u_lim"], args["tol"])
