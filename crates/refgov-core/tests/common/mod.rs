//! Shared fixtures for the integration tests: a deterministic random stable closed loop and
//! its |u| <= u_lim rows built the way the Python design builds them.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_core::{AlphaRule, Fallback, Governor, Options, RbarRule, Target};

/// xorshift64*: deterministic, no dependency.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (v >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f64 {
        2.0 * self.next_f64() - 1.0
    }
}

pub struct System {
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub c: RowDVector<f64>,
    pub h: DMatrix<f64>,
    pub g: DVector<f64>,
    pub m: DVector<f64>,
}

/// A random stable n-state loop (spectral radius about 0.9) with rows for |L x + D r| <= 1,
/// i = 0..kappa, ordered by i then sign (the first two rows are the current sample's).
pub fn system(n: usize, kappa: usize, seed: u64) -> System {
    let mut rng = Rng(seed);
    let raw = DMatrix::from_fn(n, n, |_, _| rng.sym());
    let norm = raw.iter().map(|v| v * v).sum::<f64>().sqrt();
    let a = raw * (0.9 / norm);
    let b = DVector::from_fn(n, |_, _| rng.sym());
    let c = RowDVector::from_fn(n, |_, _| rng.sym());
    let l = RowDVector::from_fn(n, |_, _| rng.sym());
    let d = 0.5 + rng.next_f64();
    let rows = 2 * (kappa + 1);
    let mut h = DMatrix::zeros(rows, n);
    let mut g = DVector::zeros(rows);
    let mut la = l.clone();
    let mut s = DVector::zeros(n);
    let mut apb = b.clone();
    for i in 0..=kappa {
        let gi = l.dot(&s.transpose()) + d;
        for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
            h.set_row(2 * i + k, &(&la * sign));
            g[2 * i + k] = gi * sign;
        }
        la = &la * &a;
        s += &apb;
        apb = &a * &apb;
    }
    let m = DVector::from_element(rows, 1.0);
    System { a, b, c, h, g, m }
}

pub fn all_options() -> Vec<Options> {
    let mut out = Vec::new();
    for (rbar, target) in [
        (RbarRule::Scaled(10.0), Target::ROpt),
        (RbarRule::Previous, Target::ROpt),
        (RbarRule::Previous, Target::RStar),
    ] {
        for alpha_rule in [
            AlphaRule::SignAware,
            AlphaRule::Literal,
            AlphaRule::PositiveOnly,
        ] {
            for fallback in [Fallback::Nearest, Fallback::Hold, Fallback::Rbar] {
                out.push(Options {
                    rbar,
                    target,
                    alpha_rule,
                    fallback,
                    weights: Some(vec![1.0, 0.5, 2.0]),
                    ..Options::default()
                });
            }
        }
    }
    out
}

pub fn governor(sys: &System, options: Options) -> Governor {
    Governor::new(&sys.a, &sys.b, &sys.c, &sys.h, &sys.g, &sys.m, options).unwrap()
}
