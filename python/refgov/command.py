"""A command governor that plans a short reference sequence (offline design, comparison).

Architecture (unchanged from the paper): the PID loop ``x+ = A x + B r``, ``u = L x + D r`` is
left as designed; the governor only chooses the reference r each sample. Unlike the scalar
governor it plans a whole sequence: free references over a horizon of ``sum(blocks)`` samples
(move blocking: one value per block), then one constant reference ``r_c`` held forever.

Change of variables. Because the loop has a direct feedthrough ``D != 0`` (PID), the predicted
controller output is a bijection of the reference at each predicted sample,
``r_j = (u_j - L x_j) / D``, so the plan is parametrized by the predicted controller outputs
``u_j`` (piecewise constant over the blocks) and ``r_c``. In these variables ``|u_j| <= u_lim``
at every predicted sample is a plain box, and the prediction is linear:
``x_{j+1} = (A - B L / D) x_j + (B / D) u_j`` inside the horizon, ``x_{j+1} = A x_j + B r_c``
after it. The decision variables are ``z = [u-block values, r_c]``.

Per-sample problem (all terms affine in the state x and the original reference r*)::

    minimize   1/2 z' H z + f(x, r*)' z + 1/2 sum_i mu_i max(0, a_i' z - b_i(x, r*))^2
    subject to -u_lim <= z_j <= u_lim  (the u blocks; r_c is free)

* ``H, f``: time-weighted squared error ``sum_j q_j (y_j - r*)^2`` over the horizon and a long
  tail after it (the loop's own response to r_c), a tiny move penalty, and ``(r_c - r*)^2``;
* rows ``a_i' z <= b_i``, softened by the squared hinge with weights ``mu_i``:
  the maximal output admissible set of the constant reference r_c at the end of the horizon
  (the terminal set: with r_c held, |u| <= u_lim for ever), and the settling band
  ``|y_j - r*| <= band tol`` at the predicted samples, which is what makes the plan
  settling-time minded rather than energy minded.

The solve is a projected Newton method on the box with the active hinge rows (piecewise
quadratic, so it ends in a few iterations when the active sets settle), with a fixed iteration
budget and a backtracking line search; the first block is applied. The answer is always a
reference that keeps the current sample's limit, because the applied ``u_0`` is clamped into
the box, whatever the solver reached. The Rust core (``refgov._core.CommandGovernor``) runs the
per-sample solve on these matrices; this module builds them. The independent NumPy twin the
tests check the core against is ``tests/reference_command.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from refgov.admissible import admissible_set, determine_kappa, prune
from refgov.constraints import Constraints, augment, outputs
from refgov.models import ClosedLoop, ParameterError, paper_loop

__all__ = [
    "DEADLINE_TOL",
    "DESIGN_TS",
    "HORIZON_S",
    "LEGACY_DESIGN",
    "LIMIT_MARGIN",
    "LIMIT_WEIGHT",
    "RT_DESIGN",
    "RT_FAST_MAX_ITER",
    "RT_FAST_TS",
    "RT_ITER_WORK_REF",
    "RT_MAX_ITER",
    "RT_ITER_BUDGET",
    "RT_MIN_BUDGET",
    "RT_STEP_WORK",
    "SOLVER",
    "TAIL_S",
    "CommandDesign",
    "compare_methods",
    "plot_comparison",
    "design_command_governor",
    "rt_max_iter",
    "run_command_governor",
    "rt_setting",
    "rt_step_bound",
    "rt_work_budget",
    "core_governor",
    "core_governor_kwargs",
    "default_blocks",
    "LEAN_SIZE",
    "MODE_DAMPING",
    "RESONANT_SIZE",
    "design_size",
    "lightly_damped_modes",
    "time_settings",
    "simulate_constant_cg",
    "simulate_rust",
]


@dataclass(frozen=True)
class CommandDesign:
    """Offline matrices of the command governor (SI units; y scaled to um inside the cost).

    Per sample, with the closed-loop state x (n,) and the original reference r* [m]::

        f = fx @ x + fr * r*,   b = b0 - bx @ x + br * r*,   rows a (rows, nz), weights mu.

    Attributes:
        h: (nz, nz) cost Hessian (positive definite).
        fx, fr: cost gradient terms.
        a, b0, bx, br, mu: penalized rows ``a z <= b`` and their weights.
        step_of: (rows,) predicted sample of each band row (-1: not a band row); empty when
            the design has no deadline.
        mu_late: (rows,) weights of the band rows at and after the deadline.
        l_row, d: ``u = l_row x + d r`` of the loop (to turn ``u_0`` into ``r_0``).
        blocks: samples per u block (the horizon is their sum).
        u_lim: controller output limit [N] (the largest magnitude allowed).
        constraints: the limits the plan keeps (hard, certified).
        check: the certification data of ``refgov._core.CommandGovernor`` (``check=``): the
            loop ``a``, ``b``, the constrained outputs ``cz``, ``dz``, ``ez``, ``lo``, ``hi``,
            ``block_of`` (per horizon sample, the variable holding its output), the terminal
            set's rows ``th x + tg r_c <= tm + te r*`` and the rounding ``tol``; None: no
            certification (only the current sample's ``|u|`` limit is kept).
        info: the settings used.
        deadline_tol: excess [um] over ``band_tol`` a band row may have in a plan that
            counts as settled (the core's ``deadline_tol``, in the band rows' unit).
        solver: the core's per-sample algorithm for this design (``"penalty"`` or
            ``"bounds"``; :func:`core_governor_kwargs` passes it).
    """

    h: np.ndarray
    fx: np.ndarray
    fr: np.ndarray
    a: np.ndarray
    b0: np.ndarray
    bx: np.ndarray
    br: np.ndarray
    mu: np.ndarray
    step_of: np.ndarray
    mu_late: np.ndarray
    l_row: np.ndarray
    d: float
    blocks: tuple[int, ...]
    u_lim: float
    constraints: Constraints = field(default_factory=Constraints)
    check: dict[str, Any] | None = None
    info: dict[str, Any] = field(default_factory=dict)
    deadline_tol: float = 0.2
    solver: str = "penalty"

    @property
    def nz(self) -> int:
        """Number of decision variables (u blocks + r_c)."""
        return int(self.h.shape[0])

    def core_kwargs(self) -> dict[str, Any]:
        """Arguments of ``refgov._core.CommandGovernor`` (same names)."""
        return {
            "h": self.h,
            "fx": self.fx,
            "fr": self.fr,
            "a": self.a,
            "b0": self.b0,
            "bx": self.bx,
            "br": self.br,
            "mu": self.mu,
            "step_of": self.step_of if self.step_of.size else None,
            "mu_late": self.mu_late if self.mu_late.size else None,
            "l_row": self.l_row,
            "d": self.d,
            "u_lim": self.u_lim,
            "check": self.check,
            "deadline_tol": self.deadline_tol,
        }


#: Newton iteration budget of the real-time operating point (``command_rt``): every case of
#: scripts/command_ratios.py within 1.009x of the bound at 5 iterations and at every budget from
#: 5 to 60 with the default design (4: 1.067x on the 150 N case; docs/beyond.md, "The settling
#: at a small budget (issue 11, seventh pass)"). 10 before the warm start on the blocks and the
#: budget-stopped misses that keep the deadline.
RT_MAX_ITER = 5

#: Newton iteration budget of the real-time operating point at a sample period of at most
#: :data:`RT_FAST_TS` (:func:`rt_max_iter`).
RT_FAST_MAX_ITER = 3

#: The longest sample period [s] that takes :data:`RT_FAST_MAX_ITER` iterations
#: (:func:`rt_max_iter`): two samples or more per 1 ms of plan time.
RT_FAST_TS = 0.5e-3


def rt_max_iter(ts: float) -> int:
    """The real-time setting's Newton iteration budget per sample at the sample period ``ts``
    [s]: :data:`RT_MAX_ITER` (5) for ``ts > RT_FAST_TS`` (the 1 ms loop), :data:`RT_FAST_MAX_ITER`
    (3) for ``ts <= RT_FAST_TS`` (0.5 ms, 2 kHz, and faster).

    The rule counts iterations per unit of plan time. The time-based design
    (:func:`time_settings`) plans over the same 80 ms at every period, so from one sample to
    the next the problem moves by ``ts`` of plan time, and the warm start (the shifted plan,
    the carried fixed set) is closer the shorter ``ts`` is. At ``ts <= 0.5 ms`` three
    iterations per sample are 6 or more per millisecond of plan time, more than the 1 ms loop's
    5; fewer than 3 per sample are not enough at any period (one to two iterations move too
    few variables onto or off their bounds after the disturbance; docs/beyond.md, "The
    settling at 1-3 iterations"). 4 is not used: at 1 ms and at 0.5 ms it loses 6-7 % on the
    150 N and 4 N cases where 3 and 5 do not.

    Measured (the paper's stage, 100 N x 1 ms, |u| <= 6 N, the default design; settling over
    the time-optimal bound, 0 samples over the limit in every run; docs/beyond.md, "The 10 kHz
    real-time setting (issue 11, eleventh pass)"; scripts/command_rt_periods.py): at 0.1 ms 3
    iterations 1.0010x (2: 1.0171x, 5 and 60: 1.0010x); at 0.2 ms 1.0037x (5: 1.0012x); at
    0.5 ms 1.0020x (5: 1.0033x); at 0.75 ms, where the rule keeps 5, 1.0042x (3 the same; the
    4 N case 1.0008x at 5, 1.0057x at 3); at 1 ms 3 iterations lose the rate-limited cases
    (1.53x). The worst step at 0.1 ms falls from 131.6 k to 92.6 k instructions.
    """
    if not (np.isfinite(ts) and ts > 0):
        raise ValueError(f"ts: must be positive and finite, got {ts!r}")
    # A relative margin: 0.5 ms computed as 1 / 2000 is the same period.
    return RT_FAST_MAX_ITER if ts <= RT_FAST_TS * (1 + 1e-9) else RT_MAX_ITER


#: The real-time setting's bound on the work of one step [instructions] for designs of the
#: default size (callgrind ``Ir``; about 19.6 us at the ~9.2 instructions per ns of the latency
#: bench's worst sample): :func:`rt_work_budget` gives the bounds solver the rest after the
#: fixed part's bound (docs/beyond.md, "A bound that fits 20 us: the real-time work budget
#: (issue 11, eleventh pass)"). 180 k since the fixed part's worst paths were paid in full
#: ("The fixed part's worst paths"): with 175 k the budget fell to 144.8 k and the u_lim 10 N
#: parameter set, whose largest charged step is 147.2 k, settled at 1.120x (1.001x unbudgeted).
RT_STEP_WORK = 180_000

#: The per-iteration work of the solver's cost model (:func:`refgov.work.work_bound`, every cap
#: reached) up to which a design counts as of the default size (the default design: 65.7 k at
#: 1 ms, 66.2 k at 0.1 ms); a larger design's step bound is :data:`RT_STEP_WORK` scaled by its
#: own model's ratio to this (the stroke / speed / rate rows: 2.6x / 1.8x / 1.8x, all three
#: 4.3x), so that it gets as many of its own worst iterations as a default-size one.
RT_ITER_WORK_REF = 70_000.0

#: The least work budget per step [instructions] of a default-size design (scaled as the step
#: bound for larger ones): the default-size cases settle within 1.006x from about 130 k at 5
#: iterations (1.10x at 120 k on the paper's case); where a design's fixed part's bound leaves
#: less of its step bound (the 0.1 ms design's terminal set, the limit designs' certification),
#: the budget is this and the step bound grows by the difference (docs/beyond.md, "A bound that
#: fits 20 us").
RT_MIN_BUDGET = 130_000

#: The most work budget per iteration of the real-time iteration count [instructions] (a
#: default-size design; scaled as the step bound for larger ones): the budget is at most
#: ``rt_max_iter(ts)`` times this, so that with fewer iterations (3 at 0.1 ms) the budget and
#: the step bound shrink with them. At 5 iterations it is above every design's budget (160 k
#: against the default design's 149.8 k) and changes nothing; at 0.1 ms it gives 96 k instead
#: of :data:`RT_MIN_BUDGET`, above the 0.1 ms replay's largest charged step (91.4 k, so the
#: replay is the same bits), and that case settles at 1.0010x from a budget of 80 k
#: (``python scripts/command_ratios.py --cases ts_0.1ms --budgets rt --work-budgets
#: 70000,80000,90000,rt``: 1.0148x at 70 k).
RT_ITER_BUDGET = 32_000


def rt_work_budget(design: CommandDesign) -> int:
    """The real-time setting's work budget per step [instructions] for ``design``: a function
    of the design's dimensions only, so that the whole step is bounded by construction by
    ``fixed + budget`` (:func:`rt_step_bound`). The step bound is :data:`RT_STEP_WORK`, scaled
    up for designs whose cost model per iteration exceeds :data:`RT_ITER_WORK_REF`; the budget
    is that less the fixed part's bound (:func:`refgov.work.fixed_bound`), at least
    :data:`RT_MIN_BUDGET` (scaled the same), and at most :data:`RT_ITER_BUDGET` (scaled the
    same) per iteration of the real-time count at the design's sample period
    (:func:`rt_max_iter`): at 5 iterations that cap is above the budget, at 3 (0.1 ms) it sets
    it (96 k)."""
    return int(rt_step_bound(design)["budget"])


def rt_setting(design: CommandDesign) -> dict[str, int]:
    """The real-time setting of ``design`` as :func:`simulate_rust` / :func:`core_governor`
    keywords: ``max_iter`` (:func:`rt_max_iter` at the design's sample period) and
    ``work_budget`` (:func:`rt_work_budget`)."""
    ts = float(design.info.get("ts", DESIGN_TS))
    return {"max_iter": rt_max_iter(ts), "work_budget": rt_work_budget(design)}


def rt_step_bound(design: CommandDesign) -> dict[str, float]:
    """The real-time setting's data-independent bound per step [instructions]: ``fixed`` (the
    work outside the iterations, :func:`refgov.work.fixed_bound`), ``budget`` (the iterations'
    work budget, every kernel charged its worst case before it runs), ``step`` (their sum),
    ``scale`` (the step bound over :data:`RT_STEP_WORK`) and the model's ``per_iteration``."""
    from refgov.work import step_bounds

    b = step_bounds(design, RT_MAX_ITER)
    scale = max(1.0, b["per_iteration"] / RT_ITER_WORK_REF)
    step = float(int(RT_STEP_WORK * scale))
    least = max(int(step - b["fixed"]), int(RT_MIN_BUDGET * scale))
    iterations = rt_max_iter(float(design.info.get("ts", DESIGN_TS)))
    budget = float(min(least, int(RT_ITER_BUDGET * scale) * iterations))
    return {
        "fixed": float(int(b["fixed"]) + 1),
        "budget": budget,
        "step": float(int(b["fixed"]) + 1) + budget,
        "scale": scale,
        "per_iteration": b["per_iteration"],
    }


#: The sample period [s] the command governor's per-sample settings are stated for (the paper's
#: 1 ms loop). A ``time_based`` design keeps the plan's view of *time* at another sample period:
#: the horizon (:data:`HORIZON_S`), the tail, the spacing of the band rows, and the weights
#: summed over samples (error, moves, the rest tolerance per sample) are rescaled by
#: ``ts / DESIGN_TS``, so the 1 ms design is unchanged and a 10 kHz design plans over the same
#: 80 ms (:func:`time_settings`).
DESIGN_TS = 1e-3

#: The default horizon [s]: the time-optimal braking and settling of the paper's case
#: (about 17 ms braking, 37-39 ms to settle) fit in it with margin, and the 150 N case's landing
#: (59 ms) too (at 64 ms, the design before, it sat at the horizon's last samples: 1.117x the
#: bound at 10 iterations with the bounds solver, 1.0017x with 80 ms).
HORIZON_S = 80e-3

#: The per-sample algorithm of the default design (``refgov._core.CommandGovernor``'s
#: ``solver``): the |u| rows kept exactly as bounds (docs/beyond.md, "The |u| rows as exact
#: bounds"); :data:`LEGACY_DESIGN`'s is ``"penalty"``.
SOLVER = "bounds"

#: Weight of the limit rows of each output other than u, relative to ``box_weight`` (per
#: output name of :func:`refgov.constraints.outputs`): these rows (two plan variables for the
#: rate, the state for stroke and speed) stay penalties in either solver, and at the full
#: weight each of them joins the solve one per iteration (the 10-iteration rate-limited runs
#: lost 4-6 %). 1e-3 with the margin below: the plan's excess over a tightened row stays inside
#: the margin, so its plans still certify (the certification checks the true limits).
LIMIT_WEIGHT = {"stroke": 1e-3, "stroke_mid": 1e-3, "v": 1e-3, "du": 1e-3}

#: Tightening of those rows (fraction of each output's half range), as ``hard_margin`` is for u.
LIMIT_MARGIN = {"stroke": 3e-2, "stroke_mid": 3e-2, "v": 3e-2, "du": 3e-2}

#: The design for the real-time solve, the default of :func:`design_command_governor` (so
#: ``design_command_governor(cl, u_lim, **RT_DESIGN)`` is the default design, spelled out): 80 ms
#: horizon (:data:`HORIZON_S`), the rest terminal as a quadratic cost (``rest_weight``) and no
#: tail band rows (kinks that flipped every sample), the rate, stroke and speed rows at
#: :data:`LIMIT_WEIGHT` / :data:`LIMIT_MARGIN`, the bounds solver, and the blocks' shape by the
#: plant (``None``: :func:`design_size`, for a rigid body 13 variables and 82 band rows). Every
#: case of scripts/command_ratios.py within 1.029x of the bound at 5 iterations, 1.019x at 60
#: (docs/beyond.md, "The leaner real-time design (issue 11, eighth pass)").
RT_DESIGN: dict[str, Any] = {
    "horizon_s": HORIZON_S,
    "block_ones": None,
    "block_group": None,
    "band_doubling": None,
    "rest_weight": 100.0,
    "tail_band": False,
    "limit_weight": LIMIT_WEIGHT,
    "limit_margin": LIMIT_MARGIN,
    "solver": SOLVER,
}

#: The design before issue 11's real-time work, reachable by explicit arguments
#: (``design_command_governor(cl, u_lim, **LEGACY_DESIGN)``): 64 ms horizon in 8 one-sample
#: moves and groups of 4 blocks (20 variables at 1 ms), band rows every 1 ms, the rest terminal
#: as 4 stiff hinge rows, band rows in the tail too, every limit row at ``box_weight`` and
#: ``hard_margin``, the penalty solver. 1.0025x of the bound at 60 iterations on the paper's
#: case, 1.081x at 10 (1.173x on the 28 kg stage).
LEGACY_DESIGN: dict[str, Any] = {
    "horizon_s": 64e-3,
    "block_ones": 8,
    "block_group": 4,
    "band_doubling": 0,
    "rest_weight": None,
    "tail_band": True,
    "limit_weight": None,
    "limit_margin": None,
    "solver": "penalty",
}

#: The default tail [s] of the loop's response to the plan's end counted in the cost.
TAIL_S = 0.3

#: The default ``deadline_tol`` [m] of :func:`design_command_governor`: a plan counts as settled
#: from its deadline on when its band rows are within ``band_tol + DEADLINE_TOL`` = 0.8 um of
#: r*, 0.2 um inside the 1 um settling band (the motion between band rows, 1 ms apart). With
#: 0.2 um (0.7 um in all, the setting before) the search stops short of the earliest landing
#: on the 150 N case (1.067x the bound at 60 iterations; 1.0016x with 0.3 um); every case of
#: tests/test_command_compare.py, the issue's limits and 10 kHz are within 1.013x at 60
#: iterations for any value in 0.25-0.4 um (docs/beyond.md section 8, "The deadline's
#: tolerance").
DEADLINE_TOL = 0.3e-6


#: The default design size of a stage without a lightly damped mode (a rigid body;
#: :func:`design_size`): 4 one-sample moves, then groups of 2 blocks of 2, 4, 8, 16 ms (13
#: variables at 1 ms and at 0.1 ms instead of 21 / 22), and the band rows' stride doubling after
#: every 16 rows (1 ms apart for the first 16 ms, 2 ms to 46 ms, 4 ms to the horizon: 82 band
#: rows instead of 160). At 5 iterations every case of scripts/command_ratios.py within 1.029x
#: of the bound (1.019x at 60, 1.14x at 4), the worst step 153 k / 167 k instructions (1 ms /
#: 0.1 ms) instead of 371 k / 391 k, the work bound 0.57 M / 0.60 M instead of 1.78 M / 2.00 M
#: (docs/beyond.md, "The leaner real-time design (issue 11, eighth pass)").
LEAN_SIZE: dict[str, int] = {"block_ones": 4, "block_group": 2, "band_doubling": 16}

#: The default design size of a stage with a lightly damped mode (:func:`design_size`): 8
#: one-sample moves, groups of 4, band rows 1 ms apart over the whole horizon (the design
#: before the eighth pass). With the lean size the first 2 ms block starts 4 ms after the
#: sample, within one period of a 150 Hz mode (6.7 ms), so the plan can hardly shape the force
#: at the mode's frequency: the 150 Hz stage of tests/test_study.py settled at 1.145x its bound
#: at 5 iterations and 1.094x at 60 (4 ones without the doubling: 1.22x at 60, over its 1.2x
#: bar) against 1.022x / 1.047x with this size.
RESONANT_SIZE: dict[str, int] = {"block_ones": 8, "block_group": 4, "band_doubling": 0}

#: Damping ratio below which a plant mode counts as lightly damped (:func:`design_size`).
MODE_DAMPING = 0.3


def lightly_damped_modes(plant: Any, damping: float = MODE_DAMPING) -> list[tuple[float, float]]:
    """The plant's oscillatory modes with a damping ratio below ``damping``: ``(frequency [Hz],
    damping ratio)`` per complex pole pair (and per negative real pole, a mode at the Nyquist
    frequency), from the continuous poles ``log(z) / ts`` of the plant's ``ap``. A rigid body
    (poles at z = 1) has none."""
    z = np.linalg.eigvals(np.asarray(plant.ap, dtype=float)).astype(complex)
    out = []
    for zi in z:
        if zi.imag < 0.0 or (zi.imag == 0.0 and zi.real >= 0.0) or abs(zi) == 0.0:
            continue  # one per pair; real non-negative poles do not oscillate
        s = np.log(zi) / plant.ts
        zeta = -s.real / abs(s)
        if zeta < damping:
            out.append((abs(s) / (2 * np.pi), float(zeta)))
    return out


def design_size(cl: ClosedLoop) -> dict[str, int]:
    """The default size of the design for the loop ``cl`` (the design rule of
    :func:`design_command_governor` for ``block_ones``, ``block_group`` and ``band_doubling``
    not given): :data:`RESONANT_SIZE` if the plant has a lightly damped mode
    (:func:`lightly_damped_modes`), else :data:`LEAN_SIZE`. Offline, from the plant model the
    design already has, so a user gets the stage's design from ``design_command_governor(cl,
    limits)`` (and from ``refgov design`` / ``refgov reproduce``) without choosing it."""
    return dict(RESONANT_SIZE if lightly_damped_modes(cl.plant) else LEAN_SIZE)


def default_blocks(
    ts: float = DESIGN_TS,
    horizon_s: float = HORIZON_S,
    ones: int = 8,
    group: int = 4,
    first_s: float = 2 * DESIGN_TS,
) -> tuple[int, ...]:
    """Move blocking for the sample period ``ts`` [s]: ``ones`` one-sample moves (8), then the
    1 ms design's blocks *in time*: groups of ``group`` (4) blocks of ``first_s`` (2 ms), then
    twice, four times, ... that (``round(d / ts)`` samples, at least 1), the last block cut so
    that the horizon is ``round(horizon_s / ts)`` samples (at least ``ones + 1``).

    At 1 ms (80 ms, :data:`HORIZON_S`): ``(1,) * 8 + (2,) * 4 + (4,) * 4 + (8,) * 4 + (16,)``,
    80 samples in 21 variables. At 0.1 ms: ``(1,) * 8 + (20,) * 4 + (40,) * 4 + (80,) * 4 +
    (160, 72)``, 800 samples in 22 variables (64 ms, :data:`LEGACY_DESIGN`: 64 samples in 20,
    640 in 21): the plan sees the whole braking and settling with as few variables as at 1 ms,
    and every horizon sample's limits are still rows of the solve and checked by the
    certification (the blocks only tie the plan's outputs).
    """
    if not (np.isfinite(ts) and ts > 0):
        raise ValueError(f"ts: must be positive and finite, got {ts!r}")
    if not (np.isfinite(horizon_s) and horizon_s > 0):
        raise ValueError(f"horizon_s: must be positive and finite, got {horizon_s!r}")
    if ones < 1 or group < 1:
        raise ValueError(f"ones, group: must be at least 1, got {ones!r}, {group!r}")
    if not (np.isfinite(first_s) and first_s > 0):
        raise ValueError(f"first_s: must be positive and finite, got {first_s!r}")
    total = max(ones + 1, int(round(horizon_s / ts)))
    blocks = [1] * ones
    duration = first_s
    while sum(blocks) < total:
        size = max(1, int(round(duration / ts)))
        for _ in range(group):
            left = total - sum(blocks)
            if left <= 0:
                break
            blocks.append(min(size, left))
        duration *= 2
    return tuple(blocks)


def time_settings(ts: float) -> dict[str, Any]:
    """The per-sample settings of :func:`design_command_governor` that keep its view of time at
    the sample period ``ts`` [s] (all identity at :data:`DESIGN_TS`):

    * ``scale``: ``ts / DESIGN_TS``, the factor of the sums over samples (error and move
      weights) and of the rest tolerance per sample, so that the cost per unit of time, and
      its balance against the hinge rows, is that of the 1 ms design;
    * ``tail``: :data:`TAIL_S` in samples;
    * ``band_stride``: samples between band rows in the horizon (1 ms apart, as at 1 ms);
    * ``tail_stride``: samples between band rows in the tail (10 ms apart, as at 1 ms).
    """
    if not (np.isfinite(ts) and ts > 0):
        raise ValueError(f"ts: must be positive and finite, got {ts!r}")
    return {
        "scale": ts / DESIGN_TS,
        "tail": max(1, int(round(TAIL_S / ts))),
        "band_stride": max(1, int(round(DESIGN_TS / ts))),
        "tail_stride": max(1, int(round(10 * DESIGN_TS / ts))),
    }


#: Relative tightening of the limits the terminal set is computed for: the set is invariant only
#: to its LP tolerance (1e-9), so the certified plan's terminal rows (checked to
#: ``TERMINAL_TOL``) keep the true limits with a margin.
TERMINAL_SHRINK = 1e-6
TERMINAL_TOL = 1e-8


def terminal_set(cl: ClosedLoop, cons: Constraints) -> dict[str, np.ndarray]:
    """The terminal set of the certified plan: the maximal output admissible set of the
    constant-reference mode (the loop itself with ``r = r_c`` held) for every constrained output
    of ``cons`` (``cl`` augmented as :func:`refgov.constraints.augment` does).

    Rows ``th x + tg r_c <= tm + te r*``: the set computed at ``r* = 0`` (Gilbert-Tan with the
    epsilon-tightened steady-state row, pruned; limits tightened by :data:`TERMINAL_SHRINK`) and
    translated to any ``r*`` by the loop's
    steady state ``x_ss = X r`` (``X = (I - A)^-1 B``), which needs every constrained output to be
    translation invariant (``cz X + dz + ez = 0``: integral action; true for the PID loops).
    """
    outs = outputs(cl, cons)
    n = cl.n
    xss = np.linalg.solve(np.eye(n) - cl.a, cl.b)
    drift = outs.cz @ xss + outs.dz + outs.ez
    if np.max(np.abs(drift) / np.maximum(outs.hi - outs.lo, 1e-300)) > 1e-9:
        bad = outs.names[int(np.argmax(np.abs(drift)))]
        raise ParameterError(
            "cl",
            f"the constrained output {bad!r} is not translation invariant (no integral action)",
        )
    mm = np.vstack([np.eye(outs.p), -np.eye(outs.p)])
    mv = np.concatenate([outs.hi, -outs.lo]) * (1.0 - TERMINAL_SHRINK)
    pruned = prune(determine_kappa(cl, l_mat=outs.cz, d_vec=outs.dz, m_mat=mm, m_vec=mv))
    th, tg, tm = pruned.h, pruned.g, pruned.m
    return {"th": th, "tg": tg, "tm": tm, "te": th @ xss + tg, "kappa": pruned.kappa}


def design_command_governor(
    cl: ClosedLoop,
    u_lim: float | Constraints,
    *,
    blocks: tuple[int, ...] | None = None,
    tail: int | None = None,
    time_weight: float = 2.0,
    weight_shape: str = "power",
    weight_cap: float = np.inf,
    band_tol: float = 0.5e-6,
    band_weight: float = 1e3,
    terminal_weight: float = 1e4,
    move_weight: float = 1e-2,
    error_weight: float = 1.0,
    smooth_weight: float = 0.0,
    rc_weight: float = 1.0,
    terminal: str = "rest",
    rest_tol: float = 1e-9,
    band: bool = True,
    box_weight: float = 1e10,
    deadline: bool = True,
    late_weight: float = 1e6,
    deadline_tol: float = DEADLINE_TOL,
    admissible: Any | None = None,
    certify: bool = True,
    hard_margin: float = 1e-4,
    check_tol: float = 1e-10,
    time_based: bool = True,
    band_stride: int | None = None,
    tail_stride: int | None = None,
    rest_weight: float | None = 100.0,
    tail_band: bool = False,
    horizon_s: float = HORIZON_S,
    band_doubling: int | None = None,
    block_ones: int | None = None,
    block_group: int | None = None,
    block_first_s: float = 2 * DESIGN_TS,
    band_spacing_s: float | None = None,
    limit_weight: dict[str, float] | None = LIMIT_WEIGHT,
    limit_margin: dict[str, float] | None = LIMIT_MARGIN,
    solver: str = SOLVER,
) -> CommandDesign:
    """Builds the command governor's matrices for the loop ``cl`` and the limits ``u_lim``
    (a :class:`refgov.constraints.Constraints`, or a number: ``|u| <= u_lim`` [N]).

    Every constrained output (``refgov.constraints.outputs``: u, stroke and its intersample
    rows, v, du) at every predicted sample of the horizon is a stiff hinge row of the solve,
    tightened by ``hard_margin`` times its range, and with ``certify`` the core checks each plan
    exactly against the untightened limits and the terminal set (:func:`terminal_set`) before
    applying it (docs/beyond.md, "Guarantee for every future sample"). With ``du_max`` the loop
    gains the ``u_{k-1}`` state (:func:`refgov.constraints.augment`): simulate the augmented loop
    (:func:`simulate_rust` does).

    Args:
        blocks: samples per free u block (default :func:`default_blocks`); ``(1,)`` with
            ``band=False`` is close to a constant-reference command governor.
        tail: samples of the loop's response to r_c counted after the horizon (default 300,
            :data:`TAIL_S` at 1 ms).
        time_weight: the error weight grows like ``(1 + j / horizon)^time_weight`` with the
            predicted sample j, so late errors cost more (a settling-time minded cost);
            with ``weight_shape="exp"`` it is ``exp(j / time_weight)`` instead.
        weight_shape: "power" or "exp".
        weight_cap: the weight stops growing after ``weight_cap * horizon`` samples.
        band_tol: half width [m] of the penalized band on the predicted error.
        band_weight, terminal_weight: hinge weights (per um^2 and per normalized row).
        move_weight: weight on u^2 per sample [1/N^2] (keeps H well conditioned).
        error_weight: scale of the squared-error cost (per um^2) against the band hinge.
        smooth_weight: weight on the planned increments (u_{j+1} - u_j)^2 [1/N^2].
        rc_weight: weight on (r_c - r*)^2 in um^2 (terminal "constant" only).
        terminal: what follows the horizon. "rest" (default): the controller output is 0
            and the stage must be at rest (plant equilibrium), so it stays put for ever while
            the reference follows the PID's zero dynamics; "constant": one constant
            reference r_c (an extra variable) held for ever, with the maximal output
            admissible set of r_c at the end of the horizon (the classic command governor's
            terminal set); "none": r_c held, no terminal rows.
        rest_tol: plant displacement per sample [m] still counted as at rest.
        band: include the band rows.
        deadline: settling deadline search (see the module docstring): band rows at and
            after the deadline get ``late_weight``.
        late_weight: band hinge weight (per um^2) from the deadline on.
        deadline_tol: excess [m] over ``band_tol`` a band row may have in a plan that counts
            as settled: the deadline search (``refgov._core.CommandGovernor``'s
            ``deadline_tol``) tries an earlier deadline only after a plan within
            ``band_tol + deadline_tol`` of r* at every band row from its deadline on
            (default :data:`DEADLINE_TOL`).
        box_weight: hinge weight of the limit rows per unit^2 of ``|u|`` [1/N^2] (each
            output's rows are scaled to the same weight at its own range).
        certify: build the certification data (``check``).
        hard_margin: tightening of the solver's limit rows, fraction of each output's range
            (penalty solutions overshoot by O(multiplier / weight)).
        check_tol: rounding tolerance of the certification, relative to each row's scale.
        admissible: pruned rows (``refgov.admissible.admissible_set(cl, u_lim)[1]``) if
            already computed.
        time_based: keep the design's view of time at the loop's sample period (default).
            The settings above are stated for the 1 ms loop (:data:`DESIGN_TS`); with
            ``time_based`` the default blocks span :data:`HORIZON_S` (:func:`default_blocks`
            of the loop's ts), the default tail :data:`TAIL_S`, ``error_weight``,
            ``move_weight`` and ``rest_tol`` are scaled by ``ts / DESIGN_TS``, and the band
            rows are 1 ms apart in the horizon and 10 ms in the tail (:func:`time_settings`);
            False takes every setting per sample as stated (an 80-sample horizon at any ts,
            the design before issue 11's 10 kHz case). At 1 ms both are the same design, bit
            for bit.
        band_stride, tail_stride: samples between band rows in the horizon and in the tail
            (default :func:`time_settings`).
        rest_weight: if given, the "rest" terminal as a smooth quadratic cost
            ``rest_weight |(A_p - I) x_N / rest_tol|^2`` instead of its four hinge rows
            (default 100; None: the rows, weight ``terminal_weight``, as in
            :data:`LEGACY_DESIGN`): the rest rows sit at their kink at the optimum and flip
            every sample.
        tail_band: band rows in the tail too (every ``tail_stride`` samples; default False:
            after the rest terminal the tail's band rows repeat the last horizon sample's and
            flip together each sample; the tail stays in the cost; :data:`LEGACY_DESIGN`:
            True).
        horizon_s: the default blocks' horizon [s] (:data:`HORIZON_S`).
        band_doubling: the band rows' stride doubles after every ``band_doubling`` rows
            (fewer rows far out; 0: the same stride over the whole horizon; default: by the
            plant, :func:`design_size`: 16 for a rigid body, 0 with a lightly damped mode).
        block_ones, block_group, block_first_s: the shape of the default blocks
            (:func:`default_blocks`' ``ones``, ``group``, ``first_s``; default: by the plant,
            :func:`design_size`: 4, 2 for a rigid body, 8, 4 with a lightly damped mode; 2 ms):
            fewer variables make every pass of the solve cheaper (docs/beyond.md, "The leaner
            real-time design (issue 11, eighth pass)"); ignored when ``blocks`` is given.
        band_spacing_s: time [s] between band rows in the horizon (default None:
            :data:`DESIGN_TS`, or ``band_stride`` if given): the band rows are most of the
            solve's rows.
        limit_weight, limit_margin: per output name, the weight of its limit rows relative to
            ``box_weight`` and their tightening (fraction of the half range) instead of
            ``hard_margin`` (default :data:`LIMIT_WEIGHT`, :data:`LIMIT_MARGIN`; None: every
            output at ``box_weight`` and ``hard_margin``, as in :data:`LEGACY_DESIGN`).
        solver: the per-sample algorithm the design is made for, passed to the core by
            :func:`core_governor_kwargs` (default :data:`SOLVER`, ``"bounds"``: the |u| rows
            as exact bounds; ``"penalty"``: every row a penalty, :data:`LEGACY_DESIGN`).
    """
    if isinstance(u_lim, Constraints):
        cons = u_lim
    else:
        if not (np.isfinite(u_lim) and u_lim > 0):
            raise ValueError(f"u_lim: must be positive and finite, got {u_lim!r}")
        cons = Constraints(u_lim=float(u_lim))
    u_lim = cons.u_abs
    rule = design_size(cl)
    block_ones = rule["block_ones"] if block_ones is None else int(block_ones)
    block_group = rule["block_group"] if block_group is None else int(block_group)
    band_doubling = rule["band_doubling"] if band_doubling is None else int(band_doubling)
    if band_doubling < 0:
        raise ValueError(f"band_doubling: must be >= 0 (0: no doubling), got {band_doubling!r}")
    cl = augment(cl, cons)
    ts_plan = cl.ts if time_based else DESIGN_TS
    per_time = time_settings(ts_plan)
    blocks = tuple(
        int(b)
        for b in (
            blocks or default_blocks(ts_plan, horizon_s, block_ones, block_group, block_first_s)
        )
    )
    tail = per_time["tail"] if tail is None else int(tail)
    if band_spacing_s is not None:
        if not (np.isfinite(band_spacing_s) and band_spacing_s > 0):
            raise ValueError(f"band_spacing_s: must be positive and finite, got {band_spacing_s!r}")
        per_time["band_stride"] = max(1, int(round(band_spacing_s / ts_plan)))
    if band_stride is not None:
        per_time["band_stride"] = int(band_stride)
    if tail_stride is not None:
        per_time["tail_stride"] = int(tail_stride)
    if per_time["band_stride"] < 1 or per_time["tail_stride"] < 1:
        raise ValueError("band_stride, tail_stride: must be at least 1 sample")
    # Sums over samples, stated per 1 ms sample: the same cost per unit of time at any ts.
    error_weight *= per_time["scale"]
    move_weight *= per_time["scale"]
    rest_tol *= per_time["scale"]
    if not blocks or min(blocks) < 1:
        raise ValueError("blocks: need at least one block, each of >= 1 sample")
    a, b, c, l_row, d = cl.a, cl.b, cl.c, cl.l, cl.d
    if solver not in ("penalty", "bounds"):
        raise ValueError(f"solver: expected 'penalty' or 'bounds', got {solver!r}")
    if rest_weight is not None and not (np.isfinite(rest_weight) and rest_weight > 0.0):
        raise ValueError(f"rest_weight: must be positive and finite or None, got {rest_weight!r}")
    if not (np.isfinite(deadline_tol) and deadline_tol >= 0.0):
        raise ValueError(f"deadline_tol: must be >= 0 and finite, got {deadline_tol!r}")
    if d == 0.0:
        raise ValueError("cl: the loop has no feedthrough D, u cannot be set through r")
    if terminal not in ("rest", "constant", "none"):
        raise ValueError(f"terminal: expected 'rest', 'constant' or 'none', got {terminal!r}")
    n = cl.n
    nb = len(blocks)
    held = terminal != "rest"  # a constant reference r_c after the horizon (extra variable)
    nz = nb + 1 if held else nb
    horizon = sum(blocks)
    au = a - np.outer(b, l_row) / d
    bu = b / d
    t_map = np.zeros((horizon, nb))
    j = 0
    for k, length in enumerate(blocks):
        t_map[j : j + length, k] = 1.0
        j += length
    total = horizon + tail
    # x_j = px[j] x + pz[j] z + pr[j] r* ; y in um.
    px = np.zeros((total + 1, n, n))
    pz = np.zeros((total + 1, n, nz))
    px[0] = np.eye(n)
    for k in range(total):
        if k < horizon:
            px[k + 1] = au @ px[k]
            pz[k + 1] = au @ pz[k]
            pz[k + 1, :, :nb] += np.outer(bu, t_map[k])
        elif held:
            px[k + 1] = a @ px[k]
            pz[k + 1] = a @ pz[k]
            pz[k + 1, :, nb] += b
        else:
            # u = 0 after the horizon: the reference follows the PID's zero dynamics.
            px[k + 1] = au @ px[k]
            pz[k + 1] = au @ pz[k]
    um = 1e6
    yx = np.einsum("i,kij->kj", c, px[1:]) * um  # (total, n)
    yz = np.einsum("i,kij->kj", c, pz[1:]) * um  # (total, nz)
    jj = np.arange(1, total + 1)
    if weight_shape == "power":
        q = (1.0 + np.minimum(jj, weight_cap * horizon) / horizon) ** time_weight
    else:
        q = np.exp(np.minimum(jj, weight_cap * horizon) / time_weight)
    q = error_weight * q / q[0]
    # sum q (y - r*)^2 with y = yx x + yz z (um) and r* in m -> um.
    h = (yz * q[:, None]).T @ yz
    fx = (yz * q[:, None]).T @ yx
    fr = -(yz * q[:, None]).T @ np.full(total, um)
    h[:nb, :nb] += move_weight * np.diag(np.asarray(blocks, dtype=float))
    if smooth_weight > 0.0 and nb > 1:
        diff = np.diff(np.eye(nb), axis=0)
        h[:nb, :nb] += smooth_weight * diff.T @ diff
    if held:
        h[nb, nb] += rc_weight * um**2
        fr[nb] += -rc_weight * um**2
    rows_a: list[np.ndarray] = []
    rows_b0: list[np.ndarray] = []
    rows_bx: list[np.ndarray] = []
    rows_br: list[np.ndarray] = []
    rows_mu: list[np.ndarray] = []
    rows_step: list[np.ndarray] = []
    if terminal == "rest":
        # Plant at an equilibrium of u = 0 at the end of the horizon: (A_p - I) x_p = 0,
        # in units of rest_tol.
        npl = cl.plant.n
        sel = np.hstack([cl.plant.ap - np.eye(npl), np.zeros((npl, n - npl))]) / rest_tol
        if rest_weight is not None:
            # The rest as a smooth quadratic cost, no rows (no kink for the solver).
            sz, sx = sel @ pz[horizon], sel @ px[horizon]
            h += rest_weight * sz.T @ sz
            fx += rest_weight * sz.T @ sx
    if terminal == "rest" and rest_weight is None:
        for s in (1.0, -1.0):
            rows_a.append(s * sel @ pz[horizon])
            rows_b0.append(np.ones(npl))
            rows_bx.append(s * sel @ px[horizon])
            rows_br.append(np.zeros(npl))
            rows_mu.append(np.full(npl, terminal_weight))
            rows_step.append(np.full(npl, -1))
    if terminal == "constant":
        aset = admissible if admissible is not None else admissible_set(cl, u_lim)[1]
        # h_t x_N + g_t r_c <= m, normalized by m.
        sc = 1.0 / aset.m
        ta = (aset.h @ pz[horizon]) * sc[:, None]
        ta[:, nb] += aset.g * sc
        rows_a.append(ta)
        rows_b0.append(np.ones(len(sc)))
        rows_bx.append((aset.h @ px[horizon]) * sc[:, None])
        rows_br.append(np.zeros(len(sc)))
        rows_mu.append(np.full(len(sc), terminal_weight))
        rows_step.append(np.full(len(sc), -1))
    if band:
        # +-(y_j - r*) <= band_tol at the predicted samples of the horizon and a few of the
        # tail; in um so the weight is per um^2 of excess.
        stride = per_time["band_stride"]
        if band_doubling:
            # Dense rows where the landing is imminent, sparser further out: the stride
            # doubles after every `band_doubling` rows.
            picks, j, st = [], 0, stride
            while j < horizon:
                for _ in range(int(band_doubling)):
                    if j >= horizon:
                        break
                    picks.append(j)
                    j += st
                st *= 2
            near = np.asarray(picks, dtype=np.int64)
        else:
            near = np.arange(0, horizon, stride)
        if near[-1] != horizon - 1:
            near = np.append(near, horizon - 1)
        far = np.arange(horizon, total, per_time["tail_stride"])
        if not tail_band:
            far = far[:0]
        idx = np.concatenate([near, far]).astype(np.int64)
        bt = band_tol * um
        for s in (1.0, -1.0):
            rows_a.append(s * yz[idx])
            rows_b0.append(np.full(len(idx), bt))
            rows_bx.append(s * yx[idx])
            rows_br.append(np.full(len(idx), s * um))
            rows_mu.append(band_weight * q[idx] / error_weight)
            rows_step.append(idx + 1)
    # The limits: every constrained output at every predicted sample j < horizon,
    # z_j = cz x_j + dz r_j + ez r* with r_j = (u_j - L x_j) / D, so
    # z_j = (cz - dz L / D) x_j + (dz / D) u_j + ez r*, affine in (x, z, r*).
    outs = outputs(cl, cons)
    half = 0.5 * (outs.hi - outs.lo)
    cx = outs.cz - np.outer(outs.dz / d, l_row)
    cu = outs.dz / d
    lim_a, lim_bx, lim_b0, lim_br, lim_mu = [], [], [], [], []
    lw = {} if limit_weight is None else limit_weight
    lm = {} if limit_margin is None else limit_margin
    margin = np.array([lm.get(nm, hard_margin) for nm in outs.names])
    wscale = np.array([lw.get(nm, 1.0) for nm in outs.names])
    for j in range(horizon):
        az = cx @ pz[j]
        az[:, :nb] += np.outer(cu, t_map[j])
        ax = cx @ px[j]
        for s, bound in (
            (1.0, outs.hi - half * margin),
            (-1.0, -outs.lo - half * margin),
        ):
            # Scaled by the half range: one unit is the whole half range of that output.
            lim_a.append(s * az / half[:, None])
            lim_bx.append(s * ax / half[:, None])
            lim_b0.append(bound / half)
            lim_br.append(-s * outs.ez / half)
            lim_mu.append(box_weight * u_lim**2 * wscale)
    la, lbx = np.vstack(lim_a), np.vstack(lim_bx)
    lb0, lbr, lmu = np.concatenate(lim_b0), np.concatenate(lim_br), np.concatenate(lim_mu)
    # Drop exact repeats (the u rows inside a block) and rows no state or plan can reach
    # (the du rows inside a block: 0 <= du_max).
    key = np.round(np.hstack([la, lbx, lb0[:, None], lbr[:, None]]), 12)
    _, first = np.unique(key, axis=0, return_index=True)
    keep = np.zeros(len(lb0), dtype=bool)
    keep[np.sort(first)] = True
    scale = np.max(np.abs(np.hstack([la, lbx, lbr[:, None]])), axis=1)
    keep &= ~((scale <= 1e-12) & (lb0 > 0))
    rows_a.append(la[keep])
    rows_b0.append(lb0[keep])
    rows_bx.append(lbx[keep])
    rows_br.append(lbr[keep])
    rows_mu.append(lmu[keep])
    rows_step.append(np.full(int(keep.sum()), -1))
    ra = np.vstack(rows_a)
    rb0 = np.concatenate(rows_b0)
    rbx = np.vstack(rows_bx)
    rbr = np.concatenate(rows_br)
    rmu = np.concatenate(rows_mu)
    rstep = np.concatenate(rows_step).astype(np.int64)
    if deadline:
        mu_late = np.where(rstep >= 0, late_weight, rmu)
    else:
        rstep, mu_late = np.zeros(0, dtype=np.int64), np.zeros(0)
    info = {
        "blocks": list(blocks),
        "horizon": horizon,
        "tail": tail,
        "time_weight": time_weight,
        "weight_shape": weight_shape,
        "weight_cap": weight_cap,
        "band_tol": band_tol,
        "band_weight": band_weight,
        "terminal_weight": terminal_weight,
        "move_weight": move_weight,
        "error_weight": error_weight,
        "smooth_weight": smooth_weight,
        "rc_weight": rc_weight,
        "terminal": terminal,
        "band": band,
        "box_weight": box_weight,
        "deadline": deadline,
        "late_weight": late_weight,
        "deadline_tol": deadline_tol,
        "rows": int(ra.shape[0]),
        "constraints": cons.as_dict(),
        "hard_margin": hard_margin,
        "ts": cl.ts,
        "time_based": bool(time_based),
        "band_stride": per_time["band_stride"],
        "tail_stride": per_time["tail_stride"],
        "rest_weight": rest_weight,
        "tail_band": bool(tail_band),
        "horizon_s": horizon_s,
        "band_doubling": band_doubling,
        "block_ones": int(block_ones),
        "block_group": int(block_group),
        "block_first_s": float(block_first_s),
        "band_spacing_s": band_spacing_s,
        "limit_weight": dict(lw),
        "limit_margin": dict(lm),
        "solver": solver,
    }
    check = None
    if certify:
        term = terminal_set(cl, cons)
        block_of = np.concatenate([np.full(bl, k) for k, bl in enumerate(blocks)])
        check = {
            "a": np.asarray(a, dtype=float).copy(),
            "b": np.asarray(b, dtype=float).copy(),
            "cz": outs.cz,
            "dz": outs.dz,
            "ez": outs.ez,
            "lo": outs.lo,
            "hi": outs.hi,
            "block_of": block_of.astype(np.int64),
            "th": term["th"],
            "tg": term["tg"],
            "tm": term["tm"],
            "te": term["te"],
            "tol": float(check_tol),
            "terminal_tol": TERMINAL_TOL,
        }
        info["terminal_rows"] = int(len(term["tm"]))
        info["terminal_kappa"] = int(term["kappa"])
    return CommandDesign(
        h=h,
        fx=fx,
        fr=fr,
        a=ra,
        b0=rb0,
        bx=rbx,
        br=rbr,
        mu=rmu,
        step_of=rstep,
        mu_late=mu_late,
        l_row=np.asarray(l_row, dtype=float).copy(),
        d=float(d),
        blocks=blocks,
        u_lim=float(u_lim),
        deadline_tol=float(deadline_tol) * um,
        constraints=cons,
        check=check,
        info=info,
        solver=solver,
    )


def core_governor_kwargs(
    design: CommandDesign, max_iter: int = 60, r0: float = 0.0, **solver_kw: Any
) -> dict[str, Any]:
    """Keyword arguments of ``refgov._core.CommandGovernor`` for a design: its matrices plus
    the solver settings (the warm-start shift is the design's leading one-sample blocks)."""
    ones = next((k for k, bl in enumerate(design.blocks) if bl != 1), len(design.blocks))
    return {
        **design.core_kwargs(),
        "max_iter": max_iter,
        "shift": ones,
        "r0": r0,
        "solver": design.solver,
        **solver_kw,
    }


def core_governor(
    design: CommandDesign, max_iter: int = 60, r0: float = 0.0, **solver_kw: Any
) -> Any:
    """The Rust ``refgov._core.CommandGovernor`` for a design (``solver_kw``: line_search,
    deadline_grow, deadline_tol)."""
    from refgov import _core

    return _core.CommandGovernor(**core_governor_kwargs(design, max_iter, r0, **solver_kw))


def simulate_rust(
    cl: ClosedLoop,
    design: CommandDesign,
    w: np.ndarray,
    r_star: float = 0.0,
    max_iter: int = 60,
    **solver_kw: Any,
) -> dict[str, np.ndarray]:
    """Closed-loop run in Rust (``refgov._core.simulate_command``) of ``cl`` (augmented with
    the ``u_{k-1}`` state when the design has ``du_max``); arrays as numpy's."""
    from refgov import _core

    cl = augment(cl, design.constraints)
    gov = core_governor(design, max_iter=max_iter, **solver_kw)
    out = _core.simulate_command(**cl.sim_blocks(), w=w, governor=gov, r_star=r_star)
    return dict(out)


def run_command_governor(
    cl: ClosedLoop | None = None,
    u_lim: float = 6.0,
    impulse: float = 100.0,
    samples: int = 400,
    *,
    max_iter: int = 60,
    solver_kw: dict[str, Any] | None = None,
    **design_kw: Any,
) -> dict[str, Any]:
    """Impulse response with the command governor; the study's metrics dict shape.

    Returns ``{"settling_s", "max_abs_u", "peak_error_m", "trace"}`` (trace: the run's arrays).
    """
    from refgov.metrics import evaluate

    cl = cl or paper_loop()
    design = design_command_governor(cl, u_lim, **design_kw)
    w = np.zeros(samples)
    w[0] = impulse
    trace = simulate_rust(cl, design, w, max_iter=max_iter, **(solver_kw or {}))
    met = evaluate(cl.plant, trace, w).as_dict()
    met["trace"] = trace
    return met


def simulate_constant_cg(
    cl: ClosedLoop, aset: Any, w: np.ndarray, r_star: float = 0.0
) -> dict[str, np.ndarray]:
    """The classic command governor with one constant reference (numpy loop).

    Each sample it applies the constant reference nearest to ``r*`` that keeps every future
    sample's limit when held (``clamp(r*, R(x))``, R(x) the admissible interval of the
    maximal output admissible set); when R(x) is empty (right after the impulse) the one
    nearest to ``r*`` that keeps the current sample's limit (the contract's "nearest" rule).
    When not even that exists (a limit on the state alone, e.g. the stroke, is already broken
    and no reference reaches it this sample) it holds the previous reference, status 2: a
    finite reference, and the broken limit counted by the caller, not an infinite one.
    """
    from refgov.admissible import interval

    n_s = len(w)
    x = np.zeros(cl.n)
    out: dict[str, np.ndarray] = {k: np.zeros(n_s) for k in ("r", "u", "y")}
    out["status"] = np.zeros(n_s, dtype=np.uint8)
    xs = np.zeros((n_s, cl.n))
    for k in range(n_s):
        xs[k] = x
        lo, hi = interval(aset, x)
        if lo <= hi:
            r = min(max(r_star, lo), hi)
        else:
            lo, hi = interval(aset, x, rows=aset.q)
            if np.isfinite(lo) or np.isfinite(hi) or lo <= hi:
                r = min(max(r_star, lo), hi)
                out["status"][k] = 1
            else:  # (inf, -inf): a state-only row broken, no reference helps this sample
                r = out["r"][k - 1] if k else r_star
                out["status"][k] = 2
        out["r"][k], out["u"][k], out["y"][k] = r, float(cl.l @ x + cl.d * r), float(cl.c @ x)
        x = cl.a @ x + cl.b * r + cl.bw * w[k]
    out["x"] = xs
    return out


def _metrics(
    cl: ClosedLoop, trace: dict[str, Any], w: np.ndarray, bound: float | None
) -> dict[str, Any]:
    from refgov.metrics import evaluate

    met = evaluate(cl.plant, trace, w).as_dict()
    s = met["settling_s"]
    met["ratio_to_bound"] = (s / bound) if (s is not None and bound) else None
    return met


def compare_methods(
    cl: ClosedLoop | None = None,
    u_lim: float = 6.0,
    impulse: float = 100.0,
    samples: int = 600,
    *,
    bound: float | None = None,
    design_kw: dict[str, Any] | None = None,
    solver_kw: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Settling of the planned command governor beside the paper's Proposed 2, the classic
    scalar governor (rbar = previous reference) and the single-constant command governor.

    ``command`` uses the default budget (60 Newton iterations per sample), ``command_rt`` the
    real-time setting (:func:`rt_max_iter` iterations at the loop's sample period and the work
    budget :func:`rt_work_budget`).

    Returns ``{"time_optimal_s", "methods": {key: metrics dict + ratio_to_bound}}``; the bound
    is computed (:func:`refgov.optimal.time_optimal_settling`) unless given.
    """
    from refgov._core import simulate
    from refgov.design import build_governor
    from refgov.optimal import time_optimal_settling

    cl = cl or paper_loop()
    aset = admissible_set(cl, u_lim)[1]
    w = np.zeros(samples)
    w[0] = impulse
    if bound is None:
        p = cl.plant
        bound = time_optimal_settling(p.ap, p.bp, p.cp, impulse, u_lim, ts=p.ts)
    methods: dict[str, Any] = {}
    design = design_command_governor(cl, u_lim, admissible=aset, **(design_kw or {}))
    for key, budget in (("command", {}), ("command_rt", rt_setting(design))):
        trace = simulate_rust(cl, design, w, **{**(solver_kw or {}), **budget})
        methods[key] = _metrics(cl, trace, w, bound)
        methods[key]["budget_samples"] = int(np.sum(np.asarray(trace["status"]) == 1))
        methods[key]["max_iterations"] = int(np.max(trace["iterations"]))
    methods["command_constant"] = _metrics(cl, simulate_constant_cg(cl, aset, w), w, bound)
    scalar: tuple[tuple[str, dict[str, Any]], ...] = (
        ("proposed2", {}),
        ("proposed2_srg", {"rbar": "previous"}),
    )
    for key, kw in scalar:
        gov = build_governor(cl, aset, **kw)
        tr = simulate(**cl.sim_blocks(), w=w, r_star=0.0, governor=gov)
        methods[key] = _metrics(cl, tr, w, bound)
    for v in methods.values():
        v.pop("trace", None)
    return {"time_optimal_s": bound, "methods": methods}


def plot_comparison(
    path: str, u_lim: float = 6.0, impulse: float = 100.0, samples: int = 200
) -> None:
    """Writes a PNG of error and controller output after the impulse for the time-optimal
    witness, the planned command governor (60 and 10 iterations) and the paper's Proposed 2."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from refgov._core import simulate
    from refgov.design import build_governor
    from refgov.optimal import time_optimal

    cl = paper_loop()
    p = cl.plant
    aset = admissible_set(cl, u_lim)[1]
    w = np.zeros(samples)
    w[0] = impulse
    opt = time_optimal(p.ap, p.bp, p.cp, impulse, u_lim, ts=p.ts)
    design = design_command_governor(cl, u_lim, admissible=aset)
    full = simulate_rust(cl, design, w)
    rt_kw = rt_setting(design)
    rt_it = rt_kw["max_iter"]
    rt = simulate_rust(cl, design, w, **rt_kw)
    runs = {
        f"planned CG ({_ms(cl, full, w)})": full,
        f"planned CG, {rt_it} it ({_ms(cl, rt, w)})": rt,
    }
    p2 = simulate(**cl.sim_blocks(), w=w, r_star=0.0, governor=build_governor(cl, aset))
    runs[f"Proposed 2 ({_ms(cl, p2, w)})"] = p2
    t = np.arange(samples) * p.ts * 1e3
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    uo = np.zeros(samples)
    uo[: min(samples, len(opt.u))] = opt.u[:samples]
    # After the witness horizon the stage rests where the witness left it.
    yo = np.full(samples, opt.y[-1])
    yo[: min(samples, len(opt.y))] = opt.y[:samples]
    label = f"time-optimal bound ({opt.settling_s * 1e3:.1f} ms; an LP feasible input)"
    ax1.plot(t, -yo * 1e6, "k--", lw=1, label=label)
    ax2.step(t, uo, "k--", lw=1, where="post", label=label)
    for name, tr in runs.items():
        ax1.plot(t, -np.asarray(tr["y"]) * 1e6, lw=1.2, label=name)
        ax2.step(t, tr["u"], lw=1.2, where="post", label=name)
    for ax in (ax1,):
        ax.axhspan(-1, 1, color="0.85", lw=0)
    ax1.set_ylabel("error r* - y [um]")
    ax1.set_ylim(-70, 10)
    ax1.legend(fontsize=8)
    ax2.set_ylabel("controller output u [N]")
    ax2.set_xlabel("time after the impulse [ms]")
    ax2.set_ylim(-1.2 * u_lim, 1.2 * u_lim)
    ax1.set_title(f"{impulse:g} N impulse, |u| <= {u_lim:g} N, rigid body 14 kg, PID 10 Hz")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ms(cl: ClosedLoop, trace: dict[str, Any], w: np.ndarray) -> str:
    from refgov.metrics import evaluate

    s = evaluate(cl.plant, trace, w).settling_s
    return "not settled" if s is None else f"{s * 1e3:.1f} ms"
