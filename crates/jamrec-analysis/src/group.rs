//! The ensemble analysis (PHYSICS.md 7), once per `(d, N, alpha)` group:
//! the statistics on the common grid of targets (`<G>`, `<G_f>`, `<G_r>`,
//! `F(P)`), the p-norm fit of `<G>`, `P_-` and the isostatic onset family's
//! coefficients; across groups, the scaling of those with `N` at fixed
//! `(d, alpha)`. Every view (tables, JSON, Parquet, figures) formats these
//! results and computes nothing of its own.

use std::collections::BTreeMap;

use crate::bootstrap::{self, BootstrapSettings, Interval, interval};
use crate::classes::{
    FamilyClass, FamilyClassStats, class_values, collapse_deviations, fit_a, fit_b, geometric_mean,
};
use crate::fit::{PNormFit, PowerLawFit, fit_pnorm, fit_power_law};
use crate::{GridPoint, GroupKey, MeanSe, RunAnalysis, grid, mean_se};

/// The ensemble of one group.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GroupAnalysis {
    /// The group.
    #[serde(skip)]
    pub key: GroupKey,
    /// Dimension.
    pub dim: u32,
    /// N.
    pub n: u32,
    /// alpha (from the key: thousandths).
    pub alpha: f64,
    /// Number of trajectories.
    pub trajectories: usize,
    /// The statistics at each target pressure any trajectory reached, in
    /// increasing target order.
    pub grid: Vec<GridPoint>,
    /// `P_-` of every trajectory that has one, in input order.
    pub p_minus: Vec<f64>,
    /// `<log10 P_->`.
    pub p_minus_log10: MeanSe,
    /// `<A>` of the isostatic onset families whose fit covers at least
    /// [`crate::MIN_FIT_DECADES`] (the onset class of `classes`, with its
    /// standard error).
    pub isostatic_a: MeanSe,
    /// `<B>` of the same families.
    pub isostatic_b: MeanSe,
    /// `<P_0>` of those with `A, B > 0`.
    pub isostatic_p0: MeanSe,
    /// `<G_0>` of the same.
    pub isostatic_g0: MeanSe,
    /// `A`, `B`, `P_0`, `G_0` of the three classes of isostatic families
    /// (onset, re-jamming, after a jump; [`crate::classes`]): means,
    /// medians and geometric means with bootstrap intervals.
    pub classes: Vec<FamilyClassStats>,
    /// The master curve as a number: the rms over the onset families'
    /// states (`P <= P_0 / 2`, the `B > 0` side) of
    /// `ln(G/G_0) - ln((P/P_0)^e - P/P_0)`, with its bootstrap interval
    /// ([`collapse_deviations`]).
    pub collapse_rms: Option<Interval>,
    /// Number of states in `collapse_rms`.
    pub collapse_states: usize,
    /// The p-norm fit of `<G>` over the targets every trajectory reached
    /// with `<G> > 0` (`None` if it cannot be fitted).
    pub pnorm: Option<PNormFit>,
}

impl GroupAnalysis {
    /// The grid points the p-norm fit uses: those every trajectory reached,
    /// with `<G> > 0`.
    pub fn pnorm_points(&self) -> impl Iterator<Item = &GridPoint> {
        self.grid
            .iter()
            .filter(|g| g.g.mean > 0.0 && g.g.n == self.trajectories)
    }
}

/// The p-norm fit of `<G>` over a group's grid (`trajectories` of them):
/// the targets every trajectory reached, with `<G> > 0`.
#[must_use]
pub fn pnorm_of_grid(grid: &[GridPoint], trajectories: usize) -> Option<PNormFit> {
    let (p, g): (Vec<f64>, Vec<f64>) = grid
        .iter()
        .filter(|x| x.g.mean > 0.0 && x.g.n == trajectories)
        .map(|x| (x.target, x.g.mean))
        .unzip();
    fit_pnorm(&p, &g)
}

/// The p-norm fit of `<G>` of a group's trajectories (possibly a
/// resample, with repeats), as [`GroupAnalysis::pnorm`] is fitted.
#[must_use]
pub fn pnorm_of(members: &[&RunAnalysis]) -> Option<PNormFit> {
    pnorm_of_grid(&grid(members.iter().map(|r| &r.decomposed)), members.len())
}

/// The rms of `values` (`None` for none).
fn rms(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    bootstrap::mean(values.into_iter().map(|x| x * x)).map(f64::sqrt)
}

/// A label of a group for the resampling streams.
fn group_label(key: &GroupKey) -> String {
    format!("d{}/n{}/a{}", key.dim, key.n, key.alpha_milli)
}

/// Analyses one group's trajectories (all of the same `key`), with the
/// default bootstrap.
#[must_use]
pub fn analyze_group(key: GroupKey, members: &[&RunAnalysis]) -> GroupAnalysis {
    analyze_group_with(key, members, &BootstrapSettings::default())
}

/// [`analyze_group`] with the bootstrap's settings.
#[must_use]
pub fn analyze_group_with(
    key: GroupKey,
    members: &[&RunAnalysis],
    settings: &BootstrapSettings,
) -> GroupAnalysis {
    let label = group_label(&key);
    let mut out = GroupAnalysis {
        key,
        dim: key.dim,
        n: key.n,
        alpha: key.alpha(),
        trajectories: members.len(),
        grid: grid(members.iter().map(|r| &r.decomposed)),
        p_minus: members.iter().filter_map(|r| r.p_minus).collect(),
        p_minus_log10: mean_se(&[]),
        isostatic_a: mean_se(&[]),
        isostatic_b: mean_se(&[]),
        isostatic_p0: mean_se(&[]),
        isostatic_g0: mean_se(&[]),
        classes: FamilyClass::ALL
            .iter()
            .map(|&c| FamilyClassStats::of(members, c, settings, &label))
            .collect(),
        collapse_rms: None,
        collapse_states: 0,
        pnorm: None,
    };
    out.p_minus_log10 = mean_se(&out.p_minus.iter().map(|x| x.log10()).collect::<Vec<_>>());
    out.pnorm = pnorm_of_grid(&out.grid, out.trajectories);
    let onset = |pick: fn(&crate::FittedFamily) -> Option<f64>| {
        mean_se(&class_values(members, FamilyClass::Onset, pick).concat())
    };
    out.isostatic_a = onset(fit_a);
    out.isostatic_b = onset(fit_b);
    out.isostatic_p0 = onset(|f| f.p0);
    out.isostatic_g0 = onset(|f| f.g0);
    let alpha = key.alpha();
    let deviations = class_values_all(members, |f| collapse_deviations(f, alpha));
    out.collapse_states = deviations.iter().map(Vec::len).sum();
    out.collapse_rms = interval(
        &[deviations],
        |s| rms(s[0].iter().flat_map(|v| v.iter().copied())),
        settings,
        &format!("{label}/collapse_rms"),
    );
    out
}

/// Per trajectory, `each` of its onset family (when isostatic), flattened.
fn class_values_all(
    members: &[&RunAnalysis],
    each: impl Fn(&crate::FittedFamily) -> Vec<f64>,
) -> Vec<Vec<f64>> {
    members
        .iter()
        .map(|r| {
            crate::classes::class_families(r, FamilyClass::Onset)
                .into_iter()
                .flat_map(&each)
                .collect()
        })
        .collect()
}

/// Power laws `y = c N^k` across the groups of one `(d, alpha)`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SizeScaling {
    /// Dimension.
    pub dim: u32,
    /// alpha.
    pub alpha: f64,
    /// `<A>` of the onset class (isostatic onset families fitted over at
    /// least [`crate::MIN_FIT_DECADES`]) vs N.
    pub a_vs_n: Option<PowerLawFit>,
    /// `<B>` vs N.
    pub b_vs_n: Option<PowerLawFit>,
    /// The geometric mean of `P_0` over the onset class vs N (a power law
    /// of a typical family's scale; see [`crate::classes`]).
    pub p0_vs_n: Option<PowerLawFit>,
    /// The geometric mean of `G_0` vs N.
    pub g0_vs_n: Option<PowerLawFit>,
    /// `P_c` of the p-norm fit vs N.
    pub p_c_vs_n: Option<PowerLawFit>,
    /// `G_c` of the p-norm fit vs N.
    pub g_c_vs_n: Option<PowerLawFit>,
    /// `exp(<ln P_->)` vs N.
    pub p_minus_vs_n: Option<PowerLawFit>,
    /// Bootstrap intervals of the exponents above (resampling trajectories
    /// within each N).
    pub intervals: ScalingIntervals,
}

/// Bootstrap intervals (trajectories resampled within each N) of the
/// exponents of [`SizeScaling`], each around the exponent of its fit.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScalingIntervals {
    /// Of `<A>` (mean over the onset class).
    pub a: Option<Interval>,
    /// Of `<B>`.
    pub b: Option<Interval>,
    /// Of the geometric mean of `P_0`.
    pub p0: Option<Interval>,
    /// Of the geometric mean of `G_0`.
    pub g0: Option<Interval>,
    /// Of `P_c`.
    pub p_c: Option<Interval>,
    /// Of `G_c`.
    pub g_c: Option<Interval>,
    /// Of `exp(<ln P_->)`.
    pub p_minus: Option<Interval>,
}

/// What a size-scaling exponent is fitted through, one value per group.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GroupStatistic {
    /// The mean of `A` over the onset class.
    MeanA,
    /// The mean of `B`.
    MeanB,
    /// The geometric mean of `P_0`.
    GeometricP0,
    /// The geometric mean of `G_0`.
    GeometricG0,
    /// `P_c` of the p-norm fit of `<G>`.
    PC,
    /// `G_c`.
    GC,
    /// `exp(<ln P_->)`.
    PMinus,
}

impl GroupStatistic {
    /// The statistic's name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::MeanA => "<A>",
            Self::MeanB => "<B>",
            Self::GeometricP0 => "P_0",
            Self::GeometricG0 => "G_0",
            Self::PC => "P_c",
            Self::GC => "G_c",
            Self::PMinus => "P_-",
        }
    }

    /// Its value on a group's trajectories (possibly a resample).
    #[must_use]
    pub fn of(self, members: &[&RunAnalysis]) -> Option<f64> {
        let onset = |pick: fn(&crate::FittedFamily) -> Option<f64>| {
            class_values(members, FamilyClass::Onset, pick).concat()
        };
        match self {
            Self::MeanA => bootstrap::mean(onset(fit_a)),
            Self::MeanB => bootstrap::mean(onset(fit_b)),
            Self::GeometricP0 => geometric_mean(onset(|f| f.p0)),
            Self::GeometricG0 => geometric_mean(onset(|f| f.g0)),
            Self::PC => pnorm_of(members).map(|f| f.p_c),
            Self::GC => pnorm_of(members).map(|f| f.g_c),
            Self::PMinus => geometric_mean(members.iter().filter_map(|r| r.p_minus)),
        }
    }
}

/// The values of `stats` on a group's trajectories (possibly a resample),
/// refitting the p-norm once for `P_c` and `G_c`.
#[must_use]
pub fn group_values(members: &[&RunAnalysis], stats: &[GroupStatistic]) -> Vec<Option<f64>> {
    use GroupStatistic as S;
    let pnorm = stats
        .iter()
        .any(|s| matches!(s, S::PC | S::GC))
        .then(|| pnorm_of(members))
        .flatten();
    stats
        .iter()
        .map(|s| match s {
            S::PC => pnorm.map(|f| f.p_c),
            S::GC => pnorm.map(|f| f.g_c),
            _ => s.of(members),
        })
        .collect()
}

/// The exponents of `stats` against N over `groups` (one trajectory list
/// per N) with their bootstrap intervals, from one stream of replicates
/// resampling within each N; `None` with fewer than two sizes. With a
/// p-norm statistic (`P_c`, `G_c`: the grid rebuilt and `<G>` refitted in
/// every replicate) the resamples are [`bootstrap::heavy`]'s.
#[must_use]
pub fn scaling_intervals(
    groups: &[(u32, Vec<&RunAnalysis>)],
    stats: &[GroupStatistic],
    settings: &BootstrapSettings,
    key: &str,
) -> Vec<Option<Interval>> {
    if groups.len() < 2 {
        return vec![None; stats.len()];
    }
    let n: Vec<f64> = groups.iter().map(|(n, _)| f64::from(*n)).collect();
    let strata: Vec<Vec<&RunAnalysis>> = groups.iter().map(|(_, m)| m.clone()).collect();
    let settings = if stats
        .iter()
        .any(|s| matches!(s, GroupStatistic::PC | GroupStatistic::GC))
    {
        bootstrap::heavy(settings)
    } else {
        *settings
    };
    let names: Vec<&str> = stats.iter().map(|s| s.name()).collect();
    bootstrap::intervals(
        &strata,
        |s| {
            let per_group: Vec<Vec<Option<f64>>> = s
                .iter()
                .map(|g| {
                    let g: Vec<&RunAnalysis> = g.iter().map(|r| **r).collect();
                    group_values(&g, stats)
                })
                .collect();
            (0..stats.len())
                .map(|j| {
                    let y: Vec<f64> = per_group.iter().map(|v| v[j].unwrap_or(f64::NAN)).collect();
                    bootstrap::exponent(&n, &y)
                })
                .collect()
        },
        stats.len(),
        &settings,
        &format!("{key}/{}", names.join("+")),
    )
}

/// The ensemble analysis of a set of trajectories.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EnsembleAnalysis {
    /// One entry per `(d, N, alpha)` group, in key order.
    pub groups: Vec<GroupAnalysis>,
    /// Whether there is more than one group.
    pub mixed_groups: bool,
    /// Per `(d, alpha)` with at least 2 groups: the scaling with N.
    pub scaling_with_n: Vec<SizeScaling>,
}

impl EnsembleAnalysis {
    /// The group of `key`, if any trajectory has it.
    #[must_use]
    pub fn group(&self, key: &GroupKey) -> Option<&GroupAnalysis> {
        self.groups.iter().find(|g| &g.key == key)
    }
}

/// Groups trajectories by [`GroupKey`] (in key order, members in input
/// order).
pub fn group_runs<'a, T>(
    runs: impl IntoIterator<Item = &'a T>,
    analysis: impl Fn(&T) -> &RunAnalysis,
) -> BTreeMap<GroupKey, Vec<&'a T>>
where
    T: 'a,
{
    let mut groups: BTreeMap<GroupKey, Vec<&'a T>> = BTreeMap::new();
    for r in runs {
        groups
            .entry(GroupKey::of(&analysis(r).trajectory))
            .or_default()
            .push(r);
    }
    groups
}

/// Analyses every group of `runs` and the scaling across them, with the
/// default bootstrap.
#[must_use]
pub fn analyze_ensemble<'a>(runs: impl IntoIterator<Item = &'a RunAnalysis>) -> EnsembleAnalysis {
    analyze_ensemble_with(runs, &BootstrapSettings::default())
}

/// The trajectories of one `(d, alpha)`, one list per N, in N order.
pub type Sizes<'a> = Vec<(u32, Vec<&'a RunAnalysis>)>;

/// The trajectories of each `(d, alpha)` by N, from groups of
/// [`group_runs`].
#[must_use]
pub fn by_size<'a>(
    groups: &BTreeMap<GroupKey, Vec<&'a RunAnalysis>>,
) -> BTreeMap<(u32, i64), Sizes<'a>> {
    let mut out: BTreeMap<(u32, i64), Sizes<'a>> = BTreeMap::new();
    for (key, members) in groups {
        out.entry((key.dim, key.alpha_milli))
            .or_default()
            .push((key.n, members.clone()));
    }
    out
}

/// [`analyze_ensemble`] with the bootstrap's settings.
#[must_use]
pub fn analyze_ensemble_with<'a>(
    runs: impl IntoIterator<Item = &'a RunAnalysis>,
    settings: &BootstrapSettings,
) -> EnsembleAnalysis {
    let grouped = group_runs(runs, |r| r);
    let groups: Vec<GroupAnalysis> = grouped
        .iter()
        .map(|(key, members)| analyze_group_with(*key, members, settings))
        .collect();
    let scaling_with_n = by_size(&grouped)
        .into_iter()
        .filter(|(_, gs)| gs.len() >= 2)
        .map(|((dim, alpha_milli), gs)| {
            let n: Vec<f64> = gs.iter().map(|(n, _)| f64::from(*n)).collect();
            let law = |stat: GroupStatistic| {
                let y: Vec<f64> = gs
                    .iter()
                    .map(|(_, m)| stat.of(m).unwrap_or(f64::NAN))
                    .collect();
                if y.iter().any(|v| v.is_nan()) {
                    return None;
                }
                fit_power_law(&n, &y)
            };
            let key = format!("d{dim}/a{alpha_milli}");
            use GroupStatistic as S;
            let cheap = scaling_intervals(
                &gs,
                &[
                    S::MeanA,
                    S::MeanB,
                    S::GeometricP0,
                    S::GeometricG0,
                    S::PMinus,
                ],
                settings,
                &key,
            );
            let pnorm = scaling_intervals(&gs, &[S::PC, S::GC], settings, &key);
            SizeScaling {
                dim,
                alpha: alpha_milli as f64 / 1000.0,
                a_vs_n: law(S::MeanA),
                b_vs_n: law(S::MeanB),
                p0_vs_n: law(S::GeometricP0),
                g0_vs_n: law(S::GeometricG0),
                p_c_vs_n: law(S::PC),
                g_c_vs_n: law(S::GC),
                p_minus_vs_n: law(S::PMinus),
                intervals: ScalingIntervals {
                    a: cheap[0],
                    b: cheap[1],
                    p0: cheap[2],
                    g0: cheap[3],
                    p_minus: cheap[4],
                    p_c: pnorm[0],
                    g_c: pnorm[1],
                },
            }
        })
        .collect();
    EnsembleAnalysis {
        mixed_groups: groups.len() > 1,
        groups,
        scaling_with_n,
    }
}
