"""The planned command governor (refgov.command + refgov._core.CommandGovernor)."""

from __future__ import annotations

import numpy as np
import pytest
from reference_command import NumpyCommandGovernor, simulate_numpy

from refgov import _core
from refgov.admissible import admissible_set
from refgov.command import (
    core_governor,
    design_command_governor,
    run_command_governor,
    simulate_rust,
)
from refgov.models import paper_loop
from refgov.optimal import time_optimal_settling

U_LIM = 6.0
LIMIT = U_LIM * (1.0 + 1e-9)


@pytest.fixture(scope="module")
def loop():
    return paper_loop()


@pytest.fixture(scope="module")
def aset(loop):
    return admissible_set(loop, U_LIM)[1]


@pytest.fixture(scope="module")
def design(loop, aset):
    return design_command_governor(loop, U_LIM, admissible=aset)


@pytest.fixture(scope="module")
def bound(loop):
    p = loop.plant
    return time_optimal_settling(p.ap, p.bp, p.cp, 100.0, U_LIM, ts=p.ts)


def _impulse(n: int = 300, size: float = 100.0) -> np.ndarray:
    w = np.zeros(n)
    w[0] = size
    return w


def test_defaults_meet_the_target(loop, bound):
    m = run_command_governor(loop, U_LIM, 100.0, samples=400)
    tr = m["trace"]
    assert m["settling_s"] is not None
    assert m["settling_s"] <= 1.2 * bound
    assert m["max_abs_u"] <= LIMIT
    # No clipping in the loop: the applied input is the controller output u = L x + D r.
    u_model = tr["x"] @ loop.l + loop.d * tr["r"]
    assert np.max(np.abs(tr["u"] - u_model)) <= 1e-9 * U_LIM
    # The stage is back at rest and the reference returns to r* = 0.
    assert abs(tr["y"][-1]) < 1e-7
    assert abs(tr["r"][-1]) < 1e-6


def test_settles_much_faster_than_the_paper_bar(loop):
    # FACTS.md: the paper's governor settles in about 90 ms; the plan gets near the bound.
    m = run_command_governor(loop, U_LIM, 100.0, samples=400)
    assert m["settling_s"] < 0.050


def test_the_current_sample_limit_holds_when_the_budget_runs_out(loop, design):
    gov = core_governor(design, max_iter=1, line_search=1)
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = rng.normal(size=loop.n) * np.array([1e-4, 1e-2, 1e-6, 1e-7])
        dec = gov.step(x, float(rng.normal() * 1e-5))
        assert dec.status in ("budget", "converged", "stalled")
        u = float(loop.l @ x + loop.d * dec.r)
        assert abs(u) <= LIMIT
    # A closed loop on a one-iteration budget still keeps every sample within the limit.
    tr = simulate_rust(loop, design, _impulse(), max_iter=1)
    assert np.max(np.abs(tr["u"])) <= LIMIT


def test_invalid_input_holds_a_finite_reference(loop, design):
    gov = core_governor(design)
    ok = gov.step(np.zeros(loop.n), 0.0)
    assert ok.status == "converged"
    bad = gov.step(np.array([np.nan, 0.0, 0.0, 0.0]), 0.0)
    assert bad.status == "invalid_input"
    assert np.isfinite(bad.r)
    with pytest.raises(ValueError, match="x"):
        gov.step(np.zeros(loop.n + 1), 0.0)


def test_rust_and_numpy_solve_the_same_problem(loop, design):
    # The twin is the penalty algorithm (every row a penalty): the core runs the same one here,
    # whichever solver the design is made for (refgov.command.SOLVER).
    w = _impulse(120)
    tr = simulate_rust(loop, design, w, solver="penalty")
    for k in (1, 5, 20, 35):
        x = tr["x"][k]
        # Both cold (plan 0, deadline 0): the same problem, solved by the two codes.
        rs, ref = core_governor(design, solver="penalty"), NumpyCommandGovernor(design)
        dec = rs.step(x, 0.0)
        ref.step(x, 0.0)
        f = design.fx @ x
        b = design.b0 - design.bx @ x
        # ref.w holds the weights both used (deadline 0).
        phi_rs, phi_np = ref._phi(np.asarray(rs.plan()), f, b), ref._phi(ref.plan, f, b)
        assert phi_rs == pytest.approx(phi_np, rel=1e-6, abs=1e-6)
        assert dec.iterations >= 1
    # Closed loop: the plans may differ where the optimum is flat (bang-bang ties), by far
    # less than the band.
    np_run = simulate_numpy(loop, NumpyCommandGovernor(design), w)
    assert np.max(np.abs(np_run["y"] - tr["y"])) < 1e-7


def test_design_and_binding_reject_bad_arguments(loop, design):
    with pytest.raises(ValueError, match="u_lim"):
        design_command_governor(loop, 0.0)
    with pytest.raises(ValueError, match="blocks"):
        design_command_governor(loop, U_LIM, blocks=(0,))
    with pytest.raises(ValueError, match="terminal"):
        design_command_governor(loop, U_LIM, terminal="bogus")
    with pytest.raises(ValueError, match="deadline_tol"):
        design_command_governor(loop, U_LIM, deadline_tol=float("nan"))
    kw = design.core_kwargs()
    with pytest.raises(ValueError, match="h"):
        _core.CommandGovernor(**{**kw, "h": np.ones((3, 3))})
    with pytest.raises(ValueError, match="max_iter"):
        _core.CommandGovernor(**kw, max_iter=0)
    with pytest.raises(ValueError, match="h"):
        _core.CommandGovernor(**{**kw, "h": -np.eye(design.nz)})


def test_constant_terminal_variant_still_keeps_the_limit(loop):
    d = design_command_governor(loop, U_LIM, terminal="constant", deadline=False)
    tr = simulate_rust(loop, d, _impulse())
    assert np.max(np.abs(tr["u"])) <= LIMIT
    assert abs(tr["y"][-1]) < 2e-6


@pytest.mark.parametrize("mass,gain", [(15.4, 1.0), (14.0, 0.9), (12.6, 1.0)])
def test_model_mismatch_degrades_gracefully(loop, aset, design, mass, gain):
    # Governor designed for the nominal 14 kg; the simulated stage has another mass or force
    # constant. Measured: 46.1 / 51.3 / 40.2 ms (Proposed 2 on the same stages: 99 / 116 / 96).
    from refgov.design import build_governor
    from refgov.metrics import evaluate
    from refgov.models import rigid_body

    p = rigid_body(mass, 1e-3)
    k = loop.controller
    blocks = dict(ap=p.ap, bp=p.bp * gain, cp=p.cp, ac=k.ac, bc=k.bc, cc=k.cc, dc=k.dc)
    w = _impulse(600)
    tr = _core.simulate_command(**blocks, w=w, governor=core_governor(design), bw=p.bp)
    assert np.max(np.abs(tr["u"])) <= LIMIT
    mine = evaluate(p, {"x": tr["x"], "u": np.asarray(tr["u"]) * gain}, w).settling_s
    p2 = _core.simulate(**blocks, w=w, governor=build_governor(loop, aset), bw=p.bp)
    theirs = evaluate(p, {"x": p2["x"], "u": np.asarray(p2["u"]) * gain}, w).settling_s
    assert mine is not None and theirs is not None
    assert mine < 0.06
    assert mine < 0.6 * theirs
