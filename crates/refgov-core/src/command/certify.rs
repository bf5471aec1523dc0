//! Plan certification: the guarantee for every future sample.
//!
//! A plan is a per-sample controller output sequence `u_0 .. u_{N-1}` over the horizon, then
//! the terminal mode: one constant reference `r_c` held for ever by the unchanged loop. It is
//! *certified* at the state `x` when, on the model from `x` (`r_j = (u_j - L x_j)/D`,
//! `x_{j+1} = A x_j + B r_j`, i.e. `x_{j+1} = Au x_j + Bu u_j` with `Au = A - B L / D`,
//! `Bu = B / D`), every constrained output `z_j = cx x_j + ku u_j + ez r*` (`cx = cz - ku L`,
//! `ku = dz / D`) stays in `[lo, hi]` for `j < N`, and `(x_N, r_c)` lies in the terminal set
//! (the maximal output admissible set of the constant-reference mode, rows
//! `h x + g r_c <= m + e r*`), which is positively invariant under that mode with every output
//! in its limits. A certified plan keeps every limit at every future sample if it is followed;
//! and the *shifted* plan `u_1 .. u_{N-1}, L x_N + D r_c` with the same `r_c` is certified at
//! the next state (the model's `x_1`) by construction. So the governor applies the solver's
//! candidate when it is certified, otherwise the shifted previous plan when that still is, and
//! only when neither is (a disturbance moved the state) its best effort for the current
//! sample, saying so.
//!
//! The check does not simulate what it need not (docs/beyond.md, section 8 "The check's fixed
//! cost"). Each output is classified once, exactly, at construction:
//! * *box* (`cx = 0`, `ez = 0`: the controller output): `z_j = ku u_j` depends on the plan's
//!   value at sample j only, so over the horizon it is one test per plan variable;
//! * *rate* (`ez = 0`, `cx` zero but at one state q that the model makes the last output,
//!   `A[q] = L`, `B[q] = D` exactly: the force rate): `z_j = ku u_j + c u_{j-1}` for `j >= 1`,
//!   one test per distinct pair of consecutive plan variables, and `z_0 = ku u_0 + c x[q]`;
//! * *state* (the rest: stroke, its intersample rows, speed): simulated over the horizon.
//!
//! `x_N` is affine in the plan, `x_N = Au^N x + Q z`, so without state outputs there is no
//! simulation at all. The terminal rows are divided by `|g|` once and sorted by the sign of
//! `g`, so the admitted `r_c` interval is a min and a max over rows (no division per row);
//! a row and its mirror (`-h`, `-g`, `-e`: the two sides of one output at one step, which
//! every terminal set of `refgov.command.terminal_set` consists of) share one product `h x`.
//! The shifted plan's check reuses what the plan's own check proved: its samples `0 .. N-2`
//! are the checked plan's samples `1 .. N-1` (box and rate rows hold unchanged; only the new
//! last sample and the rate row at the state are tested), and its terminal state is the
//! stored prediction `A x_N + B r_c` plus `Au^N (x - x_pred)`, the effect of the state's
//! deviation from the predicted one. Worst case per step: two checks of fixed size,
//! `O(nv + pairs + rows_T n + n (n + nv))` flops, plus `N (n^2 + p_s n)` each with `p_s`
//! state outputs; no allocation, no panic path (`chunks_exact`, zips, `get`).
//! Rows are tested with a rounding tolerance of `tol` times the row's scale.

use alloc::vec::Vec;

use super::data::check_len;
use super::linalg::{cols_mul_add, copy_common, dot};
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

/// [`CheckData`]'s arrays, owned: what a reader of the design fills in and
/// [`as_data`](Self::as_data) lends to the governor's constructor or the bundle writer. Fields
/// as in [`CheckData`]; nothing is checked until a governor is built from it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckDataOwned {
    /// Closed-loop state matrix A (n x n).
    pub a: Vec<f64>,
    /// Closed-loop reference column B (n).
    pub b: Vec<f64>,
    /// Constrained outputs: state coefficients (p x n).
    pub cz: Vec<f64>,
    /// Constrained outputs: reference coefficients (p).
    pub dz: Vec<f64>,
    /// Constrained outputs: original-reference coefficients (p).
    pub ez: Vec<f64>,
    /// Lower limits (p).
    pub lo: Vec<f64>,
    /// Upper limits (p).
    pub hi: Vec<f64>,
    /// For each horizon sample (N), the decision variable holding its controller output.
    pub block_of: Vec<u32>,
    /// Terminal rows: state part (rows_T x n).
    pub th: Vec<f64>,
    /// Terminal rows: reference part (rows_T).
    pub tg: Vec<f64>,
    /// Terminal rows: right-hand side (rows_T).
    pub tm: Vec<f64>,
    /// Terminal rows: original-reference part of the right-hand side (rows_T).
    pub te: Vec<f64>,
    /// Rounding tolerance of the horizon rows, relative to each row's scale.
    pub tol: f64,
    /// Tolerance of the terminal rows, relative to `tm`.
    pub terminal_tol: f64,
}

impl CheckDataOwned {
    /// The real arrays' names in the order of [`reals_mut`](Self::reals_mut): the fields'
    /// names, which are also the keys of the design's `check` dict
    /// (`refgov.command.CommandDesign.core_kwargs()`).
    pub const REALS: [&'static str; 11] = [
        "a", "b", "cz", "dz", "ez", "lo", "hi", "th", "tg", "tm", "te",
    ];

    /// The real arrays in the order of [`REALS`](Self::REALS), for readers that fill them by
    /// name or tag in one loop.
    pub fn reals_mut(&mut self) -> [&mut Vec<f64>; 11] {
        let Self {
            a,
            b,
            cz,
            dz,
            ez,
            lo,
            hi,
            th,
            tg,
            tm,
            te,
            ..
        } = self;
        [a, b, cz, dz, ez, lo, hi, th, tg, tm, te]
    }

    /// The borrowed view the governor and the bundle writer take.
    pub fn as_data(&self) -> CheckData<'_> {
        CheckData {
            a: &self.a,
            b: &self.b,
            cz: &self.cz,
            dz: &self.dz,
            ez: &self.ez,
            lo: &self.lo,
            hi: &self.hi,
            block_of: &self.block_of,
            th: &self.th,
            tg: &self.tg,
            tm: &self.tm,
            te: &self.te,
            tol: self.tol,
            terminal_tol: self.terminal_tol,
        }
    }
}

/// A row of the horizon checked without simulation: `ku * v + c * w` within `[lo, hi]`
/// (slack included), `v` the plan's value at a sample and `w` the previous one (rate rows) or
/// nothing (`c = 0`, box rows).
#[derive(Debug, Clone, Copy)]
struct PlanRow {
    ku: f64,
    c: f64,
    lo: f64,
    hi: f64,
}

impl PlanRow {
    /// Written so that NaN fails.
    #[inline]
    fn holds(&self, v: f64, w: f64) -> bool {
        let z = self.ku * v + self.c * w;
        z <= self.hi && z >= self.lo
    }
}

/// The certification data, owned and classified, with the workspace of one check.
#[derive(Debug, Clone)]
pub(crate) struct Certifier {
    n: usize,
    p: usize,
    /// Horizon samples N.
    horizon: usize,
    /// This sample's rows in `u_0`: `z = cx x + ku u_0 + ez r*` (all p outputs; the fallback
    /// when no plan certifies).
    cx: Vec<f64>,
    ku: Vec<f64>,
    ez: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Per-row slack allowed for rounding (tol times the row's scale).
    slack: Vec<f64>,
    /// Box rows (`c = 0`).
    box_rows: Vec<PlanRow>,
    /// Rate rows and the state q holding the last output.
    rate_rows: Vec<(PlanRow, usize)>,
    /// The plan variables the horizon refers to, each once.
    vars: Vec<u32>,
    /// `(block_of[j-1], block_of[j])` for `j >= 1`, each distinct pair once.
    pairs: Vec<(u32, u32)>,
    /// The first sample's variable.
    first: u32,
    /// Runs of equal `block_of` entries: `(variable, first sample, length)`.
    runs: Vec<(u32, usize, usize)>,
    /// State rows: `cx` (ps x n), `ku`, `ez`, `lo - slack`, `hi + slack`.
    s_cx: Vec<f64>,
    s_ku: Vec<f64>,
    s_ez: Vec<f64>,
    s_lo: Vec<f64>,
    s_hi: Vec<f64>,
    /// The model in the u-parametrization (`Au`, n x n; `Bu`, n) and the terminal mode
    /// (`A`, `B`).
    au: Vec<f64>,
    bu: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    /// `u = l x + d r`.
    l: Vec<f64>,
    d: f64,
    /// `Au^N` (n x n) and the plan's columns of `x_N`, one per variable (nv x n).
    au_n: Vec<f64>,
    qt: Vec<f64>,
    /// Terminal rows as two-sided pairs ([`pairs_min`] layout, chunks of [`LANES`] pairs;
    /// slack included in m), each row a value `m + e r* + h x`: `t_rc`, the rows with `g != 0`
    /// divided by `|g|`, a `g > 0` row (it admits `r_c <=` its value) paired with its mirror
    /// `g < 0` row (`r_c >= -`its value), which shares `d = e r* + h x`; `t_zero`, the rows
    /// with `g = 0` (value `>= 0`), paired the same way. A row without a mirror has a side
    /// that never attains the minimum.
    t_rc: Vec<Lanes>,
    t_zero: Vec<Lanes>,
    /// The `g != 0` pairs' groups ([`GroupBound`], [`GROUP_CHUNKS`] chunks of `t_rc` each),
    /// their centres' `h` and weights of `|x|` (2n per group), and which groups the last
    /// terminal test scanned row by row.
    t_groups: Vec<GroupBound>,
    t_group_h: Vec<f64>,
    t_seen: Vec<bool>,
    /// Bounds of the rows' data (largest |m|, |e|, sum of |h|), against overflow.
    t_bound: [f64; 3],
    /// The held (shifted) plan's predicted state for the coming sample and its predicted
    /// terminal state (`A x_N + B r_c`).
    pred_x: Vec<f64>,
    pred_xn: Vec<f64>,
    xj: Vec<f64>,
    /// The last certified plan's terminal state `x_N`.
    xn: Vec<f64>,
    dx: Vec<f64>,
    /// The braking fallback's lead output (None: no state output, nothing to brake for).
    brake: Option<Brake>,
    /// The braking simulation's state and its rows' values (`G x`).
    bx: Vec<f64>,
    bout: Vec<f64>,
}

/// The braking fallback of an uncertified sample (docs/beyond.md, "After the disturbance"):
/// the *lead* output (the first state output without the controller output in it: the
/// stroke at the sample, else the speed) and its *motion* `m x`, whose sign is the direction
/// of travel: for a position-like lead (`ez != 0`, a deviation from r*) its free change over
/// one sample, `cx (Au - I) x` (`v Ts` for a rigid body), for a speed-like one its value.
/// Braking drives the next sample's motion to zero as fast as this sample's limits allow:
/// `u = clamp(-m Au x / (m Bu), lo, hi)` over the rows with u in them (the controller output
/// box, the rate from the last output, the stroke between the samples), which is the limit
/// opposing the motion (ramped at the rate limit) until the stage is nearly stopped. For the
/// rigid stage that braking minimizes the excursion and only lowers the speed.
#[derive(Debug, Clone)]
struct Brake {
    /// The lead output's index among the outputs.
    row: usize,
    /// The motion functional (n).
    m: Vec<f64>,
    /// `m Au` (n) and `m Bu`: the next sample's motion is `ma x + mb u`.
    ma: Vec<f64>,
    mb: f64,
    /// Every linear functional one braking sample needs, as one matrix `G` of `rows` rows
    /// (row-major, a column per state of `support`): `Au` (a row per state of `support`),
    /// the
    /// outputs without the controller output in them (`ps`: `c x + e r*` within
    /// `[slo, shi]`, slack included), those with it divided by their `ku` (`pu`: they admit
    /// `u` in `[ulo - c x - e r*, uhi - c x - e r*]`), then `m` and `m Au`; `ge` the rows'
    /// `e` (zero but for the outputs).
    g: Vec<f64>,
    ge: Vec<f64>,
    rows: usize,
    /// The states `G` reads (its columns; `Au`'s rows and columns restricted to them) and
    /// `Bu` on them: the simulation's state.
    support: Vec<usize>,
    bu: Vec<f64>,
    /// `Au`'s rows of the support over every state (the step from the governor's state).
    first: Vec<f64>,
    slo: Vec<f64>,
    shi: Vec<f64>,
    ulo: Vec<f64>,
    uhi: Vec<f64>,
}

/// Relative motion below which the stage counts as stopped (braking's last sample zeroes the
/// next motion up to rounding).
const STOPPED: f64 = 1e-12;

/// A certified plan's terminal data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Certified {
    /// The terminal constant reference.
    pub(crate) r_c: f64,
    /// The terminal mode's first output `L x_N + D r_c` (the shifted plan's last entry).
    pub(crate) u_next: f64,
}

/// `y = M x` for the row-major `M` (rows of `x.len()`), over the common length.
fn mat_vec(m: &[f64], x: &[f64], y: &mut [f64]) {
    for (yi, row) in y.iter_mut().zip(m.chunks_exact(x.len().max(1))) {
        *yi = dot(row, x);
    }
}

impl Certifier {
    /// Validates the data against the loop size `n`, the output row `(l, d)` and `nz`
    /// decision variables, classifies the outputs and forms the fixed matrices.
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
        if c.block_of[0] != 0 {
            return Err(Error::Range(
                "check block_of",
                "the first sample must be variable 0 (z_0 = u_0, the applied output)",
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
        let slack: Vec<f64> =
            c.lo.iter()
                .zip(c.hi)
                .map(|(l, h)| c.tol * l.abs().max(h.abs()).max(f64::MIN_POSITIVE))
                .collect();
        let ku: Vec<f64> = c.dz.iter().map(|v| v / d).collect();
        let mut cx = c.cz.to_vec();
        for i in 0..p {
            for q in 0..n {
                cx[i * n + q] -= ku[i] * l[q];
            }
        }
        // The model in the u-parametrization.
        let mut au = c.a.to_vec();
        for i in 0..n {
            for q in 0..n {
                au[i * n + q] -= c.b[i] * l[q] / d;
            }
        }
        let bu: Vec<f64> = c.b.iter().map(|v| v / d).collect();
        // Classify the outputs.
        let (mut box_rows, mut rate_rows) = (Vec::new(), Vec::new());
        let (mut s_cx, mut s_ku, mut s_ez, mut s_lo, mut s_hi) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for i in 0..p {
            let row = &cx[i * n..(i + 1) * n];
            let nonzero: Vec<usize> = (0..n).filter(|&q| row[q] != 0.0).collect();
            let (lo, hi) = (c.lo[i] - slack[i], c.hi[i] + slack[i]);
            let plan_row = |cq: f64| PlanRow {
                ku: ku[i],
                c: cq,
                lo,
                hi,
            };
            if c.ez[i] == 0.0 && nonzero.is_empty() {
                box_rows.push(plan_row(0.0));
                continue;
            }
            if c.ez[i] == 0.0 && nonzero.len() == 1 {
                let q = nonzero[0];
                // State q is the last output exactly when the model sets it to `L x + D r`.
                if c.a[q * n..(q + 1) * n] == *l && c.b[q] == d {
                    rate_rows.push((plan_row(row[q]), q));
                    continue;
                }
            }
            s_cx.extend_from_slice(row);
            s_ku.push(ku[i]);
            s_ez.push(c.ez[i]);
            s_lo.push(lo);
            s_hi.push(hi);
        }
        // The plan's structure.
        let horizon = c.block_of.len();
        let mut vars: Vec<u32> = c.block_of.to_vec();
        vars.sort_unstable();
        vars.dedup();
        let nv = vars.last().map_or(0, |&k| k as usize + 1);
        let mut pairs: Vec<(u32, u32)> = c.block_of.windows(2).map(|w| (w[0], w[1])).collect();
        pairs.sort_unstable();
        pairs.dedup();
        let mut runs: Vec<(u32, usize, usize)> = Vec::new();
        for (j, &k) in c.block_of.iter().enumerate() {
            match runs.last_mut() {
                Some(run) if run.0 == k => run.2 += 1,
                _ => runs.push((k, j, 1)),
            }
        }
        // x_N = Au^N x + sum_j Au^(N-1-j) Bu u_j: walk j backwards with P = Au^(N-1-j).
        let mut pw = identity(n);
        let mut qt = alloc::vec![0.0; nv * n];
        for &k in c.block_of.iter().rev() {
            let col = mat_vec_owned(&pw, &bu);
            for (e, v) in qt[k as usize * n..(k as usize + 1) * n]
                .iter_mut()
                .zip(&col)
            {
                *e += v;
            }
            pw = mat_mul(&pw, &au, n);
        }
        let au_n = pw;
        let brake = lead_output(&cx, &ku, c, &slack, (&au, &bu, l, d), n);
        let brake_rows = brake.as_ref().map_or(0, |b| b.rows);
        // Terminal rows: normalized by |g|, grouped by the sign of g, then paired.
        let mut groups: [Vec<TerminalRow>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        let mut t_bound = [0.0f64; 3];
        for i in 0..nt {
            let g = c.tg[i];
            let s = c.terminal_tol * c.tm[i].abs().max(f64::MIN_POSITIVE);
            // v = (tm + s + te r* - th x) * scale: the row admits r_c <= v (g > 0, scale 1/g),
            // r_c >= -v (g < 0, scale -1/g, so that every group is a minimum) or holds if
            // v >= 0 (g = 0).
            let (group, scale) = if g > 0.0 {
                (0, 1.0 / g)
            } else if g < 0.0 {
                (1, -1.0 / g)
            } else {
                (2, 1.0)
            };
            let (m, e) = ((c.tm[i] + s) * scale, c.te[i] * scale);
            let h: Vec<f64> = (0..n).map(|q| -c.th[i * n + q] * scale).collect();
            t_bound[0] = t_bound[0].max(m.abs());
            t_bound[1] = t_bound[1].max(e.abs());
            t_bound[2] = t_bound[2].max(h.iter().map(|v| v.abs()).sum());
            let strict = (1.0 - NEW_PLAN_SLACK) * s * scale;
            groups[group].push(TerminalRow { m, e, h, strict });
        }
        let [up, dn, zero] = groups;
        let rc_pairs = pair_rows(up, dn);
        let t_rc = chunk_pairs(&rc_pairs, n);
        let (t_groups, t_group_h) = group_bounds(&rc_pairs, n);
        // The g = 0 rows: one side each (split by the sign of their first nonzero
        // coefficient, so that a row and its mirror land on opposite sides).
        let (z_up, z_dn): (Vec<TerminalRow>, Vec<TerminalRow>) =
            zero.into_iter().partition(leading_positive);
        let t_zero = chunk_pairs(&pair_rows(z_up, z_dn), n);
        Ok(Self {
            n,
            p,
            horizon,
            cx,
            ku,
            ez: c.ez.to_vec(),
            lo: c.lo.to_vec(),
            hi: c.hi.to_vec(),
            slack,
            box_rows,
            rate_rows,
            vars,
            pairs,
            first: c.block_of[0],
            runs,
            s_cx,
            s_ku,
            s_ez,
            s_lo,
            s_hi,
            au,
            bu,
            a: c.a.to_vec(),
            b: c.b.to_vec(),
            l: l.to_vec(),
            d,
            au_n,
            qt,
            t_rc,
            t_zero,
            t_seen: alloc::vec![false; t_groups.len()],
            t_groups,
            t_group_h,
            t_bound,
            pred_x: alloc::vec![0.0; n],
            pred_xn: alloc::vec![0.0; n],
            xj: alloc::vec![0.0; n],
            xn: alloc::vec![0.0; n],
            dx: alloc::vec![0.0; n],
            brake,
            bx: alloc::vec![0.0; n],
            bout: alloc::vec![0.0; brake_rows],
        })
    }

    /// Number of outputs simulated over the horizon (the others need no simulation).
    #[cfg(test)]
    pub(crate) fn state_outputs(&self) -> usize {
        self.s_ku.len()
    }

    /// The terminal rows' layout: (pairs with both sides, rows without a mirror), over the
    /// `g != 0` and the `g = 0` rows.
    #[cfg(test)]
    pub(crate) fn terminal_pairs(&self) -> (usize, usize) {
        let (mut both, mut single) = (0, 0);
        for data in [&self.t_rc, &self.t_zero] {
            for chunk in data.chunks_exact(self.n + 5) {
                for i in 0..LANES {
                    match [chunk[0].0[i] != f64::MAX, chunk[2].0[i] != f64::MAX] {
                        [true, true] => both += 1,
                        [false, false] => {}
                        _ => single += 1,
                    }
                }
            }
        }
        (both, single)
    }

    /// The state outputs at `x` with controller output `u` keep their limits (slack in
    /// `s_lo`/`s_hi`; written so that NaN fails).
    #[inline]
    fn state_rows_ok(&self, x: &[f64], u: f64, r_star: f64) -> bool {
        let rows = self
            .s_cx
            .chunks_exact(self.n.max(1))
            .zip(self.s_ku.iter().zip(&self.s_ez))
            .zip(self.s_lo.iter().zip(&self.s_hi));
        for ((row, (ku, ez)), (lo, hi)) in rows {
            let z = dot_small(row, x, ku * u + ez * r_star);
            if !(z <= *hi && z >= *lo) {
                return false;
            }
        }
        true
    }

    /// One sample of the model: `xn = Au xj + Bu u`, then swapped into `xj`.
    #[inline]
    fn model_step(&mut self, u: f64) {
        let n = self.n.max(1);
        for ((xn, row), bu) in self
            .xn
            .iter_mut()
            .zip(self.au.chunks_exact(n))
            .zip(&self.bu)
        {
            *xn = dot_small(row, &self.xj, bu * u);
        }
        core::mem::swap(&mut self.xj, &mut self.xn);
    }

    /// Simulates the state outputs over the horizon from `x` for the plan `u(j)`, testing
    /// every sample; the end state into `xn`.
    fn simulate(&mut self, x: &[f64], r_star: f64, u: impl Fn(usize) -> f64) -> bool {
        copy_common(&mut self.xj, x);
        for j in 0..self.horizon {
            let uj = u(j);
            if !self.state_rows_ok(&self.xj, uj, r_star) {
                return false;
            }
            self.model_step(uj);
        }
        copy_common(&mut self.xn, &self.xj);
        true
    }

    /// The rate rows at the first sample: `ku u_0 + c x[q]`.
    fn first_rate_ok(&self, x: &[f64], u0: f64) -> bool {
        self.rate_rows
            .iter()
            .all(|(row, q)| row.holds(u0, x.get(*q).copied().unwrap_or(f64::NAN)))
    }

    /// An interval `[lo, hi]` of terminal references admitted at `xn` (all rows with
    /// `g = 0` holding) that decides `target` (the new plan's r*, the held plan's `r_c`)
    /// exactly as the whole admitted interval does, or None where that one is empty.
    ///
    /// Per group of pairs ([`GroupBound`]) one product with its centre bounds every row's
    /// computed value from below; a group whose bound does not admit `target` is scanned row
    /// by row (the full scan's kernel, the same values). Then every row not scanned admits
    /// `target`, so a side whose scanned minimum is below its threshold has that minimum as
    /// its exact minimum, and a side whose minimum admits it admits it everywhere. Both
    /// sides admitting: `[target, target]` (the admitted interval contains it). Both not:
    /// empty, as the exact ends say. One side not, for a new plan (whose `r_c` is then the
    /// other side's exact end if the interval is not empty): the groups not yet scanned too,
    /// the exact interval. For a held plan one side not admitting `r_c` rejects it whatever
    /// the other side's exact end. The work: the groups' bounds, plus at most every row once.
    #[inline(never)]
    fn terminal_interval(
        &mut self,
        r_star: f64,
        new_plan: bool,
        target: f64,
    ) -> Option<(f64, f64)> {
        self.terminal_guard(r_star)?;
        let Self {
            n,
            xn,
            t_rc,
            t_zero,
            t_groups,
            t_group_h,
            t_seen,
            ..
        } = self;
        let n = *n;
        let (z_up, z_dn) = pairs_min(t_zero, n, xn, r_star, new_plan);
        if !(z_up >= 0.0 && z_dn >= 0.0) {
            return None;
        }
        let stride = n.saturating_add(5).saturating_mul(GROUP_CHUNKS);
        let all = groups_seen(
            (t_groups, t_group_h),
            xn,
            (r_star, new_plan, target),
            t_seen,
        );
        let scan = |seen: bool| scan_groups(t_rc, stride, t_seen, seen, (n, xn, r_star, new_plan));
        let (mut up, mut dn) = scan(true);
        let (up_ok, dn_ok) = (up >= target, dn >= -target);
        if up_ok && dn_ok {
            return Some((target, target));
        }
        if new_plan && up_ok != dn_ok && !all {
            let (a, b) = scan(false);
            up = up.min(a);
            dn = dn.min(b);
        }
        let (hi, lo) = (up, -dn);
        (lo <= hi).then_some((lo, hi))
    }

    /// Some if every row value is finite (no overflow, so no NaN that a minimum would skip):
    /// the state within 1e150 and the rows' bound below 1e300; else None.
    #[inline]
    fn terminal_guard(&self, r_star: f64) -> Option<()> {
        let lim = 1e150;
        if !self.xn.iter().all(|v| v.abs() <= lim) {
            return None;
        }
        let xmax = self.xn.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let [mb, eb, hb] = self.t_bound;
        // (Finite operands: no NaN here; an infinite r* was refused by the step.)
        if mb + eb * r_star.abs() + hb * xmax >= 1e300 || r_star.is_nan() {
            return None;
        }
        Some(())
    }

    /// The terminal part of a check: `r_c` (given, or the admitted one nearest to `r_star`)
    /// admitted at `xn`, and the terminal mode's first output.
    fn terminal(&mut self, r_star: f64, r_c: Option<f64>) -> Option<Certified> {
        // A new plan (no r_c given) meets the rows with the strict slack, a held one with the
        // full slack (NEW_PLAN_SLACK).
        let (lo, hi) = self.terminal_interval(r_star, r_c.is_none(), r_c.unwrap_or(r_star))?;
        let r_c = match r_c {
            Some(rc) => rc,
            // `clamp`'s own arithmetic, without its panic on unordered bounds (lo <= hi).
            None => {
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
        let u_next = dot(&self.l, &self.xn) + self.d * r_c;
        u_next.is_finite().then_some(Certified { r_c, u_next })
    }

    /// Checks the solver's plan `z` (the horizon's outputs `z[block_of[j]]`) from `x`, with
    /// the admitted terminal reference nearest to `r_star`. On success `x_N` is kept for
    /// [`Certifier::advance`].
    #[inline(never)]
    pub(crate) fn check_plan(&mut self, x: &[f64], r_star: f64, z: &[f64]) -> Option<Certified> {
        let at = |k: u32| z.get(k as usize).copied().unwrap_or(f64::NAN);
        // Box rows: one test per variable; rate rows: per distinct consecutive pair.
        for &k in &self.vars {
            let v = at(k);
            if !self.box_rows.iter().all(|row| row.holds(v, 0.0)) {
                return None;
            }
        }
        if !self.first_rate_ok(x, at(self.first)) {
            return None;
        }
        // (Without rate rows the pairs have nothing to test.)
        if !self.rate_rows.is_empty() {
            for &(k0, k1) in &self.pairs {
                let (w, v) = (at(k0), at(k1));
                if !self.rate_rows.iter().all(|(row, _)| row.holds(v, w)) {
                    return None;
                }
            }
        }
        if self.s_ku.is_empty() {
            // x_N = Au^N x + Q z, no simulation.
            mat_vec(&self.au_n, x, &mut self.xn);
            let nv = self.qt.len() / self.n.max(1);
            plan_columns(&self.qt, self.n, z.get(..nv).unwrap_or(&[]), &mut self.xn);
        } else if !self.simulate_blocks(x, r_star, z) {
            return None;
        }
        self.terminal(r_star, None)
    }

    /// The state rows' simulation of the block plan `z`.
    fn simulate_blocks(&mut self, x: &[f64], r_star: f64, z: &[f64]) -> bool {
        copy_common(&mut self.xj, x);
        for r in 0..self.runs.len() {
            let Some(&(k, _, len)) = self.runs.get(r) else {
                break;
            };
            let uj = z.get(k as usize).copied().unwrap_or(f64::NAN);
            for _ in 0..len {
                if !self.state_rows_ok(&self.xj, uj, r_star) {
                    return false;
                }
                self.model_step(uj);
            }
        }
        copy_common(&mut self.xn, &self.xj);
        true
    }

    /// Checks the held plan `u` (the shifted certified plan, per sample) with its `r_c` at
    /// the state `x`: the new last sample's box and rate rows, the rate rows at `x`, the
    /// state rows by simulation (when there are any), and the terminal rows at its end state
    /// (the prediction plus the deviation's effect, or the simulated one). On success `x_N`
    /// is kept for [`Certifier::advance`].
    #[inline(never)]
    pub(crate) fn check_shifted(
        &mut self,
        x: &[f64],
        r_star: f64,
        u: &[f64],
        r_c: f64,
    ) -> Option<Certified> {
        let (Some(&last), Some(&u0)) = (u.last(), u.first()) else {
            return None;
        };
        // The sample before the last (N >= 2; with N = 1 the only rate row is the first).
        let before = u
            .len()
            .checked_sub(2)
            .and_then(|i| u.get(i))
            .copied()
            .unwrap_or(f64::NAN);
        let rows_ok = self.box_rows.iter().all(|row| row.holds(last, 0.0))
            && self.first_rate_ok(x, u0)
            && (u.len() < 2
                || self
                    .rate_rows
                    .iter()
                    .all(|(row, _)| row.holds(last, before)));
        if !rows_ok {
            return None;
        }
        if self.s_ku.is_empty() {
            for ((d, xi), pi) in self.dx.iter_mut().zip(x).zip(&self.pred_x) {
                *d = xi - pi;
            }
            mat_vec(&self.au_n, &self.dx, &mut self.xn);
            for (xn, p) in self.xn.iter_mut().zip(&self.pred_xn) {
                *xn += p;
            }
        } else if !self.simulate(x, r_star, |j| u.get(j).copied().unwrap_or(f64::NAN)) {
            return None;
        }
        self.terminal(r_star, Some(r_c))
    }

    /// After a certified plan (the last check's) is applied at `x` with output `u0`: the
    /// prediction of the next state (`Au x + Bu u0`) and of the shifted plan's terminal state
    /// (`A x_N + B r_c`).
    pub(crate) fn advance(&mut self, x: &[f64], u0: f64, r_c: f64) {
        let n = self.n.max(1);
        for ((p, row), bu) in self
            .pred_x
            .iter_mut()
            .zip(self.au.chunks_exact(n))
            .zip(&self.bu)
        {
            *p = dot(row, x) + bu * u0;
        }
        for ((p, row), b) in self
            .pred_xn
            .iter_mut()
            .zip(self.a.chunks_exact(n))
            .zip(&self.b)
        {
            *p = dot(row, &self.xn) + b * r_c;
        }
    }

    /// `plan[j] = z[block_of[j + 1]]` for `j < N - 1` (the plan shifted by one sample), by
    /// runs; the last entry is left to the caller.
    pub(crate) fn fill_shifted(&self, z: &[f64], plan: &mut [f64]) {
        for &(k, start, len) in &self.runs {
            let v = z.get(k as usize).copied().unwrap_or(f64::NAN);
            let (a, b) = (start.saturating_sub(1), (start + len).saturating_sub(1));
            if let Some(s) = plan.get_mut(a..b.min(self.horizon.saturating_sub(1))) {
                s.fill(v);
            }
        }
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
    /// Whether the braking fallback has a lead output to brake for (a state output exists).
    pub(crate) fn brakes(&self) -> bool {
        self.brake.is_some()
    }

    /// Braking's output at `x` ([`Brake`]): the one that zeroes the next sample's motion,
    /// within this sample's limits `[lo, hi]` (the caller's [`Certifier::current_interval`]);
    /// NaN without a lead output or when the interval is empty.
    pub(crate) fn brake_output(&self, x: &[f64], lo: f64, hi: f64) -> f64 {
        let Some(brake) = &self.brake else {
            return f64::NAN;
        };
        if lo > hi || lo.is_nan() || hi.is_nan() {
            return f64::NAN;
        }
        let u = clamp(-dot_small(&brake.ma, x, 0.0) / brake.mb, lo, hi);
        if u.is_finite() {
            u
        } else {
            f64::NAN
        }
    }

    /// At a state where a limit is already broken: whether braking makes it smaller, i.e.
    /// the lead output is within its limits (another one, the speed, is past: braking only
    /// lowers it) or is past one and moving further out. At rest past it (a motion within the
    /// row's rounding slack, of either sign), the motion that the candidate output `u` starts
    /// decides: braking holds the stage if `u` would move it further out, and `u` lets it back
    /// in otherwise (the sign of a rounding must not decide).
    pub(crate) fn moving_out(&self, x: &[f64], r_star: f64, u: f64) -> bool {
        let Some(brake) = &self.brake else {
            return false;
        };
        let i = brake.row;
        let n = self.n;
        let (Some(row), Some(ez), Some(lo), Some(hi), Some(slack)) = (
            self.cx.get(i * n..(i + 1) * n),
            self.ez.get(i),
            self.lo.get(i),
            self.hi.get(i),
            self.slack.get(i),
        ) else {
            return false;
        };
        let z = dot_small(row, x, ez * r_star);
        let s = dot_small(&brake.m, x, 0.0);
        let s = if s.abs() <= *slack {
            dot_small(&brake.ma, x, brake.mb * u)
        } else {
            s
        };
        if z > hi + slack {
            s > *slack
        } else if z < lo - slack {
            s < -*slack
        } else {
            true
        }
    }

    /// Whether braking keeps every limit until the stage stops from the model's next state
    /// after applying `u` at `x` (the fallback's test of a candidate output). Out of line so
    /// that callgrind counts it (docs/beyond.md, "After the disturbance").
    #[inline(never)]
    pub(crate) fn stops_after(&mut self, x: &[f64], u: f64, r_star: f64) -> bool {
        if self.brake.is_none() {
            return true;
        }
        // bx = Au x + Bu u on the support.
        if let Some(brake) = &self.brake {
            let rows = brake.first.chunks_exact(self.n.max(1)).zip(&brake.bu);
            for (xn, (row, bu)) in self.bx.iter_mut().zip(rows) {
                *xn = dot_small(row, x, bu * u);
            }
        }
        self.brake_from_bx(r_star)
    }

    /// Whether braking from the state in `bx` keeps every limit at every sample until the
    /// motion turns (the stage stops), within `N + 1` samples, each one product `G x` (at
    /// most `(n + p + 2) n` multiply-adds) and `O(p + n)` tests (its trajectory overwrites
    /// `bx`).
    fn brake_from_bx(&mut self, r_star: f64) -> bool {
        let Self {
            brake,
            bx,
            bout,
            horizon,
            ..
        } = self;
        let Some(brake) = brake else {
            return true;
        };
        let (n, ps, pu) = (brake.support.len(), brake.slo.len(), brake.ulo.len());
        let Some(bx) = bx.get_mut(..n) else {
            return false;
        };
        let mut s0 = 0.0;
        for j in 0..=*horizon {
            // Row by row: a handful of states, where a column pass costs more in setup.
            let g = brake.g.chunks_exact(n.max(1)).zip(&brake.ge);
            for (o, (row, e)) in bout.iter_mut().zip(g) {
                *o = dot_small(row, bx, e * r_star);
            }
            let (Some(ax), Some(srows), Some(urows), Some(&s), Some(&t)) = (
                bout.get(..n),
                bout.get(n..n + ps),
                bout.get(n + ps..n + ps + pu),
                bout.get(n + ps + pu),
                bout.get(n + ps + pu + 1),
            ) else {
                return false;
            };
            let rows = srows.iter().zip(&brake.slo).zip(&brake.shi);
            if !rows.into_iter().all(|((z, lo), hi)| *z <= *hi && *z >= *lo) {
                return false;
            }
            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
            for ((base, l), h) in urows.iter().zip(&brake.ulo).zip(&brake.uhi) {
                // Written so that a NaN is taken (and fails the test below).
                let (a, b) = (l - base, h - base);
                if a > lo || a.is_nan() {
                    lo = a;
                }
                if b < hi || b.is_nan() {
                    hi = b;
                }
            }
            if lo > hi || lo.is_nan() || hi.is_nan() {
                return false;
            }
            if j == 0 {
                s0 = s;
            }
            // Stopped (turned, or at rest from the start): every sample up to here held.
            if s0 == 0.0 || (j > 0 && (s * s0 <= 0.0 || s.abs() <= STOPPED * s0.abs())) {
                return true;
            }
            // The output that zeroes the next sample's motion, within this sample's limits:
            // the limit opposing the motion until the stage is nearly stopped.
            let u = clamp(-t / brake.mb, lo, hi);
            if !u.is_finite() {
                return false;
            }
            for ((x, a), b) in bx.iter_mut().zip(ax).zip(&brake.bu) {
                *x = a + b * u;
            }
        }
        false
    }
}

/// `v` moved into `[lo, hi]` (`lo <= hi`, not NaN: checked by the callers), without
/// `f64::clamp`'s panic path; a NaN `v` stays NaN.
fn clamp(v: f64, lo: f64, hi: f64) -> f64 {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

/// The braking fallback's lead output (see [`Brake`]): the first output with no controller
/// output in it (`ku = 0`) and a state part, and its motion; None without one or when the
/// controller output cannot change the motion (`m Bu = 0`). Construction only.
fn lead_output(
    cx: &[f64],
    ku: &[f64],
    c: &CheckData<'_>,
    slack: &[f64],
    (au, bu, l, d): (&[f64], &[f64], &[f64], f64),
    n: usize,
) -> Option<Brake> {
    // `Au = A - B L / D` where the two terms cancel (the plant's rows in the controller's
    // states, the last output's row: zero in exact arithmetic) is rounding: taken as zero, so
    // that the braking model reads only the states that matter.
    let mut au = au.to_vec();
    let bu = bu.to_vec();
    for i in 0..n {
        for q in 0..n {
            let (t1, t2) = (c.a[i * n + q], c.b[i] * l[q] / d);
            if (t1 - t2).abs() <= 64.0 * f64::EPSILON * (t1.abs() + t2.abs()) {
                au[i * n + q] = 0.0;
            }
        }
    }
    let (au, bu) = (&au[..], &bu[..]);
    let ez = c.ez;
    let mut rows = cx.chunks_exact(n.max(1)).zip(ku).zip(ez).enumerate();
    let (index, ((row, _), ez)) =
        rows.find(|(_, ((row, &k), _))| k == 0.0 && row.iter().any(|v| *v != 0.0))?;
    let times_au = |v: &[f64]| -> Vec<f64> {
        (0..n)
            .map(|q| (0..n).map(|i| v[i] * au[i * n + q]).sum())
            .collect()
    };
    let m: Vec<f64> = if *ez != 0.0 {
        // A position: its free change over one sample.
        times_au(row).iter().zip(row).map(|(a, c)| a - c).collect()
    } else {
        row.to_vec()
    };
    let ma = times_au(&m);
    let mb: f64 = m.iter().zip(bu).map(|(a, b)| a * b).sum();
    // The states braking's rows depend on (the plant's and the last output's for a stage
    // loop, not the controller's: in the u-parametrization nothing reads them), closed under
    // the model: the simulation runs on those only.
    let mut used: Vec<bool> = (0..n)
        .map(|q| cx.chunks_exact(n.max(1)).any(|r| r[q] != 0.0) || m[q] != 0.0 || ma[q] != 0.0)
        .collect();
    loop {
        let grow: Vec<usize> = (0..n)
            .filter(|&q| !used[q] && (0..n).any(|i| used[i] && au[i * n + q] != 0.0))
            .collect();
        if grow.is_empty() {
            break;
        }
        grow.iter().for_each(|&q| used[q] = true);
    }
    let support: Vec<usize> = (0..n).filter(|&q| used[q]).collect();
    let ns = support.len();
    let on_support = |row: &[f64]| -> Vec<f64> { support.iter().map(|&q| row[q]).collect() };
    // G's rows (row-major here, transposed below) and their e.
    let mut g: Vec<f64> = Vec::new();
    for &i in &support {
        g.extend(on_support(&au[i * n..(i + 1) * n]));
    }
    let mut ge = alloc::vec![0.0; ns];
    let (mut slo, mut shi, mut ulo, mut uhi) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut urows: Vec<f64> = Vec::new();
    let mut ue: Vec<f64> = Vec::new();
    for (i, row) in cx.chunks_exact(n.max(1)).enumerate() {
        let (k, e, lo, hi) = (ku[i], c.ez[i], c.lo[i], c.hi[i]);
        if k == 0.0 {
            g.extend(on_support(row));
            ge.push(e);
            slo.push(lo - slack[i]);
            shi.push(hi + slack[i]);
        } else {
            urows.extend(on_support(row).iter().map(|v| v / k));
            ue.push(e / k);
            let (a, b) = (lo / k, hi / k);
            ulo.push(a.min(b));
            uhi.push(a.max(b));
        }
    }
    g.extend_from_slice(&urows);
    ge.extend_from_slice(&ue);
    g.extend(on_support(&m));
    g.extend(on_support(&ma));
    let bu_s = on_support(bu);
    let first: Vec<f64> = support
        .iter()
        .flat_map(|&i| au[i * n..(i + 1) * n].iter().copied())
        .collect();
    ge.extend_from_slice(&[0.0, 0.0]);
    let rows = ge.len();
    let finite = g.iter().chain(&ge).all(|v| v.is_finite());
    (mb != 0.0 && mb.is_finite() && finite).then_some(Brake {
        row: index,
        m,
        ma,
        mb,
        g,
        ge,
        rows,
        support,
        bu: bu_s,
        first,
        slo,
        shi,
        ulo,
        uhi,
    })
}

/// `out += Q z` for the plan's columns `qt` (one of `out.len() = n` per variable): exactly
/// [`cols_mul_add`]'s arithmetic (per entry, each quad of columns added as `(v0 c0 + v1 c1) +
/// (v2 c2 + v3 c3)`, then the remaining columns one by one), bit for bit, with a kernel per
/// loop size (n = 1..8) that keeps `out` in registers: `cols_mul_add`'s passes over a column
/// of 4 cost more in setup than in products (441 instructions for 13 columns).
fn plan_columns(qt: &[f64], n: usize, z: &[f64], out: &mut [f64]) {
    macro_rules! fixed {
        ($($k:literal)*) => {
            match n {
                $($k => match <&mut [f64; $k]>::try_from(&mut *out) {
                    Ok(o) => plan_columns_n(qt, z, o),
                    Err(_) => cols_mul_add(qt, n, z, out),
                },)*
                _ => cols_mul_add(qt, n, z, out),
            }
        };
    }
    fixed!(1 2 3 4 5 6 7 8)
}

/// [`plan_columns`] for `N` states.
#[inline]
fn plan_columns_n<const N: usize>(qt: &[f64], z: &[f64], out: &mut [f64; N]) {
    let mut o = *out;
    let quads = qt.chunks_exact(4 * N);
    let rest = quads.remainder();
    let zq = z.chunks_exact(4);
    let zr = zq.remainder();
    for (block, v) in quads.zip(zq) {
        let mut cs = block.chunks_exact(N);
        let (Some(c0), Some(c1), Some(c2), Some(c3)) = (cs.next(), cs.next(), cs.next(), cs.next())
        else {
            break;
        };
        let (Ok(c0), Ok(c1), Ok(c2), Ok(c3), Ok(v)) = (
            <&[f64; N]>::try_from(c0),
            <&[f64; N]>::try_from(c1),
            <&[f64; N]>::try_from(c2),
            <&[f64; N]>::try_from(c3),
            <&[f64; 4]>::try_from(v),
        ) else {
            break;
        };
        for l in 0..N {
            o[l] += (v[0] * c0[l] + v[1] * c1[l]) + (v[2] * c2[l] + v[3] * c3[l]);
        }
    }
    for (col, &v) in rest.chunks_exact(N).zip(zr) {
        let Ok(col) = <&[f64; N]>::try_from(col) else {
            break;
        };
        for l in 0..N {
            o[l] += v * col[l];
        }
    }
    *out = o;
}

/// `c + a . b` in one running sum: the state rows' simulation has n of 4-6, where the
/// four-lane [`dot`] costs more in setup than in products.
#[inline]
fn dot_small(a: &[f64], b: &[f64], c: f64) -> f64 {
    a.iter().zip(b).fold(c, |s, (x, y)| s + x * y)
}

/// Rows per chunk of the terminal rows' layout.
const LANES: usize = 4;

/// One quantity of [`LANES`] terminal pairs, aligned so that the packed operations can read
/// it in place (SSE2 takes a memory operand only when it is 16-byte aligned). Not more than
/// 16: the C ABI's workspace dry run is exact only for alignments up to its bump pointer's
/// 16 bytes (a 64-byte alignment made `refgov_workspace_size` depend on the buffer's address,
/// and `tests/c/test_capi.c` found `need - 1` bytes enough).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(16))]
struct Lanes([f64; LANES]);

/// The share of the terminal rows' slack (`terminal_tol` of the rhs) a new plan may use; a held
/// (shifted) plan may use all of it. The exact terminal set is invariant, but the slack band
/// around it is not: a terminal state accepted anywhere in the band can map past it one
/// sample later (found by fuzzing, docs/fuzz.md). A new plan's terminal state within
/// `NEW_PLAN_SLACK` of the band stays inside the band on every later shift: the map moves it
/// off the invariant set by a multiple of that distance (the loop is stable), 1000 times
/// smaller than the band, plus rounding.
const NEW_PLAN_SLACK: f64 = 1e-3;

/// One terminal row, normalized and signed for its group: `m + e r* + h x >= r_c` (or `>= 0`),
/// `m` with the held plan's slack; `strict` is what a new plan's check takes off `m` again.
struct TerminalRow {
    m: f64,
    e: f64,
    h: Vec<f64>,
    strict: f64,
}

/// Two rows sharing `d = e r* + h x`: the values `m_up + d` and `m_dn - d`, `m` for a held
/// plan's check and `m - strict` for a new plan's, on each side.
struct PairRow {
    up: [f64; 2],
    dn: [f64; 2],
    e: f64,
    h: Vec<f64>,
}

/// A side that never attains the minimum of [`pairs_min`]: `f64::MAX +- d` is at least
/// `f64::MAX - 1e300` (or `+inf`) for the bounded `d` of a check, above every real row value.
const NEVER: [f64; 2] = [f64::MAX; 2];

/// Pairs each row of `up` with the first unused row of `dn` that is its mirror (`h` and `e`
/// negated exactly: then the mirror's value is `m_dn - d`, `d` the first row's `e r + h x`,
/// exactly in real arithmetic). Rows without a mirror get a `NEVER` side (construction only,
/// quadratic in the rows: a mismatch is seen at its first coefficient, as a rule).
fn pair_rows(up: Vec<TerminalRow>, dn: Vec<TerminalRow>) -> Vec<PairRow> {
    let sides = |r: &TerminalRow| [r.m, r.m - r.strict];
    let mirror = |a: &TerminalRow, b: &TerminalRow| {
        a.e == -b.e && a.h.len() == b.h.len() && a.h.iter().zip(&b.h).all(|(x, y)| *x == -*y)
    };
    let mut used = alloc::vec![false; dn.len()];
    let mut out = Vec::with_capacity(up.len().max(dn.len()));
    for a in &up {
        let partner = (0..dn.len()).find(|&j| !used[j] && mirror(a, &dn[j]));
        let dn_side = partner.map_or(NEVER, |j| {
            used[j] = true;
            sides(&dn[j])
        });
        out.push(PairRow {
            up: sides(a),
            dn: dn_side,
            e: a.e,
            h: a.h.clone(),
        });
    }
    for (b, _) in dn.iter().zip(&used).filter(|(_, &u)| !u) {
        out.push(PairRow {
            up: NEVER,
            dn: sides(b),
            e: -b.e,
            h: b.h.iter().map(|v| -v).collect(),
        });
    }
    out
}

/// Chunks of `g != 0` pairs per group of [`Certifier::terminal_interval`]'s bound: one
/// product with the group's centre for `GROUP_CHUNKS * LANES` pairs. The rows of a terminal
/// set are the sampled limits of the terminal mode's response, ordered by the sample, so
/// neighbours' `h` are close and a group's radius small but where `g` passes zero (the rows
/// divided by a small `|g|`): 32 pairs, 3 groups for the 76 pairs at 1 ms, 24 for the 768 at
/// 0.1 ms (docs/beyond.md, "The fixed part of the step").
const GROUP_CHUNKS: usize = 8;

/// A group of terminal pairs, bounded: every pair's `e` within `e_rad` of `e_mid`, its `h`
/// within `h_rad[q]` of the centre's `h_mid[q]` per state. At `x` an upper side's exact value
/// `m + e r* + h x` is at least `m_min + c - rad` and a lower side's (`m - e r* - h x`) at
/// least `m_min - c - rad`, with `c = e_mid r* + h_mid x` and `rad = e_rad |r*| + sum_q
/// h_rad[q] |x_q|`. The computed values, and the bound as computed, are within a rounding
/// margin `k (m_abs + e_abs |r*| + sum_q h_abs[q] |x_q|)` of the exact ones, `k = 16 (n + 8)
/// eps`: a row value is n + 2 roundings of terms within that scale (`gamma_(n+2)`), the
/// bound about as many again, 16x room. The margin is folded into the weights: `w0 = k
/// m_abs`, `we = e_rad + k e_abs` and (with the centre, `Certifier::t_group_h`) `w_h[q] =
/// h_rad[q] + k h_abs[q]`.
#[derive(Debug, Clone, Copy)]
struct GroupBound {
    /// The least `m` per side and slack: upper held, upper new plan, lower held, lower new
    /// plan (`+inf` with no row on that side: a `NEVER` side attains no minimum).
    m_min: [f64; 4],
    e_mid: f64,
    w0: f64,
    we: f64,
}

/// Whether the group's bound proves that every row of the group admits `target` (every
/// computed upper side `>= target`, every lower side `>= -target`); false says nothing.
/// `hw`: the centre's `h_mid` then the weights `w_h` (n each); `x` within the guard.
#[inline]
fn group_admits(
    g: &GroupBound,
    hw: &[f64],
    x: &[f64],
    r: f64,
    new_plan: bool,
    target: f64,
) -> bool {
    let n = x.len();
    let (Some(hm), Some(wh)) = (hw.get(..n), hw.get(n..2 * n)) else {
        return false;
    };
    let c = dot_small(hm, x, g.e_mid * r);
    let w = wh
        .iter()
        .zip(x)
        .fold(g.w0 + g.we * r.abs(), |s, (a, b)| s + a * b.abs());
    let side = usize::from(new_plan);
    let (mu, md) = (g.m_min[side], g.m_min[2 + side]);
    // Written so that NaN fails.
    mu + c - w >= target && md - c - w >= -target
}

/// Marks in `seen` the groups whose bound does not admit `target` ([`group_admits`] for
/// each; `hw` the groups' centres and weights, 2n each); returns whether every group is
/// marked. The loop sizes of a stage model (n = 1..8) get their own kernel, with `x` and
/// `|x|` in registers across the groups.
fn groups_seen(
    (groups, hw): (&[GroupBound], &[f64]),
    x: &[f64],
    (r, new_plan, target): (f64, bool, f64),
    seen: &mut [bool],
) -> bool {
    macro_rules! fixed {
        ($($k:literal)*) => {
            match x.len() {
                $($k => match <&[f64; $k]>::try_from(x) {
                    Ok(x) => groups_seen_n(groups, hw, x, (r, new_plan, target), seen),
                    Err(_) => false,
                },)*
                _ => {
                    let mut all = true;
                    let n2 = 2 * x.len().max(1);
                    for ((g, hw), s) in groups.iter().zip(hw.chunks_exact(n2)).zip(seen.iter_mut()) {
                        *s = !group_admits(g, hw, x, r, new_plan, target);
                        all &= *s;
                    }
                    all
                }
            }
        };
    }
    seen.iter_mut().for_each(|s| *s = true);
    fixed!(1 2 3 4 5 6 7 8)
}

/// [`groups_seen`] for `N` states: [`group_admits`]'s arithmetic, unrolled.
#[inline]
fn groups_seen_n<const N: usize>(
    groups: &[GroupBound],
    hw: &[f64],
    x: &[f64; N],
    (r, new_plan, target): (f64, bool, f64),
    seen: &mut [bool],
) -> bool {
    let xa: [f64; N] = core::array::from_fn(|q| x[q].abs());
    let ra = r.abs();
    let side = usize::from(new_plan);
    let mut all = true;
    for ((g, hw), s) in groups
        .iter()
        .zip(hw.chunks_exact(2 * N))
        .zip(seen.iter_mut())
    {
        let (hm, wh) = hw.split_at(N);
        let (Ok(hm), Ok(wh)) = (<&[f64; N]>::try_from(hm), <&[f64; N]>::try_from(wh)) else {
            break;
        };
        let mut c = g.e_mid * r;
        let mut w = g.w0 + g.we * ra;
        for q in 0..N {
            c += hm[q] * x[q];
            w += wh[q] * xa[q];
        }
        let (mu, md) = (g.m_min[side], g.m_min[2 + side]);
        // Written so that NaN fails.
        *s = !(mu + c - w >= target && md - c - w >= -target);
        all &= *s;
    }
    all
}

/// [`pairs_min`] over the groups of `data` (`stride` entries each) whose flag in `seen` is
/// `want`, one call per run of such groups (so that a scan of every group costs one full
/// scan, not a call per group); `+inf` without one.
fn scan_groups(
    data: &[Lanes],
    stride: usize,
    seen: &[bool],
    want: bool,
    (n, x, r, strict): (usize, &[f64], f64, bool),
) -> (f64, f64) {
    let (mut up, mut dn) = (f64::INFINITY, f64::INFINITY);
    let mut start = None;
    for i in 0..=seen.len() {
        let inside = seen.get(i).is_some_and(|&v| v == want);
        match (inside, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                let (a, b) = (s.saturating_mul(stride), i.saturating_mul(stride));
                if let Some(run) = data.get(a..b.min(data.len())) {
                    let (u, d) = pairs_min(run, n, x, r, strict);
                    up = up.min(u);
                    dn = dn.min(d);
                }
                start = None;
            }
            _ => {}
        }
    }
    (up, dn)
}

/// The groups of `GROUP_CHUNKS * LANES` consecutive pairs (the chunks of [`chunk_pairs`])
/// and per group its centre's `h` and weights (2n), in the pairs' order (construction
/// only). The radii are rounded up by a relative 1e-12 (far above their own rounding), so
/// that they bound the exact deviations.
fn group_bounds(pairs: &[PairRow], n: usize) -> (Vec<GroupBound>, Vec<f64>) {
    let size = GROUP_CHUNKS * LANES;
    let mut groups = Vec::with_capacity(pairs.len().div_ceil(size));
    let mut centres = Vec::with_capacity(groups.capacity() * 2 * n);
    let up = 1.0 + 1e-12;
    let k = 16.0 * (n as f64 + 8.0) * f64::EPSILON;
    for chunk in pairs.chunks(size) {
        let mut m_min = [f64::INFINITY; 4];
        let (mut m_abs, mut e_abs) = (0.0f64, 0.0f64);
        let (mut e_lo, mut e_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut h_lo = alloc::vec![f64::INFINITY; n];
        let mut h_hi = alloc::vec![f64::NEG_INFINITY; n];
        for r in chunk {
            for (k, &m) in r.up.iter().chain(&r.dn).enumerate() {
                if m != f64::MAX {
                    m_min[k] = m_min[k].min(m);
                    m_abs = m_abs.max(m.abs());
                }
            }
            e_lo = e_lo.min(r.e);
            e_hi = e_hi.max(r.e);
            e_abs = e_abs.max(r.e.abs());
            for ((lo, hi), &h) in h_lo.iter_mut().zip(h_hi.iter_mut()).zip(&r.h) {
                *lo = lo.min(h);
                *hi = hi.max(h);
            }
        }
        let e_mid = 0.5 * (e_lo + e_hi);
        let h_mid: Vec<f64> = h_lo.iter().zip(&h_hi).map(|(a, b)| 0.5 * (a + b)).collect();
        let mut e_rad = 0.0f64;
        let mut h_rad = alloc::vec![0.0f64; n];
        for r in chunk {
            e_rad = e_rad.max((r.e - e_mid).abs());
            for ((rad, a), b) in h_rad.iter_mut().zip(&r.h).zip(&h_mid) {
                *rad = rad.max((a - b).abs());
            }
        }
        groups.push(GroupBound {
            m_min,
            e_mid,
            w0: k * m_abs,
            we: e_rad * up + k * e_abs,
        });
        centres.extend_from_slice(&h_mid);
        for ((rad, lo), hi) in h_rad.iter().zip(&h_lo).zip(&h_hi) {
            centres.push(rad * up + k * lo.abs().max(hi.abs()));
        }
    }
    (groups, centres)
}

/// Whether a `g = 0` row's first nonzero coefficient (over `h`, then `e`) is positive: a row
/// and its mirror fall on opposite sides, so [`pair_rows`] can pair them.
fn leading_positive(r: &TerminalRow) -> bool {
    r.h.iter()
        .chain(core::iter::once(&r.e))
        .find(|v| **v != 0.0)
        .is_some_and(|v| *v > 0.0)
}

/// The pairs in the layout of [`pairs_min`]: per chunk of [`LANES`] pairs, `n + 5` lane
/// arrays: `m_up` (held plan), `m_up - strict` (new plan), the same two for `m_dn`, `e`, then
/// each state's `h`; the last chunk padded with pairs that never attain the minimum
/// (`m = f64::MAX`, `e = h = 0`).
fn chunk_pairs(rows: &[PairRow], n: usize) -> Vec<Lanes> {
    let mut out = Vec::new();
    for chunk in rows.chunks(LANES) {
        let lanes = |f: &dyn Fn(&PairRow) -> f64, pad: f64| {
            Lanes(core::array::from_fn(|i| chunk.get(i).map_or(pad, f)))
        };
        out.push(lanes(&|r| r.up[0], f64::MAX));
        out.push(lanes(&|r| r.up[1], f64::MAX));
        out.push(lanes(&|r| r.dn[0], f64::MAX));
        out.push(lanes(&|r| r.dn[1], f64::MAX));
        out.push(lanes(&|r| r.e, 0.0));
        for q in 0..n {
            out.push(lanes(&|r| r.h[q], 0.0));
        }
    }
    out
}

/// The minima over the pairs of `m_up + d` and of `m_dn - d`, `d = e r + h x` (`+inf`
/// without rows; `m` less the strict slack for a new plan's check, `strict`), [`LANES`] pairs
/// at a time in independent lanes (packed multiply-adds and minima): one product `h x` for
/// two rows. Values are finite or `+inf` (the caller bounds `d`), so the `<` minimum is the
/// true one. The loop sizes of a stage model (n = 1..8) get their own unrolled kernel, with
/// `x` held in registers across the chunks; the same arithmetic in the same order.
#[inline]
fn pairs_min(data: &[Lanes], n: usize, x: &[f64], r: f64, strict: bool) -> (f64, f64) {
    macro_rules! fixed {
        ($($k:literal)*) => {
            match n {
                $($k => match <&[f64; $k]>::try_from(x) {
                    Ok(x) => pairs_kernel(data, x, r, strict),
                    Err(_) => pairs_kernel_any(data, n, x, r, strict),
                },)*
                _ => pairs_kernel_any(data, n, x, r, strict),
            }
        };
    }
    let (up, dn) = fixed!(1 2 3 4 5 6 7 8);
    let min = |v: [f64; LANES]| {
        v.iter()
            .fold(f64::INFINITY, |a, &v| if v < a { v } else { a })
    };
    (min(up), min(dn))
}

/// [`pairs_min`]'s lanes for `N` states.
#[inline]
fn pairs_kernel<const N: usize>(
    data: &[Lanes],
    x: &[f64; N],
    r: f64,
    strict: bool,
) -> ([f64; LANES], [f64; LANES]) {
    let mut up = [f64::INFINITY; LANES];
    let mut dn = [f64::INFINITY; LANES];
    for chunk in data.chunks_exact(N + 5) {
        let [Lanes(u0), Lanes(u1), Lanes(d0), Lanes(d1), Lanes(e), h @ ..] = chunk else {
            break;
        };
        let Ok(h) = <&[Lanes; N]>::try_from(h) else {
            break;
        };
        pair_chunk([u0, u1, d0, d1, e], h, x, r, strict, &mut up, &mut dn);
    }
    (up, dn)
}

/// One chunk of [`LANES`] pairs (`head`: the held and the new plan's upper and lower
/// right-hand sides, then `e`): `d = e r* + h x` per lane, and the upper side's `m_up + d` and
/// the lower side's `m_dn - d` into the running minima. Shared by both kernels and inlined, so
/// the fixed-size one keeps its unrolled loops.
#[inline(always)]
fn pair_chunk(
    head: [&[f64; LANES]; 5],
    h: &[Lanes],
    x: &[f64],
    r: f64,
    strict: bool,
    up: &mut [f64; LANES],
    dn: &mut [f64; LANES],
) {
    let [u0, u1, d0, d1, e] = head;
    let (mu, md) = if strict { (u1, d1) } else { (u0, d0) };
    let mut d = [0.0; LANES];
    for i in 0..LANES {
        d[i] = e[i] * r;
    }
    for (Lanes(col), &xq) in h.iter().zip(x) {
        for i in 0..LANES {
            d[i] += col[i] * xq;
        }
    }
    for i in 0..LANES {
        let (a, b) = (mu[i] + d[i], md[i] - d[i]);
        up[i] = if a < up[i] { a } else { up[i] };
        dn[i] = if b < dn[i] { b } else { dn[i] };
    }
}

/// [`pairs_min`]'s lanes for any number of states.
fn pairs_kernel_any(
    data: &[Lanes],
    n: usize,
    x: &[f64],
    r: f64,
    strict: bool,
) -> ([f64; LANES], [f64; LANES]) {
    let mut up = [f64::INFINITY; LANES];
    let mut dn = [f64::INFINITY; LANES];
    // (Saturating: never a zero chunk size, so no panic path, even for an absurd n.)
    for chunk in data.chunks_exact(n.saturating_add(5)) {
        let [Lanes(u0), Lanes(u1), Lanes(d0), Lanes(d1), Lanes(e), h @ ..] = chunk else {
            break;
        };
        pair_chunk([u0, u1, d0, d1, e], h, x, r, strict, &mut up, &mut dn);
    }
    (up, dn)
}

fn identity(n: usize) -> Vec<f64> {
    let mut m = alloc::vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = 1.0;
    }
    m
}

fn mat_vec_owned(m: &[f64], x: &[f64]) -> Vec<f64> {
    let mut y = alloc::vec![0.0; x.len()];
    mat_vec(m, x, &mut y);
    y
}

/// `P Q` of row-major n x n matrices (construction only).
fn mat_mul(p: &[f64], q: &[f64], n: usize) -> Vec<f64> {
    let mut out = alloc::vec![0.0; n * n];
    for i in 0..n {
        for k in 0..n {
            let v = p[i * n + k];
            for j in 0..n {
                out[i * n + j] += v * q[k * n + j];
            }
        }
    }
    out
}

#[cfg(test)]
mod kernel_tests {
    use super::super::linalg::dot;
    use super::{
        chunk_pairs, group_admits, group_bounds, pair_rows, pairs_kernel_any, pairs_min,
        TerminalRow, GROUP_CHUNKS, LANES,
    };
    use alloc::vec::Vec;

    /// A seeded generator of uniform numbers in [-1, 1) (Knuth's MMIX LCG): the tests'
    /// random states and rows, the same sequence on every run.
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// The fixed-size kernels (n = 1..8) and the general one (any n) give the minima of the
    /// rows' values, bit for bit alike, with mirrored and unmirrored rows, both slacks.
    #[test]
    fn pair_kernels_are_the_rows_minima() {
        let mut rnd = uniform(5);
        for n in 1..=10 {
            for rows in [0, 1, 3, LANES, 2 * LANES + 1] {
                let mk = |rnd: &mut dyn FnMut() -> f64| TerminalRow {
                    m: 1.0 + rnd(),
                    e: rnd(),
                    h: (0..n).map(|_| rnd()).collect(),
                    strict: 1e-3 * (1.0 + rnd()),
                };
                let up: Vec<TerminalRow> = (0..rows).map(|_| mk(&mut rnd)).collect();
                // Mirrors of every other up row, and one row of its own.
                let mut dn: Vec<TerminalRow> = up
                    .iter()
                    .step_by(2)
                    .map(|r| TerminalRow {
                        m: 0.5 + rnd().abs(),
                        e: -r.e,
                        h: r.h.iter().map(|v| -v).collect(),
                        strict: 2e-3,
                    })
                    .collect();
                dn.push(mk(&mut rnd));
                let want = |rows: &[TerminalRow], x: &[f64], r: f64, k: f64| {
                    rows.iter()
                        .map(|t| {
                            t.m - k * t.strict
                                + t.e * r
                                + t.h.iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
                        })
                        .fold(f64::INFINITY, f64::min)
                };
                let pairs = pair_rows(
                    up.iter().map(clone_row).collect(),
                    dn.iter().map(clone_row).collect(),
                );
                // Every up row, its mirror with it where it has one, and the unmirrored one.
                assert_eq!(pairs.len(), rows + 1);
                let data = chunk_pairs(&pairs, n);
                for _ in 0..20 {
                    let x: Vec<f64> = (0..n).map(|_| 3.0 * rnd()).collect();
                    let r = rnd();
                    for strict in [false, true] {
                        let k = if strict { 1.0 } else { 0.0 };
                        let (a, b) = pairs_min(&data, n, &x, r, strict);
                        let (ua, ub) = pairs_kernel_any(&data, n, &x, r, strict);
                        let fold =
                            |v: [f64; LANES]| v.iter().copied().fold(f64::INFINITY, f64::min);
                        assert_eq!(
                            (a.to_bits(), b.to_bits()),
                            (fold(ua).to_bits(), fold(ub).to_bits())
                        );
                        let tol = 1e-12 * (1.0 + 4.0 * n as f64);
                        // Without up rows only NEVER sides: above every real value.
                        let up_ok = if rows == 0 {
                            a >= 1e300
                        } else {
                            (a - want(&up, &x, r, k)).abs() <= tol
                        };
                        assert!(up_ok, "n {n} rows {rows}: {a} {}", want(&up, &x, r, k));
                        assert!((b - want(&dn, &x, r, k)).abs() <= tol);
                    }
                }
            }
        }
    }

    /// The groups' threshold test never admits a target that the full scan's interval does
    /// not contain (the full scan's minima of the computed row values, both slacks), on rows
    /// as a terminal set has them (the sampled response of a stable mode, mirrored, some
    /// rows without a mirror) and on random rows, at states from 1e-9 to 1e3 and targets on
    /// and a few ulps around the interval's ends; and it does admit where the margin is
    /// wide (so that the fast path is taken at all).
    #[test]
    fn group_threshold_test_implies_the_full_scan() {
        let mut rnd = uniform(17);
        // The midpoint of the interval at a small state of smooth rows: admitted, as a rule.
        let (mut admitted, mut tested) = (0usize, 0usize);
        for n in 1..=6 {
            for (rows, smooth) in [
                (3, false),
                (GROUP_CHUNKS * LANES + 5, true),
                (200, true),
                (77, false),
            ] {
                // h_k = c M^k of a damped rotation-like map, scaled per row (by |g|).
                let mut state: Vec<f64> = (0..n).map(|_| rnd()).collect();
                let mut row = |k: usize, rnd: &mut dyn FnMut() -> f64| {
                    if smooth {
                        let next: Vec<f64> = (0..n)
                            .map(|q| 0.97 * state[q] + 0.05 * state[(q + 1) % n])
                            .collect();
                        state = next;
                    }
                    TerminalRow {
                        m: 0.5 + rnd().abs() + 1e-3 * k as f64,
                        e: if smooth { 0.3 } else { rnd() },
                        h: if smooth {
                            state.clone()
                        } else {
                            (0..n).map(|_| rnd()).collect()
                        },
                        strict: 1e-6 * (1.0 + rnd().abs()),
                    }
                };
                let up: Vec<TerminalRow> = (0..rows).map(|k| row(k, &mut rnd)).collect();
                let mut dn: Vec<TerminalRow> = up
                    .iter()
                    .take(rows - 1)
                    .map(|r| TerminalRow {
                        m: r.m * (0.5 + rnd().abs()),
                        e: -r.e,
                        h: r.h.iter().map(|v| -v).collect(),
                        strict: r.strict,
                    })
                    .collect();
                dn.push(row(rows, &mut rnd));
                let pairs = pair_rows(up, dn);
                let data = chunk_pairs(&pairs, n);
                let (groups, centres) = group_bounds(&pairs, n);
                for trial in 0..400 {
                    let s = [1e-9, 1e-3, 0.1, 1.0, 30.0, 1e3][trial % 6];
                    let x: Vec<f64> = (0..n).map(|_| s * rnd()).collect();
                    let r = [0.0, 0.1 * rnd(), 2.0 * rnd()][trial % 3];
                    for new_plan in [false, true] {
                        let (up, dn) = pairs_min(&data, n, &x, r, new_plan);
                        let (lo, hi) = (-dn, up);
                        let ulps = |v: f64, k: i64| f64::from_bits((v.to_bits() as i64 + k) as u64);
                        let mut targets = alloc::vec![r, 0.5 * (lo + hi), lo, hi];
                        for k in [1, 2, 8] {
                            targets.extend([ulps(lo, k), ulps(lo, -k), ulps(hi, k), ulps(hi, -k)]);
                        }
                        for (i, t) in targets.into_iter().enumerate() {
                            let ok = groups
                                .iter()
                                .zip(centres.chunks_exact(2 * n))
                                .all(|(g, hw)| group_admits(g, hw, &x, r, new_plan, t));
                            if i == 1 && smooth && s <= 0.1 && lo < hi {
                                tested += 1;
                                admitted += usize::from(ok);
                            }
                            if ok {
                                assert!(
                                    lo <= t && t <= hi,
                                    "n {n} rows {rows}: {t} admitted outside [{lo}, {hi}]"
                                );
                            }
                        }
                    }
                }
            }
        }
        assert!(admitted > tested / 2, "{admitted} of {tested}");
    }

    /// The grouped terminal test decides every terminal reference as the full scan's
    /// interval does, bit for bit (`r_c` and `u_next`), for new and held plans, on a terminal
    /// set of 600 mirrored rows whose `g` passes zero (rows divided by a small `|g|`, the
    /// groups that the bound cannot decide) and 9 rows without a mirror, at states from
    /// 1e-9 to 10 and at states that make the nearest admitted `r_c` each end of the interval.
    #[test]
    fn grouped_terminal_test_decides_as_the_full_scan() {
        use super::{Certifier, CheckData};
        let mut rnd = uniform(23);
        let n = 3;
        let a = [0.95, 0.1, 0.0, -0.1, 0.9, 0.05, 0.0, 0.0, 0.8];
        let b = [0.0, 0.1, 0.2];
        let l = [0.3, -0.2, 0.1];
        let d = 1.5;
        // Rows k = 0..300: +-(h_k x + g_k r_c) <= 1, h_k = c M^k, g_k = cos(k / 40) (through
        // zero twice); 9 more rows alone.
        let (mut th, mut tg, mut tm, mut te) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut hk = [1.0, -0.5, 0.25];
        for k in 0..300 {
            let g = (k as f64 / 40.0).cos() + 1e-3;
            for sign in [1.0, -1.0] {
                th.extend(hk.iter().map(|v| sign * v));
                tg.push(sign * g);
                tm.push(if sign > 0.0 { 1.0 } else { 0.8 });
                te.push(sign * 0.2);
            }
            hk = [
                0.97 * hk[0] + 0.05 * hk[1],
                -0.05 * hk[0] + 0.97 * hk[1],
                0.9 * hk[2] + 0.01 * hk[0],
            ];
        }
        for _ in 0..9 {
            th.extend((0..n).map(|_| rnd()));
            tg.push(rnd());
            tm.push(1.0 + rnd().abs());
            te.push(0.1 * rnd());
        }
        let check = CheckData {
            a: &a,
            b: &b,
            cz: &l,
            dz: &[d],
            ez: &[0.0],
            lo: &[-5.0],
            hi: &[5.0],
            block_of: &[0, 1, 1],
            th: &th,
            tg: &tg,
            tm: &tm,
            te: &te,
            tol: 1e-10,
            terminal_tol: 1e-8,
        };
        let mut cert = Certifier::new(&check, n, 2, &l, d).unwrap();
        let full = |cert: &Certifier, r: f64, new_plan: bool| {
            let (up, dn) = pairs_min(&cert.t_rc, n, &cert.xn, r, new_plan);
            let (z_up, z_dn) = pairs_min(&cert.t_zero, n, &cert.xn, r, new_plan);
            let (lo, hi) = (-dn, up);
            (z_up >= 0.0 && z_dn >= 0.0 && lo <= hi).then_some((lo, hi))
        };
        let (mut kinds, mut fast) = ([0usize; 3], 0usize);
        for trial in 0..20000 {
            let s = [1e-9, 1e-4, 0.01, 0.3, 1.0, 10.0][trial % 6];
            let x: Vec<f64> = (0..n).map(|_| s * rnd()).collect();
            cert.xn.copy_from_slice(&x);
            let r = [0.0, rnd(), 5.0 * rnd()][trial % 3];
            // The reference: the full interval, clamp for a new plan, test for a held one.
            let want_new = full(&cert, r, true).map(|(lo, hi)| {
                let rc = if r < lo {
                    lo
                } else if r > hi {
                    hi
                } else {
                    r
                };
                kinds[usize::from(rc == lo) + 2 * usize::from(rc == hi && rc != lo)] += 1;
                (rc, dot(&l, &x) + d * rc)
            });
            let got = cert.terminal(r, None).map(|c| (c.r_c, c.u_next));
            assert_eq!(
                got.map(|(a, b)| (a.to_bits(), b.to_bits())),
                want_new.map(|(a, b)| (a.to_bits(), b.to_bits())),
                "trial {trial}: new plan at {x:?}, r* {r}"
            );
            fast += cert.t_seen.iter().filter(|v| !**v).count();
            let held = full(&cert, r, false);
            for rc in [
                r,
                0.5 * rnd(),
                held.map_or(0.0, |v| v.0),
                held.map_or(0.0, |v| v.1),
            ] {
                let want = held.is_some_and(|(lo, hi)| rc >= lo && rc <= hi);
                let got = cert.terminal(r, Some(rc));
                assert_eq!(got.is_some(), want, "trial {trial}: held r_c {rc} at {x:?}");
                if let Some(c) = got {
                    assert_eq!(c.u_next.to_bits(), (dot(&l, &x) + d * rc).to_bits());
                }
            }
        }
        // r_c = r*, at the lower end, at the upper end: all three occur; and the bound
        // decides groups without a scan often.
        assert!(kinds.iter().all(|&k| k > 100), "{kinds:?}");
        assert!(fast > 20000, "{fast}");
    }

    /// `plan_columns` (the fixed-size kernels and the general path) gives `cols_mul_add`'s
    /// sums bit for bit, for 1..10 states and 0..14 plan variables.
    #[test]
    fn plan_columns_are_cols_mul_add() {
        use super::super::linalg::cols_mul_add;
        use super::plan_columns;
        let mut rnd = uniform(31);
        for n in 1..=10 {
            for nv in 0..=14 {
                for _ in 0..5 {
                    let qt: Vec<f64> = (0..nv * n).map(|_| 1e3 * rnd()).collect();
                    let z: Vec<f64> = (0..nv).map(|_| 7.0 * rnd()).collect();
                    let start: Vec<f64> = (0..n).map(|_| rnd()).collect();
                    let (mut a, mut b) = (start.clone(), start);
                    plan_columns(&qt, n, &z, &mut a);
                    cols_mul_add(&qt, n, &z, &mut b);
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&a), bits(&b), "n {n} nv {nv}");
                }
            }
        }
    }

    fn clone_row(r: &TerminalRow) -> TerminalRow {
        TerminalRow {
            m: r.m,
            e: r.e,
            h: r.h.clone(),
            strict: r.strict,
        }
    }
}
