//! `jamrec run`.

use std::path::PathBuf;

use clap::Args;
use jamrec::protocol::{
    ProtocolError, ResumeError, RunParams, params_from_header, resume_point, resume_trajectory,
    run_trajectory,
};
use jamrec::record::{
    FanOut, JsonlSink, McapOptions, McapSink, Message, RerunSink, RerunTargets, Sink,
    read_recording,
};

use crate::paths::{resolved, same_path};
use crate::settings::RunSettings;
use crate::{Failure, progress::ProgressSink, table};

/// Flags of `jamrec run`: its settings ([`RunSettings`], also the keys of
/// `--config FILE.toml`; flags override the file) and the flags of the
/// command line only.
#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    settings: RunSettings,
    /// Also stream the run into a Rerun recording file
    #[arg(long, value_name = "FILE.rrd")]
    rerun_save: Option<PathBuf>,
    /// Also stream the run into a local Rerun viewer (needs `rerun` on PATH)
    #[arg(long)]
    rerun_spawn: bool,
    /// Also stream the run into a Rerun viewer at URL (rerun+http://HOST:9876/proxy)
    #[arg(long, value_name = "URL")]
    rerun_connect: Option<String>,
    /// Continue (or fork) the compression recorded in RUN.mcap (complete or
    /// crashed) with the recording's own parameters; the new recording holds
    /// the same messages as an uninterrupted run
    #[arg(long, value_name = "RUN.mcap")]
    resume_from: Option<PathBuf>,
    /// With --resume-from: the accepted state to continue from [default: the last complete one]
    #[arg(long, value_name = "K", requires = "resume_from")]
    from_state: Option<usize>,
}

/// Validated settings of a run.
struct RunPlan {
    params: RunParams,
    out_file: PathBuf,
    jsonl: Option<PathBuf>,
    force: bool,
    quiet: bool,
    json: bool,
    rerun: RerunTargets,
    /// Messages of the recording resumed from, and the state to continue after.
    resume: Option<(Vec<Message>, Option<usize>)>,
}

fn plan(args: RunArgs) -> Result<RunPlan, Failure> {
    let mut resume = None;
    if let Some(from) = &args.resume_from {
        let mut flags = args.settings.physics_flags();
        if args.settings.config.is_some() {
            flags.push("--config");
        }
        if !flags.is_empty() {
            return Err(Failure::input(anyhow::anyhow!(
                "--resume-from uses the recording's own parameters; remove {}",
                flags.join(", ")
            )));
        }
        let rec = read_recording(from).map_err(Failure::input)?;
        if let Some(d) = &rec.damage {
            eprintln!("note: {}: {d}", from.display());
        }
        resume = Some((rec.messages, args.from_state));
    }
    let s = match args.settings.config.clone() {
        Some(p) => args
            .settings
            .over(RunSettings::load(&p).map_err(Failure::input)?),
        None => args.settings,
    };
    let mut params = if let Some((messages, _)) = &resume {
        let header = messages.iter().find_map(|m| {
            if let Message::Header(h) = m {
                Some(h)
            } else {
                None
            }
        });
        let header =
            header.ok_or_else(|| Failure::input(ProtocolError::from(ResumeError::NoHeader)))?;
        params_from_header(header).map_err(Failure::input)?
    } else {
        // The library's one mapping, shared with `jamrec study`.
        s.params()
            .map_err(|e| Failure::input(ProtocolError::from(e)))?
    };
    params.no_timings = s.no_timings;
    if resume.is_none() {
        params.command_line = std::env::args().collect::<Vec<_>>().join(" ");
    }
    params.validate().map_err(Failure::input)?;
    if let Some((messages, k)) = &resume {
        // Check the resume point before any file is touched.
        let check = match params.dim {
            2 => resume_point::<2>(messages, &params, *k).map(|_| ()),
            _ => resume_point::<3>(messages, &params, *k).map(|_| ()),
        };
        check.map_err(Failure::input)?;
    }
    let out_dir = s.out.unwrap_or_else(|| PathBuf::from("runs"));
    let out_file = out_dir.join(format!("{}.mcap", params.run_id()));
    let jsonl = s.jsonl;
    let force = s.force;
    if let Some(j) = &jsonl {
        let own_partial = JsonlSink::partial_path(&out_file).map_err(Failure::input)?;
        if same_path(j, &out_file) || same_path(j, &own_partial) {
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
    let rerun = RerunTargets {
        save: args.rerun_save.clone(),
        spawn: args.rerun_spawn,
        connect: args.rerun_connect.clone(),
    };
    if let Some(r) = &rerun.save {
        let own_partial = JsonlSink::partial_path(&out_file).map_err(Failure::input)?;
        if same_path(r, &out_file)
            || same_path(r, &own_partial)
            || jsonl.as_ref().is_some_and(|j| same_path(j, r))
        {
            return Err(Failure::input(anyhow::anyhow!(
                "--rerun-save {} overlaps another output",
                r.display()
            )));
        }
        if !force && r.exists() {
            return Err(Failure::input(anyhow::anyhow!(
                "{} exists (use --force to overwrite)",
                r.display()
            )));
        }
        if resolved(r).is_none() {
            return Err(Failure::input(anyhow::anyhow!(
                "--rerun-save {}: its directory does not exist",
                r.display()
            )));
        }
    }
    // Resuming a crashed run into its own name: its .partial is the input,
    // fully read already and re-emitted first, so it may be replaced.
    let mut force_partial = false;
    if let (Some(from), Some(_)) = (&args.resume_from, &resume) {
        let partial = JsonlSink::partial_path(&out_file).map_err(Failure::input)?;
        if same_path(from, &out_file) && !force {
            return Err(Failure::input(anyhow::anyhow!(
                "{} is the recording resumed from; fork it into another --out or use --force",
                from.display()
            )));
        }
        force_partial = same_path(from, &partial);
    }
    for path in std::iter::once(&out_file).chain(jsonl.iter()) {
        if force_partial && path == &out_file {
            continue;
        }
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
    Ok(RunPlan {
        params,
        out_file,
        jsonl,
        force: force || force_partial,
        quiet: s.quiet,
        json: s.json,
        rerun,
        resume,
    })
}

/// Keeps the messages in memory for the end-of-run analyses.
struct KeepMessages(std::rc::Rc<std::cell::RefCell<Vec<Message>>>);

impl Sink for KeepMessages {
    fn emit(&mut self, m: &Message) -> Result<(), jamrec::record::RecordError> {
        self.0.borrow_mut().push(m.clone());
        Ok(())
    }
}

/// Removes the files of sinks created so far and the directories created
/// for them, innermost first (bad input: nothing may be left behind).
fn discard(files: &[PathBuf], dirs: &[PathBuf]) {
    for p in files {
        let _ = std::fs::remove_file(p);
    }
    for d in dirs {
        let _ = std::fs::remove_dir(d);
    }
}

pub fn run(args: RunArgs) -> Result<(), Failure> {
    let plan = plan(args)?;
    // Directories created here are removed again if the input turns out bad.
    let mut created: Vec<PathBuf> = Vec::new();
    if let Some(dir) = plan.out_file.parent().filter(|d| !d.as_os_str().is_empty()) {
        let mut missing = Some(dir);
        while let Some(d) = missing.filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
            created.push(d.to_path_buf());
            missing = d.parent();
        }
        std::fs::create_dir_all(dir).map_err(|e| {
            Failure::input(anyhow::anyhow!(
                "cannot create output directory {}: {e}",
                dir.display()
            ))
        })?;
    }
    let mut sinks = FanOut::new();
    let timings = !plan.params.no_timings;
    let options = McapOptions {
        flush_secs: timings.then_some(10.0),
        wall_clock: timings,
        ..McapOptions::default()
    };
    let own = McapSink::create(&plan.out_file, plan.force, options).map_err(Failure::input)?;
    let mut partials = vec![own.path().to_path_buf()];
    sinks.push(own);
    if let Some(j) = &plan.jsonl {
        match JsonlSink::create(j, plan.force) {
            Ok(copy) => {
                partials.push(copy.path().to_path_buf());
                sinks.push(copy);
            }
            Err(e) => {
                drop(sinks);
                discard(&partials, &created);
                return Err(Failure::input(e));
            }
        }
    }
    if plan.rerun.any() {
        if let Some(r) = &plan.rerun.save {
            partials.push(r.clone());
        }
        match RerunSink::new(&plan.rerun, plan.params.dim, "jamrec") {
            Ok(r) => sinks.push(r),
            Err(e) => {
                drop(sinks);
                discard(&partials, &created);
                return Err(Failure::input(e));
            }
        }
    }
    let targets = plan.params.protocol.targets().len();
    sinks.push(ProgressSink::new(targets, plan.quiet || plan.json));
    // The end-of-run summary runs the replay analyses on the live messages.
    let live = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
    sinks.push(KeepMessages(live.clone()));
    let p = &plan.params;
    let result = match (&plan.resume, p.dim) {
        (None, 2) => run_trajectory::<2>(p, &mut sinks),
        (None, _) => run_trajectory::<3>(p, &mut sinks),
        (Some((messages, k)), 2) => match resume_point::<2>(messages, p, *k) {
            Ok(point) => resume_trajectory::<2>(p, &mut sinks, point),
            Err(e) => Err(e),
        },
        (Some((messages, k)), _) => match resume_point::<3>(messages, p, *k) {
            Ok(point) => resume_trajectory::<3>(p, &mut sinks, point),
            Err(e) => Err(e),
        },
    };
    match result {
        Ok(summary) => {
            sinks.finish().map_err(Failure::run)?;
            if plan.json {
                let value = summary_json(&summary, &live.borrow(), &plan.out_file);
                let text = serde_json::to_string_pretty(&value).map_err(Failure::run)?;
                return crate::print_out(&format!("{text}\n"));
            }
            if plan.quiet {
                return Ok(());
            }
            let mut text = table::render(&summary, plan.params.protocol.numeric_g);
            if let Ok(a) = jamrec::analysis::analyze(&live.borrow(), true) {
                let n = |k: jamrec::analysis::ChangeKind| {
                    a.changes.iter().filter(|c| c.kind == k).count()
                };
                text.push_str(&format!(
                    "{} geometrical families; contact changes: {} point, {} jump, {} degenerate, {} unresolved{}\n",
                    a.families.len(),
                    n(jamrec::analysis::ChangeKind::Point),
                    n(jamrec::analysis::ChangeKind::Jump),
                    n(jamrec::analysis::ChangeKind::Degenerate),
                    n(jamrec::analysis::ChangeKind::Unresolved),
                    a.p_minus.map_or(String::new(), |p| format!(
                        "; the onset family's G turns negative at P_- = {p:.4e}"
                    ))
                ));
            }
            text.push_str(&format!("recording: {}\n", plan.out_file.display()));
            crate::print_out(&text)
        }
        // Nothing was simulated: leave nothing behind.
        Err(e @ (ProtocolError::InvalidParams(_) | ProtocolError::Resume(_))) => {
            drop(sinks);
            discard(&partials, &created);
            Err(Failure::input(e))
        }
        // The recording stays as <file>.partial: it holds everything up to the failure.
        Err(e) => Err(Failure::run(e)),
    }
}

/// `jamrec run --json`: the table's rows, the counts and the replay's
/// summary as one JSON object (non-finite numbers as null).
fn summary_json(
    summary: &jamrec::protocol::RunSummary,
    messages: &[Message],
    recording: &std::path::Path,
) -> serde_json::Value {
    use jamrec::analysis::ChangeKind;
    use serde_json::json;
    let num = |x: f64| if x.is_finite() { json!(x) } else { json!(null) };
    let states: Vec<serde_json::Value> = summary
        .rows
        .iter()
        .map(|r| {
            json!({
                "state_index": r.index,
                "pressure_target": num(r.target),
                "pressure": num(r.pressure),
                "phi": num(r.phi),
                "excess_contacts": r.excess_contacts,
                "n_rattlers": r.n_rattlers,
                "g": num(r.g),
                "g_numeric": r.g_numeric.map(num),
                "bulk": num(r.bulk),
                "changes_below": r.changes_below,
                "window_missed": r.window_missed,
            })
        })
        .collect();
    let end = messages.iter().rev().find_map(|m| match m {
        Message::End(e) => Some(e),
        _ => None,
    });
    let analysis = jamrec::analysis::analyze(messages, true).ok();
    let kinds = analysis.as_ref().map(|a| {
        let n = |k: ChangeKind| a.changes.iter().filter(|c| c.kind == k).count();
        json!({
            "point": n(ChangeKind::Point),
            "jump": n(ChangeKind::Jump),
            "degenerate": n(ChangeKind::Degenerate),
            "unresolved": n(ChangeKind::Unresolved),
        })
    });
    let c = &summary.counters;
    json!({
        "run_id": summary.run_id,
        "recording": recording.display().to_string(),
        "states": states,
        "n_changes": summary.n_changes,
        "change_kinds": kinds,
        "families": analysis.as_ref().map(|a| a.families.len()),
        "p_minus": analysis.as_ref().and_then(|a| a.p_minus).map(num),
        "steps": c.steps,
        "minimizations": c.minimizations,
        "fire_iterations": c.fire_iterations,
        "iteration_caps": c.iteration_caps,
        "newton_failed": c.newton_failed,
        "unconverged_states": c.unconverged_states,
        "factorizations": c.factorizations,
        "wall_secs": num(summary.wall_secs),
        "status": end.map(|e| crate::inspect_cmd::status_name(e.status)),
        "warnings": end.map(|e| e.message.clone()),
    })
}
