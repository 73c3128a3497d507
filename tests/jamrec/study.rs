//! `jamrec study`: a small study run to completion, interrupted and resumed
//! without redoing finished work, sharded into disjoint files whose union
//! equals the single-machine run, verified, planned; bad study files.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use jamrec::record::{Message, read_recording};

use crate::common::JAMREC;

const STUDY: &str = r#"
name = "test"
out = "runs"
seed = 7
p_min = 1e-6
p_min_above_2 = 1e-9
p_max = 1e-3
per_decade = 2

[[group]]
dim = 2
sizes = [16]
alphas = [2.0, 2.5]
trajectories = 3
"#;

fn study(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(JAMREC)
        .arg("study")
        .arg("study.toml")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("spawn")
}

/// The recordings of a directory: file name -> messages without wall-clock fields.
fn payloads(dir: &Path) -> Vec<(String, Vec<Message>)> {
    let mut v: Vec<(String, Vec<Message>)> = std::fs::read_dir(dir)
        .expect("dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .map(|p| {
            let rec = read_recording(&p).expect("read");
            assert!(rec.is_complete(), "{}", p.display());
            let msgs = rec
                .messages
                .into_iter()
                .map(|m| match m {
                    Message::Header(mut h) => {
                        h.wall_start_unix_ms = 0;
                        Message::Header(h)
                    }
                    Message::End(mut e) => {
                        e.wall_secs = 0.0;
                        e.wall_secs_minimize = 0.0;
                        e.wall_secs_moduli = 0.0;
                        e.wall_secs_brackets = 0.0;
                        Message::End(e)
                    }
                    other => other,
                })
                .collect();
            (
                p.file_name().expect("name").to_string_lossy().to_string(),
                msgs,
            )
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn a_study_completes_resumes_after_interruption_and_shards_into_the_same_files() {
    // Single machine, uninterrupted.
    let a = jamrec::scratch::tempdir().expect("tempdir");
    std::fs::write(a.path().join("study.toml"), STUDY).expect("write");
    let o = study(a.path(), &["--quiet", "--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let full = payloads(&a.path().join("runs"));
    assert_eq!(full.len(), 6);
    assert!(a.path().join("runs/manifest.json").exists());
    let v = study(a.path(), &["--verify"]);
    assert!(String::from_utf8_lossy(&v.stdout).contains("6 of 6 trajectories complete, 0 damaged"));
    // alpha = 2.5 trajectories share the seeds (initial conditions) of alpha = 2.
    let seeds = |a: &str| -> Vec<String> {
        full.iter()
            .filter(|(n, _)| n.contains(a))
            .map(|(n, _)| n.rsplit_once("-s").expect("seed").1.to_string())
            .collect()
    };
    assert_eq!(seeds("a2000"), seeds("a2500"));

    // A study killed before a trajectory's header reached the disk leaves an
    // empty .partial: it holds nothing, and the trajectory is run again
    // (it used to fail the study: "... is empty: not a recording").
    let (name, _) = &full[0];
    let done = a.path().join("runs").join(name);
    std::fs::remove_file(&done).expect("remove");
    std::fs::write(a.path().join("runs").join(format!("{name}.partial")), b"").expect("empty");
    let o = study(a.path(), &["--quiet", "--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        payloads(&a.path().join("runs")),
        full,
        "rerun from an empty .partial"
    );

    // Interrupted: killed once the first trajectory is finished, then run again.
    let b = jamrec::scratch::tempdir().expect("tempdir");
    std::fs::write(b.path().join("study.toml"), STUDY).expect("write");
    let mut child = Command::new(JAMREC)
        .args(["study", "study.toml", "--quiet", "--jobs", "2"])
        .current_dir(b.path())
        .spawn()
        .expect("spawn");
    let t0 = Instant::now();
    let runs = b.path().join("runs");
    let finished = || -> Vec<std::path::PathBuf> {
        std::fs::read_dir(&runs)
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                    .collect()
            })
            .unwrap_or_default()
    };
    while finished().is_empty() && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().expect("kill");
    let _ = child.wait();
    let done_before: Vec<(std::path::PathBuf, std::time::SystemTime)> = finished()
        .into_iter()
        .map(|p| {
            let t = std::fs::metadata(&p)
                .and_then(|m| m.modified())
                .expect("mtime");
            (p, t)
        })
        .collect();
    assert!(
        !done_before.is_empty() && done_before.len() < 6,
        "interrupted mid-study: {} done",
        done_before.len()
    );
    let o = study(b.path(), &["--quiet", "--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (p, t) in &done_before {
        let now = std::fs::metadata(p)
            .and_then(|m| m.modified())
            .expect("mtime");
        assert_eq!(&now, t, "{} was not redone", p.display());
    }
    assert_eq!(
        payloads(&runs),
        full,
        "resumed study == uninterrupted study"
    );
    assert!(
        !std::fs::read_dir(&runs).expect("dir").any(|e| e
            .expect("e")
            .path()
            .to_string_lossy()
            .ends_with(".partial"))
    );

    // Sharded into three job-array tasks (one through SLURM_* variables).
    let c = jamrec::scratch::tempdir().expect("tempdir");
    std::fs::write(c.path().join("study.toml"), STUDY).expect("write");
    for k in 0..2 {
        let o = study(c.path(), &["--quiet", "--shard", &format!("{k}/3")]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert!(payloads(&c.path().join("runs")).len() < 6);
    let o = Command::new(JAMREC)
        .args(["study", "study.toml", "--quiet"])
        .env("SLURM_ARRAY_TASK_ID", "12")
        .env("SLURM_ARRAY_TASK_MIN", "10")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .current_dir(c.path())
        .output()
        .expect("spawn");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("(shard 2/3)"));
    assert_eq!(
        payloads(&c.path().join("runs")),
        full,
        "union of shards == single machine"
    );
}

#[test]
fn bad_study_files_exit_2_and_plan_prints_the_cost() {
    let d = jamrec::scratch::tempdir().expect("tempdir");
    let cases = [
        ("name = 'x'\nout = 'o'\n", "group"),
        (
            "name = 'x'\nout = 'o'\nbogus = 1\n[[group]]\ndim = 2\nsizes = [16]\nalphas = [2.0]\ntrajectories = 1\n",
            "bogus",
        ),
        (
            "name = 'x'\nout = 'o'\n[[group]]\ndim = 4\nsizes = [16]\nalphas = [2.0]\ntrajectories = 1\n",
            "dim",
        ),
        (
            "name = 'x'\nout = 'o'\n[[group]]\ndim = 2\nsizes = [15]\nalphas = [2.0]\ntrajectories = 1\n",
            "even",
        ),
        (
            "name = 'x'\nout = 'o'\n[[group]]\ndim = 2\nsizes = [16]\nalphas = [1.0]\ntrajectories = 1\n",
            "alpha",
        ),
        ("not toml [", "malformed"),
        (
            "name = 'x'\nout = 'o'\nprotocol = 'fast'\n[[group]]\ndim = 2\nsizes = [16]\nalphas = [2.0]\ntrajectories = 1\n",
            "protocol = \"newton\" or \"reference\"",
        ),
    ];
    for (text, needle) in cases {
        std::fs::write(d.path().join("study.toml"), text).expect("write");
        let o = study(d.path(), &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{text}: {err}");
        assert!(
            err.starts_with("error: ") && err.lines().count() == 1 && err.contains(needle),
            "{err}"
        );
        assert!(!d.path().join("o").exists(), "nothing written");
    }
    std::fs::write(d.path().join("study.toml"), STUDY).expect("write");
    let o = study(d.path(), &["--shard", "3/3"]);
    assert_eq!(o.status.code(), Some(2));
    let o = study(d.path(), &["--plan"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && out.contains("total: 6 trajectories"),
        "{out}"
    );
}

/// `secant = true` is a variant of the reference protocol: with
/// `protocol = "newton"` the study is refused (exit 2, one line naming both
/// keys, nothing written). Before, it silently ran a Newton + secant hybrid
/// that `jamrec run` refuses.
#[test]
fn a_study_with_secant_and_the_newton_protocol_exits_2_and_writes_nothing() {
    let d = jamrec::scratch::tempdir().expect("tempdir");
    let text = STUDY.replace(
        "per_decade = 2",
        "per_decade = 2\nsecant = true\nprotocol = \"newton\"",
    );
    std::fs::write(d.path().join("study.toml"), &text).expect("write");
    for args in [&[][..], &["--plan"][..]] {
        let o = study(d.path(), args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.starts_with("error: invalid study study.toml: invalid parameter: secant is a variant of the reference protocol")
                && err.contains("protocol newton"),
            "{err}"
        );
        assert!(o.stdout.is_empty());
        assert!(!d.path().join("runs").exists(), "nothing written");
    }
    // With the reference protocol, or alone (which selects it), it plans.
    for keys in ["secant = true\nprotocol = \"reference\"", "secant = true"] {
        let text = STUDY.replace("per_decade = 2", &format!("per_decade = 2\n{keys}"));
        std::fs::write(d.path().join("study.toml"), &text).expect("write");
        let o = study(d.path(), &["--plan"]);
        assert!(
            o.status.success(),
            "{keys}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn a_manifest_that_cannot_be_written_fails_the_study_and_keeps_the_recordings() {
    // `manifest.json` occupied by a non-empty directory: the rename onto it
    // fails. Before, the error was dropped and the study exited 0.
    let d = jamrec::scratch::tempdir().expect("tempdir");
    let one = STUDY.replace(
        "alphas = [2.0, 2.5]\ntrajectories = 3",
        "alphas = [2.0]\ntrajectories = 1",
    );
    std::fs::write(d.path().join("study.toml"), one).expect("write");
    let blocker = d.path().join("runs").join("manifest.json");
    std::fs::create_dir_all(blocker.join("x")).expect("blocker");
    let o = study(d.path(), &["--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("cannot write") && err.contains("manifest.json"),
        "{err}"
    );
    assert_eq!(
        payloads(&d.path().join("runs")).len(),
        1,
        "the recording is kept"
    );
}

#[test]
fn plan_and_verify_print_json_that_says_what_their_tables_say() {
    let d = jamrec::scratch::tempdir().expect("tempdir");
    std::fs::write(d.path().join("study.toml"), STUDY).expect("write");
    // Nothing run yet: the plan's groups and totals.
    let o = study(d.path(), &["--plan", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    let groups = plan["groups"].as_array().expect("groups");
    assert_eq!(groups.len(), 2);
    assert_eq!(plan["trajectories"], 6);
    let left: f64 = groups
        .iter()
        .map(|g| g["core_hours_left"].as_f64().expect("hours"))
        .sum();
    assert!((left - plan["core_hours_left"].as_f64().expect("total")).abs() < 1e-12);
    for g in groups {
        assert_eq!(
            (g["trajectories"].as_u64(), g["done"].as_u64()),
            (Some(3), Some(0))
        );
        assert_eq!(g["source"], "model");
    }
    let table = String::from_utf8_lossy(&study(d.path(), &["--plan"]).stdout).to_string();
    assert!(
        table.contains(&format!(
            "total: 6 trajectories, {:.2} core-hours left",
            left
        )),
        "{table}"
    );
    // Verify: every trajectory missing, then one damaged recording.
    let o = study(d.path(), &["--verify", "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(
        (v["trajectories"].as_u64(), v["complete"].as_u64()),
        (Some(6), Some(0))
    );
    assert_eq!(v["missing"].as_array().expect("missing").len(), 6);
    let first = v["missing"][0].as_str().expect("run id").to_string();
    std::fs::create_dir_all(d.path().join("runs")).expect("dir");
    std::fs::write(d.path().join("runs").join(format!("{first}.mcap")), b"junk").expect("write");
    let o = study(d.path(), &["--verify", "--json"]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(v["damaged"][0]["run_id"], first.as_str());
    assert_eq!(v["missing"].as_array().expect("missing").len(), 5);
    // --json alone: exit 2, one line.
    let o = study(d.path(), &["--json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--plan or --verify"));
}
