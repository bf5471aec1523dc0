//! A command governor that plans a reference sequence each sample (beyond the paper).
//!
//! The loop is unchanged (`x+ = A x + B r`, `u = L x + D r`, the PID as designed); the
//! governor only chooses `r`. Each sample it solves, for the state `x` and the original
//! reference `r*`,
//!
//! ```text
//! minimize   1/2 z' H z + f' z + 1/2 sum_i mu_i max(0, a_i' z - b_i)^2
//! with  f = Fx x + fr r*,   b = b0 - Bx x + br r*
//! ```
//!
//! where `z` parametrizes the planned reference sequence through the predicted controller
//! outputs (`z_0 = u_0`, the controller output of this sample; see `python/refgov/command.py`,
//! which builds every matrix offline). The applied reference is `r = (u_0 - L x) / D`.
//!
//! Every limit of the plan (|u| <= u_lim at each predicted sample, the terminal admissible
//! set, the settling band) is a hinge row with a large weight, so the objective is convex,
//! piecewise quadratic and once differentiable. Solver: semismooth Newton (the Newton matrix
//! is `H + sum mu_i a_i a_i'` over the rows active at the iterate) with an exact line search
//! along the Newton direction (the derivative is piecewise linear and increasing, found by
//! safeguarded Newton steps). Once the active set is the optimal one a full step ends the
//! solve. The work per sample is bounded by `max_iter` iterations of at most `line_search`
//! derivative evaluations each, plus a bracket of at most 2 doublings (`newton` module docs,
//! docs/beyond.md "The solver's work bound").
//!
//! Whatever the solver reached (converged, budget exhausted, stalled), the applied `u_0` is
//! the iterate's first entry clamped into `[-u_lim, u_lim]`, the current sample's limit: with
//! `D != 0` that limit always admits a reference, and the governor always returns one that
//! keeps it. Nothing is allocated per step: every buffer is sized at construction.
//!
//! Parts: [`data`] (the problem data, borrowed and owned, and its checks), `newton` (the
//! solver), `deadline` (the settling-deadline search), `governor` (the step and its defined
//! answer), [`certify`] (plan certification), [`simulate`] (closed-loop runs), `linalg` (the
//! small dense kernels).

pub mod certify;
pub mod data;
mod deadline;
mod governor;
mod linalg;
mod newton;
pub mod simulate;
#[cfg(test)]
mod tests;

pub use certify::{CheckData, CheckDataOwned};
pub use data::{CommandData, CommandDataOwned};
pub use governor::CommandGovernor;
pub use simulate::{simulate_command, simulate_command_batch, CommandTrace};

/// The per-sample problem the governor's solver sees this sample (for external solvers,
/// benchmarks and checks; [`CommandGovernor::problem`]). Row-major matrices.
///
/// ```text
/// minimize   1/2 z'Hz + f'z + 1/2 sum_{i: w_i finite} w_i max(0, a_i'z - b_i)^2
/// subject to a_i'z <= b_i  for every row with w_i == f64::INFINITY (hard rows)
/// and        lo_j <= z_j <= hi_j (simple bounds; +-INFINITY when absent)
/// ```
#[derive(Debug, Clone, Copy)]
pub struct CommandProblem<'a> {
    /// Number of decision variables.
    pub nz: usize,
    /// Number of rows.
    pub rows: usize,
    /// Cost Hessian, nz x nz, symmetric positive definite.
    pub h: &'a [f64],
    /// Cost gradient, nz.
    pub f: &'a [f64],
    /// Rows, rows x nz.
    pub a: &'a [f64],
    /// Right-hand sides, rows.
    pub b: &'a [f64],
    /// Row weights, rows (`f64::INFINITY`: a hard row).
    pub w: &'a [f64],
    /// Lower bounds, nz.
    pub lo: &'a [f64],
    /// Upper bounds, nz.
    pub hi: &'a [f64],
    /// The warm start the own solver would start from, nz.
    pub warm: &'a [f64],
}

/// How the per-sample solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum CommandStatus {
    /// The Newton step stopped moving the iterate: the plan is optimal (to rounding).
    Converged = 0,
    /// The iteration budget ran out; the best iterate so far was used.
    Budget = 1,
    /// The line search found no decrease (rounding level); the current iterate was used.
    Stalled = 2,
    /// The state or reference was non-finite or out of range; the last reference was held,
    /// moved into the current sample's limit when the state allows computing it.
    InvalidInput = 3,
}

/// What the applied reference is guaranteed to keep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum CommandGuarantee {
    /// It follows a certified plan: every limit holds at every future sample (on the model).
    AllFuture = 0,
    /// No certified plan exists (yet): this sample's limits hold, later ones are not promised.
    CurrentSample = 1,
    /// Not even every limit of this sample can be kept (e.g. the state is already past a
    /// stroke or velocity limit); the controller output limit is kept when possible.
    None = 2,
}

/// The result of one command-governor step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandDecision {
    /// The reference to apply [m].
    pub r: f64,
    /// The controller output this reference gives under the model, `L x + D r` [N].
    pub u: f64,
    /// The plan's terminal constant reference [m] (last decision variable).
    pub r_c: f64,
    /// The objective of the plan used.
    pub cost: f64,
    /// Newton iterations used.
    pub iterations: u32,
    /// How the solve ended.
    pub status: CommandStatus,
    /// The settling deadline this plan was made for (predicted samples from now; 0 without
    /// deadline rows).
    pub deadline: u32,
    /// Whether the plan meets its deadline (true without deadline rows).
    pub meets_deadline: bool,
    /// What the applied reference is guaranteed to keep.
    pub guarantee: CommandGuarantee,
    /// Whether the shifted previous plan was applied (the solver's was not certified).
    pub shifted: bool,
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandOptions {
    /// Newton iterations per sample (>= 1).
    pub max_iter: u32,
    /// Safeguarded Newton steps of the line search after its bracket (>= 1; the bracket is at
    /// most `MAX_GROW` = 2 doublings beyond the full step).
    pub line_search: u32,
    /// Leading one-sample blocks of the plan: the warm start shifts them by one sample.
    pub shift: usize,
    /// The reference held before the first step.
    pub r0: f64,
    /// Deadline search: samples added to the plan's own settling time after a plan that
    /// misses its deadline (0: exactly the plan's settling time).
    pub deadline_grow: u32,
    /// Deadline search: samples the deadline is held after a failed try of an earlier one.
    pub deadline_hold: u32,
    /// Deadline search: largest hinge excess (row units) of a plan that counts as meeting it.
    pub deadline_tol: f64,
    /// The per-sample algorithm (default: [`CommandSolver::Penalty`]).
    pub solver: CommandSolver,
    /// The bounds solver's work budget per step, in instructions ([`NO_WORK_BUDGET`]: none,
    /// the default): every kernel of its iterations pays its worst-case cost for its
    /// dimensions before it runs, and one that would pass the budget ends the solve as the
    /// iteration budget does ([`CommandStatus::Budget`]), so the iterations never cost more
    /// (docs/beyond.md, "The work budget (issue 11, ninth pass)"). `max_iter` stays an upper
    /// limit. Not used by the penalty solver.
    pub work_budget: u32,
}

/// [`CommandOptions::work_budget`] without a budget: the iteration count alone bounds the
/// solve.
pub const NO_WORK_BUDGET: u32 = u32::MAX;

/// The per-sample algorithm of the command governor (docs/beyond.md, "The solver's work
/// bound").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum CommandSolver {
    /// Semismooth Newton on the penalty of every row, exact line search along the Newton
    /// direction (the solver before issue 11's real-time work).
    #[default]
    Penalty = 0,
    /// The rows that are simple bounds (one nonzero coefficient, a right-hand side that
    /// depends on neither the state nor r*: the |u| rows) kept exactly as bounds on their
    /// variable: projected Newton on the free variables, and a search along the projected
    /// path that crosses the bounds' breakpoints (many bounds join per iteration) instead of
    /// stopping at the first stiff kink. The other rows stay penalties.
    Bounds = 1,
}

impl CommandSolver {
    /// From its code (`0` penalty, `1` bounds); None for any other.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Penalty),
            1 => Some(Self::Bounds),
            _ => None,
        }
    }
}

impl Default for CommandOptions {
    fn default() -> Self {
        Self {
            max_iter: 60,
            line_search: 30,
            shift: 0,
            r0: 0.0,
            deadline_grow: 0,
            deadline_hold: 4,
            deadline_tol: 0.2,
            solver: CommandSolver::Penalty,
            work_budget: NO_WORK_BUDGET,
        }
    }
}
