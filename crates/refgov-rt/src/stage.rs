//! The plant the loop talks to, behind [`Stage`], and a simulated linear-motor stage.
//!
//! [`Stage`] is what a hardware driver would implement: read the encoder, write the force
//! command, and (for a simulation only) let one control period of physical time pass.
//!
//! [`SimStage`] is a linear-motor stage on an air guide:
//! - a rigid mass `M` (true mass, may differ from the controller's model) with viscous friction
//!   `c v`, plus an optional flexible mode seen by the encoder
//!   (`y = p + q`, `q'' + 2 zeta w q' + w^2 q = k_m F / M`, so
//!   `P(s) = 1/(M s^2) + k_m/(M (s^2 + 2 zeta w s + w^2))` without friction);
//! - the motor force `F = sat(gain u) (1 + e_r sin(2 pi p / pitch + phi))
//!   + a_c sin(2 pi p / pitch + phi_c) - F_c tanh(v / v_c)`: thrust limit, force-constant
//!   mismatch `gain`, force-constant ripple `e_r`, cogging `a_c` and a smoothed Coulomb friction
//!   `F_c` (the tanh keeps the explicit sub-step integration stable near v = 0);
//! - an encoder with resolution `res` (rounding to the nearest count), optional Gaussian noise
//!   (deterministic PRNG) added before quantization, and an optional computation delay
//!   `d T` (0 <= d <= 1): the force written in period k acts from `t_k + d T`, the previous
//!   one before (d = 1: a whole sample late).
//!
//! Faults (each off by default, each counted): every `lost_frame_every`-th read repeats the
//! last position returned (a lost fieldbus frame), every `glitch_every`-th read is off by
//! `glitch_counts` encoder counts for that one sample, every `nonfinite_every`-th read is NaN.
//! [`Stage::fault`] tells the loop which one the last read carried (for its log only).
//!
//! Integration: the linear part (mass, viscous friction, flexible mode) is propagated exactly
//! by its zero-order-hold matrices over the two segments of a period (before and after the
//! delayed write); the nonlinear forces are evaluated at the start of each of `substeps`
//! sub-steps per segment and held over it. With every non-ideality off there is one sub-step and
//! the stage is exactly the ZOH-sampled `1/(M s^2)` (tested to 1e-12).

use nalgebra::{DMatrix, DVector};

/// A single-axis stage as the control loop sees it. A hardware driver implements the first two
/// methods on its encoder and amplifier and leaves [`Stage::elapse`] empty: physical time
/// passes by itself.
pub trait Stage: Send {
    /// Samples the position sensor [m].
    fn read_position(&mut self) -> f64;
    /// Commands the actuator force [N]; it is held until the next write (zero-order hold).
    fn write_force(&mut self, force: f64);
    /// One control period of physical time passes (called once per period, after the write of
    /// that period, or alone for a period whose cycle was skipped). Hardware: nothing to do.
    fn elapse(&mut self) {}
    /// For logging only, never fed to the controller: the true position [m] and velocity
    /// [m/s], when known (simulation).
    fn truth(&self) -> Option<(f64, f64)> {
        None
    }
    /// For logging only, never fed to the controller: the fault a simulation injected into
    /// the last [`Stage::read_position`] (a bit of `control::fault`, 0 = none).
    fn fault(&self) -> u8 {
        0
    }
}

/// Parameters of [`SimStage`] (SI units). [`SimParams::ideal`] turns every non-ideality off.
#[derive(Debug, Clone, PartialEq)]
pub struct SimParams {
    /// Control period [s] (the length of one [`Stage::elapse`]).
    pub period: f64,
    /// True moving mass [kg].
    pub mass: f64,
    /// Viscous friction [N s/m].
    pub viscous: f64,
    /// Coulomb friction force [N].
    pub coulomb: f64,
    /// Velocity scale of the smoothed Coulomb friction `tanh(v / v_c)` [m/s].
    pub coulomb_velocity: f64,
    /// Actuator force per commanded newton (force-constant mismatch), dimensionless.
    pub gain: f64,
    /// Thrust limit [N] on `gain * command` (`f64::INFINITY` = none).
    pub thrust_limit: f64,
    /// Relative force-constant ripple `e_r` (dimensionless).
    pub ripple: f64,
    /// Cogging force amplitude `a_c` [N].
    pub cogging: f64,
    /// Magnet pitch of ripple and cogging [m].
    pub pitch: f64,
    /// Phase of the force-constant ripple [rad].
    pub ripple_phase: f64,
    /// Phase of the cogging force [rad].
    pub cogging_phase: f64,
    /// Flexible mode frequency [Hz] (0 = no flexible mode).
    pub flex_hz: f64,
    /// Flexible mode damping ratio.
    pub flex_damping: f64,
    /// Flexible mode gain `k_m` (dimensionless, relative to the rigid body).
    pub flex_gain: f64,
    /// Encoder resolution [m] (0 = no quantization).
    pub resolution: f64,
    /// Standard deviation of the sensor noise [m] (0 = none).
    pub noise: f64,
    /// Seed of the noise generator.
    pub seed: u64,
    /// Computation delay as a fraction d of the period (0..=1): the force written in period
    /// k acts from `t_k + d T` (1 = one whole sample).
    pub delay: f64,
    /// Sub-steps per period for the nonlinear forces (0 = automatic: 1 if there are none,
    /// else 20).
    pub substeps: usize,
    /// Initial position [m] and velocity [m/s] of the rigid body.
    pub initial: (f64, f64),
    /// Every this many reads, the last position is repeated (lost frame; 0 = never).
    pub lost_frame_every: u64,
    /// Every this many reads, the position is off by `glitch_counts` counts (0 = never).
    pub glitch_every: u64,
    /// Size of a glitch in encoder counts (of `resolution`, or of 1 nm without quantization).
    pub glitch_counts: f64,
    /// Every this many reads, the position is NaN (0 = never).
    pub nonfinite_every: u64,
}

impl SimParams {
    /// The ideal stage: rigid mass `mass`, period `period`, nothing else.
    pub fn ideal(mass: f64, period: f64) -> Self {
        Self {
            period,
            mass,
            viscous: 0.0,
            coulomb: 0.0,
            coulomb_velocity: 1e-5,
            gain: 1.0,
            thrust_limit: f64::INFINITY,
            ripple: 0.0,
            cogging: 0.0,
            pitch: 0.016,
            ripple_phase: 0.0,
            cogging_phase: 0.0,
            flex_hz: 0.0,
            flex_damping: 0.02,
            flex_gain: 0.0,
            resolution: 0.0,
            noise: 0.0,
            seed: 1,
            delay: 0.0,
            substeps: 0,
            initial: (0.0, 0.0),
            lost_frame_every: 0,
            glitch_every: 0,
            glitch_counts: 65536.0,
            nonfinite_every: 0,
        }
    }

    /// The emulated experiment's stage (docs/realtime.md): a plausible 14 kg air-guided
    /// linear-motor stage with a 1 nm encoder (`refgov.stage.StageParams.experiment` reads
    /// these values from here).
    pub fn experiment(mass: f64, period: f64) -> Self {
        Self {
            viscous: 2.0,
            coulomb: 0.02,
            gain: 0.97,
            thrust_limit: 300.0,
            ripple: 0.01,
            cogging: 0.05,
            pitch: 0.032,
            ripple_phase: 0.3,
            cogging_phase: 1.1,
            flex_hz: 320.0,
            flex_damping: 0.03,
            flex_gain: 0.03,
            resolution: 1e-9,
            noise: 0.5e-9,
            delay: 0.1,
            ..Self::ideal(mass, period)
        }
    }

    fn has_nonlinear_force(&self) -> bool {
        self.coulomb != 0.0 || self.ripple != 0.0 || self.cogging != 0.0
    }

    fn check(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name}: must be finite and positive, got {v}"))
            }
        };
        let nonneg = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(format!("{name}: must be finite and >= 0, got {v}"))
            }
        };
        pos("period", self.period)?;
        pos("mass", self.mass)?;
        pos("gain", self.gain)?;
        pos("coulomb_velocity", self.coulomb_velocity)?;
        pos("pitch", self.pitch)?;
        nonneg("viscous", self.viscous)?;
        nonneg("coulomb", self.coulomb)?;
        nonneg("ripple", self.ripple)?;
        nonneg("cogging", self.cogging)?;
        nonneg("flex_hz", self.flex_hz)?;
        nonneg("flex_damping", self.flex_damping)?;
        nonneg("resolution", self.resolution)?;
        nonneg("noise", self.noise)?;
        if !(0.0..=1.0).contains(&self.delay) {
            return Err(format!(
                "delay: must be in [0, 1] periods, got {}",
                self.delay
            ));
        }
        if self.thrust_limit.is_nan() || self.thrust_limit <= 0.0 {
            return Err(format!(
                "thrust_limit: must be positive, got {}",
                self.thrust_limit
            ));
        }
        for (name, v) in [
            ("ripple_phase", self.ripple_phase),
            ("cogging_phase", self.cogging_phase),
            ("flex_gain", self.flex_gain),
            ("glitch_counts", self.glitch_counts),
            ("initial position", self.initial.0),
            ("initial velocity", self.initial.1),
        ] {
            if !v.is_finite() {
                return Err(format!("{name}: must be finite, got {v}"));
            }
        }
        if self.flex_hz > 0.0 && self.flex_hz * self.period >= 0.5 {
            return Err("flex_hz: must be below the Nyquist frequency 1/(2 period)".into());
        }
        if self.substeps > 100_000 {
            return Err("substeps: at most 100000".into());
        }
        Ok(())
    }
}

/// Deterministic normal random numbers (splitmix64 + Box-Muller): the same seed gives the same
/// noise on every machine.
#[derive(Debug, Clone)]
pub struct Prng {
    state: u64,
    spare: Option<f64>,
}

impl Prng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed,
            spare: None,
        }
    }

    /// The next uniform number in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        // 53 random bits, shifted off zero so that ln() is finite.
        ((z >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
    }

    /// The next standard normal number.
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let rad = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * core::f64::consts::PI * u2).sin_cos();
        self.spare = Some(rad * s);
        rad * c
    }
}

/// ZOH matrices of `x' = A x + B F` over `dt`: `(Phi, Gamma)`.
pub fn zoh(a: &DMatrix<f64>, b: &DVector<f64>, dt: f64) -> (DMatrix<f64>, DVector<f64>) {
    let n = a.nrows();
    let mut aug = DMatrix::<f64>::zeros(n + 1, n + 1);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    aug.view_mut((0, n), (n, 1)).copy_from(&(b * dt));
    let e = aug.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, 1)).column(0).into_owned(),
    )
}

/// Sub-step ZOH matrices of one segment of a period, row-major.
#[derive(Debug, Clone, Default)]
struct Segment {
    steps: usize,
    phi: Vec<f64>,
    gamma: Vec<f64>,
}

impl Segment {
    fn new(a: &DMatrix<f64>, b: &DVector<f64>, length: f64, steps: usize) -> Self {
        if length <= 0.0 {
            return Self::default();
        }
        let n = a.nrows();
        let (phi, gamma) = zoh(a, b, length / steps as f64);
        Self {
            steps,
            phi: (0..n * n).map(|k| phi[(k / n, k % n)]).collect(),
            gamma: gamma.iter().copied().collect(),
        }
    }
}

/// The simulated stage. States `[p, v]` or `[p, v, q, q']` with a flexible mode.
#[derive(Debug, Clone)]
pub struct SimStage {
    params: SimParams,
    nonlinear: bool,
    substeps: usize,
    /// The part of the period before the delayed write (previous force) and after it.
    before: Segment,
    after: Segment,
    state: Vec<f64>,
    next: Vec<f64>,
    /// Command acting at the start of the period (the previous write).
    previous: f64,
    /// Command written in this period (acts from `d T`); held when nothing is written.
    current: f64,
    prng: Prng,
    /// Reads so far, the last position returned and the fault of the last read.
    reads: u64,
    last_read: f64,
    last_fault: u8,
}

impl SimStage {
    /// Builds the stage; the error names the bad parameter.
    pub fn new(params: SimParams) -> Result<Self, String> {
        params.check()?;
        let flex = params.flex_hz > 0.0;
        let n = if flex { 4 } else { 2 };
        let m = params.mass;
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut b = DVector::<f64>::zeros(n);
        a[(0, 1)] = 1.0;
        a[(1, 1)] = -params.viscous / m;
        b[1] = 1.0 / m;
        if flex {
            let w = 2.0 * core::f64::consts::PI * params.flex_hz;
            a[(2, 3)] = 1.0;
            a[(3, 2)] = -w * w;
            a[(3, 3)] = -2.0 * params.flex_damping * w;
            b[3] = params.flex_gain / m;
        }
        let nonlinear = params.has_nonlinear_force();
        let substeps = match (params.substeps, nonlinear) {
            (0, false) => 1,
            (0, true) => 20,
            (s, _) => s,
        };
        let t = params.period;
        let before = Segment::new(&a, &b, params.delay * t, substeps);
        let after = Segment::new(&a, &b, (1.0 - params.delay) * t, substeps);
        let mut state = vec![0.0; n];
        state[0] = params.initial.0;
        state[1] = params.initial.1;
        Ok(Self {
            nonlinear,
            substeps,
            before,
            after,
            next: state.clone(),
            state,
            previous: 0.0,
            current: 0.0,
            prng: Prng::new(params.seed),
            reads: 0,
            last_read: params.initial.0,
            last_fault: 0,
            params,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// The full internal state `[p, v(, q, q')]`.
    pub fn state(&self) -> &[f64] {
        &self.state
    }

    /// Sub-steps per period segment actually used.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Encoder position before noise and quantization [m].
    pub fn true_position(&self) -> f64 {
        if self.state.len() > 2 {
            self.state[0] + self.state[2]
        } else {
            self.state[0]
        }
    }

    /// The force on the mass for the current state and the acting command [N].
    #[inline]
    fn force(&self, command: f64) -> f64 {
        let p = &self.params;
        let mut f = p.gain * command;
        if p.thrust_limit.is_finite() {
            f = f.clamp(-p.thrust_limit, p.thrust_limit);
        }
        if self.nonlinear {
            let theta = 2.0 * core::f64::consts::PI * self.state[0] / p.pitch;
            if p.ripple != 0.0 {
                f *= 1.0 + p.ripple * (theta + p.ripple_phase).sin();
            }
            if p.cogging != 0.0 {
                f += p.cogging * (theta + p.cogging_phase).sin();
            }
            if p.coulomb != 0.0 {
                f -= p.coulomb * (self.state[1] / p.coulomb_velocity).tanh();
            }
        }
        f
    }

    /// Integrates one segment under the command `command`.
    #[inline]
    fn integrate(&mut self, which: bool, command: f64) {
        let n = self.state.len();
        let steps = if which {
            self.after.steps
        } else {
            self.before.steps
        };
        for _ in 0..steps {
            let f = self.force(command);
            let seg = if which { &self.after } else { &self.before };
            for i in 0..n {
                let row = &seg.phi[i * n..(i + 1) * n];
                let mut acc = seg.gamma[i] * f;
                for (pj, xj) in row.iter().zip(&self.state) {
                    acc += pj * xj;
                }
                self.next[i] = acc;
            }
            core::mem::swap(&mut self.state, &mut self.next);
        }
    }
}

/// Whether read number `k` (1-based) is one of every `every`-th.
#[inline]
fn due(k: u64, every: u64) -> bool {
    every > 0 && k % every == 0
}

impl Stage for SimStage {
    fn read_position(&mut self) -> f64 {
        self.reads += 1;
        let k = self.reads;
        // The sensor is always sampled (the noise sequence does not depend on the faults).
        let measured = self.measure();
        let p = &self.params;
        // One fault per read at most: non-finite before a glitch before a lost frame.
        let (y, fault) = if due(k, p.nonfinite_every) {
            (f64::NAN, crate::control::fault::STAGE_NONFINITE)
        } else if due(k, p.glitch_every) {
            let count = if p.resolution > 0.0 {
                p.resolution
            } else {
                1e-9
            };
            (
                measured + p.glitch_counts * count,
                crate::control::fault::GLITCH,
            )
        } else if due(k, p.lost_frame_every) {
            (self.last_read, crate::control::fault::LOST_FRAME)
        } else {
            (measured, 0)
        };
        self.last_fault = fault;
        if y.is_finite() && fault != crate::control::fault::GLITCH {
            self.last_read = y;
        }
        y
    }

    fn fault(&self) -> u8 {
        self.last_fault
    }

    fn write_force(&mut self, force: f64) {
        self.current = force;
    }

    fn elapse(&mut self) {
        self.integrate(false, self.previous);
        self.integrate(true, self.current);
        // A period with no new write keeps acting with the last command (ZOH).
        self.previous = self.current;
    }

    fn truth(&self) -> Option<(f64, f64)> {
        Some((self.true_position(), self.state[1]))
    }
}

impl SimStage {
    /// The encoder reading without injected faults: noise, then quantization.
    fn measure(&mut self) -> f64 {
        let mut y = self.true_position();
        if self.params.noise > 0.0 {
            y += self.params.noise * self.prng.normal();
        }
        let res = self.params.resolution;
        if res > 0.0 {
            y = (y / res).round() * res;
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact ZOH of 1/(M s^2): A = [[1, T], [0, 1]], B = [T^2/(2M), T/M].
    fn ideal_step(x: (f64, f64), f: f64, m: f64, t: f64) -> (f64, f64) {
        (x.0 + t * x.1 + t * t / (2.0 * m) * f, x.1 + t / m * f)
    }

    #[test]
    fn ideal_stage_matches_the_zoh_model() {
        let (m, t) = (14.0, 1e-3);
        let mut stage = SimStage::new(SimParams::ideal(m, t)).unwrap();
        let mut prng = Prng::new(7);
        let mut x = (0.0, 0.0);
        let mut worst: f64 = 0.0;
        for k in 0..5000 {
            let f = if k == 0 { 100.0 } else { 10.0 * prng.normal() };
            let y = stage.read_position();
            worst = worst
                .max((y - x.0).abs())
                .max((stage.state()[1] - x.1).abs());
            stage.write_force(f);
            stage.elapse();
            x = ideal_step(x, f, m, t);
        }
        assert!(worst < 1e-12, "worst deviation {worst:e}");
        assert!(x.0.abs() > 1e-3, "the test moved the stage");
    }

    #[test]
    fn zero_nonlinear_coefficients_keep_one_substep() {
        let s = SimStage::new(SimParams::ideal(14.0, 1e-3)).unwrap();
        assert_eq!(s.substeps(), 1);
        let mut p = SimParams::ideal(14.0, 1e-3);
        p.coulomb = 0.1;
        assert_eq!(SimStage::new(p).unwrap().substeps(), 20);
    }

    #[test]
    fn viscous_friction_decays_velocity_exactly() {
        let mut p = SimParams::ideal(10.0, 1e-3);
        p.viscous = 50.0;
        p.initial = (0.0, 1.0);
        let mut s = SimStage::new(p).unwrap();
        for _ in 0..100 {
            s.elapse();
        }
        let want = (-50.0f64 / 10.0 * 0.1).exp();
        assert!((s.state()[1] - want).abs() < 1e-12);
        // p(t) = v0 M/c (1 - e^{-c t / M}).
        let want_p = 10.0 / 50.0 * (1.0 - want);
        assert!((s.state()[0] - want_p).abs() < 1e-12);
    }

    #[test]
    fn quantization_rounds_to_counts() {
        let mut p = SimParams::ideal(14.0, 1e-3);
        p.resolution = 1e-9;
        p.initial = (12.6e-9, 0.0);
        let mut s = SimStage::new(p).unwrap();
        assert!((s.read_position() - 13e-9).abs() < 1e-18);
    }

    #[test]
    fn noise_is_deterministic_and_scaled() {
        let mut p = SimParams::ideal(14.0, 1e-3);
        p.noise = 2e-9;
        let mut a = SimStage::new(p.clone()).unwrap();
        let mut b = SimStage::new(p).unwrap();
        let ya: Vec<f64> = (0..20000).map(|_| a.read_position()).collect();
        let yb: Vec<f64> = (0..20000).map(|_| b.read_position()).collect();
        assert_eq!(ya, yb);
        let sd = (ya.iter().map(|y| y * y).sum::<f64>() / ya.len() as f64).sqrt();
        assert!((sd / 2e-9 - 1.0).abs() < 0.03, "sd {sd:e}");
    }

    #[test]
    fn delay_shifts_the_force_by_one_period() {
        let mut p = SimParams::ideal(14.0, 1e-3);
        let mut now = SimStage::new(p.clone()).unwrap();
        p.delay = 1.0;
        let mut late = SimStage::new(p).unwrap();
        late.write_force(100.0);
        late.elapse();
        assert_eq!(late.state()[1], 0.0);
        late.write_force(0.0);
        late.elapse();
        now.write_force(100.0);
        now.elapse();
        assert!((late.state()[1] - now.state()[1]).abs() < 1e-15);
    }

    #[test]
    fn fractional_delay_splits_the_period_exactly() {
        // d = 0.3: the rigid body sees 0 N for 0.3 T, then F for 0.7 T.
        let (m, t, f) = (14.0, 1e-3, 10.0);
        let mut p = SimParams::ideal(m, t);
        p.delay = 0.3;
        let mut s = SimStage::new(p).unwrap();
        s.write_force(f);
        s.elapse();
        let tb = 0.7 * t;
        assert!((s.state()[1] - f / m * tb).abs() < 1e-15);
        assert!((s.state()[0] - f / (2.0 * m) * tb * tb).abs() < 1e-16);
        // The next period: F throughout (held).
        s.elapse();
        assert!((s.state()[1] - f / m * (tb + t)).abs() < 1e-15);
    }

    #[test]
    fn thrust_limit_and_gain_scale_the_force() {
        let mut p = SimParams::ideal(14.0, 1e-3);
        p.gain = 1.1;
        p.thrust_limit = 50.0;
        let mut s = SimStage::new(p).unwrap();
        s.write_force(40.0);
        s.elapse();
        assert!((s.state()[1] - 44.0 / 14.0 * 1e-3).abs() < 1e-15);
        s.write_force(100.0);
        s.elapse();
        assert!((s.state()[1] - 94.0 / 14.0 * 1e-3).abs() < 1e-15);
    }

    #[test]
    fn coulomb_friction_stops_a_sliding_mass() {
        let mut p = SimParams::ideal(14.0, 1e-3);
        p.coulomb = 1.4; // decelerates 0.1 m/s^2
        p.initial = (0.0, 0.01);
        let mut s = SimStage::new(p).unwrap();
        for _ in 0..200 {
            s.elapse();
        }
        // 0.1 s stops it; it then stays (smoothed: |v| within the tanh scale).
        assert!(s.state()[1].abs() < 1e-5, "v = {}", s.state()[1]);
        assert!((s.state()[0] - 0.0005).abs() < 2e-6, "p = {}", s.state()[0]);
    }

    #[test]
    fn flexible_mode_has_its_static_gain() {
        let mut p = SimParams::ideal(14.0, 1e-3);
        p.flex_hz = 100.0;
        p.flex_damping = 0.5;
        p.flex_gain = 0.3;
        let mut s = SimStage::new(p).unwrap();
        // A constant force F: q settles at k_m F / (M w^2) on top of the rigid parabola.
        for _ in 0..1000 {
            s.write_force(1.0);
            s.elapse();
        }
        let w = 2.0 * core::f64::consts::PI * 100.0;
        let q = s.state()[2];
        assert!((q / (0.3 / (14.0 * w * w)) - 1.0).abs() < 1e-6, "q = {q:e}");
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut p = SimParams::ideal(14.0, 1e-3);
        p.mass = -1.0;
        assert!(SimStage::new(p).unwrap_err().starts_with("mass"));
        let mut p = SimParams::ideal(14.0, 1e-3);
        p.flex_hz = 600.0;
        assert!(SimStage::new(p).unwrap_err().starts_with("flex_hz"));
    }
}
