"""The command governor's fallback after a disturbance (docs/beyond.md, "After the disturbance"):
when no plan is certified (the impulse moved the state off the model's prediction) and the
solver's budget is small, the governor brakes whenever the iterate's output would leave a state
from which braking can no longer stop the stage within every limit.

Forward simulation of the paper's stage (Rust ``simulate_command``), every constrained quantity
checked at every sample, the stroke between the samples on the exact parabola: the impulse
response with the issue's limits at budgets 1-10, random impulses at one iteration, limits the
physics cannot keep (reported as ``none`` where broken), and the NumPy twin's choice of the
applied output against the core's.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from reference_command import NumpyCommandGovernor

from refgov.command import CommandDesign, core_governor, design_command_governor, simulate_rust
from refgov.constraints import Constraints, augment, trace_quantities
from refgov.models import ClosedLoop, paper_loop

TOL = 1e-9  # the project's "over the limit": above limit (1 + 1e-9)
GUARANTEE = {"all_future": 0, "current_sample": 1, "none": 2}

#: The issue's limits on the paper's stage (|u| <= 6 N in each).
LIMITS = {
    "stroke_72um": {"stroke": 72e-6},
    "du_max_2N": {"du_max": 2.0},
    "all_three": {"stroke": 72e-6, "v_max": 7.5e-3, "du_max": 2.0},
    "u_only": {},
}


@cache
def _design(name: str) -> tuple[ClosedLoop, Constraints, CommandDesign]:
    """The default design of one limit set (2-6 s each), built once per worker."""
    cons = Constraints(u_lim=6.0, **LIMITS[name])
    cl = paper_loop()
    return cl, cons, design_command_governor(cl, cons)


def _excess(cl: ClosedLoop, cons: Constraints, tr: dict, w: np.ndarray) -> np.ndarray:
    """Per sample, the largest excess over any limit relative to that limit (the stroke
    between this sample and the next included; 0 where every limit holds)."""
    plant = augment(cl, cons).plant
    q = trace_quantities(plant, np.asarray(tr["x"])[:, : plant.n], np.asarray(tr["u"]), w)
    lo, hi = cons.u_bounds
    worst = np.maximum((q["u"] - hi) / hi, (lo - q["u"]) / -lo)
    for key, lim in (("stroke_between", cons.stroke), ("v", cons.v_max), ("du", cons.du_max)):
        if lim is not None:
            worst = np.maximum(worst, (np.abs(q[key]) - lim) / lim)
    return np.maximum(worst, 0.0)


@pytest.mark.parametrize("name", ["stroke_72um", "du_max_2N", "all_three"])
def test_impulse_response_keeps_every_limit_at_small_budgets(name):
    # Before the braking fallback: stroke over by 2.1e-2 / 4.1e-2 at 1 / 2 iterations, all
    # three by 3.2e-1 at 1 iteration (docs/beyond.md, "After the disturbance").
    cl, cons, design = _design(name)
    w = np.zeros(600)
    w[0] = 100.0
    for budget in (1, 2, 3, 5, 10):
        tr = simulate_rust(cl, design, w, max_iter=budget)
        g = np.asarray(tr["guarantee"])
        assert np.max(_excess(cl, cons, tr, w)) <= TOL, (name, budget)
        # Limits the physics allows are kept, and said to be: no "none".
        assert not np.any(g == GUARANTEE["none"]), (name, budget)
        if budget == 1:
            # The fallback is what kept them: uncertified samples after the impulse.
            assert np.sum(g[1:] == GUARANTEE["current_sample"]) >= 2


def _reported(g: np.ndarray, over: np.ndarray) -> bool:
    """Every sample over a limit is reported as "none" there or, when only the path to the
    next sample is (the stroke between the samples, whose end is the next sample's position,
    not a row of this sample), at the next sample."""
    nxt = np.append(g[1:], GUARANTEE["none"])
    return bool(np.all((g[over] == GUARANTEE["none"]) | (nxt[over] == GUARANTEE["none"])))


def _random_impulses(rng: np.random.Generator, samples: int, size: float, gap: int) -> np.ndarray:
    """Impulses of random sign and size in [size/4, size] [N] at random samples, at least
    ``gap`` samples apart (the stage nearly at rest before each)."""
    w = np.zeros(samples)
    k = int(rng.integers(0, gap // 2))
    while k < samples - gap // 2:
        w[k] = rng.choice([-1.0, 1.0]) * rng.uniform(0.25 * size, size)
        k += gap + int(rng.integers(0, gap))
    return w


def _least_excursion(cl: ClosedLoop, cons: Constraints, y: float, v: float, u_prev: float) -> float:
    """The least largest ``|y|`` [m] a rigid stage at ``(y, v)`` reaches before it stops: the
    controller output ramped (at ``du_max``) to the limit opposing the motion and held (an
    independent twin of the physics, on the exact parabola)."""
    m, ts = cl.plant.mass, cl.plant.ts
    du = np.inf if cons.du_max is None else cons.du_max
    lo, hi = cons.u_bounds
    peak, u = abs(y), u_prev
    s0 = np.sign(v)
    while s0 != 0 and np.sign(v) == s0:
        u = float(np.clip(hi if v < 0 else lo, u - du, u + du))
        a = u / m
        tv = -v / a if a != 0 else -1.0
        if 0.0 < tv < ts:
            peak = max(peak, abs(y + v * tv + 0.5 * a * tv * tv))
        y, v = y + v * ts + 0.5 * a * ts * ts, v + a * ts
        peak = max(peak, abs(y))
    return peak


@pytest.mark.parametrize("name", ["u_only", "stroke_72um", "all_three"])
def test_random_impulses_at_one_iteration_keep_every_limit_physics_allows(name):
    # Impulses of 25-100 N at random samples, one iteration per sample. After each one the
    # stage can keep the limits or not (physics: the state it is in when the impulse hits, an
    # independent braking simulation decides); where it can, every limit holds until the next
    # impulse, and every sample over a limit is reported as "none".
    cl, cons, design = _design(name)
    rng = np.random.default_rng(7)
    keepable = 0
    for _ in range(4):
        w = _random_impulses(rng, 1500, 100.0, 150)
        tr = simulate_rust(cl, design, w, max_iter=1)
        g = np.asarray(tr["guarantee"])
        x, u = np.asarray(tr["x"]), np.asarray(tr["u"])
        over = (_excess(cl, cons, tr, w) > TOL) & (w == 0.0)
        assert _reported(g, over)
        hits = np.flatnonzero(w)
        for k0, k1 in zip(hits, [*hits[1:], len(w)], strict=True):
            y, v = x[k0 + 1, 0], x[k0 + 1, 1]
            least = _least_excursion(cl, cons, y, v, u[k0])
            ok = (cons.stroke is None or least < cons.stroke - 1e-7) and (
                cons.v_max is None or abs(v) < cons.v_max
            )
            if ok:
                keepable += 1
                assert not np.any(over[k0 + 1 : k1]), (k0, w[k0])
                assert not np.any(g[k0 + 1 : k1] == GUARANTEE["none"]), (k0, w[k0])
    assert keepable >= 10


@pytest.mark.parametrize("name", ["stroke_72um", "all_three"])
def test_impossible_disturbances_are_reported_where_a_limit_breaks(name):
    # 130-160 N: the stage needs about 85-130 um to stop at 6 N, more than the 72 um stroke.
    # The governor brakes (the least excursion) and says "none" at every sample over a limit.
    cl, cons, design = _design(name)
    rng = np.random.default_rng(5)
    broken = 0
    for _ in range(3):
        w = np.zeros(400)
        w[int(rng.integers(0, 50))] = rng.choice([-1.0, 1.0]) * rng.uniform(130.0, 160.0)
        tr = simulate_rust(cl, design, w, max_iter=1)
        g = np.asarray(tr["guarantee"])
        over = _excess(cl, cons, tr, w) > TOL
        # The interval of the impulse itself is the disturbance's, not the governor's.
        over &= w == 0.0
        broken += int(np.sum(over))
        assert _reported(g, over)
        # Braking: the excursion is the least the limits allow from the state the governor
        # first sees (an independent braking simulation; 0.1 um: the last braking sample
        # stops the stage at the sample, a ts^2 / 8 = 0.05 um past a full brake's peak), and
        # the stage comes back within the stroke.
        k0 = int(np.flatnonzero(w)[0])
        x, u = np.asarray(tr["x"]), np.asarray(tr["u"])
        least = _least_excursion(cl, cons, x[k0 + 1, 0], x[k0 + 1, 1], u[k0])
        assert least > cons.stroke
        assert np.max(np.abs(x[:, 0])) <= least + 1e-7
        assert np.max(np.abs(x[-100:, 0])) < cons.stroke
    assert broken > 0


@pytest.mark.parametrize(
    ("name", "impulse"), [("stroke_72um", 107.0), ("stroke_72um", 108.0), ("all_three", 100.0)]
)
def test_numpy_twin_chooses_the_same_output(name, impulse):
    # The core's choice of the applied output (governor.rs `choose`) against the twin's
    # (tests/reference_command.py `_certified_u0`), from the same state and solver answer, at
    # every sample of a one-iteration impulse response. 107 N on the stroke stage (within the
    # 72 um, no sample "none"; 17 braking samples with the lean 13-variable design, none at
    # 104 N, which braked with the 21-variable one): since the warm start is the shifted plan
    # projected onto the blocks, the one-iteration iterate after 100 N never needs braking there.
    # 108 N (least excursion ~73.3 um, past the stroke): the stage comes to rest past the
    # stroke, where its motion is a rounding from 0 of either sign; both sides must read that
    # as at rest (let back in), not as moving out (braked in place).
    cl, cons, design = _design(name)
    acl = augment(cl, cons)
    gov = core_governor(design, max_iter=1)
    twin = NumpyCommandGovernor(design)
    x = np.zeros(acl.n)
    braked = 0
    for k in range(120):
        dec = gov.step(x, 0.0)
        z = np.asarray(gov.plan())
        u_twin = twin._certified_u0(x, 0.0, z)
        u = float(acl.l @ x + acl.d * dec.r)
        if dec.guarantee != "all_future":
            assert twin.guarantee == dec.guarantee, k
            assert u_twin == pytest.approx(u, rel=1e-9, abs=1e-12), k
            lo, hi, _ = twin._interval(x, 0.0)
            braked += int(abs(u - np.clip(z[0], lo, hi)) > 1e-9)
        x = acl.a @ x + acl.b * dec.r + acl.bw * (impulse if k == 0 else 0.0)
    assert braked > 0
