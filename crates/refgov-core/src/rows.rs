//! The constraint rows `h_{l,i} x + g_{l,i} r <= m_l` of the maximal output admissible set
//! (paper eq. (18)-(19)) in a layout made for one tight pass per sample.
//!
//! For a given state x the rows admit the constant references in one interval
//! `R(x) = [lo, hi]`: a row with `g > 0` bounds r from above by `(m - h x) / g`, one with
//! `g < 0` from below, and one with `g = 0` is a plain feasibility check `h x <= m`.
//! Every policy of the governor (sign-aware alpha, the literal eq. (22), the fallbacks) is
//! cheap arithmetic on a few numbers this pass returns, so the pass is the only O(rows) work.
//!
//! Layout: rows with `g != 0` are divided by `|g|` (so no division is needed per sample) and
//! split by the sign of g; each group is stored in blocks of [`BLOCK`] rows, column-major inside
//! the block (`h'[0][0..B], .., h'[n-1][0..B], m'[0..B]`), so the inner loop is a fixed-width
//! multiply-add over contiguous memory that the compiler vectorizes. A partial last block is
//! padded by repeating its last row, which leaves every min and max unchanged.
//!
//! Symmetric limits (`|u| <= u_lim`: each +u row has a -u partner with exactly negated h and
//! g) are detected and stored once per pair, so one product `h' x` serves both rows, with the
//! same per-row arithmetic (benches/tests/scan_exact.rs checks it bit for bit).

use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, Error};
use crate::real::Real;

/// Rows per block of the scan layout.
pub const BLOCK: usize = 8;

/// One group of rows in block layout: the slacks `m' - h' x` are what the scan reduces.
#[derive(Debug, Clone, Default)]
struct Group<T> {
    data: Vec<T>,
}

impl<T: Real> Group<T> {
    fn new(n: usize, rows: &[(Vec<T>, T)]) -> Self {
        let blocks = rows.len().div_ceil(BLOCK);
        let mut data = Vec::with_capacity(blocks * (n + 1) * BLOCK);
        for b in 0..blocks {
            let pick = |t: usize| &rows[(b * BLOCK + t).min(rows.len() - 1)];
            for j in 0..n {
                data.extend((0..BLOCK).map(|t| pick(t).0[j]));
            }
            data.extend((0..BLOCK).map(|t| pick(t).1));
        }
        Self { data }
    }

    /// `(min, max)` over the group's rows of the slack `m' - h' x`; `(inf, -inf)` when empty.
    #[inline]
    fn slack_range(&self, n: usize, x: &[T]) -> (T, T) {
        // Most sets have no g = 0 rows: skip the empty group's folds.
        if self.data.is_empty() {
            return (T::INFINITY, T::NEG_INFINITY);
        }
        let (mn, mx) = slack_kernel(&self.data, n, x);
        (fold_min(&mn), fold_max(&mx))
    }

    /// The benchmark floor: `h' x` for every row and nothing else (the minimum is returned so
    /// the work cannot be optimized away).
    #[inline]
    fn floor(&self, n: usize, x: &[T]) -> T {
        fold_min(&floor_kernel(&self.data, n, 1, x))
    }
}

/// Rows that come in exact pairs `(h', m'_+)`, `(-h', m'_-)` (a g > 0 row and a g < 0 row
/// whose normalized h are exact negatives, as `|u| <= u_lim` gives for every i). Block layout
/// `h'[0][0..B], .., h'[n-1][0..B], m'_+[0..B], m'_-[0..B]`: one product `h' x` serves both
/// rows, and `m'_- - (-h') x` is computed as `m'_- + h' x`, which is the same IEEE operation,
/// so the slacks equal those of scanning the two rows separately (pairs are matched by value,
/// so an entry may be +0 in one row and +0 rather than -0 in the other: only the sign of an
/// exactly zero slack could differ, and min/max never specified which zero they return).
#[derive(Debug, Clone, Default)]
struct PairGroup<T> {
    data: Vec<T>,
}

impl<T: Real> PairGroup<T> {
    /// Pairs `pos[k]` with `neg[k]` if every such pair is an exact negation; `None` otherwise
    /// (then the rows stay in separate groups).
    fn new(n: usize, pos: &[(Vec<T>, T)], neg: &[(Vec<T>, T)]) -> Option<Self> {
        let paired = !pos.is_empty()
            && pos.len() == neg.len()
            && pos
                .iter()
                .zip(neg)
                .all(|(p, q)| p.0.iter().zip(&q.0).all(|(&a, &b)| -a == b));
        if !paired {
            return None;
        }
        let blocks = pos.len().div_ceil(BLOCK);
        let mut data = Vec::with_capacity(blocks * (n + 2) * BLOCK);
        for b in 0..blocks {
            // Padding repeats the last pair, as in [`Group`]: min and max are unchanged.
            let k = |t: usize| (b * BLOCK + t).min(pos.len() - 1);
            for j in 0..n {
                data.extend((0..BLOCK).map(|t| pos[k(t)].0[j]));
            }
            data.extend((0..BLOCK).map(|t| pos[k(t)].1));
            data.extend((0..BLOCK).map(|t| neg[k(t)].1));
        }
        Some(Self { data })
    }

    /// `((min, max) of the g > 0 slacks, (min, max) of the g < 0 slacks)`.
    #[inline]
    fn slack_ranges(&self, n: usize, x: &[T]) -> ((T, T), (T, T)) {
        let (pmn, pmx, nmn, nmx) = pair_kernel(&self.data, n, x);
        ((pmn, pmx), (nmn, nmx))
    }

    /// The floor on this layout: `h' x` once per pair (the product both rows share).
    #[inline]
    fn floor(&self, n: usize, x: &[T]) -> T {
        fold_min(&floor_kernel(&self.data, n, 2, x))
    }
}

#[inline]
fn fold_min<T: Real>(v: &[T; BLOCK]) -> T {
    v.iter().fold(T::INFINITY, |a, &b| a.min(b))
}

#[inline]
fn fold_max<T: Real>(v: &[T; BLOCK]) -> T {
    v.iter().fold(T::NEG_INFINITY, |a, &b| a.max(b))
}

/// Per-lane `(min, max)` of `m' - h' x` over the blocks of a [`Group`].
///
/// Like every kernel here it is written so that the optimizer can see that no index is out of
/// bounds (fixed-width arrays, `chunks_exact`, `split_last_chunk`, `zip` with x): the step
/// must not be able to panic, which `refgov-capi --features no-panic` checks at link time
/// (docs/capi.md). The fallbacks (`else` branches) are unreachable for a layout built by
/// [`Group::new`] and only stand in for the panics.
#[inline]
fn slack_kernel<T: Real>(data: &[T], n: usize, x: &[T]) -> ([T; BLOCK], [T; BLOCK]) {
    let mut mn = [T::INFINITY; BLOCK];
    let mut mx = [T::NEG_INFINITY; BLOCK];
    let Some(len) = block_len(n, 1) else {
        return (mn, mx);
    };
    for block in data.chunks_exact(len) {
        let Some((h, m)) = block.split_last_chunk::<BLOCK>() else {
            continue;
        };
        let mut acc = *m;
        for (hj, &xj) in h.chunks_exact(BLOCK).zip(x) {
            let Ok(hj) = <&[T; BLOCK]>::try_from(hj) else {
                continue;
            };
            for t in 0..BLOCK {
                acc[t] -= hj[t] * xj;
            }
        }
        for t in 0..BLOCK {
            // Comparisons rather than f64::min: they compile to plain min/max instructions.
            mn[t] = if acc[t] < mn[t] { acc[t] } else { mn[t] };
            mx[t] = if acc[t] > mx[t] { acc[t] } else { mx[t] };
        }
    }
    (mn, mx)
}

/// Entries per block of `n` h-columns and `extra` m-columns, `None` on overflow. Checked
/// arithmetic (not `(n + extra) * BLOCK`) tells the optimizer that the stride is nonzero and
/// that the block splits below stay in bounds, which removes their panic paths.
#[inline(always)]
fn block_len(n: usize, extra: usize) -> Option<usize> {
    n.checked_add(extra)?
        .checked_mul(BLOCK)
        .filter(|&len| len != 0)
}

/// Running lanes of the pair kernel: two (one SSE2 register per quantity), so that the eight
/// accumulators and the four running extremes fit in the sixteen vector registers.
const LANES: usize = 2;

#[inline(always)]
fn lt<T: Real>(a: T, b: T) -> T {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn gt<T: Real>(a: T, b: T) -> T {
    if a > b {
        a
    } else {
        b
    }
}

/// `(min, max)` of the g > 0 slacks and of the g < 0 slacks over the blocks of a [`PairGroup`].
/// Small state dimensions (the usual stage + PID loops) get a copy with the state loop unrolled
/// at compile time, which removes the per-block loop overhead of the general version.
#[inline]
fn pair_kernel<T: Real>(data: &[T], n: usize, x: &[T]) -> (T, T, T, T) {
    macro_rules! fixed {
        ($($k:literal)*) => {
            match n {
                $($k => {
                    // x has n entries (the caller checked its length).
                    if let Ok(x) = <&[T; $k]>::try_from(x) {
                        return pair_kernel_fixed::<T, $k>(data, x);
                    }
                })*
                _ => {}
            }
        };
    }
    fixed!(1 2 3 4 5 6 7 8);
    pair_kernel_dyn(data, n, x)
}

#[inline(always)]
fn pair_kernel_fixed<T: Real, const N: usize>(data: &[T], x: &[T; N]) -> (T, T, T, T) {
    let mut pmn = [T::INFINITY; LANES];
    let mut pmx = [T::NEG_INFINITY; LANES];
    let mut nmn = [T::INFINITY; LANES];
    let mut nmx = [T::NEG_INFINITY; LANES];
    // The block's length is the constant (N + 2) * BLOCK, so the optimizer removes every
    // bounds check of these constant ranges (and unrolls the state loop).
    for block in data.chunks_exact((N + 2) * BLOCK) {
        let mut ap = [T::ZERO; BLOCK];
        let mut an = [T::ZERO; BLOCK];
        ap.copy_from_slice(&block[N * BLOCK..(N + 1) * BLOCK]);
        an.copy_from_slice(&block[(N + 1) * BLOCK..(N + 2) * BLOCK]);
        for (j, &xj) in x.iter().enumerate() {
            let hj = &block[j * BLOCK..(j + 1) * BLOCK];
            for t in 0..BLOCK {
                let p = hj[t] * xj;
                ap[t] -= p;
                an[t] += p;
            }
        }
        for t in 0..LANES {
            let (a, b) = (&ap, &an);
            pmn[t] = lt(lt(lt(a[t], a[t + 2]), lt(a[t + 4], a[t + 6])), pmn[t]);
            pmx[t] = gt(gt(gt(a[t], a[t + 2]), gt(a[t + 4], a[t + 6])), pmx[t]);
            nmn[t] = lt(lt(lt(b[t], b[t + 2]), lt(b[t + 4], b[t + 6])), nmn[t]);
            nmx[t] = gt(gt(gt(b[t], b[t + 2]), gt(b[t + 4], b[t + 6])), nmx[t]);
        }
    }
    (
        pmn[0].min(pmn[1]),
        pmx[0].max(pmx[1]),
        nmn[0].min(nmn[1]),
        nmx[0].max(nmx[1]),
    )
}

#[inline]
fn pair_kernel_dyn<T: Real>(data: &[T], n: usize, x: &[T]) -> (T, T, T, T) {
    let mut pmn = [T::INFINITY; LANES];
    let mut pmx = [T::NEG_INFINITY; LANES];
    let mut nmn = [T::INFINITY; LANES];
    let mut nmx = [T::NEG_INFINITY; LANES];
    let Some(len) = block_len(n, 2) else {
        return (T::INFINITY, T::NEG_INFINITY, T::INFINITY, T::NEG_INFINITY);
    };
    for block in data.chunks_exact(len) {
        let Some((rest, mneg)) = block.split_last_chunk::<BLOCK>() else {
            continue;
        };
        let Some((h, mp)) = rest.split_last_chunk::<BLOCK>() else {
            continue;
        };
        let (mut ap, mut an) = (*mp, *mneg);
        for (hj, &xj) in h.chunks_exact(BLOCK).zip(x) {
            let Ok(hj) = <&[T; BLOCK]>::try_from(hj) else {
                continue;
            };
            for t in 0..BLOCK {
                let p = hj[t] * xj;
                ap[t] -= p;
                an[t] += p;
            }
        }
        for t in 0..LANES {
            let (a, b) = (&ap, &an);
            pmn[t] = lt(lt(lt(a[t], a[t + 2]), lt(a[t + 4], a[t + 6])), pmn[t]);
            pmx[t] = gt(gt(gt(a[t], a[t + 2]), gt(a[t + 4], a[t + 6])), pmx[t]);
            nmn[t] = lt(lt(lt(b[t], b[t + 2]), lt(b[t + 4], b[t + 6])), nmn[t]);
            nmx[t] = gt(gt(gt(b[t], b[t + 2]), gt(b[t + 4], b[t + 6])), nmx[t]);
        }
    }
    (
        pmn[0].min(pmn[1]),
        pmx[0].max(pmx[1]),
        nmn[0].min(nmn[1]),
        nmx[0].max(nmx[1]),
    )
}

/// Per-lane minimum of `h' x` over blocks of `n` h-columns followed by `extra` m-columns.
#[inline]
fn floor_kernel<T: Real>(data: &[T], n: usize, extra: usize, x: &[T]) -> [T; BLOCK] {
    let mut mn = [T::INFINITY; BLOCK];
    let Some(len) = block_len(n, extra) else {
        return mn;
    };
    for block in data.chunks_exact(len) {
        let mut acc = [T::ZERO; BLOCK];
        let Some(h) = block.get(..n * BLOCK) else {
            continue;
        };
        for (hj, &xj) in h.chunks_exact(BLOCK).zip(x) {
            let Ok(hj) = <&[T; BLOCK]>::try_from(hj) else {
                continue;
            };
            for t in 0..BLOCK {
                acc[t] += hj[t] * xj;
            }
        }
        for t in 0..BLOCK {
            mn[t] = if acc[t] < mn[t] { acc[t] } else { mn[t] };
        }
    }
    mn
}

/// What one pass over the rows says about the state x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval<T = f64> {
    /// Largest lower bound on r (from the rows with `g < 0`); `-inf` if none.
    pub lo: T,
    /// Smallest upper bound on r (from the rows with `g > 0`); `inf` if none.
    pub hi: T,
    /// Smallest of the per-row bounds `(m - h x)/g` over all rows with `g != 0`.
    pub min_bound: T,
    /// Largest of the per-row bounds `(m - h x)/g` over all rows with `g != 0`.
    pub max_bound: T,
    /// Whether every `g = 0` row holds (`h x <= m`).
    pub fixed_ok: bool,
}

impl<T: Real> Interval<T> {
    /// Whether some constant reference keeps every row: `R(x)` is nonempty.
    #[inline]
    pub fn nonempty(&self) -> bool {
        self.fixed_ok && self.lo <= self.hi
    }

    /// Whether the reference r keeps every row.
    #[inline]
    pub fn contains(&self, r: T) -> bool {
        self.fixed_ok && self.lo <= r && r <= self.hi
    }
}

/// The admissible-set rows, validated and laid out for the scan.
#[derive(Debug, Clone)]
pub struct ConstraintRows<T = f64> {
    n: usize,
    rows: usize,
    /// Exact (g > 0, g < 0) pairs, normalized; when present, `pos` and `neg` are empty.
    pair: Option<PairGroup<T>>,
    /// Rows with g > 0, normalized by g: slack = upper bound on r.
    pos: Group<T>,
    /// Rows with g < 0, normalized by |g|: slack = minus a lower bound on r.
    neg: Group<T>,
    /// Rows with g = 0, unnormalized: slack must be >= 0.
    fixed: Group<T>,
}

impl ConstraintRows<f64> {
    /// Builds the layout from `h` (rows x n), `g` (rows) and `m` (rows). Zero rows are allowed
    /// (an unconstrained governor). Errors name the argument and, for bad rows, the row index.
    pub fn new(h: &DMatrix<f64>, g: &DVector<f64>, m: &DVector<f64>) -> Result<Self, Error> {
        Self::build(h, g, m)
    }
}

impl<T: Real> ConstraintRows<T> {
    /// [`ConstraintRows::new`] in either precision: the rows are normalized in f64 and the
    /// normalized rows rounded to `T` (exact for f64, and for f32 rows whose `|g|` is 1 and
    /// whose entries are f32 values, which is how certified f32 rows are given, see
    /// [`crate::precision`]). A normalized entry that does not fit `T` is an error.
    pub fn build(h: &DMatrix<f64>, g: &DVector<f64>, m: &DVector<f64>) -> Result<Self, Error> {
        let (rows, n) = h.shape();
        if g.len() != rows {
            return Err(Error::Shape("g", rows, g.len()));
        }
        if m.len() != rows {
            return Err(Error::Shape("m", rows, m.len()));
        }
        if n == 0 {
            return Err(Error::Range("h", "must have at least one column (state)"));
        }
        check_finite("h", h.iter())?;
        check_finite("g", g.iter())?;
        check_finite("m", m.iter())?;
        let (mut pos, mut neg, mut fixed) = (Vec::new(), Vec::new(), Vec::new());
        for l in 0..rows {
            let gl = g[l];
            let scale = if gl == 0.0 { 1.0 } else { gl.abs() };
            let hl: Vec<f64> = (0..n).map(|j| h[(l, j)] / scale).collect();
            let ml = m[l] / scale;
            check_finite(
                "h/|g| (a row with tiny g; drop it or scale it)",
                hl.iter().chain([&ml]),
            )?;
            let (hl, ml): (Vec<T>, T) = (
                hl.iter().map(|&v| T::from_f64(v)).collect(),
                T::from_f64(ml),
            );
            if !hl
                .iter()
                .chain([&ml])
                .all(|v| v.is_finite() && v.abs() <= T::INPUT_LIMIT)
            {
                return Err(Error::NonFinite(
                    "h/|g| (out of range for the step's precision)",
                ));
            }
            match gl {
                v if v > 0.0 => pos.push((hl, ml)),
                v if v < 0.0 => neg.push((hl, ml)),
                _ => fixed.push((hl, ml)),
            }
        }
        let pair = PairGroup::new(n, &pos, &neg);
        if pair.is_some() {
            pos.clear();
            neg.clear();
        }
        Ok(Self {
            n,
            rows,
            pair,
            pos: Group::new(n, &pos),
            neg: Group::new(n, &neg),
            fixed: Group::new(n, &fixed),
        })
    }

    /// Number of states.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of rows given (before padding).
    pub fn len(&self) -> usize {
        self.rows
    }

    /// Whether there are no rows (every reference is admissible).
    pub fn is_empty(&self) -> bool {
        self.rows == 0
    }

    /// One pass over all rows for the state x (`x.len() == n`, checked by the caller).
    #[inline]
    pub fn scan(&self, x: &[T]) -> Interval<T> {
        let ((pos_min, pos_max), (neg_min, neg_max)) = match &self.pair {
            Some(pair) => pair.slack_ranges(self.n, x),
            None => (
                self.pos.slack_range(self.n, x),
                self.neg.slack_range(self.n, x),
            ),
        };
        let (fixed_min, _) = self.fixed.slack_range(self.n, x);
        // For the g < 0 rows the bound on r is minus the normalized slack.
        let (lo, neg_bound_min) = (-neg_min, -neg_max);
        Interval {
            lo,
            hi: pos_min,
            min_bound: pos_min.min(neg_bound_min),
            max_bound: pos_max.max(lo),
            fixed_ok: fixed_min >= T::ZERO,
        }
    }

    /// The benchmark floor on the same rows and layout: only `h x` for every stored row (once
    /// per exact +- pair, since one product serves both rows of a pair).
    #[inline]
    pub fn floor(&self, x: &[T]) -> T {
        let pair = self
            .pair
            .as_ref()
            .map_or(T::INFINITY, |p| p.floor(self.n, x));
        self.pos
            .floor(self.n, x)
            .min(pair)
            .min(self.neg.floor(self.n, x))
            .min(self.fixed.floor(self.n, x))
    }
}
