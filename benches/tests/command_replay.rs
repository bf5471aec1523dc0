//! The command cases of the latency benchmark replay `benches/data/command.json`: the Rust
//! governor built from the exported design (`CommandBench::governor`, as
//! `refgov.command.core_governor` builds it) must reproduce the exported run on its own states,
//! in order, cycle after cycle (reset at each cycle start). If the core's solver or the export
//! changes, this fails until `python benches/python/export_bench_data.py --what command` is rerun, so
//! the benchmark never times states that the governor would not have produced.

use refgov_benches::CommandBench;

fn bench() -> CommandBench {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/command.json");
    let text = std::fs::read_to_string(path).expect("benches/data/command.json");
    CommandBench::parse(&text).expect("valid export")
}

#[test]
fn export_has_both_budgets_and_consistent_sizes() {
    let b = bench();
    // The default design (RT_DESIGN; the rigid body's lean size, refgov.command.design_size):
    // 13 variables over 80 ms, its runs with the bounds solver.
    assert_eq!((b.n, b.nz), (4, 13));
    assert_eq!(b.solver, refgov_core::command::CommandSolver::Bounds);
    assert_eq!(b.data.h.len(), b.nz * b.nz);
    assert_eq!(b.data.a.len(), b.rows * b.nz);
    assert_eq!(b.data.bx.len(), b.rows * b.n);
    let budgets: Vec<(&str, u32)> = b
        .runs
        .iter()
        .map(|r| (r.name.as_str(), r.max_iter))
        .collect();
    // `refgov.command.RT_MAX_ITER` (5 since issue 11's seventh pass) and the default 60.
    assert_eq!(budgets, vec![("rt", 5), ("full", 60)]);
    // The real-time run carries the real-time setting's work budget
    // (`refgov.command.rt_work_budget`), the full run none.
    let work: Vec<bool> = b
        .runs
        .iter()
        .map(|r| r.work_budget != refgov_core::command::NO_WORK_BUDGET)
        .collect();
    assert_eq!(work, vec![true, false]);
    for run in &b.runs {
        let len = run.r.len();
        assert_eq!(run.states.len(), len * b.n);
        assert_eq!(run.iterations.len(), len);
        // The impulse response starts at rest.
        assert!(run.states[..b.n].iter().all(|&v| v == 0.0));
    }
}

#[test]
fn rust_governor_reproduces_the_exported_runs_cyclically() {
    let b = bench();
    let n = b.n;
    for run in &b.runs {
        let mut gov = b.governor_with(run.max_iter, run.work_budget);
        let len = run.r.len();
        for cycle in 0..2 {
            gov.reset(0.0).unwrap();
            for k in 0..len {
                let d = gov.step(&run.states[k * n..(k + 1) * n], 0.0);
                assert!(
                    (d.r - run.r[k]).abs() <= 1e-9,
                    "{} cycle {cycle} sample {k}: r {} vs exported {}",
                    run.name,
                    d.r,
                    run.r[k]
                );
                assert_eq!(d.iterations, run.iterations[k], "{} sample {k}", run.name);
                assert!(d.u.abs() <= b.data.u_lim * (1.0 + 1e-9));
            }
        }
    }
}

#[test]
fn floor_is_the_affine_per_sample_data() {
    let b = bench();
    let x = [1e-4, -2e-3, 3e-5, 0.5];
    let r_star = 1e-3;
    let mut out = vec![0.0; b.nz + b.rows];
    b.floor(&x, r_star, &mut out);
    let dot = |row: &[f64]| row.iter().zip(&x).map(|(p, q)| p * q).sum::<f64>();
    let (f, rhs) = out.split_at(b.nz);
    let m = &b.data;
    for (i, &fi) in f.iter().enumerate() {
        let want = dot(&m.fx[i * b.n..(i + 1) * b.n]) + m.fr[i] * r_star;
        assert!((fi - want).abs() <= 1e-12 * want.abs().max(1.0));
    }
    for (i, &bi) in rhs.iter().enumerate() {
        let want = m.b0[i] - dot(&m.bx[i * b.n..(i + 1) * b.n]) + m.br[i] * r_star;
        assert!((bi - want).abs() <= 1e-12 * want.abs().max(1.0));
    }
}
