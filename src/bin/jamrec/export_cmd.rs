//! `jamrec export RUN.mcap --format extxyz|lammps --out F [--state K | --all]`:
//! ladder states of a recording as extended XYZ frames, for ASE, OVITO and
//! VMD, or one state as a LAMMPS data file ([`lammps_data`]).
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
    /// LAMMPS data file (`read_data`, `atom_style sphere`): one ladder state
    /// (`--state K`; the last one by default).
    Lammps,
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
    /// Export only ladder state K (its state_index) [default: every ladder
    /// state for extxyz, the last one for lammps]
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
    if args.format == Format::Lammps && args.all {
        return Err(Failure::input(anyhow::anyhow!(
            "a LAMMPS data file holds one state: use --state K (default: the last ladder state)"
        )));
    }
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
        None if args.format == Format::Lammps => frames.last().into_iter().collect(),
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
        match args.format {
            Format::Extxyz => extxyz_frame(&mut text, header, f),
            Format::Lammps => lammps_data(&mut text, header, f),
        }
        .map_err(Failure::input)?;
    }
    write_atomically(&args.out, text.as_bytes()).map_err(Failure::run)?;
    crate::print_out(&match args.format {
        Format::Extxyz => format!(
            "{}: {} frame{} ({} particles each)\n",
            args.out.display(),
            chosen.len(),
            if chosen.len() == 1 { "" } else { "s" },
            header.n
        ),
        Format::Lammps => format!(
            "{}: state {} ({} particles)\n",
            args.out.display(),
            chosen[0].state.state_index,
            header.n
        ),
    })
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

/// The dimension and particle count of a state, checked against its
/// coordinates.
fn shape(s: &msg::PackingState) -> anyhow::Result<(usize, usize)> {
    let d = s.dim as usize;
    let n = s.diameters.len();
    anyhow::ensure!(
        (d == 2 || d == 3) && s.positions.len() == n * d,
        "state {} has {} coordinates for {n} particles in {d}D",
        s.state_index,
        s.positions.len()
    );
    Ok((d, n))
}

/// Appends one extended XYZ frame.
fn extxyz_frame(o: &mut String, h: &msg::RunHeader, f: &Frame<'_>) -> anyhow::Result<()> {
    let s = f.state;
    let (d, n) = shape(s)?;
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

/// Appends a LAMMPS data file of one state (`atom_style sphere`, `units
/// lj`): the box as a triclinic cell with tilt `xy = gamma L` (the strain
/// reduced to [-1/2, 1/2), which describes the same periodic system and
/// keeps LAMMPS's tilt limit), positions wrapped into the cell with image
/// flags (`x = x_wrapped + ix a + iy b + iz c` gives back the recorded
/// coordinate), type 1 small and 2 large, a density that makes every mass 1
/// (LAMMPS reads it per sphere volume, in 2D too), and a comment with the
/// state's observables and the pair style that reproduces jamrec's potential.
fn lammps_data(o: &mut String, h: &msg::RunHeader, f: &Frame<'_>) -> anyhow::Result<()> {
    let s = f.state;
    let (d, n) = shape(s)?;
    let l = s.box_len;
    let gamma = s.strain - s.strain.round();
    let small = s.diameters.iter().copied().fold(f64::INFINITY, f64::min);
    let large = s.diameters.iter().copied().fold(0.0, f64::max);
    let g = f.moduli.map_or(f64::NAN, |m| m.g);
    let b = f.moduli.map_or(f64::NAN, |m| m.bulk);
    let _ = writeln!(
        o,
        "LAMMPS data file from jamrec: run {} state {} (P = {}, phi = {}, G = {}, B = {}, N_c - N_c^0 = {}, strain = {}, alpha = {}; lengths in sigma_s, energies in eps)",
        h.run_id,
        s.state_index,
        r(s.pressure),
        r(s.phi),
        r(g),
        r(b),
        s.excess_contacts,
        r(s.strain),
        r(h.alpha),
    );
    let _ = writeln!(o);
    let _ = writeln!(o, "{n} atoms");
    let _ = writeln!(o, "2 atom types");
    let _ = writeln!(o);
    let _ = writeln!(o, "0 {} xlo xhi", r(l));
    let _ = writeln!(o, "0 {} ylo yhi", r(l));
    if d == 3 {
        let _ = writeln!(o, "0 {} zlo zhi", r(l));
    } else {
        let _ = writeln!(o, "-0.5 0.5 zlo zhi");
    }
    let _ = writeln!(o, "{} 0 0 xy xz yz", r(gamma * l));
    let _ = writeln!(o);
    // The pair style, as comments (a data file holds no pair style).
    let sig = |a: f64, b: f64| 0.5 * (a + b);
    let pairs = [
        (1, 1, sig(small, small)),
        (1, 2, sig(small, large)),
        (2, 2, sig(large, large)),
    ];
    let _ = writeln!(
        o,
        "# jamrec's pair energy is U = (eps/alpha) (1 - r/sigma_ij)^alpha for r < sigma_ij."
    );
    if h.alpha == 2.0 {
        let _ = writeln!(
            o,
            "# For alpha = 2 it is LAMMPS's harmonic/cut, E = K (r_c - r)^2, with K = eps / (2 sigma_ij^2) and r_c = sigma_ij:"
        );
        let _ = writeln!(o, "#   pair_style harmonic/cut");
        for (i, j, sg) in pairs {
            let _ = writeln!(
                o,
                "#   pair_coeff {i} {j} {} {}",
                r(1.0 / (2.0 * sg * sg)),
                r(sg)
            );
        }
    } else {
        let _ = writeln!(
            o,
            "# For alpha = {} LAMMPS has no such style: tabulate it (pair_style table linear N) with",
            r(h.alpha)
        );
        let _ = writeln!(
            o,
            "# E(r) = (1/alpha) (1 - r/s)^alpha and F(r) = (1 - r/s)^(alpha-1) / s up to r = s, for s ="
        );
        for (i, j, sg) in pairs {
            let _ = writeln!(o, "#   types {i} {j}: s = {}", r(sg));
        }
    }
    let _ = writeln!(
        o,
        "# atom_style sphere, units lj{}; mass 1 per particle (the density column times pi d^3 / 6, as read_data takes it in 2D too)",
        if d == 2 {
            ", dimension 2 (before read_data)"
        } else {
            ""
        }
    );
    let _ = writeln!(o);
    let _ = writeln!(o, "Atoms # sphere");
    let _ = writeln!(o);
    for i in 0..n {
        let x = |a: usize| if a < d { s.positions[i * d + a] } else { 0.0 };
        // Reduced coordinates in the cell a = (L,0,0), b = (gamma L, L, 0),
        // c = (0,0,L): s_y = y/L, s_x = (x - gamma y)/L.
        let iy = (x(1) / l).floor();
        let ix = ((x(0) - gamma * x(1)) / l).floor();
        let iz = if d == 3 { (x(2) / l).floor() } else { 0.0 };
        let wx = x(0) - ix * l - iy * gamma * l;
        let wy = x(1) - iy * l;
        let wz = x(2) - iz * l;
        let dia = s.diameters[i];
        // LAMMPS's read_data sets the mass of a sphere-style atom to density
        // times the volume of a sphere of that diameter, in 2D as in 3D
        // (AtomVecSphere::data_atom_post; only `set density/disc` uses the
        // area): mass 1 is density 6 / (pi d^3) in both.
        let density = 6.0 / (std::f64::consts::PI * dia.powi(3));
        let _ = writeln!(
            o,
            "{} {} {} {} {} {} {} {} {} {}",
            i + 1,
            if dia > small { 2 } else { 1 },
            r(dia),
            r(density),
            r(wx),
            r(wy),
            r(wz),
            ix as i64,
            iy as i64,
            iz as i64,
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
