//! `G = G_f + G_r` along one trajectory (PHYSICS.md 7): `G_r(P)` is the sum of
//! the jumps `DeltaG` of the changes below `P` (jump changes always; point
//! changes too unless excluded), `G_f = G - G_r` the continuous variation
//! along families. Degenerate changes (several events within ulps, positions
//! continuous) count as point changes here: `--exclude-point` leaves out both;
//! unresolved changes (a Newton bracket too wide to judge) always count, as
//! jumps do.
//! `DeltaG` is `G(P*+) - G(P*-)`, each side where a pressure-controlled
//! protocol sees its family ([`ClassifiedChange::delta_g`]): the bracket's
//! ends, or, past the lower family's pressure maximum, the family's state
//! at that maximum, and above a fold of the new family, its state at `P*`
//! on the rising side (both recorded with the change, format 1.3). A change
//! whose new family is never visited under pressure control hands its jump
//! to the next change. The variant `G_r^fit` ([`fit_delta_g`]) takes each
//! side from its family's fit at the same pressure.

use super::{ChangeKind, ClassifiedChange, Family, FittedFamily, Trajectory};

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
    /// `G_f` with the fitted variant of `DeltaG`: `G - G_r^fit`.
    pub g_f_fit: f64,
    /// `G_r^fit`: sum of the fitted `DeltaG` below this state
    /// ([`ClassifiedChange::delta_g_fit`]).
    pub g_r_fit: f64,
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
    let counted = |c: &&ClassifiedChange| {
        include_point || matches!(c.kind, ChangeKind::Jump | ChangeKind::Unresolved)
    };
    t.states
        .iter()
        .map(|s| {
            let below = || {
                changes
                    .iter()
                    .filter(|c| c.to_state <= s.index)
                    .filter(counted)
            };
            let sum = |v: fn(&ClassifiedChange) -> f64| {
                below()
                    .map(v)
                    .filter(|d| d.is_finite())
                    .fold(0.0, |a, d| a + d)
            };
            let g_r = sum(|c| c.delta_g);
            let g_r_fit = sum(|c| c.delta_g_fit);
            Decomposed {
                index: s.index,
                target: s.target,
                pressure: s.pressure,
                g: s.g,
                g_f: s.g - g_r,
                g_r,
                g_f_fit: s.g - g_r_fit,
                g_r_fit,
                excess_contacts: s.excess_contacts,
            }
        })
        .collect()
}

/// Sets the fitted variant of every change's `DeltaG` (PHYSICS.md 7: "the
/// family's fit extrapolated to `P*`"): `G_fit,above(P) - G_fit,below(P)`
/// at the pressure `P` where the state-based `G(P*-)` was taken, the family
/// below being the one the change (or the first change carried into it)
/// closes and the family above the one it opens. A side whose family has no
/// fit (fewer than `MIN_FIT_STATES` states) keeps its recorded state.
pub fn fit_delta_g(families: &[Family], fits: &[FittedFamily], changes: &mut [ClassifiedChange]) {
    let fit_of = |pick: &dyn Fn(&Family) -> Option<usize>, k: usize| {
        families
            .iter()
            .zip(fits)
            .find(|(f, _)| pick(f) == Some(k))
            .and_then(|(_, fit)| fit.g.as_ref())
    };
    let index_of = |change_index: u64| changes.iter().position(|c| c.change_index == change_index);
    let values: Vec<(f64, u8)> = changes
        .iter()
        .enumerate()
        .map(|(k, c)| {
            if !c.delta_g.is_finite() {
                return (f64::NAN, 0);
            }
            let p = c.pressure_before;
            let first = index_of(c.delta_g_from).unwrap_or(k);
            let below = fit_of(&|f| f.closed_by, first).map(|f| f.eval(p));
            let above = fit_of(&|f| f.opened_by, k).map(|f| f.eval(p));
            let sides = u8::from(below.is_some()) + u8::from(above.is_some());
            let value = above.unwrap_or(c.g_after) - below.unwrap_or(c.g_before);
            (value, sides)
        })
        .collect();
    for (c, (v, n)) in changes.iter_mut().zip(values) {
        c.delta_g_fit = v;
        c.delta_g_fit_sides = n;
    }
}
