//! The ensemble analysis (PHYSICS.md 7), once per `(d, N, alpha)` group:
//! the statistics on the common grid of targets (`<G>`, `<G_f>`, `<G_r>`,
//! `F(P)`), the p-norm fit of `<G>`, `P_-` and the isostatic onset family's
//! coefficients; across groups, the scaling of those with `N` at fixed
//! `(d, alpha)`. Every view (tables, JSON, Parquet, figures) formats these
//! results and computes nothing of its own.

use std::collections::BTreeMap;

use crate::fit::{PNormFit, PowerLawFit, fit_pnorm, fit_power_law};
use crate::{GridPoint, GroupKey, MeanSe, RunAnalysis, grid, mean_se, onset_family};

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
    /// `<A>` of the isostatic onset families with a fit.
    pub isostatic_a: MeanSe,
    /// `<B>` of the same families.
    pub isostatic_b: MeanSe,
    /// `<P_0>` of those with `A, B > 0`.
    pub isostatic_p0: MeanSe,
    /// `<G_0>` of the same.
    pub isostatic_g0: MeanSe,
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

/// Analyses one group's trajectories (all of the same `key`).
#[must_use]
pub fn analyze_group(key: GroupKey, members: &[&RunAnalysis]) -> GroupAnalysis {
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
        pnorm: None,
    };
    out.p_minus_log10 = mean_se(&out.p_minus.iter().map(|x| x.log10()).collect::<Vec<_>>());
    let (p, g): (Vec<f64>, Vec<f64>) = out.pnorm_points().map(|x| (x.target, x.g.mean)).unzip();
    out.pnorm = fit_pnorm(&p, &g);
    let onset: Vec<_> = members
        .iter()
        .filter_map(|r| onset_family(&r.fits))
        .collect();
    let fitted: Vec<_> = onset.iter().filter_map(|f| f.g.as_ref()).collect();
    out.isostatic_a = mean_se(&fitted.iter().map(|f| f.a).collect::<Vec<_>>());
    out.isostatic_b = mean_se(&fitted.iter().map(|f| f.b).collect::<Vec<_>>());
    out.isostatic_p0 = mean_se(&onset.iter().filter_map(|f| f.p0).collect::<Vec<_>>());
    out.isostatic_g0 = mean_se(&onset.iter().filter_map(|f| f.g0).collect::<Vec<_>>());
    out
}

/// Power laws `y = c N^k` across the groups of one `(d, alpha)`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SizeScaling {
    /// Dimension.
    pub dim: u32,
    /// alpha.
    pub alpha: f64,
    /// `<A>` of the isostatic family vs N.
    pub a_vs_n: Option<PowerLawFit>,
    /// `<B>` vs N.
    pub b_vs_n: Option<PowerLawFit>,
    /// `<P_0>` vs N.
    pub p0_vs_n: Option<PowerLawFit>,
    /// `<G_0>` vs N.
    pub g0_vs_n: Option<PowerLawFit>,
    /// `P_c` of the p-norm fit vs N.
    pub p_c_vs_n: Option<PowerLawFit>,
    /// `G_c` of the p-norm fit vs N.
    pub g_c_vs_n: Option<PowerLawFit>,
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

/// Analyses every group of `runs` and the scaling across them.
#[must_use]
pub fn analyze_ensemble<'a>(runs: impl IntoIterator<Item = &'a RunAnalysis>) -> EnsembleAnalysis {
    let groups: Vec<GroupAnalysis> = group_runs(runs, |r| r)
        .into_iter()
        .map(|(key, members)| analyze_group(key, &members))
        .collect();
    let mut by_kind: BTreeMap<(u32, i64), Vec<&GroupAnalysis>> = BTreeMap::new();
    for g in &groups {
        by_kind
            .entry((g.key.dim, g.key.alpha_milli))
            .or_default()
            .push(g);
    }
    let scaling_with_n = by_kind
        .into_iter()
        .filter(|(_, gs)| gs.len() >= 2)
        .map(|((dim, alpha_milli), gs)| {
            let n: Vec<f64> = gs.iter().map(|g| f64::from(g.n)).collect();
            let law = |y: fn(&GroupAnalysis) -> f64| {
                fit_power_law(&n, &gs.iter().map(|g| y(g)).collect::<Vec<_>>())
            };
            SizeScaling {
                dim,
                alpha: alpha_milli as f64 / 1000.0,
                a_vs_n: law(|g| g.isostatic_a.mean),
                b_vs_n: law(|g| g.isostatic_b.mean),
                p0_vs_n: law(|g| g.isostatic_p0.mean),
                g0_vs_n: law(|g| g.isostatic_g0.mean),
                p_c_vs_n: law(|g| g.pnorm.map_or(f64::NAN, |f| f.p_c)),
                g_c_vs_n: law(|g| g.pnorm.map_or(f64::NAN, |f| f.g_c)),
            }
        })
        .collect();
    EnsembleAnalysis {
        mixed_groups: groups.len() > 1,
        groups,
        scaling_with_n,
    }
}
