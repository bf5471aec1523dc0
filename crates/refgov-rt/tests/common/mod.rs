//! The paper's loop (rigid body 14 kg, Tustin PID with poles at -2 pi 10 Hz, Ts = 1 ms) and
//! its admissible-set rows, built in Rust for the tests.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_core::command::{CommandData, CommandGovernor, CommandOptions};
use refgov_core::{Controller, Governor, Options, Plant};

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

/// The matrices of a command governor of the default design's size (20 variables, 232 rows):
/// pseudo-random, with the loop's real `u = L x + D r`, so its clamp keeps the stage input
/// within 6 N whatever the plan.
pub struct CommandParts {
    pub h: Vec<f64>,
    pub fx: Vec<f64>,
    pub fr: Vec<f64>,
    pub a: Vec<f64>,
    pub b0: Vec<f64>,
    pub bx: Vec<f64>,
    pub br: Vec<f64>,
    pub mu: Vec<f64>,
    pub step_of: Vec<i64>,
    pub mu_late: Vec<f64>,
    pub l: Vec<f64>,
    pub d: f64,
}

pub fn command_parts() -> CommandParts {
    let (n, nz, rows) = (4, 20, 232);
    let mut seed = 7u64;
    let mut sym = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let g: Vec<f64> = (0..nz * nz).map(|_| sym()).collect();
    let mut h = vec![0.0; nz * nz];
    for i in 0..nz {
        for j in 0..nz {
            h[i * nz + j] = (0..nz).map(|k| g[k * nz + i] * g[k * nz + j]).sum::<f64>()
                + if i == j { 1.0 } else { 0.0 };
        }
    }
    let fx: Vec<f64> = (0..nz * n).map(|_| 1e6 * sym()).collect();
    let fr: Vec<f64> = (0..nz).map(|_| sym()).collect();
    let a: Vec<f64> = (0..rows * nz).map(|_| sym()).collect();
    let b0: Vec<f64> = (0..rows).map(|_| 1.0 + sym().abs()).collect();
    let bx: Vec<f64> = (0..rows * n).map(|_| 1e6 * sym()).collect();
    let step_of: Vec<i64> = (0..rows)
        .map(|i| if i % 2 == 0 { (i / 2) as i64 } else { -1 })
        .collect();
    let c = pid();
    CommandParts {
        h,
        fx,
        fr,
        a,
        b0,
        bx,
        br: vec![0.0; rows],
        mu: vec![1e3; rows],
        step_of,
        mu_late: vec![1e6; rows],
        l: vec![-c.d, 0.0, c.c[0], c.c[1]],
        d: c.d,
    }
}

impl CommandParts {
    pub fn data(&self) -> CommandData<'_> {
        CommandData {
            h: &self.h,
            fx: &self.fx,
            fr: &self.fr,
            a: &self.a,
            b0: &self.b0,
            bx: &self.bx,
            br: &self.br,
            mu: &self.mu,
            step_of: &self.step_of,
            mu_late: &self.mu_late,
            l: &self.l,
            d: self.d,
            u_lim: 6.0,
        }
    }
}

/// The command governor of [`command_parts`] with `max_iter` Newton iterations.
pub fn command_governor(max_iter: u32) -> CommandGovernor {
    let opts = CommandOptions {
        max_iter,
        ..Default::default()
    };
    CommandGovernor::new(command_parts().data(), opts).unwrap()
}
