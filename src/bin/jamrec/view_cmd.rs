//! `jamrec view RUN.mcap`: turn a recording into a Rerun stream.

use std::path::PathBuf;

use clap::Args;
use jamrec::record::{Message, RerunSink, RerunTargets, Sink, read_recording};

use crate::Failure;
use crate::paths::same_path;

/// Flags of `jamrec view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// A recording written by `jamrec run` (complete or `.partial`)
    recording: PathBuf,
    /// Write a Rerun file [default: RUN.rrd next to the recording, when no
    /// other target is given]
    #[arg(long, value_name = "FILE.rrd")]
    save: Option<PathBuf>,
    /// Stream into a local Rerun viewer (needs `rerun` on PATH)
    #[arg(long)]
    spawn: bool,
    /// Stream into a Rerun viewer at URL (rerun+http://HOST:9876/proxy)
    #[arg(long, value_name = "URL")]
    connect: Option<String>,
    /// Overwrite an existing .rrd file
    #[arg(long)]
    force: bool,
}

pub fn run(args: ViewArgs) -> Result<(), Failure> {
    let rec = read_recording(&args.recording).map_err(Failure::input)?;
    if let Some(d) = &rec.damage {
        eprintln!("note: {}: {d}", args.recording.display());
    }
    let header = rec.header().ok_or_else(|| {
        Failure::input(anyhow::anyhow!(
            "{}: no run header",
            args.recording.display()
        ))
    })?;
    let mut save = args.save.clone();
    if save.is_none() && !args.spawn && args.connect.is_none() {
        save = Some(args.recording.with_extension("rrd"));
    }
    if let Some(s) = &save {
        if same_path(s, &args.recording) {
            return Err(Failure::input(anyhow::anyhow!(
                "--save {} is the recording itself",
                s.display()
            )));
        }
        if s.exists() && !args.force {
            return Err(Failure::input(anyhow::anyhow!(
                "{} exists (use --force to overwrite)",
                s.display()
            )));
        }
    }
    let targets = RerunTargets {
        save: save.clone(),
        spawn: args.spawn,
        connect: args.connect.clone(),
    };
    let mut sink =
        RerunSink::new(&targets, header.dim as usize, "jamrec").map_err(Failure::input)?;
    let n = rec.messages.len();
    for m in &rec.messages {
        sink.emit(m).map_err(Failure::run)?;
        if matches!(m, Message::State(_)) {
            sink.flush().map_err(Failure::run)?;
        }
    }
    sink.finish().map_err(Failure::run)?;
    let where_ = save.map_or_else(|| "the viewer".to_string(), |s| s.display().to_string());
    crate::print_out(&format!(
        "{n} messages of {} into {where_}\n",
        header.run_id
    ))
}
