"""The time-optimal bound: the fastest settling any bounded input can achieve after the impulse.

Problem (SI units). The sampled plant ``x_p+ = ap x_p + bp (u + w)``, ``y = cp x_p`` starts at
rest at the reference (``x_p = 0``, ``r* = 0``); the disturbance ``w`` (N) is the impulse, and
the input ``u`` is *any* sequence with ``|u_k| <= u_lim`` (no controller structure at all).
The settling time is, as everywhere in the project (FACTS.md), the last instant ``t`` at which
``|y(t)| >= tol``, with ``y(t)`` evaluated between samples too.

``T`` is achievable iff a linear feasibility problem in ``u`` has a solution:

* ``|y(t)| <= tol`` for ``t >= T``: enforced at every sample and at ``intersample`` points
  inside every sample interval (the path between samples of a ZOH plant is
  ``y(k Ts + th Ts) = cp Phi(th) [x_k; u_k + w_k]`` with ``Phi(th) = expm(th logm(Phi(1)))``,
  ``Phi(1) = [[ap, bp], [0, 1]]``, so no continuous model is needed);
* the stage can stay put afterwards: after ``tail`` more samples the state is an equilibrium
  ``x = ap x + bp u_eq`` with ``|u_eq| <= u_lim`` inside the band, so holding ``u_eq`` keeps it
  settled forever (for the rigid body: zero velocity, ``u_eq = 0``).

Feasibility is monotone in ``T``, so the smallest sample count ``N`` is found by bisection and
then the fraction of the last interval by a second bisection. Enforcing the band at finitely
many intersample points is a relaxation, so the value returned is a lower bound; for the rigid
body (parabolic intersample path) :func:`time_optimal` also solves the inner problem, in which
the Bernstein coefficients of each parabola are kept in the band (a sufficient condition), and
reports the gap between the two (zero at millisecond resolution on every case we ran).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from refgov.constraints import Constraints, PlantRows, intersample_map, plant_rows
from refgov.models import Plant

__all__ = ["OptimalResult", "time_optimal", "time_optimal_settling"]


@dataclass(frozen=True)
class OptimalResult:
    """Result of :func:`time_optimal`.

    Attributes:
        settling_s: the bound [s] (relaxed problem: no input can settle faster).
        samples: smallest whole number of samples N with the band kept from ``N Ts`` on.
        inner_settling_s: settling time [s] certified by the inner (sufficient) problem, or
            ``None`` when not computed (not a polynomial intersample path).
        u: (K,) a witness input sequence [N] for ``samples`` (relaxed problem), ``|u| <= u_lim``,
            the one of least ``sum |u|`` among the feasible ones.
        y: (K + 1,) its sampled output [m].
    """

    settling_s: float
    samples: int
    inner_settling_s: float | None
    u: np.ndarray
    y: np.ndarray


def _phi(ap: np.ndarray, bp: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """``Phi(th)`` for each th: (len, n+1, n+1) maps ``[x_k; u_k]`` to ``x(k Ts + th Ts)``."""
    return intersample_map(ap, bp, thetas)


class _Problem:
    """Prediction matrices of the sampled plant for a horizon of ``k_max`` samples."""

    def __init__(
        self,
        ap: np.ndarray,
        bp: np.ndarray,
        cp: np.ndarray,
        w: np.ndarray,
        u_lim: float,
        tol: float,
        intersample: int,
        tail: int,
        delay: int,
        cons: Constraints | None = None,
        rows: PlantRows | None = None,
    ) -> None:
        self.ap, self.bp, self.cp = ap, bp, cp
        self.cons = cons if cons is not None else Constraints(u_lim=u_lim)
        self.u_lo, self.u_hi = self.cons.u_bounds
        self.rows = rows
        self.n = ap.shape[0]
        self.w = w
        self.u_lim = u_lim
        # |y| < tol is strict in the settling definition: keep the LP a hair inside the band.
        self.tol = tol * (1.0 - 1e-6)
        self.tail = tail
        self.delay = delay
        self.thetas = np.arange(1, intersample + 1) / (intersample + 1)
        self.phis = _phi(ap, bp, self.thetas) if intersample > 0 else np.zeros((0,))
        self._phi_cache: dict[tuple[float, ...], np.ndarray] = {}
        self._sx: np.ndarray | None = None
        self._eq_cache: dict[int, tuple[sp.csr_matrix, np.ndarray]] = {}
        # Rigid body (or any plant whose intersample output is a parabola in th): inner test.
        self.parabolic = self._is_parabolic()

    def _is_parabolic(self) -> bool:
        th = np.linspace(0.0, 1.0, 5)
        rows = np.einsum("i,tij->tj", self.cp, _phi(self.ap, self.bp, th)[:, : self.n, :])
        vander = np.vander(th, 3)
        coef, *_ = np.linalg.lstsq(vander, rows, rcond=None)
        scale = max(1.0, float(np.max(np.abs(rows))))
        return bool(np.max(np.abs(vander @ coef - rows)) <= 1e-9 * scale)

    def phi(self, thetas: tuple[float, ...]) -> np.ndarray:
        """Cached :func:`_phi` (each LP needs the same few intersample maps)."""
        if thetas not in self._phi_cache:
            self._phi_cache[thetas] = _phi(self.ap, self.bp, np.array(thetas, dtype=float))
        return self._phi_cache[thetas]

    def matrices(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``X = F + G u`` for the states ``x_0..x_k``: F (k+1, n), G (k+1, n, k)."""
        n = self.n
        f = np.zeros((k + 1, n))
        g = np.zeros((k + 1, n, k))
        for j in range(k):
            wj = self.w[j] if j < len(self.w) else 0.0
            f[j + 1] = self.ap @ f[j] + self.bp * wj
            g[j + 1] = self.ap @ g[j]
            g[j + 1, :, j] += self.bp
        return f, g

    def _scale(self) -> np.ndarray:
        """State scaling ``x = s xi``: the largest entry of ``ap^j bp`` (j < n) per state, so
        the dynamics rows have coefficients of order 1 (the rigid body: ``[Ts^2/(2M), Ts/M]``
        puts ``ap`` at ``[[1, 2], [0, 1]]``)."""
        if self._sx is None:
            reach = [self.bp]
            for _ in range(self.n - 1):
                reach.append(self.ap @ reach[-1])
            s = np.max(np.abs(np.array(reach)), axis=0)
            self._sx = np.where(s > 0.0, s, 1.0)
        return self._sx

    def _dynamics(self, k: int) -> tuple[sp.csr_matrix, np.ndarray]:
        """Equalities on ``[xi_0..xi_k, u_0..u_{k-1}, u_eq]``: ``x_0 = 0``, the sampled
        dynamics with the disturbance, the terminal equilibrium ``(ap - I) x_k + bp u_eq = 0``
        (cached per k)."""
        hit = self._eq_cache.get(k)
        if hit is not None:
            return hit
        n, sx = self.n, self._scale()
        iu = (k + 1) * n
        rows, cols, vals = [np.arange(n)], [np.arange(n)], [np.ones(n)]
        b = [np.zeros(n)]
        j = np.repeat(np.arange(k), n)
        i = np.tile(np.arange(n), k)
        r = n + j * n + i
        rows.append(r)
        cols.append((j + 1) * n + i)
        vals.append(np.ones(k * n))
        for col in range(n):  # -ap[i, l] s_l / s_i on xi_{j, l}
            rows.append(r)
            cols.append(j * n + col)
            vals.append(-self.ap[i, col] * sx[col] / sx[i])
        rows.append(r)
        cols.append(iu + j)
        vals.append(-self.bp[i] / sx[i])
        wk = np.array([self.w[jj] if jj < len(self.w) else 0.0 for jj in range(k)])
        b.append(self.bp[i] * wk[j] / sx[i])
        am = (self.ap - np.eye(n)) * sx[None, :]
        term = np.hstack([am, self.bp[:, None]])
        term /= np.maximum(np.max(np.abs(term), axis=1), 1e-300)[:, None]
        rt = n + k * n + np.arange(n)
        for col in range(n + 1):
            rows.append(rt)
            cols.append(np.full(n, k * n + col if col < n else iu + k))
            vals.append(term[:, col])
        b.append(np.zeros(n))
        r_all, c_all, v_all = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        keep = v_all != 0.0
        a_eq = sp.csr_matrix(
            (v_all[keep], (r_all[keep], c_all[keep])), shape=(n + k * n + n, iu + k + 1)
        )
        out = (a_eq, np.concatenate(b))
        if len(self._eq_cache) > 8:
            self._eq_cache.clear()
        self._eq_cache[k] = out
        return out

    def feasible(
        self, n_settle: int, frac: float, inner: bool, least_effort: bool = False
    ) -> np.ndarray | None:
        """Witness u (length K) if the band can hold from ``(n_settle - 1 + frac) Ts`` on.

        ``frac`` in [0, 1]: 1 means from sample ``n_settle`` on; smaller values add the part
        ``[frac, 1]`` of interval ``n_settle - 1``. ``inner``: Bernstein (sufficient) form.

        The LP is sparse (states and inputs as variables, the dynamics as equalities): its
        size grows linearly with the horizon, so a 10 kHz loop (hundreds of samples) costs
        about as much per sample as 1 kHz.
        """
        # The horizon covers the whole disturbance, so the terminal equilibrium comes after it.
        k = max(n_settle + self.tail, len(self.w))
        n, sx, cp = self.n, self._scale(), self.cp
        iu = (k + 1) * n
        nvar = iu + k + 1
        wk = np.array([self.w[j] if j < len(self.w) else 0.0 for j in range(k + 1)])
        fam_j: list[np.ndarray] = []
        fam_x: list[np.ndarray] = []
        fam_u: list[np.ndarray] = []
        fam_c: list[np.ndarray] = []
        fam_l: list[np.ndarray] = []

        def family(js: np.ndarray, cx: np.ndarray, cu: np.ndarray, lim: float) -> None:
            """``|cx . x_j + cu (u_j + w_j)| <= lim`` for each j of js."""
            js = np.asarray(js, dtype=int)
            if js.size == 0:
                return
            fam_j.append(js)
            fam_x.append(np.broadcast_to(cx, (js.size, n)))
            fam_u.append(np.broadcast_to(cu, (js.size,)))
            fam_c.append(np.broadcast_to(cu, (js.size,)) * wk[js])
            fam_l.append(np.full(js.size, lim))

        zero = np.zeros(())
        family(np.arange(max(n_settle, 0), k + 1), cp, zero, self.tol)

        def interval(js: np.ndarray, th_lo: float) -> None:
            """Band on [th_lo, 1] of the intervals js (from x_j with u_j + w_j applied)."""
            if inner:
                # y(th) = y0 + y1 th + y2 th^2 on [th_lo, 1], reparametrized to s in [0, 1];
                # Bernstein coefficients in the band keep the whole parabola in the band.
                ph = self.phi((th_lo, 0.5 * (th_lo + 1.0), 1.0))
                pts = [cp @ p[:n, :] for p in ph]  # rows on [x_j; F_j]
                for row in (pts[0], pts[2], 2.0 * pts[1] - 0.5 * (pts[0] + pts[2])):
                    family(js, row[:n], np.asarray(row[n]), self.tol)
            else:
                ths = np.concatenate([[th_lo], self.thetas[self.thetas > th_lo]])
                for p in self.phi(tuple(ths)):
                    row = cp @ p[:n, :]
                    family(js, row[:n], np.asarray(row[n]), self.tol)

        if n_settle >= 1 and frac < 1.0:
            interval(np.array([n_settle - 1]), frac)
        interval(np.arange(n_settle, k), 0.0)
        c = self.cons
        all_j = np.arange(k + 1)
        if c.v_max is not None:
            assert self.rows is not None and self.rows.vel is not None
            family(all_j, self.rows.vel, zero, c.v_max)
        if c.stroke is not None:
            assert self.rows is not None
            family(all_j, cp, zero, c.stroke)
            for mx, mf in zip(self.rows.mid_x, self.rows.mid_f, strict=True):
                family(np.arange(k), mx, np.asarray(mf), c.stroke)
        js = np.concatenate(fam_j)
        cx = np.concatenate(fam_x) * sx[None, :] / np.concatenate(fam_l)[:, None]
        lim = np.concatenate(fam_l)
        cu = np.concatenate(fam_u) / lim
        const = np.concatenate(fam_c) / lim
        m = js.size
        # Two-sided: +z <= 1 - const and -z <= 1 + const.
        r1 = np.arange(m)
        rows = [np.repeat(r1, n), r1]
        cols = [(js[:, None] * n + np.arange(n)[None, :]).ravel(), iu + js]
        vals = [cx.ravel(), cu]
        rhs = [1.0 - const]
        a_one = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m, nvar)
        )
        blocks = [a_one, -a_one]
        rhs.append(1.0 + const)
        if c.du_max is not None:
            # |u_j - u_{j-1}| <= du_max, u_{-1} = 0 (at rest); row k: u_eq - u_{k-1}.
            diff = sp.eye(k + 1, format="csr") - sp.eye(k + 1, k=-1, format="csr")
            d = sp.hstack([sp.csr_matrix((k + 1, iu)), diff / c.du_max], format="csr")
            blocks += [d, -d]
            rhs += [np.ones(k + 1), np.ones(k + 1)]
        a_ub = sp.vstack(blocks, format="csr")
        b_ub = np.concatenate(rhs)
        a_eq, b_eq = self._dynamics(k)
        bounds: list[tuple[float | None, float | None]] = [(None, None)] * iu
        bounds += [(0.0, 0.0) if j < self.delay else (self.u_lo, self.u_hi) for j in range(k)]
        bounds.append((self.u_lo, self.u_hi))
        cost = np.zeros(nvar)
        if least_effort:
            # A readable witness: among the feasible inputs the one of least sum |u_j|
            # (t_j >= +-u_j), which removes the arbitrary chatter a pure feasibility LP leaves.
            sel = sp.hstack([sp.csr_matrix((k, iu)), sp.eye(k), sp.csr_matrix((k, 1))])
            eye = sp.eye(k)
            a_ub = sp.vstack(
                [
                    sp.hstack([a_ub, sp.csr_matrix((a_ub.shape[0], k))]),
                    sp.hstack([sel, -eye]),
                    sp.hstack([-sel, -eye]),
                ],
                format="csr",
            )
            b_ub = np.concatenate([b_ub, np.zeros(2 * k)])
            a_eq = sp.hstack([a_eq, sp.csr_matrix((a_eq.shape[0], k))], format="csr")
            bounds += [(0.0, max(-self.u_lo, self.u_hi))] * k
            cost = np.concatenate([cost, np.ones(k)])
        res = linprog(
            cost,
            A_ub=cast(Any, a_ub),  # sparse: HiGHS takes it as is (the stubs say dense only)
            b_ub=b_ub,
            A_eq=cast(Any, a_eq),
            b_eq=b_eq,
            bounds=bounds,
            method="highs",
            options={"primal_feasibility_tolerance": 1e-9},
        )
        if res.status == 0:
            return np.asarray(cast(np.ndarray, res.x)[iu : iu + k])  # x is set when status is 0
        return None


def time_optimal(
    ap: np.ndarray,
    bp: np.ndarray,
    cp: np.ndarray,
    impulse: float | np.ndarray,
    u_lim: float,
    tol: float = 1e-6,
    ts: float = 1e-3,
    *,
    intersample: int = 4,
    tail: int = 40,
    delay: int = 1,
    max_samples: int = 20000,
    frac_iters: int = 10,
    inner: bool = True,
    constraints: Constraints | None = None,
    vel: np.ndarray | None = None,
) -> OptimalResult:
    """Smallest settling time [s] of the sampled plant after the impulse, ``|u| <= u_lim``.

    Args:
        ap, bp, cp: discrete plant (ZOH), ``x_p+ = ap x_p + bp (u + w)``, ``y = cp x_p`` [m].
        impulse: disturbance force [N]: a scalar is applied during the first sample only (the
            paper's 100 N for one sample); an array gives ``w_k`` per sample.
        u_lim: input limit [N], > 0.
        tol: settling band [m] (1 um in the paper).
        ts: sample period [s].
        intersample: band checks inside each sample interval (besides its ends).
        tail: samples after settling by which the stage must be at an equilibrium; 0 asks
            for an equilibrium (rest) at the settling sample itself, which is more restrictive
            (the stage may enter the band moving and stop inside it).
        delay: first samples with ``u = 0``: a causal controller cannot react to the impulse
            before it has moved the stage (the loop measures ``y_0 = 0`` at the sample the
            impulse hits), so 1 is the default; 0 lets the input anticipate the impulse.
        max_samples: give up above this many samples (ValueError).
        frac_iters: bisection steps on the fraction of the last interval (Ts / 1024 default).
        inner: also solve the inner (sufficient) problem when the path is a parabola.
        constraints: every limit of a :class:`~refgov.constraints.Constraints` (its ``u_lim``
            replaces ``u_lim``; the stroke about r* = 0 at and between samples, the speed with
            ``vel``, the force rate with ``u_{-1} = 0``); all hold until the terminal
            equilibrium, which keeps them for ever.
        vel: (n,) velocity row of the plant state [m/s per state unit], for ``v_max``
            (default: :func:`refgov.constraints.plant_rows`, the rigid body's ``[0, 1]``).

    Returns:
        :class:`OptimalResult`; ``settling_s`` is the bound.
    """
    ap = np.atleast_2d(np.asarray(ap, dtype=float))
    n = ap.shape[0]
    bp = np.asarray(bp, dtype=float).reshape(n)
    cp = np.asarray(cp, dtype=float).reshape(n)
    w = np.atleast_1d(np.asarray(impulse, dtype=float)).ravel()
    for name, v in (("u_lim", u_lim), ("tol", tol), ("ts", ts)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: must be positive and finite, got {v!r}")
    if not np.all(np.isfinite(w)):
        raise ValueError("impulse: must be finite")
    rows: PlantRows | None = None
    if constraints is not None:
        u_lim = constraints.u_abs
        rows = plant_rows(Plant.from_discrete(ap, bp, cp, ts))
        if vel is None and n == 2 and np.allclose(ap, [[1.0, ts], [0.0, 1.0]], rtol=1e-12):
            vel = np.array([0.0, 1.0])  # the rigid body's ZOH model, states [y, v]
        if constraints.v_max is not None:
            if vel is None:
                raise ValueError("vel: give the plant's velocity row for v_max")
            rows = PlantRows(
                rows.pos,
                np.asarray(vel, dtype=float).reshape(n),
                rows.mid_x,
                rows.mid_f,
                rows.parabolic,
                rows.margin_per_newton,
            )
    prob = _Problem(
        ap, bp, cp, w, float(u_lim), float(tol), intersample, tail, delay, constraints, rows
    )

    def ok(nn: int) -> bool:
        return prob.feasible(nn, 1.0, inner=False) is not None

    if ok(0):
        return OptimalResult(0.0, 0, 0.0, np.zeros(tail), np.zeros(tail + 1))
    lo, hi = 0, max(1, len(w))
    while not ok(hi):
        lo, hi = hi, 2 * hi
        if hi > max_samples:
            raise ValueError(
                "u_lim: the stage cannot be settled within max_samples"
                + ("" if constraints is None else f" with {constraints.describe()}")
            )
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    n_settle = hi

    def frac_search(inner: bool, n_s: int, infeasible_to: float = 0.0) -> tuple[float, float]:
        # Largest part [f, 1] of interval n_s - 1 that can also be kept in the band; f up to
        # infeasible_to is known infeasible (no LP): (f_lo, f_hi) of the bisection.
        f_lo, f_hi = 0.0, 1.0  # f_hi always feasible, f_lo not (n_s - 1 is infeasible).
        for _ in range(frac_iters):
            mid = 0.5 * (f_lo + f_hi)
            if mid > infeasible_to and prob.feasible(n_s, mid, inner) is not None:
                f_hi = mid
            else:
                f_lo = mid
        return f_lo, f_hi

    frac_lo, frac = frac_search(False, n_settle)
    u = prob.feasible(n_settle, 1.0, inner=False, least_effort=True)
    assert u is not None
    f, g = prob.matrices(len(u))
    y = np.array([cp @ (f[j] + g[j] @ u) for j in range(len(u) + 1)])
    inner_s: float | None = None
    if inner and prob.parabolic:
        n_in = n_settle
        while prob.feasible(n_in, 1.0, inner=True) is None:
            n_in += 1
        # The inner rows imply the relaxed ones: where the relaxed problem is infeasible, so
        # is the inner one (the same bisection, fewer LPs).
        known = frac_lo if n_in == n_settle else 0.0
        inner_s = (n_in - 1 + frac_search(True, n_in, known)[1]) * ts
    return OptimalResult((n_settle - 1 + frac) * ts, n_settle, inner_s, u, y)


def time_optimal_settling(
    ap: np.ndarray,
    bp: np.ndarray,
    cp: np.ndarray,
    impulse: float | np.ndarray,
    u_lim: float,
    tol: float = 1e-6,
    ts: float = 1e-3,
    *,
    tail: int = 40,
    delay: int = 1,
    constraints: Constraints | None = None,
) -> float:
    """The time-optimal bound [s]: see :func:`time_optimal` (this returns ``settling_s``)."""
    return time_optimal(
        ap, bp, cp, impulse, u_lim, tol, ts, tail=tail, delay=delay, constraints=constraints
    ).settling_s
