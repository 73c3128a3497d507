//! jamrec: jammed soft-sphere packings compressed isotropically above jamming
//! onset, their exact shear and bulk moduli, and typed recordings of every step.
//!
//! The workspace's crate graph is the architecture (see `../shared/STYLE.md`):
//! `jamrec-msg` (the message types generated from `schemas/`, the sinks, the
//! MCAP and JSON Lines writers and reader) <- `jamrec-sim` ([`space`] ->
//! [`energy`] -> [`minimize`] -> [`elastic`] -> [`protocol`]) and
//! `jamrec-analysis` ([`analysis`], which cannot import the simulator) and
//! `jamrec-view` (the Rerun sink) <- this package: the two command-line
//! tools and this facade, which keeps every module at one path for the
//! binaries, tests, benches and examples.

pub use jamrec_analysis as analysis;
pub use jamrec_msg::{msg, scratch};
pub use jamrec_sim::{elastic, energy, minimize, packing_file, protocol, space, study};

pub mod usage;

/// Recording: the sinks, writers and reader of `jamrec-msg`, and the Rerun
/// sink of `jamrec-view`.
pub mod record {
    pub use jamrec_msg::record::*;
    pub use jamrec_view::{RerunSink, RerunTargets};
}
