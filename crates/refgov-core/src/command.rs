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
//! derivative evaluations each, plus a bracket of at most 60 doublings.
//!
//! Whatever the solver reached (converged, budget exhausted, stalled), the applied `u_0` is
//! the iterate's first entry clamped into `[-u_lim, u_lim]`, the current sample's limit: with
//! `D != 0` that limit always admits a reference, and the governor always returns one that
//! keeps it. Nothing is allocated per step: every buffer is sized at construction.

use alloc::vec::Vec;
use nalgebra::ComplexField;

use crate::error::{check_finite, Error};
use crate::sim::{check_loop, run_loop, Controller, Plant, SimOptions};

/// Rank-one updates of the Newton matrix after which it is recomputed from scratch at the
/// start of the next step (bounds the rounding the updates accumulate).
const REBUILD_AFTER: usize = 4096;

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
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandOptions {
    /// Newton iterations per sample (>= 1).
    pub max_iter: u32,
    /// Step halvings per line search (>= 1).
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
        }
    }
}

/// The per-sample matrices (row-major), as built by `refgov.command.design_command_governor`.
#[derive(Debug, Clone, Copy)]
pub struct CommandData<'a> {
    /// Cost Hessian, nz x nz, symmetric positive definite.
    pub h: &'a [f64],
    /// Cost gradient state gain, nz x n.
    pub fx: &'a [f64],
    /// Cost gradient reference gain, nz.
    pub fr: &'a [f64],
    /// Hinge rows, rows x nz.
    pub a: &'a [f64],
    /// Hinge right-hand side constant, rows.
    pub b0: &'a [f64],
    /// Hinge right-hand side state gain, rows x n.
    pub bx: &'a [f64],
    /// Hinge right-hand side reference gain, rows.
    pub br: &'a [f64],
    /// Hinge weights, rows (>= 0).
    pub mu: &'a [f64],
    /// Deadline rows: the predicted sample (>= 1) each row belongs to, -1 for rows that are
    /// not deadline rows; empty slice: no deadline.
    pub step_of: &'a [i64],
    /// Weights of the deadline rows at and after the deadline (rows; empty with `step_of`).
    pub mu_late: &'a [f64],
    /// The controller output limit of the current sample: `u_0` is clamped to `[-u_lim, u_lim]`.
    pub u_lim: f64,
    /// `u = l x + d r`: the loop's constraint output row, n.
    pub l: &'a [f64],
    /// `u = l x + d r`: the loop's feedthrough (nonzero).
    pub d: f64,
}

/// The command governor: built once, then stepped every sample without allocating.
#[derive(Debug, Clone)]
pub struct CommandGovernor {
    n: usize,
    nz: usize,
    rows: usize,
    h: Vec<f64>,
    fx: Vec<f64>,
    fr: Vec<f64>,
    a: Vec<f64>,
    b0: Vec<f64>,
    bx: Vec<f64>,
    br: Vec<f64>,
    mu: Vec<f64>,
    step_of: Vec<i64>,
    mu_late: Vec<f64>,
    max_deadline: i64,
    /// Deadline (predicted samples from now) for the coming step.
    deadline: i64,
    /// Whether the last plan met its deadline.
    last_met: bool,
    /// Samples to wait before the next try of an earlier deadline.
    hold: u32,
    /// Effective weights of this step.
    w: Vec<f64>,
    l: Vec<f64>,
    d: f64,
    u_lim: f64,
    options: CommandOptions,
    last_r: f64,
    // Workspace.
    z: Vec<f64>,
    hz: Vec<f64>,
    hdir: Vec<f64>,
    t: Vec<f64>,
    f: Vec<f64>,
    b: Vec<f64>,
    s: Vec<f64>,
    grad: Vec<f64>,
    dir: Vec<f64>,
    active: Vec<usize>,
    m: Vec<f64>,
    /// The last solve's plan, kept before the warm-start shift.
    last_plan: Vec<f64>,
    /// Newton matrix without the factorization: H plus the active rows' terms.
    mfull: Vec<f64>,
    /// The weight with which each row is currently included in `mfull`.
    contrib: Vec<f64>,
    /// Rank-one updates since `mfull` was last recomputed.
    updates: usize,
}

fn check_len(name: &'static str, v: &[f64], want: usize) -> Result<(), Error> {
    if v.len() != want {
        return Err(Error::Shape(name, want, v.len()));
    }
    Ok(())
}

impl CommandGovernor {
    /// Validates the matrices (sizes from `nz = fr.len()`, `n = l.len()`,
    /// `rows = b0.len()`) and allocates every buffer the step needs.
    pub fn new(data: CommandData<'_>, options: CommandOptions) -> Result<Self, Error> {
        let nz = data.fr.len();
        let n = data.l.len();
        let rows = data.b0.len();
        if nz == 0 {
            return Err(Error::Range("fr", "needs at least one decision variable"));
        }
        if n == 0 {
            return Err(Error::Range("l", "needs at least one state"));
        }
        check_len("h", data.h, nz * nz)?;
        check_len("fx", data.fx, nz * n)?;
        check_len("a", data.a, rows * nz)?;
        check_len("bx", data.bx, rows * n)?;
        check_len("br", data.br, rows)?;
        check_len("mu", data.mu, rows)?;
        if !data.step_of.is_empty() || !data.mu_late.is_empty() {
            if data.step_of.len() != rows {
                return Err(Error::Shape("step_of", rows, data.step_of.len()));
            }
            check_len("mu_late", data.mu_late, rows)?;
            check_finite("mu_late", data.mu_late.iter())?;
            if data.mu_late.iter().any(|&v| v < 0.0) {
                return Err(Error::Range("mu_late", "must be nonnegative"));
            }
            if data.step_of.iter().any(|j| !(-1..=1 << 30).contains(j)) {
                return Err(Error::Range("step_of", "must be -1 or a sample index >= 0"));
            }
        }
        for (name, v) in [
            ("h", data.h),
            ("fx", data.fx),
            ("fr", data.fr),
            ("a", data.a),
            ("b0", data.b0),
            ("bx", data.bx),
            ("br", data.br),
            ("mu", data.mu),
            ("l", data.l),
        ] {
            check_finite(name, v.iter())?;
        }
        check_finite("d", [&data.d])?;
        if data.d == 0.0 {
            return Err(Error::Range("d", "must be nonzero (u is set through r)"));
        }
        if data.mu.iter().any(|&v| v < 0.0) {
            return Err(Error::Range("mu", "must be nonnegative"));
        }
        if !(data.u_lim.is_finite() && data.u_lim > 0.0) {
            return Err(Error::Range("u_lim", "must be finite and positive"));
        }
        for i in 0..nz {
            for j in 0..i {
                let (p, q) = (data.h[i * nz + j], data.h[j * nz + i]);
                if (p - q).abs() > 1e-9 * (p.abs() + q.abs()) + 1e-300 {
                    return Err(Error::Range("h", "must be symmetric"));
                }
            }
        }
        if options.max_iter == 0 || options.line_search == 0 {
            return Err(Error::Range("max_iter/line_search", "must be at least 1"));
        }
        if options.shift > nz {
            return Err(Error::Range("shift", "larger than the number of variables"));
        }
        check_finite("r0", [&options.r0])?;
        if !(options.deadline_tol.is_finite() && options.deadline_tol >= 0.0) {
            return Err(Error::Range(
                "deadline_tol",
                "must be finite and nonnegative",
            ));
        }
        let mut gov = Self {
            n,
            nz,
            rows,
            h: data.h.to_vec(),
            fx: data.fx.to_vec(),
            fr: data.fr.to_vec(),
            a: data.a.to_vec(),
            b0: data.b0.to_vec(),
            bx: data.bx.to_vec(),
            br: data.br.to_vec(),
            mu: data.mu.to_vec(),
            step_of: data.step_of.to_vec(),
            mu_late: data.mu_late.to_vec(),
            max_deadline: data.step_of.iter().copied().max().unwrap_or(-1) + 1,
            deadline: 0,
            last_met: true,
            hold: 0,
            w: data.mu.to_vec(),
            l: data.l.to_vec(),
            d: data.d,
            u_lim: data.u_lim,
            options,
            last_r: options.r0,
            z: alloc::vec![0.0; nz],
            hz: alloc::vec![0.0; nz],
            hdir: alloc::vec![0.0; nz],
            t: alloc::vec![0.0; rows],
            f: alloc::vec![0.0; nz],
            b: alloc::vec![0.0; rows],
            s: alloc::vec![0.0; rows],
            grad: alloc::vec![0.0; nz],
            dir: alloc::vec![0.0; nz],
            active: alloc::vec![0; rows],
            m: alloc::vec![0.0; nz * nz],
            last_plan: alloc::vec![0.0; nz],
            mfull: data.h.to_vec(),
            contrib: alloc::vec![0.0; rows],
            updates: 0,
        };
        // H must be positive definite: the Newton system relies on it.
        gov.m.copy_from_slice(&gov.h);
        if !cholesky(&mut gov.m, nz, nz) {
            return Err(Error::Range("h", "must be positive definite"));
        }
        Ok(gov)
    }

    /// Number of closed-loop states.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of decision variables.
    pub fn nz(&self) -> usize {
        self.nz
    }

    /// Number of hinge rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The settings.
    pub fn options(&self) -> &CommandOptions {
        &self.options
    }

    /// The controller output limit of the current sample [N].
    pub fn u_lim(&self) -> f64 {
        self.u_lim
    }

    /// The last applied reference.
    pub fn last_reference(&self) -> f64 {
        self.last_r
    }

    /// The current plan (decision variables of the last solve, before the warm-start shift).
    pub fn plan(&self) -> &[f64] {
        &self.last_plan
    }

    /// Forgets the past: plan zeroed, held reference `r0`.
    pub fn reset(&mut self, r0: f64) -> Result<(), Error> {
        check_finite("r0", [&r0])?;
        self.last_r = r0;
        self.z.iter_mut().for_each(|v| *v = 0.0);
        self.last_plan.iter_mut().for_each(|v| *v = 0.0);
        self.deadline = 0;
        self.last_met = true;
        self.hold = 0;
        self.rebuild_newton_matrix();
        Ok(())
    }

    /// `L x` (x valid, checked by the caller).
    fn lx(&self, x: &[f64]) -> f64 {
        dot(&self.l, x)
    }

    /// Objective at `z`; fills `s` with `a z - b`.
    fn objective(&mut self) -> f64 {
        let nz = self.nz;
        let mut quad = 0.0;
        for i in 0..nz {
            let hi = &self.h[i * nz..(i + 1) * nz];
            let hz = dot(hi, &self.z);
            quad += self.z[i] * (0.5 * hz + self.f[i]);
        }
        let mut pen = 0.0;
        for i in 0..self.rows {
            let ai = &self.a[i * nz..(i + 1) * nz];
            let v = dot(ai, &self.z) - self.b[i];
            self.s[i] = v;
            if v > 0.0 {
                pen += self.w[i] * v * v;
            }
        }
        quad + 0.5 * pen
    }

    /// One step for the closed-loop state `x` and the original reference `r_star`.
    /// Never panics, never allocates, never returns a non-finite value.
    pub fn step(&mut self, x: &[f64], r_star: f64) -> CommandDecision {
        let (n, nz, rows) = (self.n, self.nz, self.rows);
        let valid = x.len() == n
            && r_star.is_finite()
            && r_star.abs() <= crate::INPUT_LIMIT
            && x.iter()
                .all(|v| v.is_finite() && v.abs() <= crate::INPUT_LIMIT);
        if !valid {
            return self.invalid(x);
        }
        for i in 0..nz {
            let fi = &self.fx[i * n..(i + 1) * n];
            self.f[i] = dot(fi, x) + self.fr[i] * r_star;
        }
        for i in 0..rows {
            let bi = &self.bx[i * n..(i + 1) * n];
            self.b[i] = self.b0[i] - dot(bi, x) + self.br[i] * r_star;
        }
        if !self.z.iter().all(|v| v.is_finite()) {
            self.z.iter_mut().for_each(|v| *v = 0.0);
        }
        if self.updates > REBUILD_AFTER {
            self.rebuild_newton_matrix();
        }
        let deadline = self.deadline;
        if !self.step_of.is_empty() {
            for i in 0..rows {
                let j = self.step_of[i];
                self.w[i] = if j >= 0 && j >= deadline {
                    self.mu_late[i]
                } else {
                    self.mu[i]
                };
            }
        }
        let mut phi = self.objective();
        // hz = H z + f (the smooth part of the gradient); kept up to date along the steps,
        // like s = a z - b, so an iteration needs only the products with the direction.
        for k in 0..nz {
            let hk = &self.h[k * nz..(k + 1) * nz];
            self.hz[k] = dot(hk, &self.z) + self.f[k];
        }
        let mut status = CommandStatus::Budget;
        let mut iterations = 0;
        let mut retried = false;
        for it in 1..=self.options.max_iter {
            iterations = it;
            // s = a z - b for the current z (from the last objective evaluation).
            let mut n_act = 0;
            for i in 0..rows {
                if self.s[i] > 0.0 && self.w[i] > 0.0 {
                    self.active[n_act] = i;
                    n_act += 1;
                }
            }
            // hz = H z + f (the smooth part of the gradient), grad = hz + hinge terms.
            self.grad.copy_from_slice(&self.hz);
            for &i in &self.active[..n_act] {
                let w = self.w[i] * self.s[i];
                let ai = &self.a[i * nz..(i + 1) * nz];
                for (g, a) in self.grad.iter_mut().zip(ai) {
                    *g += w * a;
                }
            }
            // Newton matrix H + sum over active rows of w a a' (lower triangle), kept up to
            // date by rank-one updates of the rows whose activity or weight changed.
            self.sync_newton_matrix();
            self.m.copy_from_slice(&self.mfull);
            if !cholesky(&mut self.m, nz, nz) {
                if self.updates > 0 && !retried {
                    retried = true;
                    self.rebuild_newton_matrix();
                    continue;
                }
                status = CommandStatus::Stalled;
                break;
            }
            for k in 0..nz {
                self.dir[k] = -self.grad[k];
            }
            cholesky_solve(&self.m, nz, nz, &mut self.dir);
            // Newton decrement: at (rounding level of) zero the iterate is the minimizer.
            let decrement: f64 = -(0..nz).map(|k| self.grad[k] * self.dir[k]).sum::<f64>();
            if decrement <= 1e-13 * phi.abs().max(1.0) {
                status = CommandStatus::Converged;
                break;
            }
            let alpha = self.line_search();
            if alpha.is_nan() || alpha <= 0.0 {
                if self.updates > 0 && !retried {
                    // The rank-one updates may have rounded the direction off descent:
                    // recompute the Newton matrix and try again (once per step).
                    retried = true;
                    self.rebuild_newton_matrix();
                    continue;
                }
                status = CommandStatus::Stalled;
                break;
            }
            let mut step = 0.0f64;
            let mut size = 0.0f64;
            for k in 0..nz {
                let dz = alpha * self.dir[k];
                self.z[k] += dz;
                self.hz[k] += alpha * self.hdir[k];
                step = step.max(dz.abs());
                size = size.max(self.z[k].abs());
            }
            let mut pen = 0.0;
            for i in 0..rows {
                let v = self.s[i] + alpha * self.t[i];
                self.s[i] = v;
                if v > 0.0 {
                    pen += self.w[i] * v * v;
                }
            }
            let quad: f64 = (0..nz).map(|k| self.z[k] * (self.hz[k] + self.f[k])).sum();
            let new_phi = 0.5 * (quad + pen);
            if !new_phi.is_finite() {
                status = CommandStatus::Stalled;
                break;
            }
            phi = new_phi;
            if step <= 1e-12 * (1.0 + size) {
                status = CommandStatus::Converged;
                break;
            }
        }
        // Deadline search. `settle` is the first predicted sample from which the plan keeps
        // every deadline row (its own settling time). A plan that meets its deadline moves
        // it one sample earlier (besides the sample that passes); a miss right after a met
        // deadline goes back to that one and holds it for `deadline_hold` samples; repeated
        // misses take the plan's own settling time, which the shifted plan achieves.
        let mut met = true;
        if !self.step_of.is_empty() {
            let mut settle = 0i64;
            for i in 0..rows {
                let j = self.step_of[i];
                if j >= 0 && self.s[i] > self.options.deadline_tol {
                    settle = settle.max(j + 1);
                    if j >= deadline {
                        met = false;
                    }
                }
            }
            let next = if met {
                // After a miss the deadline is held for a few samples before the next try.
                let tighten = if self.hold > 0 {
                    self.hold -= 1;
                    1
                } else {
                    2
                };
                settle.min(deadline) - tighten
            } else if self.last_met {
                // The try one sample earlier failed: back to the deadline that was met.
                self.hold = self.options.deadline_hold;
                deadline
            } else {
                settle - 1 + i64::from(self.options.deadline_grow)
            };
            self.last_met = met;
            self.deadline = next.clamp(0, self.max_deadline);
        }
        let lx = self.lx(x);
        let u = if self.z[0].is_finite() {
            self.z[0]
        } else {
            0.0
        };
        let u = u.clamp(-self.u_lim, self.u_lim);
        let r = (u - lx) / self.d;
        if !(r.is_finite() && phi.is_finite()) {
            return self.invalid(x);
        }
        let decision = CommandDecision {
            r,
            u: lx + self.d * r,
            r_c: self.z[nz - 1],
            cost: phi,
            iterations,
            status,
            deadline: deadline as u32,
            meets_deadline: met,
        };
        self.last_r = r;
        self.last_plan.copy_from_slice(&self.z);
        // Warm start for the next sample: the leading one-sample blocks move up by one.
        let shift = self.options.shift;
        if shift > 1 {
            self.z.copy_within(1..shift, 0);
        }
        decision
    }

    /// Brings `mfull` to `H + sum_i contrib_i a_i a_i'` with `contrib_i = w_i` for the rows
    /// active at the current iterate (`s_i > 0`) and 0 otherwise.
    fn sync_newton_matrix(&mut self) {
        let nz = self.nz;
        for i in 0..self.rows {
            let want = if self.s[i] > 0.0 { self.w[i] } else { 0.0 };
            let delta = want - self.contrib[i];
            if delta != 0.0 {
                let ai = &self.a[i * nz..(i + 1) * nz];
                for p in 0..nz {
                    let wp = delta * ai[p];
                    if wp != 0.0 {
                        let row = &mut self.mfull[p * nz..p * nz + p + 1];
                        for (mq, aq) in row.iter_mut().zip(&ai[..=p]) {
                            *mq += wp * aq;
                        }
                    }
                }
                self.contrib[i] = want;
                self.updates += 1;
            }
        }
    }

    /// Recomputes `mfull = H` with no active rows (drops the rounding of many updates).
    fn rebuild_newton_matrix(&mut self) {
        self.mfull.copy_from_slice(&self.h);
        self.contrib.iter_mut().for_each(|c| *c = 0.0);
        self.updates = 0;
    }

    /// Exact line search along `dir` from `z`: the root of the derivative of the convex
    /// piecewise quadratic `phi(z + alpha dir)`, by safeguarded Newton steps on that
    /// piecewise linear, increasing derivative (at most `line_search` evaluations after the
    /// bracket). Needs `s` (= a z - b), `hz` (= H z + f) and `dir`; fills `t` (= a dir) and
    /// `hdir` (= H dir).
    /// Returns 0 when `dir` is not a descent direction.
    fn line_search(&mut self) -> f64 {
        let nz = self.nz;
        let mut dhd = 0.0;
        let mut gd = 0.0;
        for k in 0..nz {
            let hk = &self.h[k * nz..(k + 1) * nz];
            let hdk = dot(hk, &self.dir);
            self.hdir[k] = hdk;
            dhd += self.dir[k] * hdk;
            gd += self.dir[k] * self.hz[k];
        }
        for i in 0..self.rows {
            let ai = &self.a[i * nz..(i + 1) * nz];
            self.t[i] = dot(ai, &self.dir);
        }
        // d phi / d alpha and its slope at alpha.
        let deriv = |me: &Self, alpha: f64| -> (f64, f64) {
            let (mut d1, mut d2) = (alpha * dhd + gd, dhd);
            for i in 0..me.rows {
                let v = me.s[i] + alpha * me.t[i];
                if v > 0.0 {
                    d1 += me.w[i] * me.t[i] * v;
                    d2 += me.w[i] * me.t[i] * me.t[i];
                }
            }
            (d1, d2)
        };
        let (d0, _) = deriv(self, 0.0);
        if d0.is_nan() || d0 >= 0.0 {
            return 0.0;
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        let (mut d_hi, mut s_hi) = deriv(self, hi);
        let mut grow = 0;
        while d_hi < 0.0 && grow < 60 {
            lo = hi;
            hi *= 2.0;
            (d_hi, s_hi) = deriv(self, hi);
            grow += 1;
        }
        if d_hi <= 0.0 {
            return hi;
        }
        // Newton from the upper end (the full Newton step, alpha = 1, is usually the answer).
        let mut alpha = hi;
        let (mut d_a, mut s_a) = (d_hi, s_hi);
        let scale = d0.abs();
        for _ in 0..self.options.line_search {
            if d_a.abs() <= 1e-13 * scale {
                break;
            }
            if d_a > 0.0 {
                hi = alpha;
            } else {
                lo = alpha;
            }
            let newton = if s_a > 0.0 {
                alpha - d_a / s_a
            } else {
                f64::NAN
            };
            alpha = if newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if hi - lo <= 1e-15 * hi {
                break;
            }
            (d_a, s_a) = deriv(self, alpha);
        }
        alpha
    }

    /// Invalid input: hold the last reference, moved into the current sample's limit when
    /// the state is usable; the plan is forgotten.
    fn invalid(&mut self, x: &[f64]) -> CommandDecision {
        self.z.iter_mut().for_each(|v| *v = 0.0);
        let mut r = self.last_r;
        let mut u = f64::NAN;
        if x.len() == self.n
            && x.iter()
                .all(|v| v.is_finite() && v.abs() <= crate::INPUT_LIMIT)
        {
            let lx = self.lx(x);
            let ulim = ((-self.u_lim - lx) / self.d, (self.u_lim - lx) / self.d);
            let (a, b) = if ulim.0 <= ulim.1 {
                ulim
            } else {
                (ulim.1, ulim.0)
            };
            if a.is_finite() && b.is_finite() {
                r = r.clamp(a, b);
                u = lx + self.d * r;
            }
        }
        self.last_r = r;
        CommandDecision {
            r,
            u: if u.is_finite() { u } else { 0.0 },
            r_c: r,
            cost: 0.0,
            iterations: 0,
            status: CommandStatus::InvalidInput,
            deadline: self.deadline as u32,
            meets_deadline: false,
        }
    }
}

/// Dot product with four independent partial sums: the products of the solve are short
/// (tens to hundreds of terms), and one running sum would make each wait for the last add.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for t in 0..4 {
            acc[t] += x[t] * y[t];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// In-place Cholesky `M = G G'` of the leading `k x k` block (lower triangle, row stride
/// `stride`). Returns false if the block is not numerically positive definite.
fn cholesky(m: &mut [f64], k: usize, stride: usize) -> bool {
    for j in 0..k {
        let rj = &m[j * stride..j * stride + j];
        let diag = m[j * stride + j] - dot(rj, rj);
        if diag.is_nan() || diag <= 0.0 || !diag.is_finite() {
            return false;
        }
        let gjj = ComplexField::sqrt(diag);
        m[j * stride + j] = gjj;
        for i in j + 1..k {
            let v = m[i * stride + j]
                - dot(
                    &m[i * stride..i * stride + j],
                    &m[j * stride..j * stride + j],
                );
            m[i * stride + j] = v / gjj;
        }
    }
    true
}

/// Solves `G G' y = v` in place with the factor from [`cholesky`].
fn cholesky_solve(m: &[f64], k: usize, stride: usize, v: &mut [f64]) {
    for i in 0..k {
        let s = v[i] - dot(&m[i * stride..i * stride + i], &v[..i]);
        v[i] = s / m[i * stride + i];
    }
    for i in (0..k).rev() {
        let mut s = v[i];
        for p in i + 1..k {
            s -= m[p * stride + i] * v[p];
        }
        v[i] = s / m[i * stride + i];
    }
}

/// Output buffers of [`simulate_command`], one entry per sample.
pub struct CommandTrace<'a> {
    /// Applied reference [m].
    pub r: &'a mut [f64],
    /// Controller output (applied plant input; no saturation in the loop) [N].
    pub u: &'a mut [f64],
    /// Measured output y [m].
    pub y: &'a mut [f64],
    /// Plan's terminal reference [m].
    pub r_c: &'a mut [f64],
    /// Newton iterations used.
    pub iterations: &'a mut [u32],
    /// [`CommandStatus`] code.
    pub status: &'a mut [u8],
    /// The plan's settling deadline (predicted samples).
    pub deadline: &'a mut [u32],
    /// Closed-loop state `[x_p, x_c]` at the start of each sample (N x n, row-major).
    pub x: &'a mut [f64],
}

/// Runs `w.len()` samples of plant + controller + command governor (no clipping: the
/// governor keeps the controller output in its limit). The loop is the one of
/// [`crate::sim::simulate`]: measure y, choose r, `u = C_c x_c + D_c (r - y)`, advance.
#[allow(clippy::too_many_arguments)]
pub fn simulate_command(
    plant: &Plant,
    ctrl: &Controller,
    w: &[f64],
    r_star: &[f64],
    gov: &mut CommandGovernor,
    xp0: &[f64],
    xc0: &[f64],
    out: CommandTrace<'_>,
) -> Result<(), Error> {
    let (np, nc) = check_loop(plant, ctrl, w, r_star, &SimOptions::default(), xp0, xc0)?;
    let n = np + nc;
    let steps = w.len();
    if gov.n() != n {
        return Err(Error::Shape("governor (states)", n, gov.n()));
    }
    for (len, name) in [
        (out.r.len(), "trace r"),
        (out.u.len(), "trace u"),
        (out.y.len(), "trace y"),
        (out.r_c.len(), "trace r_c"),
        (out.iterations.len(), "trace iterations"),
        (out.status.len(), "trace status"),
        (out.deadline.len(), "trace deadline"),
    ] {
        if len != steps {
            return Err(Error::Shape(name, steps, len));
        }
    }
    check_len("trace x", out.x, steps * n)?;
    let CommandTrace {
        r: r_out,
        u: u_out,
        y: y_out,
        r_c: r_c_out,
        iterations: iterations_out,
        status: status_out,
        deadline: deadline_out,
        x: x_out,
    } = out;
    // No saturation in the loop: the plant input is the controller output itself.
    let choose = |k: usize, x: &[f64]| {
        let dec = gov.step(x, r_star[k]);
        r_out[k] = dec.r;
        r_c_out[k] = dec.r_c;
        iterations_out[k] = dec.iterations;
        status_out[k] = dec.status as u8;
        deadline_out[k] = dec.deadline;
        dec.r
    };
    let record = |k: usize, y: f64, _u_cmd: f64, u: f64| {
        y_out[k] = y;
        u_out[k] = u;
    };
    run_loop(
        plant,
        ctrl,
        w,
        &SimOptions::default(),
        xp0,
        xc0,
        x_out,
        choose,
        record,
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One variable, cost 1/2 (u - 3)^2 with r* = 1, no rows: u = 3, clamped to the limit 1.
    #[test]
    fn current_limit_clamps_the_plan() {
        let data = CommandData {
            h: &[1.0],
            fx: &[0.0],
            fr: &[-3.0],
            a: &[],
            b0: &[],
            bx: &[],
            br: &[],
            mu: &[],
            step_of: &[],
            mu_late: &[],
            l: &[0.0],
            d: 1.0,
            u_lim: 1.0,
        };
        let mut g = CommandGovernor::new(data, CommandOptions::default()).unwrap();
        let d = g.step(&[0.0], 1.0);
        assert_eq!(d.status, CommandStatus::Converged);
        assert!((g.plan()[0] - 3.0).abs() < 1e-12);
        assert!((d.u - 1.0).abs() < 1e-12);
    }

    /// Two variables, a hinge row pulling z0 + z1 below 1 with a large weight.
    #[test]
    fn hinge_row_is_nearly_enforced() {
        let data = CommandData {
            h: &[1.0, 0.0, 0.0, 1.0],
            fx: &[0.0, 0.0],
            fr: &[-2.0, -2.0],
            a: &[1.0, 1.0],
            b0: &[1.0],
            bx: &[0.0],
            br: &[0.0],
            mu: &[1e6],
            step_of: &[],
            mu_late: &[],
            l: &[0.0],
            d: 2.0,
            u_lim: 10.0,
        };
        let mut g = CommandGovernor::new(data, CommandOptions::default()).unwrap();
        let d = g.step(&[0.0], 1.0);
        assert_eq!(d.status, CommandStatus::Converged);
        let z = g.plan();
        assert!((z[0] + z[1] - 1.0).abs() < 1e-5);
        assert!((d.r - z[0] / 2.0).abs() < 1e-12);
    }

    #[test]
    fn budget_answer_keeps_the_current_limit() {
        let data = CommandData {
            h: &[1.0, 0.9, 0.9, 1.0],
            fx: &[5.0, 0.0, 0.0, 5.0],
            fr: &[0.0, 0.0],
            a: &[1.0, -1.0],
            b0: &[0.0],
            bx: &[0.0, 0.0],
            br: &[0.0],
            mu: &[1e8],
            step_of: &[],
            mu_late: &[],
            l: &[3.0, -1.0],
            d: 0.25,
            u_lim: 0.5,
        };
        let opts = CommandOptions {
            max_iter: 1,
            line_search: 1,
            ..Default::default()
        };
        let mut g = CommandGovernor::new(data, opts).unwrap();
        for x in [[1.0, 2.0], [-40.0, 3.0], [1e6, -1e6]] {
            let d = g.step(&x, 0.0);
            assert!(d.u.abs() <= 0.5 * (1.0 + 1e-12), "{d:?}");
        }
        let bad = g.step(&[f64::NAN, 0.0], 0.0);
        assert_eq!(bad.status, CommandStatus::InvalidInput);
        assert!(bad.r.is_finite());
    }

    #[test]
    fn rejects_bad_data() {
        let ok = CommandData {
            h: &[1.0],
            fx: &[0.0],
            fr: &[0.0],
            a: &[],
            b0: &[],
            bx: &[],
            br: &[],
            mu: &[],
            step_of: &[],
            mu_late: &[],
            l: &[0.0],
            d: 1.0,
            u_lim: 1.0,
        };
        assert!(
            CommandGovernor::new(CommandData { h: &[-1.0], ..ok }, Default::default()).is_err()
        );
        assert!(CommandGovernor::new(CommandData { d: 0.0, ..ok }, Default::default()).is_err());
        let no_limit = CommandData { u_lim: 0.0, ..ok };
        assert!(CommandGovernor::new(no_limit, Default::default()).is_err());
        assert!(CommandGovernor::new(ok, Default::default()).is_ok());
    }
}
