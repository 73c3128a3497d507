//! Finding and reading recordings: files, or directory trees of them.

use std::path::{Path, PathBuf};

use jamrec::analysis::{RunAnalysis, analyze};
use jamrec::record::read_recording;

/// One analysed recording.
pub struct Loaded {
    /// The file.
    pub path: PathBuf,
    /// Its analysis.
    pub analysis: RunAnalysis,
    /// Whether the recording was complete.
    pub complete: bool,
    /// Its messages.
    pub messages: Vec<jamrec::record::Message>,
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

/// Reads and analyses every recording under `inputs`. A crashed (partial)
/// recording is used up to its last complete state and flagged on stderr.
pub fn load(inputs: &[PathBuf], include_point: bool) -> anyhow::Result<Vec<Loaded>> {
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
    let mut out = Vec::with_capacity(files.len());
    for path in files {
        let rec = read_recording(&path)?;
        if let Some(minor) = rec.newer_minor {
            eprintln!(
                "note: {} was written by a newer jamrec (format 1.{minor}); unknown fields are ignored",
                path.display()
            );
        }
        if let Some(d) = &rec.damage {
            eprintln!(
                "note: {}: partial recording, using what is complete ({d})",
                path.display()
            );
        }
        let complete = rec.is_complete();
        let analysis = analyze(&rec.messages, include_point)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        out.push(Loaded {
            path,
            analysis,
            complete,
            messages: rec.messages,
        });
    }
    Ok(out)
}
