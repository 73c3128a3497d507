//! The fits of one trajectory's families (PHYSICS.md 6): `G`, `G_a` and
//! `G_n` each fitted by `A P^e - B P` over the same states, and the scales
//! `P_0`, `G_0` of the `G` fit. One rule for every view (tables, JSON,
//! Parquet, figures): the states fitted are the family's members (its ladder
//! states and the end states of the changes that open and close it, see
//! [`crate::families`]) with a finite `P > 0` and finite `G`, `G_a`, `G_n`,
//! and a family is fitted only if it has at least [`MIN_FIT_STATES`] of
//! them.
//!
//! # Change ends as fit points
//!
//! Every recorded change carries its two end states with their moduli
//! (`ContactChange::lower_moduli`, `upper_moduli`): the same `P`, `G`,
//! `G_a`, `G_n` as a ladder state, measured on a converged state of the
//! family (the lower end on the family below the change, the upper end on
//! the one above). So they are fitted like ladder states: a family gets up
//! to two more points, at its very ends, where the ladder samples it least,
//! and a family with one ladder state and both ends is fitted. A family
//! closed by a jump ends at the instability, where the family approaches a
//! fold; a member past the family's pressure maximum (`B < 0`, between the
//! maximum and the fold) is not fitted, and the maximum recorded with the
//! closing change (`lower_pressure_max`, B = 0, finite G) is a member in
//! its place, in path order (fitted unless the fold rule below leaves it
//! out, as it does for most: 2D alpha 5/2, 2025 of 2342 at N = 64 and
//! 128, whose `lambda_min` there is below a fifth of the family's peak).
//! The mirror: a family opened just above a fold of its own
//! (`B < 0` at its first member) has its first member kept out, and the
//! state the opening change records where a pressure-controlled protocol
//! first meets it (`upper_landing`, at `P*` with `B > 0`) is fitted.
//! Unjammed ends (`P = 0`) are no members, so never fitted. A member that repeats the one before it (the
//! same P and phi: a jump that lands in a ladder target's window records its
//! upper end and the ladder state as one state) is fitted once.
//!
//! # Near a fold
//!
//! A family that ends in an instability approaches a fold at `phi*`, where
//! the lowest non-trivial eigenvalue of the backbone Hessian `lambda_min`
//! goes to zero like `sqrt(phi* - phi)` and the soft mode's share of the
//! non-affine response, `~ 1/lambda_min`, sends `G` (and, generically, `B`)
//! to `-infinity`; `A P^e - B P` does not hold there. The fit leaves out a
//! family's last states from the first one past its `lambda_min` peak
//! whose `lambda_min` is below [`FOLD_LAMBDA_FRACTION`] (a fifth) of the
//! peak ([`FoldCut`]: how many, from which state, in the fit's JSON as
//! `fold`). The rule reads `lambda_min` because it is where a fold shows:
//! not in `B`, which stays smooth to the fold in some families, and not in
//! a distance to `phi*` or to the pressure maximum, which varies from
//! family to family (the measurement is with the constant). The states
//! past the pressure maximum (`B < 0`) are out already (above), counted in
//! `FoldCut::past_pressure_max`.
//!
//! # Weights and range
//!
//! Each residual is weighted by `1/P^e` ([`crate::fit::fit_family`]): a
//! residual relative to the law's leading term `A P^e`, so every decade of
//! pressure counts alike (ordinary least squares on `G` would let the few
//! highest-pressure states decide for alpha > 2). A fit over fewer than
//! [`MIN_FIT_DECADES`] decades of P is flagged `narrow_range`: its `A` and
//! `B` are poorly determined and anti-correlated, and the class statistics
//! leave it out (counting it).

use crate::fit::{FamilyFit, fit_family, scales};
use crate::{Family, Trajectory};

/// Fewest states of a family for its `A P^e - B P` fit: with 2 the fit
/// interpolates (no residual, no uncertainty), so it says nothing about the
/// model.
pub const MIN_FIT_STATES: usize = 3;

/// Fewest decades of pressure, `log10(P_max / P_min)` over a family's
/// fitted states, for its `A` and `B` to be well determined; fits over a
/// narrower range are flagged ([`FittedFamily::narrow_range`]) and left out
/// of the class statistics ([`crate::FamilyClassStats`]).
///
/// Why one decade. The fit is linear in `(A, B)` and weights each residual
/// by `1/P^e`: it regresses `G/P^e` on `P^(1-e)`, so the relative error of
/// `A` is the states' relative deviation from the law (noise, or the terms
/// the law leaves out) times an amplification that depends only on where
/// the states lie in `ln P`, not on `A`, `B` or `P_0`. Measured on
/// synthetic families with 1 % noise on `A P^e` at the ladder's density (10
/// states per decade plus the two change ends, at least 3), the range
/// ending at `P_0 / 3`
/// (`tests::the_spread_of_a_falls_with_the_pressure_range_covered`, 400
/// families per cell): the rms relative error of the fitted `A` over the
/// noise is
///
/// | decades covered | 0.1 | 0.3 | 0.5 | 1 | 2 | 3 |
/// |---|---|---|---|---|---|---|
/// | alpha = 2 | 6.5 | 2.0 | 1.0 | 0.52 | 0.27 | 0.22 |
/// | alpha = 5/2 | 9.8 | 2.7 | 1.5 | 0.69 | 0.34 | 0.23 |
/// | alpha = 3 | 12 | 3.6 | 2.1 | 0.87 | 0.37 | 0.24 |
///
/// At one decade the error of `A` is below the states' own deviation from
/// the law for every studied alpha; at a tenth of a decade it is ten times
/// larger, and `A` and `B` come out wild and anti-correlated (a short
/// family fixes one combination of them, its `G` and slope there).
pub const MIN_FIT_DECADES: f64 = 1.0;

/// The fold rule: a family's last states, from the first one past the
/// family's peak of `lambda_min` (the lowest non-trivial eigenvalue of the
/// backbone Hessian) whose `lambda_min` is below this fraction of the
/// peak, are left out of its fits.
///
/// Measured on 2D alpha = 5/2 (`examples/fold_probe.rs` and
/// `scripts/fold-deviation.py`; 100 runs at N = 128, 80 at N = 64 and 20
/// more at N = 64 with 32 samples per family): over the 111 onset families
/// that end below `3 P_0`, the deviation of each state from the law fitted
/// over the states up to the family's `lambda_min` peak, in units of the
/// law's scale `A P^e + B P`, against `lambda_min / peak`:
///
/// | `lambda_min / peak` | up to the peak | 0.99-1 | 0.95-0.99 | 0.8-0.95 | 0.5-0.8 | < 0.2 |
/// |---|---|---|---|---|---|---|
/// | states | 4000 | 23 | 31 | 21 | 4 | 22 |
/// | median deviation | 0.05 % | 0.85 % | 1.4 % | 1.3 % | 1.0 % | 170 % |
/// | above 1 % | 5 % | 39 % | 65 % | 57 % | 25 % | 95 % |
///
/// The law holds to 1 % up to the peak and stops holding to 1 % (in the
/// median) once `lambda_min` has fallen about 1 % below it. The fold
/// itself, below a fifth of the peak (the closing change's lower end or
/// recorded pressure maximum, within 1e-9 of `phi*` in `ln phi`), is off by
/// a median 1.7 times the law's scale (a tenth of them by over 20 times):
/// that one state made the fit fail. The distance to the fold does not
/// order the rest: the 26 states within 1e-9 to 1e-6 of `phi*` in `ln phi`
/// (21 onset families) follow the law to a median 0.02 %, none off by 1 %,
/// while the softening of some later families spans 1e-3, and
/// `1 - P/P_max` reaches 0 at every family's last state, fold or not. `B` need not show the fold: of the 733
/// families closed by a fold, an unstable successor or a collapse whose
/// last state has `lambda_min` below a tenth of the state before, 36 keep
/// `B` there above 0.9 of that state's.
///
/// Why a fifth, not 0.99. At alpha = 2 `lambda_min` falls linearly with
/// `P` from a family's first state (the stress term of the contact forces)
/// to 0.2-0.99 of its peak at the family's last state, while `G` follows
/// the law (N = 64, 10 runs with 16 samples per family): a cut at 0.99 of
/// the peak would leave out 255 of the 411 onset-family states and push 2
/// of the 10 onset fits below a decade; a fifth leaves out none. At alpha
/// = 5/2, 777 of the 813 last states of families closed by a fold, an
/// unstable successor or a collapse lie below a fifth of the peak. The
/// states between a fifth and 0.99 of the peak stay in (2 % of the alpha
/// = 5/2 onset states above, off by about 1 %).
///
/// The effect on the master curve (the claims row `master-curve`, onset
/// families off by more than 0.1 rms in `ln(G/G_0)` below `P_0/2`): 30 of
/// 97 before the rule, 16 after at N = 64; 23 of 85 and 11 at N = 128. Of
/// the 27 left, 26 reach above `20 P_0`, where the law bends away with no
/// fold near (`tests::a_fold_at_the_end_of_a_family_is_left_out_of_its_fit`
/// tests the rule on synthetic families with a fold).
pub const FOLD_LAMBDA_FRACTION: f64 = 0.2;

/// A family's fittable states as columns (finite `P > 0`, finite `G`,
/// `G_a`, `G_n`), ladder states and change ends, in path order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FamilyColumns {
    /// `P`.
    pub pressure: Vec<f64>,
    /// `G`.
    pub g: Vec<f64>,
    /// `G_a`.
    pub g_affine: Vec<f64>,
    /// `G_n`.
    pub g_nonaffine: Vec<f64>,
    /// The states left out near the family's fold, and why.
    pub fold: FoldCut,
}

/// What the fold rule ([`FOLD_LAMBDA_FRACTION`]) found in one family.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FoldStatus {
    /// Its `lambda_min` goes soft past its peak: its last states, from the
    /// first one below `FOLD_LAMBDA_FRACTION` of the peak, are left out.
    Softened,
    /// Its `lambda_min` never falls below `FOLD_LAMBDA_FRACTION` of its
    /// peak after it: nothing left out.
    #[default]
    Stiff,
    /// No state has a recorded `lambda_min` (files before format 1.1):
    /// the rule cannot apply, nothing left out.
    NoLambda,
    /// The rule was not applied ([`FamilyColumns::of_with`] with `None`).
    Off,
}

/// The states of a family kept out of its fit near a fold: how many, and
/// why (in the fit's JSON as `fold`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct FoldCut {
    /// What the rule found.
    pub status: FoldStatus,
    /// Fittable states left out by the rule: the family's last ones, from
    /// the first past its `lambda_min` peak with `lambda_min <
    /// FOLD_LAMBDA_FRACTION lambda_peak`.
    pub left_out: usize,
    /// The largest `lambda_min` over the family's fittable states.
    pub lambda_peak: Option<f64>,
    /// `P` of the first state left out.
    pub from_pressure: Option<f64>,
    /// `phi` of the first state left out.
    pub from_phi: Option<f64>,
    /// Its `lambda_min / lambda_peak`.
    pub from_ratio: Option<f64>,
    /// States not fitted because they lie past the family's pressure
    /// maximum (`B < 0`, between the maximum and the fold), counted apart
    /// (not in `left_out`).
    pub past_pressure_max: usize,
}

impl FamilyColumns {
    /// The fittable states of `f`, a family of `t`, with the replay's fold
    /// rule ([`FOLD_LAMBDA_FRACTION`]).
    #[must_use]
    pub fn of(t: &Trajectory, f: &Family) -> Self {
        Self::of_with(t, f, Some(FOLD_LAMBDA_FRACTION))
    }

    /// The fittable states of `f` with the fold rule at `fold_fraction` (the
    /// members past the family's `lambda_min` peak, from the first whose
    /// `lambda_min` is below `fold_fraction` of the peak, are left out), or
    /// without it (`None`: every state on the `B >= 0` side is fitted, as
    /// before the rule).
    #[must_use]
    pub fn of_with(t: &Trajectory, f: &Family, fold_fraction: Option<f64>) -> Self {
        let mut c = Self::default();
        let mut prev: Option<(u64, u64)> = None;
        let mut points = f.points(t);
        // A family closed past its pressure maximum (a fold ahead): its
        // recorded maximum, on the family, with finite moduli, is its last
        // point on the B > 0 side (issue 18 item 5).
        if let Some(top) = f.closed_by.and_then(|k| t.changes.get(k)).and_then(|ch| {
            ch.lower_pressure_max
                .as_ref()
                .zip(ch.lower_pressure_max_moduli.as_ref())
        }) {
            let mut p = crate::trajectory::StatePoint::of(top.0, Some(top.1));
            // The root of B: its recorded B is zero to the root's rounding,
            // of either sign.
            p.bulk = p.bulk.max(0.0);
            let at = points
                .iter()
                .position(|q| q.phi > p.phi)
                .unwrap_or(points.len());
            points.insert(at, p);
        }
        // A family opened just above a fold of its own (B < 0 at the
        // opening change's upper end): the first state a pressure-controlled
        // protocol visits on it, recorded with that change, is its first
        // point on the B > 0 side.
        if let Some(first) = f.opened_by.and_then(|k| t.changes.get(k)).and_then(|ch| {
            ch.upper_landing
                .as_ref()
                .zip(ch.upper_landing_moduli.as_ref())
        }) {
            let p = crate::trajectory::StatePoint::of(first.0, Some(first.1));
            let at = points
                .iter()
                .position(|q| q.phi > p.phi)
                .unwrap_or(points.len());
            points.insert(at, p);
        }
        let mut kept = Vec::with_capacity(points.len());
        for s in points {
            // A jump that lands in a ladder target's window records one
            // state twice, as its upper end and as the ladder state (the
            // same P and phi): fitted once.
            let key = (s.pressure.to_bits(), s.phi.to_bits());
            if prev.replace(key) == Some(key) {
                continue;
            }
            if !(s.pressure.is_finite()
                && s.pressure > 0.0
                && s.g.is_finite()
                && s.g_affine.is_finite()
                && s.g_nonaffine.is_finite())
            {
                continue;
            }
            // States past the family's pressure maximum (B < 0: P falls
            // towards the fold while G runs to -infinity) are not on the
            // branch `A P^e - B P` describes, and a pressure-controlled
            // protocol never reaches them: they are kept out of the fits.
            if s.bulk < 0.0 {
                c.fold.past_pressure_max += 1;
                continue;
            }
            kept.push(s);
        }
        // The fold rule: the last states, from the first one past the
        // family's lambda_min peak whose lambda_min is below `fold_fraction`
        // of the peak, are left out.
        let cut = match fold_fraction {
            None => {
                c.fold.status = FoldStatus::Off;
                kept.len()
            }
            Some(fraction) => {
                let peak = kept
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.lambda_min.is_finite() && s.lambda_min > 0.0)
                    .max_by(|a, b| a.1.lambda_min.total_cmp(&b.1.lambda_min));
                match peak {
                    None => {
                        c.fold.status = FoldStatus::NoLambda;
                        kept.len()
                    }
                    Some((at, top)) => {
                        let lambda_peak = top.lambda_min;
                        c.fold.lambda_peak = Some(lambda_peak);
                        let soft = kept[at + 1..]
                            .iter()
                            .position(|s| s.lambda_min < fraction * lambda_peak)
                            .map(|k| at + 1 + k);
                        match soft {
                            None => {
                                c.fold.status = FoldStatus::Stiff;
                                kept.len()
                            }
                            Some(k) => {
                                c.fold.status = FoldStatus::Softened;
                                c.fold.from_pressure = Some(kept[k].pressure);
                                c.fold.from_phi = Some(kept[k].phi);
                                c.fold.from_ratio = Some(kept[k].lambda_min / lambda_peak);
                                k
                            }
                        }
                    }
                }
            }
        };
        c.fold.left_out = kept.len() - cut;
        for s in &kept[..cut] {
            c.pressure.push(s.pressure);
            c.g.push(s.g);
            c.g_affine.push(s.g_affine);
            c.g_nonaffine.push(s.g_nonaffine);
        }
        c
    }

    /// Number of states.
    #[must_use]
    pub fn len(&self) -> usize {
        self.pressure.len()
    }

    /// Whether no state can be fitted.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.pressure.is_empty()
    }
}

/// One family with its fits.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FittedFamily {
    /// 1-based number along the trajectory (1 is the family at onset).
    #[serde(rename = "family")]
    pub number: usize,
    /// Number of ladder states.
    pub states: usize,
    /// Number of change ends among its members (0, 1 or 2): the upper end
    /// of the change that opens it, the lower end of the one that closes it.
    pub change_ends: usize,
    /// Number of states sampled inside it (`jamrec run --family-samples`).
    pub samples: usize,
    /// Ladder index of its first ladder state; for a family that holds none,
    /// the ladder state below it (the opening change's `from_state_index`).
    pub first_state: u64,
    /// `change_index` of the change that opens it (`None`: the first ladder
    /// state, or no recorded change; see [`crate::Family::opened_by`]).
    pub opened_by: Option<u64>,
    /// `change_index` of the change that closes it.
    pub closed_by: Option<u64>,
    /// Lowest pressure of its members (ladder states and change ends).
    pub pressure_min: f64,
    /// Highest pressure of its members.
    pub pressure_max: f64,
    /// Lowest packing fraction of its members.
    pub phi_min: f64,
    /// Highest packing fraction of its members.
    pub phi_max: f64,
    /// `N_c`.
    pub n_contacts: u32,
    /// `N_c - N_c^0`.
    pub excess_contacts: i32,
    /// Number of states fitted (ladder states and change ends with finite
    /// `P > 0` and moduli): `columns.len()`.
    pub fitted: usize,
    /// Decades of pressure the fitted states cover,
    /// `log10(P_max / P_min)` over `columns` (0 for fewer than 2).
    pub fitted_decades: f64,
    /// Fitted over fewer than [`MIN_FIT_DECADES`] decades: `A` and `B` are
    /// poorly determined (flagged, left out of the class statistics).
    pub narrow_range: bool,
    /// The states the fold rule left out of the fit, and why
    /// ([`FOLD_LAMBDA_FRACTION`]).
    pub fold: FoldCut,
    /// The states fitted (see the module).
    #[serde(skip)]
    pub columns: FamilyColumns,
    /// Fit of `G`; `None` with fewer than [`MIN_FIT_STATES`] states or a
    /// singular design.
    pub g: Option<FamilyFit>,
    /// Fit of `G_a` over the same states (`A = A_a - A_n`).
    pub g_affine: Option<FamilyFit>,
    /// Fit of `G_n` over the same states.
    pub g_nonaffine: Option<FamilyFit>,
    /// `P_0 = (A/B)^(alpha-1)` of the `G` fit (`None` unless `A, B > 0`).
    pub p0: Option<f64>,
    /// `G_0 = A^(alpha-1) B^(2-alpha)` of the `G` fit.
    pub g0: Option<f64>,
}

impl FittedFamily {
    /// Fits family `f` of trajectory `t` (with the fold rule).
    #[must_use]
    pub fn of(t: &Trajectory, f: &Family) -> Self {
        Self::of_with(t, f, Some(FOLD_LAMBDA_FRACTION))
    }

    /// Fits family `f` of trajectory `t` with the fold rule at
    /// `fold_fraction`, or without it (`None`; [`FamilyColumns::of_with`]).
    #[must_use]
    pub fn of_with(t: &Trajectory, f: &Family, fold_fraction: Option<f64>) -> Self {
        let columns = FamilyColumns::of_with(t, f, fold_fraction);
        let alpha = t.alpha();
        let fit = |v: &[f64]| {
            (columns.len() >= MIN_FIT_STATES)
                .then(|| fit_family(&columns.pressure, v, alpha))
                .flatten()
        };
        let g = fit(&columns.g);
        let g_affine = fit(&columns.g_affine);
        let g_nonaffine = fit(&columns.g_nonaffine);
        let sc = g.as_ref().and_then(|g| scales(g.a, g.b, alpha));
        let (lo, hi) = columns
            .pressure
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), &p| {
                (lo.min(p), hi.max(p))
            });
        let fitted_decades = if columns.len() >= 2 {
            (hi / lo).log10()
        } else {
            0.0
        };
        let change = |k: Option<usize>| k.and_then(|k| t.changes.get(k));
        let first_state = f
            .states
            .first()
            .and_then(|&k| t.states.get(k))
            .map(|s| s.index)
            .or_else(|| change(f.opened_by).map(|c| c.from_state_index))
            .unwrap_or(0);
        Self {
            number: f.number,
            states: f.states.len(),
            change_ends: f.n_change_ends(),
            samples: f
                .members
                .iter()
                .filter(|m| matches!(m, crate::Member::Sample(_)))
                .count(),
            first_state,
            opened_by: change(f.opened_by).map(|c| c.change_index),
            closed_by: change(f.closed_by).map(|c| c.change_index),
            pressure_min: f.pressure_min,
            pressure_max: f.pressure_max,
            phi_min: f.phi_min,
            phi_max: f.phi_max,
            n_contacts: f.n_contacts,
            excess_contacts: f.excess_contacts,
            fitted: columns.len(),
            fitted_decades,
            narrow_range: fitted_decades < MIN_FIT_DECADES,
            fold: columns.fold,
            columns,
            g,
            g_affine,
            g_nonaffine,
            p0: sc.map(|s| s.p0),
            g0: sc.map(|s| s.g0),
        }
    }

    /// Isostatic (`N_c = N_c^0`).
    #[must_use]
    pub fn is_isostatic(&self) -> bool {
        self.excess_contacts == 0
    }

    /// The fit of `G` when it covers at least [`MIN_FIT_DECADES`].
    #[must_use]
    pub fn well_ranged_fit(&self) -> Option<&FamilyFit> {
        self.g.as_ref().filter(|_| !self.narrow_range)
    }
}

/// Every family of `t` fitted.
#[must_use]
pub fn fit_families(t: &Trajectory, families: &[Family]) -> Vec<FittedFamily> {
    families.iter().map(|f| FittedFamily::of(t, f)).collect()
}

/// The isostatic onset family: the first family, if isostatic.
#[must_use]
pub fn onset_family(fits: &[FittedFamily]) -> Option<&FittedFamily> {
    fits.first().filter(|f| f.is_isostatic())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StatePoint;
    use crate::msg;

    fn state(index: u64, p: f64, g: f64, ga: f64, excess: i32) -> StatePoint {
        StatePoint {
            index,
            target: p,
            pressure: p,
            phi: 0.85,
            n_contacts: 30 + excess as u32,
            excess_contacts: excess,
            n_rattlers: 0,
            network: vec![(0, excess as u32 + 1)],
            g,
            g_affine: ga,
            g_nonaffine: ga - g,
            bulk: 1.0,
            lambda_min: f64::NAN,
            window_missed: false,
        }
    }

    fn trajectory(alpha: f64, states: Vec<StatePoint>) -> Trajectory {
        Trajectory {
            header: msg::RunHeader {
                alpha,
                dim: 2,
                n: 16,
                ..Default::default()
            },
            states,
            changes: Vec::new(),
            samples: Vec::new(),
            complete: true,
        }
    }

    /// States exactly on `G = A P^e - B P` give back `A`, `B` and the
    /// scales computed by hand; `G_a`, `G_n` fits add up to the `G` fit.
    #[test]
    fn exact_family_gives_its_coefficients_and_scales() {
        let (alpha, a, b) = (2.5, 0.8, 3.0);
        let e = (alpha - 2.0) / (alpha - 1.0);
        let states: Vec<_> = (0u32..6)
            .map(|k| {
                let p = 1e-6 * 10f64.powf(f64::from(k) * 0.5);
                let g = a * p.powf(e) - b * p;
                state(u64::from(k), p, g, 2.0 * g + 0.1, 0)
            })
            .collect();
        let t = trajectory(alpha, states);
        let fams = crate::families(&t);
        assert_eq!(fams.len(), 1);
        let f = FittedFamily::of(&t, &fams[0]);
        let g = f.g.expect("fitted");
        assert!(
            (g.a - a).abs() < 1e-9 * a && (g.b - b).abs() < 1e-7 * b,
            "{g:?}"
        );
        let (ga, gn) = (f.g_affine.expect("G_a"), f.g_nonaffine.expect("G_n"));
        assert!((ga.a - gn.a - g.a).abs() < 1e-9);
        // P_0 = (A/B)^(alpha-1), G_0 = A^(alpha-1) B^(2-alpha), by hand.
        let p0 = (a / b).powf(alpha - 1.0);
        let g0 = a.powf(alpha - 1.0) * b.powf(2.0 - alpha);
        assert!((f.p0.expect("P_0") / p0 - 1.0).abs() < 1e-7);
        assert!((f.g0.expect("G_0") / g0 - 1.0).abs() < 1e-7);
        assert_eq!((f.states, f.first_state, f.columns.len()), (6, 0, 6));
        assert!(onset_family(std::slice::from_ref(&f)).is_some());
    }

    /// A standard normal deviate (Box-Muller).
    fn normal(rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
        use rand::RngExt as _;
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// `n` pressures log-spaced over `decades` ending at `top`, inclusive.
    fn ladder(top: f64, decades: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| top * 10f64.powf(-decades * (1.0 - k as f64 / (n - 1) as f64)))
            .collect()
    }

    /// Synthetic families with known `A`, `B` (one family per trajectory,
    /// 1 % noise on the leading term `A P^e`, the scale the weights assume),
    /// fitted the replay's way (`FittedFamily::of`): the fitted `A` and `B`
    /// lie within the fit's own uncertainty of the truth as often as a
    /// normal error would (about 95 % within 2 sigma, none beyond 4), and
    /// the fitted range and its flag are those of the states.
    #[test]
    fn synthetic_families_give_back_their_a_and_b_within_the_fits_uncertainty() {
        use rand::SeedableRng as _;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut within2, mut total) = (0usize, 0usize);
        for &(alpha, a, b) in &[(2.0, 0.08, 40.0), (2.5, 0.002, 40.0), (3.0, 0.01, 30.0)] {
            let e = (alpha - 2.0) / (alpha - 1.0);
            let p0 = f64::powf(a / b, alpha - 1.0);
            for _ in 0..100 {
                let ps = ladder(0.3 * p0, 2.5, 27);
                let states: Vec<_> = ps
                    .iter()
                    .enumerate()
                    .map(|(k, &p)| {
                        let g = a * p.powf(e) * (1.0 + 0.01 * normal(&mut rng)) - b * p;
                        state(k as u64, p, g, 2.0 * g, 0)
                    })
                    .collect();
                let t = trajectory(alpha, states);
                let fams = crate::families(&t);
                let f = FittedFamily::of(&t, &fams[0]);
                assert!((f.fitted_decades - 2.5).abs() < 1e-9 && !f.narrow_range);
                let g = f.well_ranged_fit().expect("fitted");
                for (x, truth, sigma) in [(g.a, a, g.sigma_a), (g.b, b, g.sigma_b)] {
                    let pull = (x - truth) / sigma;
                    assert!(pull.abs() < 4.0, "alpha {alpha}: {g:?}");
                    within2 += usize::from(pull.abs() < 2.0);
                    total += 1;
                }
            }
        }
        let share = within2 as f64 / total as f64;
        assert!((0.92..=0.98).contains(&share), "{share} within 2 sigma");
    }

    /// The rule behind [`MIN_FIT_DECADES`]: the spread of the fitted `A`
    /// (rms relative error over 400 noisy families, in units of the 1 %
    /// noise on `A P^e`) against the decades the states cover, at the
    /// ladder's density (10 per decade and the two change ends, at least
    /// 3), the range ending at `P_0 / 3`. Prints the table of the
    /// constant's docs.
    #[test]
    fn the_spread_of_a_falls_with_the_pressure_range_covered() {
        use rand::SeedableRng as _;
        let decades = [0.1, 0.3, 0.5, 1.0, 2.0, 3.0];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for &(alpha, a, b) in &[(2.0, 0.08, 40.0), (2.5, 0.002, 40.0), (3.0, 0.01, 30.0)] {
            let e = (alpha - 2.0) / (alpha - 1.0);
            let p0 = f64::powf(a / b, alpha - 1.0);
            let spread: Vec<f64> = decades
                .iter()
                .map(|&d| {
                    let n = ((10.0 * d) as usize + 2).max(MIN_FIT_STATES);
                    let ps = ladder(p0 / 3.0, d, n);
                    let m = 400;
                    let sq: f64 = (0..m)
                        .map(|_| {
                            let gs: Vec<f64> = ps
                                .iter()
                                .map(|&p| a * p.powf(e) * (1.0 + 0.01 * normal(&mut rng)) - b * p)
                                .collect();
                            let f = crate::fit::fit_family(&ps, &gs, alpha).expect("fit");
                            (f.a / a - 1.0).powi(2)
                        })
                        .sum();
                    (sq / f64::from(m)).sqrt() / 0.01
                })
                .collect();
            eprintln!("alpha {alpha}: spread of A / noise at {decades:?} decades: {spread:.2?}");
            // At MIN_FIT_DECADES the error of A is below the noise; at a
            // tenth of it, several times the noise.
            let at = |d: f64| spread[decades.iter().position(|&x| x == d).expect("d")];
            assert!(at(MIN_FIT_DECADES) < 1.0, "alpha {alpha}: {spread:?}");
            assert!(at(0.1) > 5.0, "alpha {alpha}: {spread:?}");
            assert!(spread.windows(2).all(|w| w[1] < w[0]), "{spread:?}");
        }
    }

    /// A synthetic family on `G = A P^e - B P` (1 % noise on `A P^e`) with
    /// a fold at `phi*` built in consistently, in `u = ln phi` and the
    /// distance `x = ln phi* - u`: the soft mode's eigenvalue goes like
    /// `f(x) = sqrt(1 - exp(-x/w))` (so `lambda_min^2` is linear in `phi`
    /// near `phi*`, and 1 far from it), `lambda_min = l_0 (P/P_end)^e f(x)`
    /// (the contact stiffness rises like `P^e`), `P = P_reg(u) - beta (1 -
    /// f(x))` with `P_reg ~ (u - u_c)^(alpha-1)` (for `beta > 0` a pressure
    /// maximum before the fold, past which `B = dP/du` runs to -infinity),
    /// and `G = A P^e - B P - C (1/f(x) - 1)` (the soft mode's `-1/lambda`,
    /// `~ -(phi* - phi)^(-1/2)` near the fold). Members as a run records
    /// them: the ladder (10 targets per decade) up to the pressure maximum,
    /// 8 samples evenly in `ln phi` up to it and one between it and the
    /// fold, the closing change's lower end just below `phi*` (`B < 0` when
    /// `beta > 0`) with the maximum it records (`lower_pressure_max`, `B =
    /// 0`), and the upper end with one ladder state on a second network.
    /// `beta = 0` is a fold that does not show in `B` (`B > 0` to the end,
    /// no recorded maximum), as measured in some families.
    struct FoldFamily {
        /// The trajectory.
        t: Trajectory,
        /// `A`, `B` of the law.
        a: f64,
        b: f64,
    }

    fn fold_family(rng: &mut rand_chacha::ChaCha8Rng, beta_on: bool) -> FoldFamily {
        use rand::RngExt as _;
        let (alpha, a, b) = (2.5, 0.002, 40.0);
        let e = (alpha - 2.0) / (alpha - 1.0);
        let p0 = f64::powf(a / b, alpha - 1.0);
        // The family runs over three decades of P, to half its P_0.
        let p_end = 0.5 * p0;
        let (u_c, width) = (0.84f64.ln(), 1e-3);
        let u_star = u_c + width;
        // The fold's width in u: 0.5 % to 5 % of the distance to jamming.
        let w = width * 10f64.powf(-2.3 + rng.random::<f64>());
        let scale_end = a * p_end.powf(e) + b * p_end;
        // The soft mode's amplitude: 1e-5 to 1e-3 of the law's scale at the
        // end, so that 1e-10 w from phi* G is off by 1 to 100 times that
        // scale (measured at the fold: a median 1.7 times, a tenth over 20).
        let c = 10f64.powf(-5.0 + 2.0 * rng.random::<f64>()) * scale_end;
        let p_reg = |u: f64| p_end * ((u - u_c) / width).powf(alpha - 1.0);
        let dp_reg = |u: f64| (alpha - 1.0) * p_reg(u) / (u - u_c);
        let f = |x: f64| (-(-x / w).exp_m1()).sqrt();
        let df = |x: f64| (-x / w).exp() / (2.0 * w * f(x));
        // The pressure maximum 1e-10 w below phi*: dP/du = dP_reg - beta f' = 0.
        let x_max = 1e-10 * w;
        let beta = if beta_on {
            dp_reg(u_star - x_max) / df(x_max)
        } else {
            0.0
        };
        let pressure = |u: f64| p_reg(u) - beta * (1.0 - f(u_star - u));
        let bulk = |u: f64| dp_reg(u) - beta * df(u_star - u);
        let lambda = |u: f64| 1e-5 * (p_reg(u) / p_end).powf(e) * f(u_star - u);
        let mut noise = || 1.0 + 0.01 * normal(rng);
        let mut point = |u: f64, index: u64, phase: msg::Phase, b_at: Option<f64>| {
            let p = pressure(u);
            let g = a * p.powf(e) * noise() - b * p - c * (1.0 / f(u_star - u) - 1.0);
            let s = msg::PackingState {
                state_index: index,
                phase: phase as i32,
                pressure_target: p,
                pressure: p,
                phi: u.exp(),
                contact_i: vec![0],
                contact_j: vec![1],
                n_contacts: 30,
                lambda_min: lambda(u),
                ..Default::default()
            };
            let m = msg::Moduli {
                g,
                g_affine: 2.0 * g + 1e-3,
                g_nonaffine: g + 1e-3,
                bulk: b_at.unwrap_or_else(|| bulk(u)),
                ..Default::default()
            };
            (s, m)
        };
        let u_max = if beta_on {
            u_star - x_max
        } else {
            u_star - 1e-10 * w
        };
        // The ladder: P = P_t on the rising branch, by bisection in u.
        let u_lo = u_c + width * 1e-2;
        let p_lo = pressure(u_lo);
        let mut states = Vec::new();
        let mut k = 0u64;
        loop {
            let target = p_lo * 10f64.powf(k as f64 / 10.0);
            if target > pressure(u_max) {
                break;
            }
            let (mut lo, mut hi) = (u_lo, u_max);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if pressure(mid) < target {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let (s, m) = point(hi, k, msg::Phase::Ladder, None);
            let mut sp = StatePoint::of(&s, Some(&m));
            sp.index = k;
            states.push(sp);
            k += 1;
        }
        let samples: Vec<StatePoint> = (1..=8)
            .map(|j| u_lo + (u_max - u_lo) * f64::from(j) / 9.0)
            .chain(beta_on.then_some(u_star - 0.5 * x_max))
            .map(|u| {
                let (s, m) = point(u, 0, msg::Phase::Family, None);
                StatePoint::of(&s, Some(&m))
            })
            .collect();
        // The closing change: its lower end past the maximum (or at the
        // fold's edge for beta = 0), the maximum it records, its upper end
        // on a second network with one ladder state above.
        let (lower, lower_moduli) = point(
            if beta_on {
                u_star - 0.25 * x_max
            } else {
                u_max
            },
            0,
            msg::Phase::Bracket,
            None,
        );
        let top = beta_on.then(|| point(u_max, 0, msg::Phase::Bracket, Some(0.0)));
        let second = |p: f64, phase: msg::Phase| {
            (
                msg::PackingState {
                    state_index: k,
                    phase: phase as i32,
                    pressure_target: p,
                    pressure: p,
                    phi: (u_star + 1e-6).exp(),
                    contact_i: vec![0, 1],
                    contact_j: vec![1, 2],
                    n_contacts: 31,
                    excess_contacts: 1,
                    lambda_min: 1e-5,
                    ..Default::default()
                },
                msg::Moduli {
                    g: 1e-5,
                    g_affine: 2e-5,
                    g_nonaffine: 1e-5,
                    bulk: 1e-3,
                    ..Default::default()
                },
            )
        };
        let (upper, upper_moduli) = second(0.9 * p_end, msg::Phase::Bracket);
        let (s2, m2) = second(p_end, msg::Phase::Ladder);
        let mut sp2 = StatePoint::of(&s2, Some(&m2));
        sp2.phi *= 1.0 + 1e-6;
        states.push(sp2);
        let change = msg::ContactChange {
            change_index: 0,
            from_state_index: k - 1,
            to_state_index: k,
            lower: Some(lower),
            lower_moduli: Some(lower_moduli),
            upper: Some(upper),
            upper_moduli: Some(upper_moduli),
            lower_pressure_max: top.as_ref().map(|t| t.0.clone()),
            lower_pressure_max_moduli: top.map(|t| t.1),
            max_nonaffine_displacement: 0.1,
            ..Default::default()
        };
        let mut t = trajectory(alpha, states);
        t.changes = vec![change];
        t.samples = samples;
        FoldFamily { t, a, b }
    }

    /// The fold rule on synthetic families that end at a fold
    /// ([`fold_family`]: 100 with a pressure maximum before `phi*`, 100 with
    /// a fold that does not show in `B`): with the rule the fitted `A` and
    /// `B` lie within the fit's own uncertainty of the truth (within 4
    /// sigma all, within 2 sigma about 95 %), the rule leaves out the last
    /// state or two (the maximum or the lower end at the fold, and any
    /// state already a fifth softer than the peak) and the family collapses
    /// onto the master curve; without it (`FamilyColumns::of_with(.., None)`:
    /// the states on the `B >= 0` side, the maximum among them) the fitted
    /// `A` misses the truth by over 4 of the rule's sigmas and the collapse
    /// by more than its tolerance in nearly every family (all 200 here, with
    /// the fold's state off by 1 to 100 times the law's scale). With `beta =
    /// 0` nothing lies past a pressure maximum and none is recorded: leaving
    /// out the `B < 0` states or the maxima would leave the fold in.
    #[test]
    fn a_fold_at_the_end_of_a_family_is_left_out_of_its_fit() {
        use rand::SeedableRng as _;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        let (mut within2, mut total) = (0usize, 0usize);
        let (mut missed, mut off_curve, mut families) = (0usize, 0usize, 0usize);
        for beta_on in [true, false] {
            for _ in 0..100 {
                let s = fold_family(&mut rng, beta_on);
                let fams = crate::families(&s.t);
                assert_eq!(fams.len(), 2, "the fold family and the one above");
                let with = FittedFamily::of(&s.t, &fams[0]);
                let without = FittedFamily::of_with(&s.t, &fams[0], None);
                assert_eq!(with.samples, if beta_on { 9 } else { 8 });
                // The rule left out the fold's end and nothing far from it.
                assert_eq!(with.fold.status, FoldStatus::Softened);
                assert!((1..=3).contains(&with.fold.left_out), "{:?}", with.fold);
                assert!(with.fold.from_ratio.expect("ratio") < FOLD_LAMBDA_FRACTION);
                assert_eq!(with.fitted + with.fold.left_out, without.fitted);
                assert_eq!(without.fold.status, FoldStatus::Off);
                // B < 0 states (past the maximum) are out either way.
                let past = if beta_on { 2 } else { 0 };
                assert_eq!(with.fold.past_pressure_max, past);
                let g = with.well_ranged_fit().expect("fitted over a decade");
                for (x, truth, sigma) in [(g.a, s.a, g.sigma_a), (g.b, s.b, g.sigma_b)] {
                    let pull = (x - truth) / sigma;
                    assert!(pull.abs() < 4.0, "beta {beta_on}: {g:?}");
                    within2 += usize::from(pull.abs() < 2.0);
                    total += 1;
                }
                let alpha = s.t.alpha();
                let on_curve = rms(&crate::classes::collapse_deviations(&with, alpha));
                assert!(on_curve < 0.1, "with the rule: rms {on_curve}");
                families += 1;
                let bad = without.well_ranged_fit().expect("fitted");
                missed += usize::from((bad.a - s.a).abs() > 4.0 * g.sigma_a);
                let dev = crate::classes::collapse_deviations(&without, alpha);
                off_curve += usize::from(dev.is_empty() || rms(&dev) > 0.1);
            }
        }
        let share = within2 as f64 / total as f64;
        assert!((0.92..=0.98).contains(&share), "{share} within 2 sigma");
        eprintln!(
            "without the rule: A off by > 4 sigma in {missed} of {families}, off the master curve in {off_curve}"
        );
        assert!(missed >= families * 9 / 10, "{missed} of {families}");
        assert!(off_curve >= families * 9 / 10, "{off_curve} of {families}");
    }

    /// Two states are not fitted; a state with a NaN modulus is left out of
    /// the fit (and counted in `states`, not in `columns`).
    #[test]
    fn short_families_and_nan_states_are_not_fitted() {
        let t = trajectory(
            2.0,
            vec![
                state(0, 1e-5, 0.2, 0.5, 0),
                state(1, 1e-4, 0.19, 0.5, 0),
                state(2, 1e-3, f64::NAN, 0.5, 0),
                state(3, 2e-3, 0.3, 0.6, 1),
            ],
        );
        let fams = crate::families(&t);
        let fits = fit_families(&t, &fams);
        assert_eq!(fits.len(), 2);
        assert_eq!((fits[0].states, fits[0].columns.len()), (3, 2));
        assert!(fits[0].g.is_none() && fits[0].p0.is_none());
        assert_eq!(fits[1].first_state, 3);
        assert!(onset_family(&fits[1..]).is_none());
    }
}
