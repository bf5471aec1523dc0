//! Shared helpers for the refgov benchmarks.
