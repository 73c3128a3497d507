//! `jamrec study STUDY.toml`: every trajectory of a study, in parallel,
//! resumable, shardable over a Slurm job array.
//!
//! State lives in the recordings themselves: a trajectory is done when its
//! `<run-id>.mcap` reads back complete (checked, not trusted from the
//! manifest); a `<run-id>.mcap.partial` left by an interruption (Ctrl-C, a
//! killed job) is resumed from its last complete state (one without any,
//! or empty, is run again from the start); anything else starts afresh. `manifest.json` in the output directory lists the finished ones
//! (rewritten atomically after each) for people and scripts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use jamrec::protocol::{RunParams, resume_point, resume_trajectory, run_trajectory};
use jamrec::record::{FanOut, McapOptions, McapSink, Message, RecordError, Sink, read_recording};
use jamrec::study::{Job, Shard, StudySpec};

use crate::Failure;

/// Flags of `jamrec study`.
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// The study file (TOML: name, out, seed, [[group]] dim/sizes/alphas/trajectories; see examples/)
    study: PathBuf,
    /// Run only shard K of N (0 <= K < N) [default: from SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN
    /// and SLURM_ARRAY_TASK_COUNT when set, else everything]
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Trajectories run at once [default: the number of cores]
    #[arg(long)]
    jobs: Option<usize>,
    /// Print the trajectories, what is done, and the estimated cost; run nothing
    #[arg(long)]
    plan: bool,
    /// Read every recording of the study and report missing, partial and damaged ones
    #[arg(long)]
    verify: bool,
    /// With --plan or --verify: print one JSON object instead of the table
    #[arg(long)]
    json: bool,
    /// No progress display
    #[arg(long, short)]
    quiet: bool,
}

/// What a recording on disk says about its trajectory.
#[derive(Debug, PartialEq)]
enum Status {
    Done,
    Partial,
    Missing,
    Damaged(String),
}

fn status(job: &Job) -> Status {
    if job.path.exists() {
        return match read_recording(&job.path) {
            Ok(r) if r.is_complete() => Status::Done,
            Ok(r) => Status::Damaged(r.damage.unwrap_or_else(|| "no run end".into())),
            Err(e) => Status::Damaged(e.to_string()),
        };
    }
    if partial(job).exists() {
        Status::Partial
    } else {
        Status::Missing
    }
}

fn partial(job: &Job) -> PathBuf {
    let mut name = job
        .path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".partial");
    job.path.with_file_name(name)
}

fn shard_from(args: &StudyArgs) -> Result<Option<Shard>, Failure> {
    if let Some(s) = &args.shard {
        return Shard::parse(s).map(Some).map_err(Failure::input);
    }
    let var = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<usize>().ok());
    match (var("SLURM_ARRAY_TASK_ID"), var("SLURM_ARRAY_TASK_COUNT")) {
        (Some(id), Some(count)) => {
            let k = id.saturating_sub(var("SLURM_ARRAY_TASK_MIN").unwrap_or(0));
            Shard::parse(&format!("{k}/{count}"))
                .map(Some)
                .map_err(|e| Failure::input(anyhow::Error::new(e).context("from SLURM_ARRAY_*")))
        }
        _ => Ok(None),
    }
}

/// Cost model of one trajectory on this machine, from the measurements in
/// the README (see the constants in the body), scaled by the number of
/// targets. 3D gets no factor of its own: a guess until measured, and the
/// plan labels every row `model`. Finished
/// recordings in the study directory replace the model by their own mean
/// wall time per (d, N, alpha) (`measured`).
fn model_secs(p: &RunParams) -> f64 {
    let decades = (p.protocol.pressure_max / p.protocol.pressure_min).log10() / 5.0;
    let soft = p.alpha > 2.0;
    // Per default ladder (5 decades, 10 per decade), 2D, from
    // `cargo bench --bench protocols` and `jamrec run --n 512` on the
    // README's 2-core machine (means over seeds, 2026-12-18): the Newton
    // protocol 0.78 s at N = 32, 1.8 s at 64, 7.9 s at 128, 116 s at 512 for
    // alpha = 2 (t ~ (N/32)^1.8), 0.95 s, 4 s, 26 s and 468 s for alpha = 2.5
    // (t ~ (N/32)^2.24); the reference protocol 14.4 s, 46 s and 232 s for
    // alpha = 2 (t ~ (N/32)^2), 32 s, 154 s and 1,162 s for alpha = 2.5
    // (t ~ (N/32)^2.6); the secant variant 3.8x faster than the reference
    // (measured before the Newton protocol).
    let x = p.n as f64 / 32.0;
    let per_ladder = match p.protocol.mode {
        jamrec::protocol::ProtocolMode::Newton => {
            if soft {
                0.95 * x.powf(2.24)
            } else {
                0.78 * x.powf(1.8)
            }
        }
        jamrec::protocol::ProtocolMode::Reference => {
            let secant = if p.protocol.secant_steps {
                1.0 / 3.8
            } else {
                1.0
            };
            secant
                * if soft {
                    32.0 * x.powf(2.6)
                } else {
                    14.4 * x.powf(2.0)
                }
        }
    };
    per_ladder * decades * f64::from(p.protocol.per_decade) / 10.0
}

/// Per `(dim, n, alpha_milli)`: trajectories, those done, the model's
/// estimate of seconds per trajectory, and the measured wall seconds of
/// those done.
type PlanGroups = BTreeMap<(usize, usize, i64), (usize, usize, f64, Vec<f64>)>;

/// One row of the plan: a (d, N, alpha) group.
#[derive(serde::Serialize)]
struct PlanRow {
    dim: usize,
    n: usize,
    alpha: f64,
    trajectories: usize,
    done: usize,
    seconds_per_trajectory: f64,
    source: &'static str,
    core_hours_left: f64,
}

/// The plan as rows and totals (`--plan --json` prints it as is).
#[derive(serde::Serialize)]
struct Plan {
    groups: Vec<PlanRow>,
    trajectories: usize,
    core_hours_left: f64,
    /// `[index, count, trajectories in it]` when sharded.
    shard: Option<[usize; 3]>,
}

fn plan(jobs: &[Job], shard: Option<Shard>) -> Plan {
    let mut groups = PlanGroups::new();
    for j in jobs {
        let key = (
            j.params.dim,
            j.params.n,
            (j.params.alpha * 1000.0).round() as i64,
        );
        let e = groups.entry(key).or_insert((0, 0, 0.0, Vec::new()));
        e.0 += 1;
        if status(j) == Status::Done {
            e.1 += 1;
            if let Ok(r) = read_recording(&j.path)
                && let Some(Message::End(end)) = r.messages.last()
                && end.wall_secs > 0.0
            {
                e.3.push(end.wall_secs);
            }
        }
        e.2 = model_secs(&j.params);
    }
    let mut rows = Vec::new();
    let mut total = 0.0;
    for ((d, n, am), (count, done, model, measured)) in &groups {
        let (per, src) = if measured.is_empty() {
            (*model, "model")
        } else {
            (
                measured.iter().sum::<f64>() / measured.len() as f64,
                "measured",
            )
        };
        let left = (count - done) as f64 * per / 3600.0;
        total += left;
        rows.push(PlanRow {
            dim: *d,
            n: *n,
            alpha: *am as f64 / 1000.0,
            trajectories: *count,
            done: *done,
            seconds_per_trajectory: per,
            source: src,
            core_hours_left: left,
        });
    }
    Plan {
        groups: rows,
        trajectories: jobs.len(),
        core_hours_left: total,
        shard: shard.map(|s| {
            [
                s.index,
                s.count,
                jobs.iter().filter(|j| s.contains(j.order)).count(),
            ]
        }),
    }
}

/// The plan as the table `--plan` prints.
fn plan_table(p: &Plan) -> String {
    let mut o = String::from(
        "| d | N | alpha | trajectories | done | est. s per trajectory | source | est. core-hours left |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in &p.groups {
        o.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.0} | {} | {:.2} |\n",
            r.dim,
            r.n,
            r.alpha,
            r.trajectories,
            r.done,
            r.seconds_per_trajectory,
            r.source,
            r.core_hours_left
        ));
    }
    o.push_str(&format!(
        "total: {} trajectories, {:.2} core-hours left",
        p.trajectories, p.core_hours_left
    ));
    if let Some([index, count, holds]) = p.shard {
        o.push_str(&format!("; shard {index}/{count} holds {holds}"));
    }
    o.push('\n');
    o
}

/// Shows one running trajectory's accepted targets.
struct JobBar(ProgressBar);

impl Sink for JobBar {
    fn emit(&mut self, m: &Message) -> Result<(), RecordError> {
        if let Message::State(s) = m {
            self.0.set_position(u64::from(s.target_index) + 1);
        }
        Ok(())
    }
}

fn run_job(job: &Job, bar: ProgressBar) -> Result<(), anyhow::Error> {
    let p = &job.params;
    let resume = match status(job) {
        Status::Done => return Ok(()),
        // A crash record without a complete state holds nothing to keep;
        // neither does one interrupted before its header reached the disk
        // (an empty or header-less .partial, which the reader refuses).
        Status::Partial => read_recording(&partial(job)).ok().and_then(|rec| {
            let point = match p.dim {
                2 => resume_point::<2>(&rec.messages, p, None).map(|_| ()),
                _ => resume_point::<3>(&rec.messages, p, None).map(|_| ()),
            };
            point.is_ok().then_some(rec.messages)
        }),
        Status::Damaged(why) => anyhow::bail!(
            "{} is damaged ({why}); move it away to rerun it",
            job.path.display()
        ),
        Status::Missing => None,
    };
    let sink = McapSink::create(&job.path, true, McapOptions::default())?;
    let mut sinks = FanOut::new().with(sink).with(JobBar(bar));
    match (resume, p.dim) {
        (None, 2) => run_trajectory::<2>(p, &mut sinks).map(|_| ())?,
        (None, _) => run_trajectory::<3>(p, &mut sinks).map(|_| ())?,
        (Some(m), 2) => {
            resume_trajectory::<2>(p, &mut sinks, resume_point::<2>(&m, p, None)?).map(|_| ())?
        }
        (Some(m), _) => {
            resume_trajectory::<3>(p, &mut sinks, resume_point::<3>(&m, p, None)?).map(|_| ())?
        }
    }
    sinks.finish()?;
    Ok(())
}

/// Rewrites `manifest.json` (atomically) from the recordings that are done.
fn write_manifest(out: &Path, jobs: &[Job]) -> std::io::Result<()> {
    let done: BTreeMap<String, serde_json::Value> = jobs
        .iter()
        .filter(|j| j.path.exists())
        .map(|j| {
            let bytes = std::fs::metadata(&j.path).map(|m| m.len()).unwrap_or(0);
            (j.params.run_id(), serde_json::json!({"path": j.path.file_name().map(|n| n.to_string_lossy().to_string()), "bytes": bytes,
                "dim": j.params.dim, "n": j.params.n, "alpha": j.params.alpha, "seed": j.params.seed, "index": j.index}))
        })
        .collect();
    let tmp = out.join("manifest.json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(&done)?)?;
    std::fs::rename(tmp, out.join("manifest.json"))
}

pub fn run(args: StudyArgs) -> Result<(), Failure> {
    let (spec, out) = StudySpec::load(&args.study).map_err(Failure::input)?;
    let jobs = spec.jobs(&out).map_err(Failure::input)?;
    let shard = shard_from(&args)?;
    if args.json && !(args.plan || args.verify) {
        return Err(Failure::input(anyhow::anyhow!(
            "--json goes with --plan or --verify (a study's runs report in their recordings)"
        )));
    }
    if args.plan {
        let p = plan(&jobs, shard);
        if args.json {
            let text = serde_json::to_string_pretty(&p).map_err(Failure::run)?;
            return crate::print_out(&format!("{text}\n"));
        }
        return crate::print_out(&plan_table(&p));
    }
    if args.verify {
        let mut o = String::new();
        let mut bad = 0;
        let (mut missing, mut partial, mut damaged) = (Vec::new(), Vec::new(), Vec::new());
        for j in &jobs {
            let s = status(j);
            if let Status::Damaged(why) = &s {
                bad += 1;
                o.push_str(&format!("damaged  {}: {why}\n", j.path.display()));
                damaged.push(serde_json::json!({
                    "run_id": j.params.run_id(),
                    "path": j.path.display().to_string(),
                    "why": why,
                }));
            } else if s != Status::Done {
                o.push_str(&format!(
                    "{:<8} {}\n",
                    format!("{s:?}").to_lowercase(),
                    j.params.run_id()
                ));
                if s == Status::Missing {
                    missing.push(j.params.run_id());
                } else {
                    partial.push(j.params.run_id());
                }
            }
        }
        let done = jobs.iter().filter(|j| status(j) == Status::Done).count();
        o.push_str(&format!(
            "{done} of {} trajectories complete, {bad} damaged\n",
            jobs.len()
        ));
        if args.json {
            let v = serde_json::json!({
                "trajectories": jobs.len(),
                "complete": done,
                "missing": missing,
                "partial": partial,
                "damaged": damaged,
            });
            o = format!(
                "{}\n",
                serde_json::to_string_pretty(&v).map_err(Failure::run)?
            );
        }
        crate::print_out(&o)?;
        return if bad > 0 {
            Err(Failure::run(anyhow::anyhow!("{bad} damaged recordings")))
        } else {
            Ok(())
        };
    }
    std::fs::create_dir_all(&out)
        .map_err(|e| Failure::input(anyhow::anyhow!("cannot create {}: {e}", out.display())))?;
    let mine: Vec<&Job> = jobs
        .iter()
        .filter(|j| shard.is_none_or(|s| s.contains(j.order)))
        .collect();
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Failure::run(anyhow::anyhow!("cannot start {threads} workers: {e}")))?;
    let multi = if args.quiet {
        MultiProgress::with_draw_target(indicatif::ProgressDrawTarget::hidden())
    } else {
        MultiProgress::new()
    };
    let overall = multi.add(ProgressBar::new(mine.len() as u64));
    overall.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} trajectories ({eta} left)",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let manifest: Mutex<Option<String>> = Mutex::new(None);
    pool.install(|| {
        use rayon::prelude::*;
        mine.par_iter().for_each(|job| {
            let bar = multi.add(ProgressBar::new(job.params.protocol.targets().len() as u64));
            bar.set_style(
                ProgressStyle::with_template("  {msg:28} [{bar:20}] {pos}/{len} states")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_message(job.params.run_id());
            if let Err(e) = run_job(job, bar.clone()) {
                // A panic elsewhere must not lose this failure: take the
                // list even from a poisoned lock.
                failures
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .push(format!("{}: {e:#}", job.params.run_id()));
            }
            bar.finish_and_clear();
            overall.inc(1);
            // One writer at a time; the first failed write ends the study
            // with an error (the recordings themselves are complete).
            let mut error = manifest
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if let Err(e) = write_manifest(&out, &jobs) {
                error.get_or_insert_with(|| {
                    format!("cannot write {}: {e}", out.join("manifest.json").display())
                });
            }
        });
    });
    overall.finish_and_clear();
    let failures = failures
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let done = mine.iter().filter(|j| status(j) == Status::Done).count();
    crate::print_out(&format!(
        "study {}: {done} of {} trajectories complete in {}{}\n",
        spec.name,
        mine.len(),
        out.display(),
        shard.map_or(String::new(), |s| format!(
            " (shard {}/{})",
            s.index, s.count
        ))
    ))?;
    let manifest_error = manifest
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if failures.is_empty() {
        manifest_error.map_or(Ok(()), |e| Err(Failure::run(anyhow::anyhow!(e))))
    } else {
        for f in failures.iter().chain(&manifest_error) {
            eprintln!("failed: {f}");
        }
        Err(Failure::run(anyhow::anyhow!(
            "{} trajectories failed",
            failures.len()
        )))
    }
}
