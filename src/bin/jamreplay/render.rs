//! Drawing the figures: each [`Spec`] (built by
//! [`jamrec::analysis::figure::figures`] from the analyses alone) is rendered
//! twice with one generic function over [`DrawingBackend`]: a PNG (bitmap
//! backend) and an SVG. A panic inside the plotting library is caught and
//! reported as an error of that figure.
//!
//! Text goes through plotters' pure-Rust `ab_glyph` path with DejaVu Sans
//! bundled in the binary (`fonts/DejaVuSans.ttf`, its licence beside it), so
//! the same text renders on every machine and the build needs no system
//! library (font-kit, fontconfig and freetype were the alternative). SVG
//! text names the family `sans-serif`, as before; viewers pick their own.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use jamrec::analysis::EnsembleAnalysis;
use jamrec::analysis::figure::text::{finite, minmax};
use jamrec::analysis::figure::{
    Axis, FigureRun, Marker, Panel, Pt, Rgb, Scale, Series, Shape, Spec, Style, figures,
};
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

/// Draws every figure the runs support into `out_dir` (created if missing)
/// as `<name>.png` and `<name>.svg`; returns them in order. Figures without
/// data are left out; an I/O or drawing failure is an error.
pub fn write_figures(
    runs: &[Loaded],
    ensemble: &EnsembleAnalysis,
    out_dir: &Path,
) -> anyhow::Result<Vec<Figure>> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let runs: Vec<FigureRun<'_>> = runs
        .iter()
        .map(|r| FigureRun {
            analysis: &r.analysis,
            path: &r.path,
            snapshot: r.snapshot.as_ref(),
        })
        .collect();
    figures(&runs, ensemble)
        .iter()
        .map(|spec| write_spec(spec, out_dir))
        .collect()
}

/// The plotting library's colour.
fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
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

/// DejaVu Sans, bundled (see the module docs).
const DEJAVU_SANS: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

/// Registers the bundled font as `sans-serif`, once per process.
fn register_fonts() -> anyhow::Result<()> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    anyhow::ensure!(ok, "the bundled font DejaVu Sans could not be loaded");
    Ok(())
}

fn font(px: f64) -> TextStyle<'static> {
    TextStyle::from(("sans-serif", px).into_font())
}

/// A drawing error as text (the backends' error types differ).
fn draw_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing failed: {e}")
}

/// Writes the PNG and the SVG of one figure.
fn write_spec(spec: &Spec, out_dir: &Path) -> anyhow::Result<Figure> {
    register_fonts()?;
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
            color: rgb(h.color).mix(0.75),
            filled: true,
            stroke_width: 1,
        };
        let bars = |style: ShapeStyle| -> Vec<_> {
            h.bars
                .iter()
                .filter_map(|&(lo, hi, c)| {
                    Some(Rectangle::new(
                        [(p.x.fwd(lo)?, 0.0), (p.x.fwd(hi)?, c)],
                        style,
                    ))
                })
                .collect()
        };
        let rects = bars(style);
        let outline = bars(rgb(h.color).stroke_width(1));
        chart.draw_series(outline).map_err(draw_err)?;
        let anno = chart.draw_series(rects).map_err(draw_err)?;
        if let Some(l) = &h.label {
            let c = rgb(h.color);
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
                let color = rgb(color);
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
                        .draw_series(std::iter::once(Polygon::new(poly, rgb(fill).filled())))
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
                draw_clipped(&mut chart, &clip, &[(a, b)], rgb(color).stroke_width(width))?;
            }
            Shape::Arrow {
                from,
                to,
                color,
                width,
            } => {
                let color = rgb(color);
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
                let lines = [(from, to), (side(1.0), to), (side(-1.0), to)];
                draw_clipped(&mut chart, &clip, &lines, color.stroke_width(width))?;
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
        let c = rgb(d.s.color);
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

/// Draws the parts of `lines` inside `clip`.
fn draw_clipped<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    clip: &Clip,
    lines: &[(Pt, Pt)],
    style: ShapeStyle,
) -> anyhow::Result<()> {
    let parts = lines
        .iter()
        .filter_map(|&(a, b)| clip.segment(a, b))
        .map(|(a, b)| PathElement::new(vec![a, b], style));
    chart.draw_series(parts).map_err(draw_err)?;
    Ok(())
}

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

    /// A spec of one panel with a series, a histogram and shapes is drawn
    /// to a PNG (the format's signature and the canvas size in its header)
    /// and an SVG (of that size, with the title as text).
    #[test]
    fn a_spec_is_drawn_to_png_and_svg() {
        let dir = jamrec::scratch::tempdir().expect("tempdir");
        let mut series = Series::new(
            Rgb(10, 20, 30),
            Style::LinePoints {
                width: 2,
                marker: Marker::Circle,
                size: 4,
            },
            vec![(1e-5, 0.1), (1e-4, 0.2), (1e-3, 0.15)],
        );
        series.label = Some("data".into());
        series.err = Some(vec![(0.09, 0.11), (0.19, 0.21), (0.14, 0.16)]);
        let panel = Panel {
            title: "panel".into(),
            x: Axis::log("P".into()),
            y: Axis::lin("G".into()),
            series: vec![series],
            shapes: vec![Shape::VLine {
                x: 3e-4,
                color: Rgb(200, 0, 0),
                dashed: true,
            }],
            zero_line: true,
            ..Panel::default()
        };
        let spec = Spec::new("test_figure", "a title", "caption".into(), vec![panel]);
        let fig = write_spec(&spec, dir.path()).expect("drawn");
        let png = std::fs::read(&fig.png).expect("png");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let wh = |o: usize| u32::from_be_bytes([png[o], png[o + 1], png[o + 2], png[o + 3]]);
        assert_eq!((wh(16), wh(20)), (1200, 800));
        let svg = std::fs::read_to_string(&fig.svg).expect("svg");
        assert!(svg.contains("<svg") && svg.contains("width=\"1200\""));
        assert!(svg.contains("a title"));
        assert_eq!(fig.caption, "caption");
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
        let ensemble = jamrec::analysis::analyze_ensemble(inputs.runs.iter().map(|r| &r.analysis));
        let figs = write_figures(&inputs.runs, &ensemble, Path::new(&out)).expect("figures");
        for f in &figs {
            println!("{}: {}\n  {}\n", f.name, f.png.display(), f.caption);
        }
    }
}
