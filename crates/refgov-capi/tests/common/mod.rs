//! Shared fixtures: bundles of both governor kinds written by the core's one writer, from the
//! core tests' random stable loops (no Python needed).
#![allow(dead_code)]

#[path = "../../../refgov-core/tests/common/mod.rs"]
mod core_common;

pub use core_common::{system, Cmd, Flat, Rng};
use refgov_core::bundle::{write_command, write_scalar, write_scalar_f32, BundleError, Precision};
use refgov_core::command::CommandOptions;
use refgov_core::Options;

const PROV: &[(&str, &str)] = &[("refgov_version", "test"), ("units", "SI")];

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
    let flat = Flat::of(&system(n, kappa, seed));
    let options = Options::default();
    let design = flat.design(&options, PROV);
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
    let options = CommandOptions {
        max_iter: 20,
        shift: 3,
        ..Default::default()
    };
    write_command(
        &Cmd::random(seed, seed + 1).design(options, PROV),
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
