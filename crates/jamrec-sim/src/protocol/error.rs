//! Errors of the protocol.

use crate::record::RecordError;

/// Why a trajectory could not be completed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// Invalid parameters (one line naming the offender).
    #[error("invalid parameter: {0}")]
    InvalidParams(String),
    /// A target pressure needs steps finer than floating point resolves.
    #[error(
        "target pressure {target:e} cannot be resolved: step dphi {dphi:e} at phi {phi} is below floating-point resolution"
    )]
    Resolution {
        /// Target pressure.
        target: f64,
        /// Packing fraction of the last state below.
        phi: f64,
        /// Step that no longer changes phi.
        dphi: f64,
    },
    /// Too many compression steps for one target.
    #[error("target pressure {target:e} not reached in {steps} compression steps")]
    TargetNotReached {
        /// Target pressure.
        target: f64,
        /// Steps taken.
        steps: u64,
    },
    /// The alpha switch left the seed above the first target of the ladder.
    #[error(
        "after switching to alpha = {alpha} the seed packing has P = {pressure:e}, above the first target {target:e}: lower the seed pressure (--seed-pressure) or raise --p-min"
    )]
    SwitchAboveTarget {
        /// The run's alpha.
        alpha: f64,
        /// Pressure after the switch.
        pressure: f64,
        /// First target.
        target: f64,
    },
    /// The box became too small for the minimum-image convention.
    #[error(
        "box side {box_len} is less than twice the interaction range {range}: use more particles"
    )]
    BoxTooSmall {
        /// Box side.
        box_len: f64,
        /// Interaction range plus neighbour skin.
        range: f64,
    },
    /// A recording cannot be resumed.
    #[error("cannot resume: {0}")]
    Resume(String),
    /// A sink failed.
    #[error(transparent)]
    Record(#[from] RecordError),
}
