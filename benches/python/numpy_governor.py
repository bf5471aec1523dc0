"""The NumPy baseline of the speed comparison: one governor step and a Python closed loop.

This is what a user without the Rust core would write: the same governor step as
``refgov._core.Governor.step`` (sign-aware alpha, ``fallback="nearest"``, ``rbar="scaled"``),
vectorized over the constraint rows, and the same closed loop as ``refgov._core.simulate``
(plant and PID as separate discrete blocks) as a Python loop. The models and rows come from
``refgov.models`` and ``refgov.admissible``; the independent verification twin of the step
(all policies) is ``tests/reference_step.py``.

Units: SI (m, s, N, kg). Closed-loop state ``x = [position, velocity, x_c1, x_c2]``.
"""

from __future__ import annotations

import numpy as np

from refgov.models import ClosedLoop


def mpc_gains(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, horizon: int
) -> tuple[float, np.ndarray]:
    """``(a_gain, k)`` of ``r_opt = a_gain r* - k . x`` (paper eq. (7), unit weights)."""
    n = a.shape[0]
    num_k = np.zeros(n)
    num_a = den = 0.0
    ca = c.copy()
    s = np.zeros(n)
    apb = b.copy()
    for _ in range(horizon):
        ca = ca @ a
        s = s + apb
        apb = a @ apb
        gj = float(c @ s)
        num_k += gj * ca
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
    loop: ClosedLoop, w: np.ndarray, governor: NumpyGovernor | None = None, r_star: float = 0.0
) -> dict[str, np.ndarray]:
    """Closed loop with separate plant and PID blocks, as ``refgov._core.simulate``.

    ``w``: disturbance force on the plant input per sample (N). Returns ``x`` (N, 4) before each
    step, ``r`` (m), ``u`` (N), ``y`` (m).
    """
    blk = loop.sim_blocks()
    ap, bp, cp = blk["ap"], blk["bp"], blk["cp"]
    ac, bc, cc, dc = blk["ac"], blk["bc"], blk["cc"], blk["dc"]
    nsteps = len(w)
    xp = np.zeros(2)
    xc = np.zeros(len(bc))
    xs = np.empty((nsteps, 2 + len(xc)))
    rs = np.empty(nsteps)
    us = np.empty(nsteps)
    ys = np.empty(nsteps)
    for k in range(nsteps):
        x = np.concatenate([xp, xc])
        y = cp @ xp
        r = r_star if governor is None else governor.step(x, r_star)
        e = r - y
        u = cc @ xc + dc * e
        xs[k], rs[k], us[k], ys[k] = x, r, u, y
        xp = ap @ xp + bp * (u + w[k])
        xc = ac @ xc + bc * e
    return {"x": xs, "r": rs, "u": us, "y": ys}
