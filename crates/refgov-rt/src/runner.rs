//! The standalone runner (`target/release/refgov-rt`): a design bundle in, the fixed-period
//! loop against the simulated stage, the report `refgov rt` writes out. No Python anywhere.
//!
//! The bundle carries the governor, the closed loop it was designed for and (bundles of
//! `refgov design`, tags 46-52) the loop's blocks: the controller `Ac, Bc, Cc, Dc` and the
//! plant model `Ap, Bp, Cp`, checked by the loader to form the closed loop. The runner runs
//! that controller directly ([`controller_from_blocks`]); the plant model must be the rigid
//! body [`SimStage`] simulates (`Ap = [[1, T], [0, 1]]`, `Cp = [1, 0]`, `Bp = [T^2/2M, T/M]`,
//! which gives the model mass).
//!
//! A bundle without the blocks (written before they existed, or by another tool) still runs:
//! the runner then takes the controller back out of the closed loop ([`controller_of`]): for
//! the plant the loop measures (a rigid body with state `[position, velocity]` and
//! `y = position`) and a single-input controller on the error `r - y`,
//!
//! ```text
//! A = [[Ap - Bp Dc Cp, Bp Cc], [-Bc Cp, Ac]],   u = L x + D r,  L = [-Dc Cp, Cc],  D = Dc,
//! ```
//!
//! so `Ac`, `Bc`, `Cc`, `Dc` are read off `A` and `L, D` (the command governor stores them;
//! the scalar governor's first admissible-set row is `L` with `g = D`), `Bp` follows from
//! `Bp Cc` and the model mass from `Bp = [T^2 / (2 M), T / M]` (the provenance's `mass`
//! when it agrees to 1e-9, since it is exact). Every block is checked
//! against that structure to 1e-9 (relative) and a bundle that does not fit is refused with
//! the block that does not.

use std::fmt::Write as _;

use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_core::bundle::{self, tag, AnyGovernor, Kind, View};
use refgov_core::Controller;
use serde_json::{json, Map, Value};

use crate::control::{fault, Loop, LoopConfig, Shaper};
use crate::os::{Grant, RtReport, RtRequest};
use crate::report;
use crate::stage::{SimParams, SimStage};
use crate::stats::Stats;

/// A loaded design: the governor for the loop, the controller and what the report names.
pub struct Design {
    /// The governor, ready for the loop.
    pub shaper: Shaper,
    /// The controller the loop runs.
    pub controller: Controller,
    /// Where it came from: "bundle" (the loop blocks) or "reconstructed" (from the closed loop).
    pub controller_source: &'static str,
    /// The design ID (hex).
    pub id: String,
    /// "scalar" or "command".
    pub kind: &'static str,
    /// "f64" or "f32".
    pub precision: &'static str,
    /// Closed-loop states.
    pub n: usize,
    /// The controller output limit [N].
    pub u_lim: f64,
    /// The sample period [s].
    pub ts: f64,
    /// The controller's model mass [kg] (from `Bp`).
    pub model_mass: f64,
    /// The provenance entries.
    pub provenance: Vec<(String, String)>,
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-9 * scale.abs().max(f64::MIN_POSITIVE)
}

/// The loop's `(Controller, model mass)` from a bundle's closed loop (see the module docs).
pub fn controller_of(view: &View<'_>) -> Result<(Controller, f64), String> {
    let n = view.n();
    if n < 3 {
        return Err(format!(
            "design: {n} closed-loop states; the runner needs a 2-state plant and a controller"
        ));
    }
    let nc = n - 2;
    let reals = |t: u16| -> Vec<f64> {
        view.reals(t)
            .map(|r| r.iter().collect())
            .unwrap_or_default()
    };
    let a = reals(tag::A);
    let b = reals(tag::B);
    let (l, d) = match view.kind() {
        Kind::Command => {
            let extra = reals(tag::CMD_REAL);
            (reals(tag::L), extra.first().copied().unwrap_or(f64::NAN))
        }
        Kind::Scalar => {
            let (h, g, m) = (reals(tag::H), reals(tag::G), reals(tag::M));
            if view.current_rows() == 0 || h.len() < n || g.is_empty() || m.is_empty() {
                return Err(
                    "design: the scalar bundle has no current-sample rows to read u = L x + D r from"
                        .into(),
                );
            }
            // Row 0 is `M_0 L` with `M_0 = 1` over `m_0 = u_lim`; undo any scaling.
            let s = view.u_lim() / m[0];
            (h[..n].iter().map(|v| v * s).collect(), g[0] * s)
        }
    };
    if a.len() != n * n || l.len() != n || !d.is_finite() {
        return Err("design: the closed loop (A, L, D) is incomplete".into());
    }
    let at = |i: usize, j: usize| a[i * n + j];
    let dc = d;
    let cc: Vec<f64> = l[2..].to_vec();
    let scale_l = l.iter().fold(dc.abs(), |m, v| m.max(v.abs()));
    if !(close(l[0], -dc, scale_l) && close(l[1], 0.0, scale_l)) {
        return Err(
            "design: u = L x + D r is not a controller on r - position (L[0] = -D, L[1] = 0)"
                .into(),
        );
    }
    let ac: Vec<f64> = (0..nc * nc).map(|k| at(2 + k / nc, 2 + k % nc)).collect();
    let bc: Vec<f64> = (0..nc).map(|i| -at(2 + i, 0)).collect();
    let scale_c = (2..n).fold(0.0f64, |m, i| m.max(at(i, 0).abs()));
    if (2..n).any(|i| !close(at(i, 1), 0.0, scale_c)) {
        return Err(
            "design: the controller sees the plant's velocity, not only its position".into(),
        );
    }
    if b.len() == n && (0..nc).any(|i| !close(b[2 + i], bc[i], scale_c)) {
        return Err(
            "design: B's controller part differs from -A's (the controller input is not r - y)"
                .into(),
        );
    }
    // Bp from Bp Cc (least squares over the controller columns).
    let cc2: f64 = cc.iter().map(|v| v * v).sum();
    if cc2 == 0.0 {
        return Err("design: the controller's output does not depend on its state (Cc = 0)".into());
    }
    let bp: Vec<f64> = (0..2)
        .map(|i| (0..nc).map(|j| at(i, 2 + j) * cc[j]).sum::<f64>() / cc2)
        .collect();
    let ts = view.ts();
    let mass = ts / bp[1];
    if !(mass.is_finite() && mass > 0.0 && close(bp[0], ts * ts / (2.0 * mass), bp[0])) {
        return Err("design: the plant is not a rigid body under ZOH (Bp != [T^2/2M, T/M])".into());
    }
    let scale_a = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let ap = [
        at(0, 0) + bp[0] * dc,
        at(0, 1),
        at(1, 0) + bp[1] * dc,
        at(1, 1),
    ];
    let rigid = [1.0, ts, 0.0, 1.0];
    if ap
        .iter()
        .zip(rigid)
        .any(|(x, want)| !close(*x, want, scale_a))
    {
        return Err("design: the plant is not a rigid body (Ap != [[1, T], [0, 1]])".into());
    }
    let consistent =
        (0..2).all(|i| (0..nc).all(|j| close(at(i, 2 + j), bp[i] * cc[j], bp[i] * cc[j])));
    if !consistent {
        return Err("design: A's plant-controller block is not Bp Cc".into());
    }
    // The design parameters' mass, when the provenance names one that agrees, is the exact
    // figure (Bp's is rounded by the products that formed A).
    let mass = match view
        .provenance_value("mass")
        .and_then(|v| v.parse::<f64>().ok())
    {
        Some(m) if close(m, mass, mass) => m,
        _ => mass,
    };
    let ctrl = Controller {
        a: DMatrix::from_row_slice(nc, nc, &ac),
        b: DVector::from_row_slice(&bc),
        c: RowDVector::from_row_slice(&cc),
        d: dc,
    };
    Ok((ctrl, mass))
}

/// The loop's `(Controller, model mass)` from a bundle's loop blocks (tags 46-52; the loader
/// checked that they form the closed loop). The plant model must be the rigid body the
/// runner's stage simulates; the mass is the provenance's `mass` when it agrees with
/// `Bp` to 1e-9 (it is exact), else `T / Bp[1]`.
pub fn controller_from_blocks(view: &View<'_>) -> Result<(Controller, f64), String> {
    let reals = |t: u16| -> Vec<f64> {
        view.reals(t)
            .map(|r| r.iter().collect())
            .unwrap_or_default()
    };
    let (ap, bp, cp) = (
        reals(tag::PLANT_A),
        reals(tag::PLANT_B),
        reals(tag::PLANT_C),
    );
    if bp.len() != 2 {
        return Err(format!(
            "design: a {}-state plant model; the runner's stage is a rigid body (2 states)",
            bp.len()
        ));
    }
    let ts = view.ts();
    // An f32 bundle's reals are rounded to binary32 (2^-24 relative each).
    let tol = if view.precision() == bundle::Precision::F32 {
        1e-6
    } else {
        1e-9
    };
    let close =
        |a: f64, b: f64, scale: f64| (a - b).abs() <= tol * scale.abs().max(f64::MIN_POSITIVE);
    let rigid = [1.0, ts, 0.0, 1.0];
    if ap.iter().zip(rigid).any(|(x, want)| !close(*x, want, 1.0)) || cp != [1.0, 0.0] {
        return Err(
            "design: the plant model is not a rigid body (Ap != [[1, T], [0, 1]] or Cp != [1, 0])"
                .into(),
        );
    }
    let mass = ts / bp[1];
    if !(mass.is_finite() && mass > 0.0 && close(bp[0], ts * ts / (2.0 * mass), bp[0])) {
        return Err("design: the plant is not a rigid body under ZOH (Bp != [T^2/2M, T/M])".into());
    }
    let mass = match view
        .provenance_value("mass")
        .and_then(|v| v.parse::<f64>().ok())
    {
        Some(m) if close(m, mass, mass) => m,
        _ => mass,
    };
    let nc = view.controller_states();
    let dc = reals(tag::CTRL_DC).first().copied().unwrap_or(f64::NAN);
    let ctrl = Controller {
        a: DMatrix::from_row_slice(nc, nc, &reals(tag::CTRL_AC)),
        b: DVector::from_row_slice(&reals(tag::CTRL_BC)),
        c: RowDVector::from_row_slice(&reals(tag::CTRL_CC)),
        d: dc,
    };
    Ok((ctrl, mass))
}

/// Loads a bundle: the governor (validated by `refgov_core::bundle::load`) and the controller
/// (the bundle's own blocks, or for a bundle without them the one [`controller_of`] takes out
/// of the closed loop).
pub fn load_design(bytes: &[u8]) -> Result<Design, String> {
    let loaded = bundle::load(bytes).map_err(|e| format!("design: {e}"))?;
    let view = bundle::parse(bytes).map_err(|e| format!("design: {e}"))?;
    let (controller, model_mass) = if view.has_loop_blocks() {
        controller_from_blocks(&view)?
    } else {
        controller_of(&view)?
    };
    let controller_source = if view.has_loop_blocks() {
        "bundle"
    } else {
        "reconstructed"
    };
    let hex = loaded.id.hex();
    let id = String::from_utf8_lossy(&hex[..32]).into_owned();
    let kind = view.kind().name();
    let precision = view.precision().name();
    let n = loaded.governor.n();
    // Each governor's own type in the loop, so the log means what `refgov rt` logs.
    let shaper = match loaded.governor {
        AnyGovernor::Scalar(g) => Shaper::Scalar(g),
        AnyGovernor::Command(g) => Shaper::Command(g),
        g @ AnyGovernor::ScalarF32(..) => Shaper::ScalarF32(g),
    };
    Ok(Design {
        shaper,
        controller,
        controller_source,
        id,
        kind,
        precision,
        n,
        u_lim: view.u_lim(),
        ts: view.ts(),
        model_mass,
        provenance: view
            .provenance()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
    })
}

/// Everything a run is asked to do (the binary's flags).
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Real-time run length [s].
    pub seconds: f64,
    /// "experiment" or "ideal".
    pub stage: String,
    /// The stage's true mass [kg] (default: the design's model mass).
    pub mass: Option<f64>,
    /// Extra stage parameters (`SimParams` field names).
    pub stage_set: Vec<(String, f64)>,
    /// Impulse force [N] and interval [s].
    pub impulse: f64,
    /// See `impulse`.
    pub every: f64,
    /// Loop period [s] (default and only accepted value: the design's sample time).
    pub period: Option<f64>,
    /// Busy-wait before each deadline [us].
    pub spin_us: f64,
    /// PM QoS request [us] (None = none).
    pub dma_latency_us: Option<i32>,
    /// SCHED_FIFO priority (None = none).
    pub fifo: Option<i32>,
    /// mlockall.
    pub mlock: bool,
    /// CPU to pin to (None = no pinning).
    pub cpu: Option<usize>,
    /// Wall-clock periods (false: as fast as possible in simulated time).
    pub realtime: bool,
    /// Also time a 60 s run as fast as possible.
    pub fast: bool,
    /// Lag-compensated velocity estimate.
    pub compensated: bool,
    /// Settling band [m].
    pub tol: f64,
    /// The floor, interleaved.
    pub floor: bool,
    /// Plausibility gate [m].
    pub max_jump: Option<f64>,
    /// Fault injection (0 = never).
    pub lose_frame_every: u64,
    /// See `lose_frame_every`.
    pub glitch_every: u64,
    /// Glitch size [counts].
    pub glitch_counts: f64,
    /// See `lose_frame_every`.
    pub nan_every: u64,
    /// See `lose_frame_every`.
    pub overrun_every: usize,
    /// Injected overrun [us].
    pub overrun_us: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            seconds: 10.0,
            stage: "experiment".into(),
            mass: None,
            stage_set: Vec::new(),
            impulse: 100.0,
            every: 1.0,
            period: None,
            spin_us: 200.0,
            dma_latency_us: Some(0),
            fifo: Some(80),
            mlock: true,
            cpu: Some(last_cpu()),
            realtime: true,
            fast: false,
            compensated: false,
            tol: 1e-6,
            floor: true,
            max_jump: None,
            lose_frame_every: 0,
            glitch_every: 0,
            glitch_counts: 65536.0,
            nan_every: 0,
            overrun_every: 0,
            overrun_us: 2500.0,
        }
    }
}

/// The last CPU (what `refgov rt` pins to by default).
pub fn last_cpu() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get()) - 1
}

/// The stage for a run.
pub fn stage_params(opts: &Options, design: &Design) -> Result<SimParams, String> {
    let mass = opts.mass.unwrap_or(design.model_mass);
    let mut p = match opts.stage.as_str() {
        "experiment" => SimParams::experiment(mass, design.ts),
        "ideal" => SimParams::ideal(mass, design.ts),
        s => {
            return Err(format!(
                "--stage: expected 'experiment' or 'ideal', got {s:?}"
            ))
        }
    };
    for (key, v) in &opts.stage_set {
        let v = *v;
        let int = |name: &str| -> Result<u64, String> {
            if v >= 0.0 && v.fract() == 0.0 && v < 1e15 {
                Ok(v as u64)
            } else {
                Err(format!(
                    "--stage-set {name}: expected a whole number >= 0, got {v}"
                ))
            }
        };
        match key.as_str() {
            "mass" => p.mass = v,
            "viscous" => p.viscous = v,
            "coulomb" => p.coulomb = v,
            "coulomb_velocity" => p.coulomb_velocity = v,
            "gain" => p.gain = v,
            "thrust_limit" => p.thrust_limit = v,
            "ripple" => p.ripple = v,
            "cogging" => p.cogging = v,
            "pitch" => p.pitch = v,
            "ripple_phase" => p.ripple_phase = v,
            "cogging_phase" => p.cogging_phase = v,
            "flex_hz" => p.flex_hz = v,
            "flex_damping" => p.flex_damping = v,
            "flex_gain" => p.flex_gain = v,
            "resolution" => p.resolution = v,
            "noise" => p.noise = v,
            "seed" => p.seed = int("seed")?,
            "delay" => p.delay = v,
            "substeps" => p.substeps = int("substeps")? as usize,
            _ => return Err(format!("--stage-set: unknown stage parameter {key:?}")),
        }
    }
    p.lost_frame_every = opts.lose_frame_every;
    p.glitch_every = opts.glitch_every;
    p.glitch_counts = opts.glitch_counts;
    p.nonfinite_every = opts.nan_every;
    Ok(p)
}

/// The loop, its stage and real-time request for `seconds` of the design.
fn prepare(
    opts: &Options,
    design: &Design,
    seconds: f64,
    realtime: bool,
) -> Result<(Loop, SimStage), String> {
    let ts = design.ts;
    if let Some(p) = opts.period {
        if (p - ts).abs() > 1e-12 {
            return Err(format!(
                "--period: the design's rows hold for its sample time {ts} s, got {p} s"
            ));
        }
    }
    let periods = (seconds / ts).round() as usize;
    let every = (opts.every / ts).round() as usize;
    let mut w = vec![0.0; periods];
    for v in w.iter_mut().step_by(every.max(1)) {
        *v = opts.impulse;
    }
    let cfg = LoopConfig {
        period_ns: (ts * 1e9).round() as i64,
        realtime,
        spin_ns: (opts.spin_us * 1e3).round() as i64,
        velocity_comp: if opts.compensated {
            ts / (2.0 * design.model_mass)
        } else {
            0.0
        },
        max_jump: opts.max_jump,
        overrun_every: opts.overrun_every,
        overrun_ns: (opts.overrun_us * 1e3).round() as i64,
        floor: opts.floor && realtime,
        ..LoopConfig::default()
    };
    let mut shaper = design.shaper.clone();
    reset(&mut shaper);
    let lp = Loop::with_shaper(cfg, &design.controller, Some(shaper), w, vec![0.0; periods])?;
    let stage = SimStage::new(stage_params(opts, design)?).map_err(|e| format!("stage: {e}"))?;
    Ok((lp, stage))
}

/// A fresh copy of the governor: the held reference back at its r0.
fn reset(s: &mut Shaper) {
    // r0 was validated when the bundle was loaded, so the resets cannot fail.
    match s {
        Shaper::Scalar(g) => {
            let r0 = g.options().r0;
            let _ = g.reset(r0);
        }
        Shaper::Command(g) => {
            let r0 = g.options().r0;
            let _ = g.reset(r0);
        }
        Shaper::ScalarF32(g) => {
            if let AnyGovernor::ScalarF32(inner, _) = g {
                let r0 = inner.options().r0;
                let _ = g.reset(r0);
            }
        }
    }
}

fn stats_json(s: &Stats) -> Value {
    json!({
        "min": s.min, "median": s.median, "p99": s.p99, "p999": s.p999, "max": s.max,
        "mean": s.mean, "count": s.count,
    })
}

fn ratio(a: f64, b: f64) -> Value {
    let r = a / b;
    if b > 0.0 && r.is_finite() {
        json!(r)
    } else {
        Value::Null
    }
}

fn grant_json(g: &Grant) -> Value {
    json!({"status": g.name(), "detail": g.detail()})
}

fn opt(v: Option<f64>) -> Value {
    v.map_or(Value::Null, |x| json!(x))
}

/// The control summary as `refgov.rt.control_summary` writes it.
pub fn control_json(c: &report::Control) -> Value {
    let mut m = Map::new();
    m.insert("settling_s".into(), opt(c.settling_s));
    m.insert("settling_true_s".into(), opt(c.settling_true_s));
    m.insert("max_abs_u".into(), json!(c.max_abs_u));
    m.insert("max_abs_u_over_limit".into(), json!(c.max_abs_u_over_limit));
    m.insert("samples_above_limit".into(), json!(c.samples_above_limit));
    m.insert("fallback_samples".into(), json!(c.fallback_samples));
    m.insert("tol_m".into(), json!(c.tol_m));
    m.insert("u_lim_N".into(), json!(c.u_lim_n));
    if let Some(i) = &c.impulses {
        m.insert("impulses".into(), json!(i.impulses));
        m.insert("settled_impulses".into(), json!(i.settled));
        m.insert("settling_median_s".into(), opt(i.settling_median_s));
        m.insert("settling_max_s".into(), opt(i.settling_max_s));
        m.insert(
            "settling_true_median_s".into(),
            opt(i.settling_true_median_s),
        );
        m.insert("settling_true_max_s".into(), opt(i.settling_true_max_s));
    }
    Value::Object(m)
}

/// Steal time per CPU from /proc/stat (ticks).
fn steal_ticks() -> Vec<(String, u64)> {
    let text = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    text.lines()
        .filter(|l| l.starts_with("cpu"))
        .filter_map(|l| {
            let parts: Vec<&str> = l.split_whitespace().collect();
            let v = parts.get(8)?.parse().ok()?;
            Some((parts[0].to_string(), v))
        })
        .collect()
}

fn steal_ms(before: &[(String, u64)], after: &[(String, u64)]) -> Value {
    // SAFETY: sysconf has no preconditions.
    let tck = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    let mut m = Map::new();
    for (k, v) in after {
        if let Some((_, b)) = before.iter().find(|(kb, _)| kb == k) {
            m.insert(k.clone(), json!(v.saturating_sub(*b) as f64 * 1000.0 / tck));
        }
    }
    Value::Object(m)
}

fn load_average() -> Value {
    let mut l = [0.0f64; 3];
    // SAFETY: the array holds the 3 values asked for.
    let got = unsafe { libc::getloadavg(l.as_mut_ptr(), 3) };
    if got == 3 {
        json!(l)
    } else {
        json!([null, null, null])
    }
}

/// The fault counts of a run (the same keys as `refgov rt`'s).
pub fn faults_json(lp: &Loop) -> Value {
    let flags = &lp.log().fault;
    let count = |bit: u8| flags.iter().filter(|&&f| f & bit != 0).count();
    let c = lp.counters();
    json!({
        "lost_frames": count(fault::LOST_FRAME),
        "glitches": count(fault::GLITCH),
        "nonfinite": count(fault::STAGE_NONFINITE),
        "injected_overruns": c.injected_overruns,
        "rejected_nonfinite": c.rejected_nonfinite,
        "rejected_jumps": c.rejected_jumps,
        "resyncs": c.resyncs,
    })
}

/// One finished run: the loop and what the OS granted.
pub struct Outcome {
    /// The loop (log, counters).
    pub lp: Loop,
    /// The real-time settings' grants.
    pub rt: RtReport,
    /// The JSON report.
    pub report: Value,
    /// The printed summary.
    pub text: String,
}

/// Runs the design as `refgov rt` does and builds its report.
pub fn run(opts: &Options, design: &Design, path: &str) -> Result<Outcome, String> {
    if !(opts.seconds.is_finite() && opts.seconds >= 0.01) {
        return Err(format!("--seconds: must be >= 0.01, got {}", opts.seconds));
    }
    if !(opts.spin_us.is_finite() && (0.0..1000.0).contains(&opts.spin_us)) {
        return Err(format!(
            "--spin-us: must be in [0, 1000), got {}",
            opts.spin_us
        ));
    }
    if !(opts.every.is_finite() && opts.every >= 1e-3) {
        return Err(format!("--every: invalid value {}", opts.every));
    }
    if !opts.impulse.is_finite() {
        return Err(format!("--impulse: invalid value {}", opts.impulse));
    }
    let (lp, stage) = prepare(opts, design, opts.seconds, opts.realtime)?;
    let req = RtRequest {
        fifo_priority: opts.fifo,
        lock_memory: opts.mlock,
        cpu: opts.cpu,
        cpu_dma_latency_us: opts.dma_latency_us,
    };
    let steal0 = steal_ticks();
    let (lp, _stage, rt) = crate::control::run_on_thread(lp, stage, req)?;
    let steal = steal_ms(&steal0, &steal_ticks());
    let s = lp.summary();
    let c = s.counters;
    let log = lp.log();
    let ts = design.ts;
    let every = (opts.every / ts).round() as usize;
    let control = report::control(
        &log.y,
        &log.pos_true,
        &log.u,
        &log.status,
        ts,
        design.u_lim,
        opts.tol,
        Some(every.max(1)),
        0,
    );
    let floor = json!({
        "wake_latency_ns": stats_json(&s.floor_latency_ns),
        "misses": c.floor_misses,
        "late_wakeups": c.floor_late_wakeups,
        "samples": c.floor_samples,
        "skipped": c.floor_skipped,
    });
    let (wl, fl) = (&s.wake_latency_ns, &s.floor_latency_ns);
    let floor_ratio = json!({
        "wake_latency_ns": {
            "min": ratio(wl.min, fl.min), "median": ratio(wl.median, fl.median),
            "p99": ratio(wl.p99, fl.p99), "p999": ratio(wl.p999, fl.p999),
            "max": ratio(wl.max, fl.max), "mean": ratio(wl.mean, fl.mean),
        },
        "misses": ratio(c.misses as f64, c.floor_misses as f64),
    });
    let mut rep = Map::new();
    let mut put = |k: &str, v: Value| {
        rep.insert(k.to_string(), v);
    };
    put("method", json!("design"));
    put("stage", json!(opts.stage));
    put("seconds", json!(opts.seconds));
    put("period_s", json!(ts));
    put("spin_us", json!(opts.spin_us));
    put("wake_latency_ns", stats_json(&s.wake_latency_ns));
    put("compute_ns", stats_json(&s.compute_ns));
    put("cycles", json!(c.cycles));
    put("periods", json!(c.periods));
    put("misses", json!(c.misses));
    put("overruns", json!(c.overruns));
    put("late_wakeups", json!(c.late_wakeups));
    put("mean_period_ns", json!(s.mean_period_ns));
    put("wall_s", json!(c.wall_ns as f64 * 1e-9));
    put(
        "rt_settings",
        json!({
            "sched_fifo": grant_json(&rt.fifo),
            "mlockall": grant_json(&rt.lock_memory),
            "cpu_affinity": grant_json(&rt.cpu),
            "timer_slack": grant_json(&rt.timer_slack),
            "cpu_dma_latency": grant_json(&rt.cpu_dma_latency),
        }),
    );
    put("steal_ms", steal.clone());
    put("control", control_json(&control));
    put("load_average", load_average());
    put(
        "design",
        json!({
            "path": path, "id": design.id, "kind": design.kind, "precision": design.precision,
            "n": design.n, "u_lim_N": design.u_lim, "ts_s": ts,
            "model_mass_kg": design.model_mass, "controller": design.controller_source,
            "provenance": Value::Object(design.provenance.iter()
                .map(|(k, v)| (k.clone(), json!(v))).collect()),
        }),
    );
    put("floor", floor);
    put("floor_ratio", floor_ratio);
    put("faults", faults_json(&lp));
    let mut text = String::new();
    let _ = writeln!(
        text,
        "refgov-rt: {} s at {} ms, {} governor {} on the {} stage",
        opts.seconds,
        ts * 1e3,
        design.kind,
        design.id,
        opts.stage
    );
    for (name, g) in [
        ("sched_fifo", &rt.fifo),
        ("mlockall", &rt.lock_memory),
        ("cpu_affinity", &rt.cpu),
        ("timer_slack", &rt.timer_slack),
        ("cpu_dma_latency", &rt.cpu_dma_latency),
    ] {
        let extra = if g.detail().is_empty() {
            String::new()
        } else {
            format!(" ({})", g.detail())
        };
        let _ = writeln!(text, "  {name:15} {}{extra}", g.name());
    }
    let us = |s: &Stats| {
        format!(
            "min {:8.2}  median {:8.2}  p99 {:8.2}  p999 {:8.2}  max {:8.2}",
            s.min / 1e3,
            s.median / 1e3,
            s.p99 / 1e3,
            s.p999 / 1e3,
            s.max / 1e3
        )
    };
    let _ = writeln!(text, "  wake-up latency [us]  {}", us(wl));
    let _ = writeln!(text, "  floor latency   [us]  {}", us(fl));
    let _ = writeln!(text, "  compute time    [us]  {}", us(&s.compute_ns));
    let _ = writeln!(
        text,
        "  cycles {} of {}, misses {} (floor {}), overruns {}, mean period {:.1} ns",
        c.cycles, c.periods, c.misses, c.floor_misses, c.overruns, s.mean_period_ns
    );
    let ms = |v: Option<f64>| v.map_or("not settled".to_string(), |x| format!("{:.1} ms", x * 1e3));
    let med = control
        .impulses
        .as_ref()
        .and_then(|i| i.settling_true_median_s);
    let _ = writeln!(
        text,
        "  settling of the true position: first impulse {}, median {}; max |u| {:.3} N, samples above limit {}",
        ms(control.settling_true_s),
        ms(med.or(control.settling_true_s)),
        control.max_abs_u,
        control.samples_above_limit
    );
    if opts.fast {
        let t0 = std::time::Instant::now();
        let (mut fast, mut st) = prepare(opts, design, 60.0, false)?;
        let fc = fast.run(&mut st);
        let wall = t0.elapsed().as_secs_f64();
        rep.insert(
            "fast_60s".into(),
            json!({"wall_s": wall, "loop_wall_s": fc.wall_ns as f64 * 1e-9}),
        );
        let _ = writeln!(
            text,
            "As fast as possible: 60 s simulated in {:.3} s (loop), {wall:.3} s in all",
            fc.wall_ns as f64 * 1e-9
        );
    }
    Ok(Outcome {
        lp,
        rt,
        report: Value::Object(rep),
        text,
    })
}
