//! A command governor that plans a reference sequence each sample (beyond the paper).
//!
//! The loop is unchanged (`x+ = A x + B r`, `u = L x + D r`, the PID as designed); the
//! governor only chooses `r`. Each sample it solves, for the state `x` and the original
//! reference `r*`,
//!
//! ```text
//! minimize   1/2 z' H z + f' z + 1/2 sum_i mu_i max(0, a_i' z - b_i)^2
//! subject to lo <= z <= hi,      f = Fx x + fr r*,   b = b0 - Bx x + br r*
//! ```
//!
//! where `z` parametrizes the planned reference sequence through the predicted controller
//! outputs (`z_0 = u_0`, the controller output of this sample; see `python/refgov/command.py`,
//! which builds every matrix offline). The applied reference is `r = (u_0 - L x) / D`.
//!
//! Solver: projected Newton on the box with the active hinge rows. The objective is piecewise
//! quadratic and convex, so once the active sets settle a full Newton step ends the solve; a
//! backtracking line search makes every iteration decrease the objective. The work per
//! sample is bounded by `max_iter` iterations of at most `line_search` trial points each.
//!
//! Whatever the solver reached (converged, budget exhausted, stalled), the applied `u_0` is
//! the iterate's first entry clamped into `[-u_lim, u_lim]`, the current sample's limit: with
//! `D != 0` that limit always admits a reference, and the governor always returns one that
//! keeps it. Nothing is allocated per step: every buffer is sized at construction.

use alloc::vec::Vec;
use nalgebra::ComplexField;

use crate::error::{check_finite, Error};
use crate::sim::{Controller, Plant};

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
}

impl Default for CommandOptions {
    fn default() -> Self {
        Self {
            max_iter: 30,
            line_search: 30,
            shift: 0,
            r0: 0.0,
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
    /// Lower box, nz (`-inf` allowed).
    pub lo: &'a [f64],
    /// Upper box, nz (`inf` allowed).
    pub hi: &'a [f64],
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
    lo: Vec<f64>,
    hi: Vec<f64>,
    l: Vec<f64>,
    d: f64,
    u_lim: f64,
    options: CommandOptions,
    last_r: f64,
    // Workspace.
    z: Vec<f64>,
    zn: Vec<f64>,
    f: Vec<f64>,
    b: Vec<f64>,
    s: Vec<f64>,
    grad: Vec<f64>,
    dir: Vec<f64>,
    free: Vec<usize>,
    active: Vec<usize>,
    m: Vec<f64>,
    /// The last solve's plan, kept before the warm-start shift.
    last_plan: Vec<f64>,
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
        check_len("lo", data.lo, nz)?;
        check_len("hi", data.hi, nz)?;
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
        if data
            .lo
            .iter()
            .zip(data.hi)
            .any(|(l, h)| l.is_nan() || h.is_nan() || l > h)
        {
            return Err(Error::Range("lo/hi", "need lo <= hi, no NaN"));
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
            lo: data.lo.to_vec(),
            hi: data.hi.to_vec(),
            l: data.l.to_vec(),
            d: data.d,
            u_lim: data.u_lim,
            options,
            last_r: options.r0,
            z: alloc::vec![0.0; nz],
            zn: alloc::vec![0.0; nz],
            f: alloc::vec![0.0; nz],
            b: alloc::vec![0.0; rows],
            s: alloc::vec![0.0; rows],
            grad: alloc::vec![0.0; nz],
            dir: alloc::vec![0.0; nz],
            free: alloc::vec![0; nz],
            active: alloc::vec![0; rows],
            m: alloc::vec![0.0; nz * nz],
            last_plan: alloc::vec![0.0; nz],
        };
        // H must be positive definite: the Newton system relies on it.
        gov.m.copy_from_slice(&gov.h);
        for (k, slot) in gov.free.iter_mut().enumerate() {
            *slot = k;
        }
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
        Ok(())
    }

    /// `L x` (x valid, checked by the caller).
    fn lx(&self, x: &[f64]) -> f64 {
        self.l.iter().zip(x).map(|(a, b)| a * b).sum()
    }

    /// Objective at `z` (uses the `s` buffer).
    fn objective(&mut self, use_zn: bool) -> f64 {
        let (nz, z) = (self.nz, if use_zn { &self.zn } else { &self.z });
        let mut quad = 0.0;
        for i in 0..nz {
            let hi = &self.h[i * nz..(i + 1) * nz];
            let hz: f64 = hi.iter().zip(z.iter()).map(|(a, b)| a * b).sum();
            quad += z[i] * (0.5 * hz + self.f[i]);
        }
        let mut pen = 0.0;
        for i in 0..self.rows {
            let ai = &self.a[i * nz..(i + 1) * nz];
            let v = ai.iter().zip(z.iter()).map(|(a, b)| a * b).sum::<f64>() - self.b[i];
            self.s[i] = v;
            if v > 0.0 {
                pen += self.mu[i] * v * v;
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
            self.f[i] = fi.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() + self.fr[i] * r_star;
        }
        for i in 0..rows {
            let bi = &self.bx[i * n..(i + 1) * n];
            self.b[i] = self.b0[i] - bi.iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
                + self.br[i] * r_star;
        }
        for k in 0..nz {
            let v = if self.z[k].is_finite() {
                self.z[k]
            } else {
                0.0
            };
            self.z[k] = v.clamp(self.lo[k], self.hi[k]);
        }
        let mut phi = self.objective(false);
        let mut status = CommandStatus::Budget;
        let mut iterations = 0;
        for it in 1..=self.options.max_iter {
            iterations = it;
            // s holds a z - b for the current z (from the last objective evaluation).
            let mut n_act = 0;
            for i in 0..rows {
                if self.s[i] > 0.0 && self.mu[i] > 0.0 {
                    self.active[n_act] = i;
                    n_act += 1;
                }
            }
            for k in 0..nz {
                let hk = &self.h[k * nz..(k + 1) * nz];
                self.grad[k] = hk
                    .iter()
                    .zip(self.z.iter())
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    + self.f[k];
            }
            for &i in &self.active[..n_act] {
                let w = self.mu[i] * self.s[i];
                let ai = &self.a[i * nz..(i + 1) * nz];
                for (g, a) in self.grad.iter_mut().zip(ai) {
                    *g += w * a;
                }
            }
            // Variables at a bound with the gradient pushing outwards stay there.
            let mut nf = 0;
            for k in 0..nz {
                let eps = 1e-12 * (1.0 + self.z[k].abs());
                let at_lo = self.z[k] <= self.lo[k] + eps && self.grad[k] > 0.0;
                let at_hi = self.z[k] >= self.hi[k] - eps && self.grad[k] < 0.0;
                if !(at_lo || at_hi) {
                    self.free[nf] = k;
                    nf += 1;
                }
            }
            if nf == 0 {
                status = CommandStatus::Converged;
                break;
            }
            // Reduced Newton matrix H_FF + sum mu a_F a_F' (lower triangle, stride nz).
            for p in 0..nf {
                let kp = self.free[p];
                for q in 0..=p {
                    let kq = self.free[q];
                    let mut v = self.h[kp * nz + kq];
                    for &i in &self.active[..n_act] {
                        v += self.mu[i] * self.a[i * nz + kp] * self.a[i * nz + kq];
                    }
                    self.m[p * nz + q] = v;
                }
            }
            if !cholesky(&mut self.m, nf, nz) {
                status = CommandStatus::Stalled;
                break;
            }
            for p in 0..nf {
                self.dir[p] = -self.grad[self.free[p]];
            }
            cholesky_solve(&self.m, nf, nz, &mut self.dir);
            // Scatter the reduced direction into zn as z + dir (at alpha = 1).
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..self.options.line_search {
                self.zn.copy_from_slice(&self.z);
                for p in 0..nf {
                    let k = self.free[p];
                    self.zn[k] = (self.z[k] + alpha * self.dir[p]).clamp(self.lo[k], self.hi[k]);
                }
                let slope: f64 = (0..nz)
                    .map(|k| self.grad[k] * (self.zn[k] - self.z[k]))
                    .sum();
                let pn = self.objective(true);
                if pn.is_finite() && pn <= phi + 1e-4 * slope {
                    phi = pn;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                // Restore s for z (the trials overwrote it) and stop: no decrease at rounding.
                phi = self.objective(false);
                status = CommandStatus::Stalled;
                break;
            }
            let mut step = 0.0f64;
            let mut size = 0.0f64;
            for k in 0..nz {
                step = step.max((self.zn[k] - self.z[k]).abs());
                size = size.max(self.zn[k].abs());
            }
            core::mem::swap(&mut self.z, &mut self.zn);
            if step <= 1e-12 * (1.0 + size) {
                status = CommandStatus::Converged;
                break;
            }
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
        }
    }
}

/// In-place Cholesky `M = G G'` of the leading `k x k` block (lower triangle, row stride
/// `stride`). Returns false if the block is not numerically positive definite.
fn cholesky(m: &mut [f64], k: usize, stride: usize) -> bool {
    for j in 0..k {
        let mut diag = m[j * stride + j];
        for p in 0..j {
            diag -= m[j * stride + p] * m[j * stride + p];
        }
        if diag.is_nan() || diag <= 0.0 || !diag.is_finite() {
            return false;
        }
        let gjj = ComplexField::sqrt(diag);
        m[j * stride + j] = gjj;
        for i in j + 1..k {
            let mut v = m[i * stride + j];
            for p in 0..j {
                v -= m[i * stride + p] * m[j * stride + p];
            }
            m[i * stride + j] = v / gjj;
        }
    }
    true
}

/// Solves `G G' y = v` in place with the factor from [`cholesky`].
fn cholesky_solve(m: &[f64], k: usize, stride: usize, v: &mut [f64]) {
    for i in 0..k {
        let mut s = v[i];
        for p in 0..i {
            s -= m[i * stride + p] * v[p];
        }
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
    let np = plant.a.nrows();
    let nc = ctrl.a.nrows();
    let n = np + nc;
    let steps = w.len();
    if plant.a.ncols() != np || plant.b.len() != np || plant.c.len() != np || plant.bw.len() != np {
        return Err(Error::Range("ap/bp/cp/bw", "inconsistent plant sizes"));
    }
    if ctrl.a.ncols() != nc || ctrl.b.len() != nc || ctrl.c.len() != nc {
        return Err(Error::Range("ac/bc/cc", "inconsistent controller sizes"));
    }
    if gov.n() != n {
        return Err(Error::Shape("governor (states)", n, gov.n()));
    }
    check_len("r_star", r_star, steps)?;
    check_len("xp0", xp0, np)?;
    check_len("xc0", xc0, nc)?;
    check_finite("w", w.iter())?;
    check_finite("r_star", r_star.iter())?;
    check_finite("xp0", xp0.iter())?;
    check_finite("xc0", xc0.iter())?;
    for (len, name) in [
        (out.r.len(), "trace r"),
        (out.u.len(), "trace u"),
        (out.y.len(), "trace y"),
        (out.r_c.len(), "trace r_c"),
        (out.iterations.len(), "trace iterations"),
        (out.status.len(), "trace status"),
    ] {
        if len != steps {
            return Err(Error::Shape(name, steps, len));
        }
    }
    check_len("trace x", out.x, steps * n)?;
    let mut x: Vec<f64> = alloc::vec![0.0; n];
    let mut next: Vec<f64> = alloc::vec![0.0; n];
    x[..np].copy_from_slice(xp0);
    x[np..].copy_from_slice(xc0);
    for k in 0..steps {
        out.x[k * n..(k + 1) * n].copy_from_slice(&x);
        let (xp, xc) = x.split_at(np);
        let y: f64 = (0..np).map(|j| plant.c[j] * xp[j]).sum();
        let dec = gov.step(&x, r_star[k]);
        let e = dec.r - y;
        let u = (0..nc).map(|j| ctrl.c[j] * xc[j]).sum::<f64>() + ctrl.d * e;
        let (next_p, next_c) = next.split_at_mut(np);
        for (i, v) in next_p.iter_mut().enumerate() {
            let row: f64 = (0..np).map(|j| plant.a[(i, j)] * xp[j]).sum();
            *v = row + plant.b[i] * u + plant.bw[i] * w[k];
        }
        for (i, v) in next_c.iter_mut().enumerate() {
            let row: f64 = (0..nc).map(|j| ctrl.a[(i, j)] * xc[j]).sum();
            *v = row + ctrl.b[i] * e;
        }
        core::mem::swap(&mut x, &mut next);
        out.r[k] = dec.r;
        out.u[k] = u;
        out.y[k] = y;
        out.r_c[k] = dec.r_c;
        out.iterations[k] = dec.iterations;
        out.status[k] = dec.status as u8;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One variable u in [-1, 1], cost 1/2 (u - 3)^2, no rows: the answer is the bound.
    #[test]
    fn box_bound_is_the_answer() {
        let data = CommandData {
            h: &[1.0],
            fx: &[0.0],
            fr: &[-3.0],
            a: &[],
            b0: &[],
            bx: &[],
            br: &[],
            mu: &[],
            lo: &[-1.0],
            hi: &[1.0],
            l: &[0.0],
            d: 1.0,
            u_lim: 1.0,
        };
        let mut g = CommandGovernor::new(data, CommandOptions::default()).unwrap();
        let d = g.step(&[0.0], 1.0);
        assert_eq!(d.status, CommandStatus::Converged);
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
            lo: &[-10.0, -10.0],
            hi: &[10.0, 10.0],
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
            lo: &[f64::NEG_INFINITY, -1.0],
            hi: &[f64::INFINITY, 1.0],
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
            lo: &[-1.0],
            hi: &[1.0],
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
        let crossed = CommandData { lo: &[2.0], ..ok };
        assert!(CommandGovernor::new(crossed, Default::default()).is_err());
        let open_box = CommandData {
            lo: &[f64::NEG_INFINITY],
            hi: &[f64::INFINITY],
            ..ok
        };
        assert!(CommandGovernor::new(open_box, Default::default()).is_ok());
        assert!(CommandGovernor::new(ok, Default::default()).is_ok());
    }
}
