//! The `jamrec` binary at the process boundary: exit codes (0 success, 1 a
//! failed run, 2 bad input), stdout, one-line `error:` messages on stderr, and
//! the files a run leaves behind.
//!
//! Every test runs the binary in its own temporary directory (the current
//! directory of the child), so relative outputs such as `runs/` land there and
//! a test can check that nothing else was created. Runs use the fast settings
//! of [`FAST`] (2D, N = 16, three targets 1e-6, 10^-5.5, 1e-5, no
//! bracketing): about 0.15 s each in release mode.
//!
//! A run's own recording is `<out>/<run-id>.mcap` (MCAP, protobuf messages),
//! written as `<run-id>.mcap.partial` and renamed when the run ends. Tests
//! that look at the messages pass `--jsonl FILE` and read that JSON Lines
//! copy; `jamrec inspect --json` ties the two together (same topics, same
//! counts). `jamrec view` turns a recording into a Rerun `.rrd` file, and
//! `jamrec run --resume-from RUN.mcap [--from-state K]` continues or forks a
//! recorded run.
//!
//! Hand-made inputs live in `tests/data/cli/`: `packing_d2_n16.json` (the
//! lowest-pressure state of `jamrec run` with [`FAST`], P = 1.0000000764e-6),
//! three broken packing files and three config files.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use jamrec::scratch::ScratchDir as TempDir;
use serde_json::Value;

use crate::common::{self, JAMREC, MCAP_MAGIC};

/// Small fast run settings: three targets, no contact-change bracketing.
const FAST: &[&str] = &[
    "--n",
    "16",
    "--p-min",
    "1e-6",
    "--p-max",
    "1e-5",
    "--per-decade",
    "2",
    "--no-brackets",
];

/// The run id of [`FAST`] (2D, N = 16, alpha = 2 in thousandths, seed 1).
const RUN_ID: &str = "d2-n16-a2000-s1";

/// The pressure ladder of [`FAST`]: `1e-6 * 10^(k/2)` up to and including 1e-5.
const TARGETS: [f64; 3] = [1e-6, 3.162_277_660_168_379e-6, 1e-5];

/// Acceptance window of the default `zeta`.
const ZETA: f64 = 1e-7;

/// What a finished child process left.
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Run {
    fn describe(&self) -> String {
        format!(
            "exit {:?}\n--- stdout ---\n{}\n--- stderr ---\n{}",
            self.code, self.stdout, self.stderr
        )
    }
}

/// A fresh temporary directory.
fn temp() -> TempDir {
    jamrec::scratch::tempdir().expect("create a temporary directory")
}

/// Runs `jamrec ARGS` with `dir` as the current directory.
fn jamrec(dir: &Path, args: &[&str]) -> Run {
    jamrec_with_env(dir, args, &[])
}

/// [`jamrec`] with environment variables set for the child.
fn jamrec_with_env(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Run {
    let Output {
        status,
        stdout,
        stderr,
    } = Command::new(JAMREC)
        .args(args)
        .envs(env.iter().copied())
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE")
        .stdin(Stdio::null())
        .output()
        .expect("spawn jamrec");
    Run {
        code: status.code(),
        stdout: String::from_utf8(stdout).expect("stdout is UTF-8"),
        stderr: String::from_utf8(stderr).expect("stderr is UTF-8"),
    }
}

/// `jamrec run FAST EXTRA`.
fn run_fast(dir: &Path, extra: &[&str]) -> Run {
    let mut args = vec!["run"];
    args.extend_from_slice(FAST);
    args.extend_from_slice(extra);
    jamrec(dir, &args)
}

/// Asserts a successful exit with nothing on stderr.
fn assert_success(r: &Run) {
    assert_eq!(r.code, Some(0), "expected success\n{}", r.describe());
    assert!(!r.stderr.contains("panicked"), "no panic\n{}", r.describe());
}

/// Asserts exit code 2 with one line `error: ...` on stderr containing every
/// one of `needles`, no panic and nothing on stdout.
fn assert_input_error(r: &Run, needles: &[&str]) {
    assert_eq!(r.code, Some(2), "expected exit code 2\n{}", r.describe());
    assert!(!r.stderr.contains("panicked"), "no panic\n{}", r.describe());
    assert!(
        r.stderr.starts_with("error: "),
        "stderr starts with `error: `\n{}",
        r.describe()
    );
    assert_eq!(
        r.stderr.lines().count(),
        1,
        "the error is one line\n{}",
        r.describe()
    );
    assert!(r.stderr.ends_with('\n'), "{}", r.describe());
    for needle in needles {
        assert!(
            r.stderr.contains(needle),
            "stderr names the problem ({needle:?})\n{}",
            r.describe()
        );
    }
    assert!(r.stdout.is_empty(), "nothing on stdout\n{}", r.describe());
}

/// Every file and directory below `dir`, relative to it, sorted.
fn tree(dir: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in fs::read_dir(dir).expect("read_dir") {
            let path = entry.expect("dir entry").path();
            out.push(path.strip_prefix(root).expect("below root").to_path_buf());
            if path.is_dir() {
                walk(root, &path, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// Asserts that no file or directory below `dir` has a name ending in `.partial`.
fn assert_no_partial(dir: &Path) {
    let partial: Vec<_> = tree(dir)
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with(".partial"))
        .collect();
    assert!(partial.is_empty(), "left-over partial files: {partial:?}");
}

/// A file of `tests/data/cli/`.
fn data(name: &str) -> PathBuf {
    common::data("cli").join(name)
}

/// Copies `tests/data/cli/NAME` into `dir`.
fn copy_data(name: &str, dir: &Path) {
    fs::copy(data(name), dir.join(name)).expect("copy a data file");
}

/// The recording of a run in `dir/out/`.
fn recording(dir: &Path, out: &str, run_id: &str) -> PathBuf {
    dir.join(out).join(format!("{run_id}.mcap"))
}

/// The 4-byte magic that opens a Rerun `.rrd` file (checked on a file that
/// `jamrec view` wrote: `52 52 46 32`).
const RRD_MAGIC: &[u8] = b"RRF2";

/// Asserts that `path` is a finished MCAP file (opening and closing magic:
/// the writer got as far as the footer) and that its `.partial` is gone.
fn assert_finished_mcap(path: &Path) {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    assert!(
        bytes.len() > 2 * MCAP_MAGIC.len(),
        "{} has {} bytes",
        path.display(),
        bytes.len()
    );
    assert!(
        bytes.starts_with(MCAP_MAGIC),
        "{} opens with the MCAP magic",
        path.display()
    );
    assert!(
        bytes.ends_with(MCAP_MAGIC),
        "{} ends with the MCAP magic",
        path.display()
    );
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    assert!(
        !Path::new(&partial).exists(),
        "{} is left behind",
        Path::new(&partial).display()
    );
}

/// `jamrec inspect FILE --json`, run in `dir`, parsed.
fn inspect(dir: &Path, file: &str) -> Value {
    let r = jamrec(dir, &["inspect", file, "--json"]);
    assert_success(&r);
    assert!(r.stderr.is_empty(), "{}", r.describe());
    serde_json::from_str(&r.stdout)
        .unwrap_or_else(|e| panic!("inspect --json prints one JSON document: {e}\n{}", r.stdout))
}

/// Messages per topic.
fn topic_counts(records: &[Value]) -> BTreeMap<String, u64> {
    let mut counts = BTreeMap::new();
    for r in records {
        *counts.entry(topic(r).to_owned()).or_default() += 1;
    }
    counts
}

/// The `topics` object of an `inspect --json` report.
fn inspected_counts(report: &Value) -> BTreeMap<String, u64> {
    report["topics"]
        .as_object()
        .unwrap_or_else(|| panic!("topics is an object in {report}"))
        .iter()
        .map(|(k, v)| (k.clone(), v.as_u64().expect("a count")))
        .collect()
}

/// Asserts that the recording `file` (relative to `dir`) is complete and
/// holds exactly as many messages per topic as the JSON Lines `records`.
fn assert_recording_matches(dir: &Path, file: &str, records: &[Value]) {
    let report = inspect(dir, file);
    assert_eq!(report["complete"], true, "{report}");
    assert_eq!(inspected_counts(&report), topic_counts(records), "{report}");
    assert_eq!(report["messages"].as_u64(), Some(records.len() as u64));
}

/// Every line of a JSON Lines file, parsed; each must be an object with
/// exactly the keys `topic` (a string) and `message` (an object).
fn read_records(path: &Path) -> Vec<Value> {
    let text = fs::read_to_string(path).expect("read the recording");
    assert!(text.ends_with('\n'), "the recording ends with a newline");
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            let v: Value = serde_json::from_str(line)
                .unwrap_or_else(|e| panic!("line {} is not JSON: {e}: {line}", i + 1));
            let obj = v.as_object().expect("a record is an object");
            let mut keys: Vec<_> = obj.keys().map(String::as_str).collect();
            keys.sort_unstable();
            assert_eq!(keys, ["message", "topic"], "keys of line {}", i + 1);
            assert!(v["topic"].is_string(), "topic of line {}", i + 1);
            assert!(v["message"].is_object(), "message of line {}", i + 1);
            v
        })
        .collect()
}

fn topic(record: &Value) -> &str {
    record["topic"].as_str().expect("topic is a string")
}

/// The messages on `name`.
fn messages<'a>(records: &'a [Value], name: &str) -> Vec<&'a Value> {
    records
        .iter()
        .filter(|r| topic(r) == name)
        .map(|r| &r["message"])
        .collect()
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number in {v}"))
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

/// Removes `header.command_line` and, when `wall` is set, the wall-clock
/// fields (`wall_start_unix_ms` in the header, `wall_secs*` in the run end).
fn strip(records: &mut [Value], wall: bool) {
    for r in records.iter_mut() {
        let name = topic(r).to_owned();
        let msg = r["message"].as_object_mut().expect("object");
        match name.as_str() {
            "/run/header" => {
                assert!(
                    msg.remove("command_line").is_some(),
                    "header has command_line"
                );
                if wall {
                    assert!(msg.remove("wall_start_unix_ms").is_some());
                }
            }
            "/run/end" if wall => {
                let keys: Vec<_> = msg
                    .keys()
                    .filter(|k| k.starts_with("wall_secs"))
                    .cloned()
                    .collect();
                assert_eq!(keys.len(), 4, "four wall_secs fields: {keys:?}");
                for k in keys {
                    msg.remove(&k);
                }
            }
            _ => {}
        }
    }
}

/// Asserts that `records` have no wall-clock time in them (`--no-timings`).
fn assert_zero_timings(records: &[Value]) {
    let header = &records[0]["message"];
    assert_eq!(header["wall_start_unix_ms"], 0, "{header}");
    let end = &records.last().expect("non-empty")["message"];
    for k in [
        "wall_secs",
        "wall_secs_minimize",
        "wall_secs_moduli",
        "wall_secs_brackets",
    ] {
        assert_eq!(num(end, k), 0.0, "{k} in {end}");
    }
}

// ---------------------------------------------------------------------------
// 1. Help and version
// ---------------------------------------------------------------------------

#[test]
fn help_lists_the_subcommands_and_flags() {
    let dir = temp();
    let top = jamrec(dir.path(), &["--help"]);
    assert_success(&top);
    for word in [
        "Usage: jamrec",
        "run",
        "moduli",
        "view",
        "inspect",
        "export",
        "study",
        "completions",
        "--help",
        "--version",
    ] {
        assert!(top.stdout.contains(word), "{word}\n{}", top.describe());
    }

    let run = jamrec(dir.path(), &["run", "--help"]);
    assert_success(&run);
    for flag in [
        "Usage: jamrec run",
        "--dim",
        "--n",
        "--alpha",
        "--seed",
        "--p-min",
        "--p-max",
        "--per-decade",
        "--zeta",
        "--numeric-g",
        "--jsonl",
        "--out",
        "--config",
        "--force",
        "--no-timings",
        "--seed-pressure",
        "--bracket-width",
        "--no-brackets",
        "--dphi-initial",
        "--max-fire-iterations",
        "--size-ratio",
        "--quiet",
        "--rerun-save",
        "--rerun-spawn",
        "--rerun-connect",
        "--resume-from",
        "--from-state",
    ] {
        assert!(run.stdout.contains(flag), "{flag}\n{}", run.describe());
    }

    let moduli = jamrec(dir.path(), &["moduli", "--help"]);
    assert_success(&moduli);
    for flag in [
        "Usage: jamrec moduli",
        "<PACKING>",
        "--json",
        "--no-numeric",
        "--dgamma",
        "--relax",
        "units of its rounding floor",
    ] {
        assert!(
            moduli.stdout.contains(flag),
            "{flag}\n{}",
            moduli.describe()
        );
    }

    let view = jamrec(dir.path(), &["view", "--help"]);
    assert_success(&view);
    for flag in [
        "Usage: jamrec view",
        "<RECORDING>",
        "--save",
        "--spawn",
        "--connect",
        "--force",
    ] {
        assert!(view.stdout.contains(flag), "{flag}\n{}", view.describe());
    }

    let insp = jamrec(dir.path(), &["inspect", "--help"]);
    assert_success(&insp);
    for flag in ["Usage: jamrec inspect", "<RECORDING>", "--json"] {
        assert!(insp.stdout.contains(flag), "{flag}\n{}", insp.describe());
    }
    assert!(tree(dir.path()).is_empty(), "--help writes no files");
}

#[test]
fn version_prints_the_crate_version() {
    let dir = temp();
    let r = jamrec(dir.path(), &["--version"]);
    assert_success(&r);
    assert_eq!(
        r.stdout,
        format!("jamrec {}\n", env!("CARGO_PKG_VERSION")),
        "{}",
        r.describe()
    );
}

// ---------------------------------------------------------------------------
// 2. A small run
// ---------------------------------------------------------------------------

#[test]
fn small_run_prints_the_table_and_writes_a_complete_recording() {
    let dir = temp();
    let r = run_fast(dir.path(), &["--jsonl", "copy.jsonl"]);
    assert_success(&r);
    assert!(r.stderr.is_empty(), "stderr is empty\n{}", r.describe());

    // Files: exactly runs/<run-id>.mcap and the copy, no .partial.
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("copy.jsonl"),
            PathBuf::from("runs"),
            PathBuf::from(format!("runs/{RUN_ID}.mcap"))
        ]
    );
    assert_no_partial(dir.path());
    assert_finished_mcap(&recording(dir.path(), "runs", RUN_ID));

    // The messages, from the JSON Lines copy.
    let records = read_records(&dir.path().join("copy.jsonl"));
    assert_eq!(topic(&records[0]), "/run/header");
    assert_eq!(topic(records.last().expect("non-empty")), "/run/end");
    assert_eq!(messages(&records, "/run/header").len(), 1);
    assert_eq!(messages(&records, "/run/end").len(), 1);
    let header = &records[0]["message"];
    assert_eq!(header["run_id"], RUN_ID);
    assert_eq!(
        (header["dim"].as_u64(), header["n"].as_u64()),
        (Some(2), Some(16))
    );
    assert_eq!(num(header, "alpha"), 2.0);
    assert_eq!(header["seed"], 1);
    assert_eq!(num(header, "pressure_min"), 1e-6);
    assert_eq!(num(header, "pressure_max"), 1e-5);
    assert_eq!(header["per_decade"], 2);
    assert_eq!(num(header, "zeta"), ZETA);
    let ladder: Vec<f64> = header["pressure_targets"]
        .as_array()
        .expect("pressure_targets")
        .iter()
        .map(|v| v.as_f64().expect("number"))
        .collect();
    assert_eq!(ladder.len(), TARGETS.len());
    for (t, e) in ladder.iter().zip(TARGETS) {
        assert!(close(*t, e, 1e-14), "target {t} vs {e}");
    }
    assert!(num(header, "wall_start_unix_ms") > 0.0, "timed run");

    let states = messages(&records, "/packing/state");
    assert_eq!(states.len(), TARGETS.len(), "one state per target");
    for (k, s) in states.iter().enumerate() {
        assert_eq!(s["target_index"].as_u64(), Some(k as u64), "{s}");
        let pt = num(s, "pressure_target");
        assert!(close(pt, TARGETS[k], 1e-14), "{pt}");
        let p = num(s, "pressure");
        let missed = s["window_missed"].as_bool().unwrap_or(false);
        if !missed {
            assert!(
                p > pt && p <= (1.0 + ZETA) * pt,
                "state {k}: P = {p:e} outside ({pt:e}, (1 + zeta) {pt:e}]"
            );
        } else {
            assert!(p > pt, "a missed window still lands above the target");
        }
        assert_eq!(s["dim"], 2);
        assert_eq!(s["positions"].as_array().map(Vec::len), Some(32));
        assert_eq!(s["diameters"].as_array().map(Vec::len), Some(16));
    }
    let moduli = messages(&records, "/moduli");
    assert_eq!(moduli.len(), TARGETS.len(), "moduli of every state");

    let end = &records.last().expect("non-empty")["message"];
    assert_eq!(end["n_states"].as_u64(), Some(TARGETS.len() as u64));
    assert_eq!(end["n_changes"], 0, "no bracketing");
    let status = end["status"].as_u64().expect("status");
    assert!(status == 1 || status == 2, "completed: {end}");
    assert_eq!(
        end["n_steps"].as_u64(),
        Some(messages(&records, "/compression/step").len() as u64),
        "n_steps counts the step messages"
    );
    assert!(num(end, "wall_secs") > 0.0, "timed run");

    // The table on stdout.
    let lines: Vec<&str> = r.stdout.lines().collect();
    assert_eq!(lines[0], format!("run {RUN_ID}"), "{}", r.describe());
    assert_eq!(
        lines[1].split_whitespace().collect::<Vec<_>>(),
        [
            "k", "P_target", "P", "phi", "Nc-Nc0", "ratt", "G", "B", "chg"
        ],
        "header columns"
    );
    let summary = lines
        .iter()
        .position(|l| l.contains(" states, "))
        .expect("a summary line");
    let rows = &lines[2..summary];
    let rows: Vec<&&str> = rows.iter().filter(|l| !l.starts_with('*')).collect();
    assert_eq!(
        rows.len(),
        TARGETS.len(),
        "one row per target\n{}",
        r.stdout
    );
    for (k, row) in rows.iter().enumerate() {
        let cols: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cols.len(), 9, "{row}");
        assert_eq!(cols[0], k.to_string(), "{row}");
        let f = |i: usize| -> f64 {
            cols[i]
                .trim_end_matches('*')
                .parse()
                .unwrap_or_else(|e| panic!("column {i} of {row:?}: {e}"))
        };
        assert!(close(f(1), TARGETS[k], 1e-4), "P_target of {row}");
        assert!(close(f(2), num(states[k], "pressure"), 1e-8), "P of {row}");
        assert!(close(f(3), num(states[k], "phi"), 1e-6), "phi of {row}");
        assert_eq!(
            f(5) as usize,
            states[k]["rattlers"].as_array().map_or(0, Vec::len)
        );
        assert!(close(f(6), num(moduli[k], "g"), 1e-6), "G of {row}");
        assert!(close(f(7), num(moduli[k], "bulk"), 1e-6), "B of {row}");
    }
    assert!(
        lines[summary].starts_with(&format!("{} states, 0 contact changes, ", TARGETS.len())),
        "{}",
        lines[summary]
    );
    assert_eq!(
        lines.last().copied(),
        Some(format!("recording: runs/{RUN_ID}.mcap").as_str())
    );
}

#[test]
fn quiet_run_prints_nothing() {
    let dir = temp();
    let r = run_fast(
        dir.path(),
        &["--quiet", "--seed", "3", "--jsonl", "copy.jsonl"],
    );
    assert_success(&r);
    assert!(
        r.stdout.is_empty() && r.stderr.is_empty(),
        "{}",
        r.describe()
    );
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("copy.jsonl"),
            PathBuf::from("runs"),
            PathBuf::from("runs/d2-n16-a2000-s3.mcap")
        ]
    );
    assert_finished_mcap(&recording(dir.path(), "runs", "d2-n16-a2000-s3"));
    let records = read_records(&dir.path().join("copy.jsonl"));
    assert_eq!(messages(&records, "/packing/state").len(), TARGETS.len());
    assert_eq!(records[0]["message"]["seed"], 3);
}

// ---------------------------------------------------------------------------
// 3. Determinism
// ---------------------------------------------------------------------------

/// Two recordings of the same length with byte-identical data sections and
/// the same decoded messages. (The summary repeats schema and channel
/// records in the mcap crate's HashMap order, which varies between
/// processes, so it is not compared byte for byte.)
fn assert_same_mcap(a: &Path, b: &Path) {
    let fa = fs::read(a).expect("read a");
    let fb = fs::read(b).expect("read b");
    assert_eq!(fa.len(), fb.len(), "the .mcap recordings differ in size");
    let summary = mcap::Summary::read(&fa).expect("summary").expect("indexed");
    let data_end = summary
        .chunk_indexes
        .iter()
        .map(|c| c.chunk_start_offset + c.chunk_length)
        .max()
        .expect("chunks") as usize;
    assert!(
        fa[..data_end] == fb[..data_end],
        "the .mcap data sections of {} and {} differ",
        a.display(),
        b.display()
    );
    let ra = jamrec::record::read_recording(a).expect("decode a");
    let rb = jamrec::record::read_recording(b).expect("decode b");
    assert_eq!(ra.messages, rb.messages);
}

/// The messages do not depend on the number of threads: faer's linear
/// algebra runs sequentially inside the protocol (it would take rayon's
/// threads by default). A default (Newton) run with brackets, 2D N = 16
/// seed 3 (the golden run's settings), and a fork of it from state 2, each
/// under `RAYON_NUM_THREADS` 1 and 2: recordings with byte-identical data
/// sections and the same messages, and the fork's messages are the full
/// run's.
#[test]
fn runs_and_resumed_runs_are_identical_under_one_and_two_threads() {
    let run_id = "d2-n16-a2000-s3";
    let full = [
        "run",
        "--n",
        "16",
        "--seed",
        "3",
        "--p-min",
        "1e-6",
        "--p-max",
        "1e-3",
        "--per-decade",
        "2",
        "--no-timings",
        "--quiet",
        "--out",
        "runs",
    ];
    let from = format!("runs/{run_id}.mcap");
    let fork = [
        "run",
        "--resume-from",
        from.as_str(),
        "--from-state",
        "2",
        "--no-timings",
        "--quiet",
        "--out",
        "fork",
    ];
    let dirs = [temp(), temp()];
    for (dir, threads) in dirs.iter().zip(["1", "2"]) {
        let env = [("RAYON_NUM_THREADS", threads)];
        assert_success(&jamrec_with_env(dir.path(), &full, &env));
        assert_success(&jamrec_with_env(dir.path(), &fork, &env));
    }
    let [one, two] = &dirs;
    for out in ["runs", "fork"] {
        assert_same_mcap(
            &recording(one.path(), out, run_id),
            &recording(two.path(), out, run_id),
        );
    }
    let read = |out: &str| {
        jamrec::record::read_recording(&recording(one.path(), out, run_id))
            .expect("decode")
            .messages
    };
    let whole = read("runs");
    assert!(
        whole
            .iter()
            .any(|m| matches!(m, jamrec::record::Message::Change(_))),
        "the run brackets a change (Newton trials and factorizations)"
    );
    assert_eq!(
        read("fork"),
        whole,
        "the fork gives the full run's messages"
    );
}

#[test]
fn no_timings_runs_are_byte_identical() {
    // The same command line (it is recorded) in two directories: two
    // different output directories, byte-identical recordings and copies.
    let (a, b) = (temp(), temp());
    let args = [
        "--quiet",
        "--no-timings",
        "--out",
        "runs",
        "--jsonl",
        "copy.jsonl",
    ];
    assert_success(&run_fast(a.path(), &args));
    assert_success(&run_fast(b.path(), &args));
    for d in [&a, &b] {
        assert_finished_mcap(&recording(d.path(), "runs", RUN_ID));
        assert_no_partial(d.path());
    }
    // The MCAP data sections are byte-identical; the summary repeats schema
    // and channel records in the mcap crate's HashMap order, which varies
    // between processes, so the files are compared by length, data bytes and
    // decoded messages.
    assert_same_mcap(
        &recording(a.path(), "runs", RUN_ID),
        &recording(b.path(), "runs", RUN_ID),
    );
    let ja = fs::read(a.path().join("copy.jsonl")).expect("read a");
    let jb = fs::read(b.path().join("copy.jsonl")).expect("read b");
    assert!(ja == jb, "the JSON Lines copies differ");
    let records = read_records(&a.path().join("copy.jsonl"));
    assert_zero_timings(&records);
    assert_recording_matches(a.path(), &format!("runs/{RUN_ID}.mcap"), &records);
}

#[test]
fn no_timings_runs_into_different_out_dirs_differ_only_in_the_command_line() {
    let dir = temp();
    assert_success(&run_fast(
        dir.path(),
        &[
            "--quiet",
            "--no-timings",
            "--jsonl",
            "a.jsonl",
            "--out",
            "a",
        ],
    ));
    assert_success(&run_fast(
        dir.path(),
        &[
            "--quiet",
            "--no-timings",
            "--jsonl",
            "b.jsonl",
            "--out",
            "b",
        ],
    ));
    assert_finished_mcap(&recording(dir.path(), "a", RUN_ID));
    assert_finished_mcap(&recording(dir.path(), "b", RUN_ID));
    let mut ra = read_records(&dir.path().join("a.jsonl"));
    let mut rb = read_records(&dir.path().join("b.jsonl"));
    assert_zero_timings(&ra);
    assert_zero_timings(&rb);
    let cl = |r: &[Value]| r[0]["message"]["command_line"].as_str().map(str::to_owned);
    assert!(
        cl(&ra).is_some_and(|c| c.ends_with("--jsonl a.jsonl --out a")),
        "{:?}",
        cl(&ra)
    );
    // The .mcap carries the same command line in its metadata record.
    let report = inspect(dir.path(), &format!("a/{RUN_ID}.mcap"));
    assert_eq!(
        report["metadata"]["command_line"]
            .as_str()
            .map(str::to_owned),
        cl(&ra),
        "{report}"
    );
    strip(&mut ra, false);
    strip(&mut rb, false);
    assert_eq!(ra.len(), rb.len());
    assert!(ra == rb, "the recordings differ beyond the command line");
}

#[test]
fn timed_runs_differ_only_in_wall_clock_fields_and_command_line() {
    let dir = temp();
    assert_success(&run_fast(
        dir.path(),
        &["--quiet", "--out", "a", "--jsonl", "a.jsonl"],
    ));
    assert_success(&run_fast(
        dir.path(),
        &["--quiet", "--out", "b", "--jsonl", "b.jsonl"],
    ));
    assert_finished_mcap(&recording(dir.path(), "a", RUN_ID));
    assert_finished_mcap(&recording(dir.path(), "b", RUN_ID));
    let mut ra = read_records(&dir.path().join("a.jsonl"));
    let mut rb = read_records(&dir.path().join("b.jsonl"));
    for r in [&ra, &rb] {
        assert!(
            num(&r[0]["message"], "wall_start_unix_ms") > 1.5e12,
            "a Unix time in ms"
        );
        assert!(num(&r.last().expect("non-empty")["message"], "wall_secs") > 0.0);
    }
    strip(&mut ra, true);
    strip(&mut rb, true);
    assert_eq!(ra.len(), rb.len());
    for (i, (x, y)) in ra.iter().zip(&rb).enumerate() {
        assert_eq!(x, y, "record {} differs beyond wall-clock fields", i + 1);
    }
}

// ---------------------------------------------------------------------------
// 4. Bad input
// ---------------------------------------------------------------------------

#[test]
fn invalid_run_values_exit_2_with_a_one_line_error_and_no_output() {
    // (flags replacing the FAST ones, substrings the error must contain)
    let cases: &[(&[&str], &[&str])] = &[
        (&["--n", "31"], &["n must be", "even", "31"]),
        (&["--n", "4"], &["n must be", "at least 16", "4"]),
        (&["--dim", "4"], &["dim must be 2 or 3", "4"]),
        (&["--alpha", "1.5"], &["alpha must be", "1.5"]),
        (&["--alpha", "nan"], &["alpha must be", "NaN"]),
        (&["--p-min", "0"], &["p-min must be a positive", "got 0"]),
        (&["--p-min=-1"], &["p-min must be a positive", "-1"]),
        (
            &["--p-min", "1e-3", "--p-max", "1e-5"],
            &["p-min", "below p-max"],
        ),
        (&["--zeta", "0"], &["zeta must be a positive", "got 0"]),
        (&["--zeta=-1"], &["zeta must be a positive", "-1"]),
        (&["--per-decade", "0"], &["per-decade", "0"]),
    ];
    for (flags, needles) in cases {
        let dir = temp();
        // FAST without the flags a case replaces.
        let mut args = vec!["run", "--no-brackets"];
        for pair in FAST[..8].chunks(2) {
            if !flags.iter().any(|f| f.split('=').next() == Some(pair[0])) {
                args.extend_from_slice(pair);
            }
        }
        args.extend_from_slice(flags);
        let r = jamrec(dir.path(), &args);
        assert_input_error(&r, needles);
        assert!(
            tree(dir.path()).is_empty(),
            "{flags:?} created {:?}",
            tree(dir.path())
        );
    }
}

/// `--p-min -1` and `--zeta -1` (value after a space) must be reported like
/// `--p-min=-1`: one line naming the flag, exit 2.
#[test]
fn negative_values_after_a_space_exit_2_with_a_one_line_error() {
    for (flag, name) in [("--p-min", "p-min"), ("--zeta", "zeta")] {
        let dir = temp();
        let r = jamrec(dir.path(), &["run", "--n", "16", "--quiet", flag, "-1"]);
        assert_input_error(&r, &[name, "-1"]);
        assert!(tree(dir.path()).is_empty());
    }
}

#[test]
fn bad_config_files_exit_2_with_a_one_line_error() {
    let dir = temp();
    copy_data("malformed.toml", dir.path());
    copy_data("unknown_key.toml", dir.path());
    fs::create_dir(dir.path().join("a-directory.toml")).expect("mkdir");
    let cases: &[(&str, &[&str])] = &[
        ("malformed.toml", &["malformed config file malformed.toml"]),
        (
            "unknown_key.toml",
            &[
                "malformed config file unknown_key.toml",
                "unknown field",
                "particles",
            ],
        ),
        ("missing.toml", &["cannot read config file missing.toml"]),
        (
            "a-directory.toml",
            &["cannot read config file a-directory.toml"],
        ),
    ];
    let before = tree(dir.path());
    for (file, needles) in cases {
        let r = jamrec(dir.path(), &["run", "--quiet", "--config", file]);
        assert_input_error(&r, needles);
        assert_eq!(tree(dir.path()), before, "--config {file} created files");
    }
}

#[test]
fn a_config_value_of_the_wrong_type_or_an_invalid_value_exits_2() {
    let dir = temp();
    fs::write(dir.path().join("type.toml"), "n = \"sixteen\"\n").expect("write");
    fs::write(dir.path().join("odd.toml"), "n = 17\n").expect("write");
    let r = jamrec(dir.path(), &["run", "--config", "type.toml"]);
    assert_input_error(&r, &["type.toml", "invalid type"]);
    let r = jamrec(dir.path(), &["run", "--config", "odd.toml"]);
    assert_input_error(&r, &["n must be", "17"]);
    assert_eq!(
        tree(dir.path()),
        [PathBuf::from("odd.toml"), PathBuf::from("type.toml")],
        "no recording, no .partial, no runs/"
    );
}

#[test]
fn jsonl_naming_the_own_recording_exits_2() {
    let dir = temp();
    let abs = recording(dir.path(), "runs", RUN_ID);
    let abs = abs.to_str().expect("UTF-8 path");
    let rel = format!("runs/{RUN_ID}.mcap");
    for jsonl in [rel.as_str(), abs] {
        let r = run_fast(dir.path(), &["--quiet", "--jsonl", jsonl]);
        assert_input_error(&r, &["--jsonl", "own recording"]);
        assert!(tree(dir.path()).is_empty(), "{:?}", tree(dir.path()));
    }
    // Also with --out given explicitly.
    let r = run_fast(
        dir.path(),
        &[
            "--quiet",
            "--out",
            "o",
            "--jsonl",
            &format!("o/{RUN_ID}.mcap"),
        ],
    );
    assert_input_error(&r, &["own recording"]);
    assert!(tree(dir.path()).is_empty(), "{:?}", tree(dir.path()));
}

/// The same file spelled with `..` is still the run's own recording; the
/// rejection must not leave a `.partial` behind (it would block the next run).
#[test]
fn jsonl_naming_the_own_recording_through_dotdot_exits_2_and_leaves_nothing() {
    let dir = temp();
    let alias = format!("runs/../runs/{RUN_ID}.mcap");
    let r = run_fast(dir.path(), &["--quiet", "--jsonl", &alias]);
    assert_input_error(&r, &["own recording"]);
    assert!(tree(dir.path()).is_empty(), "{:?}", tree(dir.path()));
    let again = run_fast(dir.path(), &["--quiet"]);
    assert_success(&again);
    assert_finished_mcap(&recording(dir.path(), "runs", RUN_ID));
}

/// A `--jsonl` that cannot be created is bad input, and the run's own
/// recording must not be left behind as a `.partial`.
#[test]
fn uncreatable_jsonl_exits_2_and_leaves_no_partial_recording() {
    let dir = temp();
    let r = run_fast(
        dir.path(),
        &["--quiet", "--jsonl", "no-such-dir/copy.jsonl"],
    );
    assert_input_error(&r, &["no-such-dir/copy.jsonl"]);
    assert!(tree(dir.path()).is_empty(), "{:?}", tree(dir.path()));
    let again = run_fast(dir.path(), &["--quiet"]);
    assert_success(&again);
    assert_finished_mcap(&recording(dir.path(), "runs", RUN_ID));
}

#[test]
fn out_that_is_a_file_exits_2() {
    let dir = temp();
    fs::write(dir.path().join("plain-file"), "x\n").expect("write");
    let r = run_fast(dir.path(), &["--quiet", "--out", "plain-file"]);
    assert_input_error(&r, &["--out plain-file", "not a directory"]);
    assert_eq!(tree(dir.path()), [PathBuf::from("plain-file")]);
}

#[test]
fn existing_outputs_need_force_and_force_overwrites_them() {
    let dir = temp();
    let out = recording(dir.path(), "runs", RUN_ID);
    fs::create_dir(dir.path().join("runs")).expect("mkdir");
    fs::write(&out, "stale\n").expect("write");

    let r = run_fast(dir.path(), &["--quiet"]);
    assert_input_error(&r, &[&format!("runs/{RUN_ID}.mcap"), "exists", "--force"]);
    assert_eq!(
        fs::read_to_string(&out).expect("read"),
        "stale\n",
        "untouched"
    );
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("runs"),
            PathBuf::from(format!("runs/{RUN_ID}.mcap"))
        ]
    );

    let r = run_fast(dir.path(), &["--quiet", "--force", "--jsonl", "copy.jsonl"]);
    assert_success(&r);
    assert_finished_mcap(&out);
    let records = read_records(&dir.path().join("copy.jsonl"));
    assert_eq!(topic(&records[0]), "/run/header");
    assert_eq!(topic(records.last().expect("non-empty")), "/run/end");
    assert_eq!(messages(&records, "/packing/state").len(), TARGETS.len());
    assert_recording_matches(dir.path(), &format!("runs/{RUN_ID}.mcap"), &records);
    assert_no_partial(dir.path());

    // The same for the --jsonl copy; the check comes before anything is written.
    let other = temp();
    let copy = other.path().join("copy.jsonl");
    fs::write(&copy, "stale\n").expect("write");
    let r = run_fast(other.path(), &["--quiet", "--jsonl", "copy.jsonl"]);
    assert_input_error(&r, &["copy.jsonl", "exists", "--force"]);
    assert_eq!(fs::read_to_string(&copy).expect("read"), "stale\n");
    assert_eq!(tree(other.path()), [PathBuf::from("copy.jsonl")]);
    let r = run_fast(
        other.path(),
        &["--quiet", "--jsonl", "copy.jsonl", "--force"],
    );
    assert_success(&r);
    assert_eq!(read_records(&copy).len(), records.len());
    assert_finished_mcap(&recording(other.path(), "runs", RUN_ID));
    assert_no_partial(other.path());
}

/// A `.mcap.partial` left by a crashed run is a crash record: a new run
/// refuses to replace it without `--force`, and with `--force` it is gone
/// once the new recording is finished.
#[test]
fn a_left_over_partial_recording_needs_force() {
    let dir = temp();
    fs::create_dir(dir.path().join("runs")).expect("mkdir");
    let partial = dir.path().join(format!("runs/{RUN_ID}.mcap.partial"));
    fs::write(&partial, "crash record\n").expect("write");
    let before = tree(dir.path());

    let r = run_fast(dir.path(), &["--quiet"]);
    assert_input_error(&r, &[&format!("runs/{RUN_ID}.mcap.partial"), "exists"]);
    assert_eq!(
        fs::read_to_string(&partial).expect("read"),
        "crash record\n"
    );
    assert_eq!(tree(dir.path()), before);

    let r = run_fast(dir.path(), &["--quiet", "--force"]);
    assert_success(&r);
    assert_finished_mcap(&recording(dir.path(), "runs", RUN_ID));
    assert_no_partial(dir.path());
}

#[test]
fn moduli_rejects_bad_packing_files_with_exit_2() {
    let dir = temp();
    for name in [
        "malformed.json",
        "wrong_components.json",
        "negative_diameter.json",
    ] {
        copy_data(name, dir.path());
    }
    fs::write(dir.path().join("empty.json"), "").expect("write");
    let cases: &[(&str, &[&str])] = &[
        (
            "missing.json",
            &["cannot read packing file missing.json", "No such file"],
        ),
        (
            "malformed.json",
            &["packing file malformed.json is not a valid packing", "EOF"],
        ),
        (
            "wrong_components.json",
            &[
                "packing file wrong_components.json is invalid",
                "position 1 has 3 components, expected 2",
            ],
        ),
        (
            "negative_diameter.json",
            &[
                "packing file negative_diameter.json is invalid",
                "diameter 1 must be positive",
                "-1.4",
            ],
        ),
        (
            "empty.json",
            &["packing file empty.json is not a valid packing", "EOF"],
        ),
    ];
    let before = tree(dir.path());
    for (file, needles) in cases {
        for extra in [&[][..], &["--json"][..]] {
            let mut args = vec!["moduli", file];
            args.extend_from_slice(extra);
            let r = jamrec(dir.path(), &args);
            assert_input_error(&r, needles);
        }
    }
    assert_eq!(tree(dir.path()), before, "moduli writes no files");
}

/// The cause of an error appears once: `error: cannot read packing file F: No
/// such file or directory (os error 2)`, not twice.
#[test]
fn moduli_errors_state_their_cause_once() {
    let dir = temp();
    copy_data("malformed.json", dir.path());
    let r = jamrec(dir.path(), &["moduli", "missing.json"]);
    assert_input_error(&r, &["missing.json"]);
    assert_eq!(
        r.stderr.matches("No such file or directory").count(),
        1,
        "{}",
        r.stderr
    );
    let r = jamrec(dir.path(), &["moduli", "malformed.json"]);
    assert_input_error(&r, &["malformed.json"]);
    assert_eq!(
        r.stderr.matches("EOF while parsing").count(),
        1,
        "{}",
        r.stderr
    );
}

#[test]
fn moduli_rejects_a_bad_dgamma_with_exit_2() {
    let dir = temp();
    let packing = data("packing_d2_n16.json");
    let packing = packing.to_str().expect("UTF-8 path");
    for v in ["0", "nan", "inf"] {
        let r = jamrec(dir.path(), &["moduli", packing, &format!("--dgamma={v}")]);
        assert_input_error(&r, &["--dgamma must be a positive finite number"]);
    }
}

// ---------------------------------------------------------------------------
// 5. Config file
// ---------------------------------------------------------------------------

#[test]
fn config_file_gives_the_same_run_as_the_flags() {
    let (by_config, by_flags) = (temp(), temp());
    copy_data("small.toml", by_config.path());
    let r = jamrec(
        by_config.path(),
        &["run", "--config", "small.toml", "--jsonl", "copy.jsonl"],
    );
    assert_success(&r);
    assert!(r.stdout.is_empty(), "quiet = true\n{}", r.describe());
    assert_success(&run_fast(
        by_flags.path(),
        &["--quiet", "--no-timings", "--jsonl", "copy.jsonl"],
    ));
    assert_finished_mcap(&recording(by_config.path(), "runs", RUN_ID));
    assert_finished_mcap(&recording(by_flags.path(), "runs", RUN_ID));

    let mut a = read_records(&by_config.path().join("copy.jsonl"));
    let mut b = read_records(&by_flags.path().join("copy.jsonl"));
    assert_zero_timings(&a);
    strip(&mut a, false);
    strip(&mut b, false);
    assert!(a == b, "config and flags give different recordings");
}

#[test]
fn flags_override_the_config_file() {
    let dir = temp();
    copy_data("small.toml", dir.path());
    let r = jamrec(
        dir.path(),
        &[
            "run",
            "--config",
            "small.toml",
            "--n",
            "18",
            "--seed",
            "2",
            "--out",
            "elsewhere",
            "--jsonl",
            "copy.jsonl",
        ],
    );
    assert_success(&r);
    let id = "d2-n18-a2000-s2";
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("copy.jsonl"),
            PathBuf::from("elsewhere"),
            PathBuf::from(format!("elsewhere/{id}.mcap")),
            PathBuf::from("small.toml"),
        ]
    );
    assert_finished_mcap(&recording(dir.path(), "elsewhere", id));
    let records = read_records(&dir.path().join("copy.jsonl"));
    let h = &records[0]["message"];
    assert_eq!(h["run_id"], id);
    assert_eq!((h["n"].as_u64(), h["seed"].as_u64()), (Some(18), Some(2)));
    // The rest comes from the file.
    assert_eq!(num(h, "pressure_min"), 1e-6);
    assert_eq!(num(h, "pressure_max"), 1e-5);
    assert_eq!(h["per_decade"], 2);
    assert_eq!(h["diameters"].as_array().map(Vec::len), Some(18));
    assert_zero_timings(&records);
    assert_eq!(messages(&records, "/packing/state").len(), TARGETS.len());
}

#[test]
fn config_keys_out_and_jsonl_set_the_outputs() {
    let dir = temp();
    fs::write(
        dir.path().join("outs.toml"),
        fs::read_to_string(data("small.toml")).expect("read")
            + "out = \"cfg-out\"\njsonl = \"cfg-copy.jsonl\"\n",
    )
    .expect("write");
    assert_success(&jamrec(dir.path(), &["run", "--config", "outs.toml"]));
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("cfg-copy.jsonl"),
            PathBuf::from("cfg-out"),
            PathBuf::from(format!("cfg-out/{RUN_ID}.mcap")),
            PathBuf::from("outs.toml"),
        ]
    );
    assert_finished_mcap(&recording(dir.path(), "cfg-out", RUN_ID));
    let copy = read_records(&dir.path().join("cfg-copy.jsonl"));
    assert_eq!(messages(&copy, "/packing/state").len(), TARGETS.len());
    assert_recording_matches(dir.path(), &format!("cfg-out/{RUN_ID}.mcap"), &copy);
}

// ---------------------------------------------------------------------------
// 6. jamrec moduli
// ---------------------------------------------------------------------------

/// Values of `tests/data/cli/packing_d2_n16.json` as measured by `jamrec
/// moduli --json` when the file was made (P is also the pressure the run
/// recorded for that state; G and B agree with its `/moduli` message).
const PACKING_PRESSURE: f64 = 1.000_000_076_381_211_9e-6;
const PACKING_G: f64 = 4.803_486_150_350_533e-3;
const PACKING_BULK: f64 = 0.182_323_357_677_786_18;

#[test]
fn moduli_json_report_of_a_hand_made_packing() {
    let dir = temp();
    let packing = data("packing_d2_n16.json");
    let r = jamrec(
        dir.path(),
        &["moduli", packing.to_str().expect("UTF-8"), "--json"],
    );
    assert_success(&r);
    assert!(r.stderr.is_empty(), "{}", r.describe());
    let v: Value = serde_json::from_str(&r.stdout).expect("stdout is one JSON document");
    for key in [
        "pressure",
        "energy",
        "phi",
        "shear_stress",
        "g",
        "g_affine",
        "g_nonaffine",
        "g_numeric",
        "bulk",
    ] {
        assert!(num(&v, key).is_finite(), "{key} in {v}");
    }
    for key in [
        "n",
        "dim",
        "n_contacts",
        "n_contacts_all",
        "n_rattlers",
        "n_nonrattlers",
    ] {
        assert!(v[key].is_u64(), "{key} in {v}");
    }
    assert_eq!(v["n"], 16);
    assert_eq!(v["dim"], 2);
    assert_eq!(v["n_rattlers"], 2);
    assert_eq!(v["rattlers"], serde_json::json!([7, 14]));
    assert_eq!(v["n_nonrattlers"], 14);
    assert_eq!(v["n_contacts"], 27);
    assert_eq!(v["excess_contacts"], 0, "isostatic: 2 N' - 1 = 27 contacts");
    assert_eq!(v["solver"], "cholesky");
    let stress = v["stress"].as_array().expect("stress");
    assert_eq!(stress.len(), 4);
    let s = |i: usize| stress[i].as_f64().expect("number");
    let p = num(&v, "pressure");
    assert!(close(p, 0.5 * (s(0) + s(3)), 1e-14), "P = tr(stress) / d");
    assert!(close(p, PACKING_PRESSURE, 1e-9), "P = {p:e}");
    assert!(
        p > 1e-6 && p <= (1.0 + ZETA) * 1e-6,
        "in the window of its target"
    );

    let (g, ga, gn) = (num(&v, "g"), num(&v, "g_affine"), num(&v, "g_nonaffine"));
    assert!(g > 0.0 && ga > 0.0 && gn > 0.0);
    assert!(
        close(g, ga - gn, 1e-12),
        "G = G_a - G_n: {g} vs {}",
        ga - gn
    );
    assert!(close(g, PACKING_G, 1e-9), "G = {g:e}");
    let g_num = num(&v, "g_numeric");
    assert!(close(g_num, g, 1e-4), "numeric G {g_num:e} vs {g:e}");
    assert!(close(num(&v, "bulk"), PACKING_BULK, 1e-9));

    // --no-numeric skips the numerical G and changes nothing else.
    let r2 = jamrec(
        dir.path(),
        &[
            "moduli",
            packing.to_str().expect("UTF-8"),
            "--json",
            "--no-numeric",
        ],
    );
    assert_success(&r2);
    let mut v2: Value = serde_json::from_str(&r2.stdout).expect("JSON");
    assert!(v2["g_numeric"].is_null(), "{}", v2["g_numeric"]);
    let mut v1 = v.clone();
    for o in [&mut v1, &mut v2] {
        let o = o.as_object_mut().expect("object");
        o.remove("g_numeric");
        o.remove("g_numeric_converged");
    }
    assert_eq!(v1, v2);
}

#[test]
fn moduli_human_report_of_a_hand_made_packing() {
    let dir = temp();
    let packing = data("packing_d2_n16.json");
    let r = jamrec(dir.path(), &["moduli", packing.to_str().expect("UTF-8")]);
    assert_success(&r);
    assert!(r.stderr.is_empty(), "{}", r.describe());
    let lines: Vec<&str> = r.stdout.lines().collect();
    assert!(
        lines[0].starts_with("packing ") && lines[0].ends_with("(2D, N = 16, alpha = 2)"),
        "{}",
        lines[0]
    );
    // The value after a label (the last column).
    let value = |label: &str| -> &str {
        lines
            .iter()
            .find(|l| l.starts_with(label))
            .unwrap_or_else(|| panic!("a line {label:?}\n{}", r.stdout))
            .split_whitespace()
            .last()
            .expect("a value")
    };
    let f = |label: &str| -> f64 {
        value(label)
            .parse()
            .unwrap_or_else(|e| panic!("{label}: {e}"))
    };
    assert_eq!(value("rattlers"), "2");
    assert_eq!(value("N' (non-rattlers)"), "14");
    assert_eq!(value("N_c (backbone)"), "27");
    assert_eq!(value("contacts (all)"), "27");
    assert_eq!(value("N_c - N_c^0"), "0");
    let (p, g, ga, gn) = (f("pressure P"), f("G = G_a - G_n"), f("G_a "), f("G_n "));
    assert!(close(p, PACKING_PRESSURE, 1e-11), "{p:e}");
    assert!(close(g, PACKING_G, 1e-11), "{g:e}");
    assert!(close(g, ga - gn, 1e-10), "printed to 13 digits");
    assert!(close(f("G numeric"), g, 1e-4));
    assert!(close(f("B "), PACKING_BULK, 1e-11));
    assert!(close(f("phi"), 0.813_243_148_854, 1e-11));
    assert_eq!(value("solver"), "cholesky");

    let skipped = jamrec(
        dir.path(),
        &["moduli", packing.to_str().expect("UTF-8"), "--no-numeric"],
    );
    assert_success(&skipped);
    assert!(skipped.stdout.contains("G numeric              (skipped)"));
}

#[test]
fn moduli_of_a_recorded_state_match_the_recorded_moduli() {
    let dir = temp();
    assert_success(&run_fast(
        dir.path(),
        &["--quiet", "--no-timings", "--jsonl", "copy.jsonl"],
    ));
    let records = read_records(&dir.path().join("copy.jsonl"));
    let header = &records[0]["message"];
    let states = messages(&records, "/packing/state");
    let (k, state) = states
        .iter()
        .enumerate()
        .min_by(|a, b| num(a.1, "pressure").total_cmp(&num(b.1, "pressure")))
        .expect("a state");
    assert_eq!(k, 0, "the lowest pressure is the first target's");
    let d = state["dim"].as_u64().expect("dim") as usize;
    let flat: Vec<f64> = state["positions"]
        .as_array()
        .expect("positions")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect();
    let positions: Vec<&[f64]> = flat.chunks(d).collect();
    let file = serde_json::json!({
        "dim": d,
        "alpha": header["alpha"],
        "box_length": state["box_len"],
        "strain": state["strain"],
        "diameters": state["diameters"],
        "positions": positions,
    });
    fs::write(
        dir.path().join("state.json"),
        serde_json::to_string_pretty(&file).expect("serialize"),
    )
    .expect("write");
    let r = jamrec(
        dir.path(),
        &["moduli", "state.json", "--json", "--no-numeric"],
    );
    assert_success(&r);
    let v: Value = serde_json::from_str(&r.stdout).expect("JSON");
    let recorded = messages(&records, "/moduli")
        .into_iter()
        .find(|m| m["state_index"] == state["state_index"])
        .expect("the state's moduli");
    for key in [
        "pressure",
        "g",
        "g_affine",
        "g_nonaffine",
        "bulk",
        "shear_stress",
    ] {
        assert!(
            close(num(&v, key), num(recorded, key), 1e-9),
            "{key}: {} vs recorded {}",
            v[key],
            recorded[key]
        );
    }
    assert!(close(num(&v, "pressure"), num(state, "pressure"), 1e-9));
    assert_eq!(v["n_contacts"], recorded["n_contacts"]);
    assert_eq!(v["excess_contacts"], state["excess_contacts"]);
    assert_eq!(v["rattlers"], state["rattlers"]);
}

/// A recorded state as a JSON packing file, its positions moved by
/// `displacement` in a fixed direction per particle (angle `i` times the
/// golden angle in the x-y plane).
fn packing_json(header: &Value, state: &Value, displacement: f64) -> String {
    let d = state["dim"].as_u64().expect("dim") as usize;
    let positions: Vec<Vec<f64>> = state["positions"]
        .as_array()
        .expect("positions")
        .chunks(d)
        .enumerate()
        .map(|(i, x)| {
            let angle = i as f64 * 2.399_963_229_728_653;
            let u = [angle.cos(), angle.sin(), 0.0];
            x.iter()
                .enumerate()
                .map(|(a, v)| v.as_f64().expect("number") + displacement * u[a])
                .collect()
        })
        .collect();
    serde_json::to_string(&serde_json::json!({
        "dim": d,
        "alpha": header["alpha"],
        "box_length": state["box_len"],
        "strain": state["strain"],
        "diameters": state["diameters"],
        "positions": positions,
    }))
    .expect("serialize")
}

/// `jamrec moduli --json --no-numeric FILE [--relax]`.
fn moduli_json(dir: &Path, file: &str, relax: bool) -> Value {
    let mut args = vec!["moduli", file, "--json", "--no-numeric"];
    if relax {
        args.push("--relax");
    }
    let r = jamrec(dir, &args);
    assert_success(&r);
    serde_json::from_str(&r.stdout).expect("JSON")
}

/// The force balance in floors (issue 22 item 3) on every result, and
/// `--relax`. On an exported state the figure is the one the protocol
/// recorded for it (the same positions, the same measure), within the 4
/// floors it calls converged. Moved by 1e-6 (1e-3 to 1e-5 of the smallest
/// overlap at these pressures) the state is far out of balance; `--relax`
/// (Newton alone here) brings it back within 4 floors, to the same P, G
/// and B. Both are balanced to their floor on the same network, so they
/// differ by the residual displacement, at most |F| / lambda_min with
/// |F| <= 4 floors of the mean contact force, each: P moves by at most 8
/// floor ratios times the condition number lambda_max / lambda_min (both
/// recorded), G and B, second derivatives through M^+, by at most that
/// times the condition number again.
#[test]
fn moduli_force_balance_in_floors_and_relax() {
    let dir = temp();
    assert_success(&jamrec(
        dir.path(),
        &[
            "run",
            "--n",
            "16",
            "--p-min",
            "1e-3",
            "--p-max",
            "1e-2",
            "--per-decade",
            "1",
            "--no-brackets",
            "--quiet",
            "--no-timings",
            "--jsonl",
            "copy.jsonl",
        ],
    ));
    let records = read_records(&dir.path().join("copy.jsonl"));
    let header = &records[0]["message"];
    let states = messages(&records, "/packing/state");
    assert_eq!(states.len(), 2);
    for state in states {
        let k = state["state_index"].as_u64().unwrap_or(0).to_string();
        let xyz = format!("s{k}.xyz");
        assert_success(&jamrec(
            dir.path(),
            &[
                "export",
                &format!("runs/{RUN_ID}.mcap"),
                "--state",
                &k,
                "--out",
                &xyz,
            ],
        ));
        let given = moduli_json(dir.path(), &xyz, false);
        assert!(given["relax"].is_null());
        let recorded = num(state, "max_force_ratio") / num(state, "force_floor_ratio");
        let floors = num(&given, "force_balance_floors");
        assert!(
            close(floors, recorded, 1e-12) && floors <= 4.0,
            "state {k}: {floors} floors, recorded {recorded}"
        );
        for key in ["max_force_ratio", "force_floor_ratio", "mean_contact_force"] {
            assert!(close(num(&given, key), num(state, key), 1e-12), "{key}");
        }
        assert!(close(
            num(&given, "max_force_ratio"),
            floors * num(&given, "force_floor_ratio"),
            1e-15
        ));

        fs::write(
            dir.path().join("moved.json"),
            packing_json(header, state, 1e-6),
        )
        .expect("write");
        let moved = moduli_json(dir.path(), "moved.json", false);
        let moved_floors = num(&moved, "force_balance_floors");
        assert!(
            moved_floors > 1e6,
            "state {k}: moved, {moved_floors} floors"
        );
        let relaxed = moduli_json(dir.path(), "moved.json", true);
        let r = &relaxed["relax"];
        assert_eq!(r["method"], "newton", "{r}");
        assert_eq!(r["newton"], "converged", "{r}");
        assert!(r["newton_steps"].as_u64().expect("steps") >= 1, "{r}");
        let back = num(r, "max_displacement");
        // Back by the displacement, give or take the translation of the pinned
        // particle's own (Newton keeps it fixed).
        assert!(back > 0.5e-6 && back < 3e-6, "moved back by {back:e}");
        let relaxed_floors = num(&relaxed, "force_balance_floors");
        assert!(
            relaxed_floors <= 4.0,
            "state {k}: relaxed, {relaxed_floors} floors"
        );
        let kappa = num(state, "lambda_max") / num(state, "lambda_min");
        let p_tol = 8.0 * num(state, "force_floor_ratio") * kappa;
        for (key, tol) in [
            ("pressure", p_tol),
            ("g", p_tol * kappa),
            ("bulk", p_tol * kappa),
        ] {
            let (a, b) = (num(&relaxed, key), num(&given, key));
            assert!(
                close(a, b, tol),
                "state {k}: relaxed {key} {a:e} vs {b:e} (rel {:.1e} > {tol:.1e})",
                (a - b).abs() / b.abs()
            );
        }
        assert_eq!(relaxed["n_contacts"], given["n_contacts"]);
        assert_eq!(relaxed["rattlers"], given["rattlers"]);
    }

    // The human report prints the figures, and what --relax did.
    let r = jamrec(
        dir.path(),
        &["moduli", "moved.json", "--no-numeric", "--relax"],
    );
    assert_success(&r);
    for needle in [
        "relaxed (--relax)      newton: ",
        "force balance (floors) ",
        "max |F_i| / <|f_ij|>   ",
    ] {
        assert!(r.stdout.contains(needle), "{needle}\n{}", r.describe());
    }
}

/// `--relax` on a packing that does not jam: one line, exit 2 (bad
/// input), nothing on stdout. Without `--relax` the same packing is
/// measured as given: no backbone, no force balance to judge.
#[test]
fn moduli_relax_of_a_packing_that_does_not_jam_exits_2() {
    let dir = temp();
    // The lowest recorded state of the fast run, dilated by 1 %: every
    // overlap (about 1e-7) opens.
    let text = fs::read_to_string(data("packing_d2_n16.json")).expect("read");
    let mut v: Value = serde_json::from_str(&text).expect("JSON");
    let s = 1.01;
    v["box_length"] = serde_json::json!(num(&v, "box_length") * s);
    for x in v["positions"].as_array_mut().expect("positions") {
        for c in x.as_array_mut().expect("a position") {
            *c = serde_json::json!(c.as_f64().expect("number") * s);
        }
    }
    fs::write(dir.path().join("dilute.json"), v.to_string()).expect("write");
    for extra in [&[][..], &["--json"][..]] {
        let mut args = vec!["moduli", "dilute.json", "--relax"];
        args.extend_from_slice(extra);
        let r = jamrec(dir.path(), &args);
        assert_input_error(&r, &["--relax: the packing does not jam", "P = 0"]);
    }
    let given = moduli_json(dir.path(), "dilute.json", false);
    assert_eq!(given["pressure"], 0.0);
    assert!(given["force_balance_floors"].is_null(), "{given}");
    let r = jamrec(dir.path(), &["moduli", "dilute.json", "--no-numeric"]);
    assert_success(&r);
    assert!(r.stdout.contains("force balance (floors) (no backbone)"));
}

/// A reader that goes away (`jamrec moduli F --json | head -1`) must not
/// make the binary panic.
#[test]
fn moduli_does_not_panic_when_stdout_is_closed() {
    let dir = temp();
    let packing = data("packing_d2_n16.json");
    let mut child = Command::new(JAMREC)
        .args(["moduli", packing.to_str().expect("UTF-8"), "--json"])
        .current_dir(dir.path())
        .env_remove("RUST_BACKTRACE")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

// ---------------------------------------------------------------------------
// 7. --jsonl copy
// ---------------------------------------------------------------------------

#[test]
fn jsonl_flag_writes_a_copy_of_the_recorded_messages() {
    let dir = temp();
    let r = run_fast(dir.path(), &["--jsonl", "copy.jsonl", "--out", "rec"]);
    assert_success(&r);
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("copy.jsonl"),
            PathBuf::from("rec"),
            PathBuf::from(format!("rec/{RUN_ID}.mcap")),
        ]
    );
    assert_finished_mcap(&recording(dir.path(), "rec", RUN_ID));
    let records = read_records(&dir.path().join("copy.jsonl"));
    assert_eq!(messages(&records, "/packing/state").len(), TARGETS.len());
    assert_recording_matches(dir.path(), &format!("rec/{RUN_ID}.mcap"), &records);
    assert_eq!(
        r.stdout.lines().last(),
        Some(format!("recording: rec/{RUN_ID}.mcap").as_str())
    );
}

// ---------------------------------------------------------------------------
// 8. jamrec inspect
// ---------------------------------------------------------------------------

#[test]
fn inspect_json_of_a_finished_run_matches_its_jsonl_copy() {
    let dir = temp();
    assert_success(&run_fast(dir.path(), &["--quiet", "--jsonl", "copy.jsonl"]));
    let records = read_records(&dir.path().join("copy.jsonl"));
    let file = format!("runs/{RUN_ID}.mcap");
    let before = tree(dir.path());

    let v = inspect(dir.path(), &file);
    let mut keys: Vec<_> = v
        .as_object()
        .expect("an object")
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "complete",
            "corrupt",
            "damage",
            "damaged",
            "format",
            "has_run_end",
            "indexed",
            "last_state",
            "messages",
            "metadata",
            "newton_failed_trials",
            "path",
            "recorded_states",
            "run_end",
            "run_id",
            "topics",
            "unconverged_states"
        ],
        "{v}"
    );
    // The convergence counts, counted here from the JSONL copy.
    let states = messages(&records, "/packing/state");
    let unconverged = states
        .iter()
        .filter(|s| s["converged"].as_bool() != Some(true))
        .count();
    assert_eq!(
        v["recorded_states"].as_u64(),
        Some(states.len() as u64),
        "{v}"
    );
    assert_eq!(
        v["unconverged_states"].as_u64(),
        Some(unconverged as u64),
        "{v}"
    );
    let failed = messages(&records, "/compression/step")
        .iter()
        .filter(|s| {
            s["minimizer_status"].as_i64()
                == Some(jamrec::msg::MinimizerStatus::NewtonFailed as i64)
        })
        .count();
    assert_eq!(
        v["newton_failed_trials"].as_u64(),
        Some(failed as u64),
        "{v}"
    );
    let end = &messages(&records, "/run/end")[0];
    assert_eq!(
        v["run_end"]["message"],
        end["message"].as_str().unwrap_or(""),
        "{v}"
    );
    assert_eq!(v["path"], file.as_str());
    assert_eq!(v["run_id"], RUN_ID);
    assert_eq!(v["complete"], true, "{v}");
    assert_eq!(v["indexed"], true, "{v}");
    assert_eq!(v["has_run_end"], true, "{v}");
    assert!(v["damage"].is_null(), "{v}");
    assert_eq!(v["damaged"], false, "{v}");
    assert_eq!(v["corrupt"], false, "{v}");
    assert_eq!(v["messages"].as_u64(), Some(records.len() as u64));
    let counts = inspected_counts(&v);
    assert_eq!(
        counts,
        topic_counts(&records),
        "topic counts of the JSONL copy"
    );
    assert_eq!(counts["/run/header"], 1);
    assert_eq!(counts["/run/end"], 1);
    assert_eq!(counts["/packing/state"], TARGETS.len() as u64);

    let header = &records[0]["message"];
    let format = &header["format"];
    let version = format!(
        "{}.{}",
        format["major"].as_u64().expect("format.major"),
        format["minor"].as_u64().unwrap_or(0)
    );
    assert_eq!(v["format"], version.as_str(), "{v}");

    let last = *messages(&records, "/packing/state")
        .last()
        .expect("a state");
    assert_eq!(v["last_state"]["state_index"], last["state_index"], "{v}");
    assert_eq!(
        num(&v["last_state"], "pressure"),
        num(last, "pressure"),
        "{v}"
    );

    let meta = &v["metadata"];
    assert_eq!(meta["run_id"], RUN_ID, "{meta}");
    assert_eq!(meta["crate_version"], env!("CARGO_PKG_VERSION"), "{meta}");
    assert_eq!(meta["format_version"], version.as_str(), "{meta}");
    assert_eq!(meta["dim"], "2", "{meta}");
    assert_eq!(meta["n"], "16", "{meta}");
    assert_eq!(meta["seed"], "1", "{meta}");
    assert_eq!(meta["command_line"], header["command_line"], "{meta}");

    // The text report says the same.
    let r = jamrec(dir.path(), &["inspect", &file]);
    assert_success(&r);
    assert!(r.stderr.is_empty(), "{}", r.describe());
    let lines: Vec<&str> = r.stdout.lines().collect();
    assert_eq!(
        lines[0],
        format!("{file}: {} messages, complete", records.len()),
        "{}",
        r.stdout
    );
    assert_eq!(
        lines[1],
        format!("run {RUN_ID} (2D, N = 16, alpha = 2, seed 1)")
    );
    for (t, c) in &counts {
        assert!(
            lines
                .iter()
                .any(|l| l.split_whitespace().collect::<Vec<_>>() == [t.as_str(), &c.to_string()]),
            "a line `{t} {c}`\n{}",
            r.stdout
        );
    }
    assert!(
        lines.iter().any(|l| l.starts_with(&format!(
            "last accepted state {} at P = ",
            last["state_index"]
        ))),
        "{}",
        r.stdout
    );
    assert!(!r.stdout.contains("damage"), "{}", r.stdout);
    assert_eq!(tree(dir.path()), before, "inspect writes no files");
}

/// Files that are not recordings: `inspect` and `view` exit 2 with one line
/// naming the file, and write nothing.
#[test]
fn inspect_and_view_reject_files_that_are_not_recordings() {
    let dir = temp();
    fs::write(dir.path().join("empty.mcap"), "").expect("write");
    fs::write(dir.path().join("text.mcap"), "not a recording\n").expect("write");
    copy_data("small.toml", dir.path());
    let cases: &[(&str, &[&str])] = &[
        ("missing.mcap", &["missing.mcap", "No such file"]),
        ("empty.mcap", &["empty.mcap", "empty"]),
        ("text.mcap", &["text.mcap", "not an mcap recording"]),
        ("small.toml", &["small.toml", "not an mcap recording"]),
    ];
    let before = tree(dir.path());
    for (file, needles) in cases {
        for args in [
            &["inspect", file][..],
            &["inspect", file, "--json"][..],
            &["view", file][..],
            &["view", file, "--save", "out.rrd"][..],
        ] {
            let r = jamrec(dir.path(), args);
            assert_input_error(&r, needles);
            assert_eq!(tree(dir.path()), before, "{args:?} wrote files");
        }
    }
}

/// A damaged recording: `inspect` prints its report (what comes before the
/// damage), then one `error:` line saying what was lost, and exits 3; a
/// crashed run's `.partial` cut the same way is not damaged (exit 0).
#[test]
fn inspect_reports_a_damaged_recording_and_exits_3() {
    let dir = temp();
    // The reference protocol's recording of this ladder spans several
    // chunks (the Newton protocol's is smaller); the damage goes in the third.
    assert_success(&run_fast(
        dir.path(),
        &["--quiet", "--no-timings", "--protocol", "reference"],
    ));
    let file = format!("runs/{RUN_ID}.mcap");
    let mcap = fs::read(dir.path().join(&file)).expect("read the recording");
    let whole = inspect(dir.path(), &file)["messages"]
        .as_u64()
        .expect("a message count");
    let ends = chunk_ends(&mcap);
    // A byte flipped inside the third chunk, and the file cut inside it.
    let mut flipped = mcap.clone();
    flipped[(ends[1] + ends[2]) / 2] ^= 0x40;
    fs::write(dir.path().join("flipped.mcap"), &flipped).expect("write");
    fs::write(
        dir.path().join("cut.mcap"),
        &mcap[..(ends[1] + ends[2]) / 2],
    )
    .expect("write");
    fs::write(
        dir.path().join("cut.mcap.partial"),
        &mcap[..(ends[1] + ends[2]) / 2],
    )
    .expect("write");
    for (name, corrupt) in [("flipped.mcap", true), ("cut.mcap", false)] {
        let r = jamrec(dir.path(), &["inspect", name, "--json"]);
        assert_eq!(r.code, Some(3), "{}", r.describe());
        assert!(
            r.stderr.starts_with(&format!("error: {name} is damaged: "))
                && r.stderr.lines().count() == 1,
            "{}",
            r.describe()
        );
        let v: Value = serde_json::from_str(&r.stdout).expect("one JSON document");
        assert_eq!(v["damaged"], true, "{v}");
        assert_eq!(v["corrupt"], corrupt, "{v}");
        assert_eq!(v["complete"], false, "{v}");
        let n = v["messages"].as_u64().expect("a count");
        assert!(
            n > 0 && n < whole,
            "{n} of {whole} messages before the damage"
        );
        let text = jamrec(dir.path(), &["inspect", name]);
        assert_eq!(text.code, Some(3), "{}", text.describe());
        assert!(
            text.stdout
                .starts_with(&format!("{name}: {n} messages, DAMAGED\n")),
            "{}",
            text.describe()
        );
        assert!(text.stdout.contains("\ndamage: "), "{}", text.describe());
    }
    let partial = inspect(dir.path(), "cut.mcap.partial");
    assert_eq!(partial["damaged"], false, "{partial}");
    assert!(partial["damage"].is_string(), "{partial}");
}

// ---------------------------------------------------------------------------
// 9. jamrec view and --rerun-save
// ---------------------------------------------------------------------------

/// Asserts that `path` is a non-empty Rerun file.
fn assert_rrd(path: &Path) {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    assert!(bytes.len() > RRD_MAGIC.len(), "{} is empty", path.display());
    assert!(
        bytes.starts_with(RRD_MAGIC),
        "{} starts with {:?}, not {RRD_MAGIC:?}",
        path.display(),
        &bytes[..bytes.len().min(8)]
    );
}

#[test]
fn view_saves_an_rrd_beside_the_recording_and_needs_force_to_overwrite_it() {
    let dir = temp();
    assert_success(&run_fast(dir.path(), &["--quiet", "--no-timings"]));
    let file = format!("runs/{RUN_ID}.mcap");
    let mcap = fs::read(dir.path().join(&file)).expect("read the recording");
    let n = inspect(dir.path(), &file)["messages"]
        .as_u64()
        .expect("a message count");

    // Default: RUN.rrd next to the recording.
    let r = jamrec(dir.path(), &["view", &file]);
    assert_success(&r);
    assert!(r.stderr.is_empty(), "{}", r.describe());
    let rrd_name = format!("runs/{RUN_ID}.rrd");
    assert_eq!(
        r.stdout,
        format!("{n} messages of {RUN_ID} into {rrd_name}\n"),
        "{}",
        r.describe()
    );
    let rrd = dir.path().join(&rrd_name);
    assert_rrd(&rrd);
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("runs"),
            PathBuf::from(&file),
            PathBuf::from(&rrd_name)
        ]
    );

    // A second view refuses to overwrite it.
    let first = fs::read(&rrd).expect("read");
    let r = jamrec(dir.path(), &["view", &file]);
    assert_input_error(&r, &[&rrd_name, "exists", "--force"]);
    assert_eq!(fs::read(&rrd).expect("read"), first, "untouched");

    // --force replaces it.
    fs::write(&rrd, "stale\n").expect("write");
    let r = jamrec(dir.path(), &["view", &file, "--force"]);
    assert_success(&r);
    assert_rrd(&rrd);

    // --save elsewhere, with the same overwrite rule.
    let r = jamrec(dir.path(), &["view", &file, "--save", "other.rrd"]);
    assert_success(&r);
    assert_eq!(
        r.stdout,
        format!("{n} messages of {RUN_ID} into other.rrd\n")
    );
    assert_rrd(&dir.path().join("other.rrd"));
    let r = jamrec(dir.path(), &["view", &file, "--save", "other.rrd"]);
    assert_input_error(&r, &["other.rrd", "exists", "--force"]);

    // Never onto the recording itself, not even with --force.
    for extra in [&[][..], &["--force"][..]] {
        let mut args = vec!["view", file.as_str(), "--save", file.as_str()];
        args.extend_from_slice(extra);
        let r = jamrec(dir.path(), &args);
        assert_input_error(&r, &["--save", "the recording itself"]);
    }
    assert_eq!(
        fs::read(dir.path().join(&file)).expect("read"),
        mcap,
        "view never changes the recording"
    );
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("other.rrd"),
            PathBuf::from("runs"),
            PathBuf::from(&file),
            PathBuf::from(&rrd_name)
        ]
    );
}

#[test]
fn rerun_save_writes_an_rrd_and_must_not_overlap_another_output() {
    let dir = temp();
    // The same file as --jsonl, however spelled.
    for (jsonl, rrd) in [
        ("same.out", "same.out"),
        ("./same.out", "same.out"),
        ("same.out", "runs/../same.out"),
    ] {
        let r = run_fast(
            dir.path(),
            &["--quiet", "--jsonl", jsonl, "--rerun-save", rrd],
        );
        assert_input_error(&r, &["--rerun-save", "overlaps"]);
        assert!(tree(dir.path()).is_empty(), "{:?}", tree(dir.path()));
    }
    // The run's own recording.
    let own = format!("runs/{RUN_ID}.mcap");
    let r = run_fast(dir.path(), &["--quiet", "--rerun-save", &own]);
    assert_input_error(&r, &["--rerun-save", "overlaps"]);
    assert!(tree(dir.path()).is_empty(), "{:?}", tree(dir.path()));

    // A run that also streams into an .rrd file.
    let r = run_fast(
        dir.path(),
        &[
            "--quiet",
            "--jsonl",
            "copy.jsonl",
            "--rerun-save",
            "live.rrd",
        ],
    );
    assert_success(&r);
    assert!(r.stderr.is_empty(), "{}", r.describe());
    assert_rrd(&dir.path().join("live.rrd"));
    assert_finished_mcap(&recording(dir.path(), "runs", RUN_ID));
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("copy.jsonl"),
            PathBuf::from("live.rrd"),
            PathBuf::from("runs"),
            PathBuf::from(&own)
        ]
    );
    // An existing .rrd needs --force.
    let before = tree(dir.path());
    let r = run_fast(
        dir.path(),
        &["--quiet", "--out", "again", "--rerun-save", "live.rrd"],
    );
    assert_input_error(&r, &["live.rrd", "exists", "--force"]);
    assert_eq!(tree(dir.path()), before);
}

// ---------------------------------------------------------------------------
// 10. --resume-from and --from-state
// ---------------------------------------------------------------------------

/// A finished [`FAST`] run in `dir` with `--no-timings`: `runs/<id>.mcap`
/// and the copy `orig.jsonl`. Returns the messages and the table.
fn finished_run(dir: &Path) -> (Vec<Value>, String) {
    let r = run_fast(dir, &["--no-timings", "--jsonl", "orig.jsonl"]);
    assert_success(&r);
    assert_finished_mcap(&recording(dir, "runs", RUN_ID));
    (read_records(&dir.join("orig.jsonl")), r.stdout)
}

/// Stdout of a run without its last line (`recording: ...`).
/// Stdout of a run without its last line (`recording: ...`) and without the
/// wall time that ends the summary line (the run's own, even with
/// `--no-timings`, which concerns the files).
fn table_of(stdout: &str) -> Vec<&str> {
    let mut lines: Vec<&str> = stdout.lines().collect();
    let last = lines.pop().expect("a table");
    assert!(last.starts_with("recording: "), "{stdout}");
    // The counts line ends with the wall time; the analysis line after it
    // (families, changes) is deterministic.
    let summary = lines
        .iter_mut()
        .find(|l| l.contains(" FIRE iterations, "))
        .expect("a summary line");
    let (counts, secs) = summary.rsplit_once(", ").expect("`, <secs> s`");
    assert!(secs.ends_with(" s"), "{summary}");
    *summary = counts;
    lines
}

#[test]
fn resume_from_with_a_physics_flag_exits_2_naming_the_flag() {
    let dir = temp();
    finished_run(dir.path());
    copy_data("small.toml", dir.path());
    let from = format!("runs/{RUN_ID}.mcap");
    let cases: &[&[&str]] = &[
        &["--dim", "2"],
        &["--n", "16"],
        &["--alpha", "2"],
        &["--seed", "2"],
        &["--p-min", "1e-6"],
        &["--p-max", "1e-5"],
        &["--per-decade", "2"],
        &["--zeta", "1e-7"],
        &["--numeric-g"],
        &["--numeric-dgamma", "1e-6"],
        &["--seed-pressure", "1e-7"],
        &["--bracket-width", "1e-4"],
        &["--no-brackets"],
        &["--dphi-initial", "0.01"],
        &["--max-fire-iterations", "1000"],
        &["--size-ratio", "1.4"],
        &["--config", "small.toml"],
    ];
    let before = tree(dir.path());
    for flags in cases {
        for from_state in [&[][..], &["--from-state", "1"][..]] {
            let mut args = vec!["run", "--resume-from", from.as_str(), "--out", "fork"];
            args.extend_from_slice(from_state);
            args.extend_from_slice(flags);
            let r = jamrec(dir.path(), &args);
            assert_input_error(&r, &["--resume-from", flags[0]]);
            assert_eq!(tree(dir.path()), before, "{args:?} wrote files");
        }
    }
    // Two at once: both are named.
    let r = jamrec(
        dir.path(),
        &[
            "run",
            "--resume-from",
            &from,
            "--out",
            "fork",
            "--n",
            "16",
            "--seed",
            "2",
        ],
    );
    assert_input_error(&r, &["--n", "--seed"]);
    assert_eq!(tree(dir.path()), before);
}

#[test]
fn from_state_without_resume_from_exits_2() {
    let dir = temp();
    for args in [
        &["run", "--from-state", "1"][..],
        &["run", "--quiet", "--n", "16", "--from-state", "0"][..],
    ] {
        let r = jamrec(dir.path(), args);
        assert_input_error(&r, &["--resume-from"]);
        assert!(tree(dir.path()).is_empty(), "{:?}", tree(dir.path()));
    }
}

#[test]
fn resume_from_a_missing_empty_or_foreign_file_exits_2_and_leaves_nothing() {
    let dir = temp();
    fs::write(dir.path().join("empty.mcap"), "").expect("write");
    fs::write(dir.path().join("text.mcap"), "not a recording\n").expect("write");
    copy_data("packing_d2_n16.json", dir.path());
    let cases: &[(&str, &[&str])] = &[
        ("missing.mcap", &["missing.mcap", "No such file"]),
        ("empty.mcap", &["empty.mcap", "empty"]),
        ("text.mcap", &["text.mcap", "not an mcap recording"]),
        (
            "packing_d2_n16.json",
            &["packing_d2_n16.json", "not an mcap recording"],
        ),
    ];
    let before = tree(dir.path());
    for (file, needles) in cases {
        for extra in [
            &[][..],
            &["--out", "fork"][..],
            &["--from-state", "1", "--jsonl", "c.jsonl"][..],
        ] {
            let mut args = vec!["run", "--quiet", "--resume-from", file];
            args.extend_from_slice(extra);
            let r = jamrec(dir.path(), &args);
            assert_input_error(&r, needles);
            assert_eq!(tree(dir.path()), before, "{args:?} left files");
        }
    }
}

/// Forking a finished run at any of its states (and at the default, the last
/// one) gives a new recording with the same messages and the same table.
#[test]
fn forking_a_finished_run_reproduces_its_messages() {
    let dir = temp();
    let (original, table) = finished_run(dir.path());
    let orig_bytes = fs::read(dir.path().join("orig.jsonl")).expect("read");
    let from = format!("runs/{RUN_ID}.mcap");
    let mcap = fs::read(dir.path().join(&from)).expect("read");
    for k in [Some("1"), Some("0"), Some("2"), None] {
        let name = format!("fork-{}", k.unwrap_or("last"));
        let jsonl = format!("{name}.jsonl");
        let mut args = vec![
            "run",
            "--resume-from",
            from.as_str(),
            "--out",
            name.as_str(),
            "--no-timings",
            "--jsonl",
            jsonl.as_str(),
        ];
        if let Some(k) = k {
            args.extend_from_slice(&["--from-state", k]);
        }
        let r = jamrec(dir.path(), &args);
        assert_success(&r);
        assert!(r.stderr.is_empty(), "{}", r.describe());
        let own = format!("{name}/{RUN_ID}.mcap");
        assert_finished_mcap(&dir.path().join(&own));
        assert_eq!(
            r.stdout.lines().last(),
            Some(format!("recording: {own}").as_str()),
            "{}",
            r.describe()
        );
        assert_eq!(
            table_of(&r.stdout),
            table_of(&table),
            "the table of --from-state {k:?}"
        );
        let fork = read_records(&dir.path().join(&jsonl));
        assert_eq!(fork.len(), original.len(), "--from-state {k:?}");
        for (i, (a, b)) in original.iter().zip(&fork).enumerate() {
            assert_eq!(a, b, "--from-state {k:?}: message {} differs", i + 1);
        }
        assert!(
            fs::read(dir.path().join(&jsonl)).expect("read") == orig_bytes,
            "--from-state {k:?}: the JSON Lines copies differ"
        );
        assert_recording_matches(dir.path(), &own, &original);
    }
    assert_eq!(
        fs::read(dir.path().join(&from)).expect("read"),
        mcap,
        "the original is untouched"
    );
    assert_no_partial(dir.path());
}

/// A recording whose header has protocol NEWTON and secant steps (the
/// hybrid `jamrec study` ran for `secant = true` before its `protocol` key)
/// is not continued: exit 2, one line naming the combination, nothing
/// written.
#[test]
fn resume_from_a_newton_header_with_secant_steps_exits_2() {
    use jamrec::record::{McapOptions, McapSink, Message, Sink};
    let dir = temp();
    finished_run(dir.path());
    let rec = jamrec::record::read_recording(&recording(dir.path(), "runs", RUN_ID)).expect("read");
    let path = dir.path().join("hybrid.mcap");
    let mut sink = McapSink::create(&path, false, McapOptions::default()).expect("create");
    for m in rec.messages {
        let m = match m {
            Message::Header(mut h) => {
                assert_eq!(h.protocol, jamrec::msg::Protocol::Newton as i32);
                h.secant_steps = true;
                Message::Header(h)
            }
            other => other,
        };
        sink.emit(&m).expect("emit");
    }
    sink.finish().expect("finish");
    let before = tree(dir.path());
    let r = jamrec(
        dir.path(),
        &["run", "--resume-from", "hybrid.mcap", "--out", "fork"],
    );
    assert_input_error(&r, &["cannot resume", "protocol NEWTON with secant_steps"]);
    assert_eq!(tree(dir.path()), before, "nothing written");
}

/// A fork needs a state the recording holds, and does not replace the
/// recording it reads without `--force`; either refusal leaves nothing: no
/// output directory, no `.mcap`, no `.partial`, no `--jsonl` or
/// `--rerun-save` file.
#[test]
fn resume_from_rejects_a_missing_state_and_its_own_recording() {
    let dir = temp();
    finished_run(dir.path());
    let from = format!("runs/{RUN_ID}.mcap");
    let before = tree(dir.path());

    let r = jamrec(dir.path(), &["run", "--quiet", "--resume-from", &from]);
    assert_input_error(&r, &[&from, "resumed from", "--force"]);
    assert_eq!(tree(dir.path()), before);

    let cases: &[&[&str]] = &[
        &["--out", "fork"],
        &["--out", "fork", "--jsonl", "f.jsonl"],
        &["--out", "fork", "--rerun-save", "f.rrd"],
        &["--out", "runs", "--force"],
    ];
    let mut left = Vec::new();
    for extra in cases {
        let mut args = vec![
            "run",
            "--quiet",
            "--resume-from",
            &from,
            "--from-state",
            "3",
        ];
        args.extend_from_slice(extra);
        let r = jamrec(dir.path(), &args);
        assert_input_error(&r, &["state 3", "not a complete accepted state"]);
        let after = tree(dir.path());
        let extra_files: Vec<_> = after
            .iter()
            .filter(|p| !before.contains(p))
            .cloned()
            .collect();
        if !extra_files.is_empty() {
            left.push(format!("{args:?} left {extra_files:?}"));
            for p in extra_files.iter().rev() {
                let p = dir.path().join(p);
                if p.is_dir() {
                    fs::remove_dir_all(&p).expect("clean up");
                } else if p.exists() {
                    fs::remove_file(&p).expect("clean up");
                }
            }
        }
        assert_finished_mcap(&dir.path().join(&from));
    }
    assert!(
        left.is_empty(),
        "an impossible fork leaves nothing:\n{}",
        left.join("\n")
    );
}

/// Byte offsets just past each Chunk record (opcode 0x06) of an MCAP file:
/// the places where a crashed run's file can end. The writer closes a chunk
/// after each accepted state has been processed and after the run end, so
/// with [`FAST`] the last four chunks hold (up to) state 0, state 1, state 2
/// and the run end.
fn chunk_ends(bytes: &[u8]) -> Vec<usize> {
    assert!(bytes.starts_with(MCAP_MAGIC));
    let mut at = MCAP_MAGIC.len();
    let mut ends = Vec::new();
    while at + 9 <= bytes.len() {
        let opcode = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
        let end = at + 9 + usize::try_from(len).expect("a length");
        if opcode == 0x06 {
            ends.push(end);
        }
        if opcode == 0x02 {
            break; // the footer
        }
        at = end;
    }
    ends
}

/// A crashed run's `.mcap.partial` (here: a finished recording cut after a
/// chunk, or inside one) is resumed into its own name, or forked elsewhere;
/// either way the finished recording holds the messages of the
/// uninterrupted run.
#[test]
fn resuming_a_crash_record_completes_the_run() {
    let dir = temp();
    let (original, table) = finished_run(dir.path());
    let mcap = fs::read(recording(dir.path(), "runs", RUN_ID)).expect("read");
    let ends = chunk_ends(&mcap);
    let n = ends.len();
    assert!(n >= 4, "chunks end at {ends:?}");
    // After the chunk of state 1, and halfway into the chunk of state 2.
    let cuts = [ends[n - 3], (ends[n - 3] + ends[n - 2]) / 2];
    for (i, cut) in cuts.into_iter().enumerate() {
        let case = temp();
        fs::create_dir(case.path().join("runs")).expect("mkdir");
        let partial = format!("runs/{RUN_ID}.mcap.partial");
        fs::write(case.path().join(&partial), &mcap[..cut]).expect("write");

        let report = inspect(case.path(), &partial);
        assert_eq!(report["complete"], false, "{report}");
        assert_eq!(report["indexed"], false, "{report}");
        assert_eq!(report["has_run_end"], false, "{report}");
        assert!(report["damage"].is_string(), "{report}");
        assert_eq!(report["last_state"]["state_index"], 1, "cut {i}: {report}");

        // Forked into another directory: the crash record stays.
        let r = jamrec(
            case.path(),
            &[
                "run",
                "--resume-from",
                &partial,
                "--out",
                "fork",
                "--no-timings",
                "--jsonl",
                "fork.jsonl",
            ],
        );
        assert_success(&r);
        assert!(
            r.stderr.starts_with("note: ") && r.stderr.lines().count() == 1,
            "one note on the damage\n{}",
            r.describe()
        );
        assert_eq!(table_of(&r.stdout), table_of(&table), "cut {i}");
        assert_finished_mcap(&recording(case.path(), "fork", RUN_ID));
        let fork = read_records(&case.path().join("fork.jsonl"));
        assert!(
            fork == original,
            "cut {i}: the fork differs from the uninterrupted run"
        );
        assert!(case.path().join(&partial).exists(), "the input is kept");

        // Resumed into its own name: the crash record becomes the recording.
        let r = jamrec(
            case.path(),
            &[
                "run",
                "--quiet",
                "--resume-from",
                &partial,
                "--no-timings",
                "--jsonl",
                "cont.jsonl",
            ],
        );
        assert_success(&r);
        assert_finished_mcap(&recording(case.path(), "runs", RUN_ID));
        assert_no_partial(case.path());
        let cont = read_records(&case.path().join("cont.jsonl"));
        assert!(
            cont == original,
            "cut {i}: the continuation differs from the uninterrupted run"
        );
        assert_recording_matches(case.path(), &format!("runs/{RUN_ID}.mcap"), &original);
    }
}

/// A crash record with no complete accepted state (cut after the chunk of
/// state 0: nothing shows that its processing ended) cannot be resumed: exit
/// 2, and the crash record is kept as it was, whether resumed into its own
/// name or forked elsewhere; a fork leaves nothing behind.
#[test]
fn a_crash_record_without_a_complete_state_cannot_be_resumed_and_is_kept() {
    let dir = temp();
    finished_run(dir.path());
    let mcap = fs::read(recording(dir.path(), "runs", RUN_ID)).expect("read");
    let ends = chunk_ends(&mcap);
    let cut = &mcap[..ends[ends.len() - 4]];

    let case = temp();
    fs::create_dir(case.path().join("runs")).expect("mkdir");
    let partial = format!("runs/{RUN_ID}.mcap.partial");
    fs::write(case.path().join(&partial), cut).expect("write");
    let report = inspect(case.path(), &partial);
    assert_eq!(report["last_state"]["state_index"], 0, "{report}");
    let before = tree(case.path());
    let mut problems = Vec::new();
    for extra in [&["--out", "fork"][..], &[][..]] {
        let mut args = vec!["run", "--quiet", "--no-timings", "--resume-from", &partial];
        args.extend_from_slice(extra);
        let r = jamrec(case.path(), &args);
        assert_eq!(r.code, Some(2), "{args:?}\n{}", r.describe());
        assert!(
            r.stderr
                .ends_with("error: cannot resume: the recording has no complete accepted state\n"),
            "{args:?}\n{}",
            r.describe()
        );
        if !fs::read(case.path().join(&partial)).is_ok_and(|b| b == cut) {
            problems.push(format!(
                "{args:?} destroyed the crash record it was asked to resume"
            ));
            fs::write(case.path().join(&partial), cut).expect("restore");
        }
        let after = tree(case.path());
        if after != before {
            problems.push(format!("{args:?} left {after:?}"));
            let _ = fs::remove_dir_all(case.path().join("fork"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// `--jsonl` onto the own recording's `.partial` is an overlap of outputs:
/// exit 2 with or without `--force`, leaving nothing (with `--force` the run
/// used to leave a JSON Lines file that looks like a crash record).
#[test]
fn jsonl_naming_the_own_partial_recording_exits_2() {
    let partial = format!("runs/{RUN_ID}.mcap.partial");
    let mut problems = Vec::new();
    for extra in [&[][..], &["--force"][..]] {
        let dir = temp();
        let mut args = vec!["--quiet", "--jsonl", &partial];
        args.extend_from_slice(extra);
        let r = run_fast(dir.path(), &args);
        if r.code != Some(2) || !r.stderr.contains(&partial) || r.stderr.lines().count() != 1 {
            problems.push(format!("{args:?}: {}", r.describe()));
        }
        if !tree(dir.path()).is_empty() {
            problems.push(format!("{args:?} left {:?}", tree(dir.path())));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn completions_cover_both_tools_and_refuse_an_unknown_shell() {
    let dir = temp();
    for (shell, marker) in [
        ("bash", "_jamrec()"),
        ("zsh", "#compdef jamrec"),
        ("fish", "complete -c jamrec"),
    ] {
        let r = jamrec(dir.path(), &["completions", shell]);
        assert_success(&r);
        assert!(r.stdout.contains(marker), "{shell}: {}", r.describe());
        // Every subcommand and a flag of one are completed.
        for word in [
            "run",
            "moduli",
            "view",
            "inspect",
            "export",
            "study",
            "per-decade",
        ] {
            assert!(r.stdout.contains(word), "{shell} lacks {word}");
        }
    }
    let bad = jamrec(dir.path(), &["completions", "tcsh"]);
    assert_eq!(bad.code, Some(2), "{}", bad.describe());
    assert!(
        bad.stderr.contains("tcsh") && bad.stderr.trim().lines().count() == 1,
        "{}",
        bad.describe()
    );
    let replay = Command::new(crate::common::JAMREPLAY)
        .args(["completions", "zsh"])
        .current_dir(dir.path())
        .output()
        .expect("spawn jamreplay");
    let text = String::from_utf8(replay.stdout).expect("UTF-8");
    assert!(replay.status.success() && text.contains("#compdef jamreplay"));
    for word in [
        "families",
        "changes",
        "archive",
        "report",
        "--exclude-point",
    ] {
        assert!(text.contains(word), "jamreplay zsh completion lacks {word}");
    }
}

#[test]
fn run_json_prints_the_summary_as_json_and_matches_the_recording() {
    let dir = temp();
    let r = run_fast(dir.path(), &["--json", "--jsonl", "copy.jsonl"]);
    assert_success(&r);
    let v: Value = serde_json::from_str(&r.stdout).expect("stdout is one JSON object");
    let records = read_records(&dir.path().join("copy.jsonl"));
    let states = messages(&records, "/packing/state");
    assert_eq!(v["run_id"], RUN_ID);
    assert_eq!(v["states"].as_array().map(Vec::len), Some(states.len()));
    for (row, s) in v["states"].as_array().expect("states").iter().zip(&states) {
        assert_eq!(num(row, "pressure"), num(s, "pressure"));
        assert_eq!(num(row, "phi"), num(s, "phi"));
    }
    let changes = messages(&records, "/contacts/change").len() as u64;
    assert_eq!(v["n_changes"].as_u64(), Some(changes));
    let kinds = &v["change_kinds"];
    let total: u64 = ["point", "jump", "degenerate", "unresolved"]
        .iter()
        .map(|k| kinds[k].as_u64().expect("a count"))
        .sum();
    assert_eq!(total, changes, "{v}");
    assert!(
        v["status"]
            .as_str()
            .is_some_and(|s| s.starts_with("completed")),
        "{v}"
    );
    // No table and no progress bar.
    assert!(
        !r.stdout.contains("P_target") && r.stderr.is_empty(),
        "{}",
        r.describe()
    );
}
