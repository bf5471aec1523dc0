//! Shared fixtures: bundles of both governor kinds written by the core's one writer, from the
//! core tests' random stable loops (no Python needed).
#![allow(dead_code)]

#[path = "../../../refgov-core/tests/common/mod.rs"]
mod core_common;

pub use core_common::{system, Rng};
use refgov_core::bundle::{
    write_command, write_scalar, write_scalar_f32, BundleError, CommandDesign, Precision,
    ScalarDesign,
};
use refgov_core::command::{CommandData, CommandOptions};
use refgov_core::Options;

const PROV: &[(&str, &str)] = &[("refgov_version", "test"), ("units", "SI")];

fn row_major(m: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    let (r, c) = m.shape();
    (0..r * c).map(|k| m[(k / c, k % c)]).collect()
}

/// A scalar-governor bundle: `n` states, `kappa + 1` samples of |u| rows.
pub fn scalar_bundle(n: usize, kappa: usize, seed: u64) -> Vec<u8> {
    scalar_bundle_in(n, kappa, seed, Precision::F64).unwrap()
}

/// [`scalar_bundle`] in either precision (the writer's answer).
pub fn scalar_bundle_in(
    n: usize,
    kappa: usize,
    seed: u64,
    precision: Precision,
) -> Result<Vec<u8>, BundleError> {
    let sys = system(n, kappa, seed);
    let (a, h) = (row_major(&sys.a), row_major(&sys.h));
    let (b, c): (Vec<f64>, Vec<f64>) = (
        sys.b.iter().copied().collect(),
        sys.c.iter().copied().collect(),
    );
    let (g, m): (Vec<f64>, Vec<f64>) = (
        sys.g.iter().copied().collect(),
        sys.m.iter().copied().collect(),
    );
    let design = ScalarDesign {
        a: &a,
        b: &b,
        c: &c,
        h: &h,
        g: &g,
        m: &m,
        options: &Options::default(),
        u_lim: 1.0,
        ts: 1e-3,
        provenance: PROV,
    };
    match precision {
        // f32: the rows certified for |x_j| <= 2 (docs/precision.md).
        Precision::F32 => write_scalar_f32(&design, &vec![2.0; n]).map(|(bytes, _)| bytes),
        Precision::F64 => write_scalar(&design, precision),
    }
}

/// A command-governor bundle: H = G'G + I, dense hinge rows with deadline rows.
pub fn command_bundle(seed: u64) -> Vec<u8> {
    command_bundle_in(seed, Precision::F64)
}

/// [`command_bundle`] in either precision (an f32 one is valid but not loadable: the command
/// governor has no single-precision step).
pub fn command_bundle_in(seed: u64, precision: Precision) -> Vec<u8> {
    let (n, nz, rows) = (4, 8, 40);
    let mut rng = Rng(seed);
    let gm: Vec<f64> = (0..nz * nz).map(|_| rng.sym()).collect();
    let mut h = vec![0.0; nz * nz];
    for i in 0..nz {
        for j in 0..nz {
            h[i * nz + j] = (0..nz)
                .map(|k| gm[k * nz + i] * gm[k * nz + j])
                .sum::<f64>()
                + if i == j { 1.0 } else { 0.0 };
        }
    }
    let a_loop = row_major(&system(n, 1, seed + 1).a);
    let fx: Vec<f64> = (0..nz * n).map(|_| 10.0 * rng.sym()).collect();
    let fr: Vec<f64> = (0..nz).map(|_| rng.sym()).collect();
    let a: Vec<f64> = (0..rows * nz).map(|_| rng.sym()).collect();
    let b0: Vec<f64> = (0..rows).map(|_| 1.0 + rng.sym().abs()).collect();
    let bx: Vec<f64> = (0..rows * n).map(|_| rng.sym()).collect();
    let br: Vec<f64> = (0..rows).map(|_| 0.1 * rng.sym()).collect();
    let mu = vec![1e3; rows];
    let step_of: Vec<i64> = (0..rows)
        .map(|i| if i % 2 == 0 { (i / 2) as i64 } else { -1 })
        .collect();
    let mu_late = vec![1e6; rows];
    let l = vec![1.0, -2.0, 0.5, 3.0];
    write_command(
        &CommandDesign {
            data: CommandData {
                h: &h,
                fx: &fx,
                fr: &fr,
                a: &a,
                b0: &b0,
                bx: &bx,
                br: &br,
                mu: &mu,
                step_of: &step_of,
                mu_late: &mu_late,
                l: &l,
                d: 2.5,
                u_lim: 6.0,
            },
            options: CommandOptions {
                max_iter: 20,
                shift: 3,
                ..Default::default()
            },
            a: &a_loop,
            b: &[],
            c: &[],
            ts: 1e-3,
            provenance: PROV,
        },
        precision,
    )
    .unwrap()
}

/// Random states: small, medium and large entries.
pub fn states(n: usize, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng(seed);
    (0..count)
        .map(|k| {
            let scale = [1e-3, 0.3, 30.0][k % 3];
            (0..n).map(|_| scale * rng.sym()).collect()
        })
        .collect()
}
