//! The command governor's solver against clarabel, OSQP and DAQP, in one run (issue 11).
//!
//! ```text
//! cargo bench --manifest-path benches/qp-compare/Cargo.toml --bench qp_compare -- \
//!     [--json FILE [--merge]] [--cycles N] [--own-cycles N] [--daqp-cycles N]
//!     [--cases paper,rate_rt] [--agree-stride S] [--quick]
//!     [--solvers own_rt,daqp,admm_25,...] [--admm-iters 10,15,25,50,100,0]
//!     [--admm-rho curv:C:CB:PASSES | weight:C:CB | geo:C:CB] [--admm-alpha A] [--admm-cycles N]
//!     [--admm-keep-duals] [--callgrind STEPS] [--cases-file FILE]
//! ```
//!
//! `--cases-file FILE` (relative: from the repository root) reads the cases from FILE instead of
//! `data/cases.json` (e.g. `data/cases_bar.json`, the issue's other bar cases: `python
//! benches/python/export_qp_compare.py --bar`).
//!
//! `--callgrind STEPS`: no timing and no report; each selected solver (`--solvers`, `--cases`)
//! runs its closed loop once for STEPS samples, each sample inside `callgrind_one_step`
//! (`problem`, the solve, `step_with_plan`; the own solver `step`), for per-step instruction
//! counts:
//!
//! ```text
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/cg/cg.%p \
//!     --toggle-collect='*callgrind_one_step*' --dump-after='*callgrind_one_step*' \
//!     $BIN --callgrind 600 --cases paper_rt --solvers admm_25 --admm-iters 25
//! ```
//!
//! `admm_K`: the fixed-cost ADMM of `refgov_qp_compare::admm` at K iterations per sample
//! (`--admm-iters`, 0 for `admm`: until its residuals are below 1e-6, at most 20,000);
//! `--solvers` keeps only the listed keys (`own_rt`, `own_full`, `clarabel`, `osqp`,
//! `osqp_1e-6`, `daqp`, `admm_K`, `admm`).
//!
//! (a relative `--json FILE` is taken from the repository root)
//!
//! (defaults: 5 cycles for clarabel and OSQP, 200 for the own solver and DAQP: the two whose
//! worst samples are compared, so equally filtered; about 15 minutes per two cases on 2 busy
//! cores, most of it clarabel and its reference). Data: `python
//! benches/python/export_qp_compare.py` writes `data/cases.json` from the Python design on the
//! current tree: `paper`, `rate` (the design before `RT_DESIGN`, penalty solver) and
//! `paper_rt`, `rate_rt`, `paper_rt_10khz` (`RT_DESIGN`, the bounds solver: the |u| rows are
//! simple bounds, which clarabel and OSQP take as constraint rows and DAQP as its simple
//! bounds; the last at 0.1 ms). The own solver runs the design's solver.
//!
//! `--merge` keeps the cases of an existing `--json FILE` that this run does not run, and keeps
//! the entries this run replaces in its `previous` list (each case entry carries the commit it
//! ran on), so a rerun of some cases keeps the earlier run beside it.
//!
//! For each case of `data/cases.json` (the governor `refgov reproduce` runs, its loop and the
//! 100 N impulse) every solver is the governor's solver in its own closed loop: each sample
//! `CommandGovernor::problem` forms the problem, the solver solves it, and
//! `CommandGovernor::step_with_plan` certifies and chooses the applied plan exactly as `step`
//! does (the own solver runs `step` itself, which is the same by the core's invariant). The
//! loop is replayed `--cycles` times (own solver: `--own-cycles`), each cycle from a fresh
//! governor state and a freshly set-up library (set up untimed on the cycle's first problem, as
//! a real controller would before it starts), so every cycle sees the same problems.
//!
//! Per sample the run keeps the smallest time over the cycles (the sample's cost without the
//! machine's noise), then reports the median and the largest of those over the trajectory
//! (`step_*`: the whole governor step, problem and certification included; `solve_*`: the
//! library call alone), and the largest raw time of any cycle (`step_raw_max_ns`). Iterations,
//! the applied trajectory, settling (sample resolution, `refgov_rt::report::settling`) and
//! the guarantee counts come from the first cycle.
//!
//! Agreement: every problem a run saw is solved again by clarabel at 1e-10 tolerances (the
//! reference); the run's answer is compared by objective (`(phi - phi_ref) / max(1, |phi_ref|)`,
//! the hinge objective of the problem itself), by the applied force `max |z_0 - z_ref,0|` [N]
//! and by `max |z - z_ref|` over the whole plan, on every sample. (The objective is nearly flat
//! along some plan directions, so plans that differ by 0.1-1 in late entries can have the same
//! objective to 1e-12; the objective and the applied force are what matter.) With
//! `--agree-stride S` only samples 0-99 and every S-th after are compared (the reference is
//! most of the run's time; the settled tail is easy for every solver).
//!
//! The machine's floor in the same run: the cost of an empty timed region (`timer_ns`) and of
//! forming the problem alone (`problem_ns`, the work any solver starts from).

use std::hint::black_box;
use std::time::Instant;

use refgov_core::command::{CommandGovernor, CommandGuarantee, CommandSolver};
use refgov_qp_compare::admm::{Admm, AdmmSettings, RhoRule};
use refgov_qp_compare::cases::{self, Case};
use refgov_qp_compare::qp::{self, Qp};
use refgov_qp_compare::solvers::{clarabel_settings, Clarabel, QpSolver};
use serde_json::{json, Value};

struct Args {
    json: Option<String>,
    cycles: usize,
    own_cycles: usize,
    daqp_cycles: Option<usize>,
    cases: Option<Vec<String>>,
    agree_stride: usize,
    merge: bool,
    solvers: Option<Vec<String>>,
    admm_iters: Vec<u32>,
    admm: AdmmSettings,
    admm_cycles: Option<usize>,
    callgrind: Option<usize>,
    dump: Option<String>,
    cases_file: Option<String>,
}

/// `curv:C:CB:PASSES`, `weight:C:CB` or `geo:C:CB`.
fn parse_rho(s: &str) -> RhoRule {
    let parts: Vec<&str> = s.split(':').collect();
    let f = |i: usize, d: f64| -> f64 {
        parts
            .get(i)
            .map(|v| {
                v.parse()
                    .unwrap_or_else(|_| panic!("--admm-rho: bad number {v}"))
            })
            .unwrap_or(d)
    };
    match parts[0] {
        "curv" => RhoRule::Curvature {
            c: f(1, 1.0),
            cb: f(2, 1.0),
            passes: f(3, 2.0) as u32,
        },
        "weight" => RhoRule::Weight {
            c: f(1, 1e-3),
            cb: f(2, 1.0),
        },
        "geo" => RhoRule::Geometric {
            c: f(1, 1.0),
            cb: f(2, 1.0),
        },
        other => panic!("--admm-rho: unknown rule {other}"),
    }
}

fn parse_args() -> Args {
    let mut a = Args {
        json: None,
        cycles: 5,
        own_cycles: 200,
        daqp_cycles: None,
        cases: None,
        agree_stride: 1,
        merge: false,
        solvers: None,
        admm_iters: vec![10, 15, 25, 50, 100, 1000],
        admm: AdmmSettings::default(),
        admm_cycles: None,
        callgrind: None,
        dump: None,
        cases_file: None,
    };
    let mut it = std::env::args().skip(1);
    let num = |v: Option<String>, flag: &str| -> usize {
        v.and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{flag} needs a positive integer"))
    };
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--json" => a.json = Some(it.next().expect("--json needs a file")),
            "--cycles" => a.cycles = num(it.next(), "--cycles").max(1),
            "--own-cycles" => a.own_cycles = num(it.next(), "--own-cycles").max(1),
            "--daqp-cycles" => a.daqp_cycles = Some(num(it.next(), "--daqp-cycles").max(1)),
            "--cases" => {
                a.cases = Some(
                    it.next()
                        .expect("--cases needs names")
                        .split(',')
                        .map(String::from)
                        .collect(),
                )
            }
            "--agree-stride" => a.agree_stride = num(it.next(), "--agree-stride").max(1),
            "--merge" => a.merge = true,
            "--solvers" => {
                a.solvers = Some(
                    it.next()
                        .expect("--solvers needs keys")
                        .split(',')
                        .map(String::from)
                        .collect(),
                )
            }
            "--admm-iters" => {
                a.admm_iters = it
                    .next()
                    .expect("--admm-iters needs counts")
                    .split(',')
                    .map(|v| v.parse().expect("--admm-iters: integers"))
                    .collect()
            }
            "--admm-rho" => a.admm.rho = parse_rho(&it.next().expect("--admm-rho needs a rule")),
            "--admm-alpha" => {
                a.admm.alpha = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--admm-alpha needs a number")
            }
            "--admm-cycles" => a.admm_cycles = Some(num(it.next(), "--admm-cycles").max(1)),
            "--admm-keep-duals" => a.admm.keep_duals = true,
            "--cases-file" => a.cases_file = Some(it.next().expect("--cases-file needs a file")),
            "--dump-problems" => a.dump = Some(it.next().expect("--dump-problems needs a file")),
            "--callgrind" => a.callgrind = Some(num(it.next(), "--callgrind")),
            "--quick" => {
                a.cycles = 2;
                a.own_cycles = 5;
            }
            // cargo bench passes --bench.
            _ => {}
        }
    }
    a
}

/// A solver configuration of the comparison.
#[derive(Clone, Copy)]
enum Config {
    /// The own solver with this many Newton iterations (`step`).
    Own(u32),
    /// clarabel at its defaults.
    Clarabel,
    /// OSQP at its defaults (1e-3) or at 1e-6 with polishing.
    #[cfg(feature = "osqp")]
    Osqp(bool),
    /// DAQP at its defaults.
    #[cfg(feature = "daqp")]
    Daqp,
    /// The fixed-cost ADMM (`iters` fixed, or until converged with `tol`).
    Admm(AdmmSettings),
}

impl Config {
    fn name(self, case: &Case) -> String {
        match self {
            Config::Own(it) => {
                let key = if it == case.rt_max_iter {
                    "own_rt"
                } else {
                    "own"
                };
                match case.solver {
                    CommandSolver::Penalty => format!("{key} ({it} iterations)"),
                    CommandSolver::Bounds => format!("{key} ({it} iterations, bounds)"),
                }
            }
            Config::Clarabel => "clarabel".into(),
            #[cfg(feature = "osqp")]
            Config::Osqp(false) => "osqp".into(),
            #[cfg(feature = "osqp")]
            Config::Osqp(true) => "osqp_1e-6".into(),
            #[cfg(feature = "daqp")]
            Config::Daqp => "daqp".into(),
            Config::Admm(s) if s.tol.is_some() => "admm".into(),
            Config::Admm(s) => format!("admm_{}", s.iters),
        }
    }

    fn key(self, case: &Case) -> String {
        match self {
            Config::Own(it) if it == case.rt_max_iter => "own_rt".into(),
            Config::Own(_) => "own_full".into(),
            _ => self.name(case),
        }
    }

    fn solver(self, case: &Case) -> Option<Box<dyn QpSolver>> {
        match self {
            Config::Own(_) => None,
            Config::Clarabel => Some(Box::new(Clarabel::new(
                &self.name(case),
                clarabel_settings(None),
            ))),
            #[cfg(feature = "osqp")]
            Config::Osqp(tight) => Some(Box::new(refgov_qp_compare::solvers::Osqp::new(
                &self.name(case),
                refgov_qp_compare::solvers::osqp_settings(tight.then_some(1e-6)),
            ))),
            #[cfg(feature = "daqp")]
            Config::Daqp => Some(Box::new(refgov_qp_compare::solvers::Daqp::new(
                &self.name(case),
            ))),
            Config::Admm(s) => Some(Box::new(Admm::new(&self.name(case), s, case.max_weights()))),
        }
    }
}

/// One closed-loop run's record.
struct Run {
    /// Per sample, the smallest step time over the cycles [ns].
    step_ns: Vec<u64>,
    /// Per sample, the smallest library-call time over the cycles [ns] (own: empty).
    solve_ns: Vec<u64>,
    /// Per sample, the smallest `problem` + `step_with_plan` time [ns] (own: empty).
    overhead_ns: Vec<u64>,
    step_raw_max_ns: u64,
    iterations: Vec<u32>,
    unsolved: usize,
    r: Vec<f64>,
    u: Vec<f64>,
    y: Vec<f64>,
    guarantee: [usize; 3],
    shifted: usize,
    problems: Vec<Qp>,
    answers: Vec<Vec<f64>>,
    rebuilds: u32,
}

fn elapsed(t: Instant) -> u64 {
    t.elapsed().as_nanos() as u64
}

/// Runs the case's closed loop `cycles` times with `config` as the governor's solver.
fn closed_loop(case: &Case, config: Config, max_iter: u32, cycles: usize) -> Run {
    let lp = &case.lp;
    let (n, steps) = (lp.n, case.w.len());
    let mut gov: CommandGovernor = case.governor(max_iter);
    let mut run = Run {
        step_ns: vec![u64::MAX; steps],
        solve_ns: Vec::new(),
        overhead_ns: Vec::new(),
        step_raw_max_ns: 0,
        iterations: vec![0; steps],
        unsolved: 0,
        r: vec![0.0; steps],
        u: vec![0.0; steps],
        y: vec![0.0; steps],
        guarantee: [0; 3],
        shifted: 0,
        problems: Vec::with_capacity(steps),
        answers: Vec::with_capacity(steps),
        rebuilds: 0,
    };
    let own = matches!(config, Config::Own(_));
    if !own {
        run.solve_ns = vec![u64::MAX; steps];
        run.overhead_ns = vec![u64::MAX; steps];
    }
    let mut x = vec![0.0; n];
    let mut tmp = vec![0.0; n];
    let mut z = vec![0.0; gov.nz()];
    for cycle in 0..cycles {
        let first = cycle == 0;
        gov.reset(0.0).expect("r0 = 0 is valid");
        x.iter_mut().for_each(|v| *v = 0.0);
        let mut solver = config.solver(case);
        if let Some(s) = solver.as_mut() {
            // Set up (untimed) on the first problem, as a controller would before it starts.
            let p = gov.problem(&x, case.r_star).expect("valid state");
            s.prepare(&p);
        }
        for k in 0..steps {
            let decision;
            if let Some(s) = solver.as_mut() {
                let t0 = Instant::now();
                let p = gov.problem(&x, case.r_star).expect("valid state");
                let t_problem = elapsed(t0);
                if first {
                    run.problems.push(Qp::from_problem(&p));
                }
                let t1 = Instant::now();
                let out = s.solve(&p, &mut z);
                let t_solve = elapsed(t1);
                let t2 = Instant::now();
                decision = gov.step_with_plan(&x, case.r_star, &z, out.iterations);
                let t_plan = elapsed(t2);
                let total = t_problem + t_solve + t_plan;
                run.step_ns[k] = run.step_ns[k].min(total);
                run.solve_ns[k] = run.solve_ns[k].min(t_solve);
                run.overhead_ns[k] = run.overhead_ns[k].min(t_problem + t_plan);
                run.step_raw_max_ns = run.step_raw_max_ns.max(total);
                if first {
                    run.unsolved += usize::from(!out.solved);
                    run.answers.push(z.clone());
                }
            } else {
                if first {
                    let p = gov.problem(&x, case.r_star).expect("valid state");
                    run.problems.push(Qp::from_problem(&p));
                }
                let t0 = Instant::now();
                decision = black_box(gov.step(black_box(&x), case.r_star));
                let t = elapsed(t0);
                run.step_ns[k] = run.step_ns[k].min(t);
                run.step_raw_max_ns = run.step_raw_max_ns.max(t);
                if first {
                    run.answers.push(gov.plan().to_vec());
                }
            }
            if first {
                run.iterations[k] = decision.iterations;
                run.r[k] = decision.r;
                run.u[k] = lp.u(&x, decision.r);
                run.y[k] = lp.y(&x);
                run.guarantee[decision.guarantee as usize] += 1;
                run.shifted += usize::from(decision.shifted);
            }
            lp.advance(&mut x, decision.r, case.w[k], &mut tmp);
        }
        if let Some(s) = solver.as_ref() {
            run.rebuilds = run.rebuilds.max(s.rebuilds());
        }
    }
    run
}

/// One governor step with `solver` (None: the own solver's `step`), out of line so that
/// callgrind can count it alone (`--toggle-collect='*callgrind_one_step*'`).
#[inline(never)]
fn callgrind_one_step(
    gov: &mut CommandGovernor,
    solver: Option<&mut Box<dyn QpSolver>>,
    x: &[f64],
    r_star: f64,
    z: &mut [f64],
) -> f64 {
    match solver {
        Some(s) => {
            let out = match gov.problem(x, r_star) {
                Ok(p) => s.solve(&p, z),
                Err(_) => return f64::NAN,
            };
            gov.step_with_plan(x, r_star, z, out.iterations).r
        }
        None => gov.step(x, r_star).r,
    }
}

/// `--callgrind STEPS`: the closed loop once, each step through [`callgrind_one_step`].
fn callgrind_loop(case: &Case, config: Config, max_iter: u32, steps: usize) {
    let lp = &case.lp;
    let mut gov = case.governor(max_iter);
    let mut x = vec![0.0; lp.n];
    let mut tmp = vec![0.0; lp.n];
    let mut z = vec![0.0; gov.nz()];
    let mut solver = config.solver(case);
    if let Some(s) = solver.as_mut() {
        let p = gov.problem(&x, case.r_star).expect("valid state");
        s.prepare(&p);
    }
    for k in 0..steps.min(case.w.len()) {
        let r = black_box(callgrind_one_step(
            &mut gov,
            solver.as_mut(),
            black_box(&x),
            case.r_star,
            &mut z,
        ));
        lp.advance(&mut x, r, case.w[k], &mut tmp);
    }
}

fn median_u64(v: &[u64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m] as f64
    } else {
        0.5 * (s[m - 1] + s[m]) as f64
    }
}

fn argmax(v: &[u64]) -> usize {
    v.iter()
        .enumerate()
        .max_by_key(|(_, t)| **t)
        .map_or(0, |(i, _)| i)
}

/// The samples compared with the reference.
fn compared(k: usize, stride: usize) -> bool {
    k < 100 || k % stride == 0
}

/// Objective gaps and answer distances of `run` against the reference (`reference[k]` for
/// the compared samples, None for the others).
fn agreement(run: &Run, reference: &[Reference]) -> Value {
    let mut gaps = Vec::with_capacity(run.problems.len());
    let mut dz_max: f64 = 0.0;
    let mut dz_u_max: f64 = 0.0;
    let mut hard_viol: f64 = 0.0;
    let mut du0_max: f64 = 0.0;
    let mut samples = 0;
    for ((p, z), r) in run.problems.iter().zip(&run.answers).zip(reference) {
        let Some((z_ref, phi_ref)) = r else { continue };
        samples += 1;
        let view = p.view();
        let phi = qp::objective(&view, z);
        gaps.push((phi - phi_ref) / phi_ref.abs().max(1.0));
        let nz = p.nz;
        du0_max = du0_max.max((z[0] - z_ref[0]).abs());
        for j in 0..nz {
            let d = (z[j] - z_ref[j]).abs();
            dz_max = dz_max.max(d);
            if j + 1 < nz {
                dz_u_max = dz_u_max.max(d);
            }
        }
        let v = qp::violation(&view, z);
        hard_viol = hard_viol.max(v.hard).max(v.bounds);
    }
    let mut sorted = gaps.clone();
    sorted.sort_by(f64::total_cmp);
    let med = sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN);
    let max = sorted.last().copied().unwrap_or(f64::NAN);
    json!({
        "samples": samples,
        "objective_gap_median": med,
        "objective_gap_max": max,
        "max_abs_dz": dz_max,
        "max_abs_dz_force_n": dz_u_max,
        "max_abs_du0_n": du0_max,
        "max_hard_violation": hard_viol,
    })
}

/// One problem's tight reference: its answer and objective (None: not compared).
type Reference = Option<(Vec<f64>, f64)>;

/// The tight reference for each compared problem of `run`.
fn reference(problems: &[Qp], stride: usize) -> (Vec<Reference>, usize) {
    let mut unsolved = 0;
    let out = problems
        .iter()
        .enumerate()
        .map(|(k, p)| {
            if !compared(k, stride) {
                return None;
            }
            // A fresh solver per problem: the reference must not depend on the order.
            let mut s = Clarabel::new("reference", clarabel_settings(Some(1e-10)));
            let view = p.view();
            let mut z = vec![0.0; p.nz];
            let o = s.solve(&view, &mut z);
            unsolved += usize::from(!o.solved);
            let phi = qp::objective(&view, &z);
            Some((z, phi))
        })
        .collect();
    (out, unsolved)
}

fn timer_floor() -> u64 {
    let mut best = u64::MAX;
    for _ in 0..10_000 {
        let t = Instant::now();
        best = best.min(elapsed(black_box(t)));
    }
    best
}

/// A relative `--json` path is taken from the repository root (cargo runs benchmarks in the
/// package's directory).
fn repo_path(path: &str) -> std::path::PathBuf {
    let p = std::path::Path::new(path);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(p)
    }
}

/// `git` in the package's directory (None when git or the repository is missing).
fn git(args: &[&str]) -> Option<String> {
    let out = std::process::Command::new("git")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// What the run ran on: the commit, whether the core or the benchmark had uncommitted
/// changes, the start time (UTC) and the load average.
fn provenance() -> Value {
    let dirty = git(&[
        "status",
        "--porcelain",
        "--",
        "../../crates/refgov-core",
        ".",
    ])
    .map(|s| !s.is_empty());
    let date = std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%dT%H:%M:%SZ"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
    json!({
        "commit": git(&["rev-parse", "HEAD"]),
        "dirty": dirty,
        "started_utc": date,
        "loadavg": load,
    })
}

/// The size of the case's problem (the first sample's: the pattern is fixed by the design).
fn problem_size(case: &Case) -> Value {
    let mut gov = case.governor(60);
    let x = vec![0.0; case.lp.n];
    let p = gov.problem(&x, case.r_star).expect("valid state");
    let pat = qp::Pattern::of(&p);
    json!({
        "nz": p.nz,
        "rows": p.rows,
        "soft_rows": pat.soft.len(),
        "hard_rows": pat.hard.len(),
        "lower_bounds": pat.lo.len(),
        "upper_bounds": pat.hi.len(),
    })
}

/// The report to write: this run's, or with `merge` the existing file's with this run's cases
/// in place of theirs (the replaced entries kept in `previous`).
fn merged(path: &str, mut report: Value) -> Value {
    let Some(old) = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
    else {
        return report;
    };
    let new_cases: Vec<Value> = report["cases"].as_array().cloned().unwrap_or_default();
    let name = |c: &Value| c["case"].as_str().unwrap_or("").to_string();
    let mut previous: Vec<Value> = old["previous"].as_array().cloned().unwrap_or_default();
    let mut cases = Vec::new();
    let mut placed = vec![false; new_cases.len()];
    for c in old["cases"].as_array().cloned().unwrap_or_default() {
        match new_cases.iter().position(|n| name(n) == name(&c)) {
            Some(i) => {
                previous.push(c);
                cases.push(new_cases[i].clone());
                placed[i] = true;
            }
            None => cases.push(c),
        }
    }
    for (c, done) in new_cases.iter().zip(&placed) {
        if !done {
            cases.push(c.clone());
        }
    }
    report["cases"] = Value::Array(cases);
    report["previous"] = Value::Array(previous);
    report
}

fn main() {
    let args = parse_args();
    let run_info = provenance();
    println!("run: {run_info}");
    let file = args.cases_file.as_deref().map_or_else(
        || cases::CASES_JSON.into(),
        |f| repo_path(f).to_string_lossy().into_owned(),
    );
    let mut all = cases::load(&file).unwrap_or_else(|e| panic!("{e}"));
    if let Some(names) = &args.cases {
        all.retain(|c| names.contains(&c.name));
    }
    let timer_ns = timer_floor();
    let mut report_cases = Vec::new();
    for case in &all {
        let mut configs = vec![Config::Own(case.rt_max_iter), Config::Own(60)];
        configs.push(Config::Clarabel);
        #[cfg(feature = "osqp")]
        configs.extend([Config::Osqp(false), Config::Osqp(true)]);
        #[cfg(feature = "daqp")]
        configs.push(Config::Daqp);
        for &k in &args.admm_iters {
            let mut s = args.admm;
            if k == 0 {
                s.iters = 20_000;
                s.tol = Some(1e-6);
            } else {
                s.iters = k;
            }
            configs.push(Config::Admm(s));
        }
        if let Some(keep) = &args.solvers {
            configs.retain(|c| keep.contains(&c.key(case)));
        }
        if let Some(path) = &args.dump {
            // The own converged loop's problems and answers (for offline study of a solver).
            let run = closed_loop(case, Config::Own(60), 60, 1);
            let probs: Vec<Value> = run
                .problems
                .iter()
                .zip(&run.answers)
                .enumerate()
                .filter(|(k, _)| compared(*k, args.agree_stride))
                .map(|(k, (p, z))| {
                    let fin = |v: &[f64]| v.iter().map(|x| if x.is_finite() { *x } else { x.signum() * 1e300 }).collect::<Vec<_>>();
                    json!({"k": k, "f": p.f, "b": p.b, "w": fin(&p.w), "lo": fin(&p.lo), "hi": fin(&p.hi),
                           "warm": p.warm, "z": z, "phi": qp::objective(&p.view(), z)})
                })
                .collect();
            let p0 = &run.problems[0];
            let doc = json!({"nz": p0.nz, "rows": p0.rows, "h": p0.h, "a": p0.a,
                             "wmax": case.max_weights(), "problems": probs});
            let file = format!("{path}.{}.json", case.name);
            std::fs::write(&file, doc.to_string()).expect("write dump");
            println!("wrote {file}");
            continue;
        }
        if let Some(steps) = args.callgrind {
            for &config in &configs {
                let max_iter = match config {
                    Config::Own(it) => it,
                    _ => 60,
                };
                println!(
                    "callgrind: {} {}, {steps} steps",
                    case.name,
                    config.name(case)
                );
                callgrind_loop(case, config, max_iter, steps);
            }
            continue;
        }
        let mut results = Vec::new();
        let mut problem_ns = Vec::new();
        println!(
            "case {} ({}): bound {:?} s, python settling command {:?} s, command_rt {:?} s",
            case.name,
            case.limits,
            case.time_optimal_s,
            case.python_settling[0],
            case.python_settling[1]
        );
        for &config in &configs {
            let (max_iter, cycles) = match config {
                Config::Own(it) => (it, args.own_cycles),
                #[cfg(feature = "daqp")]
                Config::Daqp => (60, args.daqp_cycles.unwrap_or(args.own_cycles)),
                Config::Admm(_) => (60, args.admm_cycles.unwrap_or(args.own_cycles)),
                _ => (60, args.cycles),
            };
            let t = Instant::now();
            let run = closed_loop(case, config, max_iter, cycles);
            let wall = t.elapsed().as_secs_f64();
            let settling = refgov_rt::report::settling(&run.y, case.ts, case.tol, case.r_star);
            let (refs, ref_unsolved) = reference(&run.problems, args.agree_stride);
            let agree = agreement(&run, &refs);
            if !run.overhead_ns.is_empty() {
                problem_ns.extend_from_slice(&run.overhead_ns);
            }
            let worst = argmax(&run.step_ns);
            let mut it_sorted = run.iterations.clone();
            it_sorted.sort_unstable();
            let max_abs_u = run.u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let name = config.name(case);
            println!(
                "  {name:<24} step median {:>9.0} ns, worst {:>9} ns (sample {worst}), \
                 iterations median {} max {}, settling {:?} s, max|u| {:.4} N, unsolved {}, \
                 objective gap max {:.2e}, max|dz| {:.2e}  [{wall:.1} s]",
                median_u64(&run.step_ns),
                run.step_ns[worst],
                it_sorted[it_sorted.len() / 2],
                it_sorted.last().unwrap_or(&0),
                settling,
                max_abs_u,
                run.unsolved,
                agree["objective_gap_max"].as_f64().unwrap_or(f64::NAN),
                agree["max_abs_dz"].as_f64().unwrap_or(f64::NAN),
            );
            let py_check = match config {
                Config::Own(it) => {
                    let py = if it == case.rt_max_iter {
                        "command_rt"
                    } else {
                        "command"
                    };
                    case.python_r(py).map(|r| {
                        r.iter()
                            .zip(&run.r)
                            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
                    })
                }
                _ => None,
            };
            results.push(json!({
                "key": config.key(case),
                "solver": name,
                "max_iter": matches!(config, Config::Own(_)).then_some(max_iter),
                "settings": match config {
                    Config::Admm(s) => Some(format!("{s:?}")),
                    _ => None,
                },
                "cycles": cycles,
                "step_median_ns": median_u64(&run.step_ns),
                "step_worst_ns": run.step_ns[worst],
                "step_worst_sample": worst,
                "step_raw_max_ns": run.step_raw_max_ns,
                "solve_median_ns": median_u64(&run.solve_ns),
                "solve_worst_ns": run.solve_ns.iter().max(),
                "overhead_median_ns": median_u64(&run.overhead_ns),
                "iterations_median": it_sorted[it_sorted.len() / 2],
                "iterations_max": it_sorted.last(),
                "unsolved_samples": run.unsolved,
                "rebuilds": run.rebuilds,
                "settling_samples_s": settling,
                "ratio_to_bound": match (settling, case.time_optimal_s) {
                    (Some(s), Some(b)) if b > 0.0 => Some(s / b),
                    _ => None,
                },
                "max_abs_u": max_abs_u,
                "guarantee_all_future": run.guarantee[CommandGuarantee::AllFuture as usize],
                "guarantee_current_sample": run.guarantee[CommandGuarantee::CurrentSample as usize],
                "guarantee_none": run.guarantee[CommandGuarantee::None as usize],
                "shifted_samples": run.shifted,
                "agreement": agree,
                "reference_unsolved": ref_unsolved,
                "python_max_abs_dr": py_check,
                "wall_s": wall,
            }));
        }
        report_cases.push(json!({
            "case": case.name,
            "limits": case.limits,
            "solver": format!("{:?}", case.solver).to_lowercase(),
            "problem": problem_size(case),
            "run": run_info,
            "cycles": args.cycles,
            "own_cycles": args.own_cycles,
            "daqp_cycles": args.daqp_cycles.unwrap_or(args.own_cycles),
            "agree_stride": args.agree_stride,
            "timer_ns": timer_ns,
            "finished_loadavg": std::fs::read_to_string("/proc/loadavg").ok(),
            "samples": case.w.len(),
            "time_optimal_s": case.time_optimal_s,
            "python_settling_s": {"command": case.python_settling[0], "command_rt": case.python_settling[1]},
            "problem_and_plan_median_ns": median_u64(&problem_ns),
            "results": results,
        }));
    }
    if args.callgrind.is_some() {
        return;
    }
    let report = json!({
        "benchmark": "qp_compare",
        "command": "cargo bench --manifest-path benches/qp-compare/Cargo.toml --bench qp_compare",
        "timer_ns": timer_ns,
        "cycles": args.cycles,
        "own_cycles": args.own_cycles,
        "agree_stride": args.agree_stride,
        "run": run_info,
        "cases": report_cases,
    });
    if let Some(path) = &args.json {
        let report = if args.merge {
            merged(&repo_path(path).to_string_lossy(), report)
        } else {
            report
        };
        let text = serde_json::to_string_pretty(&report).expect("json") + "\n";
        let path = repo_path(path);
        if let Err(e) = std::fs::write(&path, &text) {
            // Keep the run (minutes of work) somewhere before failing.
            let fallback = std::env::temp_dir().join("qp_compare.json");
            let saved = std::fs::write(&fallback, &text).is_ok();
            panic!(
                "{}: {e} (the report is in {}: {saved})",
                path.display(),
                fallback.display()
            );
        }
        println!("wrote {}", path.display());
    }
}
