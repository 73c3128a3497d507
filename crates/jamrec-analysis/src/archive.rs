//! The archive of an ensemble: one table per kind of record (runs, steps,
//! states, changes, families, moduli, fits), each partitioned Hive-style by
//! dimension, N and an integer-coded alpha
//! (`<table>/dim=2/n=32/alpha_milli=2000/part-0.parquet`), with the partition
//! values also stored as columns and the run headers of the partition as JSON
//! in the metadata (`jamrec.run_headers`; `jamrec.table` names the table).
//! Vectors are fixed-size lists (the stress tensor: `d*d`; positions: a list
//! of `d`-lists).
//!
//! A recording's messages are needed only for what [`RecordingRows`] keeps
//! of them, and only while its rows are written: a reader of many
//! recordings drops each one's messages as soon as it has analysed it, and
//! [`write_archive`] asks for the rows again, a few recordings at a time.
//! The tables are built per partition and written in one of two
//! [`Format`]s: Parquet (zstd by default; the metadata as the file's
//! key-value metadata) or Arrow IPC files (`.arrow`, the Feather v2 format;
//! uncompressed by default so readers can memory-map them; the metadata as
//! schema metadata). Every file is written under a hidden temporary name in
//! its partition directory and renamed into place when complete, so a reader
//! never sees half a file.

mod format;
mod rows;
mod table;
mod table_file;
mod tables;

pub use format::{ArchiveOptions, Compression, Format};
pub use rows::RecordingRows;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::Int32Array;
use arrow::datatypes::{Field, Schema};
use arrow::record_batch::RecordBatch;

use super::{GroupKey, RunAnalysis};
use table::Table;
use table_file::TableFile;
use tables::{Streamed, TABLES};

/// The metadata key naming the table.
pub const TABLE_KEY: &str = "jamrec.table";
/// The metadata key of the partition's run headers (a JSON array).
pub const RUN_HEADERS_KEY: &str = "jamrec.run_headers";

/// Why the archive could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArchiveError {
    /// An I/O error on a path.
    #[error("cannot write {}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Arrow could not build a table.
    #[error("cannot build table {table}")]
    Arrow {
        /// The table.
        table: &'static str,
        /// The cause.
        source: arrow::error::ArrowError,
    },
    /// Parquet could not write a table.
    #[error("cannot write parquet table {table}")]
    Parquet {
        /// The table.
        table: &'static str,
        /// The cause.
        source: ::parquet::errors::ParquetError,
    },
    /// Arrow IPC could not write a table.
    #[error("cannot write Arrow IPC table {table}")]
    Ipc {
        /// The table.
        table: &'static str,
        /// The cause.
        source: arrow::error::ArrowError,
    },
    /// A recording's rows could not be read (again) for the tables.
    #[error("cannot read the rows of {}: {reason}", path.display())]
    Rows {
        /// The recording.
        path: PathBuf,
        /// Why (one line).
        reason: String,
    },
    /// The run headers could not be written as JSON (the tables' metadata).
    #[error("cannot write the run headers as JSON")]
    Json {
        /// The cause.
        source: serde_json::Error,
    },
}

/// The run headers of a group as one JSON array (the tables'
/// `jamrec.run_headers` metadata).
fn headers_json<T: serde::Serialize>(headers: &[T]) -> Result<String, ArchiveError> {
    serde_json::to_string(headers).map_err(|source| ArchiveError::Json { source })
}

/// One recording to archive: where it was read from and its analysis.
pub struct ArchiveInput<'a> {
    /// Where it was read from.
    pub path: &'a Path,
    /// Its analysis.
    pub analysis: &'a RunAnalysis,
    /// Whether it was complete.
    pub complete: bool,
}

/// The rows of the per-message tables (`steps`, `moduli`, `states`) held in
/// memory before they are written as one batch (one record batch of an
/// Arrow IPC file; Parquet's writer cuts its own row groups of up to 2^20
/// rows): with the analyses, the most an archive holds at once.
pub const BATCH_ROWS: usize = 1 << 18;

/// Writes the archive of `inputs` under `root` in the format and compression
/// of `options`; returns the files written, per partition in the order of
/// the tables. The per-message tables are filled a few recordings at a time
/// from `rows_of` (which reads a recording's [`RecordingRows`], e.g. from
/// its file, when it is needed), so memory does not grow with the number of
/// recordings beyond their analyses.
pub fn write_archive(
    root: &Path,
    inputs: &[ArchiveInput<'_>],
    mut rows_of: impl FnMut(&ArchiveInput<'_>) -> Result<RecordingRows, ArchiveError>,
    options: &ArchiveOptions,
) -> Result<Vec<PathBuf>, ArchiveError> {
    let mut groups: BTreeMap<GroupKey, Vec<&ArchiveInput<'_>>> = BTreeMap::new();
    for i in inputs {
        groups
            .entry(GroupKey::of(&i.analysis.trajectory))
            .or_default()
            .push(i);
    }
    let mut written = Vec::new();
    for (key, members) in groups {
        let headers: Vec<_> = members
            .iter()
            .map(|m| &m.analysis.trajectory.header)
            .collect();
        let headers_json = headers_json(&headers)?;
        let mut files: BTreeMap<&'static str, PathBuf> = BTreeMap::new();
        for (name, table) in tables::analysis_tables(&members, key) {
            if let Some(batch) = record_batch(name, key, table, &headers_json)? {
                let mut file = create(root, name, key, &batch, options)?;
                file.write(&batch)?;
                files.insert(name, file.finish()?);
            }
        }
        let mut streams: [Option<TableFile>; 3] = [None, None, None];
        let mut pending: Vec<(&str, RecordingRows)> = Vec::new();
        let mut pending_rows = 0;
        let part = Partition {
            root,
            key,
            headers_json: &headers_json,
            options,
        };
        for m in &members {
            let rows = rows_of(m)?;
            pending_rows += Streamed::ALL.iter().map(|s| s.rows(&rows)).sum::<usize>();
            pending.push((m.analysis.trajectory.header.run_id.as_str(), rows));
            if pending_rows >= BATCH_ROWS {
                part.write_batch(&pending, &mut streams)?;
                pending.clear();
                pending_rows = 0;
            }
        }
        part.write_batch(&pending, &mut streams)?;
        for (s, file) in Streamed::ALL.into_iter().zip(streams) {
            if let Some(f) = file {
                files.insert(s.name(), f.finish()?);
            }
        }
        written.extend(TABLES.iter().filter_map(|name| files.remove(name)));
    }
    Ok(written)
}

/// Where a partition's streamed tables go.
struct Partition<'a> {
    root: &'a Path,
    key: GroupKey,
    headers_json: &'a str,
    options: &'a ArchiveOptions,
}

impl Partition<'_> {
    /// Writes `runs`' rows of each streamed table as one batch, opening the
    /// table's file with its first rows.
    fn write_batch(
        &self,
        runs: &[(&str, RecordingRows)],
        files: &mut [Option<TableFile>; 3],
    ) -> Result<(), ArchiveError> {
        for (s, file) in Streamed::ALL.into_iter().zip(files.iter_mut()) {
            let table = s.table(runs, self.key.dim as i32)?;
            let Some(batch) = record_batch(s.name(), self.key, table, self.headers_json)? else {
                continue;
            };
            let f = match file.take() {
                Some(f) => f,
                None => create(self.root, s.name(), self.key, &batch, self.options)?,
            };
            file.insert(f).write(&batch)?;
        }
        Ok(())
    }
}

/// The file of table `name` in partition `key`, its directory created, for
/// batches like `batch`.
fn create(
    root: &Path,
    name: &'static str,
    key: GroupKey,
    batch: &RecordBatch,
    options: &ArchiveOptions,
) -> Result<TableFile, ArchiveError> {
    let dir = partition_dir(root, name, key);
    std::fs::create_dir_all(&dir).map_err(|source| ArchiveError::Io {
        path: dir.clone(),
        source,
    })?;
    let path = dir.join(format!("part-0.{}", options.format.extension()));
    TableFile::create(&path, name, batch.schema().as_ref(), options)
}

/// `<root>/<table>/dim=<d>/n=<n>/alpha_milli=<a>`.
fn partition_dir(root: &Path, table: &str, key: GroupKey) -> PathBuf {
    root.join(table)
        .join(format!("dim={}", key.dim))
        .join(format!("n={}", key.n))
        .join(format!("alpha_milli={}", key.alpha_milli))
}

/// The table as one record batch, the partition columns appended and the
/// metadata ([`TABLE_KEY`], [`RUN_HEADERS_KEY`]) on its schema; `None` for a
/// table without rows (no file is written for it).
fn record_batch(
    table: &'static str,
    key: GroupKey,
    t: Table,
    headers_json: &str,
) -> Result<Option<RecordBatch>, ArchiveError> {
    let rows = t.rows();
    if rows == 0 {
        return Ok(None);
    }
    let mut t = t;
    partition_columns(&mut t, key, rows);
    let (fields, arrays): (Vec<Field>, Vec<_>) = t
        .into_columns()
        .into_iter()
        .map(|(n, a)| (Field::new(n, a.data_type().clone(), true), a))
        .unzip();
    let metadata = HashMap::from([
        (TABLE_KEY.to_string(), table.to_string()),
        (RUN_HEADERS_KEY.to_string(), headers_json.to_string()),
    ]);
    let schema = Arc::new(Schema::new_with_metadata(fields, metadata));
    RecordBatch::try_new(schema, arrays)
        .map(Some)
        .map_err(|source| ArchiveError::Arrow { table, source })
}

/// The partition columns, repeated on every row, as `int32`: the type the
/// Hive-partition readers (pyarrow, polars, DuckDB) infer from the paths, so
/// stored and inferred columns merge.
fn partition_columns(t: &mut Table, key: GroupKey, rows: usize) {
    t.col(
        "dim",
        Arc::new(Int32Array::from(vec![key.dim as i32; rows])),
    );
    t.col("n", Arc::new(Int32Array::from(vec![key.n as i32; rows])));
    t.col(
        "alpha_milli",
        Arc::new(Int32Array::from(vec![key.alpha_milli as i32; rows])),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A value whose serialization fails.
    struct Unwritable;

    impl serde::Serialize for Unwritable {
        fn serialize<S: serde::Serializer>(&self, _: S) -> Result<S::Ok, S::Error> {
            Err(serde::ser::Error::custom("unwritable"))
        }
    }

    #[test]
    fn a_header_that_cannot_be_written_is_an_error_not_an_empty_string() {
        assert!(matches!(
            headers_json(&[Unwritable]),
            Err(ArchiveError::Json { .. })
        ));
        assert_eq!(headers_json(&[1, 2]).expect("json"), "[1,2]");
    }
}
