//! Elastic moduli of a force-balanced packing (PHYSICS.md 3): the shear
//! modulus `G = G_a - G_n` and the bulk modulus `B` from the sparse backbone
//! Hessian, and the numerical `G` from strain steps with re-minimization.

mod analytic;
mod backbone;
mod numeric;

pub use analytic::{ModuliParams, ModuliResult, SolverKind, analytic_moduli};
pub use backbone::{Backbone, pair_stiffness};
pub use numeric::{numeric_bulk_modulus, numeric_shear_modulus};
mod report;
pub use report::{PackingReport, measure_packing};
