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
use crate::real::Real;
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
pub struct Decision<T = f64> {
    /// The reference to apply to the closed loop.
    pub r: T,
    /// The blend factor; for a fallback the alpha the applied r corresponds to (may lie outside
    /// [0, 1]); 0 for invalid input. Always finite.
    pub alpha: T,
    /// The unconstrained MPC reference (the held reference for invalid input).
    pub r_opt: T,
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
fn guarantee<T: Real>(set: &Interval<T>, now: &Interval<T>, r: T) -> Guarantee {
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
fn clamp<T: Real>(v: T, lo: T, hi: T) -> T {
    v.max(lo).min(hi)
}

/// `r(alpha) = rbar + alpha (r_opt - rbar)`, exactly `r_opt` at alpha = 1.
#[inline]
fn blend<T: Real>(rbar: T, r_opt: T, alpha: T) -> T {
    if alpha == T::ONE {
        r_opt
    } else {
        rbar + alpha * (r_opt - rbar)
    }
}

/// The reference governor: built once, then stepped every sample without allocating.
///
/// `Governor` (= `Governor<f64>`) steps in double precision; `Governor<f32>` runs the same
/// step in single precision on certified rows ([`Governor::new_f32`], docs/precision.md).
#[derive(Debug, Clone)]
pub struct Governor<T = f64> {
    prediction: Prediction<T>,
    rows: ConstraintRows<T>,
    /// The current sample's (i = 0) rows, scanned only when the fallback needs them.
    current: ConstraintRows<T>,
    options: Options,
    last_r: T,
    /// Per-state bound on |x| the rows are certified for (f32, checked when `T::CHECKS_BOX`);
    /// empty for f64.
    x_box: Vec<T>,
}

impl Governor<f64> {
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
        Self::build(a, b, c, h, g, m, options, Vec::new())
    }
}

impl<T: Real> Governor<T> {
    /// The constructor of either precision: gains and rows computed in f64, stored in `T`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn build(
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        c: &RowDVector<f64>,
        h: &DMatrix<f64>,
        g: &DVector<f64>,
        m: &DVector<f64>,
        options: Options,
        x_box: Vec<T>,
    ) -> Result<Self, Error> {
        let prediction = Prediction::build(a, b, c, options.horizon, options.weights.as_deref())?;
        let rows = ConstraintRows::build(h, g, m)?;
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
        let current = ConstraintRows::build(
            &DMatrix::from_fn(q, n, |i, j| h[(i, j)]),
            &DVector::from_fn(q, |i, _| g[i]),
            &DVector::from_fn(q, |i, _| m[i]),
        )?;
        let last_r = T::from_f64(options.r0);
        if !(last_r.is_finite() && last_r.abs() <= T::INPUT_LIMIT) {
            return Err(Error::NonFinite(
                "r0 (out of range for the step's precision)",
            ));
        }
        let want = if T::CHECKS_BOX { n } else { 0 };
        if x_box.len() != want {
            return Err(Error::Shape("x_box", want, x_box.len()));
        }
        if !x_box
            .iter()
            .all(|v| v.is_finite() && *v > T::ZERO && *v <= T::INPUT_LIMIT)
        {
            return Err(Error::Range(
                "x_box",
                "every bound must be positive and finite",
            ));
        }
        Ok(Self {
            prediction,
            rows,
            current,
            options,
            last_r,
            x_box,
        })
    }

    /// One governor step for the closed-loop state `x` and the original reference `r_star`.
    /// Never panics, never allocates, never returns a non-finite value.
    /// For a `Governor<f32>` a state outside its certified box is invalid input too.
    // Inlined into its few callers (the bundle's per-kind steps): as a call it costs about 15
    // instructions per step more (callgrind, benches/benches/capi.rs).
    #[inline(always)]
    pub fn step(&mut self, x: &[T], r_star: T) -> Decision<T> {
        let valid = x.len() == self.prediction.n()
            && r_star.is_finite()
            && r_star.abs() <= T::INPUT_LIMIT
            && x.iter().all(|v| v.is_finite() && v.abs() <= T::INPUT_LIMIT)
            && (!T::CHECKS_BOX || x.iter().zip(&self.x_box).all(|(v, b)| v.abs() <= *b));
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
            RbarRule::Scaled(beta) => -T::from_f64(beta) * r_opt,
            RbarRule::Previous => self.last_r,
        };
        let set = self.rows.scan(x);
        let delta = t - rbar;
        let mut decision = match self.options.alpha_rule {
            AlphaRule::SignAware => self.sign_aware(x, &set, t, rbar, delta),
            AlphaRule::Literal => {
                // min over rows of (bound - rbar) / delta; a zero denominator row is skipped.
                let ratio = if delta > T::ZERO {
                    (set.min_bound - rbar) / delta
                } else if delta < T::ZERO {
                    (set.max_bound - rbar) / delta
                } else {
                    T::INFINITY
                };
                self.rule_result(x, &set, t, rbar, ratio.min(T::ONE))
            }
            AlphaRule::PositiveOnly => {
                let ratio = if delta > T::ZERO {
                    (set.hi - rbar) / delta
                } else if delta < T::ZERO {
                    (set.lo - rbar) / delta
                } else {
                    T::INFINITY
                };
                self.rule_result(x, &set, t, rbar, Real::clamp(ratio, T::ZERO, T::ONE))
            }
        };
        decision.r_opt = r_opt;
        if !(decision.r.is_finite() && decision.alpha.is_finite() && decision.r_opt.is_finite()) {
            return self.invalid();
        }
        self.last_r = decision.r;
        decision
    }

    fn invalid(&self) -> Decision<T> {
        Decision {
            r: self.last_r,
            alpha: T::ZERO,
            r_opt: self.last_r,
            status: Status::InvalidInput,
            guarantee: Guarantee::None,
        }
    }

    /// A literal rule's result: apply alpha as computed and report whether it is admissible.
    /// Here and in `sign_aware`, `r_opt` is the blend's alpha = 1 end (see [`Target`]).
    fn rule_result(&self, x: &[T], set: &Interval<T>, r_opt: T, rbar: T, alpha: T) -> Decision<T> {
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

    // One caller (the step); inlined there as the step is into its callers.
    #[inline(always)]
    fn sign_aware(&self, x: &[T], set: &Interval<T>, r_opt: T, rbar: T, delta: T) -> Decision<T> {
        if set.nonempty() {
            // alpha range from lo <= rbar + alpha delta <= hi, intersected with [0, 1].
            let (a_lo, a_hi) = if delta > T::ZERO {
                ((set.lo - rbar) / delta, (set.hi - rbar) / delta)
            } else if delta < T::ZERO {
                ((set.hi - rbar) / delta, (set.lo - rbar) / delta)
            } else if set.contains(rbar) {
                (T::NEG_INFINITY, T::INFINITY)
            } else {
                (T::INFINITY, T::NEG_INFINITY)
            };
            let (a_lo, a_hi) = (a_lo.max(T::ZERO), a_hi.min(T::ONE));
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
        let alpha = if delta != T::ZERO {
            (r - rbar) / delta
        } else {
            T::ZERO
        };
        Decision {
            r,
            alpha: if alpha.is_finite() { alpha } else { T::ZERO },
            r_opt,
            status: Status::Fallback,
            guarantee: guarantee(set, &now, r),
        }
    }

    /// The unconstrained MPC reference only (`None` for a bad state).
    pub fn r_opt(&self, x: &[T], r_star: T) -> Option<T> {
        (x.len() == self.n() && x.iter().chain([&r_star]).all(|v| v.is_finite()))
            .then(|| self.prediction.r_opt(x, r_star))
    }

    /// The admissible interval of constant references at x (`None` for a bad state).
    pub fn interval(&self, x: &[T]) -> Option<Interval<T>> {
        (x.len() == self.n() && x.iter().all(|v| v.is_finite() && v.abs() <= T::INPUT_LIMIT))
            .then(|| self.rows.scan(x))
    }

    /// Forgets the past: the held reference becomes `r0` (must be finite).
    pub fn reset(&mut self, r0: T) -> Result<(), Error> {
        if !(r0.is_finite() && r0.abs() <= T::INPUT_LIMIT) {
            return Err(Error::NonFinite("r0"));
        }
        self.last_r = r0;
        Ok(())
    }

    /// The per-state bound on |x| (empty: none beyond `T::INPUT_LIMIT`).
    pub fn state_box(&self) -> &[T] {
        &self.x_box
    }

    /// The last applied reference.
    pub fn last_reference(&self) -> T {
        self.last_r
    }

    /// Number of closed-loop states.
    pub fn n(&self) -> usize {
        self.prediction.n()
    }

    /// Number of admissible-set rows.
    pub fn rows(&self) -> &ConstraintRows<T> {
        &self.rows
    }

    /// The prediction gains.
    pub fn prediction(&self) -> &Prediction<T> {
        &self.prediction
    }

    /// The settings.
    pub fn options(&self) -> &Options {
        &self.options
    }
}
