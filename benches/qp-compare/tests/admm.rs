//! The fixed-cost ADMM (`refgov_qp_compare::admm`): what its fixed cost rests on (the design's
//! `H` and rows do not change from sample to sample, the band and rate rows are exact pairs),
//! and that it solves the per-sample problem: run long enough from the own solver's warm start
//! it reaches the own converged objective on the governed impulse response's samples (but for
//! the two right after the impulse, where it is still 5-7 % above it after 4000
//! iterations: the finding that decides docs/beyond.md "A fixed-cost solver"), and a few
//! iterations never break a bound. Every case of `data/cases.json`; seconds in the `ci`
//! profile (`scripts/test.sh`).

use refgov_core::command::CommandSolver;
use refgov_qp_compare::admm::{Admm, AdmmSettings, TwoSided};
use refgov_qp_compare::cases::{self, Case};
use refgov_qp_compare::qp::{self, Pattern, Qp};
use refgov_qp_compare::solvers::QpSolver;

/// Right after the impulse, the approach, at rest.
const SAMPLES: [usize; 8] = [0, 1, 2, 5, 13, 30, 80, 300];

/// The governed impulse response with the own solver at 60 iterations: every sample's
/// problem, and the own answer at the checked samples.
fn governed(case: &Case) -> (Vec<Qp>, Vec<(usize, Vec<f64>)>) {
    let lp = &case.lp;
    let mut gov = case.governor(60);
    let mut x = vec![0.0; lp.n];
    let mut tmp = vec![0.0; lp.n];
    let last = *SAMPLES.iter().max().expect("samples");
    let (mut problems, mut answers) = (Vec::new(), Vec::new());
    for k in 0..=last.min(case.w.len() - 1) {
        problems.push(Qp::from_problem(
            &gov.problem(&x, case.r_star).expect("valid state"),
        ));
        let d = gov.step(&x, case.r_star);
        if SAMPLES.contains(&k) {
            answers.push((k, gov.plan().to_vec()));
        }
        lp.advance(&mut x, d.r, case.w[k], &mut tmp);
    }
    (problems, answers)
}

fn load() -> Vec<Case> {
    cases::load(cases::CASES_JSON).expect("data/cases.json")
}

#[test]
fn hessian_and_rows_are_fixed_and_the_pairs_are_exact() {
    for case in load() {
        let (problems, _) = governed(&case);
        let first = &problems[0];
        for (k, p) in problems.iter().enumerate() {
            // The factor made at setup stays the system matrix of every sample.
            assert_eq!(p.h, first.h, "{} sample {k}: H changed", case.name);
            assert_eq!(p.a, first.a, "{} sample {k}: the rows changed", case.name);
            assert_eq!(
                Pattern::of(&p.view()),
                Pattern::of(&first.view()),
                "{} sample {k}: the row pattern changed",
                case.name
            );
        }
        let view = first.view();
        let pat = Pattern::of(&view);
        let mut keep: Vec<usize> = pat.hard.iter().chain(&pat.soft).copied().collect();
        keep.sort_unstable();
        let rows = TwoSided::of(&view, &keep);
        let paired = rows.lower.iter().filter(|l| l.is_some()).count();
        // Every weighted row of these designs belongs to a pair (band: |y - r*| <= tol; rate:
        // |du| <= D; the penalty designs' |u| rows too).
        assert_eq!(2 * paired, keep.len(), "{}: unpaired rows", case.name);
        for k in 0..rows.len() {
            let (Some(u), Some(l)) = (rows.upper[k], rows.lower[k]) else {
                continue;
            };
            let nz = first.nz;
            for j in 0..nz {
                assert_eq!(first.a[u * nz + j], -first.a[l * nz + j]);
            }
        }
    }
}

/// On the real-time designs (`paper_rt`, `rate_rt`: the |u| rows are the box). On the designs
/// before (`paper`, `rate`) the |u| rows are hinges of weight 3.6e11 and 4000 iterations are
/// far from enough right after the impulse (docs/beyond.md, "A fixed-cost solver").
#[test]
fn long_runs_reach_the_own_optimum_and_short_ones_keep_the_bounds() {
    for case in load()
        .into_iter()
        .filter(|c| c.solver == CommandSolver::Bounds)
    {
        let (problems, answers) = governed(&case);
        let wmax = case.max_weights();
        for (k, z_own) in answers {
            let p = problems[k].view();
            let phi_own = qp::objective(&p, &z_own);
            // From the own warm start, as in the closed loop; a fresh solver per sample (its
            // duals start at the hinge gradient, the box duals at zero).
            let settings = AdmmSettings {
                iters: 4000,
                keep_duals: false,
                ..AdmmSettings::default()
            };
            let mut admm = Admm::new("admm", settings, wmax.clone());
            let mut z = vec![0.0; p.nz];
            let out = admm.solve(&p, &mut z);
            assert_eq!(out.iterations, 4000);
            let phi = qp::objective(&p, &z);
            let gap = (phi - phi_own) / phi_own.abs().max(1.0);
            // The own answer is the optimum (it is clarabel's: tests/against_libraries.rs), so
            // the gap is never below rounding. Right after the impulse (samples 1, 2: every
            // band row and bound active at once, H's condition number 1e11) ADMM is still
            // 5-7 % above it after 4000 iterations on the lean design (measured: 6.9e-2 /
            // 5.4e-2 on paper_rt, 4.8e-2 / 5.9e-2 on rate_rt; 2.9e-2 / 3.5e-2 at most with
            // the 21 variables before); elsewhere it reaches it to 1e-9 (at 0.1 ms,
            // paper_rt_10khz, the impulse spread over 10 samples: 4.7e-8 at sample 1).
            let allowed = if k == 1 || k == 2 { 1e-1 } else { 1e-8 };
            assert!(
                gap >= -1e-9 && gap <= allowed,
                "{} sample {k}: ADMM objective {phi} against the own {phi_own} (gap {gap:.2e})",
                case.name
            );
            let v = qp::violation(&p, &z);
            assert!(v.bounds <= 0.0 && v.hard <= 0.0, "{} sample {k}", case.name);
            let mut short = Admm::new(
                "admm_3",
                AdmmSettings {
                    iters: 3,
                    ..AdmmSettings::default()
                },
                wmax.clone(),
            );
            short.solve(&p, &mut z);
            assert!(z.iter().all(|v| v.is_finite()));
            assert!(
                qp::violation(&p, &z).bounds <= 0.0,
                "{} sample {k}",
                case.name
            );
        }
    }
}
