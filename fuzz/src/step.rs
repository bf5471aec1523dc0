//! `step_scalar` and `step_command`: arbitrary states, references, bit patterns and wrong
//! lengths into the paper's designs, one sample at a time and along closed-loop runs of the
//! model. The governor (loaded once per process) and the closed-loop state persist across
//! inputs ([`crate::persist`]): each input runs a few steps, resets and continues on the
//! memory earlier inputs left, and the session is built afresh every
//! [`crate::persist::FRESH_EVERY`] inputs.
//!
//! Checked on every decision: every field finite; status and guarantee codes in range;
//! invalid input answered with status 2 and the held reference; valid moderate input never
//! called invalid. Scalar: status 0 implies guarantee AllFuture; AllFuture means every
//! admissible-set row holds at (x, r) and, simulating the model with r held, the current
//! sample's rows (|u| <= u_lim) hold at every later sample; CurrentSample means the current
//! rows hold now. Command (a certified design): on a usable state |L x + d r| <= u_lim and
//! |alpha| <= 1 (to rounding) whatever the guarantee; then per guarantee
//! ([`crate::promise`]): AllFuture, the plan the governor holds, simulated on the model from
//! x, keeps every limit over the horizon and ends in the terminal set, whose mode keeps them
//! on; CurrentSample, every limit of this sample holds; None, only when no reference can keep
//! this sample's limits. And recursive feasibility: a closed-loop step from the state an
//! AllFuture decision led to (same r*) is AllFuture again, at any solver budget.

use std::sync::atomic::Ordering;

use refgov_core::bundle::{AnyGovernor, Step};
use refgov_core::INPUT_LIMIT;

use crate::design::{limits_command, paper_command, paper_scalar, Check, Design};
use crate::input::Input;
use crate::persist::{self, Slot};

/// What each of [`Design::checks`] counts (the smoke test requires each to be reached on
/// each command design, so that no check is vacuous).
pub const COMMAND_CHECK_NAMES: [&str; 5] = [
    "AllFuture plans simulated",
    "CurrentSample decisions",
    "None decisions on valid input",
    "closed-loop steps bound to follow a certified plan",
    "valid states refused beyond the problem's range",
];

/// The size of the solver's problem ([`Design::problem_size`]) from which a valid state may
/// be refused as beyond double range (its objective ~ size^2 then overflows).
pub const PROBLEM_RANGE: f64 = 1e145;

fn count(d: &Design, i: usize) {
    d.checks[i].fetch_add(1, Ordering::Relaxed);
}

/// Samples simulated with the reference held, to check an AllFuture promise.
const HOLD_SAMPLES: usize = 400;
/// AllFuture promises checked by simulation per input (the rows are checked on all).
const HOLD_CHECKS: u32 = 1;
/// Operations per input (resets count too).
const MAX_OPS: u32 = 16;
/// Governor steps per input: scalar.
pub const SCALAR_STEPS: u32 = 8;
/// Governor steps per input: command (each is a Newton solve; 4 let a closed-loop run follow a
/// certified plan for a few samples within one input, which is where the recursive-feasibility
/// check and budget-limited plans near a limit are met: at 1 step per input the smoke missed
/// a certifier that never accepts the shifted plan and one with the stroke row widened).
pub const COMMAND_STEPS: u32 = 4;

fn held(gov: &AnyGovernor) -> f64 {
    match gov {
        AnyGovernor::Scalar(g) => g.last_reference(),
        AnyGovernor::Command(g) => g.last_reference(),
        AnyGovernor::ScalarF32(g, _) => f64::from(g.last_reference()),
    }
}

fn entry_ok(v: f64) -> bool {
    v.is_finite() && v.abs() <= INPUT_LIMIT
}

/// Valid and far from the input limit: no row product can overflow, so the governor must
/// answer with a real decision, not "invalid input".
fn moderate(x: &[f64], r_star: f64) -> bool {
    x.iter().chain([&r_star]).all(|v| v.abs() <= 1e100)
}

/// A state of length `len` from the input, entries on the design's scale.
fn state(inp: &mut Input<'_>, d: &Design, len: usize) -> Vec<f64> {
    (0..len)
        .map(|j| inp.real(d.scale.get(j).copied().unwrap_or(1.0)))
        .collect()
}

/// Mostly the right length, sometimes 0..n+3.
fn state_len(inp: &mut Input<'_>, n: usize) -> usize {
    match inp.u8() {
        b @ 224..=255 => usize::from(b - 224) % (n + 4),
        _ => n,
    }
}

/// What persists across inputs: the governor and the closed-loop run in progress.
pub struct Session {
    gov: AnyGovernor,
    /// The model's state of the closed-loop run (empty: no run in progress).
    x: Vec<f64>,
    /// Its original reference.
    r_star: f64,
    /// The last governor operation was a closed-loop step of this run that followed a
    /// certified plan (command: AllFuture), and `x` is the model's next state under it: the
    /// next closed-loop step (same r*) must follow a certified plan too.
    follows: bool,
    /// The plan the governor held after that step, and its r_c (for the failure's message).
    held: Vec<f64>,
    held_rc: f64,
    /// Whether that step's state had rounding below the design's slack.
    held_fine: bool,
}

impl Session {
    fn fresh(d: &Design) -> Self {
        Self {
            gov: d.loaded.governor.clone(),
            x: Vec::with_capacity(d.n),
            r_star: 0.0,
            follows: false,
            held: Vec::with_capacity(d.check.as_ref().map_or(0, |c| c.block_of.len())),
            held_rc: 0.0,
            held_fine: false,
        }
    }
}

struct Run<'d, 's> {
    d: &'d Design,
    gov: &'s mut AnyGovernor,
    /// [`Session::follows`].
    follows: &'s mut bool,
    /// [`Session::held`], its r_c, and whether the step that left it had rounding below the
    /// slack.
    held: (&'s mut Vec<f64>, &'s mut f64, &'s mut bool),
    hold_checks: u32,
    /// Steps left for this input (bounds the time per input).
    budget: u32,
}

impl Run<'_, '_> {
    /// One governor step and its checks; `follows`: the step must follow a certified plan
    /// (the closed loop continues from where an AllFuture decision led).
    fn step(&mut self, x: &[f64], r_star: f64, follows: bool) -> Step {
        self.budget = self.budget.saturating_sub(1);
        *self.follows = false;
        let before = held(self.gov);
        let s = self.gov.step(x, r_star);
        let ctx = || format!("x = {x:?}, r_star = {r_star:?}, held {before:?} -> {s:?}");
        assert!(
            s.r.is_finite() && s.alpha.is_finite() && s.r_opt.is_finite(),
            "non-finite decision: {}",
            ctx()
        );
        let x_ok = x.len() == self.d.n && x.iter().all(|&v| entry_ok(v));
        let valid = x_ok && entry_ok(r_star);
        if !valid {
            assert_eq!(s.status, 2, "invalid input not reported: {}", ctx());
        }
        if valid && moderate(x, r_star) {
            assert_ne!(s.status, 2, "valid input called invalid: {}", ctx());
        }
        match self.gov {
            AnyGovernor::Command(_) => {
                let c = self.d.check.as_ref().expect("a certified command design");
                self.check_command(c, (x, r_star), (x_ok, valid), before, &s, &ctx);
                // Recursive feasibility where the state's rounding is below the slack (the
                // previous step's state, through which the model reached this one, too).
                let prev_ok = *self.held.2;
                if follows && prev_ok && c.rounding_below_slack(x, s.r, r_star) {
                    count(self.d, 3);
                    if s.guarantee != 0 {
                        let why = c.explain_plan(
                            (&self.d.l, self.d.d),
                            x,
                            r_star,
                            (self.held.0, *self.held.1),
                        );
                        panic!(
                            "recursive feasibility broken: the state an AllFuture decision led \
                             to (same r*) got guarantee {} ({why}): {}",
                            s.guarantee,
                            ctx()
                        );
                    }
                }
            }
            _ => self.check_scalar(x, before, &s, &ctx),
        }
        s
    }

    fn check_scalar(&mut self, x: &[f64], before: f64, s: &Step, ctx: &dyn Fn() -> String) {
        let d = self.d;
        assert!((0..=3).contains(&s.status), "status: {}", ctx());
        assert!((0..=2).contains(&s.guarantee), "guarantee: {}", ctx());
        // The paper's design is sign-aware with the nearest fallback: never inadmissible.
        assert_ne!(s.status, 3, "sign-aware governor inadmissible: {}", ctx());
        if s.status == 2 {
            assert_eq!(s.guarantee, 2, "{}", ctx());
            assert_eq!(
                s.r.to_bits(),
                before.to_bits(),
                "invalid input must hold: {}",
                ctx()
            );
            assert_eq!(s.alpha, 0.0, "{}", ctx());
        }
        if s.status == 0 {
            assert_eq!(s.guarantee, 0, "admissible without AllFuture: {}", ctx());
        }
        if s.guarantee <= 1 {
            for i in 0..d.current_rows {
                let (excess, tol) = d.row_excess(i, x, s.r);
                assert!(
                    excess <= tol,
                    "current row {i} violated by {excess}: {}",
                    ctx()
                );
            }
        }
        if s.guarantee == 0 {
            for i in 0..d.m.len() {
                let (excess, tol) = d.row_excess(i, x, s.r);
                assert!(excess <= tol, "row {i} violated by {excess}: {}", ctx());
            }
            if self.hold_checks < HOLD_CHECKS && !d.b.is_empty() {
                self.hold_checks += 1;
                let mut xk = x.to_vec();
                let mut next = vec![0.0; d.n];
                for k in 1..=HOLD_SAMPLES {
                    d.advance_into(&xk, s.r, &mut next);
                    std::mem::swap(&mut xk, &mut next);
                    for i in 0..d.current_rows {
                        let (excess, tol) = d.row_excess(i, &xk, s.r);
                        assert!(
                            excess <= tol,
                            "AllFuture broken: row {i} by {excess} at sample {k}: {}",
                            ctx()
                        );
                    }
                }
            }
        }
    }

    /// The command governor's promises at `(x, r*)`; `x_ok`: the state is usable (right
    /// length, every entry finite and within the input limit), `valid`: r* too.
    fn check_command(
        &self,
        c: &Check,
        (x, r_star): (&[f64], f64),
        (x_ok, valid): (bool, bool),
        before: f64,
        s: &Step,
        ctx: &dyn Fn() -> String,
    ) {
        let d = self.d;
        assert!([0, 1, 2, 4].contains(&s.status), "status: {}", ctx());
        assert!((0..=2).contains(&s.guarantee), "guarantee: {}", ctx());
        if s.status == 2 {
            assert_eq!(s.guarantee, 2, "invalid input with a guarantee: {}", ctx());
        }
        if !x_ok {
            assert_eq!(s.guarantee, 2, "guarantee on an unusable state: {}", ctx());
            assert_eq!(
                s.r.to_bits(),
                before.to_bits(),
                "invalid state must hold: {}",
                ctx()
            );
            return;
        }
        // The controller output limit on every usable state, whatever the guarantee (the
        // invalid-input answer moves the held reference into it too).
        let lx: f64 = d.l.iter().zip(x).map(|(l, x)| l * x).sum();
        let mag: f64 = d.l.iter().zip(x).map(|(l, x)| (l * x).abs()).sum::<f64>();
        let u = lx + d.d * s.r;
        let tol = 1e-9 * (d.u_lim + mag);
        assert!(
            u.abs() <= d.u_lim + tol,
            "|u| = {} > u_lim: {}",
            u.abs(),
            ctx()
        );
        assert!(
            s.alpha.abs() <= 1.0 + tol / d.u_lim,
            "|alpha| = {} > 1: {}",
            s.alpha.abs(),
            ctx()
        );
        let AnyGovernor::Command(g) = &*self.gov else {
            return;
        };
        let held = g.certified_plan();
        if s.guarantee != 0 {
            assert!(
                held.is_none(),
                "a certified plan held after guarantee {}: {}",
                s.guarantee,
                ctx()
            );
        }
        match s.guarantee {
            0 => {
                count(d, 0);
                let held = held.unwrap_or_else(|| panic!("AllFuture, no plan held: {}", ctx()));
                // Every future sample where the state's rounding is below the slack. Where it
                // is not (|x| ~ 1e10 m: u's terms ~ 3e15 N round by ~0.1 N a sample), this
                // check's own forward simulation drifts from the plan by more than the limits'
                // slack within a few samples (3.8e-5 m/s on the speed after 6 samples of the
                // terminal mode, with the work budget's earlier iterate), so there the promise
                // is checked to rounding only: this sample's rows, as for recursive
                // feasibility (`rounding_below_slack`, docs/fuzz.md).
                if c.rounding_below_slack(x, s.r, r_star) {
                    if let Err(e) = c.all_future((&d.l, d.d), x, r_star, s.r, held) {
                        panic!("AllFuture broken: {e}: {}", ctx());
                    }
                } else if let Err(e) = c.rows_hold(x, s.r, r_star, "now (rounding above slack)") {
                    panic!("AllFuture broken at this sample: {e}: {}", ctx());
                }
            }
            1 => {
                count(d, 1);
                // This sample's rows only: the stroke at the sample and its Bernstein midpoint
                // row. The path inside the sample ends at the next sample's position, which
                // CurrentSample does not promise, so the path is checked for AllFuture plans.
                if let Err(e) = c.rows_hold(x, s.r, r_star, "now") {
                    panic!("CurrentSample broken: {e}: {}", ctx());
                }
            }
            _ if valid && s.status != 2 => {
                count(d, 2);
                if c.impossible(x, r_star).is_none() {
                    panic!(
                        "guarantee None where a reference keeps every limit of the sample: {}",
                        ctx()
                    );
                }
            }
            _ if valid => {
                // A valid state refused (status 2, the held reference moved into |u| <=
                // u_lim): only where the solver's problem is beyond double range (entries
                // beyond 1e100, e.g. a velocity of 5.6e145 m/s, which the current sample's u
                // does not weigh). Then every limit of this sample a reference can keep must
                // be kept (the guarantee code says None even so: docs/fuzz.md, "Found").
                count(d, 4);
                let size = d.problem_size(x, r_star);
                assert!(
                    size >= PROBLEM_RANGE || size.is_nan(),
                    "valid state refused although its problem is of size {size:e} (within \
                     {PROBLEM_RANGE:e}): {}",
                    ctx()
                );
                if c.impossible(x, r_star).is_none() {
                    if let Err(e) = c.rows_hold(x, s.r, r_star, "now") {
                        panic!("a keepable limit broken by the refusal: {e}: {}", ctx());
                    }
                }
            }
            // Invalid r*: the held reference, moved into the u limit (checked above).
            _ => {}
        }
    }
}

/// Steps the closed-loop run of the session from its state for up to `samples` samples (the
/// governor's r applied to the model), while the budget lasts and the state stays valid.
fn closed_loop(run: &mut Run<'_, '_>, x: &mut Vec<f64>, r_star: f64, samples: usize) {
    let d = run.d;
    let mut next = vec![0.0; d.n];
    // The recursive-feasibility promise needs the run's model to be the certification's.
    let same_model = d.check.as_ref().is_some_and(|c| c.a == d.a && c.b == d.b);
    for _ in 0..samples {
        if run.budget == 0 || x.len() != d.n {
            break;
        }
        let follows = *run.follows;
        let s = run.step(x, r_star, follows);
        if d.b.is_empty() || !x.iter().all(|&v| entry_ok(v)) {
            // The model cannot go on from an invalid state: the run ends here.
            x.clear();
            break;
        }
        d.advance_into(x, s.r, &mut next);
        std::mem::swap(x, &mut next);
        *run.follows = same_model && s.guarantee == 0;
        if *run.follows {
            if let AnyGovernor::Command(g) = &*run.gov {
                if let Some((plan, rc)) = g.certified_plan() {
                    run.held.0.clear();
                    run.held.0.extend_from_slice(plan);
                    *run.held.1 = rc;
                }
            }
            if let Some(c) = &d.check {
                *run.held.2 = c.rounding_below_slack(&next, s.r, r_star);
            }
        }
    }
}

/// One input's operations on the session (first byte of each: which one).
fn run_steps(d: &'static Design, session: &mut Session, data: &[u8], budget: u32) {
    let Session {
        gov,
        x,
        r_star,
        follows,
        held: held_plan,
        held_rc,
        held_fine,
    } = session;
    let mut run = Run {
        d,
        gov,
        follows,
        held: (held_plan, held_rc, held_fine),
        hold_checks: 0,
        budget,
    };
    let mut inp = Input::new(data);
    let mut ops = 0;
    while !inp.is_empty() && run.budget > 0 && ops < MAX_OPS {
        ops += 1;
        match inp.u8() % 8 {
            0 => {
                let r0 = inp.real(d.r_scale);
                *run.follows = false;
                let res = run.gov.reset(r0);
                assert_eq!(res.is_ok(), entry_ok(r0), "reset({r0:?}) -> {res:?}");
                if res.is_ok() {
                    assert_eq!(held(run.gov).to_bits(), r0.to_bits());
                }
            }
            1 => {
                // A closed-loop run of the model from a fuzzed state (often far outside the
                // admissible set, like the paper's impulse); later inputs may continue it.
                *x = state(&mut inp, d, d.n);
                *r_star = inp.real(d.r_scale);
                *run.follows = false;
                let samples = 1 + usize::from(inp.u8() % 128);
                closed_loop(&mut run, x, *r_star, samples);
            }
            2 => {
                // Continue the run in progress (left by this or an earlier input), sometimes
                // with a new original reference.
                let b = inp.u8();
                if b & 1 == 1 {
                    *r_star = inp.real(d.r_scale);
                    *run.follows = false;
                }
                closed_loop(&mut run, x, *r_star, 1 + usize::from(b >> 1));
            }
            _ => {
                let len = state_len(&mut inp, d.n);
                let x = state(&mut inp, d, len);
                let r_star = inp.real(d.r_scale);
                run.step(&x, r_star, false);
            }
        }
    }
}

/// Fuzz body: the paper's scalar governor (`refgov design`).
pub fn step_scalar(data: &[u8]) {
    static SLOT: Slot<Session> = Slot::new("step_scalar");
    let d = paper_scalar();
    persist::run(
        &SLOT,
        data,
        || Session::fresh(d),
        |s, data| run_steps(d, s, data, SCALAR_STEPS),
    );
}

/// The solver budget for this input's command steps (first byte): the design's own a quarter
/// of the time, else 1 to 4 iterations (the promise must hold at the smallest budget too).
fn command_budget(session: &mut Session, inp: &mut Input<'_>, design_iter: u32) {
    let b = inp.u8();
    if let AnyGovernor::Command(g) = &mut session.gov {
        g.set_max_iter(if b < 64 {
            design_iter
        } else {
            1 + u32::from(b % 4)
        });
    }
}

/// A command body on design `d` with its session slot.
fn command_body(slot: &'static Slot<Session>, d: &'static Design, data: &[u8]) {
    let AnyGovernor::Command(g) = &d.loaded.governor else {
        panic!("the command seed is a command design")
    };
    let design_iter = g.options().max_iter;
    persist::run(
        slot,
        data,
        || Session::fresh(d),
        |s, data| {
            let mut inp = Input::new(data);
            command_budget(s, &mut inp, design_iter);
            run_steps(d, s, inp.rest(), COMMAND_STEPS)
        },
    );
}

/// Fuzz body: the paper's command governor (`refgov design --governor command`).
pub fn step_command(data: &[u8]) {
    static SLOT: Slot<Session> = Slot::new("step_command");
    command_body(&SLOT, paper_command(), data);
}

/// Fuzz body: the command governor with a stroke, speed and force-rate limit
/// ([`crate::design::LIMITS_COMMAND`]).
pub fn step_command_limits(data: &[u8]) {
    static SLOT: Slot<Session> = Slot::new("step_command_limits");
    command_body(&SLOT, limits_command(), data);
}
