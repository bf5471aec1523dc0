//! The command governor's step never touches the heap (counting global allocator), on a
//! problem of the legacy design's size (20 variables, 232 rows; the default has 21 and 202),
//! through converged, budget-limited and invalid steps.
mod common;

use alloc_count::{allocations, Counting};
use common::random_command::{Lcg, RandomCommand};
use refgov_core::command::{
    CheckDataOwned, CommandGovernor, CommandOptions, CommandSolver, NO_WORK_BUDGET,
};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn command_step_never_allocates() {
    let n = 4;
    let mut rng = Lcg(7);
    let l = [1.0, -2.0, 0.5, 3.0];
    let spec = RandomCommand {
        nz: 20,
        rows: 232,
        fx_scale: 10.0,
        bx_scale: 1.0,
        br_scale: 0.0,
    };
    let owned = spec.draw(&mut || rng.sym(), &l, 2.5, 6.0);
    let data = owned.as_data();
    let nz = data.fr.len();
    let mut states: Vec<Vec<f64>> = (0..300)
        .map(|k| {
            let scale = [0.01, 1.0, 100.0][k % 3];
            (0..n).map(|_| scale * rng.sym()).collect()
        })
        .collect();
    states.push(vec![f64::NAN; n]);
    states.push(vec![1e200; n]);
    states.push(vec![0.0; n - 1]);
    // Certification data: a stable loop, u and two more outputs over a 64-sample horizon, 150
    // terminal rows (the check must not allocate either, certified or not).
    let (p, nt) = (3, 150);
    let mut am = vec![0.0; n * n];
    for i in 0..n {
        am[i * n + i] = 0.9;
        if i + 1 < n {
            am[i * n + i + 1] = 0.05;
        }
    }
    let mut check = CheckDataOwned {
        a: am,
        b: (0..n).map(|_| 0.1 * rng.sym()).collect(),
        cz: (0..p * n).map(|_| 0.01 * rng.sym()).collect(),
        dz: vec![2.5, 0.0, 0.1],
        ez: vec![0.0, -1.0, 0.0],
        lo: vec![-6.0, -1.0, -2.0],
        hi: vec![6.0, 1.0, 2.0],
        block_of: (0..64u32).map(|j| (j / 4).min(nz as u32 - 1)).collect(),
        th: (0..nt * n).map(|_| 0.01 * rng.sym()).collect(),
        tg: (0..nt).map(|_| rng.sym()).collect(),
        tm: vec![1.0; nt],
        te: vec![0.0; nt],
        tol: 1e-10,
        terminal_tol: 1e-8,
    };
    check.cz[..n].copy_from_slice(&l);
    let check = check.as_data();
    let cases = [(1, false), (10, false), (60, false), (1, true), (10, true)];
    // The bounds solver also with a work budget that stops its solves (budget-stopped paths).
    for ((max_iter, with_check), solver, work_budget) in cases.into_iter().flat_map(|c| {
        [
            (c, CommandSolver::Penalty, NO_WORK_BUDGET),
            (c, CommandSolver::Bounds, NO_WORK_BUDGET),
            (c, CommandSolver::Bounds, 4_000),
        ]
    }) {
        let opts = CommandOptions {
            max_iter,
            solver,
            work_budget,
            ..Default::default()
        };
        let mut gov = CommandGovernor::with_check(data, with_check.then_some(check), opts).unwrap();
        let before = allocations();
        let mut sink = 0.0;
        for x in &states {
            let d = gov.step(x, 0.0);
            assert!(d.r.is_finite());
            if x.len() == n && x.iter().all(|v| v.is_finite() && v.abs() < 1e100) {
                let u: f64 = l.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() + 2.5 * d.r;
                assert!(
                    u.abs() <= 6.0 * (1.0 + 1e-12),
                    "max_iter {max_iter} {solver:?}: u = {u}"
                );
            }
            sink += d.r;
        }
        assert_eq!(allocations() - before, 0, "max_iter {max_iter} {solver:?}");
        assert!(sink.is_finite());
    }
}
