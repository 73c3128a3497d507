//! `jamreplay`: the analyses of PHYSICS.md 6 and 7 rebuilt from recordings
//! alone (it never runs the simulator). Inputs are `.mcap` recordings, or
//! directories searched recursively for them.
//!
//! Exit codes: 0 success; 1 an analysis or output failed; 2 bad input (no
//! recordings, none of them usable, bad flags; with `--strict` also any
//! damaged or unreadable recording); 3 the output was produced but some
//! recordings were damaged (used up to the damage) or unreadable (skipped):
//! each has a `warning:` line on stderr and is listed in the output. A
//! crashed run's `.partial` file is not damaged (a `note:` line, exit 0).
//! Errors are one line.

mod archive_cmd;
mod load;
mod render;
mod report;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use jamrec::usage::{Failure, exit, print_out};

/// Rebuild families, point/jump changes, G = G_f + G_r, fits and ensemble
/// statistics from jamrec recordings.
#[derive(Debug, Parser)]
#[command(name = "jamreplay", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Inputs shared by every command.
#[derive(Debug, Args)]
pub struct Common {
    /// Recordings (.mcap, .mcap.partial) or directories of them
    #[arg(required = true, value_name = "RUNS")]
    pub runs: Vec<PathBuf>,
    /// Leave point (and degenerate) changes out of G_r (PHYSICS.md 7 offers this for alpha > 2)
    #[arg(long)]
    pub exclude_point: bool,
    /// Fail (exit 2) on a damaged or unreadable recording instead of using
    /// what it holds or skipping it (exit 3)
    #[arg(long)]
    pub strict: bool,
}

/// Commands that print a table (or JSON) on stdout.
#[derive(Debug, Args)]
pub struct Table {
    /// The inputs.
    #[command(flatten)]
    pub common: Common,
    /// JSON on stdout instead of tables
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Geometrical families of each trajectory
    Families(Table),
    /// Contact changes, classified point, jump or degenerate from the end states, with DeltaG
    Changes(Table),
    /// G = G_f + G_r on every accepted state
    Decompose(Table),
    /// Per family: G = A P^e - B P (and G_a, G_n), P_0, G_0
    ///
    /// Linear least squares over the family's states (ladder states,
    /// samples and change ends on the B > 0 side), each residual weighted
    /// by 1/P^e: a residual relative to the leading term A P^e, so every
    /// decade of P counts alike. `fitted_decades` is the range of P the fit
    /// covers; a fit over less than one decade (MIN_FIT_DECADES) is flagged
    /// `narrow_range`: its A and B are poorly determined (at a tenth of a
    /// decade the error of A is about ten times the states' deviation from
    /// the law), and the class statistics of `ensemble` and `claims` leave
    /// it out.
    ///
    /// Near a fold the law does not hold (lambda_min -> 0 like sqrt(phi* -
    /// phi), and G runs to -infinity like 1/lambda_min): a family's last
    /// states, from the first one past its peak of lambda_min (the lowest
    /// eigenvalue of the backbone Hessian) whose lambda_min is below a fifth
    /// of that peak (FOLD_LAMBDA_FRACTION), are left out of its fit. Column
    /// `fold` of the table, and `fold` in the JSON: how many (`left_out`),
    /// why (`status`: softened, stiff, no_lambda), from which state
    /// (`from_pressure`, `from_phi`, `from_ratio` = its lambda_min / peak),
    /// and the states not fitted for lying past the pressure maximum (B <
    /// 0, `past_pressure_max`). Measured on 2D alpha = 5/2 (N = 64, 128):
    /// the states at the fold are off the law by a median 1.7 times its
    /// scale A P^e + B P; the rule takes the onset families off the master
    /// curve from 30 of 97 to 16 (N = 64) and from 23 of 85 to 11 (N =
    /// 128).
    Fit(Table),
    /// Ensemble means on the target grid, F(P), P_-, the p-norm fit of <G>
    ///
    /// Also per group the isostatic families in three classes (onset,
    /// re-jamming after a collapse, second family after a jump) with the
    /// means, medians and geometric means of A, B, P_0, G_0 over fits
    /// covering a decade, the master curve's rms, and per (d, alpha) the
    /// size-scaling exponents; every one with a 95 % percentile bootstrap
    /// interval resampling trajectories (within each N for exponents; 2000
    /// resamples, seed 20).
    Ensemble(Table),
    /// The paper's quantitative claims (CLAIMS.md) against the recordings
    ///
    /// One row per claim and (d, alpha): the paper's statement and value
    /// (with the row's tolerance where the paper writes "about"), the
    /// measured value, its 95 % bootstrap interval (trajectories resampled
    /// within each N; 2000 resamples, seed 20), the sizes and trajectory
    /// counts it rests on, and a verdict. "consistent": the interval's
    /// half-width is at most the row's precision (0.15 on an exponent, 5
    /// points on a percentage, ...) and it meets the paper's value;
    /// "inconsistent": as narrow, and it misses it; "not enough data":
    /// wider, or the sizes or alphas the row needs are absent. Universal
    /// claims ("every onset packing is isostatic", "B > 0 on every ladder
    /// state") count their counterexamples. Rows the recordings cannot
    /// measure say what is missing. The table ends with how many judged
    /// rows are expected to miss by chance (5 % of them). A row pools the
    /// sizes N of its (d, alpha) (each N keeps its count in every
    /// replicate) and needs at least 20 cases; an exponent needs 5 at each
    /// size; rows that refit <G> in every replicate (p-norm, F(P)) use 400
    /// resamples.
    Claims(Table),
    /// Write the dataset: Parquet (zstd) or Arrow IPC tables, Hive partitions dim=/n=/alpha_milli=
    Archive(archive_cmd::ArchiveArgs),
    /// Write every figure the runs support (PNG + SVG), the tables and report.md
    Report(Output),
    /// Print a shell completion script: `jamreplay completions zsh > ~/.zfunc/_jamreplay`
    Completions {
        /// The shell
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
}

/// Commands that write a directory.
#[derive(Debug, Args)]
pub struct Output {
    /// The inputs.
    #[command(flatten)]
    pub common: Common,
    /// Output directory
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Write into an existing non-empty directory
    #[arg(long)]
    pub force: bool,
}

fn parse() -> Result<Cli, ExitCode> {
    jamrec::usage::parse_or_exit::<Cli>()
}

fn main() -> ExitCode {
    let cli = match parse() {
        Ok(c) => c,
        Err(code) => return code,
    };
    match run(&cli) {
        Ok(code) => code,
        Err(f) => f.exit(),
    }
}

/// The command; `Ok` carries 0 or [`exit::DAMAGED`].
fn run(cli: &Cli) -> Result<ExitCode, Failure> {
    let (table, which) = match &cli.command {
        Command::Archive(a) => return write_dir(&cli.command, &a.output),
        Command::Report(o) => return write_dir(&cli.command, o),
        Command::Completions { shell } => {
            return jamrec::usage::completions::<Cli>(*shell, "jamreplay")
                .map(|()| ExitCode::SUCCESS);
        }
        Command::Families(c) => (c, report::TableKind::Families),
        Command::Changes(c) => (c, report::TableKind::Changes),
        Command::Decompose(c) => (c, report::TableKind::Decompose),
        Command::Fit(c) => (c, report::TableKind::Fit),
        Command::Ensemble(c) => (c, report::TableKind::Ensemble),
        Command::Claims(c) => (c, report::TableKind::Claims),
    };
    let common = &table.common;
    let runs =
        load::load(&common.runs, !common.exclude_point, common.strict).map_err(Failure::input)?;
    let text = report::render(which, &runs, table.json).map_err(Failure::run)?;
    print_out(&text)?;
    Ok(done(&runs))
}

/// 0, or 3 when some recordings were damaged or skipped.
fn done(runs: &load::Inputs) -> ExitCode {
    if runs.damaged() > 0 {
        ExitCode::from(exit::DAMAGED)
    } else {
        ExitCode::SUCCESS
    }
}

/// `archive` and `report`.
fn write_dir(command: &Command, o: &Output) -> Result<ExitCode, Failure> {
    if o.out.exists()
        && !o.force
        && std::fs::read_dir(&o.out)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        return Err(Failure::input(anyhow::anyhow!(
            "{} exists and is not empty (use --force)",
            o.out.display()
        )));
    }
    let runs = load::load(&o.common.runs, !o.common.exclude_point, o.common.strict)
        .map_err(Failure::input)?;
    std::fs::create_dir_all(&o.out)
        .map_err(|e| Failure::run(anyhow::anyhow!("cannot create {}: {e}", o.out.display())))?;
    let text = match command {
        Command::Archive(a) => archive_cmd::archive(&runs.runs, a),
        _ => report::write_report(&runs, &o.out),
    }
    .map_err(Failure::run)?;
    print_out(&text)?;
    Ok(done(&runs))
}
