"""The methods of the paper's Table I (and the command governor) as ``run_loop`` keywords, and
the cached offline design they share (SI units)."""

from __future__ import annotations

import functools
from dataclasses import replace
from typing import Any

from refgov.admissible import AdmissibleSet
from refgov.constraints import Constraints, augment
from refgov.design import PredictionOptions, build_governor
from refgov.models import ClosedLoop, paper_loop

#: Methods of Table I (plus the anti-windup variant of Conventional 2).
METHODS: tuple[str, ...] = (
    "conventional1",
    "proposed1",
    "conventional2",
    "proposed2",
    "conventional2_backcalc",
    "command_rt",
    "command",
)


#: The planned command governor (``refgov.command``, issue 6): real-time budget
#: (``refgov.command.rt_max_iter(ts)`` Newton iterations per sample) and the default 60.
COMMAND_METHODS: tuple[str, ...] = ("command_rt", "command")


def _command_design(cl: ClosedLoop, u_lim: float | Constraints, rows: AdmissibleSet | None) -> Any:
    """The command governor's matrices for ``cl`` (cached per loop and limits: ~1 s);
    ``u_lim`` is the force limit [N] or every limit (a :class:`Constraints`: the design's
    certification data, which the core governor checks every plan against, keeps them)."""
    key = (id(cl), u_lim if isinstance(u_lim, Constraints) else float(u_lim), id(rows))
    hit = _COMMAND_DESIGNS.get(key)
    if hit is None or hit[0] is not cl:
        from refgov.command import design_command_governor

        hit = (cl, design_command_governor(cl, u_lim, admissible=rows))
        _COMMAND_DESIGNS[key] = hit
    return hit[1]


_COMMAND_DESIGNS: dict[tuple[int, Any, int], tuple[ClosedLoop, Any]] = {}


def limits(
    u_lim: float = 6.0,
    stroke: float | None = None,
    v_max: float | None = None,
    du_max: float | None = None,
    u_min: float | None = None,
) -> Constraints:
    """The loop's limits as one :class:`Constraints` (``u_min <= u <= u_lim`` when ``u_min`` is
    given, else ``|u| <= u_lim`` [N]; stroke [m], v_max [m/s], du_max [N per sample] off when
    None). Raises :class:`refgov.models.ParameterError` naming a bad value."""
    u: float | tuple[float, float] = u_lim if u_min is None else (u_min, u_lim)
    return Constraints(u_lim=u, stroke=stroke, v_max=v_max, du_max=du_max)


@functools.lru_cache(maxsize=32)
def design(
    mass: float = 14.0,
    pole_hz: float = 10.0,
    ts: float = 1e-3,
    u_lim: float = 6.0,
    kappa: int | str = "auto",
    stroke: float | None = None,
    v_max: float | None = None,
    du_max: float | None = None,
    u_min: float | None = None,
) -> tuple[ClosedLoop, AdmissibleSet]:
    """The controller's model (rigid body of ``mass`` kg, PID) and its admissible-set rows for
    ``|u| <= u_lim`` N and the other limits of :func:`limits` (cached: the Gilbert-Tan test
    takes about a second, a stroke limit a few). With ``du_max`` the controller carries the
    last output ``u_{k-1}`` as its last state (:func:`refgov.constraints.augment`), so the
    real-time loop's governor state ``[x_p, x_c]`` holds it without a special case."""
    from refgov.study import StudyParams, _admissible

    cons = limits(u_lim, stroke, v_max, du_max, u_min)
    cl = augment(paper_loop(mass, pole_hz, ts), cons)
    # The study's cache: `refgov reproduce` and `refgov rt` in one process design once.
    params = StudyParams(mass=mass, pole_hz=pole_hz, ts=ts, u_lim=u_lim, kappa=kappa)
    params = replace(params, stroke=stroke, v_max=v_max, du_max=du_max, u_min=u_min)
    _, rows = _admissible(cl, params)
    return cl, rows


def method_options(
    method: str,
    cl: ClosedLoop,
    rows: AdmissibleSet | None,
    *,
    u_lim: float | Constraints = 6.0,
    horizon: int = 3,
    beta: float = 10.0,
) -> dict[str, Any]:
    """The ``run_loop`` keywords (governor, software saturation, anti-windup) of a method.

    ``u_lim``: the force limit [N] or every limit (:class:`Constraints`); the clipping of
    Conventional 2 is symmetric at the smaller magnitude of an asymmetric limit."""
    design_limits: float | Constraints
    if isinstance(u_lim, Constraints):
        lo, hi = u_lim.u_bounds
        u_sat = min(-lo, hi)
        design_limits = u_lim if u_lim != Constraints(u_lim=hi) else hi
    else:
        u_sat = float(u_lim)
        design_limits = u_sat
    gov: PredictionOptions = {"horizon": horizon, "beta": beta}
    k = cl.controller
    if method == "conventional1":
        return {}
    if method == "proposed1":
        return {"governor": build_governor(cl, None, **gov)}
    if method == "conventional2":
        return {"u_sat": u_sat}
    if method == "conventional2_backcalc":
        return {"u_sat": u_sat, "aw_gain": k.bc / k.dc}
    if method == "proposed2":
        if rows is None:
            raise ValueError("rows: proposed2 needs the admissible-set rows")
        return {"governor": build_governor(cl, rows, **gov)}
    if method in COMMAND_METHODS:
        from refgov.command import core_governor, rt_setting

        made = _command_design(cl, design_limits, rows)
        if method == "command_rt":
            return {"governor": core_governor(made, **rt_setting(made))}
        return {"governor": core_governor(made, max_iter=60)}
    raise ValueError(f"method: unknown {method!r}, expected one of {METHODS}")
