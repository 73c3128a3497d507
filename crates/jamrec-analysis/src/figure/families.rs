//! Figures of the families: G(P) of the isostatic families (1), the
//! distributions of their coefficients (2, 10), the collapse (3) and the
//! master curve of the onset families (3b).

use super::model::*;
use super::text::*;
use super::*;
use crate::claims::COLLAPSE_TOLERANCE;
use crate::classes::{FamilyClass, class_families, collapse_deviations};
use crate::fit::{Scales, collapsed};
use crate::{FittedFamily, MIN_FIT_STATES, onset_family};

/// One family's states: a thin line with small disks.
const FAMILY_LINE: Style = Style::LinePoints {
    width: 1,
    marker: Marker::Circle,
    size: 3,
};

/// The isostatic onset family of a run, if it has at least 2 states to draw.
fn iso_family<'a>(r: &FigureRun<'a>) -> Option<&'a FittedFamily> {
    onset_family(&r.analysis.fits).filter(|f| f.columns.len() >= 2)
}

/// 1. `G` vs `P` along the isostatic onset family of every trajectory, with
///    its fit `A P^e - B P` (dashed).
pub(super) fn g_vs_p_isostatic(ctx: &FigureInputs<'_>) -> Option<Spec> {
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
                    .columns
                    .pressure
                    .iter()
                    .copied()
                    .zip(iso.columns.g.iter().copied())
                    .collect();
                let mut s = Series::new(color, FAMILY_LINE, pts);
                if !labelled {
                    s.label = Some(format!("{} (data)", ctx.label(key)));
                    labelled = true;
                }
                series.push(s);
                if let Some(f) = iso.g {
                    fitted += 1;
                    let (lo, hi) = minmax(&iso.columns.pressure);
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
         e = (α−2)/(α−1) ({fitted} fits, families of ≥ {MIN_FIT_STATES} fitted states, ladder states and change ends). Log x, linear y (G changes sign).",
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
pub(super) fn a_b_distributions(ctx: &FigureInputs<'_>) -> Option<Spec> {
    coefficient_histograms(
        ctx,
        "a_b_distributions",
        "Isostatic-family coefficients A and B",
        [
            ("A", true, |f: &FittedFamily| f.g.map(|x| x.a)),
            ("B", false, |f: &FittedFamily| f.g.map(|x| x.b)),
        ],
        "Distributions over trajectories of the coefficients A and B of the fit G = A P^e − B P of the isostatic \
         onset family",
    )
}

/// 10. Histograms of the affine and non-affine coefficients `A_a`, `A_n`
///     (fits of `G_a` and `G_n` over the isostatic families).
pub(super) fn affine_nonaffine(ctx: &FigureInputs<'_>) -> Option<Spec> {
    coefficient_histograms(
        ctx,
        "affine_nonaffine",
        "Affine and non-affine coefficients A_a, A_n",
        [
            ("A_a", true, |f: &FittedFamily| f.g_affine.map(|x| x.a)),
            ("A_n", true, |f: &FittedFamily| f.g_nonaffine.map(|x| x.a)),
        ],
        "Distributions of the affine and non-affine coefficients A_a and A_n from fitting G_a = A_a P^e − B_a P and \
         G_n = A_n P^e − B_n P over the isostatic onset family (A = A_a − A_n)",
    )
}

/// A coefficient to histogram: symbol, whether it multiplies `P^e` (else
/// `P`), and how to get it from a family.
type Coefficient<'s> = (&'s str, bool, fn(&FittedFamily) -> Option<f64>);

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
        let fams: Vec<(&GroupKey, Vec<&FittedFamily>)> = ctx
            .groups_of(kind)
            .map(|(k, m)| (k, m.iter().filter_map(|r| iso_family(r)).collect()))
            .collect();
        let mut row = Vec::new();
        for (sym, of_p_e, get) in which {
            let values: Vec<(&GroupKey, Vec<f64>)> = fams
                .iter()
                .map(|(k, fs)| (*k, finite(fs.iter().filter_map(|f| get(f)))))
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
         Families of ≥ {MIN_FIT_STATES} fitted states (ladder states and change ends). {}.",
        counts.join("; ")
    );
    let cols = if panels.len() >= 2 { 2 } else { 1 };
    Some(Spec::new(name, title, caption, panels).cols(cols))
}

/// Largest `x = P/P_0` the master-curve figure shows (the law's
/// `x^e - x` is at -1.3 to -2 there, for alpha = 3 to 2).
pub(super) const MASTER_X_MAX: f64 = 3.0;

/// The range of `G/G_0` the master-curve figure shows.
pub(super) const MASTER_Y_RANGE: (f64, f64) = (-2.0, 1.0);

/// 3b. The master curve (claim 5): `G^(1)/G_0` vs `P/P_0` of the onset
///    families (isostatic first families whose `G` fit covers a decade,
///    with `A, B > 0`), each state scaled by its own family's `P_0`, `G_0`,
///    with the paper's law `x^e - x`; per `(d, N, alpha)` group the rms of
///    `ln(G/G_0)` about the law over the states with `P <= P_0/2` and its
///    bootstrap interval ([`crate::GroupAnalysis::collapse_rms`], the
///    number the claims row `master-curve` reports), and the families off
///    the law by more than [`COLLAPSE_TOLERANCE`] rms (open markers).
pub(super) fn master_curve(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let mut notes = Vec::new();
    let (mut n_fam, mut n_states, mut outside, mut left_out) = (0usize, 0usize, 0usize, 0usize);
    for kind in ctx.kinds() {
        let alpha = kind.1 as f64 / 1000.0;
        let e = (alpha - 2.0) / (alpha - 1.0);
        let mut series = Vec::new();
        let mut xs = Vec::new();
        for (key, members) in ctx.groups_of(kind) {
            let color = ctx.color(key);
            let (mut on, mut off) = (Vec::new(), Vec::new());
            // Families drawn, judged (with states below P_0/2) and off.
            let (mut fams, mut judged, mut bad) = (0usize, 0usize, 0usize);
            for r in members {
                for f in class_families(r.analysis, FamilyClass::Onset) {
                    let (Some(_), Some(p0), Some(g0)) = (f.well_ranged_fit(), f.p0, f.g0) else {
                        continue;
                    };
                    fams += 1;
                    left_out += f.fold.left_out;
                    let dev = collapse_deviations(f, alpha);
                    let rms = (dev.iter().map(|d| d * d).sum::<f64>() / dev.len() as f64).sqrt();
                    let is_off = !dev.is_empty() && rms > COLLAPSE_TOLERANCE;
                    judged += usize::from(!dev.is_empty());
                    bad += usize::from(is_off);
                    for (&p, &g) in f.columns.pressure.iter().zip(&f.columns.g) {
                        let (x, y) = (p / p0, g / g0);
                        if !(x.is_finite() && y.is_finite() && x > 0.0) {
                            continue;
                        }
                        if x > MASTER_X_MAX || y < MASTER_Y_RANGE.0 || y > MASTER_Y_RANGE.1 {
                            outside += 1;
                            continue;
                        }
                        n_states += 1;
                        xs.push(x);
                        if is_off { &mut off } else { &mut on }.push((x, y));
                    }
                }
            }
            if fams == 0 {
                continue;
            }
            n_fam += fams;
            let rms = ctx
                .group(key)
                .and_then(|g| g.collapse_rms.map(|iv| (iv, g.collapse_states)));
            let rms_text = rms.map_or_else(
                || "rms -".to_owned(),
                |(iv, n)| {
                    format!(
                        "rms {} [{}, {}] over {n} states",
                        short(iv.estimate),
                        short(iv.lo),
                        short(iv.hi)
                    )
                },
            );
            let label = format!("{}: {rms_text}; {bad} of {judged} off", ctx.label(key));
            notes.push(format!("{}, {}", group_label_full(key), label_tail(&label)));
            let mut s = Series::new(
                color,
                Style::Points {
                    marker: Marker::Circle,
                    size: 3,
                    filled: true,
                },
                on,
            );
            s.label = Some(label);
            series.push(s);
            if !off.is_empty() {
                series.push(Series::new(
                    color,
                    Style::Points {
                        marker: Marker::Circle,
                        size: 3,
                        filled: false,
                    },
                    off,
                ));
            }
        }
        if series.is_empty() {
            continue;
        }
        let lo = minmax(&xs).0;
        let lo = if lo.is_finite() { lo } else { 1e-3 };
        let law: Vec<Pt> = logspace(lo, MASTER_X_MAX, 200)
            .into_iter()
            .map(|x| (x, x.powf(e) - x))
            .collect();
        let mut m = Series::new(BLACK, Style::Dashed { width: 3 }, law);
        m.label = Some(if e == 0.0 {
            "paper's law 1 − x".to_owned()
        } else {
            format!("paper's law x^{} − x", frac(e))
        });
        series.push(m);
        panels.push(Panel {
            title: format!("master curve, {}", kind_label(kind)),
            x: Axis::log("x = P/P₀".into()),
            y: Axis {
                fixed: Some(MASTER_Y_RANGE),
                ..Axis::lin("G/G₀".into())
            },
            series,
            zero_line: true,
            ..Panel::default()
        });
    }
    if panels.is_empty() {
        return None;
    }
    let caption = format!(
        "Master curve of the onset families (the isostatic first family of each trajectory, fitted over a decade with A > 0 and B > 0; {n_fam} families, {n_states} states): \
         G/G₀ vs x = P/P₀ with each family's own P₀ = (A/B)^(α−1), G₀ = A^(α−1) B^(2−α); dashed: the paper's law x^e − x, e = (α−2)/(α−1). \
         The states are the fitted ones: {left_out} states near the families' folds are left out by the fit's fold rule (lambda_min below {} of its peak), \
         and {outside} states beyond x = {} or outside G/G₀ in [{}, {}] are not drawn. \
         Open markers: the families off the law by more than {COLLAPSE_TOLERANCE} rms in ln(G/G₀) over their states with P ≤ P₀/2 (the claims row master-curve). \
         rms of ln(G/G₀) about the law over all those states, with its 95 % bootstrap interval (trajectories resampled): {}. Log x, linear y.",
        short(crate::FOLD_LAMBDA_FRACTION),
        short(MASTER_X_MAX),
        short(MASTER_Y_RANGE.0),
        short(MASTER_Y_RANGE.1),
        notes.join("; ")
    );
    Some(Spec::new(
        "master_curve",
        "Master curve of the onset families",
        caption,
        panels,
    ))
}

/// The part of a legend label after the group's name.
fn label_tail(label: &str) -> &str {
    label.split_once(": ").map_or(label, |(_, t)| t)
}

/// 3. The collapse `(G/G_0)(P/P_0)^(-(alpha-3/2)/(alpha-1))` vs `P/P_0` of
///    every family with `A, B > 0`, with the master curve.
pub(super) fn collapse(ctx: &FigureInputs<'_>) -> Option<Spec> {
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
                for f in &r.analysis.fits {
                    let (Some(p0), Some(g0)) = (f.p0, f.g0) else {
                        continue;
                    };
                    let sc = Scales { p0, g0 };
                    let d = &f.columns;
                    let pts: Vec<Pt> = d
                        .pressure
                        .iter()
                        .zip(&d.g)
                        .map(|(&p, &g)| collapsed(g, p, &sc, alpha))
                        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0)
                        .collect();
                    if pts.is_empty() {
                        continue;
                    }
                    n_fam += 1;
                    xs.extend(pts.iter().map(|p| p.0));
                    let mut s = Series::new(color, FAMILY_LINE, pts);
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
        let mut m = Series::new(BLACK, Style::Dashed { width: 3 }, master);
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
        "Collapse of {n_fam} families (all families of ≥ {MIN_FIT_STATES} fitted states, ladder states and change ends, whose fit has A > 0 and B > 0): \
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
