"""The planned command governor beside the paper's Proposed 2, the classic scalar governor
and the single-constant command governor, on the defaults and other stages, impulses, limits.

Measured (this test's cases, settling [ms] and ratio to the time-optimal bound; planned CG
with 60 Newton iterations per sample and at the real-time budget (RT_MAX_ITER = 5), the
default design (refgov.command.RT_DESIGN, sized by design_size: 13 variables for these rigid
bodies); ``python scripts/command_ratios.py`` prints the planned CG's columns):

    case           bound  planned CG    planned, 5 it  Proposed 2     SRG            const. CG
    default        39.08  39.24 (1.004) 39.19 (1.003)  93.79 (2.400)  93.79 (2.400) 172.2 (4.41)
    impulse 50 N   19.15  19.38 (1.012) 19.24 (1.005)  28.27 (1.477)  28.27 (1.477) 160.1 (8.36)
    impulse 150 N  59.13  59.31 (1.003) 59.23 (1.002) 147.92 (2.501) 147.92 (2.501) 158.4 (2.68)
    u_lim 4 N      58.51  58.83 (1.005) 58.68 (1.003) 147.54 (2.521) 147.54 (2.521) 153.7 (2.63)
    M 28 kg        38.00  38.29 (1.008) 38.21 (1.006)  92.92 (2.446)  92.92 (2.446) 156.2 (4.11)
    PID 20 Hz      39.08  39.24 (1.004) 39.19 (1.003)  53.12 (1.359)  53.12 (1.359)  99.1 (2.54)

Both budgets are asserted within the issue's 1.05x of the bound (issue 11: the real-time
setting on every parameter set of this test).
"""

from __future__ import annotations

import pytest

from refgov.command import compare_methods
from refgov.models import paper_loop

CASES = {
    "default": ({}, {}),
    "impulse_50N": ({}, {"impulse": 50.0}),
    "impulse_150N": ({}, {"impulse": 150.0}),
    "u_lim_4N": ({}, {"u_lim": 4.0}),
    "mass_28kg": ({"mass": 28.0}, {}),
    "pid_20Hz": ({"pole_hz": 20.0}, {}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_planned_governor_is_near_the_bound_and_beats_the_scalar_governors(case):
    loop_kw, kw = CASES[case]
    res = compare_methods(paper_loop(**loop_kw), **kw)
    bound = res["time_optimal_s"]
    m = res["methods"]
    u_lim = kw.get("u_lim", 6.0)
    for key, met in m.items():
        assert met["max_abs_u"] <= u_lim * (1 + 1e-9), key
        assert met["settling_s"] is not None, key
        assert met["settling_s"] >= bound - 1e-6, key  # nobody beats the bound
    # The converged plan (60 iterations) and the real-time budget (RT_MAX_ITER) land within
    # the 1.05x of the bound.
    for key in ("command", "command_rt"):
        planned = m[key]["settling_s"]
        assert m[key]["ratio_to_bound"] <= 1.05, key
        assert planned < m["proposed2"]["settling_s"]
        assert planned < m["proposed2_srg"]["settling_s"]
        assert planned < m["command_constant"]["settling_s"]
    assert m["command"]["settling_s"] <= m["command_rt"]["settling_s"] + 2e-4
