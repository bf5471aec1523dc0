//! The paper's loop (rigid body 14 kg, Tustin PID with poles at -2 pi 10 Hz, Ts = 1 ms) and
//! its admissible-set rows, built in Rust for the tests.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_core::command::{CommandDataOwned, CommandGovernor, CommandOptions};
use refgov_core::{Controller, Governor, Options, Plant};

// The core tests' pseudo-random command problem (by path: a test-only crate would be a
// dependency cycle through refgov-core).
#[path = "../../../refgov-core/tests/common/random_command.rs"]
mod random_command;
use random_command::{Lcg, RandomCommand};

pub const M: f64 = 14.0;
pub const TS: f64 = 1e-3;

/// The Tustin PID of `refgov.models.Controller.pid(14, 10, 1e-3)`.
pub fn pid() -> Controller {
    Controller {
        a: DMatrix::from_row_slice(
            2,
            2,
            &[7.767295765906806e-01, 0.0, 8.883647882953403e-04, 1.0],
        ),
        b: DVector::from_row_slice(&[8.883647882953403e-04, 4.441823941476702e-07]),
        c: RowDVector::from_row_slice(&[-6.1603622115065105e+07, 2.1819636391616544e+08]),
        d: 300816.89681906987,
    }
}

/// The exact ZOH of 1/(M s^2).
pub fn plant() -> Plant {
    Plant {
        a: DMatrix::from_row_slice(2, 2, &[1.0, TS, 0.0, 1.0]),
        b: DVector::from_row_slice(&[TS * TS / (2.0 * M), TS / M]),
        c: RowDVector::from_row_slice(&[1.0, 0.0]),
        bw: DVector::from_row_slice(&[TS * TS / (2.0 * M), TS / M]),
    }
}

/// Closed loop `x+ = A x + B r`, `y = C x`, `u = L x + D r` with `x = [x_p, x_c]`.
pub fn closed_loop() -> (
    DMatrix<f64>,
    DVector<f64>,
    RowDVector<f64>,
    RowDVector<f64>,
    f64,
) {
    let (p, k) = (plant(), pid());
    let mut a = DMatrix::<f64>::zeros(4, 4);
    let bp_cp = &p.b * &p.c;
    a.view_mut((0, 0), (2, 2)).copy_from(&(&p.a - &bp_cp * k.d));
    a.view_mut((0, 2), (2, 2)).copy_from(&(&p.b * &k.c));
    a.view_mut((2, 0), (2, 2)).copy_from(&(-(&k.b * &p.c)));
    a.view_mut((2, 2), (2, 2)).copy_from(&k.a);
    let mut b = DVector::<f64>::zeros(4);
    b.rows_mut(0, 2).copy_from(&(&p.b * k.d));
    b.rows_mut(2, 2).copy_from(&k.b);
    let c = RowDVector::from_row_slice(&[1.0, 0.0, 0.0, 0.0]);
    let mut l = RowDVector::<f64>::zeros(4);
    l.columns_mut(0, 2).copy_from(&(-(&p.c * k.d)));
    l.columns_mut(2, 2).copy_from(&k.c);
    (a, b, c, l, k.d)
}

/// Rows of |u| <= u_lim for i = 0..=kappa (eq. (18)), q = 2 rows per step.
pub fn rows(kappa: usize, u_lim: f64) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let (a, b, _, l, d) = closed_loop();
    let nrows = 2 * (kappa + 1);
    let mut h = DMatrix::<f64>::zeros(nrows, 4);
    let mut g = DVector::<f64>::zeros(nrows);
    let mut la = l.clone();
    let mut s = 0.0;
    let mut lab = &l * &b; // L A^i B (1x1)
    for i in 0..=kappa {
        for (t, sign) in [1.0, -1.0].into_iter().enumerate() {
            h.row_mut(2 * i + t).copy_from(&(&la * sign));
            g[2 * i + t] = sign * (s + d);
        }
        s += lab[0];
        la = &la * &a;
        lab = &la * &b;
    }
    (h, g, DVector::from_element(nrows, u_lim))
}

/// The paper's Proposed 2 governor (beta = 10, horizon 3), or Proposed 1 when `kappa` is None.
pub fn governor(kappa: Option<usize>) -> Governor {
    let (a, b, c, _, _) = closed_loop();
    let (h, g, m) = match kappa {
        Some(k) => rows(k, 6.0),
        None => (DMatrix::zeros(0, 4), DVector::zeros(0), DVector::zeros(0)),
    };
    let opts = Options {
        current_rows: if kappa.is_some() { 2 } else { 0 },
        ..Options::default()
    };
    Governor::new(&a, &b, &c, &h, &g, &m, opts).unwrap()
}

/// The matrices of a command governor of the legacy design's size (20 variables, 232 rows; the
/// default design has 21 and 202): pseudo-random (the core's test fixture), with the loop's real `u = L x + D r`, so its clamp
/// keeps the stage input within 6 N whatever the plan.
pub fn command_parts() -> CommandDataOwned {
    let mut rng = Lcg(7);
    let spec = RandomCommand {
        nz: 20,
        rows: 232,
        fx_scale: 1e6,
        bx_scale: 1e6,
        br_scale: 0.0,
    };
    let c = pid();
    spec.draw(&mut || rng.sym(), &[-c.d, 0.0, c.c[0], c.c[1]], c.d, 6.0)
}

/// The command governor of [`command_parts`] with `max_iter` Newton iterations.
pub fn command_governor(max_iter: u32) -> CommandGovernor {
    let opts = CommandOptions {
        max_iter,
        ..Default::default()
    };
    CommandGovernor::new(command_parts().as_data(), opts).unwrap()
}
