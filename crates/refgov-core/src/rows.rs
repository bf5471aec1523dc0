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

use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, Error};

/// Rows per block of the scan layout.
pub const BLOCK: usize = 8;

/// One group of rows in block layout: the slacks `m' - h' x` are what the scan reduces.
#[derive(Debug, Clone, Default)]
struct Group {
    data: Vec<f64>,
}

impl Group {
    fn new(n: usize, rows: &[(Vec<f64>, f64)]) -> Self {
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
    fn slack_range(&self, n: usize, x: &[f64]) -> (f64, f64) {
        let mut mn = [f64::INFINITY; BLOCK];
        let mut mx = [f64::NEG_INFINITY; BLOCK];
        for block in self.data.chunks_exact((n + 1) * BLOCK) {
            let (h, m) = block.split_at(n * BLOCK);
            let mut acc = [0.0; BLOCK];
            acc.copy_from_slice(m);
            for (hj, &xj) in h.chunks_exact(BLOCK).zip(x) {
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
        let lo = mn.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        let hi = mx.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        (lo, hi)
    }

    /// The benchmark floor: `h' x` for every row and nothing else (the minimum is returned so
    /// the work cannot be optimized away).
    #[inline]
    fn floor(&self, n: usize, x: &[f64]) -> f64 {
        let mut mn = [f64::INFINITY; BLOCK];
        for block in self.data.chunks_exact((n + 1) * BLOCK) {
            let mut acc = [0.0; BLOCK];
            for (hj, &xj) in block[..n * BLOCK].chunks_exact(BLOCK).zip(x) {
                for t in 0..BLOCK {
                    acc[t] += hj[t] * xj;
                }
            }
            for t in 0..BLOCK {
                mn[t] = if acc[t] < mn[t] { acc[t] } else { mn[t] };
            }
        }
        mn.iter().fold(f64::INFINITY, |a, &b| a.min(b))
    }
}

/// What one pass over the rows says about the state x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Largest lower bound on r (from the rows with `g < 0`); `-inf` if none.
    pub lo: f64,
    /// Smallest upper bound on r (from the rows with `g > 0`); `inf` if none.
    pub hi: f64,
    /// Smallest of the per-row bounds `(m - h x)/g` over all rows with `g != 0`.
    pub min_bound: f64,
    /// Largest of the per-row bounds `(m - h x)/g` over all rows with `g != 0`.
    pub max_bound: f64,
    /// Whether every `g = 0` row holds (`h x <= m`).
    pub fixed_ok: bool,
}

impl Interval {
    /// Whether some constant reference keeps every row: `R(x)` is nonempty.
    #[inline]
    pub fn nonempty(&self) -> bool {
        self.fixed_ok && self.lo <= self.hi
    }

    /// Whether the reference r keeps every row.
    #[inline]
    pub fn contains(&self, r: f64) -> bool {
        self.fixed_ok && self.lo <= r && r <= self.hi
    }
}

/// The admissible-set rows, validated and laid out for the scan.
#[derive(Debug, Clone)]
pub struct ConstraintRows {
    n: usize,
    rows: usize,
    /// Rows with g > 0, normalized by g: slack = upper bound on r.
    pos: Group,
    /// Rows with g < 0, normalized by |g|: slack = minus a lower bound on r.
    neg: Group,
    /// Rows with g = 0, unnormalized: slack must be >= 0.
    fixed: Group,
}

impl ConstraintRows {
    /// Builds the layout from `h` (rows x n), `g` (rows) and `m` (rows). Zero rows are allowed
    /// (an unconstrained governor). Errors name the argument and, for bad rows, the row index.
    pub fn new(h: &DMatrix<f64>, g: &DVector<f64>, m: &DVector<f64>) -> Result<Self, Error> {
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
            match gl {
                v if v > 0.0 => pos.push((hl, ml)),
                v if v < 0.0 => neg.push((hl, ml)),
                _ => fixed.push((hl, ml)),
            }
        }
        Ok(Self {
            n,
            rows,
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
    pub fn scan(&self, x: &[f64]) -> Interval {
        let (pos_min, pos_max) = self.pos.slack_range(self.n, x);
        let (neg_min, neg_max) = self.neg.slack_range(self.n, x);
        let (fixed_min, _) = self.fixed.slack_range(self.n, x);
        // For the g < 0 rows the bound on r is minus the normalized slack.
        let (lo, neg_bound_min) = (-neg_min, -neg_max);
        Interval {
            lo,
            hi: pos_min,
            min_bound: pos_min.min(neg_bound_min),
            max_bound: pos_max.max(lo),
            fixed_ok: fixed_min >= 0.0,
        }
    }

    /// The benchmark floor on the same rows and layout: only `h x` for every row.
    #[inline]
    pub fn floor(&self, x: &[f64]) -> f64 {
        self.pos
            .floor(self.n, x)
            .min(self.neg.floor(self.n, x))
            .min(self.fixed.floor(self.n, x))
    }
}
