//! `jamrec run`.

use std::path::{Path, PathBuf};

use clap::Args;
use jamrec::protocol::{ProtocolError, RunParams, run_trajectory};
use jamrec::record::{FanOut, JsonlSink, Sink};

use crate::{Failure, config, progress::ProgressSink, table};

/// Flags of `jamrec run`. Every flag is also a key of `--config FILE.toml`
/// (same name); flags override the file.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Dimension: 2 (disks) or 3 (spheres) [default: 2]
    #[arg(long)]
    dim: Option<usize>,
    /// Number of particles, even, at least 16 (half small, half large) [default: 32]
    #[arg(long)]
    n: Option<usize>,
    /// Exponent of the pair potential U = (1/alpha)(1 - r/sigma)^alpha, >= 2 [default: 2]
    #[arg(long)]
    alpha: Option<f64>,
    /// RNG seed of the initial placement [default: 1]
    #[arg(long)]
    seed: Option<u64>,
    /// Lowest target pressure [default: 1e-7 for alpha = 2, 1e-10 for alpha > 2]
    #[arg(long)]
    p_min: Option<f64>,
    /// Highest target pressure [default: 1e-2]
    #[arg(long)]
    p_max: Option<f64>,
    /// Log-spaced targets per decade [default: 10]
    #[arg(long)]
    per_decade: Option<u32>,
    /// Acceptance window P_t < P < (1 + zeta) P_t [default: 1e-7]
    #[arg(long)]
    zeta: Option<f64>,
    /// Also compute the numerical G (strain steps with re-minimization) at every state
    #[arg(long)]
    numeric_g: bool,
    /// Strain step of the numerical G [default: 1e-6]
    #[arg(long)]
    numeric_dgamma: Option<f64>,
    /// Write the messages as JSON Lines to FILE (in addition to the run's recording in --out)
    #[arg(long, value_name = "FILE")]
    jsonl: Option<PathBuf>,
    /// Directory of the run's recording, <run-id>.jsonl [default: runs]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Read settings from a TOML file (keys = flag names)
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Overwrite existing outputs
    #[arg(long)]
    force: bool,
    /// Write zeros in wall-clock fields, so equal runs give byte-identical files
    #[arg(long)]
    no_timings: bool,
    /// For alpha > 2: pressure of the alpha = 2 seed packing [default: 1e-7]
    #[arg(long)]
    seed_pressure: Option<f64>,
    /// Relative width in P at which the bracket of a contact change stops [default: 1e-4]
    #[arg(long)]
    bracket_width: Option<f64>,
    /// Do not bracket contact changes
    #[arg(long)]
    no_brackets: bool,
    /// First compression step in packing fraction from the dilute start [default: 0.01]
    #[arg(long)]
    dphi_initial: Option<f64>,
    /// Iteration cap of one FIRE minimization [default: 2000000]
    #[arg(long)]
    max_fire_iterations: Option<u64>,
    /// Large-to-small diameter ratio [default: 1.4]
    #[arg(long)]
    size_ratio: Option<f64>,
    /// No progress bar and no table
    #[arg(long, short)]
    quiet: bool,
}

/// Validated settings of a run.
struct Plan {
    params: RunParams,
    out_file: PathBuf,
    jsonl: Option<PathBuf>,
    force: bool,
    quiet: bool,
}

fn plan(args: RunArgs) -> Result<Plan, Failure> {
    let cfg = match &args.config {
        Some(p) => config::load(p).map_err(Failure::input)?,
        None => config::RunConfig::default(),
    };
    let dim = args.dim.or(cfg.dim).unwrap_or(2);
    let n = args.n.or(cfg.n).unwrap_or(32);
    let alpha = args.alpha.or(cfg.alpha).unwrap_or(2.0);
    let seed = args.seed.or(cfg.seed).unwrap_or(1);
    let mut params = RunParams::new(dim, n, alpha, seed);
    let p = &mut params.protocol;
    if let Some(v) = args.p_min.or(cfg.p_min) {
        p.pressure_min = v;
    }
    if let Some(v) = args.p_max.or(cfg.p_max) {
        p.pressure_max = v;
    }
    if let Some(v) = args.per_decade.or(cfg.per_decade) {
        p.per_decade = v;
    }
    if let Some(v) = args.zeta.or(cfg.zeta) {
        p.zeta = v;
    }
    if let Some(v) = args.seed_pressure.or(cfg.seed_pressure) {
        p.seed_pressure = v;
    }
    if let Some(v) = args.bracket_width.or(cfg.bracket_width) {
        p.bracket_rel_width = v;
    }
    if let Some(v) = args.dphi_initial.or(cfg.dphi_initial) {
        p.dphi_initial = v;
    }
    if let Some(v) = args.numeric_dgamma.or(cfg.numeric_dgamma) {
        p.numeric_dgamma = v;
    }
    p.numeric_g = args.numeric_g || cfg.numeric_g.unwrap_or(false);
    p.bracket_changes = !(args.no_brackets || cfg.no_brackets.unwrap_or(false));
    if let Some(v) = args.max_fire_iterations.or(cfg.max_fire_iterations) {
        params.fire.max_iterations = v;
    }
    if let Some(v) = args.size_ratio.or(cfg.size_ratio) {
        params.size_ratio = v;
    }
    params.no_timings = args.no_timings || cfg.no_timings.unwrap_or(false);
    params.command_line = std::env::args().collect::<Vec<_>>().join(" ");
    params.validate().map_err(Failure::input)?;
    let out_dir = args
        .out
        .or(cfg.out)
        .unwrap_or_else(|| PathBuf::from("runs"));
    let out_file = out_dir.join(format!("{}.jsonl", params.run_id()));
    let jsonl = args.jsonl.or(cfg.jsonl);
    let force = args.force || cfg.force.unwrap_or(false);
    if let Some(j) = &jsonl {
        if same_path(j, &out_file) {
            return Err(Failure::input(anyhow::anyhow!(
                "--jsonl {} is the run's own recording in --out; choose another path",
                j.display()
            )));
        }
        let own_dir = out_file
            .parent()
            .is_some_and(|d| same_path(&d.join("x"), &j.with_file_name("x")));
        if resolved(j).is_none() && !own_dir {
            return Err(Failure::input(anyhow::anyhow!(
                "--jsonl {}: its directory does not exist",
                j.display()
            )));
        }
    }
    for path in std::iter::once(&out_file).chain(jsonl.iter()) {
        if !force && path.exists() {
            return Err(Failure::input(anyhow::anyhow!(
                "{} exists (use --force to overwrite)",
                path.display()
            )));
        }
        if path.is_dir() {
            return Err(Failure::input(anyhow::anyhow!(
                "{} is a directory",
                path.display()
            )));
        }
    }
    if out_dir.exists() && !out_dir.is_dir() {
        return Err(Failure::input(anyhow::anyhow!(
            "--out {} is not a directory",
            out_dir.display()
        )));
    }
    Ok(Plan {
        params,
        out_file,
        jsonl,
        force,
        quiet: args.quiet || cfg.quiet.unwrap_or(false),
    })
}

/// The path with its directory resolved (`..`, symlinks); the file itself
/// need not exist. `None` when the directory does not exist.
fn resolved(p: &Path) -> Option<PathBuf> {
    let name = p.file_name()?;
    let dir = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Some(dir.canonicalize().ok()?.join(name))
}

/// Absolute path with `.` and `..` removed lexically (for paths whose
/// directories do not exist yet).
fn lexical(p: &Path) -> PathBuf {
    use std::path::Component;
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// Two paths naming the same file.
fn same_path(a: &Path, b: &Path) -> bool {
    match (resolved(a), resolved(b)) {
        (Some(a), Some(b)) => a == b,
        _ => lexical(a) == lexical(b),
    }
}

pub fn run(args: RunArgs) -> Result<(), Failure> {
    let plan = plan(args)?;
    if let Some(dir) = plan.out_file.parent() {
        std::fs::create_dir_all(dir).map_err(|e| {
            Failure::input(anyhow::anyhow!(
                "cannot create output directory {}: {e}",
                dir.display()
            ))
        })?;
    }
    let mut sinks = FanOut::new();
    let own = JsonlSink::create(&plan.out_file, plan.force).map_err(Failure::input)?;
    if let Some(j) = &plan.jsonl {
        match JsonlSink::create(j, plan.force) {
            Ok(copy) => sinks.push(copy),
            Err(e) => {
                // Leave nothing behind: remove the recording just started.
                if let Ok(p) = JsonlSink::partial_path(&plan.out_file) {
                    drop(own);
                    let _ = std::fs::remove_file(p);
                }
                return Err(Failure::input(e));
            }
        }
    }
    sinks.push(own);
    let targets = plan.params.protocol.targets().len();
    sinks.push(ProgressSink::new(targets, plan.quiet));
    let result = match plan.params.dim {
        2 => run_trajectory::<2>(&plan.params, &mut sinks),
        _ => run_trajectory::<3>(&plan.params, &mut sinks),
    };
    match result {
        Ok(summary) => {
            sinks.finish().map_err(Failure::run)?;
            if plan.quiet {
                return Ok(());
            }
            let mut text = table::render(&summary, plan.params.protocol.numeric_g);
            text.push_str(&format!("recording: {}\n", plan.out_file.display()));
            crate::print_out(&text)
        }
        // The recording stays as <file>.partial: it holds everything up to the failure.
        Err(ProtocolError::InvalidParams(m)) => Err(Failure::input(anyhow::anyhow!(m))),
        Err(e) => Err(Failure::run(e)),
    }
}
