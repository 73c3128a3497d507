//! Figure 9: the two end states of one contact change.

use super::model::*;
use super::text::*;
use super::*;
use crate::msg;
use crate::{ChangeKind, RunAnalysis};

/// The change of one run that figure 9 would show, kept when the run is
/// read (its other changes' end states are dropped then).
#[derive(Clone, Debug, PartialEq)]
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
pub(super) fn snapshot_change_figure(ctx: &FigureInputs<'_>) -> Option<Spec> {
    // Candidates: 2D runs with a change whose two ends are complete; prefer a
    // point change, N near 32, then the first.
    let mut best: Option<(&FigureRun<'_>, &SnapshotChange)> = None;
    for r in ctx.runs {
        if let Some(c) = r.snapshot
            && best.is_none_or(|b| c.rank < b.1.rank)
        {
            best = Some((r, c));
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
            Rgb(220, 30, 30),
            format!("lower end, P = {p_lo:.5e}"),
        ),
        snapshot_panel(
            &up,
            &disp,
            magnify,
            &added,
            Rgb(20, 170, 40),
            format!("upper end, P = {p_up:.5e}"),
        ),
    ];
    let kind = cls.kind.name();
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
            " (no point change was available, so another change is shown)"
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
    fn min_image(&self, (dx, dy): Pt) -> Pt {
        let [x, y, _] = crate::geometry::min_image([dx, dy, 0.0], 2, self.box_len, self.strain);
        (x, y)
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
    changed_color: Rgb,
    title: String,
) -> Panel {
    let l = s.box_len;
    let mut shapes = Vec::new();
    let small = s.diameters.iter().copied().fold(f64::INFINITY, f64::min);
    // Disks and their periodic images that reach into the box.
    for (i, (&c, &d)) in s.pos.iter().zip(&s.diameters).enumerate() {
        let fill = if s.rattler.get(i).copied().unwrap_or(false) {
            Rgb(195, 195, 195)
        } else if d <= small * 1.0001 {
            Rgb(140, 185, 230)
        } else {
            Rgb(250, 190, 125)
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
    let segment = |i: u32, j: u32, color: Rgb, width: u32, shapes: &mut Vec<Shape>| {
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
        segment(i, j, Rgb(40, 40, 40), 2, &mut shapes);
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
                    color: Rgb(110, 30, 170),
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
