//! Contact changes classified as point, jump or degenerate changes
//! (PHYSICS.md 6), from the recorded end states alone, never from the
//! protocol's own event label.
//!
//! # The Newton protocol: continuity at the rounding level
//!
//! The Newton protocol brackets every change to a few ulps of phi, so across
//! a point change the state is continuous *at the rounding level*, while
//! across a jump P or the positions differ by a finite amount. Two
//! statistics measure it, each in units of its own rounding level, from the
//! two end states `l` (lower) and `u` (upper) of the bracket and their moduli:
//!
//! - **Pressure.** `P(ln phi)` is continuous and piecewise smooth across a
//!   point change, with slope `B_l` below the change and `B_u` above it
//!   (`B = dP/d ln phi`, PHYSICS.md 9). So `DeltaP = P_u - P_l` lies between
//!   `B_l Delta ln phi` and `B_u Delta ln phi` (to second order in the
//!   width). The residual `r_P` is the distance of `DeltaP` from that
//!   interval (zero inside it). Near onset `B Delta ln phi` is 1e-8 of P
//!   across 4 ulps, far above P's rounding, so it must be removed. The unit
//!   is P's rounding level: the change in P when every separation moves by
//!   `eps_mach L`, plus the forces' own rounding,
//!   `u_P = eps_mach sum_contacts (L U''(r) r + |U'(r)| r) / (d L^d)`
//!   (about 1e-9 P at onset for alpha = 2, as PHYSICS.md 9 says), the larger
//!   of the two ends'. Statistic: `c_P = r_P / u_P`.
//! - **Positions.** The largest backbone non-affine displacement
//!   `|x_u - (L_u/L_l) x_l - t|` (minimum image), with `t` the mean
//!   translation of the backbone removed, over the particles that are
//!   non-rattlers at both ends, in units of the positions' rounding level
//!   `u_x = eps_mach max|x|`: `c_x`. The family's non-affine tangent moves
//!   particles by `|dx/d ln phi| Delta ln phi`, a few `eps_mach` per unit
//!   of `|dx/d ln phi|` across ulps, which this unit absorbs; it is not
//!   subtracted (the replay has no Hessian).
//!
//! An elementary event is one contact added or removed with the rattler set
//! unchanged, or one particle joining (leaving) the backbone with only its
//! own contacts added (removed).
//!
//! The change is **continuous** when `c_P` is at most
//! [`PRESSURE_CONTINUITY_MAX`] and `c_x` at most [`POSITION_CONTINUITY_MAX`]
//! rounding units. Then it is a **point** change when it is one elementary
//! event and `N_c - N_c^0` changes by exactly one (a contact forms or opens,
//! or a rattler joins with `d + 1` contacts), and **degenerate** otherwise: several events within ulps of
//! each other, counted apart and never folded into either class. A
//! discontinuity in P or in positions is a **jump**, and so are a collapse
//! (the upper end at P = 0) and a re-jamming (the lower end at P = 0),
//! whatever the statistics say. Each threshold sits inside an empty gap of
//! decades between the continuous changes and the jumps of the equivalence
//! ensembles (README, "Point, jump or degenerate"): 4.5 decades for `c_P`
//! (no kind changes when its threshold is multiplied or divided by 100),
//! 3.5 for `c_x` (none under a factor 30 either way).
//!
//! # Newton brackets the refinement left wide
//!
//! A Newton bracket wider than [`NARROW_PHI_WIDTH`] in `ln phi` (the
//! refinement did not reach ulps; today after most instabilities, see issue
//! 18) cannot be judged on positions at the rounding level: the family's
//! non-affine tangent moves them by `|dx/d ln phi| Delta ln phi` across it.
//! Up to [`RESOLVED_PHI_WIDTH`] the **width** rule asks that the displacement
//! shrink with the width: the non-affine velocity
//! `c_v = u / (|Delta ln phi| max|x|)` (measured: at most about 10 on
//! continuous changes, 4e4 and more on jumps) is at most [`VELOCITY_MAX`],
//! and `c_P` (whose interval allows for the width exactly) at most
//! [`PRESSURE_CONTINUITY_MAX`]. A wider bracket is **unresolved**: a point change's
//! tangent moves particles across it as far as a small rearrangement does, so
//! neither kind can be claimed. Unresolved changes are counted apart, like
//! degenerate ones; `G_r` always counts them (as it does jumps).
//!
//! # The reference protocol: the continuity slope
//!
//! The reference protocol's brackets are 1e-4 wide in P. Each records, after
//! each bisection step, its relative width in P and the largest non-affine
//! displacement between its two end states. Across a point change positions
//! are continuous, so that displacement shrinks in proportion to the width;
//! across a jump (an instability) it stays finite. With `w` and `u` the width
//! and displacement at the first and the last recorded step, the change is
//! continuous when the log-log slope `s = ln(u_last/u_first) /
//! ln(w_last/w_first)` is at least [`POINT_SLOPE_MIN`] (= 0.5: halfway
//! between continuity, s = 1, and a jump, s = 0) and the final displacement
//! is below [`JUMP_DISPLACEMENT_MIN`] (= 1e-2 sigma_s). A continuous change is
//! then a point change, or degenerate when `N_c - N_c^0` changes by other
//! than one, by the same count rule as above. Brackets with fewer than two
//! recorded steps are judged by the final displacement alone. Recordings of
//! format 1.0 carry no protocol and are reference recordings.

use super::Trajectory;
use crate::geometry::min_image;
use crate::msg;

/// Slope threshold of the continuity test of reference-protocol brackets.
pub const POINT_SLOPE_MIN: f64 = 0.5;
/// Smallest final displacement (sigma_s) that makes a reference-protocol
/// change a jump regardless of the slope.
pub const JUMP_DISPLACEMENT_MIN: f64 = 1e-2;
/// Largest `c_P` (the pressure's discontinuity in units of its rounding
/// level) of a continuous change of the Newton protocol. Measured on the
/// equivalence ensembles (README): continuous changes reach 370, jumps start
/// at 1.3e7.
pub const PRESSURE_CONTINUITY_MAX: f64 = 1e5;
/// Largest `c_x` (the backbone's non-affine displacement in units of the
/// positions' rounding level) of a continuous change of the Newton
/// protocol. Measured (README): continuous changes reach 6.1e5 (positions of
/// a Newton state near a soft mode are accurate to its force floor over
/// `lambda_min`, not to `eps_mach`), jumps start at 1.8e9.
pub const POSITION_CONTINUITY_MAX: f64 = 3e7;
/// Widest bracket in phi, `ln(phi_u / phi_l)`, whose positions the
/// rounding-level test judges (about 4500 ulps); wider Newton brackets are
/// judged by the width rule.
pub const NARROW_PHI_WIDTH: f64 = 1e-12;
/// Widest Newton bracket in `ln phi` that the width rule judges; wider ones
/// are unresolved.
pub const RESOLVED_PHI_WIDTH: f64 = 1e-8;
/// Largest non-affine velocity `c_v = u / (|Delta ln phi| max|x|)` of a
/// continuous change under the width rule.
pub const VELOCITY_MAX: f64 = 1e3;

/// Point, jump or degenerate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ChangeKind {
    /// Continuous, and `N_c - N_c^0` changes by one: a contact closes or
    /// opens, or a rattler joins.
    Point,
    /// A rearrangement, a collapse or a re-jamming: P or positions jump.
    Jump,
    /// Continuous, but `N_c - N_c^0` changes by other than one: several
    /// events within the bracket (a few ulps of phi).
    Degenerate,
    /// A Newton bracket too wide (more than [`RESOLVED_PHI_WIDTH`] in
    /// `ln phi`) to tell continuity from a small rearrangement.
    Unresolved,
}

impl ChangeKind {
    /// The kind's name in tables and archives.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Point => "point",
            Self::Jump => "jump",
            Self::Degenerate => "degenerate",
            Self::Unresolved => "unresolved",
        }
    }
}

/// Which rule decided a change's kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum KindRule {
    /// Continuity at the rounding level (Newton protocol, narrow bracket).
    Rounding,
    /// The displacement shrinks with the width, and P is continuous (Newton
    /// protocol, a bracket between [`NARROW_PHI_WIDTH`] and
    /// [`RESOLVED_PHI_WIDTH`]).
    Width,
    /// A Newton bracket wider than [`RESOLVED_PHI_WIDTH`]: no kind.
    Unresolved,
    /// The continuity slope of the bisection history (reference protocol).
    Slope,
    /// One end is unjammed (P = 0): a collapse or a re-jamming.
    Unjammed,
}

/// What the protocol said the change was (its event label), kept beside
/// the replay's own kind for comparison, never used to decide it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProtocolLabel {
    /// No label (format 1.0).
    None,
    /// A gap closed.
    ContactFormed,
    /// A contact opened.
    ContactOpened,
    /// P jumped over the acceptance window between states ulps apart.
    Instability,
    /// Several contacts or rattlers changed without a jump of P.
    Rearrangement,
}

impl ProtocolLabel {
    fn of(event: i32) -> Self {
        match msg::ChangeEvent::try_from(event) {
            Ok(msg::ChangeEvent::ContactFormed) => Self::ContactFormed,
            Ok(msg::ChangeEvent::ContactOpened) => Self::ContactOpened,
            Ok(msg::ChangeEvent::Instability) => Self::Instability,
            Ok(msg::ChangeEvent::Rearrangement) => Self::Rearrangement,
            _ => Self::None,
        }
    }

    /// The kind this label implies: one contact is a point change, an
    /// instability a jump, a rearrangement degenerate (`None` without a
    /// label).
    #[must_use]
    pub fn implied_kind(self) -> Option<ChangeKind> {
        match self {
            Self::None => None,
            Self::ContactFormed | Self::ContactOpened => Some(ChangeKind::Point),
            Self::Instability => Some(ChangeKind::Jump),
            Self::Rearrangement => Some(ChangeKind::Degenerate),
        }
    }

    /// The label's name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "-",
            Self::ContactFormed => "formed",
            Self::ContactOpened => "opened",
            Self::Instability => "instability",
            Self::Rearrangement => "rearrangement",
        }
    }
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
    /// Point, jump or degenerate.
    pub kind: ChangeKind,
    /// The rule that decided it.
    pub rule: KindRule,
    /// The protocol's own label (not used for the kind).
    pub protocol_label: ProtocolLabel,
    /// Bracket ends' pressures.
    pub pressure_lower: f64,
    /// Upper end.
    pub pressure_upper: f64,
    /// Final relative width in P.
    pub relative_width: f64,
    /// Relative width in phi, `ln(phi_u / phi_l)`.
    pub phi_width: f64,
    /// Contacts added / removed.
    pub added: usize,
    /// Removed.
    pub removed: usize,
    /// Rattlers that joined the backbone / left it.
    pub rattlers_left: usize,
    /// Became rattlers.
    pub rattlers_entered: usize,
    /// Largest non-affine displacement across the bracket (as recorded).
    pub max_displacement: f64,
    /// The continuity slope (NaN with fewer than two steps).
    pub slope: f64,
    /// `c_P`: the pressure's discontinuity in units of its rounding level
    /// (NaN when an end lacks its state or moduli).
    pub continuity_pressure: f64,
    /// `c_x`: the backbone's largest non-affine displacement, mean
    /// translation removed, in units of the positions' rounding level (NaN
    /// when an end lacks positions).
    pub continuity_positions: f64,
    /// `c_v = u / (|Delta ln phi| max|x|)`: the same displacement per unit
    /// width (the width rule's statistic).
    pub continuity_velocity: f64,
    /// `DeltaG = G(P*+) - G(P*-)`, each side taken where a
    /// pressure-controlled protocol (the paper's bisection in P included)
    /// sees its family (issue 18 item 5; [`g_before`](Self::g_before),
    /// [`g_after`](Self::g_after)). When the family above is never visited
    /// under pressure control (it folds before its `B` turns positive), the
    /// change's jump is carried by the next change
    /// ([`delta_g_carried`](Self::delta_g_carried)): this one is NaN and
    /// the next one's spans both, from this one's `G(P*-)`. NaN also when a
    /// side is unknown (its moduli unusable, or a lower end past its
    /// maximum with no maximum recorded).
    pub delta_g: f64,
    /// `G(upper end) - G(lower end)` whatever the ends (equal to `delta_g`
    /// when both sides are the bracket's ends).
    pub delta_g_lower_end: f64,
    /// `G(P*-)`: the lower end's `G`, or, when the lower end lies past its
    /// family's pressure maximum (`B < 0`, on the way to a fold, where `G`
    /// runs to minus infinity), `G` at that maximum (format 1.3,
    /// `lower_pressure_max`), where a pressure-controlled protocol leaves
    /// the family. NaN when unknown or never visited.
    pub g_before: f64,
    /// `G(P*+)`: the upper end's `G`, or, when the upper end has `B < 0`
    /// (the new family begins just above a fold of its own), `G` of the
    /// first state of the new family a pressure-controlled protocol visits:
    /// at `P*` on its rising side (format 1.3, `upper_landing`). NaN when
    /// unknown or never visited. Files written before `upper_landing`
    /// (`landing_trials` = 0) keep the upper end.
    pub g_after: f64,
    /// `g_before` was taken at the lower family's pressure maximum.
    pub delta_g_at_pressure_max: bool,
    /// `g_after` was taken at the new family's landing state.
    pub delta_g_at_landing: bool,
    /// The family above this change is never visited under pressure control
    /// (recorded: its `B` stays negative up to its next event, format 1.3
    /// `landing_trials` > 0 with no `upper_landing`).
    pub unvisited_above: bool,
    /// This change's jump and the next one's are one pressure-controlled
    /// jump, carried by the next change's `delta_g` (set by [`changes`]
    /// when the next change's lower end confirms the unvisited family: past
    /// its maximum with none found).
    pub delta_g_carried: bool,
    /// `change_index` of the change whose `G(P*-)` this `delta_g` starts
    /// from: this change's own, or the first of the changes carried into it.
    pub delta_g_from: u64,
    /// The variant of PHYSICS.md 7: each side from its own family's fit
    /// `A P^e - B P` evaluated at the pressure where `g_before` was taken
    /// (the lower end's `P*`, or the lower family's maximum); a side whose
    /// family has no fit keeps its recorded state (`g_before`, `g_after`).
    /// NaN where `delta_g` is (set by [`crate::decompose::fit_delta_g`];
    /// NaN until then).
    pub delta_g_fit: f64,
    /// How many of the two sides of `delta_g_fit` come from a fit (0 to 2).
    pub delta_g_fit_sides: u8,
    /// The pressure at which `g_before` was taken (see `delta_g_fit`).
    pub pressure_before: f64,
    /// The protocol's mechanical cause (format 1.3, Newton protocol):
    /// `continuous`, `fold`, `unstable_successor`, `collapse`, `rejamming`,
    /// `relaxed` (FIRE went past the event with no mechanism seen), or
    /// `unspecified` (the reference protocol, older files). Printed
    /// beside the kind, which the replay judges on its own.
    pub cause: &'static str,
    /// The lower end's bulk modulus `B` is negative: it lies between its
    /// family's pressure maximum and a fold (a marginal state, kept out of
    /// fits and means by the replay's statistics that say so).
    pub lower_past_pressure_max: bool,
    /// The upper end's bulk modulus `B` is negative: the new family begins
    /// just above a fold of its own, between that fold and its pressure
    /// minimum (a marginal state, like a lower end past its maximum).
    pub upper_before_pressure_min: bool,
    /// The fold test: `(phi* - phi) / phi` at the lower end, `phi*` where
    /// `lambda_min^2`, linear in phi near a fold, extrapolates to zero from
    /// the lower end and the recorded state at its family's pressure maximum
    /// (NaN without that state or without a softening `lambda_min`).
    pub fold_distance: f64,
    /// The lower end is marginal by the fold test: the extrapolated `phi*`
    /// lies within the change's bracket (at most `4 |Delta ln phi| + 16
    /// eps` above the lower end).
    pub lower_marginal: bool,
    /// `N_c - N_c^0` before the change.
    pub excess_before: i32,
    /// The protocol stopped bracketing its interval here
    /// (`max_changes_per_interval`) while the networks still differed.
    pub interval_truncated: bool,
    /// The bisection hit its step cap before the bracket reached its width.
    pub bracket_step_cap: bool,
    /// `N_c - N_c^0` after the change.
    pub excess_after: i32,
}

impl ClassifiedChange {
    /// A collapse: the upper end is unjammed (`P = 0`).
    #[must_use]
    pub fn is_collapse(&self) -> bool {
        self.pressure_upper.is_nan() || self.pressure_upper <= 0.0
    }

    /// A re-jamming: the lower end is unjammed (`P = 0`), the upper end
    /// the onset of a new family.
    #[must_use]
    pub fn is_rejamming(&self) -> bool {
        self.pressure_lower.is_nan() || self.pressure_lower <= 0.0
    }

    /// A jump between two jammed states (neither a collapse nor a
    /// re-jamming).
    #[must_use]
    pub fn is_jammed_jump(&self) -> bool {
        self.kind == ChangeKind::Jump && !self.is_collapse() && !self.is_rejamming()
    }
}

/// The two continuity statistics `(c_P, c_x)` of a bracket (module docs).
#[must_use]
pub fn continuity(
    lower: &msg::PackingState,
    upper: &msg::PackingState,
    bulk_lower: f64,
    bulk_upper: f64,
    alpha: f64,
) -> (f64, f64) {
    let dlnphi = (upper.phi / lower.phi).ln();
    let dp = upper.pressure - lower.pressure;
    let (b_lo, b_hi) = (bulk_lower * dlnphi, bulk_upper * dlnphi);
    let (b_lo, b_hi) = (b_lo.min(b_hi), b_lo.max(b_hi));
    let r_p = if dp < b_lo {
        b_lo - dp
    } else if dp > b_hi {
        dp - b_hi
    } else {
        0.0
    };
    let u_p = pressure_rounding(lower, alpha).max(pressure_rounding(upper, alpha));
    let c_p = if bulk_lower.is_finite() && bulk_upper.is_finite() {
        r_p / u_p
    } else {
        f64::NAN
    };
    (c_p, position_jump(lower, upper))
}

/// `u_P = eps_mach sum_contacts (L U'' r + |U'| r) / (d L^d)` over the
/// state's backbone contacts.
fn pressure_rounding(s: &msg::PackingState, alpha: f64) -> f64 {
    let d = s.dim as usize;
    let l = s.box_len;
    let mut sum = 0.0;
    for (&i, &j) in s.contact_i.iter().zip(&s.contact_j) {
        let (i, j) = (i as usize, j as usize);
        let (Some(r), Some(&si), Some(&sj)) = (
            separation(s, i, j).map(|v| norm(&v)),
            s.diameters.get(i),
            s.diameters.get(j),
        ) else {
            continue;
        };
        let sigma = 0.5 * (si + sj);
        let delta = (1.0 - r / sigma).max(0.0);
        let u1 = delta.powf(alpha - 1.0) / sigma;
        let u2 = (alpha - 1.0) * delta.powf(alpha - 2.0) / (sigma * sigma);
        sum += (l * u2 + u1) * r;
    }
    f64::EPSILON * sum / (d as f64 * l.powi(d as i32))
}

/// `x_i - x_j` with Lees-Edwards minimum image (PHYSICS.md 1).
fn separation(s: &msg::PackingState, i: usize, j: usize) -> Option<[f64; 3]> {
    let d = s.dim as usize;
    let xi = s.positions.get(i * d..(i + 1) * d)?;
    let xj = s.positions.get(j * d..(j + 1) * d)?;
    let mut v = [0.0; 3];
    for a in 0..d {
        v[a] = xi[a] - xj[a];
    }
    Some(min_image(v, d, s.box_len, s.strain))
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// `c_x`: largest backbone non-affine displacement, mean translation
/// removed, over `eps_mach max|x|`.
fn position_jump(lower: &msg::PackingState, upper: &msg::PackingState) -> f64 {
    let d = lower.dim as usize;
    let n = lower.positions.len() / d.max(1);
    if d == 0 || upper.dim != lower.dim || upper.positions.len() != lower.positions.len() {
        return f64::NAN;
    }
    let rattler = |s: &msg::PackingState, i: u32| s.rattlers.binary_search(&i).is_ok();
    let scale = upper.box_len / lower.box_len;
    let mut na: Vec<[f64; 3]> = Vec::with_capacity(n);
    let mut mean = [0.0; 3];
    for i in 0..n {
        if rattler(lower, i as u32) || rattler(upper, i as u32) {
            continue;
        }
        let mut v = [0.0; 3];
        for a in 0..d {
            v[a] = upper.positions[i * d + a] - scale * lower.positions[i * d + a];
        }
        let v = min_image(v, d, upper.box_len, upper.strain);
        for a in 0..d {
            mean[a] += v[a];
        }
        na.push(v);
    }
    if na.is_empty() {
        return f64::NAN;
    }
    for m in mean.iter_mut() {
        *m /= na.len() as f64;
    }
    let largest = na
        .iter()
        .map(|v| norm(&[v[0] - mean[0], v[1] - mean[1], v[2] - mean[2]]))
        .fold(0.0, f64::max);
    let x_max = lower
        .positions
        .iter()
        .chain(&upper.positions)
        .fold(0.0f64, |m, x| m.max(x.abs()));
    largest / (f64::EPSILON * x_max)
}

/// One elementary event: a single contact added or removed with the
/// rattler set unchanged, or one particle or a cluster of particles (a
/// dimer whose cage closes) joining (leaving) the backbone with only their
/// own contacts added (removed).
fn elementary(c: &msg::ContactChange) -> bool {
    let (added, removed) = (c.added_i.len(), c.removed_i.len());
    let rattlers = c.rattlers_left.len() + c.rattlers_entered.len();
    // Every pair touches the set (a cluster of rattlers joins or leaves
    // together: a dimer whose cage closes brings its own contact).
    let own = |i: &[u32], j: &[u32], set: &[u32]| {
        i.iter()
            .zip(j)
            .all(|(a, b)| set.contains(a) || set.contains(b))
    };
    match (rattlers, c.rattlers_left.len(), c.rattlers_entered.len()) {
        (0, _, _) => added + removed == 1,
        (_, _, 0) => removed == 0 && added > 0 && own(&c.added_i, &c.added_j, &c.rattlers_left),
        (_, 0, _) => {
            added == 0 && removed > 0 && own(&c.removed_i, &c.removed_j, &c.rattlers_entered)
        }
        _ => false,
    }
}

/// The continuity slope of a bisection history (NaN with fewer than two
/// usable steps).
fn history_slope(c: &msg::ContactChange) -> f64 {
    let (w, u) = (&c.history_rel_width, &c.history_max_displacement);
    if w.len() >= 2 && u.len() == w.len() && w[0] > 0.0 && *w.last().unwrap_or(&0.0) > 0.0 {
        let (w0, w1, u0, u1) = (w[0], w[w.len() - 1], u[0], u[u.len() - 1]);
        if u0 > 0.0 && u1 > 0.0 && w1 < w0 {
            return (u1 / u0).ln() / (w1 / w0).ln();
        }
    }
    f64::NAN
}

/// Classifies one change of a recording with header `header` (its protocol
/// chooses the rule, its alpha the rounding level).
#[must_use]
pub fn classify(c: &msg::ContactChange, header: &msg::RunHeader) -> ClassifiedChange {
    let slope = history_slope(c);
    let disp = c.max_nonaffine_displacement;
    // The classifier reads the recorded B whatever its solver (a
    // pseudo-inverse's B only widens the band it allows); DeltaG and the
    // pressure-maximum flag read only usable moduli.
    let bulk = |m: &Option<msg::Moduli>| m.as_ref().map_or(f64::NAN, |m| m.bulk);
    let usable_bulk = |m: &Option<msg::Moduli>| {
        m.as_ref()
            .filter(|m| crate::trajectory::usable_moduli(m))
            .map_or(f64::NAN, |m| m.bulk)
    };
    let (c_p, c_x) = match (&c.lower, &c.upper) {
        (Some(l), Some(u)) => continuity(
            l,
            u,
            bulk(&c.lower_moduli),
            bulk(&c.upper_moduli),
            header.alpha,
        ),
        _ => (f64::NAN, f64::NAN),
    };
    let pressure = |s: &Option<msg::PackingState>| s.as_ref().map_or(f64::NAN, |s| s.pressure);
    let phi = |s: &Option<msg::PackingState>| s.as_ref().map_or(f64::NAN, |s| s.phi);
    let excess = |s: &Option<msg::PackingState>| s.as_ref().map_or(0, |s| s.excess_contacts);
    let (p_lo, p_hi) = (pressure(&c.lower), pressure(&c.upper));
    let phi_width = (phi(&c.upper) / phi(&c.lower)).ln();
    let (excess_before, excess_after) = (excess(&c.lower), excess(&c.upper));
    let one_event = (excess_after - excess_before).abs() == 1 && elementary(c);
    let velocity = c_x * f64::EPSILON / phi_width.abs();
    let newton = header.protocol == msg::Protocol::Newton as i32;
    let (rule, continuous) = if !(p_lo > 0.0 && p_hi > 0.0) {
        (KindRule::Unjammed, false)
    } else if newton && phi_width.abs() <= NARROW_PHI_WIDTH && c_p.is_finite() && c_x.is_finite() {
        (
            KindRule::Rounding,
            c_p <= PRESSURE_CONTINUITY_MAX && c_x <= POSITION_CONTINUITY_MAX,
        )
    } else if newton && phi_width.abs() <= RESOLVED_PHI_WIDTH && c_p.is_finite() && c_x.is_finite()
    {
        (
            KindRule::Width,
            c_p <= PRESSURE_CONTINUITY_MAX && velocity <= VELOCITY_MAX,
        )
    } else if newton {
        (KindRule::Unresolved, false)
    } else {
        (
            KindRule::Slope,
            // A NaN slope (fewer than two steps): the displacement decides.
            disp < JUMP_DISPLACEMENT_MIN
                && slope.partial_cmp(&POINT_SLOPE_MIN) != Some(std::cmp::Ordering::Less),
        )
    };
    let kind = match (continuous, one_event) {
        _ if rule == KindRule::Unresolved => ChangeKind::Unresolved,
        (false, _) => ChangeKind::Jump,
        (true, true) => ChangeKind::Point,
        (true, false) => ChangeKind::Degenerate,
    };
    let g = |m: &Option<msg::Moduli>| {
        m.as_ref()
            .filter(|m| crate::trajectory::usable_moduli(m))
            .map_or(f64::NAN, |m| m.g)
    };
    let delta_g_lower_end = g(&c.upper_moduli) - g(&c.lower_moduli);
    let past_max = usable_bulk(&c.lower_moduli) < 0.0;
    // G(P*-): where a pressure-controlled protocol leaves the lower family.
    let at_max = past_max && c.lower_pressure_max_moduli.is_some();
    let g_before = if at_max {
        g(&c.lower_pressure_max_moduli)
    } else if past_max {
        // Past the maximum with no maximum recorded (an older recording, or
        // the continuation down did not reach it): the lower end's G is on
        // the fold's divergence, not a modulus the family had. Unknown.
        f64::NAN
    } else {
        g(&c.lower_moduli)
    };
    // G(P*+): where a pressure-controlled protocol first meets the new one.
    let before_max = usable_bulk(&c.upper_moduli) < 0.0;
    let at_landing = before_max && c.upper_landing_moduli.is_some();
    let unvisited = before_max && !at_landing && c.landing_trials > 0;
    let g_after = if at_landing {
        g(&c.upper_landing_moduli)
    } else if unvisited {
        f64::NAN
    } else {
        g(&c.upper_moduli)
    };
    let fold_distance = fold_distance(c.lower.as_ref(), c.lower_pressure_max.as_ref());
    ClassifiedChange {
        change_index: c.change_index,
        from_state: c.from_state_index,
        to_state: c.to_state_index,
        kind,
        rule,
        protocol_label: ProtocolLabel::of(c.event),
        pressure_lower: p_lo,
        pressure_upper: p_hi,
        relative_width: c.relative_width,
        phi_width,
        added: c.added_i.len(),
        removed: c.removed_i.len(),
        rattlers_left: c.rattlers_left.len(),
        rattlers_entered: c.rattlers_entered.len(),
        max_displacement: disp,
        slope,
        continuity_pressure: c_p,
        continuity_positions: c_x,
        continuity_velocity: velocity,
        delta_g: g_after - g_before,
        delta_g_lower_end,
        g_before,
        g_after,
        delta_g_at_pressure_max: at_max,
        delta_g_at_landing: at_landing,
        unvisited_above: unvisited,
        delta_g_carried: false,
        delta_g_from: c.change_index,
        delta_g_fit: f64::NAN,
        delta_g_fit_sides: 0,
        pressure_before: if at_max {
            c.lower_pressure_max
                .as_ref()
                .map_or(f64::NAN, |s| s.pressure)
        } else {
            p_lo
        },
        lower_past_pressure_max: past_max,
        upper_before_pressure_min: before_max,
        fold_distance,
        lower_marginal: fold_distance <= 4.0 * phi_width.abs() + 16.0 * f64::EPSILON,
        cause: cause_name(c.cause),
        excess_before,
        excess_after,
        interval_truncated: c.interval_truncated,
        bracket_step_cap: c.bracket_step_cap,
    }
}

/// The fold test (PHYSICS.md 9, issue 18 item 5): near a fold `lambda_min^2`
/// is linear in phi, so from the lower end `a` and a state `b` of its family
/// below it (the recorded pressure maximum), `phi* = phi_a + lambda_a^2
/// (phi_a - phi_b) / (lambda_b^2 - lambda_a^2)`; returned as `(phi* - phi_a)
/// / phi_a`. NaN when a state is missing or `lambda_min` does not soften
/// towards the lower end.
#[must_use]
pub fn fold_distance(lower: Option<&msg::PackingState>, below: Option<&msg::PackingState>) -> f64 {
    let (Some(a), Some(b)) = (lower, below) else {
        return f64::NAN;
    };
    let (la, lb) = (a.lambda_min * a.lambda_min, b.lambda_min * b.lambda_min);
    if !(a.lambda_min > 0.0 && b.lambda_min > a.lambda_min && a.phi > b.phi) {
        return f64::NAN;
    }
    la * (a.phi - b.phi) / (lb - la) / a.phi
}

/// The name of a recorded mechanical cause.
#[must_use]
pub fn cause_name(cause: i32) -> &'static str {
    match msg::ChangeCause::try_from(cause) {
        Ok(msg::ChangeCause::Continuous) => "continuous",
        Ok(msg::ChangeCause::Fold) => "fold",
        Ok(msg::ChangeCause::UnstableSuccessor) => "unstable_successor",
        Ok(msg::ChangeCause::Collapse) => "collapse",
        Ok(msg::ChangeCause::Rejamming) => "rejamming",
        Ok(msg::ChangeCause::Relaxed) => "relaxed",
        Ok(msg::ChangeCause::Coexisting) => "coexisting",
        _ => "unspecified",
    }
}

/// Classifies every change of a trajectory, and joins the `DeltaG` of
/// changes around a family never visited under pressure control: a change
/// whose family above is unvisited (`delta_g_carried`) hands its `G(P*-)`
/// to the next change when that change's lower end lies past its family's
/// pressure maximum with none found (the same family, folding before its
/// `B` turns positive). The next change's `delta_g` then spans both; a
/// chain of such families is joined link by link.
#[must_use]
pub fn changes(t: &Trajectory) -> Vec<ClassifiedChange> {
    let mut out: Vec<ClassifiedChange> = t.changes.iter().map(|c| classify(c, &t.header)).collect();
    for k in 1..out.len() {
        let (head, tail) = out.split_at_mut(k);
        let (prev, next) = (&mut head[k - 1], &mut tail[0]);
        let unvisited_below = next.lower_past_pressure_max
            && !next.delta_g_at_pressure_max
            && t.changes[k].pressure_max_trials > 0;
        if prev.unvisited_above && unvisited_below {
            prev.delta_g_carried = true;
            next.g_before = prev.g_before;
            next.pressure_before = prev.pressure_before;
            next.delta_g = next.g_after - next.g_before;
            next.delta_g_from = prev.delta_g_from;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: f64 = 4.0;

    /// Two small disks in contact along x with overlap `delta` (a 2D state
    /// of box `L`), pressure `p`, `N_c - N_c^0 = excess`.
    fn state(delta: f64, scale: f64, p: f64, excess: i32) -> msg::PackingState {
        let r = 1.0 - delta;
        let positions = [1.0, 1.0, 1.0 + r, 1.0, 3.0, 3.0];
        msg::PackingState {
            dim: 2,
            box_len: L * scale,
            phi: 0.8 / (scale * scale),
            pressure: p,
            positions: positions.iter().map(|x| x * scale).collect(),
            diameters: vec![1.0, 1.0, 1.4],
            contact_i: vec![0],
            contact_j: vec![1],
            rattlers: vec![2],
            excess_contacts: excess,
            ..Default::default()
        }
    }

    fn change(lo: msg::PackingState, up: msg::PackingState, b: (f64, f64)) -> msg::ContactChange {
        let m = |bulk: f64| msg::Moduli {
            bulk,
            ..Default::default()
        };
        msg::ContactChange {
            lower: Some(lo),
            upper: Some(up),
            lower_moduli: Some(m(b.0)),
            upper_moduli: Some(m(b.1)),
            added_i: vec![0],
            added_j: vec![1],
            ..Default::default()
        }
    }

    fn newton() -> msg::RunHeader {
        msg::RunHeader {
            alpha: 2.0,
            dim: 2,
            protocol: msg::Protocol::Newton as i32,
            ..Default::default()
        }
    }

    #[test]
    fn the_fold_test_recovers_phi_star_from_a_square_root_softening() {
        // lambda_min = c (phi* - phi)^(1/2): two states below phi* give phi*
        // exactly (lambda^2 is linear in phi).
        let (phi_star, c) = (0.85, 3.0);
        let at = |phi: f64| msg::PackingState {
            phi,
            lambda_min: c * (phi_star - phi).sqrt(),
            ..Default::default()
        };
        let (a, b) = (at(0.85 - 1e-9), at(0.85 - 1e-6));
        let d = fold_distance(Some(&a), Some(&b));
        assert!(((d * a.phi) / 1e-9 - 1.0).abs() < 1e-6, "{d}");
        // No softening towards the lower end, or a missing state: no test.
        assert!(fold_distance(Some(&b), Some(&a)).is_nan());
        assert!(fold_distance(Some(&a), None).is_nan());
    }

    #[test]
    fn delta_g_is_taken_where_pressure_control_meets_the_new_family() {
        let p = 1e-6;
        let lo = state(1e-6, 1.0, p, 1);
        // An opening: the same positions, one contact fewer.
        let mut up = state(1e-6, 1.0, p, 0);
        up.contact_i.clear();
        up.contact_j.clear();
        let g = |g: f64, bulk: f64| msg::Moduli {
            g,
            bulk,
            solver: msg::Solver::SparseCholesky as i32,
            ..Default::default()
        };
        let mut c = change(lo.clone(), up.clone(), (0.2, -7.0));
        c.removed_i = vec![0];
        c.removed_j = vec![1];
        c.added_i.clear();
        c.added_j.clear();
        c.change_index = 3;
        c.lower_moduli = Some(g(0.05, 0.2));
        c.upper_moduli = Some(g(-16.5, -7.0));
        // Not looked for (a file written before the landing): the upper end.
        let old = classify(&c, &newton());
        assert_eq!(old.kind, ChangeKind::Point);
        assert!(!old.delta_g_at_landing && !old.unvisited_above);
        assert!((old.delta_g - (-16.55)).abs() < 1e-12);
        // The landing state at P* on the rising side: G there.
        c.landing_trials = 30;
        c.upper_landing_moduli = Some(g(-0.23, 0.12));
        let at = classify(&c, &newton());
        assert!(at.delta_g_at_landing && (at.delta_g - (-0.28)).abs() < 1e-12);
        assert!((at.delta_g_lower_end - (-16.55)).abs() < 1e-12);
        // Looked for and not found: the family above is never visited, and
        // this change alone has no DeltaG.
        c.upper_landing_moduli = None;
        let unvisited = classify(&c, &newton());
        assert!(unvisited.unvisited_above && unvisited.delta_g.is_nan());
        assert!((unvisited.g_before - 0.05).abs() < 1e-15 && unvisited.g_after.is_nan());

        // With the next change, a fold of that family with no maximum found
        // (B < 0 all along): one pressure-controlled jump, carried by the
        // fold, from the opening's G(P*-) to the fold's upper end.
        let mut fold = change(
            up.clone(),
            state(1e-6, 1.0 + 1e-12, 1.1 * p, 2),
            (-0.7, 0.3),
        );
        fold.change_index = 4;
        fold.lower_moduli = Some(g(-0.26, -0.7));
        fold.upper_moduli = Some(g(0.04, 0.3));
        fold.pressure_max_trials = 25;
        let t = Trajectory {
            header: newton(),
            states: Vec::new(),
            changes: vec![c.clone(), fold.clone()],
            samples: Vec::new(),
            complete: true,
        };
        let joined = changes(&t);
        assert!(joined[0].delta_g_carried && joined[0].delta_g.is_nan());
        assert!(!joined[1].delta_g_carried && joined[1].delta_g_from == 3);
        assert!((joined[1].delta_g - (0.04 - 0.05)).abs() < 1e-12);
        // Alone, the fold past its maximum with none found has no DeltaG.
        assert!(classify(&fold, &newton()).delta_g.is_nan());
        // A family visited after all (the fold's maximum found) joins
        // nothing: each change keeps its own.
        let mut visited = t.clone();
        visited.changes[1].lower_pressure_max_moduli = Some(g(-0.1, 0.0));
        let own = changes(&visited);
        assert!(!own[0].delta_g_carried && own[1].delta_g_from == 4);
        assert!((own[1].delta_g - 0.14).abs() < 1e-12);
    }

    #[test]
    fn a_jump_past_its_familys_pressure_maximum_takes_delta_g_at_the_maximum() {
        let p = 1e-6;
        let lo = state(1e-6, 1.0, p, 0);
        // A jump: P falls by 10 % at fixed positions.
        let up = state(1e-6, 1.0 - 2.0 * f64::EPSILON, 0.9 * p, 1);
        let g = |g: f64, bulk: f64, solver: msg::Solver| msg::Moduli {
            g,
            bulk,
            solver: solver as i32,
            ..Default::default()
        };
        let chol = msg::Solver::SparseCholesky;
        let mut c = change(lo.clone(), up.clone(), (-3e3, 0.2));
        c.lower_moduli = Some(g(-1e4, -3e3, chol));
        c.upper_moduli = Some(g(0.02, 0.2, chol));
        // No maximum recorded: the lower end's G is the fold's divergence,
        // DeltaG unavailable.
        let none = classify(&c, &newton());
        assert_eq!(none.kind, ChangeKind::Jump);
        assert!(none.lower_past_pressure_max && !none.delta_g_at_pressure_max);
        assert!(none.delta_g.is_nan());
        assert!((none.delta_g_lower_end - (0.02 + 1e4)).abs() < 1e-9);
        // With the family's state at its maximum: G there.
        c.lower_pressure_max_moduli = Some(g(0.005, 0.0, chol));
        let at = classify(&c, &newton());
        assert!(at.delta_g_at_pressure_max);
        assert!((at.delta_g - 0.015).abs() < 1e-15);
        // Moduli from LU or the pseudo-inverse (a saddle or a marginal
        // state) are not used: the lower end's B is then unknown, not past
        // the maximum, and DeltaG is unavailable.
        c.lower_pressure_max_moduli = None;
        c.lower_moduli = Some(g(2.1e4, 5.8e3, msg::Solver::SparseLu));
        let lu = classify(&c, &newton());
        assert!(!lu.lower_past_pressure_max && lu.delta_g.is_nan());
        c.lower_moduli = Some(g(2.5e4, 7.1e3, msg::Solver::DenseEigen));
        assert!(classify(&c, &newton()).delta_g.is_nan());
    }

    #[test]
    fn pressure_rounding_level_is_the_closed_form_for_one_contact() {
        let delta = 1e-7;
        let s = state(delta, 1.0, 1e-8, 0);
        // alpha = 2: U'' = 1/sigma^2 = 1, |U'| = delta/sigma; r = 1 - delta.
        let r = 1.0 - delta;
        let expected = f64::EPSILON * (L * r + delta * r) / (2.0 * L * L);
        let got = pressure_rounding(&s, 2.0);
        assert!((got / expected - 1.0).abs() < 1e-12, "{got} vs {expected}");
        // alpha = 3: U'' = 2 delta, |U'| = delta^2.
        let expected3 = f64::EPSILON * (L * 2.0 * delta * r + delta * delta * r) / (2.0 * L * L);
        let got3 = pressure_rounding(&s, 3.0);
        // delta from positions carries eps / delta = 2e-9 of rounding.
        assert!(
            (got3 / expected3 - 1.0).abs() < 1e-8,
            "{got3} vs {expected3}"
        );
    }

    #[test]
    fn rounding_rule_on_constructed_brackets() {
        let p = 1e-6;
        let b = 0.3;
        // Two ulps of phi apart: the upper end is the lower one compressed
        // affinely, P follows B d ln phi.
        let scale = 1.0 - 2.0 * f64::EPSILON;
        let dlnphi = -2.0 * scale.ln();
        let lo = state(1e-6, 1.0, p, 0);
        let up = |excess: i32, dp: f64, kick: f64| {
            let mut s = state(1e-6, scale, p + b * dlnphi + dp, excess);
            s.positions[0] += kick;
            s
        };
        let point = classify(&change(lo.clone(), up(1, 0.0, 0.0), (b, b)), &newton());
        assert_eq!(
            (point.kind, point.rule),
            (ChangeKind::Point, KindRule::Rounding)
        );
        assert!(point.continuity_pressure <= 1.0, "{point:?}");
        assert!(point.continuity_positions <= 16.0, "{point:?}");
        // The same two ends without the B d ln phi term are still continuous
        // if B jumps across the change to cover it (slopes on either side).
        let covered = classify(
            &change(lo.clone(), up(-1, -b * dlnphi, 0.0), (0.0, b)),
            &newton(),
        );
        assert_eq!(covered.kind, ChangeKind::Point);
        // A relative jump of 1e-3 in P at fixed positions: a jump (P's
        // rounding level here is 2.8e-11 P, so c_P = 3.6e7).
        let p_jump = classify(&change(lo.clone(), up(1, 1e-3 * p, 0.0), (b, b)), &newton());
        assert_eq!(p_jump.kind, ChangeKind::Jump);
        let u_p = f64::EPSILON * L / (2.0 * L * L);
        assert!((p_jump.continuity_pressure * u_p / (1e-3 * p) - 1.0).abs() < 1e-3);
        // A particle moved by 1e-6 sigma: a jump.
        let x_jump = classify(&change(lo.clone(), up(1, 0.0, 1e-6), (b, b)), &newton());
        assert_eq!(x_jump.kind, ChangeKind::Jump);
        assert!(x_jump.continuity_positions > 1e8);
        // A rattler's move does not count.
        let mut rattler_moved = up(1, 0.0, 0.0);
        rattler_moved.positions[4] += 0.1;
        let r = classify(&change(lo.clone(), rattler_moved, (b, b)), &newton());
        assert_eq!(r.kind, ChangeKind::Point);
        // Continuous, but two events at once: degenerate; none: degenerate.
        for excess in [2, 0, -2] {
            let d = classify(&change(lo.clone(), up(excess, 0.0, 0.0), (b, b)), &newton());
            assert_eq!(d.kind, ChangeKind::Degenerate, "excess {excess}");
        }
        // A collapse and a re-jamming are jumps whatever the statistics.
        let mut collapsed = up(-1, 0.0, 0.0);
        collapsed.pressure = 0.0;
        let c = classify(&change(lo.clone(), collapsed, (b, 0.0)), &newton());
        assert_eq!((c.kind, c.rule), (ChangeKind::Jump, KindRule::Unjammed));
        let mut unjammed = lo.clone();
        unjammed.pressure = 0.0;
        let j = classify(&change(unjammed, up(1, 0.0, 0.0), (0.0, b)), &newton());
        assert_eq!((j.kind, j.rule), (ChangeKind::Jump, KindRule::Unjammed));
        // A bracket wider than the rounding test's range but resolved: the
        // displacement must shrink with the width (1e-6 sigma_s across
        // d ln phi = 2e-9 in a box of 4: c_v = 62), and P be continuous with
        // the width allowed for exactly.
        let s_wide = 1.0 - 1e-9;
        let dl_wide = -2.0 * f64::ln(s_wide);
        let wide_up = |dp: f64, kick: f64| {
            let mut s = state(1e-6, s_wide, p + b * dl_wide + dp, 1);
            s.positions[0] += kick;
            s
        };
        let kick = 1e-6;
        let wide = classify(&change(lo.clone(), wide_up(0.0, kick), (b, b)), &newton());
        assert_eq!((wide.kind, wide.rule), (ChangeKind::Point, KindRule::Width));
        // Half the kick after the mean translation is removed; max|x| = 3.
        let expected_v = 0.5 * kick / (dl_wide * 3.0);
        assert!(
            (wide.continuity_velocity / expected_v - 1.0).abs() < 0.05,
            "{wide:?}"
        );
        let wide_p = classify(
            &change(lo.clone(), wide_up(1e-3 * p, kick), (b, b)),
            &newton(),
        );
        assert_eq!(
            (wide_p.kind, wide_p.rule),
            (ChangeKind::Jump, KindRule::Width)
        );
        let wide_x = classify(&change(lo.clone(), wide_up(0.0, 1e-3), (b, b)), &newton());
        assert_eq!(
            (wide_x.kind, wide_x.rule),
            (ChangeKind::Jump, KindRule::Width)
        );
        // Wider still: unresolved.
        let mut too_wide = state(1e-6, 0.999, p, 1);
        too_wide.pressure = p * 1.002;
        let u = classify(&change(lo.clone(), too_wide, (b, b)), &newton());
        assert_eq!(
            (u.kind, u.rule),
            (ChangeKind::Unresolved, KindRule::Unresolved)
        );
        // A reference recording always uses the slope rule.
        let mut reference = newton();
        reference.protocol = msg::Protocol::Reference as i32;
        let rf = classify(&change(lo, up(1, 0.0, 0.0), (b, b)), &reference);
        assert_eq!(rf.rule, KindRule::Slope);
    }

    #[test]
    fn elementary_events() {
        let mut c = msg::ContactChange {
            added_i: vec![0],
            added_j: vec![1],
            ..Default::default()
        };
        assert!(elementary(&c));
        c.removed_i = vec![2];
        c.removed_j = vec![3];
        assert!(!elementary(&c), "one added and one removed");
        // Particle 5 joins with three contacts of its own.
        let joins = msg::ContactChange {
            added_i: vec![1, 2, 5],
            added_j: vec![5, 5, 7],
            rattlers_left: vec![5],
            ..Default::default()
        };
        assert!(elementary(&joins));
        let mut other = joins.clone();
        other.added_j[2] = 8;
        other.added_i[2] = 7;
        assert!(!elementary(&other), "a contact not of the joining particle");
        let leaves = msg::ContactChange {
            removed_i: vec![1, 4, 4],
            removed_j: vec![4, 6, 9],
            rattlers_entered: vec![4],
            ..Default::default()
        };
        assert!(elementary(&leaves));
        // A cluster leaves with its own contacts only: one event (the
        // replay's excess rule and continuity still decide the kind).
        let mut two = leaves.clone();
        two.rattlers_entered = vec![4, 6];
        assert!(elementary(&two), "a dimer leaves");
        two.removed_i.push(1);
        two.removed_j.push(2);
        assert!(!elementary(&two), "a contact of neither");
        // The golden N = 16 run's dimer: 5 and 6 join together, each with
        // two contacts to the backbone and one to the other.
        let dimer = msg::ContactChange {
            added_i: vec![0, 2, 5, 5, 6],
            added_j: vec![5, 6, 6, 9, 14],
            rattlers_left: vec![5, 6],
            ..Default::default()
        };
        assert!(elementary(&dimer));
        let mut mixed = dimer.clone();
        mixed.rattlers_entered = vec![3];
        assert!(!elementary(&mixed), "particles join and leave at once");
    }

    #[test]
    fn mean_translation_is_removed_and_the_minimum_image_taken() {
        let lo = state(1e-6, 1.0, 1e-6, 0);
        let mut up = lo.clone();
        up.excess_contacts = 1;
        // Every backbone particle translated by 1e-3, one across the boundary.
        for i in 0..2 {
            up.positions[2 * i] += 1e-3;
        }
        up.positions[1] += L;
        let (_, c_x) = continuity(&lo, &up, 0.3, 0.3, 2.0);
        assert!(c_x <= 1e3, "c_x {c_x}");
    }
}
