//! `jamrec export RUN.mcap --format extxyz --out F [--state K | --all]`:
//! ladder states of a recording as extended XYZ frames, for ASE, OVITO and
//! VMD.
//!
//! Each frame holds:
//! - `Lattice`: the Lees-Edwards box as a sheared cell, `a = (L, 0, 0)`,
//!   `b = (gamma L, L, 0)`, `c = (0, 0, L)`; a 2D packing lies in the plane
//!   z = 0 with `c = (0, 0, L)` and `pbc="T T F"`;
//! - `Properties`: `species` (element symbols stand for the two sizes, as
//!   the frame's `species_note` says: ASE accepts only elements), `type` (0
//!   small, 1 large), `pos` as recorded (unwrapped), `radius` (OVITO sizes
//!   particles by it) and `diameter`, `rattler` (T/F), `force` (the net force
//!   on each particle, recomputed from the recorded positions with the run's
//!   potential), `nonaffine` (the non-affine displacement since the previous
//!   ladder state, from the recording's `DisplacementField`; zero on the
//!   first state);
//! - in the frame's info: `pressure`, `phi`, `G`, `B`, `excess_contacts`
//!   (`N_c - N_c^0`), `state_index`, `target_pressure`, `strain`, `alpha`
//!   and `run_id`.
//!
//! Numbers are written with 17 significant digits, so they read back to the
//! recorded doubles. Bad input is one line: an unreadable file, a file that
//! is not a recording, a state that is not in it or an existing output
//! without `--force` exit 2, a damaged recording exits 3 (as `inspect`); a
//! crashed run's `.partial` is exported up to its last complete state. The
//! output is written to a temporary file beside `F` and renamed, so nothing
//! half-written is left.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use jamrec::energy::{ForceField, PowerLaw};
use jamrec::msg;
use jamrec::record::{Message, read_recording};
use jamrec::space::{NeighborParams, Packing, SimBox, Vector};

use crate::Failure;

/// Output formats of `jamrec export`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// Extended XYZ (ASE, OVITO, VMD): one frame per ladder state.
    Extxyz,
}

/// Flags of `jamrec export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The recording (.mcap; a crashed run's .partial is read up to its
    /// last complete state)
    recording: PathBuf,
    /// Output format
    #[arg(long, value_enum, default_value = "extxyz")]
    format: Format,
    /// Output file
    #[arg(long)]
    out: PathBuf,
    /// Export only ladder state K (its state_index) [default: every ladder state]
    #[arg(long, conflicts_with = "all")]
    state: Option<u64>,
    /// Export every ladder state (the default)
    #[arg(long)]
    all: bool,
    /// Overwrite an existing output file
    #[arg(long)]
    force: bool,
}

/// One ladder state with what a frame needs from the recording.
struct Frame<'a> {
    state: &'a msg::PackingState,
    moduli: Option<&'a msg::Moduli>,
    nonaffine: Option<&'a [f64]>,
}

pub fn run(args: ExportArgs) -> Result<(), Failure> {
    let rec = read_recording(&args.recording).map_err(Failure::input)?;
    if rec.is_damaged() {
        return Err(Failure::damaged(anyhow::anyhow!(
            "{} is damaged: {}",
            args.recording.display(),
            rec.damage.as_deref().unwrap_or("unreadable")
        )));
    }
    let header = rec.header().ok_or_else(|| {
        Failure::input(anyhow::anyhow!(
            "{} has no run header: not a jamrec recording of a run",
            args.recording.display()
        ))
    })?;
    if args.out.exists() && !args.force {
        return Err(Failure::input(anyhow::anyhow!(
            "{} exists (use --force to overwrite)",
            args.out.display()
        )));
    }
    let frames = frames(&rec.messages);
    let chosen: Vec<&Frame<'_>> = match args.state {
        Some(k) => {
            let f = frames
                .iter()
                .find(|f| f.state.state_index == k)
                .ok_or_else(|| {
                    Failure::input(anyhow::anyhow!(
                        "{} has no ladder state {k} (it has {} ladder states{})",
                        args.recording.display(),
                        frames.len(),
                        frames
                            .last()
                            .map_or(String::new(), |f| format!(", 0 to {}", f.state.state_index))
                    ))
                })?;
            vec![f]
        }
        None => frames.iter().collect(),
    };
    if chosen.is_empty() {
        return Err(Failure::input(anyhow::anyhow!(
            "{} has no ladder state to export",
            args.recording.display()
        )));
    }
    let mut text = String::new();
    for f in &chosen {
        extxyz_frame(&mut text, header, f).map_err(Failure::input)?;
    }
    write_atomically(&args.out, text.as_bytes()).map_err(Failure::run)?;
    crate::print_out(&format!(
        "{}: {} frame{} ({} particles each)\n",
        args.out.display(),
        chosen.len(),
        if chosen.len() == 1 { "" } else { "s" },
        header.n
    ))
}

/// The ladder states in order, each with its moduli and displacement field.
fn frames(messages: &[Message]) -> Vec<Frame<'_>> {
    let ladder = msg::Phase::Ladder as i32;
    let mut out: Vec<Frame<'_>> = Vec::new();
    for m in messages {
        match m {
            Message::State(s) if s.phase == ladder => out.push(Frame {
                state: s,
                moduli: None,
                nonaffine: None,
            }),
            Message::Moduli(md) if md.phase == ladder => {
                if let Some(f) = out
                    .iter_mut()
                    .rev()
                    .find(|f| f.state.state_index == md.state_index)
                {
                    f.moduli = Some(md);
                }
            }
            Message::Displacement(d) => {
                if let Some(f) = out
                    .iter_mut()
                    .rev()
                    .find(|f| f.state.state_index == d.state_index)
                {
                    f.nonaffine = Some(&d.nonaffine_displacement);
                }
            }
            _ => {}
        }
    }
    out
}

/// Net forces on every particle, from the recorded positions with the
/// run's potential (flattened, `dim` per particle).
fn forces(s: &msg::PackingState, alpha: f64) -> anyhow::Result<Vec<f64>> {
    fn of<const D: usize>(s: &msg::PackingState, potential: PowerLaw) -> Vec<f64> {
        let packing = Packing::<D> {
            positions: s
                .positions
                .chunks_exact(D)
                .map(|x| Vector::<D>::from_fn(|a, _| x[a]))
                .collect(),
            diameters: s.diameters.clone(),
            sim_box: SimBox {
                box_len: s.box_len,
                strain: s.strain,
            },
        };
        let cutoff = packing.max_diameter();
        let mut field = ForceField::<D>::new(potential, cutoff, NeighborParams::default());
        let mut f = vec![Vector::<D>::zeros(); packing.len()];
        field.energy_forces(&packing, &mut f);
        f.iter().flat_map(|v| v.iter().copied()).collect()
    }
    let potential = PowerLaw::new(alpha)
        .ok_or_else(|| anyhow::anyhow!("the recording's alpha {alpha} is not a valid exponent"))?;
    match s.dim {
        2 => Ok(of::<2>(s, potential)),
        3 => Ok(of::<3>(s, potential)),
        d => anyhow::bail!("state {} has dimension {d}", s.state_index),
    }
}

/// Appends one extended XYZ frame.
fn extxyz_frame(o: &mut String, h: &msg::RunHeader, f: &Frame<'_>) -> anyhow::Result<()> {
    let s = f.state;
    let d = s.dim as usize;
    let n = s.diameters.len();
    anyhow::ensure!(
        (d == 2 || d == 3) && s.positions.len() == n * d,
        "state {} has {} coordinates for {n} particles in {d}D",
        s.state_index,
        s.positions.len()
    );
    let force = forces(s, h.alpha)?;
    let l = s.box_len;
    let small = s.diameters.iter().copied().fold(f64::INFINITY, f64::min);
    let large = s.diameters.iter().copied().fold(0.0, f64::max);
    let g = f.moduli.map_or(f64::NAN, |m| m.g);
    let b = f.moduli.map_or(f64::NAN, |m| m.bulk);
    let _ = writeln!(o, "{n}");
    let _ = writeln!(
        o,
        "Lattice=\"{} 0 0 {} {} 0 0 0 {}\" Properties=species:S:1:pos:R:3:type:I:1:radius:R:1:diameter:R:1:rattler:L:1:force:R:3:nonaffine:R:3 pbc=\"T T {}\" pressure={} phi={} G={} B={} excess_contacts={} state_index={} target_pressure={} strain={} alpha={} run_id={} species_note=\"H: small (diameter {}), He: large (diameter {}); lengths in sigma_s\"",
        r(l),
        r(s.strain * l),
        r(l),
        r(l),
        if d == 3 { "T" } else { "F" },
        r(s.pressure),
        r(s.phi),
        r(g),
        r(b),
        s.excess_contacts,
        s.state_index,
        r(s.pressure_target),
        r(s.strain),
        r(h.alpha),
        h.run_id,
        r(small),
        r(large),
    );
    for i in 0..n {
        let large_one = s.diameters[i] > small;
        let x = |a: usize| if a < d { s.positions[i * d + a] } else { 0.0 };
        let fo = |a: usize| if a < d { force[i * d + a] } else { 0.0 };
        let u = |a: usize| {
            f.nonaffine
                .and_then(|v| v.get(i * d + a).copied())
                .filter(|_| a < d)
                .unwrap_or(0.0)
        };
        let rattler = s.rattlers.binary_search(&(i as u32)).is_ok();
        let _ = writeln!(
            o,
            "{} {} {} {} {} {} {} {} {} {} {} {} {} {}",
            if large_one { "He" } else { "H" },
            r(x(0)),
            r(x(1)),
            r(x(2)),
            u8::from(large_one),
            r(0.5 * s.diameters[i]),
            r(s.diameters[i]),
            if rattler { "T" } else { "F" },
            r(fo(0)),
            r(fo(1)),
            r(fo(2)),
            r(u(0)),
            r(u(1)),
            r(u(2)),
        );
    }
    Ok(())
}

/// A double with 17 significant digits (round-trips), `nan` when not finite
/// (ASE reads it).
fn r(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.16e}")
    } else {
        "nan".into()
    }
}

/// Writes `bytes` to `path` through a temporary file beside it.
fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    use anyhow::Context as _;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| anyhow::anyhow!("{} is not a file name", path.display()))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    let mut file =
        std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    file.write_all(bytes)
        .and_then(|()| file.sync_all())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}
