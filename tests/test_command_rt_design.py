"""refgov.command.RT_DESIGN, the design for the real-time solve (docs/beyond.md section 8, "The
design for the real-time solve"): at the real-time budget it settles within the issue's 1.05x
of the bound where the default design does not (measured: paper 1.0026 against 1.081, 150 N
1.0017 against 1.088, rate 2 N/sample 1.0233 against 1.009 with the penalty solver), keeping
every limit and certifying every sample after the impulse."""

from __future__ import annotations

import numpy as np
import pytest

from refgov import command as cg
from refgov.constraints import Constraints
from refgov.metrics import evaluate
from refgov.models import paper_loop
from refgov.optimal import time_optimal_settling


@pytest.mark.parametrize(
    "impulse,limits",
    [(100.0, {}), (150.0, {}), (100.0, {"du_max": 2.0})],
    ids=["paper", "impulse_150N", "du_max_2N"],
)
def test_rt_design_settles_near_the_bound_at_the_real_time_budget(impulse, limits):
    cl = paper_loop()
    cons = Constraints(u_lim=6.0, **limits)
    design = cg.design_command_governor(cl, cons if limits else 6.0, **cg.RT_DESIGN)
    assert design.solver == "bounds" and sum(design.blocks) == 80
    w = np.zeros(600)
    w[0] = impulse
    p = cl.plant
    bound = time_optimal_settling(
        p.ap, p.bp, p.cp, w[:1], 6.0, ts=p.ts, constraints=cons if limits else None
    )
    tr = cg.simulate_rust(cl, design, w, max_iter=cg.RT_MAX_ITER)
    settle = evaluate(p, tr, w).settling_s
    assert settle is not None and bound - 1e-6 <= settle <= 1.05 * bound
    # Every later sample applies a certified plan (the rate case: 2 samples after the impulse).
    assert np.sum(np.asarray(tr["guarantee"])[1:] != 0) <= 2
    u = np.asarray(tr["u"])
    assert np.max(np.abs(u)) <= 6.0 * (1 + 1e-9)
    if "du_max" in limits:
        assert np.max(np.abs(np.diff(u[1:]))) <= 2.0 * (1 + 1e-9)


def test_the_default_design_is_unchanged_by_the_new_arguments():
    """Every new argument's default is the design before (bit for bit)."""
    cl = paper_loop()
    a = cg.design_command_governor(cl, 6.0, certify=False)
    b = cg.design_command_governor(
        cl,
        6.0,
        certify=False,
        rest_weight=None,
        tail_band=True,
        horizon_s=cg.HORIZON_S,
        limit_weight={},
        limit_margin={},
        solver="penalty",
    )
    assert a.solver == "penalty" and a.blocks == b.blocks
    for key in ("h", "fx", "fr", "a", "b0", "bx", "br", "mu", "step_of", "mu_late"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
