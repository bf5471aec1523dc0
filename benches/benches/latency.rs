//! Worst-case per-sample latency of `Governor::step` (issue 4).
//!
//! ```text
//! cargo bench -p refgov-benches --bench latency -- [--json FILE] [--quick] [--steps N]
//!       [--floor-steps N] [--only SUBSTRING] [--callgrind-one N [--case NAME] [--state K]]
//!       [--solver penalty|bounds] [--command-json FILE] [--command-10khz-json FILE]
//! ```
//!
//! Every case times each single `step` call with `std::time::Instant` (CLOCK_MONOTONIC through
//! the vDSO; the clock source here is the TSC) into a histogram allocated beforehand, on states
//! replayed cyclically from real closed-loop trajectories (free impulse response, then the
//! governed one). The floor, `governor.rows().floor(x)` (only `h x` for every row, same rows and
//! layout), is timed the same way on the same states right after. Timings include the clock
//! read itself; its cost (an empty timed region) is measured and reported as
//! `timer_overhead_ns`, not subtracted.
//!
//! `--callgrind-one N` runs N steps of one case (default `paper_raw`) inside
//! `callgrind_steps`, so `valgrind --tool=callgrind --toggle-collect='*callgrind_steps*'` counts
//! exactly those steps; instructions per step = Ir / N. `--state K` repeats state K instead of
//! replaying the trajectory.
//!
//! The command governor cases (issue 6; `paper_command_rt`: `max_iter` = 10, the real-time
//! budget; `paper_command_full`: the default 60) time `CommandGovernor::step` the same way, on
//! the states of the governor's own governed impulse response (`benches/data/command.json`, one
//! trajectory per budget) replayed in order, cyclically, with `reset` (untimed) at the start of
//! every cycle, as a real run would see them: the warm start and the deadline search carry
//! over from sample to sample. `--command-steps N` sets their step count (default 600,000: a
//! step costs 1-300 us). `--callgrind-one N --case paper_command_rt` counts them too (resets at
//! cycle starts included; use N = 600, one cycle, to have none).
//! `paper_command_rt_10khz` / `paper_command_full_10khz`: the same at a 0.1 ms sample period
//! (`benches/data/command_10khz.json`, `export_bench_data.py --what command_10khz`: the
//! time-based design of `refgov reproduce --ts 1e-4`, 800 samples in 22 blocks, the 100 N x 1 ms
//! disturbance as 10 samples, 1000 states per cycle); that file carries the certification data,
//! so these cases time the certified step (`CommandGovernor::with_check`) as `refgov reproduce`
//! runs it. Use N = 1000 for one cycle with `--callgrind-one`.
//! The command cases build the solver the export names (its `"solver"` key; the penalty solver
//! for files without it); `--solver penalty|bounds` overrides it on the same exported states.
//! The command cases run with the export's work budget (`"work_budget"` of the run, none when
//! absent); `--work-budget N` overrides it (instructions per step) with `--callgrind-one`, and
//! `--work-log FILE` then writes each step's charged work by kind (iteration, gradient, sync,
//! factor, solve, path), one line per step (docs/beyond.md, "The work budget").
//! `--command-json FILE` / `--command-10khz-json FILE` replay another export (for example the
//! real-time design's, docs/performance.md) instead of `benches/data/command*.json`.
//! `--callgrind-one N --precision f32` counts the single-precision step of the paper case
//! instead (`callgrind_steps_f32`: rows certified for a box of 10 x the trajectory's largest
//! |x_j|, states rounded to f32 beforehand).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_benches::{
    json_num, json_str, synthetic, AllRowsFloor, CommandBench, CommandRun, Histogram, Json, System,
};
use refgov_core::command::{CommandGovernor, CommandSolver, CommandStatus};
use refgov_core::{certify_f32, Governor, Options, Status};

const PAPER_JSON: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/paper.json");
const COMMAND_JSON: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/command.json");
const COMMAND_10KHZ_JSON: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/command_10khz.json");
/// Command cases: name, the exported file and the run (budget) they replay.
const COMMAND_CASES: [(&str, &str, &str); 4] = [
    ("paper_command_rt", COMMAND_JSON, "rt"),
    ("paper_command_full", COMMAND_JSON, "full"),
    ("paper_command_rt_10khz", COMMAND_10KHZ_JSON, "rt"),
    ("paper_command_full_10khz", COMMAND_10KHZ_JSON, "full"),
];

struct Case {
    name: String,
    kappa: usize,
    system: System,
}

struct Args {
    json: Option<PathBuf>,
    quick: bool,
    steps: Option<u64>,
    floor_steps: Option<u64>,
    command_steps: Option<u64>,
    only: Option<String>,
    callgrind: Option<u64>,
    case: String,
    state: Option<usize>,
    f32: bool,
    /// `--solver`: overrides the export's own `"solver"`.
    solver: Option<CommandSolver>,
    /// `--work-budget N`: overrides the run's own work budget (instructions per step).
    work_budget: Option<u32>,
    /// `--work-log FILE`: with `--callgrind-one`, each step's charged work by kind, one line
    /// per step (written outside the counted frame).
    work_log: Option<PathBuf>,
    /// `--command-json` / `--command-10khz-json`: the exports the command cases replay.
    command_json: String,
    command_10khz_json: String,
}

impl Args {
    /// The export a command case replays: its default file, or the one given for it.
    fn command_path<'a>(&'a self, default: &'a str) -> &'a str {
        if default == COMMAND_JSON {
            &self.command_json
        } else if default == COMMAND_10KHZ_JSON {
            &self.command_10khz_json
        } else {
            default
        }
    }
}

fn parse_args() -> Args {
    let mut a = Args {
        json: None,
        quick: false,
        steps: None,
        floor_steps: None,
        command_steps: None,
        only: None,
        callgrind: None,
        case: "paper_raw".into(),
        state: None,
        f32: false,
        solver: None,
        work_budget: None,
        work_log: None,
        command_json: COMMAND_JSON.into(),
        command_10khz_json: COMMAND_10KHZ_JSON.into(),
    };
    let mut it = std::env::args().skip(1);
    let num = |v: Option<String>, flag: &str| -> u64 {
        v.and_then(|s| s.replace('_', "").parse().ok())
            .unwrap_or_else(|| panic!("{flag} needs a nonnegative integer"))
    };
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--json" => a.json = Some(it.next().expect("--json needs a file").into()),
            "--quick" => a.quick = true,
            "--steps" => a.steps = Some(num(it.next(), "--steps")),
            "--floor-steps" => a.floor_steps = Some(num(it.next(), "--floor-steps")),
            "--command-steps" => a.command_steps = Some(num(it.next(), "--command-steps")),
            "--only" => a.only = it.next(),
            "--callgrind-one" => a.callgrind = Some(num(it.next(), "--callgrind-one")),
            "--case" => a.case = it.next().expect("--case needs a name"),
            "--state" => a.state = Some(num(it.next(), "--state") as usize),
            "--solver" => {
                a.solver = match it.next().as_deref() {
                    Some("penalty") => Some(CommandSolver::Penalty),
                    Some("bounds") => Some(CommandSolver::Bounds),
                    _ => panic!("--solver needs penalty or bounds"),
                }
            }
            "--work-budget" => {
                a.work_budget =
                    Some(num(it.next(), "--work-budget").min(u64::from(u32::MAX)) as u32)
            }
            "--work-log" => a.work_log = Some(it.next().expect("--work-log needs a file").into()),
            "--command-json" => {
                a.command_json = it.next().expect("--command-json needs a file");
            }
            "--command-10khz-json" => {
                a.command_10khz_json = it.next().expect("--command-10khz-json needs a file");
            }
            "--precision" => {
                a.f32 = match it.next().as_deref() {
                    Some("f32") => true,
                    Some("f64") => false,
                    _ => panic!("--precision needs f32 or f64"),
                }
            }
            // cargo bench passes --bench; libtest-style filters are not used.
            _ => {}
        }
    }
    a
}

fn load_paper() -> Vec<Case> {
    let text = std::fs::read_to_string(PAPER_JSON)
        .unwrap_or_else(|e| panic!("{PAPER_JSON}: {e} (run benches/python/export_bench_data.py)"));
    let doc = Json::parse(&text).unwrap_or_else(|e| panic!("{PAPER_JSON}: {e}"));
    let field = |k: &str| {
        doc.get(k)
            .unwrap_or_else(|| panic!("{PAPER_JSON}: no field {k}"))
    };
    let mat = |k: &str| {
        let (r, c, d) = field(k)
            .matrix()
            .unwrap_or_else(|| panic!("{k}: not a matrix"));
        DMatrix::from_row_slice(r, c, &d)
    };
    let vec = |k: &str| {
        DVector::from_vec(
            field(k)
                .vec()
                .unwrap_or_else(|| panic!("{k}: not a vector")),
        )
    };
    let a = mat("a");
    let b = vec("b");
    let c = RowDVector::from_vec(field("c").vec().expect("c"));
    let kappa = field("kappa").num().expect("kappa") as usize;
    let (_, _, states) = field("states").matrix().expect("states");
    let mk = |suffix: &str| System {
        a: a.clone(),
        b: b.clone(),
        c: c.clone(),
        h: mat(&format!("h{suffix}")),
        g: vec(&format!("g{suffix}")),
        m: vec(&format!("m{suffix}")),
        states: states.clone(),
        r_star: vec![0.0; states.len() / a.nrows()],
    };
    vec![
        Case {
            name: "paper_raw".into(),
            kappa,
            system: mk(""),
        },
        Case {
            name: "paper_pruned".into(),
            kappa,
            system: mk("_pruned"),
        },
    ]
}

fn governor(s: &System) -> Governor {
    Governor::new(&s.a, &s.b, &s.c, &s.h, &s.g, &s.m, Options::default())
        .expect("benchmark system is valid")
}

fn cases(quick: bool) -> Vec<Case> {
    let mut out = load_paper();
    let grid: &[(usize, usize)] = if quick {
        &[(4, 100)]
    } else {
        &[
            (4, 10),
            (4, 100),
            (4, 1000),
            (4, 10000),
            (8, 10),
            (8, 100),
            (8, 1000),
            (8, 10000),
            (16, 10),
            (16, 100),
            (16, 1000),
            (16, 10000),
        ]
    };
    for &(n, kappa) in grid {
        out.push(Case {
            name: format!("synthetic_n{n}_kappa{kappa}"),
            kappa,
            system: synthetic(n, kappa, 0x5EED_2026, 2000, governor),
        });
    }
    out
}

/// Times `steps` single governor steps on the states replayed cyclically.
#[inline(never)]
fn time_steps(gov: &mut Governor, sys: &System, steps: u64, hist: &mut Histogram) -> [u64; 4] {
    let (states, n) = (&sys.states, sys.a.nrows());
    let len = states.len() / n;
    let mut status = [0u64; 4];
    let mut k = 0;
    for _ in 0..steps {
        let x = black_box(&states[k * n..(k + 1) * n]);
        let r_star = sys.r_star[k];
        k = if k + 1 == len { 0 } else { k + 1 };
        let t0 = Instant::now();
        let d = black_box(gov.step(x, r_star));
        let t1 = Instant::now();
        hist.record((t1 - t0).as_nanos() as u64);
        status[d.status as usize] += 1;
    }
    status
}

/// Times `steps` single floor passes on the same states.
#[inline(never)]
fn time_floor(gov: &Governor, states: &[f64], n: usize, steps: u64, hist: &mut Histogram) {
    let len = states.len() / n;
    let rows = gov.rows();
    let mut k = 0;
    for _ in 0..steps {
        let x = black_box(&states[k * n..(k + 1) * n]);
        k = if k + 1 == len { 0 } else { k + 1 };
        let t0 = Instant::now();
        black_box(rows.floor(x));
        let t1 = Instant::now();
        hist.record((t1 - t0).as_nanos() as u64);
    }
}

/// Times `steps` passes of the literal all-rows floor on the same states.
#[inline(never)]
fn time_floor_all(
    floor: &AllRowsFloor,
    states: &[f64],
    n: usize,
    steps: u64,
    hist: &mut Histogram,
) {
    let len = states.len() / n;
    let mut k = 0;
    for _ in 0..steps {
        let x = black_box(&states[k * n..(k + 1) * n]);
        k = if k + 1 == len { 0 } else { k + 1 };
        let t0 = Instant::now();
        black_box(floor.floor(x));
        let t1 = Instant::now();
        hist.record((t1 - t0).as_nanos() as u64);
    }
}

/// The cost of the clock reads alone: an empty timed region.
#[inline(never)]
fn timer_overhead(steps: u64) -> Histogram {
    let mut hist = Histogram::new();
    for i in 0..steps {
        let t0 = Instant::now();
        black_box(i);
        let t1 = Instant::now();
        hist.record((t1 - t0).as_nanos() as u64);
    }
    hist
}

/// The steps counted by callgrind (`--toggle-collect='*callgrind_steps*'`).
#[inline(never)]
fn callgrind_steps(
    gov: &mut Governor,
    states: &[f64],
    n: usize,
    steps: u64,
    fixed: Option<usize>,
) -> f64 {
    let len = states.len() / n;
    let mut acc = 0.0;
    for i in 0..steps as usize {
        let k = fixed.unwrap_or(i % len);
        acc += gov.step(black_box(&states[k * n..(k + 1) * n]), 0.0).r;
    }
    acc
}

/// The single-precision steps counted by callgrind (`--toggle-collect='*callgrind_steps_f32*'`).
#[inline(never)]
fn callgrind_steps_f32(
    gov: &mut Governor<f32>,
    states: &[f32],
    n: usize,
    steps: u64,
    fixed: Option<usize>,
) -> f32 {
    let len = states.len() / n;
    let mut acc = 0.0;
    for i in 0..steps as usize {
        let k = fixed.unwrap_or(i % len);
        acc += gov.step(black_box(&states[k * n..(k + 1) * n]), 0.0).r;
    }
    acc
}

fn load_command(path: &str) -> CommandBench {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| {
        panic!(
            "{path}: {e} (run benches/python/export_bench_data.py --what command or command_10khz)"
        )
    });
    CommandBench::parse(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn command_run<'a>(bench: &'a CommandBench, key: &str) -> &'a CommandRun {
    bench
        .runs
        .iter()
        .find(|r| r.name == key)
        .unwrap_or_else(|| panic!("command data: no budget {key}"))
}

/// What a command case's timed loop saw besides the times.
#[derive(Default)]
struct CommandTally {
    status: [u64; 4],
    iterations_max: u32,
    iterations_sum: u64,
    /// Largest |r - exported r| over the replay (0 when the replay is the exported run).
    r_diff_max: f64,
    cycles: u64,
}

/// Times `steps` command-governor steps on the run's states in order, cyclically; the
/// governor is reset (untimed) at the start of every cycle, as a fresh run would start.
/// `times` (preallocated, empty to skip) receives every step's time in order.
#[inline(never)]
fn time_command_steps(
    gov: &mut CommandGovernor,
    run: &CommandRun,
    n: usize,
    steps: u64,
    hist: &mut Histogram,
    times: &mut [u32],
) -> CommandTally {
    let len = run.states.len() / n;
    let mut tally = CommandTally::default();
    let mut k = 0;
    for i in 0..steps as usize {
        if k == 0 {
            gov.reset(0.0).expect("finite");
            tally.cycles += 1;
        }
        let x = black_box(&run.states[k * n..(k + 1) * n]);
        let t0 = Instant::now();
        let d = black_box(gov.step(x, 0.0));
        let t1 = Instant::now();
        let ns = (t1 - t0).as_nanos() as u64;
        hist.record(ns);
        if let Some(t) = times.get_mut(i) {
            *t = ns.min(u64::from(u32::MAX)) as u32;
        }
        tally.status[d.status as usize] += 1;
        tally.iterations_max = tally.iterations_max.max(d.iterations);
        tally.iterations_sum += u64::from(d.iterations);
        tally.r_diff_max = tally.r_diff_max.max((d.r - run.r[k]).abs());
        k = if k + 1 == len { 0 } else { k + 1 };
    }
    tally
}

/// Times `steps` passes of the command floor (`f` and `b` from the state) on the same states.
#[inline(never)]
fn time_command_floor(bench: &CommandBench, states: &[f64], steps: u64, hist: &mut Histogram) {
    let n = bench.n;
    let len = states.len() / n;
    let mut out = vec![0.0; bench.nz + bench.rows];
    let mut k = 0;
    for _ in 0..steps {
        let x = black_box(&states[k * n..(k + 1) * n]);
        k = if k + 1 == len { 0 } else { k + 1 };
        let t0 = Instant::now();
        black_box(bench.floor(x, 0.0, &mut out));
        let t1 = Instant::now();
        hist.record((t1 - t0).as_nanos() as u64);
    }
}

/// The command steps counted by callgrind (resets at cycle starts included).
#[inline(never)]
fn callgrind_command_steps(
    gov: &mut CommandGovernor,
    run: &CommandRun,
    n: usize,
    steps: u64,
    mut work_log: Option<&mut String>,
) -> f64 {
    let len = run.states.len() / n;
    let mut acc = 0.0;
    for i in 0..steps as usize {
        let k = i % len;
        if k == 0 && i > 0 {
            gov.reset(0.0).expect("finite");
        }
        acc += callgrind_one_step(gov, black_box(&run.states[k * n..(k + 1) * n]));
        if let Some(log) = work_log.as_deref_mut() {
            let w = gov.work_charged();
            let line: Vec<String> = w.iter().map(u32::to_string).collect();
            log.push_str(&line.join(" "));
            log.push('\n');
        }
    }
    acc
}

/// One command step in its own frame, so that `--toggle-collect='*callgrind_one_step*'
/// --dump-after='*callgrind_one_step*'` writes one profile per step (per-step counts).
#[inline(never)]
fn callgrind_one_step(gov: &mut CommandGovernor, x: &[f64]) -> f64 {
    gov.step(x, 0.0).r
}

/// Runs one command case, prints its line and returns its JSON record.
fn command_case(bench: &CommandBench, name: &str, key: &str, steps: u64) -> String {
    let run = command_run(bench, key);
    let n = bench.n;
    let len = run.states.len() / n;
    let mut gov = bench.governor_with(run.max_iter, run.work_budget);
    // Warm-up: one cycle (caches, branch predictors, CPU frequency).
    time_command_steps(&mut gov, run, n, len as u64, &mut Histogram::new(), &mut []);
    let mut hist = Histogram::new();
    let mut times = vec![0u32; steps as usize];
    let t_case = Instant::now();
    let tally = time_command_steps(&mut gov, run, n, steps, &mut hist, &mut times);
    let floor_steps = steps.max(100_000);
    let mut floor = Histogram::new();
    time_command_floor(bench, &run.states, floor_steps, &mut floor);
    let wall = t_case.elapsed().as_secs_f64();
    // Per trajectory sample, over the cycles: the minimum is the step's own cost with the
    // least interference, so the worst sample's minimum is its intrinsic worst case.
    let (mut worst_min, mut worst_med) = ((0u32, 0usize), (0u32, 0usize));
    let mut column = Vec::with_capacity(times.len() / len + 1);
    for k in 0..len.min(times.len()) {
        column.clear();
        column.extend(times.iter().skip(k).step_by(len));
        column.sort_unstable();
        worst_min = worst_min.max((column[0], k));
        worst_med = worst_med.max((column[column.len() / 2], k));
    }
    let med = hist.quantile(0.5);
    let fmed = floor.quantile(0.5);
    let frac = |s: CommandStatus| tally.status[s as usize] as f64 / steps as f64;
    println!(
        "{:<26} {:>6} {:>8} {:>7} {:>8.0} {:>8.0} {:>8.0} {:>9.0} {:>9} {:>7.3} {:>8.0} {:>6.1} {:>8} {:>6} {:>6}  (nz {}, {} steps = {} cycles of {}, solver {:?}, it. max {} mean {:.2}, budget {:.4}, |r - export| <= {:.1e}; worst sample over cycles: min {} ns (k = {}), median {} ns (k = {}))",
        name,
        n,
        bench.rows,
        hist.min(),
        med,
        hist.quantile(0.99),
        hist.quantile(0.999),
        hist.quantile(0.9999),
        hist.max(),
        med / bench.rows as f64,
        fmed,
        med / fmed,
        "-",
        "-",
        "-",
        bench.nz,
        steps,
        tally.cycles,
        len,
        bench.solver,
        tally.iterations_max,
        tally.iterations_sum as f64 / steps as f64,
        frac(CommandStatus::Budget),
        tally.r_diff_max,
        worst_min.0,
        worst_min.1,
        worst_med.0,
        worst_med.1
    );
    let fields: Vec<(&str, String)> = vec![
        ("name", json_str(name)),
        ("governor", json_str("command")),
        (
            "solver",
            json_str(match bench.solver {
                CommandSolver::Penalty => "penalty",
                CommandSolver::Bounds => "bounds",
            }),
        ),
        ("n", n.to_string()),
        ("rows", bench.rows.to_string()),
        ("nz", bench.nz.to_string()),
        ("max_iter", run.max_iter.to_string()),
        ("states", len.to_string()),
        ("steps", steps.to_string()),
        ("cycles", tally.cycles.to_string()),
        ("min_ns", hist.min().to_string()),
        ("median_ns", json_num(med)),
        ("p99_ns", json_num(hist.quantile(0.99))),
        ("p999_ns", json_num(hist.quantile(0.999))),
        ("p9999_ns", json_num(hist.quantile(0.9999))),
        ("max_ns", hist.max().to_string()),
        ("above_2us_fraction", json_num(hist.fraction_above(2000))),
        (
            "above_100us_fraction",
            json_num(hist.fraction_above(100_000)),
        ),
        ("median_ns_per_row", json_num(med / bench.rows as f64)),
        (
            "p9999_ns_per_row",
            json_num(hist.quantile(0.9999) / bench.rows as f64),
        ),
        (
            "floor_kind",
            json_str("f = Fx x + fr r*, b = b0 - Bx x + br r* (one pass over Fx and Bx)"),
        ),
        ("floor_steps", floor_steps.to_string()),
        ("floor_min_ns", floor.min().to_string()),
        ("floor_median_ns", json_num(fmed)),
        ("floor_p99_ns", json_num(floor.quantile(0.99))),
        ("floor_p9999_ns", json_num(floor.quantile(0.9999))),
        ("floor_max_ns", floor.max().to_string()),
        ("median_over_floor", json_num(med / fmed)),
        // No row pairing here: the all-rows floor is the same pass.
        ("floor_all_rows_median_ns", json_num(fmed)),
        ("floor_all_rows_p9999_ns", json_num(floor.quantile(0.9999))),
        ("median_over_floor_all_rows", json_num(med / fmed)),
        (
            "converged_fraction",
            json_num(frac(CommandStatus::Converged)),
        ),
        ("budget_fraction", json_num(frac(CommandStatus::Budget))),
        ("stalled_fraction", json_num(frac(CommandStatus::Stalled))),
        (
            "invalid_fraction",
            json_num(frac(CommandStatus::InvalidInput)),
        ),
        ("iterations_max", tally.iterations_max.to_string()),
        (
            "iterations_mean",
            json_num(tally.iterations_sum as f64 / steps as f64),
        ),
        ("r_max_abs_diff_vs_export", json_num(tally.r_diff_max)),
        ("worst_sample_min_over_cycles_ns", worst_min.0.to_string()),
        (
            "worst_sample_min_over_cycles_index",
            worst_min.1.to_string(),
        ),
        (
            "worst_sample_median_over_cycles_ns",
            worst_med.0.to_string(),
        ),
        (
            "worst_sample_median_over_cycles_index",
            worst_med.1.to_string(),
        ),
        (
            "state_max_abs",
            json_num(run.states.iter().fold(0.0f64, |a, v| a.max(v.abs()))),
        ),
        ("wall_s", json_num(wall)),
    ];
    let body: Vec<String> = fields
        .iter()
        .map(|(k, v)| format!("{}: {v}", json_str(k)))
        .collect();
    format!("    {{{}}}", body.join(", "))
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// A `key: value` line of a /proc file of this process (affinity, scheduling policy).
fn proc_self(file: &str, key: &str) -> String {
    std::fs::read_to_string(format!("/proc/self/{file}"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.trim_start().starts_with(key))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

fn main() {
    let args = parse_args();
    if let Some(steps) = args.callgrind {
        if let Some(&(name, path, key)) = COMMAND_CASES.iter().find(|(c, ..)| *c == args.case) {
            let mut bench = load_command(args.command_path(path));
            if let Some(solver) = args.solver {
                bench.solver = solver;
            }
            let run = command_run(&bench, key);
            let budget = args.work_budget.unwrap_or(run.work_budget);
            let mut gov = bench.governor_with(run.max_iter, budget);
            let mut log = args.work_log.as_ref().map(|_| String::new());
            let acc = callgrind_command_steps(&mut gov, run, bench.n, steps, log.as_mut());
            if let (Some(path), Some(log)) = (&args.work_log, log) {
                std::fs::write(path, log).expect("--work-log: writable file");
            }
            println!(
                "{name}: {steps} steps (nz {}, {} rows, max_iter {}, work budget {budget}), \
                 checksum {acc:e}",
                bench.nz, bench.rows, run.max_iter
            );
            return;
        }
        let case = load_paper()
            .into_iter()
            .find(|c| c.name == args.case)
            .unwrap_or_else(|| panic!("no paper case {}", args.case));
        let n = case.system.a.nrows();
        if args.f32 {
            let s = &case.system;
            let mut x_box = vec![0.0f64; n];
            for x in s.states.chunks_exact(n) {
                for (b, v) in x_box.iter_mut().zip(x) {
                    *b = b.max(10.0 * v.abs());
                }
            }
            let rows = certify_f32(&s.h, &s.g, &s.m, &x_box).expect("certifiable");
            let mut gov = Governor::new_f32(&s.a, &s.b, &s.c, &rows, Options::default())
                .expect("benchmark system is valid");
            let states: Vec<f32> = s.states.iter().map(|&v| v as f32).collect();
            let acc = callgrind_steps_f32(&mut gov, &states, n, steps, args.state);
            println!(
                "{} (f32): {steps} steps ({} rows), checksum {acc:e}",
                case.name,
                s.g.len()
            );
            return;
        }
        let mut gov = governor(&case.system);
        let acc = callgrind_steps(&mut gov, &case.system.states, n, steps, args.state);
        println!(
            "{}: {steps} steps ({} rows), checksum {acc:e}",
            case.name,
            case.system.g.len()
        );
        return;
    }

    let default_steps = if args.quick { 20_000 } else { 1_000_000 };
    let steps = args.steps.unwrap_or(default_steps);
    let t_start = Instant::now();
    let overhead = timer_overhead(steps.min(1_000_000));
    let timer_ns = overhead.quantile(0.5);
    println!(
        "cpu: {}; target avx2: {}; timer overhead (empty timed region): median {} ns, p99.99 {} ns",
        cpu_model(),
        cfg!(target_feature = "avx2"),
        timer_ns,
        overhead.quantile(0.9999)
    );
    println!(
        "{:<26} {:>6} {:>8} {:>7} {:>8} {:>8} {:>8} {:>9} {:>9} {:>7} {:>8} {:>6} {:>8} {:>6} {:>6}",
        "case",
        "n",
        "rows",
        "min",
        "median",
        "p99",
        "p99.9",
        "p99.99",
        "max",
        "ns/row",
        "floor",
        "ratio",
        "floorA",
        "ratioA",
        "fallb"
    );
    let mut records = Vec::new();
    for case in cases(args.quick) {
        if args.only.as_deref().is_some_and(|s| !case.name.contains(s)) {
            continue;
        }
        let sys = &case.system;
        let n = sys.a.nrows();
        let rows = sys.g.len();
        let mut gov = governor(sys);
        // The floor's median settles with far fewer samples than the tails; the biggest cases
        // cap it so the whole run stays within a few minutes.
        let floor_steps =
            args.floor_steps
                .unwrap_or(if rows * n > 50_000 { steps / 5 } else { steps });
        let mut hist = Histogram::new();
        let mut floor = Histogram::new();
        // Warm-up: one pass over the trajectory (caches, branch predictors, CPU frequency).
        let warm = (sys.states.len() / n).max(10_000) as u64;
        time_steps(&mut gov, sys, warm, &mut Histogram::new());
        gov.reset(0.0).expect("finite");
        let t_case = Instant::now();
        let status = time_steps(&mut gov, sys, steps, &mut hist);
        time_floor(&gov, &sys.states, n, floor_steps, &mut floor);
        let all_rows = AllRowsFloor::new(&sys.h, &sys.g);
        let mut floor_all = Histogram::new();
        time_floor_all(&all_rows, &sys.states, n, floor_steps, &mut floor_all);
        let wall = t_case.elapsed().as_secs_f64();
        let med = hist.quantile(0.5);
        let fmed = floor.quantile(0.5);
        let fallback = status[Status::Fallback as usize] as f64 / steps as f64;
        println!(
            "{:<26} {:>6} {:>8} {:>7} {:>8.0} {:>8.0} {:>8.0} {:>9.0} {:>9} {:>7.3} {:>8.0} {:>6.2} {:>8.0} {:>6.2} {:>6.3}",
            case.name,
            n,
            rows,
            hist.min(),
            med,
            hist.quantile(0.99),
            hist.quantile(0.999),
            hist.quantile(0.9999),
            hist.max(),
            med / rows as f64,
            fmed,
            med / fmed,
            floor_all.quantile(0.5),
            med / floor_all.quantile(0.5),
            fallback
        );
        let fields: Vec<(&str, String)> = vec![
            ("name", json_str(&case.name)),
            ("n", n.to_string()),
            ("rows", rows.to_string()),
            ("kappa", case.kappa.to_string()),
            ("states", (sys.states.len() / n).to_string()),
            ("steps", steps.to_string()),
            ("min_ns", hist.min().to_string()),
            ("median_ns", json_num(med)),
            ("p99_ns", json_num(hist.quantile(0.99))),
            ("p999_ns", json_num(hist.quantile(0.999))),
            ("p9999_ns", json_num(hist.quantile(0.9999))),
            ("max_ns", hist.max().to_string()),
            ("above_2us_fraction", json_num(hist.fraction_above(2000))),
            ("median_ns_per_row", json_num(med / rows as f64)),
            (
                "p9999_ns_per_row",
                json_num(hist.quantile(0.9999) / rows as f64),
            ),
            ("floor_steps", floor_steps.to_string()),
            ("floor_min_ns", floor.min().to_string()),
            ("floor_median_ns", json_num(fmed)),
            ("floor_p99_ns", json_num(floor.quantile(0.99))),
            ("floor_p9999_ns", json_num(floor.quantile(0.9999))),
            ("floor_max_ns", floor.max().to_string()),
            ("median_over_floor", json_num(med / fmed)),
            (
                "floor_all_rows_median_ns",
                json_num(floor_all.quantile(0.5)),
            ),
            (
                "floor_all_rows_p9999_ns",
                json_num(floor_all.quantile(0.9999)),
            ),
            (
                "median_over_floor_all_rows",
                json_num(med / floor_all.quantile(0.5)),
            ),
            (
                "admissible_fraction",
                json_num(status[Status::Admissible as usize] as f64 / steps as f64),
            ),
            ("fallback_fraction", json_num(fallback)),
            (
                "invalid_fraction",
                json_num(status[Status::InvalidInput as usize] as f64 / steps as f64),
            ),
            (
                "state_max_abs",
                json_num(sys.states.iter().fold(0.0f64, |a, v| a.max(v.abs()))),
            ),
            ("wall_s", json_num(wall)),
        ];
        let body: Vec<String> = fields
            .iter()
            .map(|(k, v)| format!("{}: {v}", json_str(k)))
            .collect();
        records.push(format!("    {{{}}}", body.join(", ")));
    }
    // Command governor cases: ~1-300 us a step, so fewer steps (whole cycles of 600 states).
    let command_steps = args
        .command_steps
        .unwrap_or(if args.quick { 1_200 } else { 600_000 });
    let wanted: Vec<_> = COMMAND_CASES
        .iter()
        .filter(|(name, ..)| args.only.as_deref().is_none_or(|s| name.contains(s)))
        .collect();
    let mut loaded: Vec<(&str, CommandBench)> = Vec::new();
    for &&(name, path, key) in &wanted {
        if !loaded.iter().any(|(p, _)| *p == path) {
            let mut bench = load_command(args.command_path(path));
            if let Some(solver) = args.solver {
                bench.solver = solver;
            }
            loaded.push((path, bench));
        }
        let bench = &loaded.iter().find(|(p, _)| *p == path).expect("loaded").1;
        records.push(command_case(bench, name, key, command_steps));
    }
    let total = t_start.elapsed().as_secs_f64();
    println!("total wall time {total:.1} s");
    if let Some(path) = args.json {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let doc = format!(
            "{{\n  \"cpu\": {},\n  \"cpus_allowed\": {},\n  \"sched_policy\": {},\n  \"unix_time\": {unix},\n  \"target_avx2\": {},\n  \"clock\": \"std::time::Instant (CLOCK_MONOTONIC), timings include the clock read\",\n  \"timer_overhead_median_ns\": {},\n  \"timer_overhead_p9999_ns\": {},\n  \"timer_overhead_above_2us_fraction\": {},\n  \"quick\": {},\n  \"total_wall_s\": {},\n  \"cases\": [\n{}\n  ]\n}}\n",
            json_str(&cpu_model()),
            json_str(&proc_self("status", "Cpus_allowed_list")),
            json_str(&proc_self("sched", "policy")),
            cfg!(target_feature = "avx2"),
            json_num(timer_ns),
            json_num(overhead.quantile(0.9999)),
            json_num(overhead.fraction_above(2000)),
            args.quick,
            json_num(total),
            records.join(",\n")
        );
        std::fs::write(&path, doc).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        println!("wrote {}", path.display());
    }
}
