"""Performance metrics of an impulse response, with the intersample path (SI units).

Settling time (FACTS.md): the time from the impulse (t = 0, the start of sample 0) to the last
instant at which ``|r* - y(t)| >= tol`` (tol = 1 um by default), with y(t) evaluated *between*
samples too, because the plant is continuous:

* rigid body ``1/(M s^2)``: within sample k the force ``F_k = u_k + w_k`` is constant (ZOH), so
  ``y(t_k + tau) = p_k + v_k tau + F_k tau^2 / (2 M)`` exactly; the last crossing is a root of
  a quadratic;
* a general plant with a continuous model: the exact ZOH response on a fine sub-grid of each
  sample (``expm``), the crossing located by linear interpolation on that grid;
* a plant known only in discrete time: sample resolution.

A run whose error is still at or above tol during its last sample never settled: ``None``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import scipy.signal as sig

from refgov.models import Plant

__all__ = ["Metrics", "evaluate", "intersample_error", "settling_time"]


@dataclass(frozen=True)
class Metrics:
    """Summary of one run: settling time [s] (None: never settled), peak |e| [m] (intersample),
    max |u| [N] over the samples (the controller output actually applied)."""

    settling_s: float | None
    peak_error_m: float
    max_abs_u: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {
            "settling_s": self.settling_s,
            "peak_error_m": self.peak_error_m,
            "max_abs_u": self.max_abs_u,
        }


def _rigid_segments(
    plant: Plant, xp: np.ndarray, force: np.ndarray, r_star: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-sample coefficients of ``e(tau) = c0 + c1 tau + c2 tau^2``, ``tau in [0, Ts]``."""
    assert plant.mass is not None
    c0 = r_star - xp[:, 0]
    c1 = -xp[:, 1]
    c2 = -force / (2.0 * plant.mass)
    return c0, c1, c2


def _rigid_peak(c0: np.ndarray, c1: np.ndarray, c2: np.ndarray, ts: float) -> np.ndarray:
    """Max |e| over each sample interval (endpoints and the parabola's vertex)."""
    e0 = np.abs(c0)
    e1 = np.abs(c0 + c1 * ts + c2 * ts * ts)
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = np.where(c2 != 0.0, -c1 / (2.0 * c2), -1.0)
    inside = (tv > 0.0) & (tv < ts)
    ev = np.where(inside, np.abs(c0 + c1 * tv + c2 * tv * tv), 0.0)
    peak: np.ndarray = np.maximum(np.maximum(e0, e1), ev)
    return peak


def _last_crossing_quadratic(c0: float, c1: float, c2: float, ts: float, tol: float) -> float:
    """Largest tau in [0, Ts] with |c0 + c1 tau + c2 tau^2| >= tol (one exists)."""
    best = 0.0
    for level in (tol, -tol):
        roots = np.roots([c2, c1, c0 - level]) if (c2 != 0.0 or c1 != 0.0) else np.array([])
        for rt in np.atleast_1d(roots):
            if abs(rt.imag) <= 1e-12 * ts and -1e-15 <= rt.real <= ts * (1 + 1e-12):
                best = max(best, min(max(rt.real, 0.0), ts))
    # Exact-at-endpoint case (no root found by rounding): the interval's start violates.
    if abs(c0 + c1 * best + c2 * best * best) < tol * (1 - 1e-9) and best == 0.0:
        return 0.0
    return best


def intersample_error(
    plant: Plant,
    xp: np.ndarray,
    force: np.ndarray,
    r_star: float | np.ndarray = 0.0,
    sub: int = 50,
) -> tuple[np.ndarray, np.ndarray]:
    """``(t, e)`` on a sub-grid of ``sub`` points per sample (exact ZOH response).

    Args:
        plant: the plant (its continuous model or mass is used; discrete-only -> samples).
        xp: (N, np) plant state at the start of each sample.
        force: (N,) total plant input over each sample, ``u + w`` [N].
        r_star: original reference [m], scalar or (N,).
        sub: points per sample (the sample instant itself included, the next one excluded).
    """
    xp = np.asarray(xp, dtype=float)
    force = np.asarray(force, dtype=float)
    n_s = xp.shape[0]
    r = np.broadcast_to(np.asarray(r_star, dtype=float), (n_s,))
    ts = plant.ts
    taus = np.arange(sub) * ts / sub
    if plant.continuous is None and plant.mass is None:
        t = np.arange(n_s) * ts
        return t, r - xp @ plant.cp
    if plant.mass is not None:
        c0, c1, c2 = _rigid_segments(plant, xp, force, r)
        e = c0[:, None] + c1[:, None] * taus + c2[:, None] * taus**2
    else:
        # Not None here: the discrete-only and the mass cases returned above.
        a, b, c = cast(tuple[np.ndarray, np.ndarray, np.ndarray], plant.continuous)
        y = np.empty((n_s, sub))
        for j, tau in enumerate(taus):
            if tau == 0.0:
                y[:, j] = xp @ c
                continue
            ad, bd, _, _, _ = sig.cont2discrete(
                (a, b[:, None], c[None, :], np.zeros((1, 1))), tau, method="zoh"
            )
            y[:, j] = (xp @ ad.T + force[:, None] * bd.ravel()) @ c
        e = r[:, None] - y
    t = (np.arange(n_s)[:, None] * ts + taus).ravel()
    return t, e.ravel()


def settling_time(
    plant: Plant,
    xp: np.ndarray,
    force: np.ndarray,
    r_star: float | np.ndarray = 0.0,
    tol: float = 1e-6,
    intersample: bool = True,
    sub: int = 50,
) -> float | None:
    """Last instant [s] with ``|r* - y(t)| >= tol``; 0 if never; None if not settled by the end.

    ``intersample=False`` gives the sample-resolution figure (time of the first sample after
    the last violating one) for comparison.
    """
    xp = np.asarray(xp, dtype=float)
    force = np.asarray(force, dtype=float)
    n_s = xp.shape[0]
    if n_s == 0:
        return None
    if not (np.all(np.isfinite(xp)) and np.all(np.isfinite(force))):
        return None
    r = np.broadcast_to(np.asarray(r_star, dtype=float), (n_s,))
    ts = plant.ts
    if not intersample or (plant.mass is None and plant.continuous is None):
        e = np.abs(r - xp @ plant.cp)
        bad = np.nonzero(e >= tol)[0]
        if bad.size == 0:
            return 0.0
        if bad[-1] == n_s - 1:
            return None
        return float((bad[-1] + 1) * ts)
    if plant.mass is not None:
        c0, c1, c2 = _rigid_segments(plant, xp, force, r)
        peak = _rigid_peak(c0, c1, c2, ts)
        bad = np.nonzero(peak >= tol)[0]
        if bad.size == 0:
            return 0.0
        k = int(bad[-1])
        if k == n_s - 1:
            return None
        return float(k * ts + _last_crossing_quadratic(c0[k], c1[k], c2[k], ts, tol))
    t, e = intersample_error(plant, xp, force, r, sub=sub)
    ae = np.abs(e)
    bad = np.nonzero(ae >= tol)[0]
    if bad.size == 0:
        return 0.0
    j = int(bad[-1])
    if j >= ae.size - sub:
        return None
    # Linear interpolation of the crossing between grid points j and j + 1.
    frac = (ae[j] - tol) / (ae[j] - ae[j + 1]) if ae[j] != ae[j + 1] else 0.0
    return float(t[j] + frac * (t[j + 1] - t[j]))


def evaluate(
    plant: Plant,
    result: dict[str, np.ndarray],
    w: np.ndarray,
    r_star: float | np.ndarray = 0.0,
    tol: float = 1e-6,
) -> Metrics:
    """Metrics of a ``refgov._core.simulate`` result (``x``, ``u`` arrays) for disturbance w."""
    xp = np.asarray(result["x"])[:, : plant.n]
    u = np.asarray(result["u"], dtype=float)
    force = u + np.asarray(w, dtype=float)
    settle = settling_time(plant, xp, force, r_star, tol)
    if plant.mass is not None and np.all(np.isfinite(xp)) and np.all(np.isfinite(force)):
        r = np.broadcast_to(np.asarray(r_star, dtype=float), (xp.shape[0],))
        peak = float(np.max(_rigid_peak(*_rigid_segments(plant, xp, force, r), plant.ts)))
    else:
        _, e = intersample_error(plant, xp, force, r_star)
        peak = float(np.max(np.abs(e))) if np.all(np.isfinite(e)) else float("inf")
    max_u = float(np.max(np.abs(u))) if np.all(np.isfinite(u)) else float("inf")
    return Metrics(settling_s=settle, peak_error_m=peak, max_abs_u=max_u)
