//! The Rerun sink: streams a run into a `.rrd` file, a spawned local viewer
//! or a remote viewer, so a compression can be scrubbed in the Rerun viewer.
//!
//! Entity layout (2D; the 3D layout is the same with `*3D` archetypes):
//! - `packing/particles`: disks at their wrapped positions, radius
//!   `sigma_i / 2`, coloured small (blue), large (orange) or rattler (grey);
//! - `packing/contacts`: one segment per backbone contact, from particle `i`
//!   to the nearest image of `j`, width proportional to the contact force;
//! - `packing/displacement`: arrows of the non-affine displacement from the
//!   previous accepted state, scaled so the longest is half a small diameter;
//! - `packing/box`: the periodic box outline;
//! - `series/*`: `log10 P`, `phi`, `G`, `B`, `N_c - N_c^0` and (format 1.1)
//!   `log10 lambda_min`, the lowest non-trivial Hessian eigenvalue, per
//!   accepted state, and `log10 P` of every compression step;
//!   `series/log10_P/predicted_event` is the pressure of the next contact
//!   change predicted along the family tangent at each state and
//!   `series/log10_P/event` the located `P*` of each change, drawn in the
//!   `log10 P` plot;
//! - `log`: one text line per contact change and per run end.
//!
//! Timelines: `step` (the compression-step clock) and `state` (accepted
//! ladder states). A blueprint lays out the spatial view beside the plots.

use std::path::PathBuf;

use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, TimeSeriesView, Vertical,
};

use jamrec_msg::msg;
use jamrec_msg::record::{Message, RecordError, Sink};

/// Where the Rerun stream goes.
#[derive(Clone, Debug, Default)]
pub struct RerunTargets {
    /// Write an `.rrd` file.
    pub save: Option<PathBuf>,
    /// Spawn a local viewer (needs the `rerun` binary on PATH).
    pub spawn: bool,
    /// Connect to a viewer at this URL (`rerun+http://HOST:PORT/proxy`).
    pub connect: Option<String>,
}

impl RerunTargets {
    /// Whether any target is set.
    #[must_use]
    pub fn any(&self) -> bool {
        self.save.is_some() || self.spawn || self.connect.is_some()
    }
}

/// Streams messages into Rerun.
pub struct RerunSink {
    rec: rerun::RecordingStream,
    dim: usize,
    alpha: f64,
    last_positions: Vec<f64>,
    last_box: f64,
    last_strain: f64,
}

fn rerr(e: impl std::fmt::Display) -> RecordError {
    RecordError::Rerun {
        reason: e.to_string(),
    }
}

/// The layout: the particles on the left, the series stacked on the right.
fn blueprint(dim: usize) -> Blueprint {
    let spatial = if dim == 3 {
        ContainerLike::from(Spatial3DView::new("packing").with_origin("/packing"))
    } else {
        ContainerLike::from(Spatial2DView::new("packing").with_origin("/packing"))
    };
    let series = [
        "log10_P",
        "phi",
        "G",
        "B",
        "excess_contacts",
        "log10_lambda_min",
    ]
    .map(|name| {
        ContainerLike::from(TimeSeriesView::new(name).with_origin(format!("/series/{name}")))
    });
    Blueprint::new(
        Horizontal::new(vec![spatial, ContainerLike::from(Vertical::new(series))])
            .with_column_shares([3.0, 2.0]),
    )
    .with_auto_views(false)
}

impl RerunSink {
    /// A sink for a run in `dim` dimensions.
    pub fn new(
        targets: &RerunTargets,
        dim: usize,
        application: &'static str,
    ) -> Result<Self, RecordError> {
        use rerun::sink::{FileSink, GrpcSink, LogSink};
        let builder =
            rerun::RecordingStreamBuilder::new(application).with_blueprint(blueprint(dim));
        let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
        if let Some(path) = &targets.save {
            sinks.push(Box::new(FileSink::new(path.clone()).map_err(rerr)?));
        }
        if targets.spawn {
            let opts = rerun::SpawnOptions {
                wait_for_bind: true,
                ..Default::default()
            };
            let info = rerun::spawn(&opts).map_err(|e| RecordError::Rerun {
                reason: format!(
                    "cannot spawn the rerun viewer: {}",
                    e.to_string().lines().next().unwrap_or("")
                ),
            })?;
            let uri = format!("rerun+http://127.0.0.1:{}/proxy", info.port);
            sinks.push(Box::new(GrpcSink::new(uri.parse().map_err(rerr)?)));
        }
        if let Some(url) = &targets.connect {
            let uri = url.parse().map_err(|e| RecordError::Rerun {
                reason: format!("bad viewer url {url}: {e}"),
            })?;
            sinks.push(Box::new(GrpcSink::new(uri)));
        }
        let rec = builder.set_sinks(sinks).map_err(rerr)?;
        Ok(Self {
            rec,
            dim,
            alpha: 2.0,
            last_positions: Vec::new(),
            last_box: 0.0,
            last_strain: 0.0,
        })
    }

    fn scalar(&self, name: &str, v: f64) -> Result<(), RecordError> {
        if v.is_finite() {
            self.rec
                .log(format!("series/{name}"), &rerun::Scalars::single(v))
                .map_err(rerr)?;
        }
        Ok(())
    }

    /// Lees-Edwards wrap of a position into the primary cell.
    fn wrap(&self, x: &[f64]) -> [f64; 3] {
        let (l, g) = (self.last_box, self.last_strain - self.last_strain.round());
        let mut p = [x[0], x[1], if self.dim == 3 { x[2] } else { 0.0 }];
        let ny = (p[1] / l).floor();
        p[1] -= ny * l;
        p[0] -= ny * g * l;
        p[0] -= l * (p[0] / l).floor();
        p[2] -= l * (p[2] / l).floor();
        p
    }

    /// Minimum-image separation `x_i - x_j`.
    fn min_image(&self, mut d: [f64; 3]) -> [f64; 3] {
        let (l, g) = (self.last_box, self.last_strain - self.last_strain.round());
        let n = (d[1] / l).round();
        d[1] -= n * l;
        d[0] -= n * g * l;
        d[0] -= l * (d[0] / l).round();
        d[2] -= l * (d[2] / l).round();
        d
    }

    fn log_state(&mut self, s: &msg::PackingState) -> Result<(), RecordError> {
        let d = self.dim;
        self.last_box = s.box_len;
        self.last_strain = s.strain;
        self.last_positions = s.positions.clone();
        self.rec.set_time_sequence("state", s.state_index as i64);
        self.rec.set_time_sequence("step", s.step as i64);
        let n = s.diameters.len();
        let mut rattler = vec![false; n];
        for &r in &s.rattlers {
            if let Some(x) = rattler.get_mut(r as usize) {
                *x = true;
            }
        }
        let small = s.diameters.iter().copied().fold(f64::INFINITY, f64::min);
        let colors: Vec<rerun::Color> = (0..n)
            .map(|i| {
                if rattler[i] {
                    rerun::Color::from_rgb(160, 160, 160)
                } else if s.diameters[i] <= small * 1.0001 {
                    rerun::Color::from_rgb(66, 133, 244)
                } else {
                    rerun::Color::from_rgb(244, 160, 0)
                }
            })
            .collect();
        let pos: Vec<[f64; 3]> = s.positions.chunks(d).map(|x| self.wrap(x)).collect();
        let radii: Vec<f32> = s.diameters.iter().map(|&x| (0.5 * x) as f32).collect();
        // Contacts: segment from i to the nearest image of j; width by force.
        let mut segs = Vec::with_capacity(s.contact_i.len());
        let mut forces = Vec::with_capacity(s.contact_i.len());
        for (&i, &j) in s.contact_i.iter().zip(&s.contact_j) {
            let (i, j) = (i as usize, j as usize);
            if i >= n || j >= n {
                continue;
            }
            let sep = self.min_image([
                pos[i][0] - pos[j][0],
                pos[i][1] - pos[j][1],
                pos[i][2] - pos[j][2],
            ]);
            let r = (sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2]).sqrt();
            let sigma = 0.5 * (s.diameters[i] + s.diameters[j]);
            let overlap = (1.0 - r / sigma).max(0.0);
            forces.push(overlap.powf(self.alpha - 1.0) / sigma);
            segs.push([
                pos[i],
                [pos[i][0] - sep[0], pos[i][1] - sep[1], pos[i][2] - sep[2]],
            ]);
        }
        let fmax = forces
            .iter()
            .copied()
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        let widths: Vec<f32> = forces
            .iter()
            .map(|f| (0.02 + 0.13 * f / fmax) as f32)
            .collect();
        let red = rerun::Color::from_rgb(200, 30, 30);
        let l = s.box_len as f32;
        if d == 3 {
            let p3: Vec<[f32; 3]> = pos.iter().map(|p| p.map(|x| x as f32)).collect();
            self.rec
                .log(
                    "packing/particles",
                    &rerun::Points3D::new(p3)
                        .with_radii(radii)
                        .with_colors(colors),
                )
                .map_err(rerr)?;
            let s3: Vec<[[f32; 3]; 2]> = segs
                .iter()
                .map(|s| s.map(|p| p.map(|x| x as f32)))
                .collect();
            self.rec
                .log(
                    "packing/contacts",
                    &rerun::LineStrips3D::new(s3)
                        .with_radii(widths)
                        .with_colors([red]),
                )
                .map_err(rerr)?;
            self.rec
                .log(
                    "packing/box",
                    &rerun::Boxes3D::from_mins_and_sizes([[0.0f32; 3]], [[l, l, l]]),
                )
                .map_err(rerr)?;
        } else {
            let p2: Vec<[f32; 2]> = pos.iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
            self.rec
                .log(
                    "packing/particles",
                    &rerun::Points2D::new(p2)
                        .with_radii(radii)
                        .with_colors(colors),
                )
                .map_err(rerr)?;
            let s2: Vec<[[f32; 2]; 2]> = segs
                .iter()
                .map(|s| s.map(|p| [p[0] as f32, p[1] as f32]))
                .collect();
            self.rec
                .log(
                    "packing/contacts",
                    // Above the disks (default draw order 30), so the network shows.
                    &rerun::LineStrips2D::new(s2)
                        .with_radii(widths)
                        .with_colors([red])
                        .with_draw_order(40.0),
                )
                .map_err(rerr)?;
            // The sheared cell: a parallelogram with the Lees-Edwards offset.
            let off = (s.strain - s.strain.round()) as f32 * l;
            let outline = vec![[0.0, 0.0], [l, 0.0], [l + off, l], [off, l], [0.0, 0.0]];
            self.rec
                .log(
                    "packing/box",
                    &rerun::LineStrips2D::new([outline])
                        .with_colors([rerun::Color::from_rgb(90, 90, 90)])
                        .with_radii([0.03]),
                )
                .map_err(rerr)?;
        }
        self.scalar("log10_P", s.pressure.log10())?;
        self.scalar("phi", s.phi)?;
        // Soft modes (format 1.1): the lowest Hessian eigenvalue and the
        // predicted pressure of the next contact change.
        if s.lambda_min > 0.0 {
            self.scalar("log10_lambda_min", s.lambda_min.log10())?;
        }
        if s.next_event_pressure > 0.0 && s.next_event_pressure.is_finite() {
            self.scalar("log10_P/predicted_event", s.next_event_pressure.log10())?;
        }
        self.scalar("excess_contacts", f64::from(s.excess_contacts))
    }

    fn log_displacement(&self, m: &msg::DisplacementField) -> Result<(), RecordError> {
        let d = self.dim;
        if self.last_positions.len() != m.nonaffine_displacement.len()
            || m.max_nonaffine_displacement <= 0.0
        {
            return Ok(());
        }
        let scale = 0.5 / m.max_nonaffine_displacement;
        let origins: Vec<[f64; 3]> = self
            .last_positions
            .chunks(d)
            .map(|x| self.wrap(x))
            .collect();
        let vecs: Vec<[f32; 3]> = m
            .nonaffine_displacement
            .chunks(d)
            .map(|u| {
                [
                    (u[0] * scale) as f32,
                    (u[1] * scale) as f32,
                    if d == 3 { (u[2] * scale) as f32 } else { 0.0 },
                ]
            })
            .collect();
        let green = rerun::Color::from_rgb(20, 150, 60);
        if d == 3 {
            let o: Vec<[f32; 3]> = origins.iter().map(|p| p.map(|x| x as f32)).collect();
            self.rec
                .log(
                    "packing/displacement",
                    &rerun::Arrows3D::from_vectors(vecs)
                        .with_origins(o)
                        .with_colors([green]),
                )
                .map_err(rerr)
        } else {
            let o: Vec<[f32; 2]> = origins.iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
            let v: Vec<[f32; 2]> = vecs.iter().map(|v| [v[0], v[1]]).collect();
            self.rec
                .log(
                    "packing/displacement",
                    &rerun::Arrows2D::from_vectors(v)
                        .with_origins(o)
                        .with_colors([green])
                        .with_draw_order(45.0),
                )
                .map_err(rerr)
        }
    }
}

impl Sink for RerunSink {
    fn emit(&mut self, message: &Message) -> Result<(), RecordError> {
        match message {
            Message::Header(h) => {
                self.alpha = h.alpha;
                let text = format!(
                    "# jamrec run {}\n\n{}D, N = {}, alpha = {}, seed {}, P from {:e} to {:e}, {} targets per decade, zeta = {:e}\n",
                    h.run_id,
                    h.dim,
                    h.n,
                    h.alpha,
                    h.seed,
                    h.pressure_min,
                    h.pressure_max,
                    h.per_decade,
                    h.zeta
                );
                self.rec
                    .log_static("run", &rerun::TextDocument::from_markdown(text))
                    .map_err(rerr)?;
            }
            Message::Step(s) => {
                self.rec.set_time_sequence("step", s.step as i64);
                if s.pressure > 0.0 {
                    self.rec
                        .log(
                            "series/step_log10_P",
                            &rerun::Scalars::single(s.pressure.log10()),
                        )
                        .map_err(rerr)?;
                }
            }
            // The state timeline is the ladder's (the seed's and the
            // switched state's are in the recording, not on it).
            Message::State(s) if s.phase == msg::Phase::Ladder as i32 => self.log_state(s)?,
            Message::Moduli(m) if m.phase == msg::Phase::Ladder as i32 => {
                self.scalar("G", m.g)?;
                self.scalar("B", m.bulk)?;
            }
            Message::Displacement(m) => self.log_displacement(m)?,
            Message::Change(c) => {
                let text = format!(
                    "contact change {} between states {} and {}: +{} -{} contacts, P* in [{:.6e}, {:.6e}], max displacement {:.3e}",
                    c.change_index,
                    c.from_state_index,
                    c.to_state_index,
                    c.added_i.len(),
                    c.removed_i.len(),
                    c.lower.as_ref().map_or(f64::NAN, |s| s.pressure),
                    c.upper.as_ref().map_or(f64::NAN, |s| s.pressure),
                    c.max_nonaffine_displacement
                );
                self.rec
                    .log("log", &rerun::TextLog::new(text))
                    .map_err(rerr)?;
                if c.pressure_star > 0.0 {
                    self.scalar("log10_P/event", c.pressure_star.log10())?;
                }
            }
            Message::End(e) => {
                let text = format!(
                    "run end: status {}, {} states, {} changes {}",
                    e.status, e.n_states, e.n_changes, e.message
                );
                self.rec
                    .log("log", &rerun::TextLog::new(text))
                    .map_err(rerr)?;
            }
            _ => {}
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.rec.flush_blocking().map_err(rerr)
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        self.rec.flush_blocking().map_err(rerr)?;
        self.rec.finalize_deferred_sinks();
        Ok(())
    }
}
