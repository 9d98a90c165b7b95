//! Analysis of steady-state responses (sweeps now; MCAP logs later).

pub mod harmonic_fit;
