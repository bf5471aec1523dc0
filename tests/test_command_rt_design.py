"""The default design is the design for the real-time solve (refgov.command.RT_DESIGN;
docs/beyond.md section 8, "The design for the real-time solve"): at the real-time budget it
settles within the issue's 1.05x of the bound (measured: paper 1.0026, 150 N 1.0017, rate
2 N/sample 1.0233; the design before, refgov.command.LEGACY_DESIGN, 1.081 / 1.088 / 1.009),
keeping every limit and certifying every sample after the impulse; the design before stays
reachable by explicit arguments."""

from __future__ import annotations

import numpy as np
import pytest

from refgov import command as cg
from refgov.constraints import Constraints
from refgov.metrics import evaluate
from refgov.models import paper_loop
from refgov.optimal import time_optimal_settling

KEYS = ("h", "fx", "fr", "a", "b0", "bx", "br", "mu", "step_of", "mu_late")


@pytest.mark.parametrize(
    "impulse,limits",
    [(100.0, {}), (150.0, {}), (100.0, {"du_max": 2.0})],
    ids=["paper", "impulse_150N", "du_max_2N"],
)
def test_the_default_design_settles_near_the_bound_at_the_real_time_budget(impulse, limits):
    cl = paper_loop()
    cons = Constraints(u_lim=6.0, **limits)
    design = cg.design_command_governor(cl, cons if limits else 6.0)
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


def test_rt_design_spells_out_the_default_design():
    """``**RT_DESIGN`` is the default design, bit for bit (the limits too)."""
    cl = paper_loop()
    cons = Constraints(u_lim=6.0, stroke=72e-6, du_max=2.0)
    a = cg.design_command_governor(cl, cons, certify=False)
    b = cg.design_command_governor(cl, cons, certify=False, **cg.RT_DESIGN)
    assert a.solver == b.solver == "bounds" and a.blocks == b.blocks
    for key in KEYS:
        assert np.array_equal(getattr(a, key), getattr(b, key)), key


def test_the_legacy_design_is_the_design_before():
    """``**LEGACY_DESIGN``: 64 ms in 20 variables, the 4 rest rows, the tail's band rows, every
    limit row at box_weight, the penalty solver: 232 rows at 1 ms (40 |u| rows, 4 rest rows,
    188 band rows), as before issue 11's real-time design."""
    cl = paper_loop()
    old = cg.design_command_governor(cl, 6.0, certify=False, **cg.LEGACY_DESIGN)
    new = cg.design_command_governor(cl, 6.0, certify=False)
    assert old.solver == "penalty" and sum(old.blocks) == 64 and old.nz == 20
    assert old.info["rows"] == 232 and new.info["rows"] == 202
    band = old.step_of >= 0
    assert int(band.sum()) == 188 and int(np.max(old.step_of)) > 64  # the tail's band rows
    assert np.all(new.step_of < 81)  # no band rows after the 80-sample horizon
    # The stroke/speed/rate rows: box_weight at full weight (legacy), LIMIT_WEIGHT by default.
    cons = Constraints(u_lim=6.0, du_max=2.0)
    lo = cg.design_command_governor(cl, cons, certify=False, **cg.LEGACY_DESIGN)
    de = cg.design_command_governor(cl, cons, certify=False)
    full = 1e10 * 6.0**2
    assert np.all(lo.mu[lo.step_of < 0][-10:] == full)
    assert np.isclose(np.min(de.mu[de.step_of < 0]), full * cg.LIMIT_WEIGHT["du"])


def test_the_design_size_knobs_shape_the_blocks_and_the_band_rows():
    # docs/beyond.md, "A design for the 20 us budget": the default blocks' shape and the band
    # rows' spacing are design keywords; their defaults are the default design, bit for bit.
    assert cg.default_blocks(1e-3, ones=2, group=2) == (1, 1, 2, 2, 4, 4, 8, 8, 16, 16, 18)
    assert cg.default_blocks(1e-4, ones=2, group=2)[:4] == (1, 1, 20, 20)
    assert sum(cg.default_blocks(1e-4, ones=2, group=2)) == 800
    assert cg.default_blocks(1e-3, ones=4, group=1, first_s=4e-3) == (1, 1, 1, 1, 4, 8, 16, 32, 16)
    with pytest.raises(ValueError, match="ones, group"):
        cg.default_blocks(1e-3, ones=0)
    cl = paper_loop()
    base = cg.design_command_governor(cl, 6.0, certify=False)
    same = cg.design_command_governor(
        cl, 6.0, certify=False, block_ones=8, block_group=4, band_spacing_s=1e-3
    )
    for k in KEYS:
        np.testing.assert_array_equal(getattr(base, k), getattr(same, k))
    small = cg.design_command_governor(
        cl, 6.0, certify=False, block_ones=2, block_group=2, band_spacing_s=2e-3
    )
    assert small.nz == 11 and small.info["band_stride"] == 2
    # band rows every 2 ms and at the last horizon sample (41), the |u| bounds of 11 variables
    assert small.info["rows"] == 2 * 41 + 2 * 11
    with pytest.raises(ValueError, match="band_spacing_s"):
        cg.design_command_governor(cl, 6.0, certify=False, band_spacing_s=0.0)


def test_the_smallest_design_of_the_sweep_settles_at_six_iterations():
    # scripts/command_design_sweep.py: 11 variables and 82 band rows (their stride doubling
    # every 16 rows) settle the paper's case within 1.05x of the bound at 6 iterations
    # (measured 1.0005; every case of scripts/command_ratios.py within 1.042x).
    cl = paper_loop()
    design = cg.design_command_governor(cl, 6.0, block_ones=2, block_group=2, band_doubling=16)
    assert design.nz == 11 and design.info["rows"] == 104
    w = np.zeros(600)
    w[0] = 100.0
    p = cl.plant
    bound = time_optimal_settling(p.ap, p.bp, p.cp, w[:1], 6.0, ts=p.ts)
    tr = cg.simulate_rust(cl, design, w, max_iter=6)
    settle = evaluate(p, tr, w).settling_s
    assert settle is not None and bound - 1e-6 <= settle <= 1.05 * bound
    assert np.max(np.abs(tr["u"])) <= 6.0 * (1 + 1e-9)
    assert np.all(np.asarray(tr["guarantee"])[1:] == 0)
