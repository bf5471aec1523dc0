//! The scalar reference governor of the paper (section III-B) with the gaps it leaves closed.
//!
//! Each sample: `r_opt` from the MPC prediction, `rbar` from the selected rule, one pass over
//! the admissible-set rows giving `R(x) = [lo, hi]`, then the largest `alpha` in [0, 1] with
//! `r(alpha) = rbar + alpha (r_opt - rbar)` in `R(x)`.
//!
//! The sign of the denominator in eq. (22) matters: a row with `g (r_opt - rbar) > 0` bounds
//! alpha from above, one with `g (r_opt - rbar) < 0` from below (the +u and -u rows always
//! have opposite signs), and a zero one is a feasibility check. [`AlphaRule::SignAware`] does
//! this; [`AlphaRule::Literal`] (eq. (22) taken at its word, a plain min over all ratios) and
//! [`AlphaRule::PositiveOnly`] (the usual "positive denominators only" rule) are kept so their
//! failure can be shown.
//!
//! When no alpha in [0, 1] is admissible, [`Fallback`] decides. The default,
//! [`Fallback::Nearest`], is the admissible reference nearest to `r_opt` if `R(x)` is nonempty
//! (this is the paper's answer whenever the paper has one, extended beyond the segment), and
//! otherwise, when no constant reference keeps all future samples (right after a large
//! impulse), the reference nearest to `r_opt` that keeps the *current* sample's constraint
//! rows. That brakes at the limit, never commands beyond it, and needs no clipping.
//!
//! [`Target`] picks the alpha = 1 end of the blend: the paper's `r_opt` (default) or the
//! requested `r*` itself. `Target::RStar` with [`RbarRule::Previous`] is the classic scalar
//! reference governor of Gilbert and Kolmanovsky, `v_k = v_{k-1} + kappa_k (r* - v_{k-1})` with
//! the largest admissible `kappa_k` in [0, 1] (reported as `alpha`).

use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, RowDVector};

use crate::error::{check_finite, Error};
use crate::prediction::Prediction;
use crate::rows::{ConstraintRows, Interval};

/// How `rbar`, the alpha = 0 end of the blend, is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RbarRule {
    /// The paper's `rbar = -beta r_opt` with `beta > 0`.
    Scaled(f64),
    /// The classic scalar governor: `rbar` is the last applied reference.
    Previous,
}

/// Where the blend goes at alpha = 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// The paper's one-step MPC reference `r_opt`.
    ROpt,
    /// The requested reference `r*` itself (the classic scalar reference governor).
    RStar,
}

/// How alpha is computed from the rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlphaRule {
    /// Largest alpha in [0, 1] that keeps every row, with the denominator's sign respected.
    SignAware,
    /// Eq. (22) literally: `alpha = min(1, min over all rows of the ratio)`; no fallback.
    Literal,
    /// Only rows with a positive denominator count; alpha clamped to [0, 1]; no fallback.
    PositiveOnly,
}

/// What the sign-aware governor does when no alpha in [0, 1] is admissible.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fallback {
    /// Nearest admissible reference to `r_opt`; if none, nearest one keeping the current
    /// sample's rows; if none, the last applied reference.
    Nearest,
    /// Keep the last applied reference (the classic governor's safe choice, which is not safe
    /// when the admissible set is empty).
    Hold,
    /// Apply `alpha = 0`, that is `r = rbar`.
    Rbar,
}

/// What the step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Status {
    /// An alpha in [0, 1] keeps every admissible-set row: the paper's case.
    Admissible = 0,
    /// No alpha in [0, 1] was admissible; the fallback policy chose the reference.
    Fallback = 1,
    /// The state or reference was non-finite or out of range; the last reference was held.
    InvalidInput = 2,
    /// A literal rule's alpha gave a reference outside the admissible set.
    Inadmissible = 3,
}

/// What the applied reference guarantees, under the model, for the constrained output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Guarantee {
    /// Held constant, it keeps every constraint at every future sample.
    AllFuture = 0,
    /// It keeps the current sample's constraints only.
    CurrentSample = 1,
    /// Not even the current sample's constraints (or unknown: invalid input).
    None = 2,
}

/// The result of one governor step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The reference to apply to the closed loop.
    pub r: f64,
    /// The blend factor; for a fallback the alpha the applied r corresponds to (may lie outside
    /// [0, 1]); 0 for invalid input. Always finite.
    pub alpha: f64,
    /// The unconstrained MPC reference (the held reference for invalid input).
    pub r_opt: f64,
    /// What the step did.
    pub status: Status,
    /// What the applied reference guarantees.
    pub guarantee: Guarantee,
}

/// Governor settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Prediction horizon i >= 1.
    pub horizon: usize,
    /// Weights on the predicted errors e[k+1..k+i]; `None` = all ones (eq. (10)).
    pub weights: Option<Vec<f64>>,
    /// The alpha = 0 end of the blend.
    pub rbar: RbarRule,
    /// The alpha = 1 end of the blend.
    pub target: Target,
    /// How alpha is computed.
    pub alpha_rule: AlphaRule,
    /// What happens when no alpha in [0, 1] is admissible.
    pub fallback: Fallback,
    /// How many of the first rows are the current sample's (i = 0) rows; q for `M z <= m`.
    pub current_rows: usize,
    /// The reference held before the first step and on invalid input until a valid one.
    pub r0: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            horizon: 3,
            weights: None,
            rbar: RbarRule::Scaled(10.0),
            target: Target::ROpt,
            alpha_rule: AlphaRule::SignAware,
            fallback: Fallback::Nearest,
            current_rows: 2,
            r0: 0.0,
        }
    }
}

/// What r guarantees given the full interval and the current sample's interval.
#[inline]
fn guarantee(set: &Interval, now: &Interval, r: f64) -> Guarantee {
    if set.contains(r) {
        Guarantee::AllFuture
    } else if now.contains(r) {
        Guarantee::CurrentSample
    } else {
        Guarantee::None
    }
}

/// `v` limited to `[lo, hi]` (callers ensure lo <= hi). Unlike `f64::clamp` this cannot panic.
#[inline]
fn clamp(v: f64, lo: f64, hi: f64) -> f64 {
    v.max(lo).min(hi)
}

/// `r(alpha) = rbar + alpha (r_opt - rbar)`, exactly `r_opt` at alpha = 1.
#[inline]
fn blend(rbar: f64, r_opt: f64, alpha: f64) -> f64 {
    if alpha == 1.0 {
        r_opt
    } else {
        rbar + alpha * (r_opt - rbar)
    }
}

/// The reference governor: built once, then stepped every sample without allocating.
#[derive(Debug, Clone)]
pub struct Governor {
    prediction: Prediction,
    rows: ConstraintRows,
    /// The current sample's (i = 0) rows, scanned only when the fallback needs them.
    current: ConstraintRows,
    options: Options,
    last_r: f64,
}

impl Governor {
    /// Builds the governor from the closed loop `x+ = A x + B r`, `y = C x` and the rows
    /// `h x + g r <= m` (`h`: rows x n). The first `options.current_rows` rows must be the
    /// i = 0 rows (the constraint on the current sample).
    pub fn new(
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        c: &RowDVector<f64>,
        h: &DMatrix<f64>,
        g: &DVector<f64>,
        m: &DVector<f64>,
        options: Options,
    ) -> Result<Self, Error> {
        let prediction = Prediction::new(a, b, c, options.horizon, options.weights.as_deref())?;
        let rows = ConstraintRows::new(h, g, m)?;
        if rows.n() != prediction.n() && !rows.is_empty() {
            return Err(Error::Shape("h (columns)", prediction.n(), rows.n()));
        }
        if options.current_rows > rows.len() {
            return Err(Error::Range(
                "current_rows",
                "is larger than the number of rows",
            ));
        }
        if let RbarRule::Scaled(beta) = options.rbar {
            if !(beta.is_finite() && beta > 0.0 && beta <= 1e12) {
                return Err(Error::Range("beta", "must be finite and in (0, 1e12]"));
            }
        }
        check_finite("r0", [&options.r0])?;
        let q = options.current_rows;
        let n = prediction.n();
        let current = ConstraintRows::new(
            &DMatrix::from_fn(q, n, |i, j| h[(i, j)]),
            &DVector::from_fn(q, |i, _| g[i]),
            &DVector::from_fn(q, |i, _| m[i]),
        )?;
        let last_r = options.r0;
        Ok(Self {
            prediction,
            rows,
            current,
            options,
            last_r,
        })
    }

    /// One governor step for the closed-loop state `x` and the original reference `r_star`.
    /// Never panics, never allocates, never returns a non-finite value.
    pub fn step(&mut self, x: &[f64], r_star: f64) -> Decision {
        let valid = x.len() == self.prediction.n()
            && r_star.is_finite()
            && r_star.abs() <= crate::INPUT_LIMIT
            && x.iter()
                .all(|v| v.is_finite() && v.abs() <= crate::INPUT_LIMIT);
        if !valid {
            return self.invalid();
        }
        let r_opt = self.prediction.r_opt(x, r_star);
        // The blend, the rules and the fallback all aim at `t`; `Decision::r_opt` stays r_opt.
        let t = match self.options.target {
            Target::ROpt => r_opt,
            Target::RStar => r_star,
        };
        let rbar = match self.options.rbar {
            RbarRule::Scaled(beta) => -beta * r_opt,
            RbarRule::Previous => self.last_r,
        };
        let set = self.rows.scan(x);
        let delta = t - rbar;
        let mut decision = match self.options.alpha_rule {
            AlphaRule::SignAware => self.sign_aware(x, &set, t, rbar, delta),
            AlphaRule::Literal => {
                // min over rows of (bound - rbar) / delta; a zero denominator row is skipped.
                let ratio = if delta > 0.0 {
                    (set.min_bound - rbar) / delta
                } else if delta < 0.0 {
                    (set.max_bound - rbar) / delta
                } else {
                    f64::INFINITY
                };
                self.rule_result(x, &set, t, rbar, ratio.min(1.0))
            }
            AlphaRule::PositiveOnly => {
                let ratio = if delta > 0.0 {
                    (set.hi - rbar) / delta
                } else if delta < 0.0 {
                    (set.lo - rbar) / delta
                } else {
                    f64::INFINITY
                };
                self.rule_result(x, &set, t, rbar, ratio.clamp(0.0, 1.0))
            }
        };
        decision.r_opt = r_opt;
        if !(decision.r.is_finite() && decision.alpha.is_finite() && decision.r_opt.is_finite()) {
            return self.invalid();
        }
        self.last_r = decision.r;
        decision
    }

    fn invalid(&self) -> Decision {
        Decision {
            r: self.last_r,
            alpha: 0.0,
            r_opt: self.last_r,
            status: Status::InvalidInput,
            guarantee: Guarantee::None,
        }
    }

    /// A literal rule's result: apply alpha as computed and report whether it is admissible.
    /// Here and in `sign_aware`, `r_opt` is the blend's alpha = 1 end (see [`Target`]).
    fn rule_result(
        &self,
        x: &[f64],
        set: &Interval,
        r_opt: f64,
        rbar: f64,
        alpha: f64,
    ) -> Decision {
        let r = blend(rbar, r_opt, alpha);
        let guarantee = if set.contains(r) {
            Guarantee::AllFuture
        } else {
            guarantee(set, &self.current.scan(x), r)
        };
        let status = if guarantee == Guarantee::AllFuture {
            Status::Admissible
        } else {
            Status::Inadmissible
        };
        Decision {
            r,
            alpha,
            r_opt,
            status,
            guarantee,
        }
    }

    fn sign_aware(&self, x: &[f64], set: &Interval, r_opt: f64, rbar: f64, delta: f64) -> Decision {
        if set.nonempty() {
            // alpha range from lo <= rbar + alpha delta <= hi, intersected with [0, 1].
            let (a_lo, a_hi) = if delta > 0.0 {
                ((set.lo - rbar) / delta, (set.hi - rbar) / delta)
            } else if delta < 0.0 {
                ((set.hi - rbar) / delta, (set.lo - rbar) / delta)
            } else if set.contains(rbar) {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                (f64::INFINITY, f64::NEG_INFINITY)
            };
            let (a_lo, a_hi) = (a_lo.max(0.0), a_hi.min(1.0));
            if a_lo <= a_hi {
                // Clamping guards the last rounding of the blend; it moves r by ulps at most.
                let r = clamp(blend(rbar, r_opt, a_hi), set.lo, set.hi);
                return Decision {
                    r,
                    alpha: a_hi,
                    r_opt,
                    status: Status::Admissible,
                    guarantee: Guarantee::AllFuture,
                };
            }
        }
        // Only the q current rows: cheap, and only on this path.
        let now = self.current.scan(x);
        let r = match self.options.fallback {
            Fallback::Nearest if set.nonempty() => clamp(r_opt, set.lo, set.hi),
            Fallback::Nearest if now.nonempty() => clamp(r_opt, now.lo, now.hi),
            Fallback::Nearest | Fallback::Hold => self.last_r,
            Fallback::Rbar => rbar,
        };
        let alpha = if delta != 0.0 {
            (r - rbar) / delta
        } else {
            0.0
        };
        Decision {
            r,
            alpha: if alpha.is_finite() { alpha } else { 0.0 },
            r_opt,
            status: Status::Fallback,
            guarantee: guarantee(set, &now, r),
        }
    }

    /// The unconstrained MPC reference only (`None` for a bad state).
    pub fn r_opt(&self, x: &[f64], r_star: f64) -> Option<f64> {
        (x.len() == self.n() && x.iter().chain([&r_star]).all(|v| v.is_finite()))
            .then(|| self.prediction.r_opt(x, r_star))
    }

    /// The admissible interval of constant references at x (`None` for a bad state).
    pub fn interval(&self, x: &[f64]) -> Option<Interval> {
        (x.len() == self.n()
            && x.iter()
                .all(|v| v.is_finite() && v.abs() <= crate::INPUT_LIMIT))
        .then(|| self.rows.scan(x))
    }

    /// Forgets the past: the held reference becomes `r0` (must be finite).
    pub fn reset(&mut self, r0: f64) -> Result<(), Error> {
        check_finite("r0", [&r0])?;
        self.last_r = r0;
        Ok(())
    }

    /// The last applied reference.
    pub fn last_reference(&self) -> f64 {
        self.last_r
    }

    /// Number of closed-loop states.
    pub fn n(&self) -> usize {
        self.prediction.n()
    }

    /// Number of admissible-set rows.
    pub fn rows(&self) -> &ConstraintRows {
        &self.rows
    }

    /// The prediction gains.
    pub fn prediction(&self) -> &Prediction {
        &self.prediction
    }

    /// The settings.
    pub fn options(&self) -> &Options {
        &self.options
    }
}
