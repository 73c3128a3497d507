//! Tests of the JSON Lines sink and reader.

use super::super::samples;
use super::*;
use crate::msg::PackingState;
use std::cell::RefCell;
use std::rc::Rc;

/// A `'static` writer whose bytes the test can still read.
#[derive(Clone, Default)]
struct SharedBuf(Rc<RefCell<Vec<u8>>>);

impl Write for SharedBuf {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn write_all(path: &Path, force: bool, messages: &[Message]) -> JsonlSink {
    let mut sink = JsonlSink::create(path, force).expect("creates");
    messages.iter().for_each(|m| sink.emit(m).expect("emits"));
    sink
}

#[test]
fn awkward_doubles_read_back_bit_identical() {
    let dir = crate::scratch::tempdir().expect("tempdir");
    let path = dir.path().join("doubles.jsonl");
    let [a, b, c, d, e, ..] = samples::AWKWARD;
    let state = PackingState {
        pressure: a,
        phi: b,
        energy: c,
        strain: d,
        box_len: e,
        positions: samples::AWKWARD.to_vec(),
        ..Default::default()
    };
    let mut sink = write_all(&path, false, &[state.clone().into()]);
    sink.finish().expect("finishes");
    let text = std::fs::read_to_string(&path).expect("reads");
    assert!(
        text.contains("\"strain\":-0.0,") && text.contains("5e-324"),
        "{text}"
    );
    let back = read_jsonl(&path).expect("parses");
    let [Message::State(got)] = back.as_slice() else {
        panic!("one state: {back:?}")
    };
    let scalars =
        |s: &PackingState| [s.pressure, s.phi, s.energy, s.strain, s.box_len].map(f64::to_bits);
    assert_eq!(scalars(got), scalars(&state));
    assert_eq!(scalars(got), [a, b, c, d, e].map(f64::to_bits));
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&got.positions), bits(&samples::AWKWARD));
}

#[test]
fn every_type_round_trips_one_line_each() {
    let dir = crate::scratch::tempdir().expect("tempdir");
    let path = dir.path().join("run.jsonl");
    let all = samples::all();
    let mut sink = write_all(&path, false, &all);
    sink.finish().expect("finishes");
    let text = std::fs::read_to_string(&path).expect("reads");
    let lines: Vec<_> = text.lines().collect();
    assert_eq!(lines.len(), all.len());
    assert!(lines[2].starts_with("{\"topic\":\"/packing/state\",\"message\":{\"state_index\":3,"));
    assert!(samples::bit_identical(
        &read_jsonl(&path).expect("parses"),
        &all
    ));
}

#[test]
fn create_refuses_existing_files_without_force_and_replaces_them_with_force() {
    let dir = crate::scratch::tempdir().expect("tempdir");
    let path = dir.path().join("out.jsonl");
    std::fs::write(&path, "old\n").expect("writes");
    let e = JsonlSink::create(&path, false).err();
    assert!(
        matches!(&e, Some(RecordError::Exists { path: p }) if *p == path),
        "{e:?}"
    );
    assert!(
        e.map(|e| e.to_string())
            .is_some_and(|s| s.contains("out.jsonl already exists"))
    );
    assert_eq!(
        std::fs::read_to_string(&path).ok().as_deref(),
        Some("old\n")
    );
    let all = samples::all();
    let mut sink = write_all(&path, true, &all[..2]);
    sink.flush().expect("flushes");
    assert_eq!(
        std::fs::read_to_string(&path).ok().as_deref(),
        Some("old\n"),
        "kept until finish"
    );
    sink.finish().expect("finishes");
    assert_eq!(read_jsonl(&path).expect("parses"), all[..2].to_vec());
}

#[test]
fn unfinished_sink_leaves_a_readable_partial_and_finish_renames_it() {
    let dir = crate::scratch::tempdir().expect("tempdir");
    let path = dir.path().join("out.jsonl");
    let partial = dir.path().join("out.jsonl.partial");
    assert_eq!(JsonlSink::partial_path(&path).ok(), Some(partial.clone()));
    let all = samples::all();
    let mut sink = write_all(&path, false, &all[..3]);
    assert_eq!(sink.path(), partial);
    sink.flush().expect("flushes");
    assert_eq!(
        read_jsonl(&partial).expect("flushed is on disk"),
        all[..3].to_vec()
    );
    drop(sink);
    assert!(partial.exists() && !path.exists());
    let e = JsonlSink::create(&path, false).err();
    assert!(
        matches!(&e, Some(RecordError::Exists { path: p }) if *p == partial),
        "{e:?}"
    );
    let mut sink = write_all(&path, true, &all);
    sink.finish().expect("finishes");
    assert!(path.exists() && !partial.exists());
    assert_eq!(sink.path(), path);
    assert!(sink.finish().is_ok(), "finish twice is a no-op");
    assert!(matches!(
        sink.emit(&all[0]),
        Err(RecordError::Finished { .. })
    ));
    assert_eq!(read_jsonl(&path).expect("parses"), all);
}

#[test]
fn read_reports_the_file_and_line_of_a_malformed_record() {
    let dir = crate::scratch::tempdir().expect("tempdir");
    let path = dir.path().join("bad.jsonl");
    let good = serde_json::to_string(&samples::all()[1]).expect("serializes");
    for (bad, what) in [
        ("{\"topic\":\"/run/end\"", "EOF while parsing"),
        ("{\"topic\":\"/x\",\"message\":{}}", "unknown topic"),
        (
            "{\"topic\":\"/moduli\",\"message\":{\"g\":null}}",
            "topic /moduli",
        ),
    ] {
        std::fs::write(&path, format!("{good}\n{good}\n{bad}\n{good}\n")).expect("writes");
        let e = read_jsonl(&path).err();
        let Some(RecordError::Json {
            line, ref source, ..
        }) = e
        else {
            panic!("json error: {e:?}")
        };
        assert_eq!(line, 3);
        assert!(source.to_string().contains(what), "{source}");
        let shown = e.map(|e| e.to_string()).unwrap_or_default();
        assert_eq!(
            shown,
            format!("{}:3: malformed json record", path.display())
        );
    }
    let e = read_jsonl(dir.path().join("missing.jsonl"))
        .err()
        .map(|e| e.to_string());
    assert!(e.is_some_and(|s| s.starts_with("i/o error on ") && s.ends_with("missing.jsonl")));
    assert!(matches!(
        JsonlSink::partial_path(Path::new("/")),
        Err(RecordError::InvalidPath { .. })
    ));
}

#[test]
fn to_writer_writes_lines_on_flush() {
    let buf = SharedBuf::default();
    let mut sink = JsonlSink::to_writer(buf.clone());
    let all = samples::all();
    all.iter().for_each(|m| sink.emit(m).expect("emits"));
    sink.flush().expect("flushes");
    let text = String::from_utf8(buf.0.borrow().clone()).expect("utf-8");
    assert_eq!(text.lines().count(), all.len());
    let back: Vec<Message> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("parses"))
        .collect();
    assert!(samples::bit_identical(&back, &all));
    assert!(sink.finish().is_ok() && sink.path() == Path::new("<writer>"));
}
