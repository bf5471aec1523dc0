//! The settling-deadline search: which band rows get the late (large) weight this sample.
//!
//! Band rows belong to a predicted sample (`step_of`); rows at or after the deadline get
//! `mu_late`, the others `mu`. After each solve the plan's own settling time `settle` (the
//! first predicted sample from which it keeps every band row within `deadline_tol`) moves the
//! deadline: a plan that meets its deadline tries one sample earlier next time (besides the
//! sample that passes); a miss right after a met deadline goes back to that one and holds it
//! for `deadline_hold` samples; repeated misses take the plan's own settling time, which the
//! shifted plan achieves. Except right after a failed try: the try's first move was applied, so
//! the deadline met before may be just out of reach, and the plan's own settling time can be
//! far later (a lightly damped mode rings at the band's edge long after the landing); then the
//! deadline slips one sample per sample, at most `deadline_hold` times, before it takes the
//! plan's own settling time (docs/beyond.md section 8, "The resonance stage").
//!
//! A miss by a solve that stopped at its iteration budget is no news about the deadline: the
//! iterate is not there yet, and the next sample's solve goes on from it. The deadline then
//! stays where it is in time (one sample nearer) and the search's state is unchanged, for at
//! most [`BUDGET_MISSES`] such samples in a row. Counted as misses, they cost the search a
//! sample back and `deadline_hold` samples of slower tries each, at random samples of the
//! braking, and the settling at a small budget jumped with the budget (up to 1.15x the bound
//! at 4-8 iterations; docs/beyond.md, "The settling at a small budget").

use alloc::vec::Vec;

use super::CommandOptions;

/// Misses in a row by solves that stopped at their budget that keep the deadline in time;
/// the next one counts (a deadline no budget reaches is given up, 20 ms at 1 kHz). With 20
/// (and 30, 50, 99) every case of scripts/command_ratios.py settles within 1.009x of the
/// bound at 5-60 iterations; 4, the search's old state, gave 1.15x at 4 iterations.
pub(crate) const BUDGET_MISSES: u32 = 20;

/// How close to `deadline_tol` (times `max(1, |deadline_tol|)`, in the rows' units) a deadline
/// row's excess from the solve may be before the step recomputes the excesses from the plan
/// ([`DeadlineSearch::near_tol`]): the own solve keeps `s = a z - b` along its steps, which
/// agrees with the recomputed one to rounding (2.6e-15 relative in the core's contract test,
/// `step_is_problem_plus_own_solve_plus_step_with_plan`; at most 1.4e-13 on the bench's
/// replays, the bounds solver), so outside this margin both give the same deadline decision,
/// and inside it the step decides from the recomputed excesses, as an external answer's step
/// does. A margin, not a proof: the bounds solver's path search also moves a variable within
/// `BREAK_SNAP` of its bound onto it without updating `s` (by at most 1e-12 of its step;
/// docs/beyond.md, "The sync at 10 kHz").
pub(crate) const DEADLINE_RECHECK: f64 = 1e-9;

/// The deadline search's state and the band rows' data.
#[derive(Debug, Clone)]
pub(crate) struct DeadlineSearch {
    step_of: Vec<i64>,
    mu: Vec<f64>,
    mu_late: Vec<f64>,
    max_deadline: i64,
    /// Deadline (predicted samples from now) for the coming step.
    pub(crate) deadline: i64,
    /// Whether the last plan met its deadline.
    last_met: bool,
    /// Samples to wait before the next try of an earlier deadline.
    hold: u32,
    /// Whether the last miss was a failed try of an earlier deadline after a met one.
    tried: bool,
    /// Samples the deadline has slipped since that failed try.
    slips: u32,
    /// Misses in a row by solves that stopped at their budget (see [`BUDGET_MISSES`]).
    budget_misses: u32,
}

impl DeadlineSearch {
    /// `step_of` empty: no deadline rows (the weights stay `mu`).
    pub(crate) fn new(step_of: &[i64], mu: &[f64], mu_late: &[f64]) -> Self {
        Self {
            step_of: step_of.to_vec(),
            mu: mu.to_vec(),
            mu_late: mu_late.to_vec(),
            max_deadline: step_of.iter().copied().max().unwrap_or(-1) + 1,
            deadline: 0,
            last_met: true,
            hold: 0,
            tried: false,
            slips: 0,
            budget_misses: 0,
        }
    }

    /// Whether the design has deadline rows.
    pub(crate) fn active(&self) -> bool {
        !self.step_of.is_empty()
    }

    pub(crate) fn reset(&mut self) {
        self.deadline = 0;
        self.last_met = true;
        self.hold = 0;
        self.tried = false;
        self.slips = 0;
        self.budget_misses = 0;
    }

    /// Writes this sample's hinge weights into `w`.
    pub(crate) fn weights(&self, w: &mut [f64]) {
        if !self.active() {
            return;
        }
        for (wi, ((&j, &late), &mu)) in w
            .iter_mut()
            .zip(self.step_of.iter().zip(&self.mu_late).zip(&self.mu))
        {
            *wi = if j >= 0 && j >= self.deadline {
                late
            } else {
                mu
            };
        }
    }

    /// Whether a deadline row's excess in `s` lies within [`DEADLINE_RECHECK`] of `tol` (the
    /// deadline's threshold, `deadline_tol`), where an excess off by rounding could change
    /// [`DeadlineSearch::update`]'s decision. False without deadline rows.
    pub(crate) fn near_tol(&self, s: &[f64], tol: f64) -> bool {
        let margin = DEADLINE_RECHECK * tol.abs().max(1.0);
        self.active()
            && s.iter()
                .zip(&self.step_of)
                .any(|(&si, &j)| j >= 0 && (si - tol).abs() <= margin)
    }

    /// After a solve with hinge excesses `s` (`a z - b`): whether the plan met the deadline it
    /// was made for, and the deadline of the next sample. `converged`: the solve reached its
    /// optimum (a miss is then the deadline's reach, not the iteration budget's).
    pub(crate) fn update(&mut self, s: &[f64], options: &CommandOptions, converged: bool) -> bool {
        if !self.active() {
            return true;
        }
        let deadline = self.deadline;
        let mut met = true;
        let mut settle = 0i64;
        for (&si, &j) in s.iter().zip(&self.step_of) {
            if j >= 0 && si > options.deadline_tol {
                settle = settle.max(j + 1);
                if j >= deadline {
                    met = false;
                }
            }
        }
        if !met && !converged && deadline > 0 && self.budget_misses < BUDGET_MISSES {
            // The iterate is not there yet: the same deadline in time, the state as it was.
            self.budget_misses += 1;
            self.deadline = (deadline - 1).max(0).min(self.max_deadline);
            return met;
        }
        self.budget_misses = 0;
        let next = if met {
            self.tried = false;
            self.slips = 0;
            // After a miss the deadline is held for a few samples before the next try.
            let tighten = if self.hold > 0 {
                self.hold -= 1;
                1
            } else {
                2
            };
            settle.min(deadline) - tighten
        } else if self.last_met {
            // The try one sample earlier failed: back to the deadline that was met (a try
            // only when one was met with rows to keep: not the first miss after a reset).
            self.hold = options.deadline_hold;
            self.tried = deadline > 0;
            self.slips = 0;
            deadline
        } else if self.tried && converged && self.slips < options.deadline_hold {
            // Missed again right after a failed try, by a converged plan: one sample later,
            // not at once the plan's own settling time.
            self.slips += 1;
            deadline
        } else {
            self.tried = false;
            settle - 1 + i64::from(options.deadline_grow)
        };
        self.last_met = met;
        // `max(0).min(max)`, not `clamp`: the same for `max_deadline >= 0` (always), and no
        // panic path for the no-panic proof.
        self.deadline = next.max(0).min(self.max_deadline);
        met
    }
}
