//! Figures of the contact changes: DeltaG across them (4) and the
//! decomposition G = G_f + G_r of one trajectory (5).

use super::model::*;
use super::*;
use crate::ChangeKind;

/// 4. `DeltaG` across point and jump changes vs `P*`.
pub(super) fn delta_g_changes(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let mut panels = Vec::new();
    let (mut n_point, mut n_jump, mut n_degenerate, mut n_unresolved, mut n_dropped) =
        (0usize, 0usize, 0usize, 0usize, 0usize);
    for kind in ctx.kinds() {
        let mut series = Vec::new();
        for (key, members) in ctx.groups_of(kind) {
            let color = ctx.color(key);
            for (which, marker, filled) in [
                (ChangeKind::Point, Marker::Circle, true),
                (ChangeKind::Jump, Marker::Triangle, false),
                (ChangeKind::Degenerate, Marker::Square, false),
                (ChangeKind::Unresolved, Marker::Square, true),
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
                    ChangeKind::Degenerate => n_degenerate += pts.len(),
                    ChangeKind::Unresolved => n_unresolved += pts.len(),
                }
                let name = which.name();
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
    let mut degenerate = String::new();
    if n_degenerate > 0 {
        degenerate += &format!(
            ", {n_degenerate} degenerate changes (several events within the bracket, open squares)"
        );
    }
    if n_unresolved > 0 {
        degenerate += &format!(
            ", {n_unresolved} unresolved changes (a bracket too wide to judge, filled squares)"
        );
    }
    let caption = format!(
        "Jump ΔG = G(P*₊) − G(P*₋) of the shear modulus across each bracketed contact change, from the bracket's two \
         end states, vs the change pressure P* (the lower bracket end; the bracket is ~1e-4 wide in P in the reference \
         protocol, a few ulps of phi in the Newton protocol): {n_point} point changes (filled circles), {n_jump} jump \
         changes (open triangles){degenerate}.{dropped} Log x."
    );
    Some(Spec::new(
        "delta_g_changes",
        "ΔG across point and jump changes",
        caption,
        panels,
    ))
}

/// Colours of the change markers of the decomposition.
const POINT_LINE: Rgb = Rgb(60, 170, 60);
const JUMP_LINE: Rgb = Rgb(200, 50, 50);

/// 5. `G`, `G_f`, `G_r` vs `P` for the trajectory with the most changes.
pub(super) fn decomposition(ctx: &FigureInputs<'_>) -> Option<Spec> {
    let r = ctx
        .runs
        .iter()
        .filter(|r| !r.analysis.changes.is_empty() && r.analysis.decomposed.len() >= 2)
        .max_by_key(|r| r.analysis.changes.len())?;
    let a = &r.analysis;
    let dim = a.trajectory.header.dim;
    let pick = |f: fn(&crate::Decomposed) -> f64| -> Vec<Pt> {
        a.decomposed
            .iter()
            .map(|d| (d.pressure, f(d)))
            .filter(|(p, v)| p.is_finite() && *p > 0.0 && v.is_finite())
            .collect()
    };
    let line = |c: Rgb, m: Marker, pts: Vec<Pt>, l: &str| {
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
        line(BLACK, Marker::Circle, pick(|d| d.g), "G"),
    ];
    let mut shapes = Vec::new();
    let (mut np, mut nj) = (0, 0);
    for c in &a.changes {
        if c.pressure_lower.is_finite() && c.pressure_lower > 0.0 {
            let jump = matches!(c.kind, ChangeKind::Jump | ChangeKind::Unresolved);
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
         {nj} jump; degenerate changes are drawn and counted as point changes, unresolved ones as jumps). G_r(P) is the sum of the jumps ΔG of the changes below P (as loaded: jump changes always, point \
         and degenerate changes unless excluded), G_f = G − G_r the continuous variation along families. Vertical lines: change \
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
