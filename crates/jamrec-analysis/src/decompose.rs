//! `G = G_f + G_r` along one trajectory (PHYSICS.md 7): `G_r(P)` is the sum of
//! the jumps `DeltaG` of the changes below `P` (jump changes always; point
//! changes too unless excluded), `G_f = G - G_r` the continuous variation
//! along families. Degenerate changes (several events within ulps, positions
//! continuous) count as point changes here: `--exclude-point` leaves out both;
//! unresolved changes (a Newton bracket too wide to judge) always count, as
//! jumps do.
//! `DeltaG` is the state just above minus the state just below `P*`
//! ([`ClassifiedChange::delta_g`]): for a jump whose lower end lies past its
//! family's pressure maximum (on the way to a fold, where `G` runs to minus
//! infinity), the state below is the family's state at its maximum, recorded
//! with the change (format 1.3); otherwise the bracket's lower end.

use super::{ChangeKind, ClassifiedChange, Trajectory};

/// One state's decomposition.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Decomposed {
    /// Ladder index.
    pub index: u64,
    /// Target pressure.
    pub target: f64,
    /// Pressure.
    pub pressure: f64,
    /// `G`.
    pub g: f64,
    /// `G_f = G - G_r`.
    pub g_f: f64,
    /// `G_r`: sum of the `DeltaG` below this state.
    pub g_r: f64,
    /// `N_c - N_c^0`.
    pub excess_contacts: i32,
}

/// Decomposes `G` on every state. `include_point`: count point changes in
/// `G_r` (the default; PHYSICS.md offers excluding them for alpha > 2).
#[must_use]
pub fn decompose(
    t: &Trajectory,
    changes: &[ClassifiedChange],
    include_point: bool,
) -> Vec<Decomposed> {
    t.states
        .iter()
        .map(|s| {
            let g_r: f64 = changes
                .iter()
                .filter(|c| c.to_state <= s.index)
                .filter(|c| {
                    include_point || matches!(c.kind, ChangeKind::Jump | ChangeKind::Unresolved)
                })
                .map(|c| c.delta_g)
                .filter(|d| d.is_finite())
                .fold(0.0, |a, d| a + d);
            Decomposed {
                index: s.index,
                target: s.target,
                pressure: s.pressure,
                g: s.g,
                g_f: s.g - g_r,
                g_r,
                excess_contacts: s.excess_contacts,
            }
        })
        .collect()
}
