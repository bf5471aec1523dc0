//! The command governor's step never touches the heap (counting global allocator), on a
//! problem of the default design's size, through converged, budget-limited and invalid steps.
use alloc_count::{allocations, Counting};
use refgov_core::command::{CommandData, CommandGovernor, CommandOptions};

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
    for max_iter in [1, 10, 60] {
        let opts = CommandOptions {
            max_iter,
            ..Default::default()
        };
        let mut gov = CommandGovernor::new(data, opts).unwrap();
        let before = allocations();
        let mut sink = 0.0;
        for x in &states {
            let d = gov.step(x, 0.0);
            assert!(d.r.is_finite());
            if x.len() == n && x.iter().all(|v| v.is_finite() && v.abs() < 1e100) {
                let u: f64 = l.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() + 2.5 * d.r;
                assert!(
                    u.abs() <= 6.0 * (1.0 + 1e-12),
                    "max_iter {max_iter}: u = {u}"
                );
            }
            sink += d.r;
        }
        assert_eq!(allocations() - before, 0, "max_iter {max_iter}");
        assert!(sink.is_finite());
    }
}
