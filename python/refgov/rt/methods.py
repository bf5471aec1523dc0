"""The methods of the paper's Table I (and the command governor) as ``run_loop`` keywords, and
the cached offline design they share (SI units)."""

from __future__ import annotations

import functools
from typing import Any

from refgov.admissible import AdmissibleSet, admissible_set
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
#: (``RT_MAX_ITER`` Newton iterations per sample) and the default 60.
COMMAND_METHODS: tuple[str, ...] = ("command_rt", "command")


def _command_design(cl: ClosedLoop, u_lim: float, rows: AdmissibleSet | None) -> Any:
    """The command governor's matrices for ``cl`` (cached per loop and limit: ~1 s)."""
    key = (id(cl), float(u_lim), id(rows))
    hit = _COMMAND_DESIGNS.get(key)
    if hit is None or hit[0] is not cl:
        from refgov.command import design_command_governor

        hit = (cl, design_command_governor(cl, u_lim, admissible=rows))
        _COMMAND_DESIGNS[key] = hit
    return hit[1]


_COMMAND_DESIGNS: dict[tuple[int, float, int], tuple[ClosedLoop, Any]] = {}


@functools.lru_cache(maxsize=32)
def design(
    mass: float = 14.0,
    pole_hz: float = 10.0,
    ts: float = 1e-3,
    u_lim: float = 6.0,
    kappa: int | str = "auto",
) -> tuple[ClosedLoop, AdmissibleSet]:
    """The controller's model (rigid body of ``mass`` kg, PID) and its admissible-set rows for
    ``|u| <= u_lim`` N (cached: the Gilbert-Tan test takes about a second)."""
    cl = paper_loop(mass, pole_hz, ts)
    _, rows = admissible_set(cl, u_lim, kappa=kappa)
    return cl, rows


def method_options(
    method: str,
    cl: ClosedLoop,
    rows: AdmissibleSet | None,
    *,
    u_lim: float = 6.0,
    horizon: int = 3,
    beta: float = 10.0,
) -> dict[str, Any]:
    """The ``run_loop`` keywords (governor, software saturation, anti-windup) of a method."""
    gov: PredictionOptions = {"horizon": horizon, "beta": beta}
    k = cl.controller
    if method == "conventional1":
        return {}
    if method == "proposed1":
        return {"governor": build_governor(cl, None, **gov)}
    if method == "conventional2":
        return {"u_sat": u_lim}
    if method == "conventional2_backcalc":
        return {"u_sat": u_lim, "aw_gain": k.bc / k.dc}
    if method == "proposed2":
        if rows is None:
            raise ValueError("rows: proposed2 needs the admissible-set rows")
        return {"governor": build_governor(cl, rows, **gov)}
    if method in COMMAND_METHODS:
        from refgov.command import RT_MAX_ITER, core_governor

        budget = RT_MAX_ITER if method == "command_rt" else 60
        return {"governor": core_governor(_command_design(cl, u_lim, rows), max_iter=budget)}
    raise ValueError(f"method: unknown {method!r}, expected one of {METHODS}")
