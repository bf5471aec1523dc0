//! The command governor's step never touches the heap (counting global allocator), on a
//! problem of the default design's size, through converged, budget-limited and invalid steps.
use alloc_count::{allocations, Counting};
use refgov_core::command::{
    CheckData, CommandData, CommandGovernor, CommandOptions, CommandSolver,
};

#[global_allocator]
static GLOBAL: Counting = Counting;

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

#[test]
fn command_step_never_allocates() {
    let (n, nz, rows) = (4, 20, 232);
    let mut rng = Rng(7);
    // H = G'G + I (positive definite), dense rows, deadline rows on half of them.
    let g: Vec<f64> = (0..nz * nz).map(|_| rng.sym()).collect();
    let mut h = vec![0.0; nz * nz];
    for i in 0..nz {
        for j in 0..nz {
            h[i * nz + j] = (0..nz).map(|k| g[k * nz + i] * g[k * nz + j]).sum::<f64>()
                + if i == j { 1.0 } else { 0.0 };
        }
    }
    let fx: Vec<f64> = (0..nz * n).map(|_| 10.0 * rng.sym()).collect();
    let fr: Vec<f64> = (0..nz).map(|_| rng.sym()).collect();
    let a: Vec<f64> = (0..rows * nz).map(|_| rng.sym()).collect();
    let b0: Vec<f64> = (0..rows).map(|_| 1.0 + rng.sym().abs()).collect();
    let bx: Vec<f64> = (0..rows * n).map(|_| rng.sym()).collect();
    let br = vec![0.0; rows];
    let mu = vec![1e3; rows];
    let step_of: Vec<i64> = (0..rows)
        .map(|i| if i % 2 == 0 { (i / 2) as i64 } else { -1 })
        .collect();
    let mu_late = vec![1e6; rows];
    let l = vec![1.0, -2.0, 0.5, 3.0];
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
        d: 2.5,
        u_lim: 6.0,
    };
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
    let bm: Vec<f64> = (0..n).map(|_| 0.1 * rng.sym()).collect();
    let mut cz: Vec<f64> = (0..p * n).map(|_| 0.01 * rng.sym()).collect();
    cz[..n].copy_from_slice(&l);
    let dz = vec![2.5, 0.0, 0.1];
    let ez = vec![0.0, -1.0, 0.0];
    let lo = vec![-6.0, -1.0, -2.0];
    let hi = vec![6.0, 1.0, 2.0];
    let block_of: Vec<u32> = (0..64u32).map(|j| (j / 4).min(nz as u32 - 1)).collect();
    let th: Vec<f64> = (0..nt * n).map(|_| 0.01 * rng.sym()).collect();
    let tg: Vec<f64> = (0..nt).map(|_| rng.sym()).collect();
    let tm = vec![1.0; nt];
    let te = vec![0.0; nt];
    let check = CheckData {
        a: &am,
        b: &bm,
        cz: &cz,
        dz: &dz,
        ez: &ez,
        lo: &lo,
        hi: &hi,
        block_of: &block_of,
        th: &th,
        tg: &tg,
        tm: &tm,
        te: &te,
        tol: 1e-10,
        terminal_tol: 1e-8,
    };
    let cases = [(1, false), (10, false), (60, false), (1, true), (10, true)];
    for ((max_iter, with_check), solver) in cases
        .into_iter()
        .flat_map(|c| [(c, CommandSolver::Penalty), (c, CommandSolver::Bounds)])
    {
        let opts = CommandOptions {
            max_iter,
            solver,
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
