//! The paper's designs the step targets run on: the bundles `refgov design` and
//! `refgov design --governor command` write, loaded once per process, with the model matrices
//! the invariant checks need. The bundles are the one committed copy in
//! `crates/refgov-capi/tests/data/` (capi's tests and benches read it too), embedded here;
//! `crates/refgov-capi/tests/data/regenerate.sh` rewrites it and the fuzz seed made from it.

use std::sync::OnceLock;

use refgov_core::bundle::{load, tag, Loaded, View};

/// `refgov design --out scalar.bundle` (the paper's Proposed 2).
pub static PAPER_SCALAR: &[u8] =
    include_bytes!("../../crates/refgov-capi/tests/data/scalar.bundle");
/// `refgov design --governor command --out command.bundle`.
pub static PAPER_COMMAND: &[u8] =
    include_bytes!("../../crates/refgov-capi/tests/data/command.bundle");

/// A two-variable command design with deadline rows, written through the binding (the
/// `bundle_load` seed `corpus/bundle_load/raw_command_nz2_deadline` without its mode byte):
/// the `capi` target's command governor, whose Newton solve costs a small fraction of the
/// paper's (the C entry points are the same code for every design).
pub static SMALL_COMMAND: &[u8] = include_bytes!("../corpus/bundle_load/raw_command_nz2_deadline")
    .split_at(1)
    .1;

/// A loaded design and what the checks read from its bundle.
pub struct Design {
    /// The bundle.
    pub bytes: &'static [u8],
    /// The governor as loaded (cloned for every input: the governors have memory).
    pub loaded: Loaded,
    /// State length.
    pub n: usize,
    /// Closed-loop A (n x n row-major) and B (n; empty when the bundle has none).
    pub a: Vec<f64>,
    /// Closed-loop B.
    pub b: Vec<f64>,
    /// Scalar: the rows `h x + g r <= m` (h rows x n row-major).
    pub h: Vec<f64>,
    /// Scalar: g.
    pub g: Vec<f64>,
    /// Scalar: m.
    pub m: Vec<f64>,
    /// Scalar: the first `current_rows` rows are the current sample's.
    pub current_rows: usize,
    /// Command: `u = l x + d r`.
    pub l: Vec<f64>,
    /// Command: d.
    pub d: f64,
    /// The controller output limit [N].
    pub u_lim: f64,
    /// Natural size of each state entry: the largest |x_j| that alone keeps the current
    /// sample's limit (so fuzzed states land around the admissible set).
    pub scale: Vec<f64>,
    /// Natural size of a reference [m], the same way.
    pub r_scale: f64,
}

fn reals(view: &View<'_>, t: u16) -> Vec<f64> {
    view.reals(t)
        .map(|r| r.iter().collect())
        .unwrap_or_default()
}

/// A limit row of the current sample: (state gains, reference gain, bound).
type LimitRow = (Vec<f64>, f64, f64);

fn design(bytes: &'static [u8]) -> Design {
    let loaded = load(bytes).expect("the committed seed bundle loads");
    let view = refgov_core::bundle::parse(bytes).expect("the committed seed bundle parses");
    let n = view.n();
    let (h, g, m) = (
        reals(&view, tag::H),
        reals(&view, tag::G),
        reals(&view, tag::M),
    );
    let (l, d) = (
        reals(&view, tag::L),
        view.reals(tag::CMD_REAL)
            .and_then(|r| r.get(0))
            .unwrap_or(0.0),
    );
    let current_rows = if h.is_empty() { 0 } else { view.current_rows() };
    // The limit row(s) of the current sample: scalar h/g/m rows 0..q, command (l, d, u_lim).
    let limit_rows: Vec<LimitRow> = if h.is_empty() {
        vec![(l.clone(), d, view.u_lim())]
    } else {
        (0..current_rows)
            .map(|i| (h[i * n..(i + 1) * n].to_vec(), g[i], m[i]))
            .collect()
    };
    let size = |coef: &dyn Fn(&LimitRow) -> f64| {
        limit_rows
            .iter()
            .filter(|row| coef(row) != 0.0)
            .map(|row| row.2 / coef(row).abs())
            .fold(f64::INFINITY, f64::min)
    };
    let scale = (0..n)
        .map(|j| size(&|row| row.0[j]))
        .map(|s| if s.is_finite() { s } else { 1.0 })
        .collect();
    let r_scale = Some(size(&|row| row.1))
        .filter(|s| s.is_finite())
        .unwrap_or(1.0);
    Design {
        bytes,
        loaded,
        n,
        a: reals(&view, tag::A),
        b: reals(&view, tag::B),
        h,
        g,
        m,
        current_rows,
        l,
        d,
        u_lim: view.u_lim(),
        scale,
        r_scale,
    }
}

/// The paper's scalar design (loaded once).
pub fn paper_scalar() -> &'static Design {
    static D: OnceLock<Design> = OnceLock::new();
    D.get_or_init(|| design(PAPER_SCALAR))
}

/// [`SMALL_COMMAND`] (loaded once).
pub fn small_command() -> &'static Design {
    static D: OnceLock<Design> = OnceLock::new();
    D.get_or_init(|| design(SMALL_COMMAND))
}

/// The paper's command design (loaded once).
pub fn paper_command() -> &'static Design {
    static D: OnceLock<Design> = OnceLock::new();
    D.get_or_init(|| design(PAPER_COMMAND))
}

impl Design {
    /// One closed-loop sample of the model: `out = A x + B r` (x and out of length n).
    pub fn advance_into(&self, x: &[f64], r: f64, out: &mut [f64]) {
        let n = self.n;
        for (i, o) in out.iter_mut().enumerate() {
            let ax: f64 = (0..n).map(|j| self.a[i * n + j] * x[j]).sum();
            *o = ax + self.b.get(i).copied().unwrap_or(0.0) * r;
        }
    }

    /// Row i of the scalar rows at (x, r): `(h x + g r - m, rounding tolerance)`.
    pub fn row_excess(&self, i: usize, x: &[f64], r: f64) -> (f64, f64) {
        let n = self.n;
        let hi = &self.h[i * n..(i + 1) * n];
        let hx: f64 = hi.iter().zip(x).map(|(h, x)| h * x).sum();
        let mag: f64 = hi.iter().zip(x).map(|(h, x)| (h * x).abs()).sum::<f64>()
            + (self.g[i] * r).abs()
            + self.m[i].abs();
        (hx + self.g[i] * r - self.m[i], 1e-9 * mag)
    }
}
