//! Shared fixtures for the integration tests: a deterministic random stable closed loop, its
//! |u| <= u_lim rows built the way the Python design builds them, and the arrays the bundle
//! writer takes for a scalar and a small command design (drawn by `random_command`).
//! refgov-capi's tests include this file too (by path: a test-only crate would be a dependency
//! cycle through refgov-core).
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_core::bundle::{CommandDesign, ScalarDesign};
use refgov_core::command::{CommandData, CommandDataOwned, CommandOptions};
use refgov_core::{AlphaRule, Fallback, Governor, Options, RbarRule, Target};

pub mod random_command;
use random_command::RandomCommand;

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

/// `m` row-major, as the bundle writer takes matrices.
pub fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    let (r, c) = m.shape();
    (0..r * c).map(|k| m[(k / c, k % c)]).collect()
}

/// A scalar design's arrays as the bundle writer takes them (matrices row-major).
pub struct Flat {
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
    pub h: Vec<f64>,
    pub g: Vec<f64>,
    pub m: Vec<f64>,
}

impl Flat {
    pub fn of(sys: &System) -> Self {
        Flat {
            a: row_major(&sys.a),
            b: sys.b.iter().copied().collect(),
            c: sys.c.iter().copied().collect(),
            h: row_major(&sys.h),
            g: sys.g.iter().copied().collect(),
            m: sys.m.iter().copied().collect(),
        }
    }

    /// The writer's input: these arrays, |u| <= 1 and a 1 ms sample.
    pub fn design<'a>(
        &'a self,
        options: &'a Options,
        provenance: &'a [(&'a str, &'a str)],
    ) -> ScalarDesign<'a> {
        ScalarDesign {
            a: &self.a,
            b: &self.b,
            c: &self.c,
            h: &self.h,
            g: &self.g,
            m: &self.m,
            options,
            u_lim: 1.0,
            ts: 1e-3,
            provenance,
        }
    }
}

/// A small command design on a stable 4-state loop: H = G'G + I (8 variables, positive
/// definite), 40 dense rows with deadline rows on every other one, |u| <= 6.
pub struct Cmd {
    /// The loop's A, row-major (for the writer's stability check).
    pub a_loop: Vec<f64>,
    /// The governor's per-sample data (d = 2.5, u_lim = 6).
    pub data: CommandDataOwned,
}

impl Cmd {
    /// The matrices drawn from `Rng(seed)`, the loop from [`system`]`(4, 1, loop_seed)`.
    pub fn random(seed: u64, loop_seed: u64) -> Self {
        let mut rng = Rng(seed);
        let spec = RandomCommand {
            nz: 8,
            rows: 40,
            fx_scale: 10.0,
            bx_scale: 1.0,
            br_scale: 0.1,
        };
        Cmd {
            a_loop: row_major(&system(4, 1, loop_seed).a),
            data: spec.draw(&mut || rng.sym(), &[1.0, -2.0, 0.5, 3.0], 2.5, 6.0),
        }
    }

    /// The governor's per-sample data, borrowed.
    pub fn data(&self) -> CommandData<'_> {
        self.data.as_data()
    }

    /// The writer's input: [`Cmd::data`], `options`, the loop's A (no B or C), a 1 ms sample.
    pub fn design<'a>(
        &'a self,
        options: CommandOptions,
        provenance: &'a [(&'a str, &'a str)],
    ) -> CommandDesign<'a> {
        CommandDesign {
            data: self.data(),
            options,
            a: &self.a_loop,
            b: &[],
            c: &[],
            ts: 1e-3,
            provenance,
        }
    }
}
