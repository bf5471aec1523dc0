//! Smoke run of the fuzz bodies on stable Rust, no libFuzzer: every committed corpus file
//! (corpus/<target>/), then a few thousand pseudo-random inputs from a fixed seed (mutations
//! of the corpus files and plain random bytes). The same bodies the fuzzer runs, so a broken
//! promise fails here; the coverage-guided search itself is the `cargo fuzz` runs
//! (docs/fuzz.md). A failing input is written to target/smoke-failures/ for `cargo fuzz run`.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

/// xorshift64*: deterministic, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn corpus(target: &str) -> Vec<Vec<u8>> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files.iter().map(|f| std::fs::read(f).unwrap()).collect()
}

/// A few libFuzzer-like edits of `base`.
fn mutate(rng: &mut Rng, base: &[u8]) -> Vec<u8> {
    let mut v = base.to_vec();
    for _ in 0..1 + rng.below(6) {
        let at = rng.below(v.len() + 1);
        let last = v.len().saturating_sub(1);
        match rng.below(6) {
            0 if !v.is_empty() => v[at.min(last)] ^= 1 << rng.below(8),
            1 if !v.is_empty() => v[at.min(last)] = rng.next() as u8,
            2 => v.insert(at, rng.next() as u8),
            3 if at < v.len() => {
                v.remove(at);
            }
            4 => v.truncate(at),
            _ => {
                let k = rng.below(8);
                let bytes = rng.next().to_le_bytes();
                let end = (at + k).min(v.len());
                v.splice(at..end, bytes.iter().copied().take(k));
            }
        }
    }
    v
}

fn run(target: &str, body: fn(&[u8]), random: usize) {
    let files = corpus(target);
    assert!(
        files.len() >= 3,
        "{target}: the committed corpus is missing"
    );
    let seed = target
        .bytes()
        .fold(0x5eed_u64, |h, b| h.rotate_left(5) ^ u64::from(b));
    let mut rng = Rng(seed | 1);
    let inputs = files.iter().cloned().chain((0..random).map(|i| {
        if i % 8 == 0 {
            let len = rng.below(300);
            (0..len).map(|_| rng.next() as u8).collect()
        } else {
            let base = &files[rng.below(files.len())];
            mutate(&mut rng, base)
        }
    }));
    for (i, input) in inputs.enumerate() {
        let t0 = std::time::Instant::now();
        if catch_unwind(AssertUnwindSafe(|| body(&input))).is_err() {
            let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("target")
                .join("smoke-failures");
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join(format!("{target}-{i}"));
            std::fs::write(&path, &input).unwrap();
            panic!(
                "{target}: input {i} broke a promise; saved to {}",
                path.display()
            );
        }
        if std::env::var_os("SMOKE_SLOW").is_some() && t0.elapsed().as_millis() > 50 {
            let path = std::env::temp_dir().join(format!("slow-{target}-{i}"));
            std::fs::write(&path, &input).unwrap();
            eprintln!(
                "{target}: input {i} took {:?} ({})",
                t0.elapsed(),
                path.display()
            );
        }
    }
}

#[test]
fn bundle_load() {
    run("bundle_load", refgov_fuzz::bundle_load, 3000);
}

#[test]
fn bundle_corrupt() {
    run("bundle_corrupt", refgov_fuzz::bundle_corrupt, 3000);
}

#[test]
fn step_scalar() {
    run("step_scalar", refgov_fuzz::step_scalar, 3000);
}

/// Runs a command target and requires each of its checks to have run on its design (a None
/// on valid input needs an output without the reference in it, a stroke or a speed: the
/// paper's design, |u| only, cannot give one).
fn run_command(target: &str, body: fn(&[u8]), design: &refgov_fuzz::design::Design) {
    run(target, body, 1500);
    let counts: Vec<u64> = design
        .checks
        .iter()
        .map(|c| c.load(std::sync::atomic::Ordering::Relaxed))
        .collect();
    let names = refgov_fuzz::step::COMMAND_CHECK_NAMES;
    let text: Vec<String> = names
        .iter()
        .zip(&counts)
        .map(|(n, c)| format!("{c} {n}"))
        .collect();
    eprintln!("{target} checks: {}", text.join(", "));
    let check = design.check.as_ref().expect("a certified design");
    let none_possible = check.dz.contains(&0.0);
    assert!(
        counts
            .iter()
            .enumerate()
            .all(|(i, &c)| c > 0 || (i == 2 && !none_possible)),
        "{target}: a check never ran: {}",
        text.join(", ")
    );
}

#[test]
fn step_command() {
    run_command(
        "step_command",
        refgov_fuzz::step_command,
        refgov_fuzz::design::paper_command(),
    );
}

#[test]
fn step_command_limits() {
    run_command(
        "step_command_limits",
        refgov_fuzz::step_command_limits,
        refgov_fuzz::design::limits_command(),
    );
}

#[test]
fn capi() {
    run("capi", refgov_fuzz::capi, 1500);
}

#[test]
fn capi_open() {
    run("capi_open", refgov_fuzz::capi_open, 1500);
}

/// Runs a fuzz target on one committed input of `findings/` (a regression replay).
fn replay(body: fn(&[u8]), name: &str) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("findings")
        .join(name);
    let input = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    body(&input);
}

/// Found by `step_command` (docs/fuzz.md, "Found"): a replay of three inputs after which the
/// paper's command governor answered the valid state x = 0, r* = 0 with status 2 (invalid
/// input). Gone with the solver rewrite (805a0d4); this keeps it gone. On the certified design
/// its inputs end on a valid state with a velocity of 5.6e145 m/s, which the governor refuses
/// (status 2, |u| kept): accepted only as beyond the problem's range (docs/fuzz.md, "Found by
/// the widened command checks").
#[test]
fn finding_step_command_valid_state_called_invalid() {
    replay(
        refgov_fuzz::step_command,
        "step_command-valid-state-called-invalid.replay",
    );
}

/// Found by `step_command` with libFuzzer (docs/fuzz.md, "Found by the widened command
/// checks"): a closed-loop state an AllFuture decision led to (same r*) answered without a
/// certified plan.
#[test]
fn finding_step_command_recursive_feasibility() {
    replay(
        refgov_fuzz::step_command,
        "step_command-recursive-feasibility.replay",
    );
}

/// Found by `step_command_limits` with libFuzzer: a CurrentSample decision at a state whose
/// rounding (a controller state of 4e71, |L x| ~ 3e79) dwarfs every limit, failing the
/// between-samples check, whose tolerance had left out the rounding of u (and which no longer
/// applies to CurrentSample: docs/fuzz.md). Kept as a regression input.
#[test]
fn finding_step_command_limits_between_rounding() {
    replay(
        refgov_fuzz::step_command_limits,
        "step_command_limits-between-rounding.replay",
    );
}

/// Found by `step_command_limits` with libFuzzer: recursive feasibility demanded at a state 1e10
/// m from the origin with r* = 1e10 m, where u's terms (~3e15 N) round by more than the rate
/// limit's slack, so the model's own step leaves the held plan by 0.11 N. The check now demands
/// it only where the rounding is below the slack. Kept as a regression input.
#[test]
fn finding_step_command_limits_recursion_rounding() {
    replay(
        refgov_fuzz::step_command_limits,
        "step_command_limits-recursion-rounding.replay",
    );
}

/// Found by `step_command_limits` with libFuzzer (docs/fuzz.md): a moderate valid state
/// (entries ~1e-122 and a speed of -3.3e-4 m/s) answered with status 2 after earlier inputs left
/// a held reference of -7.2e141.
#[test]
fn finding_step_command_limits_valid_state_called_invalid() {
    replay(
        refgov_fuzz::step_command_limits,
        "step_command_limits-valid-state-called-invalid.replay",
    );
}
