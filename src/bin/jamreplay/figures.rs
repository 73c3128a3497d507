//! The figures of the study (PHYSICS.md 8), drawn from recordings alone.
//!
//! [`write_figures`] builds each figure as a backend-independent description
//! (a [`Spec`]: panels of series, histograms and shapes in data coordinates)
//! and renders it twice with one generic function over
//! [`DrawingBackend`]: a PNG (bitmap backend, fonts from the system through
//! font-kit, DejaVu Sans) and an SVG. A figure the recordings do not support
//! (no isostatic family, no change, a single trajectory where an ensemble is
//! needed, ...) is skipped silently; each caption says what went into it.
//!
//! Conventions:
//! - Pressures and moduli are in `eps / sigma_s^d`, lengths in `sigma_s`.
//! - Logarithmic axes are drawn as linear axes over `log10` of the data with
//!   decade ticks; values `<= 0` (and NaN) cannot be placed on them and are
//!   dropped (captions say how many where it matters).
//! - Figures whose quantities depend on `alpha` (or `d`) have one panel per
//!   `(d, alpha)`; within a panel every `(d, N, alpha)` group has one colour,
//!   the same in every figure.
//! - Nothing here panics on data: non-finite numbers are filtered, empty
//!   selections give no figure, and a panic inside the plotting library is
//!   caught and reported as an error of that figure.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use jamrec::analysis::fit::{FamilyFit, collapsed, fit_family, fit_pnorm, scales};
use jamrec::analysis::{ChangeKind, Family, GroupKey, RunAnalysis, Trajectory, grid};
use jamrec::msg;
use plotters::chart::SeriesAnno;
use plotters::coord::Shift;
use plotters::coord::ranged1d::Ranged;
use plotters::prelude::*;

use crate::load::Loaded;

/// One written figure.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Figure {
    /// File stem, e.g. `g_vs_p_isostatic`.
    pub name: String,
    /// Title drawn on the figure.
    pub title: String,
    /// The PNG.
    pub png: PathBuf,
    /// The SVG.
    pub svg: PathBuf,
    /// What the figure shows and which data went into it.
    pub caption: String,
}

/// Draws every figure the recordings support into `out_dir` (created if
/// missing) as `<name>.png` and `<name>.svg`; returns them in order. Figures
/// without data are left out; an I/O or drawing failure is an error.
pub fn write_figures(runs: &[Loaded], out_dir: &Path) -> anyhow::Result<Vec<Figure>> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let ctx = FigureInputs::new(runs);
    let builders: [fn(&FigureInputs<'_>) -> Option<Spec>; 10] = [
        fig_g_vs_p_isostatic,
        fig_a_b_distributions,
        fig_collapse,
        fig_delta_g_changes,
        fig_decomposition,
        fig_ensemble_g,
        fig_ensemble_pnorm,
        fig_p_minus_and_f,
        fig_snapshot_change,
        fig_affine_nonaffine,
    ];
    let mut out = Vec::new();
    if runs.is_empty() {
        return Ok(out);
    }
    for build in builders {
        if let Some(spec) = build(&ctx) {
            out.push(write_spec(&spec, out_dir)?);
        }
    }
    Ok(out)
}

// ===========================================================================
// The data side: groups, isostatic families, fits.
// ===========================================================================

/// `(d, alpha * 1000)`: the quantities of a panel share these.
type KindKey = (u32, i64);

/// The runs sorted into `(d, N, alpha)` groups, with a colour each.
struct FigureInputs<'a> {
    runs: &'a [Loaded],
    groups: BTreeMap<GroupKey, Vec<&'a Loaded>>,
    /// Several `(d, alpha)` kinds: group labels then carry alpha (and d).
    mixed: bool,
}

impl<'a> FigureInputs<'a> {
    fn new(runs: &'a [Loaded]) -> Self {
        let mut groups: BTreeMap<GroupKey, Vec<&'a Loaded>> = BTreeMap::new();
        for r in runs {
            groups
                .entry(GroupKey::of(&r.analysis.trajectory))
                .or_default()
                .push(r);
        }
        let kinds: BTreeSet<KindKey> = groups.keys().map(|k| (k.dim, k.alpha_milli)).collect();
        Self {
            runs,
            groups,
            mixed: kinds.len() > 1,
        }
    }

    /// The `(d, alpha)` kinds present, in order.
    fn kinds(&self) -> Vec<KindKey> {
        let s: BTreeSet<KindKey> = self.groups.keys().map(|k| (k.dim, k.alpha_milli)).collect();
        s.into_iter().collect()
    }

    /// The groups of one kind.
    fn groups_of(&self, kind: KindKey) -> impl Iterator<Item = (&GroupKey, &Vec<&'a Loaded>)> {
        self.groups
            .iter()
            .filter(move |(k, _)| (k.dim, k.alpha_milli) == kind)
    }

    /// The colour of a group: its rank among all groups.
    fn color(&self, key: &GroupKey) -> RGBColor {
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
fn palette(i: usize) -> RGBColor {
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
    RGBColor(r, g, b)
}

/// The states of one family as columns, with the non-finite ones dropped.
struct FamilyData {
    p: Vec<f64>,
    g: Vec<f64>,
    g_a: Vec<f64>,
    g_n: Vec<f64>,
}

impl FamilyData {
    fn of(t: &Trajectory, f: &Family) -> Self {
        let mut d = Self {
            p: Vec::new(),
            g: Vec::new(),
            g_a: Vec::new(),
            g_n: Vec::new(),
        };
        for s in f.states.iter().filter_map(|&k| t.states.get(k)) {
            if s.pressure.is_finite()
                && s.pressure > 0.0
                && s.g.is_finite()
                && s.g_affine.is_finite()
                && s.g_nonaffine.is_finite()
            {
                d.p.push(s.pressure);
                d.g.push(s.g);
                d.g_a.push(s.g_affine);
                d.g_n.push(s.g_nonaffine);
            }
        }
        d
    }
}

/// Fewest states of a family for its `A P^e - B P` fit to mean something.
const MIN_FIT_STATES: usize = 3;

/// The isostatic onset family of a run (the first family, if isostatic) with
/// its fits of `G`, `G_a` and `G_n`.
struct IsoFamily {
    data: FamilyData,
    fit: Option<FamilyFit>,
    fit_a: Option<FamilyFit>,
    fit_n: Option<FamilyFit>,
}

fn iso_family(r: &Loaded) -> Option<IsoFamily> {
    let a = &r.analysis;
    let f = a.families.first().filter(|f| f.is_isostatic())?;
    let data = FamilyData::of(&a.trajectory, f);
    if data.p.len() < 2 {
        return None;
    }
    let alpha = a.trajectory.alpha();
    let enough = data.p.len() >= MIN_FIT_STATES;
    let fit = enough
        .then(|| fit_family(&data.p, &data.g, alpha))
        .flatten();
    let fit_a = enough
        .then(|| fit_family(&data.p, &data.g_a, alpha))
        .flatten();
    let fit_n = enough
        .then(|| fit_family(&data.p, &data.g_n, alpha))
        .flatten();
    Some(IsoFamily {
        data,
        fit,
        fit_a,
        fit_n,
    })
}

/// `n` log-spaced values from `lo` to `hi` (empty unless `0 < lo <= hi`).
fn logspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo > 0.0 && hi >= lo && hi.is_finite()) || n < 2 {
        return Vec::new();
    }
    let (a, b) = (lo.ln(), hi.ln());
    (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp())
        .collect()
}

/// Finite values only.
fn finite(v: impl IntoIterator<Item = f64>) -> Vec<f64> {
    v.into_iter().filter(|x| x.is_finite()).collect()
}

/// Short scientific notation for captions.
fn sci(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3e}")
    } else {
        "-".into()
    }
}

// ===========================================================================
// The figures.
// ===========================================================================

/// 1. `G` vs `P` along the isostatic onset family of every trajectory, with
///    its fit `A P^e - B P` (dashed).
fn fig_g_vs_p_isostatic(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let (mut used, mut fitted) = (0usize, 0usize);
    for kind in ctx.kinds() {
        let alpha = kind.1 as f64 / 1000.0;
        let e = (alpha - 2.0) / (alpha - 1.0);
        let mut series = Vec::new();
        let mut fit_labelled = false;
        for (key, members) in ctx.groups_of(kind) {
            let color = ctx.color(key);
            let mut labelled = false;
            for r in members {
                let Some(iso) = iso_family(r) else { continue };
                used += 1;
                let pts: Vec<Pt> = iso
                    .data
                    .p
                    .iter()
                    .copied()
                    .zip(iso.data.g.iter().copied())
                    .collect();
                let mut s = Series::new(
                    color,
                    Style::LinePoints {
                        width: 1,
                        marker: Marker::Circle,
                        size: 3,
                    },
                    pts,
                );
                if !labelled {
                    s.label = Some(format!("{} (data)", ctx.label(key)));
                    labelled = true;
                }
                series.push(s);
                if let Some(f) = iso.fit {
                    fitted += 1;
                    let (lo, hi) = minmax(&iso.data.p);
                    let curve: Vec<Pt> = logspace(lo, hi, 60)
                        .into_iter()
                        .map(|p| (p, f.eval(p)))
                        .collect();
                    let mut s = Series::new(color, Style::Dashed { width: 2 }, curve);
                    if !fit_labelled {
                        s.label = Some(if e == 0.0 {
                            "fits A − B P".to_owned()
                        } else {
                            format!("fits A P^({}) − B P", frac(e))
                        });
                        fit_labelled = true;
                    }
                    series.push(s);
                }
            }
        }
        if series.is_empty() {
            continue;
        }
        panels.push(Panel {
            title: format!("isostatic onset family, {}", kind_label(kind)),
            x: Axis::log(format!("P [{}]", unit(kind.0))),
            y: Axis::lin(format!("G [{}]", unit(kind.0))),
            series,
            zero_line: true,
            ..Panel::default()
        });
    }
    if panels.is_empty() {
        return None;
    }
    let caption = format!(
        "Shear modulus G vs pressure P along the isostatic onset family (N_c = N_c^0) of {used} of {} trajectories \
         (thin lines, one colour per (N, α) group); dashed: the family's least-squares fit G = A P^e − B P, \
         e = (α−2)/(α−1) ({fitted} fits, families of ≥ {MIN_FIT_STATES} states). Log x, linear y (G changes sign).",
        ctx.runs.len()
    );
    Some(Spec::new(
        "g_vs_p_isostatic",
        "G(P) of the isostatic families",
        caption,
        panels,
    ))
}

/// 2. Histograms over trajectories of the isostatic-family `A` and `B`.
fn fig_a_b_distributions(ctx: &FigureInputs<'_>) -> Option<Spec> {
    coefficient_histograms(
        ctx,
        "a_b_distributions",
        "Isostatic-family coefficients A and B",
        [
            ("A", true, |f: &IsoFamily| f.fit.map(|x| x.a)),
            ("B", false, |f: &IsoFamily| f.fit.map(|x| x.b)),
        ],
        "Distributions over trajectories of the coefficients A and B of the fit G = A P^e − B P of the isostatic \
         onset family",
    )
}

/// 10. Histograms of the affine and non-affine coefficients `A_a`, `A_n`
///     (fits of `G_a` and `G_n` over the isostatic families).
fn fig_affine_nonaffine(ctx: &FigureInputs<'_>) -> Option<Spec> {
    coefficient_histograms(
        ctx,
        "affine_nonaffine",
        "Affine and non-affine coefficients A_a, A_n",
        [
            ("A_a", true, |f: &IsoFamily| f.fit_a.map(|x| x.a)),
            ("A_n", true, |f: &IsoFamily| f.fit_n.map(|x| x.a)),
        ],
        "Distributions of the affine and non-affine coefficients A_a and A_n from fitting G_a = A_a P^e − B_a P and \
         G_n = A_n P^e − B_n P over the isostatic onset family (A = A_a − A_n)",
    )
}

/// A coefficient to histogram: symbol, whether it multiplies `P^e` (else
/// `P`), and how to get it from a family.
type Coefficient<'s> = (&'s str, bool, fn(&IsoFamily) -> Option<f64>);

/// Per `(d, alpha)` one row of two histograms (the two coefficients), bars of
/// the groups side by side within each bin. `which`: symbol, whether it is a
/// coefficient of `P^e` (units of `G / P^e`; else of `P`, dimensionless), value.
fn coefficient_histograms(
    ctx: &FigureInputs<'_>,
    name: &str,
    title: &str,
    which: [Coefficient<'_>; 2],
    what: &str,
) -> Option<Spec> {
    let mut panels = Vec::new();
    let mut counts: Vec<String> = Vec::new();
    for kind in ctx.kinds() {
        let alpha = kind.1 as f64 / 1000.0;
        let e = (alpha - 2.0) / (alpha - 1.0);
        // Per group: the isostatic families of its members.
        let fams: Vec<(&GroupKey, Vec<IsoFamily>)> = ctx
            .groups_of(kind)
            .map(|(k, m)| (k, m.iter().filter_map(|r| iso_family(r)).collect()))
            .collect();
        let mut row = Vec::new();
        for (sym, of_p_e, get) in which {
            let values: Vec<(&GroupKey, Vec<f64>)> = fams
                .iter()
                .map(|(k, fs)| (*k, finite(fs.iter().filter_map(get))))
                .filter(|(_, v)| !v.is_empty())
                .collect();
            let n: usize = values.iter().map(|(_, v)| v.len()).sum();
            if n == 0 {
                continue;
            }
            counts.push(format!("{sym} ({}): {n} values", kind_label(kind)));
            let hists = dodged_histograms(ctx, &values);
            let units = if !of_p_e {
                format!("{sym} (dimensionless)")
            } else if e == 0.0 {
                format!("{sym} [{}]", unit(kind.0))
            } else {
                format!("{sym} [({})^({})]", unit(kind.0), frac(1.0 - e))
            };
            row.push(Panel {
                title: format!("{sym}, {}", kind_label(kind)),
                x: Axis::lin(units),
                y: Axis::count("trajectories".into()),
                hists,
                ..Panel::default()
            });
        }
        panels.extend(row);
    }
    if panels.is_empty() {
        return None;
    }
    let caption = format!(
        "{what}, one histogram per (d, α), bars of the (N, α) groups side by side in each bin. \
         Families of ≥ {MIN_FIT_STATES} states. {}.",
        counts.join("; ")
    );
    let cols = if panels.len() >= 2 { 2 } else { 1 };
    Some(Spec::new(name, title, caption, panels).cols(cols))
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

/// 3. The collapse `(G/G_0)(P/P_0)^(-(alpha-3/2)/(alpha-1))` vs `P/P_0` of
///    every family with `A, B > 0`, with the master curve.
fn fig_collapse(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let mut n_fam = 0usize;
    for kind in ctx.kinds() {
        let alpha = kind.1 as f64 / 1000.0;
        let e = (alpha - 2.0) / (alpha - 1.0);
        let c = (alpha - 1.5) / (alpha - 1.0);
        let mut series = Vec::new();
        let mut xs = Vec::new();
        for (key, members) in ctx.groups_of(kind) {
            let color = ctx.color(key);
            let mut labelled = false;
            for r in members {
                let t = &r.analysis.trajectory;
                for f in &r.analysis.families {
                    let d = FamilyData::of(t, f);
                    if d.p.len() < MIN_FIT_STATES {
                        continue;
                    }
                    let Some(sc) =
                        fit_family(&d.p, &d.g, alpha).and_then(|fit| scales(fit.a, fit.b, alpha))
                    else {
                        continue;
                    };
                    let pts: Vec<Pt> =
                        d.p.iter()
                            .zip(&d.g)
                            .map(|(&p, &g)| collapsed(g, p, &sc, alpha))
                            .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0)
                            .collect();
                    if pts.is_empty() {
                        continue;
                    }
                    n_fam += 1;
                    xs.extend(pts.iter().map(|p| p.0));
                    let mut s = Series::new(
                        color,
                        Style::LinePoints {
                            width: 1,
                            marker: Marker::Circle,
                            size: 3,
                        },
                        pts,
                    );
                    if !labelled {
                        s.label = Some(ctx.label(key));
                        labelled = true;
                    }
                    series.push(s);
                }
            }
        }
        if series.is_empty() {
            continue;
        }
        let (lo, hi) = minmax(&xs);
        let master: Vec<Pt> = logspace(lo, hi, 200)
            .into_iter()
            .map(|x| (x, (x.powf(e) - x) * x.powf(-c)))
            .collect();
        let mut m = Series::new(RGBColor(0, 0, 0), Style::Dashed { width: 3 }, master);
        let h = 0.5 / (alpha - 1.0);
        m.label = Some(format!("master curve x^(−{0}) − x^({0})", frac(h)));
        series.push(m);
        panels.push(Panel {
            title: format!("collapse, {}", kind_label(kind)),
            x: Axis::log("x = P/P₀".into()),
            y: Axis::lin(format!("(G/G₀) x^(−{})", frac(c))),
            series,
            zero_line: true,
            ..Panel::default()
        });
    }
    if panels.is_empty() {
        return None;
    }
    let caption = format!(
        "Collapse of {n_fam} families (all families of ≥ {MIN_FIT_STATES} states whose fit has A > 0 and B > 0): \
         (G/G₀)(P/P₀)^(−c) vs P/P₀, c = (α−3/2)/(α−1), with P₀ = (A/B)^(α−1), G₀ = A^(α−1) B^(2−α) from each \
         family's own fit; dashed: the master curve (x^e − x) x^(−c) = x^(−h) − x^h, e = (α−2)/(α−1), \
         h = 1/(2(α−1)), which a family follows exactly if its G is exactly A P^e − B P. Log x, linear y."
    );
    Some(Spec::new(
        "collapse",
        "Collapse of the families",
        caption,
        panels,
    ))
}

/// 4. `DeltaG` across point and jump changes vs `P*`.
fn fig_delta_g_changes(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let (mut n_point, mut n_jump, mut n_dropped) = (0usize, 0usize, 0usize);
    for kind in ctx.kinds() {
        let mut series = Vec::new();
        for (key, members) in ctx.groups_of(kind) {
            let color = ctx.color(key);
            for (which, marker, filled) in [
                (ChangeKind::Point, Marker::Circle, true),
                (ChangeKind::Jump, Marker::Triangle, false),
            ] {
                let mut pts = Vec::new();
                for r in members {
                    for c in r.analysis.changes.iter().filter(|c| c.kind == which) {
                        if c.pressure_lower.is_finite()
                            && c.pressure_lower > 0.0
                            && c.delta_g.is_finite()
                        {
                            pts.push((c.pressure_lower, c.delta_g));
                        } else {
                            n_dropped += 1;
                        }
                    }
                }
                if pts.is_empty() {
                    continue;
                }
                match which {
                    ChangeKind::Point => n_point += pts.len(),
                    ChangeKind::Jump => n_jump += pts.len(),
                }
                let name = if which == ChangeKind::Point {
                    "point"
                } else {
                    "jump"
                };
                let mut s = Series::new(
                    color,
                    Style::Points {
                        marker,
                        size: if filled { 6 } else { 8 },
                        filled,
                    },
                    pts,
                );
                s.label = Some(format!("{name}, {}", ctx.label(key)));
                series.push(s);
            }
        }
        if series.is_empty() {
            continue;
        }
        panels.push(Panel {
            title: format!("ΔG across contact changes, {}", kind_label(kind)),
            x: Axis::log(format!("P* [{}]", unit(kind.0))),
            y: Axis::lin(format!("ΔG = G(P*₊) − G(P*₋) [{}]", unit(kind.0))),
            series,
            zero_line: true,
            ..Panel::default()
        });
    }
    if panels.is_empty() {
        return None;
    }
    let dropped = if n_dropped > 0 {
        format!(" {n_dropped} changes without a finite P* or ΔG are left out.")
    } else {
        String::new()
    };
    let caption = format!(
        "Jump ΔG = G(P*₊) − G(P*₋) of the shear modulus across each bracketed contact change, from the bracket's two \
         end states, vs the change pressure P* (the lower bracket end; the bracket is ~1e-4 wide in P): \
         {n_point} point changes (filled circles), {n_jump} jump changes (open triangles).{dropped} Log x."
    );
    Some(Spec::new(
        "delta_g_changes",
        "ΔG across point and jump changes",
        caption,
        panels,
    ))
}

/// Colours of the change markers of the decomposition.
const POINT_LINE: RGBColor = RGBColor(60, 170, 60);
const JUMP_LINE: RGBColor = RGBColor(200, 50, 50);

/// 5. `G`, `G_f`, `G_r` vs `P` for the trajectory with the most changes.
fn fig_decomposition(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let r = ctx
        .runs
        .iter()
        .filter(|r| !r.analysis.changes.is_empty() && r.analysis.decomposed.len() >= 2)
        .max_by_key(|r| r.analysis.changes.len())?;
    let a = &r.analysis;
    let dim = a.trajectory.header.dim;
    let pick = |f: fn(&jamrec::analysis::Decomposed) -> f64| -> Vec<Pt> {
        a.decomposed
            .iter()
            .map(|d| (d.pressure, f(d)))
            .filter(|(p, v)| p.is_finite() && *p > 0.0 && v.is_finite())
            .collect()
    };
    let line = |c: RGBColor, m: Marker, pts: Vec<Pt>, l: &str| {
        let mut s = Series::new(
            c,
            Style::LinePoints {
                width: 2,
                marker: m,
                size: 5,
            },
            pts,
        );
        s.label = Some(l.into());
        s
    };
    let mut series = vec![
        line(
            palette(0),
            Marker::Square,
            pick(|d| d.g_f),
            "G_f (along families)",
        ),
        line(
            palette(1),
            Marker::Triangle,
            pick(|d| d.g_r),
            "G_r (sum of ΔG below P)",
        ),
        line(RGBColor(0, 0, 0), Marker::Circle, pick(|d| d.g), "G"),
    ];
    let mut shapes = Vec::new();
    let (mut np, mut nj) = (0, 0);
    for c in &a.changes {
        if c.pressure_lower.is_finite() && c.pressure_lower > 0.0 {
            let jump = c.kind == ChangeKind::Jump;
            if jump {
                nj += 1
            } else {
                np += 1
            }
            shapes.push(Shape::VLine {
                x: c.pressure_lower,
                color: if jump { JUMP_LINE } else { POINT_LINE },
                dashed: jump,
            });
        }
    }
    // Legend entries of the vertical lines.
    for (n, color, style, name) in [
        (np, POINT_LINE, Style::Line { width: 2 }, "point change P*"),
        (nj, JUMP_LINE, Style::Dashed { width: 2 }, "jump change P*"),
    ] {
        if n > 0 {
            let mut s = Series::new(color, style, Vec::new());
            s.label = Some(name.into());
            series.push(s);
        }
    }
    let title = format!("G = G_f + G_r, {}", a.trajectory.header.run_id);
    let caption = format!(
        "Decomposition G = G_f + G_r along the trajectory with the most contact changes ({}, {} changes: {np} point, \
         {nj} jump). G_r(P) is the sum of the jumps ΔG of the changes below P (as loaded: jump changes always, point \
         changes unless excluded), G_f = G − G_r the continuous variation along families. Vertical lines: change \
         pressures P* (green solid: point, red dashed: jump). Log x, linear y.",
        r.path.display(),
        a.changes.len()
    );
    let panel = Panel {
        title,
        x: Axis::log(format!("P [{}]", unit(dim))),
        y: Axis::lin(format!("modulus [{}]", unit(dim))),
        series,
        shapes,
        zero_line: true,
        ..Panel::default()
    };
    Some(Spec::new(
        "decomposition",
        "Decomposition of G for one trajectory",
        caption,
        vec![panel],
    ))
}

/// The ensemble of one group on its common grid of target pressures.
fn group_grid(members: &[&Loaded]) -> Vec<jamrec::analysis::GridPoint> {
    let decomposed: Vec<_> = members
        .iter()
        .map(|r| r.analysis.decomposed.clone())
        .collect();
    grid(&decomposed)
}

/// An ensemble quantity to plot: name, colour, marker, `(mean, se)`.
type Quantity = (
    &'static str,
    RGBColor,
    Marker,
    fn(&jamrec::analysis::GridPoint) -> (f64, f64),
);

/// 6. `<G>`, `|<G_f>|`, `<G_r>` vs `P` with standard errors, per group.
fn fig_ensemble_g(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let mut notes = Vec::new();
    for (key, members) in &ctx.groups {
        if members.len() < 2 {
            continue;
        }
        let pts = group_grid(members);
        let mut series = Vec::new();
        let mut dropped = [0usize; 3];
        // <G> last, on top: where G_r = 0 it coincides with |<G_f>|.
        let quantities: [Quantity; 3] = [
            ("|⟨G_f⟩|", palette(0), Marker::Square, |g| {
                (g.g_f.mean.abs(), g.g_f.se)
            }),
            ("⟨G_r⟩", palette(1), Marker::Triangle, |g| {
                (g.g_r.mean, g.g_r.se)
            }),
            ("⟨G⟩", RGBColor(0, 0, 0), Marker::Circle, |g| {
                (g.g.mean, g.g.se)
            }),
        ];
        for (qi, (name, color, marker, get)) in quantities.into_iter().enumerate() {
            let mut xy = Vec::new();
            let mut err = Vec::new();
            for g in &pts {
                let (m, se) = get(g);
                if !(g.target > 0.0 && m.is_finite()) {
                    continue;
                }
                if m <= 0.0 {
                    dropped[qi] += 1;
                    continue;
                }
                xy.push((g.target, m));
                err.push(if se.is_finite() {
                    (m - se, m + se)
                } else {
                    (m, m)
                });
            }
            if xy.is_empty() {
                continue;
            }
            let size = if qi == 2 { 5 } else { 7 };
            let mut s = Series::new(
                color,
                Style::LinePoints {
                    width: 2,
                    marker,
                    size,
                },
                xy,
            );
            s.err = Some(err);
            s.label = Some(name.into());
            series.push(s);
        }
        if series.is_empty() {
            continue;
        }
        if dropped.iter().any(|&d| d > 0) {
            notes.push(format!(
                "{}: dropped (≤ 0) {} ⟨G⟩, {} |⟨G_f⟩|, {} ⟨G_r⟩ points",
                group_label_full(key),
                dropped[2],
                dropped[0],
                dropped[1]
            ));
        }
        panels.push(Panel {
            title: format!("{} ({} trajectories)", group_label_full(key), members.len()),
            x: Axis::log(format!("P_target [{}]", unit(key.dim))),
            y: Axis::log(format!("modulus [{}]", unit(key.dim))),
            series,
            ..Panel::default()
        });
    }
    if panels.is_empty() {
        return None;
    }
    let notes = if notes.is_empty() {
        "No point was ≤ 0.".to_owned()
    } else {
        format!("{}.", notes.join("; "))
    };
    let caption = format!(
        "Ensemble means over initial conditions on the common grid of target pressures, per (d, N, α) group with at \
         least 2 trajectories: ⟨G⟩, |⟨G_f⟩| and ⟨G_r⟩, error bars ± one standard error of the mean (none where only \
         one trajectory reached the target). Log-log: points with a mean ≤ 0 cannot be drawn and are dropped. {notes}"
    );
    let cols = if panels.len() > 1 { 2 } else { 1 };
    Some(
        Spec::new(
            "ensemble_g",
            "Ensemble ⟨G⟩, |⟨G_f⟩|, ⟨G_r⟩",
            caption,
            panels,
        )
        .cols(cols),
    )
}

/// 7. `<G>` vs `P` for every group with its p-norm fit.
fn fig_ensemble_pnorm(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let mut fits = Vec::new();
    for kind in ctx.kinds() {
        let mut series = Vec::new();
        for (key, members) in ctx.groups_of(kind) {
            if members.len() < 2 {
                continue;
            }
            let color = ctx.color(key);
            let pts = group_grid(members);
            let (xy, err): (Vec<Pt>, Vec<(f64, f64)>) = pts
                .iter()
                .filter(|g| g.target > 0.0 && g.g.mean.is_finite() && g.g.mean > 0.0)
                .map(|g| {
                    let e = if g.g.se.is_finite() {
                        (g.g.mean - g.g.se, g.g.mean + g.g.se)
                    } else {
                        (g.g.mean, g.g.mean)
                    };
                    ((g.target, g.g.mean), e)
                })
                .unzip();
            if xy.is_empty() {
                continue;
            }
            // The fit uses the targets every trajectory of the group reached, as `jamreplay ensemble` does.
            let (pp, gg): (Vec<f64>, Vec<f64>) = pts
                .iter()
                .filter(|g| g.g.mean > 0.0 && g.g.n == members.len())
                .map(|g| (g.target, g.g.mean))
                .unzip();
            let mut s = Series::new(
                color,
                Style::Points {
                    marker: Marker::Circle,
                    size: 6,
                    filled: true,
                },
                xy.clone(),
            );
            s.err = Some(err);
            s.label = Some(format!("{} ({} traj.)", ctx.label(key), members.len()));
            series.push(s);
            if let Some(f) = fit_pnorm(&pp, &gg) {
                let (lo, hi) = minmax(&xy.iter().map(|p| p.0).collect::<Vec<_>>());
                let curve: Vec<Pt> = logspace(lo, hi, 120)
                    .into_iter()
                    .map(|p| (p, f.eval(p)))
                    .collect();
                let mut c = Series::new(color, Style::Line { width: 2 }, curve);
                c.label = Some(format!(
                    "p-norm fit: P_c = {}, a = {:.2}, b = {:.2}, p = {:.2}",
                    short_sci(f.p_c),
                    f.a,
                    f.b,
                    f.p
                ));
                series.push(c);
                fits.push(format!(
                    "{}: G_c = {}, P_c = {}, a = {:.3}, b = {:.3}, p = {:.3}, {} points{}",
                    group_label_full(key),
                    sci(f.g_c),
                    sci(f.p_c),
                    f.a,
                    f.b,
                    f.p,
                    f.n_points,
                    if f.converged { "" } else { ", NOT converged" }
                ));
            }
        }
        if series.is_empty() {
            continue;
        }
        panels.push(Panel {
            title: format!("⟨G⟩ and p-norm fits, {}", kind_label(kind)),
            x: Axis::log(format!("P_target [{}]", unit(kind.0))),
            y: Axis::log(format!("⟨G⟩ [{}]", unit(kind.0))),
            series,
            ..Panel::default()
        });
    }
    if panels.is_empty() {
        return None;
    }
    let fits = if fits.is_empty() {
        "No group had enough points for the fit.".to_owned()
    } else {
        format!("Fits: {}.", fits.join("; "))
    };
    let caption = format!(
        "Ensemble mean ⟨G⟩ vs target pressure for every (N, α) group with ≥ 2 trajectories (points, ± standard error; \
         means ≤ 0 dropped from the log axis), with the p-norm fit (⟨G⟩/G_c)(P/P_c)^(−(a+b)/2) = \
         [(P/P_c)^(p(a−b)/2) + (P/P_c)^(−p(a−b)/2)]^(1/p) over the targets all trajectories of the group reached \
         (lines). {fits}"
    );
    Some(Spec::new(
        "ensemble_pnorm",
        "⟨G⟩(P) with p-norm fits",
        caption,
        panels,
    ))
}

/// 8. Histogram of `log10 P_-` and the fraction `F(P)` of packings with `G < 0`.
fn fig_p_minus_and_f(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let dims: BTreeSet<u32> = ctx.groups.keys().map(|k| k.dim).collect();
    let u = if dims.len() == 1 {
        dims.first().map_or("ε/σ_s^d", |d| unit(*d))
    } else {
        "ε/σ_s^d"
    };
    let values: Vec<(&GroupKey, Vec<f64>)> = ctx
        .groups
        .iter()
        .map(|(k, m)| {
            (
                k,
                finite(
                    m.iter()
                        .filter_map(|r| r.analysis.p_minus)
                        .filter(|p| *p > 0.0)
                        .map(f64::log10),
                ),
            )
        })
        .filter(|(_, v)| !v.is_empty())
        .collect();
    let n_pm: usize = values.iter().map(|(_, v)| v.len()).sum();
    if n_pm >= 2 {
        let hists = dodged_histograms(ctx, &values);
        panels.push(Panel {
            title: "distribution of P₋".into(),
            x: Axis::lin(format!("log₁₀(P₋ [{u}])")),
            y: Axis::count("trajectories".into()),
            hists,
            ..Panel::default()
        });
    }
    let mut series = Vec::new();
    for (key, members) in ctx.groups.iter().filter(|(_, m)| m.len() >= 2) {
        let pts: Vec<Pt> = group_grid(members)
            .iter()
            .filter(|g| g.target > 0.0 && g.g.n > 0 && g.frac_negative.is_finite())
            .map(|g| (g.target, g.frac_negative))
            .collect();
        if pts.is_empty() {
            continue;
        }
        let mut s = Series::new(
            ctx.color(key),
            Style::LinePoints {
                width: 2,
                marker: Marker::Circle,
                size: 5,
            },
            pts,
        );
        s.label = Some(format!("{} ({} traj.)", ctx.label(key), members.len()));
        series.push(s);
    }
    let series_empty = series.is_empty();
    if !series_empty {
        panels.push(Panel {
            title: "fraction F(P) of packings with G < 0".into(),
            x: Axis::log(format!("P_target [{u}]")),
            y: Axis {
                fixed: Some((-0.02, 1.02)),
                ..Axis::lin("F(P)".into())
            },
            series,
            ..Panel::default()
        });
    }
    if panels.is_empty() {
        return None;
    }
    let n_runs = ctx.runs.len();
    let has_f = !series_empty;
    let (left, right) = if n_pm >= 2 && has_f {
        ("Left: ", " Right: ")
    } else {
        ("", " ")
    };
    let hist_text = format!(
        "{left}histogram of log₁₀ P₋, the pressure where the isostatic onset family's G first turns negative \
         (interpolated in (log P, G)); {n_pm} of {n_runs} trajectories have one (the others never reach G < 0 on \
         their isostatic family, or start non-isostatic){}.",
        if n_pm < 2 {
            "; with fewer than 2 values no histogram is drawn"
        } else {
            ""
        }
    );
    let f_text = if has_f {
        format!(
            "{right}F(P): the fraction of the trajectories at each target pressure with G < 0, per (N, α) group with ≥ 2 trajectories. Log x."
        )
    } else {
        " No group has 2 trajectories, so F(P) is not drawn.".to_owned()
    };
    let caption = format!("{hist_text}{f_text}");
    let cols = panels.len();
    Some(
        Spec::new(
            "p_minus_and_f",
            "P₋ and the fraction with G < 0",
            caption,
            panels,
        )
        .cols(cols),
    )
}

/// The change of one run that figure 9 would show, kept when the run is
/// read (its other changes' end states are dropped then).
pub struct SnapshotChange {
    /// Lower is better: a jump after any point change, then by how far N
    /// is from 32.
    pub rank: (u8, u64),
    /// Its index among the run's changes.
    pub index: usize,
    /// The change as recorded, with its two end states.
    pub change: msg::ContactChange,
}

/// The run's change for figure 9: the first of the best rank among its
/// changes whose two ends are complete (2D runs only; `None` otherwise).
pub fn snapshot_change(a: &RunAnalysis) -> Option<SnapshotChange> {
    let t = &a.trajectory;
    if t.header.dim != 2 {
        return None;
    }
    let n_score = (f64::from(t.header.n.max(1)) / 32.0).ln().abs();
    let mut best: Option<((u8, u64), usize)> = None;
    for (k, (raw, cls)) in t.changes.iter().zip(&a.changes).enumerate() {
        let (Some(lo), Some(up)) = (&raw.lower, &raw.upper) else {
            continue;
        };
        if snapshot_of(lo, &t.header.diameters).is_none()
            || snapshot_of(up, &t.header.diameters).is_none()
        {
            continue;
        }
        let rank = (
            u8::from(cls.kind != ChangeKind::Point),
            (n_score * 1000.0) as u64,
        );
        if best.is_none_or(|b| rank < b.0) {
            best = Some((rank, k));
        }
    }
    let (rank, index) = best?;
    Some(SnapshotChange {
        rank,
        index,
        change: t.changes[index].clone(),
    })
}

/// 9. One point change (or a jump if there is none): the two bracket states.
fn fig_snapshot_change(ctx: &FigureInputs<'_>) -> Option<Spec> {
    // Candidates: 2D runs with a change whose two ends are complete; prefer a
    // point change, N near 32, then the first.
    let mut best: Option<(&Loaded, &SnapshotChange)> = None;
    for r in ctx.runs {
        if let Some(c) = &r.snapshot {
            if best.is_none_or(|b| c.rank < b.1.rank) {
                best = Some((r, c));
            }
        }
    }
    let (r, snap) = best?;
    let t = &r.analysis.trajectory;
    let raw = &snap.change;
    let cls = r.analysis.changes.get(snap.index)?;
    let lo = snapshot_of(raw.lower.as_ref()?, &t.header.diameters)?;
    let up = snapshot_of(raw.upper.as_ref()?, &t.header.diameters)?;
    // Non-affine displacement upper - (L_u/L_l) lower, minimum image in the upper box.
    let scale = up.box_len / lo.box_len;
    let disp: Vec<Pt> = lo
        .raw
        .iter()
        .zip(&up.raw)
        .map(|(a, b)| up.min_image((b.0 - a.0 * scale, b.1 - a.1 * scale)))
        .collect();
    let max_d = disp.iter().map(|d| d.0.hypot(d.1)).fold(0.0, f64::max);
    let small = lo
        .diameters
        .iter()
        .copied()
        .filter(|d| d.is_finite() && *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    let small = if small.is_finite() { small } else { 1.0 };
    let magnify = if max_d > 0.0 && max_d.is_finite() {
        0.5 * small / max_d
    } else {
        0.0
    };
    let pair = |i: &[u32], j: &[u32]| -> Vec<(u32, u32)> {
        i.iter().copied().zip(j.iter().copied()).collect()
    };
    let added = pair(&raw.added_i, &raw.added_j);
    let removed = pair(&raw.removed_i, &raw.removed_j);
    let p_lo = raw.lower.as_ref().map_or(f64::NAN, |s| s.pressure);
    let p_up = raw.upper.as_ref().map_or(f64::NAN, |s| s.pressure);
    let panels = vec![
        snapshot_panel(
            &lo,
            &disp,
            magnify,
            &removed,
            RGBColor(220, 30, 30),
            format!("lower end, P = {p_lo:.5e}"),
        ),
        snapshot_panel(
            &up,
            &disp,
            magnify,
            &added,
            RGBColor(20, 170, 40),
            format!("upper end, P = {p_up:.5e}"),
        ),
    ];
    let kind = if cls.kind == ChangeKind::Point {
        "point"
    } else {
        "jump"
    };
    let title = format!(
        "{kind} change #{} of {} at P* ≈ {}",
        cls.change_index,
        t.header.run_id,
        short_sci(p_lo)
    );
    let caption = format!(
        "The two end states of the bracket of {kind} change #{} of {} (between ladder states {} and {}; relative width \
         {} in P): {} contacts added (green, right), {} removed (red, left), {} particles became rattlers, {} stopped \
         being rattlers; ΔG = {}. Disks of diameter σ (blue: small, orange: large, grey: rattlers) wrapped into the \
         Lees-Edwards box (outline), backbone contacts as segments to the nearest image, arrows: the non-affine \
         displacement upper − (L_u/L_l)·lower (the affine compression removed; largest {} σ_s), magnified ×{} so \
         the longest is half a small diameter.{}",
        cls.change_index,
        r.path.display(),
        cls.from_state,
        cls.to_state,
        sci(cls.relative_width),
        added.len(),
        removed.len(),
        cls.rattlers_entered,
        cls.rattlers_left,
        sci(cls.delta_g),
        sci(max_d),
        sci(magnify),
        if cls.kind == ChangeKind::Point {
            ""
        } else {
            " (no point change was available, so a jump change is shown)"
        }
    );
    let subtitle = "blue: small disks · orange: large · grey: rattlers · black: contacts · green/red: contacts added/removed · purple: non-affine displacement (magnified)";
    Some(
        Spec::new("snapshot_change", &title, caption, panels)
            .cols(2)
            .size(1700, 960)
            .subtitle(subtitle),
    )
}

/// A 2D packing state ready to draw.
struct Snapshot {
    box_len: f64,
    /// Lees-Edwards strain reduced to [-1/2, 1/2).
    strain: f64,
    /// Positions as recorded (unwrapped).
    raw: Vec<Pt>,
    /// Positions wrapped into the primary cell.
    pos: Vec<Pt>,
    diameters: Vec<f64>,
    contacts: Vec<(u32, u32)>,
    rattler: Vec<bool>,
}

impl Snapshot {
    /// Minimum image of a separation (PHYSICS.md 1, as `SimBox::min_image`).
    fn min_image(&self, (mut dx, mut dy): Pt) -> Pt {
        let l = self.box_len;
        let n = (dy / l).round();
        dy -= n * l;
        dx -= n * self.strain * l;
        dx -= l * (dx / l).round();
        (dx, dy)
    }

    /// Into the primary cell, shifting x when crossing y (as `SimBox::wrap`).
    fn wrap(&self, (mut x, mut y): Pt) -> Pt {
        let l = self.box_len;
        let n = (y / l).floor();
        y -= n * l;
        x -= n * self.strain * l;
        x -= l * (x / l).floor();
        (x, y)
    }
}

/// The snapshot of a recorded 2D state (`None` unless complete and finite).
fn snapshot_of(s: &msg::PackingState, header_diameters: &[f64]) -> Option<Snapshot> {
    if s.dim != 2 || !(s.box_len.is_finite() && s.box_len > 0.0) {
        return None;
    }
    let n = s.positions.len() / 2;
    if n == 0 || s.positions.len() != 2 * n || s.positions.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let diameters = if s.diameters.len() == n {
        s.diameters.clone()
    } else {
        header_diameters.to_vec()
    };
    if diameters.len() != n {
        return None;
    }
    let strain = if s.strain.is_finite() {
        s.strain - s.strain.round()
    } else {
        0.0
    };
    let raw: Vec<Pt> = s.positions.chunks_exact(2).map(|c| (c[0], c[1])).collect();
    let mut snap = Snapshot {
        box_len: s.box_len,
        strain,
        raw,
        pos: Vec::new(),
        diameters,
        contacts: s
            .contact_i
            .iter()
            .copied()
            .zip(s.contact_j.iter().copied())
            .filter(|&(i, j)| (i as usize) < n && (j as usize) < n)
            .collect(),
        rattler: vec![false; n],
    };
    snap.pos = snap.raw.iter().map(|&p| snap.wrap(p)).collect();
    for &i in &s.rattlers {
        if let Some(r) = snap.rattler.get_mut(i as usize) {
            *r = true;
        }
    }
    Some(snap)
}

/// One side of the snapshot figure.
fn snapshot_panel(
    s: &Snapshot,
    disp: &[Pt],
    magnify: f64,
    changed: &[(u32, u32)],
    changed_color: RGBColor,
    title: String,
) -> Panel {
    let l = s.box_len;
    let mut shapes = Vec::new();
    let small = s.diameters.iter().copied().fold(f64::INFINITY, f64::min);
    // Disks and their periodic images that reach into the box.
    for (i, (&c, &d)) in s.pos.iter().zip(&s.diameters).enumerate() {
        let fill = if s.rattler.get(i).copied().unwrap_or(false) {
            RGBColor(195, 195, 195)
        } else if d <= small * 1.0001 {
            RGBColor(140, 185, 230)
        } else {
            RGBColor(250, 190, 125)
        };
        let r = 0.5 * d;
        // The shear shift moves the images above and below by up to half a box in x.
        for iy in -1i32..=1 {
            for ix in -2i32..=2 {
                let cx = c.0 + f64::from(ix) * l + f64::from(iy) * s.strain * l;
                let cy = c.1 + f64::from(iy) * l;
                if cx + r > 0.0 && cx - r < l && cy + r > 0.0 && cy - r < l {
                    shapes.push(Shape::Disk {
                        c: (cx, cy),
                        r,
                        fill,
                    });
                }
            }
        }
    }
    // Contacts to the nearest image, drawn from both ends so that a contact
    // across the boundary shows on both sides.
    let segment = |i: u32, j: u32, color: RGBColor, width: u32, shapes: &mut Vec<Shape>| {
        let (Some(&a), Some(&b)) = (s.pos.get(i as usize), s.pos.get(j as usize)) else {
            return;
        };
        let d = s.min_image((b.0 - a.0, b.1 - a.1));
        shapes.push(Shape::Segment {
            a,
            b: (a.0 + d.0, a.1 + d.1),
            color,
            width,
        });
        shapes.push(Shape::Segment {
            a: b,
            b: (b.0 - d.0, b.1 - d.1),
            color,
            width,
        });
    };
    for &(i, j) in &s.contacts {
        segment(i, j, RGBColor(40, 40, 40), 2, &mut shapes);
    }
    for &(i, j) in changed {
        segment(i, j, changed_color, 6, &mut shapes);
    }
    if magnify > 0.0 {
        for (&p, &d) in s.pos.iter().zip(disp) {
            let to = (p.0 + d.0 * magnify, p.1 + d.1 * magnify);
            if d.0.hypot(d.1) * magnify > 0.02 {
                shapes.push(Shape::Arrow {
                    from: p,
                    to,
                    color: RGBColor(110, 30, 170),
                    width: 3,
                });
            }
        }
    }
    shapes.push(Shape::Outline {
        lo: (0.0, 0.0),
        hi: (l, l),
    });
    Panel {
        title,
        x: Axis {
            fixed: Some((0.0, l)),
            ..Axis::lin("x [σ_s]".into())
        },
        y: Axis {
            fixed: Some((0.0, l)),
            ..Axis::lin("y [σ_s]".into())
        },
        shapes,
        equal_aspect: true,
        ..Panel::default()
    }
}

/// Smallest and largest finite value (`(NaN, NaN)` if none).
fn minmax(v: &[f64]) -> (f64, f64) {
    v.iter()
        .filter(|x| x.is_finite())
        .fold((f64::NAN, f64::NAN), |(lo, hi), &x| (lo.min(x), hi.max(x)))
}

/// A short decimal: `0.333`, `0.5`, `1`.
fn short(x: f64) -> String {
    let s = format!("{x:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_owned()
    }
}

/// A simple fraction when `x` is one (`1/3`, `2/3`, `1/2`), else [`short`].
fn frac(x: f64) -> String {
    for den in 1..=12u32 {
        let num = x * f64::from(den);
        if (num - num.round()).abs() < 1e-9 {
            let num = num.round() as i64;
            return if den == 1 {
                num.to_string()
            } else {
                format!("{num}/{den}")
            };
        }
    }
    short(x)
}

/// A short scientific number for labels: `1.2e-4`.
fn short_sci(x: f64) -> String {
    if !x.is_finite() {
        return "-".into();
    }
    let s = format!("{x:.2e}");
    match s.split_once('e') {
        Some((m, e)) => format!("{}e{e}", short(m.parse::<f64>().unwrap_or(f64::NAN))),
        None => s,
    }
}

// ===========================================================================
// The plot description.
// ===========================================================================

/// A point in data coordinates.
type Pt = (f64, f64);

/// Linear or logarithmic (base 10) axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scale {
    Lin,
    Log,
}

/// One axis: label, scale and optionally a fixed range (in data units).
#[derive(Clone, Debug)]
struct Axis {
    label: String,
    scale: Scale,
    fixed: Option<(f64, f64)>,
    /// Integer ticks only (counts).
    integer: bool,
}

impl Axis {
    fn lin(label: String) -> Self {
        Self {
            label,
            scale: Scale::Lin,
            fixed: None,
            integer: false,
        }
    }
    fn log(label: String) -> Self {
        Self {
            label,
            scale: Scale::Log,
            fixed: None,
            integer: false,
        }
    }
    /// A linear axis of counts.
    fn count(label: String) -> Self {
        Self {
            integer: true,
            ..Self::lin(label)
        }
    }
    /// Data to drawing coordinate (`log10` on log axes); `None` where it
    /// cannot be placed.
    fn fwd(&self, v: f64) -> Option<f64> {
        match self.scale {
            Scale::Lin => v.is_finite().then_some(v),
            Scale::Log => (v.is_finite() && v > 0.0).then(|| v.log10()),
        }
    }
}

impl Default for Axis {
    fn default() -> Self {
        Self::lin(String::new())
    }
}

/// Point markers.
#[derive(Clone, Copy, Debug)]
enum Marker {
    Circle,
    Triangle,
    Square,
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug)]
enum Style {
    Line {
        width: u32,
    },
    Dashed {
        width: u32,
    },
    Points {
        marker: Marker,
        size: u32,
        filled: bool,
    },
    LinePoints {
        width: u32,
        marker: Marker,
        size: u32,
    },
}

/// A data series; `err` (optional) holds `(low, high)` of vertical error bars.
#[derive(Clone, Debug)]
struct Series {
    label: Option<String>,
    color: RGBColor,
    style: Style,
    pts: Vec<Pt>,
    err: Option<Vec<(f64, f64)>>,
}

impl Series {
    fn new(color: RGBColor, style: Style, pts: Vec<Pt>) -> Self {
        Self {
            label: None,
            color,
            style,
            pts,
            err: None,
        }
    }
}

/// Histogram bars `(x_low, x_high, count)` of one group.
#[derive(Clone, Debug)]
struct Hist {
    label: Option<String>,
    color: RGBColor,
    bars: Vec<(f64, f64, f64)>,
}

/// Geometric shapes in data coordinates (linear axes), clipped to the panel.
#[derive(Clone, Debug)]
enum Shape {
    Disk {
        c: Pt,
        r: f64,
        fill: RGBColor,
    },
    Segment {
        a: Pt,
        b: Pt,
        color: RGBColor,
        width: u32,
    },
    Arrow {
        from: Pt,
        to: Pt,
        color: RGBColor,
        width: u32,
    },
    Outline {
        lo: Pt,
        hi: Pt,
    },
    /// A vertical line over the whole y range.
    VLine {
        x: f64,
        color: RGBColor,
        dashed: bool,
    },
}

/// One panel of a figure.
#[derive(Clone, Debug, Default)]
struct Panel {
    title: String,
    x: Axis,
    y: Axis,
    series: Vec<Series>,
    hists: Vec<Hist>,
    shapes: Vec<Shape>,
    /// Draw `y = 0` (and include it in the range) on a linear y axis.
    zero_line: bool,
    /// One data unit is as long in x as in y.
    equal_aspect: bool,
}

/// A figure: title, optional subtitle, panels in a grid.
#[derive(Clone, Debug)]
struct Spec {
    name: String,
    title: String,
    subtitle: Option<String>,
    caption: String,
    panels: Vec<Panel>,
    cols: usize,
    size: Option<(u32, u32)>,
}

impl Spec {
    fn new(name: &str, title: &str, caption: String, panels: Vec<Panel>) -> Self {
        let cols = if panels.len() >= 2 { 2 } else { 1 };
        Self {
            name: name.into(),
            title: title.into(),
            subtitle: None,
            caption,
            panels,
            cols,
            size: None,
        }
    }
    fn cols(mut self, cols: usize) -> Self {
        self.cols = cols.max(1);
        self
    }
    fn size(mut self, w: u32, h: u32) -> Self {
        self.size = Some((w, h));
        self
    }
    fn subtitle(mut self, s: &str) -> Self {
        self.subtitle = Some(s.into());
        self
    }
    /// Grid rows.
    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.cols).max(1)
    }
    /// Canvas size in pixels: 1200 x 800 for one panel, about 850 x 700 per
    /// panel otherwise.
    fn pixels(&self) -> (u32, u32) {
        if let Some(s) = self.size {
            return s;
        }
        let (rows, cols) = (
            self.rows() as u32,
            self.cols.min(self.panels.len().max(1)) as u32,
        );
        if rows == 1 && cols == 1 {
            (1200, 800)
        } else {
            (850 * cols, 90 + 680 * rows)
        }
    }
}

// ===========================================================================
// Rendering (generic over the backend).
// ===========================================================================

/// Font sizes in pixels.
const FONT_TITLE: f64 = 32.0;
const FONT_SUBTITLE: f64 = 21.0;
const FONT_PANEL: f64 = 25.0;
const FONT_AXIS: f64 = 24.0;
const FONT_TICK: f64 = 21.0;
const FONT_LEGEND: f64 = 20.0;

fn font(px: f64) -> TextStyle<'static> {
    TextStyle::from(("sans-serif", px).into_font())
}

/// A drawing error as text (the backends' error types differ).
fn draw_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing failed: {e}")
}

/// Writes the PNG and the SVG of one figure.
fn write_spec(spec: &Spec, out_dir: &Path) -> anyhow::Result<Figure> {
    let png = out_dir.join(format!("{}.png", spec.name));
    let svg = out_dir.join(format!("{}.svg", spec.name));
    let size = spec.pixels();
    guarded(&spec.name, || {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        render(&root, spec)?;
        root.present().map_err(draw_err)
    })
    .with_context(|| format!("cannot write {}", png.display()))?;
    guarded(&spec.name, || {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        render(&root, spec)?;
        root.present().map_err(draw_err)
    })
    .with_context(|| format!("cannot write {}", svg.display()))?;
    Ok(Figure {
        name: spec.name.clone(),
        title: spec.title.clone(),
        png,
        svg,
        caption: spec.caption.clone(),
    })
}

/// Runs `f`, turning a panic (inside the plotting library) into an error.
fn guarded(name: &str, f: impl FnOnce() -> anyhow::Result<()>) -> anyhow::Result<()> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(_) => anyhow::bail!("the plotting library panicked while drawing figure {name}"),
    }
}

/// Draws a figure on any backend.
fn render<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, spec: &Spec) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(draw_err)?;
    let mut area = root
        .titled(&spec.title, font(FONT_TITLE))
        .map_err(draw_err)?;
    if let Some(sub) = &spec.subtitle {
        area = area
            .titled(sub, font(FONT_SUBTITLE).color(&RGBColor(60, 60, 60)))
            .map_err(draw_err)?;
    }
    let cells = area.split_evenly((spec.rows(), spec.cols));
    for (panel, cell) in spec.panels.iter().zip(&cells) {
        draw_panel(cell, panel)?;
    }
    Ok(())
}

/// A series in drawing coordinates.
struct Drawn<'a> {
    s: &'a Series,
    pts: Vec<Pt>,
    /// Per point `(low, high)` in drawing coordinates; `NEG_INFINITY` for a
    /// low end that a log axis cannot place (drawn to the axis).
    err: Vec<Option<(f64, f64)>>,
}

/// Ticks of one axis in drawing coordinates.
struct Ticks {
    bold: Vec<f64>,
    light: Vec<f64>,
    /// Linear axes: tick labels are `value / 10^exp` (shown in the axis label).
    exp: i32,
}

#[allow(clippy::too_many_lines)]
fn draw_panel<DB: DrawingBackend>(cell: &DrawingArea<DB, Shift>, p: &Panel) -> anyhow::Result<()> {
    // Transform the data.
    let drawn: Vec<Drawn<'_>> = p
        .series
        .iter()
        .map(|s| {
            let mut pts = Vec::new();
            let mut err = Vec::new();
            for (k, &(x, y)) in s.pts.iter().enumerate() {
                let (Some(tx), Some(ty)) = (p.x.fwd(x), p.y.fwd(y)) else {
                    continue;
                };
                pts.push((tx, ty));
                err.push(s.err.as_ref().and_then(|e| e.get(k)).and_then(|&(lo, hi)| {
                    let hi = p.y.fwd(hi)?;
                    let lo = p.y.fwd(lo).unwrap_or(f64::NEG_INFINITY);
                    Some((lo, hi))
                }));
            }
            Drawn { s, pts, err }
        })
        .collect();
    // Ranges.
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for d in &drawn {
        xs.extend(d.pts.iter().map(|q| q.0));
        ys.extend(d.pts.iter().map(|q| q.1));
    }
    // Error bars count towards the range, but on a log axis not a low end far
    // below every point (a standard error as large as the mean): those bars
    // run to the bottom of the axis instead.
    let lowest = minmax(&ys).0;
    for d in &drawn {
        for &(lo, hi) in d.err.iter().flatten() {
            ys.push(hi);
            if lo.is_finite() && (p.y.scale == Scale::Lin || lo >= lowest - 1.0) {
                ys.push(lo);
            }
        }
    }
    for h in &p.hists {
        for &(lo, hi, c) in &h.bars {
            xs.extend([lo, hi].into_iter().filter_map(|v| p.x.fwd(v)));
            ys.extend([0.0, c]);
        }
    }
    for s in &p.shapes {
        match *s {
            Shape::Disk { c, .. } => {
                xs.extend(p.x.fwd(c.0));
                ys.extend(p.y.fwd(c.1));
            }
            Shape::Segment { a, b, .. }
            | Shape::Arrow { from: a, to: b, .. }
            | Shape::Outline { lo: a, hi: b } => {
                xs.extend([a.0, b.0].into_iter().filter_map(|v| p.x.fwd(v)));
                ys.extend([a.1, b.1].into_iter().filter_map(|v| p.y.fwd(v)));
            }
            Shape::VLine { x, .. } => xs.extend(p.x.fwd(x)),
        }
    }
    if p.zero_line && p.y.scale == Scale::Lin && !ys.is_empty() {
        ys.push(0.0);
    }
    let ys = finite(ys);
    let xs = finite(xs);
    let Some((x0, x1)) = axis_range(&p.x, &xs, false) else {
        return Ok(());
    };
    let Some((y0, mut y1)) = axis_range(&p.y, &ys, !p.hists.is_empty()) else {
        return Ok(());
    };

    // Layout: panel title, then label areas sized to the tick labels.
    let area = cell.titled(&p.title, font(FONT_PANEL)).map_err(draw_err)?;
    let (w, h) = area.dim_in_pixel();
    let y_area_for = |t: &Ticks| -> u32 {
        let tick_w = t
            .bold
            .iter()
            .map(|v| {
                area.estimate_text_size(&tick_label(p.y.scale, *v, t.exp), &font(FONT_TICK))
                    .map_or(60, |s| s.0)
            })
            .max()
            .unwrap_or(60);
        tick_w + 22 + FONT_AXIS as u32 + 12
    };
    let x_area = FONT_TICK as u32 + 22 + FONT_AXIS as u32 + 12;
    let (mut ml, mut mr, mut mt, mut mb) = (8u32, 30u32, 12u32, 8u32);

    // The legend: the corner it hides the fewest points in; if every corner
    // hides some, room is made above the data (free y ranges only).
    let labels: Vec<&str> = p
        .hists
        .iter()
        .filter_map(|x| x.label.as_deref())
        .chain(p.series.iter().filter_map(|x| x.label.as_deref()))
        .collect();
    let mut legend_pos = SeriesLabelPosition::UpperRight;
    if !labels.is_empty() {
        let text_w = labels
            .iter()
            .map(|l| {
                area.estimate_text_size(l, &font(FONT_LEGEND))
                    .map_or(200, |s| s.0)
            })
            .max()
            .unwrap_or(200);
        let y_area = y_area_for(&ticks(&p.y, y0, y1));
        let pw = f64::from(w.saturating_sub(y_area + ml + mr).max(1));
        let ph = f64::from(h.saturating_sub(x_area + mt + mb).max(1));
        let lw = (f64::from(text_w) + f64::from(LEGEND_SYMBOL + 2 * LEGEND_MARGIN) + 10.0) / pw;
        let lh =
            (labels.len() as f64 * FONT_LEGEND * 1.25 + f64::from(2 * LEGEND_MARGIN) + 10.0) / ph;
        let pts = legend_obstacles(&drawn, p);
        let (count, pos) = legend_corner(&pts, (x0, x1, y0, y1), (lw, lh));
        legend_pos = pos;
        if count > 0 && lh < 0.5 && p.y.fixed.is_none() && !p.equal_aspect {
            y1 += (y1 - y0) * lh / (1.0 - lh);
            legend_pos = legend_corner(&pts, (x0, x1, y0, y1), (lw, lh)).1;
        }
    }
    let xt = ticks(&p.x, x0, x1);
    let yt = ticks(&p.y, y0, y1);
    let xfmt = move |v: &f64| tick_label(p.x.scale, *v, xt.exp);
    let yfmt = move |v: &f64| tick_label(p.y.scale, *v, yt.exp);
    let x_desc = axis_desc(&p.x.label, xt.exp);
    let y_desc = axis_desc(&p.y.label, yt.exp);
    let y_area = y_area_for(&yt);
    if p.equal_aspect {
        let pw = f64::from(w.saturating_sub(y_area + ml + mr));
        let ph = f64::from(h.saturating_sub(x_area + mt + mb));
        let aspect = (x1 - x0) / (y1 - y0);
        if pw > 0.0 && ph > 0.0 && aspect.is_finite() && aspect > 0.0 {
            if pw / ph > aspect {
                let extra = (pw - ph * aspect) as u32;
                ml += extra / 2;
                mr += extra - extra / 2;
            } else {
                let extra = (ph - pw / aspect) as u32;
                mt += extra / 2;
                mb += extra - extra / 2;
            }
        }
    }
    let mut chart = ChartBuilder::on(&area)
        .margin_left(ml)
        .margin_right(mr)
        .margin_top(mt)
        .margin_bottom(mb)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(TickedAxis::new(x0, x1, &xt), TickedAxis::new(y0, y1, &yt))
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .x_label_style(font(FONT_TICK))
        .y_label_style(font(FONT_TICK))
        .axis_desc_style(font(FONT_AXIS))
        .bold_line_style(RGBColor(200, 200, 200))
        .light_line_style(RGBColor(238, 238, 238))
        .axis_style(BLACK.stroke_width(2))
        .draw()
        .map_err(draw_err)?;

    let in_x = |v: f64| v >= x0 && v <= x1;
    let mut labelled = 0usize;
    // Histograms.
    for h in &p.hists {
        let style = ShapeStyle {
            color: h.color.mix(0.75),
            filled: true,
            stroke_width: 1,
        };
        let rects: Vec<_> = h
            .bars
            .iter()
            .filter_map(|&(lo, hi, c)| {
                Some(Rectangle::new(
                    [(p.x.fwd(lo)?, 0.0), (p.x.fwd(hi)?, c)],
                    style,
                ))
            })
            .collect();
        let outline: Vec<_> = h
            .bars
            .iter()
            .filter_map(|&(lo, hi, c)| {
                Some(Rectangle::new(
                    [(p.x.fwd(lo)?, 0.0), (p.x.fwd(hi)?, c)],
                    h.color.stroke_width(1),
                ))
            })
            .collect();
        chart.draw_series(outline).map_err(draw_err)?;
        let anno = chart.draw_series(rects).map_err(draw_err)?;
        if let Some(l) = &h.label {
            let c = h.color;
            labelled += 1;
            anno.label(l.as_str()).legend(move |(x, y)| {
                Rectangle::new([(x, y - 7), (x + 22, y + 7)], c.mix(0.75).filled())
            });
        }
    }
    // y = 0.
    if p.zero_line && p.y.scale == Scale::Lin && y0 < 0.0 && y1 > 0.0 {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x0, 0.0), (x1, 0.0)],
                BLACK.mix(0.6).stroke_width(1),
            )))
            .map_err(draw_err)?;
    }
    // Shapes, clipped to the plotting range.
    let clip = Clip { x0, x1, y0, y1 };
    for s in &p.shapes {
        match *s {
            Shape::VLine { x, color, dashed } => {
                let Some(x) = p.x.fwd(x).filter(|&v| in_x(v)) else {
                    continue;
                };
                let style = color.stroke_width(2);
                if dashed {
                    chart
                        .draw_series(DashedLineSeries::new(vec![(x, y0), (x, y1)], 10, 8, style))
                        .map_err(draw_err)?;
                } else {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(x, y0), (x, y1)],
                            color.mix(0.7).stroke_width(1),
                        )))
                        .map_err(draw_err)?;
                }
            }
            Shape::Disk { c, r, fill } => {
                let ring: Vec<Pt> = (0..64)
                    .map(|k| {
                        let t = std::f64::consts::TAU * f64::from(k) / 64.0;
                        (c.0 + r * t.cos(), c.1 + r * t.sin())
                    })
                    .collect();
                let poly = clip.polygon(&ring);
                if poly.len() >= 3 {
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, fill.filled())))
                        .map_err(draw_err)?;
                }
                let dark = RGBColor(fill.0 / 2, fill.1 / 2, fill.2 / 2);
                let edges: Vec<_> = (0..ring.len())
                    .filter_map(|k| clip.segment(ring[k], ring[(k + 1) % ring.len()]))
                    .map(|(a, b)| PathElement::new(vec![a, b], dark.stroke_width(1)))
                    .collect();
                chart.draw_series(edges).map_err(draw_err)?;
            }
            Shape::Segment { a, b, color, width } => {
                if let Some((a, b)) = clip.segment(a, b) {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![a, b],
                            color.stroke_width(width),
                        )))
                        .map_err(draw_err)?;
                }
            }
            Shape::Arrow {
                from,
                to,
                color,
                width,
            } => {
                let (dx, dy) = (to.0 - from.0, to.1 - from.1);
                let len = dx.hypot(dy);
                if len.is_nan() || len <= 0.0 {
                    continue;
                }
                let head = 0.3 * len;
                let (ux, uy) = (dx / len, dy / len);
                let side = |sgn: f64| {
                    (
                        to.0 - head * (ux * 0.87 - sgn * uy * 0.5),
                        to.1 - head * (uy * 0.87 + sgn * ux * 0.5),
                    )
                };
                for (a, b) in [(from, to), (side(1.0), to), (side(-1.0), to)] {
                    if let Some((a, b)) = clip.segment(a, b) {
                        chart
                            .draw_series(std::iter::once(PathElement::new(
                                vec![a, b],
                                color.stroke_width(width),
                            )))
                            .map_err(draw_err)?;
                    }
                }
            }
            Shape::Outline { lo, hi } => {
                let pts = vec![lo, (hi.0, lo.1), hi, (lo.0, hi.1), lo];
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        pts,
                        BLACK.stroke_width(3),
                    )))
                    .map_err(draw_err)?;
            }
        }
    }
    // Series.
    for d in &drawn {
        // A series without drawable points still gets its legend entry if it
        // has a label (legend-only entries, e.g. for vertical lines).
        if d.pts.is_empty() && d.s.label.is_none() {
            continue;
        }
        let c = d.s.color;
        if d.err.iter().any(Option::is_some) {
            let bars: Vec<_> = d
                .pts
                .iter()
                .zip(&d.err)
                .filter_map(|(&(x, y), e)| {
                    let (lo, hi) = (*e)?;
                    (hi > lo).then(|| {
                        ErrorBar::new_vertical(x, lo.max(y0), y, hi.min(y1), c.stroke_width(2), 10)
                    })
                })
                .collect();
            chart.draw_series(bars).map_err(draw_err)?;
        }
        let anno = match d.s.style {
            Style::Line { width } => {
                let a = chart
                    .draw_series(LineSeries::new(d.pts.clone(), c.stroke_width(width)))
                    .map_err(draw_err)?;
                legend_line(a, d.s.label.as_deref(), c, width, false)
            }
            Style::Dashed { width } => {
                let a = chart
                    .draw_series(DashedLineSeries::new(
                        d.pts.clone(),
                        10,
                        7,
                        c.stroke_width(width),
                    ))
                    .map_err(draw_err)?;
                legend_line(a, d.s.label.as_deref(), c, width, true)
            }
            Style::Points {
                marker,
                size,
                filled,
            } => {
                let style = if filled {
                    c.filled()
                } else {
                    c.stroke_width(2)
                };
                let a = draw_markers(&mut chart, &d.pts, marker, size, style)?;
                legend_marker(a, d.s.label.as_deref(), marker, size, style, None)
            }
            Style::LinePoints {
                width,
                marker,
                size,
            } => {
                chart
                    .draw_series(LineSeries::new(d.pts.clone(), c.stroke_width(width)))
                    .map_err(draw_err)?;
                let a = draw_markers(&mut chart, &d.pts, marker, size, c.filled())?;
                legend_marker(
                    a,
                    d.s.label.as_deref(),
                    marker,
                    size,
                    c.filled(),
                    Some(width),
                )
            }
        };
        labelled += usize::from(anno);
    }
    if labelled > 0 {
        chart
            .configure_series_labels()
            .position(legend_pos)
            .margin(LEGEND_MARGIN)
            .legend_area_size(LEGEND_SYMBOL)
            .label_font(font(FONT_LEGEND))
            .background_style(WHITE.mix(0.88))
            .border_style(BLACK.mix(0.4))
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}

/// A linear coordinate over `[lo, hi]` (drawing coordinates) with our own
/// tick positions: bold ones (labelled, grid lines) and light ones (grid
/// only). Labels come from the formatters given to the mesh.
#[derive(Clone, Debug)]
struct TickedAxis {
    lo: f64,
    hi: f64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl TickedAxis {
    fn new(lo: f64, hi: f64, t: &Ticks) -> Self {
        Self {
            lo,
            hi,
            bold: t.bold.clone(),
            light: t.light.clone(),
        }
    }
}

impl Ranged for TickedAxis {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let span = self.hi - self.lo;
        if span.is_nan() || span <= 0.0 {
            return (limit.0 + limit.1) / 2;
        }
        let t = (value - self.lo) / span;
        // Saturating float-to-int conversion: far-off values stay far off.
        (f64::from(limit.0) + t * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<Hint: plotters::coord::ranged1d::KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// The chart type of a panel.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<TickedAxis, TickedAxis>>;

/// Draws the markers of a series; returns its annotation handle.
fn draw_markers<'a, 'c, DB: DrawingBackend + 'a>(
    chart: &'c mut Chart<'a, DB>,
    pts: &[Pt],
    marker: Marker,
    size: u32,
    style: ShapeStyle,
) -> anyhow::Result<&'c mut SeriesAnno<'a, DB>> {
    let s = size as i32;
    match marker {
        Marker::Circle => chart.draw_series(pts.iter().map(|&q| Circle::new(q, size, style))),
        Marker::Triangle if style.filled => {
            chart.draw_series(pts.iter().map(|&q| TriangleMarker::new(q, size + 1, style)))
        }
        Marker::Triangle => chart.draw_series(
            pts.iter()
                .map(|&q| EmptyElement::at(q) + PathElement::new(open_triangle(size), style)),
        ),
        Marker::Square => chart.draw_series(
            pts.iter()
                .map(|&q| EmptyElement::at(q) + Rectangle::new([(-s, -s), (s, s)], style)),
        ),
    }
    .map_err(draw_err)
}

/// The closed outline of an upward triangle marker of `size` (pixels).
fn open_triangle(size: u32) -> Vec<(i32, i32)> {
    let r = f64::from(size + 1);
    let p = |deg: f64| {
        (
            (r * deg.to_radians().cos()).round() as i32,
            (-r * deg.to_radians().sin()).round() as i32,
        )
    };
    vec![p(90.0), p(210.0), p(330.0), p(90.0)]
}

/// Attaches a line legend entry; returns whether one was attached.
fn legend_line<'a, DB: DrawingBackend + 'a>(
    a: &mut SeriesAnno<'a, DB>,
    label: Option<&str>,
    c: RGBColor,
    width: u32,
    dashed: bool,
) -> bool {
    let Some(l) = label else { return false };
    let w = width.max(2);
    if dashed {
        a.label(l).legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (9, 0)], c.stroke_width(w))
                + PathElement::new(vec![(14, 0), (24, 0)], c.stroke_width(w))
        });
    } else {
        a.label(l)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(w)));
    }
    true
}

/// Attaches a marker legend entry (with a line through it when `line` is
/// given); returns whether one was attached.
fn legend_marker<'a, DB: DrawingBackend + 'a>(
    a: &mut SeriesAnno<'a, DB>,
    label: Option<&str>,
    marker: Marker,
    size: u32,
    style: ShapeStyle,
    line: Option<u32>,
) -> bool {
    let Some(l) = label else { return false };
    let lw = line.unwrap_or(0);
    let line_style = ShapeStyle {
        color: style.color,
        filled: false,
        stroke_width: lw,
    };
    let s = size as i32;
    a.label(l).legend(move |(x, y)| {
        let base = EmptyElement::at((x + 12, y))
            + PathElement::new(
                if lw > 0 {
                    vec![(-12, 0), (12, 0)]
                } else {
                    vec![]
                },
                line_style,
            );
        match marker {
            Marker::Circle => base + Circle::new((0, 0), size, style).into_dyn(),
            Marker::Triangle if style.filled => {
                base + TriangleMarker::new((0, 0), size + 1, style).into_dyn()
            }
            Marker::Triangle => base + PathElement::new(open_triangle(size), style).into_dyn(),
            Marker::Square => base + Rectangle::new([(-s, -s), (s, s)], style).into_dyn(),
        }
    });
    true
}

/// Legend geometry in pixels: margin inside the box, width of the symbol column.
const LEGEND_MARGIN: u32 = 12;
const LEGEND_SYMBOL: u32 = 34;

/// What a legend should not hide, in drawing coordinates: the points, the
/// lines between them (sampled) and the histogram bars.
fn legend_obstacles(drawn: &[Drawn<'_>], p: &Panel) -> Vec<Pt> {
    let mut pts: Vec<Pt> = Vec::new();
    for d in drawn {
        pts.extend(d.pts.iter().copied());
        // Error bars, sampled along their length.
        for (&(x, _), e) in d.pts.iter().zip(&d.err) {
            if let Some((lo, hi)) = *e {
                let lo = if lo.is_finite() { lo } else { hi };
                pts.extend((0..=4).map(|k| (x, lo + (hi - lo) * f64::from(k) / 4.0)));
            }
        }
        if matches!(
            d.s.style,
            Style::Line { .. } | Style::Dashed { .. } | Style::LinePoints { .. }
        ) {
            for w in d.pts.windows(2) {
                for k in 1..8 {
                    let t = f64::from(k) / 8.0;
                    pts.push((
                        w[0].0 + t * (w[1].0 - w[0].0),
                        w[0].1 + t * (w[1].1 - w[0].1),
                    ));
                }
            }
        }
    }
    for h in &p.hists {
        for &(lo, hi, c) in &h.bars {
            if let (Some(a), Some(b)) = (p.x.fwd(lo), p.x.fwd(hi)) {
                for i in 0..=4 {
                    for k in 0..=8 {
                        pts.push((a + (b - a) * f64::from(i) / 4.0, c * f64::from(k) / 8.0));
                    }
                }
            }
        }
    }
    pts
}

/// The plot corner whose legend box (`(width, height)` as fractions of the
/// plot) covers the fewest of `pts`, and that number; ties go to the upper
/// right, upper left, lower right, lower left in this order.
fn legend_corner(
    pts: &[Pt],
    (x0, x1, y0, y1): (f64, f64, f64, f64),
    (lw, lh): (f64, f64),
) -> (usize, SeriesLabelPosition) {
    let (sx, sy) = (x1 - x0, y1 - y0);
    let score = |right: bool, top: bool| {
        pts.iter()
            .filter(|&&(x, y)| {
                let u = (x - x0) / sx;
                let v = (y - y0) / sy;
                let ux = if right { u > 1.0 - lw } else { u < lw };
                let vy = if top { v > 1.0 - lh } else { v < lh };
                ux && vy
            })
            .count()
    };
    let cands = [
        (score(true, true), SeriesLabelPosition::UpperRight),
        (score(false, true), SeriesLabelPosition::UpperLeft),
        (score(true, false), SeriesLabelPosition::LowerRight),
        (score(false, false), SeriesLabelPosition::LowerLeft),
    ];
    cands
        .into_iter()
        .min_by_key(|c| c.0)
        .unwrap_or((0, SeriesLabelPosition::UpperRight))
}

/// The drawing range of an axis: fixed, or the data's with a margin.
/// `from_zero`: a histogram count axis starting at 0.
fn axis_range(axis: &Axis, v: &[f64], from_zero: bool) -> Option<(f64, f64)> {
    if let Some((a, b)) = axis.fixed {
        let (a, b) = (axis.fwd(a)?, axis.fwd(b)?);
        return (b > a).then_some((a, b));
    }
    let (lo, hi) = minmax(v);
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else if axis.scale == Scale::Log {
        (lo - 0.5, hi + 0.5)
    } else {
        let w = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        (lo - w, hi + w)
    };
    let pad = 0.05 * (hi - lo);
    if from_zero {
        return Some((lo.min(0.0), hi + 2.0 * pad));
    }
    Some((lo - pad, hi + pad))
}

/// Tick positions: decades (and 2, 5 within them when the range is short) on
/// log axes, 1-2-2.5-5 steps on linear ones.
fn ticks(axis: &Axis, lo: f64, hi: f64) -> Ticks {
    match axis.scale {
        Scale::Log => {
            let (k0, k1) = (lo.ceil() as i64, hi.floor() as i64);
            let n_dec = (k1 - k0 + 1).max(0);
            let all = |ms: &[f64]| -> Vec<f64> {
                ((lo.floor() as i64)..=(hi.ceil() as i64))
                    .flat_map(|k| ms.iter().map(move |m| k as f64 + m.log10()))
                    .filter(|v| *v >= lo - 1e-9 && *v <= hi + 1e-9)
                    .collect()
            };
            let minor = all(&[2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            let bold = if n_dec >= 3 {
                let step = (n_dec as usize).div_ceil(8).max(1);
                (k0..=k1)
                    .filter(|k| ((k - k0) as usize).is_multiple_of(step))
                    .map(|k| k as f64)
                    .collect()
            } else {
                let b = all(&[1.0, 2.0, 5.0]);
                if b.len() >= 2 {
                    b
                } else {
                    all(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
                }
            };
            let light = if n_dec >= 2 { minor } else { Vec::new() };
            // With two decades or fewer, 2 and 5 are labelled too (light lines stay at 2..9).
            Ticks {
                bold,
                light,
                exp: 0,
            }
        }
        Scale::Lin => {
            let span = hi - lo;
            let raw = span / 5.0;
            let mag = 10f64.powf(raw.log10().floor());
            let step = [1.0, 2.0, 2.5, 5.0, 10.0]
                .iter()
                .map(|m| m * mag)
                .find(|s| *s >= raw)
                .unwrap_or(10.0 * mag);
            let step = if axis.integer {
                step.max(1.0).round()
            } else {
                step
            };
            let first = (lo / step).ceil() as i64;
            let last = (hi / step).floor() as i64;
            let bold: Vec<f64> = (first..=last)
                .map(|k| k as f64 * step)
                .map(|v| if v.abs() < 1e-9 * step { 0.0 } else { v })
                .collect();
            let light: Vec<f64> = if axis.integer {
                Vec::new()
            } else {
                ((first - 1) * 5..=(last + 1) * 5)
                    .map(|k| k as f64 * step / 5.0)
                    .filter(|v| *v >= lo && *v <= hi)
                    .collect()
            };
            let big = bold.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let exp = if big > 0.0 && !(1e-2..1e4).contains(&big) {
                big.log10().floor() as i32
            } else {
                0
            };
            Ticks { bold, light, exp }
        }
    }
}

/// Unicode superscript of an integer.
fn superscript(n: i64) -> String {
    n.to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            '9' => '⁹',
            o => o,
        })
        .collect()
}

/// The label of a tick at drawing coordinate `v`.
fn tick_label(scale: Scale, v: f64, exp: i32) -> String {
    match scale {
        Scale::Log => {
            let k = v.floor();
            let m = 10f64.powf(v - k);
            let (m, k) = if m >= 9.9995 { (1.0, k + 1.0) } else { (m, k) };
            if (m - 1.0).abs() < 1e-3 {
                format!("10{}", superscript(k as i64))
            } else {
                format!("{}×10{}", m.round(), superscript(k as i64))
            }
        }
        Scale::Lin => {
            let x = v / 10f64.powi(exp);
            let s = format!("{x:.3}");
            let s = s.trim_end_matches('0').trim_end_matches('.');
            let s = if s == "-0" { "0" } else { s };
            s.replace('-', "−")
        }
    }
}

/// The axis label, with the common factor of the tick labels.
fn axis_desc(label: &str, exp: i32) -> String {
    if exp == 0 {
        label.to_owned()
    } else {
        format!("{label}  (×10{})", superscript(i64::from(exp)))
    }
}

/// One edge of the clip rectangle: inside test and intersection with it.
type ClipEdge = (fn(&Clip, Pt) -> bool, fn(&Clip, Pt, Pt) -> Pt);

/// The rectangle shapes are clipped to.
#[derive(Clone, Copy)]
struct Clip {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Clip {
    /// Liang-Barsky: the part of segment `a`-`b` inside, if any.
    fn segment(&self, a: Pt, b: Pt) -> Option<(Pt, Pt)> {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (p, q) in [
            (-dx, a.0 - self.x0),
            (dx, self.x1 - a.0),
            (-dy, a.1 - self.y0),
            (dy, self.y1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
                if t0 > t1 {
                    return None;
                }
            }
        }
        Some((
            (a.0 + t0 * dx, a.1 + t0 * dy),
            (a.0 + t1 * dx, a.1 + t1 * dy),
        ))
    }

    /// Sutherland-Hodgman: a convex polygon clipped to the rectangle.
    fn polygon(&self, poly: &[Pt]) -> Vec<Pt> {
        let mut out = poly.to_vec();
        // (inside test, intersection with the edge) for the four edges.
        let edges: [ClipEdge; 4] = [
            (|c, p| p.0 >= c.x0, |c, a, b| lerp_x(a, b, c.x0)),
            (|c, p| p.0 <= c.x1, |c, a, b| lerp_x(a, b, c.x1)),
            (|c, p| p.1 >= c.y0, |c, a, b| lerp_y(a, b, c.y0)),
            (|c, p| p.1 <= c.y1, |c, a, b| lerp_y(a, b, c.y1)),
        ];
        for (inside, cut) in edges {
            if out.is_empty() {
                break;
            }
            let input = std::mem::take(&mut out);
            for k in 0..input.len() {
                let cur = input[k];
                let prev = input[(k + input.len() - 1) % input.len()];
                match (inside(self, cur), inside(self, prev)) {
                    (true, true) => out.push(cur),
                    (true, false) => {
                        out.push(cut(self, prev, cur));
                        out.push(cur);
                    }
                    (false, true) => out.push(cut(self, prev, cur)),
                    (false, false) => {}
                }
            }
        }
        out
    }
}

/// The point of segment `a`-`b` at `x`.
fn lerp_x(a: Pt, b: Pt, x: f64) -> Pt {
    let t = if b.0 == a.0 {
        0.0
    } else {
        (x - a.0) / (b.0 - a.0)
    };
    (x, a.1 + t * (b.1 - a.1))
}

/// The point of segment `a`-`b` at `y`.
fn lerp_y(a: Pt, b: Pt, y: f64) -> Pt {
    let t = if b.1 == a.1 {
        0.0
    } else {
        (y - a.1) / (b.1 - a.1)
    };
    (a.0 + t * (b.0 - a.0), y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_runs_give_no_figures() {
        let dir = jamrec::scratch::tempdir().expect("tempdir");
        let figs = write_figures(&[], dir.path()).expect("no error");
        assert!(figs.is_empty());
    }

    #[test]
    fn ticks_and_labels() {
        let t = ticks(&Axis::log(String::new()), -6.2, -1.9);
        assert_eq!(t.bold, vec![-6.0, -5.0, -4.0, -3.0, -2.0]);
        assert_eq!(tick_label(Scale::Log, -4.0, 0), "10⁻⁴");
        assert_eq!(tick_label(Scale::Log, 2f64.log10() - 3.0, 0), "2×10⁻³");
        let t = ticks(&Axis::lin(String::new()), -0.013, 0.052);
        assert!(t.bold.contains(&0.0) && t.exp == 0, "{:?}", t.bold);
        let t = ticks(&Axis::lin(String::new()), 0.0, 3e-5);
        assert_eq!(t.exp, -5);
        assert_eq!(tick_label(Scale::Lin, 2e-5, -5), "2");
        assert_eq!(tick_label(Scale::Lin, -0.5, 0), "−0.5");
    }

    #[test]
    fn clipping() {
        let c = Clip {
            x0: 0.0,
            x1: 1.0,
            y0: 0.0,
            y1: 1.0,
        };
        assert!(c.segment((-1.0, 2.0), (-0.5, 3.0)).is_none());
        let (a, b) = c.segment((-1.0, 0.5), (2.0, 0.5)).expect("crosses");
        assert!((a.0 - 0.0).abs() < 1e-12 && (b.0 - 1.0).abs() < 1e-12);
        let sq = c.polygon(&[(-1.0, -1.0), (2.0, -1.0), (2.0, 2.0), (-1.0, 2.0)]);
        assert_eq!(sq.len(), 4);
        assert!(
            sq.iter()
                .all(|p| p.0 >= 0.0 && p.0 <= 1.0 && p.1 >= 0.0 && p.1 <= 1.0)
        );
        assert!(c.polygon(&[(2.0, 2.0), (3.0, 2.0), (3.0, 3.0)]).is_empty());
    }

    /// Draws the figures of real recordings: set `JAMREPLAY_FIGS_IN` to a
    /// directory of recordings and `JAMREPLAY_FIGS_OUT` to the output
    /// directory (default `/tmp/figs`). Skipped without the variable.
    #[test]
    fn figures_from_recordings() {
        let Ok(input) = std::env::var("JAMREPLAY_FIGS_IN") else {
            return;
        };
        let out = std::env::var("JAMREPLAY_FIGS_OUT").unwrap_or_else(|_| "/tmp/figs".into());
        let inputs = crate::load::load(&[PathBuf::from(input)], true, false).expect("load");
        let figs = write_figures(&inputs.runs, Path::new(&out)).expect("figures");
        for f in &figs {
            println!("{}: {}\n  {}\n", f.name, f.png.display(), f.caption);
        }
    }
}
