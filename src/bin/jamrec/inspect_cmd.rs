//! `jamrec inspect RUN.mcap`: what a recording holds, and whether it is whole.
//!
//! A damaged recording (corrupt, or a finished `<name>.mcap` cut short; see
//! [`jamrec::record::Recording::is_damaged`]) is reported like any other,
//! then one line on stderr says what was lost and the exit code is 3. A
//! crashed run's `.partial` file is not damaged: exit 0.

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::Args;
use jamrec::record::{Message, Recording, read_recording};

use crate::Failure;

/// Flags of `jamrec inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A recording written by `jamrec run` (complete or `.partial`)
    recording: PathBuf,
    /// Print JSON instead of text
    #[arg(long)]
    json: bool,
}

pub fn run(args: InspectArgs) -> Result<(), Failure> {
    let rec = read_recording(&args.recording).map_err(Failure::input)?;
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for m in &rec.messages {
        *counts.entry(m.topic()).or_default() += 1;
    }
    let last_state = rec.messages.iter().rev().find_map(|m| match m {
        Message::State(s) if s.phase == jamrec::msg::Phase::Ladder as i32 => {
            Some((s.state_index, s.pressure))
        }
        _ => None,
    });
    let h = rec.header();
    let minor = h.and_then(|h| h.format.as_ref()).map_or(0, |f| f.minor);
    let recorded_states = || {
        rec.messages.iter().flat_map(|m| match m {
            Message::State(s) => vec![s],
            Message::Change(c) => [&c.lower, &c.upper].into_iter().flatten().collect(),
            _ => Vec::new(),
        })
    };
    // PackingState.converged exists from format 1.3; older files cannot say.
    let n_recorded = recorded_states().count();
    let unconverged = (minor >= 3).then(|| recorded_states().filter(|s| !s.converged).count());
    let newton_failed = rec
        .messages
        .iter()
        .filter(|m| {
            matches!(m, Message::Step(s)
                if s.minimizer_status == jamrec::msg::MinimizerStatus::NewtonFailed as i32)
        })
        .count();
    let run_end = rec.messages.iter().find_map(|m| match m {
        Message::End(e) => Some(e),
        _ => None,
    });
    let end_status = |e: &jamrec::msg::RunEnd| status_name(e.status);
    let value = serde_json::json!({
        "path": rec.path.display().to_string(),
        "run_id": h.map(|h| h.run_id.clone()),
        "format": h.and_then(|h| h.format.as_ref()).map(|f| format!("{}.{}", f.major, f.minor)),
        "complete": rec.is_complete(),
        "indexed": rec.indexed,
        "has_run_end": rec.has_end,
        "damage": rec.damage,
        "damaged": rec.is_damaged(),
        "corrupt": rec.corrupt,
        "messages": rec.messages.len(),
        "topics": counts,
        "last_state": last_state.map(|(k, p)| serde_json::json!({"state_index": k, "pressure": p})),
        "recorded_states": n_recorded,
        "unconverged_states": unconverged,
        "newton_failed_trials": newton_failed,
        "run_end": run_end.map(|e| serde_json::json!({"status": end_status(e), "message": e.message})),
        "metadata": rec.metadata,
    });
    if args.json {
        let text = serde_json::to_string_pretty(&value).map_err(Failure::run)?;
        crate::print_out(&format!("{text}\n"))?;
        return damaged(&rec);
    }
    let mut o = format!(
        "{}: {} messages",
        args.recording.display(),
        rec.messages.len()
    );
    o.push_str(if rec.is_complete() {
        ", complete\n"
    } else if rec.is_damaged() {
        ", DAMAGED\n"
    } else {
        ", INCOMPLETE\n"
    });
    if let Some(h) = h {
        o.push_str(&format!(
            "run {} ({}D, N = {}, alpha = {}, seed {})\n",
            h.run_id, h.dim, h.n, h.alpha, h.seed
        ));
    }
    for (t, c) in &counts {
        o.push_str(&format!("  {t:<24} {c}\n"));
    }
    if let Some((k, p)) = last_state {
        o.push_str(&format!("last accepted state {k} at P = {p:.6e}\n"));
    }
    match unconverged {
        Some(u) => o.push_str(&format!(
            "recorded states not converged: {u} of {n_recorded}\n"
        )),
        None => o.push_str("recorded states not converged: not recorded before format 1.3\n"),
    }
    if newton_failed > 0 {
        o.push_str(&format!(
            "trials Newton could not finish: {newton_failed} (refinement trials above an event included)\n"
        ));
    }
    if let Some(e) = run_end {
        o.push_str(&format!("run end: {}", end_status(e)));
        if !e.message.is_empty() {
            o.push_str(&format!(": {}", e.message));
        }
        o.push('\n');
    }
    if let Some(d) = &rec.damage {
        o.push_str(&format!("damage: {d}\n"));
    }
    crate::print_out(&o)?;
    damaged(&rec)
}

/// A run end's status in words.
pub fn status_name(code: i32) -> &'static str {
    match jamrec::msg::RunStatus::try_from(code) {
        Ok(jamrec::msg::RunStatus::Completed) => "completed",
        Ok(jamrec::msg::RunStatus::CompletedWithWarnings) => "completed with warnings",
        Ok(jamrec::msg::RunStatus::Failed) => "failed",
        _ => "unspecified",
    }
}

/// Exit 3 with one line for a damaged recording.
fn damaged(rec: &Recording) -> Result<(), Failure> {
    match &rec.damage {
        Some(d) if rec.is_damaged() => Err(Failure::damaged(anyhow::anyhow!(
            "{} is damaged: {d}",
            rec.path.display()
        ))),
        _ => Ok(()),
    }
}
