"""The command governor's terminal set (``refgov.command.terminal_set``, docs/beyond.md section 8,
"The terminal rows, reduced"): no row of it is redundant, every row has its exact mirror (the
pair the core's certification shares one product for), the pruned rows are the raw
Gilbert-Tan rows' set on and near its boundary, and the set is admissible for ever (forward
simulation of the terminal mode from its boundary, every limit at every sample).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from refgov.admissible import determine_kappa, prune
from refgov.command import TERMINAL_SHRINK, terminal_set
from refgov.constraints import Constraints, augment, outputs
from refgov.models import paper_loop

#: name: the paper's loop at 1 ms with |u| <= 6 N and these limits (the cheap designs: the
#: terminal set of each in about a second or four).
CASES = {
    "paper": {},
    "speed": {"v_max": 7.5e-3},
    "rate": {"du_max": 2.0},
    "stroke": {"stroke": 72e-6},
}


def _design(name: str) -> dict:
    """The loop, the raw rows and the pruned rows of ``terminal_set``, the normalized rows of
    both on the deviation system (``x~ = x - x_ss r``, the coordinates ``terminal_set`` prunes
    in; the r column only where a row's steady-state term is real) and the true limits."""
    cl = augment(paper_loop(ts=1e-3), Constraints(u_lim=6.0, **CASES[name]))
    cons = Constraints(u_lim=6.0, **CASES[name])
    outs = outputs(cl, cons)
    mm = np.vstack([np.eye(outs.p), -np.eye(outs.p)])
    mv = np.concatenate([outs.hi, -outs.lo]) * (1.0 - TERMINAL_SHRINK)
    raw = determine_kappa(cl, l_mat=outs.cz, d_vec=outs.dz, m_mat=mm, m_vec=mv)
    term = terminal_set(cl, cons)
    pruned = prune(raw)
    np.testing.assert_array_equal(pruned.h, term["th"])
    xss = np.linalg.solve(np.eye(cl.n) - cl.a, cl.b)

    def rows(h: np.ndarray, g: np.ndarray, m: np.ndarray) -> np.ndarray:
        # A steady-state term is real, not the rounding of a true 0, when it is so relative
        # to its terms and binds for some |r| below 1e6 m (refgov.admissible's criterion).
        gt = h @ xss + g
        real = (np.abs(gt) > 1e-9 * (np.abs(g) + np.abs(h) @ np.abs(xss))) & (np.abs(gt) * 1e6 > m)
        return np.hstack([h, np.where(real, gt, 0.0)[:, None]]) / m[:, None]

    a_raw, a_pr = rows(raw.h, raw.g, raw.m), rows(pruned.h, pruned.g, pruned.m)
    if not np.any(a_raw[:, -1]):  # r free on the deviation system: the set is a cylinder
        a_raw, a_pr = a_raw[:, :-1], a_pr[:, :-1]
    scale = np.max(np.abs(a_raw), axis=0)
    return {
        "cl": cl,
        "outs": outs,
        "term": term,
        "xss": xss,
        "raw": a_raw / scale,
        "pruned": a_pr / scale,
        "scale": scale,
        "raw_rows": raw.rows,
    }


@pytest.fixture(scope="module", params=list(CASES))
def design(request) -> dict:
    return _design(request.param)


def test_no_terminal_row_is_redundant_and_every_row_has_its_mirror(design) -> None:
    """Each row's maximum over the set of the other rows (an LP, HiGHS) exceeds its bound:
    dropping any row would enlarge the set, so the rows are already the fewest that describe
    it. And every row has a partner with exactly negated h, g and e (the other side of the
    same output at the same step): the core's certification pairs them (certify.rs)."""
    a = design["pruned"]
    rows = a.shape[0]
    least = np.inf
    for j in range(rows):
        # The row itself capped at 2 keeps the LP bounded when the others alone are not.
        res = linprog(
            -a[j],
            A_ub=np.vstack([np.delete(a, j, axis=0), a[j]]),
            b_ub=np.concatenate([np.ones(rows - 1), [2.0]]),
            bounds=(None, None),
            method="highs",
        )
        assert res.status == 0, res.message
        least = min(least, -res.fun)
    assert least > 1.0 + 1e-9, least
    t = design["term"]
    rows_all = np.hstack([t["th"], t["tg"][:, None], t["te"][:, None]])
    partner = [np.flatnonzero(np.all(rows_all == -r, axis=1)) for r in rows_all]
    assert all(p.size == 1 for p in partner)
    assert sorted(int(p[0]) for p in partner) == list(range(rows))


def _radius(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance along each direction (rows of d) from 0 to the boundary of ``{v: a v <= 1}``."""
    s = d @ a.T
    with np.errstate(divide="ignore"):
        t = np.where(s > 0.0, 1.0 / s, np.inf)
    return np.min(t, axis=1)


def _directions(design: dict, rng: np.random.Generator, count: int) -> np.ndarray:
    """Random directions, plus the normals of every row pruning dropped and of every kept row
    (where a wrongly dropped row would show first)."""
    raw, pr = design["raw"], design["pruned"]
    kept = (raw[:, None, :] == pr[None, :, :]).all(axis=2).any(axis=1)
    d = np.vstack([rng.normal(size=(count, raw.shape[1])), raw[~kept], pr])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_pruned_rows_are_the_raw_set_on_and_near_its_boundary(design) -> None:
    """Along random rays and the normals of the dropped rows, the pruned and the raw rows'
    boundaries coincide (to the pruning's LP tolerance, 1e-9: the set is computed for limits
    tightened by 1e-6, so the true limits keep their margin either way), and points 1e-7
    inside and outside are accepted and rejected by both alike."""
    rng = np.random.default_rng(7)
    d = _directions(design, rng, 2000)
    t_raw, t_pr = _radius(design["raw"], d), _radius(design["pruned"], d)
    assert np.all(np.isfinite(t_raw)) and np.all(np.isfinite(t_pr))
    assert np.all(t_pr >= t_raw)  # fewer rows: never a smaller set
    assert np.max(t_pr / t_raw - 1.0) <= 1e-9
    for f in (1.0 - 1e-7, 1.0 + 1e-7):
        pts = d * (f * t_pr)[:, None]
        inside_raw = np.all(pts @ design["raw"].T <= 1.0, axis=1)
        inside_pr = np.all(pts @ design["pruned"].T <= 1.0, axis=1)
        np.testing.assert_array_equal(inside_raw, inside_pr)
        assert np.all(inside_pr) if f < 1.0 else not np.any(inside_pr)


def test_terminal_set_is_admissible_for_ever_from_its_boundary(design) -> None:
    """From points on the boundary of the pruned set (1e-9 inside: within the rows' own
    rounding), the terminal mode (the loop with ``r_c`` held) keeps every constrained output
    within its *untightened* limits for kappa + 200 samples (the stroke's intersample rows
    are outputs too), and comes back towards the steady state."""
    rng = np.random.default_rng(8)
    d = _directions(design, rng, 300)
    v = d * ((1.0 - 1e-9) * _radius(design["pruned"], d))[:, None]
    v = v / design["scale"]
    cl, outs, xss = design["cl"], design["outs"], design["xss"]
    n = cl.n
    # Back to (x, r_c) at r* = 0: x = x~ + x_ss r (r = 0 where r is free: a cylinder).
    r = v[:, n] if v.shape[1] > n else rng.uniform(-1e-3, 1e-3, size=v.shape[0])
    x = v[:, :n] + r[:, None] * xss
    steps = design["term"]["kappa"] + 200
    worst = -np.inf
    for _ in range(steps):
        z = x @ outs.cz.T + r[:, None] * outs.dz[None, :]
        worst = max(worst, float(np.max(np.maximum(z - outs.hi, outs.lo - z))))
        x = x @ cl.a.T + r[:, None] * cl.b[None, :]
    assert worst <= 0.0, worst
    # The steady state is reached (the loop is stable): the end states are near x_ss r.
    dev = np.abs(x - r[:, None] * xss)
    assert np.max(dev) < np.max(np.abs(v[:, :n]))
