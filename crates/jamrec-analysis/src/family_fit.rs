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
//! closing change (`lower_pressure_max`, B = 0, finite G) is fitted instead,
//! in path order. The mirror: a family opened just above a fold of its own
//! (`B < 0` at its first member) has its first member kept out, and the
//! state the opening change records where a pressure-controlled protocol
//! first meets it (`upper_landing`, at `P*` with `B > 0`) is fitted. Unjammed ends (`P = 0`) are no
//! members, so never fitted. A member that repeats the one before it (the
//! same P and phi: a jump that lands in a ladder target's window records its
//! upper end and the ladder state as one state) is fitted once.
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
}

impl FamilyColumns {
    /// The fittable states of `f`, a family of `t`.
    #[must_use]
    pub fn of(t: &Trajectory, f: &Family) -> Self {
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
        for s in &points {
            // A jump that lands in a ladder target's window records one
            // state twice, as its upper end and as the ladder state (the
            // same P and phi): fitted once.
            let key = (s.pressure.to_bits(), s.phi.to_bits());
            if prev.replace(key) == Some(key) {
                continue;
            }
            // States past the family's pressure maximum (B < 0: P falls
            // towards the fold while G runs to -infinity) are not on the
            // branch `A P^e - B P` describes, and a pressure-controlled
            // protocol never reaches them: they are kept out of the fits.
            if s.pressure.is_finite()
                && s.pressure > 0.0
                && (s.bulk.is_nan() || s.bulk >= 0.0)
                && s.g.is_finite()
                && s.g_affine.is_finite()
                && s.g_nonaffine.is_finite()
            {
                c.pressure.push(s.pressure);
                c.g.push(s.g);
                c.g_affine.push(s.g_affine);
                c.g_nonaffine.push(s.g_nonaffine);
            }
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
    /// Fits family `f` of trajectory `t`.
    #[must_use]
    pub fn of(t: &Trajectory, f: &Family) -> Self {
        let columns = FamilyColumns::of(t, f);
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
