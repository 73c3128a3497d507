//! Errors of the protocol.

use crate::minimize::FireParamsError;
use crate::record::RecordError;

/// Why a trajectory could not be completed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// Invalid parameters (one line naming the offender; the message
    /// includes it, so it is no [`source`](std::error::Error::source)).
    #[error("invalid parameter: {0}")]
    InvalidParams(InvalidParams),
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
    /// A recording cannot be resumed (the message includes why, so it is no
    /// [`source`](std::error::Error::source)).
    #[error("cannot resume: {0}")]
    Resume(ResumeError),
    /// A sink failed.
    #[error(transparent)]
    Record(#[from] RecordError),
}

impl From<InvalidParams> for ProtocolError {
    fn from(e: InvalidParams) -> Self {
        Self::InvalidParams(e)
    }
}

impl From<ResumeError> for ProtocolError {
    fn from(e: ResumeError) -> Self {
        Self::Resume(e)
    }
}

/// Which parameter of a run (or of a call into the protocol) is unusable,
/// with the offending values. The message is one line naming the parameter
/// by its CLI flag or config key.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InvalidParams {
    /// The dimension is neither 2 nor 3.
    #[error("dim must be 2 or 3, got {dim}")]
    Dim {
        /// The dimension given.
        dim: usize,
    },
    /// The particle number is odd or below 16.
    #[error("n must be an even number of at least 16, got {n}")]
    ParticleCount {
        /// The particle number given.
        n: usize,
    },
    /// So few particles that the box at the densest state of the ladder is
    /// smaller than twice the interaction range.
    #[error(
        "n = {n} is too small in {dim}D: the box side ({side:.2}) must stay above twice the interaction range ({range:.2})"
    )]
    TooFewParticles {
        /// The particle number.
        n: usize,
        /// The dimension.
        dim: usize,
        /// Box side at the densest packing fraction the ladder reaches.
        side: f64,
        /// Largest diameter plus the neighbour skin.
        range: f64,
    },
    /// The exponent of the potential is not a finite number >= 2.
    #[error("alpha must be a finite number >= 2, got {alpha}")]
    Alpha {
        /// The exponent given.
        alpha: f64,
    },
    /// Explicit diameters that are not `n` positive finite numbers.
    #[error("diameters must be n positive finite numbers")]
    Diameters,
    /// A setting that must be positive and finite is not.
    #[error("{name} must be a positive finite number, got {value}")]
    NotPositive {
        /// The setting (CLI flag or config key).
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A setting outside the range it must lie in.
    #[error("{name} must be {allowed}, got {value}")]
    OutOfRange {
        /// The setting (CLI flag or config key).
        name: &'static str,
        /// Its value.
        value: f64,
        /// The range, as the message states it (`in [1, 10]`, `below 0.1`).
        allowed: &'static str,
    },
    /// The lowest target pressure is not below the highest.
    #[error("p-min ({min:e}) must be below p-max ({max:e})")]
    PressureOrder {
        /// `p-min`.
        min: f64,
        /// `p-max`.
        max: f64,
    },
    /// The bracket width is not in `[1000 zeta, 1)`.
    #[error("bracket-width must lie in [1000 zeta, 1), got {width} with zeta {zeta}")]
    BracketWidth {
        /// `bracket-width`.
        width: f64,
        /// `zeta`.
        zeta: f64,
    },
    /// Newton's step cap is 0.
    #[error("newton.max_steps must be at least 1")]
    NoNewtonSteps,
    /// Secant steps with the Newton protocol: `secant` is a variant of the
    /// reference protocol, and the Newton protocol steps by B.
    #[error(
        "secant is a variant of the reference protocol and cannot be combined with protocol newton (the Newton protocol steps by B)"
    )]
    SecantWithNewton,
    /// Family samples asked of a run that does not walk its families.
    #[error(
        "family-samples needs the Newton protocol with brackets (the families are followed by continuation only there)"
    )]
    FamilySamplesNeedWalk,
    /// A FIRE setting is unusable.
    #[error(transparent)]
    Fire(#[from] FireParamsError),
    /// A trajectory of one dimension run with the engine of another.
    #[error("dim {dim} run with a {engine}D engine")]
    RunEngineDim {
        /// The parameters' dimension.
        dim: usize,
        /// The engine's dimension.
        engine: usize,
    },
    /// A change located with the engine of another dimension.
    #[error("dim {dim} located with a {engine}D engine")]
    LocateEngineDim {
        /// The parameters' dimension.
        dim: usize,
        /// The engine's dimension.
        engine: usize,
    },
    /// Locating a change with the reference protocol's parameters.
    #[error("locating a change needs the Newton protocol")]
    LocateNeedsNewton,
    /// Locating a change towards a packing fraction not above the packing's.
    #[error("phi_max {phi_max} is not above the packing's phi {phi}")]
    PhiMaxNotAbove {
        /// The packing fraction asked for.
        phi_max: f64,
        /// The packing's own.
        phi: f64,
    },
}

/// What is wrong with a recording to resume or fork: its header, or the
/// state asked for.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ResumeError {
    /// The recording has no run header.
    #[error("the recording has no run header")]
    NoHeader,
    /// The header has no FIRE settings.
    #[error("header has no FIRE settings")]
    NoFireSettings,
    /// The header's protocol code is none this build knows.
    #[error("unknown protocol {code} in the header")]
    UnknownProtocol {
        /// The recorded code.
        code: i32,
    },
    /// The header records the Newton protocol with secant steps: a hybrid
    /// that `jamrec study` ran for `secant = true` before the protocol key,
    /// and that no run is continued in.
    #[error(
        "the header records protocol NEWTON with secant_steps, a hybrid no longer run: rerun the trajectory (secant needs protocol reference)"
    )]
    SecantWithNewton,
    /// The header's dense-solver limit exceeds this machine's `usize`.
    #[error("the header's dense_fallback_max does not fit this machine")]
    DenseFallbackTooLarge {
        /// The recorded limit.
        value: u64,
    },
    /// The header's target ladder is not the one its parameters give.
    #[error("the header's target ladder does not match its parameters")]
    LadderMismatch,
    /// The state asked for is not a complete accepted ladder state.
    #[error("state {state} is not a complete accepted state of the recording")]
    NotComplete {
        /// The ladder index asked for.
        state: usize,
    },
    /// The recording has no complete accepted ladder state at all.
    #[error("the recording has no complete accepted state")]
    NoCompleteState,
    /// No accepted ladder state precedes the resume point.
    #[error("no accepted state before the resume point")]
    NoStateBefore,
    /// The state's dimension or particle count is not the header's.
    #[error("state {state} does not match the header's dimension and particle count")]
    ShapeMismatch {
        /// The ladder index of the state.
        state: usize,
    },
    /// The state's minimizer status is unspecified or unknown.
    #[error("state {state}: unknown minimizer status {code}")]
    UnknownMinimizerStatus {
        /// The ladder index of the state.
        state: usize,
        /// The recorded code.
        code: i32,
    },
    /// Measuring the recorded positions does not give the recorded pressure
    /// bit for bit.
    #[error("state {state} does not reproduce its recorded pressure: recorded with another build?")]
    PressureNotReproduced {
        /// The ladder index of the state.
        state: usize,
        /// The recorded pressure.
        recorded: f64,
        /// The pressure measured now.
        measured: f64,
    },
}
