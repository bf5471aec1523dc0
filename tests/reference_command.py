"""A NumPy twin of the command governor's per-sample solve (``refgov._core.CommandGovernor``).

Independent of the Rust core's layout (the Newton matrix is rebuilt each iteration here, where
Rust updates it by rank-one terms; plain ``numpy.linalg.solve`` instead of the hand-written
Cholesky), for the parity tests in ``tests/test_command.py`` and for reading, as
``tests/reference_step.py`` is for the scalar governor's step.
"""

from __future__ import annotations

import numpy as np

from refgov.command import CommandDesign
from refgov.models import ClosedLoop

#: Doublings of the step beyond the full Newton step (Rust ``newton::MAX_GROW``).
MAX_GROW = 2

#: Misses in a row by budget-stopped solves that keep the deadline in time (Rust
#: ``deadline::BUDGET_MISSES``).
BUDGET_MISSES = 20


class NumpyCommandGovernor:
    """The per-sample solve in numpy, step for step the algorithm of the Rust core (slow;
    for tests and for reading): semismooth Newton whose matrix takes at most
    ``update_cap(rows)`` row changes per iteration (largest ``|dw| |a_i|^2`` first), a bounded
    line search that keeps the best point, and the settling-deadline search (the Newton matrix is
    rebuilt from the included weights each iteration here, where Rust updates it by rank-one
    terms)."""

    def __init__(
        self,
        design: CommandDesign,
        max_iter: int = 60,
        line_search: int = 30,
        deadline_grow: int = 0,
        deadline_hold: int = 4,
        deadline_tol: float | None = None,
    ) -> None:
        self.dz = design
        self.max_iter = max_iter
        self.line_search = line_search
        self.deadline_grow = deadline_grow
        self.deadline_hold = deadline_hold
        # The design's (refgov.command.core_governor passes it to the core the same way).
        self.deadline_tol = design.deadline_tol if deadline_tol is None else deadline_tol
        self.z = np.zeros(design.nz)
        self.plan = np.zeros(design.nz)
        self.iterations = 0
        self.status = "converged"
        self.deadline = 0
        self.last_met = True
        self.hold = 0
        self.tried = False
        self.slips = 0
        self.budget_misses = 0
        self.max_deadline = int(design.step_of.max()) + 1 if design.step_of.size else 0
        self.w = design.mu.copy()
        # The weight with which each row is in the Newton matrix (Rust ``contrib``), kept
        # across samples as in Rust.
        self.contrib = np.zeros(len(design.mu))
        self.cap = max(len(design.mu), 1)  # Rust newton::update_cap(rows)
        self.updates = 0
        self.anorm2 = np.sum(design.a**2, axis=1)
        self.held: tuple[np.ndarray, float] | None = None
        self.guarantee = "current_sample"
        self.shifted = False

    def _phi(self, z: np.ndarray, f: np.ndarray, b: np.ndarray) -> float:
        dz = self.dz
        v = np.maximum(0.0, dz.a @ z - b)
        return float(0.5 * z @ dz.h @ z + f @ z + 0.5 * np.sum(self.w * v * v))

    def _alpha(self, s: np.ndarray, hz: np.ndarray, d: np.ndarray) -> float:
        dz = self.dz
        dhd, gd, t = float(d @ dz.h @ d), float(d @ hz), dz.a @ d

        def deriv(alpha: float) -> tuple[float, float]:
            v = s + alpha * t
            on = v > 0.0
            return (
                alpha * dhd + gd + float(np.sum(self.w[on] * t[on] * v[on])),
                dhd + float(np.sum(self.w[on] * t[on] ** 2)),
            )

        pen0 = float(np.sum(self.w * np.maximum(s, 0.0) ** 2))

        def dphi(alpha: float) -> float:
            v = np.maximum(s + alpha * t, 0.0)
            return alpha * (gd + 0.5 * alpha * dhd) + 0.5 * (float(np.sum(self.w * v * v)) - pen0)

        d0, _ = deriv(0.0)
        if not d0 < 0.0:
            return 0.0
        best = (0.0, dphi(0.0))

        def keep(alpha: float) -> None:
            nonlocal best
            value = dphi(alpha)
            if value < best[1]:
                best = (alpha, value)

        lo, hi = 0.0, 1.0
        d_hi, s_hi = deriv(hi)
        keep(hi)
        grow = 0
        while d_hi < 0.0 and grow < MAX_GROW:
            lo, hi = hi, 2.0 * hi
            d_hi, s_hi = deriv(hi)
            keep(hi)
            grow += 1
        if d_hi <= 0.0:
            return best[0]
        alpha, d_a, s_a = hi, d_hi, s_hi
        for _ in range(self.line_search):
            if abs(d_a) <= 1e-13 * abs(d0):
                break
            if d_a > 0.0:
                hi = alpha
            else:
                lo = alpha
            newton = alpha - d_a / s_a if s_a > 0.0 else np.nan
            alpha = newton if lo < newton < hi else 0.5 * (lo + hi)
            if hi - lo <= 1e-15 * hi:
                break
            d_a, s_a = deriv(alpha)
            keep(alpha)
        return best[0]

    def solve(self, x: np.ndarray, r_star: float) -> np.ndarray:
        """Semismooth Newton from the warm start; returns z."""
        dz = self.dz
        f = dz.fx @ x + dz.fr * r_star
        b = dz.b0 - dz.bx @ x + dz.br * r_star
        z = self.z if np.all(np.isfinite(self.z)) else np.zeros(dz.nz)
        deadline = self.deadline
        if dz.step_of.size:
            late = (dz.step_of >= 0) & (dz.step_of >= deadline)
            self.w = np.where(late, dz.mu_late, dz.mu)
        if self.updates > 4096:
            # Rust recomputes its Newton matrix from H after this many rank-one updates.
            self.contrib[:] = 0.0
            self.updates = 0
        phi = self._phi(z, f, b)
        self.status = "budget"
        it = 0
        for it in range(1, self.max_iter + 1):  # noqa: B007 - it is reported
            s = dz.a @ z - b
            act = (s > 0.0) & (self.w > 0.0)
            hz = dz.h @ z + f
            grad = hz + dz.a[act].T @ (self.w[act] * s[act])
            # The matrix takes at most `cap` row changes per iteration, largest first.
            delta = np.where(s > 0.0, self.w, 0.0) - self.contrib
            changed = np.flatnonzero(delta != 0.0)
            pick = changed[
                np.argsort(-np.abs(delta[changed]) * self.anorm2[changed], kind="stable")[
                    : self.cap
                ]
            ]
            self.contrib[pick] += delta[pick]
            self.updates += len(pick)
            pending = len(changed) - len(pick)
            hess = dz.h + (dz.a.T * self.contrib) @ dz.a
            d = -np.linalg.solve(hess, grad)
            if -(grad @ d) <= 1e-13 * max(abs(phi), 1.0):
                if pending == 0:
                    self.status = "converged"
                    break
                continue
            alpha = self._alpha(s, hz, d)
            if not alpha > 0.0:
                self.status = "stalled"
                break
            z = z + alpha * d
            phi = self._phi(z, f, b)
            moved = np.max(np.abs(alpha * d)) <= 1e-12 * (1.0 + np.max(np.abs(z)))
            if moved and pending == 0:
                self.status = "converged"
                break
        self.iterations = it
        self.z = z
        if dz.step_of.size:
            s = dz.a @ z - b
            bad = (dz.step_of >= 0) & (s > self.deadline_tol)
            settle = int(dz.step_of[bad].max()) + 1 if np.any(bad) else 0
            met = not np.any(bad & (dz.step_of >= deadline))
            converged = self.status == "converged"
            if not met and not converged and deadline > 0 and self.budget_misses < BUDGET_MISSES:
                # The iterate is not there yet: the same deadline in time, the state as it was
                # (Rust deadline.rs).
                self.budget_misses += 1
                self.deadline = int(min(max(deadline - 1, 0), self.max_deadline))
                return z
            self.budget_misses = 0
            if met:
                self.tried, self.slips = False, 0
                tighten = 2
                if self.hold > 0:
                    self.hold -= 1
                    tighten = 1
                nxt = min(settle, deadline) - tighten
            elif self.last_met:
                self.hold = self.deadline_hold
                self.tried, self.slips = deadline > 0, 0
                nxt = deadline
            elif self.tried and converged and self.slips < self.deadline_hold:
                # Missed again right after a failed try: one sample later (Rust deadline.rs).
                self.slips += 1
                nxt = deadline
            else:
                self.tried = False
                nxt = settle - 1 + self.deadline_grow
            self.last_met = met
            self.deadline = int(min(max(nxt, 0), self.max_deadline))
        return z

    def _certified_u0(self, x: np.ndarray, r_star: float, z: np.ndarray) -> float:
        """The certified plan's first output: the solver's plan if it passes the check, else
        the held (shifted) plan if it still does, else the plan's first output clipped into
        this sample's limits (``guarantee`` "all_future" / "current_sample" / "none")."""
        dz = self.dz
        c = dz.check
        if c is None:
            self.guarantee = "current_sample"
            return float(np.clip(z[0], -dz.u_lim, dz.u_lim))
        u = z[c["block_of"]]
        res = check_plan(dz, x, u, r_star=r_star)
        if _certified(c, res):
            self.held = (np.append(u[1:], _u_next(dz, res)), res["r_c"])
            self.guarantee, self.shifted = "all_future", False
            return float(z[0])
        if self.held is not None:
            hu, hrc = self.held
            res = check_plan(dz, x, hu, r_c=hrc, r_star=r_star)
            if _certified(c, res):
                self.held = (np.append(hu[1:], _u_next(dz, res)), hrc)
                self.guarantee, self.shifted = "all_future", True
                return float(hu[0])
        self.held = None
        self.shifted = False
        lo, hi, ok = self._interval(x, r_star)
        lx = float(dz.l_row @ x)
        if lo <= hi:
            self.guarantee = "current_sample" if ok else "none"
            lo, hi = _inner(lo, hi, lx)
            u = float(np.clip(z[0], lo, hi))
            # Braking (Rust certify.rs `Brake`): the iterate's output only if braking can still
            # stop the stage within every limit from the state it leads to; with a limit already
            # broken, braking while that makes it smaller.
            if self._lead() is None:
                return u
            if ok:
                brake = not self._stops(self._next(x, u), r_star)
            else:
                brake = self._moving_out(x, r_star, u)
            if not brake:
                return u
            ub = self._brake_output(x, r_star)
            return float(np.clip(ub, lo, hi)) if np.isfinite(ub) else u
        self.guarantee = "none"
        return float(np.clip(z[0], *_inner(-dz.u_lim, dz.u_lim, lx)))

    def _interval(self, x: np.ndarray, r_star: float) -> tuple[float, float, bool]:
        """This sample's controller outputs ``[lo, hi]`` [N] that keep the rows with ``u`` in
        them, and whether the others hold at ``x`` (slack allowed)."""
        dz, c = self.dz, self.dz.check
        # This sample's rows: z = base + k u with k = dz / D.
        k = c["dz"] / dz.d
        base = c["cz"] @ x - k * float(dz.l_row @ x) + c["ez"] * r_star
        on = k != 0
        a, b = (c["lo"][on] - base[on]) / k[on], (c["hi"][on] - base[on]) / k[on]
        lo = float(np.max(np.minimum(a, b), initial=-np.inf))
        hi = float(np.min(np.maximum(a, b), initial=np.inf))
        slack = c["tol"] * np.maximum(np.abs(c["lo"]), np.abs(c["hi"]))
        inside = (base <= c["hi"] + slack) & (base >= c["lo"] - slack)
        return lo, hi, bool(np.all(inside[~on]))

    def _next(self, x: np.ndarray, u: float) -> np.ndarray:
        """The model's next state after controller output ``u`` [N] at ``x``."""
        dz, c = self.dz, self.dz.check
        return c["a"] @ x + c["b"] * (u - float(dz.l_row @ x)) / dz.d

    def _lead(self) -> tuple[int, bool] | None:
        """The braking's lead output: the first constrained output without the reference in
        it and with a state part (its index, and whether it is a position: ``ez != 0``)."""
        c = self.dz.check
        for i, (row, d, e) in enumerate(zip(c["cz"], c["dz"], c["ez"], strict=True)):
            if d == 0 and np.any(row != 0):
                return i, bool(e != 0)
        return None

    def _motion(self, x: np.ndarray) -> float:
        """The lead's motion at ``x``: a position's change over one sample with ``u = 0``, a
        speed's value (its sign is the direction of travel)."""
        lead = self._lead()
        assert lead is not None
        row = self.dz.check["cz"][lead[0]]
        return float(row @ (self._next(x, 0.0) - x)) if lead[1] else float(row @ x)

    def _brake_output(self, x: np.ndarray, r_star: float) -> float:
        """Braking's output at ``x``: the one that stops the next sample's motion (affine in
        u), within this sample's limits (nan if they admit none)."""
        lo, hi, _ = self._interval(x, r_star)
        if not lo <= hi:
            return float("nan")
        m0 = self._motion(self._next(x, 0.0))
        m1 = self._motion(self._next(x, 1.0)) - m0
        return float(np.clip(-m0 / m1, lo, hi))

    def _stops(self, x: np.ndarray, r_star: float) -> bool:
        """Whether braking from ``x`` keeps every limit until the motion turns, within N + 1
        samples."""
        s0 = self._motion(x)
        for j in range(len(self.dz.check["block_of"]) + 1):
            lo, hi, ok = self._interval(x, r_star)
            if not (ok and lo <= hi):
                return False
            s = self._motion(x)
            if s0 == 0 or (j > 0 and (s * s0 <= 0 or abs(s) <= 1e-12 * abs(s0))):
                return True
            u = self._brake_output(x, r_star)
            if not np.isfinite(u):
                return False
            x = self._next(x, u)
        return False

    def _moving_out(self, x: np.ndarray, r_star: float, u: float) -> bool:
        """With a limit broken at ``x``: the lead within its limits, or past one and moving
        further out (at rest there: the candidate output ``u`` [N] would move it out)."""
        lead = self._lead()
        assert lead is not None
        c, i = self.dz.check, lead[0]
        z = float(c["cz"][i] @ x + c["ez"][i] * r_star)
        slack = c["tol"] * max(abs(c["lo"][i]), abs(c["hi"][i]))
        s = self._motion(x)
        # At rest past it (a motion within the rounding slack): the motion the candidate
        # output starts decides (Rust certify.rs `moving_out`).
        if abs(s) <= slack:
            s = self._motion(self._next(x, u))
        if z > c["hi"][i] + slack:
            return s > slack
        if z < c["lo"][i] - slack:
            return s < -slack
        return True

    def step(self, x: np.ndarray, r_star: float) -> float:
        """The reference r [m] for this sample."""
        dz = self.dz
        z = self.solve(np.asarray(x, dtype=float), float(r_star))
        self.plan = z.copy()
        u0 = self._certified_u0(np.asarray(x, dtype=float), float(r_star), z)
        self.z = _warm_start(dz, z)
        return (u0 - float(dz.l_row @ x)) / dz.d


def _warm_start(dz: CommandDesign, z: np.ndarray) -> np.ndarray:
    """The next sample's warm start (Rust governor.rs ``warm_start``): with certification data,
    the plan one sample on projected onto the blocks, each block's value the mean of the
    shifted plan over its samples; without, the leading one-sample blocks shifted by one."""
    out = z.copy()
    if dz.check is None:
        ones = next((k for k, bl in enumerate(dz.blocks) if bl != 1), len(dz.blocks))
        if ones > 1:
            out[: ones - 1] = z[1:ones]
        return out
    block_of = np.asarray(dz.check["block_of"], dtype=int)
    # The plan per horizon sample, one sample on (the last sample's value held).
    shifted = z[block_of[np.minimum(np.arange(1, len(block_of) + 1), len(block_of) - 1)]]
    for k in np.unique(block_of):
        out[k] = float(np.mean(shifted[block_of == k]))
    return out


def _inner(lo: float, hi: float, lx: float) -> tuple[float, float]:
    """``[lo, hi]`` narrowed by the rounding of the applied output ``L x + D r`` (Rust
    governor.rs ``inner``)."""
    big = max(abs(v) if np.isfinite(v) else 0.0 for v in (lo, hi))
    margin = 8.0 * np.finfo(float).eps * (abs(lx) + big)
    return (lo + margin, hi - margin) if hi - lo > 2.0 * margin else (lo, hi)


def simulate_numpy(
    cl: ClosedLoop,
    gov: NumpyCommandGovernor,
    w: np.ndarray,
    r_star: float = 0.0,
) -> dict[str, np.ndarray]:
    """Closed-loop run of the numpy governor (same dict keys as ``refgov._core.simulate``)."""
    n_s = len(w)
    x = np.zeros(cl.n)
    out = {k: np.zeros(n_s) for k in ("r", "u", "y", "iterations")}
    xs = np.zeros((n_s, cl.n))
    for k in range(n_s):
        xs[k] = x
        r = gov.step(x, r_star)
        u = float(cl.l @ x + cl.d * r)
        out["r"][k], out["u"][k], out["y"][k] = r, u, float(cl.c @ x)
        out["iterations"][k] = gov.iterations
        x = cl.a @ x + cl.b * r + cl.bw * w[k]
    out["x"] = xs
    return out


def check_plan(
    design: CommandDesign,
    x: np.ndarray,
    u: np.ndarray,
    r_c: float | None = None,
    r_star: float = 0.0,
) -> dict[str, object]:
    """The certification check in NumPy, written from its definition: simulate the plan ``u``
    (N,) from ``x`` on the model, return each horizon sample's worst excess over the limits
    (``excess``, (N,), scaled by the limit), the terminal interval ``(lo, hi)`` of constant
    references at ``x_N`` and the ``r_c`` chosen (given, or the admissible one nearest r*)."""
    c = design.check
    assert c is not None
    xs = np.asarray(x, dtype=float).copy()
    excess = np.zeros(len(u))
    scale = np.maximum(np.abs(c["lo"]), np.abs(c["hi"]))
    for j, uj in enumerate(u):
        r = (uj - design.l_row @ xs) / design.d
        z = c["cz"] @ xs + c["dz"] * r + c["ez"] * r_star
        excess[j] = float(np.max(np.maximum(z - c["hi"], c["lo"] - z) / scale))
        xs = c["a"] @ xs + c["b"] * r
    # A new plan (r_c not given) may use 1e-3 of the terminal slack, a held one all of it (the
    # slack band is not invariant; Rust certify.rs NEW_PLAN_SLACK).
    share = 1e-3 if r_c is None else 1.0
    rhs = c["tm"] + c["te"] * r_star - c["th"] @ xs + share * c["terminal_tol"] * np.abs(c["tm"])
    g = c["tg"]
    hi = float(np.min(rhs[g > 0] / g[g > 0], initial=np.inf))
    lo = float(np.max(rhs[g < 0] / g[g < 0], initial=-np.inf))
    if r_c is None:
        r_c = float(np.clip(r_star, lo, hi)) if lo <= hi else float("nan")
    ok_zero = bool(np.all(rhs[g == 0] >= 0))
    return {"excess": excess, "lo": lo, "hi": hi, "r_c": r_c, "x_n": xs, "terminal_ok": ok_zero}


def _certified(c: dict, res: dict) -> bool:
    """Every horizon row within ``tol`` of its limit and ``r_c`` in the terminal interval."""
    rc = res["r_c"]
    return bool(
        np.max(res["excess"]) <= c["tol"]
        and res["terminal_ok"]
        and np.isfinite(rc)
        and res["lo"] <= rc <= res["hi"]
    )


def _u_next(design: CommandDesign, res: dict) -> float:
    """The terminal mode's first output ``L x_N + D r_c`` (the shifted plan's last entry)."""
    return float(design.l_row @ res["x_n"] + design.d * res["r_c"])
