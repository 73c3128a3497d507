//! Figures of the ensembles: <G>, |<G_f>|, <G_r> (6), <G> with its p-norm
//! fit (7), P_- and F(P) (8).

use super::model::*;
use super::text::*;
use super::*;
use crate::GridPoint;

/// The grid of a group (empty if the ensemble analysis lacks it).
fn group_grid<'a>(ctx: &FigureInputs<'a>, key: &GroupKey) -> &'a [GridPoint] {
    ctx.group(key).map_or(&[], |g| g.grid.as_slice())
}

/// An ensemble quantity to plot: name, colour, marker, `(mean, se)`.
type Quantity = (&'static str, Rgb, Marker, fn(&GridPoint) -> (f64, f64));

/// 6. `<G>`, `|<G_f>|`, `<G_r>` vs `P` with standard errors, per group.
pub(super) fn ensemble_g(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let mut notes = Vec::new();
    for (key, members) in &ctx.groups {
        if members.len() < 2 {
            continue;
        }
        let pts = group_grid(ctx, key);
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
            ("⟨G⟩", BLACK, Marker::Circle, |g| (g.g.mean, g.g.se)),
        ];
        for (qi, (name, color, marker, get)) in quantities.into_iter().enumerate() {
            let mut xy = Vec::new();
            let mut err = Vec::new();
            for g in pts {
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
pub(super) fn ensemble_pnorm(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let mut fits = Vec::new();
    for kind in ctx.kinds() {
        let mut series = Vec::new();
        for (key, members) in ctx.groups_of(kind) {
            if members.len() < 2 {
                continue;
            }
            let color = ctx.color(key);
            let pts = group_grid(ctx, key);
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
            if let Some(f) = ctx.group(key).and_then(|g| g.pnorm) {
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
pub(super) fn p_minus_and_f(ctx: &FigureInputs<'_>) -> Option<Spec> {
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
        let pts: Vec<Pt> = group_grid(ctx, key)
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
