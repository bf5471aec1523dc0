//! Plan certification: the guarantee for every future sample.
//!
//! A plan is a per-sample controller output sequence `u_0 .. u_{N-1}` over the horizon, then
//! the terminal mode: one constant reference `r_c` held for ever by the unchanged loop. It is
//! *certified* at the state `x` when, simulated on the model from `x` (`r_j = (u_j - L x_j)/D`,
//! `x_{j+1} = A x_j + B r_j`), every constrained output `z_j = cz x_j + dz r_j + ez r*` stays
//! in `[lo, hi]` for `j < N`, and `(x_N, r_c)` lies in the terminal set (the maximal output
//! admissible set of the constant-reference mode, rows `h x + g r_c <= m + e r*`), which is
//! positively invariant under that mode with every output in its limits. A certified plan keeps
//! every limit at every future sample if it is followed; and the *shifted* plan
//! `u_1 .. u_{N-1}, L x_N + D r_c` with the same `r_c` is certified at the next state (the
//! model's `x_1`) by construction. So the governor applies the solver's candidate when it is
//! certified, otherwise the shifted previous plan when that still is (the state is the
//! predicted one), and only when neither is (a disturbance moved the state) its best effort for
//! the current sample, saying so.
//!
//! The check simulates the plan and tests every row: O(N (n^2 + p n) + rows_T n) flops, no
//! allocation. Rows are tested with a rounding tolerance of `tol` times the row's scale.

use alloc::vec::Vec;

use super::data::check_len;
use super::linalg::{copy_common, dot};
use crate::error::{check_finite, Error};

/// The data of the certification check (row-major), built offline by
/// `refgov.command.design_command_governor`.
#[derive(Debug, Clone, Copy)]
pub struct CheckData<'a> {
    /// Closed-loop state matrix A (n x n).
    pub a: &'a [f64],
    /// Closed-loop reference column B (n).
    pub b: &'a [f64],
    /// Constrained outputs: state coefficients (p x n).
    pub cz: &'a [f64],
    /// Constrained outputs: reference coefficients (p).
    pub dz: &'a [f64],
    /// Constrained outputs: original-reference coefficients (p).
    pub ez: &'a [f64],
    /// Lower limits (p).
    pub lo: &'a [f64],
    /// Upper limits (p).
    pub hi: &'a [f64],
    /// For each horizon sample (N), the decision variable holding its controller output.
    pub block_of: &'a [u32],
    /// Terminal rows `th x + tg r_c <= tm + te r*`: state part (rows_T x n).
    pub th: &'a [f64],
    /// Terminal rows: reference part (rows_T).
    pub tg: &'a [f64],
    /// Terminal rows: right-hand side (rows_T).
    pub tm: &'a [f64],
    /// Terminal rows: original-reference part of the right-hand side (rows_T).
    pub te: &'a [f64],
    /// Rounding tolerance of the horizon rows, relative to each row's scale (e.g. 1e-10).
    pub tol: f64,
    /// Tolerance of the terminal rows, relative to `tm` (e.g. 1e-8): the terminal set is
    /// invariant to its LP tolerance only, so the design computes it for limits tightened by
    /// more than this (`refgov.command.terminal_set`).
    pub terminal_tol: f64,
}

/// The certification data, owned, with the workspace of one check.
#[derive(Debug, Clone)]
pub(crate) struct Certifier {
    n: usize,
    p: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    cz: Vec<f64>,
    dz: Vec<f64>,
    ez: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Per-row slack allowed for rounding (tol times the row's scale).
    slack: Vec<f64>,
    block_of: Vec<u32>,
    th: Vec<f64>,
    tg: Vec<f64>,
    tm: Vec<f64>,
    te: Vec<f64>,
    tslack: Vec<f64>,
    /// This sample's rows in `u_0`: `z = cx x + ku u_0 + ez r*` (`cx = cz - ku L`, `ku = dz / D`,
    /// formed once so that the controller output row is exactly `u_0`).
    cx: Vec<f64>,
    ku: Vec<f64>,
    xj: Vec<f64>,
    xn: Vec<f64>,
}

/// A certified plan's terminal data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Certified {
    /// The terminal constant reference.
    pub(crate) r_c: f64,
    /// The terminal mode's first output `L x_N + D r_c` (the shifted plan's last entry).
    pub(crate) u_next: f64,
}

impl Certifier {
    /// Validates the data against the loop size `n`, the output row `(l, d)` and `nz`
    /// decision variables.
    pub(crate) fn new(
        c: &CheckData<'_>,
        n: usize,
        nz: usize,
        l: &[f64],
        d: f64,
    ) -> Result<Self, Error> {
        let p = c.dz.len();
        let nt = c.tg.len();
        check_len("check a", c.a, n * n)?;
        check_len("check b", c.b, n)?;
        check_len("check cz", c.cz, p * n)?;
        check_len("check ez", c.ez, p)?;
        check_len("check lo", c.lo, p)?;
        check_len("check hi", c.hi, p)?;
        check_len("check th", c.th, nt * n)?;
        check_len("check tm", c.tm, nt)?;
        check_len("check te", c.te, nt)?;
        if c.block_of.is_empty() {
            return Err(Error::Range("check block_of", "needs at least one sample"));
        }
        if c.block_of.iter().any(|&k| k as usize >= nz) {
            return Err(Error::Range(
                "check block_of",
                "index beyond the decision variables",
            ));
        }
        for (name, v) in [
            ("check a", c.a),
            ("check b", c.b),
            ("check cz", c.cz),
            ("check dz", c.dz),
            ("check ez", c.ez),
            ("check lo", c.lo),
            ("check hi", c.hi),
            ("check th", c.th),
            ("check tg", c.tg),
            ("check tm", c.tm),
            ("check te", c.te),
        ] {
            check_finite(name, v.iter())?;
        }
        if c.lo.iter().zip(c.hi).any(|(l, h)| l > h) {
            return Err(Error::Range("check lo/hi", "lo must not exceed hi"));
        }
        if !(c.tol.is_finite() && (0.0..1e-3).contains(&c.tol)) {
            return Err(Error::Range("check tol", "must be in [0, 1e-3)"));
        }
        if !(c.terminal_tol.is_finite() && (0.0..1e-3).contains(&c.terminal_tol)) {
            return Err(Error::Range("check terminal_tol", "must be in [0, 1e-3)"));
        }
        let slack =
            c.lo.iter()
                .zip(c.hi)
                .map(|(l, h)| c.tol * l.abs().max(h.abs()).max(f64::MIN_POSITIVE))
                .collect();
        let tslack =
            c.tm.iter()
                .map(|m| c.terminal_tol * m.abs().max(f64::MIN_POSITIVE))
                .collect();
        let ku: Vec<f64> = c.dz.iter().map(|v| v / d).collect();
        let mut cx = c.cz.to_vec();
        for i in 0..p {
            for q in 0..n {
                cx[i * n + q] -= ku[i] * l[q];
            }
        }
        Ok(Self {
            n,
            p,
            cx,
            ku,
            a: c.a.to_vec(),
            b: c.b.to_vec(),
            cz: c.cz.to_vec(),
            dz: c.dz.to_vec(),
            ez: c.ez.to_vec(),
            lo: c.lo.to_vec(),
            hi: c.hi.to_vec(),
            slack,
            block_of: c.block_of.to_vec(),
            th: c.th.to_vec(),
            tg: c.tg.to_vec(),
            tm: c.tm.to_vec(),
            te: c.te.to_vec(),
            tslack,
            xj: alloc::vec![0.0; n],
            xn: alloc::vec![0.0; n],
        })
    }

    /// Whether the outputs at state `x` with reference `r` keep their limits (rounding slack).
    /// Rows are walked by `chunks_exact` and zips (lengths `p x n` and `p` by construction), so
    /// the step has no bounds check to panic on (docs/capi.md "Panics").
    fn outputs_ok(&self, x: &[f64], r: f64, r_star: f64) -> bool {
        let rows = self
            .cz
            .chunks_exact(self.n.max(1))
            .zip(self.dz.iter().zip(&self.ez))
            .zip(self.hi.iter().zip(&self.lo).zip(&self.slack));
        for ((row, (dz, ez)), ((hi, lo), slack)) in rows.take(self.p) {
            let z = dot(row, x) + dz * r + ez * r_star;
            // Written so that NaN fails.
            if !(z <= hi + slack && z >= lo - slack) {
                return false;
            }
        }
        true
    }

    /// Checks the plan `u(j)` (j < N) from `x`; the terminal reference is `r_c` if given
    /// (a shifted plan keeps its own), otherwise the admissible one nearest to `r_star`.
    /// `l`, `d`: `u = l x + d r`.
    #[inline(never)]
    pub(crate) fn check(
        &mut self,
        x: &[f64],
        r_star: f64,
        l: &[f64],
        d: f64,
        u: impl Fn(usize) -> f64,
        r_c: Option<f64>,
    ) -> Option<Certified> {
        // Slices are walked by `chunks_exact` and zips (their lengths are fixed by `new`), so
        // the check has no bounds check to panic on (docs/capi.md "Panics").
        let n = self.n.max(1);
        copy_common(&mut self.xj, x);
        for j in 0..self.block_of.len() {
            let r = (u(j) - dot(l, &self.xj)) / d;
            if !r.is_finite() || !self.outputs_ok(&self.xj, r, r_star) {
                return None;
            }
            for ((xn, row), b) in self.xn.iter_mut().zip(self.a.chunks_exact(n)).zip(&self.b) {
                *xn = dot(row, &self.xj) + b * r;
            }
            core::mem::swap(&mut self.xj, &mut self.xn);
        }
        // Terminal set: the interval of constant references admitted at x_N.
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let terminal = self
            .tg
            .iter()
            .zip(self.th.chunks_exact(n))
            .zip(self.tm.iter().zip(&self.te).zip(&self.tslack));
        for ((&g, row), ((tm, te), &s)) in terminal {
            let rhs = tm + te * r_star - dot(row, &self.xj);
            if g > 0.0 {
                hi = hi.min((rhs + s) / g);
            } else if g < 0.0 {
                lo = lo.max((rhs + s) / g);
            } else if rhs + s < 0.0 || (rhs + s).is_nan() {
                return None;
            }
        }
        let r_c = match r_c {
            Some(rc) => rc,
            None => {
                if lo > hi || lo.is_nan() || hi.is_nan() {
                    return None;
                }
                // `clamp`'s own arithmetic, without its panic on unordered bounds (excluded
                // above).
                if r_star < lo {
                    lo
                } else if r_star > hi {
                    hi
                } else {
                    r_star
                }
            }
        };
        if !(r_c >= lo && r_c <= hi && r_c.is_finite()) {
            return None;
        }
        let u_next = dot(l, &self.xj) + d * r_c;
        u_next.is_finite().then_some(Certified { r_c, u_next })
    }

    /// The interval of controller outputs `u_0` that keep this sample's rows with a reference
    /// in them (`dz != 0`), and whether the rows without one (`dz = 0`, e.g. stroke, velocity)
    /// hold at `x`. The interval may be empty (lo > hi).
    pub(crate) fn current_interval(&self, x: &[f64], r_star: f64) -> (f64, f64, bool) {
        let (mut lo, mut hi, mut ok) = (f64::NEG_INFINITY, f64::INFINITY, true);
        let rows = self
            .cx
            .chunks_exact(self.n.max(1))
            .zip(self.ku.iter().zip(&self.ez))
            .zip(self.lo.iter().zip(&self.hi).zip(&self.slack));
        for ((row, (&k, ez)), ((lo_i, hi_i), slack)) in rows.take(self.p) {
            let base = dot(row, x) + ez * r_star;
            if k == 0.0 {
                ok &= base <= hi_i + slack && base >= lo_i - slack;
                continue;
            }
            let (a, b) = ((lo_i - base) / k, (hi_i - base) / k);
            let (a, b) = if k > 0.0 { (a, b) } else { (b, a) };
            lo = lo.max(a);
            hi = hi.min(b);
        }
        (lo, hi, ok)
    }

    /// `u_0` limits of the first output rows named by `u_rows` only (the controller output
    /// limit), for the case where all of this sample's rows cannot be kept together.
    pub(crate) fn u_interval(&self, x: &[f64], r_star: f64) -> (f64, f64) {
        // Row 0 is the controller output limit by construction (design puts "u" first); no
        // rows: no limit (as a zero coefficient).
        let (Some(&k), Some(ez), Some(lo), Some(hi), Some(row)) = (
            self.ku.first(),
            self.ez.first(),
            self.lo.first(),
            self.hi.first(),
            self.cx.get(..self.n),
        ) else {
            return (f64::NEG_INFINITY, f64::INFINITY);
        };
        if k == 0.0 {
            return (f64::NEG_INFINITY, f64::INFINITY);
        }
        let base = dot(row, x) + ez * r_star;
        let (a, b) = ((lo - base) / k, (hi - base) / k);
        if k > 0.0 {
            (a, b)
        } else {
            (b, a)
        }
    }
}
