//! jamrec's simulator, in its fixed dependency order (see
//! `../shared/STYLE.md`): [`space`] (boxes, minimum image, neighbour lists,
//! packings) -> [`energy`] (the power-law potential, forces, contacts,
//! rattlers, stress) -> [`minimize`] (FIRE) and [`elastic`] (the backbone
//! Hessian, exact moduli, Newton at fixed network) -> [`protocol`] (the
//! compression, the location of contact changes, the trajectory, emitting
//! every step as a message of `jamrec-msg`). [`packing_file`] reads and
//! writes single packings, [`study`] describes ensembles of trajectories.

pub mod elastic;
pub mod energy;
pub mod minimize;
pub mod packing_file;
pub mod protocol;
pub mod space;
pub mod study;

// The recording layer, at the paths the simulator's modules use
// (`crate::msg`, `crate::record`).
#[cfg(test)]
use jamrec_msg::scratch;
use jamrec_msg::{msg, record};
