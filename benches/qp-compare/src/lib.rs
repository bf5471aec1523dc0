//! The command governor's per-sample problem solved by the project's own solver and by the
//! libraries a user would otherwise reach for (clarabel, OSQP, DAQP), side by side (issue 11,
//! docs/beyond.md "The solver against the libraries").
//!
//! Parts: [`cases`] (the exported governor designs and their closed loops), [`qp`] (the
//! problem as `CommandGovernor::problem` gives it, its objective, and the slack form the
//! libraries take), [`solvers`] (one adapter per library behind [`solvers::QpSolver`]),
//! [`admm`] (a fixed-cost ADMM with one factor made at setup, behind the same trait).

pub mod admm;
pub mod cases;
pub mod qp;
pub mod solvers;
