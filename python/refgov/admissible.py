"""The maximal output admissible set of the paper, eq. (12)-(19), built offline.

For the closed loop ``x+ = A x + B r``, the constraint output ``z = L x + D r`` and the polytope
``M z <= m`` (q rows; for ``|u| <= u_lim``: ``M = [1, -1]^T``, ``m = [u_lim, u_lim]``), holding
the reference constant at r gives the rows (eq. (18))::

    h_{l,i} = M_l L A^i,   g_{l,i} = M_l (L sum_{j<i} A^j B + D),   h_{l,i} x + g_{l,i} r <= m_l,

stored in the order of ``docs/CONTRACT.md``: by prediction step i first, then l (row index
``i q + l``). The i = 0 rows are always kept and always first: the Rust governor reads the first
``q`` rows as the current sample's constraint (``Governor(..., current_rows=q)``).

kappa (the finite determination index) comes from the Gilbert-Tan LP test: kappa is the first
k for which every row of step k + 1 is implied by the rows of steps 0..k. The LPs are solved on
the *deviation system* ``x~ = x - x_ss r`` with ``x_ss = (I - A)^-1 B``: there
``h x + g r = h x~ + (M_l z_ss) r`` with the steady-state constraint output ``z_ss`` (the same
for every i), so the set is a bounded polytope in ``x~`` (times an interval of r). Where the
steady-state row ``M_l z_ss r <= m_l`` would bind, the set is not finitely determined and the
row is tightened to ``(1 - epsilon) m_l`` and appended (marked ``steady_state``). For the
paper's type-2 loop (rigid body + PID) the steady-state controller output for a constant r is 0,
so no such row is needed and r is free (:attr:`AdmissibleSet.info` reports ``z_ss``).

All LPs use ``scipy.optimize.linprog(method="highs")`` on normalized rows (each row divided by
its m_l so the right-hand side is 1, variables scaled to unit extent); a row counts as implied
when its LP maximum is at most ``1 + lp_tol``. Tolerances are arguments and reported.

Two shortcuts keep a stroke or speed limit (some 180 steps, up to 1,800 rows) at a few seconds
without changing any answer: the Gilbert-Tan loop first tries earlier LPs' maximizers, scaled
into the current set, as proofs that a new row is *not* implied (an LP decides only the rest:
some 30 LPs instead of 360), and :func:`prune` takes the irredundant rows as the vertices of
one convex hull of the normalized rows (qhull; polar duality), dropping a row only with a
convex-combination certificate and falling back to LPs where there is none or qhull fails.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from scipy.optimize import linprog

from refgov.constraints import Constraints, outputs
from refgov.models import ClosedLoop, ParameterError

__all__ = [
    "AdmissibleSet",
    "AdmissibleSetError",
    "KappaNotConverged",
    "admissible_set",
    "constraint_rows",
    "determine_kappa",
    "interval",
    "kappa_at_state",
    "paper_initial_state",
    "prune",
]

_HIGHS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


class AdmissibleSetError(RuntimeError):
    """The admissible set could not be computed (an LP failed numerically)."""


class KappaNotConverged(AdmissibleSetError):
    """The Gilbert-Tan test did not terminate within the cap (the set is not finitely
    determined there, or the loop is too slow for the cap)."""


@dataclass(frozen=True)
class AdmissibleSet:
    """Constraint rows ``h x + g r <= m`` (original, unnormalized coordinates).

    Attributes:
        h: (rows, n) state coefficients.
        g: (rows,) reference coefficients.
        m: (rows,) right-hand sides (N for a force limit).
        q: rows per prediction step; the first q rows are the i = 0 rows.
        kappa: finite determination index (rows for i = 0..kappa).
        index: (rows,) original row index ``i q + l``; -1 for a steady-state row.
        raw_count: number of rows before pruning.
        info: tolerances, z_ss, LP counts and other reportables.
    """

    h: np.ndarray
    g: np.ndarray
    m: np.ndarray
    q: int
    kappa: int
    index: np.ndarray
    raw_count: int
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def rows(self) -> int:
        """Number of rows."""
        return int(self.g.shape[0])

    def governor_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(h, g, m)`` contiguous float64 for ``refgov._core.Governor``."""
        return (
            np.ascontiguousarray(self.h, dtype=float),
            np.ascontiguousarray(self.g, dtype=float),
            np.ascontiguousarray(self.m, dtype=float),
        )


def _constraint_spec(
    cl: ClosedLoop,
    u_lim: float | Constraints | None,
    l_mat: Any | None,
    d_vec: Any | None,
    m_mat: Any | None,
    m_vec: Any | None,
    r_star: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if isinstance(u_lim, Constraints):
        if m_mat is not None or l_mat is not None:
            raise ParameterError("M", "give either a Constraints or the polytope (L, D, M, m)")
        l_, d_, mm, mv = outputs(cl, u_lim).polytope(r_star)
        if not (np.all(np.isfinite(mv)) and np.all(mv > 0.0)):
            raise ParameterError("stroke", f"r* = {r_star!r} m is outside the stroke")
        return l_, d_, mm, mv
    l_ = np.atleast_2d(np.asarray(cl.l if l_mat is None else l_mat, dtype=float))
    d_ = np.atleast_1d(np.asarray(cl.d if d_vec is None else d_vec, dtype=float))
    if m_mat is None:
        if u_lim is None:
            raise ParameterError("u_lim", "give u_lim or the polytope (M, m)")
        u_lim = float(u_lim)
        if not (np.isfinite(u_lim) and u_lim > 0.0):
            raise ParameterError("u_lim", f"must be a positive finite number, got {u_lim!r}")
        mm = np.array([[1.0], [-1.0]])
        mv = np.array([u_lim, u_lim])
    else:
        mm = np.atleast_2d(np.asarray(m_mat, dtype=float))
        mv = np.atleast_1d(np.asarray(m_vec, dtype=float))
    p = l_.shape[0]
    if l_.shape[1] != cl.n or d_.shape != (p,) or mm.shape[1] != p or mv.shape != (mm.shape[0],):
        raise ParameterError("M", "inconsistent shapes of L, D, M, m")
    if not (np.all(np.isfinite(mv)) and np.all(mv > 0.0)):
        # Gilbert-Tan needs the origin in the interior of Z (the paper assumes O in Z).
        raise ParameterError("m", "every right-hand side must be positive and finite")
    return l_, d_, mm, mv


def _row_names(cl: ClosedLoop, u_lim: Any, q: int) -> list[str]:
    """Names of the q rows of one step: "+u", "-u", "+stroke", ... (M = [I; -I] order)."""
    if isinstance(u_lim, Constraints):
        names = outputs(cl, u_lim).names
        return [f"+{n}" for n in names] + [f"-{n}" for n in names]
    if q == 2:
        return ["+u", "-u"]
    return [f"row{j}" for j in range(q)]


def constraint_rows(
    cl: ClosedLoop,
    steps: int,
    u_lim: float | Constraints | None = None,
    *,
    l_mat: Any | None = None,
    d_vec: Any | None = None,
    m_mat: Any | None = None,
    m_vec: Any | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows of eq. (18) for i = 0..steps, ordered i-major: ``(h, g, m)``.

    ``u_lim`` is a force limit [N] or a :class:`~refgov.constraints.Constraints` (its
    :func:`~refgov.constraints.outputs` at ``r* = 0``; ``cl`` augmented for a force rate).
    """
    l_, d_, mm, mv = _constraint_spec(cl, u_lim, l_mat, d_vec, m_mat, m_vec)
    q = mm.shape[0]
    h = np.empty(((steps + 1) * q, cl.n))
    g = np.empty((steps + 1) * q)
    la = l_.copy()  # L A^i
    s = d_.copy()  # L sum_{j<i} A^j B + D
    lb = l_ @ cl.b
    for i in range(steps + 1):
        h[i * q : (i + 1) * q] = mm @ la
        g[i * q : (i + 1) * q] = mm @ s
        s = s + (la @ cl.b if i > 0 else lb)
        la = la @ cl.a
    return h, g, np.tile(mv, steps + 1)


class _Lp:
    """Normalized LP data on the deviation system: rows ``a_j . v <= 1``."""

    def __init__(self, cl: ClosedLoop, h: np.ndarray, gt: np.ndarray, m: np.ndarray) -> None:
        self.use_r = bool(np.any(gt != 0.0))
        a = np.hstack([h, gt[:, None]]) if self.use_r else h.copy()
        a = a / m[:, None]
        # Variable scaling to unit extent: the first rows bound each direction about as
        # tightly as the whole set does, so their column maxima are good extents.
        scale = np.max(np.abs(a), axis=0)
        scale[scale == 0.0] = 1.0
        self.scale = scale
        self.rows = a / scale
        self.lp_count = 0
        self.last_x: np.ndarray | None = None  # the maximizer of the last bounded LP

    def normalize(self, h: np.ndarray, gt: np.ndarray, m: np.ndarray) -> np.ndarray:
        a = np.hstack([h, gt[:, None]]) if self.use_r else h
        rows: np.ndarray = (a / m[:, None]) / self.scale
        return rows

    def maximize(self, obj: np.ndarray, a_ub: np.ndarray) -> float:
        """``max obj . v`` subject to ``a_ub v <= 1``; inf if unbounded.

        Tight HiGHS tolerances first; if HiGHS reports numerical trouble, its default
        tolerances, then the interior-point solver (a slow loop makes the rows nearly parallel).
        """
        self.lp_count += 1
        self.last_x = None
        b_ub = np.ones(a_ub.shape[0])
        res = None
        attempts: tuple[tuple[Literal["highs", "highs-ipm"], dict[str, float]], ...] = (
            ("highs", _HIGHS),
            ("highs", {}),
            ("highs-ipm", {}),
        )
        for method, options in attempts:
            # scipy-stubs types `options` as a private TypedDict; these are HiGHS options.
            res = linprog(  # type: ignore[call-overload]
                -obj, A_ub=a_ub, b_ub=b_ub, bounds=(None, None), method=method, options=options
            )
            if res.status == 3:
                return np.inf
            if res.status == 0:
                self.last_x = np.asarray(res.x, dtype=float)
                return float(-res.fun)
        raise AdmissibleSetError(
            f"kappa: the LP of the admissible-set computation failed "
            f"({res.message if res is not None else ''}); "
            "the loop may be too slow for its sample period, or give --kappa explicitly"
        )


def _steady_state(cl: ClosedLoop, l_: np.ndarray, d_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x_ss = np.linalg.solve(np.eye(cl.n) - cl.a, cl.b)
    return x_ss, l_ @ x_ss + d_


def _ss_needed(
    gt: np.ndarray,
    l_: np.ndarray,
    d_: np.ndarray,
    mm: np.ndarray,
    mv: np.ndarray,
    x_ss: np.ndarray,
) -> np.ndarray:
    """Rows whose steady-state term ``gt r`` is real (not the rounding of a true 0): relative
    to the terms it is made of, and binding for some |r| below 1e6 m (a zero steady-state
    velocity computes as ~1e-14, which would bind only at ~1e11 m)."""
    gscale = np.abs(mm) @ (np.abs(d_) + np.abs(l_) @ np.abs(x_ss)) + 1e-300
    needed: np.ndarray = (np.abs(gt) > 1e-9 * gscale) & (np.abs(gt) * 1e6 > mv)
    return needed


def determine_kappa(
    cl: ClosedLoop,
    u_lim: float | Constraints | None = None,
    *,
    kappa_max: int = 1000,
    lp_tol: float = 1e-9,
    epsilon: float = 1e-3,
    l_mat: Any | None = None,
    d_vec: Any | None = None,
    m_mat: Any | None = None,
    m_vec: Any | None = None,
    r_star: float = 0.0,
) -> AdmissibleSet:
    """Gilbert-Tan: the raw rows for i = 0..kappa (plus an epsilon-tightened steady-state row
    where one is needed).

    Args:
        cl: the closed loop (must be stable).
        u_lim: force limit [N] for ``|u| <= u_lim``, or a
            :class:`~refgov.constraints.Constraints` (every constrained output of
            :func:`~refgov.constraints.outputs`, the stroke relative to ``r_star``), or give
            ``m_mat``/``m_vec``.
        r_star: the original reference [m] the stroke rows are taken about (folded into m).
        kappa_max: hard cap on kappa; exceeding it raises :class:`KappaNotConverged`.
        lp_tol: a row is implied when its normalized LP maximum is <= 1 + lp_tol.
        epsilon: tightening of the steady-state row, ``(1 - epsilon) m``.

    Raises:
        KappaNotConverged: no kappa <= kappa_max.
        ParameterError: bad limit or unstable loop.
    """
    l_, d_, mm, mv = _constraint_spec(cl, u_lim, l_mat, d_vec, m_mat, m_vec, r_star)
    if not cl.spectral_radius() < 1.0:
        raise ParameterError("pole_hz", "the closed loop is unstable")
    q = mm.shape[0]
    x_ss, z_ss = _steady_state(cl, l_, d_)
    gt = mm @ z_ss  # deviation-system r coefficient, the same for every i
    # A steady-state row matters only if it can bind; tiny |gt| is rounding of a true 0.
    ss_needed = _ss_needed(gt, l_, d_, mm, mv, x_ss)
    gt = np.where(ss_needed, gt, 0.0)
    h_all, g_all, m_all = constraint_rows(
        cl, min(kappa_max + 1, 2 * cl.n + 1), l_mat=l_, d_vec=d_, m_mat=mm, m_vec=mv
    )
    lp = _Lp(cl, h_all, np.tile(gt, h_all.shape[0] // q), m_all)
    ss_rows = np.zeros((0, lp.rows.shape[1]))
    if np.any(ss_needed):
        ss_h = np.zeros((int(ss_needed.sum()), cl.n))
        ss_rows = lp.normalize(ss_h, gt[ss_needed], (1.0 - epsilon) * mv[ss_needed])
    # Rows of step k + 1 are generated as the test proceeds.
    la = l_.copy()
    kappa = None
    a_rows = [lp.normalize(mm @ la, gt, mv)]
    # Witnesses: maximizers of earlier LPs that broke a row. Scaled into the current set they
    # are points of it; one outside a new row by more than lp_tol proves that row not implied
    # without an LP (the LP maximum is at least its value). Consecutive steps cut the set in
    # nearly the same place, so this settles most steps; an LP decides every other one.
    witnesses: list[np.ndarray] = []
    point_tests = 0
    for k in range(kappa_max + 1):
        la_next = la @ cl.a
        new = lp.normalize(mm @ la_next, gt, mv)
        a_ub = np.vstack([*a_rows, ss_rows])
        if _outside_by_witness(witnesses, a_ub, new, lp_tol):
            point_tests += 1
            implied = False
        else:
            implied = True
            for row in new:
                if lp.maximize(row, a_ub) > 1.0 + lp_tol:
                    implied = False
                    if lp.last_x is not None:
                        witnesses = [*witnesses[-3 * q + 1 :], lp.last_x]
                    break
        if implied:
            kappa = k
            break
        a_rows.append(new)
        la = la_next
    if kappa is None:
        raise KappaNotConverged(
            f"kappa: the admissible set is not finitely determined within kappa_max={kappa_max} "
            f"steps (closed-loop spectral radius {cl.spectral_radius():.6f}); raise kappa_max "
            "(determine_kappa) or fix the depth with --kappa N"
        )
    h, g, m = constraint_rows(cl, kappa, l_mat=l_, d_vec=d_, m_mat=mm, m_vec=mv)
    index = np.arange(h.shape[0])
    if np.any(ss_needed):
        h = np.vstack([h, np.zeros((int(ss_needed.sum()), cl.n))])
        g = np.concatenate([g, gt[ss_needed]])
        m = np.concatenate([m, (1.0 - epsilon) * mv[ss_needed]])
        index = np.concatenate([index, -np.ones(int(ss_needed.sum()), dtype=int)])
    info = {
        "names": _row_names(cl, u_lim, mm.shape[0]),
        "r_star": float(r_star),
        "lp_tol": lp_tol,
        "epsilon": epsilon,
        "kappa_max": kappa_max,
        "z_ss_per_unit_r": z_ss.tolist(),
        "steady_state_rows": int(ss_needed.sum()),
        "x_ss_per_unit_r": x_ss.tolist(),
        "lp_count_kappa": lp.lp_count,
        "kappa_witness_steps": point_tests,
        "_lp": lp,
    }
    return AdmissibleSet(
        h=h, g=g, m=m, q=q, kappa=kappa, index=index, raw_count=int(g.shape[0]), info=info
    )


def _outside_by_witness(
    witnesses: list[np.ndarray], a_ub: np.ndarray, new: np.ndarray, lp_tol: float
) -> bool:
    """True when a witness, scaled into ``{v: a_ub v <= 1}`` (a convex set holding 0), breaks
    a row of ``new`` by more than ``lp_tol`` (a proof that the row is not implied)."""
    if not witnesses:
        return False
    c = np.asarray(witnesses)
    s = np.max(c @ a_ub.T, axis=1)
    c = c / np.maximum(1.0, s)[:, None]
    return bool(np.max(c @ new.T) > 1.0 + max(2.0 * lp_tol, 1e-12))


def _deviation_rows(aset: AdmissibleSet) -> np.ndarray:
    """Normalized rows on the deviation system: ``h x + g r = h x~ + (h x_ss + g) r``."""
    lp: _Lp = aset.info["_lp"]
    x_ss = np.asarray(aset.info["x_ss_per_unit_r"])
    gt_rows = aset.h @ x_ss + aset.g
    if not lp.use_r:
        # r does not enter the deviation system (zero steady-state output): drop rounding.
        gt_rows = np.zeros_like(gt_rows)
    return lp.normalize(aset.h, gt_rows, aset.m)


def prune(aset: AdmissibleSet, tol: float = 1e-9) -> AdmissibleSet:
    """Removes rows implied by the others (LP test on normalized rows, maximum <= 1 + tol).

    The i = 0 rows are never removed and stay first. Rows are tested from the deepest step
    back, each against all rows still kept, so the result describes the same polytope (to
    ``tol``) as the raw rows.
    """
    lp: _Lp = aset.info["_lp"]
    a = _deviation_rows(aset)
    keep = np.ones(aset.rows, dtype=bool)
    start = lp.lp_count
    # A row strictly below 1 on the bounding box of the polytope is inactive on the whole
    # polytope, hence redundant (a row that is a facet reaches 1 on it): 2 LPs per variable
    # spare one LP per such row (most of the deep rows of a stroke or speed limit).
    nv = a.shape[1]
    ext = np.array([[lp.maximize(s * e, a) for e in np.eye(nv)] for s in (1.0, -1.0)])
    if np.all(np.isfinite(ext)):
        box_max = np.maximum(a * ext[0], -a * ext[1]).sum(axis=1)
        inactive = box_max < 1.0 - 1e-9
        inactive[: aset.q] = False
        keep &= ~inactive
    forced = np.zeros(aset.rows, dtype=bool)
    forced[: aset.q] = True
    hull = _hull_prune(a, keep, forced, ext, tol) if np.all(np.isfinite(ext)) else None
    if hull is not None:
        # Kept: the hull's vertices (irredundant rows) and the current rows; an LP decides
        # only the rows whose convex-combination certificate did not go through.
        undecided = hull["undecided"]
        keep = hull["keep"] | undecided
    else:
        undecided = keep.copy()
    for j in range(aset.rows - 1, aset.q - 1, -1):
        if not (keep[j] and undecided[j]):
            continue
        keep[j] = False
        if lp.maximize(a[j], a[keep]) > 1.0 + tol:
            keep[j] = True
    info = dict(aset.info)
    info["prune_tol"] = tol
    info["prune_method"] = "lp" if hull is None else "hull"
    if hull is not None:
        info["prune_hull_facets"] = hull["facets"]
        info["prune_hull_certified"] = hull["certified"]
        info["prune_hull_undecided"] = int(np.sum(undecided))
    info["lp_count_prune"] = lp.lp_count - start
    return replace(
        aset,
        h=aset.h[keep],
        g=aset.g[keep],
        m=aset.m[keep],
        index=aset.index[keep],
        info=info,
    )


def _hull_prune(
    a: np.ndarray, cand: np.ndarray, forced: np.ndarray, ext: np.ndarray, tol: float
) -> dict[str, Any] | None:
    """Redundant rows of ``{v: a v <= 1}`` from one convex hull (polar duality).

    The set holds 0 in its interior, so its irredundant rows are exactly the vertices of the
    hull of the points ``a_j`` (``cand`` rows, the others being known redundant). A row that is
    not a vertex is dropped only with a certificate: ``a_j = sum lambda_i a_i + e`` over the
    vertices of the hull facet its ray meets, ``lambda >= 0``, so on the kept rows' set
    ``a_j v <= sum lambda_i + |e| |v| <= 1 + tol`` (``|v|`` bounded by the box ``ext`` and the
    kept set's own vertices). Rows without a certificate are ``undecided`` (left to an LP).
    Keeping a vertex that is redundant within ``tol`` is safe: the same set, one row more.
    None when qhull cannot build the hull (degenerate points); the caller uses LPs then.
    """
    from scipy.spatial import ConvexHull, QhullError

    idx = np.flatnonzero(cand)
    pts = a[idx]
    # The same point set (to rounding) recurs: the study's set and the command governor's
    # terminal set differ by a uniform tightening, which the normalization removes. A cached
    # hull is only a proposal: every dropped row still needs its certificate on these points.
    key = (pts.shape, np.round(pts, 10).tobytes())
    cached = _HULL_CACHE.get(key)
    if cached is None:
        try:
            hull = ConvexHull(pts)
        except (QhullError, ValueError):
            return None
        cached = (hull.vertices.copy(), hull.simplices.copy(), hull.equations.copy())
        if len(_HULL_CACHE) > 8:
            _HULL_CACHE.clear()
        _HULL_CACHE[key] = cached
    vertices, simp, eq = cached
    if not np.all(eq[:, -1] < 0.0):
        return None  # 0 not interior: unbounded set, no polar hull
    vfac = eq[:, :-1] / -eq[:, -1:]  # the set's vertices (one per facet)
    bound = np.maximum(np.max(np.abs(ext), axis=0), np.max(np.abs(vfac), axis=0))
    vert = np.zeros(a.shape[0], dtype=bool)
    vert[idx[vertices]] = True
    keep = vert | forced
    drop = np.flatnonzero(cand & ~keep)
    undecided = np.zeros(a.shape[0], dtype=bool)
    certified = 0
    for c0 in range(0, drop.size, 256):
        rows = drop[c0 : c0 + 256]
        f = np.argmax(a[rows] @ vfac.T, axis=1)  # the facet the ray through a_j meets
        verts = pts[simp[f]]  # (k, d, d): the facet's vertices
        try:
            lam = np.linalg.solve(np.transpose(verts, (0, 2, 1)), a[rows][:, :, None])[..., 0]
        except np.linalg.LinAlgError:
            undecided[rows] = True
            continue
        lam = np.maximum(lam, 0.0)
        err = a[rows] - np.einsum("kd,kdj->kj", lam, verts)
        worst = lam.sum(axis=1) + np.abs(err) @ bound
        ok = np.isfinite(worst) & (worst <= 1.0 + tol)
        undecided[rows[~ok]] = True
        certified += int(np.sum(ok))
    return {
        "keep": keep,
        "undecided": undecided,
        "certified": certified,
        "facets": int(eq.shape[0]),
    }


_HULL_CACHE: dict[tuple[Any, bytes], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def admissible_set(
    cl: ClosedLoop,
    u_lim: float | Constraints,
    *,
    kappa: int | str = "auto",
    prune_rows: bool = True,
    **kwargs: Any,
) -> tuple[AdmissibleSet, AdmissibleSet]:
    """``(raw, pruned)`` rows for ``|u| <= u_lim`` or for every limit of a
    :class:`~refgov.constraints.Constraints` (``cl`` augmented by
    :func:`~refgov.constraints.augment` when it has a force rate; ``r_star=`` [m] the stroke's
    centre, default 0); ``kappa="auto"`` runs Gilbert-Tan, an int uses rows i = 0..kappa as
    given (no determination test; the caller vouches for it).

    ``info["names"]`` names the constrained output of every row (its ``index % q`` position);
    the first ``q`` rows are the current sample's."""
    if kappa == "auto":
        raw = determine_kappa(cl, u_lim, **kwargs)
    else:
        try:
            k = int(kappa)
        except (TypeError, ValueError):
            raise ParameterError(
                "kappa", f"must be 'auto' or an integer >= 0, got {kappa!r}"
            ) from None
        if k < 0 or k != kappa:
            raise ParameterError("kappa", f"must be 'auto' or an integer >= 0, got {kappa!r}")
        raw = _fixed_kappa(cl, u_lim, k, kwargs.get("lp_tol", 1e-9), kwargs.get("r_star", 0.0))
    pruned = prune(raw) if prune_rows else raw
    return raw, pruned


def _fixed_kappa(
    cl: ClosedLoop, u_lim: float | Constraints, k: int, lp_tol: float, r_star: float = 0.0
) -> AdmissibleSet:
    """Rows i = 0..k as given, with the LP data prune() needs (no determination test)."""
    l_, d_, mm, mv = _constraint_spec(cl, u_lim, None, None, None, None, r_star)
    h, g, m = constraint_rows(cl, k, l_mat=l_, d_vec=d_, m_mat=mm, m_vec=mv)
    x_ss, z_ss = _steady_state(cl, l_, d_)
    gt = mm @ z_ss
    gt = np.where(_ss_needed(gt, l_, d_, mm, mv, x_ss), gt, 0.0)
    lp = _Lp(cl, h, np.tile(gt, k + 1), m)
    info = {
        "names": _row_names(cl, u_lim, mm.shape[0]),
        "r_star": float(r_star),
        "lp_tol": lp_tol,
        "fixed_kappa": True,
        "z_ss_per_unit_r": z_ss.tolist(),
        "x_ss_per_unit_r": x_ss.tolist(),
        "steady_state_rows": 0,
        "_lp": lp,
    }
    return AdmissibleSet(
        h=h,
        g=g,
        m=m,
        q=mm.shape[0],
        kappa=k,
        index=np.arange(h.shape[0]),
        raw_count=h.shape[0],
        info=info,
    )


def interval(aset: AdmissibleSet, x: np.ndarray, rows: int | None = None) -> tuple[float, float]:
    """Admissible constant references ``[lo, hi]`` at state x (lo > hi: empty); ``rows``
    limits to the first rows (e.g. ``q`` for the current sample only)."""
    # Rows split by the sign of g once per set (a governor loop calls this every sample).
    # (Keyed by the arrays themselves: a dataclasses.replace copy shares the info dict.)
    cache = aset.info.setdefault("_interval", {})
    hit = cache.get(rows)
    if hit is None or hit[0] is not aset.h or hit[1] is not aset.g or hit[2] is not aset.m:
        h, g, m = aset.h[:rows], aset.g[:rows], aset.m[:rows]
        pos, neg, zero = g > 0, g < 0, g == 0
        split = (h[pos], m[pos], g[pos], h[neg], m[neg], g[neg], h[zero], m[zero])
        hit = (aset.h, aset.g, aset.m, split)
        cache[rows] = hit
    hp, mp, gp, hn, mn, gn, hz, mz = hit[3]
    xv = np.asarray(x, dtype=float)
    if hz.shape[0] and np.any(mz - hz @ xv < 0):
        return np.inf, -np.inf
    hi = float(np.min((mp - hp @ xv) / gp, initial=np.inf))
    lo = float(np.max((mn - hn @ xv) / gn, initial=-np.inf))
    return lo, hi


def paper_initial_state(cl: ClosedLoop, impulse: float) -> np.ndarray:
    """The paper's initial state for kappa: plant at ``A_p^-1 b_p w``, controller at rest
    (the impulse response from 0 equals the free response from this state one sample
    earlier)."""
    p = cl.plant
    xp0 = np.linalg.solve(p.ap, p.bw * float(impulse))
    return np.concatenate([xp0, np.zeros(cl.controller.n)])


def kappa_at_state(aset: AdmissibleSet, x0: np.ndarray) -> dict[str, Any]:
    """The determination index at one initial state (the paper's variant of kappa).

    The smallest k such that every constant reference admitted by the rows of steps 0..k at
    ``x0`` also keeps every later row (checked exactly up to the set's kappa, beyond which
    every row is implied anyway). If from some depth no constant reference is admitted at all,
    the implication is vacuous there: ``kappa`` is that depth and ``empty_from`` reports it.
    """
    q = aset.q
    raw_rows = aset.index >= 0
    h, g, m = aset.h[raw_rows], aset.g[raw_rows], aset.m[raw_rows]
    x0 = np.asarray(x0, dtype=float)
    slack = m - h @ x0
    steps = h.shape[0] // q
    lo, hi = -np.inf, np.inf
    for k in range(steps):
        sl, gk = slack[k * q : (k + 1) * q], g[k * q : (k + 1) * q]
        if np.any(sl[gk == 0] < 0):
            return {"kappa": k, "empty_from": k}
        hi = min(hi, float(np.min(sl[gk > 0] / gk[gk > 0], initial=np.inf)))
        lo = max(lo, float(np.max(sl[gk < 0] / gk[gk < 0], initial=-np.inf)))
        if lo > hi:
            return {"kappa": k, "empty_from": k}
        rest_s, rest_g = slack[(k + 1) * q :], g[(k + 1) * q :]
        with np.errstate(invalid="ignore"):
            ok = True
            for r in (lo, hi):
                if not np.isfinite(r):
                    bad = (rest_g > 0) if r > 0 else (rest_g < 0)
                    if np.any(bad):
                        ok = False
                        break
                    continue
                if np.any(rest_g * r > rest_s + 1e-12 * np.abs(m[(k + 1) * q :])):
                    ok = False
                    break
        if ok:
            return {"kappa": k, "empty_from": None}
    return {"kappa": steps - 1, "empty_from": None}
