//! The analyses of PHYSICS.md 6 and 7, computed from recorded messages alone.
//!
//! This crate depends only on `jamrec-msg`, the message types
//! ([`jamrec_msg::msg`]) and the recording layer's
//! [`Message`](jamrec_msg::record::Message) and reader, never on the
//! simulator (`jamrec-sim`): an import of it is a compile error.
//! `jamreplay` rebuilds everything from recordings, and `jamrec run` calls
//! the same code on its in-memory messages for its summary.

// The recording layer, at the paths the modules use (`crate::msg`,
// `crate::record`).
use jamrec_msg::{msg, record};

pub mod archive;
pub mod bootstrap;
mod changes;
pub mod claims;
pub mod classes;
mod decompose;
mod ensemble;
mod families;
mod family_fit;
pub mod figure;
pub mod fit;
mod geometry;
mod group;
mod trajectory;

pub use changes::{
    ChangeKind, ClassifiedChange, JUMP_DISPLACEMENT_MIN, KindRule, NARROW_PHI_WIDTH,
    POINT_SLOPE_MIN, POSITION_CONTINUITY_MAX, PRESSURE_CONTINUITY_MAX, ProtocolLabel,
    RESOLVED_PHI_WIDTH, VELOCITY_MAX, changes, classify, continuity,
};
pub use classes::{FamilyClass, FamilyClassStats};
pub use decompose::{Decomposed, decompose, fit_delta_g};
pub use ensemble::{GridPoint, GroupKey, MeanSe, grid, mean_se, p_minus};
pub use families::{Family, Member, families, member_point};
pub use family_fit::{
    FOLD_LAMBDA_FRACTION, FamilyColumns, FittedFamily, FoldCut, FoldStatus, MIN_FIT_DECADES,
    MIN_FIT_STATES, fit_families, onset_family,
};
pub use group::{
    EnsembleAnalysis, GroupAnalysis, GroupStatistic, ScalingIntervals, SizeScaling,
    analyze_ensemble, analyze_ensemble_with, analyze_group, analyze_group_with, by_size,
    group_runs, group_values, pnorm_of, pnorm_of_grid, scaling_intervals,
};
pub use trajectory::{End, StatePoint, Trajectory};

use crate::record::Message;

/// Why an analysis cannot run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnalysisError {
    /// The messages have no run header.
    #[error("no run header: not a recording of a trajectory")]
    NoHeader,
}

/// Everything per trajectory.
#[derive(Clone, Debug)]
pub struct RunAnalysis {
    /// The trajectory.
    pub trajectory: Trajectory,
    /// Its families.
    pub families: Vec<Family>,
    /// Its families' fits, one per family.
    pub fits: Vec<FittedFamily>,
    /// Its classified changes.
    pub changes: Vec<ClassifiedChange>,
    /// `G = G_f + G_r` on every state.
    pub decomposed: Vec<Decomposed>,
    /// `P_-` of the onset family.
    pub p_minus: Option<f64>,
}

/// Runs every per-trajectory analysis on a message stream.
pub fn analyze(messages: &[Message], include_point: bool) -> Result<RunAnalysis, AnalysisError> {
    let trajectory = Trajectory::from_messages(messages)?;
    let families = families(&trajectory);
    let fits = fit_families(&trajectory, &families);
    let mut changes = changes(&trajectory);
    fit_delta_g(&families, &fits, &mut changes);
    let decomposed = decompose(&trajectory, &changes, include_point);
    let p_minus = p_minus(&trajectory, &families);
    Ok(RunAnalysis {
        trajectory,
        families,
        fits,
        changes,
        decomposed,
        p_minus,
    })
}
