//! refgov-core: the per-sample work of the refgov reference governor.
//!
//! Offline design (models, admissible-set rows) happens in Python; this crate takes the
//! precomputed closed-loop model and constraint rows once ([`Governor::new`], allocation allowed)
//! and then does the per-sample work ([`Governor::step`]) without allocating or panicking:
//!
//! 1. the unconstrained one-step MPC reference `r_opt` (paper eq. (3)-(7)), reduced offline to a
//!    gain vector so that it costs one dot product per sample ([`prediction`]);
//! 2. one pass over the `q (kappa + 1)` rows `h x + g r <= m` of the maximal output admissible
//!    set, giving the interval of admissible constant references ([`rows`]);
//! 3. the scalar-governor blend `r(alpha) = (1 - alpha) rbar + alpha r_opt` with a sign-aware
//!    largest admissible `alpha`, and a documented fallback when none exists ([`governor`]).
//!
//! ```
//! use nalgebra::{DMatrix, DVector, RowDVector};
//! use refgov_core::{Governor, Options, Status};
//!
//! // A stable one-state loop x+ = 0.9 x + 0.1 r, y = x, with |u| = |-x + r| <= 1 for i = 0..2.
//! let a = DMatrix::from_element(1, 1, 0.9);
//! let (b, c) = (DVector::from_element(1, 0.1), RowDVector::from_element(1, 1.0));
//! let h = DMatrix::from_row_slice(6, 1, &[-1.0, 1.0, -0.9, 0.9, -0.81, 0.81]);
//! let g = DVector::from_row_slice(&[1.0, -1.0, 0.9, -0.9, 0.81, -0.81]);
//! let m = DVector::from_element(6, 1.0);
//! let mut gov = Governor::new(&a, &b, &c, &h, &g, &m, Options::default()).unwrap();
//! let d = gov.step(&[0.5], 0.0);
//! assert_eq!(d.status, Status::Admissible);
//! assert!((-0.5..=1.5).contains(&d.r)); // |u| = |-0.5 + r| <= 1
//! ```
//!
//! [`bundle`] is the design bundle: one binary file carrying a designed governor (either kind)
//! to any runtime, validated before a governor is built from it.
//!
//! [`sim`] runs whole closed-loop simulations (plant and controller as separate discrete blocks)
//! for the Python studies. The crate is `no_std` (with `alloc`) when built without the default
//! `std` feature, so it can go into firmware.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

extern crate alloc;

pub mod bundle;
pub mod command;
pub mod error;
pub mod governor;
pub mod precision;
pub mod prediction;
pub mod real;
pub mod rows;
pub mod sim;

pub use error::Error;
pub use governor::{
    AlphaRule, Decision, Fallback, Governor, Guarantee, Options, RbarRule, Status, Target,
};
pub use precision::{certify_f32, CertifiedRows};
pub use prediction::Prediction;
pub use real::Real;
pub use rows::{ConstraintRows, Interval};
pub use sim::{simulate, simulate_in, Controller, Plant, SimOptions, Trace};

/// Largest magnitude accepted for a state or reference entry. Bounding inputs (checked in O(n))
/// guarantees that no row product can overflow, so the row scan needs no per-row NaN guard.
pub const INPUT_LIMIT: f64 = 1e150;
