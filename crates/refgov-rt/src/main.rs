//! `refgov-rt`: the fixed-period loop with a design bundle's governor against the simulated
//! stage, without Python. Writes the same JSON as `refgov rt` (docs/realtime.md).
//!
//! Bad flags and bad files: one line on stderr, exit 2.

use std::path::PathBuf;
use std::process::ExitCode;

use refgov_rt::runner::{self, Options};

const USAGE: &str = "\
usage: refgov-rt --design FILE [--seconds S] [--json OUT] [options]

Runs a design bundle (refgov design --out FILE) in the fixed-period loop against the simulated
linear-motor stage in real time (an impulse every --every s) and reports wake-up latency,
compute time, misses, the machine's floor measured in the same run, faults and the control
summary. SI units.

  --design FILE          design bundle (required)
  --seconds S            real-time run length [s] (10)
  --json OUT             write the report as JSON here
  --stage NAME           experiment | ideal (experiment)
  --mass KG              the stage's true mass [kg] (default: the design's model mass)
  --stage-set KEY=VALUE  set a stage parameter (SimParams field, SI), repeatable
  --impulse N            impulse force [N] (100)
  --every S              impulse interval [s] (1)
  --period S             loop period [s] (must be the design's sample time; default it)
  --spin-us US           busy-wait before each deadline [us] (200)
  --dma-latency-us US    PM QoS request on /dev/cpu_dma_latency [us], -1 = none (0)
  --fifo PRIO            SCHED_FIFO priority to request, 0 = none (80)
  --no-mlock             do not request mlockall
  --cpu N                CPU to pin the loop to (default: the last one)
  --no-pin               do not pin the loop thread
  --velocity KIND        difference | compensated (difference)
  --tol-m M              settling band [m] (1e-6)
  --fast                 also time a 60 s run as fast as possible
  --simulated            run as fast as possible in simulated time instead of real time
  --no-floor             do not measure the machine's floor
  faults (each counted in the report; 0 = never):
  --lose-frame-every N   the stage repeats the last position every N-th read
  --glitch-every N       the encoder jumps --glitch-counts counts for one read every N-th read
  --glitch-counts C      glitch size in encoder counts (65536: a flipped counter bit)
  --nan-every N          the stage returns NaN every N-th read
  --overrun-every N      every N-th cycle's computation takes --overrun-us
  --overrun-us US        injected overrun length [us] (2500)
  --max-jump-m M         reject a measurement further than M from the prediction
  -h, --help             this help
  --version              the version";

fn parse() -> Result<Option<(Options, PathBuf, Option<PathBuf>)>, String> {
    use lexopt::prelude::*;
    let mut o = Options::default();
    let mut design: Option<PathBuf> = None;
    let mut json: Option<PathBuf> = None;
    let mut pin = true;
    let mut cpu: Option<usize> = None;
    let mut p = lexopt::Parser::from_env();
    fn num<T: std::str::FromStr>(p: &mut lexopt::Parser, flag: &str) -> Result<T, String> {
        let v = p.value().map_err(|_| format!("{flag}: expected a value"))?;
        let s = v.to_string_lossy().into_owned();
        s.parse()
            .map_err(|_| format!("{flag}: invalid value {s:?}"))
    }
    fn finite(v: f64, flag: &str) -> Result<f64, String> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("{flag}: invalid value {v}"))
        }
    }
    while let Some(arg) = p.next().map_err(|e| e.to_string())? {
        match arg {
            Long("design") => design = Some(p.value().map_err(|e| e.to_string())?.into()),
            Long("json") => json = Some(p.value().map_err(|e| e.to_string())?.into()),
            Long("seconds") => o.seconds = num(&mut p, "--seconds")?,
            Long("stage") => {
                o.stage = p
                    .value()
                    .map_err(|e| e.to_string())?
                    .to_string_lossy()
                    .into_owned()
            }
            Long("mass") => o.mass = Some(finite(num(&mut p, "--mass")?, "--mass")?),
            Long("stage-set") => {
                let v = p.value().map_err(|e| e.to_string())?;
                let s = v.to_string_lossy();
                let (k, val) = s
                    .split_once('=')
                    .ok_or(format!("--stage-set: expected KEY=VALUE, got {s:?}"))?;
                let val: f64 = val
                    .parse()
                    .map_err(|_| format!("--stage-set {k}: invalid value {val:?}"))?;
                o.stage_set.push((k.to_string(), val));
            }
            Long("impulse") => o.impulse = finite(num(&mut p, "--impulse")?, "--impulse")?,
            Long("every") => o.every = num(&mut p, "--every")?,
            Long("period") => o.period = Some(finite(num(&mut p, "--period")?, "--period")?),
            Long("spin-us") => o.spin_us = num(&mut p, "--spin-us")?,
            Long("dma-latency-us") => {
                let v: i32 = num(&mut p, "--dma-latency-us")?;
                o.dma_latency_us = (v >= 0).then_some(v);
            }
            Long("fifo") => {
                let v: i32 = num(&mut p, "--fifo")?;
                o.fifo = (v != 0).then_some(v);
            }
            Long("no-mlock") => o.mlock = false,
            Long("cpu") => cpu = Some(num(&mut p, "--cpu")?),
            Long("no-pin") => pin = false,
            Long("velocity") => {
                let v = p.value().map_err(|e| e.to_string())?;
                o.compensated = match v.to_string_lossy().as_ref() {
                    "difference" => false,
                    "compensated" => true,
                    s => {
                        return Err(format!(
                            "--velocity: expected 'difference' or 'compensated', got {s:?}"
                        ))
                    }
                };
            }
            Long("tol-m") => o.tol = num(&mut p, "--tol-m")?,
            Long("fast") => o.fast = true,
            Long("simulated") => o.realtime = false,
            Long("no-floor") => o.floor = false,
            Long("lose-frame-every") => o.lose_frame_every = num(&mut p, "--lose-frame-every")?,
            Long("glitch-every") => o.glitch_every = num(&mut p, "--glitch-every")?,
            Long("glitch-counts") => {
                o.glitch_counts = finite(num(&mut p, "--glitch-counts")?, "--glitch-counts")?
            }
            Long("nan-every") => o.nan_every = num(&mut p, "--nan-every")?,
            Long("overrun-every") => o.overrun_every = num(&mut p, "--overrun-every")?,
            Long("overrun-us") => {
                let v: f64 = num(&mut p, "--overrun-us")?;
                if !(v.is_finite() && (0.0..=1e7).contains(&v)) {
                    return Err(format!("--overrun-us: must be in [0, 1e7], got {v}"));
                }
                o.overrun_us = v;
            }
            Long("max-jump-m") => {
                let v: f64 = num(&mut p, "--max-jump-m")?;
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!("--max-jump-m: must be positive, got {v}"));
                }
                o.max_jump = Some(v);
            }
            Short('h') | Long("help") => {
                println!("{USAGE}");
                return Ok(None);
            }
            Long("version") => {
                println!("refgov-rt {}", env!("CARGO_PKG_VERSION"));
                return Ok(None);
            }
            _ => return Err(arg.unexpected().to_string()),
        }
    }
    if !(o.tol.is_finite() && o.tol > 0.0) {
        return Err(format!("--tol-m: must be positive, got {}", o.tol));
    }
    o.cpu = if pin {
        Some(cpu.unwrap_or_else(runner::last_cpu))
    } else {
        None
    };
    let design = design.ok_or("--design: required (a bundle written by refgov design)")?;
    Ok(Some((o, design, json)))
}

fn main() -> ExitCode {
    let fail = |msg: String| {
        eprintln!("refgov-rt: error: {msg}");
        ExitCode::from(2)
    };
    let (opts, path, json) = match parse() {
        Ok(Some(v)) => v,
        Ok(None) => return ExitCode::SUCCESS,
        Err(e) => return fail(e),
    };
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) => return fail(format!("--design: {}: {e}", path.display())),
    };
    let design = match runner::load_design(&bytes) {
        Ok(d) => d,
        Err(e) => return fail(format!("{}: {e}", path.display())),
    };
    let out = match runner::run(&opts, &design, &path.to_string_lossy()) {
        Ok(o) => o,
        Err(e) => return fail(e),
    };
    print!("{}", out.text);
    if let Some(j) = json {
        let text = match serde_json::to_string_pretty(&out.report) {
            Ok(t) => t + "\n",
            Err(e) => return fail(format!("--json: {e}")),
        };
        if let Err(e) = std::fs::write(&j, text) {
            return fail(format!("--json: {}: {e}", j.display()));
        }
        println!("wrote {}", j.display());
    }
    ExitCode::SUCCESS
}
