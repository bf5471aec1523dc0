"""The paper's simulation study (sections II-C and III-C, Table I) and its open variants.

Every run is one call of :func:`refgov._core.simulate` (the whole impulse response in Rust):
an impulse of ``impulse`` N on the plant input during sample 0, ``r* = 0``, the closed loop at
rest. Methods (keys of :attr:`Study.methods`):

========================== ============================================================
conventional1              PID, r = r* (Table I)
proposed1                  unconstrained MPC reference r_opt (zero admissible-set rows)
conventional2              PID with the plant input clipped at +-u_lim (no anti-windup)
conventional2_backcalc     ... plus back-calculation anti-windup (Hanus conditioning gain)
conventional2_conditional  ... plus conditional integration
proposed2                  governor, sign-aware alpha, ``nearest`` fallback, no clipping
proposed2_literal          eq. (22) applied literally (plain min over all ratios)
proposed2_positive_only    only positive denominators of eq. (22) count
proposed2_fallback_hold    sign-aware, hold the last reference when no alpha is admissible
proposed2_fallback_rbar    sign-aware, apply alpha = 0 (r = rbar) when none is admissible
proposed2_srg              classic scalar governor: rbar = last applied reference
command                    planned command governor (issue 6, docs/beyond.md), 60 iterations
command_rt                 ... real-time budget, :func:`refgov.command.rt_max_iter` iterations
command_constant           command governor with one constant reference (``clamp(r*, R(x))``)
========================== ============================================================

Besides the methods, :attr:`Study.bound` holds the time-optimal bound
(:func:`refgov.optimal.time_optimal`): the smallest settling time any input sequence with
``|u| <= u_lim`` can reach after the impulse (no controller structure), the yardstick of the
``ratio_to_bound`` of every method. ``run_study(..., beyond=False)`` skips the bound and the
three command governors (``variants=False`` keeps them).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from refgov import command as cg
from refgov._core import simulate
from refgov.admissible import (
    AdmissibleSet,
    admissible_set,
    kappa_at_state,
    paper_initial_state,
)
from refgov.constraints import (
    Constraints,
    LeastPeak,
    augment,
    check_feasible,
    trace_quantities,
)
from refgov.design import PredictionOptions, build_governor
from refgov.metrics import Metrics, evaluate, settling_time
from refgov.models import ClosedLoop, ParameterError, paper_loop
from refgov.optimal import OptimalResult, time_optimal

__all__ = [
    "PAPER",
    "MethodResult",
    "Study",
    "StudyParams",
    "design_loop",
    "run_study",
]

#: The paper's settling times [s]: (simulation, experiment); None where the paper has none.
PAPER: dict[str, tuple[float | None, float | None]] = {
    "conventional1": (0.177, 0.198),
    "proposed1": (0.00749, 0.0171),
    "conventional2": (0.185, 0.167),
    "proposed2": (0.0892, 0.112),
}

#: Short labels for tables and plots.
LABELS: dict[str, str] = {
    "conventional1": "Conventional 1 (PID, r = r*)",
    "proposed1": "Proposed 1 (MPC r_opt)",
    "conventional2": "Conventional 2 (PID, clip u)",
    "conventional2_backcalc": "Conv. 2 + back-calculation AW",
    "conventional2_conditional": "Conv. 2 + conditional integration",
    "proposed2": "Proposed 2 (RG, nearest fallback)",
    "proposed2_literal": "RG, eq. (22) literal",
    "proposed2_positive_only": "RG, positive denominators only",
    "proposed2_fallback_hold": "RG, fallback hold",
    "proposed2_fallback_rbar": "RG, fallback rbar",
    "proposed2_srg": "RG, rbar = previous r (SRG)",
    "command": "Planned command governor",
    "command_rt": f"Planned CG, {cg.RT_MAX_ITER} iterations (RT)",
    "command_constant": "CG, one constant reference",
}


def method_label(key: str, ts: float = cg.DESIGN_TS) -> str:
    """The table's label of method ``key`` in a loop with sample period ``ts`` [s]: the real-time
    command governor's names its budget at that period (:func:`refgov.command.rt_max_iter`),
    every other label is :data:`LABELS`'."""
    if key == "command_rt":
        return f"Planned CG, {cg.rt_max_iter(ts)} iterations (RT)"
    return LABELS.get(key, key)


#: Label of the time-optimal bound in the table and the figures.
BOUND_LABEL = "time-optimal bound (LP), |u| <= u_lim"


@dataclass(frozen=True)
class StudyParams:
    """Study parameters (SI units). Defaults are the paper's."""

    mass: float = 14.0  # kg
    pole_hz: float = 10.0  # Hz, PID design pole frequency
    ts: float = 1e-3  # s
    impulse: float = 100.0  # N over the first sample
    u_lim: float = 6.0  # N
    horizon: int = 3  # samples
    beta: float = 10.0
    kappa: int | str = "auto"
    tol: float = 1e-6  # m, settling band
    duration: float = 3.0  # s
    stroke: float | None = None  # m, |y - r*| <= stroke (at and between samples)
    v_max: float | None = None  # m/s
    du_max: float | None = None  # N per sample
    impulse_width: float | None = None  # s, the disturbance's duration (None: one sample)
    u_min: float | None = None  # N, asymmetric force limit u_min <= u <= u_lim (None: -u_lim)

    def constraints(self) -> Constraints:
        """The limits as one :class:`~refgov.constraints.Constraints`."""
        u_lim: float | tuple[float, float] = self.u_lim
        if self.u_min is not None:
            u_lim = (self.u_min, self.u_lim)
        return Constraints(u_lim=u_lim, stroke=self.stroke, v_max=self.v_max, du_max=self.du_max)

    @property
    def impulse_samples(self) -> int:
        """Samples the disturbance lasts (``impulse_width / ts``, at least 1)."""
        if self.impulse_width is None:
            return 1
        return max(1, int(round(self.impulse_width / self.ts)))

    def validate(self) -> StudyParams:
        """Checks every value; raises :class:`ParameterError` naming the first bad one."""
        self.constraints()  # names a bad stroke, v_max, du_max or (u_min, u_lim)
        if self.impulse_width is not None:
            iw = self.impulse_width
            if not isinstance(iw, (int, float)) or not math.isfinite(iw) or iw <= 0:
                raise ParameterError(
                    "impulse_width", f"must be a positive finite number, got {iw!r}"
                )
            k = iw / self.ts if isinstance(self.ts, (int, float)) and self.ts > 0 else 1.0
            if round(k) < 1 or abs(k - round(k)) > 1e-6 * max(1.0, k):
                raise ParameterError(
                    "impulse_width", f"must be a whole number of samples of ts, got {iw!r} s"
                )
        for name in ("mass", "pole_hz", "ts", "u_lim", "beta", "tol", "duration"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(name, f"must be a positive finite number, got {v!r}")
        if not isinstance(self.impulse, (int, float)) or not math.isfinite(self.impulse):
            raise ParameterError("impulse", f"must be a finite number, got {self.impulse!r}")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int):
            raise ParameterError("horizon", f"must be an integer >= 1, got {self.horizon!r}")
        if self.horizon < 1:
            raise ParameterError("horizon", f"must be an integer >= 1, got {self.horizon!r}")
        if self.kappa != "auto" and (
            isinstance(self.kappa, bool) or not isinstance(self.kappa, int) or self.kappa < 0
        ):
            raise ParameterError("kappa", f"must be 'auto' or an integer >= 0, got {self.kappa!r}")
        if self.beta > 1e12:
            raise ParameterError("beta", f"must be at most 1e12, got {self.beta!r}")
        if self.pole_hz * self.ts >= 0.5:
            raise ParameterError("pole_hz", "must be below the Nyquist frequency 1/(2 ts)")
        steps = self.duration / self.ts
        if steps < 10:
            raise ParameterError("duration", "must cover at least 10 samples")
        if steps > 1e7:
            raise ParameterError("duration", "more than 1e7 samples; raise ts or shorten it")
        return self

    @property
    def steps(self) -> int:
        """Number of simulated samples."""
        return int(round(self.duration / self.ts))


@dataclass
class MethodResult:
    """One simulated method: metrics plus the raw trace from ``simulate``."""

    key: str
    label: str
    metrics: Metrics
    trace: dict[str, np.ndarray]
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-friendly metrics and counts (non-finite values become None)."""
        out = self.metrics.as_dict()
        out.update(self.extra)
        return {k: _finite_or_none(v) for k, v in out.items()}


def _finite_or_none(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


@dataclass
class Study:
    """The whole study: parameters, loop, rows, and every method's result."""

    params: StudyParams
    loop: ClosedLoop
    raw: AdmissibleSet
    rows: AdmissibleSet
    kappa_paper: dict[str, Any]
    methods: dict[str, MethodResult]
    w: np.ndarray
    bound: OptimalResult | None = None
    bound_note: str | None = None
    constraints: Constraints = field(default_factory=Constraints)
    least_peaks: dict[str, LeastPeak] | None = None
    command_note: str | None = None

    @property
    def time_optimal_s(self) -> float | None:
        """The time-optimal bound [s], or None when not computed."""
        return None if self.bound is None else float(self.bound.settling_s)

    def ratio_to_bound(self, key: str) -> float | None:
        """Settling time of method ``key`` over the bound (None if either is missing or 0)."""
        s, b = self.methods[key].metrics.settling_s, self.time_optimal_s
        return None if s is None or not b else float(s / b)

    def bound_trace(self, samples: int | None = None) -> dict[str, np.ndarray] | None:
        """The bound's witness input (least ``sum |u|`` among the inputs that settle in
        ``bound.samples`` samples) as a run of the plant alone, padded with ``u = 0`` (the
        stage is at rest after the witness's horizon): ``u`` [N], ``x`` (plant states), ``y``
        [m], ``samples`` long (default: the study's). None without a bound."""
        if self.bound is None:
            return None
        n_s = self.params.steps if samples is None else int(samples)
        p = self.loop.plant
        u = np.zeros(n_s)
        k = min(n_s, len(self.bound.u))
        u[:k] = self.bound.u[:k]
        w = np.zeros(n_s)
        m = min(n_s, len(self.w))
        w[:m] = self.w[:m]
        x = np.zeros((n_s, p.n))
        for j in range(n_s - 1):
            x[j + 1] = p.ap @ x[j] + p.bp * (u[j] + w[j])
        return {"u": u, "x": x, "y": x @ np.asarray(p.cp), "w": w}

    def witness_metrics(self) -> Metrics:
        """Settling, peak error and max |u| of the bound's witness (its settling is up to one
        sample above the bound: the witness is for whole samples)."""
        tr = self.bound_trace()
        if tr is None:
            raise ValueError("bound: not computed")
        return evaluate(self.loop.plant, tr, tr["w"], 0.0, tol=self.params.tol)

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` document (schema in docs/reproduce.md)."""
        methods = {}
        for k, r in self.methods.items():
            methods[k] = r.summary()
            methods[k]["ratio_to_bound"] = self.ratio_to_bound(k)
        bound = self.bound
        return {
            "parameters": asdict(self.params),
            "kappa": self.raw.kappa,
            "kappa_paper_initial_state": self.kappa_paper,
            "rows": {"raw": self.raw.raw_count, "pruned": self.rows.rows},
            "admissible_set": {
                "lp_tol": self.raw.info.get("lp_tol"),
                "prune_tol": self.rows.info.get("prune_tol"),
                "steady_state_rows": self.raw.info.get("steady_state_rows", 0),
                "z_ss_per_unit_r": self.raw.info.get("z_ss_per_unit_r"),
            },
            "loop": self.loop.report(),
            "paper_settling_s": {
                k: {"simulation": v[0], "experiment": v[1]} for k, v in PAPER.items()
            },
            "time_optimal_s": self.time_optimal_s,
            "time_optimal": None
            if bound is None
            else {
                "settling_s": float(bound.settling_s),
                "samples": int(bound.samples),
                "inner_settling_s": bound.inner_settling_s,
                "witness": self.witness_metrics().as_dict(),
                "delay_samples": _BOUND_DELAY,
                "tail_samples": _BOUND_TAIL,
            },
            "time_optimal_note": self.bound_note,
            "constraints": self.constraints.as_dict(),
            "least_peaks": None
            if self.least_peaks is None
            else {
                k: {"peak": v.peak, "limit": v.limit, "scale": v.scale}
                for k, v in self.least_peaks.items()
            },
            "command_note": self.command_note,
            "methods": methods,
        }

    def traces(self) -> dict[str, np.ndarray]:
        """Every method's per-sample ``<method>_u`` (controller output [N]) and ``<method>_r``
        (reference [m]), plus ``t`` [s] and ``w`` (disturbance [N]): the ``--traces`` file."""
        out: dict[str, np.ndarray] = {
            "t": np.arange(self.params.steps) * self.params.ts,
            "w": np.asarray(self.w, dtype=float),
        }
        for k, r in self.methods.items():
            out[f"{k}_u"] = np.asarray(r.trace["u"], dtype=float)
            out[f"{k}_r"] = np.asarray(r.trace["r"], dtype=float)
        return out


def limit_report(
    cl: ClosedLoop, x: np.ndarray, u: np.ndarray, w: np.ndarray, cons: Constraints
) -> dict[str, Any]:
    """The constrained quantities of a run: ``max_abs_u`` [N], ``max_abs_stroke`` [m] (the
    largest ``|y(t) - r*|`` at and between samples), ``max_abs_stroke_samples`` [m],
    ``max_abs_v`` [m/s], ``max_abs_du`` [N per sample] and, for each active limit, the samples
    over it: ``samples_over_u_lim``, ``samples_over_stroke`` (intervals whose path leaves the
    stroke), ``samples_over_v_max``, ``samples_over_du_max`` (None for an inactive limit)."""
    xp = np.asarray(x)[:, : cl.plant.n]
    q = trace_quantities(cl.plant, xp, u, w, 0.0)
    finite = all(np.all(np.isfinite(v)) for v in q.values())

    def mx(v: np.ndarray) -> float:
        return float(np.max(np.abs(v))) if finite else float("inf")

    rel = 1.0 + 1e-9
    lo, hi = cons.u_bounds
    out: dict[str, Any] = {
        "max_abs_u": mx(q["u"]),
        "max_abs_stroke": mx(q["stroke_between"]),
        "max_abs_stroke_samples": mx(q["stroke"]),
        "max_abs_v": mx(q["v"]),
        "max_abs_du": mx(q["du"]),
        "samples_over_u_lim": int(np.sum((q["u"] > hi * rel) | (q["u"] < lo * rel))),
        "samples_over_stroke": None,
        "samples_over_v_max": None,
        "samples_over_du_max": None,
    }
    if cons.stroke is not None:
        out["samples_over_stroke"] = int(np.sum(q["stroke_between"] > cons.stroke * rel))
    if cons.v_max is not None:
        out["samples_over_v_max"] = int(np.sum(np.abs(q["v"]) > cons.v_max * rel))
    if cons.du_max is not None:
        out["samples_over_du_max"] = int(np.sum(np.abs(q["du"]) > cons.du_max * rel))
    return out


def _run(
    key: str,
    cl: ClosedLoop,
    w: np.ndarray,
    params: StudyParams,
    *,
    governor: Any | None = None,
    **sim_kwargs: Any,
) -> MethodResult:
    trace = simulate(**cl.sim_blocks(), w=w, r_star=0.0, governor=governor, **sim_kwargs)
    m = evaluate(cl.plant, trace, w, 0.0, tol=params.tol)
    u = np.asarray(trace["u"])
    u_cmd = np.asarray(trace["u_cmd"])
    limit = params.u_lim * (1.0 + 1e-9)
    status = np.asarray(trace["status"])
    xp = np.asarray(trace["x"])[:, : cl.plant.n]
    coarse = settling_time(cl.plant, xp, u + w, 0.0, params.tol, intersample=False)
    extra: dict[str, Any] = {
        "settling_sample_resolution_s": coarse,
        "max_abs_u_cmd": float(np.max(np.abs(u_cmd))),
        "samples_over_limit": int(np.sum(np.abs(u) > limit)),
        "clipped": bool(sim_kwargs.get("u_sat") is not None),
    }
    extra.update(limit_report(cl, xp, u, w, params.constraints()))
    if governor is not None:
        extra["fallback_samples"] = int(np.sum(status == 1))
        extra["invalid_samples"] = int(np.sum(status == 2))
        extra["inadmissible_samples"] = int(np.sum(status == 3))
    return MethodResult(key=key, label=LABELS.get(key, key), metrics=m, trace=trace, extra=extra)


def _run_traced(
    key: str, cl: ClosedLoop, w: np.ndarray, params: StudyParams, trace: dict[str, Any]
) -> MethodResult:
    """Metrics of a run simulated outside ``simulate`` (the command governors; no clipping,
    so the plant input is the controller output ``u``)."""
    trace = {k: np.asarray(v) for k, v in trace.items()}
    m = evaluate(cl.plant, trace, w, 0.0, tol=params.tol)
    u = trace["u"]
    xp = trace["x"][:, : cl.plant.n]
    status = trace["status"]
    extra: dict[str, Any] = {
        "settling_sample_resolution_s": settling_time(
            cl.plant, xp, u + w, 0.0, params.tol, intersample=False
        ),
        "max_abs_u_cmd": float(np.max(np.abs(u))),
        "samples_over_limit": int(np.sum(np.abs(u) > params.u_lim * (1.0 + 1e-9))),
        "clipped": False,
    }
    extra.update(limit_report(cl, xp, u, w, params.constraints()))
    if "iterations" in trace:  # planned command governor: Newton iterations, CommandStatus
        it = trace["iterations"]
        extra["max_iterations"] = int(np.max(it))
        extra["mean_iterations"] = float(np.mean(it))
        extra["budget_samples"] = int(np.sum(status == 1))
        extra["stalled_samples"] = int(np.sum(status == 2))
        extra["invalid_samples"] = int(np.sum(status == 3))
    else:  # constant-reference CG: 1 = no constant reference admissible, current-sample rule;
        # 2 = not even the current sample's limits reachable (a state limit broken): held
        extra["fallback_samples"] = int(np.sum(status == 1))
        extra["held_samples"] = int(np.sum(status == 2))
    label = method_label(key, params.ts)
    return MethodResult(key=key, label=label, metrics=m, trace=trace, extra=extra)


# Settings of the bound (those of refgov.optimal's defaults, reported in the JSON).
_BOUND_DELAY = 1
_BOUND_TAIL = 40
_BOUND_CACHE: dict[tuple[Any, ...], OptimalResult] = {}


def _time_optimal(cl: ClosedLoop, params: StudyParams) -> OptimalResult:
    """:func:`refgov.optimal.time_optimal` for the study's plant, disturbance and limits,
    cached per process (it is the slowest part of the study, about 1-3 s of LPs at 1 ms, and
    depends only on the plant and on impulse, its width, the limits, tol, ts)."""
    p = cl.plant
    cons = params.constraints()
    w = np.full(params.impulse_samples, float(params.impulse))
    key = (
        np.asarray(p.ap).tobytes(),
        np.asarray(p.bp).tobytes(),
        np.asarray(p.cp).tobytes(),
        w.tobytes(),
        cons,
        float(params.tol),
        float(params.ts),
    )
    if key not in _BOUND_CACHE:
        if len(_BOUND_CACHE) > 64:
            _BOUND_CACHE.clear()
        _BOUND_CACHE[key] = time_optimal(
            p.ap,
            p.bp,
            p.cp,
            w if w.size > 1 else float(params.impulse),
            params.u_lim,
            params.tol,
            params.ts,
            tail=_BOUND_TAIL,
            delay=_BOUND_DELAY,
            constraints=None if _paper_limits(params) else cons,
        )
    return _BOUND_CACHE[key]


def _paper_limits(params: StudyParams) -> bool:
    """Only ``|u| <= u_lim`` (the paper's kind of limit, whatever its value)."""
    return params.constraints() == Constraints(u_lim=params.u_lim)


_SET_CACHE: dict[tuple[Any, ...], tuple[AdmissibleSet, AdmissibleSet]] = {}


def _admissible(cl: ClosedLoop, params: StudyParams) -> tuple[AdmissibleSet, AdmissibleSet]:
    """The admissible set of every limit, cached per process (a stroke limit needs about 180
    steps, some 1,100 rows, and about 2 s)."""
    limits: float | Constraints = params.u_lim if _paper_limits(params) else params.constraints()
    key = (cl.a.tobytes(), cl.b.tobytes(), cl.l.tobytes(), float(cl.d), limits, params.kappa)
    if key not in _SET_CACHE:
        if len(_SET_CACHE) > 32:
            _SET_CACHE.clear()
        _SET_CACHE[key] = admissible_set(cl, limits, kappa=params.kappa)
    return _SET_CACHE[key]


def _design(
    params: StudyParams, loop: ClosedLoop | None = None
) -> tuple[ClosedLoop, AdmissibleSet, AdmissibleSet, dict[str, LeastPeak] | None]:
    """:func:`design_loop` plus the least achievable peaks (None for ``|u|`` alone)."""
    params = params.validate()
    if loop is None:
        cl = paper_loop(params.mass, params.pole_hz, params.ts)
    else:
        if abs(loop.ts - params.ts) > 1e-12 * params.ts:
            raise ParameterError("ts", f"the loop samples at {loop.ts} s, params.ts = {params.ts}")
        cl = loop
    least = None
    cons = params.constraints()
    if not _paper_limits(params):
        # Refused up front (InfeasibleConstraint names the limit and the least figure).
        w = np.full(params.impulse_samples, float(params.impulse))
        least = check_feasible(cl.plant, cons, w)
    cl = augment(cl, cons)  # du_max: u_{k-1} becomes the controller's last state
    raw, rows = _admissible(cl, params)
    return cl, raw, rows, least


def design_loop(
    params: StudyParams, loop: ClosedLoop | None = None
) -> tuple[ClosedLoop, AdmissibleSet, AdmissibleSet]:
    """The study's design: the closed loop (the paper's rigid body and PID unless ``loop`` is
    given; augmented by the ``u_{k-1}`` state with a force-rate limit) and its admissible set
    ``(raw, pruned)`` for every limit of ``params.constraints()``. Limits no input can keep
    after the disturbance raise :class:`refgov.constraints.InfeasibleConstraint`. The pruned
    rows are the ones the governor (Proposed 2) and the design bundles use."""
    cl, raw, rows, _ = _design(params, loop)
    return cl, raw, rows


def run_study(
    params: StudyParams | None = None,
    variants: bool = True,
    loop: ClosedLoop | None = None,
    beyond: bool = True,
) -> Study:
    """Runs every method for ``params`` (default: the paper's setting).

    ``loop`` replaces the paper's rigid-body loop by any closed loop (for example a stage model
    with a resonance, :meth:`refgov.models.Plant.from_continuous`); ``params.mass`` and
    ``params.pole_hz`` are then not used and ``params.ts`` must equal the loop's sample period.
    ``beyond`` adds the time-optimal bound and the command governors of issue 6 (``command``,
    ``command_rt``, ``command_constant``); ``variants`` the open variants of Table I.
    """
    params = (params or StudyParams()).validate()
    cons = params.constraints()
    cl, raw, rows, least = _design(params, loop)
    w = np.zeros(params.steps)
    w[: params.impulse_samples] = params.impulse
    kp = kappa_at_state(raw, paper_initial_state(cl, params.impulse))
    gov: PredictionOptions = {"horizon": params.horizon, "beta": params.beta}
    methods: dict[str, MethodResult] = {}
    # Clipping is symmetric in the core: an asymmetric limit clips at the smaller magnitude.
    u_sat = min(-cons.u_bounds[0], cons.u_bounds[1])

    def add(key: str, **kw: Any) -> None:
        methods[key] = _run(key, cl, w, params, **kw)

    add("conventional1")
    add("proposed1", governor=build_governor(cl, None, **gov))
    add("conventional2", u_sat=u_sat)
    add("proposed2", governor=build_governor(cl, rows, **gov))
    if variants:
        # Hanus conditioning: the controller state moves as if fed the error that would have
        # produced the applied (clipped) output, e' = e + (u - u_cmd)/D_c (for the u_{k-1}
        # state this stores the applied output).
        k = cl.controller
        add("conventional2_backcalc", u_sat=u_sat, aw_gain=k.bc / k.dc)
        add("conventional2_conditional", u_sat=u_sat, conditional=True)
        add("proposed2_literal", governor=build_governor(cl, rows, alpha_rule="literal", **gov))
        add(
            "proposed2_positive_only",
            governor=build_governor(cl, rows, alpha_rule="positive_only", **gov),
        )
        add("proposed2_fallback_hold", governor=build_governor(cl, rows, fallback="hold", **gov))
        add("proposed2_fallback_rbar", governor=build_governor(cl, rows, fallback="rbar", **gov))
        add("proposed2_srg", governor=build_governor(cl, rows, rbar="previous", **gov))
    bound: OptimalResult | None = None
    note: str | None = None
    cmd_note: str | None = None
    if beyond:
        design = None
        if _paper_limits(params):
            design = cg.design_command_governor(cl, params.u_lim, admissible=rows)
        else:
            try:
                design = cg.design_command_governor(cl, cons, admissible=rows)
            except (TypeError, ValueError) as err:
                if isinstance(err, ParameterError):
                    raise
                # A command.py that knows only |u| <= u_lim: report, do not run it unguarded.
                cmd_note = (
                    "command governor not run: this refgov.command designs for |u| <= u_lim "
                    f"only ({type(err).__name__})"
                )
        if design is not None:
            for key, kw in (("command", {"max_iter": 60}), ("command_rt", cg.rt_setting(design))):
                trace = cg.simulate_rust(cl, design, w, **kw)
                methods[key] = _run_traced(key, cl, w, params, trace)
        methods["command_constant"] = _run_traced(
            "command_constant", cl, w, params, cg.simulate_constant_cg(cl, rows, w)
        )
        try:
            bound = _time_optimal(cl, params)
        except ValueError as err:  # e.g. no real logarithm of the sample map: report, go on
            note = f"time-optimal bound not computed: {err}"
    return Study(
        params=params,
        loop=cl,
        raw=raw,
        rows=rows,
        kappa_paper=kp,
        methods=methods,
        w=w,
        bound=bound,
        bound_note=note,
        constraints=cons,
        least_peaks=least,
        command_note=cmd_note,
    )
