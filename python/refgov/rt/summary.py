"""What a loop run achieved: settling at sample resolution, the control summary (max |u|,
samples above the limit) and the timing percentiles (SI units: s, N, ns)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from refgov import _core


def settling_samples(
    y: np.ndarray, ts: float, tol: float = 1e-6, r_star: float = 0.0
) -> float | None:
    """Settling time [s] at sample resolution: from the start of sample 0 to the sample after
    the last one with ``|r* - y| >= tol`` (what an encoder log shows); 0 if never, None if not
    settled by the end. NaN samples (skipped periods) count as unsettled.

    Computed by ``refgov_rt::report::settling`` (the standalone runner's, too)."""
    return _core.settling_samples(np.ascontiguousarray(y, dtype=float), ts, tol, r_star)


def control_summary(
    trace: dict[str, Any],
    ts: float,
    *,
    u_lim: float = 6.0,
    tol: float = 1e-6,
    every: int | None = None,
    first: int = 0,
) -> dict[str, Any]:
    """Settling (encoder samples and true position), max |u| / u_lim and samples above the
    limit; with an impulse train, per impulse (first, median, max).

    Computed by ``refgov_rt::report::control``, the one definition the standalone runner
    (``target/release/refgov-rt``) writes into its JSON too."""

    def arr(key: str) -> np.ndarray:
        return np.ascontiguousarray(trace[key], dtype=float)

    status = np.ascontiguousarray(trace["status"], dtype=np.uint8)
    return dict(
        _core.control_summary(
            arr("y"),
            arr("pos_true"),
            arr("u"),
            status,
            ts,
            u_lim=u_lim,
            tol=tol,
            every=every,
            first=first,
        )
    )


def timing_summary(latency_ns: np.ndarray, compute_ns: np.ndarray) -> dict[str, Any]:
    """min / median / p99 / p99.9 / max (nearest rank, as in Rust) of executed cycles [ns]."""

    def stats(v: np.ndarray) -> dict[str, float]:
        v = np.sort(np.asarray(v, dtype=float))
        if v.size == 0:
            return {k: math.nan for k in ("min", "median", "p99", "p999", "max", "mean")}

        def pct(p: float) -> float:
            rank = int(math.ceil(p / 100.0 * v.size - 1e-9))
            return float(v[min(max(rank, 1), v.size) - 1])

        return {
            "min": float(v[0]),
            "median": pct(50.0),
            "p99": pct(99.0),
            "p999": pct(99.9),
            "max": float(v[-1]),
            "mean": float(np.mean(v)),
            "count": int(v.size),
        }

    return {"wake_latency_ns": stats(latency_ns), "compute_ns": stats(compute_ns)}


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj
