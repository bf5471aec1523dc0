//! The own solver checked against a library: on problems of the governed impulse response
//! (the hardest samples right after the impulse, then the approach and the settled end), the
//! own solver's answer at the full budget must be the optimum clarabel finds at tight
//! tolerances (and DAQP's, when built), and the slack form must be the hinge problem itself.
//! Every case of `data/cases.json`: the design before (`paper`, `rate`: the penalty solver, all
//! rows hinges) and `RT_DESIGN` (`paper_rt`, `rate_rt`, `paper_rt_10khz`: the bounds solver,
//! whose |u| rows are simple bounds: constraint rows for clarabel, DAQP's simple bounds); the
//! own solver is the design's.
//!
//! `scripts/test.sh` runs the DAQP and slack-form tests (`--no-default-features --features
//! daqp`: seconds to build and run); the clarabel test needs the clarabel build (about 2 CPU
//! minutes), so it runs with the package's default features (`cargo test --release` there).

use refgov_qp_compare::cases::{self, Case};
use refgov_qp_compare::qp::{self, Qp, SlackForm};
use refgov_qp_compare::solvers::QpSolver;

/// The samples checked: right after the impulse (the hardest: every limit active), during the
/// approach, and at rest.
const SAMPLES: [usize; 10] = [0, 1, 2, 3, 5, 8, 13, 30, 80, 300];

/// Of the samples, how many clarabel's reference must certify (Solved) in every case.
#[cfg(feature = "clarabel")]
const MIN_CERTIFIED: usize = 7;

/// Of the samples, how many DAQP must solve in every case (it cycles on some right after the
/// impulse of the rate-limited cases).
#[cfg(feature = "daqp")]
const MIN_DAQP_OPTIMAL: usize = 7;

/// Runs the case's governed impulse response with the own solver at `max_iter` and returns
/// each checked sample's problem and the own answer.
fn own_samples(case: &Case, max_iter: u32) -> Vec<(usize, Qp, Vec<f64>)> {
    let lp = &case.lp;
    let mut gov = case.governor(max_iter);
    let mut x = vec![0.0; lp.n];
    let mut tmp = vec![0.0; lp.n];
    let last = *SAMPLES.iter().max().expect("samples");
    let mut out = Vec::new();
    for k in 0..=last.min(case.w.len() - 1) {
        let p = Qp::from_problem(&gov.problem(&x, case.r_star).expect("valid state"));
        let d = gov.step(&x, case.r_star);
        if SAMPLES.contains(&k) {
            out.push((k, p, gov.plan().to_vec()));
        }
        lp.advance(&mut x, d.r, case.w[k], &mut tmp);
    }
    out
}

fn load() -> Vec<Case> {
    cases::load(cases::CASES_JSON).expect("data/cases.json")
}

#[cfg(feature = "clarabel")]
#[test]
fn own_solver_matches_clarabel_at_the_hardest_samples() {
    use refgov_qp_compare::solvers::{clarabel_settings, Clarabel};
    for case in load() {
        let mut certified = 0;
        for (k, p, z_own) in own_samples(&case, 60) {
            let view = p.view();
            let mut z_ref = vec![0.0; p.nz];
            let mut lib = Clarabel::new("reference", clarabel_settings(Some(1e-10)));
            let o = lib.solve(&view, &mut z_ref);
            let (phi_own, phi_ref) = (qp::objective(&view, &z_own), qp::objective(&view, &z_ref));
            let tol = 1e-9 * phi_ref.abs().max(1.0);
            // The own answer is no worse than the library's (at the library's tolerance), and
            // when the library certifies its answer, no better either: the same minimum. (The
            // objective reaches 1e10 right after the impulse; 1e-9 of it is far below what a
            // plan's difference in settling would cost.)
            assert!(
                phi_own <= phi_ref + tol,
                "{} sample {k}: own objective {phi_own} above clarabel's {phi_ref}",
                case.name
            );
            if o.solved {
                assert!(
                    phi_ref <= phi_own + tol,
                    "{} sample {k}: clarabel's objective {phi_ref} below the own {phi_own}",
                    case.name
                );
                certified += 1;
            }
            // The applied force (the plan's first entry) is the same to within the
            // objective's flatness: 1e-6 N.
            assert!(
                (z_own[0] - z_ref[0]).abs() <= 1e-6,
                "{} sample {k}: applied u_0 {} vs clarabel {}",
                case.name,
                z_own[0],
                z_ref[0]
            );
            let v = qp::violation(&view, &z_own);
            assert!(
                v.hard <= 1e-9 && v.bounds <= 1e-9,
                "{} sample {k}: own answer violates a hard row by {} or a bound by {}",
                case.name,
                v.hard,
                v.bounds
            );
        }
        println!("{}: clarabel certified {certified} references", case.name);
        // Most references must be certified (Solved), or the check above says little.
        assert!(
            certified >= MIN_CERTIFIED,
            "{}: clarabel certified only {certified} of {} references",
            case.name,
            SAMPLES.len()
        );
    }
}

#[cfg(feature = "daqp")]
#[test]
fn daqp_soft_rows_are_the_hinge_rows() {
    // DAQP's soft constraints (penalty s^2 / (2 rho), rho = 1/w) are the hinge rows: where
    // DAQP reports an optimum, it is the own solver's. (DAQP cycles on two samples right after
    // the impulse of the rate-limit case, docs/beyond.md; those report a failure flag.)
    use refgov_core::command::CommandSolver;
    use refgov_qp_compare::solvers::Daqp;
    let cases = load();
    // The bounds solver's cases are there (RT_DESIGN), and their |u| rows are bounds.
    assert!(
        cases.iter().any(|c| c.solver == CommandSolver::Bounds),
        "no case with the bounds solver in data/cases.json"
    );
    for case in cases {
        let mut optimal = 0;
        for (k, p, z_own) in own_samples(&case, 60) {
            let view = p.view();
            let bounded = p.lo.iter().chain(&p.hi).any(|b| b.is_finite());
            assert_eq!(
                bounded,
                case.solver == CommandSolver::Bounds,
                "{} sample {k}: simple bounds exactly with the bounds solver",
                case.name
            );
            let mut z = vec![0.0; p.nz];
            let mut lib = Daqp::new("daqp");
            if !lib.solve(&view, &mut z).solved {
                continue;
            }
            optimal += 1;
            let (phi, phi_own) = (qp::objective(&view, &z), qp::objective(&view, &z_own));
            assert!(
                (phi - phi_own).abs() <= 1e-9 * phi_own.abs().max(1.0),
                "{} sample {k}: DAQP objective {phi} vs own {phi_own}",
                case.name
            );
            // Both keep the bounds: the own solver exactly (projected), DAQP within its primal
            // tolerance (DAQP_DEFAULT_PRIM_TOL, 1e-6; 3e-8 measured).
            let (v, v_own) = (qp::violation(&view, &z), qp::violation(&view, &z_own));
            assert!(
                v.bounds <= 1e-6 && v_own.bounds == 0.0,
                "{} sample {k}: a bound violated by {} (DAQP) or {} (own)",
                case.name,
                v.bounds,
                v_own.bounds
            );
        }
        println!("{}: DAQP optimal at {optimal} samples", case.name);
        assert!(
            optimal >= MIN_DAQP_OPTIMAL,
            "{}: DAQP solved only {optimal} of the {} samples",
            case.name,
            SAMPLES.len()
        );
    }
}

#[test]
fn slack_form_is_the_hinge_problem() {
    // At any z, the slack form's objective with the smallest feasible slacks is the hinge
    // objective, and its constraints hold exactly when the hard rows and bounds do.
    for case in load() {
        for (k, p, z_own) in own_samples(&case, 3) {
            let view = p.view();
            let form = SlackForm::new(&view);
            let mut v = z_own.clone();
            v.resize(form.nv, 0.0);
            form.slacks(&view, &z_own, &mut v[p.nz..]);
            let mut quad = 0.0;
            for j in 0..form.nv {
                for t in form.p.colptr[j]..form.p.colptr[j + 1] {
                    let i = form.p.rowval[t];
                    let pij = form.p.nzval[t];
                    quad += if i == j {
                        0.5 * pij * v[i] * v[j]
                    } else {
                        pij * v[i] * v[j]
                    };
                }
            }
            let lin: f64 = form.q.iter().zip(&v).map(|(a, b)| a * b).sum();
            let phi = qp::objective(&view, &z_own);
            assert!(
                (quad + lin - phi).abs() <= 1e-9 * phi.abs().max(1.0),
                "{} sample {k}: slack form {} vs hinge {phi}",
                case.name,
                quad + lin
            );
            let mut gv = vec![0.0; form.g.m];
            for (j, vj) in v.iter().enumerate() {
                for t in form.g.colptr[j]..form.g.colptr[j + 1] {
                    gv[form.g.rowval[t]] += form.g.nzval[t] * vj;
                }
            }
            let worst = gv
                .iter()
                .zip(&form.h)
                .fold(f64::NEG_INFINITY, |m, (a, b)| m.max(a - b));
            let viol = qp::violation(&view, &z_own);
            let scale = form.h.iter().fold(1.0f64, |m, b| m.max(b.abs()));
            assert!(
                worst <= viol.hard.max(viol.bounds) + 1e-12 * scale,
                "{} sample {k}: slack-form row violated by {worst}",
                case.name
            );
        }
    }
}
