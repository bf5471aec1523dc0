//! One adapter per library, all behind [`QpSolver`]: each takes the sample's
//! [`CommandProblem`] and writes its answer `z` (nz).
//!
//! - [`Clarabel`]: interior point on the slack form (`crate::qp::SlackForm`), set up once and
//!   then updated in place (`update_q`, `update_b`, `update_A`: presolve off, as clarabel
//!   requires for updates); an interior point method takes no warm start.
//! - [`Osqp`] (feature `osqp`): ADMM on the slack form, set up once, then `update_lin_cost`,
//!   `update_bounds`, `update_A`; warm-started with the own solver's warm start (the shifted
//!   plan) and the smallest slacks that go with it, the duals kept from the last solve.
//! - [`Daqp`] (feature `daqp`): the dual active-set method on the problem itself, since DAQP's
//!   soft constraints are exactly the hinge rows (penalty `s^2 / (2 rho)` with `rho = 1/w`): no
//!   slack variables. Set up once for H and the rows, then new f, bounds and weights per
//!   sample; its working set carries over from one sample to the next (its warm start).
//!
//! A change of [`Pattern`](crate::qp::Pattern) (a row turning hard, soft or off, or a bound appearing) rebuilds
//! the library's problem; the adapters count rebuilds.

use refgov_core::command::CommandProblem;

/// What one solve reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The library's iterations (interior point, ADMM or active-set).
    pub iterations: u32,
    /// Whether the library reports a solution at its tolerance.
    pub solved: bool,
}

/// A per-sample solver.
pub trait QpSolver {
    /// Name in the report.
    fn name(&self) -> &str;
    /// Solves `p`, writing the answer into `z` (`p.nz`). On failure `z` holds the library's
    /// last iterate when it has one (else `p.warm`).
    fn solve(&mut self, p: &CommandProblem<'_>, z: &mut [f64]) -> Outcome;
    /// Sets the library's problem up for `p`'s pattern without solving (what a controller
    /// does before it starts); `solve` then only updates values. Returns false on failure.
    fn prepare(&mut self, p: &CommandProblem<'_>) -> bool;
    /// Problems rebuilt because the pattern changed (the first setup not counted).
    fn rebuilds(&self) -> u32;
}

// ---------------------------------------------------------------------------------------------
// clarabel
// ---------------------------------------------------------------------------------------------

#[cfg(feature = "clarabel")]
pub use self::clarabel_adapter::{clarabel_settings, Clarabel};

#[cfg(feature = "clarabel")]
mod clarabel_adapter {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
        SupportedConeT,
    };
    use refgov_core::command::CommandProblem;

    use super::{Outcome, QpSolver};
    use crate::qp::{Pattern, SlackForm};

    /// clarabel's settings for the benchmark: `tol` None keeps its defaults (1e-8 gaps and
    /// feasibility), else all three tolerances set to `tol` (the reference uses 1e-10).
    pub fn clarabel_settings(tol: Option<f64>) -> DefaultSettings<f64> {
        let mut b = DefaultSettingsBuilder::default();
        b.verbose(false).presolve_enable(false);
        if let Some(t) = tol {
            b.tol_gap_abs(t)
                .tol_gap_rel(t)
                .tol_feas(t)
                .tol_ktratio(t.min(1e-6))
                .max_iter(400);
        }
        b.build().expect("valid clarabel settings")
    }

    /// clarabel on the slack form.
    pub struct Clarabel {
        name: String,
        settings: DefaultSettings<f64>,
        state: Option<(SlackForm, DefaultSolver<f64>)>,
        rebuilds: u32,
    }

    impl Clarabel {
        /// An adapter named `name` with `settings`.
        pub fn new(name: &str, settings: DefaultSettings<f64>) -> Self {
            Self {
                name: name.into(),
                settings,
                state: None,
                rebuilds: 0,
            }
        }

        fn csc(c: &crate::qp::Csc) -> CscMatrix<f64> {
            CscMatrix::new(
                c.m,
                c.n,
                c.colptr.clone(),
                c.rowval.clone(),
                c.nzval.clone(),
            )
        }

        fn build(&mut self, p: &CommandProblem<'_>) -> bool {
            let form = SlackForm::new(p);
            let cones = [SupportedConeT::NonnegativeConeT(form.g.m)];
            match DefaultSolver::new(
                &Self::csc(&form.p),
                &form.q,
                &Self::csc(&form.g),
                &form.h,
                &cones,
                self.settings.clone(),
            ) {
                Ok(s) => {
                    if self.state.is_some() {
                        self.rebuilds += 1;
                    }
                    self.state = Some((form, s));
                    true
                }
                Err(_) => {
                    self.state = None;
                    false
                }
            }
        }
    }

    impl QpSolver for Clarabel {
        fn name(&self) -> &str {
            &self.name
        }

        fn solve(&mut self, p: &CommandProblem<'_>, z: &mut [f64]) -> Outcome {
            let same = matches!(&self.state, Some((f, _)) if f.pattern == Pattern::of(p));
            if same {
                let (form, s) = self.state.as_mut().expect("checked");
                form.update(p);
                let ok = s.update_q(&form.q).is_ok()
                    && s.update_b(&form.h).is_ok()
                    && s.update_A(&form.g.nzval).is_ok();
                if !ok && !self.build(p) {
                    z.copy_from_slice(p.warm);
                    return Outcome {
                        iterations: 0,
                        solved: false,
                    };
                }
            } else if !self.build(p) {
                z.copy_from_slice(p.warm);
                return Outcome {
                    iterations: 0,
                    solved: false,
                };
            }
            let (_, s) = self.state.as_mut().expect("built");
            s.solve();
            let sol = &s.solution;
            z.copy_from_slice(&sol.x[..p.nz]);
            Outcome {
                iterations: sol.iterations,
                solved: matches!(sol.status, SolverStatus::Solved),
            }
        }

        fn prepare(&mut self, p: &CommandProblem<'_>) -> bool {
            matches!(&self.state, Some((f, _)) if f.pattern == Pattern::of(p)) || self.build(p)
        }

        fn rebuilds(&self) -> u32 {
            self.rebuilds
        }
    }
}

// ---------------------------------------------------------------------------------------------
// OSQP
// ---------------------------------------------------------------------------------------------

#[cfg(feature = "osqp")]
pub use self::osqp_adapter::{osqp_settings, Osqp};

#[cfg(feature = "osqp")]
mod osqp_adapter {
    use std::borrow::Cow;

    use osqp::{CscMatrix, Problem, Settings, Status};
    use refgov_core::command::CommandProblem;

    use super::{Outcome, QpSolver};
    use crate::qp::{Csc, Pattern, SlackForm};

    /// OSQP's "no bound".
    const OSQP_INF: f64 = 1e30;

    /// OSQP's settings: `tol` None keeps its defaults (eps_abs = eps_rel = 1e-3, no
    /// polishing); else both tolerances `tol` and polishing on.
    pub fn osqp_settings(tol: Option<f64>) -> Settings {
        let s = Settings::default().verbose(false).warm_start(true);
        match tol {
            None => s,
            Some(t) => s.eps_abs(t).eps_rel(t).polish(true).max_iter(100_000),
        }
    }

    /// OSQP on the slack form.
    pub struct Osqp {
        name: String,
        settings: Settings,
        state: Option<(SlackForm, Problem)>,
        lower: Vec<f64>,
        upper: Vec<f64>,
        warm: Vec<f64>,
        rebuilds: u32,
    }

    fn csc(c: &Csc) -> CscMatrix<'_> {
        CscMatrix {
            nrows: c.m,
            ncols: c.n,
            indptr: Cow::Borrowed(&c.colptr),
            indices: Cow::Borrowed(&c.rowval),
            data: Cow::Borrowed(&c.nzval),
        }
    }

    impl Osqp {
        /// An adapter named `name` with `settings`.
        pub fn new(name: &str, settings: Settings) -> Self {
            Self {
                name: name.into(),
                settings,
                state: None,
                lower: Vec::new(),
                upper: Vec::new(),
                warm: Vec::new(),
                rebuilds: 0,
            }
        }

        fn build(&mut self, p: &CommandProblem<'_>) -> bool {
            let form = SlackForm::new(p);
            self.bounds(&form);
            match Problem::new(
                csc(&form.p),
                &form.q,
                csc(&form.g),
                &self.lower,
                &self.upper,
                &self.settings,
            ) {
                Ok(prob) => {
                    if self.state.is_some() {
                        self.rebuilds += 1;
                    }
                    self.state = Some((form, prob));
                    true
                }
                Err(_) => {
                    self.state = None;
                    false
                }
            }
        }

        fn bounds(&mut self, form: &SlackForm) {
            self.upper.clear();
            self.upper
                .extend(form.h.iter().map(|v| v.clamp(-OSQP_INF, OSQP_INF)));
            self.lower.clear();
            self.lower.resize(form.h.len(), -OSQP_INF);
        }
    }

    impl QpSolver for Osqp {
        fn name(&self) -> &str {
            &self.name
        }

        fn solve(&mut self, p: &CommandProblem<'_>, z: &mut [f64]) -> Outcome {
            let same = matches!(&self.state, Some((f, _)) if f.pattern == Pattern::of(p));
            if same {
                let (mut form, mut prob) = self.state.take().expect("checked");
                form.update(p);
                self.bounds(&form);
                prob.update_lin_cost(&form.q);
                prob.update_bounds(&self.lower, &self.upper);
                prob.update_A(csc(&form.g));
                self.state = Some((form, prob));
            } else if !self.build(p) {
                z.copy_from_slice(p.warm);
                return Outcome {
                    iterations: 0,
                    solved: false,
                };
            }
            let (form, prob) = self.state.as_mut().expect("built");
            self.warm.clear();
            self.warm.extend_from_slice(p.warm);
            self.warm.resize(form.nv, 0.0);
            form.slacks(p, p.warm, &mut self.warm[p.nz..]);
            prob.warm_start_x(&self.warm);
            let status = prob.solve();
            let iterations = status.iter();
            let solved = matches!(status, Status::Solved(_));
            match status.x() {
                Some(x) => z.copy_from_slice(&x[..p.nz]),
                None => z.copy_from_slice(p.warm),
            }
            Outcome { iterations, solved }
        }

        fn prepare(&mut self, p: &CommandProblem<'_>) -> bool {
            matches!(&self.state, Some((f, _)) if f.pattern == Pattern::of(p)) || self.build(p)
        }

        fn rebuilds(&self) -> u32 {
            self.rebuilds
        }
    }
}

// ---------------------------------------------------------------------------------------------
// DAQP
// ---------------------------------------------------------------------------------------------

#[cfg(feature = "daqp")]
pub use self::daqp_adapter::Daqp;

#[cfg(feature = "daqp")]
mod daqp_adapter {
    use core::ffi::c_int;

    use refgov_core::command::CommandProblem;

    use super::{Outcome, QpSolver};
    use crate::qp::Pattern;

    /// DAQP's "no bound" (`DAQP_INF`).
    const DAQP_INF: f64 = 1e30;

    #[repr(C)]
    struct QpdSolver {
        _private: [u8; 0],
    }

    extern "C" {
        fn qpd_new(
            n: c_int,
            m: c_int,
            ms: c_int,
            h: *const f64,
            a: *const f64,
            soft: *const c_int,
        ) -> *mut QpdSolver;
        fn qpd_solve(
            s: *mut QpdSolver,
            f: *const f64,
            bu: *const f64,
            bl: *const f64,
            rho: *const f64,
            x: *mut f64,
            iter: *mut c_int,
        ) -> c_int;
        fn qpd_free(s: *mut QpdSolver);
        fn qpd_configure(
            s: *mut QpdSolver,
            iter_limit: c_int,
            cycle_tol: c_int,
            primal_tol: f64,
            pivot_tol: f64,
        );
    }

    /// DAQP with the hinge rows as its soft constraints.
    pub struct Daqp {
        name: String,
        solver: *mut QpdSolver,
        pattern: Option<Pattern>,
        /// Constraint index of each kept row (after the nz simple bounds).
        kept: Vec<usize>,
        bu: Vec<f64>,
        bl: Vec<f64>,
        rho: Vec<f64>,
        last_rho: Vec<f64>,
        rebuilds: u32,
        /// The last exit flag (1 optimal, 2 soft optimal; < 0 failures).
        pub last_flag: i32,
        /// Settings overrides (iter_limit, cycle_tol, primal_tol, pivot_tol; <= 0: DAQP's).
        config: (i32, i32, f64, f64),
    }

    impl Daqp {
        /// An adapter with DAQP's default settings.
        pub fn new(name: &str) -> Self {
            Self {
                name: name.into(),
                solver: core::ptr::null_mut(),
                pattern: None,
                kept: Vec::new(),
                bu: Vec::new(),
                bl: Vec::new(),
                rho: Vec::new(),
                last_rho: Vec::new(),
                rebuilds: 0,
                last_flag: 0,
                config: (0, 0, 0.0, 0.0),
            }
        }

        /// Overrides DAQP's settings (`<= 0`: keep DAQP's default).
        pub fn with_settings(
            mut self,
            iter_limit: i32,
            cycle_tol: i32,
            primal_tol: f64,
            pivot_tol: f64,
        ) -> Self {
            self.config = (iter_limit, cycle_tol, primal_tol, pivot_tol);
            self
        }

        fn build(&mut self, p: &CommandProblem<'_>, pattern: Pattern) -> bool {
            if !self.solver.is_null() {
                // SAFETY: made by qpd_new, freed once.
                unsafe { qpd_free(self.solver) };
                self.solver = core::ptr::null_mut();
                self.rebuilds += 1;
            }
            let nz = p.nz;
            self.kept = pattern.hard.iter().chain(&pattern.soft).copied().collect();
            self.kept.sort_unstable();
            let m = nz + self.kept.len();
            let mut a = Vec::with_capacity(self.kept.len() * nz);
            let mut soft: Vec<c_int> = vec![0; m];
            for (k, &i) in self.kept.iter().enumerate() {
                a.extend_from_slice(&p.a[i * nz..(i + 1) * nz]);
                soft[nz + k] = c_int::from(p.w[i] != f64::INFINITY);
            }
            // SAFETY: h is nz x nz, a is kept x nz, soft is m long: as qpd_new reads them.
            self.solver = unsafe {
                qpd_new(
                    nz as c_int,
                    m as c_int,
                    nz as c_int,
                    p.h.as_ptr(),
                    a.as_ptr(),
                    soft.as_ptr(),
                )
            };
            if !self.solver.is_null() {
                let (it, cy, pt, pv) = self.config;
                // SAFETY: live solver.
                unsafe { qpd_configure(self.solver, it, cy, pt, pv) };
            }
            self.bu = vec![DAQP_INF; m];
            self.bl = vec![-DAQP_INF; m];
            self.rho = vec![0.0; m];
            self.last_rho.clear();
            self.pattern = Some(pattern);
            !self.solver.is_null()
        }
    }

    impl Drop for Daqp {
        fn drop(&mut self) {
            if !self.solver.is_null() {
                // SAFETY: made by qpd_new, freed once.
                unsafe { qpd_free(self.solver) };
            }
        }
    }

    impl QpSolver for Daqp {
        fn name(&self) -> &str {
            &self.name
        }

        fn solve(&mut self, p: &CommandProblem<'_>, z: &mut [f64]) -> Outcome {
            let pattern = Pattern::of(p);
            if self.pattern.as_ref() != Some(&pattern) && !self.build(p, pattern) {
                z.copy_from_slice(p.warm);
                return Outcome {
                    iterations: 0,
                    solved: false,
                };
            }
            let nz = p.nz;
            for j in 0..nz {
                self.bu[j] = p.hi[j].min(DAQP_INF);
                self.bl[j] = p.lo[j].max(-DAQP_INF);
            }
            for (k, &i) in self.kept.iter().enumerate() {
                self.bu[nz + k] = p.b[i];
                let w = p.w[i];
                self.rho[nz + k] = if w == f64::INFINITY { 0.0 } else { 1.0 / w };
            }
            // Weights only when they changed (DAQP refactors its active soft rows for them).
            let rho = if self.last_rho != self.rho {
                self.last_rho.clone_from(&self.rho);
                self.rho.as_ptr()
            } else {
                core::ptr::null()
            };
            let mut iter: c_int = 0;
            // SAFETY: solver is live; f is nz, bu/bl/rho are m = nz + kept, z is nz.
            let flag = unsafe {
                qpd_solve(
                    self.solver,
                    p.f.as_ptr(),
                    self.bu.as_ptr(),
                    self.bl.as_ptr(),
                    rho,
                    z.as_mut_ptr(),
                    &mut iter,
                )
            };
            self.last_flag = flag;
            if flag < 0 && !z.iter().all(|v| v.is_finite()) {
                z.copy_from_slice(p.warm);
            }
            Outcome {
                iterations: iter.max(0) as u32,
                solved: flag > 0,
            }
        }

        fn prepare(&mut self, p: &CommandProblem<'_>) -> bool {
            let pattern = Pattern::of(p);
            self.pattern.as_ref() == Some(&pattern) || self.build(p, pattern)
        }

        fn rebuilds(&self) -> u32 {
            self.rebuilds
        }
    }
}
