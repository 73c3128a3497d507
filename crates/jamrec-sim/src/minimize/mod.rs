//! Energy minimization at fixed box: FIRE (PHYSICS.md 4), and rattlers
//! placed at the centre of their cage (PHYSICS.md 2). Newton's method at
//! fixed network needs the backbone Hessian and lives in `crate::elastic`.

mod cage;
mod fire;

pub use cage::{CageReport, min_norm_point, place_one, place_rattlers};

pub use fire::{
    FireParams, FireParamsError, FireReport, HANDOFF_CHECK_EVERY, MinimizerStatus, StepControl,
    minimize, minimize_to_handoff, minimize_with_step_control,
};
