//! Energy minimization at fixed box: FIRE (PHYSICS.md 4). Newton's method at
//! fixed network needs the backbone Hessian and lives in `crate::elastic`.

mod fire;

pub use fire::{
    FireParams, FireParamsError, FireReport, HANDOFF_CHECK_EVERY, MinimizerStatus, minimize,
    minimize_to_handoff,
};
