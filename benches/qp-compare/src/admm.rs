//! A fixed-cost solver for the per-sample problem: ADMM with the linear system factored once
//! (issue 11, docs/beyond.md "A fixed-cost solver: ADMM with one factor").
//!
//! The problem (`CommandProblem`)
//!
//! ```text
//! minimize   1/2 z'Hz + f'z + 1/2 sum_i w_i max(0, a_i'z - b_i)^2,   lo <= z <= hi
//! ```
//!
//! has `H` and the rows `a_i` fixed by the design; only `f`, `b`, `w`, `lo`, `hi` change per
//! sample. Rows that are exact negations of each other (the band's and the rate limit's
//! pairs) are one two-sided row `y_k = a_k'z` with an upper hinge (`y <= bh`, weight `wh`) and
//! a lower one (`y >= bl`, weight `wl`). Split `y = A z` and `v = z` (the box):
//!
//! ```text
//! z  <- P^-1 (sigma z - f + A'(R y - lambda) + (Rb v - mu)),  P = H + sigma I + A'RA + Rb
//! y  <- prox of each row's two hinges at  t = alpha A z + (1 - alpha) y + lambda / rho
//!       (closed form: y = t - kh max(0, t - bh) + kl max(0, bl - t), k = w / (w + rho))
//! lambda <- rho (t - y);   v, mu: the same with the box projection
//! ```
//!
//! `P` depends only on the design and the penalty parameters `rho` (per row) and `rho_b`
//! (per bounded variable), chosen offline ([`RhoRule`]), so it is inverted once at setup: an
//! iteration is one pass over the rows for `A'q`, one dense `nz x nz` product, one pass for
//! `A z` and the scalar prox per row and per variable. Its cost is the same at every sample
//! and every iteration, so the work of `K` iterations is `K` times one iteration's plus the
//! per-sample setup (reading `b`, `w`, the bounds and the warm start): a bound that does not
//! depend on the data. Nothing is allocated per sample.
//!
//! Warm start: `z` from the problem's warm start (the shifted previous plan), `y = A z`, the
//! row duals `lambda` the hinges' gradient there (`wh max(0, y - bh) - wl max(0, bl - y)`,
//! exact at the optimum since the hinges are smooth; the first iteration is then a
//! preconditioned gradient step from the warm start), the box duals kept from the last sample.
//! Hard rows (`w = inf`) are the limit `k = 1` (a projection); their duals are kept from the
//! last sample.

use refgov_core::command::CommandProblem;

use crate::qp::Pattern;
use crate::solvers::{Outcome, QpSolver};

/// How the penalty parameters are chosen offline from the design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RhoRule {
    /// `rho_k = c * p_k`, `p_k = 1 / (a_k' M^-1 a_k)` the curvature of the cost along the
    /// row, with `M = H + sum_j rho_j a_j a_j' + Rb` (the x-step's own matrix, a fixed point
    /// made in `passes` rounds from `M = H`); `rho_b,j = cb * (M_jj)`. Each `rho_k` is capped
    /// at `wmax_k` (the row's largest weight).
    Curvature {
        /// Row factor.
        c: f64,
        /// Box factor.
        cb: f64,
        /// Fixed-point rounds (0: `M = H + Rb`).
        passes: u32,
    },
    /// `rho_k = c * wmax_k` (the row's largest weight), `rho_b,j = cb * H_jj`.
    Weight {
        /// Row factor.
        c: f64,
        /// Box factor.
        cb: f64,
    },
    /// `rho_k = c * sqrt(p_k * wmax_k)` (the 1-D optimum for an active row), `p_k` from
    /// `M = H + Rb`; `rho_b,j = cb * H_jj`.
    Geometric {
        /// Row factor.
        c: f64,
        /// Box factor.
        cb: f64,
    },
}

/// The solver's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmmSettings {
    /// Iterations per sample (the fixed budget); with `tol` the most.
    pub iters: u32,
    /// Stop when the primal and dual residuals are below this (relative; None: always
    /// `iters`).
    pub tol: Option<f64>,
    /// Over-relaxation (1.6 as OSQP).
    pub alpha: f64,
    /// Proximal term on `z` (relative to the mean of `H`'s diagonal).
    pub sigma: f64,
    /// The penalty parameters.
    pub rho: RhoRule,
    /// Keep the row duals from the last sample instead of the hinge gradient at the warm
    /// start.
    pub keep_duals: bool,
}

impl Default for AdmmSettings {
    fn default() -> Self {
        Self {
            iters: 25,
            tol: None,
            alpha: 1.6,
            sigma: 0.0,
            rho: RhoRule::Curvature {
                c: 0.2,
                cb: 0.01,
                passes: 2,
            },
            keep_duals: true,
        }
    }
}

/// The two-sided rows of a design: for each, the problem row of its upper side (`a'z <= b`)
/// and of its lower side (the row `-a'z <= b'`, so `a'z >= -b'`), when it has one.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TwoSided {
    /// Rows x nz, row-major: the upper side's row (or the negated lower side's).
    pub a: Vec<f64>,
    /// Problem row of the upper side.
    pub upper: Vec<Option<usize>>,
    /// Problem row of the lower side.
    pub lower: Vec<Option<usize>>,
}

impl TwoSided {
    /// Pairs the rows `keep` of `p` that are exact negations of each other.
    pub fn of(p: &CommandProblem<'_>, keep: &[usize]) -> Self {
        let nz = p.nz;
        let row = |i: usize| &p.a[i * nz..(i + 1) * nz];
        let mut used = vec![false; keep.len()];
        let mut s = Self::default();
        for (k, &i) in keep.iter().enumerate() {
            if used[k] {
                continue;
            }
            used[k] = true;
            let partner = (k + 1..keep.len())
                .find(|&l| !used[l] && row(keep[l]).iter().zip(row(i)).all(|(x, y)| *x == -*y));
            if let Some(l) = partner {
                used[l] = true;
            }
            s.a.extend_from_slice(row(i));
            s.upper.push(Some(i));
            s.lower.push(partner.map(|l| keep[l]));
        }
        s
    }

    /// Two-sided rows.
    pub fn len(&self) -> usize {
        self.upper.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.upper.is_empty()
    }
}

/// In-place Cholesky `M = L L'` of the row-major `n x n` symmetric `m` (lower triangle
/// written, upper left as is); false if not positive definite.
fn cholesky(m: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            d -= m[j * n + k] * m[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        m[j * n + j] = d;
        for i in j + 1..n {
            let mut s = m[i * n + j];
            for k in 0..j {
                s -= m[i * n + k] * m[j * n + k];
            }
            m[i * n + j] = s / d;
        }
    }
    true
}

/// `M^-1` (row-major, symmetric) of the symmetric positive definite `m`; None if it is not.
pub fn spd_inverse(m: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = m.to_vec();
    if !cholesky(&mut l, n) {
        return None;
    }
    let mut inv = vec![0.0; n * n];
    let mut col = vec![0.0; n];
    for c in 0..n {
        // L L' x = e_c.
        for i in 0..n {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in 0..i {
                s -= l[i * n + k] * col[k];
            }
            col[i] = s / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = col[i];
            for k in i + 1..n {
                s -= l[k * n + i] * col[k];
            }
            col[i] = s / l[i * n + i];
        }
        for i in 0..n {
            inv[i * n + c] = col[i];
        }
    }
    Some(inv)
}

/// `out += v0 c0 + v1 c1 + v2 c2 + v3 c3`, four entries at a time as fixed-size lanes (no
/// bounds check in the loop: packed multiply-adds, two lanes on baseline x86-64, four with
/// AVX2). The core's kernel of the same name (`command::linalg`, crate-private) copied, so that
/// the experiment's iteration costs what a core variant built on it would.
#[inline(always)]
fn quad_mul_add(out: &mut [f64], c: [&[f64]; 4], v: [f64; 4]) {
    let n = c.iter().fold(out.len(), |n, ci| n.min(ci.len()));
    let (out, c0, c1, c2, c3) = (
        &mut out[..n],
        &c[0][..n],
        &c[1][..n],
        &c[2][..n],
        &c[3][..n],
    );
    let mut oc = out.chunks_exact_mut(4);
    let (mut a0, mut a1, mut a2, mut a3) = (
        c0.chunks_exact(4),
        c1.chunks_exact(4),
        c2.chunks_exact(4),
        c3.chunks_exact(4),
    );
    for (o, ((x0, x1), (x2, x3))) in
        (&mut oc).zip((&mut a0).zip(&mut a1).zip((&mut a2).zip(&mut a3)))
    {
        let (Ok(o), Ok(x0), Ok(x1), Ok(x2), Ok(x3)) = (
            <&mut [f64; 4]>::try_from(o),
            <&[f64; 4]>::try_from(x0),
            <&[f64; 4]>::try_from(x1),
            <&[f64; 4]>::try_from(x2),
            <&[f64; 4]>::try_from(x3),
        ) else {
            continue;
        };
        for l in 0..4 {
            o[l] += (v[0] * x0[l] + v[1] * x1[l]) + (v[2] * x2[l] + v[3] * x3[l]);
        }
    }
    let tails = a0
        .remainder()
        .iter()
        .zip(a1.remainder())
        .zip(a2.remainder().iter().zip(a3.remainder()));
    for (o, ((x0, x1), (x2, x3))) in oc.into_remainder().iter_mut().zip(tails) {
        *o += (v[0] * x0 + v[1] * x1) + (v[2] * x2 + v[3] * x3);
    }
}

/// `out = sum_j x_j M[j, :]` (`M'x`) for the row-major `m` with `out.len()` columns: four
/// rows of `m` per pass over `out`.
#[inline(never)]
fn rows_combination(out: &mut [f64], m: &[f64], x: &[f64]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    let n = out.len();
    if n == 0 {
        return;
    }
    let quads = m.chunks_exact(4 * n);
    let rest = quads.remainder();
    let xq = x.chunks_exact(4);
    let xr = xq.remainder();
    for (block, xk) in quads.zip(xq) {
        let (c0, c1, c2, c3) = (
            &block[..n],
            &block[n..2 * n],
            &block[2 * n..3 * n],
            &block[3 * n..4 * n],
        );
        quad_mul_add(out, [c0, c1, c2, c3], [xk[0], xk[1], xk[2], xk[3]]);
    }
    for (row, &xk) in rest.chunks_exact(n).zip(xr) {
        for (o, a) in out.iter_mut().zip(row) {
            *o += xk * a;
        }
    }
}

/// `M += sum_k rho_k a_k a_k'` for the row-major `rows` (nz columns).
fn add_rows(mm: &mut [f64], nz: usize, rows: &[f64], rho: &[f64]) {
    for (a, r) in rows.chunks_exact(nz).zip(rho) {
        for (mrow, ai) in mm.chunks_exact_mut(nz).zip(a) {
            for (mij, aj) in mrow.iter_mut().zip(a) {
                *mij += r * ai * aj;
            }
        }
    }
}

/// `a' M a` for the row-major symmetric `m`.
fn quad(m: &[f64], a: &[f64]) -> f64 {
    let n = a.len();
    (0..n)
        .map(|i| a[i] * (0..n).map(|j| m[i * n + j] * a[j]).sum::<f64>())
        .sum()
}

/// The penalty parameters of `rule` for the two-sided rows `rows` (largest weights `wmax`)
/// and the bounded variables `boxed` of the design with Hessian `h`: `(rho, rho_b)` (rho_b is
/// nz long, 0 for a variable without bounds).
pub fn penalties(
    rule: RhoRule,
    h: &[f64],
    nz: usize,
    rows: &TwoSided,
    wmax: &[f64],
    boxed: &[bool],
) -> (Vec<f64>, Vec<f64>) {
    let m = rows.len();
    let row = |k: usize| &rows.a[k * nz..(k + 1) * nz];
    let hdiag = |j: usize| h[j * nz + j];
    let with = |rho: &[f64], rb: &[f64]| {
        let mut mm = h.to_vec();
        add_rows(&mut mm, nz, &rows.a, rho);
        for j in 0..nz {
            mm[j * nz + j] += rb[j];
        }
        mm
    };
    let cap = |k: usize, r: f64| r.min(wmax[k]).max(1e-12 * wmax[k].max(1.0));
    match rule {
        RhoRule::Weight { c, cb } => {
            let rho = (0..m).map(|k| cap(k, c * wmax[k])).collect();
            let rb = (0..nz)
                .map(|j| if boxed[j] { cb * hdiag(j) } else { 0.0 })
                .collect();
            (rho, rb)
        }
        RhoRule::Geometric { c, cb } => {
            let rb: Vec<f64> = (0..nz)
                .map(|j| if boxed[j] { cb * hdiag(j) } else { 0.0 })
                .collect();
            let mm = with(&vec![0.0; m], &rb);
            let inv = spd_inverse(&mm, nz).unwrap_or_else(|| vec![0.0; nz * nz]);
            let rho = (0..m)
                .map(|k| {
                    let q = quad(&inv, row(k));
                    let p = if q > 0.0 { 1.0 / q } else { f64::INFINITY };
                    cap(k, c * (p * wmax[k]).sqrt())
                })
                .collect();
            (rho, rb)
        }
        RhoRule::Curvature { c, cb, passes } => {
            let mut rb: Vec<f64> = (0..nz)
                .map(|j| if boxed[j] { cb * hdiag(j) } else { 0.0 })
                .collect();
            let mut rho = vec![0.0; m];
            let mut mm = with(&rho, &rb);
            for _ in 0..=passes {
                let inv = spd_inverse(&mm, nz).unwrap_or_else(|| vec![0.0; nz * nz]);
                for (k, r) in rho.iter_mut().enumerate() {
                    let q = quad(&inv, row(k));
                    let p = if q > 0.0 { 1.0 / q } else { f64::INFINITY };
                    *r = cap(k, c * p);
                }
                let base = with(&rho, &vec![0.0; nz]);
                for j in 0..nz {
                    rb[j] = if boxed[j] { cb * base[j * nz + j] } else { 0.0 };
                }
                mm = with(&rho, &rb);
            }
            (rho, rb)
        }
    }
}

/// One two-sided row's data for the sample's row pass.
#[derive(Debug, Clone, Copy, Default)]
struct Side {
    bh: f64,
    bl: f64,
    kh: f64,
    kl: f64,
    rho: f64,
    inv_rho: f64,
}

/// ADMM with one factor, behind [`QpSolver`].
pub struct Admm {
    name: String,
    settings: AdmmSettings,
    /// Largest weight each problem row can get (the design's, per problem row).
    wmax_rows: Vec<f64>,
    state: Option<State>,
    rebuilds: u32,
}

/// Everything fixed for a pattern, and the iterate carried from sample to sample.
struct State {
    pattern: Pattern,
    nz: usize,
    rows: TwoSided,
    /// Per two-sided row.
    rho: Vec<f64>,
    inv_rho: Vec<f64>,
    /// Per variable (0: no bound; the box rows are the variables with `rho_b > 0`).
    rho_b: Vec<f64>,
    inv_rho_b: Vec<f64>,
    boxed: Vec<usize>,
    /// `P^-1`, row-major (symmetric: row j is column j).
    pinv: Vec<f64>,
    /// `A` by columns (nz x m, row-major): `A z` as nz vectorizable passes.
    at: Vec<f64>,
    sigma: f64,
    // Per sample: each row's sides.
    bh: Vec<f64>,
    bl: Vec<f64>,
    kh: Vec<f64>,
    kl: Vec<f64>,
    wh: Vec<f64>,
    wl: Vec<f64>,
    inverted: Vec<bool>,
    any_inverted: bool,
    sides: Vec<Side>,
    // Iterate.
    z: Vec<f64>,
    y: Vec<f64>,
    lam: Vec<f64>,
    v: Vec<f64>,
    mu: Vec<f64>,
    // Scratch.
    q: Vec<f64>,
    rhs: Vec<f64>,
    ax: Vec<f64>,
    znew: Vec<f64>,
    grad: Vec<f64>,
    aq: Vec<f64>,
}

impl Admm {
    /// `wmax_rows`: per problem row, the largest weight it can get in the design (the rho
    /// rule's weight class).
    pub fn new(name: &str, settings: AdmmSettings, wmax_rows: Vec<f64>) -> Self {
        Self {
            name: name.into(),
            settings,
            wmax_rows,
            state: None,
            rebuilds: 0,
        }
    }

    /// The penalties of the current setup (per two-sided row, per variable).
    pub fn penalties(&self) -> Option<(&[f64], &[f64])> {
        self.state.as_ref().map(|s| (&s.rho[..], &s.rho_b[..]))
    }

    /// Two-sided rows of the current setup.
    pub fn two_sided_rows(&self) -> usize {
        self.state.as_ref().map_or(0, |s| s.rows.len())
    }

    fn build(&mut self, p: &CommandProblem<'_>) -> bool {
        let pattern = Pattern::of(p);
        let nz = p.nz;
        let keep: Vec<usize> = {
            let mut k: Vec<usize> = pattern.hard.iter().chain(&pattern.soft).copied().collect();
            k.sort_unstable();
            k
        };
        let rows = TwoSided::of(p, &keep);
        let m = rows.len();
        let wmax: Vec<f64> = (0..m)
            .map(|k| {
                let w = |i: Option<usize>| {
                    i.map_or(0.0, |i| {
                        let d = self.wmax_rows.get(i).copied().unwrap_or(0.0);
                        d.max(p.w[i])
                    })
                };
                let v = w(rows.upper[k]).max(w(rows.lower[k]));
                if v.is_finite() {
                    v
                } else {
                    f64::MAX
                }
            })
            .collect();
        let boxed_flag: Vec<bool> = (0..nz)
            .map(|j| p.lo[j].is_finite() || p.hi[j].is_finite())
            .collect();
        let (rho, rho_b) = penalties(self.settings.rho, p.h, nz, &rows, &wmax, &boxed_flag);
        let hmean = (0..nz).map(|j| p.h[j * nz + j]).sum::<f64>() / nz.max(1) as f64;
        let sigma = self.settings.sigma * hmean;
        let mut pm = p.h.to_vec();
        add_rows(&mut pm, nz, &rows.a, &rho);
        for j in 0..nz {
            pm[j * nz + j] += rho_b[j] + sigma;
        }
        let Some(pinv) = spd_inverse(&pm, nz) else {
            self.state = None;
            return false;
        };
        if self.state.is_some() {
            self.rebuilds += 1;
        }
        let boxed: Vec<usize> = (0..nz).filter(|&j| boxed_flag[j]).collect();
        let inv = |v: &[f64]| {
            v.iter()
                .map(|r| if *r > 0.0 { 1.0 / r } else { 0.0 })
                .collect::<Vec<_>>()
        };
        let mut at = vec![0.0; nz * m];
        for k in 0..m {
            for j in 0..nz {
                at[j * m + k] = rows.a[k * nz + j];
            }
        }
        self.state = Some(State {
            at,
            pattern,
            nz,
            inv_rho: inv(&rho),
            inv_rho_b: inv(&rho_b),
            rho,
            rho_b,
            boxed,
            pinv,
            sigma,
            bh: vec![0.0; m],
            bl: vec![0.0; m],
            kh: vec![0.0; m],
            kl: vec![0.0; m],
            wh: vec![0.0; m],
            wl: vec![0.0; m],
            inverted: vec![false; m],
            any_inverted: false,
            sides: vec![Side::default(); m],
            z: vec![0.0; nz],
            y: vec![0.0; m],
            lam: vec![0.0; m],
            v: vec![0.0; nz],
            mu: vec![0.0; nz],
            q: vec![0.0; m],
            rhs: vec![0.0; nz],
            ax: vec![0.0; m],
            znew: vec![0.0; nz],
            grad: vec![0.0; nz],
            aq: vec![0.0; nz],
            rows,
        });
        true
    }
}

/// The prox of a two-sided row's hinges at `t` (penalty `rho`): the `y` with
/// `rho (y - t) + wh max(0, y - bh) - wl max(0, bl - y) = 0`. `k = w / (w + rho)` (1 for a
/// hard side). With `bl <= bh` (a band or a rate pair) at most one side is active.
#[inline(always)]
fn prox(t: f64, bh: f64, bl: f64, kh: f64, kl: f64) -> f64 {
    t - kh * (t - bh).max(0.0) + kl * (bl - t).max(0.0)
}

/// The exact prox of a two-sided row with finite `bh`, `bl` in any order (used for an
/// inverted pair, `bl > bh`, where both sides can act at once): `rho (y - t) + wh max(0, y -
/// bh) - wl max(0, bl - y)` is increasing and linear between the breakpoints, so the root is
/// the one region's linear solution that lands in that region.
fn prox_general(t: f64, rho: f64, bh: f64, bl: f64, wh: f64, wl: f64) -> f64 {
    let solve = |up: bool, lo: bool| {
        let (wu, wd) = (if up { wh } else { 0.0 }, if lo { wl } else { 0.0 });
        match (wu.is_infinite(), wd.is_infinite()) {
            (true, true) => 0.5 * (bh + bl),
            (true, false) => bh,
            (false, true) => bl,
            (false, false) => (rho * t + wu * bh + wd * bl) / (rho + wu + wd),
        }
    };
    let (c1, c2) = (bh.min(bl), bh.max(bl));
    // Below c1, above c2, between (each side's activity is fixed inside a region).
    let below = solve(c1 > bh, c1 <= bl);
    if below < c1 {
        return below;
    }
    let above = solve(c2 >= bh, c2 < bl);
    if above > c2 {
        return above;
    }
    let mid = 0.5 * (c1 + c2);
    solve(mid > bh, mid < bl).max(c1).min(c2)
}

impl State {
    /// This sample's sides of each row (right-hand sides, weights, prox factors).
    fn read(&mut self, p: &CommandProblem<'_>) {
        for k in 0..self.rows.len() {
            let (bh, wh) = match self.rows.upper[k] {
                Some(i) => (p.b[i], p.w[i]),
                None => (f64::INFINITY, 0.0),
            };
            let (bl, wl) = match self.rows.lower[k] {
                Some(i) => (-p.b[i], p.w[i]),
                None => (f64::NEG_INFINITY, 0.0),
            };
            let rho = self.rho[k];
            let kf = |w: f64| if w.is_infinite() { 1.0 } else { w / (w + rho) };
            self.bh[k] = bh;
            self.bl[k] = bl;
            self.wh[k] = wh;
            self.wl[k] = wl;
            self.kh[k] = kf(wh);
            self.kl[k] = kf(wl);
            self.inverted[k] = bl > bh;
            self.sides[k] = Side {
                bh,
                bl,
                kh: self.kh[k],
                kl: self.kl[k],
                rho,
                inv_rho: self.inv_rho[k],
            };
        }
        self.any_inverted = self.inverted.iter().any(|v| *v);
    }

    /// `out = A z`, as `sum_j z_j A[:, j]` (axpy passes over the rows, which vectorize).
    fn rows_times(&self, z: &[f64], out: &mut [f64]) {
        rows_combination(out, &self.at, z);
    }

    /// The hinges' gradient at `y` (the row duals that go with it).
    fn gradient_duals(&mut self) {
        for k in 0..self.rows.len() {
            let y = self.y[k];
            let up = if self.wh[k].is_finite() {
                self.wh[k] * (y - self.bh[k]).max(0.0)
            } else {
                self.lam[k].max(0.0)
            };
            let lo = if self.wl[k].is_finite() {
                self.wl[k] * (self.bl[k] - y).max(0.0)
            } else {
                (-self.lam[k]).max(0.0)
            };
            self.lam[k] = up - lo;
        }
    }

    /// One iteration; returns (primal, dual) residuals when `residuals`.
    fn iterate(&mut self, p: &CommandProblem<'_>, alpha: f64, residuals: bool) -> (f64, f64) {
        let nz = self.nz;
        // rhs = sigma z - f + A'q + (Rb v - mu), q = R y - lambda (kept by the row pass).
        for j in 0..nz {
            self.rhs[j] = self.sigma * self.z[j] - p.f[j];
        }
        for &j in &self.boxed {
            self.rhs[j] += self.rho_b[j] * self.v[j] - self.mu[j];
        }
        let mut aq = core::mem::take(&mut self.aq);
        rows_combination(&mut aq, &self.rows.a, &self.q);
        for (r, v) in self.rhs.iter_mut().zip(&aq) {
            *r += v;
        }
        self.aq = aq;
        // P^-1 rhs = sum_j rhs_j P^-1[j, :] (P^-1 symmetric).
        rows_combination(&mut self.znew, &self.pinv, &self.rhs);
        let znew = core::mem::take(&mut self.znew);
        let mut ax = core::mem::take(&mut self.ax);
        self.rows_times(&znew, &mut ax);
        let mut r_prim: f64 = 0.0;
        if !(self.any_inverted || residuals) {
            // The fixed path: one pass over the rows, no branch but the prox's max.
            for ((((&a, y), lam), q), sd) in ax
                .iter()
                .zip(self.y.iter_mut())
                .zip(self.lam.iter_mut())
                .zip(self.q.iter_mut())
                .zip(&self.sides)
            {
                let t = alpha * a + (1.0 - alpha) * *y + *lam * sd.inv_rho;
                let yn = prox(t, sd.bh, sd.bl, sd.kh, sd.kl);
                *y = yn;
                *lam = sd.rho * (t - yn);
                *q = sd.rho * yn - *lam;
            }
        }
        for (k, &axk) in ax.iter().enumerate() {
            if !(self.any_inverted || residuals) {
                break;
            }
            if residuals {
                r_prim = r_prim.max((axk - self.y[k]).abs());
            }
            let yh = alpha * axk + (1.0 - alpha) * self.y[k];
            let t = yh + self.lam[k] * self.inv_rho[k];
            let y = if self.inverted[k] {
                prox_general(
                    t,
                    self.rho[k],
                    self.bh[k],
                    self.bl[k],
                    self.wh[k],
                    self.wl[k],
                )
            } else {
                prox(t, self.bh[k], self.bl[k], self.kh[k], self.kl[k])
            };
            self.y[k] = y;
            self.lam[k] = self.rho[k] * (t - y);
            self.q[k] = self.rho[k] * y - self.lam[k];
        }
        for &j in &self.boxed {
            if residuals {
                r_prim = r_prim.max((znew[j] - self.v[j]).abs());
            }
            let vh = alpha * znew[j] + (1.0 - alpha) * self.v[j];
            let t = vh + self.mu[j] * self.inv_rho_b[j];
            let v = t.max(p.lo[j]).min(p.hi[j]);
            self.v[j] = v;
            self.mu[j] = self.rho_b[j] * (t - v);
        }
        let mut r_dual: f64 = 0.0;
        if residuals {
            // Stationarity of the x-step's point: H z + f + A' lambda + mu.
            let mut g = core::mem::take(&mut self.grad);
            for ((gi, hrow), fi) in g.iter_mut().zip(p.h.chunks_exact(nz)).zip(p.f) {
                *gi = hrow.iter().zip(&znew).map(|(x, y)| x * y).sum::<f64>() + fi;
            }
            for (l, a) in self.lam.iter().zip(self.rows.a.chunks_exact(nz)) {
                for (gi, x) in g.iter_mut().zip(a) {
                    *gi += l * x;
                }
            }
            for &j in &self.boxed {
                g[j] += self.mu[j];
            }
            r_dual = g.iter().fold(0.0, |m, v| m.max(v.abs()));
            self.grad = g;
        }
        self.z.copy_from_slice(&znew);
        self.znew = znew;
        self.ax = ax;
        (r_prim, r_dual)
    }
}

impl QpSolver for Admm {
    fn name(&self) -> &str {
        &self.name
    }

    fn solve(&mut self, p: &CommandProblem<'_>, z: &mut [f64]) -> Outcome {
        let same = matches!(&self.state, Some(s) if s.pattern == Pattern::of(p));
        if !same && !self.build(p) {
            z.copy_from_slice(p.warm);
            return Outcome {
                iterations: 0,
                solved: false,
            };
        }
        let settings = self.settings;
        let s = self.state.as_mut().expect("built");
        s.read(p);
        s.z.copy_from_slice(p.warm);
        let mut y = core::mem::take(&mut s.y);
        s.rows_times(p.warm, &mut y);
        s.y = y;
        if !settings.keep_duals {
            s.gradient_duals();
        }
        for k in 0..s.rows.len() {
            s.q[k] = s.rho[k] * s.y[k] - s.lam[k];
        }
        for &j in &s.boxed {
            s.v[j] = p.warm[j].max(p.lo[j]).min(p.hi[j]);
        }
        let mut iterations = 0;
        let mut solved = settings.tol.is_none();
        for _ in 0..settings.iters {
            let (rp, rd) = s.iterate(p, settings.alpha, settings.tol.is_some());
            iterations += 1;
            if let Some(tol) = settings.tol {
                let scale_p = s.y.iter().chain(&s.z).fold(1.0f64, |m, v| m.max(v.abs()));
                let scale_d = p.f.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                if rp <= tol * scale_p && rd <= tol * scale_d {
                    solved = true;
                    break;
                }
            }
        }
        for (((zj, sz), lo), hi) in z.iter_mut().zip(&s.z).zip(p.lo).zip(p.hi) {
            *zj = sz.max(*lo).min(*hi);
        }
        if !z.iter().all(|v| v.is_finite()) {
            z.copy_from_slice(p.warm);
            return Outcome {
                iterations,
                solved: false,
            };
        }
        Outcome { iterations, solved }
    }

    fn prepare(&mut self, p: &CommandProblem<'_>) -> bool {
        matches!(&self.state, Some(s) if s.pattern == Pattern::of(p)) || self.build(p)
    }

    fn rebuilds(&self) -> u32 {
        self.rebuilds
    }
}

#[cfg(test)]
mod tests {
    use super::{prox, prox_general};

    /// `rho (y - t) + wh max(0, y - bh) - wl max(0, bl - y)`: zero at the prox.
    fn residual(y: f64, t: f64, rho: f64, bh: f64, bl: f64, wh: f64, wl: f64) -> f64 {
        rho * (y - t) + wh * (y - bh).max(0.0) - wl * (bl - y).max(0.0)
    }

    #[test]
    fn prox_solves_the_row_problem() {
        let rho = 3.0;
        for &(bh, bl, wh, wl) in &[
            (1.0, -1.0, 10.0, 1e6),
            (0.5, 0.2, 0.0, 4.0),
            (2.0, -1e300, 1e3, 0.0),
        ] {
            let (kh, kl) = (wh / (wh + rho), wl / (wl + rho));
            for i in -40..=40 {
                let t = 0.1 * f64::from(i);
                let y = prox(t, bh, bl, kh, kl);
                let r = residual(y, t, rho, bh, bl, wh, wl);
                assert!(
                    r.abs() <= 1e-9 * (1.0 + wh + wl),
                    "t {t}: y {y}, residual {r}"
                );
                let g = prox_general(t, rho, bh, bl, wh, wl);
                assert!(
                    (g - y).abs() <= 1e-12 * (1.0 + y.abs()),
                    "t {t}: {g} vs {y}"
                );
            }
        }
        // An inverted pair (bl > bh): both sides act between them.
        let (bh, bl, wh, wl) = (-0.5, 0.5, 2.0, 5.0);
        for i in -40..=40 {
            let t = 0.1 * f64::from(i);
            let y = prox_general(t, rho, bh, bl, wh, wl);
            let r = residual(y, t, rho, bh, bl, wh, wl);
            assert!(r.abs() <= 1e-12, "t {t}: y {y}, residual {r}");
        }
        // A hard side is the projection.
        assert_eq!(prox(5.0, 1.0, -1.0, 1.0, 0.0), 1.0);
        assert_eq!(prox_general(5.0, rho, 1.0, -1.0, f64::INFINITY, 0.0), 1.0);
    }
}
