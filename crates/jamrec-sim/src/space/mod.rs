//! Geometry: the periodic, Lees-Edwards-sheared box and neighbour finding.
//!
//! Dimension is the const generic `D` (2 or 3) throughout, chosen once at the
//! CLI edge. Per-particle vectors are nalgebra [`Vector`]s.

mod neighbors;
mod packing;
mod sim_box;

pub use neighbors::{NeighborList, NeighborParams};
pub use packing::{Packing, bidisperse_diameters};
pub use sim_box::{SimBox, round_fast, sphere_volume};

/// A particle position or displacement in `D` dimensions.
pub type Vector<const D: usize> = nalgebra::SVector<f64, D>;
