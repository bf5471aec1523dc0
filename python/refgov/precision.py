"""Certified single precision for the scalar governor (the paper's Proposed 2), docs/precision.md.

A target whose FPU is single precision runs the same step in f32
(:class:`refgov._core.GovernorF32`). Rounding must not break the promise, so the design
tightens every row ``h x + g r <= m`` by a bound on the f32 rounding error of the row product
(computed in f32 in the core's order), of the stored rows (rounded to f32) and of the state
(rounded to f32 on input), valid for every state in a box ``|x_j| <= X_j``; the box is then an
input limit of the f32 step (a state outside it is invalid input). This module:

* chooses the box from the design's own responses (:func:`state_box`),
* builds the f32 governor (:func:`build_governor_f32`; the tightening itself is computed once,
  in the Rust core, ``refgov_core::precision::certify_f32``),
* re-checks the rounded design in exact rational arithmetic (:func:`verify_f32`: the stored f32
  rows, the stored box and the bound, with no rounding anywhere), and
* reports the tightening per row group (:func:`tightening_table`) and its settling cost
  (:func:`settling_cost`).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any, Literal

import numpy as np

from refgov._core import GovernorF32, simulate
from refgov.admissible import AdmissibleSet
from refgov.design import build_governor
from refgov.models import ClosedLoop, ParameterError

__all__ = [
    "DEFAULT_BOX_MARGIN",
    "build_governor_f32",
    "settling_cost",
    "state_box",
    "tightening_table",
    "verify_f32",
]

#: The box is this many times the largest |x_j| of the design's own impulse responses.
DEFAULT_BOX_MARGIN = 10.0

_U = Fraction(1, 2**24)
_TINY = Fraction(1, 2**149)


def state_box(
    cl: ClosedLoop,
    rows: AdmissibleSet,
    impulse: float,
    *,
    margin: float = DEFAULT_BOX_MARGIN,
    travel: float = 0.0,
    horizon: int = 3,
    beta: float = 10.0,
    duration: float = 3.0,
) -> np.ndarray:
    """The certified operating range ``X`` (n,) of the f32 step, in the states' units.

    ``margin`` times the largest ``|x_j|`` over the design's impulse response (``impulse`` N
    on the first sample, ``duration`` s) without a governor and with the f64 governor, plus
    ``|x_ss_j| travel`` for references and set points up to ``travel`` m away from 0 (``x_ss``
    the steady state per unit reference). A state outside this box is invalid input for the
    f32 step, so choose ``margin`` and ``travel`` to cover the operating range.

    Raises:
        ParameterError: a nonpositive margin, a negative travel, or a state that neither the
            impulse nor the travel excites (give a nonzero impulse or travel).
    """
    if not (np.isfinite(margin) and margin > 0.0):
        raise ParameterError("f32_margin", f"must be a positive finite number, got {margin!r}")
    if not (np.isfinite(travel) and travel >= 0.0):
        raise ParameterError("f32_travel", f"must be a finite number >= 0, got {travel!r}")
    steps = max(10, int(round(duration / cl.ts)))
    w = np.zeros(steps)
    w[0] = float(impulse)
    env = np.zeros(cl.n)
    for gov in (None, build_governor(cl, rows, horizon=horizon, beta=beta)):
        tr = simulate(**cl.sim_blocks(), w=w, r_star=0.0, governor=gov)
        env = np.maximum(env, np.max(np.abs(np.asarray(tr["x"])), axis=0))
    x_ss = np.linalg.solve(np.eye(cl.n) - cl.a, cl.b)
    box = margin * env + np.abs(x_ss) * travel
    if not np.all(box > 0.0):
        raise ParameterError(
            "impulse",
            "the f32 state box needs every state excited: give a nonzero impulse or f32 travel",
        )
    return box


def build_governor_f32(
    cl: ClosedLoop,
    rows: AdmissibleSet,
    x_box: Any,
    *,
    horizon: int = 3,
    weights: Any | None = None,
    beta: float = 10.0,
    rbar: Literal["scaled", "previous"] = "scaled",
    alpha_rule: Literal["sign_aware", "literal", "positive_only"] = "sign_aware",
    fallback: Literal["nearest", "hold", "rbar"] = "nearest",
    r0: float = 0.0,
) -> GovernorF32:
    """The single-precision governor of ``cl`` on ``rows`` certified for ``|x| <= x_box``.

    Same arguments as :func:`refgov.design.build_governor`, plus ``x_box`` (n,). Raises
    ``ValueError`` when the box is too large for single precision on some row.
    """
    h, g, m = rows.governor_rows()
    return GovernorF32(
        cl.a,
        cl.b,
        cl.c,
        h,
        g,
        m,
        np.asarray(x_box, dtype=float),
        horizon=int(horizon),
        weights=weights,
        beta=float(beta),
        rbar=rbar,
        alpha_rule=alpha_rule,
        fallback=fallback,
        current_rows=rows.q,
        r0=float(r0),
    )


def _gamma(k: int) -> Fraction:
    return k * _U / (1 - k * _U)


def verify_f32(rows: AdmissibleSet, gov: GovernorF32) -> dict[str, Any]:
    """Exact re-check of the rounded design (rational arithmetic, no rounding anywhere).

    For every row, with the f32 data the step stores (``h32, g32, m32``, box ``X``) and the
    f64 design row (``h, g, m``, taken as exact): ``g32 = sign(g)`` and

        m32 + gamma_{n+1} (|m32| + sum_j |h32_j| X_j) + n 2^-149
            + sum_j |h32_j - h_j/|g|| X_j + sum_j |h_j/|g|| (u/(1-u) X_j + 2^-150)  <=  m/|g|,

    so for every true state with ``|fl32(x)| <= X`` the slack the f32 step computes is at most
    the design's exact slack (docs/precision.md). Returns ``ok``, the number of rows that fail,
    the smallest exact spare (``m/|g| - m32 - bound``, in the rows' units) and the largest
    relative tightening.

    Raises:
        ValueError: the governor's rows do not match ``rows`` in shape.
    """
    h, g, m = rows.governor_rows()
    h32, g32, m32 = gov.rows_f32()
    box = [Fraction(float(v)) for v in gov.x_box]
    if h32.shape != h.shape:
        raise ValueError(f"governor rows {h32.shape} do not match the design's {h.shape}")
    n = h.shape[1]
    gam = _gamma(n + 1)
    state_err = [_U / (1 - _U) * x + _TINY / 2 for x in box]
    failures, spare_min, rel_max = 0, None, 0.0
    for li in range(h.shape[0]):
        gl = Fraction(float(g[li]))
        s = abs(gl) if gl != 0 else Fraction(1)
        sign = (gl > 0) - (gl < 0)
        if float(g32[li]) != float(sign):
            failures += 1
            continue
        mh = Fraction(float(m[li])) / s
        ms = Fraction(float(m32[li]))
        bound = n * _TINY
        sum_abs = abs(ms)
        for j in range(n):
            hh = Fraction(float(h[li, j])) / s
            hs = Fraction(float(h32[li, j]))
            sum_abs += abs(hs) * box[j]
            bound += abs(hs - hh) * box[j] + abs(hh) * state_err[j]
        bound += gam * sum_abs
        spare = (mh - ms - bound) * s
        if spare < 0:
            failures += 1
        spare_min = spare if spare_min is None else min(spare_min, spare)
        rel_max = max(rel_max, float((mh - ms) / mh))
    return {
        "ok": failures == 0,
        "failures": failures,
        "rows": int(h.shape[0]),
        "min_spare": float(spare_min) if spare_min is not None else None,
        "max_relative_tightening": rel_max,
    }


def tightening_table(rows: AdmissibleSet, gov: GovernorF32) -> list[dict[str, Any]]:
    """The tightening per row group: one entry per prediction step i (the q rows of step i),
    with the largest absolute tightening (rows' units, N for a force limit) and its ratio to
    the limit m; steady-state rows (index -1) form their own group."""
    margin = np.asarray(gov.margin)
    out: list[dict[str, Any]] = []
    groups: dict[int, list[int]] = {}
    for li, idx in enumerate(rows.index):
        groups.setdefault(int(idx) // rows.q if idx >= 0 else -1, []).append(li)
    for i, members in sorted(groups.items(), key=lambda kv: (kv[0] < 0, kv[0])):
        k = int(members[int(np.argmax(margin[members]))])
        out.append(
            {
                "step": i,
                "rows": len(members),
                "max_tightening": float(margin[k]),
                "max_relative": float(margin[k] / rows.m[k]),
            }
        )
    return out


def settling_cost(
    cl: ClosedLoop,
    rows: AdmissibleSet,
    gov32: GovernorF32,
    impulse: float,
    *,
    horizon: int = 3,
    beta: float = 10.0,
    duration: float = 3.0,
    tol: float = 1e-6,
) -> dict[str, Any]:
    """Settling of the impulse response with the f64 governor and with the f32 one (the loop
    in f64 both times, ``refgov reproduce``'s metric), and the largest |u| of each [N]."""
    from refgov.metrics import evaluate

    steps = max(10, int(round(duration / cl.ts)))
    w = np.zeros(steps)
    w[0] = float(impulse)
    out: dict[str, Any] = {}
    for key, gov in (("f64", build_governor(cl, rows, horizon=horizon, beta=beta)), ("f32", gov32)):
        tr = simulate(**cl.sim_blocks(), w=w, r_star=0.0, governor=gov)
        met = evaluate(cl.plant, tr, w, 0.0, tol=tol)
        out[key] = {"settling_s": met.settling_s, "max_abs_u": met.max_abs_u}
    s64, s32 = out["f64"]["settling_s"], out["f32"]["settling_s"]
    out["delta_s"] = None if s64 is None or s32 is None else s32 - s64
    return out
