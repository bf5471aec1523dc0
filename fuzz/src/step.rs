//! `step_scalar` and `step_command`: arbitrary states, references, bit patterns and wrong
//! lengths into the paper's designs, one sample at a time and along closed-loop runs of the
//! model, with the governor's memory carried across the steps of one input.
//!
//! Checked on every decision: every field finite; status and guarantee codes in range;
//! invalid input answered with status 2 and the held reference; valid moderate input never
//! called invalid. Scalar: status 0 implies guarantee AllFuture; AllFuture means every
//! admissible-set row holds at (x, r) and, simulating the model with r held, the current
//! sample's rows (|u| <= u_lim) hold at every later sample; CurrentSample means the current
//! rows hold now. Command: guarantee CurrentSample exactly when the state is valid, and then
//! |L x + d r| <= u_lim and |alpha| <= 1 (to rounding).

use refgov_core::bundle::{AnyGovernor, Step};
use refgov_core::INPUT_LIMIT;

use crate::design::{paper_command, paper_scalar, Design};
use crate::input::Input;

/// Samples simulated with the reference held, to check an AllFuture promise.
const HOLD_SAMPLES: usize = 400;
/// AllFuture promises checked by simulation per input (the rows are checked on all).
const HOLD_CHECKS: u32 = 2;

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

struct Run<'d> {
    d: &'d Design,
    gov: AnyGovernor,
    hold_checks: u32,
    /// Steps left for this input (bounds the time per input).
    budget: u32,
}

impl Run<'_> {
    fn step(&mut self, x: &[f64], r_star: f64) -> Step {
        self.budget = self.budget.saturating_sub(1);
        let before = held(&self.gov);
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
            AnyGovernor::Command(_) => self.check_command(x, x_ok, before, &s, &ctx),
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
                for k in 1..=HOLD_SAMPLES {
                    xk = d.advance(&xk, s.r);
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

    fn check_command(
        &mut self,
        x: &[f64],
        x_ok: bool,
        before: f64,
        s: &Step,
        ctx: &dyn Fn() -> String,
    ) {
        let d = self.d;
        assert!([0, 1, 2, 4].contains(&s.status), "status: {}", ctx());
        assert_eq!(
            s.guarantee,
            if x_ok { 1 } else { 2 },
            "guarantee: {}",
            ctx()
        );
        if !x_ok {
            assert_eq!(
                s.r.to_bits(),
                before.to_bits(),
                "invalid state must hold: {}",
                ctx()
            );
            return;
        }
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
    }
}

fn run_steps(d: &'static Design, data: &[u8], budget: u32) {
    let mut run = Run {
        d,
        gov: d.loaded.governor.clone(),
        hold_checks: 0,
        budget,
    };
    let mut inp = Input::new(data);
    while !inp.is_empty() && run.budget > 0 {
        match inp.u8() % 8 {
            0 => {
                let r0 = inp.real(d.r_scale);
                let res = run.gov.reset(r0);
                assert_eq!(res.is_ok(), entry_ok(r0), "reset({r0:?}) -> {res:?}");
                if res.is_ok() {
                    assert_eq!(held(&run.gov).to_bits(), r0.to_bits());
                }
            }
            1 => {
                // A closed-loop run of the model from a fuzzed state (often far outside the
                // admissible set, like the paper's impulse), the governor's r applied.
                let mut x = state(&mut inp, d, d.n);
                let r_star = inp.real(d.r_scale);
                let samples = 1 + usize::from(inp.u8() % 128);
                for _ in 0..samples {
                    if run.budget == 0 {
                        break;
                    }
                    let s = run.step(&x, r_star);
                    if d.b.is_empty() || !x.iter().all(|&v| entry_ok(v)) {
                        break;
                    }
                    x = d.advance(&x, s.r);
                }
            }
            _ => {
                let len = state_len(&mut inp, d.n);
                let x = state(&mut inp, d, len);
                let r_star = inp.real(d.r_scale);
                run.step(&x, r_star);
            }
        }
    }
}

/// Fuzz body: the paper's scalar governor (`refgov design`).
pub fn step_scalar(data: &[u8]) {
    run_steps(paper_scalar(), data, 64);
}

/// Fuzz body: the paper's command governor (`refgov design --governor command`).
pub fn step_command(data: &[u8]) {
    run_steps(paper_command(), data, 16);
}
