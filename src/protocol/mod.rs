//! The isotropic compression protocol (PHYSICS.md 5) and the bracketing of
//! contact-network changes (PHYSICS.md 6), emitting every step as a message.

mod bracket;
mod compress;
mod context;
mod error;
mod messages;
mod params;
mod run;
mod trial;

pub use error::ProtocolError;
pub use params::{ProtocolParams, RunParams};
pub use run::{RunSummary, StateRow, run_trajectory};
pub use trial::Trial;
