//! `jamrec`: compress jammed packings and measure their moduli.
//!
//! Exit codes: 0 success; 1 the run failed (a minimization or protocol
//! failure, an I/O error while writing); 2 bad input (invalid flags or
//! values, malformed config or packing file, an output that exists without
//! `--force`, overlapping output paths); 3 `inspect` found the recording
//! damaged (its report is printed; see `inspect_cmd`). Errors are one line
//! on stderr.

mod export_cmd;
mod inspect_cmd;
mod moduli_cmd;
mod paths;
mod progress;
mod run_cmd;
mod settings;
mod study_cmd;
mod table;
mod view_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use jamrec::usage::exit;

/// Jammed soft-sphere packings: the compression protocol above jamming onset,
/// exact shear and bulk moduli, and typed recordings of every step.
#[derive(Debug, Parser)]
#[command(name = "jamrec", version, about, long_about = None, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Compress a random bidisperse packing from jamming onset through a
    /// ladder of target pressures; print the table of accepted states.
    #[command(allow_negative_numbers = true)]
    Run(Box<run_cmd::RunArgs>),
    /// Contacts, rattlers, stress, pressure and moduli of a packing file.
    Moduli(moduli_cmd::ModuliArgs),
    /// Turn a recording into a Rerun stream (an .rrd file or a viewer).
    View(view_cmd::ViewArgs),
    /// Summarize a recording: topics, counts, completeness, damage.
    Inspect(inspect_cmd::InspectArgs),
    /// Write a recording's ladder states as extended XYZ (ASE, OVITO, VMD).
    Export(export_cmd::ExportArgs),
    /// Run every trajectory of a study file, in parallel, resumable, shardable (Slurm arrays).
    Study(study_cmd::StudyArgs),
    /// Print a shell completion script: `jamrec completions bash > ~/.local/share/bash-completion/completions/jamrec`
    Completions {
        /// The shell
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
}

pub use jamrec::usage::{Failure, print_out};

fn parse() -> Result<Cli, ExitCode> {
    jamrec::usage::parse_or_exit::<Cli>()
}

fn main() -> ExitCode {
    let cli = match parse() {
        Ok(c) => c,
        Err(code) => return code,
    };
    // A plain `jamrec` is `jamrec run` on its defaults.
    let command = match cli.command {
        Some(c) => c,
        None => match Cli::try_parse_from(["jamrec", "run"])
            .ok()
            .and_then(|c| c.command)
        {
            Some(c) => c,
            None => return ExitCode::from(exit::BAD_INPUT),
        },
    };
    let result = match command {
        Command::Run(args) => run_cmd::run(*args),
        Command::Moduli(args) => moduli_cmd::run(args),
        Command::View(args) => view_cmd::run(args),
        Command::Inspect(args) => inspect_cmd::run(args),
        Command::Export(args) => export_cmd::run(args),
        Command::Study(args) => study_cmd::run(args),
        Command::Completions { shell } => jamrec::usage::completions::<Cli>(shell, "jamrec"),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => f.exit(),
    }
}
