"""Pure-NumPy model of the paper's closed loop and of one governor step.

This is what a user without the Rust core would write: the same closed loop as
``refgov._core.simulate`` (plant and PID as separate discrete blocks) and the same governor step
as ``refgov._core.Governor.step`` (sign-aware alpha, ``fallback="nearest"``, ``rbar="scaled"``),
vectorized over the constraint rows. It serves two purposes: the baseline of the Python
speed comparison, and the generator of the benchmark data when ``refgov.admissible`` is absent.

Units: SI (m, s, N, kg). Closed-loop state ``x = [position, velocity, x_c1, x_c2]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal as sig
from scipy.optimize import linprog

MASS_KG = 14.0
TS_S = 1e-3
BANDWIDTH_HZ = 10.0
U_LIM_N = 6.0
IMPULSE_N = 100.0


@dataclass
class PaperLoop:
    """Discrete plant, Tustin PID and the closed loop ``x+ = A x + B r``, ``u = L x + D r``."""

    ap: np.ndarray
    bp: np.ndarray
    cp: np.ndarray
    ac: np.ndarray
    bc: np.ndarray
    cc: np.ndarray
    dc: float
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    l: np.ndarray  # noqa: E741 - the paper's name for the controller-output row
    d: float


def paper_loop(mass: float = MASS_KG, ts: float = TS_S, bw_hz: float = BANDWIDTH_HZ) -> PaperLoop:
    """The paper's rigid-body stage (ZOH) with the lab's PID (all four poles at -w, Tustin).

    ``mass`` in kg, ``ts`` in s, ``bw_hz`` the design frequency w / (2 pi) in Hz.
    """
    w = 2 * np.pi * bw_hz
    ap, bp, cp, _, _ = sig.cont2discrete(
        (
            np.array([[0.0, 1.0], [0.0, 0.0]]),
            np.array([[0.0], [1 / mass]]),
            np.array([[1.0, 0.0]]),
            np.zeros((1, 1)),
        ),
        ts,
        method="zoh",
    )
    num = [6 * mass * w**2, 4 * mass * w**3, mass * w**4]
    ac, bc, cc, dc = sig.tf2ss(num, [1.0, 4 * w, 0.0])
    ac, bc, cc, dc, _ = sig.cont2discrete((ac, bc, cc, dc), ts, method="bilinear")
    dcf = float(dc.item())
    lrow = np.hstack([-dcf * cp, cc]).ravel()
    a = np.block([[ap - dcf * bp @ cp, bp @ cc], [-bc @ cp, ac]])
    b = np.vstack([bp * dcf, bc]).ravel()
    c = np.hstack([cp, np.zeros((1, 2))]).ravel()
    return PaperLoop(
        ap, bp.ravel(), cp.ravel(), ac, bc.ravel(), cc.ravel(), dcf, a, b, c, lrow, dcf
    )


def constraint_rows(
    a: np.ndarray, b: np.ndarray, lrow: np.ndarray, d: float, u_lim: float, kappa: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``h x + g r <= m`` of ``|u[k+i]| <= u_lim`` for i = 0..kappa (eq. (18)), q = 2.

    Row ``2 i`` is ``+u``, row ``2 i + 1`` is ``-u``; ``u_lim`` in N.
    """
    n = a.shape[0]
    h, g = [], []
    ai = np.eye(n)
    s = np.zeros(n)
    for _ in range(kappa + 1):
        hi = lrow @ ai
        gi = lrow @ s + d
        h += [hi, -hi]
        g += [gi, -gi]
        s = s + ai @ b
        ai = ai @ a
    h = np.array(h)
    g = np.array(g)
    return h, g, np.full(len(g), u_lim)


def prune_rows(
    h: np.ndarray, g: np.ndarray, m: np.ndarray, keep_first: int = 2, tol: float = 1e-9
) -> np.ndarray:
    """Indices of the rows that are not implied by the others (LP redundancy test in (x, r)).

    The first ``keep_first`` rows (the current sample's) are always kept so that the governor's
    current-sample fallback still sees them. Order is preserved.
    """
    z = np.hstack([h, g[:, None]])
    keep = np.ones(len(m), dtype=bool)
    for idx in range(len(m) - 1, keep_first - 1, -1):
        others = keep.copy()
        others[idx] = False
        # Row idx relaxed by 1 keeps the LP bounded without changing the redundancy verdict.
        a_ub = np.vstack([z[others], z[idx]])
        b_ub = np.hstack([m[others], m[idx] + 1.0])
        res = linprog(
            -z[idx], A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * z.shape[1], method="highs"
        )
        if res.status == 0 and -res.fun <= m[idx] + tol * max(1.0, abs(m[idx])):
            keep[idx] = False
    return np.flatnonzero(keep)


def mpc_gains(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, horizon: int = 3
) -> tuple[float, np.ndarray]:
    """``(a_gain, k)`` of the one-step MPC reference ``r_opt = a_gain r* - k . x``.

    Eq. (7) with the cost (10): unit weights on the predicted errors e[k+1..k+horizon].
    """
    n = a.shape[0]
    ca = c.copy()
    s = np.zeros(n)
    apb = b.copy()
    num_k = np.zeros(n)
    num_a = den = 0.0
    for _ in range(horizon):
        ca = ca @ a
        s = s + apb
        apb = a @ apb
        gj = c @ s
        num_k += ca * gj
        num_a += gj
        den += gj * gj
    return num_a / den, num_k / den


class NumpyGovernor:
    """The governor step of ``refgov._core.Governor`` (defaults) written with NumPy.

    Rows are normalized by ``|g|`` once, as the Rust core does, so one matrix-vector product and
    a few reductions per call remain: the fair vectorized baseline.
    """

    def __init__(
        self, a, b, c, h, g, m, *, horizon: int = 3, beta: float = 10.0, q: int = 2, r0: float = 0.0
    ) -> None:
        self.a_gain, self.k = mpc_gains(np.asarray(a), np.asarray(b), np.asarray(c), horizon)
        self.beta = beta
        g = np.asarray(g, dtype=float)
        h = np.asarray(h, dtype=float)
        m = np.asarray(m, dtype=float)
        scale = np.where(g == 0.0, 1.0, np.abs(g))
        order = np.concatenate(
            [np.flatnonzero(g > 0), np.flatnonzero(g < 0), np.flatnonzero(g == 0)]
        )
        self.np_ = int((g > 0).sum())
        self.nn = int((g < 0).sum())
        self.hn = np.ascontiguousarray((h / scale[:, None])[order])
        self.mn = (m / scale)[order]
        self.cur = NumpyGovernor._current(h[:q], g[:q], m[:q]) if q else None
        self.last_r = r0

    @staticmethod
    def _current(h, g, m):
        scale = np.where(g == 0.0, 1.0, np.abs(g))
        return h / scale[:, None], m / scale, g > 0, g < 0, g == 0

    def _interval(self, x):
        s = self.mn - self.hn @ x
        p, nn = self.np_, self.nn
        hi = s[:p].min() if p else np.inf
        lo = -s[p : p + nn].min() if nn else -np.inf
        ok = bool((s[p + nn :] >= 0).all())
        return lo, hi, ok

    def _current_interval(self, x):
        hc, mc, pos, neg, zero = self.cur
        s = mc - hc @ x
        hi = s[pos].min() if pos.any() else np.inf
        lo = -s[neg].min() if neg.any() else -np.inf
        return lo, hi, bool((s[zero] >= 0).all())

    def step(self, x: np.ndarray, r_star: float = 0.0) -> float:
        """The applied reference r (m) for the closed-loop state x and original reference r*."""
        r_opt = self.a_gain * r_star - self.k @ x
        rbar = -self.beta * r_opt
        delta = r_opt - rbar
        lo, hi, ok = self._interval(x)
        if ok and lo <= hi:
            if delta > 0:
                a_lo, a_hi = (lo - rbar) / delta, (hi - rbar) / delta
            elif delta < 0:
                a_lo, a_hi = (hi - rbar) / delta, (lo - rbar) / delta
            elif lo <= rbar <= hi:
                a_lo, a_hi = -np.inf, np.inf
            else:
                a_lo, a_hi = np.inf, -np.inf
            a_lo, a_hi = max(a_lo, 0.0), min(a_hi, 1.0)
            if a_lo <= a_hi:
                r = min(max(rbar + a_hi * delta, lo), hi)
                self.last_r = r
                return r
            r = min(max(r_opt, lo), hi)
        else:
            lo0, hi0, ok0 = self._current_interval(x)
            r = min(max(r_opt, lo0), hi0) if ok0 and lo0 <= hi0 else self.last_r
        self.last_r = r
        return r


def simulate_numpy(
    loop: PaperLoop, w: np.ndarray, governor: NumpyGovernor | None = None, r_star: float = 0.0
) -> dict[str, np.ndarray]:
    """Closed loop with separate plant and PID blocks, as ``refgov._core.simulate``.

    ``w``: disturbance force on the plant input per sample (N). Returns ``x`` (N, 4) before each
    step, ``r`` (m), ``u`` (N), ``y`` (m).
    """
    nsteps = len(w)
    xp = np.zeros(2)
    xc = np.zeros(len(loop.bc))
    xs = np.empty((nsteps, 2 + len(xc)))
    rs = np.empty(nsteps)
    us = np.empty(nsteps)
    ys = np.empty(nsteps)
    for k in range(nsteps):
        x = np.concatenate([xp, xc])
        y = loop.cp @ xp
        r = r_star if governor is None else governor.step(x, r_star)
        e = r - y
        u = loop.cc @ xc + loop.dc * e
        xs[k], rs[k], us[k], ys[k] = x, r, u, y
        xp = loop.ap @ xp + loop.bp * (u + w[k])
        xc = loop.ac @ xc + loop.bc * e
    return {"x": xs, "r": rs, "u": us, "y": ys}
