//! The isotropic compression protocol (PHYSICS.md 5) and the bracketing of
//! contact-network changes (PHYSICS.md 6), emitting every step as a message.

mod bracket;
mod compress;
mod context;
mod encode;
mod error;
mod family;
mod header;
mod locate;
mod params;
mod pressure_max;
mod refine;
mod resume;
mod run;
mod settings;
mod state;
mod walk;

pub use context::Counters;
pub use encode::packing_from_state;
pub use error::{InvalidParams, ProtocolError, ResumeError};
pub use family::sample_phis;
pub use header::params_from_header;
pub use locate::{LocatedChange, locate_change};
pub use params::{ProtocolMode, ProtocolParams, RunParams};
pub use refine::{Event, REFINE_ULPS, Refinement};
pub use resume::{ResumePoint, resume_point};
pub use run::{RunSummary, StateRow, resume_trajectory, run_trajectory};
pub use settings::Settings;
pub use state::{LabeledState, RelaxedState};
