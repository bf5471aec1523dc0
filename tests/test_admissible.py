"""The admissible set: rows, kappa (Gilbert-Tan), pruning, invariance (refgov.admissible)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from refgov import simulate
from refgov.admissible import (
    KappaNotConverged,
    constraint_rows,
    determine_kappa,
    interval,
    kappa_at_state,
    paper_initial_state,
    prune,
)
from refgov.design import build_governor
from refgov.models import Controller, ParameterError, Plant, build_closed_loop, paper_loop

U_LIM = 6.0


@pytest.fixture(scope="module")
def loop():
    return paper_loop(14.0, 10.0, 1e-3)


@pytest.fixture(scope="module")
def raw(loop):
    return determine_kappa(loop, U_LIM)


@pytest.fixture(scope="module")
def pruned(raw):
    return prune(raw)


def test_rows_follow_eq_18_and_the_contract_order(loop) -> None:
    h, g, m = constraint_rows(loop, 6, U_LIM)
    assert h.shape == (14, loop.n) and g.shape == (14,) and m.shape == (14,)
    for i in range(7):
        la = loop.l @ np.linalg.matrix_power(loop.a, i)
        s = loop.l @ sum(
            (np.linalg.matrix_power(loop.a, j) @ loop.b for j in range(i)), np.zeros(loop.n)
        )
        # Row i*q + l: l = 0 is +u <= u_lim, l = 1 is -u <= u_lim.
        np.testing.assert_allclose(h[2 * i], la, rtol=1e-10)
        np.testing.assert_allclose(h[2 * i + 1], -la, rtol=1e-10)
        assert g[2 * i] == pytest.approx(s + loop.d, rel=1e-10)
        assert g[2 * i + 1] == pytest.approx(-(s + loop.d), rel=1e-10)
    np.testing.assert_array_equal(m, U_LIM)


def test_kappa_matches_facts_and_no_steady_state_row(raw) -> None:
    # FACTS.md: about 75 on the deviation system.
    assert abs(raw.kappa - 75) <= 3
    assert raw.rows == raw.raw_count == 2 * (raw.kappa + 1)
    # Type-2 loop: constant r gives zero steady-state controller output, so no epsilon row.
    assert raw.info["steady_state_rows"] == 0
    assert abs(raw.info["z_ss_per_unit_r"][0]) < 1e-9 * abs(raw.g[0])
    np.testing.assert_array_equal(raw.index, np.arange(raw.rows))


def test_kappa_cap_raises(loop) -> None:
    with pytest.raises(KappaNotConverged, match="kappa_max=10"):
        determine_kappa(loop, U_LIM, kappa_max=10)


def test_bad_limit_raises(loop) -> None:
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ParameterError) as err:
            determine_kappa(loop, bad)
        assert err.value.param == "u_lim"


def test_epsilon_steady_state_row_for_a_type_1_loop() -> None:
    # First-order plant 1/(s + 1) with a PI controller: steady-state u = r, so the set is
    # finitely determined only with the tightened row |r| <= (1 - eps) u_lim.
    ts = 1e-2
    plant = Plant.from_transfer_function([1.0], [1.0, 1.0], ts)
    cl = build_closed_loop(plant, Controller.tustin([2.0, 4.0], [1.0, 0.0], ts))
    aset = determine_kappa(cl, 1.0, epsilon=1e-2)
    assert aset.info["steady_state_rows"] == 2
    ss = aset.index < 0
    assert ss.sum() == 2 and np.all(ss[-2:])
    np.testing.assert_allclose(np.abs(aset.g[ss]), 1.0, rtol=1e-9)
    np.testing.assert_allclose(aset.m[ss], 0.99)
    np.testing.assert_array_equal(aset.h[ss], 0.0)
    # The tightened rows are the only bound on r in the deviation system: pruning keeps them.
    pr = prune(aset)
    assert np.sum(pr.index < 0) == 2 and pr.rows <= aset.rows
    # At the equilibrium of r = 0.98 the tightened row is what bounds r from above.
    x_ss = np.asarray(aset.info["x_ss_per_unit_r"])
    lo, hi = interval(aset, 0.98 * x_ss)
    assert lo <= 0.98 <= hi <= 0.99 * (1 + 1e-12)
    # Invariance: from rest, an admitted constant r keeps |u| <= 1 for kappa + 200 steps.
    x = np.zeros(cl.n)
    lo, hi = interval(aset, x)
    assert 0.0 < hi < 0.99
    for _ in range(aset.kappa + 200):
        assert abs(cl.l @ x + cl.d * hi) <= 1.0 * (1 + 1e-9)
        x = cl.a @ x + cl.b * hi


def _random_inside(raw, loop, rng, inside: bool) -> tuple[np.ndarray, float]:
    """A state x and constant r with x in (inside) or outside the set for that r."""
    scale = raw.info["_lp"].scale[: loop.n]
    x_ss = np.asarray(raw.info["x_ss_per_unit_r"])
    r = rng.uniform(-1e-4, 1e-4)
    d = rng.normal(size=loop.n) / scale
    base = x_ss * r
    hd = raw.h @ d
    slack = raw.m - raw.h @ base - raw.g * r  # equals m here (z_ss = 0)
    t_max = np.min(slack[hd > 0] / hd[hd > 0])
    t = t_max * (rng.uniform(0.0, 0.999) if inside else rng.uniform(1.001, 1.5))
    return base + t * d, r


def test_invariance_property(loop, raw) -> None:
    rng = np.random.default_rng(7)
    steps = raw.kappa + 200
    lim = U_LIM * (1 + 1e-9)
    for trial in range(60):
        inside = trial % 2 == 0
        x, r = _random_inside(raw, loop, rng, inside)
        lo, hi = interval(raw, x)
        assert (lo <= r <= hi) == inside
        u_max = 0.0
        for _ in range(steps):
            u_max = max(u_max, abs(loop.l @ x + loop.d * r))
            x = loop.a @ x + loop.b * r
        if inside:
            assert u_max <= lim, f"trial {trial}: |u| = {u_max} from inside the set"
        else:
            assert u_max > U_LIM, f"trial {trial}: no violation from outside the set"


def test_rows_beyond_kappa_are_implied_but_not_before(loop, raw) -> None:
    # Deep rows (up to kappa + 200) never cut the set at random boundary points.
    h, g, m = constraint_rows(loop, raw.kappa + 200, U_LIM)
    rng = np.random.default_rng(3)
    for _ in range(40):
        x, r = _random_inside(raw, loop, rng, inside=True)
        assert np.all(h @ x + g * r <= m * (1 + 1e-9))
    # With kappa - 1 the set is strictly larger: the Gilbert-Tan test failed there.
    with pytest.raises(KappaNotConverged):
        determine_kappa(loop, U_LIM, kappa_max=raw.kappa - 1)


def _augmented(raw):
    """raw plus implied rows: loosened copies of deep rows and scaled duplicates."""
    extra = slice(2 * 10, 2 * 40)
    return replace(
        raw,
        h=np.vstack([raw.h, raw.h[extra], 3.0 * raw.h[2:6]]),
        g=np.concatenate([raw.g, raw.g[extra], 3.0 * raw.g[2:6]]),
        m=np.concatenate([raw.m, 1.2 * raw.m[extra], 3.0 * raw.m[2:6]]),
        index=np.concatenate([raw.index, raw.index[extra] + 1000, raw.index[2:6] + 2000]),
        raw_count=raw.rows + 64,
    )


def test_prune_keeps_current_rows_first_and_removes_implied_rows(loop, raw) -> None:
    aug = _augmented(raw)
    p = prune(aug)
    assert p.rows <= raw.rows
    np.testing.assert_array_equal(p.index[:2], [0, 1])
    np.testing.assert_array_equal(p.h[:2], raw.h[:2])
    assert p.info["prune_tol"] == 1e-9
    # Every surviving row comes from the augmented set, in order.
    assert np.all(np.diff(np.flatnonzero(np.isin(aug.index, p.index))) > 0)
    # The i = 0 rows survive even when implied by others.
    tight = replace(
        raw,
        h=np.vstack([raw.h[:2], raw.h]),
        g=np.concatenate([raw.g[:2], raw.g]),
        m=np.concatenate([2.0 * raw.m[:2], raw.m]),
        index=np.concatenate([[0, 1], raw.index + 2]),
        raw_count=raw.rows + 2,
    )
    pt = prune(tight)
    np.testing.assert_array_equal(pt.index[:2], [0, 1])
    np.testing.assert_array_equal(pt.m[:2], 2.0 * raw.m[:2])


def test_pruned_set_gives_the_same_governor_decisions(loop, raw, pruned) -> None:
    # The paper's rows are all irredundant (pruned == raw), so compare on a set with implied
    # rows added: its pruned version must decide exactly the same.
    assert pruned.rows == raw.rows
    aug = _augmented(raw)
    small = prune(aug)
    assert small.rows < aug.rows
    gov_raw = build_governor(loop, aug)
    gov_pruned = build_governor(loop, small)
    w = np.zeros(400)
    w[0] = 100.0
    a = simulate(**loop.sim_blocks(), w=w, governor=gov_raw)
    b = simulate(**loop.sim_blocks(), w=w, governor=gov_pruned)
    np.testing.assert_array_equal(a["status"], b["status"])
    np.testing.assert_allclose(a["r"], b["r"], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(a["alpha"], b["alpha"], rtol=1e-9)
    rng = np.random.default_rng(11)
    for _ in range(200):
        x, _ = _random_inside(raw, loop, rng, inside=bool(rng.integers(2)))
        da, db = gov_raw.step(x, 0.0), gov_pruned.step(x, 0.0)
        assert da.status == db.status
        assert da.r == pytest.approx(db.r, rel=1e-9, abs=1e-15)
        lo_a, hi_a = gov_raw.interval(x)
        assert gov_pruned.interval(x) == pytest.approx((lo_a, hi_a), rel=1e-9, abs=1e-15)
        lo, hi = interval(aug, x)
        if lo > hi:
            assert lo_a > hi_a
            continue
        assert lo_a == pytest.approx(lo, rel=1e-9, abs=1e-15)
        assert hi_a == pytest.approx(hi, rel=1e-9, abs=1e-15)


def test_paper_initial_state_kappa(loop, raw) -> None:
    x0 = paper_initial_state(loop, 100.0)
    # A_p x0 = b_p w: the free response from x0 is the impulse response one sample later.
    np.testing.assert_allclose(loop.plant.ap @ x0[:2], loop.plant.bp * 100.0)
    k = kappa_at_state(raw, x0)
    # FACTS.md: right after the impulse no constant reference keeps |u| <= 6 N over more than
    # about 5 future samples, so the set at x0 is empty from a shallow depth.
    assert k["empty_from"] is not None and 3 <= k["empty_from"] <= 9
    assert k["kappa"] <= raw.kappa
    lo, hi = interval(raw, x0)
    assert lo > hi
    # A state well inside the set needs no empty-set clause.
    k0 = kappa_at_state(raw, np.zeros(loop.n))
    assert k0["empty_from"] is None and k0["kappa"] <= raw.kappa


def test_slow_loop_survives_lp_trouble_and_hits_the_cap() -> None:
    # A 0.5 Hz loop at 1 kHz has nearly parallel rows: HiGHS with tight tolerances reports
    # numerical trouble on an early LP; the retry must carry on until the cap.
    slow = paper_loop(14.0, 0.5, 1e-3)
    with pytest.raises(KappaNotConverged, match="kappa_max=20"):
        determine_kappa(slow, U_LIM, kappa_max=20)
