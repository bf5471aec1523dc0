//! The per-sample solver: semismooth Newton on the convex, piecewise quadratic objective
//! `1/2 z'Hz + f'z + 1/2 sum_i w_i max(0, a_i'z - b_i)^2` with an exact line search.
//!
//! The Newton matrix is `H + sum w_i a_i a_i'` over the rows active at the iterate, kept by
//! rank-one updates of the rows whose activity or weight changed and factored by a dense
//! Cholesky. The line search finds the root of the piecewise linear, increasing directional
//! derivative by safeguarded Newton steps. Once the active set is the optimal one a full step
//! ends the solve. Work per call: at most `max_iter` iterations of at most `line_search`
//! derivative evaluations each, plus a bracket of at most 60 doublings.

use alloc::vec::Vec;

use super::linalg::{cholesky, cholesky_solve, dot};
use super::CommandStatus;
use crate::error::Error;

/// Rank-one updates of the Newton matrix after which it is recomputed from scratch at the
/// start of the next solve (bounds the rounding the updates accumulate).
const REBUILD_AFTER: usize = 4096;

/// Problem matrices (fixed) and the solver's workspace (sized once).
#[derive(Debug, Clone)]
pub(crate) struct Newton {
    pub(crate) nz: usize,
    pub(crate) rows: usize,
    /// Cost Hessian (nz x nz).
    h: Vec<f64>,
    /// Hinge rows (rows x nz).
    a: Vec<f64>,
    /// Effective hinge weights of this solve (set by the caller).
    pub(crate) w: Vec<f64>,
    /// Cost gradient constant of this solve (set by the caller).
    pub(crate) f: Vec<f64>,
    /// Hinge right-hand side of this solve (set by the caller).
    pub(crate) b: Vec<f64>,
    /// The iterate (warm start on entry, answer on exit).
    pub(crate) z: Vec<f64>,
    /// `a z - b` at the iterate.
    pub(crate) s: Vec<f64>,
    hz: Vec<f64>,
    hdir: Vec<f64>,
    t: Vec<f64>,
    grad: Vec<f64>,
    dir: Vec<f64>,
    active: Vec<usize>,
    m: Vec<f64>,
    /// Newton matrix without the factorization: H plus the active rows' terms.
    mfull: Vec<f64>,
    /// The weight with which each row is currently included in `mfull`.
    contrib: Vec<f64>,
    /// Rank-one updates since `mfull` was last recomputed.
    updates: usize,
}

impl Newton {
    /// Copies the matrices and sizes the workspace; `h` must be positive definite.
    pub(crate) fn new(h: &[f64], a: &[f64], mu: &[f64], nz: usize) -> Result<Self, Error> {
        let rows = mu.len();
        let mut s = Self {
            nz,
            rows,
            h: h.to_vec(),
            a: a.to_vec(),
            w: mu.to_vec(),
            f: alloc::vec![0.0; nz],
            b: alloc::vec![0.0; rows],
            z: alloc::vec![0.0; nz],
            s: alloc::vec![0.0; rows],
            hz: alloc::vec![0.0; nz],
            hdir: alloc::vec![0.0; nz],
            t: alloc::vec![0.0; rows],
            grad: alloc::vec![0.0; nz],
            dir: alloc::vec![0.0; nz],
            active: alloc::vec![0; rows],
            m: h.to_vec(),
            mfull: h.to_vec(),
            contrib: alloc::vec![0.0; rows],
            updates: 0,
        };
        // H must be positive definite: the Newton system relies on it.
        if !cholesky(&mut s.m, nz, nz) {
            return Err(Error::Range("h", "must be positive definite"));
        }
        Ok(s)
    }

    /// Forgets the iterate (zero) and the Newton matrix's updates.
    pub(crate) fn reset(&mut self) {
        self.z.iter_mut().for_each(|v| *v = 0.0);
        self.rebuild_newton_matrix();
    }

    /// The cost Hessian (nz x nz, row-major).
    pub(crate) fn hessian(&self) -> &[f64] {
        &self.h
    }

    /// The hinge rows (rows x nz, row-major).
    pub(crate) fn rows_matrix(&self) -> &[f64] {
        &self.a
    }

    /// Objective at `z` recomputed from scratch; fills `s` with `a z - b`.
    pub(crate) fn evaluate(&mut self) -> f64 {
        self.objective()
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

    /// Minimizes from the current iterate (`f`, `b`, `w` set by the caller); returns the
    /// objective, the iterations used and how the solve ended. `s` is `a z - b` on return.
    pub(crate) fn solve(&mut self, max_iter: u32, line_search: u32) -> (f64, u32, CommandStatus) {
        let (nz, rows) = (self.nz, self.rows);
        if !self.z.iter().all(|v| v.is_finite()) {
            self.z.iter_mut().for_each(|v| *v = 0.0);
        }
        if self.updates > REBUILD_AFTER {
            self.rebuild_newton_matrix();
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
        for it in 1..=max_iter {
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
            let alpha = self.line_search(line_search);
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
        (phi, iterations, status)
    }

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
    fn line_search(&mut self, line_search_evals: u32) -> f64 {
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
        for _ in 0..line_search_evals {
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
}
