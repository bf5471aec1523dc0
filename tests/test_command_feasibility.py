"""Recursive feasibility of the command governor (docs/beyond.md, "Guarantee for every future
sample"): from any state with a certified plan, a one-iteration budget keeps every limit at
every later sample, because the shifted previous plan is certified whenever the solver's is not.

10^4 random initial states in the feasible set (states near the governed impulse response,
perturbed, kept when a 60-iteration first step certifies a plan), one Newton iteration per
sample after that, kappa + 200 samples each, every constrained output checked at every sample
(the stroke's intersample rows included), all in the Rust batch ``simulate_command_batch``.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_command import check_plan

from refgov import _core
from refgov.command import core_governor, design_command_governor, simulate_rust
from refgov.constraints import Constraints, augment, outputs
from refgov.models import paper_loop

RUNS = 10_000
TOL = 1e-9  # the project's "over the limit": above limit (1 + 1e-9)


def _random_feasible_states(
    cl, design, runs: int, seed: int, solver: str = "penalty"
) -> tuple[np.ndarray, int]:
    """States around the governed impulse response, perturbed by 30 % of each component's
    spread, kept when a first step (of ``solver``, at the test's budget) certifies a plan;
    returns them and the number of candidates drawn."""
    w = np.zeros(300)
    w[0] = 100.0
    tr = simulate_rust(cl, design, w)
    xs = np.asarray(tr["x"])[1:120]
    spread = xs.std(axis=0)
    rng = np.random.default_rng(seed)
    gov = core_governor(design, max_iter=1, solver=solver)
    blocks = augment(cl, design.constraints).sim_blocks()
    blocks.pop("bw", None)
    kept: list[np.ndarray] = []
    drawn = 0
    while sum(len(k) for k in kept) < runs:
        cand = xs[rng.integers(0, len(xs), runs)] + 0.3 * spread * rng.normal(size=(runs, cl.n))
        drawn += runs
        first = _core.simulate_command_batch(**blocks, governor=gov, x0=cand, steps=1)
        kept.append(cand[first["guarantee"][:, 0] == 0])
    return np.vstack(kept)[:runs], drawn


def _worst_excess(o, x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Per constrained output, the largest excess over its limit relative to the limit."""
    z = np.einsum("ksn,pn->ksp", x, o.cz) + r[:, :, None] * o.dz
    scale = np.maximum(np.abs(o.lo), np.abs(o.hi))
    return np.max(np.maximum(z - o.hi, o.lo - z) / scale, axis=(0, 1))


# The 10^4 paper states are drawn once per item with the same seed and checked as two halves,
# one per test item, so that both pytest-xdist workers share them.
# The default design's solver (CommandSolver::Bounds) on the paper's states; the penalty solver
# on the rate-limited case too: the argument does not depend on the solver.
@pytest.mark.parametrize(
    "cons,runs,half,solver",
    [
        (Constraints(), RUNS, 0, "bounds"),
        (Constraints(), RUNS, 1, "bounds"),
        (Constraints(du_max=2.0), 1_000, None, "penalty"),
        (Constraints(du_max=2.0), 1_000, None, "bounds"),
    ],
    ids=["paper_u_first_half", "paper_u_second_half", "u_and_du", "u_and_du_bounds_solver"],
)
def test_one_iteration_budget_never_violates_from_feasible_states(cons, runs, half, solver):
    cl = augment(paper_loop(), cons)
    design = design_command_governor(cl, cons)
    o = outputs(cl, cons)
    steps = design.info["terminal_kappa"] + 200
    x0, drawn = _random_feasible_states(cl, design, runs, seed=11, solver=solver)
    assert len(x0) == runs
    # Most perturbed states are feasible; the set found is not a sliver of the candidates.
    assert runs / drawn > 0.2
    gov = core_governor(design, max_iter=1, solver=solver)
    blocks = cl.sim_blocks()
    blocks.pop("bw", None)
    worst = np.full(o.p, -np.inf)
    checked = x0 if half is None else np.array_split(x0, 2)[half]
    for part in np.array_split(checked, 4):
        out = _core.simulate_command_batch(**blocks, governor=gov, x0=part, steps=steps)
        x, r, g = np.asarray(out["x"]), np.asarray(out["r"]), np.asarray(out["guarantee"])
        # Every sample follows a certified plan (the solver's or the shifted one).
        assert np.all(g == 0)
        worst = np.maximum(worst, _worst_excess(o, x, r))
    assert np.all(worst <= TOL), dict(zip(o.names, worst, strict=True))


def test_certified_plan_passes_the_numpy_check_and_the_shift_stays_certified():
    cl = paper_loop()
    design = design_command_governor(cl, 6.0)
    w = np.zeros(80)
    w[0] = 100.0
    tr = simulate_rust(cl, design, w)
    gov = core_governor(design)
    for k in range(40):
        x = np.asarray(tr["x"][k])
        gov.step(x, 0.0)
        held = gov.certified_plan()
        if held is None:
            continue
        u_shifted, r_c = held
        # The held plan is for the next state; on the model that is A x + B r.
        x_next = np.asarray(tr["x"][k + 1]) if k else cl.a @ x + cl.b * tr["r"][k]
        if k == 0:
            continue  # the impulse hits after sample 0: its shifted plan is void
        res = check_plan(design, x_next, u_shifted, r_c=r_c)
        assert np.max(res["excess"]) <= 1e-10
        assert res["lo"] - 1e-12 <= r_c <= res["hi"] + 1e-12


def test_no_certified_plan_after_the_impulse_is_reported_not_hidden():
    # The two samples after the impulse: the 60-iteration plan is not yet certified; the
    # governor says "current_sample" and keeps |u| <= 6 N there, then certifies.
    cl = paper_loop()
    design = design_command_governor(cl, 6.0)
    w = np.zeros(100)
    w[0] = 100.0
    tr = simulate_rust(cl, design, w)
    g = np.asarray(tr["guarantee"])
    assert set(np.unique(g)) <= {0, 1}
    assert np.all(np.abs(tr["u"]) <= 6.0 * (1 + TOL))
    first_cert = int(np.argmax(g[1:] == 0)) + 1
    assert first_cert <= 5
    assert np.all(g[first_cert:] == 0)
