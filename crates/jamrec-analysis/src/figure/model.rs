//! The plot description: figures as panels of series, histograms and
//! shapes in data coordinates, independent of any drawing library.

/// A point in data coordinates.
pub type Pt = (f64, f64);

/// A colour, 8 bits per channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

/// Black.
pub const BLACK: Rgb = Rgb(0, 0, 0);

/// Linear or logarithmic (base 10) axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// Linear.
    Lin,
    /// Logarithmic, base 10.
    Log,
}

/// One axis: label, scale and optionally a fixed range (in data units).
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// The label, with units.
    pub label: String,
    /// Linear or logarithmic.
    pub scale: Scale,
    /// A fixed range, else one fitted to the data.
    pub fixed: Option<(f64, f64)>,
    /// Integer ticks only (counts).
    pub integer: bool,
}

impl Axis {
    /// A linear axis.
    #[must_use]
    pub fn lin(label: String) -> Self {
        Self {
            label,
            scale: Scale::Lin,
            fixed: None,
            integer: false,
        }
    }

    /// A logarithmic axis.
    #[must_use]
    pub fn log(label: String) -> Self {
        Self {
            label,
            scale: Scale::Log,
            fixed: None,
            integer: false,
        }
    }

    /// A linear axis of counts.
    #[must_use]
    pub fn count(label: String) -> Self {
        Self {
            integer: true,
            ..Self::lin(label)
        }
    }

    /// Data to drawing coordinate (`log10` on log axes); `None` where it
    /// cannot be placed.
    #[must_use]
    pub fn fwd(&self, v: f64) -> Option<f64> {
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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    /// A disk.
    Circle,
    /// A triangle, point up.
    Triangle,
    /// A square.
    Square,
}

/// How a series is drawn (widths and sizes in pixels).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A solid line.
    Line {
        /// Width.
        width: u32,
    },
    /// A dashed line.
    Dashed {
        /// Width.
        width: u32,
    },
    /// Markers only.
    Points {
        /// Marker.
        marker: Marker,
        /// Size.
        size: u32,
        /// Filled, else outlined.
        filled: bool,
    },
    /// A solid line with filled markers.
    LinePoints {
        /// Line width.
        width: u32,
        /// Marker.
        marker: Marker,
        /// Marker size.
        size: u32,
    },
}

/// A data series.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend entry (none: not in the legend).
    pub label: Option<String>,
    /// Colour.
    pub color: Rgb,
    /// How it is drawn.
    pub style: Style,
    /// The points, in data coordinates.
    pub pts: Vec<Pt>,
    /// `(low, high)` of a vertical error bar per point.
    pub err: Option<Vec<(f64, f64)>>,
}

impl Series {
    /// A series without label and error bars.
    #[must_use]
    pub fn new(color: Rgb, style: Style, pts: Vec<Pt>) -> Self {
        Self {
            label: None,
            color,
            style,
            pts,
            err: None,
        }
    }
}

/// Histogram bars of one group.
#[derive(Clone, Debug, PartialEq)]
pub struct Hist {
    /// Legend entry.
    pub label: Option<String>,
    /// Colour.
    pub color: Rgb,
    /// Bars `(x_low, x_high, count)`.
    pub bars: Vec<(f64, f64, f64)>,
}

/// Geometric shapes in data coordinates (linear axes), clipped to the panel.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// A filled disk (with a darker rim).
    Disk {
        /// Centre.
        c: Pt,
        /// Radius.
        r: f64,
        /// Fill colour.
        fill: Rgb,
    },
    /// A line segment.
    Segment {
        /// One end.
        a: Pt,
        /// The other end.
        b: Pt,
        /// Colour.
        color: Rgb,
        /// Width in pixels.
        width: u32,
    },
    /// An arrow.
    Arrow {
        /// Tail.
        from: Pt,
        /// Head.
        to: Pt,
        /// Colour.
        color: Rgb,
        /// Width in pixels.
        width: u32,
    },
    /// A rectangle's outline (the box).
    Outline {
        /// Lower corner.
        lo: Pt,
        /// Upper corner.
        hi: Pt,
    },
    /// A vertical line over the whole y range.
    VLine {
        /// Where.
        x: f64,
        /// Colour.
        color: Rgb,
        /// Dashed, else solid.
        dashed: bool,
    },
}

/// One panel of a figure.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Panel {
    /// Title.
    pub title: String,
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
    /// Data series.
    pub series: Vec<Series>,
    /// Histograms.
    pub hists: Vec<Hist>,
    /// Shapes.
    pub shapes: Vec<Shape>,
    /// Draw `y = 0` (and include it in the range) on a linear y axis.
    pub zero_line: bool,
    /// One data unit is as long in x as in y.
    pub equal_aspect: bool,
}

/// A figure: title, optional subtitle, panels in a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    /// File stem, e.g. `g_vs_p_isostatic`.
    pub name: String,
    /// Title drawn on the figure.
    pub title: String,
    /// A second title line.
    pub subtitle: Option<String>,
    /// What the figure shows and which data went into it.
    pub caption: String,
    /// The panels, row by row.
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub cols: usize,
    /// Canvas size in pixels, else [`Spec::pixels`]'s default.
    pub size: Option<(u32, u32)>,
}

impl Spec {
    /// A figure of `panels`, two per row when there are several.
    #[must_use]
    pub fn new(name: &str, title: &str, caption: String, panels: Vec<Panel>) -> Self {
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

    /// With `cols` panels per row.
    #[must_use]
    pub fn cols(mut self, cols: usize) -> Self {
        self.cols = cols.max(1);
        self
    }

    /// With a canvas of `w` x `h` pixels.
    #[must_use]
    pub fn size(mut self, w: u32, h: u32) -> Self {
        self.size = Some((w, h));
        self
    }

    /// With a subtitle.
    #[must_use]
    pub fn subtitle(mut self, s: &str) -> Self {
        self.subtitle = Some(s.into());
        self
    }

    /// Grid rows.
    #[must_use]
    pub fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.cols).max(1)
    }

    /// Canvas size in pixels: 1200 x 800 for one panel, about 850 x 700 per
    /// panel otherwise.
    #[must_use]
    pub fn pixels(&self) -> (u32, u32) {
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
