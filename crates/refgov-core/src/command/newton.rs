//! The per-sample solver: semismooth Newton on the convex, piecewise quadratic objective
//! `1/2 z'Hz + f'z + 1/2 sum_i w_i max(0, a_i'z - b_i)^2` with a bounded line search, and a
//! fixed, data-independent bound on its work.
//!
//! The Newton matrix is `H + sum w_i a_i a_i'` over the rows active at the iterate, kept by
//! rank-one updates of every row whose activity or weight changed, factored by a dense
//! Cholesky only when it changed. The line search minimizes the convex piecewise quadratic along the direction: at
//! most [`MAX_GROW`] doublings beyond the full step and `line_search` safeguarded Newton steps
//! on its piecewise linear derivative, keeping the best point seen (the objective never
//! increases). Once the active set is the optimal one a full step ends the solve.
//!
//! Every loop's trip count is fixed by the dimensions and the settings (no data-dependent
//! bracket or step count), so the work per call is bounded by `max_iter` times the cost of one
//! iteration plus two objective passes. The bounds solver's iteration (the real-time one,
//! [`Newton::solve_bounds`]) is capped where the data would set the count: one gradient pass
//! over the active rows, at most `rows` rank-one updates (`nz^2 / 2` each), one factorization
//! and at most [`FIX_ROUNDS`] - 1 shrinks of it, one product with the rows, at most
//! [`MAX_PIECES`] path pieces (one classification pass over the rows and two line evaluations
//! each), [`MAX_CROSSINGS`] breakpoint crossings and [`PATH_EVALS`] further evaluations, every
//! evaluation over at most [`MAX_SWITCHING`] rows; `scripts/command_design_sweep.py`
//! (`work_bound`) states the bound in instructions (docs/beyond.md, "The capped iteration and
//! its bound"). The products run over the transposed rows, four columns per pass
//! (vectorizable).

use alloc::vec::Vec;

use super::linalg::{
    axpy, cholesky, cholesky_backward, cholesky_delete, cholesky_forward, cholesky_rows,
    cholesky_solve, cols_mul_add, cols_mul_add_moving, copy_common, dot, nonzero_range, pack_lower,
    unpack_lower,
};
use super::{CommandStatus, NO_WORK_BUDGET};
use crate::error::Error;

/// Rank-one updates of the Newton matrix after which it is recomputed from scratch at the
/// start of the next solve (bounds the rounding the updates accumulate).
const REBUILD_AFTER: usize = 4096;

/// Doublings of the step beyond the full Newton step the line search may try.
pub(crate) const MAX_GROW: u32 = 2;

/// The largest step the line search evaluates, `2^MAX_GROW`.
const ALPHA_MAX: f64 = (1u32 << MAX_GROW) as f64;

/// The bounds solver's fixed-set rounds per iteration: reduced factorizations and solves
/// (the first with the variables whose gradient points out of their bound fixed, then with
/// those the direction would move out of theirs). The first round factors from scratch, the
/// later ones only shrink that factor ([`Newton::factor_reduced`]: deletions or a refactor
/// from the first newly fixed variable on), so the rounds' worst case is one factorization
/// and `FIX_ROUNDS - 1` shrinks (docs/beyond.md, "The fixed-set rounds on one factor"). A variable the direction still moves out
/// of its bound after the last round stays there (its direction zeroed, as the projected path
/// would stop it at once). Was `nz + 1`, then 8 (as `nz + 1` at 10 iterations); 5 settles as 8
/// did at the real-time budget of 5 iterations, 4 lost 7 % and 2-3 up to 16 % on the 150 N case
/// (docs/beyond.md, "The capped iteration and its bound").
pub(crate) const FIX_ROUNDS: usize = 5;

/// The bounds solver's path pieces of positive length per search: the search stops at the
/// last piece's end, a point no worse than any before it, and the next iteration goes on from
/// there (without calling that converged). Breakpoints at the path's start (within
/// [`BREAK_SNAP`]) are crossed at once and take no piece: a cap of 6 that counted those
/// slivers stopped the rate case's first sample after the impulse at 35x the optimum
/// (benches/qp-compare's check); counting only real pieces, it reaches the optimum there. Was 6,
/// then 4; with the lean design and the carried fixed set 3 settles as 4 did at 5 iterations
/// (worst of the 11 cases 1.0306 against 1.0303) and takes a piece and a crossing off the worst
/// step's searches, 2 lost 10 % on the stroke case (docs/beyond.md, "The path search's pieces
/// after the carried fixed set").
pub(crate) const MAX_PIECES: usize = 3;

/// Breakpoints of the projected path closer to its start than this (a fraction of the Newton
/// step: a variable a rounding away from its bound, where a piece minimum landed just short of
/// a breakpoint) are crossed at alpha = 0, with no piece of their own.
const BREAK_SNAP: f64 = 1e-12;

/// The bounds solver's safeguarded Newton steps per path search (shared by its pieces; at
/// most `line_search`): each is one evaluation over the switching rows. 16 settled as the
/// 30 of `CommandOptions::default()` did at 10 iterations (8 lost 12 % on the rate-limited case
/// there); at the real-time budget of 5 iterations 8 settles as 16 does, 6 loses 6.7 %
/// (docs/beyond.md, "The capped iteration and its bound").
pub(crate) const PATH_EVALS: u32 = 8;

/// Switching rows per line evaluation of the bounds solver's path search (a row with its kink
/// inside the piece). The first [`MAX_SWITCHING`] of a piece are kept exact; a further one stays
/// in its state at the piece's start, and the piece then ends at the first kink of such a row:
/// exact up to there, and a new piece (counted against [`MAX_PIECES`]) goes on from that point.
/// 48 settles as no cap did at 5 iterations (docs/beyond.md, "The capped iteration and its
/// bound"); 24 and 32 lost 6.7 % on the 150 N case.
pub(crate) const MAX_SWITCHING: usize = 48;

/// Breakpoint crossings per path search (each an update of `A dir` and `H dir` by one column):
/// one fewer than the pieces, so that a crossing is only ever paid for a piece; at the cap the
/// search stops at the breakpoint (cut: a point no worse than before).
pub(crate) const MAX_CROSSINGS: usize = MAX_PIECES - 1;

/// The kinds of work the bounds solver charges against its per-step work budget
/// ([`Newton::work_charged`]'s entries): the iteration's own passes over the variables and
/// its control flow, `gradient`, `sync_newton_matrix` (and a rebuild), the fixed-set rounds'
/// factorizations (`factor_reduced`), their solves (`solve_reduced`) and the path search
/// (`path_search`: its products, pieces, evaluations and crossings).
pub(crate) const WORK_KINDS: usize = 6;
const W_ITER: usize = 0;
const W_GRADIENT: usize = 1;
const W_SYNC: usize = 2;
const W_FACTOR: usize = 3;
const W_SOLVE: usize = 4;
const W_PATH: usize = 5;

/// The work charges, in instructions (callgrind `Ir` of this crate's release build; each an
/// upper bound of its kernel's count at every size a design can have, checked by callgrind per
/// call and per replayed step: docs/beyond.md, "The work budget (issue 11, ninth pass)").
/// Each is paid before its kernel runs, as a function of the kernel's dimensions only.
mod charge {
    /// `u32` from a count (saturating: a charge never wraps).
    fn sat(v: usize) -> u32 {
        u32::try_from(v).unwrap_or(u32::MAX)
    }

    /// One iteration's own passes over the `nz` variables (the fixed flags and the carry, the
    /// direction's zeroing and the next carry, the decrement, the move's size) and its control
    /// flow.
    pub(super) fn iteration(nz: usize) -> u32 {
        sat(400 + 40 * nz)
    }

    /// One fixed-set round's own pass over the variables (the newly fixed ones) and its
    /// control flow.
    pub(super) fn round(nz: usize) -> u32 {
        sat(90 + 18 * nz)
    }

    /// The carried set's check: a pass over the `nz` variables and, per checked one (`n` of
    /// them), its multiplier over the `k` free ones.
    pub(super) fn multipliers(n: usize, k: usize, nz: usize) -> u32 {
        sat(150 + 20 * nz + n * (40 + 24 * k))
    }

    /// `gradient`: a copy of nz entries, a test per row and one axpy of `nz` per active row;
    /// with 9 to 16 variables (`blocked`, the accumulators in registers over rows padded to
    /// 16) the update per active row is 40 whatever nz (30 by callgrind at nz 13, tests
    /// `gradient_all_active` / `gradient_none_active`: 1,546 + 30 per active row at 160 rows).
    pub(super) fn gradient(rows: usize, active: usize, nz: usize, blocked: bool) -> u32 {
        let per_row = if blocked { 40 } else { 30 + 4 * nz };
        sat(400 + 10 * rows + active * per_row)
    }

    /// `sync_newton_matrix`'s scan over the rows (the updates are charged one by one).
    pub(super) fn sync_scan(rows: usize) -> u32 {
        sat(100 + 20 * rows)
    }

    /// One rank-one update of the packed Newton matrix over `entries` entries.
    pub(super) fn update(entries: usize) -> u32 {
        sat(120 + 4 * entries)
    }

    /// `rebuild_newton_matrix`: the packed triangle copied, the rows' weights zeroed. Both
    /// are `memcpy` / `memset`, whose `rep movsb` / `rep stosb` callgrind counts once per
    /// byte: 8 per entry (2 per entry before, 1.36x over on the stroke design's 402 rows).
    pub(super) fn rebuild(tri: usize, rows: usize) -> u32 {
        sat(100 + 10 * tri + 10 * rows)
    }

    /// `factor_reduced`'s comparison of the fixed sets and the shrink's scan of the free list.
    pub(super) fn factor_scan(nz: usize) -> u32 {
        sat(180 + 20 * nz)
    }

    /// A factorization of rows whose estimate is `est` (`refactor_cost`: the gathers and the
    /// Cholesky rows) with a margin of a fifth for its fit (a third before the eleventh pass:
    /// callgrind / charge at most 0.75 per step on every replay, the default and the limit
    /// designs), and the free list's compaction over `len`.
    pub(super) fn refactor(est: usize, len: usize) -> u32 {
        sat(250 + 12 * len + est + est / 5)
    }

    /// `m` deletions from a factor of `k` whose estimates add up to `est` (`delete_cost`)
    /// with a margin of a fifth for their fit (as [`refactor`]), and each one's shift of the
    /// free list.
    pub(super) fn deletions(est: usize, m: usize, k: usize) -> u32 {
        sat(150 + est + est / 5 + m * (100 + 6 * k))
    }

    /// One reduced solve (`solve_reduced`) at `k` free variables of `nz`: forward and backward
    /// substitution, the direction zeroed and scattered.
    pub(super) fn solve(k: usize, nz: usize) -> u32 {
        sat(150 + 12 * nz + 40 * k + 10 * k * k)
    }

    /// `path_search`'s start: the breakpoints, `H dir`, `A dir` over the primary rows (the
    /// product zeroed first: a `memset`, which callgrind counts per byte, 8 per row) and the
    /// `runs` mirrored runs (each a loop or a `memcpy` call of its own: about 40 a run on the
    /// limit designs, whose 160 runs are of one row each), the breakpoints' insertion sort
    /// (worst order), the final projection.
    pub(super) fn path(rows: usize, prim: usize, nz: usize, runs: usize) -> u32 {
        sat(400 + 40 * nz + 8 * nz * nz + 2 * prim * nz + 8 * prim + 8 * rows + 50 * runs)
    }

    /// One path piece: the classification pass over the rows (`line_fixed`, its worst case),
    /// the move along the piece and the piece's control flow.
    pub(super) fn piece(rows: usize, nz: usize) -> u32 {
        sat(300 + 48 * rows + 8 * nz)
    }

    /// What [`piece`] charged and a classification did not spend, returned to the budget
    /// once the pass has run (so that the charge stays an upper bound of the piece's work and
    /// the budget buys the work done; by callgrind, 100 calls at 160 rows each):
    /// per block of four rows passed over with its one test, the four rows' worst case (45
    /// each, `line_fixed`'s worst case of 100 + 45 per row, test `line_fixed_worst_case`) less
    /// the test's (at most 30; 27, `line_fixed_skipped_case`), and per row classified that
    /// neither switched nor passed the cap 18 (such a row costs at most 27 with its block's
    /// test; 25, `line_fixed_active_case`).
    pub(super) fn piece_refund(skipped_blocks: usize, plain_rows: usize) -> u32 {
        sat(150 * skipped_blocks + 18 * plain_rows)
    }

    /// One line evaluation over `n` switching rows (`line_point`) and its step's control flow.
    pub(super) fn eval(n: usize) -> u32 {
        sat(160 + 18 * n)
    }

    /// One breakpoint crossing: `A dir` and `H dir` updated by one column.
    pub(super) fn crossing(rows: usize, nz: usize) -> u32 {
        sat(100 + 3 * rows + 3 * nz)
    }
}

/// Problem matrices (fixed) and the solver's workspace (sized once).
#[derive(Debug, Clone)]
pub(crate) struct Newton {
    pub(crate) nz: usize,
    pub(crate) rows: usize,
    /// Cost Hessian (nz x nz).
    h: Vec<f64>,
    /// Hinge rows (rows x nz).
    a: Vec<f64>,
    /// The rows transposed (nz x rows): the products `A v` as `nz` axpys over the rows
    /// (contiguous, vectorizable), where row-wise dot products of length nz are not.
    at: Vec<f64>,
    /// The rows that are not the exact negation of an earlier row (the band's two sides,
    /// `y <= r* + tol` and `-y <= -(r* - tol)`, are such pairs), transposed like `at`
    /// (nz x `n_prim`): `A dir` is computed over these only and the mirrored rows take the
    /// negated value (exact), about half the work on the band designs.
    at_prim: Vec<f64>,
    n_prim: usize,
    /// Runs of rows taken from consecutive entries of the product over `at_prim`:
    /// `(first row, first entry, length, negated)` (the band designs: three runs).
    mirror_runs: Vec<(usize, usize, usize, bool)>,
    /// `A_prim dir` (n_prim entries).
    t_prim: Vec<f64>,
    /// The rows zero-padded to `a_stride` (a multiple of [`GRAD_LANES`]) entries each
    /// ([`Newton::gradient`]).
    a_pad: Vec<f64>,
    a_stride: usize,
    /// Per primary row, the first and last index of a nonzero entry (the rank-one updates'
    /// extent).
    extent: Vec<(usize, usize)>,
    /// Per primary row, its rank-one update: the packed triangle's entries `lo..lo + len`
    /// that the extent can touch, where they start in `outer`, and the update's charge
    /// (`charge::update(len)`), computed once (`sync_newton_matrix`'s loop then only looks
    /// them up).
    update_of: Vec<(usize, usize, usize, u32)>,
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
    m: Vec<f64>,
    /// Newton matrix without the factorization: H plus the included rows' terms, its lower
    /// triangle packed row by row (row p: `p + 1` entries at `p (p + 1) / 2`).
    mfull: Vec<f64>,
    /// `H`'s lower triangle packed the same way.
    hpacked: Vec<f64>,
    /// Where row p of a packed triangle starts, `p (p + 1) / 2` (nz entries).
    tri_start: Vec<usize>,
    /// Per primary row (`at_prim`'s; a mirrored row has the same `a_i a_i'`, bit for bit),
    /// `a_i a_i'`'s lower triangle packed the same way (n_prim x nz (nz + 1) / 2): a rank-one
    /// update of `mfull` is one contiguous axpy (vectorized), where the same update computed
    /// from `a_i` walks `nz` short rows.
    outer: Vec<f64>,
    /// Per row, its primary's entry (in `outer`).
    prim_of: Vec<usize>,
    /// The weight with which each row is currently included in `mfull`.
    contrib: Vec<f64>,
    /// Rank-one updates since `mfull` was last recomputed.
    updates: usize,
    /// Whether `m` holds the factor of the current `mfull` (no update since).
    factored: bool,
    /// The line search's switching rows by columns (compacted; [`SW_COLS`] blocks of `rows`
    /// entries: `s`, `t`, `w`, `w t`, `w t t`; [`SwitchRows`]).
    sw: Vec<f64>,
    /// The line search evaluation's scratch (3 rows entries).
    terms: Vec<f64>,
    /// Simple bounds of the variables (`CommandSolver::Bounds`; +-inf where none).
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Variables held at their bound in this iteration's Newton system.
    fixed: Vec<bool>,
    /// The fixed set the factor in `m` was made with.
    factored_fixed: Vec<bool>,
    /// Variables at a bound that the last iteration held there for its direction (fixed by
    /// its rounds, not by the gradient): the next iteration fixes them from its first round
    /// on while they stay at that bound, their gradient does not point out of it and their
    /// multiplier had the sign that keeps them ([`Newton::bounds_iterations`]).
    carry: Vec<bool>,
    /// `dir` on the factor's free list, gathered (`next_carry`'s multipliers).
    dfree: Vec<f64>,
    /// The projected path's breakpoints: variable and step at which it reaches its bound.
    breaks: Vec<(usize, f64)>,
    /// The free variables of the reduced factor (first `n_free`), and its right-hand side.
    free: Vec<usize>,
    n_free: usize,
    rhs: Vec<f64>,
    /// The forward substitution `G y = -grad_F` of the last reduced solve, and how many of its
    /// leading entries still hold for the factor in `m` and this iteration's gradient (the
    /// rows a shrunk factor kept: [`cholesky_forward`]).
    fwd: Vec<f64>,
    fwd_rows: usize,
    /// The work budget left in this solve (instructions; [`Newton::solve_bounds`]).
    work_left: u32,
    /// Whether a charge could not be paid in this solve (it then ends budget-stopped).
    out_of_work: bool,
    /// The active rows at the last sync (`s > 0`, `w > 0`), by which the gradient is charged.
    active_rows: usize,
    /// The work charged in the last bounds solve, by kind ([`WORK_KINDS`]).
    work_charged: [u32; WORK_KINDS],
}

/// The derivative of `phi(z + alpha dir)`, its slope and the change of the objective.
#[derive(Debug, Clone, Copy)]
struct LinePoint {
    alpha: f64,
    d1: f64,
    d2: f64,
    /// `phi(z + alpha dir) - phi(z)`.
    dphi: f64,
}

impl LinePoint {
    /// No evaluation (a workspace too short, which construction rules out): NaN, which the
    /// searches treat as no descent.
    #[cfg(target_feature = "avx2")]
    fn nan(alpha: f64) -> Self {
        Self {
            alpha,
            d1: f64::NAN,
            d2: f64::NAN,
            dphi: f64::NAN,
        }
    }
}

impl Newton {
    /// Copies the matrices and sizes the workspace; `h` must be positive definite.
    pub(crate) fn new(h: &[f64], a: &[f64], mu: &[f64], nz: usize) -> Result<Self, Error> {
        let rows = mu.len();
        let tri = nz * (nz + 1) / 2;
        let (mirror, prim) = mirrored_rows(a, nz);
        let n_prim = prim.len();
        let mut outer = alloc::vec![0.0; n_prim * tri];
        for (&i, o) in prim.iter().zip(outer.chunks_exact_mut(tri.max(1))) {
            let row = a.get(i * nz..(i + 1) * nz).unwrap_or(&[]);
            pack_lower(o, nz, |p, q| {
                row.get(p).copied().unwrap_or(0.0) * row.get(q).copied().unwrap_or(0.0)
            });
        }
        let mut hpacked = alloc::vec![0.0; tri];
        pack_lower(&mut hpacked, nz, |p, q| {
            h.get(p * nz + q).copied().unwrap_or(0.0)
        });
        let mut at = alloc::vec![0.0; a.len()];
        for (i, row) in a.chunks_exact(nz.max(1)).enumerate() {
            for (k, &v) in row.iter().enumerate() {
                if let Some(e) = at.get_mut(k * rows + i) {
                    *e = v;
                }
            }
        }
        let mut at_prim = alloc::vec![0.0; n_prim * nz];
        for (p, &i) in prim.iter().enumerate() {
            for k in 0..nz {
                if let (Some(e), Some(&v)) = (at_prim.get_mut(k * n_prim + p), a.get(i * nz + k)) {
                    *e = v;
                }
            }
        }
        // The gradient's padded row length (`gradient_blocked`): whole lanes.
        let a_stride = nz.div_ceil(GRAD_LANES).max(1) * GRAD_LANES;
        let mut s = Self {
            nz,
            rows,
            h: h.to_vec(),
            a: a.to_vec(),
            at,
            at_prim,
            n_prim,
            mirror_runs: runs_of(&mirror),
            t_prim: alloc::vec![0.0; n_prim],
            a_pad: {
                let mut p = alloc::vec![0.0; rows * a_stride];
                for (dst, src) in p.chunks_exact_mut(a_stride).zip(a.chunks_exact(nz.max(1))) {
                    copy_common(dst, src);
                }
                p
            },
            a_stride,
            extent: prim
                .iter()
                .map(|&i| nonzero_range(a.get(i * nz..(i + 1) * nz).unwrap_or(&[])))
                .collect(),
            update_of: Vec::new(),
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
            m: h.to_vec(),
            mfull: hpacked.clone(),
            hpacked,
            tri_start: (0..nz).map(|p| p * (p + 1) / 2).collect(),
            outer,
            prim_of: mirror.iter().map(|m| m.0).collect(),
            contrib: alloc::vec![0.0; rows],
            updates: 0,
            factored: false,
            sw: alloc::vec![0.0; SW_COLS * rows],
            terms: alloc::vec![0.0; 3 * rows],
            lo: alloc::vec![f64::NEG_INFINITY; nz],
            hi: alloc::vec![f64::INFINITY; nz],
            fixed: alloc::vec![false; nz],
            factored_fixed: alloc::vec![false; nz],
            carry: alloc::vec![false; nz],
            dfree: alloc::vec![0.0; nz],
            breaks: alloc::vec![(0, 0.0); nz],
            free: alloc::vec![0; nz],
            n_free: 0,
            rhs: alloc::vec![0.0; nz],
            fwd: alloc::vec![0.0; nz],
            fwd_rows: 0,
            work_left: NO_WORK_BUDGET,
            out_of_work: false,
            active_rows: 0,
            work_charged: [0; WORK_KINDS],
        };
        s.update_of = s
            .extent
            .iter()
            .enumerate()
            .map(|(k, &(first, last))| {
                // Only the rows `first..=last` of the triangle can be nonzero.
                let (lo, hi) = if first <= last {
                    (first * (first + 1) / 2, (last + 1) * (last + 2) / 2)
                } else {
                    (0, 0)
                };
                (lo, hi - lo, k * tri + lo, charge::update(hi - lo))
            })
            .collect();
        // H must be positive definite: the Newton system relies on it.
        if !cholesky(&mut s.m, nz) {
            return Err(Error::Range("h", "must be positive definite"));
        }
        Ok(s)
    }

    /// The cost Hessian (nz x nz, row-major).
    pub(crate) fn hessian(&self) -> &[f64] {
        &self.h
    }

    /// The hinge rows (rows x nz, row-major).
    pub(crate) fn rows_matrix(&self) -> &[f64] {
        &self.a
    }

    /// Forgets the iterate (zero) and the Newton matrix's updates.
    pub(crate) fn reset(&mut self) {
        self.z.iter_mut().for_each(|v| *v = 0.0);
        self.carry.iter_mut().for_each(|c| *c = false);
        self.rebuild_newton_matrix();
    }

    /// Objective at `z` recomputed from scratch; fills `s` with `a z - b` and `hz` with
    /// `H z + f`.
    #[inline(never)]
    pub(crate) fn evaluate(&mut self) -> f64 {
        sym_mul(&self.h, self.nz, &self.z, &mut self.hz);
        let mut quad = 0.0;
        for ((hz, zi), fi) in self.hz.iter_mut().zip(&self.z).zip(&self.f) {
            quad += zi * (0.5 * *hz + fi);
            *hz += fi;
        }
        for (si, bi) in self.s.iter_mut().zip(&self.b) {
            *si = -bi;
        }
        cols_mul_add(&self.at, self.rows, &self.z, &mut self.s);
        let mut pen = 0.0;
        for (si, wi) in self.s.iter().zip(&self.w) {
            if *si > 0.0 {
                pen += wi * si * si;
            }
        }
        quad + 0.5 * pen
    }

    /// [`Newton::evaluate`] at the warm start, or at zero (within the bounds) when the warm
    /// start's objective is not finite: a warm start left by a huge earlier input (valid, up to
    /// the input limit) would otherwise make a healthy sample's objective overflow and the step
    /// call it invalid (found by fuzzing, docs/fuzz.md).
    fn evaluate_from_warm_start(&mut self) -> f64 {
        let phi = self.evaluate();
        if phi.is_finite() {
            return phi;
        }
        for ((zi, lo), hi) in self.z.iter_mut().zip(&self.lo).zip(&self.hi) {
            *zi = 0.0f64.max(*lo).min(*hi);
        }
        self.evaluate()
    }

    /// Minimizes from the current iterate (`f`, `b`, `w` set by the caller); returns the
    /// objective, the iterations used and how the solve ended. `s` is `a z - b` on return.
    pub(crate) fn solve(&mut self, max_iter: u32, line_search: u32) -> (f64, u32, CommandStatus) {
        let nz = self.nz.max(1);
        if !self.z.iter().all(|v| v.is_finite()) {
            self.z.iter_mut().for_each(|v| *v = 0.0);
        }
        if self.updates > REBUILD_AFTER {
            self.rebuild_newton_matrix();
        }
        // hz = H z + f (the smooth part of the gradient) and s = a z - b, kept up to date
        // along the steps so an iteration needs only the products with the direction.
        let mut phi = self.evaluate_from_warm_start();
        // The penalty solver has no work budget (its bound is the iteration count's).
        self.work_left = NO_WORK_BUDGET;
        self.work_charged = [0; WORK_KINDS];
        let mut status = CommandStatus::Budget;
        let mut iterations = 0;
        let mut retried = false;
        for it in 1..=max_iter {
            iterations = it;
            self.gradient();
            self.sync_newton_matrix();
            if !self.factored {
                unpack_lower(&mut self.m, nz, &self.mfull);
                self.factored = cholesky(&mut self.m, nz);
            }
            if !self.factored {
                if self.updates > 0 && !retried {
                    retried = true;
                    self.rebuild_newton_matrix();
                    continue;
                }
                status = CommandStatus::Stalled;
                break;
            }
            for (d, g) in self.dir.iter_mut().zip(&self.grad) {
                *d = -g;
            }
            cholesky_solve(&self.m, nz, &mut self.dir);
            // Newton decrement: at (rounding level of) zero the iterate is the minimizer (the
            // matrix is in step with the active set: every changed row was updated).
            let decrement = -dot(&self.grad, &self.dir);
            if decrement <= 1e-13 * phi.abs().max(1.0) {
                status = CommandStatus::Converged;
                break;
            }
            let Some(step) = self.line_search(line_search) else {
                if self.updates > 0 && !retried {
                    // The rank-one updates may have rounded the direction off descent:
                    // recompute the Newton matrix and try again (once per solve).
                    retried = true;
                    self.rebuild_newton_matrix();
                    continue;
                }
                status = CommandStatus::Stalled;
                break;
            };
            let alpha = step.alpha;
            let mut moved = 0.0f64;
            let mut size = 0.0f64;
            for ((zk, hzk), (dk, hdk)) in self
                .z
                .iter_mut()
                .zip(self.hz.iter_mut())
                .zip(self.dir.iter().zip(&self.hdir))
            {
                let dz = alpha * dk;
                *zk += dz;
                *hzk += alpha * hdk;
                moved = moved.max(dz.abs());
                size = size.max(zk.abs());
            }
            for (si, ti) in self.s.iter_mut().zip(&self.t) {
                *si += alpha * ti;
            }
            let new_phi = phi + step.dphi;
            if !new_phi.is_finite() {
                status = CommandStatus::Stalled;
                break;
            }
            phi = new_phi;
            if moved <= 1e-12 * (1.0 + size) {
                status = CommandStatus::Converged;
                break;
            }
        }
        (phi, iterations, status)
    }

    /// Sets the variables' simple bounds (`CommandSolver::Bounds`; `lo <= hi`, nz each).
    pub(crate) fn set_bounds(&mut self, lo: &[f64], hi: &[f64]) {
        copy_common(&mut self.lo, lo);
        copy_common(&mut self.hi, hi);
    }

    /// [`Newton::solve`] with the simple bounds kept exactly (`CommandSolver::Bounds`; the
    /// bound rows are not among the rows here): projected Newton. Each iteration fixes the
    /// variables at a bound whose gradient points out of it (and those the reduced direction
    /// would move out of it: at most [`FIX_ROUNDS`] rounds, the later ones shrinking the first
    /// round's factor), solves the
    /// Newton system on the free ones, and minimizes along the projected path
    /// `P(z + alpha dir)` ([`Newton::path_search`]), which crosses the bounds it meets on the
    /// way (at most [`MAX_PIECES`] pieces).
    ///
    /// `work_budget` (instructions, [`NO_WORK_BUDGET`] for none): every kernel of the
    /// iterations pays its worst-case cost for its dimensions (the `charge` module) before it
    /// runs; one whose charge would pass the budget is not started and the solve ends as at
    /// its iteration budget ([`CommandStatus::Budget`]) at the best point so far (a path
    /// search stopped inside keeps its best point, no worse than the start, in the box). So
    /// the iterations' work never passes the budget; with the budget never reached the solve
    /// is the unbudgeted one, bit for bit.
    pub(crate) fn solve_bounds(
        &mut self,
        max_iter: u32,
        line_search: u32,
        work_budget: u32,
    ) -> (f64, u32, CommandStatus) {
        if !self.z.iter().all(|v| v.is_finite()) {
            self.z.iter_mut().for_each(|v| *v = 0.0);
        }
        for ((zi, lo), hi) in self.z.iter_mut().zip(&self.lo).zip(&self.hi) {
            *zi = zi.max(*lo).min(*hi);
        }
        if self.updates > REBUILD_AFTER {
            self.rebuild_newton_matrix();
        }
        let phi = self.evaluate_from_warm_start();
        self.work_left = work_budget;
        self.out_of_work = false;
        self.work_charged = [0; WORK_KINDS];
        self.bounds_iterations(phi, max_iter, line_search)
    }

    /// Pays `cost` of kind `kind` from the work budget, or (when it would pass it) marks the
    /// solve out of work and pays nothing.
    #[inline(always)]
    fn charge(&mut self, kind: usize, cost: u32) -> bool {
        if cost > self.work_left {
            self.out_of_work = true;
            return false;
        }
        self.work_left -= cost;
        if let Some(c) = self.work_charged.get_mut(kind) {
            *c = c.saturating_add(cost);
        }
        true
    }

    /// The work charged in the last bounds solve (instructions), by kind: the iteration's own
    /// passes, `gradient`, `sync_newton_matrix`, `factor_reduced`, `solve_reduced`,
    /// `path_search`.
    pub(crate) fn work_charged(&self) -> &[u32; WORK_KINDS] {
        &self.work_charged
    }

    /// Free variables (not `fixed`).
    fn free_count(&self) -> usize {
        self.fixed.iter().filter(|f| !**f).count()
    }

    /// [`Newton::solve_bounds`]' iterations from `z` (objective `phi`, `s` and `hz` at `z`),
    /// out of line: every instruction in it is paid from the work budget (callgrind counts it
    /// alone with `--toggle-collect='*bounds_iterations*'`).
    #[inline(never)]
    fn bounds_iterations(
        &mut self,
        mut phi: f64,
        max_iter: u32,
        line_search: u32,
    ) -> (f64, u32, CommandStatus) {
        let (rows, nz) = (self.rows, self.nz);
        let mut status = CommandStatus::Budget;
        let mut iterations = 0;
        let mut retried = false;
        for it in 1..=max_iter {
            if !self.charge(W_ITER, charge::iteration(nz)) {
                break;
            }
            iterations = it;
            // The sync before the gradient (neither reads what the other writes): its scan
            // counts the active rows, by which the gradient is charged.
            if !self.sync_newton_matrix()
                || !self.charge(
                    W_GRADIENT,
                    charge::gradient(rows, self.active_rows, nz, self.a_stride == 2 * GRAD_LANES),
                )
            {
                break;
            }
            self.gradient();
            // The gradient's rule, and the carried variables still at their bound (the rounds
            // would otherwise find them again, one cascade at a time). A carried variable
            // whose gradient points into the box is what a convergence claim must not hold.
            // `check`: the held variables the gradient's rule does not hold (carried, or fixed
            // by a round below), whose multipliers `next_carry` checks.
            let (mut held_in, mut check) = (false, 0usize);
            for ((((fx, c), zi), gi), (lo, hi)) in self
                .fixed
                .iter_mut()
                .zip(self.carry.iter_mut())
                .zip(&self.z)
                .zip(&self.grad)
                .zip(self.lo.iter().zip(&self.hi))
            {
                let out = (*zi <= *lo && *gi > 0.0) || (*zi >= *hi && *gi < 0.0);
                *c = *c && !out && (*zi <= *lo || *zi >= *hi);
                *fx = out || *c;
                held_in |= *c && *gi != 0.0;
                check += usize::from(*c);
            }
            // A new gradient: no forward substitution carries over.
            self.fwd_rows = 0;
            let mut ok = true;
            for _ in 0..FIX_ROUNDS {
                if !self.charge(W_ITER, charge::round(nz)) {
                    ok = false;
                    break;
                }
                if !self.factor_reduced() || !self.charge(W_SOLVE, charge::solve(self.n_free, nz)) {
                    ok = false;
                    break;
                }
                self.solve_reduced();
                // A free variable at its bound that the direction moves out of it: fixed too.
                let mut more = false;
                for ((fx, d), (zi, (lo, hi))) in self
                    .fixed
                    .iter_mut()
                    .zip(&self.dir)
                    .zip(self.z.iter().zip(self.lo.iter().zip(&self.hi)))
                {
                    if !*fx && ((*zi <= *lo && *d < 0.0) || (*zi >= *hi && *d > 0.0)) {
                        *fx = true;
                        more = true;
                        check += 1;
                    }
                }
                if !more {
                    break;
                }
            }
            if self.out_of_work {
                break;
            }
            if !ok {
                if self.updates > 0
                    && !retried
                    && self.charge(W_SYNC, charge::rebuild(self.mfull.len(), rows))
                {
                    retried = true;
                    self.rebuild_newton_matrix();
                    continue;
                }
                if !self.out_of_work {
                    status = CommandStatus::Stalled;
                }
                break;
            }
            // Fixed variables do not move; a free one at its bound that the direction still
            // moves out of (after the last round) stops there at once on the projected path:
            // zeroed here, so it takes no piece of the path search. Both are the next
            // iteration's carry; of the fixed ones the gradient's rule did not hold, only
            // those whose multiplier keeps them there (`next_carry`).
            for ((d, fx), (c, (zi, (lo, hi)))) in self.dir.iter_mut().zip(&self.fixed).zip(
                self.carry
                    .iter_mut()
                    .zip(self.z.iter().zip(self.lo.iter().zip(&self.hi))),
            ) {
                let stop = *fx || (*zi <= *lo && *d < 0.0) || (*zi >= *hi && *d > 0.0);
                if stop {
                    *d = 0.0;
                }
                *c = stop;
            }
            if check > 0 && !self.next_carry(check) {
                break;
            }
            let decrement = -dot(&self.grad, &self.dir);
            if decrement <= 1e-13 * phi.abs().max(1.0) {
                if held_in {
                    // Not a minimum: a carried variable's gradient points into the box. The
                    // next iteration starts from the gradient's rule alone.
                    self.carry.iter_mut().for_each(|c| *c = false);
                    continue;
                }
                status = CommandStatus::Converged;
                break;
            }
            let z_before_max = self.z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let searched = self.path_search(line_search);
            if self.out_of_work {
                // Stopped inside the search: its best point (no worse than the start).
                if let Some((dphi, _, _)) = searched {
                    let new_phi = phi + dphi;
                    if new_phi.is_finite() {
                        phi = new_phi;
                    }
                }
                break;
            }
            let Some((dphi, moved, cut)) = searched else {
                if self.updates > 0
                    && !retried
                    && self.charge(W_SYNC, charge::rebuild(self.mfull.len(), rows))
                {
                    retried = true;
                    self.rebuild_newton_matrix();
                    continue;
                }
                if !self.out_of_work {
                    status = CommandStatus::Stalled;
                }
                break;
            };
            let new_phi = phi + dphi;
            if !new_phi.is_finite() {
                status = CommandStatus::Stalled;
                break;
            }
            phi = new_phi;
            // A search cut by the piece cap has not reached the path's minimum: a small move
            // then says nothing about convergence.
            if moved <= 1e-12 * (1.0 + z_before_max) && !cut {
                if held_in {
                    self.carry.iter_mut().for_each(|c| *c = false);
                    continue;
                }
                status = CommandStatus::Converged;
                break;
            }
        }
        (phi, iterations, status)
    }

    /// Of the next iteration's carry (this iteration's final fixed set and the variables the
    /// round cap stopped; `dir` final, zero on them), releases the `check` fixed variables the
    /// gradient's rule did not hold (the carried ones and those the rounds fixed) whose
    /// multiplier `g_j + (M dir)_j` (the Newton model's gradient at the step) has the sign that
    /// would move them into the box, as an active-set method releases a constraint: their
    /// release alone would give them a direction into the box. A variable the gradient's rule
    /// held is carried as it is: while its gradient points out of its bound the rule holds it
    /// anyway, and if it turned, the iteration that holds it by the carry checks it. False when
    /// its charge cannot be paid (the solve out of work).
    #[inline(never)]
    fn next_carry(&mut self, check: usize) -> bool {
        let k = self.n_free.min(self.free.len());
        if !self.charge(W_ITER, charge::multipliers(check, k, self.nz)) {
            return false;
        }
        let Self {
            z,
            lo,
            hi,
            fixed,
            dir,
            grad,
            carry,
            free,
            mfull,
            dfree,
            ..
        } = self;
        // `dir` is zero off the factor's free list: `(M dir)_j` sums over that list only, its
        // entries gathered once (`dfree`, in the list's order).
        let free = free.get(..k).unwrap_or(&[]);
        for (df, &i) in dfree.iter_mut().zip(free) {
            *df = dir.get(i).copied().unwrap_or(0.0);
        }
        let dfree = dfree.get(..k).unwrap_or(&[]);
        for (j, (((c, &fx), (&zi, &g)), (&lo, &hi))) in carry
            .iter_mut()
            .zip(fixed.iter())
            .zip(z.iter().zip(grad.iter()))
            .zip(lo.iter().zip(hi.iter()))
            .enumerate()
        {
            let (at_lo, at_hi) = (zi <= lo, zi >= hi);
            if !fx || (at_lo && g > 0.0) || (at_hi && g < 0.0) {
                continue;
            }
            // Entry (j, i) of the packed lower triangle: row max(i, j), column min(i, j).
            let tj = j * (j + 1) / 2;
            let mut lam = g;
            for (&i, &d) in free.iter().zip(dfree) {
                let at = if i <= j { tj + i } else { i * (i + 1) / 2 + j };
                lam += mfull.get(at).copied().unwrap_or(0.0) * d;
            }
            *c = (at_lo && lam >= 0.0) || (at_hi && lam <= 0.0);
        }
        true
    }

    /// Factors the Newton matrix restricted to the free (not `fixed`) variables, gathered
    /// into the leading `k x k` of `m` (row stride `nz`; k = the free count: usually a handful
    /// once the bounds hold, so the factorization costs `k^3 / 6`, not `nz^3 / 6`), unless `m`
    /// already holds that factor. The free variables are taken last first (decreasing index):
    /// the variables the fixed-set rounds add are mostly the plan's first blocks (saturated
    /// after the impulse), which then sit at the factor's end, where taking them out costs
    /// least ([`Newton::shrink_factor`]). False when it is not numerically positive definite.
    ///
    /// Its scan of the fixed sets, and then the way it takes (deletions, a refactor from a
    /// row on, a factorization from scratch), are paid from the work budget first, by their
    /// cost estimates ([`delete_cost`], [`refactor_cost`]) with a margin; false (the solve out
    /// of work) when one cannot be paid.
    #[inline(never)]
    fn factor_reduced(&mut self) -> bool {
        if !self.charge(W_FACTOR, charge::factor_scan(self.nz)) {
            return false;
        }
        if self.factored && self.factored_fixed == self.fixed {
            return true;
        }
        let added_only = self.factored
            && self
                .factored_fixed
                .iter()
                .zip(&self.fixed)
                .all(|(was, is)| !*was || *is);
        if added_only {
            if self.shrink_factor() {
                copy_common_bool(&mut self.factored_fixed, &self.fixed);
                return true;
            }
            if self.out_of_work {
                return false;
            }
            // The shrink failed (a deletion not numerically positive definite): the
            // factorization from scratch below, charged on its own.
        }
        let k_new = self.free_count();
        if !self.charge(W_FACTOR, charge::refactor(refactor_cost(0, k_new), self.nz)) {
            return false;
        }
        let mut k = 0usize;
        for (j, fx) in self.fixed.iter().enumerate().rev() {
            if !*fx {
                if let Some(e) = self.free.get_mut(k) {
                    *e = j;
                    k += 1;
                }
            }
        }
        self.n_free = k;
        self.fwd_rows = 0;
        copy_common_bool(&mut self.factored_fixed, &self.fixed);
        if k == 0 {
            self.factored = true;
            return true;
        }
        self.gather_reduced(0, k);
        self.factored = cholesky_rows(&mut self.m, self.nz.max(1), k, 0);
        self.factored
    }

    /// The factor of the current free set from the one in `m`, made with a fixed set the
    /// current one contains: either the newly fixed variables' rows and columns deleted from
    /// it (`cholesky_delete`, last first so the earlier positions hold: rank-one updates of
    /// the rows below each) or the factor recomputed from the first of them on (the rows above
    /// it stay: [`cholesky_rows`]), whichever [`delete_cost`] / [`refactor_cost`] say is
    /// cheaper. False when that failed (the caller then factors from scratch).
    fn shrink_factor(&mut self) -> bool {
        let ld = self.nz.max(1);
        let k = self.n_free.min(self.free.len());
        let (mut first, mut kc, mut del) = (k, k, 0usize);
        for p in (0..k).rev() {
            let j = self.free.get(p).copied().unwrap_or(0);
            if self.fixed.get(j).copied().unwrap_or(false) {
                del += delete_cost(kc, p);
                kc -= 1;
                first = p;
            }
        }
        if first >= k {
            return false;
        }
        let deletes = del <= refactor_cost(first, kc);
        let cost = if deletes {
            charge::deletions(del, k - kc, k)
        } else {
            charge::refactor(refactor_cost(first, kc), k)
        };
        if !self.charge(W_FACTOR, cost) {
            return false;
        }
        if deletes {
            let mut p = k;
            while p > 0 {
                p -= 1;
                let j = self.free.get(p).copied().unwrap_or(0);
                if !self.fixed.get(j).copied().unwrap_or(false) {
                    continue;
                }
                self.fwd_rows = self.fwd_rows.min(p);
                if !cholesky_delete(&mut self.m, ld, self.n_free, p, &mut self.rhs) {
                    return false;
                }
                // Drop entry p of the free list (moved past its end, which is not read).
                let n = self.n_free;
                if let Some(f) = self.free.get_mut(p..n) {
                    for q in 1..f.len() {
                        f.swap(q - 1, q);
                    }
                }
                self.n_free = n.saturating_sub(1);
            }
            return true;
        }
        // Compact the free list (order kept) from `first` on; rows above it are unchanged.
        self.fwd_rows = self.fwd_rows.min(first);
        let mut n = first;
        for p in first..k {
            let j = self.free.get(p).copied().unwrap_or(0);
            if !self.fixed.get(j).copied().unwrap_or(false) {
                if let Some(e) = self.free.get_mut(n) {
                    *e = j;
                }
                n += 1;
            }
        }
        self.n_free = n;
        if n == 0 {
            return true;
        }
        self.gather_reduced(first, n);
        cholesky_rows(&mut self.m, ld, n, first)
    }

    /// Rows `from..k` of the Newton matrix restricted to the free list (the lower triangle,
    /// row p at `p nz` of `m`), from the packed `mfull`.
    #[inline(never)]
    fn gather_reduced(&mut self, from: usize, k: usize) {
        let ld = self.nz.max(1);
        let free = self.free.get(..k).unwrap_or(&[]);
        for (p, &i) in free.iter().enumerate().skip(from) {
            let Some(row) = self.m.get_mut(p * ld..p * ld + p + 1) else {
                return;
            };
            for (e, &j) in row.iter_mut().zip(free) {
                let (hi, lo) = if i >= j { (i, j) } else { (j, i) };
                *e = self
                    .tri_start
                    .get(hi)
                    .and_then(|&at| self.mfull.get(at.wrapping_add(lo)))
                    .copied()
                    .unwrap_or(0.0);
            }
        }
    }

    /// `dir = -M_FF^{-1} grad_F` on the free variables (the factor from
    /// [`Newton::factor_reduced`]), zero on the fixed ones. The forward substitution starts
    /// after the entries that still hold (`fwd_rows`).
    #[inline(never)]
    fn solve_reduced(&mut self) {
        let ld = self.nz.max(1);
        let k = self.n_free.min(self.free.len());
        let from = self.fwd_rows.min(k);
        self.dir.iter_mut().for_each(|d| *d = 0.0);
        let free = self.free.get(..k).unwrap_or(&[]);
        if let (Some(y), Some(fr)) = (self.fwd.get_mut(from..k), free.get(from..)) {
            for (r, &j) in y.iter_mut().zip(fr) {
                *r = -self.grad.get(j).copied().unwrap_or(0.0);
            }
        }
        cholesky_forward(&self.m, ld, k, from, &mut self.fwd);
        self.fwd_rows = k;
        copy_common(&mut self.rhs, &self.fwd);
        if let Some(rhs) = self.rhs.get_mut(..k) {
            cholesky_backward(&self.m, ld, k, rhs);
        }
        for (r, &j) in self.rhs.iter().zip(free) {
            if let Some(d) = self.dir.get_mut(j) {
                *d = *r;
            }
        }
    }

    /// Minimizes `phi` along the projected path `P(z + alpha dir)`, `0 < alpha <= ALPHA_MAX`
    /// (the free variables move along `dir` until they reach a bound, then stay there): the
    /// path is linear between the breakpoints, and on each piece `phi` is a convex piecewise
    /// quadratic minimized as in [`Newton::line_search`]. The walk stops at the first piece
    /// whose minimum lies inside it (the first local minimum along the path, as L-BFGS-B's
    /// generalized Cauchy point), or at the end of the [`MAX_PIECES`]-th piece of positive
    /// length; at most `min(line_search, PATH_EVALS)` safeguarded Newton steps in all. Moves
    /// `z` (and `s`, `hz`) there; returns the change of the objective, the largest change of a
    /// variable and whether the piece cap cut the walk, None without a decrease (`z`
    /// unchanged then).
    ///
    /// Its start, each piece, each evaluation and each crossing are paid from the work budget
    /// first; one that cannot be paid ends the search there (as the piece cap does, `cut`),
    /// with the solve out of work (None at the start: `z` unchanged).
    #[inline(never)]
    fn path_search(&mut self, line_search: u32) -> Option<(f64, f64, bool)> {
        let nz = self.nz.max(1);
        let rows = self.rows;
        if !self.charge(
            W_PATH,
            charge::path(rows, self.n_prim, self.nz, self.mirror_runs.len()),
        ) {
            return None;
        }
        // Breakpoints: where each moving variable reaches its bound. Those at the path's start
        // (within BREAK_SNAP) are crossed before the products with the direction (the
        // variable at its bound, its direction zeroed): no piece and no crossing update.
        let mut n_br = 0usize;
        for (j, ((zi, d), (lo, hi))) in self
            .z
            .iter_mut()
            .zip(self.dir.iter_mut())
            .zip(self.lo.iter().zip(&self.hi))
            .enumerate()
        {
            let tb = if *d > 0.0 {
                (hi - *zi) / *d
            } else if *d < 0.0 {
                (lo - *zi) / *d
            } else {
                f64::INFINITY
            };
            if tb <= BREAK_SNAP {
                *zi = if *d > 0.0 { *hi } else { *lo };
                *d = 0.0;
            } else if tb < ALPHA_MAX {
                if let Some(e) = self.breaks.get_mut(n_br) {
                    *e = (j, tb);
                    n_br += 1;
                }
            }
        }
        // H dir over the moving variables' columns (the fixed ones' direction is zero).
        self.hdir.iter_mut().for_each(|o| *o = 0.0);
        cols_mul_add_moving(&self.h, nz, &self.dir, &mut self.hdir);
        self.rows_times_dir();
        // Sorted (insertion sort: at most nz entries).
        if let Some(br) = self.breaks.get_mut(..n_br) {
            for k in 1..br.len() {
                let mut i = k;
                while i > 0 {
                    let (Some(a), Some(b)) = (br.get(i - 1), br.get(i)) else {
                        break;
                    };
                    if a.1 <= b.1 {
                        break;
                    }
                    br.swap(i - 1, i);
                    i -= 1;
                }
            }
        }
        let mut evals_left = line_search.min(PATH_EVALS);
        let mut total = 0.0f64;
        let mut moved = 0.0f64;
        let mut at = 0.0f64;
        let mut k = 0usize;
        let mut pieces = 0usize;
        let mut crossings = 0usize;
        let mut cut = false;
        loop {
            let next = if k < n_br {
                self.breaks.get(k).map_or(ALPHA_MAX, |b| b.1.min(ALPHA_MAX))
            } else {
                ALPHA_MAX
            };
            let span = next - at;
            let mut inside = false;
            if span > 0.0 {
                if !self.charge(W_PATH, charge::piece(rows, self.nz)) {
                    cut = true;
                    break;
                }
                pieces += 1;
                let (a, dphi, stop, reach) = self.segment(span, &mut evals_left);
                if a > 0.0 {
                    for ((zk, hzk), (dk, hdk)) in self
                        .z
                        .iter_mut()
                        .zip(self.hz.iter_mut())
                        .zip(self.dir.iter().zip(&self.hdir))
                    {
                        let dz = a * dk;
                        *zk += dz;
                        *hzk += a * hdk;
                        moved = moved.max(dz.abs());
                    }
                    for (si, ti) in self.s.iter_mut().zip(&self.t) {
                        *si += a * ti;
                    }
                    total += dphi;
                    at += a;
                }
                if self.out_of_work {
                    // An evaluation could not be paid: the piece's best point so far.
                    cut = true;
                    break;
                }
                if !stop && reach < span && a >= reach {
                    // The switching cap ended the piece short of the breakpoint, still
                    // descending: a new piece from here, on the same stretch of the path.
                    if pieces >= MAX_PIECES {
                        cut = true;
                        break;
                    }
                    continue;
                }
                inside = stop || a < span;
            }
            if inside || k >= n_br || next >= ALPHA_MAX {
                break;
            }
            if pieces >= MAX_PIECES
                || crossings >= MAX_CROSSINGS
                || !self.charge(W_PATH, charge::crossing(rows, self.nz))
            {
                cut = true;
                break;
            }
            // Cross the breakpoint: the variable is at its bound and stops moving.
            let Some(&(j, _)) = self.breaks.get(k) else {
                break;
            };
            k += 1;
            crossings += 1;
            let dj = self.dir.get(j).copied().unwrap_or(0.0);
            if let (Some(zj), Some(&lo), Some(&hi)) =
                (self.z.get_mut(j), self.lo.get(j), self.hi.get(j))
            {
                *zj = if dj > 0.0 { hi } else { lo };
            }
            if let Some(d) = self.dir.get_mut(j) {
                *d = 0.0;
            }
            if let Some(col) = self.at.get(j * rows..(j + 1) * rows) {
                axpy(&mut self.t, -dj, col);
            }
            if let Some(col) = self.h.get(j * nz..(j + 1) * nz) {
                axpy(&mut self.hdir, -dj, col);
            }
        }
        // The moves along the pieces add up `a dir_j` piece by piece: a variable whose
        // breakpoint lies just past the stop can end an ulp beyond its bound (rate_rt's first
        // sample after the impulse, benches/qp-compare: 8.9e-16). The projected path never
        // leaves the box: project (exact; s and hz keep the rounding-level difference).
        for ((zi, lo), hi) in self.z.iter_mut().zip(&self.lo).zip(&self.hi) {
            *zi = zi.max(*lo).min(*hi);
        }
        (total < 0.0).then_some((total, moved, cut))
    }

    /// The line function's fixed part over `0 <= alpha <= span` (`t` = A dir, `hdir` = H dir,
    /// `s`, `hz` at `z`), in one pass over the rows: a row active over the whole span adds a
    /// fixed quadratic, a row inactive over it nothing; the rows with a kink inside it are
    /// compacted into `sw`. Returns the fixed part and the number of switching rows.
    ///
    /// `PEN0`: whether to form `pen0` and `c0` (the penalty at 0 and the fixed rows' part of
    /// it). The path search does without ([`Newton::segment`]: `c0` cancels in the objective's
    /// change, and `pen0` is then the switching rows' penalty at 0, from the first evaluation):
    /// two fewer terms per row.
    fn line_fixed<const PEN0: bool>(&mut self, span: f64, cap: usize) -> (LineFixed, usize, f64) {
        let dhd = dot(&self.dir, &self.hdir);
        let gd = dot(&self.dir, &self.hz);
        // Rows active all along contribute w (s + alpha t)^2 / 2, i.e.
        // (c0 + 2 alpha c1 + alpha^2 c2) / 2; pen0 is the whole penalty at alpha = 0.
        let (mut pen0, mut c0, mut c1, mut c2) = (0.0, 0.0, 0.0, 0.0);
        let mut n_sw = 0usize;
        // Switching rows past the cap (the piece's refund counts the rows that are neither).
        let mut over = 0usize;
        // Where the rows kept exact end: the first kink of a switching row past the cap.
        let mut reach = span;
        // The five column blocks (empty when there are no rows).
        let mut cols = self.sw.chunks_exact_mut(self.rows.max(1));
        let mut col = || cols.next().unwrap_or_default();
        let (sw_s, sw_t, sw_w, sw_wt, sw_wtt) = (col(), col(), col(), col(), col());
        let mut classify = |si: f64, ti: f64, wi: f64| {
            if PEN0 && si > 0.0 {
                pen0 += wi * si * si;
            }
            let at_end = si + span * ti;
            let on_at_0 = si > 0.0 || (si == 0.0 && ti > 0.0);
            if on_at_0 && at_end >= 0.0 {
                if PEN0 {
                    c0 += wi * si * si;
                }
                c1 += wi * si * ti;
                c2 += wi * ti * ti;
            } else if on_at_0 || at_end > 0.0 {
                if n_sw >= cap {
                    over += 1;
                    // A switching row past the cap: in its state at the start up to its kink,
                    // where the piece then ends; one a rounding away from its kink (a line
                    // minimum that landed on it) in its state after the kink, so that it ends
                    // no piece at a sliver.
                    let kink = -si / ti;
                    let after = kink <= BREAK_SNAP * span;
                    if (on_at_0 && !after) || (after && ti > 0.0) {
                        if PEN0 {
                            c0 += wi * si * si;
                        }
                        c1 += wi * si * ti;
                        c2 += wi * ti * ti;
                    }
                    if !after {
                        reach = reach.min(kink);
                    }
                } else if let (Some(s), Some(t), Some(w), Some(wt), Some(wtt)) = (
                    sw_s.get_mut(n_sw),
                    sw_t.get_mut(n_sw),
                    sw_w.get_mut(n_sw),
                    sw_wt.get_mut(n_sw),
                    sw_wtt.get_mut(n_sw),
                ) {
                    // `w t` and `w t t` as the evaluation formed them (`(w t) m`, `(w t) t`).
                    let p = wi * ti;
                    (*s, *t, *w, *wt, *wtt) = (si, ti, wi, p, p * ti);
                    n_sw += 1;
                }
            }
        };
        // Blocks of four rows: a block where every row is inactive over the whole span
        // (`s < 0` and `s + span t <= 0`, NaN included: the classification adds nothing for
        // such a row) is passed over with one vectorizable test, the common case in the
        // path's pieces; the others go row by row in order (the same sums, bit for bit).
        let n = self.s.len().min(self.t.len()).min(self.w.len());
        let (s_all, t_all, w_all) = (
            self.s.get(..n).unwrap_or_default(),
            self.t.get(..n).unwrap_or_default(),
            self.w.get(..n).unwrap_or_default(),
        );
        let (s_b, t_b, w_b) = (
            s_all.chunks_exact(4),
            t_all.chunks_exact(4),
            w_all.chunks_exact(4),
        );
        let rest = (s_b.remainder(), t_b.remainder(), w_b.remainder());
        let mut skipped = 0usize;
        for ((sb, tb), wb) in s_b.zip(t_b).zip(w_b) {
            let (Ok(sb), Ok(tb), Ok(wb)) = (
                <&[f64; 4]>::try_from(sb),
                <&[f64; 4]>::try_from(tb),
                <&[f64; 4]>::try_from(wb),
            ) else {
                continue;
            };
            // `max(s, s + span t) >= 0` as `e > s ? e : s` (one max instruction; NaN at the
            // end gives `s`, a NaN `s` itself: skipped, as the rows pass would).
            let mut m = [0.0f64; 4];
            for ((mi, &si), &ti) in m.iter_mut().zip(sb).zip(tb) {
                let e = si + span * ti;
                *mi = if e > si { e } else { si };
            }
            let keep = m.iter().fold(false, |k, &mi| k | (mi >= 0.0));
            if keep {
                for ((&si, &ti), &wi) in sb.iter().zip(tb).zip(wb) {
                    classify(si, ti, wi);
                }
            } else {
                skipped += 1;
            }
        }
        for ((&si, &ti), &wi) in rest.0.iter().zip(rest.1).zip(rest.2) {
            classify(si, ti, wi);
        }
        let fixed = LineFixed {
            dhd,
            gd,
            pen0,
            c0,
            c1,
            c2,
            skipped,
            plain: n.saturating_sub(4 * skipped + n_sw + over),
        };
        (fixed, n_sw, reach.min(span))
    }

    /// The minimum of the convex piecewise quadratic `phi(z + a dir)` over `0 <= a <= span`
    /// (`t` = A dir, `hdir` = H dir, `s`, `hz` at `z`): `(a, phi change, whether the
    /// derivative vanishes there)`. Its safeguarded Newton steps draw on `evals` (shared by
    /// the path's pieces).
    ///
    /// Each evaluation is paid from the work budget first (by the piece's switching rows);
    /// one that cannot be paid ends the piece at its best point so far, the solve out of work.
    #[inline(never)]
    fn segment(&mut self, span: f64, evals: &mut u32) -> (f64, f64, bool, f64) {
        let (mut fixed, n_sw, span) = self.line_fixed::<false>(span, MAX_SWITCHING);
        // The piece was charged every row's worst case before it ran (`path_search`); the
        // blocks passed over cost less, known now: returned to the budget.
        let refund = charge::piece_refund(fixed.skipped, fixed.plain);
        self.work_left = self.work_left.saturating_add(refund);
        if let Some(c) = self.work_charged.get_mut(W_PATH) {
            *c = c.saturating_sub(refund);
        }
        let cost = charge::eval(n_sw);
        // The two evaluations every piece makes (at its start and its end), paid together.
        let two = cost.saturating_mul(2);
        if two > self.work_left {
            self.out_of_work = true;
            return (0.0, 0.0, true, span);
        }
        self.work_left -= two;
        let (left, charged) = (&mut self.work_left, &mut self.work_charged[W_PATH]);
        *charged = charged.saturating_add(two);
        let sw = SwitchRows::of(&self.sw, self.rows, n_sw);
        let terms = &mut self.terms;
        // Without `c0` and `pen0` the evaluation at 0 gives half the switching rows' penalty
        // there (`dphi`, exact): that is `pen0` for the fixed part without `c0` (the fixed
        // rows' `c0` cancels in every change), and the change at 0 is 0.
        let at0 = line_point(&sw, terms, &fixed, 0.0);
        fixed.pen0 = 2.0 * at0.dphi;
        let at0 = LinePoint { dphi: 0.0, ..at0 };
        let mut eval = |alpha: f64| line_point(&sw, terms, &fixed, alpha);
        if at0.d1.is_nan() || at0.d1 >= 0.0 {
            return (0.0, 0.0, true, span);
        }
        let mut p = eval(span);
        if p.d1 <= 0.0 {
            // Still descending at the end of the piece (or flat): the whole piece.
            return if p.dphi < 0.0 {
                (span, p.dphi, p.d1 == 0.0, span)
            } else {
                (0.0, 0.0, true, span)
            };
        }
        let mut best = at0;
        let keep = |best: &mut LinePoint, p: LinePoint| {
            if p.dphi < best.dphi {
                *best = p;
            }
        };
        keep(&mut best, p);
        let (mut lo, mut hi) = (0.0, span);
        let scale = at0.d1.abs();
        while *evals > 0 {
            if p.d1.abs() <= 1e-13 * scale {
                break;
            }
            if p.d1 > 0.0 {
                hi = p.alpha;
            } else {
                lo = p.alpha;
            }
            let newton = if p.d2 > 0.0 {
                p.alpha - p.d1 / p.d2
            } else {
                f64::NAN
            };
            let alpha = if newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if hi - lo <= 1e-15 * hi || (alpha - p.alpha).abs() <= 1e-12 * p.alpha {
                break;
            }
            if cost > *left {
                self.out_of_work = true;
                break;
            }
            *left -= cost;
            *charged = charged.saturating_add(cost);
            *evals -= 1;
            p = eval(alpha);
            keep(&mut best, p);
        }
        if best.alpha > 0.0 {
            (best.alpha, best.dphi, true, span)
        } else {
            (0.0, 0.0, true, span)
        }
    }

    /// `t = A dir`: the product over the rows that are not mirrored ones, then each row its
    /// entry, negated for a mirrored row (`0 - v`: the same bits, zero's sign included, as the
    /// product over that row: every product of its own is the exact negation).
    #[inline(never)]
    fn rows_times_dir(&mut self) {
        self.t_prim.iter_mut().for_each(|v| *v = 0.0);
        // The fixed variables' columns skipped (their direction is zero).
        cols_mul_add_moving(&self.at_prim, self.n_prim, &self.dir, &mut self.t_prim);
        for &(row, k, len, neg) in &self.mirror_runs {
            let (Some(dst), Some(src)) =
                (self.t.get_mut(row..row + len), self.t_prim.get(k..k + len))
            else {
                continue;
            };
            if neg {
                for (d, v) in dst.iter_mut().zip(src) {
                    *d = 0.0 - v;
                }
            } else {
                copy_common(dst, src);
            }
        }
    }

    /// `grad = hz + sum over the active rows of w_i s_i a_i`: with 9 to 16 variables (the
    /// lean design's 13) all of `grad` held in registers over the rows
    /// ([`Newton::gradient_blocked`]); otherwise an axpy per active row.
    #[inline(never)]
    fn gradient(&mut self) {
        if self.a_stride == 2 * GRAD_LANES {
            self.gradient_blocked();
        } else {
            self.gradient_axpy();
        }
    }

    /// [`Newton::gradient`] with `grad` in two blocks of [`GRAD_LANES`] accumulators (eight
    /// SSE2 registers) over the rows zero-padded to 16 entries (`a_pad`), instead of an axpy
    /// of `nz` per active row that loads and stores `grad` every time. Each entry adds the
    /// same products in the same order as the axpys (bit for bit; the padding's lanes are
    /// dropped).
    #[inline(always)]
    fn gradient_blocked(&mut self) {
        let (mut a0, mut a1) = ([0.0f64; GRAD_LANES], [0.0f64; GRAD_LANES]);
        for (a, h) in a0.iter_mut().chain(a1.iter_mut()).zip(&self.hz) {
            *a = *h;
        }
        for ((row, si), wi) in self
            .a_pad
            .chunks_exact(2 * GRAD_LANES)
            .zip(&self.s)
            .zip(&self.w)
        {
            if *si > 0.0 && *wi > 0.0 {
                let c = wi * si;
                let Ok(row) = <&[f64; 2 * GRAD_LANES]>::try_from(row) else {
                    continue;
                };
                for l in 0..GRAD_LANES {
                    a0[l] += c * row[l];
                    a1[l] += c * row[GRAD_LANES + l];
                }
            }
        }
        for (g, a) in self.grad.iter_mut().zip(a0.iter().chain(&a1)) {
            *g = *a;
        }
    }

    /// [`Newton::gradient`] as an axpy per active row (more than `3 GRAD_LANES` variables).
    fn gradient_axpy(&mut self) {
        let nz = self.nz.max(1);
        copy_common(&mut self.grad, &self.hz);
        for ((row, si), wi) in self.a.chunks_exact(nz).zip(&self.s).zip(&self.w) {
            if *si > 0.0 && *wi > 0.0 {
                axpy(&mut self.grad, wi * si, row);
            }
        }
    }

    /// Brings `mfull` to `H + sum w_i a_i a_i'` over the active rows: one rank-one update for
    /// every row whose weight in it changed, in row order (a cap below `rows` per iteration was
    /// tried: a matrix that lags newly active stiff rows, weights up to 1e11, sends the step far
    /// past the line minimum, and the bounded line search then stalls, so the penalized plans
    /// stopped certifying; docs/beyond.md, "The solver's work bound"). A row and its mirror
    /// share their packed `a_i a_i'` (`prim_of`). Merging a pair's two updates into one (a band
    /// row handing over to its other side) was tried: it halves the bound's updates but is not
    /// bit for bit the per-row updates, and the loop-against-simulation check of the penalty
    /// design (tests/test_rt_command.py) relies on those bits.
    ///
    /// Each update is paid from the work budget before it is made (the scan before it
    /// starts); false when one could not be paid (the matrix then holds the rows updated so
    /// far, each row's `contrib` its weight in it, so the next sync goes on from there).
    #[inline(never)]
    fn sync_newton_matrix(&mut self) -> bool {
        if !self.charge(W_SYNC, charge::sync_scan(self.rows)) {
            return false;
        }
        let mut paid = true;
        let (left, charged) = (&mut self.work_left, &mut self.work_charged[W_SYNC]);
        let (mut active, mut updates) = (0usize, 0usize);
        for (((si, wi), ci), &k) in self
            .s
            .iter()
            .zip(&self.w)
            .zip(self.contrib.iter_mut())
            .zip(&self.prim_of)
        {
            let want = if *si > 0.0 { *wi } else { 0.0 };
            // The gradient's active rows (`gradient`'s test).
            active += usize::from(*si > 0.0 && *wi > 0.0);
            let delta = want - *ci;
            if delta == 0.0 {
                continue;
            }
            let Some(&(lo, len, at, cost)) = self.update_of.get(k) else {
                continue;
            };
            if cost > *left {
                paid = false;
                break;
            }
            *left -= cost;
            *charged = charged.saturating_add(cost);
            if let (Some(m), Some(o)) = (
                self.mfull.get_mut(lo..lo + len),
                self.outer.get(at..at + len),
            ) {
                axpy(m, delta, o);
            }
            *ci = want;
            updates += 1;
        }
        self.active_rows = active;
        self.updates += updates;
        if updates > 0 {
            self.factored = false;
        }
        if !paid {
            self.out_of_work = true;
        }
        paid
    }

    /// Recomputes `mfull = H` with no active rows (drops the rounding of many updates).
    // Out of line (rarely run: a retry, or after `REBUILD_AFTER` updates), so that callgrind
    // counts it apart, with the sync it is charged with.
    #[inline(never)]
    fn rebuild_newton_matrix(&mut self) {
        copy_common(&mut self.mfull, &self.hpacked);
        self.contrib.iter_mut().for_each(|c| *c = 0.0);
        self.updates = 0;
        self.factored = false;
    }

    /// Line search along `dir` from `z`: the minimizer of the convex piecewise quadratic
    /// `phi(z + alpha dir)` (the root of its piecewise linear, increasing derivative), by at
    /// most [`MAX_GROW`] doublings beyond `alpha = 1` and `line_search_evals` safeguarded
    /// Newton steps; returns the best point evaluated (never worse than `alpha = 0`). Needs `s`
    /// (= a z - b), `hz` (= H z + f) and `dir`; fills `t` (= a dir) and `hdir` (= H dir).
    /// None when `dir` is not a descent direction.
    ///
    /// One pass over the rows sorts them: a row active over the whole search,
    /// `0 < alpha <= ALPHA_MAX` (`s > 0` and `s + ALPHA_MAX t >= 0`, or `s = 0`, `t > 0`), adds
    /// a fixed quadratic, a row inactive over it (`s <= 0` and `s + ALPHA_MAX t <= 0`) nothing;
    /// only the rows with a kink inside it are kept (compacted into `sw`), and each evaluation
    /// walks those alone: never more than all the rows, usually far fewer.
    #[inline(never)]
    fn line_search(&mut self, line_search_evals: u32) -> Option<LinePoint> {
        let nz = self.nz.max(1);
        sym_mul(&self.h, nz, &self.dir, &mut self.hdir);
        self.rows_times_dir();
        // The search never looks beyond ALPHA_MAX: a row whose kink lies at or beyond it is
        // fixed over the whole search (active or not).
        let (fixed, n_sw, _) = self.line_fixed::<true>(ALPHA_MAX, usize::MAX);
        let sw = SwitchRows::of(&self.sw, self.rows, n_sw);
        let terms = &mut self.terms;
        let mut eval = |alpha: f64| line_point(&sw, terms, &fixed, alpha);
        let at0 = eval(0.0);
        if at0.d1.is_nan() || at0.d1 >= 0.0 {
            return None;
        }
        let mut best = at0;
        let keep = |best: &mut LinePoint, p: LinePoint| {
            if p.dphi < best.dphi {
                *best = p;
            }
        };
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut p = eval(hi);
        keep(&mut best, p);
        let mut grow = 0;
        while p.d1 < 0.0 && grow < MAX_GROW {
            lo = hi;
            hi *= 2.0;
            p = eval(hi);
            keep(&mut best, p);
            grow += 1;
        }
        if p.d1 <= 0.0 {
            return (best.alpha > 0.0).then_some(best);
        }
        let scale = at0.d1.abs();
        for _ in 0..line_search_evals {
            if p.d1.abs() <= 1e-13 * scale {
                break;
            }
            if p.d1 > 0.0 {
                hi = p.alpha;
            } else {
                lo = p.alpha;
            }
            let newton = if p.d2 > 0.0 {
                p.alpha - p.d1 / p.d2
            } else {
                f64::NAN
            };
            let alpha = if newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            // A Newton step that no longer moves alpha: the root to rounding (the derivative
            // itself cannot reach 1e-13 where stiff rows cancel in it).
            if hi - lo <= 1e-15 * hi || (alpha - p.alpha).abs() <= 1e-12 * p.alpha {
                break;
            }
            p = eval(alpha);
            keep(&mut best, p);
        }
        (best.alpha > 0.0).then_some(best)
    }
}

/// Entries of the gradient per block of accumulators ([`Newton::gradient_blocked`]): eight
/// doubles, four SSE2 registers (two AVX ones).
const GRAD_LANES: usize = 8;

/// The parts of the line function that do not depend on the switching rows.
#[derive(Debug, Clone, Copy)]
struct LineFixed {
    /// `dir' H dir`.
    dhd: f64,
    /// `dir' (H z + f)`.
    gd: f64,
    /// The penalty `sum w max(0, s)^2` at `alpha = 0`.
    pen0: f64,
    /// Rows active for every `alpha >= 0`: `sum w s^2`, `sum w s t`, `sum w t^2`.
    c0: f64,
    c1: f64,
    c2: f64,
    /// Blocks of four rows the pass went over with one test, and the rows it classified
    /// that neither switch nor passed the cap (the piece's refund).
    skipped: usize,
    plain: usize,
}

/// `out = H v` for the symmetric `k x k` row-major `h` (as a sum of its rows, axpys).
fn sym_mul(h: &[f64], k: usize, v: &[f64], out: &mut [f64]) {
    out.iter_mut().for_each(|o| *o = 0.0);
    cols_mul_add(h, k, v, out);
}

/// Column blocks of [`Newton`]'s switching-row buffer (`s`, `t`, `w`, `w t`, `w t t`).
const SW_COLS: usize = 5;

/// The line search's switching rows by columns (each `n` long): contiguous lanes for the
/// evaluation's packed arithmetic (two rows per SSE2 register, four per AVX2 one), and the
/// products `w t` and `w t t` that do not depend on the step formed once per search instead of
/// once per evaluation.
#[derive(Debug, Clone, Copy)]
struct SwitchRows<'a> {
    s: &'a [f64],
    t: &'a [f64],
    w: &'a [f64],
    wt: &'a [f64],
    wtt: &'a [f64],
}

impl<'a> SwitchRows<'a> {
    /// The first `n` rows of the buffer `sw` ([`SW_COLS`] blocks of `rows` entries).
    fn of(sw: &'a [f64], rows: usize, n: usize) -> Self {
        let mut cols = sw
            .chunks_exact(rows.max(1))
            .map(|c| c.get(..n).unwrap_or(&[]));
        let mut next = || cols.next().unwrap_or(&[]);
        let (s, t, w, wt, wtt) = (next(), next(), next(), next(), next());
        let n = [t.len(), w.len(), wt.len(), wtt.len()]
            .iter()
            .fold(s.len(), |n, &l| n.min(l));
        let cut = |c: &'a [f64]| c.get(..n).unwrap_or(&[]);
        Self {
            s: cut(s),
            t: cut(t),
            w: cut(w),
            wt: cut(wt),
            wtt: cut(wtt),
        }
    }
}

/// One switching row's terms at `alpha`: `(w t) m`, `w t t` if active (`v > 0`) and `(w m) m`,
/// with `v = s + alpha t` and `m = max(0, v)`: the products, in the order the sums have always
/// used. The activity selects `w t t` by a bit mask (exactly the value or +0), so that the
/// compiler keeps the lanes' loop branch-free and packed.
#[inline(always)]
fn row_terms(s: f64, t: f64, w: f64, wt: f64, wtt: f64, alpha: f64) -> [f64; 3] {
    let v = s + alpha * t;
    let m = v.max(0.0);
    let on = u64::from(v > 0.0).wrapping_neg();
    [wt * m, f64::from_bits(wtt.to_bits() & on), w * m * m]
}

/// The line evaluation's partial sums before the switching rows: `[d1, d2, penalty]`, each
/// as [even rows' sum, odd rows' sum], the fixed rows' closed form in the even one.
#[inline(always)]
fn line_sums_start(fx: &LineFixed, alpha: f64) -> [[f64; 2]; 3] {
    [
        [alpha * fx.dhd + fx.gd + fx.c1 + alpha * fx.c2, 0.0],
        [fx.dhd + fx.c2, 0.0],
        [fx.c0 + alpha * (2.0 * fx.c1 + alpha * fx.c2), 0.0],
    ]
}

/// The line point at `alpha` from the evaluation's partial sums (even, odd).
#[inline(always)]
fn line_point_of(
    fx: &LineFixed,
    alpha: f64,
    d1: [f64; 2],
    d2: [f64; 2],
    pen: [f64; 2],
) -> LinePoint {
    let (d1, d2, pen) = (d1[0] + d1[1], d2[0] + d2[1], pen[0] + pen[1]);
    let dphi = alpha * (fx.gd + 0.5 * alpha * fx.dhd) + 0.5 * (pen - fx.pen0);
    LinePoint {
        alpha,
        d1,
        d2,
        dphi,
    }
}

/// The line search's evaluation at `alpha`: the fixed rows in closed form, one pass over the
/// switching rows `sw`; `terms` is scratch (`3 n`, n the rows of `sw`).
///
/// Branch-free (the rows' activity along the line is data, so a branch on it mispredicts),
/// in two passes: the rows' terms `(w t) m`, `w t t` if active and `(w m) m` (with
/// `m = max(0, s + alpha t)`: the products and their order the sums have always used) formed
/// side by side into `terms` (four rows per AVX2 register, two per SSE2 one), then added into
/// two partial sums per quantity, the even rows in one, the odd rows in the other, in row order:
/// the same sums and rounding in every build.
#[cfg(target_feature = "avx2")]
#[inline(never)]
fn line_point(sw: &SwitchRows<'_>, terms: &mut [f64], fx: &LineFixed, alpha: f64) -> LinePoint {
    let n = sw.s.len();
    let Some((e1, rest)) = terms.split_at_mut_checked(n) else {
        return LinePoint::nan(alpha);
    };
    let Some((e2, rest)) = rest.split_at_mut_checked(n) else {
        return LinePoint::nan(alpha);
    };
    let Some(ep) = rest.get_mut(..n) else {
        return LinePoint::nan(alpha);
    };
    let rows =
        sw.s.iter()
            .zip(sw.t)
            .zip(sw.w.iter().zip(sw.wt.iter().zip(sw.wtt)));
    let out = e1.iter_mut().zip(e2.iter_mut().zip(ep.iter_mut()));
    for (((s, t), (w, (wt, wtt))), (e1, (e2, ep))) in rows.zip(out) {
        [*e1, *e2, *ep] = row_terms(*s, *t, *w, *wt, *wtt, alpha);
    }
    // [even rows' sum, odd rows' sum] of d1, d2 and the penalty, the three side by side.
    let [mut d1, mut d2, mut pen] = line_sums_start(fx, alpha);
    let (p1, p2, pp) = (e1.chunks_exact(2), e2.chunks_exact(2), ep.chunks_exact(2));
    let last = (
        p1.remainder().first().copied(),
        p2.remainder().first().copied(),
        pp.remainder().first().copied(),
    );
    for (a, (b, c)) in p1.zip(p2.zip(pp)) {
        if let (Ok(a), Ok(b), Ok(c)) = (
            <&[f64; 2]>::try_from(a),
            <&[f64; 2]>::try_from(b),
            <&[f64; 2]>::try_from(c),
        ) {
            d1[0] += a[0];
            d1[1] += a[1];
            d2[0] += b[0];
            d2[1] += b[1];
            pen[0] += c[0];
            pen[1] += c[1];
        }
    }
    // The last row of an odd count is an even one.
    if let (Some(a), Some(b), Some(c)) = last {
        d1[0] += a;
        d2[0] += b;
        pen[0] += c;
    }
    line_point_of(fx, alpha, d1, d2, pen)
}

/// The evaluation above without AVX2 (the default x86-64 build): the same terms and the same
/// sums in the same order, in one pass, two rows at a time (the even row's terms into the
/// first partial sums, the odd row's into the second). With two lanes per register the
/// two-pass form's stores and loads of `terms` cost more than its packing gains (the line
/// evaluations of the worst step: 20,258 -> 18,536 instructions at 0.1 ms, 8,433 -> 7,676 at
/// 1 kHz; docs/beyond.md, "The worst step's kernels at the lean size"); `terms` is unused.
#[cfg(not(target_feature = "avx2"))]
#[inline(never)]
fn line_point(sw: &SwitchRows<'_>, _terms: &mut [f64], fx: &LineFixed, alpha: f64) -> LinePoint {
    // [even rows' sum, odd rows' sum] of d1, d2 and the penalty, the three side by side.
    let [mut d1, mut d2, mut pen] = line_sums_start(fx, alpha);
    let (s, t, w, wt, wtt) = (
        sw.s.chunks_exact(2),
        sw.t.chunks_exact(2),
        sw.w.chunks_exact(2),
        sw.wt.chunks_exact(2),
        sw.wtt.chunks_exact(2),
    );
    let last = (
        s.remainder().first().copied(),
        t.remainder().first().copied(),
        w.remainder().first().copied(),
        wt.remainder().first().copied(),
        wtt.remainder().first().copied(),
    );
    for ((s, t), (w, (wt, wtt))) in s.zip(t).zip(w.zip(wt.zip(wtt))) {
        if let (Ok(s), Ok(t), Ok(w), Ok(wt), Ok(wtt)) = (
            <&[f64; 2]>::try_from(s),
            <&[f64; 2]>::try_from(t),
            <&[f64; 2]>::try_from(w),
            <&[f64; 2]>::try_from(wt),
            <&[f64; 2]>::try_from(wtt),
        ) {
            let a = row_terms(s[0], t[0], w[0], wt[0], wtt[0], alpha);
            let b = row_terms(s[1], t[1], w[1], wt[1], wtt[1], alpha);
            d1[0] += a[0];
            d1[1] += b[0];
            d2[0] += a[1];
            d2[1] += b[1];
            pen[0] += a[2];
            pen[1] += b[2];
        }
    }
    // The last row of an odd count is an even one.
    if let (Some(s), Some(t), Some(w), Some(wt), Some(wtt)) = last {
        let a = row_terms(s, t, w, wt, wtt, alpha);
        d1[0] += a[0];
        d2[0] += a[1];
        pen[0] += a[2];
    }
    line_point_of(fx, alpha, d1, d2, pen)
}

/// The work of deleting position `p` from a `k x k` factor, in instructions (fitted to
/// callgrind counts of `cholesky_delete` for k <= 22, within 10 % for `r >= 1`): the
/// `r = k - 1 - p` rows below move up and take a rank-one update.
fn delete_cost(k: usize, p: usize) -> usize {
    let r = k.saturating_sub(p + 1);
    50 + 100 * r + 11 * r * r + r * p
}

/// The work of factoring rows `from..k`, in instructions (fitted to callgrind counts of
/// `cholesky_rows` and `gather_reduced`): row i costs about `2.25 i^2 + 26 i + 65` to factor
/// and `21 (i + 1)` to gather.
/// The sum over `from..k` in closed form (the same integer as the loop
/// `(from..k).map(|i| (9 * i * i) / 4 + 47 * i + 86).sum()`, which the factorization's every
/// shrink paid for per row; test `refactor_cost_is_the_sum_of_its_rows`).
fn refactor_cost(from: usize, k: usize) -> usize {
    if from >= k {
        return 0;
    }
    refactor_prefix(k) - refactor_prefix(from)
}

/// `sum_{i < n} (floor(9 i^2 / 4) + 47 i + 86)`: `floor(9 i^2 / 4) = 2 i^2 + floor(i^2 / 4)`,
/// with `sum_{i < n} i^2 = (n - 1) n (2n - 1) / 6` and
/// `sum_{i < n} floor(i^2 / 4) = floor((n - 1)(n + 1)(2n - 3) / 24)`.
fn refactor_prefix(n: usize) -> usize {
    if n == 0 {
        return 0;
    }
    let quarters = if n >= 2 {
        (n - 1) * (n + 1) * (2 * n - 3) / 24
    } else {
        0
    };
    (n - 1) * n * (2 * n - 1) / 3 + quarters + 47 * n * (n - 1) / 2 + 86 * n
}

/// Per row of the `rows x nz` matrix `a`, its entry among the rows that are not the exact
/// negation of an earlier one (the primaries) and whether it is such a negation; and the
/// primaries' indices. A zero row is its own primary.
fn mirrored_rows(a: &[f64], nz: usize) -> (Vec<(usize, bool)>, Vec<usize>) {
    let rows: Vec<&[f64]> = a.chunks_exact(nz.max(1)).collect();
    let mut prim: Vec<usize> = Vec::new();
    let mut mirror = Vec::with_capacity(rows.len());
    for (j, rj) in rows.iter().enumerate() {
        let nonzero = rj.iter().any(|&v| v != 0.0);
        let of = prim.iter().position(|&i| {
            nonzero
                && rows
                    .get(i)
                    .is_some_and(|ri| ri.iter().zip(rj.iter()).all(|(x, y)| *x == -*y))
        });
        match of {
            Some(p) => mirror.push((p, true)),
            None => {
                mirror.push((prim.len(), false));
                prim.push(j);
            }
        }
    }
    (mirror, prim)
}

/// The per-row map of [`mirrored_rows`] as runs `(first row, first entry, length, negated)`
/// of rows whose entries are consecutive with the same sign.
fn runs_of(mirror: &[(usize, bool)]) -> Vec<(usize, usize, usize, bool)> {
    let mut runs: Vec<(usize, usize, usize, bool)> = Vec::new();
    for (row, &(k, neg)) in mirror.iter().enumerate() {
        if let Some(last) = runs.last_mut() {
            if last.3 == neg && last.0 + last.2 == row && last.1 + last.2 == k {
                last.2 += 1;
                continue;
            }
        }
        runs.push((row, k, 1, neg));
    }
    runs
}

/// `dst = src` over the common length (flags).
fn copy_common_bool(dst: &mut [bool], src: &[bool]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = *s;
    }
}

#[cfg(test)]
mod solver_tests {

    #[test]
    fn refactor_cost_is_the_sum_of_its_rows() {
        for k in 0..200usize {
            for from in 0..=k + 1 {
                let sum: usize = (from..k).map(|i| (9 * i * i) / 4 + 47 * i + 86).sum();
                assert_eq!(refactor_cost(from, k), sum, "from {from}, k {k}");
            }
        }
    }
    use super::*;

    /// A 6-variable problem: `H` diagonally dominant, rows 0..3 and their exact negations
    /// (rows 4..7, in another order), one row of its own.
    fn problem() -> (Vec<f64>, Vec<f64>, usize) {
        let nz = 6;
        let h: Vec<f64> = (0..nz * nz)
            .map(|e| {
                let (p, q) = (e / nz, e % nz);
                if p == q {
                    4.0 + p as f64
                } else {
                    0.3 / (1.0 + (p + q) as f64)
                }
            })
            .collect();
        let base = [
            [1.0, -0.5, 0.25, 0.0, 2.0, -1.5],
            [0.0, 3.0, -0.7, 1.1, 0.0, 0.4],
            [0.9, 0.0, 0.0, -2.2, 0.6, 0.0],
        ];
        let mut a = Vec::new();
        for r in &base {
            a.extend_from_slice(r);
        }
        for r in [&base[1], &base[0], &base[2]] {
            a.extend(r.iter().map(|v| -v));
        }
        a.extend_from_slice(&[0.5, 0.5, -0.5, 0.5, 0.0, 1.0]);
        (h, a, nz)
    }

    #[test]
    fn mirrored_rows_take_the_negated_product_bit_for_bit() {
        let (h, a, nz) = problem();
        let rows = a.len() / nz;
        let mut n = Newton::new(&h, &a, &alloc::vec![1.0; rows], nz).unwrap();
        assert_eq!(n.n_prim, 4);
        n.dir = alloc::vec![0.3, -1.7, 2.5e-3, 0.0, 11.0, -0.25];
        n.rows_times_dir();
        let mut full = alloc::vec![0.0; rows];
        cols_mul_add(&n.at, rows, &n.dir, &mut full);
        assert_eq!(
            n.t.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            full.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }

    #[test]
    fn shrunk_factor_is_the_reduced_factor() {
        // Fix variables round by round as solve_bounds does (a growing fixed set) and compare
        // the factor shrink_factor leaves with the reduced matrix factored from scratch.
        let (h, a, nz) = problem();
        let rows = a.len() / nz;
        let mut n = Newton::new(&h, &a, &alloc::vec![2.0; rows], nz).unwrap();
        // Rows 0, 2 and 6 active: mfull = H + 2 (a0 a0' + a2 a2' + a6 a6').
        n.s = (0..rows)
            .map(|i| if [0, 2, 6].contains(&i) { 1.0 } else { -1.0 })
            .collect();
        n.sync_newton_matrix();
        for order in [[0usize, 1, 5, 2], [5, 4, 0, 3], [1, 2, 3, 4]] {
            n.fixed.iter_mut().for_each(|f| *f = false);
            n.factored = false;
            assert!(n.factor_reduced());
            for &j in &order {
                n.fixed[j] = true;
                assert!(n.factor_reduced());
                let k = n.n_free;
                let free = &n.free[..k];
                assert!(free.windows(2).all(|w| w[0] > w[1]), "last first");
                let mut r = alloc::vec![0.0; k * k];
                for (p, &i) in free.iter().enumerate() {
                    for (q, &l) in free.iter().enumerate().take(p + 1) {
                        let (hi, lo) = if i >= l { (i, l) } else { (l, i) };
                        r[p * k + q] = n.mfull[hi * (hi + 1) / 2 + lo];
                    }
                }
                assert!(cholesky(&mut r, k));
                for p in 0..k {
                    for q in 0..=p {
                        let (x, y) = (n.m[p * nz + q], r[p * k + q]);
                        assert!((x - y).abs() <= 1e-12 * y.abs().max(1.0), "{order:?} {j}");
                    }
                }
            }
        }
    }

    /// A deterministic pseudo-random sequence in [-1, 1) (no dependency in the core's tests).
    fn noise(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// `problem()`'s H with `rows` random rows.
    fn random_rows(rows: usize, seed: &mut u64) -> (Vec<f64>, Vec<f64>, usize) {
        let (h, _, nz) = problem();
        let a = (0..rows * nz).map(|_| noise(seed)).collect();
        (h, a, nz)
    }

    /// A bounds-solver problem on `rows` random rows of weight `mu`, every variable in
    /// `[-0.4, 0.3]`: the solver, its variables and its rows.
    fn boxed_problem(rows: usize, mu: f64, seed: &mut u64) -> (Newton, usize, usize) {
        let (mut n, nz, rows) = random_problem(rows, mu, seed);
        n.set_bounds(&alloc::vec![-0.4; nz], &alloc::vec![0.3; nz]);
        (n, nz, rows)
    }

    /// A solver on `rows` random rows of weight `mu` (no bounds): the solver, its variables
    /// and its rows.
    fn random_problem(rows: usize, mu: f64, seed: &mut u64) -> (Newton, usize, usize) {
        let (h, a, nz) = random_rows(rows, seed);
        let rows = a.len() / nz;
        let n = Newton::new(&h, &a, &alloc::vec![mu; rows], nz).unwrap();
        (n, nz, rows)
    }

    #[test]
    fn blocked_gradient_is_the_axpy_gradient_bit_for_bit() {
        // 13 variables (two blocks of accumulators): the same gradient as the axpy per row.
        let mut seed = 5u64;
        for nz in [9usize, 13, 16] {
            let h: Vec<f64> = (0..nz * nz)
                .map(|e| if e / nz == e % nz { 4.0 } else { 0.01 })
                .collect();
            let rows = 60;
            let a: Vec<f64> = (0..rows * nz).map(|_| noise(&mut seed)).collect();
            let mut n = Newton::new(&h, &a, &alloc::vec![7.0; rows], nz).unwrap();
            assert_eq!(n.a_stride, 16);
            for _ in 0..10 {
                n.s = (0..rows).map(|_| noise(&mut seed)).collect();
                n.w = (0..rows).map(|_| 1e3 * noise(&mut seed).abs()).collect();
                n.hz = (0..nz).map(|_| noise(&mut seed)).collect();
                n.gradient();
                let blocked = n.grad.clone();
                n.gradient_axpy();
                assert_eq!(
                    blocked.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    n.grad.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                );
            }
        }
    }

    /// The classification row by row (the pass before the blocks of four): fixed part,
    /// switching rows compacted, reach.
    fn line_fixed_rows(n: &Newton, span: f64, cap: usize) -> ([f64; 3], Vec<[f64; 5]>, f64) {
        let (mut pen0, mut c1, mut c2) = (0.0f64, 0.0f64, 0.0f64);
        let mut sw = Vec::new();
        let mut reach = span;
        for ((&si, &ti), &wi) in n.s.iter().zip(&n.t).zip(&n.w) {
            if si > 0.0 {
                pen0 += wi * si * si;
            }
            let at_end = si + span * ti;
            let on_at_0 = si > 0.0 || (si == 0.0 && ti > 0.0);
            if on_at_0 && at_end >= 0.0 {
                c1 += wi * si * ti;
                c2 += wi * ti * ti;
            } else if on_at_0 || at_end > 0.0 {
                if sw.len() >= cap {
                    let kink = -si / ti;
                    let after = kink <= BREAK_SNAP * span;
                    if (on_at_0 && !after) || (after && ti > 0.0) {
                        c1 += wi * si * ti;
                        c2 += wi * ti * ti;
                    }
                    if !after {
                        reach = reach.min(kink);
                    }
                } else {
                    let p = wi * ti;
                    sw.push([si, ti, wi, p, p * ti]);
                }
            }
        }
        ([pen0, c1, c2], sw, reach.min(span))
    }

    #[test]
    fn blocked_classification_is_the_row_pass_bit_for_bit() {
        // Rows of every kind (inactive over the span, active, switching, at 0, NaN), runs of
        // inactive blocks among them and a remainder (161 rows): the same fixed part, the same
        // switching rows in the same order and the same reach, bit for bit, with and without
        // the switching cap.
        let mut seed = 11u64;
        let (mut n, _, rows) = random_problem(161, 3.0, &mut seed);
        for trial in 0..40 {
            let (mut s, mut t) = (Vec::new(), Vec::new());
            for i in 0..rows {
                let (u, v) = (noise(&mut seed), noise(&mut seed));
                let (si, ti) = match (i / 8 + trial) % 5 {
                    // Inactive all along, now and then with one row active at 0 and a NaN
                    // direction alone in its block (to be kept).
                    0 | 1 if i % 13 == 0 => (u.abs(), f64::NAN),
                    0 | 1 => (-1.0 - u.abs(), -v.abs()),
                    2 => (u, v),
                    3 => (if i % 3 == 0 { 0.0 } else { -0.1 * u.abs() }, v),
                    _ if i % 7 == 0 => (f64::NAN, -v.abs()),
                    _ if i % 11 == 0 => (u, f64::NAN),
                    _ => (u.abs(), -v.abs()),
                };
                s.push(si);
                t.push(ti);
            }
            n.s = s;
            n.t = t;
            n.w = (0..rows).map(|_| 1.0 + noise(&mut seed).abs()).collect();
            for cap in [usize::MAX, 48, 3] {
                let span = 0.5 + noise(&mut seed).abs();
                let (fx, n_sw, reach) = n.line_fixed::<true>(span, cap);
                let (want, sw, want_reach) = line_fixed_rows(&n, span, cap);
                let got = [fx.pen0, fx.c1, fx.c2];
                for (g, w) in got.iter().zip(&want) {
                    assert_eq!(
                        g.to_bits(),
                        w.to_bits(),
                        "trial {trial} cap {cap}: {got:?} {want:?}"
                    );
                }
                assert_eq!(
                    reach.to_bits(),
                    want_reach.to_bits(),
                    "trial {trial} cap {cap}"
                );
                assert_eq!(n_sw, sw.len(), "trial {trial} cap {cap}");
                for (k, row) in sw.iter().enumerate() {
                    for (c, v) in row.iter().enumerate() {
                        assert_eq!(
                            n.sw[c * rows + k].to_bits(),
                            v.to_bits(),
                            "trial {trial} row {k}"
                        );
                    }
                }
            }
        }
    }

    /// The callgrind cases' loop: 100 calls of a kernel (`f` returns one of its results), their
    /// sum kept finite so that the calls are not optimized away.
    fn hundred_calls(mut f: impl FnMut() -> f64) {
        let sum: f64 = (0..100).map(|_| f()).sum();
        assert!(sum.is_finite());
    }

    /// The classification's worst case for the bound (`work_bound`'s `line_fixed_cost`):
    /// 160 rows, every one switching, 112 past the cap; 100 calls, to be counted under
    /// callgrind (`--toggle-collect='*line_fixed_worst_case*'`, docs/beyond.md, "The path
    /// search's pieces after the carried fixed set").
    #[test]
    #[ignore = "an instruction count under callgrind"]
    fn line_fixed_worst_case() {
        let mut seed = 13u64;
        let (mut n, _, rows) = random_problem(160, 3.0, &mut seed);
        let span = 2.0;
        n.s = (0..rows).map(|_| 1.0 + noise(&mut seed).abs()).collect();
        n.t =
            n.s.iter()
                .map(|si| -si / span * (1.5 + noise(&mut seed).abs()))
                .collect();
        hundred_calls(|| {
            let (fx, n_sw, reach) =
                n.line_fixed::<false>(core::hint::black_box(span), MAX_SWITCHING);
            assert_eq!(n_sw, MAX_SWITCHING);
            fx.c1 + reach
        });
    }

    /// The classification's best case (every block passed over with its one test): 160 rows,
    /// every one inactive over the span; 100 calls under callgrind
    /// (`--toggle-collect='*line_fixed_skipped_case*'`): what a skipped block costs, the
    /// refund of `charge::piece_refund` (docs/beyond.md, "A bound that fits 20 us").
    #[test]
    #[ignore = "an instruction count under callgrind"]
    fn line_fixed_skipped_case() {
        let mut seed = 13u64;
        let (mut n, _, rows) = random_problem(160, 3.0, &mut seed);
        let span = 2.0;
        n.s = (0..rows).map(|_| -1.0 - noise(&mut seed).abs()).collect();
        n.t = (0..rows).map(|_| -noise(&mut seed).abs()).collect();
        hundred_calls(|| {
            let (fx, n_sw, reach) = n.line_fixed::<false>(core::hint::black_box(span), 48);
            assert_eq!(n_sw, 0);
            fx.c1 + reach
        });
    }

    /// The callgrind cases' problem: 13 variables (the lean design's), 160 dense random rows
    /// (none mirrored), a diagonally dominant `H`; returns the solver, `nz` and the rows.
    fn dense_newton(seed: &mut u64) -> (Newton, usize, usize) {
        let (nz, rows) = (13, 160);
        let h: Vec<f64> = (0..nz * nz)
            .map(|e| if e / nz == e % nz { 4.0 } else { 0.01 })
            .collect();
        let a: Vec<f64> = (0..rows * nz).map(|_| noise(seed)).collect();
        let n = Newton::new(&h, &a, &alloc::vec![7.0; rows], nz).unwrap();
        (n, nz, rows)
    }

    /// The gradient at 13 variables (the blocked kernel) over 160 rows, every row active
    /// (`gradient_all_active`) or none (`gradient_none_active`); 100 calls each under
    /// callgrind (`--toggle-collect='*gradient_*_active*'`): `charge::gradient`'s shape.
    fn gradient_case(active: bool) {
        let mut seed = 5u64;
        let (mut n, nz, rows) = dense_newton(&mut seed);
        let sign = if active { 1.0 } else { -1.0 };
        n.s = (0..rows)
            .map(|_| sign * (0.1 + noise(&mut seed).abs()))
            .collect();
        n.w = alloc::vec![7.0; rows];
        n.hz = (0..nz).map(|_| noise(&mut seed)).collect();
        hundred_calls(|| {
            core::hint::black_box(&mut n).gradient();
            n.grad[0]
        });
    }

    /// The classification with every row active over the whole span (every block kept, no
    /// row switching): 160 rows, 100 calls under callgrind
    /// (`--toggle-collect='*Newton::line_fixed'`): what a kept row that does not switch
    /// costs (`charge::piece_refund`).
    #[test]
    #[ignore = "an instruction count under callgrind"]
    fn line_fixed_active_case() {
        let mut seed = 13u64;
        let (mut n, _, rows) = random_problem(160, 3.0, &mut seed);
        let span = 2.0;
        n.s = (0..rows).map(|_| 1.0 + noise(&mut seed).abs()).collect();
        n.t = (0..rows).map(|_| 0.1 * noise(&mut seed)).collect();
        hundred_calls(|| {
            let (fx, n_sw, reach) = n.line_fixed::<false>(core::hint::black_box(span), 48);
            assert_eq!(n_sw, 0);
            fx.c1 + reach
        });
    }

    /// `A dir` over 160 primary rows (no mirrored ones) of 13 variables, every direction entry
    /// nonzero; 100 calls under callgrind (`--toggle-collect='*Newton::rows_times_dir'`):
    /// `charge::path`'s product term.
    #[test]
    #[ignore = "an instruction count under callgrind"]
    fn rows_times_dir_dense() {
        let mut seed = 9u64;
        let (mut n, nz, rows) = dense_newton(&mut seed);
        assert_eq!(n.n_prim, rows);
        n.dir = (0..nz).map(|_| 0.5 + noise(&mut seed).abs()).collect();
        hundred_calls(|| {
            core::hint::black_box(&mut n).rows_times_dir();
            n.t[0]
        });
    }

    #[test]
    #[ignore = "an instruction count under callgrind"]
    fn gradient_all_active() {
        gradient_case(true);
    }

    #[test]
    #[ignore = "an instruction count under callgrind"]
    fn gradient_none_active() {
        gradient_case(false);
    }

    #[test]
    fn capped_line_is_exact_up_to_its_reach() {
        // Many switching rows, a cap of 3: the capped classification's line function equals
        // the uncapped one on [0, reach], and reach is the first kink of a row left out.
        let mut seed = 7u64;
        let (mut n, nz, rows) = random_problem(40, 3.0, &mut seed);
        for trial in 0..20 {
            n.s = (0..rows).map(|_| noise(&mut seed)).collect();
            n.dir = (0..nz).map(|_| noise(&mut seed)).collect();
            n.hz = (0..nz).map(|_| noise(&mut seed)).collect();
            sym_mul(&n.h, nz, &n.dir, &mut n.hdir);
            n.rows_times_dir();
            let span = 2.0;
            let (fx_all, n_all, reach_all) = n.line_fixed::<true>(span, usize::MAX);
            assert_eq!(reach_all, span);
            let sw_all: Vec<f64> = n.sw.clone();
            let (fx_cap, n_cap, reach) = n.line_fixed::<true>(span, 3);
            let sw_cap: Vec<f64> = n.sw.clone();
            assert!(n_all > 3, "trial {trial}: {n_all} switching rows");
            assert_eq!(n_cap, 3);
            // The first kink of the switching rows after the first three.
            let mut kinks = Vec::new();
            for (si, ti) in n.s.iter().zip(&n.t) {
                let on0 = *si > 0.0 || (*si == 0.0 && *ti > 0.0);
                let end = si + span * ti;
                if !(on0 && end >= 0.0) && (on0 || end > 0.0) {
                    kinks.push(-si / ti);
                }
            }
            let first_out = kinks[3..].iter().fold(f64::INFINITY, |m, &k| m.min(k));
            assert_eq!(reach, first_out.min(span));
            assert!(reach > 0.0);
            let mut terms = alloc::vec![0.0; 3 * rows];
            for q in 0..=8 {
                let alpha = reach * q as f64 / 8.0;
                let all = line_point(
                    &SwitchRows::of(&sw_all, rows, n_all),
                    &mut terms,
                    &fx_all,
                    alpha,
                );
                let cap = line_point(
                    &SwitchRows::of(&sw_cap, rows, n_cap),
                    &mut terms,
                    &fx_cap,
                    alpha,
                );
                // At reach itself (a kink) the slope d2 is one-sided: d1 and dphi only.
                let d2 = if q < 8 { (all.d2, cap.d2) } else { (0.0, 0.0) };
                for (x, y) in [(all.d1, cap.d1), d2, (all.dphi, cap.dphi)] {
                    assert!(
                        (x - y).abs() <= 1e-12 * (1.0 + x.abs()),
                        "trial {trial} at {alpha} (reach {reach}, q {q}): {all:?} vs {cap:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn capped_bounds_solver_descends_and_converges() {
        // 400 rows (more switching rows than MAX_SWITCHING), box bounds: from the same start,
        // each further iteration never raises the objective, the iterate stays in the box, and
        // enough iterations reach the minimizer (a projected gradient at rounding level).
        let mut seed = 11u64;
        let (mut base, nz, rows) = boxed_problem(400, 50.0, &mut seed);
        for trial in 0..10 {
            base.f = (0..nz).map(|_| 4.0 * noise(&mut seed)).collect();
            base.b = (0..rows).map(|_| 0.1 * noise(&mut seed)).collect();
            base.z = (0..nz).map(|_| 0.3 * noise(&mut seed)).collect();
            let mut last = f64::INFINITY;
            for it in 1..=6 {
                let mut n = base.clone();
                let (phi, _, _) = n.solve_bounds(it, 30, NO_WORK_BUDGET);
                assert!(phi <= last, "trial {trial}: {phi} after {it} > {last}");
                assert!(n.z.iter().all(|v| (-0.4..=0.3).contains(v)));
                let again = n.evaluate();
                assert!(
                    (again - phi).abs() <= 1e-9 * (1.0 + phi.abs()),
                    "{again} vs {phi}"
                );
                last = phi;
            }
            let mut n = base.clone();
            let (_, _, status) = n.solve_bounds(300, 30, NO_WORK_BUDGET);
            assert_eq!(status, CommandStatus::Converged, "trial {trial}");
            n.evaluate();
            n.gradient();
            for ((g, z), (lo, hi)) in n.grad.iter().zip(&n.z).zip(n.lo.iter().zip(&n.hi)) {
                let free = (*z > *lo || *g < 0.0) && (*z < *hi || *g > 0.0);
                assert!(
                    !free || g.abs() <= 1e-6,
                    "trial {trial}: gradient {g} at {z}"
                );
            }
        }
    }

    #[test]
    fn carried_fixed_set_reaches_the_minimizer() {
        // One solver over a sequence of problems, as the governor runs it: each solve starts
        // from the last one's iterate and carried fixed set. Every other problem negates the
        // cost's linear term, so that variables carried at a bound then have gradients into the
        // box: no solve may claim convergence short of the minimizer (a projected gradient at
        // rounding level), and each reaches the objective of a solve without a carry.
        let mut seed = 23u64;
        let (base, nz, rows) = boxed_problem(60, 2.0, &mut seed);
        let mut n = base.clone();
        let mut f: Vec<f64> = (0..nz).map(|_| 40.0 * noise(&mut seed)).collect();
        let mut carried_any = false;
        for trial in 0..12 {
            if trial % 2 == 1 {
                f.iter_mut().for_each(|v| *v = -*v);
            } else {
                f = (0..nz).map(|_| 40.0 * noise(&mut seed)).collect();
            }
            let b: Vec<f64> = (0..rows).map(|_| 0.1 * noise(&mut seed)).collect();
            carried_any |= n.carry.iter().any(|c| *c);
            copy_common(&mut n.f, &f);
            copy_common(&mut n.b, &b);
            let (phi, _, status) = n.solve_bounds(300, 30, NO_WORK_BUDGET);
            assert_eq!(status, CommandStatus::Converged, "trial {trial}");
            let mut fresh = base.clone();
            copy_common(&mut fresh.f, &f);
            copy_common(&mut fresh.b, &b);
            let (phi_fresh, _, _) = fresh.solve_bounds(300, 30, NO_WORK_BUDGET);
            assert!(
                (phi - phi_fresh).abs() <= 1e-9 * (1.0 + phi_fresh.abs()),
                "trial {trial}: {phi} vs {phi_fresh} without a carry"
            );
            let mut check = n.clone();
            check.evaluate();
            check.gradient();
            for ((g, z), (lo, hi)) in check
                .grad
                .iter()
                .zip(&check.z)
                .zip(check.lo.iter().zip(&check.hi))
            {
                let free = (*z > *lo || *g < 0.0) && (*z < *hi || *g > 0.0);
                assert!(
                    !free || g.abs() <= 1e-6,
                    "trial {trial}: gradient {g} at {z}"
                );
            }
        }
        assert!(carried_any, "no solve started with a carried set");
    }

    #[test]
    fn budget_stopped_solve_is_no_worse_and_in_its_box() {
        // The 400-row problem at work budgets from nothing to more than the solve needs: the
        // charged total never passes the budget, the answer is in the box and no worse than
        // the start, a budget-stopped solve says so, and with a budget the solve never
        // reaches the answer is the unbudgeted one, bit for bit.
        let mut seed = 23u64;
        let (mut base, nz, rows) = boxed_problem(400, 50.0, &mut seed);
        let mut stopped = 0;
        for trial in 0..10 {
            base.f = (0..nz).map(|_| 4.0 * noise(&mut seed)).collect();
            base.b = (0..rows).map(|_| 0.1 * noise(&mut seed)).collect();
            base.z = (0..nz).map(|_| 0.3 * noise(&mut seed)).collect();
            let mut start = base.clone();
            let phi0 = start.evaluate();
            let mut free = base.clone();
            let (phi_free, it_free, st_free) = free.solve_bounds(6, 30, NO_WORK_BUDGET);
            let needed: u32 = free.work_charged().iter().sum();
            assert!(needed > 0);
            let mut budget = 0u32;
            while budget <= needed + 1000 {
                let mut n = base.clone();
                let (phi, it, status) = n.solve_bounds(6, 30, budget);
                let charged: u32 = n.work_charged().iter().sum();
                assert!(charged <= budget, "trial {trial}: {charged} > {budget}");
                assert!(n.z.iter().all(|v| (-0.4..=0.3).contains(v)));
                assert!(phi <= phi0, "trial {trial} at {budget}: {phi} > {phi0}");
                let again = n.evaluate();
                assert!(
                    (again - phi).abs() <= 1e-9 * (1.0 + phi.abs()),
                    "{again} vs {phi}"
                );
                if n.out_of_work {
                    stopped += 1;
                    assert_eq!(status, CommandStatus::Budget);
                } else {
                    assert_eq!(charged, needed);
                    assert_eq!(
                        (phi.to_bits(), it, status),
                        (phi_free.to_bits(), it_free, st_free)
                    );
                    assert!(n
                        .z
                        .iter()
                        .zip(&free.z)
                        .all(|(x, y)| x.to_bits() == y.to_bits()));
                }
                budget += 1 + needed / 97;
            }
        }
        assert!(stopped > 100, "{stopped} budget-stopped solves");
    }
}
