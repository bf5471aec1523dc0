//! Shared helpers for the refgov benchmarks: a latency histogram that never allocates while
//! recording, a deterministic PRNG, generated stable closed loops with their constraint rows,
//! and a minimal JSON reader/writer (enough for `benches/data/paper.json` and the report; it
//! keeps the benchmark free of extra dependencies and of changes to the shared lockfile).

use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_core::command::{CheckDataOwned, CommandDataOwned};

// ---------------------------------------------------------------------------------------------
// Histogram
// ---------------------------------------------------------------------------------------------

/// Values below `2^EXACT_BITS` ns get one bucket each.
const EXACT_BITS: u32 = 8;
/// Sub-buckets per octave above that: relative resolution 1/128 (< 0.8 %).
const SUB_BITS: u32 = 7;
/// Covers up to 2^40 ns (about 18 minutes); larger values land in the last bucket.
const MAX_BITS: u32 = 40;

/// Log-linear latency histogram in ns (HDR style). All memory is allocated by [`Histogram::new`];
/// [`Histogram::record`] is a few integer instructions and one increment.
#[derive(Debug, Clone)]
pub struct Histogram {
    counts: Vec<u64>,
    total: u64,
    min: u64,
    max: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// Allocates every bucket up front.
    pub fn new() -> Self {
        let buckets = (1usize << EXACT_BITS) + ((MAX_BITS - EXACT_BITS) as usize) * (1 << SUB_BITS);
        Self {
            counts: vec![0; buckets],
            total: 0,
            min: u64::MAX,
            max: 0,
        }
    }

    #[inline]
    fn index(v: u64) -> usize {
        if v < (1 << EXACT_BITS) {
            return v as usize;
        }
        let msb = 63 - v.leading_zeros(); // >= EXACT_BITS
        let shift = msb - SUB_BITS; // keeps SUB_BITS + 1 significant bits
        let octave = (msb - EXACT_BITS) as usize;
        let sub = ((v >> shift) as usize) & ((1 << SUB_BITS) - 1);
        ((1usize << EXACT_BITS) + octave * (1 << SUB_BITS) + sub)
            .min((1 << EXACT_BITS) + ((MAX_BITS - EXACT_BITS) as usize) * (1 << SUB_BITS) - 1)
    }

    /// Lower edge and width of bucket `i`.
    fn bucket(i: usize) -> (u64, u64) {
        if i < (1 << EXACT_BITS) {
            return (i as u64, 1);
        }
        let j = i - (1 << EXACT_BITS);
        let msb = EXACT_BITS + (j >> SUB_BITS) as u32;
        let sub = (j & ((1 << SUB_BITS) - 1)) as u64;
        let shift = msb - SUB_BITS;
        (((1u64 << SUB_BITS) | sub) << shift, 1 << shift)
    }

    /// Records one latency in ns. No allocation, no branch on the value beyond min/max.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        let i = Self::index(ns);
        self.counts[i] += 1;
        self.total += 1;
        self.min = self.min.min(ns);
        self.max = self.max.max(ns);
    }

    /// Number of recorded values.
    pub fn len(&self) -> u64 {
        self.total
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// Exact smallest value (ns).
    pub fn min(&self) -> u64 {
        self.min
    }

    /// Exact largest value (ns).
    pub fn max(&self) -> u64 {
        self.max
    }

    /// Fraction of the recorded values above `ns` (bucket resolution: values in the bucket that
    /// holds `ns` count as not above).
    pub fn fraction_above(&self, ns: u64) -> f64 {
        if self.total == 0 {
            return f64::NAN;
        }
        let above: u64 = self.counts[Self::index(ns) + 1..].iter().sum();
        above as f64 / self.total as f64
    }

    /// The p-quantile (0 < p <= 1) in ns: the midpoint of the bucket holding the
    /// `ceil(p N)`-th smallest value, clamped to the exact min and max.
    pub fn quantile(&self, p: f64) -> f64 {
        if self.total == 0 {
            return f64::NAN;
        }
        let rank = ((p * self.total as f64).ceil() as u64).clamp(1, self.total);
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                let (lo, w) = Self::bucket(i);
                let mid = if w == 1 {
                    lo as f64
                } else {
                    lo as f64 + (w as f64 - 1.0) / 2.0
                };
                return mid.clamp(self.min as f64, self.max as f64);
            }
        }
        self.max as f64
    }
}

// ---------------------------------------------------------------------------------------------
// PRNG
// ---------------------------------------------------------------------------------------------

/// SplitMix64: deterministic, seedable, good enough for generating test systems.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }
}

// ---------------------------------------------------------------------------------------------
// Systems and rows
// ---------------------------------------------------------------------------------------------

/// A closed loop `x+ = A x + B r`, `y = C x`, `u = L x + D r` with its rows and states.
#[derive(Debug, Clone)]
pub struct System {
    /// Closed-loop A (n x n).
    pub a: DMatrix<f64>,
    /// Closed-loop B.
    pub b: DVector<f64>,
    /// Output row C.
    pub c: RowDVector<f64>,
    /// Constraint rows h (rows x n).
    pub h: DMatrix<f64>,
    /// Constraint rows g.
    pub g: DVector<f64>,
    /// Constraint rows m.
    pub m: DVector<f64>,
    /// States to replay, one per row-major chunk of n.
    pub states: Vec<f64>,
    /// The original reference r* that went with each state.
    pub r_star: Vec<f64>,
}

/// Rows `+-(L A^i x + (L sum_{j<i} A^j B + D) r) <= u_lim` for i = 0..kappa (q = 2, paper
/// eq. (18)); row `2 i` is `+u`, row `2 i + 1` is `-u`.
pub fn constraint_rows(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    l: &RowDVector<f64>,
    d: f64,
    u_lim: f64,
    kappa: usize,
) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let n = a.nrows();
    let rows = 2 * (kappa + 1);
    let mut h = DMatrix::zeros(rows, n);
    let mut g = DVector::zeros(rows);
    let mut la = l.clone(); // L A^i
    let mut ls = d; // L sum_{j<i} A^j B + D
    for i in 0..=kappa {
        for j in 0..n {
            h[(2 * i, j)] = la[j];
            h[(2 * i + 1, j)] = -la[j];
        }
        g[2 * i] = ls;
        g[2 * i + 1] = -ls;
        ls += (&la * b)[0];
        la = &la * a;
    }
    (h, g, DVector::from_element(rows, u_lim))
}

/// A stable closed loop with n states (n even) whose slowest mode decays to 1e-4 in `kappa`
/// samples, so that rows up to `kappa` are the ones that matter and no row underflows into
/// subnormal numbers (which would time the FPU's slow path instead of the scan).
///
/// A = T diag(rotation blocks) T^-1 with moduli between rho and rho^3 (rho = 1e-4^(1/kappa)),
/// T = I + 0.4 N(0,1)/sqrt(n); B, C, L, D standard normal. `u_lim` is 40 % of the peak |u| of
/// the free response from a random initial state x0, so the constraints bind.
///
/// States, each trajectory until the slowest mode has decayed by 1e-12 (50 to `max_len`
/// samples): (1) the free response from x0 with r = 0, which leaves the admissible set (the
/// governor's fallback branches); (2) the governed step response from rest to a reference r*
/// three times the largest admissible steady state, with the governor from `make_governor` in
/// the loop (the admissible branch; a governor started inside the set keeps the loop there, so
/// this trajectory stays bounded, unlike an impulse into a random loop).
pub fn synthetic(
    n: usize,
    kappa: usize,
    seed: u64,
    max_len: usize,
    make_governor: impl Fn(&System) -> refgov_core::Governor,
) -> System {
    assert!(n.is_multiple_of(2) && n > 0, "n must be even");
    let mut rng = Rng::new(seed ^ ((n as u64) << 32) ^ kappa as u64);
    let rho = (1e-4f64).ln() / kappa as f64;
    let mut lam = DMatrix::zeros(n, n);
    for k in 0..n / 2 {
        let modulus = (rho * rng.range(1.0, 3.0)).exp();
        let modulus = if k == 0 { rho.exp() } else { modulus };
        let theta = rng.range(0.005, 0.6);
        let (s, c) = theta.sin_cos();
        lam[(2 * k, 2 * k)] = modulus * c;
        lam[(2 * k, 2 * k + 1)] = -modulus * s;
        lam[(2 * k + 1, 2 * k)] = modulus * s;
        lam[(2 * k + 1, 2 * k + 1)] = modulus * c;
    }
    let scale = 0.4 / (n as f64).sqrt();
    let t = DMatrix::from_fn(n, n, |i, j| (i == j) as u8 as f64 + scale * rng.normal());
    let t_inv = t
        .clone()
        .try_inverse()
        .expect("T = I + small noise is invertible");
    let a = &t * lam * t_inv;
    let b = DVector::from_fn(n, |_, _| rng.normal());
    let c = RowDVector::from_fn(n, |_, _| rng.normal());
    let l = RowDVector::from_fn(n, |_, _| rng.normal());
    let d = rng.normal();
    let x0 = DVector::from_fn(n, |_, _| rng.normal());

    let len = ((12.0 / -rho.exp().log10()).ceil() as usize).clamp(50, max_len);
    let mut states: Vec<f64> = Vec::with_capacity(2 * len * n);
    let mut x = x0;
    let mut u_peak: f64 = 0.0;
    for _ in 0..len {
        states.extend(x.iter());
        u_peak = u_peak.max((&l * &x)[0].abs());
        x = &a * &x;
    }
    let u_lim = 0.4 * u_peak;
    let (h, g, m) = constraint_rows(&a, &b, &l, d, u_lim, kappa);
    // Steady-state u per unit constant r: L (I - A)^-1 B + D.
    let i_minus_a = DMatrix::<f64>::identity(n, n) - &a;
    let x_ss = i_minus_a
        .lu()
        .solve(&b)
        .expect("A is stable, so I - A is invertible");
    let z_ss = (&l * &x_ss)[0] + d;
    let r_step = 3.0 * u_lim / z_ss.abs().max(1e-12);
    let mut sys = System {
        a,
        b,
        c,
        h,
        g,
        m,
        states,
        r_star: vec![0.0; len],
    };
    let mut gov = make_governor(&sys);
    let mut x = DVector::zeros(n);
    for _ in 0..len {
        sys.states.extend(x.iter());
        sys.r_star.push(r_step);
        let r = gov.step(x.as_slice(), r_step).r;
        x = &sys.a * &x + &sys.b * r;
    }
    sys
}

/// The literal floor of issue 4: `h' x` for every row (no pairing), normalized by `|g|` and
/// blocked like the core's scan layout (8 rows per block, column-major). The core's own
/// `ConstraintRows::floor` computes one product per exact +- pair, which is the stricter floor
/// once pairs share their product; both are reported.
#[derive(Debug, Clone)]
pub struct AllRowsFloor {
    n: usize,
    data: Vec<f64>,
}

const FLOOR_BLOCK: usize = 8;

impl AllRowsFloor {
    /// Lays out every row of `h` (rows x n) divided by `|g|` (1 where g = 0).
    pub fn new(h: &DMatrix<f64>, g: &DVector<f64>) -> Self {
        let (rows, n) = h.shape();
        let blocks = rows.div_ceil(FLOOR_BLOCK);
        let mut data = Vec::with_capacity(blocks * n * FLOOR_BLOCK);
        for b in 0..blocks {
            let row = |t: usize| (b * FLOOR_BLOCK + t).min(rows - 1);
            let scale = |l: usize| if g[l] == 0.0 { 1.0 } else { g[l].abs() };
            for j in 0..n {
                data.extend((0..FLOOR_BLOCK).map(|t| h[(row(t), j)] / scale(row(t))));
            }
        }
        Self { n, data }
    }

    /// Minimum of `h' x` over all rows (returned so the work cannot be optimized away).
    #[inline]
    pub fn floor(&self, x: &[f64]) -> f64 {
        let x = &x[..self.n];
        let mut mn = [f64::INFINITY; FLOOR_BLOCK];
        for block in self.data.chunks_exact(self.n * FLOOR_BLOCK) {
            let mut acc = [0.0; FLOOR_BLOCK];
            for (hj, &xj) in block.chunks_exact(FLOOR_BLOCK).zip(x) {
                for t in 0..FLOOR_BLOCK {
                    acc[t] += hj[t] * xj;
                }
            }
            for t in 0..FLOOR_BLOCK {
                mn[t] = if acc[t] < mn[t] { acc[t] } else { mn[t] };
            }
        }
        mn.iter().fold(f64::INFINITY, |a, &b| a.min(b))
    }
}

// ---------------------------------------------------------------------------------------------
// Command governor (issue 6)
// ---------------------------------------------------------------------------------------------

/// One iteration budget's governed impulse response, as exported.
#[derive(Debug, Clone)]
pub struct CommandRun {
    /// Key in the file ("rt", "full").
    pub name: String,
    /// Newton iterations per sample the run used.
    pub max_iter: u32,
    /// Closed-loop states in sample order, row-major (samples x n).
    pub states: Vec<f64>,
    /// The reference the governor applied at each sample [m].
    pub r: Vec<f64>,
    /// Newton iterations used at each sample.
    pub iterations: Vec<u32>,
    /// The bounds solver's work budget per step the run used (instructions; the file's
    /// optional `"work_budget"`, none when absent).
    pub work_budget: u32,
}

/// The command governor's design (the arguments of `CommandGovernor::new`) and its own
/// governed trajectories, from `benches/data/command.json` (`benches/python/export_bench_data.py`).
#[derive(Debug, Clone)]
pub struct CommandBench {
    /// Closed-loop states.
    pub n: usize,
    /// Decision variables.
    pub nz: usize,
    /// Hinge rows.
    pub rows: usize,
    /// The matrices (row-major) and scalars of `CommandData`.
    pub data: CommandDataOwned,
    /// Warm-start shift (leading one-sample blocks), as `refgov.command.core_governor` sets it.
    pub shift: usize,
    /// The deadline search's tolerance [um] of the design (`deadline_tol`; files exported
    /// before the design carried it: the core's default).
    pub deadline_tol: f64,
    /// The certification data, when the file has it (`check`): the governor then certifies
    /// its plans as `refgov reproduce` runs it.
    pub check: Option<CheckDataOwned>,
    /// The exported runs.
    pub runs: Vec<CommandRun>,
    /// The per-sample algorithm `governor` builds with: the file's `"solver"` (`"penalty"` or
    /// `"bounds"`, as the design names it), the penalty solver for files exported without it.
    pub solver: refgov_core::command::CommandSolver,
}

/// The certification data (row-major), from the file's `check` object.
fn parse_check(c: &Json) -> Result<CheckDataOwned, String> {
    let get = |k: &str| c.get(k).ok_or_else(|| format!("check: no {k}"));
    let num = |k: &str| {
        get(k)?
            .num()
            .ok_or_else(|| format!("check.{k}: not a number"))
    };
    let mut check = CheckDataOwned {
        block_of: get("block_of")?
            .vec()
            .ok_or("check.block_of: not a vector")?
            .iter()
            .map(|&v| v as u32)
            .collect(),
        tol: num("tol")?,
        terminal_tol: num("terminal_tol")?,
        ..Default::default()
    };
    for (slot, k) in check.reals_mut().into_iter().zip(CheckDataOwned::REALS) {
        let v = get(k)?;
        *slot = if matches!(k, "a" | "cz" | "th") {
            v.matrix()
                .map(|(_, _, d)| d)
                .ok_or_else(|| format!("check.{k}: not a matrix"))?
        } else {
            v.vec().ok_or_else(|| format!("check.{k}: not a vector"))?
        };
    }
    Ok(check)
}

impl CommandBench {
    /// Parses the exported file.
    pub fn parse(text: &str) -> Result<Self, String> {
        let doc = Json::parse(text)?;
        let field = |k: &str| doc.get(k).ok_or_else(|| format!("no field {k}"));
        let vec = |k: &str| field(k)?.vec().ok_or_else(|| format!("{k}: not a vector"));
        let flat = |j: &Json, k: &str| {
            j.matrix()
                .map(|(_, _, d)| d)
                .ok_or_else(|| format!("{k}: not a matrix"))
        };
        let num = |k: &str| field(k)?.num().ok_or_else(|| format!("{k}: not a number"));
        let fr = vec("fr")?;
        let l = vec("l_row")?;
        let b0 = vec("b0")?;
        let (nz, n, rows) = (fr.len(), l.len(), b0.len());
        let Json::Obj(budgets) = field("budgets")? else {
            return Err("budgets: not an object".into());
        };
        let mut runs = Vec::new();
        for (name, run) in budgets {
            let get = |k: &str| run.get(k).ok_or_else(|| format!("budgets.{name}: no {k}"));
            runs.push(CommandRun {
                name: name.clone(),
                max_iter: get("max_iter")?.num().ok_or("max_iter")? as u32,
                states: flat(get("states")?, "states")?,
                r: get("r")?.vec().ok_or("r")?,
                iterations: get("iterations")?
                    .vec()
                    .ok_or("iterations")?
                    .iter()
                    .map(|&v| v as u32)
                    .collect(),
                work_budget: match run.get("work_budget") {
                    None | Some(Json::Null) => refgov_core::command::NO_WORK_BUDGET,
                    Some(v) => v.num().ok_or("work_budget: not a number")? as u32,
                },
            });
        }
        Ok(Self {
            n,
            nz,
            rows,
            data: CommandDataOwned {
                h: flat(field("h")?, "h")?,
                fx: flat(field("fx")?, "fx")?,
                fr,
                a: flat(field("a")?, "a")?,
                b0,
                bx: flat(field("bx")?, "bx")?,
                br: vec("br")?,
                mu: vec("mu")?,
                step_of: vec("step_of")?.iter().map(|&v| v as i64).collect(),
                mu_late: vec("mu_late")?,
                l,
                d: num("d")?,
                u_lim: num("u_lim")?,
            },
            shift: num("shift")? as usize,
            deadline_tol: match doc.get("deadline_tol") {
                Some(v) => v.num().ok_or("deadline_tol: not a number")?,
                None => refgov_core::command::CommandOptions::default().deadline_tol,
            },
            check: doc.get("check").map(parse_check).transpose()?,
            runs,
            solver: match doc.get("solver") {
                None => refgov_core::command::CommandSolver::default(),
                Some(Json::Str(v)) if v == "penalty" => {
                    refgov_core::command::CommandSolver::Penalty
                }
                Some(Json::Str(v)) if v == "bounds" => refgov_core::command::CommandSolver::Bounds,
                Some(_) => return Err("solver: not \"penalty\" or \"bounds\"".into()),
            },
        })
    }

    /// The governor `refgov.command.core_governor(design, max_iter)` builds (the design's
    /// `deadline_tol`, other options at their defaults, as in the Python binding), certifying
    /// when the file has `check`.
    pub fn governor(&self, max_iter: u32) -> refgov_core::command::CommandGovernor {
        self.governor_with(max_iter, refgov_core::command::NO_WORK_BUDGET)
    }

    /// [`CommandBench::governor`] with a work budget per step (instructions).
    pub fn governor_with(
        &self,
        max_iter: u32,
        work_budget: u32,
    ) -> refgov_core::command::CommandGovernor {
        let options = refgov_core::command::CommandOptions {
            max_iter,
            work_budget,
            shift: self.shift,
            deadline_tol: self.deadline_tol,
            solver: self.solver,
            ..Default::default()
        };
        let check = self.check.as_ref().map(CheckDataOwned::as_data);
        refgov_core::command::CommandGovernor::with_check(self.data.as_data(), check, options)
            .expect("exported command design is valid")
    }

    /// The per-sample affine data every step starts from, `f = Fx x + fr r*` and
    /// `b = b0 - Bx x + br r*` (the work no solver can skip: one pass over Fx and Bx).
    /// Writes into `out` (nz + rows, allocated by the caller) and returns its sum.
    #[inline]
    pub fn floor(&self, x: &[f64], r_star: f64, out: &mut [f64]) -> f64 {
        let (n, d) = (self.n, &self.data);
        let (f, b) = out.split_at_mut(self.nz);
        for (i, fi) in f.iter_mut().enumerate() {
            let row = &d.fx[i * n..(i + 1) * n];
            *fi = row.iter().zip(x).map(|(p, q)| p * q).sum::<f64>() + d.fr[i] * r_star;
        }
        for (i, bi) in b.iter_mut().enumerate() {
            let row = &d.bx[i * n..(i + 1) * n];
            *bi = d.b0[i] - row.iter().zip(x).map(|(p, q)| p * q).sum::<f64>() + d.br[i] * r_star;
        }
        out.iter().sum()
    }
}

// ---------------------------------------------------------------------------------------------
// JSON
// ---------------------------------------------------------------------------------------------

/// A parsed JSON value.
#[derive(Debug, Clone, PartialEq)]
pub enum Json {
    /// null
    Null,
    /// true / false
    Bool(bool),
    /// any number
    Num(f64),
    /// a string (escapes other than \" \\ \/ \n \t are kept verbatim)
    Str(String),
    /// an array
    Arr(Vec<Json>),
    /// an object, in file order
    Obj(Vec<(String, Json)>),
}

impl Json {
    /// Parses a whole document.
    pub fn parse(text: &str) -> Result<Json, String> {
        let mut p = Parser {
            s: text.as_bytes(),
            i: 0,
        };
        let v = p.value()?;
        p.ws();
        if p.i != p.s.len() {
            return Err(format!("trailing characters at byte {}", p.i));
        }
        Ok(v)
    }

    /// Member of an object.
    pub fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Json::Obj(kv) => kv.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// A number.
    pub fn num(&self) -> Option<f64> {
        match self {
            Json::Num(v) => Some(*v),
            _ => None,
        }
    }

    /// An array of numbers.
    pub fn vec(&self) -> Option<Vec<f64>> {
        match self {
            Json::Arr(a) => a.iter().map(Json::num).collect(),
            _ => None,
        }
    }

    /// An array of equal-length arrays of numbers, as (rows, cols, row-major data).
    pub fn matrix(&self) -> Option<(usize, usize, Vec<f64>)> {
        let Json::Arr(rows) = self else { return None };
        let mut data = Vec::new();
        let mut cols = None;
        for r in rows {
            let v = r.vec()?;
            if *cols.get_or_insert(v.len()) != v.len() {
                return None;
            }
            data.extend(v);
        }
        Some((rows.len(), cols.unwrap_or(0), data))
    }
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }

    fn expect(&mut self, lit: &str) -> Result<(), String> {
        if self.s[self.i..].starts_with(lit.as_bytes()) {
            self.i += lit.len();
            Ok(())
        } else {
            Err(format!("expected {lit} at byte {}", self.i))
        }
    }

    fn value(&mut self) -> Result<Json, String> {
        self.ws();
        match self.s.get(self.i) {
            None => Err("unexpected end".into()),
            Some(b'{') => {
                self.i += 1;
                let mut kv = Vec::new();
                self.ws();
                if self.s.get(self.i) == Some(&b'}') {
                    self.i += 1;
                    return Ok(Json::Obj(kv));
                }
                loop {
                    self.ws();
                    let Json::Str(k) = self.string()? else {
                        unreachable!()
                    };
                    self.ws();
                    self.expect(":")?;
                    let v = self.value()?;
                    kv.push((k, v));
                    self.ws();
                    match self.s.get(self.i) {
                        Some(b',') => self.i += 1,
                        Some(b'}') => {
                            self.i += 1;
                            return Ok(Json::Obj(kv));
                        }
                        _ => return Err(format!("expected , or }} at byte {}", self.i)),
                    }
                }
            }
            Some(b'[') => {
                self.i += 1;
                let mut a = Vec::new();
                self.ws();
                if self.s.get(self.i) == Some(&b']') {
                    self.i += 1;
                    return Ok(Json::Arr(a));
                }
                loop {
                    a.push(self.value()?);
                    self.ws();
                    match self.s.get(self.i) {
                        Some(b',') => self.i += 1,
                        Some(b']') => {
                            self.i += 1;
                            return Ok(Json::Arr(a));
                        }
                        _ => return Err(format!("expected , or ] at byte {}", self.i)),
                    }
                }
            }
            Some(b'"') => self.string(),
            Some(b't') => self.expect("true").map(|_| Json::Bool(true)),
            Some(b'f') => self.expect("false").map(|_| Json::Bool(false)),
            Some(b'n') => self.expect("null").map(|_| Json::Null),
            Some(_) => {
                let start = self.i;
                while self.i < self.s.len()
                    && matches!(
                        self.s[self.i],
                        b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E'
                    )
                {
                    self.i += 1;
                }
                let t = core::str::from_utf8(&self.s[start..self.i]).map_err(|e| e.to_string())?;
                t.parse::<f64>()
                    .map(Json::Num)
                    .map_err(|e| format!("bad number {t:?} at byte {start}: {e}"))
            }
        }
    }

    fn string(&mut self) -> Result<Json, String> {
        self.expect("\"")?;
        let mut out = String::new();
        while let Some(&c) = self.s.get(self.i) {
            self.i += 1;
            match c {
                b'"' => return Ok(Json::Str(out)),
                b'\\' => {
                    let e = *self.s.get(self.i).ok_or("unexpected end")?;
                    self.i += 1;
                    match e {
                        b'n' => out.push('\n'),
                        b't' => out.push('\t'),
                        b'"' | b'\\' | b'/' => out.push(e as char),
                        _ => {
                            out.push('\\');
                            out.push(e as char);
                        }
                    }
                }
                _ => {
                    // Copy a whole UTF-8 sequence.
                    let start = self.i - 1;
                    let mut end = self.i;
                    while end < self.s.len() && (self.s[end] & 0xC0) == 0x80 {
                        end += 1;
                    }
                    out.push_str(
                        core::str::from_utf8(&self.s[start..end]).map_err(|e| e.to_string())?,
                    );
                    self.i = end;
                }
            }
        }
        Err("unterminated string".into())
    }
}

/// Writes a JSON string literal.
pub fn json_str(s: &str) -> String {
    let mut out = String::from("\"");
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Writes a JSON number (non-finite values become null).
pub fn json_num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "null".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_quantiles_are_close() {
        let mut h = Histogram::new();
        for v in 1..=100_000u64 {
            h.record(v);
        }
        assert_eq!(h.min(), 1);
        assert_eq!(h.max(), 100_000);
        for p in [0.5, 0.99, 0.999] {
            let q = h.quantile(p);
            let exact = p * 100_000.0;
            assert!((q - exact).abs() / exact < 0.01, "p={p}: {q} vs {exact}");
        }
        let mut h = Histogram::new();
        for v in [5, 5, 5, 7] {
            h.record(v);
        }
        assert_eq!(h.quantile(0.5), 5.0);
        assert_eq!(h.quantile(1.0), 7.0);
        assert_eq!(h.fraction_above(5), 0.25);
        assert_eq!(h.fraction_above(7), 0.0);
    }

    #[test]
    fn histogram_buckets_are_contiguous() {
        let mut next = 0;
        for i in 0..Histogram::new().counts.len() {
            let (lo, w) = Histogram::bucket(i);
            assert_eq!(lo, next, "bucket {i}");
            assert_eq!(Histogram::index(lo), i);
            assert_eq!(Histogram::index(lo + w - 1), i);
            next = lo + w;
        }
    }

    #[test]
    fn json_round_trip() {
        let v = Json::parse(r#"{"a": [1, -2.5e3, 3], "b": [[1,2],[3,4]], "s": "x\"y", "n": null}"#)
            .unwrap();
        assert_eq!(v.get("a").unwrap().vec().unwrap(), vec![1.0, -2500.0, 3.0]);
        assert_eq!(
            v.get("b").unwrap().matrix().unwrap(),
            (2, 2, vec![1.0, 2.0, 3.0, 4.0])
        );
        assert_eq!(v.get("s"), Some(&Json::Str("x\"y".into())));
        assert!(Json::parse("[1, 2").is_err());
    }

    #[test]
    fn rows_match_the_definition() {
        let a = DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.0, 0.4]);
        let b = DVector::from_vec(vec![1.0, 2.0]);
        let l = RowDVector::from_vec(vec![3.0, -1.0]);
        let (h, g, m) = constraint_rows(&a, &b, &l, 0.5, 6.0, 3);
        // i = 2: h = L A^2, g = L (B + A B) + D.
        let la2 = &l * &a * &a;
        let g2 = (&l * (&b + &a * &b))[0] + 0.5;
        assert!((h[(4, 0)] - la2[0]).abs() < 1e-12 && (h[(5, 1)] + la2[1]).abs() < 1e-12);
        assert!((g[4] - g2).abs() < 1e-12 && (g[5] + g2).abs() < 1e-12);
        assert_eq!(m.len(), 8);
    }
}
