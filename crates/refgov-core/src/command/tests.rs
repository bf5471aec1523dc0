//! Unit tests of the command governor on tiny problems.

use super::*;

/// One variable, cost 1/2 (u - 3)^2 with r* = 1, no rows: u = 3, clamped to the limit 1.
#[test]
fn current_limit_clamps_the_plan() {
    let data = CommandData {
        h: &[1.0],
        fx: &[0.0],
        fr: &[-3.0],
        a: &[],
        b0: &[],
        bx: &[],
        br: &[],
        mu: &[],
        step_of: &[],
        mu_late: &[],
        l: &[0.0],
        d: 1.0,
        u_lim: 1.0,
    };
    let mut g = CommandGovernor::new(data, CommandOptions::default()).unwrap();
    let d = g.step(&[0.0], 1.0);
    assert_eq!(d.status, CommandStatus::Converged);
    assert!((g.plan()[0] - 3.0).abs() < 1e-12);
    assert!((d.u - 1.0).abs() < 1e-12);
}

/// Two variables, a hinge row pulling z0 + z1 below 1 with a large weight.
#[test]
fn hinge_row_is_nearly_enforced() {
    let data = CommandData {
        h: &[1.0, 0.0, 0.0, 1.0],
        fx: &[0.0, 0.0],
        fr: &[-2.0, -2.0],
        a: &[1.0, 1.0],
        b0: &[1.0],
        bx: &[0.0],
        br: &[0.0],
        mu: &[1e6],
        step_of: &[],
        mu_late: &[],
        l: &[0.0],
        d: 2.0,
        u_lim: 10.0,
    };
    let mut g = CommandGovernor::new(data, CommandOptions::default()).unwrap();
    let d = g.step(&[0.0], 1.0);
    assert_eq!(d.status, CommandStatus::Converged);
    let z = g.plan();
    assert!((z[0] + z[1] - 1.0).abs() < 1e-5);
    assert!((d.r - z[0] / 2.0).abs() < 1e-12);
}

#[test]
fn budget_answer_keeps_the_current_limit() {
    let data = CommandData {
        h: &[1.0, 0.9, 0.9, 1.0],
        fx: &[5.0, 0.0, 0.0, 5.0],
        fr: &[0.0, 0.0],
        a: &[1.0, -1.0],
        b0: &[0.0],
        bx: &[0.0, 0.0],
        br: &[0.0],
        mu: &[1e8],
        step_of: &[],
        mu_late: &[],
        l: &[3.0, -1.0],
        d: 0.25,
        u_lim: 0.5,
    };
    let opts = CommandOptions {
        max_iter: 1,
        line_search: 1,
        ..Default::default()
    };
    let mut g = CommandGovernor::new(data, opts).unwrap();
    for x in [[1.0, 2.0], [-40.0, 3.0], [1e6, -1e6]] {
        let d = g.step(&x, 0.0);
        assert!(d.u.abs() <= 0.5 * (1.0 + 1e-12), "{d:?}");
    }
    let bad = g.step(&[f64::NAN, 0.0], 0.0);
    assert_eq!(bad.status, CommandStatus::InvalidInput);
    assert!(bad.r.is_finite());
}

#[test]
fn rejects_bad_data() {
    let ok = CommandData {
        h: &[1.0],
        fx: &[0.0],
        fr: &[0.0],
        a: &[],
        b0: &[],
        bx: &[],
        br: &[],
        mu: &[],
        step_of: &[],
        mu_late: &[],
        l: &[0.0],
        d: 1.0,
        u_lim: 1.0,
    };
    assert!(CommandGovernor::new(CommandData { h: &[-1.0], ..ok }, Default::default()).is_err());
    assert!(CommandGovernor::new(CommandData { d: 0.0, ..ok }, Default::default()).is_err());
    let no_limit = CommandData { u_lim: 0.0, ..ok };
    assert!(CommandGovernor::new(no_limit, Default::default()).is_err());
    assert!(CommandGovernor::new(ok, Default::default()).is_ok());
}

/// A deterministic pseudo-random generator in [-1, 1].
struct Rng(u64);

impl Rng {
    fn sym(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// The contract of `problem` / `step_with_plan` (CONTRACT-qp.md): `step(x, r)` equals
/// `problem(x, r)` + the own solve + `step_with_plan(x, r, z_own)` bit for bit, sample after
/// sample (deadline, certified and shifted plans, warm starts all carried along), and
/// `problem` changes no state.
#[test]
fn step_is_problem_plus_own_solve_plus_step_with_plan() {
    use alloc::vec::Vec;
    let (n, nz, rows) = (3, 6, 40);
    let mut rng = Rng(3);
    let g: Vec<f64> = (0..nz * nz).map(|_| rng.sym()).collect();
    let mut h = alloc::vec![0.0; nz * nz];
    for i in 0..nz {
        for j in 0..nz {
            h[i * nz + j] = (0..nz).map(|k| g[k * nz + i] * g[k * nz + j]).sum::<f64>()
                + if i == j { 1.0 } else { 0.0 };
        }
    }
    let fx: Vec<f64> = (0..nz * n).map(|_| 3.0 * rng.sym()).collect();
    let fr: Vec<f64> = (0..nz).map(|_| rng.sym()).collect();
    let a: Vec<f64> = (0..rows * nz).map(|_| rng.sym()).collect();
    let b0: Vec<f64> = (0..rows).map(|_| 1.0 + rng.sym().abs()).collect();
    let bx: Vec<f64> = (0..rows * n).map(|_| rng.sym()).collect();
    let br: Vec<f64> = (0..rows).map(|_| 0.1 * rng.sym()).collect();
    let mu = alloc::vec![1e3; rows];
    let step_of: Vec<i64> = (0..rows as i64)
        .map(|i| if i % 2 == 0 { i / 2 } else { -1 })
        .collect();
    let mu_late = alloc::vec![1e6; rows];
    let l = [0.5, -1.0, 0.25];
    let data = CommandData {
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
        d: 2.0,
        u_lim: 3.0,
    };
    // Certification on a stable loop: u, and one more output, 12 horizon samples.
    let am = [0.9, 0.05, 0.0, 0.0, 0.8, 0.1, 0.0, 0.0, 0.7];
    let bm = [0.1, -0.05, 0.2];
    let cz = [0.5, -1.0, 0.25, 0.3, 0.0, -0.2];
    let block_of: Vec<u32> = (0..12u32).map(|j| (j / 2).min(nz as u32 - 1)).collect();
    let th: Vec<f64> = (0..8 * n).map(|_| 0.1 * rng.sym()).collect();
    let tg: Vec<f64> = (0..8).map(|_| rng.sym()).collect();
    let check = CheckData {
        a: &am,
        b: &bm,
        cz: &cz,
        dz: &[2.0, 0.0],
        ez: &[0.0, 0.0],
        lo: &[-3.0, -2.0],
        hi: &[3.0, 2.0],
        block_of: &block_of,
        th: &th,
        tg: &tg,
        tm: &[1.0; 8],
        te: &[0.0; 8],
        tol: 1e-10,
        terminal_tol: 1e-8,
    };
    let states: Vec<[f64; 3]> = (0..200)
        .map(|k| {
            let s = [0.01, 0.3, 3.0][k % 3];
            [s * rng.sym(), s * rng.sym(), s * rng.sym()]
        })
        .collect();
    for (max_iter, with_check) in [(1, false), (3, true), (60, true)] {
        let opts = CommandOptions {
            max_iter,
            shift: 2,
            ..Default::default()
        };
        let mut own = CommandGovernor::with_check(data, with_check.then_some(check), opts).unwrap();
        let mut ext = own.clone();
        let mut shadow = own.clone();
        let mut guarantees = [0usize; 3];
        for (k, x) in states.iter().enumerate() {
            let r_star = 0.1 * rng.sym();
            let want = own.step(x, r_star);
            guarantees[want.guarantee as usize] += 1;
            // The problem as an external solver sees it, solved here by the own solver.
            let p = ext.problem(x, r_star).unwrap();
            assert_eq!((p.nz, p.rows), (nz, rows));
            assert_eq!(p.h, &h[..]);
            assert_eq!(p.a, &a[..]);
            assert!(p.lo.iter().zip(p.hi).all(|(lo, hi)| lo <= hi));
            let warm = p.warm.to_vec();
            shadow.solver.z.copy_from_slice(&warm);
            shadow.solver.f.copy_from_slice(p.f);
            shadow.solver.b.copy_from_slice(p.b);
            shadow.solver.w.copy_from_slice(p.w);
            let (_, it, _) = shadow.solver.solve(max_iter, opts.line_search);
            let z = shadow.solver.z.clone();
            shadow.solver.z.copy_from_slice(&warm);
            // `problem` leaves the state alone: asking twice gives the same problem.
            let again = ext.problem(x, r_star).unwrap();
            assert_eq!(again.warm, &z_warm_of(&shadow)[..]);
            let got = ext.step_with_plan(x, r_star, &z, it);
            let same = CommandDecision {
                status: want.status,
                ..got
            };
            assert_eq!(
                (same.r.to_bits(), same.u.to_bits(), same.cost.to_bits()),
                (want.r.to_bits(), want.u.to_bits(), want.cost.to_bits()),
                "max_iter {max_iter} sample {k}"
            );
            assert_eq!(same, want, "max_iter {max_iter} sample {k}");
            assert_eq!(ext.plan(), own.plan());
            assert_eq!(ext.certified_plan(), own.certified_plan());
        }
        if with_check {
            assert!(guarantees[0] > 0, "{guarantees:?}");
        }
    }
    // Invalid input: the same answer as step's.
    let mut a1 = CommandGovernor::new(data, CommandOptions::default()).unwrap();
    let mut a2 = a1.clone();
    assert!(a1.problem(&[f64::NAN, 0.0, 0.0], 0.0).is_err());
    assert!(a1.problem(&[0.0; 2], 0.0).is_err());
    let want = a1.step(&[f64::NAN, 0.0, 0.0], 0.0);
    let got = a2.step_with_plan(&[f64::NAN, 0.0, 0.0], 0.0, &[0.0; 6], 0);
    assert_eq!(got, want);
    let bad_z = a2.step_with_plan(&[0.0; 3], 0.0, &[f64::NAN; 6], 1);
    assert_eq!(bad_z.status, CommandStatus::InvalidInput);
    let short_z = a2.step_with_plan(&[0.0; 3], 0.0, &[0.0; 5], 1);
    assert_eq!(short_z.status, CommandStatus::InvalidInput);
}

/// The shadow's iterate (the warm start it was given).
fn z_warm_of(g: &CommandGovernor) -> alloc::vec::Vec<f64> {
    g.solver.z.clone()
}
