"""Building the Rust governor (:class:`refgov._core.Governor`) from the offline design.

The per-sample work lives in Rust; this module only hands it the closed loop ``(A, B, C)`` and
the admissible-set rows in the layout ``docs/CONTRACT.md`` fixes (the first ``q`` rows are the
current sample's, so the ``"nearest"`` fallback can fall back to them).
"""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np

from refgov._core import Governor
from refgov.admissible import AdmissibleSet
from refgov.models import ClosedLoop

__all__ = ["PredictionOptions", "build_governor", "governor_kwargs"]


class PredictionOptions(TypedDict):
    """The prediction options of :func:`build_governor` (``horizon`` in samples, ``beta``) as
    a dict, for passing on with ``**`` next to the other options."""

    horizon: int
    beta: float


def governor_kwargs(
    cl: ClosedLoop,
    rows: AdmissibleSet | None = None,
    *,
    horizon: int = 3,
    weights: Any | None = None,
    beta: float = 10.0,
    rbar: str = "scaled",
    target: str = "r_opt",
    alpha_rule: str = "sign_aware",
    fallback: str = "nearest",
    r0: float = 0.0,
) -> dict[str, Any]:
    """Keyword arguments of :class:`refgov._core.Governor` (and of the bundle writer
    ``refgov._core.write_scalar_bundle``) for closed loop ``cl`` and rows ``rows``; the
    arguments are those of :func:`build_governor`."""
    if rows is None:
        h = np.zeros((0, cl.n))
        g = np.zeros(0)
        m = np.zeros(0)
        q = 0
    else:
        h, g, m = rows.governor_rows()
        q = rows.q
    return {
        "a": cl.a,
        "b": cl.b,
        "c": cl.c,
        "h": h,
        "g": g,
        "m": m,
        "horizon": int(horizon),
        "weights": weights,
        "beta": float(beta),
        "rbar": rbar,
        "target": target,
        "alpha_rule": alpha_rule,
        "fallback": fallback,
        "current_rows": q,
        "r0": float(r0),
    }


def build_governor(
    cl: ClosedLoop,
    rows: AdmissibleSet | None = None,
    *,
    horizon: int = 3,
    weights: Any | None = None,
    beta: float = 10.0,
    rbar: str = "scaled",
    target: str = "r_opt",
    alpha_rule: str = "sign_aware",
    fallback: str = "nearest",
    r0: float = 0.0,
) -> Governor:
    """The governor for closed loop ``cl`` and constraint rows ``rows``.

    Args:
        cl: closed loop; ``x = [x_p, x_c]``.
        rows: admissible-set rows; ``None`` builds the unconstrained one (zero rows, so the
            governor returns ``r_opt``: the paper's Proposed 1).
        horizon: prediction horizon i >= 1 (samples).
        weights: (horizon,) nonnegative weights on the predicted errors (default ones).
        beta: ``rbar = -beta r_opt`` for ``rbar="scaled"`` (the paper: 10).
        rbar: ``"scaled"`` (the paper) or ``"previous"`` (the last applied reference).
        target: the alpha = 1 end of the blend: ``"r_opt"`` (the paper's MPC reference) or
            ``"r_star"`` (the requested reference itself). ``target="r_star",
            rbar="previous"`` is the classic scalar reference governor of Gilbert and
            Kolmanovsky, ``v_k = v_{k-1} + kappa_k (r* - v_{k-1})`` with the largest admissible
            ``kappa_k`` in [0, 1] (reported as ``alpha``); see docs/governors.md.
        alpha_rule: ``"sign_aware"`` | ``"literal"`` (eq. (22) as printed) | ``"positive_only"``.
        fallback: ``"nearest"`` | ``"hold"`` | ``"rbar"`` when no alpha in [0, 1] is admissible.
        r0: reference held before the first step [m].
    """
    return Governor(
        **governor_kwargs(
            cl,
            rows,
            horizon=horizon,
            weights=weights,
            beta=beta,
            rbar=rbar,
            target=target,
            alpha_rule=alpha_rule,
            fallback=fallback,
            r0=r0,
        )
    )
