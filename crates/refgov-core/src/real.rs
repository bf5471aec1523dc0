//! The scalar type of the per-sample step: `f64` (the default) or `f32` (targets whose FPU is
//! single precision, Cortex-M4F/M7 class).
//!
//! The governor's step ([`crate::Governor::step`]), the row scan ([`crate::rows`]) and the MPC
//! prediction ([`crate::prediction`]) are written once against this trait, so the one algorithm
//! runs in either precision; construction stays in `f64` (nalgebra) and rounds what it stores.
//! Every operation here is a single IEEE operation of the type (no fused multiply-add, no
//! extended precision), which is what the f32 rounding-error bound of docs/precision.md assumes.

use core::fmt::Debug;
use core::iter::Sum;
use core::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

/// A floating-point type the step can run in. Implemented for `f32` and `f64` only.
pub trait Real:
    Copy
    + Debug
    + Default
    + PartialEq
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + Sum
    + Send
    + Sync
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// +infinity.
    const INFINITY: Self;
    /// -infinity.
    const NEG_INFINITY: Self;
    /// Largest magnitude accepted for a state or reference entry (and for a stored gain or row
    /// entry): with both bounded so, no row product or sum of n of them can overflow.
    const INPUT_LIMIT: Self;
    /// Unit roundoff `2^-p` (p = 53 for f64, 24 for f32).
    const UNIT_ROUNDOFF: f64;
    /// Whether the step checks the state against a certified box: f32 rows are certified for
    /// one (docs/precision.md); f64 rows are the design itself and need none (so the f64 step
    /// does not pay for the check).
    const CHECKS_BOX: bool;
    /// Absolute value.
    fn abs(self) -> Self;
    /// The smaller of two values (the other one if one is NaN).
    fn min(self, other: Self) -> Self;
    /// The larger of two values (the other one if one is NaN).
    fn max(self, other: Self) -> Self;
    /// `self` limited to `[lo, hi]` with `lo <= hi` constant (the standard `clamp`).
    fn clamp(self, lo: Self, hi: Self) -> Self;
    /// Neither NaN nor infinite.
    fn is_finite(self) -> bool;
    /// Round to nearest (exact for f64).
    fn from_f64(v: f64) -> Self;
    /// Exact widening (identity for f64).
    fn to_f64(self) -> f64;
}

macro_rules! real {
    ($t:ident, $limit:expr, $u:expr, $box:expr) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const INFINITY: Self = $t::INFINITY;
            const NEG_INFINITY: Self = $t::NEG_INFINITY;
            const INPUT_LIMIT: Self = $limit;
            const UNIT_ROUNDOFF: f64 = $u;
            const CHECKS_BOX: bool = $box;
            #[inline(always)]
            fn abs(self) -> Self {
                $t::abs(self)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                $t::min(self, other)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                $t::max(self, other)
            }
            #[inline(always)]
            fn clamp(self, lo: Self, hi: Self) -> Self {
                $t::clamp(self, lo, hi)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                $t::is_finite(self)
            }
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
        }
    };
}

// f64: 1e150 squared stays below f64::MAX, so products of a bounded state and a bounded row do
// not overflow. f32: 1e15 (1e30 < f32::MAX / 1e8 leaves room for sums of many products).
real!(f64, 1e150, 1.1102230246251565e-16, false);
real!(f32, 1e15, 5.960464477539063e-8, true);
