//! The periodic control loop: sensor, velocity estimate, governor, PID, actuator.
//!
//! # Timing
//! Period k starts at the absolute deadline `t_k = t_0 + k T` on `CLOCK_MONOTONIC`. The loop
//! sleeps with `clock_nanosleep(TIMER_ABSTIME)` until `t_k - spin` and busy-waits the last
//! `spin` nanoseconds (optional). Deadlines are computed from `t_0`, never from the previous
//! wake-up, so nothing accumulates: there is no drift however long the run.
//!
//! # Overrun policy (skip, counted)
//! - A cycle that finishes after the start of the next period (`overrun`) does not run that
//!   period late: every period whose start has already passed is *skipped* and the loop waits
//!   for the next deadline in the future.
//! - A wake-up later than a whole period (`late_wakeup`) likewise skips the periods that
//!   passed and runs the cycle of the period it woke in.
//! - A skipped period is a `miss`: it is logged (`executed = 0`, measured signals NaN), the
//!   actuator keeps the last control output (zero-order hold, as a DAC or amplifier does;
//!   the software disturbance of the last cycle is not repeated) and a simulated stage
//!   integrates that period under it. Nothing is ever dropped silently.
//!   The controller and the governor step once per executed cycle; the velocity estimate
//!   divides by the actual time since the last executed cycle.
//!
//! # What the controller sees
//! Only the quantized position. The plant part of the governor's closed-loop state,
//! `x_p`, is reconstructed from the measured position y and the velocity estimate
//! `v = (y_k - y_prev) / dt + c_v u_prev` (the paper's position difference for `c_v = 0`;
//! `c_v = T / (2 M)` removes its half-sample lag for a rigid body under ZOH). A plant model
//! whose states are not `[position, velocity]` maps them with `est_map` (`x_p = E [y, v]`).
//!
//! # Faults (docs/realtime.md)
//! - A measurement that is not finite, or (with [`LoopConfig::max_jump`]) that jumps further
//!   from the constant-velocity prediction than any motion can in one period, is *rejected*:
//!   the cycle uses the prediction `y_last + v_last dt` and the last velocity estimate instead,
//!   so the governor and the controller always get a finite, plausible state. The raw value is
//!   logged in `y`, the flag in `fault`, and the next valid measurement's velocity is taken
//!   over the whole time since the last valid one. After [`MAX_REJECTED`] rejections in a row
//!   the next finite measurement is accepted whatever its jump (the stage really moved).
//! - [`LoopConfig::overrun_every`] injects a cycle whose computation takes
//!   [`LoopConfig::overrun_ns`] (busy-wait before the actuator write; in simulated time the
//!   periods it covers are skipped as a real-time run would). The overrun policy above handles
//!   it: the period grid is kept, every skipped period is logged.
//! - A lost sensor frame (the stage repeats the last position) cannot be told from a stage at
//!   rest; the velocity estimate is 0 for that sample and catches up at the next one.
//!
//! # The machine's floor
//! With [`LoopConfig::floor`] (real time only), the same thread also measures the timing
//! loop with no work, interleaved: after each cycle it sleeps (the same sleep and spin) to the
//! half-period instant `t_k + T/2` and logs that wake-up's latency. The floor and the loop thus
//! see the same CPU, scheduler and host at the same time, 0.5 ms apart. An instant the
//! cycle's computation was still running at is not sampled (counted as skipped).
//!
//! # Allocation
//! [`Loop::new`] allocates and touches every buffer; [`Loop::run`] does not allocate (tested
//! with a counting allocator).

use refgov_core::bundle::AnyGovernor;
use refgov_core::command::CommandGovernor;
use refgov_core::{Controller, Governor};

use crate::os;
use crate::stage::Stage;
use crate::stats::Stats;

/// Loop settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopConfig {
    /// Control period T [ns].
    pub period_ns: i64,
    /// Wall-clock periods (`true`) or as fast as possible in simulated time (`false`).
    pub realtime: bool,
    /// Busy-wait before each deadline [ns] (0 = sleep only).
    pub spin_ns: i64,
    /// Software saturation of the controller output at +-u_sat [N] (Conventional 2).
    pub u_sat: Option<f64>,
    /// Back-calculation anti-windup gain (n_c): `x_c+ += k_aw (u - u_cmd)`.
    pub aw_gain: Option<Vec<f64>>,
    /// Conditional integration: hold x_c while saturated and the error pushes further.
    pub conditional: bool,
    /// Velocity-estimate compensation `c_v` [s/kg] (0 = the plain position difference).
    pub velocity_comp: f64,
    /// `E` (n_p x 2, row-major): `x_p = E [y, v]`. `None` = identity (n_p = 2).
    pub est_map: Option<Vec<f64>>,
    /// Plausibility gate [m]: a measurement further than this from the constant-velocity
    /// prediction is rejected (a glitch). `None` = only non-finite values are rejected.
    pub max_jump: Option<f64>,
    /// Inject a computation overrun every this many executed cycles (0 = never).
    pub overrun_every: usize,
    /// Length of an injected overrun's computation [ns].
    pub overrun_ns: i64,
    /// Measure the machine's floor interleaved with the loop (real time only).
    pub floor: bool,
}

/// Rejections in a row after which the next finite measurement is accepted.
pub const MAX_REJECTED: u32 = 3;

/// Bits of [`Log::fault`].
pub mod fault {
    /// The loop rejected a non-finite measurement.
    pub const NONFINITE: u8 = 1;
    /// The loop rejected a measurement that jumped further than `max_jump`.
    pub const JUMP: u8 = 2;
    /// The loop accepted a measurement after [`super::MAX_REJECTED`] rejections in a row.
    pub const RESYNC: u8 = 4;
    /// This cycle's computation was made to overrun (injected).
    pub const OVERRUN: u8 = 8;
    /// The stage repeated the last position (lost frame, injected by the stage).
    pub const LOST_FRAME: u8 = 16;
    /// The stage added a glitch to the position (injected by the stage).
    pub const GLITCH: u8 = 32;
    /// The stage returned a non-finite position (injected by the stage).
    pub const STAGE_NONFINITE: u8 = 64;
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            period_ns: 1_000_000,
            realtime: false,
            spin_ns: 0,
            u_sat: None,
            aw_gain: None,
            conditional: false,
            velocity_comp: 0.0,
            est_map: None,
            max_jump: None,
            overrun_every: 0,
            overrun_ns: 0,
            floor: false,
        }
    }
}

/// Every logged signal, one entry per period (preallocated).
#[derive(Debug, Clone, Default)]
pub struct Log {
    /// Measured position [m] (NaN for a skipped period).
    pub y: Vec<f64>,
    /// Velocity estimate [m/s] (NaN when skipped).
    pub v_est: Vec<f64>,
    /// Applied reference [m] (NaN when skipped).
    pub r: Vec<f64>,
    /// Governor alpha (1 without a governor; the Newton iterations used for the command
    /// governor; NaN when skipped).
    pub alpha: Vec<f64>,
    /// Unconstrained MPC reference [m] (r* without a governor; the plan's terminal reference
    /// r_c for the command governor; NaN when skipped).
    pub r_opt: Vec<f64>,
    /// Governor status code (scalar: 0 admissible, 1 fallback, 2 invalid input,
    /// 3 inadmissible; command: 0 converged, 1 budget, 2 stalled, 3 invalid input;
    /// 255 when skipped).
    pub status: Vec<u8>,
    /// Controller output before the software saturation [N] (held value when skipped).
    pub u_cmd: Vec<f64>,
    /// Controller output after the software saturation [N] (held value when skipped).
    pub u: Vec<f64>,
    /// Software disturbance added to the command [N] (0 when skipped).
    pub w: Vec<f64>,
    /// True position at the sample [m] (simulation only, NaN otherwise).
    pub pos_true: Vec<f64>,
    /// True velocity at the sample [m/s] (simulation only, NaN otherwise).
    pub vel_true: Vec<f64>,
    /// Wake-up latency [ns]: actual minus scheduled start (0 in fast mode, -1 when skipped).
    pub latency_ns: Vec<i64>,
    /// Compute time [ns] from wake-up to the actuator write (-1 when skipped).
    pub compute_ns: Vec<i64>,
    /// 1 if the period's cycle ran, 0 if it was skipped.
    pub executed: Vec<u8>,
    /// Fault flags of the period (bits of [`fault`]; 0 = none).
    pub fault: Vec<u8>,
    /// The floor's wake-up latency at `t_k + T/2` [ns] (-1 when not measured).
    pub floor_latency_ns: Vec<i64>,
}

impl Log {
    fn new(n: usize) -> Self {
        let f = |v: f64| {
            let mut b = vec![v; n];
            os::prefault(&mut b, v);
            b
        };
        let i = |v: i64| {
            let mut b = vec![v; n];
            os::prefault(&mut b, v);
            b
        };
        let u = |v: u8| {
            let mut b = vec![v; n];
            os::prefault(&mut b, v);
            b
        };
        Self {
            y: f(f64::NAN),
            v_est: f(f64::NAN),
            r: f(f64::NAN),
            alpha: f(f64::NAN),
            r_opt: f(f64::NAN),
            status: u(255),
            u_cmd: f(f64::NAN),
            u: f(f64::NAN),
            w: f(f64::NAN),
            pos_true: f(f64::NAN),
            vel_true: f(f64::NAN),
            latency_ns: i(-1),
            compute_ns: i(-1),
            executed: u(0),
            fault: u(0),
            floor_latency_ns: i(-1),
        }
    }
}

/// Counters of one run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Counters {
    /// Periods in the run.
    pub periods: usize,
    /// Cycles executed.
    pub cycles: usize,
    /// Periods skipped (missed deadlines).
    pub misses: usize,
    /// Cycles that finished after the start of the next period.
    pub overruns: usize,
    /// Wake-ups later than one whole period.
    pub late_wakeups: usize,
    /// Wall-clock duration of the run [ns].
    pub wall_ns: i64,
    /// Scheduled start `t_0` [ns, CLOCK_MONOTONIC] (real time), else the start time.
    pub t0_ns: i64,
    /// Non-finite measurements the loop rejected.
    pub rejected_nonfinite: usize,
    /// Measurements the loop rejected for jumping further than `max_jump`.
    pub rejected_jumps: usize,
    /// Measurements accepted after `MAX_REJECTED` rejections in a row.
    pub resyncs: usize,
    /// Injected computation overruns.
    pub injected_overruns: usize,
    /// Floor samples taken.
    pub floor_samples: usize,
    /// Floor periods missed: a floor wake-up later than a whole period counts the periods it
    /// passed, as a late wake-up of the loop does.
    pub floor_misses: usize,
    /// Floor wake-ups later than one whole period.
    pub floor_late_wakeups: usize,
    /// Floor samples not taken because the cycle's computation (an injected overrun or
    /// its own work) was still running at the floor's instant.
    pub floor_skipped: usize,
}

/// The timing summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Counters.
    pub counters: Counters,
    /// Wake-up latency over executed cycles [ns].
    pub wake_latency_ns: Stats,
    /// Compute time over executed cycles [ns].
    pub compute_ns: Stats,
    /// Mean period between the first and last executed wake-ups [ns] (drift check).
    pub mean_period_ns: f64,
    /// The floor's wake-up latency [ns] (count 0 without a floor).
    pub floor_latency_ns: Stats,
}

/// The discrete controller block, laid out for the loop (row-major, no allocation per step).
#[derive(Debug, Clone)]
struct Pid {
    n: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: f64,
    x: Vec<f64>,
    next: Vec<f64>,
}

impl Pid {
    fn new(ctrl: &Controller) -> Result<Self, String> {
        let n = ctrl.a.nrows();
        if n == 0 || ctrl.a.ncols() != n || ctrl.b.len() != n || ctrl.c.len() != n {
            return Err("controller: inconsistent (ac, bc, cc) shapes".into());
        }
        let a: Vec<f64> = (0..n * n).map(|k| ctrl.a[(k / n, k % n)]).collect();
        let b: Vec<f64> = ctrl.b.iter().copied().collect();
        let c: Vec<f64> = ctrl.c.iter().copied().collect();
        if !a
            .iter()
            .chain(&b)
            .chain(&c)
            .chain([&ctrl.d])
            .all(|v| v.is_finite())
        {
            return Err("controller: contains NaN or infinity".into());
        }
        Ok(Self {
            n,
            a,
            b,
            c,
            d: ctrl.d,
            x: vec![0.0; n],
            next: vec![0.0; n],
        })
    }

    #[inline]
    fn output(&self, e: f64) -> f64 {
        self.c.iter().zip(&self.x).map(|(c, x)| c * x).sum::<f64>() + self.d * e
    }

    #[inline]
    fn update(&mut self, e: f64, aw: Option<(&[f64], f64)>) {
        let n = self.n;
        for i in 0..n {
            let row = &self.a[i * n..(i + 1) * n];
            let mut acc = self.b[i] * e;
            for (aij, xj) in row.iter().zip(&self.x) {
                acc += aij * xj;
            }
            if let Some((k, du)) = aw {
                acc += k[i] * du;
            }
            self.next[i] = acc;
        }
        core::mem::swap(&mut self.x, &mut self.next);
    }
}

/// The reference shaper the loop steps each cycle: either governor of `refgov-core`.
/// An enum rather than a trait object so the loop stays monomorphic and allocation-free.
// One instance per loop, so the variants' size difference costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Shaper {
    /// The paper's scalar reference governor.
    Scalar(Governor),
    /// The planned command governor (`refgov_core::command`).
    Command(CommandGovernor),
    /// The scalar governor in single precision (an f32 bundle: `AnyGovernor::ScalarF32`),
    /// stepped through `AnyGovernor::step`: the state and r* rounded to f32 (the rounding its
    /// certification covers), the decision widened exactly; logged as the scalar governor.
    ScalarF32(AnyGovernor),
}

impl From<Governor> for Shaper {
    fn from(g: Governor) -> Self {
        Self::Scalar(g)
    }
}

impl From<CommandGovernor> for Shaper {
    fn from(g: CommandGovernor) -> Self {
        Self::Command(g)
    }
}

impl Shaper {
    /// Closed-loop state dimension the governor expects.
    pub fn n(&self) -> usize {
        match self {
            Self::Scalar(g) => g.n(),
            Self::Command(g) => g.n(),
            Self::ScalarF32(g) => g.n(),
        }
    }

    /// One step: `(r, alpha, r_opt, status)` as logged (see [`Log`] for the command
    /// governor's meaning of alpha, r_opt and status).
    #[inline]
    pub fn step(&mut self, x: &[f64], r_star: f64) -> (f64, f64, f64, u8) {
        match self {
            Self::Scalar(g) => {
                let d = g.step(x, r_star);
                (d.r, d.alpha, d.r_opt, d.status as u8)
            }
            Self::Command(g) => {
                let d = g.step(x, r_star);
                (d.r, f64::from(d.iterations), d.r_c, d.status as u8)
            }
            Self::ScalarF32(g) => {
                let d = g.step(x, r_star);
                // Scalar status codes 0..=3.
                (d.r, d.alpha, d.r_opt, d.status as u8)
            }
        }
    }
}

/// A prepared run: configuration, controller, optional governor, inputs and the log.
pub struct Loop {
    cfg: LoopConfig,
    pid: Pid,
    governor: Option<Shaper>,
    np: usize,
    est: Vec<f64>,
    w: Vec<f64>,
    r_star: Vec<f64>,
    x: Vec<f64>,
    log: Log,
    counters: Counters,
}

impl Loop {
    /// Prepares a run of `w.len()` periods. `w`: software disturbance [N] added to the
    /// actuator command in each period (the paper injects its impulse this way); `r_star`:
    /// original reference per period [m]. `governor = None`: r = r* (Conventional 1, 2).
    pub fn new(
        cfg: LoopConfig,
        controller: &Controller,
        governor: Option<Governor>,
        w: Vec<f64>,
        r_star: Vec<f64>,
    ) -> Result<Self, String> {
        Self::with_shaper(cfg, controller, governor.map(Shaper::Scalar), w, r_star)
    }

    /// As [`Loop::new`], with either governor (`Shaper::Scalar` or `Shaper::Command`).
    pub fn with_shaper(
        cfg: LoopConfig,
        controller: &Controller,
        governor: Option<Shaper>,
        w: Vec<f64>,
        r_star: Vec<f64>,
    ) -> Result<Self, String> {
        if cfg.period_ns <= 0 {
            return Err(format!(
                "period: must be positive, got {} ns",
                cfg.period_ns
            ));
        }
        if cfg.spin_ns < 0 || cfg.spin_ns >= cfg.period_ns {
            return Err(format!(
                "spin: must be in [0, period), got {} ns",
                cfg.spin_ns
            ));
        }
        if r_star.len() != w.len() {
            return Err(format!(
                "r_star: expected {} entries (one per period, as w), got {}",
                w.len(),
                r_star.len()
            ));
        }
        if !w.iter().chain(&r_star).all(|v| v.is_finite()) {
            return Err("w, r_star: must be finite".into());
        }
        if let Some(u) = cfg.u_sat {
            if !(u.is_finite() && u > 0.0) {
                return Err(format!("u_sat: must be finite and positive, got {u}"));
            }
        }
        if !cfg.velocity_comp.is_finite() {
            return Err("velocity_comp: must be finite".into());
        }
        if let Some(j) = cfg.max_jump {
            if !(j.is_finite() && j > 0.0) {
                return Err(format!("max_jump: must be finite and positive, got {j}"));
            }
        }
        if cfg.overrun_every > 0 && !(0..=10_000_000_000).contains(&cfg.overrun_ns) {
            return Err(format!(
                "overrun: must last 0 to 10 s, got {} ns",
                cfg.overrun_ns
            ));
        }
        let pid = Pid::new(controller)?;
        if let Some(k) = &cfg.aw_gain {
            if k.len() != pid.n || !k.iter().all(|v| v.is_finite()) {
                return Err(format!("aw_gain: expected {} finite entries", pid.n));
            }
        }
        let est = match &cfg.est_map {
            None => vec![1.0, 0.0, 0.0, 1.0],
            Some(e) => {
                if e.is_empty() || e.len() % 2 != 0 || !e.iter().all(|v| v.is_finite()) {
                    return Err("est_map: must be a finite (n_p, 2) matrix".into());
                }
                e.clone()
            }
        };
        let np = est.len() / 2;
        if let Some(g) = &governor {
            if g.n() != np + pid.n {
                return Err(format!(
                    "governor: has {} states, the loop has n_p + n_c = {} + {}",
                    g.n(),
                    np,
                    pid.n
                ));
            }
        }
        let n = w.len();
        Ok(Self {
            x: vec![0.0; np + pid.n],
            log: Log::new(n),
            counters: Counters {
                periods: n,
                ..Counters::default()
            },
            cfg,
            pid,
            governor,
            np,
            est,
            w,
            r_star,
        })
    }

    /// The log (valid after [`Loop::run`]).
    pub fn log(&self) -> &Log {
        &self.log
    }

    /// Takes the log out (leaves an empty one).
    pub fn take_log(&mut self) -> Log {
        core::mem::take(&mut self.log)
    }

    /// The counters of the last run.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The configuration.
    pub fn config(&self) -> &LoopConfig {
        &self.cfg
    }

    /// Logs period p as skipped and lets it pass on the stage under the held output.
    #[inline]
    fn skip<S: Stage + ?Sized>(&mut self, p: usize, stage: &mut S, held: (f64, f64)) {
        let log = &mut self.log;
        if let Some((pos, vel)) = stage.truth() {
            log.pos_true[p] = pos;
            log.vel_true[p] = vel;
        }
        log.u_cmd[p] = held.0;
        log.u[p] = held.1;
        log.w[p] = 0.0;
        log.executed[p] = 0;
        self.counters.misses += 1;
        // The actuator holds the last control output; a one-period software disturbance
        // written with it is not repeated.
        stage.write_force(held.1);
        stage.elapse();
    }

    /// Runs every period against the stage. Does not allocate.
    pub fn run<S: Stage + ?Sized>(&mut self, stage: &mut S) -> Counters {
        let n = self.w.len();
        let period = self.cfg.period_ns;
        let spin = self.cfg.spin_ns;
        let realtime = self.cfg.realtime;
        let floor = self.cfg.floor && realtime;
        let np = self.np;
        let start = os::now_ns();
        // Two periods of lead-in so that the first deadline is in the future.
        let t0 = if realtime { start + 2 * period } else { start };
        self.counters = Counters {
            periods: n,
            t0_ns: t0,
            ..Counters::default()
        };
        // (period, y, v) of the last valid measurement.
        let mut prev: Option<(usize, f64, f64)> = None;
        let mut rejected_in_a_row = 0u32;
        let mut held = (0.0, 0.0); // (u_cmd, u) last written
        let aw = self.cfg.aw_gain.take();
        let mut k = 0usize;
        while k < n {
            let wake = if realtime {
                let deadline = t0 + k as i64 * period;
                let wake = wait_until(deadline, spin);
                let j = ((wake - t0) / period) as usize;
                if j > k {
                    self.counters.late_wakeups += 1;
                    let upto = j.min(n);
                    for p in k..upto {
                        self.skip(p, stage, held);
                    }
                    k = upto;
                    if k >= n {
                        break;
                    }
                }
                wake
            } else {
                os::now_ns()
            };

            // --- the cycle: what a real controller does ---
            let raw = stage.read_position();
            let mut flags = stage.fault();
            // Check the measurement; a rejected one is replaced by the prediction.
            let (y, v) = match prev {
                Some((kp, yp, vp)) => {
                    let dt = (k - kp) as f64 * period as f64 * 1e-9;
                    let predicted = yp + vp * dt;
                    let bad = if !raw.is_finite() {
                        fault::NONFINITE
                    } else {
                        match self.cfg.max_jump {
                            Some(j) if (raw - predicted).abs() > j => fault::JUMP,
                            _ => 0,
                        }
                    };
                    if bad == fault::JUMP && rejected_in_a_row >= MAX_REJECTED {
                        // The stage really moved: follow it.
                        flags |= fault::RESYNC;
                        self.counters.resyncs += 1;
                        rejected_in_a_row = 0;
                        (raw, (raw - yp) / dt + self.cfg.velocity_comp * held.1)
                    } else if bad != 0 {
                        flags |= bad;
                        rejected_in_a_row += 1;
                        (predicted, vp)
                    } else {
                        rejected_in_a_row = 0;
                        (raw, (raw - yp) / dt + self.cfg.velocity_comp * held.1)
                    }
                }
                None if raw.is_finite() => (raw, 0.0),
                None => {
                    // No valid measurement yet: the stage is where the loop starts it.
                    flags |= fault::NONFINITE;
                    (0.0, 0.0)
                }
            };
            if flags & fault::NONFINITE != 0 {
                self.counters.rejected_nonfinite += 1;
            } else if flags & fault::JUMP != 0 {
                self.counters.rejected_jumps += 1;
            }
            for i in 0..np {
                self.x[i] = self.est[2 * i] * y + self.est[2 * i + 1] * v;
            }
            self.x[np..].copy_from_slice(&self.pid.x);
            let r_star = self.r_star[k];
            let (r, alpha, r_opt, status) = match self.governor.as_mut() {
                Some(g) => g.step(&self.x, r_star),
                None => (r_star, 1.0, r_star, 0),
            };
            let e = r - y;
            let u_cmd = self.pid.output(e);
            let u = match self.cfg.u_sat {
                Some(lim) => u_cmd.clamp(-lim, lim),
                None => u_cmd,
            };
            let saturated = u != u_cmd;
            if self.cfg.conditional && saturated && e * u_cmd > 0.0 {
                // Conditional integration: the controller state is held.
            } else {
                self.pid.update(e, aw.as_deref().map(|k| (k, u - u_cmd)));
            }
            let overrun = self.cfg.overrun_every > 0
                && (self.counters.cycles + 1) % self.cfg.overrun_every == 0;
            if overrun {
                flags |= fault::OVERRUN;
                self.counters.injected_overruns += 1;
                if realtime {
                    os::spin_until(wake + self.cfg.overrun_ns);
                }
            }
            let wk = self.w[k];
            stage.write_force(u + wk);
            let done = os::now_ns();
            // --- end of the cycle ---

            if flags & (fault::NONFINITE | fault::JUMP) == 0 {
                prev = Some((k, y, v));
            }
            let log = &mut self.log;
            log.y[k] = raw;
            log.v_est[k] = v;
            log.r[k] = r;
            log.alpha[k] = alpha;
            log.r_opt[k] = r_opt;
            log.status[k] = status;
            log.u_cmd[k] = u_cmd;
            log.u[k] = u;
            log.w[k] = wk;
            log.fault[k] = flags;
            if let Some((pos, vel)) = stage.truth() {
                log.pos_true[k] = pos;
                log.vel_true[k] = vel;
            }
            log.latency_ns[k] = if realtime {
                wake - (t0 + k as i64 * period)
            } else {
                0
            };
            log.compute_ns[k] = done - wake;
            log.executed[k] = 1;
            self.counters.cycles += 1;
            held = (u_cmd, u);
            stage.elapse();
            let this = k;
            k += 1;

            if realtime && k < n {
                let now = os::now_ns();
                if now >= t0 + k as i64 * period {
                    // Overrun: skip every period that has already started.
                    self.counters.overruns += 1;
                    let j = (((now - t0) / period) as usize + 1).min(n);
                    for p in k..j {
                        self.skip(p, stage, held);
                    }
                    k = j;
                }
            } else if overrun && k < n {
                // Simulated time: the periods the computation covers are skipped, as the
                // real-time overrun policy does.
                self.counters.overruns += 1;
                let j = (k + (self.cfg.overrun_ns / period) as usize).min(n);
                for p in k..j {
                    self.skip(p, stage, held);
                }
                k = j;
            }
            if floor {
                self.floor_sample(this, t0, done, overrun);
            }
        }
        self.cfg.aw_gain = aw;
        self.counters.wall_ns = os::now_ns() - start;
        self.counters
    }

    /// The floor's sample of period `k`: the same wait, with no work, to `t_k + T/2`.
    /// `done`: when the cycle's computation ended.
    #[inline]
    fn floor_sample(&mut self, k: usize, t0: i64, done: i64, overrun: bool) {
        let period = self.cfg.period_ns;
        let deadline = t0 + k as i64 * period + period / 2;
        if overrun || done >= deadline {
            // The cycle's own computation (injected or not) covered the instant: that is
            // the loop's figure (compute_ns, overruns), not a measurement of the machine.
            self.counters.floor_skipped += 1;
            return;
        }
        // A deadline that passed after the computation (the thread was kept off the CPU)
        // is a late wake-up like any other.
        let wake = wait_until(deadline, self.cfg.spin_ns);
        let late = wake - deadline;
        self.log.floor_latency_ns[k] = late;
        self.counters.floor_samples += 1;
        if late >= period {
            self.counters.floor_late_wakeups += 1;
            self.counters.floor_misses += (late / period) as usize;
        }
    }

    /// The timing summary of the last run (allocates).
    pub fn summary(&self) -> Summary {
        let log = &self.log;
        let ran = || (0..log.executed.len()).filter(|&k| log.executed[k] == 1);
        let wake = Stats::of(ran().map(|k| log.latency_ns[k] as f64));
        let compute = Stats::of(ran().map(|k| log.compute_ns[k] as f64));
        let (first, last) = (ran().next(), ran().next_back());
        let mean_period_ns = match (first, last) {
            (Some(a), Some(b)) if b > a && self.cfg.realtime => {
                let ta = log.latency_ns[a] + a as i64 * self.cfg.period_ns;
                let tb = log.latency_ns[b] + b as i64 * self.cfg.period_ns;
                (tb - ta) as f64 / (b - a) as f64
            }
            _ => f64::NAN,
        };
        let floor = Stats::of(
            log.floor_latency_ns
                .iter()
                .filter(|&&v| v >= 0)
                .map(|&v| v as f64),
        );
        Summary {
            counters: self.counters,
            wake_latency_ns: wake,
            compute_ns: compute,
            mean_period_ns,
            floor_latency_ns: floor,
        }
    }
}

/// Sleeps until `deadline - spin`, busy-waits the rest; returns the wake-up time.
#[inline]
fn wait_until(deadline: i64, spin: i64) -> i64 {
    if spin > 0 {
        os::sleep_until(deadline - spin);
        os::spin_until(deadline)
    } else {
        os::sleep_until(deadline);
        os::now_ns()
    }
}

/// Runs a prepared loop on its own thread with the requested real-time settings (which end
/// with the thread; memory locking is undone). Returns the loop, the stage and what was
/// granted.
pub fn run_on_thread<S: Stage + 'static>(
    mut lp: Loop,
    mut stage: S,
    req: os::RtRequest,
) -> Result<(Loop, S, os::RtReport), String> {
    let handle = std::thread::Builder::new()
        .name("refgov-rt".into())
        .stack_size(1 << 20)
        .spawn(move || {
            let report = os::apply(&req, lp.cfg.realtime);
            os::prefault_stack();
            lp.run(&mut stage);
            os::release(&report);
            let mut report = report;
            report.qos_fd = -1;
            (lp, stage, report)
        })
        .map_err(|e| format!("cannot start the loop thread: {e}"))?;
    handle
        .join()
        .map_err(|_| "the loop thread panicked".to_string())
}
