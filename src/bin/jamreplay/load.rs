//! Finding and reading recordings: files, or directory trees of them.
//!
//! A crashed run's `.partial` file is used up to its last complete message
//! and noted on stderr. A damaged file (see
//! [`jamrec::record::Recording::is_damaged`]) is used the same way when what
//! comes before the damage can be analysed, and skipped when it cannot (or
//! cannot be read at all: empty, foreign, another format version); either
//! way it gets one `warning:` line on stderr and is kept in [`Inputs`] for
//! the outputs to list. With `strict` the first such file is an error.
//!
//! Recordings are read one at a time: each one's messages are analysed and
//! dropped before the next is read, and what is kept of a run is its
//! analysis without the contact networks and the changes' end states (which
//! only the analysis needs) and the one change figure 9 could show. The
//! memory of a replay grows with the number of runs by those, not by their
//! messages; `archive` reads each recording a second time for the rows of
//! its per-message tables ([`rows_of`]).

use std::path::{Path, PathBuf};

use jamrec::analysis::archive::{ArchiveError, ArchiveInput, RecordingRows};
use jamrec::analysis::{RunAnalysis, analyze};
use jamrec::record::read_recording;

use jamrec::analysis::figure::{SnapshotChange, snapshot_change};

/// One analysed recording.
pub struct Loaded {
    /// The file.
    pub path: PathBuf,
    /// Its analysis, without the states' contact networks and the raw
    /// changes (`trajectory.changes` is empty).
    pub analysis: RunAnalysis,
    /// Whether the recording was complete.
    pub complete: bool,
    /// Whether it is damaged (used up to the damage).
    pub damaged: bool,
    /// What was lost, for a partial or damaged recording.
    pub damage: Option<String>,
    /// The change figure 9 would show of this run.
    pub snapshot: Option<SnapshotChange>,
}

/// A file left out of the analysis.
pub struct Skipped {
    /// The file.
    pub path: PathBuf,
    /// Why (one line).
    pub reason: String,
}

/// The recordings found under the inputs.
pub struct Inputs {
    /// Those analysed, in path order.
    pub runs: Vec<Loaded>,
    /// Those left out, in path order.
    pub skipped: Vec<Skipped>,
}

impl Inputs {
    /// Damaged or skipped files (the outputs lack some of their data).
    #[must_use]
    pub fn damaged(&self) -> usize {
        self.runs.iter().filter(|r| r.damaged).count() + self.skipped.len()
    }
}

fn collect(path: &Path, out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    if path.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| anyhow::anyhow!("cannot read directory {}: {e}", path.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for e in entries {
            if e.is_dir() {
                collect(&e, out)?;
            } else if is_recording(&e) {
                out.push(e);
            }
        }
        Ok(())
    } else if path.exists() {
        out.push(path.to_path_buf());
        Ok(())
    } else {
        anyhow::bail!("{} does not exist", path.display())
    }
}

fn is_recording(p: &Path) -> bool {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    name.ends_with(".mcap") || name.ends_with(".mcap.partial")
}

/// Reads and analyses every recording under `inputs`, then prints one
/// line per partial, damaged or skipped file on stderr. Fails (printing
/// nothing) when nothing is found, a path does not exist, no recording can
/// be analysed, or with `strict` a recording is damaged or unreadable.
pub fn load(inputs: &[PathBuf], include_point: bool, strict: bool) -> anyhow::Result<Inputs> {
    let mut files = Vec::new();
    for i in inputs {
        collect(i, &mut files)?;
    }
    if files.is_empty() {
        anyhow::bail!(
            "no recordings (*.mcap) found in {}",
            inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let mut out = Inputs {
        runs: Vec::with_capacity(files.len()),
        skipped: Vec::new(),
    };
    let mut lines = Vec::new();
    for path in files {
        match load_one(&path, include_point) {
            Ok((run, minor)) => {
                let shown = path.display();
                if let Some(minor) = minor {
                    lines.push(format!(
                        "note: {shown} was written by a newer jamrec (format 1.{minor}); unknown fields are ignored"
                    ));
                }
                match (&run.damage, run.damaged) {
                    (Some(d), true) if strict => {
                        anyhow::bail!("{shown} is damaged: {d} (--strict)")
                    }
                    (Some(d), true) => lines.push(format!(
                        "warning: {shown}: damaged, using what comes before the damage ({d})"
                    )),
                    (Some(d), false) => lines.push(format!(
                        "note: {shown}: partial recording, using what is complete ({d})"
                    )),
                    (None, _) => {}
                }
                out.runs.push(run);
            }
            Err(e) if strict => anyhow::bail!("{e:#} (--strict)"),
            Err(e) => {
                let reason = format!("{e:#}");
                lines.push(format!("warning: skipped: {reason}"));
                out.skipped.push(Skipped { path, reason });
            }
        }
    }
    match out.skipped.as_slice() {
        [one] if out.runs.is_empty() => anyhow::bail!("{}", one.reason),
        [first, ..] if out.runs.is_empty() => anyhow::bail!(
            "none of the {} recordings can be used; the first: {}",
            out.skipped.len(),
            first.reason
        ),
        _ => {}
    }
    for l in lines {
        eprintln!("{l}");
    }
    Ok(out)
}

/// One recording, read and analysed, with its format minor version when it
/// is newer than this reader's.
fn load_one(path: &Path, include_point: bool) -> anyhow::Result<(Loaded, Option<u32>)> {
    let rec = read_recording(path)?;
    let mut analysis = analyze(&rec.messages, include_point).map_err(|e| match &rec.damage {
        Some(d) if rec.is_damaged() => {
            anyhow::anyhow!("{} is damaged ({d}), and what is left: {e}", path.display())
        }
        _ => anyhow::anyhow!("{}: {e}", path.display()),
    })?;
    let snapshot = snapshot_change(&analysis);
    analysis.trajectory.changes = Vec::new();
    for s in &mut analysis.trajectory.states {
        s.network = Vec::new();
    }
    let run = Loaded {
        path: path.to_owned(),
        analysis,
        complete: rec.is_complete(),
        damaged: rec.is_damaged(),
        snapshot,
        damage: rec.damage,
    };
    Ok((run, rec.newer_minor))
}

/// The rows of the archive's per-message tables of a recording already
/// loaded, read from its file again (the same messages: a damaged file is
/// used up to the same damage).
pub fn rows_of(input: &ArchiveInput<'_>) -> Result<RecordingRows, ArchiveError> {
    let rec = read_recording(input.path).map_err(|e| ArchiveError::Rows {
        path: input.path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(RecordingRows::of(&rec.messages))
}
