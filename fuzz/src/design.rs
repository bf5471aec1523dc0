//! The paper's designs the step targets run on: the bundles `refgov design` and
//! `refgov design --governor command` write, loaded once per process, with the model matrices
//! the invariant checks need. The bundles are the one committed copy in
//! `crates/refgov-capi/tests/data/` (capi's tests and benches read it too), embedded here;
//! `crates/refgov-capi/tests/data/regenerate.sh` rewrites it and the fuzz seed made from it.

use std::ops::Deref;
use std::sync::atomic::AtomicU64;
use std::sync::OnceLock;

use refgov_core::bundle::{check_data, load, tag, Loaded, View};
use refgov_core::command::CheckDataOwned;

/// `refgov design --out scalar.bundle` (the paper's Proposed 2).
pub static PAPER_SCALAR: &[u8] =
    include_bytes!("../../crates/refgov-capi/tests/data/scalar.bundle");
/// `refgov design --governor command --out command.bundle`.
pub static PAPER_COMMAND: &[u8] =
    include_bytes!("../../crates/refgov-capi/tests/data/command.bundle");

/// `refgov design --governor command --stroke 72e-6 --v-max 7.5e-3 --du-max 2 --out
/// command_limits.bundle`: the paper's stage with issue 11's three limits (stroke kept between
/// samples, speed, force rate; one more state, the last output), so that the command checks
/// meet outputs without the reference in them (stroke, speed), which a state can already have
/// broken.
pub static LIMITS_COMMAND: &[u8] =
    include_bytes!("../../crates/refgov-capi/tests/data/command_limits.bundle");

/// A small certified command design: the paper's loop with two one-sample blocks (nz 2, 72
/// hinge rows with deadline rows, certified: 152 terminal rows), written by
/// `crates/refgov-capi/tests/data/regenerate.sh` as the `bundle_load` seed
/// `corpus/bundle_load/raw_command_certified_nz2` (here without its mode byte): the `capi`
/// target's command governor, whose step costs a small fraction of the paper design's (the C
/// entry points are the same code for every design; the certified step is the one users get).
pub static SMALL_COMMAND: &[u8] = include_bytes!("../corpus/bundle_load/raw_command_certified_nz2")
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
    /// Command: the certification data, when the bundle carries it (what the AllFuture,
    /// CurrentSample and None checks of `step_command` test against, independently of the
    /// governor's own check).
    pub check: Option<Check>,
    /// Command: the solver's problem data `f = fx x + fr r*`, `b = b0 - bx x + br r*` (fx
    /// nz x n, bx rows x n) and the largest weight of each row (`max(mu, mu_late)`).
    pub fx: Vec<f64>,
    /// fr.
    pub fr: Vec<f64>,
    /// b0.
    pub b0: Vec<f64>,
    /// bx.
    pub bx: Vec<f64>,
    /// br.
    pub br: Vec<f64>,
    /// The largest weight of each hinge row.
    pub w_max: Vec<f64>,
    /// How often each of `step_command`'s checks ran on this design
    /// (`crate::step::COMMAND_CHECK_NAMES`).
    pub checks: [AtomicU64; 5],
}

/// A command bundle's certification sections (tags 33-45, row-major), as stored
/// (`bundle::check_data`; the fields read through to them: `c.cz`, `c.block_of.len()` the
/// horizon N), with the stroke between samples when the design has one.
pub struct Check {
    /// The model `x+ = A x + B r`, the constrained outputs `z = cz x + dz r + ez r*` with
    /// their limits, the terminal rows `th x + tg r_c <= tm + te r*` and the tolerances.
    pub data: CheckDataOwned,
    /// The stroke between samples, checked on the exact path: present when the plant (the
    /// bundle's loop blocks) is a rigid body and an output is the stroke at the samples.
    pub between: Option<Between>,
}

impl Deref for Check {
    type Target = CheckDataOwned;

    fn deref(&self) -> &CheckDataOwned {
        &self.data
    }
}

/// A rigid-body stage's stroke between samples: with a zero-order hold the position inside a
/// sample is the parabola `p + v t + u t^2 / (2 M)`, `t` in `[0, Ts]` (p, v the plant's two
/// states, the first of x; u the controller output of that sample).
pub struct Between {
    /// Sample period [s].
    pub ts: f64,
    /// Mass [kg] (`Ts / plant_b[1]`).
    pub mass: f64,
    /// The stroke limit `|y - r*| <= stroke` [m].
    pub stroke: f64,
    /// The output whose limit it is (for its tolerance).
    pub row: usize,
}

/// [`Between`] of a bundle, when its plant is a rigid body (`A_p = [1 Ts; 0 1]`, `B_p =
/// [Ts^2/(2M), Ts/M]`, `C_p = [1 0]`, to rounding) and it has a stroke output (`y - r*` at the
/// sample: `cz = [1, 0, ...]`, `dz = 0`, `ez = -1`, symmetric limits).
fn between_of(
    view: &View<'_>,
    cz: &[f64],
    dz: &[f64],
    ez: &[f64],
    hi: &[f64],
    lo: &[f64],
) -> Option<Between> {
    let (pa, pb, pc) = (
        reals(view, tag::PLANT_A),
        reals(view, tag::PLANT_B),
        reals(view, tag::PLANT_C),
    );
    let ts = view.ts();
    let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-300);
    let ts_ok = ts > 0.0;
    if pb.len() != 2 || pa.len() != 4 || pc != [1.0, 0.0] || !ts_ok {
        return None;
    }
    let mass = ts / pb[1];
    let rigid = pa[0] == 1.0
        && near(pa[1], ts)
        && pa[2] == 0.0
        && pa[3] == 1.0
        && near(pb[0], ts * ts / (2.0 * mass));
    if !rigid {
        return None;
    }
    let n = view.n();
    let row = (0..dz.len()).find(|&i| {
        let c = &cz[i * n..(i + 1) * n];
        dz[i] == 0.0
            && ez[i] == -1.0
            && c[0] == 1.0
            && c[1..].iter().all(|&v| v == 0.0)
            && lo[i] == -hi[i]
    })?;
    Some(Between {
        ts,
        mass,
        stroke: hi[row],
        row,
    })
}

fn check_of(view: &View<'_>) -> Option<Check> {
    let data = check_data(view)?;
    let between = between_of(view, &data.cz, &data.dz, &data.ez, &data.hi, &data.lo);
    Some(Check { data, between })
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
    let check = check_of(&view);
    // The limit row(s) of the current sample: scalar h/g/m rows 0..q, command every certified
    // output (else (l, d, u_lim)).
    let limit_rows: Vec<LimitRow> = if let Some(c) = &check {
        (0..c.p())
            .map(|i| {
                let bound = c.lo[i].abs().max(c.hi[i].abs());
                (c.cz[i * n..(i + 1) * n].to_vec(), c.dz[i], bound)
            })
            .collect()
    } else if h.is_empty() {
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
        check,
        fx: reals(&view, tag::FX),
        fr: reals(&view, tag::FR),
        b0: reals(&view, tag::B0),
        bx: reals(&view, tag::BX),
        br: reals(&view, tag::BR),
        w_max: {
            let (mu, late) = (reals(&view, tag::MU), reals(&view, tag::MU_LATE));
            let late_of = |i: usize| late.get(i).copied().unwrap_or(0.0);
            mu.iter()
                .enumerate()
                .map(|(i, m)| m.max(late_of(i)))
                .collect()
        },
        checks: Default::default(),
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

/// [`LIMITS_COMMAND`] (loaded once).
pub fn limits_command() -> &'static Design {
    static D: OnceLock<Design> = OnceLock::new();
    D.get_or_init(|| design(LIMITS_COMMAND))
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

    /// Command: the size of the solver's problem at `(x, r*)`: the largest of `|f_j|` and
    /// `sqrt(w_i) |b_i|` (the objective grows with its square: near 1e150 the objective of
    /// any plan the solver can reach no longer fits in a double).
    pub fn problem_size(&self, x: &[f64], r_star: f64) -> f64 {
        let n = self.n;
        let mut size = 0.0f64;
        for (row, fr) in self.fx.chunks_exact(n).zip(&self.fr) {
            let f: f64 = row.iter().zip(x).map(|(a, x)| a * x).sum::<f64>() + fr * r_star;
            size = size.max(f.abs());
        }
        for (((row, b0), br), w) in self
            .bx
            .chunks_exact(n)
            .zip(&self.b0)
            .zip(&self.br)
            .zip(&self.w_max)
        {
            let b = b0 - row.iter().zip(x).map(|(a, x)| a * x).sum::<f64>() + br * r_star;
            size = size.max(w.sqrt() * b.abs());
        }
        size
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
