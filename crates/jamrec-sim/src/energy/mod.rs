//! Interactions: the power-law pair potential, forces and energy, contacts and
//! rattlers, and the virial stress.

mod contacts;
mod forces;
mod network;
mod potential;
mod stress;

pub use contacts::{
    Contact, ContactNetwork, ROUNDING_OVERLAP_ULPS, find_contacts, isostatic_count, rattlers,
};
pub use forces::{ForceField, ForceScales};
pub use network::{
    EVENT_BAND_ULPS, EventKind, EventMargin, band_pairs, event_band, event_margin,
    network_contacts, network_forces, settle_band_pairs,
};
pub use potential::{PairTerms, PowerLaw};
pub use stress::Observables;
