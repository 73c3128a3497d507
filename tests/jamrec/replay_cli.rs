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

/// `jamreplay claims` on a small mixed ensemble (2D N = 16 and 32 at
/// alpha 2, N = 16 at alpha 5/2, the latter the twins of three alpha 2
/// runs): the JSON rows have their fields, every verdict follows the stated
/// rule from the row's own numbers, the chance line is 5 % of the judged
/// interval rows, and two universal rows count what the recordings say
/// when read without the analysis (the first ladder state's recorded
/// `N_c - N_c^0`; the ladder states' recorded B). The table and
/// `report.md` carry the claims too.
#[test]
fn claims_rows_follow_their_rule_and_count_what_the_recordings_hold() {
    use jamrec::msg;
    use jamrec::record::{Message, read_recording};

    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let d = dir.path();
    for s in ["1", "2", "3", "4"] {
        record(d, "16", s, "2");
    }
    for s in ["1", "2"] {
        record(d, "32", s, "2");
        record(d, "16", s, "2.5");
    }
    let o = run(JAMREPLAY, d, &["claims", "runs", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(t["trajectories"], 8);
    let rows = t["rows"].as_array().expect("rows");
    assert!(rows.len() > 40, "{}", rows.len());
    let bound = |v: &serde_json::Value, inf: f64| v.as_f64().unwrap_or(inf);
    let mut judged = 0;
    let mut ids = std::collections::BTreeSet::new();
    for r in rows {
        let id = r["id"].as_str().expect("id");
        assert!(ids.insert(id.to_string()), "{id} twice");
        for key in [
            "claim",
            "statement",
            "paper",
            "kind",
            "verdict",
            "reason",
            "groups",
        ] {
            assert!(!r[key].is_null(), "{id}: {key}");
        }
        for g in r["groups"].as_array().expect("groups") {
            for key in ["dim", "n", "alpha", "trajectories", "used"] {
                assert!(g[key].is_number(), "{id}: groups.{key}");
            }
        }
        let verdict = r["verdict"].as_str().expect("verdict");
        match r["kind"].as_str().expect("kind") {
            "interval" => {
                let rule = match r["interval"].as_object() {
                    None => "not enough data",
                    Some(iv) => {
                        let (lo, hi) = (
                            iv["lo"].as_f64().expect("lo"),
                            iv["hi"].as_f64().expect("hi"),
                        );
                        assert!(lo <= hi, "{id}");
                        let precision = r["precision"].as_f64().expect("precision");
                        let (plo, phi) = (
                            bound(&r["paper_lo"], f64::NEG_INFINITY),
                            bound(&r["paper_hi"], f64::INFINITY),
                        );
                        if 0.5 * (hi - lo) > precision {
                            "not enough data"
                        } else if lo <= phi && hi >= plo {
                            "consistent"
                        } else {
                            "inconsistent"
                        }
                    }
                };
                // Missing sizes or too few cases can only add "not enough
                // data"; a judged row follows the rule exactly.
                if verdict == "not enough data" {
                    assert!(
                        rule == verdict
                            || r["reason"].as_str().is_some_and(|s| s.contains("needs")
                                || s.contains("cases")
                                || s.contains("trajectories")
                                || s.contains("recordings")),
                        "{id}: {r}"
                    );
                } else {
                    assert_eq!(verdict, rule, "{id}: {r}");
                    judged += 1;
                }
            }
            "universal" => {
                let (cases, bad) = (
                    r["cases"].as_u64().expect("cases"),
                    r["counterexamples"].as_u64().expect("counterexamples"),
                );
                let rule = match (cases, bad) {
                    (0, _) => "not enough data",
                    (_, 0) => "consistent",
                    _ => "inconsistent",
                };
                assert_eq!(verdict, rule, "{id}");
            }
            "not_measurable" => {
                assert_eq!(verdict, "not measurable", "{id}");
                assert!(
                    r["reason"]
                        .as_str()
                        .expect("reason")
                        .contains("not measurable"),
                    "{id}"
                );
            }
            other => panic!("{id}: kind {other}"),
        }
    }
    assert_eq!(t["judged_intervals"], judged);
    let chance = t["expected_by_chance"].as_f64().expect("chance");
    assert!((chance - 0.05 * f64::from(judged)).abs() < 1e-12);
    // The rows the issue asks for are there, for both alphas.
    for id in [
        "onset-isostatic/d2/a2",
        "low-p-exponent/d2/a2.5",
        "a-vs-n/d2/a2",
        "b-vs-n/d2/a2.5",
        "p0-vs-n/d2/a2",
        "g0-vs-n/d2/a2.5",
        "master-curve/d2/a2",
        "first-change-point/d2/a2.5",
        "second-isostatic/d2/a2",
        "point-delta-g/d2/a2.5",
        "bulk-positive/d2/a2",
        "f-peak/d2/a2",
        "pnorm-low/d2/a2",
        "g-f-share/d2/a2",
        "twins-p0/d2/a2.5",
    ] {
        assert!(ids.contains(id), "{id} missing");
    }
    let row = |id: &str| rows.iter().find(|r| r["id"] == id).expect("row");
    // N = 16 and 32 at alpha 2: a size-scaling row rests on both.
    let sizes: Vec<u64> = row("a-vs-n/d2/a2")["groups"]
        .as_array()
        .expect("groups")
        .iter()
        .map(|g| g["n"].as_u64().expect("n"))
        .collect();
    assert_eq!(sizes, vec![16, 32]);

    // Independently, from the messages: the first ladder state's recorded
    // N_c - N_c^0, and every ladder state's recorded B (usable moduli).
    let mut onset = std::collections::BTreeMap::<i64, (u64, u64)>::new();
    let mut bulk = std::collections::BTreeMap::<i64, (u64, u64)>::new();
    for e in std::fs::read_dir(d.join("runs")).expect("runs") {
        let rec = read_recording(&e.expect("entry").path()).expect("read");
        let mut alpha_milli = 0;
        let mut first = None;
        let mut pressure = std::collections::HashMap::new();
        for m in &rec.messages {
            match m {
                Message::Header(h) => alpha_milli = (h.alpha * 1000.0).round() as i64,
                Message::State(s) if s.phase == msg::Phase::Ladder as i32 => {
                    if first.is_none() && s.pressure > 0.0 {
                        first = Some(s.excess_contacts);
                    }
                    pressure.insert(s.state_index, s.pressure);
                }
                Message::Moduli(m) if m.phase == msg::Phase::Ladder as i32 => {
                    let usable = m.solver != msg::Solver::DenseEigen as i32
                        && m.solver != msg::Solver::SparseLu as i32;
                    if usable
                        && m.bulk.is_finite()
                        && pressure.get(&m.state_index).is_some_and(|p| *p > 0.0)
                    {
                        let b = bulk.entry(alpha_milli).or_default();
                        b.0 += 1;
                        b.1 += u64::from(m.bulk <= 0.0);
                    }
                }
                _ => {}
            }
        }
        let o = onset.entry(alpha_milli).or_default();
        o.0 += 1;
        o.1 += u64::from(first.expect("a jammed ladder state") != 0);
    }
    for (alpha, name) in [(2000, "a2"), (2500, "a2.5")] {
        let r = row(&format!("onset-isostatic/d2/{name}"));
        assert_eq!(
            (r["cases"].as_u64(), r["counterexamples"].as_u64()),
            (Some(onset[&alpha].0), Some(onset[&alpha].1)),
            "{r}"
        );
        let r = row(&format!("bulk-positive/d2/{name}"));
        assert_eq!(
            (r["cases"].as_u64(), r["counterexamples"].as_u64()),
            (Some(bulk[&alpha].0), Some(bulk[&alpha].1)),
            "{r}"
        );
    }

    // The table: a line per row and the chance line; report.md's section.
    let text = run(JAMREPLAY, d, &["claims", "runs"]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("onset-isostatic/d2/a2")
            && text.contains("expected to miss the paper's value by chance"),
        "{text}"
    );
    let o = run(JAMREPLAY, d, &["report", "runs", "--out", "report"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(d.join("report/report.md")).expect("report.md");
    assert!(md.contains("## Claims") && md.contains("bulk-positive/d2/a2.5"));
    assert!(d.join("report/tables/claims.json").exists());
}
