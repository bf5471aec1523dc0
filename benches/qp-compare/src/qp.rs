//! The per-sample problem, owned, and what the libraries see of it.
//!
//! `CommandGovernor::problem` gives (docs/beyond.md)
//!
//! ```text
//! minimize   1/2 z'Hz + f'z + 1/2 sum_{i: w_i finite} w_i max(0, a_i'z - b_i)^2
//! subject to a_i'z <= b_i  (rows with w_i = inf: hard)
//!            lo_j <= z_j <= hi_j
//! ```
//!
//! The libraries take a QP with linear constraints, so each soft (hinge) row with
//! `0 < w_i < inf` becomes a slack variable: `s_k >= 0`, `a_i'z - s_k / sqrt(w_i) <= b_i`,
//! cost `+ 1/2 s_k^2`. This is `t_i = s_k / sqrt(w_i)` with cost `1/2 w_i t_i^2`, the same
//! problem; the scaling keeps weights of 1e10 out of the Hessian (better conditioned for every
//! library). Rows with `w_i = 0` have no effect and are left out; hard rows and finite bounds
//! are constraints.

use refgov_core::command::CommandProblem;

/// An owned copy of one sample's problem.
#[derive(Debug, Clone, PartialEq)]
pub struct Qp {
    /// Decision variables.
    pub nz: usize,
    /// Rows.
    pub rows: usize,
    /// nz x nz, row-major.
    pub h: Vec<f64>,
    /// nz.
    pub f: Vec<f64>,
    /// rows x nz, row-major.
    pub a: Vec<f64>,
    /// rows.
    pub b: Vec<f64>,
    /// rows: hinge weight, `f64::INFINITY` for a hard row.
    pub w: Vec<f64>,
    /// nz.
    pub lo: Vec<f64>,
    /// nz.
    pub hi: Vec<f64>,
    /// nz: the own solver's warm start.
    pub warm: Vec<f64>,
}

/// How far a point is from feasible for the hard parts of a problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violation {
    /// Largest `a_i'z - b_i` over hard rows (0 if none is violated).
    pub hard: f64,
    /// Largest bound violation.
    pub bounds: f64,
}

impl Qp {
    /// Copies a borrowed problem.
    pub fn from_problem(p: &CommandProblem<'_>) -> Self {
        Self {
            nz: p.nz,
            rows: p.rows,
            h: p.h.to_vec(),
            f: p.f.to_vec(),
            a: p.a.to_vec(),
            b: p.b.to_vec(),
            w: p.w.to_vec(),
            lo: p.lo.to_vec(),
            hi: p.hi.to_vec(),
            warm: p.warm.to_vec(),
        }
    }

    /// The borrowed view (what a solver adapter takes).
    pub fn view(&self) -> CommandProblem<'_> {
        CommandProblem {
            nz: self.nz,
            rows: self.rows,
            h: &self.h,
            f: &self.f,
            a: &self.a,
            b: &self.b,
            w: &self.w,
            lo: &self.lo,
            hi: &self.hi,
            warm: &self.warm,
        }
    }
}

/// `a_i'z - b_i`.
pub fn row_excess(p: &CommandProblem<'_>, i: usize, z: &[f64]) -> f64 {
    let ai = &p.a[i * p.nz..(i + 1) * p.nz];
    ai.iter().zip(z).map(|(a, v)| a * v).sum::<f64>() - p.b[i]
}

/// The objective at `z` (hard rows and bounds not counted: see [`violation`]).
pub fn objective(p: &CommandProblem<'_>, z: &[f64]) -> f64 {
    let nz = p.nz;
    let mut phi = 0.0;
    for i in 0..nz {
        let hz: f64 = (0..nz).map(|j| p.h[i * nz + j] * z[j]).sum();
        phi += z[i] * (0.5 * hz + p.f[i]);
    }
    for i in 0..p.rows {
        let w = p.w[i];
        if w > 0.0 && w.is_finite() {
            let v = row_excess(p, i, z);
            if v > 0.0 {
                phi += 0.5 * w * v * v;
            }
        }
    }
    phi
}

/// Violation of the hard rows and the bounds at `z`.
pub fn violation(p: &CommandProblem<'_>, z: &[f64]) -> Violation {
    let mut hard: f64 = 0.0;
    for i in 0..p.rows {
        if p.w[i] == f64::INFINITY {
            hard = hard.max(row_excess(p, i, z));
        }
    }
    let mut bounds: f64 = 0.0;
    for ((lo, hi), v) in p.lo.iter().zip(p.hi).zip(z) {
        bounds = bounds.max(lo - v).max(v - hi);
    }
    Violation { hard, bounds }
}

/// Which rows are hard, soft or left out, and which bounds are finite: the sparsity pattern
/// of the library problems. An adapter rebuilds its solver only when this changes.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Pattern {
    /// Hard row indices.
    pub hard: Vec<usize>,
    /// Soft row indices (0 < w < inf), one slack each, in this order.
    pub soft: Vec<usize>,
    /// Variables with a finite lower bound.
    pub lo: Vec<usize>,
    /// Variables with a finite upper bound.
    pub hi: Vec<usize>,
}

impl Pattern {
    /// The pattern of `p`. Rows with a NaN or negative weight are treated as left out
    /// (the governor never forms them).
    pub fn of(p: &CommandProblem<'_>) -> Self {
        let mut s = Self::default();
        for i in 0..p.rows {
            let w = p.w[i];
            if w == f64::INFINITY {
                s.hard.push(i);
            } else if w > 0.0 {
                s.soft.push(i);
            }
        }
        for j in 0..p.nz {
            if p.lo[j].is_finite() {
                s.lo.push(j);
            }
            if p.hi[j].is_finite() {
                s.hi.push(j);
            }
        }
        s
    }

    /// Slack variables.
    pub fn ns(&self) -> usize {
        self.soft.len()
    }
}

/// A sparse matrix in compressed columns (0-based), built column by column.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Csc {
    /// Rows.
    pub m: usize,
    /// Columns.
    pub n: usize,
    /// Column starts (n + 1).
    pub colptr: Vec<usize>,
    /// Row index of each entry.
    pub rowval: Vec<usize>,
    /// Value of each entry.
    pub nzval: Vec<f64>,
}

/// The slack form `min 1/2 v'Pv + q'v  s.t.  G v <= h` with `v = [z; s]`, the constraint rows
/// in the order: hard rows, soft rows, `-s <= 0`, `z_j <= hi_j`, `-z_j <= -lo_j`. `G` keeps
/// the sparsity of `a` (fixed by the design) and one entry per slack in its soft row, so
/// samples with the same [`Pattern`] differ only in values (`q`, `h`, the slack entries).
#[derive(Debug, Clone, Default)]
pub struct SlackForm {
    /// The pattern it was built for.
    pub pattern: Pattern,
    /// Variables (nz + slacks).
    pub nv: usize,
    /// Upper triangle of P.
    pub p: Csc,
    /// Linear cost.
    pub q: Vec<f64>,
    /// Constraint matrix.
    pub g: Csc,
    /// Right-hand side.
    pub h: Vec<f64>,
    /// For slack k, the index in `g.nzval` of its entry in its soft row.
    slack_entry: Vec<usize>,
}

impl SlackForm {
    /// Builds the form of `p` (pattern and values).
    pub fn new(p: &CommandProblem<'_>) -> Self {
        let pattern = Pattern::of(p);
        let (nz, ns) = (p.nz, pattern.ns());
        let nv = nz + ns;
        // P: upper triangle of H, then the identity on the slacks.
        let mut pm = Csc {
            m: nv,
            n: nv,
            colptr: vec![0],
            ..Default::default()
        };
        for j in 0..nz {
            for i in 0..=j {
                let v = p.h[i * nz + j];
                if v != 0.0 || i == j {
                    pm.rowval.push(i);
                    pm.nzval.push(v);
                }
            }
            pm.colptr.push(pm.rowval.len());
        }
        for k in 0..ns {
            pm.rowval.push(nz + k);
            pm.nzval.push(1.0);
            pm.colptr.push(pm.rowval.len());
        }
        let (nh, nsoft) = (pattern.hard.len(), pattern.soft.len());
        let m = nh + nsoft + ns + pattern.hi.len() + pattern.lo.len();
        let mut g = Csc {
            m,
            n: nv,
            colptr: vec![0],
            ..Default::default()
        };
        let row_hi0 = nh + nsoft + ns;
        let row_lo0 = row_hi0 + pattern.hi.len();
        for j in 0..nz {
            for (r, &i) in pattern.hard.iter().chain(&pattern.soft).enumerate() {
                let v = p.a[i * nz + j];
                if v != 0.0 {
                    g.rowval.push(r);
                    g.nzval.push(v);
                }
            }
            if let Ok(t) = pattern.hi.binary_search(&j) {
                g.rowval.push(row_hi0 + t);
                g.nzval.push(1.0);
            }
            if let Ok(t) = pattern.lo.binary_search(&j) {
                g.rowval.push(row_lo0 + t);
                g.nzval.push(-1.0);
            }
            g.colptr.push(g.rowval.len());
        }
        let mut slack_entry = Vec::with_capacity(ns);
        for k in 0..ns {
            slack_entry.push(g.rowval.len());
            g.rowval.push(nh + k);
            g.nzval.push(0.0); // set by `update`
            g.rowval.push(nh + nsoft + k);
            g.nzval.push(-1.0);
            g.colptr.push(g.rowval.len());
        }
        let mut form = Self {
            pattern,
            nv,
            p: pm,
            q: vec![0.0; nv],
            g,
            h: vec![0.0; m],
            slack_entry,
        };
        form.update(p);
        form
    }

    /// Writes this sample's values (the pattern must be `p`'s).
    pub fn update(&mut self, p: &CommandProblem<'_>) {
        let pat = &self.pattern;
        self.q[..p.nz].copy_from_slice(p.f);
        let mut r = 0;
        for &i in pat.hard.iter().chain(&pat.soft) {
            self.h[r] = p.b[i];
            r += 1;
        }
        for (k, &i) in pat.soft.iter().enumerate() {
            self.g.nzval[self.slack_entry[k]] = -1.0 / p.w[i].sqrt();
        }
        for _ in 0..pat.ns() {
            self.h[r] = 0.0;
            r += 1;
        }
        for &j in &pat.hi {
            self.h[r] = p.hi[j];
            r += 1;
        }
        for &j in &pat.lo {
            self.h[r] = -p.lo[j];
            r += 1;
        }
    }

    /// The slack values that go with `z` (the smallest feasible ones): a warm start.
    pub fn slacks(&self, p: &CommandProblem<'_>, z: &[f64], out: &mut [f64]) {
        for (k, &i) in self.pattern.soft.iter().enumerate() {
            out[k] = row_excess(p, i, z).max(0.0) * p.w[i].sqrt();
        }
    }
}
