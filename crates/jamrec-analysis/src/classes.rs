//! The isostatic families the paper's statistics average (issue 20 item 3),
//! in three classes, and their `A`, `B`, `P_0`, `G_0` with means, medians
//! and bootstrap intervals over trajectories.
//!
//! - **Onset** ([`FamilyClass::Onset`]): the first family of each
//!   trajectory, when isostatic (the paper's `<A^(1)>`, `<B^(1)>`: "prior
//!   to the first change in the contact network"). At most one per
//!   trajectory.
//! - **Re-jamming** ([`FamilyClass::Rejamming`]): an isostatic family
//!   opened by a re-jamming (the lower end of its opening change unjammed:
//!   the onset of a new family after a collapse).
//! - **After a jump** ([`FamilyClass::AfterJump`]): the second family of a
//!   trajectory when the isostatic onset family is closed by a jump between
//!   two jammed states (not a collapse) and the second family is isostatic
//!   too (claim 10 of the paper: about 60 % of them are).
//!
//! A family enters its class's statistics when its `G` fit covers at least
//! [`crate::MIN_FIT_DECADES`] of pressure (its `A`, `B` well determined);
//! the others are counted (`narrow`). `A` and `B` are summarised by their
//! means (the paper's statistic) and medians (per-family `A` and `B` have
//! heavy tails: at 2D N = 128 alpha 5/2 the standard deviation of `ln A`
//! over onset families is 1.9); `P_0 = (A/B)^(alpha-1)` and `G_0` also by
//! their geometric means, which the size-scaling exponents use (the tails
//! of `A/B` to the power `alpha - 1` make their arithmetic means unstable;
//! see [`crate::bootstrap`]). Every mean, median and geometric mean has a
//! percentile bootstrap interval resampling trajectories (a trajectory
//! brings all its families of the class, none or several).

use crate::bootstrap::{BootstrapSettings, Interval, interval, mean, median};
use crate::fit::{FamilyFit, scales};
use crate::{ChangeKind, ClassifiedChange, FittedFamily, RunAnalysis, onset_family};

/// Which isostatic families.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FamilyClass {
    /// The first family of a trajectory, isostatic.
    Onset,
    /// An isostatic family opened by a re-jamming after a collapse.
    Rejamming,
    /// The isostatic second family after the onset family's jump.
    AfterJump,
}

impl FamilyClass {
    /// The three classes, in order.
    pub const ALL: [Self; 3] = [Self::Onset, Self::Rejamming, Self::AfterJump];

    /// The class's name in tables.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Onset => "onset",
            Self::Rejamming => "re-jamming",
            Self::AfterJump => "after a jump",
        }
    }
}

/// The change that closes the onset family (the trajectory's first change
/// out of an isostatic first family).
#[must_use]
pub fn onset_closing_change(run: &RunAnalysis) -> Option<&ClassifiedChange> {
    onset_family(&run.fits)?;
    let k = run.families.first()?.closed_by?;
    run.changes.get(k)
}

/// The second family, of any `N_c`, when the isostatic onset family is
/// closed by a jump between two jammed states that opens it.
#[must_use]
pub fn second_family_after_jump(run: &RunAnalysis) -> Option<&FittedFamily> {
    onset_closing_change(run).filter(|c| c.is_jammed_jump())?;
    let k = run.families.first()?.closed_by?;
    (run.families.get(1)?.opened_by == Some(k))
        .then(|| run.fits.get(1))
        .flatten()
}

/// The families of `run` in `class` (all isostatic), fitted or not.
#[must_use]
pub fn class_families(run: &RunAnalysis, class: FamilyClass) -> Vec<&FittedFamily> {
    match class {
        FamilyClass::Onset => onset_family(&run.fits).into_iter().collect(),
        FamilyClass::Rejamming => run
            .families
            .iter()
            .zip(&run.fits)
            .filter(|(f, fit)| {
                fit.is_isostatic()
                    && f.opened_by
                        .and_then(|k| run.changes.get(k))
                        .is_some_and(|c| c.kind == ChangeKind::Jump && c.is_rejamming())
            })
            .map(|(_, fit)| fit)
            .collect(),
        FamilyClass::AfterJump => second_family_after_jump(run)
            .filter(|f| f.is_isostatic())
            .into_iter()
            .collect(),
    }
}

/// Mean, median and geometric mean of one quantity over the families of a
/// class, each with its bootstrap interval (`None` without values, or, for
/// the geometric mean, when a value is not positive).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Number of values (families).
    pub n: usize,
    /// Number of trajectories they come from.
    pub trajectories: usize,
    /// The mean.
    pub mean: Option<Interval>,
    /// The median.
    pub median: Option<Interval>,
    /// `exp(<ln x>)`.
    pub geometric_mean: Option<Interval>,
}

/// The geometric mean of positive values (`None` for none or a value
/// `<= 0`).
#[must_use]
pub fn geometric_mean(v: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut bad = false;
    let m = mean(v.into_iter().map(|x| {
        bad |= x.is_nan() || x <= 0.0;
        x.ln()
    }));
    m.filter(|_| !bad).map(f64::exp)
}

impl Summary {
    /// The summary of per-trajectory values (one list per trajectory of
    /// the group, possibly empty); `key` names the statistic for its
    /// resampling stream.
    #[must_use]
    pub fn of(values: &[Vec<f64>], settings: &BootstrapSettings, key: &str) -> Self {
        let strata = [values.to_vec()];
        let pooled = |s: &[Vec<&Vec<f64>>]| -> Vec<f64> {
            s[0].iter().flat_map(|v| v.iter().copied()).collect()
        };
        let iv = |name: &str, f: fn(Vec<f64>) -> Option<f64>| {
            interval(
                &strata,
                |s| f(pooled(s)),
                settings,
                &format!("{key}/{name}"),
            )
        };
        Self {
            n: values.iter().map(Vec::len).sum(),
            trajectories: values.iter().filter(|v| !v.is_empty()).count(),
            mean: iv("mean", mean),
            median: iv("median", median),
            geometric_mean: iv("geometric_mean", geometric_mean),
        }
    }
}

/// The statistics of one class of families over one group.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FamilyClassStats {
    /// The class.
    pub class: FamilyClass,
    /// Families of the class (isostatic), fitted or not.
    pub families: usize,
    /// Of those, with a fit of `G`.
    pub fitted: usize,
    /// Of the fitted, those over fewer than [`crate::MIN_FIT_DECADES`]
    /// (left out of the statistics below).
    pub narrow: usize,
    /// `A` of the `G` fit.
    pub a: Summary,
    /// `B`.
    pub b: Summary,
    /// `P_0` (families with `A, B > 0`).
    pub p0: Summary,
    /// `G_0`.
    pub g0: Summary,
}

/// Per trajectory, the values `pick` gives for each well-ranged family of
/// `class` (one list per trajectory, in member order).
pub fn class_values(
    members: &[&RunAnalysis],
    class: FamilyClass,
    pick: impl Fn(&FittedFamily) -> Option<f64>,
) -> Vec<Vec<f64>> {
    members
        .iter()
        .map(|r| {
            class_families(r, class)
                .into_iter()
                .filter(|f| f.well_ranged_fit().is_some())
                .filter_map(&pick)
                .filter(|x| x.is_finite())
                .collect()
        })
        .collect()
}

/// `A` of a family's well-ranged `G` fit.
#[must_use]
pub fn fit_a(f: &FittedFamily) -> Option<f64> {
    f.well_ranged_fit().map(|g| g.a)
}

/// `B` of a family's well-ranged `G` fit.
#[must_use]
pub fn fit_b(f: &FittedFamily) -> Option<f64> {
    f.well_ranged_fit().map(|g| g.b)
}

impl FamilyClassStats {
    /// The statistics of `class` over a group's `members`; `key` names the
    /// group for the resampling streams.
    #[must_use]
    pub fn of(
        members: &[&RunAnalysis],
        class: FamilyClass,
        settings: &BootstrapSettings,
        key: &str,
    ) -> Self {
        let all: Vec<&FittedFamily> = members
            .iter()
            .flat_map(|r| class_families(r, class))
            .collect();
        let fitted = all.iter().filter(|f| f.g.is_some()).count();
        let narrow = all
            .iter()
            .filter(|f| f.g.is_some() && f.narrow_range)
            .count();
        let key = format!("{key}/{}", class.name());
        let summary = |name: &str, pick: fn(&FittedFamily) -> Option<f64>| {
            Summary::of(
                &class_values(members, class, pick),
                settings,
                &format!("{key}/{name}"),
            )
        };
        Self {
            class,
            families: all.len(),
            fitted,
            narrow,
            a: summary("a", fit_a),
            b: summary("b", fit_b),
            p0: summary("p0", |f| f.p0),
            g0: summary("g0", |f| f.g0),
        }
    }
}

/// Largest `x = P/P_0` of the states the collapse measures: above it the
/// law's `x^e - x` approaches its zero at `x = 1`, where the log of
/// `G/G_0` measures nothing but how close to `P_0` a state is.
pub const COLLAPSE_X_MAX: f64 = 0.5;

/// The deviations of a family's fitted states from the master curve, in
/// logs: `ln(G/G_0) - ln(x^e - x)`, `x = P/P_0`, over its states with
/// `x <= COLLAPSE_X_MAX` and `G > 0` (the fitted states are those on the
/// `B > 0` side, [`crate::FamilyColumns`]). Empty without a well-ranged fit
/// with `A, B > 0`. (Since `G_0 (x^e - x) = A P^e - B P`, this is
/// `ln(G / G_fit(P))`, [`law_deviations`].)
#[must_use]
pub fn collapse_deviations(f: &FittedFamily, alpha: f64) -> Vec<f64> {
    f.well_ranged_fit().map_or_else(Vec::new, |g| {
        law_deviations(&f.columns.pressure, &f.columns.g, g, alpha)
    })
}

/// `ln(v / fit(P))` over the states with `P <= COLLAPSE_X_MAX P_0` (the
/// fit's own `P_0`) and `v > 0`; empty unless the fit has `A, B > 0`.
#[must_use]
pub fn law_deviations(pressure: &[f64], values: &[f64], fit: &FamilyFit, alpha: f64) -> Vec<f64> {
    let Some(s) = scales(fit.a, fit.b, alpha) else {
        return Vec::new();
    };
    pressure
        .iter()
        .zip(values)
        .filter(|&(&p, &v)| p <= COLLAPSE_X_MAX * s.p0 && v > 0.0)
        .map(|(&p, &v)| (v / fit.eval(p)).ln())
        .collect()
}

/// The deviations of a family's `G_a` and `G_n` from their own fits
/// `A_a P^e - B_a P` and `A_n P^e - B_n P` ([`law_deviations`], each below
/// half its own `P_0`), for a family whose `G` fit is well ranged (the
/// three are fitted over the same states).
#[must_use]
pub fn part_deviations(f: &FittedFamily, alpha: f64) -> Vec<f64> {
    if f.well_ranged_fit().is_none() {
        return Vec::new();
    }
    let c = &f.columns;
    [(&f.g_affine, &c.g_affine), (&f.g_nonaffine, &c.g_nonaffine)]
        .into_iter()
        .filter_map(|(fit, v)| {
            fit.as_ref()
                .map(|fit| law_deviations(&c.pressure, v, fit, alpha))
        })
        .flatten()
        .collect()
}

/// Largest bias of the low-pressure slope of `G^(1)` allowed from the
/// `-B P` term: with `y = (P/P_0)^(1-e)` the local slope of
/// `A P^e - B P` is `e - (1-e) y/(1-y)`, so states with `y <= 0.05` (that
/// is `P/P_0 <= 0.05^(1/(1-e))`: 0.05, 0.011 and 0.0025 of `P_0` at alpha
/// = 2, 5/2, 3) have their slope within 0.053 of `e`.
pub const LOW_P_SLOPE_BIAS: f64 = 0.05;

/// Fewest decades of pressure the low-pressure slope is fitted over.
pub const LOW_P_SLOPE_DECADES: f64 = 0.5;

/// The low-pressure exponent of a family's `G`, free of the law it tests:
/// the slope of `ln G` against `ln P` ([`crate::fit::fit_power_law`]) over
/// its fitted states with `P/P_0 <= LOW_P_SLOPE_BIAS^(1/(1-e))` and
/// `G > 0`. `None` without a well-ranged fit with `A, B > 0` (the window
/// needs `P_0`), or with fewer than [`crate::MIN_FIT_STATES`] states or
/// [`LOW_P_SLOPE_DECADES`] in the window.
#[must_use]
pub fn low_p_slope(f: &FittedFamily, alpha: f64) -> Option<f64> {
    f.well_ranged_fit()?;
    let p0 = f.p0?;
    let e = (alpha - 2.0) / (alpha - 1.0);
    let top = p0 * LOW_P_SLOPE_BIAS.powf(1.0 / (1.0 - e));
    let (p, g): (Vec<f64>, Vec<f64>) = f
        .columns
        .pressure
        .iter()
        .zip(&f.columns.g)
        .filter(|&(&p, &g)| p <= top && g > 0.0)
        .map(|(&p, &g)| (p, g))
        .unzip();
    let (lo, hi) = p
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
    if p.len() < crate::MIN_FIT_STATES || (hi / lo).log10() < LOW_P_SLOPE_DECADES {
        return None;
    }
    crate::fit::fit_power_law(&p, &g).map(|f| f.exponent)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{StatePoint, Trajectory, msg};

    const NET_A: &[(u32, u32)] = &[(0, 1), (0, 2), (1, 2)];
    const NET_B: &[(u32, u32)] = &[(0, 1), (0, 2), (1, 3), (2, 3)];
    const NET_C: &[(u32, u32)] = &[(0, 1), (1, 2), (2, 3)];

    fn packing(p: f64, phi: f64, net: &[(u32, u32)], excess: i32) -> msg::PackingState {
        msg::PackingState {
            phase: msg::Phase::Bracket as i32,
            pressure: p,
            phi,
            contact_i: net.iter().map(|x| x.0).collect(),
            contact_j: net.iter().map(|x| x.1).collect(),
            n_contacts: net.len() as u32,
            excess_contacts: excess,
            ..Default::default()
        }
    }

    /// A ladder state on `G = 0.1 - 30 P` (alpha = 2: A = 0.1, B = 30).
    fn ladder(index: u64, p: f64, phi: f64, net: &[(u32, u32)], excess: i32) -> StatePoint {
        let g = 0.1 - 30.0 * p;
        let mut s = StatePoint::of(
            &packing(p, phi, net, excess),
            Some(&msg::Moduli {
                g,
                g_affine: 2.0 * g,
                g_nonaffine: g,
                bulk: 0.3,
                ..Default::default()
            }),
        );
        s.index = index;
        s.target = p;
        s
    }

    /// A change above ladder state `from`; `disp` its recorded largest
    /// non-affine displacement (the reference protocol's rule: 0.1 is a
    /// jump, 0 continuous).
    fn change(
        index: u64,
        from: u64,
        lo: msg::PackingState,
        up: msg::PackingState,
        disp: f64,
    ) -> msg::ContactChange {
        let moduli = |s: &msg::PackingState| {
            let g = 0.1 - 30.0 * s.pressure;
            (s.pressure > 0.0).then_some(msg::Moduli {
                g,
                g_affine: 2.0 * g,
                g_nonaffine: g,
                bulk: 0.3,
                ..Default::default()
            })
        };
        msg::ContactChange {
            change_index: index,
            from_state_index: from,
            to_state_index: from + 1,
            lower_moduli: moduli(&lo),
            upper_moduli: moduli(&up),
            lower: Some(lo),
            upper: Some(up),
            max_nonaffine_displacement: disp,
            ..Default::default()
        }
    }

    fn run(states: Vec<StatePoint>, changes: Vec<msg::ContactChange>) -> RunAnalysis {
        let trajectory = Trajectory {
            header: msg::RunHeader {
                alpha: 2.0,
                dim: 2,
                n: 4,
                ..Default::default()
            },
            states,
            changes,
            samples: Vec::new(),
            complete: true,
        };
        let families = crate::families(&trajectory);
        let fits = crate::fit_families(&trajectory, &families);
        let changes = crate::changes(&trajectory);
        RunAnalysis {
            decomposed: crate::decompose(&trajectory, &changes, true),
            p_minus: None,
            trajectory,
            families,
            fits,
            changes,
        }
    }

    /// The onset family (isostatic), closed by a jump between jammed states
    /// into an isostatic second family; that one collapses, and the
    /// re-jammed family is isostatic: one family in each class. With a
    /// point change instead, no family comes after a jump; with a
    /// non-isostatic onset, no onset and no after-a-jump family.
    #[test]
    fn the_three_classes_of_isostatic_families() {
        let states = |net_first: &[(u32, u32)], excess_first: i32| {
            vec![
                ladder(0, 1e-6, 0.840, net_first, excess_first),
                ladder(1, 1e-5, 0.841, net_first, excess_first),
                ladder(2, 1e-4, 0.842, net_first, excess_first),
                ladder(3, 1e-3, 0.850, NET_B, 0),
                ladder(4, 2e-3, 0.851, NET_B, 0),
                ladder(5, 4e-3, 0.860, NET_C, 0),
            ]
        };
        let changes = |disp: f64, net_first: &[(u32, u32)], excess_first: i32| {
            vec![
                change(
                    0,
                    2,
                    packing(5e-4, 0.845, net_first, excess_first),
                    packing(4e-4, 0.846, NET_B, 0),
                    disp,
                ),
                // A collapse, then a re-jamming into network C.
                change(
                    1,
                    4,
                    packing(3e-3, 0.852, NET_B, 0),
                    packing(0.0, 0.853, &[], 0),
                    0.1,
                ),
                change(
                    2,
                    4,
                    packing(0.0, 0.855, &[], 0),
                    packing(3.5e-3, 0.856, NET_C, 0),
                    0.1,
                ),
            ]
        };
        let r = run(states(NET_A, 0), changes(0.1, NET_A, 0));
        assert_eq!(r.fits.len(), 3);
        assert!(r.changes[0].is_jammed_jump());
        assert!(r.changes[1].is_collapse() && r.changes[2].is_rejamming());
        let numbers = |c: FamilyClass| {
            class_families(&r, c)
                .iter()
                .map(|f| f.number)
                .collect::<Vec<_>>()
        };
        assert_eq!(numbers(FamilyClass::Onset), vec![1]);
        assert_eq!(numbers(FamilyClass::AfterJump), vec![2]);
        assert_eq!(numbers(FamilyClass::Rejamming), vec![3]);
        assert_eq!(second_family_after_jump(&r).map(|f| f.number), Some(2));
        // The onset fit gives back A = 0.1, B = 30 over two decades.
        let onset = class_families(&r, FamilyClass::Onset)[0];
        let g = onset.well_ranged_fit().expect("fit over a decade");
        assert!(
            (g.a - 0.1).abs() < 1e-9 && (g.b - 30.0).abs() < 1e-6,
            "{g:?}"
        );
        // The second family spans less than a decade: fitted, flagged,
        // left out of the class values.
        let second = class_families(&r, FamilyClass::AfterJump)[0];
        assert!(second.g.is_some() && second.narrow_range);
        let stats = FamilyClassStats::of(
            &[&r],
            FamilyClass::AfterJump,
            &BootstrapSettings::default(),
            "t",
        );
        assert_eq!(
            (stats.families, stats.fitted, stats.narrow, stats.a.n),
            (1, 1, 1, 0)
        );

        // A point change out of the onset family: no family after a jump.
        let point = run(states(NET_A, 0), changes(0.0, NET_A, 0));
        assert_ne!(point.changes[0].kind, ChangeKind::Jump);
        assert!(class_families(&point, FamilyClass::AfterJump).is_empty());
        // A non-isostatic first family: no onset family, none after it.
        let hyper = run(states(NET_A, 1), changes(0.1, NET_A, 1));
        assert!(class_families(&hyper, FamilyClass::Onset).is_empty());
        assert!(second_family_after_jump(&hyper).is_none());
        assert_eq!(class_families(&hyper, FamilyClass::Rejamming).len(), 1);
    }

    #[test]
    fn geometric_means_need_positive_values() {
        assert!((geometric_mean([1.0, 100.0]).expect("gm") - 10.0).abs() < 1e-12);
        assert!(geometric_mean([1.0, -1.0]).is_none());
        assert!(geometric_mean(Vec::new()).is_none());
    }
}
