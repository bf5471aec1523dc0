"""One description of a stage's limits, used by every part (design, governors, bound, CLI).

A :class:`Constraints` holds up to four limits (SI units), each off unless given:

* ``u_lim``: the controller output, ``|u| <= u_lim`` or ``u_min <= u <= u_max`` [N];
* ``stroke``: the position deviation from the original reference, ``|y - r*| <= stroke`` [m],
  kept *between samples too* (see below);
* ``v_max``: the velocity, ``|v| <= v_max`` [m/s];
* ``du_max``: the force rate, ``|u_k - u_{k-1}| <= du_max`` [N per sample].

The force rate needs the last output as a state. :func:`augment` puts it into the
*controller's* state (``x_c+ = [A_c x_c + B_c e, C_c x_c + D_c e]``, output unchanged), so the
closed loop, the Rust simulation, the real-time loop and the governors' state vectors carry it
without special cases: the last closed-loop state is ``u_{k-1}``.

:func:`outputs` turns the limits into constrained outputs of the (augmented) closed loop,
``z_k = cz x_k + dz r_k + ez r*``, ``lo <= z_k <= hi`` (``ez = -1`` on the stroke rows: the
stroke is relative to r*). The admissible set (:mod:`refgov.admissible`), the bound
(:mod:`refgov.optimal`) and the command governor's design all read these rows.

Stroke between samples. With a zero-order hold the position inside sample k is
``y(k Ts + th Ts) = cp (Phi_xx(th) x_p + Phi_xu(th) F_k)`` (F the plant input); for the rigid
body it is the exact parabola ``p + v th Ts + F (th Ts)^2 / (2 M)``. A parabola on [0, 1] lies
in the convex hull of its three Bernstein coefficients ``y(0)``, ``b1 = 2 y(1/2) - (y(0) +
y(1)) / 2`` and ``y(1)`` (for the rigid body ``b1 = p + v Ts / 2``). So the rows "stroke"
(``y(0)``, the sample) and "stroke_mid" (``b1``) at every sample keep the whole path inside
the stroke (``y(1)`` is the next sample's "stroke" row). The rows are sufficient, never
optimistic, and conservative by at most ``|F| Ts^2 / (8 M)`` (the gap between ``b1`` and the
parabola's maximum when ``b1`` is the largest coefficient; 0.054 um at 6 N, 14 kg, 1 ms): the
:attr:`ConstrainedOutputs.stroke_margin` reports it. For a plant whose intersample position is
not a parabola (a resonance), the rows are taken at ``intersample`` interior times instead,
which is a check at those instants and not a certificate (``stroke_certified`` False).

The velocity of the rigid body is linear between samples, so its sample rows are exact; for a
general plant with a continuous model ``x' = a x + b u``, ``y = c x`` (with ``c b = 0``) the
velocity is ``c a x`` at the samples.

Impossible limits. After the disturbance some limits cannot be kept by any input at all (the
impulse itself gives 7.14 mm/s; braking at 6 N the paper's stage travels at least 63.1 um).
:func:`least_peaks` solves, for each active limit, the LP over every input sequence (no
controller structure, ``u = 0`` in the first ``delay`` samples, the other active limits kept,
the stage at rest by the end of the horizon so it can stay within them for ever) that
minimizes the peak of that output; :func:`check_feasible` raises
:class:`InfeasibleConstraint` naming the limit and the least achievable figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import linprog

from refgov.models import ClosedLoop, Controller, ParameterError, Plant, build_closed_loop

__all__ = [
    "ConstrainedOutputs",
    "Constraints",
    "InfeasibleConstraint",
    "LeastPeak",
    "augment",
    "check_feasible",
    "intersample_map",
    "least_peaks",
    "outputs",
    "plant_rows",
    "trace_quantities",
]

#: The flag of each limit (for messages naming the constraint).
FLAGS = {"u": "--u-lim", "stroke": "--stroke", "v": "--v-max", "du": "--du-max"}
#: Field name of each limit in :class:`Constraints`.
FIELDS = {"u": "u_lim", "stroke": "stroke", "v": "v_max", "du": "du_max"}


def _pos(name: str, v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ParameterError(name, f"must be a positive finite number, got {v!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ParameterError(name, f"must be a positive finite number, got {v!r}")
    return x


@dataclass(frozen=True)
class Constraints:
    """The stage's limits (SI units); ``Constraints()`` is the paper's ``|u| <= 6 N``.

    Attributes:
        u_lim: ``|u| <= u_lim`` [N], or ``(u_min, u_max)`` with ``u_min < 0 < u_max``.
        stroke: ``|y - r*| <= stroke`` [m] at and between samples, or None (off).
        v_max: ``|v| <= v_max`` [m/s], or None.
        du_max: ``|u_k - u_{k-1}| <= du_max`` [N per sample], or None.
    """

    u_lim: float | tuple[float, float] = 6.0
    stroke: float | None = None
    v_max: float | None = None
    du_max: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.u_lim, (tuple, list)):
            if len(self.u_lim) != 2:
                raise ParameterError(
                    "u_lim", f"must be a number or (u_min, u_max), got {self.u_lim!r}"
                )
            lo, hi = (float(v) for v in self.u_lim)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < 0.0 < hi):
                # The admissible set needs the origin inside the limits (Gilbert-Tan).
                raise ParameterError(
                    "u_lim",
                    f"(u_min, u_max) must be finite with u_min < 0 < u_max, got {self.u_lim!r}",
                )
            object.__setattr__(self, "u_lim", (lo, hi))
        else:
            object.__setattr__(self, "u_lim", _pos("u_lim", self.u_lim))
        for name in ("stroke", "v_max", "du_max"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _pos(name, v))

    @property
    def u_bounds(self) -> tuple[float, float]:
        """``(u_min, u_max)`` [N]."""
        if isinstance(self.u_lim, tuple):
            return self.u_lim
        return (-float(self.u_lim), float(self.u_lim))

    @property
    def u_abs(self) -> float:
        """The largest force magnitude allowed, ``max(|u_min|, u_max)`` [N]."""
        lo, hi = self.u_bounds
        return max(-lo, hi)

    @property
    def symmetric_u(self) -> bool:
        """True when the force limit is ``|u| <= u_lim``."""
        return not isinstance(self.u_lim, tuple)

    def active(self) -> list[str]:
        """Names of the active limits, in the order u, stroke, v, du."""
        names = ["u"]
        if self.stroke is not None:
            names.append("stroke")
        if self.v_max is not None:
            names.append("v")
        if self.du_max is not None:
            names.append("du")
        return names

    def bounds(self, name: str) -> tuple[float, float]:
        """``(lo, hi)`` of limit ``name`` ("u", "stroke", "v", "du")."""
        if name == "u":
            return self.u_bounds
        v = getattr(self, FIELDS[name])
        if v is None:
            raise ParameterError(FIELDS[name], "not active")
        return (-float(v), float(v))

    @property
    def is_paper(self) -> bool:
        """True for the paper's ``|u| <= 6 N`` and nothing else."""
        return self == Constraints()

    def describe(self) -> str:
        """One line, e.g. ``|u| <= 6 N, |y - r*| <= 72 um, |v| <= 7.5 mm/s, |du| <= 2 N``."""
        lo, hi = self.u_bounds
        parts = [f"|u| <= {hi:g} N" if self.symmetric_u else f"{lo:g} <= u <= {hi:g} N"]
        if self.stroke is not None:
            parts.append(f"|y - r*| <= {self.stroke * 1e6:g} um")
        if self.v_max is not None:
            parts.append(f"|v| <= {self.v_max * 1e3:g} mm/s")
        if self.du_max is not None:
            parts.append(f"|du| <= {self.du_max:g} N/sample")
        return ", ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly (u_lim a number or a [u_min, u_max] list)."""
        return {
            "u_lim": list(self.u_lim) if isinstance(self.u_lim, tuple) else self.u_lim,
            "stroke": self.stroke,
            "v_max": self.v_max,
            "du_max": self.du_max,
        }


# ---------------------------------------------------------------------------------------------
# The plant's rows: position, velocity, intersample maps


def intersample_map(ap: np.ndarray, bp: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """``Phi(th)`` for each th: (len, n+1, n+1), maps ``[x_k; F_k]`` to ``[x(k Ts + th Ts); F_k]``.

    ``Phi(th) = expm(th logm(Phi(1)))`` with ``Phi(1) = [[ap, bp], [0, 1]]`` (the ZOH sample
    map), so no continuous model is needed. Raises ValueError if Phi(1) has no real logarithm.
    """
    ap = np.atleast_2d(np.asarray(ap, dtype=float))
    n = ap.shape[0]
    bp = np.asarray(bp, dtype=float).reshape(n)
    th = np.atleast_1d(np.asarray(thetas, dtype=float))
    # Cached: every trace evaluation and every bound LP asks for the same few maps, and
    # logm/expm dominate a short study otherwise.
    key = (ap.tobytes(), bp.tobytes(), th.tobytes())
    hit = _PHI_CACHE.get(key)
    if hit is None:
        big = np.zeros((n + 1, n + 1))
        big[:n, :n] = ap
        big[:n, n] = bp
        big[n, n] = 1.0
        log = sla.logm(big)
        if np.iscomplexobj(log):
            if np.max(np.abs(log.imag)) > 1e-9 * max(1.0, np.max(np.abs(log.real))):
                raise ValueError(
                    "ap: the ZOH sample map has no real logarithm (no intersample model)"
                )
            log = log.real
        hit = np.array([sla.expm(float(t) * log) for t in th])
        if len(_PHI_CACHE) > 256:
            _PHI_CACHE.clear()
        _PHI_CACHE[key] = hit
    out: np.ndarray = hit.copy()
    return out


_PHI_CACHE: dict[tuple[bytes, bytes, bytes], np.ndarray] = {}


@dataclass(frozen=True)
class PlantRows:
    """Rows on the plant state ``x_p`` and input ``F`` (one sample interval, F constant).

    Attributes:
        pos: (np,) position at the sample, ``y_k = pos x_p``.
        vel: (np,) velocity at the sample, or None (no velocity model).
        mid_x, mid_f: the stroke's intersample rows ``mid_x x_p + mid_f F`` (k rows): the
            Bernstein middle coefficient when parabolic (one row), else the position at
            interior times.
        parabolic: the intersample position is a parabola (Bernstein rows certify it).
        margin_per_newton: conservatism of the Bernstein row per newton of |F| [m/N]
            (``Ts^2 / (8 M)`` for the rigid body), 0 when not parabolic.
    """

    pos: np.ndarray
    vel: np.ndarray | None
    mid_x: np.ndarray
    mid_f: np.ndarray
    parabolic: bool
    margin_per_newton: float


def plant_rows(plant: Plant, intersample: int = 4) -> PlantRows:
    """Position, velocity and intersample stroke rows of ``plant`` (see the module doc)."""
    n = plant.n
    ap, bp, cp = plant.ap, plant.bp, plant.cp
    vel: np.ndarray | None = None
    if plant.mass is not None and n == 2:
        vel = np.array([0.0, 1.0])
    elif plant.continuous is not None:
        a, b, c = plant.continuous
        if abs(float(c @ b)) <= 1e-12 * max(
            1.0, float(np.max(np.abs(c))) * float(np.max(np.abs(b)))
        ):
            # y' = c a x when c b = 0; the continuous state equals the discrete one (ZOH).
            vel = np.asarray(c @ a, dtype=float)
    try:
        th = np.linspace(0.0, 1.0, 5)
        phis = intersample_map(ap, bp, th)
        ys = np.einsum("i,tij->tj", cp, phis[:, :n, :])  # (5, n+1) rows on [x_p; F]
        vander = np.vander(th, 3)
        coef, *_ = np.linalg.lstsq(vander, ys, rcond=None)
        scale = max(1.0, float(np.max(np.abs(ys))))
        parabolic = bool(np.max(np.abs(vander @ coef - ys)) <= 1e-9 * scale)
    except ValueError:
        phis, parabolic = None, False
    if parabolic:
        y0, yh, y1 = ys[0], ys[2], ys[4]
        mid = 2.0 * yh - 0.5 * (y0 + y1)
        mid_x, mid_f = mid[None, :n], mid[None, n]
        # |b1 - max| <= |2 b1 - y0 - y1| / 4 = |F| |coef of F in (2 b1 - y0 - y1)| / 4.
        margin = abs(float(2.0 * mid[n] - y0[n] - y1[n])) / 4.0
    elif phis is not None and intersample > 0:
        thetas = np.arange(1, intersample + 1) / (intersample + 1)
        pm = intersample_map(ap, bp, thetas)
        rows = np.einsum("i,tij->tj", cp, pm[:, :n, :])
        mid_x, mid_f = rows[:, :n], rows[:, n]
        margin = 0.0
    else:
        mid_x, mid_f, margin = np.zeros((0, n)), np.zeros(0), 0.0
    return PlantRows(
        pos=np.asarray(cp, dtype=float),
        vel=vel,
        mid_x=np.asarray(mid_x, dtype=float),
        mid_f=np.asarray(mid_f, dtype=float),
        parabolic=parabolic,
        margin_per_newton=margin,
    )


# ---------------------------------------------------------------------------------------------
# Augmented loop and constrained outputs


def augment(cl: ClosedLoop, cons: Constraints) -> ClosedLoop:
    """The loop with the last controller output ``u_{k-1}`` as the controller's last state.

    With ``cons.du_max`` the controller becomes ``x_c+ = [A_c x_c + B_c e; C_c x_c + D_c e]``,
    ``u = C_c x_c + D_c e`` (same output, one more state, a pole at 0); ``cl.extra["u_prev"]``
    is the closed-loop index of that state. Without ``du_max`` (or already augmented) ``cl``
    is returned unchanged.
    """
    if cons.du_max is None or "u_prev" in cl.extra:
        return cl
    k = cl.controller
    nc = k.n
    ac = np.zeros((nc + 1, nc + 1))
    ac[:nc, :nc] = k.ac
    ac[nc, :nc] = k.cc
    bc = np.concatenate([k.bc, [k.dc]])
    cc = np.concatenate([k.cc, [0.0]])
    kk = Controller(ac=ac, bc=bc, cc=cc, dc=k.dc, ts=k.ts, design=k.design)
    out = build_closed_loop(cl.plant, kk, check_stable=False)
    extra = dict(cl.extra)
    extra.update(out.extra)
    extra["u_prev"] = out.n - 1
    return ClosedLoop(
        plant=out.plant,
        controller=out.controller,
        a=out.a,
        b=out.b,
        c=out.c,
        l=out.l,
        d=out.d,
        bw=out.bw,
        extra=extra,
    )


@dataclass(frozen=True)
class ConstrainedOutputs:
    """``z_k = cz x_k + dz r_k + ez r*`` with ``lo <= z_k <= hi`` (p rows).

    Attributes:
        cz: (p, n) state coefficients; dz: (p,) reference; ez: (p,) original reference.
        lo, hi: (p,) limits.
        names: (p,) "u", "stroke", "stroke_mid" (intersample rows), "v", "du".
        stroke_certified: the intersample rows keep the whole path (parabolic plant).
        stroke_margin: their conservatism [m] at the largest allowed |u| (Bernstein gap).
    """

    cz: np.ndarray
    dz: np.ndarray
    ez: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    names: tuple[str, ...]
    stroke_certified: bool = True
    stroke_margin: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def p(self) -> int:
        """Number of constrained outputs."""
        return len(self.names)

    def polytope(
        self, r_star: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(L, D, M, m)`` with ``M (L x + D r) <= m`` at reference ``r*`` (``M = [I; -I]``)."""
        mm = np.vstack([np.eye(self.p), -np.eye(self.p)])
        shift = self.ez * float(r_star)
        mv = np.concatenate([self.hi - shift, -(self.lo - shift)])
        return self.cz, self.dz, mm, mv

    def values(self, x: np.ndarray, r: np.ndarray, r_star: float | np.ndarray = 0.0) -> np.ndarray:
        """``z`` for states x (N, n) and references r (N,): (N, p)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        r = np.asarray(r, dtype=float).reshape(-1)
        rs = np.broadcast_to(np.asarray(r_star, dtype=float), r.shape)
        z: np.ndarray = x @ self.cz.T + r[:, None] * self.dz + rs[:, None] * self.ez
        return z


def outputs(cl: ClosedLoop, cons: Constraints, intersample: int = 4) -> ConstrainedOutputs:
    """The constrained outputs of the (augmented, see :func:`augment`) closed loop ``cl``.

    Raises:
        ParameterError: ``du_max`` on a loop that was not augmented, or ``v_max`` on a plant
            without a velocity model.
    """
    n, npl = cl.n, cl.plant.n
    pr = plant_rows(cl.plant, intersample)
    sel = np.zeros((npl, n))  # x_p = sel x
    sel[:, :npl] = np.eye(npl)
    rows_c: list[np.ndarray] = []
    rows_d: list[float] = []
    rows_e: list[float] = []
    lo: list[float] = []
    hi: list[float] = []
    names: list[str] = []

    def add(name: str, c: np.ndarray, d: float, e: float, bounds: tuple[float, float]) -> None:
        rows_c.append(np.asarray(c, dtype=float))
        rows_d.append(float(d))
        rows_e.append(float(e))
        lo.append(bounds[0])
        hi.append(bounds[1])
        names.append(name)

    add("u", cl.l, cl.d, 0.0, cons.u_bounds)
    certified, margin = True, 0.0
    if cons.stroke is not None:
        b = cons.bounds("stroke")
        add("stroke", pr.pos @ sel, 0.0, -1.0, b)
        # Intersample rows on [x_p; F] with F = u = L x + D r in the governed future (w = 0).
        for mx, mf in zip(pr.mid_x, pr.mid_f, strict=True):
            add("stroke_mid", mx @ sel + mf * cl.l, mf * cl.d, -1.0, b)
        certified = pr.parabolic
        margin = pr.margin_per_newton * cons.u_abs
    if cons.v_max is not None:
        if pr.vel is None:
            raise ParameterError(
                "v_max", "the plant has no velocity model (give a continuous model)"
            )
        add("v", pr.vel @ sel, 0.0, 0.0, cons.bounds("v"))
    if cons.du_max is not None:
        if "u_prev" not in cl.extra:
            raise ParameterError("du_max", "the loop has no u_{k-1} state: use augment(cl, cons)")
        c = np.array(cl.l, dtype=float)
        c[int(cl.extra["u_prev"])] -= 1.0
        add("du", c, cl.d, 0.0, cons.bounds("du"))
    return ConstrainedOutputs(
        cz=np.vstack(rows_c),
        dz=np.array(rows_d),
        ez=np.array(rows_e),
        lo=np.array(lo),
        hi=np.array(hi),
        names=tuple(names),
        stroke_certified=certified,
        stroke_margin=margin,
        info={"intersample": intersample, "parabolic": pr.parabolic},
    )


# ---------------------------------------------------------------------------------------------
# Measured quantities of a run


def trace_quantities(
    plant: Plant,
    xp: np.ndarray,
    u: np.ndarray,
    w: np.ndarray,
    r_star: float | np.ndarray = 0.0,
    u_prev0: float = 0.0,
) -> dict[str, np.ndarray]:
    """Per-sample constrained quantities of a run (for reports and forward-simulation checks).

    Returns ``u`` [N], ``du`` (``u_k - u_{k-1}``, ``u_{-1} = u_prev0``) [N], ``stroke``
    (``y_k - r*`` at the samples) [m], ``stroke_between`` (the largest ``|y(t) - r*|`` inside
    each sample interval, exact for the rigid body's parabola, else on a fine grid) [m] and
    ``v`` [m/s] (None-free: zeros when the plant has no velocity model).
    """
    xp = np.asarray(xp, dtype=float)
    u = np.asarray(u, dtype=float)
    f = u + np.asarray(w, dtype=float)
    n_s = xp.shape[0]
    rs = np.broadcast_to(np.asarray(r_star, dtype=float), (n_s,))
    pos = xp @ plant.cp
    pr = plant_rows(plant, 0)
    vel = xp @ pr.vel if pr.vel is not None else np.zeros(n_s)
    du = np.diff(np.concatenate([[u_prev0], u]))
    if plant.mass is not None and plant.n == 2:
        ts, m = plant.ts, plant.mass
        v = xp[:, 1]
        acc = f / m
        e0 = pos - rs
        e1 = e0 + v * ts + 0.5 * acc * ts * ts
        with np.errstate(divide="ignore", invalid="ignore"):
            tv = np.where(acc != 0.0, -v / acc, -1.0)
        inside = (tv > 0.0) & (tv < ts)
        ev = np.where(inside, e0 + v * tv + 0.5 * acc * tv * tv, 0.0)
        between = np.maximum(np.maximum(np.abs(e0), np.abs(e1)), np.abs(ev))
    else:
        try:
            th = np.linspace(0.0, 1.0, 51)
            phis = intersample_map(plant.ap, plant.bp, th)
            ys = np.einsum("i,tij->tj", plant.cp, phis[:, : plant.n, :])
            path = xp @ ys[:, : plant.n].T + f[:, None] * ys[:, plant.n]
            between = np.max(np.abs(path - rs[:, None]), axis=1)
        except ValueError:
            between = np.abs(pos - rs)
    return {"u": u, "du": du, "stroke": pos - rs, "stroke_between": between, "v": vel}


# ---------------------------------------------------------------------------------------------
# The least achievable peaks (LP over every input sequence)


class InfeasibleConstraint(ParameterError):
    """A limit no input can keep after the disturbance; ``name`` ("u", "stroke", "v", "du"),
    ``least`` the least achievable peak in the limit's unit (None: not achievable at all with
    the other limits), ``limit`` the requested one."""

    def __init__(self, name: str, least: float | None, limit: float, message: str) -> None:
        super().__init__(FIELDS[name], message)
        self.name = name
        self.least = least
        self.limit = limit
        self.flag = FLAGS[name]


@dataclass(frozen=True)
class LeastPeak:
    """The least achievable peak of one constrained output.

    Attributes:
        name: "u", "stroke", "v" or "du".
        scale: least s with ``s lo <= z <= s hi`` over the whole response (<= 1: feasible);
            None when the other limits alone cannot be kept.
        peak: ``s * max(|lo|, hi)`` in the output's unit (m, m/s, N, N/sample), or None.
        limit: the requested limit (max(|lo|, hi)).
        witness: the input sequence [N] of the optimum (None if infeasible).
    """

    name: str
    scale: float | None
    peak: float | None
    limit: float
    witness: np.ndarray | None = None

    @property
    def feasible(self) -> bool:
        """The limit can be kept (with the others) after the disturbance."""
        return self.scale is not None and self.scale <= 1.0 + 1e-9


def _disturbance(w: float | np.ndarray) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(w, dtype=float)).ravel()
    if not np.all(np.isfinite(arr)):
        raise ParameterError("impulse", "must be finite")
    return arr


def least_peaks(
    plant: Plant,
    cons: Constraints,
    w: float | np.ndarray,
    *,
    delay: int = 1,
    horizon_s: float = 0.3,
    names: list[str] | None = None,
) -> dict[str, LeastPeak]:
    """For each active limit (or ``names``), the least peak any input can reach after ``w``.

    The LP (sparse, HiGHS): plant states ``x_0 = 0`` .. ``x_K`` and inputs ``u_0..u_{K-1}``
    with ``u_k = 0`` for ``k < delay``, ``x_{k+1} = ap x_k + bp (u_k + w_k)``; the terminal
    state is an equilibrium ``x_K = ap x_K + bp u_eq`` (the stage can stay within every limit
    for ever by holding ``u_eq``); every *other* active limit holds at every sample (the stroke
    between samples too, by the same rows as the governors'); minimize s with
    ``s lo <= z_k <= s hi`` for the output in question. ``K`` covers ``horizon_s`` after the
    disturbance.

    Args:
        plant: the plant (its ZOH model).
        cons: the limits.
        w: disturbance force [N]: a scalar for one sample, or per-sample values.
        delay: samples with ``u = 0`` (a causal loop cannot react to the impulse before it has
            moved the stage).
        horizon_s: time the stage has to come to rest [s].
    """
    w = _disturbance(w)
    ts = plant.ts
    k_n = int(math.ceil(horizon_s / ts)) + len(w)
    n = plant.n
    pr = plant_rows(plant)
    names = cons.active() if names is None else names
    if "v" in cons.active() and pr.vel is None:
        raise ParameterError("v_max", "the plant has no velocity model (give a continuous model)")
    # Variables: x_0..x_K (n each), u_0..u_K (u_K = u_eq), s.
    nx = (k_n + 1) * n
    iu = nx
    i_s = nx + k_n + 1
    nv = i_s + 1
    wk = np.zeros(k_n + 1)
    wk[: min(len(w), k_n)] = w[: min(len(w), k_n)]

    def xcol(k: int) -> np.ndarray:
        return np.arange(k * n, (k + 1) * n)

    # Equalities: x_0 = 0, dynamics, terminal equilibrium.
    eq_r, eq_c, eq_v, eq_b = [], [], [], []
    row = 0

    def eq(cols: np.ndarray, vals: np.ndarray, b: float) -> None:
        nonlocal row
        keep = vals != 0.0
        eq_r.extend([row] * int(keep.sum()))
        eq_c.extend(cols[keep].tolist())
        eq_v.extend(vals[keep].tolist())
        eq_b.append(b)
        row += 1

    for i in range(n):
        eq(np.array([i]), np.array([1.0]), 0.0)
    for k in range(k_n):
        for i in range(n):
            cols = np.concatenate([xcol(k + 1)[[i]], xcol(k), [iu + k]])
            vals = np.concatenate([[1.0], -plant.ap[i], [-plant.bp[i]]])
            eq(cols, vals, float(plant.bp[i] * wk[k]))
    am = plant.ap - np.eye(n)
    for i in range(n):
        eq(np.concatenate([xcol(k_n), [iu + k_n]]), np.concatenate([am[i], [plant.bp[i]]]), 0.0)
    a_eq = sp.csr_matrix((eq_v, (eq_r, eq_c)), shape=(row, nv))
    b_eq = np.array(eq_b)

    # Output rows per limit: list of (cols, vals, const) for z_k = vals . v[cols] + const.
    def out_rows(name: str) -> list[tuple[np.ndarray, np.ndarray, float]]:
        out: list[tuple[np.ndarray, np.ndarray, float]] = []
        if name == "u":
            for k in range(delay, k_n + 1):
                out.append((np.array([iu + k]), np.array([1.0]), 0.0))
        elif name == "du":
            out.append((np.array([iu]), np.array([1.0]), 0.0))  # u_{-1} = 0 (at rest)
            for k in range(1, k_n + 1):
                cols = np.array([iu + k, iu + k - 1])
                out.append((cols, np.array([1.0, -1.0]), 0.0))
        elif name == "v":
            assert pr.vel is not None
            for k in range(k_n + 1):
                out.append((xcol(k), pr.vel, 0.0))
        elif name == "stroke":
            for k in range(k_n + 1):
                out.append((xcol(k), pr.pos, 0.0))
                for mx, mf in zip(pr.mid_x, pr.mid_f, strict=True):
                    cols = np.concatenate([xcol(k), [iu + k]])
                    out.append((cols, np.concatenate([mx, [mf]]), float(mf * wk[k])))
        return out

    results: dict[str, LeastPeak] = {}
    u_lo, u_hi = cons.u_bounds
    for target in names:
        ub_r, ub_c, ub_v, ub_b = [], [], [], []
        r_ub = 0
        for other in cons.active():
            lo, hi = cons.bounds(other)
            is_target = other == target
            for cols, vals, const in out_rows(other) if (is_target or other != "u") else []:
                keep = vals != 0.0
                cc, vv = cols[keep], vals[keep]
                # z <= s hi (target) or z <= hi, in units of the limit.
                for sign, bnd in ((1.0, hi), (-1.0, -lo)):
                    ub_r.extend([r_ub] * len(cc))
                    ub_c.extend(cc.tolist())
                    ub_v.extend((sign * vv / bnd).tolist())
                    if is_target:
                        ub_r.append(r_ub)
                        ub_c.append(i_s)
                        ub_v.append(-1.0)
                        ub_b.append(-sign * const / bnd)
                    else:
                        ub_b.append(1.0 - sign * const / bnd)
                    r_ub += 1
        a_ub = sp.csr_matrix((ub_v, (ub_r, ub_c)), shape=(r_ub, nv))
        bounds: list[tuple[float | None, float | None]] = [(None, None)] * nx
        big = 1e3 * cons.u_abs
        for k in range(k_n + 1):
            if k < delay:
                bounds.append((0.0, 0.0))
            elif target == "u":
                bounds.append((-big, big))
            else:
                bounds.append((u_lo, u_hi))
        bounds.append((0.0, None))
        cost = np.zeros(nv)
        cost[i_s] = 1.0
        # scipy-stubs types A_ub and A_eq as dense arrays; HiGHS takes sparse matrices.
        res = linprog(  # type: ignore[call-overload]
            cost,
            A_ub=a_ub,
            b_ub=np.array(ub_b),
            A_eq=a_eq,
            b_eq=b_eq,
            bounds=bounds,
            method="highs",
            options={"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9},
        )
        lo, hi = cons.bounds(target)
        lim = max(-lo, hi)
        if res.status == 0:
            s = float(res.x[i_s])
            results[target] = LeastPeak(target, s, s * lim, lim, np.asarray(res.x[iu : iu + k_n]))
        else:
            results[target] = LeastPeak(target, None, None, lim, None)
    return results


_UNITS = {"u": (1.0, "N"), "stroke": (1e6, "um"), "v": (1e3, "mm/s"), "du": (1.0, "N/sample")}
_WHAT = {"u": "|u|", "stroke": "|y - r*|", "v": "|v|", "du": "|u_k - u_{k-1}|"}


def check_feasible(
    plant: Plant, cons: Constraints, w: float | np.ndarray, *, delay: int = 1
) -> dict[str, LeastPeak]:
    """:func:`least_peaks` for every active limit; raises :class:`InfeasibleConstraint` for the
    first limit (in the order stroke, v, du, u) that no input can keep, with its figure.

    Returns the least peaks when every limit can be kept.
    """
    peaks = least_peaks(plant, cons, w, delay=delay)
    order = [k for k in ("stroke", "v", "du", "u") if k in peaks]
    bad = [k for k in order if not peaks[k].feasible]
    if not bad:
        return peaks
    # Name a limit with a figure first (one whose LP had a solution), else the first.
    with_fig = [k for k in bad if peaks[k].peak is not None]
    name = with_fig[0] if with_fig else bad[0]
    lp = peaks[name]
    sc, unit = _UNITS[name]
    others = [k for k in cons.active() if k != name]
    ctx = ""
    if others:
        sub = Constraints(
            u_lim=cons.u_lim,
            stroke=cons.stroke if "stroke" in others else None,
            v_max=cons.v_max if "v" in others else None,
            du_max=cons.du_max if "du" in others else None,
        )
        ctx = f" (with {sub.describe()})"
    if lp.peak is None:
        msg = (
            f"{lp.limit * sc:.4g} {unit} cannot be kept after the disturbance: no input keeps "
            f"the other limits{ctx} either"
        )
    else:
        msg = (
            f"{lp.limit * sc:.4g} {unit} cannot be kept after the disturbance: the least "
            f"achievable peak of {_WHAT[name]} is {lp.peak * sc:.4g} {unit}{ctx}"
        )
    raise InfeasibleConstraint(name, lp.peak, lp.limit, msg)
