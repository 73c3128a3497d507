//! Contact changes classified as point or jump changes (PHYSICS.md 6).
//!
//! Criterion (continuity, not the number of contacts): the bracket records,
//! after each bisection step, its relative width in P and the largest
//! non-affine displacement between its two end states. Across a point change
//! positions are continuous, so that displacement shrinks in proportion to
//! the width; across a jump (an instability) it stays finite. With `w` and `u`
//! the width and displacement at the first and the last recorded step, the
//! change is a **point** change when the log-log slope
//! `s = ln(u_last/u_first) / ln(w_last/w_first)` is at least
//! [`POINT_SLOPE_MIN`] (= 0.5: halfway between continuity, s = 1, and a jump,
//! s = 0) and the final displacement is below [`JUMP_DISPLACEMENT_MIN`]
//! (= 1e-2 sigma_s) — otherwise a **jump**. A bracket that ended on a jump
//! over the acceptance window (a few ulps of phi apart, finite width in P) is
//! a jump. Brackets with fewer than two recorded steps are classified by the
//! final displacement alone.

use super::Trajectory;
use crate::msg;

/// Slope threshold of the continuity test.
pub const POINT_SLOPE_MIN: f64 = 0.5;
/// Smallest final displacement (sigma_s) that makes a change a jump regardless
/// of the slope.
pub const JUMP_DISPLACEMENT_MIN: f64 = 1e-2;

/// Point or jump.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ChangeKind {
    /// Continuous positions: a contact closes or opens (or a rattler joins or leaves).
    Point,
    /// A rearrangement: positions jump.
    Jump,
}

/// One classified change.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ClassifiedChange {
    /// Index of the change in the recording.
    pub change_index: u64,
    /// Ladder states it lies between.
    pub from_state: u64,
    /// Upper ladder state.
    pub to_state: u64,
    /// Point or jump.
    pub kind: ChangeKind,
    /// Bracket ends' pressures.
    pub pressure_lower: f64,
    /// Upper end.
    pub pressure_upper: f64,
    /// Final relative width.
    pub relative_width: f64,
    /// Contacts added / removed.
    pub added: usize,
    /// Removed.
    pub removed: usize,
    /// Rattlers that joined the backbone / left it.
    pub rattlers_left: usize,
    /// Became rattlers.
    pub rattlers_entered: usize,
    /// Largest non-affine displacement across the bracket.
    pub max_displacement: f64,
    /// The continuity slope (NaN with fewer than two steps).
    pub slope: f64,
    /// `DeltaG = G(P*+) - G(P*-)`, from the bracket's end states.
    pub delta_g: f64,
    /// `N_c - N_c^0` after the change.
    pub excess_after: i32,
}

/// Classifies one change.
#[must_use]
pub fn classify(c: &msg::ContactChange) -> ClassifiedChange {
    let (w, u) = (&c.history_rel_width, &c.history_max_displacement);
    let slope =
        if w.len() >= 2 && u.len() == w.len() && w[0] > 0.0 && *w.last().unwrap_or(&0.0) > 0.0 {
            let (w0, w1, u0, u1) = (w[0], w[w.len() - 1], u[0], u[u.len() - 1]);
            if u0 > 0.0 && u1 > 0.0 && w1 < w0 {
                (u1 / u0).ln() / (w1 / w0).ln()
            } else {
                f64::NAN
            }
        } else {
            f64::NAN
        };
    let disp = c.max_nonaffine_displacement;
    let window_jump = c.upper.as_ref().is_some_and(|s| {
        s.pressure_target == c.lower.as_ref().map_or(f64::NAN, |l| l.pressure_target)
    }) && c.relative_width > 0.0;
    let kind = if window_jump || disp >= JUMP_DISPLACEMENT_MIN || slope < POINT_SLOPE_MIN {
        ChangeKind::Jump
    } else {
        ChangeKind::Point
    };
    let g = |m: &Option<msg::Moduli>| m.as_ref().map_or(f64::NAN, |m| m.g);
    ClassifiedChange {
        change_index: c.change_index,
        from_state: c.from_state_index,
        to_state: c.to_state_index,
        kind,
        pressure_lower: c.lower.as_ref().map_or(f64::NAN, |s| s.pressure),
        pressure_upper: c.upper.as_ref().map_or(f64::NAN, |s| s.pressure),
        relative_width: c.relative_width,
        added: c.added_i.len(),
        removed: c.removed_i.len(),
        rattlers_left: c.rattlers_left.len(),
        rattlers_entered: c.rattlers_entered.len(),
        max_displacement: disp,
        slope,
        delta_g: g(&c.upper_moduli) - g(&c.lower_moduli),
        excess_after: c.upper.as_ref().map_or(0, |s| s.excess_contacts),
    }
}

/// Classifies every change of a trajectory.
#[must_use]
pub fn changes(t: &Trajectory) -> Vec<ClassifiedChange> {
    t.changes.iter().map(classify).collect()
}
