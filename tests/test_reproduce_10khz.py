"""`refgov reproduce --ts 1e-4 --impulse-width 1e-3`: the paper's stage at a 10 kHz loop, the
same 100 N x 1 ms disturbance as 10 samples, every method (issue 11). The duration is cut to
0.3 s (every figure asserted here is settled by then: the bound 36.9 ms, the command governors
about 37.5 ms, the PID about 176 ms); the full 3 s run is in docs/beyond.md section 7."""

from __future__ import annotations

import numpy as np
import pytest

from refgov import command as cg
from refgov.metrics import evaluate
from refgov.models import paper_loop


def test_reproduce_at_10_khz_runs_every_method(reproduce, reproduce_methods, capsys) -> None:
    run = reproduce("--ts", "1e-4", "--impulse-width", "1e-3", "--duration", "0.3", traces=True)
    assert run.rc == 0
    doc = run.doc
    assert doc["parameters"]["ts"] == 1e-4 and doc["parameters"]["impulse_width"] == 1e-3
    # FACTS.md: at 0.1 ms with the same 100 N x 1 ms, |u| <= 6 N: between 36.9 and 37.0 ms.
    assert 0.0369 <= doc["time_optimal_s"] <= 0.0370
    assert set(doc["methods"]) == reproduce_methods
    tr = run.traces
    w = tr["w"]
    assert w.shape == (3000,) and np.all(w[:10] == 100.0) and np.all(w[10:] == 0.0)
    m = doc["methods"]
    # The governed methods never exceed the limit (no clipping in their loops).
    for key in ("proposed2", "command", "command_rt", "command_constant"):
        assert m[key]["samples_over_u_lim"] == 0, key
        assert np.max(np.abs(tr[f"{key}_u"])) <= 6.0 * (1 + 1e-9)
    # The PID alone settles as at 1 ms (FACTS: 176.8 ms there; 176.0 ms at 0.1 ms).
    assert 0.170 <= m["conventional1"]["settling_s"] <= 0.180
    # The command governors (the time-based design: 80 ms in 13 variables) settle within the
    # issue's 1.05x of the bound. Measured 1.0010 at both budgets (60 and the real-time
    # setting at 0.1 ms, rt_max_iter(1e-4) = 3 iterations).
    for key in ("command", "command_rt"):
        assert m[key]["ratio_to_bound"] is not None and m[key]["ratio_to_bound"] <= 1.05, key
    # The real-time row runs the budget of the 0.1 ms setting and says so.
    assert m["command_rt"]["max_iterations"] == cg.rt_max_iter(1e-4) == 3
    assert "Planned CG, 3 iterations (RT)" in capsys.readouterr().out


def test_the_real_time_budget_depends_on_the_sample_period() -> None:
    """rt_max_iter: the 1 ms value (RT_MAX_ITER, 5) above 0.5 ms, 3 at 0.5 ms and below (the
    boundary as a computed period too), and a bad period is refused."""
    assert cg.rt_max_iter(1e-3) == cg.RT_MAX_ITER == 5
    assert cg.rt_max_iter(2e-3) == cg.rt_max_iter(0.75e-3) == 5
    assert cg.rt_max_iter(0.5e-3) == cg.rt_max_iter(1 / 2000) == 3
    assert cg.rt_max_iter(0.2e-3) == cg.rt_max_iter(1e-4) == cg.rt_max_iter(5e-5) == 3
    for bad in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="ts"):
            cg.rt_max_iter(bad)


def test_the_time_based_design_is_the_1_ms_design_at_1_ms() -> None:
    """At 1 ms the horizon in time is the 80-sample design, bit for bit (and the design before,
    LEGACY_DESIGN's 64 ms, the 64-sample one the paper's figures pinned)."""
    assert cg.default_blocks(1e-3) == (1,) * 8 + (2,) * 4 + (4,) * 4 + (8,) * 4 + (16,)
    assert cg.default_blocks(1e-3, 64e-3) == (1,) * 8 + (2,) * 4 + (4,) * 4 + (8,) * 4
    cl = paper_loop()
    a = cg.design_command_governor(cl, 6.0, certify=False, time_based=False)
    b = cg.design_command_governor(cl, 6.0, certify=False)
    assert a.blocks == b.blocks
    for key in ("h", "fx", "fr", "a", "b0", "bx", "br", "mu", "step_of", "mu_late"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key


def test_time_based_horizon_at_10_khz_covers_braking_and_settling() -> None:
    """At 0.1 ms the time-based design plans over 80 ms (800 samples in 22 variables, band rows
    1 ms apart) instead of 8 ms: with 60 iterations it settles within 1.05x of the bound (FACTS:
    36.9-37.0 ms), every sample keeps |u| <= 6 N, and from the second sample after the
    disturbance's 10 samples every plan applied is certified for all future samples."""
    blocks = cg.default_blocks(1e-4)
    assert blocks == (1,) * 8 + (20,) * 4 + (40,) * 4 + (80,) * 4 + (160, 72)
    cl = paper_loop(ts=1e-4)
    design = cg.design_command_governor(cl, 6.0)
    assert design.info["time_based"] and sum(design.blocks) == 800
    assert design.info["band_stride"] == 10 and design.info["tail"] == 3000
    w = np.zeros(3000)
    w[:10] = 100.0
    tr = cg.simulate_rust(cl, design, w, max_iter=60)
    assert np.max(np.abs(tr["u"])) <= 6.0 * (1 + 1e-9)
    settle = evaluate(cl.plant, tr, w).settling_s
    assert settle is not None and 0.0369 <= settle <= 1.05 * 0.0369
    guarantee = np.asarray(tr["guarantee"])
    assert np.all(guarantee[12:] == 0)  # 0: "all_future"
