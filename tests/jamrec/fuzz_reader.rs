//! Mutation fuzzing of the recording reader: damaged copies of one small
//! recording (a 2D, N = 16 run without brackets, recorded in-process) must
//! read as `Ok` or `Err`, never panic or abort, and what they give must be
//! what was written: for a mutation whose first changed byte is `p`, every
//! message of the chunks that end before `p` (exactly those for a
//! truncation at `p`), and nothing that is not a prefix of the original
//! messages. The mutants: bit flips, byte runs overwritten, truncations,
//! splices of two regions, duplicated regions and whole chunks, huge values
//! (`u64::MAX`, `2^63`, `2^40`, the file size + 1, ...) in record lengths,
//! chunk sizes and summary offsets, and chunks rebuilt (recompressed, CRC
//! fixed) around a corrupted inner record length or inner bytes. A hundred
//! of them also go through `jamrec inspect` and `jamreplay families`, which
//! must exit with a documented code (0, 2 or 3; never 101 or a signal) and
//! at most one line on stderr.
//!
//! The in-process mutants are read from memory (`read_recording_bytes`, what
//! `read_recording` does once it has a file's bytes); the CLI ones from
//! files. The prefix guarantee rests on CRCs: a mutant with an unchecked chunk
//! (CRC 0), an unchecked data section or summary, or a message outside a
//! chunk is only held to "no panic, a documented outcome".
//!
//! The default run (a few seconds in release) is 4000 mutants of seed 1. A
//! longer one, started by hand:
//!
//! ```sh
//! JAMREC_FUZZ_CASES=200000 cargo test --release --locked --test jamrec fuzz_reader:: -- --nocapture
//! ```
//!
//! `JAMREC_FUZZ_SEED` picks another seed and `JAMREC_FUZZ_FIRST` the first
//! case number, so a failure reported as `seed S case I` reruns alone with
//! `JAMREC_FUZZ_SEED=S JAMREC_FUZZ_FIRST=I JAMREC_FUZZ_CASES=1`. The outcome
//! counts are printed (`--nocapture` shows them).

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use jamrec::protocol::{RunParams, run_trajectory};
use jamrec::record::{
    McapOptions, McapSink, Message, ReadFilter, RecordError, Recording, Sink, read_recording,
    read_recording_bytes,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::common::{JAMREC, JAMREPLAY, MCAP_MAGIC as MAGIC};

const CHUNK: u8 = 0x06;
const MESSAGE: u8 = 0x05;
const CHUNK_INDEX: u8 = 0x08;
const DATA_END: u8 = 0x0F;
const FOOTER: u8 = 0x02;

/// Emits into an MCAP sink and keeps a copy of every message.
struct Recorder {
    mcap: McapSink,
    messages: Vec<Message>,
}

impl Sink for Recorder {
    fn emit(&mut self, m: &Message) -> Result<(), RecordError> {
        self.messages.push(m.clone());
        self.mcap.emit(m)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        self.mcap.flush()
    }
    fn finish(&mut self) -> Result<(), RecordError> {
        self.mcap.finish()
    }
}

/// A top-level record of the original: where it starts and ends.
#[derive(Clone, Copy, Debug)]
struct Rec {
    at: usize,
    opcode: u8,
    end: usize,
}

/// The recording every mutant derives from.
struct Original {
    bytes: Vec<u8>,
    messages: Vec<Message>,
    records: Vec<Rec>,
    /// Each chunk's end and the number of messages up to and including it.
    chunk_ends: Vec<(usize, usize)>,
}

impl Original {
    fn record(dir: &Path) -> Self {
        let mut p = RunParams::new(2, 16, 2.0, 5);
        p.protocol.pressure_min = 1e-6;
        p.protocol.pressure_max = 1e-3;
        p.protocol.per_decade = 2;
        p.protocol.bracket_changes = false;
        p.no_timings = true;
        let path = dir.join("original.mcap");
        let options = McapOptions {
            flush_secs: None,
            wall_clock: false,
            ..McapOptions::default()
        };
        let mut sink = Recorder {
            mcap: McapSink::create(&path, false, options).expect("create"),
            messages: Vec::new(),
        };
        run_trajectory::<2>(&p, &mut sink).expect("run");
        sink.finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read");
        let records = frame_all(&bytes);
        let mut chunk_ends = Vec::new();
        let mut count = 0;
        for r in records.iter().filter(|r| r.opcode == CHUNK) {
            count += messages_in_chunk(&bytes[r.at + 9..r.end]);
            chunk_ends.push((r.end, count));
        }
        assert_eq!(count, sink.messages.len(), "every message is in a chunk");
        assert!(chunk_ends.len() >= 4, "several chunks: {chunk_ends:?}");
        let rec = read_recording(&path).expect("the original reads");
        assert!(rec.is_complete(), "{:?}", rec.damage);
        assert_eq!(rec.messages, sink.messages);
        Self {
            bytes,
            messages: sink.messages,
            records,
            chunk_ends,
        }
    }

    /// Messages of the chunks that end at or before byte `p`.
    fn messages_before(&self, p: usize) -> usize {
        self.chunk_ends
            .iter()
            .take_while(|(end, _)| *end <= p)
            .last()
            .map_or(0, |(_, n)| *n)
    }

    fn of(&self, opcode: u8) -> Vec<Rec> {
        self.records
            .iter()
            .copied()
            .filter(|r| r.opcode == opcode)
            .collect()
    }
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

/// The top-level records of a (trusted) file, up to the footer.
fn frame_all(bytes: &[u8]) -> Vec<Rec> {
    let mut at = MAGIC.len();
    let mut out = Vec::new();
    while at + 9 <= bytes.len() {
        let len = u64_at(bytes, at + 1) as usize;
        let r = Rec {
            at,
            opcode: bytes[at],
            end: at + 9 + len,
        };
        out.push(r);
        if r.opcode == FOOTER {
            break;
        }
        at = r.end;
    }
    out
}

/// The inner records of a (trusted) chunk body.
fn chunk_records(body: &[u8]) -> (Vec<u8>, bool) {
    let usize_ = u64_at(body, 16) as usize;
    let clen = u32_at(body, 28) as usize;
    let compression = &body[32..32 + clen];
    let data = &body[32 + clen + 8..];
    match compression {
        b"zstd" => (zstd::bulk::decompress(data, usize_).expect("zstd"), true),
        _ => (data.to_vec(), false),
    }
}

fn messages_in_chunk(body: &[u8]) -> usize {
    let (inner, _) = chunk_records(body);
    let mut at = 0;
    let mut n = 0;
    while at < inner.len() {
        n += usize::from(inner[at] == MESSAGE);
        at += 9 + u64_at(&inner, at + 1) as usize;
    }
    n
}

/// Whether the mutant holds something no CRC covers: a chunk with CRC 0, a
/// data section or summary with CRC 0, a message outside a chunk.
fn unchecked(bytes: &[u8]) -> bool {
    let mut at = MAGIC.len();
    while let Some(len) = bytes.get(at + 1..at + 9) {
        let len = u64::from_le_bytes(len.try_into().expect("8 bytes"));
        let Some(end) = (at as u64 + 9)
            .checked_add(len)
            .filter(|&e| e <= bytes.len() as u64)
        else {
            return false;
        };
        let body = &bytes[at + 9..end as usize];
        let zero_at = |k: usize| body.get(k..k + 4) == Some(&[0, 0, 0, 0][..]);
        match bytes[at] {
            MESSAGE => return true,
            CHUNK if zero_at(24) => return true,
            DATA_END if zero_at(0) => return true,
            FOOTER if zero_at(16) => return true,
            _ => {}
        }
        at = end as usize;
    }
    false
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    BitFlips,
    ByteRun,
    Truncate,
    Splice,
    Duplicate,
    ChunkRepeat,
    RecordLength,
    ChunkSize,
    IndexOffset,
    InnerLength,
    InnerBytes,
}

const KINDS: [Kind; 11] = [
    Kind::BitFlips,
    Kind::ByteRun,
    Kind::Truncate,
    Kind::Splice,
    Kind::Duplicate,
    Kind::ChunkRepeat,
    Kind::RecordLength,
    Kind::ChunkSize,
    Kind::IndexOffset,
    Kind::InnerLength,
    Kind::InnerBytes,
];

fn huge(rng: &mut ChaCha8Rng, file_len: usize) -> u64 {
    let n = file_len as u64;
    let values = [
        u64::MAX,
        u64::MAX - 8,
        1 << 63,
        1 << 40,
        n + 1,
        n,
        n / 2,
        u64::from(u32::MAX),
        0,
    ];
    values[rng.random_range(0..values.len())]
}

fn pick(rng: &mut ChaCha8Rng, records: &[Rec]) -> Rec {
    records[rng.random_range(0..records.len())]
}

/// A chunk record rebuilt around new inner records (CRC and sizes fixed),
/// zstd-compressed or stored.
fn rebuilt_chunk(body: &[u8], inner: &[u8], zstd: bool) -> Vec<u8> {
    let data = if zstd {
        zstd::bulk::compress(inner, 3).expect("compress")
    } else {
        inner.to_vec()
    };
    let compression: &[u8] = if zstd { b"zstd" } else { b"" };
    let mut b = body[..16].to_vec();
    b.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    b.extend_from_slice(&crc32fast::hash(inner).to_le_bytes());
    b.extend_from_slice(&(compression.len() as u32).to_le_bytes());
    b.extend_from_slice(compression);
    b.extend_from_slice(&(data.len() as u64).to_le_bytes());
    b.extend_from_slice(&data);
    let mut r = vec![CHUNK];
    r.extend_from_slice(&(b.len() as u64).to_le_bytes());
    r.extend_from_slice(&b);
    r
}

/// The inner record starts of a chunk's records.
fn inner_starts(inner: &[u8]) -> Vec<usize> {
    let mut at = 0;
    let mut out = Vec::new();
    while at < inner.len() {
        out.push(at);
        at += 9 + u64_at(inner, at + 1) as usize;
    }
    out
}

fn mutate(o: &Original, kind: Kind, rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut b = o.bytes.clone();
    let len = b.len();
    match kind {
        Kind::BitFlips => {
            for _ in 0..rng.random_range(1..=8) {
                let at = rng.random_range(0..len);
                b[at] ^= 1 << rng.random_range(0..8);
            }
        }
        Kind::ByteRun => {
            let n = rng.random_range(1..=64).min(len);
            let at = rng.random_range(0..=len - n);
            let fill: Option<u8> = match rng.random_range(0..3) {
                0 => Some(0),
                1 => Some(0xff),
                _ => None,
            };
            for x in &mut b[at..at + n] {
                *x = fill.unwrap_or_else(|| rng.random());
            }
        }
        Kind::Truncate => b.truncate(rng.random_range(0..len)),
        Kind::Splice => {
            // The file up to `cut`, then from `from` on.
            let cut = rng.random_range(0..len);
            let from = rng.random_range(0..len);
            b.truncate(cut);
            b.extend_from_slice(&o.bytes[from..]);
        }
        Kind::Duplicate => {
            let n = rng.random_range(1..=4096).min(len);
            let from = rng.random_range(0..=len - n);
            let to = rng.random_range(0..=len);
            let copy = o.bytes[from..from + n].to_vec();
            b.splice(to..to, copy);
        }
        Kind::ChunkRepeat => {
            let c = pick(rng, &o.of(CHUNK));
            let boundaries: Vec<usize> = o.records.iter().map(|r| r.end).collect();
            let to = boundaries[rng.random_range(0..boundaries.len())];
            let copy = o.bytes[c.at..c.end].to_vec();
            b.splice(to..to, copy);
        }
        Kind::RecordLength => {
            let r = pick(rng, &o.records);
            b[r.at + 1..r.at + 9].copy_from_slice(&huge(rng, len).to_le_bytes());
        }
        Kind::ChunkSize => {
            // uncompressed_size, or the compressed size before the records.
            let c = pick(rng, &o.of(CHUNK));
            let field = if rng.random() {
                c.at + 9 + 16
            } else {
                c.at + 9 + 36
            };
            b[field..field + 8].copy_from_slice(&huge(rng, len).to_le_bytes());
        }
        Kind::IndexOffset => {
            // A chunk index's chunk_start_offset or chunk_length, or a footer offset.
            let field = if rng.random_range(0..4) == 0 {
                let f = pick(rng, &o.of(FOOTER));
                f.at + 9 + 8 * rng.random_range(0..2)
            } else {
                let c = pick(rng, &o.of(CHUNK_INDEX));
                c.at + 9 + 16 + 8 * rng.random_range(0..2)
            };
            b[field..field + 8].copy_from_slice(&huge(rng, len).to_le_bytes());
        }
        Kind::InnerLength | Kind::InnerBytes => {
            let c = pick(rng, &o.of(CHUNK));
            let body = &o.bytes[c.at + 9..c.end];
            let (mut inner, _) = chunk_records(body);
            let starts = inner_starts(&inner);
            let at = starts[rng.random_range(0..starts.len())];
            if kind == Kind::InnerLength {
                let v = huge(rng, inner.len()).max(inner.len() as u64 - at as u64 - 8);
                inner[at + 1..at + 9].copy_from_slice(&v.to_le_bytes());
            } else {
                let end = starts
                    .iter()
                    .find(|&&s| s > at)
                    .copied()
                    .unwrap_or(inner.len());
                for _ in 0..rng.random_range(1..=4) {
                    let k = rng.random_range(at..end);
                    inner[k] = rng.random();
                }
            }
            let chunk = rebuilt_chunk(body, &inner, rng.random_range(0..4) != 0);
            b.splice(c.at..c.end, chunk);
        }
    }
    b
}

/// What a read gave, for the tally.
fn outcome(r: &Result<Recording, RecordError>) -> String {
    match r {
        Ok(rec) if rec.is_complete() => "ok-complete".into(),
        Ok(rec) if rec.corrupt => "ok-damaged-corrupt".into(),
        Ok(rec) if rec.damage.is_some() => "ok-damaged-cut-short".into(),
        Ok(_) => "ok-no-run-end".into(),
        Err(e) => {
            let kind = match e {
                RecordError::Empty { .. } => "empty",
                RecordError::Foreign { .. } => "foreign",
                RecordError::WrongSchema { .. } => "wrong-schema",
                RecordError::VersionMismatch { .. } => "version",
                RecordError::Io { .. } => "io",
                _ => "other",
            };
            format!("err-{kind}")
        }
    }
}

/// Checks one mutant's read against the original; the problem, if any.
fn check(
    o: &Original,
    kind: Kind,
    bytes: &[u8],
    r: &Result<Recording, RecordError>,
) -> Option<String> {
    let p = bytes
        .iter()
        .zip(&o.bytes)
        .position(|(a, b)| a != b)
        .unwrap_or(bytes.len().min(o.bytes.len()));
    let intact = o.messages_before(p);
    // A rebuilt chunk's CRC matches whatever its records became.
    let loose = unchecked(bytes) || kind == Kind::InnerBytes;
    match r {
        Err(e) if intact > 0 && !loose => Some(format!(
            "error although {intact} messages before byte {p} are intact: {e}"
        )),
        Err(_) => None,
        Ok(rec) => {
            let n = rec.messages.len();
            if n < intact || rec.messages[..intact] != o.messages[..intact] {
                return Some(format!(
                    "{n} messages, but the {intact} before byte {p} are intact"
                ));
            }
            if !loose && (n > o.messages.len() || rec.messages[..] != o.messages[..n]) {
                let i = (0..n).find(|&i| rec.messages.get(i) != o.messages.get(i));
                let show =
                    |m: Option<&Message>| format!("{m:?}").chars().take(200).collect::<String>();
                return Some(format!(
                    "{n} messages, not a prefix of the original: #{i:?} is {}, not {}; damage {:?}",
                    show(i.and_then(|i| rec.messages.get(i))),
                    show(i.and_then(|i| o.messages.get(i))),
                    rec.damage
                ));
            }
            if matches!(kind, Kind::Truncate | Kind::InnerLength) && n != intact {
                return Some(format!(
                    "{n} messages, {intact} expected (changed from byte {p})"
                ));
            }
            if bytes != o.bytes && !loose && rec.damage.is_none() {
                return Some("a changed file reads as intact".into());
            }
            if bytes != o.bytes && !rec.is_damaged() && !loose {
                return Some("a changed file is not flagged damaged".into());
            }
            if rec.damage.as_deref().is_some_and(|d| d.contains('\n')) {
                return Some(format!("damage is not one line: {:?}", rec.damage));
            }
            None
        }
    }
}

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn case_rng(seed: u64, case: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(case);
    rng
}

fn case_kind(rng: &mut ChaCha8Rng) -> Kind {
    KINDS[rng.random_range(0..KINDS.len())]
}

#[test]
fn no_mutant_crashes_the_reader_and_each_reads_a_prefix() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let o = Original::record(dir.path());
    let seed = env_u64("JAMREC_FUZZ_SEED", 1);
    let first = env_u64("JAMREC_FUZZ_FIRST", 0);
    let cases = env_u64("JAMREC_FUZZ_CASES", 4000);
    // Named as a finished recording: one that ends early is damaged.
    let path = dir.path().join("mutant.mcap");
    let mut tally: BTreeMap<String, usize> = BTreeMap::new();
    let mut by_kind: BTreeMap<(Kind, String), usize> = BTreeMap::new();
    let mut failures = Vec::new();
    let start = Instant::now();
    for case in first..first + cases {
        let mut rng = case_rng(seed, case);
        let kind = case_kind(&mut rng);
        let bytes = mutate(&o, kind, &mut rng);
        let read = catch_unwind(AssertUnwindSafe(|| {
            read_recording_bytes(&path, &bytes, &ReadFilter::default())
        }));
        let problem = match &read {
            Err(panic) => {
                let msg = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                Some(format!("panicked: {msg}"))
            }
            Ok(r) => {
                let out = outcome(r);
                *by_kind.entry((kind, out.clone())).or_default() += 1;
                *tally.entry(out).or_default() += 1;
                check(&o, kind, &bytes, r)
            }
        };
        if let Some(p) = problem {
            failures.push(format!("seed {seed} case {case} ({kind:?}): {p}"));
        }
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "fuzz_reader: {cases} mutants of a {}-byte recording ({} messages, {} chunks), seed {seed}, in {secs:.2} s",
        o.bytes.len(),
        o.messages.len(),
        o.chunk_ends.len()
    );
    for (k, v) in &tally {
        println!("  {k:<24} {v}");
    }
    for ((kind, out), v) in &by_kind {
        println!("  {:<14} {out:<24} {v}", format!("{kind:?}"));
    }
    assert!(
        failures.is_empty(),
        "{} of {cases} mutants failed:\n{}",
        failures.len(),
        failures
            .iter()
            .take(30)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
    // The mutants reach both kinds of damage.
    for k in ["ok-damaged-corrupt", "ok-damaged-cut-short"] {
        assert!(
            tally.get(k).is_some_and(|&n| n > 0),
            "no {k} among {tally:?}"
        );
    }
}

/// Runs `bin args` and checks the exit code is documented and stderr at
/// most one line (exactly one, starting with `start`, when the code is not
/// 0); returns the code.
fn cli(bin: &str, args: &[&str], start_for: impl Fn(i32) -> &'static str) -> Result<i32, String> {
    let out = Command::new(bin)
        .args(args)
        .output()
        .map_err(|e| e.to_string())?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    let Some(code) = out.status.code() else {
        return Err(format!(
            "killed by a signal ({:?}); stderr {stderr:?}",
            out.status
        ));
    };
    let lines = stderr.lines().count();
    let ok = match code {
        0 => lines == 0,
        2 | 3 => lines == 1 && stderr.starts_with(start_for(code)),
        _ => false,
    };
    if ok {
        Ok(code)
    } else {
        Err(format!("exit {code}, stderr {stderr:?}"))
    }
}

#[test]
fn no_mutant_crashes_jamrec_inspect_or_jamreplay_families() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let o = Original::record(dir.path());
    let seed = env_u64("JAMREC_FUZZ_SEED", 1);
    // A stream of cases apart from the in-process test's.
    let cases: Vec<u64> = (0..100).map(|i| (1 << 40) + i).collect();
    let start = Instant::now();
    let results: Vec<String> = std::thread::scope(|s| {
        let o = &o;
        let dir = dir.path();
        let workers: Vec<_> = cases
            .chunks(cases.len().div_ceil(2))
            .map(|part| {
                s.spawn(move || {
                    let mut out = Vec::new();
                    for &case in part {
                        let mut rng = case_rng(seed, case);
                        let kind = case_kind(&mut rng);
                        let bytes = mutate(o, kind, &mut rng);
                        let path = dir.join(format!("m{case}.mcap"));
                        std::fs::write(&path, &bytes).expect("write");
                        let file = path.to_str().expect("utf-8 path");
                        let read = read_recording(&path);
                        let want = match &read {
                            Ok(r) if r.is_damaged() => 3,
                            Ok(_) => 0,
                            Err(_) => 2,
                        };
                        let inspect = cli(JAMREC, &["inspect", file], |_| "error: ");
                        let families = cli(JAMREPLAY, &["families", file], |c| {
                            if c == 3 { "warning: " } else { "error: " }
                        });
                        let line = match (inspect, families) {
                            (Ok(i), Ok(f)) if i == want && (f == want || f == 2) => {
                                format!("ok inspect {i} families {f}")
                            }
                            (i, f) => format!(
                                "FAIL seed {seed} case {case} ({kind:?}): reader {want}, inspect {i:?}, families {f:?}"
                            ),
                        };
                        out.push(line);
                    }
                    out
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("worker"))
            .collect()
    });
    let mut tally: BTreeMap<&str, usize> = BTreeMap::new();
    for r in &results {
        *tally
            .entry(if r.starts_with("ok") { &r[3..] } else { "FAIL" })
            .or_default() += 1;
    }
    println!(
        "fuzz_reader cli: {} mutants through inspect and families in {:.2} s: {tally:?}",
        cases.len(),
        start.elapsed().as_secs_f64()
    );
    let failures: Vec<&String> = results.iter().filter(|r| r.starts_with("FAIL")).collect();
    assert!(failures.is_empty(), "{failures:#?}");
}
