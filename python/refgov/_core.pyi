"""Type stub of the compiled Rust core, ``refgov._core`` (crates/refgov-py).

Units: references and positions in m, forces in N, everything per sample (Ts) of the loop.
"""

from typing import Any, Literal, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

__all__ = [
    "Decision",
    "Governor",
    "GovernorF32",
    "simulate",
    "run_loop",
    "stage_preset",
    "settling_samples",
    "control_summary",
    "CommandDecision",
    "CommandGovernor",
    "simulate_command",
    "simulate_command_batch",
    "write_scalar_bundle",
    "write_command_bundle",
    "load_bundle",
    "read_bundle",
    "replay_bundle",
]

# Names of the stub only (underscored: they do not exist in the compiled module).
_ArrayLike = npt.ArrayLike
_Status = Literal["admissible", "fallback", "invalid_input", "inadmissible"]
_GuaranteeName = Literal["all_future", "current_sample", "none"]
_CommandStatus = Literal["converged", "budget", "stalled", "invalid_input"]

# PyO3 classes cannot be subclassed (final); their constructor is PyO3's __new__ (#[new]),
# they have no __init__ of their own.

@final
class Decision:
    """The result of one governor step."""

    @property
    def r(self) -> float:
        """Applied reference [m]."""
    @property
    def alpha(self) -> float:
        """Blend factor of r(alpha) = (1 - alpha) rbar + alpha r_opt (always finite)."""
    @property
    def r_opt(self) -> float:
        """Unconstrained MPC reference [m]."""
    @property
    def status(self) -> _Status:
        """What the step did."""
    @property
    def guarantee(self) -> _GuaranteeName:
        """What the applied reference guarantees for the constrained output, under the model."""

@final
class Governor:
    """The reference governor: built once from the closed loop and the admissible-set rows."""

    def __new__(
        cls,
        a: _ArrayLike,
        b: _ArrayLike,
        c: _ArrayLike,
        h: _ArrayLike,
        g: _ArrayLike,
        m: _ArrayLike,
        *,
        horizon: int = 3,
        weights: _ArrayLike | None = None,
        beta: float = 10.0,
        rbar: Literal["scaled", "previous"] = "scaled",
        target: Literal["r_opt", "r_star"] = "r_opt",
        alpha_rule: Literal["sign_aware", "literal", "positive_only"] = "sign_aware",
        fallback: Literal["nearest", "hold", "rbar"] = "nearest",
        current_rows: int | None = None,
        r0: float = 0.0,
    ) -> Self: ...
    def step(self, x: _ArrayLike, r_star: float) -> Decision:
        """One step for closed-loop state x (n,) and original reference r_star [m]."""
    def r_opt(self, x: _ArrayLike, r_star: float) -> float:
        """The unconstrained MPC reference [m] at x."""
    def interval(self, x: _ArrayLike) -> tuple[float, float]:
        """Admissible constant references (lo, hi) [m] at x; lo > hi when empty."""
    def reset(self, r0: float = 0.0) -> None:
        """Forget the past: the held reference becomes r0 [m]."""
    @property
    def n(self) -> int: ...
    @property
    def rows(self) -> int: ...
    @property
    def horizon(self) -> int: ...
    @property
    def last_reference(self) -> float: ...

@final
class GovernorF32:
    """The scalar governor stepped in single precision on rows certified for |x| <= x_box
    (docs/precision.md)."""

    def __new__(
        cls,
        a: _ArrayLike,
        b: _ArrayLike,
        c: _ArrayLike,
        h: _ArrayLike,
        g: _ArrayLike,
        m: _ArrayLike,
        x_box: _ArrayLike,
        *,
        horizon: int = 3,
        weights: _ArrayLike | None = None,
        beta: float = 10.0,
        rbar: Literal["scaled", "previous"] = "scaled",
        target: Literal["r_opt", "r_star"] = "r_opt",
        alpha_rule: Literal["sign_aware", "literal", "positive_only"] = "sign_aware",
        fallback: Literal["nearest", "hold", "rbar"] = "nearest",
        current_rows: int | None = None,
        r0: float = 0.0,
    ) -> Self: ...
    def step(self, x: _ArrayLike, r_star: float) -> Decision:
        """One f32 step; x (n,) and r_star [m] are rounded to f32 here."""
    def interval(self, x: _ArrayLike) -> tuple[float, float]:
        """The interval (lo, hi) [m] the f32 rows admit at x; lo > hi when empty."""
    def reset(self, r0: float = 0.0) -> None:
        """Forget the past: the held reference becomes r0 [m] (rounded to f32)."""
    def rows_f32(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The certified rows (h, g, m) as float32 arrays (what the step scans)."""
    @property
    def margin(self) -> np.ndarray:
        """Each row's tightening in the row's units (N); empty for a loaded bundle."""
    @property
    def x_box(self) -> np.ndarray:
        """The certified state box (float32)."""
    @property
    def n(self) -> int: ...
    @property
    def rows(self) -> int: ...
    @property
    def horizon(self) -> int: ...
    @property
    def last_reference(self) -> float: ...

def simulate(
    ap: _ArrayLike,
    bp: _ArrayLike,
    cp: _ArrayLike,
    ac: _ArrayLike,
    bc: _ArrayLike,
    cc: _ArrayLike,
    dc: float,
    w: _ArrayLike,
    *,
    r_star: float | _ArrayLike | None = None,
    governor: Governor | GovernorF32 | None = None,
    u_sat: float | None = None,
    aw_gain: _ArrayLike | None = None,
    conditional: bool = False,
    bw: _ArrayLike | None = None,
    xp0: _ArrayLike | None = None,
    xc0: _ArrayLike | None = None,
) -> dict[str, np.ndarray]:
    """Run len(w) samples of plant + controller (+ governor) in Rust.

    Returns arrays r, alpha, r_opt, status (uint8), guarantee (uint8), u, u_cmd [N], y [m]
    (each (N,)) and x (N, n), the closed-loop state [x_p, x_c] at the start of each sample.
    """

def run_loop(
    stage: dict[str, float | int | bool | tuple[float, float]],
    ac: _ArrayLike,
    bc: _ArrayLike,
    cc: _ArrayLike,
    dc: float,
    w: _ArrayLike,
    *,
    r_star: float | _ArrayLike | None = None,
    governor: Governor | CommandGovernor | None = None,
    period: float = 1e-3,
    realtime: bool = False,
    spin: float = 0.0,
    u_sat: float | None = None,
    aw_gain: _ArrayLike | None = None,
    conditional: bool = False,
    velocity_comp: float = 0.0,
    est_map: _ArrayLike | None = None,
    fifo_priority: int | None = None,
    lock_memory: bool = False,
    cpu: int | None = None,
    cpu_dma_latency: int | None = None,
    max_jump: float | None = None,
    overrun_every: int = 0,
    overrun: float = 0.0,
    floor: bool = False,
) -> dict[str, np.ndarray | dict[str, object]]:
    """Run the 1 ms control loop (refgov-rt) for len(w) periods against the simulated stage
    (stage: SimParams fields, see refgov.stage), in real time or as fast as possible.

    Returns arrays y, v_est, r, alpha, r_opt, u_cmd, u, w, pos_true, vel_true (float64),
    status, executed (uint8), latency_ns, compute_ns (int64), each (N,); "timing" (statistics,
    cycles, misses, overruns, late_wakeups, wall_s, mean_period_ns) and "rt" (what the OS
    granted for each optional real-time setting). governor: a Governor or a CommandGovernor
    (a copy reset to its r0 is stepped); with a CommandGovernor, alpha holds the Newton
    iterations, r_opt the plan's r_c and status its code (0 converged, 1 budget, 2 stalled,
    3 invalid input). Faults: max_jump [m] rejects a measurement further from the
    constant-velocity prediction, overrun_every / overrun [s] inject a computation overrun;
    stage faults are SimParams fields (lost_frame_every, glitch_every, glitch_counts,
    nonfinite_every). floor: the machine's floor interleaved at t_k + T/2 (real time). Also
    returns fault (uint8 flags) and floor_latency_ns (int64, -1 when not measured); "timing"
    also "floor" and "faults".
    """

def stage_preset(name: str, mass: float = 14.0) -> dict[str, float | int | tuple[float, float]]:
    """The named simulated stage ("ideal" or "experiment") as SimParams fields (SI units),
    defined once in refgov-rt."""

def settling_samples(
    y: np.ndarray, ts: float, tol: float = 1e-6, r_star: float = 0.0
) -> float | None:
    """Settling time [s] at sample resolution (refgov_rt::report::settling)."""

def control_summary(
    y: np.ndarray,
    pos_true: np.ndarray,
    u: np.ndarray,
    status: np.ndarray,
    ts: float,
    *,
    u_lim: float = 6.0,
    tol: float = 1e-6,
    every: int | None = None,
    first: int = 0,
) -> dict[str, float | int | None]:
    """The control summary of a run (refgov_rt::report::control; keys as
    refgov.rt.control_summary)."""

@final
class CommandDecision:
    """The result of one command-governor step (refgov.command, docs/beyond.md)."""

    @property
    def r(self) -> float:
        """Applied reference [m]."""
    @property
    def u(self) -> float:
        """Controller output this reference gives under the model, L x + D r [N]."""
    @property
    def r_c(self) -> float:
        """The certified plan's terminal constant reference [m] (without a certified plan:
        the last decision variable, or the reference applied)."""
    @property
    def cost(self) -> float:
        """Objective of the plan used."""
    @property
    def iterations(self) -> int:
        """Newton iterations used."""
    @property
    def status(self) -> _CommandStatus:
        """How the solve ended."""
    @property
    def deadline(self) -> int:
        """Settling deadline of the plan (predicted samples from now)."""
    @property
    def meets_deadline(self) -> bool:
        """Whether the plan meets its deadline."""
    @property
    def guarantee(self) -> _GuaranteeName:
        """What is guaranteed: "all_future" (a certified plan is followed, every limit at every
        future sample),
        "current_sample" (no certified plan yet; this sample's limits hold) or "none"."""
    @property
    def shifted(self) -> bool:
        """Whether the shifted previous plan was applied (the solver's was not certified)."""

@final
class CommandGovernor:
    """The planned command governor; matrices from
    ``refgov.command.design_command_governor(...).core_kwargs()``."""

    def __new__(
        cls,
        h: _ArrayLike,
        fx: _ArrayLike,
        fr: _ArrayLike,
        a: _ArrayLike,
        b0: _ArrayLike,
        bx: _ArrayLike,
        br: _ArrayLike,
        mu: _ArrayLike,
        l_row: _ArrayLike,
        d: float,
        u_lim: float,
        *,
        step_of: _ArrayLike | None = None,
        mu_late: _ArrayLike | None = None,
        max_iter: int = 60,
        line_search: int = 30,
        shift: int = 0,
        r0: float = 0.0,
        deadline_grow: int = 0,
        deadline_hold: int = 4,
        deadline_tol: float = 0.2,
        check: dict[str, Any] | None = None,
        solver: Literal["penalty", "bounds"] = "penalty",
        work_budget: int | None = None,
    ) -> Self: ...
    def step(self, x: _ArrayLike, r_star: float) -> CommandDecision:
        """One step for closed-loop state x (n,) and original reference r_star [m]."""
    def certified_plan(self) -> tuple[np.ndarray, float] | None:
        """The certified plan for the coming sample (u (N,) [N], r_c [m]), or None."""
    def work_charged(self) -> tuple[int, int, int, int, int, int]:
        """The last step's bounds-solve work charged against its budget [instructions]:
        (iteration, gradient, sync, factor, solve, path)."""
    @property
    def certifies(self) -> bool:
        """Whether the governor was built with certification data (``check``)."""
    def plan(self) -> np.ndarray:
        """The last plan (u blocks [N], then r_c [m] for a "constant" design)."""
    def reset(self, r0: float = 0.0) -> None:
        """Forget the past: plan zeroed, deadline 0, held reference r0 [m]."""
    @property
    def n(self) -> int: ...
    @property
    def nz(self) -> int: ...
    @property
    def rows(self) -> int: ...

def simulate_command(
    ap: _ArrayLike,
    bp: _ArrayLike,
    cp: _ArrayLike,
    ac: _ArrayLike,
    bc: _ArrayLike,
    cc: _ArrayLike,
    dc: float,
    w: _ArrayLike,
    governor: CommandGovernor,
    *,
    r_star: float = 0.0,
    bw: _ArrayLike | None = None,
    xp0: _ArrayLike | None = None,
    xc0: _ArrayLike | None = None,
) -> dict[str, np.ndarray]:
    """Run len(w) samples of plant + controller + command governor (a copy, reset) in Rust,
    no clipping. Returns arrays r, u, y, r_c, iterations, status (uint8 index into
    CommandStatus), deadline, guarantee (uint8 index into all_future, current_sample, none),
    each (N,), and x (N, n)."""

def simulate_command_batch(
    ap: _ArrayLike,
    bp: _ArrayLike,
    cp: _ArrayLike,
    ac: _ArrayLike,
    bc: _ArrayLike,
    cc: _ArrayLike,
    dc: float,
    governor: CommandGovernor,
    x0: _ArrayLike,
    steps: int,
    *,
    first_iter: int = 60,
) -> dict[str, np.ndarray]:
    """From each row of x0 (runs, n), no disturbance, ``steps`` samples of the governor (a
    copy, reset per run; first step with ``first_iter`` Newton iterations, the others with its
    own budget). Returns r (runs, steps), guarantee (runs, steps) uint8, x (runs, steps, n)."""

# Design bundles (format: docs/deploy.md; defined once in refgov_core::bundle).

def write_scalar_bundle(
    a: _ArrayLike,
    b: _ArrayLike,
    c: _ArrayLike,
    h: _ArrayLike,
    g: _ArrayLike,
    m: _ArrayLike,
    *,
    u_lim: float,
    ts: float,
    horizon: int = 3,
    weights: _ArrayLike | None = None,
    beta: float = 10.0,
    rbar: Literal["scaled", "previous"] = "scaled",
    target: Literal["r_opt", "r_star"] = "r_opt",
    alpha_rule: Literal["sign_aware", "literal", "positive_only"] = "sign_aware",
    fallback: Literal["nearest", "hold", "rbar"] = "nearest",
    current_rows: int | None = None,
    r0: float = 0.0,
    provenance: dict[str, Any] | None = None,
    precision: Literal["f64", "f32"] = "f64",
    x_box: _ArrayLike | None = None,
    loop_blocks: dict[str, Any] | None = None,
) -> bytes:
    """A scalar-governor bundle: the arguments of Governor(...) plus the limit u_lim [N] the
    rows encode, the sample period ts [s], provenance (str keys [a-z0-9_]+, values str()'d)
    and the precision of the stored reals ("f32": the rows certified for |x| <= x_box, which
    is then required; docs/precision.md); loop_blocks (ac, bc, cc, dc, ap, bp, cp: the
    controller and the plant model, which must form the closed loop) stored when given.
    Validated by loading before it is returned; ValueError names what is wrong."""

def write_command_bundle(
    h: _ArrayLike,
    fx: _ArrayLike,
    fr: _ArrayLike,
    a: _ArrayLike,
    b0: _ArrayLike,
    bx: _ArrayLike,
    br: _ArrayLike,
    mu: _ArrayLike,
    l_row: _ArrayLike,
    d: float,
    u_lim: float,
    *,
    a_loop: _ArrayLike,
    ts: float,
    b_loop: _ArrayLike | None = None,
    c_loop: _ArrayLike | None = None,
    step_of: _ArrayLike | None = None,
    mu_late: _ArrayLike | None = None,
    max_iter: int = 60,
    line_search: int = 30,
    shift: int = 0,
    r0: float = 0.0,
    deadline_grow: int = 0,
    deadline_hold: int = 4,
    deadline_tol: float = 0.2,
    provenance: dict[str, Any] | None = None,
    precision: Literal["f64", "f32"] = "f64",
    check: dict[str, Any] | None = None,
    loop_blocks: dict[str, Any] | None = None,
    solver: Literal["penalty", "bounds"] = "penalty",
    work_budget: int | None = None,
) -> bytes:
    """A command-governor bundle: the arguments of CommandGovernor(...) (check, the
    certification data, included: the bundle then holds every limit of the design and the
    loaded governor certifies) plus the closed loop's a_loop (n, n) (its stability is
    checked), the sample period ts [s], provenance and precision."""

def load_bundle(data: bytes) -> Governor | GovernorF32 | CommandGovernor:
    """Validates a bundle (magic, version, length, CRC-32C, sections, dimensions, options,
    finiteness, positive limits, design ID, stable closed loop) and builds its governor.
    ValueError names what is wrong; no governor is built from a bad bundle."""

def read_bundle(data: bytes) -> dict[str, object]:
    """Validates a bundle like load_bundle and returns what it holds: kind, precision,
    version, length, crc32c, design_id, spectral_radius, n, rows, nz, horizon, u_lim, ts,
    options, provenance, sections [(name, type, count)], arrays {name: ndarray}."""

def replay_bundle(data: bytes, x: _ArrayLike, r_star: _ArrayLike) -> dict[str, np.ndarray]:
    """Loads a bundle and steps a fresh governor through x (N, n) with r_star (N,), in
    order, as a runtime does (the step behind the C ABI; non-finite entries allowed).
    Returns r, alpha, r_opt (float64) and status, guarantee (int32), each (N,)."""
