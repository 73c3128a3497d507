//! Elastic moduli of a force-balanced packing (PHYSICS.md 3): the shear
//! modulus `G = G_a - G_n` and the bulk modulus `B` from the sparse backbone
//! Hessian, and the numerical `G` from strain steps with re-minimization.
//! The same pinned Hessian gives Newton's method at fixed network and the
//! tangent of a geometrical family (PHYSICS.md 9); they live here, above
//! FIRE in the dependency order, because they need second-order quantities.

mod analytic;
mod backbone;
mod balance;
mod continuation;
mod factored;
mod fixed;
mod hessian;
pub mod newton;
mod numeric;
mod push;
mod relax;
mod report;
mod soft;
mod tangent;

pub use analytic::{
    ModuliParams, ModuliResult, SolverKind, analytic_moduli, analytic_moduli_factored,
};
pub use backbone::{Backbone, pair_stiffness};
pub use balance::{ForceBalance, contact_balance, force_balance};
pub use continuation::{follow_family, predictor, residual_displacement};
pub use factored::Factored;
pub use fixed::{newton_fixed, newton_fixed_from};
pub use hessian::{HessianError, PinnedFactor, PinnedIndex, PinnedLu, project_out_translations};
pub use newton::{NewtonParams, NewtonReport, NewtonStatus, newton_polish};
pub use numeric::{numeric_bulk_modulus, numeric_shear_modulus};
pub use push::{
    FOLD_ALIGNMENT_MIN, FoldPush, PUSH_OVERLAP_FRACTION, SADDLE_ITERATIONS, fold_push, saddle_push,
};
pub use relax::{RelaxError, RelaxReport, fire_status_name, newton_status_name, relax_packing};
pub use report::{PackingReport, measure_packing};
pub use soft::{
    NextEvent, SoftSpots, next_event, next_event_factored, soft_spots, soft_spots_factored,
};
pub use tangent::{Tangent, family_tangent, lowest_eigenvalue};
