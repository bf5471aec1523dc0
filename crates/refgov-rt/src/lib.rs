//! Fixed-period real-time loop and a simulated linear-motor stage (std only).
//!
//! - [`stage`]: the [`Stage`] trait a hardware driver would implement, and [`SimStage`], a
//!   linear-motor stage with the usual non-idealities (each can be switched off; all off, it is
//!   exactly the ZOH-sampled rigid body).
//! - [`control`]: the loop. Every cycle reads the encoder, estimates the velocity by position
//!   difference, steps the governor on the estimated closed-loop state, updates the discrete
//!   PID and writes the actuator; absolute deadlines (`clock_nanosleep`, `TIMER_ABSTIME`), a
//!   counted skip policy on overruns, per-cycle timing into preallocated storage, and a fast
//!   mode in simulated time.
//! - [`os`]: clock, sleeps and the optional real-time settings (SCHED_FIFO, mlockall, CPU
//!   pinning), each reported as granted or refused.
//! - [`stats`]: min / median / p99 / p99.9 / max.
//! - [`report`]: settling and the control summary of a run.
//! - [`runner`]: the standalone runner (`target/release/refgov-rt --design FILE`): a design
//!   bundle's governor in the loop, and the report `refgov rt` writes.
#![deny(unsafe_op_in_unsafe_fn)]

pub mod control;
pub mod os;
pub mod report;
pub mod runner;
pub mod stage;
pub mod stats;

pub use control::{run_on_thread, Counters, Log, Loop, LoopConfig, Shaper, Summary};
pub use os::{Grant, RtReport, RtRequest};
pub use stage::{Prng, SimParams, SimStage, Stage};
pub use stats::Stats;
