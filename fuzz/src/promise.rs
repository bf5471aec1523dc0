//! The command governor's promises per guarantee, checked on the model independently of the
//! governor's own certification (`refgov_core::command::certify` works in the
//! u-parametrization with precomputed `Au^N`, classified rows and sorted terminal rows; this is
//! the plain simulation in the reference's parametrization, from the bundle's sections):
//!
//! * **AllFuture**: the plan the governor holds, from the state: the applied reference now,
//!   then the held plan's outputs over the horizon (`r_j = (u_j - L x_j) / D`), keeps every
//!   constrained output within its limits at every horizon sample (to the design's check
//!   tolerance), ends in the terminal set with its terminal reference, and the terminal mode
//!   (that reference held) keeps every limit for [`TERMINAL_HOLD`] more samples. A rigid
//!   body's stroke is checked between the samples too, on the exact parabola (the design
//!   certifies it with Bernstein rows, which are sufficient: this is the path itself).
//! * **CurrentSample**: every constrained output of this sample within its limits for the
//!   applied reference (the stroke's rows of this sample, not the path to the next sample,
//!   whose end is the next sample's position).
//! * **None**: only when no reference can keep this sample's limits: a row without the
//!   reference (stroke, velocity) already past its limit at the state, the rows with it
//!   admitting no common reference, or a limit narrower than the rounding of the state's terms
//!   (|x| ~ 1e146: `L x` ~ 1e150, whose last bit is far above u_lim).
//!
//! Each check returns the broken promise as an `Err` text for the fuzz body to panic with
//! (unit tests below feed broken plans and states to see each one fail).

use crate::design::Check;

/// Samples of the terminal mode simulated after the horizon.
pub const TERMINAL_HOLD: usize = 400;

/// Rounding allowance of a row checked as holding, relative to the magnitude of its terms
/// (as the scalar checks: the plan is simulated in another parametrization and order than the
/// governor's check, so its rounding differs by a few ulps of the largest term).
const ROUND_HOLDS: f64 = 1e-9;

/// Rounding of a row's value at a state, relative to the magnitude of its terms, below which
/// a limit cannot be kept or checked in double precision (a few hundred ulps): a None is
/// accepted only when a limit is past, or closer than this to being past.
const ROUND_LIMIT: f64 = 1e-13;

impl Check {
    /// Number of constrained outputs.
    pub fn p(&self) -> usize {
        self.dz.len()
    }

    fn n(&self) -> usize {
        self.b.len()
    }

    /// Output i at `(x, r, r*)` and the sum of its terms' magnitudes.
    fn output(&self, i: usize, x: &[f64], r: f64, r_star: f64) -> (f64, f64) {
        let n = self.n();
        let row = &self.cz[i * n..(i + 1) * n];
        let (mut z, mut mag) = (self.dz[i] * r + self.ez[i] * r_star, 0.0);
        mag += (self.dz[i] * r).abs() + (self.ez[i] * r_star).abs();
        for (c, v) in row.iter().zip(x) {
            z += c * v;
            mag += (c * v).abs();
        }
        (z, mag)
    }

    /// The governor's own rounding slack of row i (the check tolerance times the row's scale).
    fn slack(&self, i: usize) -> f64 {
        self.tol * self.lo[i].abs().max(self.hi[i].abs())
    }

    /// Every output at `(x, r, r*)` within its limits (slack and rounding allowed).
    pub fn rows_hold(&self, x: &[f64], r: f64, r_star: f64, at: &str) -> Result<(), String> {
        for i in 0..self.p() {
            let (z, mag) = self.output(i, x, r, r_star);
            let tol = self.slack(i) + ROUND_HOLDS * mag;
            if !(z <= self.hi[i] + tol && z >= self.lo[i] - tol) {
                return Err(format!(
                    "output {i} = {z:e} outside [{:e}, {:e}] (tolerance {tol:e}) {at}",
                    self.lo[i], self.hi[i]
                ));
            }
        }
        Ok(())
    }

    /// The stroke between samples on the exact path of a rigid body
    /// ([`crate::design::Between`]), for the sample at `x` with controller output `u`, the sum
    /// of whose terms' magnitudes is `u_mag` (its rounding), nothing to check without one: the
    /// largest `|p(t) - r*|` over `[0, Ts]`, at an end or at the parabola's vertex.
    pub fn between_holds(
        &self,
        x: &[f64],
        (u, u_mag): (f64, f64),
        r_star: f64,
        at: &str,
    ) -> Result<(), String> {
        let Some(bt) = &self.between else {
            return Ok(());
        };
        let (p, v, acc) = (x[0], x[1], u / bt.mass);
        let pos = |t: f64| p + v * t + 0.5 * acc * t * t;
        let mut ts = vec![0.0, bt.ts];
        if acc != 0.0 {
            let vertex = -v / acc;
            if vertex > 0.0 && vertex < bt.ts {
                ts.push(vertex);
            }
        }
        let mag = p.abs()
            + v.abs() * bt.ts
            + (0.5 * u_mag.max(u.abs()) / bt.mass * bt.ts * bt.ts)
            + r_star.abs();
        let tol = self.slack(bt.row) + ROUND_HOLDS * mag;
        for t in ts {
            let dev = pos(t) - r_star;
            // Written so that NaN fails.
            let holds = dev.abs() <= bt.stroke + tol;
            if !holds {
                return Err(format!(
                    "stroke between samples: |y - r*| = {:e} > {:e} at {t:e} s into the sample \
                     (tolerance {tol:e}) {at}",
                    dev.abs(),
                    bt.stroke
                ));
            }
        }
        Ok(())
    }

    /// `x+ = A x + B r` into `out`.
    fn advance(&self, x: &[f64], r: f64, out: &mut [f64]) {
        let n = self.n();
        for (i, o) in out.iter_mut().enumerate() {
            let ax: f64 = (0..n).map(|j| self.a[i * n + j] * x[j]).sum();
            *o = ax + self.b[i] * r;
        }
    }

    /// The AllFuture promise at the state `x`: `r0` the applied reference, `(plan, r_c)` what
    /// the governor holds for the next sample (`CommandGovernor::certified_plan`: the outputs
    /// `u_1 .. u_{N-1}`, then the terminal mode's first output `L x_N + D r_c`), `l` and `d`
    /// the output row `u = l x + d r`.
    pub fn all_future(
        &self,
        (l, d): (&[f64], f64),
        x: &[f64],
        r_star: f64,
        r0: f64,
        (plan, r_c): (&[f64], f64),
    ) -> Result<(), String> {
        let (n, horizon) = (self.n(), self.block_of.len());
        if plan.len() != horizon {
            return Err(format!(
                "held plan of {} samples, horizon {horizon}",
                plan.len()
            ));
        }
        if !(r_c.is_finite() && plan.iter().all(|v| v.is_finite())) {
            return Err(format!("held plan not finite (r_c {r_c:e})"));
        }
        let lx = |x: &[f64]| -> (f64, f64) {
            l.iter()
                .zip(x)
                .fold((0.0, 0.0), |(s, m), (l, x)| (s + l * x, m + (l * x).abs()))
        };
        let mut xj = x.to_vec();
        let mut next = vec![0.0; n];
        for j in 0..horizon {
            let r = if j == 0 {
                r0
            } else {
                (plan[j - 1] - lx(&xj).0) / d
            };
            let at = format!("at horizon sample {j}");
            self.rows_hold(&xj, r, r_star, &at)?;
            let (lxj, mag) = lx(&xj);
            self.between_holds(&xj, (lxj + d * r, mag + (d * r).abs()), r_star, &at)?;
            self.advance(&xj, r, &mut next);
            std::mem::swap(&mut xj, &mut next);
        }
        // The terminal set at x_N with r_c.
        for i in 0..self.tg.len() {
            let row = &self.th[i * n..(i + 1) * n];
            let (mut v, mut mag) = (self.tg[i] * r_c, (self.tg[i] * r_c).abs());
            for (h, x) in row.iter().zip(&xj) {
                v += h * x;
                mag += (h * x).abs();
            }
            let rhs = self.tm[i] + self.te[i] * r_star;
            let tol = self.terminal_tol * self.tm[i].abs() + ROUND_HOLDS * (mag + rhs.abs());
            // Written so that NaN fails.
            let holds = v <= rhs + tol;
            if !holds {
                return Err(format!(
                    "terminal row {i}: {v:e} > {rhs:e} (tolerance {tol:e}) at x_N = {xj:?}, \
                     r_c = {r_c:e}"
                ));
            }
        }
        // The held plan's last entry is the terminal mode's first output.
        let (lxn, mag) = lx(&xj);
        let u_next = lxn + d * r_c;
        if (plan[horizon - 1] - u_next).abs() > ROUND_HOLDS * (mag + (d * r_c).abs()) + 1e-12 {
            return Err(format!(
                "held plan ends with {:e}, the terminal mode's first output is {u_next:e}",
                plan[horizon - 1]
            ));
        }
        // The terminal mode: r_c held, every limit at every sample.
        for k in 0..TERMINAL_HOLD {
            let at = format!("{k} samples into the terminal mode");
            self.rows_hold(&xj, r_c, r_star, &at)?;
            let (lxj, mag) = lx(&xj);
            self.between_holds(&xj, (lxj + d * r_c, mag + (d * r_c).abs()), r_star, &at)?;
            self.advance(&xj, r_c, &mut next);
            std::mem::swap(&mut xj, &mut next);
        }
        Ok(())
    }

    /// Whether every output's rounding at `(x, r, r*)` (a few hundred ulps of its terms) is
    /// below the design's slack: where it is not (a position of 1e10 m with r* = 1e10 m: u's
    /// terms ~ 3e15 N, their last bits ~ 0.5 N), the model's own step moves the state off the
    /// held plan by more than the certification allows, and recursive feasibility holds to
    /// rounding only.
    pub fn rounding_below_slack(&self, x: &[f64], r: f64, r_star: f64) -> bool {
        (0..self.p()).all(|i| ROUND_LIMIT * self.output(i, x, r, r_star).1 <= self.slack(i))
    }

    /// What the independent check says of a plan of N outputs `u` (per sample) with terminal
    /// reference `r_c` from `x` (for a recursive-feasibility failure: the shifted plan the
    /// governor held): the first limit it breaks beyond the design's own slack, or the
    /// smallest terminal margin against the governor's terminal slack.
    pub fn explain_plan(
        &self,
        (l, d): (&[f64], f64),
        x: &[f64],
        r_star: f64,
        (u, r_c): (&[f64], f64),
    ) -> String {
        let n = self.n();
        let mut xj = x.to_vec();
        let mut next = vec![0.0; n];
        for (j, &uj) in u.iter().enumerate() {
            let lx: f64 = l.iter().zip(&xj).map(|(l, x)| l * x).sum();
            let r = (uj - lx) / d;
            for i in 0..self.p() {
                let (z, _) = self.output(i, &xj, r, r_star);
                let excess = (z - self.hi[i]).max(self.lo[i] - z);
                if excess > self.slack(i) {
                    return format!(
                        "the held plan from here breaks output {i} at horizon sample {j} by \
                         {excess:e} (the design's slack {:e})",
                        self.slack(i)
                    );
                }
            }
            self.advance(&xj, r, &mut next);
            std::mem::swap(&mut xj, &mut next);
        }
        let mut worst = (f64::NEG_INFINITY, 0, 0.0);
        for i in 0..self.tg.len() {
            let row = &self.th[i * n..(i + 1) * n];
            let v: f64 = row.iter().zip(&xj).map(|(h, x)| h * x).sum::<f64>() + self.tg[i] * r_c;
            let excess = v - (self.tm[i] + self.te[i] * r_star);
            let slack = self.terminal_tol * self.tm[i].abs();
            if excess - slack > worst.0 - worst.2 {
                worst = (excess, i, slack);
            }
        }
        format!(
            "the held plan from here keeps every horizon limit; its tightest terminal row {} \
             exceeds its rhs by {:e} (the governor's terminal slack {:e}, rhs {:e})",
            worst.1,
            worst.0,
            worst.2,
            self.tm.get(worst.1).copied().unwrap_or(f64::NAN)
        )
    }

    /// Why no reference can keep this sample's limits at `(x, r*)` (a row without the
    /// reference past its limit, the rows with it admitting no common reference, each limit
    /// narrowed by the rounding of its terms, or a row that overflows), or None when some
    /// reference keeps them all.
    pub fn impossible(&self, x: &[f64], r_star: f64) -> Option<String> {
        let (mut lo_r, mut hi_r) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..self.p() {
            let (base, mag) = self.output(i, x, 0.0, r_star);
            if !(base.is_finite() && mag.is_finite()) {
                return Some(format!("output {i} overflows at the state"));
            }
            let (lo, hi) = (self.lo[i], self.hi[i]);
            // |dz r| is about |base| wherever the row can hold: its rounding counts too.
            let err = ROUND_LIMIT * (2.0 * mag + lo.abs() + hi.abs());
            let (lo, hi) = (lo - self.slack(i) + err, hi + self.slack(i) - err);
            if self.dz[i] == 0.0 {
                if !(base >= lo && base <= hi) {
                    return Some(format!(
                        "output {i} (no reference in it) = {base:e} outside [{lo:e}, {hi:e}]"
                    ));
                }
                continue;
            }
            let (a, b) = ((lo - base) / self.dz[i], (hi - base) / self.dz[i]);
            let (a, b) = if self.dz[i] > 0.0 { (a, b) } else { (b, a) };
            lo_r = lo_r.max(a);
            hi_r = hi_r.min(b);
        }
        // Written so that NaN counts as no reference.
        let some = lo_r <= hi_r;
        (!some).then(|| {
            format!("the rows admit no common reference: [{lo_r:e}, {hi_r:e}] after rounding")
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::design::paper_command;

    /// A certified plan of the paper's design from x = 0 (a closed-loop run's first AllFuture
    /// step), as (x, r*, r0, plan, r_c).
    fn certified_step() -> (Vec<f64>, f64, f64, Vec<f64>, f64) {
        let d = paper_command();
        let refgov_core::bundle::AnyGovernor::Command(mut g) = d.loaded.governor.clone() else {
            panic!("command design")
        };
        let x = vec![0.0; d.n];
        let r_star = 1e-6;
        let s = g.step(&x, r_star);
        assert_eq!(
            s.guarantee,
            refgov_core::command::CommandGuarantee::AllFuture
        );
        let (plan, r_c) = g.certified_plan().expect("held plan");
        (x, r_star, s.r, plan.to_vec(), r_c)
    }

    #[test]
    fn a_certified_plan_passes_and_broken_ones_fail() {
        let d = paper_command();
        let c = d.check.as_ref().expect("certified design");
        let (x, r_star, r0, plan, r_c) = certified_step();
        c.all_future((&d.l, d.d), &x, r_star, r0, (&plan, r_c))
            .expect("the governor's plan");
        // One output past the limit mid-horizon.
        let mut broken = plan.clone();
        let j = plan.len() / 2;
        broken[j] = d.u_lim * 1.01;
        let e = c
            .all_future((&d.l, d.d), &x, r_star, r0, (&broken, r_c))
            .unwrap_err();
        assert!(e.contains(&format!("horizon sample {}", j + 1)), "{e}");
        // An applied reference past the limit now.
        let e = c
            .all_future((&d.l, d.d), &x, r_star, 1.01 * d.u_lim / d.d, (&plan, r_c))
            .unwrap_err();
        assert!(e.contains("horizon sample 0"), "{e}");
        // A terminal reference the terminal set does not admit (far from the plan's end).
        let e = c
            .all_future((&d.l, d.d), &x, r_star, r0, (&plan, r_c + 1.0))
            .unwrap_err();
        assert!(e.contains("terminal"), "{e}");
        // A held plan whose last entry is not the terminal mode's output.
        let mut end = plan.clone();
        *end.last_mut().unwrap() += 1e-3;
        let e = c
            .all_future((&d.l, d.d), &x, r_star, r0, (&end, r_c))
            .unwrap_err();
        assert!(e.contains("held plan ends"), "{e}");
        // A plan of the wrong length.
        assert!(c
            .all_future((&d.l, d.d), &x, r_star, r0, (&plan[1..], r_c))
            .is_err());
    }

    #[test]
    fn none_is_justified_only_where_the_limits_are_impossible() {
        let d = paper_command();
        let c = d.check.as_ref().expect("certified design");
        let mut x = vec![0.0; d.n];
        assert_eq!(c.impossible(&x, 0.0), None);
        // Far outside the admissible set but moderate: some reference still keeps |u|.
        x[0] = 1e3;
        assert_eq!(c.impossible(&x, 0.0), None);
        // |L x| ~ 1e150: u_lim is below the rounding of L x.
        for (xi, s) in x.iter_mut().zip(&d.scale) {
            *xi = 1e146 * s.min(1.0);
        }
        let why = c
            .impossible(&x, 0.0)
            .expect("rounding makes |u| <= u_lim impossible");
        assert!(why.contains("no common reference"), "{why}");
    }

    #[test]
    fn the_stroke_between_samples_is_the_parabola() {
        let d = crate::design::limits_command();
        let c = d.check.as_ref().expect("certified design");
        let bt = c.between.as_ref().expect("a rigid body with a stroke");
        assert!((bt.mass - 14.0).abs() < 1e-9 && bt.stroke == 72e-6);
        // At the stroke with the speed braked to 0 within the sample: the vertex is inside.
        let mut x = vec![0.0; d.n];
        let u = -6.0;
        x[1] = -u / bt.mass * bt.ts * 0.5;
        let vertex = x[1] * x[1] * bt.mass / (2.0 * 6.0);
        x[0] = bt.stroke - 0.999 * vertex;
        // Both samples' positions within the stroke, the path between them not.
        assert!(x[0] < bt.stroke && x[0] + x[1] * bt.ts + 0.5 * u / bt.mass * 1e-6 < bt.stroke);
        let e = c.between_holds(&x, (u, 6.0), 0.0, "").unwrap_err();
        assert!(e.contains("between samples"), "{e}");
        x[0] = bt.stroke - 1.001 * vertex;
        c.between_holds(&x, (u, 6.0), 0.0, "").unwrap();
        // The paper's design has no stroke.
        assert!(paper_command().check.as_ref().unwrap().between.is_none());
    }

    #[test]
    fn only_an_overflowing_problem_may_refuse_a_valid_state() {
        let d = paper_command();
        let mut x = vec![0.0; d.n];
        x[1] = 1e100;
        assert!(d.problem_size(&x, 0.0) < crate::step::PROBLEM_RANGE);
        // The committed finding's last state (docs/fuzz.md, "Found by the widened checks").
        x[1] = -5.636024153201986e145;
        assert!(d.problem_size(&x, 0.0) >= crate::step::PROBLEM_RANGE);
    }

    #[test]
    fn rows_hold_fails_past_a_limit() {
        let d = paper_command();
        let c = d.check.as_ref().expect("certified design");
        let x = vec![0.0; d.n];
        c.rows_hold(&x, 0.99 * d.u_lim / d.d, 0.0, "").unwrap();
        assert!(c.rows_hold(&x, 1.01 * d.u_lim / d.d, 0.0, "").is_err());
        assert!(c.rows_hold(&x, f64::NAN, 0.0, "").is_err());
    }
}
