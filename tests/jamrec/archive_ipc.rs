//! The Arrow IPC archive read back with arrow's `FileReader`, against the
//! Parquet archive of the same runs read with `parquet::arrow`: the same
//! files (partitions), schemas, metadata and values, uncompressed and zstd
//! in both formats; and the states table against the messages themselves.

use std::collections::BTreeSet;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow::array::{Array, Float64Array, StringArray};
use arrow::compute::concat_batches;
use arrow::ipc::reader::FileReader;
use arrow::record_batch::RecordBatch;
use jamrec::analysis::archive::{
    ArchiveInput, ArchiveOptions, Compression, Format, RUN_HEADERS_KEY, RecordingRows, TABLE_KEY,
    write_archive,
};
use jamrec::analysis::{RunAnalysis, analyze};
use jamrec::msg;
use jamrec::protocol::{RunParams, run_trajectory};
use jamrec::record::{MemorySink, Message};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

/// Two partitions: N = 16 (two seeds) and N = 24.
fn recordings() -> Vec<(PathBuf, Vec<Message>, RunAnalysis)> {
    [(16, 1), (16, 2), (24, 1)]
        .into_iter()
        .map(|(n, seed)| {
            let mut p = RunParams::new(2, n, 2.0, seed);
            p.protocol.pressure_min = 1e-6;
            p.protocol.pressure_max = 1e-3;
            p.protocol.per_decade = 3;
            let mut sink = MemorySink::new();
            run_trajectory::<2>(&p, &mut sink).expect("run");
            let messages = sink.into_messages();
            let analysis = analyze(&messages, true).expect("analysis");
            (
                PathBuf::from(format!("{}.mcap", p.run_id())),
                messages,
                analysis,
            )
        })
        .collect()
}

/// Every file under `root`, relative to it, in order.
fn files(root: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).expect("read_dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).expect("under root").to_path_buf());
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out.sort();
    out
}

/// The one batch of an IPC file, with its schema's metadata.
fn read_ipc(path: &Path) -> RecordBatch {
    let reader = FileReader::try_new(File::open(path).expect("open"), None).expect("ipc file");
    assert_eq!(reader.num_batches(), 1, "{}", path.display());
    let schema = reader.schema();
    let batches: Vec<RecordBatch> = reader.map(|b| b.expect("ipc batch")).collect();
    concat_batches(&schema, &batches).expect("concat")
}

/// A Parquet file as one batch whose schema carries the file's key-value
/// metadata (what `parquet::arrow` puts there).
fn read_parquet(path: &Path) -> RecordBatch {
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(File::open(path).expect("open")).expect("parquet");
    let schema = builder.schema().clone();
    let batches: Vec<RecordBatch> = builder
        .build()
        .expect("reader")
        .map(|b| b.expect("parquet batch"))
        .collect();
    concat_batches(&schema, &batches).expect("concat")
}

#[test]
fn the_arrow_ipc_archive_equals_the_parquet_archive() {
    let runs = recordings();
    let inputs: Vec<ArchiveInput<'_>> = runs
        .iter()
        .map(|(path, _, analysis)| ArchiveInput {
            path,
            analysis,
            complete: true,
        })
        .collect();
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let write = |name: &str, options: ArchiveOptions| {
        let root = dir.path().join(name);
        let rows_of = |i: &ArchiveInput<'_>| {
            let (_, messages, _) = runs.iter().find(|r| r.0 == i.path).expect("a run");
            Ok(RecordingRows::of(messages))
        };
        let written = write_archive(&root, &inputs, rows_of, &options).expect("archive");
        let listed = files(&root);
        assert_eq!(
            written
                .iter()
                .map(|p| p.strip_prefix(&root).expect("under root").to_path_buf())
                .collect::<BTreeSet<_>>(),
            listed.iter().cloned().collect::<BTreeSet<_>>(),
            "{name}: the files written and nothing else (no temporary left)"
        );
        (root, listed)
    };
    assert_eq!(
        ArchiveOptions::default(),
        ArchiveOptions::new(Format::Parquet)
    );
    assert_eq!(ArchiveOptions::default().compression, Compression::Zstd);
    assert_eq!(
        ArchiveOptions::new(Format::Arrow).compression,
        Compression::None
    );
    let (parquet, parquet_files) = write("parquet", ArchiveOptions::default());
    let (parquet_none, parquet_none_files) = write(
        "parquet-none",
        ArchiveOptions::default().with_compression(Compression::None),
    );
    assert_eq!(parquet_none_files, parquet_files);
    let ipc = [
        write("arrow", ArchiveOptions::new(Format::Arrow)),
        write(
            "arrow-zstd",
            ArchiveOptions::new(Format::Arrow).with_compression(Compression::Zstd),
        ),
    ];

    // Seven tables in two partitions.
    let tables: BTreeSet<_> = parquet_files
        .iter()
        .map(|p| {
            p.iter()
                .next()
                .expect("table")
                .to_string_lossy()
                .to_string()
        })
        .collect();
    assert_eq!(
        tables,
        [
            "changes", "families", "fits", "moduli", "runs", "states", "steps"
        ]
        .map(String::from)
        .into()
    );
    assert!(parquet_files.contains(&PathBuf::from(
        "states/dim=2/n=24/alpha_milli=2000/part-0.parquet"
    )));
    for (_, listed) in &ipc {
        assert_eq!(
            listed,
            &parquet_files
                .iter()
                .map(|p| p.with_extension("arrow"))
                .collect::<Vec<_>>()
        );
    }

    let mut compared_rows = 0;
    for rel in &parquet_files {
        let table = rel
            .iter()
            .next()
            .expect("table")
            .to_string_lossy()
            .to_string();
        let pq = read_parquet(&parquet.join(rel));
        assert_eq!(pq.schema().metadata()[TABLE_KEY], table);
        let headers: serde_json::Value =
            serde_json::from_str(&pq.schema().metadata()[RUN_HEADERS_KEY]).expect("headers json");
        assert!(!headers.as_array().expect("array").is_empty());
        // Fields (names, types, nullability), metadata and every value;
        // arrow compares float buffers byte for byte, so NaN = NaN and
        // -0.0 != 0.0.
        let uncompressed = read_parquet(&parquet_none.join(rel));
        assert_eq!(uncompressed, pq, "{}", rel.display());
        for (root, _) in &ipc {
            let arrow = read_ipc(&root.join(rel.with_extension("arrow")));
            assert_eq!(arrow.schema(), pq.schema(), "{}", rel.display());
            assert_eq!(arrow, pq, "{}", rel.display());
        }
        compared_rows += pq.num_rows();
    }
    assert!(compared_rows > 300, "{compared_rows} rows compared");

    // Uncompressed IPC is larger than zstd IPC where there is much to
    // compress (the positions).
    let size = |root: &Path| {
        std::fs::metadata(root.join("states/dim=2/n=16/alpha_milli=2000/part-0.arrow"))
            .expect("metadata")
            .len()
    };
    assert!(size(&ipc[1].0) < size(&ipc[0].0));

    // Against the messages: one states row per ladder state, its pressure
    // bit for bit, in recording order.
    let states = read_ipc(
        &ipc[0]
            .0
            .join("states/dim=2/n=16/alpha_milli=2000/part-0.arrow"),
    );
    let ids = states
        .column_by_name("run_id")
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .expect("run_id");
    let pressure = states
        .column_by_name("pressure")
        .and_then(|c| c.as_any().downcast_ref::<Float64Array>())
        .expect("pressure");
    let want: Vec<(String, u64)> = runs[..2]
        .iter()
        .flat_map(|(_, messages, a)| {
            messages.iter().filter_map(|m| match m {
                Message::State(s) if s.phase == msg::Phase::Ladder as i32 => {
                    Some((a.trajectory.header.run_id.clone(), s.pressure.to_bits()))
                }
                _ => None,
            })
        })
        .collect();
    let got: Vec<(String, u64)> = (0..states.num_rows())
        .map(|i| (ids.value(i).to_string(), pressure.value(i).to_bits()))
        .collect();
    assert_eq!(got, want);
    assert_eq!(pressure.null_count(), 0);
}
