//! `CommandGovernor`: the per-sample step (affine data from the state, solve, deadline, the
//! defined answer that keeps the current sample's limit) and its invalid-input path.

use alloc::vec::Vec;

use super::certify::{Certifier, CheckData};
use super::data::CommandData;
use super::deadline::DeadlineSearch;
use super::linalg::{cols_mul_add, copy_common, dot};
use super::newton::Newton;
use super::{
    CommandDecision, CommandGuarantee, CommandOptions, CommandProblem, CommandSolver, CommandStatus,
};
use crate::error::{check_finite, Error};

/// The command governor: built once, then stepped every sample without allocating.
#[derive(Debug, Clone)]
pub struct CommandGovernor {
    n: usize,
    /// `Fx` transposed (n x nz) and `-Bx` transposed (n x rows): the affine data as `n`
    /// vectorizable passes.
    fxt: Vec<f64>,
    fr: Vec<f64>,
    b0: Vec<f64>,
    nbxt: Vec<f64>,
    br: Vec<f64>,
    l: Vec<f64>,
    d: f64,
    u_lim: f64,
    options: CommandOptions,
    last_r: f64,
    pub(crate) solver: Newton,
    deadline: DeadlineSearch,
    /// The last solve's plan, kept before the warm-start shift.
    last_plan: Vec<f64>,
    /// The certification check (None: only the current sample's |u| limit is kept).
    cert: Option<Certifier>,
    /// The certified plan for the next sample (already shifted): outputs over the horizon.
    plan_u: Vec<f64>,
    /// Its terminal constant reference.
    plan_rc: f64,
    /// Whether `plan_u` holds a certified plan.
    plan_valid: bool,
    /// The warm start's blocks (with certification data): per run of equal `block_of`
    /// entries, its variable, the next run's variable (its own for the last) and its length.
    warm: Vec<(usize, usize, f64)>,
    /// Simple bounds of the decision variables as [`CommandProblem`] states them (nz each):
    /// +-inf with [`CommandSolver::Penalty`], the bound rows' with [`CommandSolver::Bounds`].
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// The design's full row set, when the solver works on fewer rows (the bounds solver: the
    /// simple-bound rows, weight zero there, are out of every row pass of the solve).
    full: Option<FullRows>,
}

/// The design's rows for [`CommandGovernor::problem`] when the solve drops the simple-bound
/// rows: the problem an external solver sees is the design's own (every row, in its order,
/// the bound rows with weight zero), whatever rows the own solver passes over.
#[derive(Debug, Clone)]
struct FullRows {
    a: Vec<f64>,
    b0: Vec<f64>,
    nbxt: Vec<f64>,
    br: Vec<f64>,
    /// Per row of the solve, its row in the design.
    keep: Vec<usize>,
    /// This sample's right-hand side and weights over every row (written by `problem`).
    b: Vec<f64>,
    w: Vec<f64>,
}

/// The rows' right-hand side `b = b0 + br r* - bx x` (`nbxt` = `-bx` transposed, `rows` long).
fn rhs(b0: &[f64], br: &[f64], nbxt: &[f64], rows: usize, x: &[f64], r_star: f64, b: &mut [f64]) {
    for ((bi, b0), br) in b.iter_mut().zip(b0).zip(br) {
        *bi = b0 + br * r_star;
    }
    cols_mul_add(nbxt, rows, x, b);
}

/// `[lo, hi]` narrowed by the rounding of the applied output: the step applies
/// `L x + D ((u - L x) / D)`, a few ulps of `|L x| + |u|` off `u`, so a fallback output at a
/// limit could land just past it. Unchanged when the interval is narrower than the margin.
fn inner(lo: f64, hi: f64, lx: f64) -> (f64, f64) {
    let big = |v: f64| if v.is_finite() { v.abs() } else { 0.0 };
    let margin = 8.0 * f64::EPSILON * (lx.abs() + big(lo).max(big(hi)));
    if hi - lo > 2.0 * margin {
        (lo + margin, hi - margin)
    } else {
        (lo, hi)
    }
}

/// `v` at the indices `keep`, in that order.
fn gather<T: Copy>(v: &[T], keep: &[usize]) -> Vec<T> {
    keep.iter().filter_map(|&i| v.get(i).copied()).collect()
}

/// The rows `keep` (in that order) of the row-major `m` with `cols` columns.
fn gather_rows(m: &[f64], cols: usize, keep: &[usize]) -> Vec<f64> {
    let mut out = Vec::with_capacity(keep.len() * cols);
    for &i in keep {
        if let Some(r) = m.get(i * cols..(i + 1) * cols) {
            out.extend_from_slice(r);
        }
    }
    out
}

impl CommandGovernor {
    /// Validates the matrices (sizes from `nz = fr.len()`, `n = l.len()`,
    /// `rows = b0.len()`) and allocates every buffer the step needs.
    pub fn new(data: CommandData<'_>, options: CommandOptions) -> Result<Self, Error> {
        Self::with_check(data, None, options)
    }

    /// As [`CommandGovernor::new`], with the certification data that makes every future
    /// sample's limits a guarantee (see the `certify` module): each step applies a certified
    /// plan (the solver's, or the shifted previous one) whenever one exists.
    pub fn with_check(
        data: CommandData<'_>,
        check: Option<CheckData<'_>>,
        options: CommandOptions,
    ) -> Result<Self, Error> {
        let (n, nz, _rows) = data.validate()?;
        let cert = match &check {
            Some(c) => Some(Certifier::new(c, n, nz, data.l, data.d)?),
            None => None,
        };
        let horizon = check.map_or(0, |c| c.block_of.len());
        let warm = check.map_or(Vec::new(), |c| warm_runs(c.block_of));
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
        let (bound_row, lo, hi) = if options.solver == CommandSolver::Bounds {
            simple_bounds(&data, nz, n)
        } else {
            (
                alloc::vec![false; data.b0.len()],
                alloc::vec![f64::NEG_INFINITY; nz],
                alloc::vec![f64::INFINITY; nz],
            )
        };
        // The simple-bound rows (weight zero in the bounds solver) are out of the solve: its
        // row passes (products with the rows, gradient, matrix updates, line search) run over
        // the other rows only.
        let keep: Vec<usize> = (0..data.b0.len())
            .filter(|&i| !bound_row.get(i).copied().unwrap_or(false))
            .collect();
        let rows_all = data.b0.len();
        let reduced = keep.len() < rows_all;
        let pick = |v: &[f64]| {
            if reduced {
                gather(v, &keep)
            } else {
                v.to_vec()
            }
        };
        let a = if reduced {
            gather_rows(data.a, nz, &keep)
        } else {
            data.a.to_vec()
        };
        let bx = if reduced {
            gather_rows(data.bx, n, &keep)
        } else {
            data.bx.to_vec()
        };
        let (b0, br, mu) = (pick(data.b0), pick(data.br), pick(data.mu));
        let (step_of, mu_late) = if data.step_of.is_empty() || !reduced {
            (data.step_of.to_vec(), data.mu_late.to_vec())
        } else {
            (gather(data.step_of, &keep), gather(data.mu_late, &keep))
        };
        let mut solver = Newton::new(data.h, &a, &mu, nz)?;
        solver.set_bounds(&lo, &hi);
        let full = reduced.then(|| FullRows {
            a: data.a.to_vec(),
            b0: data.b0.to_vec(),
            nbxt: transpose(data.bx, rows_all, n, -1.0),
            br: data.br.to_vec(),
            keep: keep.clone(),
            b: alloc::vec![0.0; rows_all],
            w: alloc::vec![0.0; rows_all],
        });
        Ok(Self {
            n,
            fxt: transpose(data.fx, nz, n, 1.0),
            fr: data.fr.to_vec(),
            nbxt: transpose(&bx, b0.len(), n, -1.0),
            b0,
            br,
            l: data.l.to_vec(),
            d: data.d,
            u_lim: data.u_lim,
            options,
            last_r: options.r0,
            solver,
            deadline: DeadlineSearch::new(&step_of, &mu, &mu_late),
            last_plan: alloc::vec![0.0; nz],
            plan_u: alloc::vec![0.0; horizon],
            cert,
            plan_rc: 0.0,
            plan_valid: false,
            warm,
            lo,
            hi,
            full,
        })
    }

    /// Number of closed-loop states.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of decision variables.
    pub fn nz(&self) -> usize {
        self.solver.nz
    }

    /// Number of hinge rows (the design's; the bounds solver passes over those that are not
    /// simple bounds).
    pub fn rows(&self) -> usize {
        self.full.as_ref().map_or(self.solver.rows, |f| f.b0.len())
    }

    /// The settings.
    pub fn options(&self) -> &CommandOptions {
        &self.options
    }

    /// Sets the Newton iteration budget per sample (>= 1; 0 is taken as 1).
    pub fn set_max_iter(&mut self, max_iter: u32) {
        self.options.max_iter = max_iter.max(1);
    }

    /// Sets the bounds solver's work budget per step (instructions;
    /// [`super::NO_WORK_BUDGET`]: none).
    pub fn set_work_budget(&mut self, work_budget: u32) {
        self.options.work_budget = work_budget;
    }

    /// The work the last step's bounds solve charged against its budget (instructions), by
    /// kind: the iterations' own passes, `gradient`, `sync_newton_matrix`,
    /// `factor_reduced`, `solve_reduced`, `path_search` (all zero for the penalty solver).
    pub fn work_charged(&self) -> [u32; 6] {
        *self.solver.work_charged()
    }

    /// Whether the governor certifies its plans (built with check data).
    pub fn certifies(&self) -> bool {
        self.cert.is_some()
    }

    /// The certified plan for the coming sample (outputs over the horizon [N], then its
    /// terminal reference [m]), if one is held.
    pub fn certified_plan(&self) -> Option<(&[f64], f64)> {
        self.plan_valid.then_some((&self.plan_u[..], self.plan_rc))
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
    // Inline: the C ABI's link-time no-panic proof of reset (docs/capi.md) links only then.
    #[inline]
    pub fn reset(&mut self, r0: f64) -> Result<(), Error> {
        check_finite("r0", [&r0])?;
        self.last_r = r0;
        self.solver.reset();
        self.last_plan.iter_mut().for_each(|v| *v = 0.0);
        self.deadline.reset();
        self.plan_valid = false;
        self.plan_u.iter_mut().for_each(|v| *v = 0.0);
        Ok(())
    }

    /// `L x` (x valid, checked by the caller).
    fn lx(&self, x: &[f64]) -> f64 {
        dot(&self.l, x)
    }

    /// Whether `x` and `r_star` are a valid input of a step.
    fn valid_input(&self, x: &[f64], r_star: f64) -> bool {
        x.len() == self.n
            && r_star.is_finite()
            && r_star.abs() <= crate::INPUT_LIMIT
            && x.iter()
                .all(|v| v.is_finite() && v.abs() <= crate::INPUT_LIMIT)
    }

    /// This sample's problem data into the solver's buffers (`f`, `b`, the weights); `x`
    /// valid.
    #[inline(never)]
    fn form(&mut self, x: &[f64], r_star: f64) {
        let nz = self.solver.nz;
        let rows = self.solver.rows;
        for (fi, fr) in self.solver.f.iter_mut().zip(&self.fr) {
            *fi = fr * r_star;
        }
        cols_mul_add(&self.fxt, nz, x, &mut self.solver.f);
        rhs(
            &self.b0,
            &self.br,
            &self.nbxt,
            rows,
            x,
            r_star,
            &mut self.solver.b,
        );
        self.deadline.weights(&mut self.solver.w);
    }

    /// One step for the closed-loop state `x` and the original reference `r_star`.
    /// Never panics, never allocates, never returns a non-finite value.
    pub fn step(&mut self, x: &[f64], r_star: f64) -> CommandDecision {
        if !self.valid_input(x, r_star) {
            return self.invalid(x);
        }
        self.form(x, r_star);
        let (max_iter, line_search) = (self.options.max_iter, self.options.line_search);
        let (phi, iterations, status) = match self.options.solver {
            CommandSolver::Penalty => self.solver.solve(max_iter, line_search),
            CommandSolver::Bounds => {
                self.solver
                    .solve_bounds(max_iter, line_search, self.options.work_budget)
            }
        };
        // The solve's own objective and `s = A z - b` (kept along its steps).
        self.finish(x, r_star, iterations, status, Some(phi))
    }

    /// Forms this sample's problem exactly as [`CommandGovernor::step`] would, without
    /// solving and without changing the governor's state (only scratch buffers are written),
    /// for external solvers, benchmarks and checks. Err for an invalid `x` / `r_star`.
    pub fn problem(&mut self, x: &[f64], r_star: f64) -> Result<CommandProblem<'_>, Error> {
        if x.len() != self.n {
            return Err(Error::Shape("x", self.n, x.len()));
        }
        if !self.valid_input(x, r_star) {
            return Err(Error::Range(
                "x/r_star",
                "must be finite and within the input limit",
            ));
        }
        self.form(x, r_star);
        let s = &self.solver;
        let (rows, a, b, w) = match &mut self.full {
            None => (s.rows, s.rows_matrix(), &s.b[..], &s.w[..]),
            Some(full) => {
                // Every row of the design: the solve's rows at their place, the bound rows
                // with weight zero.
                let rows = full.b0.len();
                rhs(&full.b0, &full.br, &full.nbxt, rows, x, r_star, &mut full.b);
                full.w.iter_mut().for_each(|v| *v = 0.0);
                for (&i, &wi) in full.keep.iter().zip(&s.w) {
                    if let Some(v) = full.w.get_mut(i) {
                        *v = wi;
                    }
                }
                (rows, &full.a[..], &full.b[..], &full.w[..])
            }
        };
        Ok(CommandProblem {
            nz: s.nz,
            rows,
            h: s.hessian(),
            f: &s.f,
            a,
            b,
            w,
            lo: &self.lo,
            hi: &self.hi,
            warm: &s.z,
        })
    }

    /// [`CommandGovernor::step`] with `z` (len nz) as the solver's answer instead of the own
    /// solve: the deadline update, the certification / choice of the applied plan, the
    /// warm-start bookkeeping and the decision are those of `step`. `iterations` is reported
    /// as given, the status as [`CommandStatus::Converged`] (the answer is taken as final).
    /// Invalid `x` / `r_star` / `z` (wrong length, non-finite): the invalid-input answer.
    pub fn step_with_plan(
        &mut self,
        x: &[f64],
        r_star: f64,
        z: &[f64],
        iterations: u32,
    ) -> CommandDecision {
        self.step_with_answer(x, r_star, z, iterations, CommandStatus::Converged)
    }

    /// [`CommandGovernor::step_with_plan`] with the answer's status as given (how the solve
    /// that found `z` ended): a [`CommandStatus::Budget`] answer's deadline miss is taken as
    /// the budget's, as the own solve's is (the `deadline` module). With the own solver's
    /// answer and status, exactly [`CommandGovernor::step`].
    pub fn step_with_answer(
        &mut self,
        x: &[f64],
        r_star: f64,
        z: &[f64],
        iterations: u32,
        status: CommandStatus,
    ) -> CommandDecision {
        if !self.valid_input(x, r_star)
            || z.len() != self.solver.nz
            || !z.iter().all(|v| v.is_finite())
        {
            return self.invalid(x);
        }
        self.form(x, r_star);
        self.solver.z.copy_from_slice(z);
        self.finish(x, r_star, iterations, status, None)
    }

    /// Everything of a step after the solve (the answer in `solver.z`): the objective and
    /// hinge excesses (`phi`: the own solve's, which kept both along its steps; None: an
    /// external answer, both recomputed from `z`), the deadline update, the choice of the
    /// applied plan, the warm start. The two differ at rounding level only; the plan's choice
    /// and the certification read `z` alone, and the deadline reads `s` against
    /// `deadline_tol`, so with a deadline row's excess within [`DEADLINE_RECHECK`](super::deadline::DEADLINE_RECHECK) of it both
    /// are recomputed here too: the decision is the recomputed one's bit for bit, its `cost`
    /// the solve's to rounding (docs/beyond.md, "The sync at 10 kHz"). Out of line, as
    /// `form`, so that callgrind tells the step's fixed part from the solve (docs/beyond.md,
    /// "The fixed part of the step").
    #[inline(never)]
    fn finish(
        &mut self,
        x: &[f64],
        r_star: f64,
        iterations: u32,
        status: CommandStatus,
        phi: Option<f64>,
    ) -> CommandDecision {
        let deadline = self.deadline.deadline;
        let phi = match phi {
            Some(phi)
                if !self
                    .deadline
                    .near_tol(&self.solver.s, self.options.deadline_tol) =>
            {
                phi
            }
            _ => self.solver.evaluate(),
        };
        let met = self.deadline.update(
            &self.solver.s,
            &self.options,
            status == CommandStatus::Converged,
        );
        let lx = self.lx(x);
        let (u, guarantee, shifted, r_c) = self.choose(x, r_star, lx);
        let r = (u - lx) / self.d;
        if !(r.is_finite() && phi.is_finite()) {
            return self.invalid(x);
        }
        let decision = CommandDecision {
            r,
            u: lx + self.d * r,
            r_c,
            cost: phi,
            iterations,
            status,
            deadline: deadline as u32,
            meets_deadline: met,
            guarantee,
            shifted,
        };
        self.last_r = r;
        copy_common(&mut self.last_plan, &self.solver.z);
        self.warm_start();
        decision
    }

    /// The next sample's warm start from the plan in `last_plan`: that plan one sample on,
    /// projected onto the blocks (each block's value the mean of the plan over the samples it
    /// covers next time: its own value on all but the last, the next block's on that). The
    /// leading one-sample blocks move up by one, exactly; the others move by `1 / length` of
    /// the step to the next block. Keeping the longer blocks in place instead (as before)
    /// moved the plan's braking and landing by up to a block at every sample, and a small
    /// budget then never caught up with the optimum again on the rate-limited stage
    /// (docs/beyond.md, "The settling at a small budget"). Without certification data (no
    /// blocks known here) the leading `shift` one-sample blocks move up by one.
    #[inline(never)]
    fn warm_start(&mut self) {
        let Self {
            solver,
            last_plan,
            warm,
            lo,
            hi,
            options,
            ..
        } = self;
        if warm.is_empty() {
            let shift = options.shift;
            if shift > 1 && shift <= solver.z.len() {
                solver.z.copy_within(1..shift, 0);
            }
            return;
        }
        for &(k, next, len) in warm.iter() {
            let (Some(&a), Some(&b)) = (last_plan.get(k), last_plan.get(next)) else {
                continue;
            };
            let (Some(zk), Some(&l), Some(&h)) = (solver.z.get_mut(k), lo.get(k), hi.get(k)) else {
                continue;
            };
            // Within [a, b] up to rounding, so within the bounds: the clamp only undoes that.
            *zk = (a + (b - a) / len).max(l).min(h);
        }
    }

    /// The controller output to apply from the solver's iterate: the iterate's plan if it is
    /// certified, else the shifted certified plan if it still is, else the best the current
    /// sample allows. Returns `(u_0, guarantee, shifted, r_c)`; keeps the certified plan for the
    /// next sample. Out of line so that callgrind counts the certification's whole cost per
    /// step (docs/beyond.md, "The check's fixed cost").
    #[inline(never)]
    fn choose(&mut self, x: &[f64], r_star: f64, lx: f64) -> (f64, CommandGuarantee, bool, f64) {
        let Self {
            cert,
            solver,
            plan_u,
            plan_rc,
            plan_valid,
            d,
            u_lim,
            ..
        } = self;
        let z = &solver.z;
        let first = z.first().copied().unwrap_or(0.0);
        let z0 = if first.is_finite() { first } else { 0.0 };
        let Some(cert) = cert else {
            let u = z0.max(-*u_lim).min(*u_lim);
            let last = z.last().copied().unwrap_or(0.0);
            return (u, CommandGuarantee::CurrentSample, false, last);
        };
        if let Some(c) = cert.check_plan(x, r_star, z) {
            // The shifted plan: samples 1.. of this one, then the terminal mode's first output.
            cert.fill_shifted(z, plan_u);
            if let Some(p) = plan_u.last_mut() {
                *p = c.u_next;
            }
            cert.advance(x, z0, c.r_c);
            *plan_rc = c.r_c;
            *plan_valid = true;
            return (z0, CommandGuarantee::AllFuture, false, c.r_c);
        }
        if *plan_valid {
            let rc = *plan_rc;
            if let Some(c) = cert.check_shifted(x, r_star, plan_u, rc) {
                let u0 = plan_u.first().copied().unwrap_or(0.0);
                cert.advance(x, u0, rc);
                if !plan_u.is_empty() {
                    plan_u.rotate_left(1);
                }
                if let Some(p) = plan_u.last_mut() {
                    *p = c.u_next;
                }
                return (u0, CommandGuarantee::AllFuture, true, rc);
            }
        }
        *plan_valid = false;
        // No certified plan (a disturbance moved the state): the iterate's first output, moved
        // into what this sample's limits allow, if braking can still stop the stage within
        // every limit from the state it leads to; else braking's output (docs/beyond.md,
        // "After the disturbance").
        let (lo, hi, ok) = cert.current_interval(x, r_star);
        if lo <= hi {
            let (lo, hi) = inner(lo, hi, lx);
            let g = if ok {
                CommandGuarantee::CurrentSample
            } else {
                CommandGuarantee::None
            };
            let u_c = z0.max(lo).min(hi);
            // With every limit of this sample kept: brake if the iterate's output leads where
            // braking no longer stops the stage within the limits. With one already broken
            // (a disturbance the physics cannot absorb): brake while that makes it smaller
            // (the least excursion), not once the stage is on its way back.
            let brake = cert.brakes()
                && if ok {
                    !cert.stops_after(x, u_c, r_star)
                } else {
                    cert.moving_out(x, r_star, u_c)
                };
            if !brake {
                return (u_c, g, false, (z0 - lx) / *d);
            }
            // Braking's output, within this sample's limits (the rounding margin included).
            let u_b = cert.brake_output(x, lo, hi);
            let u = if u_b.is_finite() { u_b } else { u_c };
            return (u, g, false, (u - lx) / *d);
        }
        let (lo, hi) = cert.u_interval(x, r_star);
        let u = if lo <= hi {
            let (lo, hi) = inner(lo, hi, lx);
            z0.max(lo).min(hi)
        } else {
            z0
        };
        (u, CommandGuarantee::None, false, (u - lx) / *d)
    }

    /// Invalid input: hold the last reference, moved into the current sample's limit when
    /// the state is usable; the plan is forgotten.
    fn invalid(&mut self, x: &[f64]) -> CommandDecision {
        self.solver.z.iter_mut().for_each(|v| *v = 0.0);
        self.plan_valid = false;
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
                r = r.max(a).min(b);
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
            deadline: self.deadline.deadline as u32,
            meets_deadline: false,
            guarantee: CommandGuarantee::None,
            shifted: false,
        }
    }
}

/// The rows that are simple bounds on one variable: one nonzero coefficient `c`, a
/// right-hand side that depends on neither the state nor r* (`bx = 0`, `br = 0`), a positive
/// weight, no deadline role: `c z_j <= b0`. Returns the rows' flags and the bounds (the
/// tightest per variable); a variable whose bounds cross keeps its rows as penalties.
fn simple_bounds(data: &CommandData<'_>, nz: usize, n: usize) -> (Vec<bool>, Vec<f64>, Vec<f64>) {
    let rows = data.b0.len();
    let mut flag = alloc::vec![false; rows];
    let mut lo = alloc::vec![f64::NEG_INFINITY; nz];
    let mut hi = alloc::vec![f64::INFINITY; nz];
    let mut var = alloc::vec![0usize; rows];
    for (i, row) in data.a.chunks_exact(nz.max(1)).enumerate() {
        let mut nonzero = row.iter().enumerate().filter(|(_, v)| **v != 0.0);
        let (Some((j, &c)), None) = (nonzero.next(), nonzero.next()) else {
            continue;
        };
        let constant = data
            .bx
            .get(i * n..(i + 1) * n)
            .is_some_and(|r| r.iter().all(|v| *v == 0.0))
            && data.br.get(i).is_some_and(|v| *v == 0.0);
        let weighted = data.mu.get(i).is_some_and(|v| *v > 0.0);
        let deadline = data.step_of.get(i).is_some_and(|v| *v >= 0);
        let (Some(&b0), Some(f), Some(v)) = (data.b0.get(i), flag.get_mut(i), var.get_mut(i))
        else {
            continue;
        };
        if !(constant && weighted && !deadline) {
            continue;
        }
        let bound = b0 / c;
        if !bound.is_finite() {
            continue;
        }
        let (Some(l), Some(h)) = (lo.get_mut(j), hi.get_mut(j)) else {
            continue;
        };
        if c > 0.0 {
            *h = h.min(bound);
        } else {
            *l = l.max(bound);
        }
        *f = true;
        *v = j;
    }
    for j in 0..nz {
        if lo.get(j).zip(hi.get(j)).is_some_and(|(l, h)| l > h) {
            for (f, v) in flag.iter_mut().zip(&var) {
                if *v == j {
                    *f = false;
                }
            }
            if let (Some(l), Some(h)) = (lo.get_mut(j), hi.get_mut(j)) {
                *l = f64::NEG_INFINITY;
                *h = f64::INFINITY;
            }
        }
    }
    (flag, lo, hi)
}

/// The runs of equal entries of `block_of` (per horizon sample, its variable) for the warm
/// start: `(variable, the next run's variable or its own for the last run, run length)`.
fn warm_runs(block_of: &[u32]) -> Vec<(usize, usize, f64)> {
    // One allocation of the exact size (the C ABI's workspace is measured by a dry run of the
    // construction: no growth reallocations).
    let count = block_of
        .iter()
        .enumerate()
        .filter(|&(j, &k)| block_of.get(j + 1).copied() != Some(k))
        .count();
    let mut runs: Vec<(usize, usize, f64)> = Vec::with_capacity(count);
    let mut start = 0usize;
    for (j, &k) in block_of.iter().enumerate() {
        let next = block_of.get(j + 1).copied();
        if next != Some(k) {
            let k = k as usize;
            runs.push((k, next.map_or(k, |v| v as usize), (j + 1 - start) as f64));
            start = j + 1;
        }
    }
    runs
}

/// `sign * M'` of the row-major `rows x cols` matrix `m`, row-major (`cols x rows`).
fn transpose(m: &[f64], rows: usize, cols: usize, sign: f64) -> Vec<f64> {
    let mut t = alloc::vec![0.0; rows * cols];
    for (i, row) in m.chunks_exact(cols.max(1)).enumerate() {
        for (k, &v) in row.iter().enumerate() {
            if let Some(e) = t.get_mut(k * rows + i) {
                *e = sign * v;
            }
        }
    }
    t
}
