"""A pure-NumPy implementation of the governor step, written from the paper's formulas.

It is deliberately independent of the Rust core's layout: it divides row by row
(eq. (21)-(22) with the denominator's sign respected) instead of normalizing rows, and it forms
the MPC prediction from powers of A instead of a reduced gain vector. The parity tests compare
the two; the benchmarks use it as "what a user would otherwise write".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STATUS = ("admissible", "fallback", "invalid_input", "inadmissible")
GUARANTEE = ("all_future", "current_sample", "none")
LIMIT = 1e150


@dataclass
class ReferenceGovernor:
    """NumPy twin of ``refgov._core.Governor`` (same arguments, same decisions)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    h: np.ndarray
    g: np.ndarray
    m: np.ndarray
    horizon: int = 3
    weights: np.ndarray | None = None
    beta: float = 10.0
    rbar: str = "scaled"
    target: str = "r_opt"
    alpha_rule: str = "sign_aware"
    fallback: str = "nearest"
    current_rows: int = 2
    r0: float = 0.0

    def __post_init__(self) -> None:
        n = self.a.shape[0]
        w = np.ones(self.horizon) if self.weights is None else np.asarray(self.weights, float)
        p, gains = [], []
        a_pow = np.eye(n)
        s = np.zeros(n)
        for _ in range(self.horizon):
            s = s + a_pow @ self.b
            a_pow = a_pow @ self.a
            p.append(self.c @ a_pow)
            gains.append(self.c @ s)
        self.p = np.array(p)  # rows C A^j, j = 1..i
        self.gains = np.array(gains)  # C sum_{m<j} A^m B
        self.w = w
        self.last_r = float(self.r0)

    def r_opt(self, x: np.ndarray, r_star: float) -> float:
        """Minimizer of sum_j w_j (r* - C A^j x - G_j r)^2 (eq. (7))."""
        resid = r_star - self.p @ x
        return float(np.sum(self.w * self.gains * resid) / np.sum(self.w * self.gains**2))

    def interval(self, x: np.ndarray, rows: slice = slice(None)) -> tuple[float, float, bool]:
        """(lo, hi, fixed_ok) of the admissible constant references at x over the given rows."""
        h, g, m = self.h[rows], self.g[rows], self.m[rows]
        slack = m - h @ x
        pos, neg, zero = g > 0, g < 0, g == 0
        hi = np.min(slack[pos] / g[pos], initial=np.inf)
        lo = np.max(slack[neg] / g[neg], initial=-np.inf)
        return float(lo), float(hi), bool(np.all(slack[zero] >= 0))

    def _contains(self, x: np.ndarray, r: float, rows: slice = slice(None)) -> bool:
        lo, hi, ok = self.interval(x, rows)
        return ok and lo <= r <= hi

    def _guarantee(self, x: np.ndarray, r: float) -> str:
        if self._contains(x, r):
            return "all_future"
        if self._contains(x, r, slice(0, self.current_rows)):
            return "current_sample"
        return "none"

    def step(self, x: np.ndarray, r_star: float) -> tuple[float, float, float, str, str]:
        """(r, alpha, r_opt, status, guarantee) for state x and original reference r_star."""
        x = np.asarray(x, dtype=float)
        bad = (
            x.shape != (self.a.shape[0],)
            or not np.all(np.isfinite(x))
            or not np.isfinite(r_star)
            or np.max(np.abs(x), initial=0.0) > LIMIT
            or abs(r_star) > LIMIT
        )
        if bad:
            return self.last_r, 0.0, self.last_r, "invalid_input", "none"
        r_opt = self.r_opt(x, r_star)
        rbar = -self.beta * r_opt if self.rbar == "scaled" else self.last_r
        # The blend's alpha = 1 end: the paper's r_opt or (classic governor) r* itself.
        t = r_opt if self.target == "r_opt" else float(r_star)
        delta = t - rbar
        lo, hi, fixed_ok = self.interval(x)
        if self.alpha_rule == "sign_aware":
            out = self._sign_aware(x, t, rbar, delta, lo, hi, fixed_ok)
        else:
            # Per-row ratios of eq. (22): (m - h x - g rbar) / (g delta), zero denominators skipped.
            num = self.m - self.h @ x - self.g * rbar
            den = self.g * delta
            keep = den > 0 if self.alpha_rule == "positive_only" else den != 0
            ratio = np.min(num[keep] / den[keep], initial=np.inf)
            alpha = min(1.0, ratio)
            if self.alpha_rule == "positive_only":
                alpha = max(0.0, alpha)
            r = t if alpha == 1.0 else rbar + alpha * delta
            guarantee = self._guarantee(x, r)
            status = "admissible" if guarantee == "all_future" else "inadmissible"
            out = (r, alpha, t, status, guarantee)
        out = (out[0], out[1], r_opt, out[3], out[4])
        self.last_r = out[0]
        return out

    def _sign_aware(self, x, r_opt, rbar, delta, lo, hi, fixed_ok):
        # r_opt here is the blend's alpha = 1 end (r_opt or r*).
        if fixed_ok and lo <= hi:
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
                r = r_opt if a_hi == 1.0 else rbar + a_hi * delta
                return min(max(r, lo), hi), a_hi, r_opt, "admissible", "all_future"
        if self.fallback == "nearest":
            if fixed_ok and lo <= hi:
                r = min(max(r_opt, lo), hi)
            else:
                lo0, hi0, ok0 = self.interval(x, slice(0, self.current_rows))
                r = min(max(r_opt, lo0), hi0) if ok0 and lo0 <= hi0 else self.last_r
        elif self.fallback == "hold":
            r = self.last_r
        else:
            r = rbar
        alpha = (r - rbar) / delta if delta != 0 else 0.0
        alpha = alpha if np.isfinite(alpha) else 0.0
        return r, alpha, r_opt, "fallback", self._guarantee(x, r)
