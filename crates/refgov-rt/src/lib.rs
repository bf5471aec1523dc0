//! Fixed-period real-time loop and a simulated linear-motor stage (std only).
