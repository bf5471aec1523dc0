"""The default design is the design for the real-time solve (refgov.command.RT_DESIGN;
docs/beyond.md section 8, "The design for the real-time solve", and "The leaner real-time
design (issue 11, eighth pass)"): with the size the plant calls for (refgov.command.design_size:
13 variables and 82 band rows for a rigid body) it settles at the real-time budget within the
issue's 1.05x of the bound (measured at 5 iterations: paper 1.0029, 150 N 1.0016, rate
2 N/sample 1.0256),
keeping every limit and certifying every sample after the braking's first ones; the design
before stays reachable by explicit arguments."""

from __future__ import annotations

import numpy as np
import pytest

from refgov import command as cg
from refgov.constraints import Constraints
from refgov.metrics import evaluate
from refgov.models import Controller, Plant, build_closed_loop, paper_loop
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
    # Every later sample applies a certified plan; in the rate case the first 5 samples of the
    # braking apply the shifted plan (feasible by construction; 2 with the 21-variable design).
    guarantee = np.asarray(tr["guarantee"])
    assert np.sum(guarantee[1:] != 0) <= 5 and np.all(guarantee[6:] == 0)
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
    # The default: the lean size of a rigid body, 13 variables and 41 band rows' pairs (1 ms
    # apart for 16 ms, then 2 ms, then 4 ms; the last horizon sample's).
    assert new.nz == 13 and new.info["rows"] == 2 * 41 + 2 * 13
    assert np.array_equal(
        np.unique(new.step_of[new.step_of >= 0]) - 1,
        np.r_[0:16, 16:48:2, 48:80:4, 79],
    )
    assert old.info["rows"] == 232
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
    same = cg.design_command_governor(cl, 6.0, certify=False, band_spacing_s=1e-3, **cg.LEAN_SIZE)
    for k in KEYS:
        np.testing.assert_array_equal(getattr(base, k), getattr(same, k))
    small = cg.design_command_governor(
        cl, 6.0, certify=False, block_ones=2, block_group=2, band_spacing_s=2e-3, band_doubling=0
    )
    assert small.nz == 11 and small.info["band_stride"] == 2
    # band rows every 2 ms and at the last horizon sample (41), the |u| bounds of 11 variables
    assert small.info["rows"] == 2 * 41 + 2 * 11
    with pytest.raises(ValueError, match="band_spacing_s"):
        cg.design_command_governor(cl, 6.0, certify=False, band_spacing_s=0.0)
    with pytest.raises(ValueError, match="band_doubling"):
        cg.design_command_governor(cl, 6.0, certify=False, band_doubling=-1)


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


def _resonance_loop():
    # tests/test_study.py's stage: a collocated 150 Hz mode (damping 0.05) on the 14 kg body.
    m, ts, wr, zr = 14.0, 1e-3, 2 * np.pi * 150.0, 0.05
    num = np.polyadd([1.0, 2 * zr * wr, wr**2], [0.3 * m, 0.0, 0.0])
    den = np.polymul([m, 0.0, 0.0], [1.0, 2 * zr * wr, wr**2])
    return build_closed_loop(Plant.from_transfer_function(num, den, ts), Controller.pid(m, 10, ts))


def test_the_design_size_follows_the_plant():
    """The design rule (docs/beyond.md, "The leaner real-time design (issue 11, eighth pass)"):
    a rigid body gets the lean size at any sample period and mass, a plant with a lightly
    damped mode the full one (8 one-sample moves, groups of 4, band rows 1 ms apart), unless
    the caller gives them."""
    for cl in (paper_loop(), paper_loop(mass=3.0), paper_loop(ts=1e-4)):
        assert cg.lightly_damped_modes(cl.plant) == []
        assert cg.design_size(cl) == cg.LEAN_SIZE
        d = cg.design_command_governor(cl, 6.0, certify=False)
        assert {k: d.info[k] for k in cg.LEAN_SIZE} == cg.LEAN_SIZE and d.nz == 13
    res = _resonance_loop()
    ((f, zeta),) = cg.lightly_damped_modes(res.plant)
    assert f == pytest.approx(150.0, rel=1e-9) and zeta == pytest.approx(0.05, rel=1e-9)
    assert cg.lightly_damped_modes(res.plant, damping=0.04) == []
    assert cg.design_size(res) == cg.RESONANT_SIZE
    d = cg.design_command_governor(res, 6.0, certify=False)
    assert d.nz == 21 and d.blocks[:9] == (1,) * 8 + (2,) and d.info["rows"] == 202
    # Given explicitly, the caller's size wins (the design before, bit for bit).
    cl = paper_loop()
    full = cg.design_command_governor(cl, 6.0, certify=False, **cg.RESONANT_SIZE)
    assert full.nz == 21 and full.info["rows"] == 202


def test_the_work_budget_bounds_the_charged_work_and_changes_nothing_unreached():
    # docs/beyond.md, "The work budget (issue 11, ninth pass)": a budget the solves never
    # reach gives the run without one, bit for bit; a small one stops solves (their charged
    # work never passes it) and the governor still keeps |u| <= u_lim at every sample.
    cl = paper_loop()
    design = cg.design_command_governor(cl, 6.0)
    w = np.zeros(120)
    w[0] = 100.0
    free = cg.simulate_rust(cl, design, w, max_iter=cg.RT_MAX_ITER)
    huge = cg.simulate_rust(cl, design, w, max_iter=cg.RT_MAX_ITER, work_budget=2**32 - 2)
    for key in ("r", "u", "iterations", "status"):
        assert np.array_equal(np.asarray(free[key]), np.asarray(huge[key])), key
    budget = 30_000
    small = cg.simulate_rust(cl, design, w, max_iter=cg.RT_MAX_ITER, work_budget=budget)
    assert np.max(np.abs(np.asarray(small["u"]))) <= 6.0 * (1 + 1e-9)
    assert np.sum(np.asarray(small["status"]) == 1) > np.sum(np.asarray(free["status"]) == 1)
    gov = cg.core_governor(design, max_iter=cg.RT_MAX_ITER, work_budget=budget)
    x = np.zeros(gov.n)
    charged = []
    for k in range(60):
        d = gov.step(x, 0.0 if k else 1e-4)
        charged.append(sum(gov.work_charged()))
        x = x + 1e-6 * np.sin(k + np.arange(gov.n))
        assert np.isfinite(d.r)
    assert 0 < max(charged) <= budget
