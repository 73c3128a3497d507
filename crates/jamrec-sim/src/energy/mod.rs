//! Interactions: the power-law pair potential, forces and energy, contacts and
//! rattlers, and the virial stress.

mod contacts;
mod forces;
mod potential;
mod stress;

pub use contacts::{
    Contact, ContactNetwork, ROUNDING_OVERLAP_ULPS, find_contacts, isostatic_count, rattlers,
};
pub use forces::{ForceField, ForceScales};
pub use potential::{PairTerms, PowerLaw};
pub use stress::Observables;
