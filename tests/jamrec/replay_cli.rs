//! `jamreplay` at the process boundary: every command on real recordings
//! (complete, partial, mixed groups), JSON output, and bad input.

use std::path::Path;
use std::process::{Command, Output};

use crate::common::{JAMREC, JAMREPLAY};

fn run(bin: &str, dir: &Path, args: &[&str]) -> Output {
    Command::new(bin)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("spawn")
}

fn record(dir: &Path, n: &str, seed: &str, alpha: &str) {
    let (pmin, pmax) = if alpha == "2" {
        ("1e-6", "1e-2")
    } else {
        ("1e-9", "1e-4")
    };
    let o = run(
        JAMREC,
        dir,
        &[
            "run",
            "--n",
            n,
            "--seed",
            seed,
            "--alpha",
            alpha,
            "--p-min",
            pmin,
            "--p-max",
            pmax,
            "--per-decade",
            "3",
            "--quiet",
            "--out",
            "runs",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn input_error(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.starts_with("error: ") && err.lines().count() == 1,
        "{err}"
    );
    assert!(err.contains(needle), "{err} should name {needle}");
    assert!(!err.contains("panicked"));
}

#[test]
fn every_command_runs_on_an_ensemble_with_mixed_groups_and_a_partial_recording() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let d = dir.path();
    for (n, s, a) in [
        ("16", "1", "2"),
        ("16", "2", "2"),
        ("32", "1", "2"),
        ("16", "1", "2.5"),
    ] {
        record(d, n, s, a);
    }
    // A crashed copy of one recording: cut in the middle of its data.
    let full = std::fs::read(d.join("runs/d2-n32-a2000-s1.mcap")).expect("read");
    std::fs::create_dir_all(d.join("crashed")).expect("mkdir");
    std::fs::write(
        d.join("crashed/d2-n32-a2000-s9.mcap.partial"),
        &full[..full.len() / 3],
    )
    .expect("write");
    for cmd in ["families", "changes", "decompose", "fit", "ensemble"] {
        let o = run(JAMREPLAY, d, &[cmd, "runs", "crashed", "--json"]);
        assert!(
            o.status.success(),
            "{cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        assert!(!v.is_null(), "{cmd}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("partial recording"),
            "{cmd}: the partial file is flagged"
        );
        let t = run(JAMREPLAY, d, &[cmd, "runs"]);
        assert!(t.status.success() && !t.stdout.is_empty(), "{cmd} table");
    }
    // Families: one entry per recording; the first family of every run is isostatic.
    let o = run(JAMREPLAY, d, &["families", "runs", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v.as_array().map(Vec::len), Some(4));
    for run in v.as_array().into_iter().flatten() {
        assert_eq!(
            run["families"][0]["excess_contacts"], 0,
            "{}",
            run["run_id"]
        );
    }
    // Ensemble: three groups (N = 16 and 32 at alpha 2, N = 16 at 2.5), flagged as mixed.
    let o = run(JAMREPLAY, d, &["ensemble", "runs", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["groups"].as_array().map(Vec::len), Some(3));
    assert_eq!(v["mixed_groups"], true);
    let text = run(JAMREPLAY, d, &["ensemble", "runs"]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("several (d, N, alpha) groups"));
    // Decompose: G = G_f + G_r on every state.
    let o = run(JAMREPLAY, d, &["decompose", "runs", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    for run in v.as_array().into_iter().flatten() {
        for s in run["states"].as_array().into_iter().flatten() {
            let (g, gf, gr) = (
                s["g"].as_f64().expect("g"),
                s["g_f"].as_f64().expect("g_f"),
                s["g_r"].as_f64().expect("g_r"),
            );
            assert!((gf + gr - g).abs() <= 4.0 * f64::EPSILON * g.abs().max(gr.abs()));
        }
    }
    // Archive and report write their directories, and refuse a non-empty one.
    for cmd in ["archive", "report"] {
        let o = run(JAMREPLAY, d, &[cmd, "runs", "--out", cmd]);
        assert!(
            o.status.success(),
            "{cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        input_error(
            &run(JAMREPLAY, d, &[cmd, "runs", "--out", cmd]),
            "not empty",
        );
        assert!(
            run(JAMREPLAY, d, &[cmd, "runs", "--out", cmd, "--force"])
                .status
                .success()
        );
    }
    assert!(d.join("report/report.md").exists());
    assert!(
        d.join("archive/states/dim=2/n=16/alpha_milli=2500/part-0.parquet")
            .exists()
    );
    // The Arrow IPC format: the same partitions as `.arrow` files
    // (tests/jamrec/archive_ipc.rs compares the contents).
    let o = run(
        JAMREPLAY,
        d,
        &[
            "archive",
            "runs",
            "--out",
            "ipc",
            "--format",
            "arrow",
            "--compression",
            "zstd",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        d.join("ipc/states/dim=2/n=16/alpha_milli=2500/part-0.arrow")
            .exists()
    );
    input_error(
        &run(
            JAMREPLAY,
            d,
            &["archive", "runs", "--out", "x", "--format", "feather"],
        ),
        "feather",
    );
}

/// Damaged recordings among good ones: a corrupt copy is used up to its
/// damage, a foreign file is skipped; each has one `warning:` line on
/// stderr and an entry in the output, and the exit code is 3. `--strict`
/// refuses them with exit 2; a lone unusable file is exit 2 either way.
#[test]
fn damaged_recordings_are_used_or_skipped_listed_and_exit_3() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let d = dir.path();
    record(d, "16", "1", "2");
    let good = std::fs::read(d.join("runs/d2-n16-a2000-s1.mcap")).expect("read");
    // The same run, a byte flipped two thirds into the file (its data).
    let mut bad = good.clone();
    bad[good.len() * 2 / 3] ^= 0x08;
    std::fs::write(d.join("runs/flipped.mcap"), &bad).expect("write");
    std::fs::write(d.join("runs/junk.mcap"), b"\x89MCAP0\r\n not really").expect("write");
    let o = run(JAMREPLAY, d, &["families", "runs", "--json"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 2, "{err}");
    assert!(
        lines[0].starts_with("warning: runs/flipped.mcap: damaged, using what comes before the damage (corrupt at byte "),
        "{err}"
    );
    assert!(
        lines[1].starts_with("warning: skipped: runs/junk.mcap is damaged ("),
        "{err}"
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let runs = v.as_array().expect("an array");
    assert_eq!(runs.len(), 3, "{v}");
    assert_eq!(runs[0]["path"], "runs/d2-n16-a2000-s1.mcap");
    assert_eq!(runs[0]["damaged"], false);
    assert!(runs[0]["damage"].is_null());
    assert_eq!(runs[1]["path"], "runs/flipped.mcap");
    assert_eq!(runs[1]["damaged"], true);
    assert!(
        runs[1]["damage"]
            .as_str()
            .is_some_and(|s| s.starts_with("corrupt at byte ")),
        "{v}"
    );
    assert!(
        runs[1]["families"]
            .as_array()
            .is_some_and(|f| !f.is_empty()),
        "{v}"
    );
    assert_eq!(runs[2]["path"], "runs/junk.mcap");
    assert!(runs[2]["run_id"].is_null());
    assert!(
        runs[2]["skipped"]
            .as_str()
            .is_some_and(|s| s.contains("junk.mcap")),
        "{v}"
    );
    // The table says the same at its end; the ensemble JSON lists the skipped file.
    let t = run(JAMREPLAY, d, &["families", "runs"]);
    assert_eq!(t.status.code(), Some(3));
    let text = String::from_utf8_lossy(&t.stdout);
    assert!(text.contains("runs/flipped.mcap (damaged)\n"), "{text}");
    assert!(
        text.contains("\ndamaged runs/flipped.mcap: corrupt at byte "),
        "{text}"
    );
    assert!(text.contains("\nskipped runs/junk.mcap: "), "{text}");
    let e = run(JAMREPLAY, d, &["ensemble", "runs", "--json"]);
    assert_eq!(e.status.code(), Some(3));
    let v: serde_json::Value = serde_json::from_slice(&e.stdout).expect("json");
    assert_eq!(v["skipped"][0]["path"], "runs/junk.mcap", "{v}");
    // --strict: the first damaged file is the error.
    input_error(
        &run(JAMREPLAY, d, &["families", "runs", "--strict"]),
        "runs/flipped.mcap is damaged: corrupt at byte ",
    );
    // Only the unusable file: nothing to show.
    input_error(&run(JAMREPLAY, d, &["fit", "runs/junk.mcap"]), "junk.mcap");
    // Without them, success.
    std::fs::remove_file(d.join("runs/flipped.mcap")).expect("rm");
    std::fs::remove_file(d.join("runs/junk.mcap")).expect("rm");
    let o = run(JAMREPLAY, d, &["families", "runs", "--strict"]);
    assert!(
        o.status.success() && o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn bad_inputs_exit_2_with_one_line() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let d = dir.path();
    std::fs::create_dir_all(d.join("empty")).expect("mkdir");
    input_error(&run(JAMREPLAY, d, &["families", "empty"]), "no recordings");
    input_error(&run(JAMREPLAY, d, &["families", "missing"]), "missing");
    std::fs::write(d.join("foreign.mcap"), b"not an mcap file at all").expect("write");
    input_error(
        &run(JAMREPLAY, d, &["changes", "foreign.mcap"]),
        "not an mcap recording",
    );
    std::fs::write(d.join("empty.mcap"), b"").expect("write");
    input_error(&run(JAMREPLAY, d, &["fit", "empty.mcap"]), "empty");
    input_error(&run(JAMREPLAY, d, &["bogus"]), "bogus");
    input_error(&run(JAMREPLAY, d, &["ensemble"]), "RUNS");
    // `archive` and `report` write files: `--json` is refused, not ignored.
    for cmd in ["archive", "report"] {
        input_error(
            &run(JAMREPLAY, d, &[cmd, "empty", "--out", "o", "--json"]),
            "--json",
        );
        assert!(!d.join("o").exists(), "{cmd}: nothing written");
    }
    for cmd in [
        "families",
        "changes",
        "decompose",
        "fit",
        "ensemble",
        "archive",
        "report",
    ] {
        let o = run(JAMREPLAY, d, &[cmd, "--help"]);
        assert!(
            o.status.success() && String::from_utf8_lossy(&o.stdout).contains("Usage"),
            "{cmd} --help"
        );
    }
}
