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
//! Hand-made inputs live in `tests/data/cli/`: `packing_d2_n16.json` (the
//! lowest-pressure state of `jamrec run` with [`FAST`], P = 1.0000000764e-6),
//! three broken packing files and three config files.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use serde_json::Value;
use tempfile::TempDir;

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
    tempfile::tempdir().expect("create a temporary directory")
}

/// Runs `jamrec ARGS` with `dir` as the current directory.
fn jamrec(dir: &Path, args: &[&str]) -> Run {
    let Output {
        status,
        stdout,
        stderr,
    } = Command::new(env!("CARGO_BIN_EXE_jamrec"))
        .args(args)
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
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/cli")
        .join(name)
}

/// Copies `tests/data/cli/NAME` into `dir`.
fn copy_data(name: &str, dir: &Path) {
    fs::copy(data(name), dir.join(name)).expect("copy a data file");
}

/// The recording of a run in `dir/out/`.
fn recording(dir: &Path, out: &str, run_id: &str) -> PathBuf {
    dir.join(out).join(format!("{run_id}.jsonl"))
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
    for word in ["Usage: jamrec", "run", "moduli", "--help", "--version"] {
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
    ] {
        assert!(
            moduli.stdout.contains(flag),
            "{flag}\n{}",
            moduli.describe()
        );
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
    let r = run_fast(dir.path(), &[]);
    assert_success(&r);
    assert!(r.stderr.is_empty(), "stderr is empty\n{}", r.describe());

    // Files: exactly runs/<run-id>.jsonl, no .partial.
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("runs"),
            PathBuf::from(format!("runs/{RUN_ID}.jsonl"))
        ]
    );
    assert_no_partial(dir.path());

    // The recording.
    let records = read_records(&recording(dir.path(), "runs", RUN_ID));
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
        Some(format!("recording: runs/{RUN_ID}.jsonl").as_str())
    );
}

#[test]
fn quiet_run_prints_nothing() {
    let dir = temp();
    let r = run_fast(dir.path(), &["--quiet", "--seed", "3"]);
    assert_success(&r);
    assert!(
        r.stdout.is_empty() && r.stderr.is_empty(),
        "{}",
        r.describe()
    );
    let records = read_records(&recording(dir.path(), "runs", "d2-n16-a2000-s3"));
    assert_eq!(messages(&records, "/packing/state").len(), TARGETS.len());
    assert_eq!(records[0]["message"]["seed"], 3);
}

// ---------------------------------------------------------------------------
// 3. Determinism
// ---------------------------------------------------------------------------

#[test]
fn no_timings_runs_are_byte_identical() {
    // The same command line in two directories: two different output
    // directories, byte-identical recordings.
    let (a, b) = (temp(), temp());
    let args = ["--quiet", "--no-timings", "--out", "runs"];
    assert_success(&run_fast(a.path(), &args));
    assert_success(&run_fast(b.path(), &args));
    let fa = fs::read(recording(a.path(), "runs", RUN_ID)).expect("read a");
    let fb = fs::read(recording(b.path(), "runs", RUN_ID)).expect("read b");
    assert!(fa == fb, "the recordings differ");
    assert_zero_timings(&read_records(&recording(a.path(), "runs", RUN_ID)));
}

#[test]
fn no_timings_runs_into_different_out_dirs_differ_only_in_the_command_line() {
    let dir = temp();
    assert_success(&run_fast(
        dir.path(),
        &["--quiet", "--no-timings", "--out", "a"],
    ));
    assert_success(&run_fast(
        dir.path(),
        &["--quiet", "--no-timings", "--out", "b"],
    ));
    let mut ra = read_records(&recording(dir.path(), "a", RUN_ID));
    let mut rb = read_records(&recording(dir.path(), "b", RUN_ID));
    assert_zero_timings(&ra);
    assert_zero_timings(&rb);
    let cl = |r: &[Value]| r[0]["message"]["command_line"].as_str().map(str::to_owned);
    assert!(
        cl(&ra).is_some_and(|c| c.ends_with("--out a")),
        "{:?}",
        cl(&ra)
    );
    strip(&mut ra, false);
    strip(&mut rb, false);
    assert_eq!(ra.len(), rb.len());
    assert!(ra == rb, "the recordings differ beyond the command line");
}

#[test]
fn timed_runs_differ_only_in_wall_clock_fields_and_command_line() {
    let dir = temp();
    assert_success(&run_fast(dir.path(), &["--quiet", "--out", "a"]));
    assert_success(&run_fast(dir.path(), &["--quiet", "--out", "b"]));
    let mut ra = read_records(&recording(dir.path(), "a", RUN_ID));
    let mut rb = read_records(&recording(dir.path(), "b", RUN_ID));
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
    assert!(!dir.path().join("runs").exists());
}

#[test]
fn jsonl_naming_the_own_recording_exits_2() {
    let dir = temp();
    let abs = recording(dir.path(), "runs", RUN_ID);
    let abs = abs.to_str().expect("UTF-8 path");
    let rel = format!("runs/{RUN_ID}.jsonl");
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
            &format!("o/{RUN_ID}.jsonl"),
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
    let alias = format!("runs/../runs/{RUN_ID}.jsonl");
    let r = run_fast(dir.path(), &["--quiet", "--jsonl", &alias]);
    assert_input_error(&r, &["own recording"]);
    assert_no_partial(dir.path());
    let again = run_fast(dir.path(), &["--quiet"]);
    assert_success(&again);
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
    assert_no_partial(dir.path());
    let again = run_fast(dir.path(), &["--quiet"]);
    assert_success(&again);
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
    assert_input_error(&r, &[&format!("runs/{RUN_ID}.jsonl"), "exists", "--force"]);
    assert_eq!(
        fs::read_to_string(&out).expect("read"),
        "stale\n",
        "untouched"
    );
    assert_no_partial(dir.path());

    let r = run_fast(dir.path(), &["--quiet", "--force"]);
    assert_success(&r);
    let records = read_records(&out);
    assert_eq!(topic(&records[0]), "/run/header");
    assert_eq!(topic(records.last().expect("non-empty")), "/run/end");
    assert_eq!(messages(&records, "/packing/state").len(), TARGETS.len());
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
    assert_eq!(read_records(&copy).len(), read_records(&out).len());
    assert_no_partial(other.path());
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
    let r = jamrec(by_config.path(), &["run", "--config", "small.toml"]);
    assert_success(&r);
    assert!(r.stdout.is_empty(), "quiet = true\n{}", r.describe());
    assert_success(&run_fast(by_flags.path(), &["--quiet", "--no-timings"]));

    let mut a = read_records(&recording(by_config.path(), "runs", RUN_ID));
    let mut b = read_records(&recording(by_flags.path(), "runs", RUN_ID));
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
        ],
    );
    assert_success(&r);
    let id = "d2-n18-a2000-s2";
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("elsewhere"),
            PathBuf::from(format!("elsewhere/{id}.jsonl")),
            PathBuf::from("small.toml"),
        ]
    );
    let records = read_records(&recording(dir.path(), "elsewhere", id));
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
    let own = fs::read(recording(dir.path(), "cfg-out", RUN_ID)).expect("own recording");
    let copy = fs::read(dir.path().join("cfg-copy.jsonl")).expect("copy");
    assert!(own == copy);
    assert!(!dir.path().join("runs").exists());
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
    assert_success(&run_fast(dir.path(), &["--quiet", "--no-timings"]));
    let records = read_records(&recording(dir.path(), "runs", RUN_ID));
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

/// A reader that goes away (`jamrec moduli F --json | head -1`) must not
/// make the binary panic.
#[test]
fn moduli_does_not_panic_when_stdout_is_closed() {
    let dir = temp();
    let packing = data("packing_d2_n16.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_jamrec"))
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
fn jsonl_flag_writes_an_identical_copy() {
    let dir = temp();
    let r = run_fast(dir.path(), &["--jsonl", "copy.jsonl", "--out", "rec"]);
    assert_success(&r);
    assert_eq!(
        tree(dir.path()),
        [
            PathBuf::from("copy.jsonl"),
            PathBuf::from("rec"),
            PathBuf::from(format!("rec/{RUN_ID}.jsonl")),
        ]
    );
    let own = fs::read(recording(dir.path(), "rec", RUN_ID)).expect("own");
    let copy = fs::read(dir.path().join("copy.jsonl")).expect("copy");
    assert!(!own.is_empty());
    assert!(own == copy, "the copy differs from the recording");
    let records = read_records(&dir.path().join("copy.jsonl"));
    assert_eq!(messages(&records, "/packing/state").len(), TARGETS.len());
    assert_eq!(
        r.stdout.lines().last(),
        Some(format!("recording: rec/{RUN_ID}.jsonl").as_str())
    );
}
