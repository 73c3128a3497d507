//! Issue 20, "what must be shown": on default runs the replay's families
//! (`jamreplay families --json`) equal the families along the path counted
//! independently from the recorded states and change ends.
//!
//! The independent count reads the recordings' raw messages with the
//! recording layer only: every recorded state of the path (each ladder
//! state that has its moduli, and both end states of every change), sorted
//! by packing fraction (phi grows along the compression; a stable sort keeps
//! the recorded order where two states share a phi, as a lower and an upper
//! end a few ulps apart can), skipping the unjammed ones (P = 0 or no
//! backbone), and a new family wherever the backbone network
//! (`contact_i`, `contact_j`) differs from the previous state's or an
//! unjammed stretch lies between. It uses neither the ladder indices of the
//! changes nor the library's segmentation. A family's opening (closing)
//! change is the one whose upper (lower) end it holds.

use std::path::Path;
use std::process::{Command, Output};

use jamrec::msg;
use jamrec::record::{Message, read_recording};
use serde_json::Value;

use crate::common::{JAMREC, JAMREPLAY};

fn run(bin: &str, dir: &Path, args: &[&str]) -> Output {
    let o = Command::new(bin)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("spawn");
    assert!(
        o.status.success(),
        "{bin} {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// A member of a family as the raw messages name it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Raw {
    /// A ladder state, by `state_index`.
    Ladder(u64),
    /// The lower end of the change `change_index`.
    Lower(u64),
    /// Its upper end.
    Upper(u64),
}

/// A family counted from the raw messages.
#[derive(Debug)]
struct RawFamily {
    members: Vec<Raw>,
    pressure_min: f64,
    pressure_max: f64,
    n_contacts: u32,
    excess_contacts: i32,
}

/// The families along the path of one recording, counted from its raw
/// states (module docs).
fn count_families(messages: &[Message]) -> (Vec<RawFamily>, usize) {
    let with_moduli: std::collections::BTreeSet<u64> = messages
        .iter()
        .filter_map(|m| match m {
            Message::Moduli(md) if md.phase == msg::Phase::Ladder as i32 => Some(md.state_index),
            _ => None,
        })
        .collect();
    let mut path: Vec<(Raw, &msg::PackingState)> = Vec::new();
    for m in messages {
        match m {
            Message::State(s)
                if s.phase == msg::Phase::Ladder as i32 && with_moduli.contains(&s.state_index) =>
            {
                path.push((Raw::Ladder(s.state_index), s));
            }
            Message::Change(c) => {
                let (lo, up) = (
                    c.lower.as_ref().expect("a lower end"),
                    c.upper.as_ref().expect("an upper end"),
                );
                path.push((Raw::Lower(c.change_index), lo));
                path.push((Raw::Upper(c.change_index), up));
            }
            _ => {}
        }
    }
    path.sort_by(|a, b| a.1.phi.total_cmp(&b.1.phi));
    let mut out: Vec<RawFamily> = Vec::new();
    let mut last: Option<&msg::PackingState> = None;
    let mut unjammed = 0;
    for (raw, s) in path {
        let jammed = s.pressure > 0.0 && !s.contact_i.is_empty();
        if !jammed {
            last = None;
            unjammed += 1;
            continue;
        }
        let same = last.is_some_and(|l| l.contact_i == s.contact_i && l.contact_j == s.contact_j);
        match out.last_mut() {
            Some(f) if same => {
                f.members.push(raw);
                f.pressure_min = f.pressure_min.min(s.pressure);
                f.pressure_max = f.pressure_max.max(s.pressure);
            }
            _ => out.push(RawFamily {
                members: vec![raw],
                pressure_min: s.pressure,
                pressure_max: s.pressure,
                n_contacts: s.n_contacts,
                excess_contacts: s.excess_contacts,
            }),
        }
        last = Some(s);
    }
    (out, unjammed)
}

/// The old segmentation's count: runs of equal networks over the ladder
/// states alone.
fn ladder_only_count(messages: &[Message]) -> usize {
    let mut n = 0;
    let mut last: Option<&msg::PackingState> = None;
    for m in messages {
        if let Message::State(s) = m
            && s.phase == msg::Phase::Ladder as i32
        {
            if !last.is_some_and(|l| l.contact_i == s.contact_i && l.contact_j == s.contact_j) {
                n += 1;
            }
            last = Some(s);
        }
    }
    n
}

#[test]
fn on_default_runs_the_replays_families_are_the_families_along_the_path() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let d = dir.path();
    // Default runs (Newton protocol, P 1e-7 .. 1e-2, 10 per decade); the
    // N = 32 seed 1 run collapses and re-jams.
    let runs = [
        ("32", "1"),
        ("32", "2"),
        ("32", "3"),
        ("32", "4"),
        ("64", "1"),
        ("64", "2"),
        ("64", "3"),
    ];
    for (n, seed) in runs {
        run(
            JAMREC,
            d,
            &[
                "run",
                "--n",
                n,
                "--seed",
                seed,
                "--quiet",
                "--no-timings",
                "--out",
                "runs",
            ],
        );
    }
    let o = run(JAMREPLAY, d, &["families", "runs", "--json"]);
    let v: Value = serde_json::from_slice(&o.stdout).expect("json");
    let replayed = v.as_array().expect("one entry per run");
    assert_eq!(replayed.len(), runs.len());
    let (mut total, mut interior, mut old_total, mut unjammed_runs) = (0, 0, 0, 0);
    for r in replayed {
        let path = d.join(r["path"].as_str().expect("path"));
        let messages = read_recording(&path).expect("read").messages;
        let (raw, unjammed) = count_families(&messages);
        let fams = r["families"].as_array().expect("families");
        let id = r["run_id"].as_str().expect("run id");
        assert_eq!(
            fams.len(),
            raw.len(),
            "{id}: the replay's families vs those along the path: {raw:?}"
        );
        assert_eq!(r["n_families"], raw.len());
        for (k, (f, w)) in fams.iter().zip(&raw).enumerate() {
            let ladder: Vec<u64> = w
                .members
                .iter()
                .filter_map(|m| match m {
                    Raw::Ladder(i) => Some(*i),
                    _ => None,
                })
                .collect();
            let ends = w.members.len() - ladder.len();
            // Which change's upper (lower) end it holds, wherever in the
            // family: a jump that lands in the acceptance window records its
            // upper end and the next ladder state as one state (the same
            // phi), so their order is a tie.
            let end_of = |lower: bool| {
                w.members
                    .iter()
                    .find_map(|m| match (m, lower) {
                        (Raw::Lower(c), true) | (Raw::Upper(c), false) => Some(Value::from(*c)),
                        _ => None,
                    })
                    .unwrap_or(Value::Null)
            };
            let (opened, closed) = (end_of(false), end_of(true));
            let at = format!("{id} family {}: {f} vs {w:?}", k + 1);
            assert_eq!(f["number"], k + 1, "{at}");
            assert_eq!(f["ladder_states"], Value::from(ladder.clone()), "{at}");
            assert_eq!(f["states"], ladder.len(), "{at}");
            assert_eq!(f["change_ends"], ends, "{at}");
            assert_eq!(f["members"], w.members.len(), "{at}");
            assert_eq!(
                (&f["opened_by"], &f["closed_by"]),
                (&opened, &closed),
                "{at}"
            );
            assert_eq!(f["pressure_min"], w.pressure_min, "{at}");
            assert_eq!(f["pressure_max"], w.pressure_max, "{at}");
            assert_eq!(f["n_contacts"], w.n_contacts, "{at}");
            assert_eq!(f["excess_contacts"], w.excess_contacts, "{at}");
            assert_eq!(f["isostatic"], w.excess_contacts == 0, "{at}");
            // A family between two changes holds their two ends only.
            if ladder.is_empty() {
                assert!(
                    matches!(
                        w.members.as_slice(),
                        [Raw::Upper(a), Raw::Lower(b)] if b > a
                    ),
                    "{at}"
                );
            }
            assert!(ends <= 2, "{at}");
        }
        assert_eq!(fams[0]["isostatic"], true, "{id}: the onset family");
        total += raw.len();
        interior += raw
            .iter()
            .filter(|w| w.members.iter().all(|m| !matches!(m, Raw::Ladder(_))))
            .count();
        old_total += ladder_only_count(&messages);
        unjammed_runs += usize::from(unjammed > 0);
    }
    eprintln!(
        "families along the path of {} default runs: {total} ({interior} of two change ends only); \
         ladder-state segmentation: {old_total}; runs with an unjammed stretch: {unjammed_runs}",
        runs.len()
    );
    // The ensemble has what the old segmentation missed: families between
    // two changes, and a collapse with its re-jamming.
    assert!(
        interior > 0 && old_total < total,
        "{interior} {old_total} {total}"
    );
    assert!(unjammed_runs >= 1, "a run with an unjammed stretch");
}

/// Issue 20, "what must be shown": the fit of a family from its interior
/// samples (`--family-samples 8` on a ladder of 2 targets per decade) agrees
/// with the fit of the same family from a dense ladder (20 per decade, no
/// samples), within the two fits' own uncertainties: on 2D N = 32 alpha 5/2
/// seeds 1-3, every family the dense ladder fits over at least a decade of
/// P and the sparse run has too, matched by its contact number and lowest
/// phi (the onset and the changes up to the first jump are located by
/// continuation, whatever the ladder). Measured: |z| <= 1.8 for A and B over
/// seven such families of seeds 1-4 (one more, past a jump, landed
/// elsewhere).
#[test]
fn a_familys_fit_from_its_samples_agrees_with_a_dense_ladders() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let d = dir.path();
    for seed in ["1", "2", "3"] {
        let common = [
            "run", "--n", "32", "--alpha", "2.5", "--seed", seed, "--quiet",
        ];
        run(
            JAMREC,
            d,
            &[
                &common[..],
                &[
                    "--per-decade",
                    "2",
                    "--family-samples",
                    "8",
                    "--out",
                    "sparse",
                ],
            ]
            .concat(),
        );
        run(
            JAMREC,
            d,
            &[&common[..], &["--per-decade", "20", "--out", "dense"]].concat(),
        );
    }
    let fits = |sub: &str| -> Vec<Value> {
        let o = run(JAMREPLAY, d, &["fit", sub, "--json"]);
        serde_json::from_slice(&o.stdout).expect("json")
    };
    let (sparse, dense) = (fits("sparse"), fits("dense"));
    assert_eq!(sparse.len(), 3);
    let mut compared = 0;
    for (rs, rd) in sparse.iter().zip(&dense) {
        assert_eq!(rs["run_id"], rd["run_id"]);
        let key = |f: &Value| {
            (
                f["n_contacts"].as_u64(),
                f["phi_min"].as_f64().expect("phi"),
            )
        };
        for fd in rd["families"].as_array().expect("families") {
            if fd["g"].is_null() || fd["fitted_decades"].as_f64().unwrap_or(0.0) < 1.0 {
                continue;
            }
            let (n, phi) = key(fd);
            // A family past a jump can differ (the escape's landing
            // depends on where the trials fell): those are not compared.
            let Some(fs) = rs["families"]
                .as_array()
                .expect("families")
                .iter()
                .find(|f| key(f).0 == n && (key(f).1 - phi).abs() <= 1e-12 * phi)
            else {
                continue;
            };
            assert!(fs["samples"].as_u64().expect("samples") >= 8);
            assert!(fs["states"].as_u64() < fd["states"].as_u64());
            for (v, s) in [("a", "sigma_a"), ("b", "sigma_b")] {
                let (x, y) = (fs["g"][v].as_f64().expect(v), fd["g"][v].as_f64().expect(v));
                let sigma = fs["g"][s]
                    .as_f64()
                    .expect(s)
                    .hypot(fd["g"][s].as_f64().expect(s));
                assert!(
                    (x - y).abs() <= 3.0 * sigma,
                    "{} family {}: {v} {x} (samples) vs {y} (dense), sigma {sigma}",
                    rs["run_id"],
                    fd["family"]
                );
            }
            compared += 1;
        }
    }
    assert!(compared >= 4, "{compared} families compared");
}
