//! The figures of the study (PHYSICS.md 8), as data: [`figures`] builds each
//! figure the runs support as a [`Spec`] (panels of series, histograms and
//! shapes in data coordinates, with a caption saying what went into it),
//! from the per-run analyses and the [`EnsembleAnalysis`] alone. Drawing a
//! `Spec` (PNG, SVG) is the renderer's business (`jamreplay`'s `render`).
//! A figure the recordings do not support (no isostatic family, no change,
//! a single trajectory where an ensemble is needed, ...) is left out.
//!
//! Conventions:
//! - Pressures and moduli are in `eps / sigma_s^d`, lengths in `sigma_s`.
//! - Logarithmic axes are drawn as linear axes over `log10` of the data with
//!   decade ticks; values `<= 0` (and NaN) cannot be placed on them and are
//!   dropped (captions say how many where it matters).
//! - Figures whose quantities depend on `alpha` (or `d`) have one panel per
//!   `(d, alpha)`; within a panel every `(d, N, alpha)` group has one colour,
//!   the same in every figure.
//! - Nothing here panics on data: non-finite numbers are filtered and empty
//!   selections give no figure.

mod changes;
mod ensemble;
mod families;
pub mod model;
mod snapshot;
#[cfg(test)]
mod tests;
pub mod text;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

pub use model::{Axis, Hist, Marker, Panel, Pt, Rgb, Scale, Series, Shape, Spec, Style};
pub use snapshot::{SnapshotChange, snapshot_change};

use text::minmax;

use crate::{EnsembleAnalysis, GroupAnalysis, GroupKey, RunAnalysis, group_runs};

/// One run as the figures see it.
#[derive(Clone, Copy, Debug)]
pub struct FigureRun<'a> {
    /// Its analysis.
    pub analysis: &'a RunAnalysis,
    /// The recording it was read from (captions name it).
    pub path: &'a Path,
    /// Its change figure 9 could show ([`snapshot_change`], taken while the
    /// run's changes were still in memory).
    pub snapshot: Option<&'a SnapshotChange>,
}

/// Every figure `runs` support, in order (`ensemble`: their ensemble
/// analysis, [`crate::analyze_ensemble`] of the same runs).
#[must_use]
pub fn figures(runs: &[FigureRun<'_>], ensemble: &EnsembleAnalysis) -> Vec<Spec> {
    if runs.is_empty() {
        return Vec::new();
    }
    let ctx = FigureInputs::new(runs, ensemble);
    let builders: [fn(&FigureInputs<'_>) -> Option<Spec>; 11] = [
        families::g_vs_p_isostatic,
        families::a_b_distributions,
        families::collapse,
        families::master_curve,
        changes::delta_g_changes,
        changes::decomposition,
        ensemble::ensemble_g,
        ensemble::ensemble_pnorm,
        ensemble::p_minus_and_f,
        snapshot::snapshot_change_figure,
        families::affine_nonaffine,
    ];
    builders.iter().filter_map(|build| build(&ctx)).collect()
}

/// `(d, alpha * 1000)`: the quantities of a panel share these.
type KindKey = (u32, i64);

/// The runs sorted into `(d, N, alpha)` groups, with a colour each.
struct FigureInputs<'a> {
    runs: &'a [FigureRun<'a>],
    groups: BTreeMap<GroupKey, Vec<&'a FigureRun<'a>>>,
    ensemble: &'a EnsembleAnalysis,
    /// Several `(d, alpha)` kinds: group labels then carry alpha (and d).
    mixed: bool,
}

impl<'a> FigureInputs<'a> {
    fn new(runs: &'a [FigureRun<'a>], ensemble: &'a EnsembleAnalysis) -> Self {
        let groups = group_runs(runs, |r| r.analysis);
        let kinds: BTreeSet<KindKey> = groups.keys().map(|k| (k.dim, k.alpha_milli)).collect();
        Self {
            runs,
            groups,
            ensemble,
            mixed: kinds.len() > 1,
        }
    }

    /// The `(d, alpha)` kinds present, in order.
    fn kinds(&self) -> Vec<KindKey> {
        let s: BTreeSet<KindKey> = self.groups.keys().map(|k| (k.dim, k.alpha_milli)).collect();
        s.into_iter().collect()
    }

    /// The groups of one kind.
    fn groups_of(
        &self,
        kind: KindKey,
    ) -> impl Iterator<Item = (&GroupKey, &Vec<&'a FigureRun<'a>>)> {
        self.groups
            .iter()
            .filter(move |(k, _)| (k.dim, k.alpha_milli) == kind)
    }

    /// The ensemble analysis of a group.
    fn group(&self, key: &GroupKey) -> Option<&'a GroupAnalysis> {
        self.ensemble.group(key)
    }

    /// The colour of a group: its rank among all groups.
    fn color(&self, key: &GroupKey) -> Rgb {
        palette(self.groups.keys().position(|k| k == key).unwrap_or(0))
    }

    /// `N = 32` (with alpha, and d unless 2, when the runs mix kinds).
    fn label(&self, key: &GroupKey) -> String {
        if self.mixed {
            group_label_full(key)
        } else {
            format!("N = {}", key.n)
        }
    }
}

/// `N = 32, α = 2` (with `d = 3` when not 2).
fn group_label_full(key: &GroupKey) -> String {
    let d = if key.dim == 2 {
        String::new()
    } else {
        format!("d = {}, ", key.dim)
    };
    format!("{d}N = {}, α = {}", key.n, key.alpha())
}

/// `d = 2, α = 2.5`.
fn kind_label(kind: KindKey) -> String {
    format!("d = {}, α = {}", kind.0, kind.1 as f64 / 1000.0)
}

/// `ε/σ_s²` for d = 2, `ε/σ_s³` for d = 3.
fn unit(dim: u32) -> &'static str {
    match dim {
        2 => "ε/σ_s²",
        3 => "ε/σ_s³",
        _ => "ε/σ_s^d",
    }
}

/// Ten distinguishable colours (matplotlib's tab10).
fn palette(i: usize) -> Rgb {
    const C: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (214, 39, 40),
        (44, 160, 44),
        (148, 103, 189),
        (255, 127, 14),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = C[i % C.len()];
    Rgb(r, g, b)
}

/// Histograms of several groups' values on common bins, each group's bar a
/// slice of the bin.
fn dodged_histograms(ctx: &FigureInputs<'_>, values: &[(&GroupKey, Vec<f64>)]) -> Vec<Hist> {
    let all: Vec<f64> = values.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    let (lo, hi) = minmax(&all);
    if !(lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let n_max = values.iter().map(|(_, v)| v.len()).max().unwrap_or(0);
    let n_bins = ((n_max as f64).sqrt().ceil() as usize + 2).clamp(5, 30);
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        let w = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        (lo - w, hi + w)
    };
    let width = (hi - lo) / n_bins as f64;
    let k = values.len().max(1) as f64;
    values
        .iter()
        .enumerate()
        .map(|(gi, (key, v))| {
            let mut counts = vec![0usize; n_bins];
            for &x in v {
                let b = (((x - lo) / width).floor().max(0.0) as usize).min(n_bins - 1);
                counts[b] += 1;
            }
            let bars = counts
                .iter()
                .enumerate()
                .filter(|(_, c)| **c > 0)
                .map(|(b, &c)| {
                    let x0 = lo + width * (b as f64 + gi as f64 / k);
                    (x0, x0 + width / k, c as f64)
                })
                .collect();
            Hist {
                label: Some(format!("{} ({})", ctx.label(key), v.len())),
                color: ctx.color(key),
                bars,
            }
        })
        .collect()
}
