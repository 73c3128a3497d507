//! The Rerun sink: streams a run into a `.rrd` file, a spawned local viewer
//! or a remote viewer, so a compression can be scrubbed in the Rerun viewer.
//! It reads messages only (the simulator is no dependency): the geometry it
//! draws is `periodic`'s, the simulator's Lees-Edwards convention rewritten.
//!
//! Entity layout (2D; the 3D layout is the same with `*3D` archetypes), on
//! each accepted ladder state:
//! - `packing/particles`: one disk per particle at its position wrapped into
//!   the cell `[0, L)^d`, radius `sigma_i / 2`, coloured small (blue), large
//!   (orange) or rattler (grey);
//! - `packing/images/particles`: the periodic images of the disks that cross
//!   an edge, where they reach into the cell (up to 3 at a corner in 2D, 7
//!   in 3D); across the top and bottom edges an image is shifted by
//!   `gamma L` in `x` (Lees-Edwards, `gamma` the strain reduced to
//!   `[-1/2, 1/2)`);
//! - `packing/contacts`: one segment per backbone contact, from `i` to the
//!   nearest image of `j`, width by the contact force;
//!   `packing/images/contacts`: where a contact crosses an edge, its
//!   translates that reach into the cell (the segment from the image of `i`
//!   near `j` to `j`). With the images, the picture inside the cell is that
//!   of the infinite periodic packing (tested: `periodic`'s tests against
//!   brute force, tests/viewer/check_png.py on the viewer's own pixels);
//!   outside it only the overhangs of what crosses an edge are drawn;
//! - `packing/displacement`, `packing/images/displacement`: arrows of the
//!   non-affine displacement from the previous accepted state, at the
//!   particles and their images, scaled so the longest is half a small
//!   diameter;
//! - `packing/box`: the cell's outline, drawn over everything (in 2D the
//!   square `[0, L]^2` the picture is periodic in; in 3D the cube);
//! - `series/*`: `log10_P`, `phi`, `G`, `B`, `excess_contacts`
//!   (`N_c - N_c^0`) and `log10_lambda_min` (format 1.1: the lowest
//!   non-trivial eigenvalue of the backbone Hessian) per accepted state;
//!   `series/log10_P/predicted_event` the pressure of the next contact change
//!   predicted along the family tangent at each state; each contact change a
//!   marker at `series/log10_P/{point,jump}_change` (at `log10 P*`) and
//!   `series/excess_contacts/{point,jump}_change` (the upper end's
//!   `N_c - N_c^0`), on the state after the change. Point or jump is read
//!   from the recorded `ContactChange.cause` (the replay's kind is not in
//!   the recording): `CHANGE_CAUSE_CONTINUOUS` is a point change, every other
//!   cause (fold, unstable successor, collapse, rejamming, relaxed,
//!   coexisting, and unspecified, as in the reference protocol and files
//!   before 1.3) a jump. `series/step_log10_P`: `log10 P` of every
//!   compression step, on the `step` timeline only;
//! - `log`: one text line per contact change (with its cause) and per run end.
//!
//! Only ladder states are drawn and plotted (seed, switch and bracket states
//! are in the recording, not on the state timeline).
//!
//! Timelines: `state` (accepted ladder states, 0, 1, ...) and `step` (the
//! compression-step clock, every step). The default blueprint (`blueprint`)
//! puts the packing beside six series panels, one per series above with its
//! markers, and selects the `state` timeline, so the panels show the whole
//! run state by state; the `step` timeline keeps the full detail.

mod blueprint;
mod periodic;
mod scene;

use std::path::PathBuf;

use jamrec_msg::msg;
use jamrec_msg::record::{Message, RecordError, Sink};

use scene::Scene;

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
    /// The last accepted state drawn: its index, step and picture.
    last: Option<(u64, u64, Scene)>,
}

fn rerr(e: impl std::fmt::Display) -> RecordError {
    RecordError::Rerun {
        reason: e.to_string(),
    }
}

/// `[x, y]` of a point, in the viewer's `f32`.
fn xy(p: &periodic::Point) -> [f32; 2] {
    [p[0] as f32, p[1] as f32]
}

/// `[x, y, z]` of a point, in the viewer's `f32`.
fn xyz(p: &periodic::Point) -> [f32; 3] {
    p.map(|c| c as f32)
}

impl RerunSink {
    /// A sink for a run in `dim` dimensions.
    pub fn new(
        targets: &RerunTargets,
        dim: usize,
        application: &'static str,
    ) -> Result<Self, RecordError> {
        use rerun::sink::{FileSink, GrpcSink, LogSink};
        let builder = rerun::RecordingStreamBuilder::new(application)
            .with_blueprint(blueprint::blueprint(dim));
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
            last: None,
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

    /// Puts what follows on accepted state `k`: the `state` timeline at `k`
    /// and, when `k` is the last state drawn, the `step` timeline at its step.
    fn at_state(&self, k: u64) {
        self.rec.set_time_sequence("state", k as i64);
        if let Some((index, step, _)) = &self.last
            && *index == k
        {
            self.rec.set_time_sequence("step", *step as i64);
        }
    }

    fn log_state(&mut self, s: &msg::PackingState) -> Result<(), RecordError> {
        let scene = Scene::new(s, self.dim, self.alpha);
        self.last = Some((s.state_index, s.step, scene));
        self.at_state(s.state_index);
        self.log_scene()?;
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

    /// The particles, their images, the contacts and their translates, and
    /// the cell of the last state. The image entities are logged even when
    /// empty, so that a state without images clears the previous state's.
    fn log_scene(&self) -> Result<(), RecordError> {
        let Some((_, _, sc)) = &self.last else {
            return Ok(());
        };
        let image_radii: Vec<f32> = sc.image_of.iter().map(|&i| sc.radii[i]).collect();
        let image_colors: Vec<rerun::Color> = sc.image_of.iter().map(|&i| sc.colors[i]).collect();
        let image_widths: Vec<f32> = sc.segment_image_of.iter().map(|&k| sc.widths[k]).collect();
        let l = sc.cell.box_len as f32;
        type Layer = Box<dyn rerun::AsComponents>;
        type PointsOf<'a> =
            Box<dyn Fn(&[periodic::Point], Vec<f32>, Vec<rerun::Color>) -> Layer + 'a>;
        type StripsOf<'a> = Box<dyn Fn(&[[periodic::Point; 2]], Vec<f32>) -> Layer + 'a>;
        let (points, strips, frame): (PointsOf<'_>, StripsOf<'_>, Layer) = if self.dim == 3 {
            (
                Box::new(|c, r, col| {
                    Box::new(
                        rerun::Points3D::new(c.iter().map(xyz))
                            .with_radii(r)
                            .with_colors(col),
                    )
                }),
                Box::new(|s, w| {
                    Box::new(
                        rerun::LineStrips3D::new(s.iter().map(|s| s.map(|p| xyz(&p))))
                            .with_radii(w)
                            .with_colors([scene::RED]),
                    )
                }),
                Box::new(
                    rerun::Boxes3D::from_mins_and_sizes([[0.0f32; 3]], [[l, l, l]])
                        .with_colors([scene::FRAME]),
                ),
            )
        } else {
            // The Lees-Edwards cell [0, L)^2, over everything: inside it the
            // picture is periodic (the image across the top and bottom edges
            // is shifted by gamma L in x).
            let outline = vec![[0.0, 0.0], [l, 0.0], [l, l], [0.0, l], [0.0, 0.0]];
            (
                Box::new(|c, r, col| {
                    Box::new(
                        rerun::Points2D::new(c.iter().map(xy))
                            .with_radii(r)
                            .with_colors(col),
                    )
                }),
                // Above the disks (default draw order 30), so the network shows.
                Box::new(|s, w| {
                    Box::new(
                        rerun::LineStrips2D::new(s.iter().map(|s| s.map(|p| xy(&p))))
                            .with_radii(w)
                            .with_colors([scene::RED])
                            .with_draw_order(40.0),
                    )
                }),
                Box::new(
                    rerun::LineStrips2D::new([outline])
                        .with_colors([scene::FRAME])
                        .with_radii([0.02])
                        .with_draw_order(50.0),
                ),
            )
        };
        let entities: [(&str, Layer); 5] = [
            (
                "packing/particles",
                points(&sc.centres, sc.radii.clone(), sc.colors.clone()),
            ),
            (
                "packing/images/particles",
                points(&sc.image_centres, image_radii, image_colors),
            ),
            ("packing/contacts", strips(&sc.segments, sc.widths.clone())),
            (
                "packing/images/contacts",
                strips(&sc.segment_images, image_widths),
            ),
            ("packing/box", frame),
        ];
        for (entity, archetype) in entities {
            self.rec.log(entity, archetype.as_ref()).map_err(rerr)?;
        }
        Ok(())
    }

    fn log_displacement(&self, m: &msg::DisplacementField) -> Result<(), RecordError> {
        let Some((index, _, sc)) = &self.last else {
            return Ok(());
        };
        if *index != m.state_index
            || m.nonaffine_displacement.len() != self.dim * sc.centres.len()
            || m.max_nonaffine_displacement <= 0.0
        {
            return Ok(());
        }
        self.at_state(m.state_index);
        // The longest arrow is half a small diameter.
        let scale = 0.5 / m.max_nonaffine_displacement;
        let u: Vec<f64> = m.nonaffine_displacement.iter().map(|x| x * scale).collect();
        let (origins, vectors) = sc.arrows(&u);
        let n = sc.centres.len();
        let green = scene::rgb(20, 150, 60);
        for (entity, range) in [
            ("packing/displacement", 0..n),
            ("packing/images/displacement", n..origins.len()),
        ] {
            let (o, v) = (&origins[range.clone()], &vectors[range]);
            if self.dim == 3 {
                self.rec
                    .log(
                        entity,
                        &rerun::Arrows3D::from_vectors(v.iter().map(xyz))
                            .with_origins(o.iter().map(xyz))
                            .with_colors([green]),
                    )
                    .map_err(rerr)?;
            } else {
                self.rec
                    .log(
                        entity,
                        &rerun::Arrows2D::from_vectors(v.iter().map(xy))
                            .with_origins(o.iter().map(xy))
                            .with_colors([green])
                            .with_draw_order(45.0),
                    )
                    .map_err(rerr)?;
            }
        }
        Ok(())
    }

    /// A contact change: a line in the log and a marker in the `log10 P`
    /// and `N_c - N_c^0` panels, on the state after the change (`state`
    /// timeline) and the step of its upper end (`step` timeline). The
    /// marker's colour is the recorded cause's: `CHANGE_CAUSE_CONTINUOUS` a
    /// point change, any other (a fold, an unstable successor, ..., or
    /// unspecified) a jump.
    fn log_change(&self, c: &msg::ContactChange) -> Result<(), RecordError> {
        self.rec.set_time_sequence("state", c.to_state_index as i64);
        if let Some(u) = &c.upper {
            self.rec.set_time_sequence("step", u.step as i64);
        }
        let kind = if c.cause == msg::ChangeCause::Continuous as i32 {
            "point"
        } else {
            "jump"
        };
        let text = format!(
            "contact change {} ({kind}, cause {}) between states {} and {}: +{} -{} contacts, P* in [{:.6e}, {:.6e}], max displacement {:.3e}",
            c.change_index,
            msg::ChangeCause::try_from(c.cause).map_or("unknown", |k| k.as_str_name()),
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
        let p_star = if c.pressure_star > 0.0 {
            c.pressure_star
        } else {
            c.lower.as_ref().map_or(f64::NAN, |s| s.pressure)
        };
        if p_star > 0.0 {
            self.scalar(&format!("log10_P/{kind}_change"), p_star.log10())?;
        }
        if let Some(u) = &c.upper {
            self.scalar(
                &format!("excess_contacts/{kind}_change"),
                f64::from(u.excess_contacts),
            )?;
        }
        // Back on the last state drawn, for whatever belongs to it.
        if let Some((k, _, _)) = &self.last {
            self.at_state(*k);
        }
        Ok(())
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
                // A step is no accepted state: off the state timeline.
                self.rec.disable_timeline("state");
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
                self.at_state(m.state_index);
                self.scalar("G", m.g)?;
                self.scalar("B", m.bulk)?;
            }
            Message::Displacement(m) => self.log_displacement(m)?,
            Message::Change(c) => self.log_change(c)?,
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
