"""The real-time setting's data-independent work bound (issue 11, eleventh pass): the work
budget per step of :func:`refgov.command.rt_work_budget`, a function of the design only, and
the fixed part's bound (:func:`refgov.work.fixed_bound`) beside the callgrind counts it must
stay above (docs/beyond.md, "A bound that fits 20 us: the real-time work budget")."""

from __future__ import annotations

import numpy as np
import pytest

from refgov import _core, work
from refgov import command as cg
from refgov.constraints import Constraints
from refgov.models import paper_loop

#: Instructions per ns of the heaviest replayed samples on this machine (docs/performance.md,
#: "The eleventh pass"): 8.9 at 1 kHz (sample 30, 111.7 k in 12.5 us), 9.5 at 0.1 ms (sample 4,
#: 87.9 k in 9.2 us). The step bound in us at those rates is an estimate, not the bound: the
#: bound is the instruction count.
IR_PER_NS = {1e-3: 8.9, 1e-4: 9.5}


@pytest.fixture(scope="module")
def paper_design() -> cg.CommandDesign:
    return cg.design_command_governor(paper_loop(), 6.0)


def test_the_default_design_step_bound_at_both_rates(paper_design):
    for design in (paper_design, cg.design_command_governor(paper_loop(ts=1e-4), 6.0)):
        b = cg.rt_step_bound(design)
        assert b["scale"] == 1.0
        # The fixed total, or the fixed part's bound plus the least budget (0.1 ms).
        assert b["step"] <= max(cg.RT_STEP_WORK, b["fixed"] + cg.RT_MIN_BUDGET) + 1
        # The bound is instructions: 180 k at 1 kHz (20.2 us at 8.9 per ns: at the bar, stated
        # so in docs/performance.md), 150 k at 0.1 ms (15.8 us at 9.5).
        assert b["step"] <= {1e-3: 180_000, 1e-4: 150_000}[design.info["ts"]]
        iterations = cg.rt_max_iter(design.info["ts"])
        least = min(cg.RT_MIN_BUDGET, cg.RT_ITER_BUDGET * iterations)
        assert b["budget"] == cg.rt_work_budget(design) >= least
        assert b["budget"] <= cg.RT_ITER_BUDGET * iterations
        assert b["step"] == b["fixed"] + b["budget"]


def test_fewer_iterations_get_a_smaller_budget(paper_design):
    # 3 iterations at 0.1 ms: the per-iteration cap sets the budget (the step bound ~16 us);
    # at 5 iterations (1 ms) the cap is above the budget and changes nothing.
    fast = cg.rt_step_bound(cg.design_command_governor(paper_loop(ts=1e-4), 6.0))
    assert fast["budget"] == cg.RT_ITER_BUDGET * cg.RT_FAST_MAX_ITER
    assert fast["step"] / IR_PER_NS[1e-4] / 1e3 < 16.0
    slow = cg.rt_step_bound(paper_design)
    assert slow["budget"] == cg.RT_STEP_WORK - slow["fixed"] < cg.RT_ITER_BUDGET * cg.RT_MAX_ITER


def test_the_budget_is_a_function_of_the_design_only(paper_design):
    # The same design gives the same budget, and so does its bundle's export dict.
    again = cg.design_command_governor(paper_loop(), 6.0)
    assert cg.rt_work_budget(again) == cg.rt_work_budget(paper_design)
    d = {k: getattr(paper_design, k) for k in ("a", "bx", "br", "l_row", "check", "blocks")}
    assert work.step_bounds(d, 5) == work.step_bounds(paper_design, 5)


def test_a_limit_design_gets_a_scaled_bound(paper_design):
    cons = Constraints(u_lim=6.0, stroke=72e-6, v_max=7.5e-3, du_max=2.0)
    big = cg.design_command_governor(paper_loop(), cons)
    b, ref = cg.rt_step_bound(big), cg.rt_step_bound(paper_design)
    assert b["scale"] > 4.0 and b["budget"] >= int(cg.RT_MIN_BUDGET * b["scale"])
    assert b["budget"] > 3 * ref["budget"] and b["fixed"] > ref["fixed"]


#: The largest work outside the iterations over every driven step, at work budget 0 and at
#: the run's own (``scripts/command_work_budget.py fixed-worst``: the replay, kicks, states
#: far outside, huge and invalid states; main 4596d7c, the bench's exports and
#: ``export_bench_data.py --constraints``), by design: (limits, ts) -> instructions. (Before,
#: the replays alone at budget 0, main 8c75b89: 17,757 / 28,219 / 86,539 / 76,602 / 34,482 /
#: 115,166.)
MEASURED_FIXED = {
    ((), 1e-3): 18_320,
    ((), 1e-4): 37_434,
    ((("stroke", 72e-6),), 1e-3): 74_217,
    ((("v_max", 7.5e-3),), 1e-3): 68_718,
    ((("du_max", 2.0),), 1e-3): 31_990,
    ((("stroke", 72e-6), ("v_max", 7.5e-3), ("du_max", 2.0)), 1e-3): 105_904,
}


@pytest.mark.parametrize("key", list(MEASURED_FIXED), ids=lambda k: f"{len(k[0])}lim-{k[1]:g}")
def test_the_fixed_bound_is_above_the_measured_fixed_part(key):
    limits, ts = key
    cons = Constraints(u_lim=6.0, **dict(limits)) if limits else 6.0
    design = cg.design_command_governor(paper_loop(ts=ts), cons)
    fixed = work.step_bounds(design, cg.RT_MAX_ITER)["fixed"]
    assert fixed >= 1.2 * MEASURED_FIXED[key]


def test_the_bundle_carries_the_real_time_budget():
    from refgov.deploy import design

    made = design(governor="command")
    opts = dict(_core.read_bundle(made.bundle))["options"]
    assert opts["max_iter"] == cg.RT_MAX_ITER
    assert opts["work_budget"] == made.extra["work_budget"] > 0
    assert opts["work_budget"] >= cg.RT_MIN_BUDGET
    # A given iteration count runs without a budget (no tag 54).
    other = design(governor="command", max_iter=7)
    assert "work_budget" not in dict(_core.read_bundle(other.bundle))["options"]


def test_the_real_time_run_keeps_its_limits_under_the_budget(paper_design):
    cl = paper_loop()
    w = np.zeros(120)
    w[0] = 100.0
    tr = cg.simulate_rust(
        cl, paper_design, w, max_iter=cg.RT_MAX_ITER, work_budget=cg.rt_work_budget(paper_design)
    )
    assert np.max(np.abs(np.asarray(tr["u"]))) <= 6.0 * (1 + 1e-9)
