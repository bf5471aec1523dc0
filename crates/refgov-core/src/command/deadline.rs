//! The settling-deadline search: which band rows get the late (large) weight this sample.
//!
//! Band rows belong to a predicted sample (`step_of`); rows at or after the deadline get
//! `mu_late`, the others `mu`. After each solve the plan's own settling time `settle` (the
//! first predicted sample from which it keeps every band row within `deadline_tol`) moves the
//! deadline: a plan that meets its deadline tries one sample earlier next time (besides the
//! sample that passes); a miss right after a met deadline goes back to that one and holds it
//! for `deadline_hold` samples; repeated misses take the plan's own settling time, which the
//! shifted plan achieves.

use alloc::vec::Vec;

use super::CommandOptions;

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

    /// After a solve with hinge excesses `s` (`a z - b`): whether the plan met the deadline it
    /// was made for, and the deadline of the next sample.
    pub(crate) fn update(&mut self, s: &[f64], options: &CommandOptions) -> bool {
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
        let next = if met {
            // After a miss the deadline is held for a few samples before the next try.
            let tighten = if self.hold > 0 {
                self.hold -= 1;
                1
            } else {
                2
            };
            settle.min(deadline) - tighten
        } else if self.last_met {
            // The try one sample earlier failed: back to the deadline that was met.
            self.hold = options.deadline_hold;
            deadline
        } else {
            settle - 1 + i64::from(options.deadline_grow)
        };
        self.last_met = met;
        // `max(0).min(max)`, not `clamp`: the same for `max_deadline >= 0` (always), and no
        // panic path for the no-panic proof.
        self.deadline = next.max(0).min(self.max_deadline);
        met
    }
}
