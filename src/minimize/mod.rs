//! Energy minimization at fixed box: FIRE (PHYSICS.md 4).

mod fire;

pub use fire::{FireParams, FireReport, MinimizerStatus, minimize};
