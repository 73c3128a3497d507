//! The golden recordings: `tests/data/golden-1.<minor>/` holds a recording of
//! format 1.<minor>, frozen from main before the format changed again (a 2D
//! N = 16 run with its contact changes, `--no-timings`), and the JSON Lines
//! copy the same run wrote beside it. Every later reader must read each MCAP
//! file to exactly the messages of its JSON copy, forever: fields added by
//! later minors read as their defaults, nothing is lost or reinterpreted.
//!
//! Both were made with (main at the commit that froze each):
//! `jamrec run --n 16 --seed 3 --p-min 1e-6 --p-max 1e-3 --per-decade 2 --no-timings
//!  --out tests/data/golden-1.<minor> --jsonl tests/data/golden-1.<minor>/d2-n16-a2000-s3.jsonl`
//! Format 1.0: main at commit a4d7230 (the reference protocol, the only one
//! then). Format 1.1: main at commit 3e82dfe (the Newton protocol, the
//! default since 1.1), frozen before 1.2 recorded the neighbour and moduli
//! settings.

use std::path::PathBuf;

use jamrec::msg;
use jamrec::protocol::{ProtocolMode, RunParams, params_from_header};
use jamrec::record::{Message, read_jsonl, read_recording};

use crate::common;

fn dir(minor: u32) -> PathBuf {
    common::data(&format!("golden-1.{minor}"))
}

/// Reads golden recording 1.`minor`, checks it against its JSON copy and
/// returns its header.
fn golden(minor: u32) -> msg::RunHeader {
    let d = dir(minor);
    let rec = read_recording(&d.join("d2-n16-a2000-s3.mcap")).expect("golden recording reads");
    assert!(rec.is_complete(), "damage: {:?}", rec.damage);
    assert_eq!(rec.newer_minor, None);
    let json = read_jsonl(d.join("d2-n16-a2000-s3.jsonl")).expect("golden JSON copy reads");
    assert_eq!(rec.messages.len(), json.len());
    for (k, (a, b)) in rec.messages.iter().zip(&json).enumerate() {
        assert_eq!(a, b, "message {k} differs");
    }
    let count = |f: fn(&Message) -> bool| rec.messages.iter().filter(|m| f(m)).count();
    assert!(count(|m| matches!(m, Message::State(_))) >= 5);
    assert!(count(|m| matches!(m, Message::Change(_))) >= 1);
    assert_eq!(count(|m| matches!(m, Message::End(_))), 1);
    let header = rec.header().expect("header").clone();
    let format = header.format.as_ref().expect("format version");
    assert_eq!((format.major, format.minor), (1, minor));
    header
}

#[test]
fn golden_recording_1_0_reads_to_the_frozen_messages() {
    let header = golden(0);
    // Format 1.0 has no protocol field: it reads as unspecified (= reference).
    assert_eq!(header.protocol, msg::Protocol::Unspecified as i32);
    let p = params_from_header(&header).expect("parameters");
    assert_eq!(p.protocol.mode, ProtocolMode::Reference);
}

#[test]
fn golden_recording_1_1_reads_to_the_frozen_messages_and_its_settings_as_then() {
    let header = golden(1);
    assert_eq!(header.protocol, msg::Protocol::Newton as i32);
    // 1.1 lacks the 1.2 settings: they read as the defaults 1.1 ran with.
    assert_eq!(header.neighbor_skin, 0.0);
    assert!(header.moduli.is_none());
    let p = params_from_header(&header).expect("parameters");
    let d = RunParams::new(2, 16, 2.0, 3);
    assert_eq!(p.protocol.mode, ProtocolMode::Newton);
    assert_eq!(
        (p.neighbors, p.moduli, p.newton),
        (d.neighbors, d.moduli, d.newton)
    );
}
