//! Recordings: MCAP round trip bit for bit, damaged files (truncated,
//! corrupted, foreign, empty, wrong schema, future major version), a real
//! run killed with SIGKILL and resumed, and forks from a recorded state.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use jamrec::msg;
use jamrec::protocol::{
    RunParams, params_from_header, resume_point, resume_trajectory, run_trajectory,
};
use jamrec::record::{
    FanOut, McapOptions, McapSink, MemorySink, Message, ReadFilter, RecordError, Sink,
    read_recording, read_recording_filtered,
};

use crate::common::{JAMREC, Tee};

fn small_params(seed: u64) -> RunParams {
    let mut p = RunParams::new(2, 16, 2.0, seed);
    p.protocol.pressure_min = 1e-6;
    p.protocol.pressure_max = 1e-3;
    p.protocol.per_decade = 2;
    p.no_timings = true;
    p
}

fn fixed() -> McapOptions {
    McapOptions {
        flush_secs: None,
        wall_clock: false,
        ..McapOptions::default()
    }
}

/// Runs `params` into an MCAP file and memory; returns both.
fn record(dir: &Path, params: &RunParams) -> (PathBuf, Vec<Message>) {
    let path = dir.join(format!("{}.mcap", params.run_id()));
    let mut fan = FanOut::new();
    fan.push(McapSink::create(&path, false, fixed()).expect("create"));
    let mut memory = MemorySink::new();
    {
        let mut both = Tee(&mut fan, &mut memory);
        run_trajectory::<2>(params, &mut both).expect("run");
    }
    fan.finish().expect("finish");
    (path, memory.into_messages())
}

fn encoded(ms: &[Message]) -> Vec<Vec<u8>> {
    ms.iter().map(Message::encode_protobuf).collect()
}

#[test]
fn every_message_reads_back_bit_for_bit_and_filters_work() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let (path, live) = record(dir.path(), &small_params(3));
    assert!(!dir.path().join("d2-n16-a2000-s3.mcap.partial").exists());
    let rec = read_recording(&path).expect("read");
    assert!(rec.is_complete(), "{:?}", rec.damage);
    assert_eq!(rec.messages, live);
    assert_eq!(encoded(&rec.messages), encoded(&live));
    for t in [
        "/run/header",
        "/compression/step",
        "/packing/state",
        "/moduli",
        "/packing/displacement",
        "/run/end",
    ] {
        assert!(
            rec.messages.iter().any(|m| m.topic() == t),
            "topic {t} present"
        );
    }
    assert_eq!(
        rec.metadata.get("run_id").map(String::as_str),
        Some("d2-n16-a2000-s3")
    );
    // Topic and state filters.
    let f = ReadFilter {
        topics: Some(vec!["/moduli".into()]),
        states: Some(1..=2),
    };
    let sub = read_recording_filtered(&path, &f).expect("read");
    let expect: Vec<&Message> = live
        .iter()
        .filter(|m| matches!(m, Message::Moduli(x) if (1..=2).contains(&x.state_index)))
        .collect();
    assert_eq!(sub.messages.iter().collect::<Vec<_>>(), expect);
    assert_eq!(expect.len(), 2, "one /moduli message per accepted state");
}

#[test]
fn damaged_files_give_clear_errors_or_flagged_partial_reads() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    // The reference protocol's recording: long enough that a cut at 30 %
    // loses messages, not only the summary.
    let mut params = small_params(4);
    params.protocol.mode = jamrec::protocol::ProtocolMode::Reference;
    let (path, live) = record(dir.path(), &params);
    let bytes = std::fs::read(&path).expect("bytes");
    // Empty.
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").expect("write");
    assert!(matches!(
        read_recording(&empty),
        Err(RecordError::Empty { .. })
    ));
    // Foreign.
    let foreign = dir.path().join("foreign.mcap");
    std::fs::write(&foreign, b"{\"not\": \"mcap\"}\n").expect("write");
    let e = read_recording(&foreign).expect_err("foreign");
    assert!(matches!(e, RecordError::Foreign { .. }), "{e}");
    assert!(e.to_string().contains("not an mcap recording"));
    // Truncated at several points: a flagged partial read of a prefix.
    for frac in [0.1, 0.3, 0.6, 0.95] {
        let cut = dir.path().join(format!("cut{frac}.mcap"));
        std::fs::write(&cut, &bytes[..(bytes.len() as f64 * frac) as usize]).expect("write");
        let rec = read_recording(&cut).expect("partial read");
        assert!(!rec.is_complete());
        assert!(rec.damage.is_some());
        // The end of the file is the summary and the indexes.
        if frac < 0.5 {
            assert!(rec.messages.len() < live.len(), "cut at {frac}");
        }
        assert_eq!(
            rec.messages[..],
            live[..rec.messages.len()],
            "a prefix of the messages"
        );
    }
    // Corrupted chunk: flip bytes in the middle; never a panic, and whatever
    // is returned is a prefix of the true stream.
    // Flip bytes inside the second chunk's compressed records.
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("indexed");
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    let chunk = &chunks[1.min(chunks.len() - 1)];
    let at = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    let mut bad = bytes.clone();
    for b in &mut bad[at..at + 8] {
        *b ^= 0x5a;
    }
    let corrupt = dir.path().join("corrupt.mcap");
    std::fs::write(&corrupt, &bad).expect("write");
    match read_recording(&corrupt) {
        Ok(rec) => {
            assert!(rec.damage.is_some(), "corruption is flagged");
            assert_eq!(rec.messages[..], live[..rec.messages.len()]);
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

#[test]
fn wrong_schema_and_future_major_versions_are_refused() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    // An MCAP file of someone else's.
    let other = dir.path().join("other.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&other).expect("create"));
        let mut w = mcap::Writer::new(f).expect("writer");
        let s = w.add_schema("foo.Bar", "protobuf", b"").expect("schema");
        let c = w
            .add_channel(s, "/foo", "protobuf", &Default::default())
            .expect("channel");
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: c,
                sequence: 0,
                log_time: 0,
                publish_time: 0,
            },
            b"x",
        )
        .expect("write");
        w.finish().expect("finish");
    }
    let e = read_recording(&other).expect_err("wrong schema");
    assert!(matches!(e, RecordError::WrongSchema { .. }), "{e}");
    // Our schema but format 2.0.
    let future = dir.path().join("future.mcap");
    let mut sink = McapSink::create(&future, false, fixed()).expect("create");
    let header = msg::RunHeader {
        format: Some(msg::FormatVersion { major: 2, minor: 0 }),
        ..Default::default()
    };
    sink.emit(&Message::Header(header)).expect("emit");
    sink.finish().expect("finish");
    let e = read_recording(&future).expect_err("major 2");
    assert!(
        matches!(e, RecordError::VersionMismatch { found_major: 2, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("format 2.0"));
    // A newer minor is accepted and flagged.
    let minor = dir.path().join("minor.mcap");
    let mut sink = McapSink::create(&minor, false, fixed()).expect("create");
    let header = msg::RunHeader {
        format: Some(msg::FormatVersion { major: 1, minor: 9 }),
        ..Default::default()
    };
    sink.emit(&Message::Header(header)).expect("emit");
    sink.finish().expect("finish");
    assert_eq!(
        read_recording(&minor).expect("minor 9").newer_minor,
        Some(9)
    );
}

/// Payload equality: everything but the command line (the resumed run's
/// header is the original's) and the wall-clock fields.
fn normalized(ms: &[Message]) -> Vec<Message> {
    ms.iter()
        .cloned()
        .map(|m| match m {
            Message::Header(mut h) => {
                h.command_line.clear();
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
        .collect()
}

/// Equal message streams; on failure names the first difference.
fn assert_same(got: &[Message], want: &[Message], what: &str) {
    if let Some(i) = (0..got.len().min(want.len())).find(|&i| got[i] != want[i]) {
        let show = |m: &Message| format!("{m:?}").chars().take(1500).collect::<String>();
        panic!(
            "{what}: message {i} differs\n got: {}\nwant: {}",
            show(&got[i]),
            show(&want[i])
        );
    }
    if got.len() != want.len() {
        let n = got.len().min(want.len());
        let tail = |ms: &[Message]| {
            ms[n..]
                .iter()
                .take(5)
                .map(|m| format!("{m:?}").chars().take(300).collect::<String>())
                .collect::<Vec<_>>()
        };
        panic!(
            "{what}: {} messages, want {}; extra got {:?}; extra want {:?}",
            got.len(),
            want.len(),
            tail(got),
            tail(want)
        );
    }
}

#[test]
fn resuming_from_every_state_reproduces_the_uninterrupted_run() {
    resume_from_every_state(&small_params(5));
}

#[test]
fn newton_protocol_resumes_from_every_state_to_the_same_messages() {
    // N = 32, alpha 2, seed 1: point changes and a rearrangement between
    // ladder states, each located in phi by Newton trials, so a resume
    // re-runs brackets and refinements.
    resume_from_every_state(&newton_n32());
}

#[test]
fn a_run_with_family_samples_resumes_from_every_state_to_the_same_messages() {
    // Families are sampled when they close, from their opening end: a
    // resumed run finds that end in the recording (issue 20 item 2).
    let mut params = newton_n32();
    params.protocol.family_samples = 2;
    params.protocol.family_min_decades = 0.05;
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let (_, live) = record(dir.path(), &params);
    let samples = live
        .iter()
        .filter(|m| matches!(m, Message::State(s) if s.phase == msg::Phase::Family as i32))
        .count();
    assert!(samples >= 4, "{samples} family samples");
    resume_from_every_state(&params);
}

/// 2D N = 32, alpha 2, seed 1, Newton protocol, P from 1e-6 to 1e-3 at 2
/// targets per decade, no timings.
fn newton_n32() -> RunParams {
    let mut params = RunParams::new(2, 32, 2.0, 1);
    params.protocol.pressure_min = 1e-6;
    params.protocol.pressure_max = 1e-3;
    params.protocol.per_decade = 2;
    params.protocol.mode = jamrec::protocol::ProtocolMode::Newton;
    params.no_timings = true;
    params
}

#[test]
fn newton_after_fire_iteration_caps_finishes_states_counts_the_caps_and_resumes() {
    // FIRE capped at 400 iterations: most minimizations from an affine
    // compression stop at the cap, and Newton is tried after it (issue 18).
    // The steps it finishes are NEWTON with the cap flagged, the run end
    // counts every cap, and a resumed run counts the same.
    let mut params = newton_n32();
    params.fire.max_iterations = 400;
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let (_, live) = record(dir.path(), &params);
    let (mut caps, mut rescued) = (0u64, 0u64);
    for m in &live {
        if let Message::Step(s) = m {
            let capped = s.fire_iteration_cap
                || s.minimizer_status == msg::MinimizerStatus::IterationCap as i32;
            caps += u64::from(capped);
            if s.fire_iteration_cap && s.minimizer_status == msg::MinimizerStatus::Newton as i32 {
                rescued += 1;
                assert_eq!(s.newton_outcome, msg::NewtonOutcome::Converged as i32);
            }
        }
    }
    let end = live
        .iter()
        .find_map(|m| match m {
            Message::End(e) => Some(e.clone()),
            _ => None,
        })
        .expect("run end");
    assert!(rescued > 0, "no capped FIRE state finished by Newton");
    assert_eq!(end.n_iteration_caps, caps);
    resume_from_every_state(&params);
}

fn resume_from_every_state(params: &RunParams) {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let (_, live) = record(dir.path(), params);
    let header = live.iter().find_map(|m| {
        if let Message::Header(h) = m {
            Some(h.clone())
        } else {
            None
        }
    });
    let restored = params_from_header(&header.expect("header")).expect("params");
    let n_states = live
        .iter()
        .filter(|m| matches!(m, Message::State(s) if s.phase == msg::Phase::Ladder as i32))
        .count();
    for k in 0..n_states - 1 {
        let point = resume_point::<2>(&live, &restored, Some(k)).expect("point");
        let mut memory = MemorySink::new();
        resume_trajectory::<2>(&restored, &mut memory, point).expect("resume");
        assert_same(
            &normalized(memory.messages()),
            &normalized(&live),
            &format!("resumed from state {k}"),
        );
    }
}

#[test]
fn a_killed_run_is_read_back_and_resumed_to_the_same_messages() {
    let bin = JAMREC;
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let args = [
        "run",
        "--n",
        "32",
        "--p-min",
        "1e-6",
        "--p-max",
        "1e-3",
        "--per-decade",
        "4",
        "--no-timings",
        "--quiet",
    ];
    // The uninterrupted reference.
    let st = Command::new(bin)
        .args(args)
        .args(["--out", "full"])
        .current_dir(dir.path())
        .status()
        .expect("run");
    assert!(st.success());
    let full = read_recording(&dir.path().join("full/d2-n32-a2000-s1.mcap")).expect("full");
    assert!(full.is_complete());
    // The same run, killed once its recording holds a few accepted states.
    let mut child = Command::new(bin)
        .args(args)
        .args(["--out", "killed"])
        .current_dir(dir.path())
        .spawn()
        .expect("spawn");
    let partial = dir.path().join("killed/d2-n32-a2000-s1.mcap.partial");
    let t0 = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let states = read_recording(&partial)
            .map(|r| {
                r.messages
                    .iter()
                    .filter(|m| matches!(m, Message::State(_)))
                    .count()
            })
            .unwrap_or(0);
        if states >= 3 || t0.elapsed() > Duration::from_secs(60) {
            break;
        }
    }
    child.kill().expect("SIGKILL");
    let _ = child.wait();
    let crashed = read_recording(&partial).expect("partial read");
    assert!(!crashed.is_complete() && crashed.damage.is_some());
    assert!(
        !crashed.has_end,
        "killed before the end (raise the ladder if the machine is this fast)"
    );
    let n = crashed.messages.len();
    assert_same(
        &normalized(&crashed.messages),
        &normalized(&full.messages)[..n],
        "the crash record",
    );
    // Resume the crashed recording into its own name.
    let out = Command::new(bin)
        .args([
            "run",
            "--resume-from",
            partial.to_str().expect("utf8"),
            "--out",
            "killed",
            "--quiet",
        ])
        .current_dir(dir.path())
        .output()
        .expect("resume");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let resumed = read_recording(&dir.path().join("killed/d2-n32-a2000-s1.mcap")).expect("resumed");
    assert!(resumed.is_complete());
    assert!(!partial.exists());
    assert_same(
        &normalized(&resumed.messages),
        &normalized(&full.messages),
        "resumed after SIGKILL",
    );
}

#[test]
fn a_state_with_an_unknown_minimizer_status_is_not_resumed() {
    // Before, an unspecified (0) or unknown (99) status read back as
    // `Converged`; now the resume point names the state and the code.
    let params = small_params(5);
    let mut live = MemorySink::new();
    run_trajectory::<2>(&params, &mut live).expect("run");
    let live = live.into_messages();
    assert!(resume_point::<2>(&live, &params, None).is_ok());
    for code in [0, 99] {
        let mut damaged = live.clone();
        let last = damaged
            .iter_mut()
            .rev()
            .find_map(|m| match m {
                Message::State(s) if s.phase == msg::Phase::Ladder as i32 => Some(s),
                _ => None,
            })
            .expect("a ladder state");
        last.minimizer_status = code;
        let k = last.state_index;
        let err = resume_point::<2>(&damaged, &params, None)
            .err()
            .unwrap_or_else(|| panic!("status {code} accepted"))
            .to_string();
        assert!(
            err.contains(&format!("state {k}: unknown minimizer status {code}")),
            "{err}"
        );
    }
}

#[test]
fn a_failed_run_counts_the_states_and_changes_it_recorded() {
    // A run resumed from its second ladder state with a cap of one
    // compression step per target (the Newton protocol takes about four):
    // it fails at a later target, and its `/run/end` counts the ladder
    // states and the changes its recording holds, the resumed prefix's
    // included (it reported 0 and 0).
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let params = small_params(5);
    let (_, live) = record(dir.path(), &params);
    let Some(Message::Header(h)) = live.first() else {
        panic!("no header first");
    };
    let mut capped = params_from_header(h).expect("params");
    let point = resume_point::<2>(&live, &capped, Some(1)).expect("point");
    capped.protocol.max_steps_per_target = 1;
    let mut sink = MemorySink::new();
    let err = resume_trajectory::<2>(&capped, &mut sink, point);
    assert!(err.is_err(), "the capped run failed");
    let msgs = sink.into_messages();
    let states = msgs
        .iter()
        .filter(|m| matches!(m, Message::State(s) if s.phase == msg::Phase::Ladder as i32))
        .count() as u64;
    let changes = msgs
        .iter()
        .filter(|m| matches!(m, Message::Change(_)))
        .count() as u64;
    let Some(Message::End(end)) = msgs.last() else {
        panic!("no /run/end");
    };
    assert_eq!(end.status, msg::RunStatus::Failed as i32);
    assert!(end.message.contains("target"), "{}", end.message);
    assert!(states >= 2, "{states} states before the failure");
    assert_eq!(end.n_states, states, "states recorded");
    assert_eq!(end.n_changes, changes, "changes recorded");
}

#[test]
fn a_run_with_another_neighbour_skin_records_it_and_resumes_with_it() {
    // The skin was written into the header and never read back (a recording
    // made with another one resumed silently with the default): it is a run
    // parameter now, recorded (format 1.2) and restored on resume.
    let mut params = small_params(5);
    params.neighbors.skin = 0.5;
    let mut live = MemorySink::new();
    run_trajectory::<2>(&params, &mut live).expect("run");
    let Some(Message::Header(h)) = live.messages().first().cloned() else {
        panic!("no header first");
    };
    assert_eq!(h.neighbor_skin, 0.5);
    assert_eq!(h.fire.as_ref().expect("fire").neighbor_skin_permille, 500);
    assert_eq!(params_from_header(&h).expect("params").neighbors.skin, 0.5);
    resume_from_every_state(&params);
}
