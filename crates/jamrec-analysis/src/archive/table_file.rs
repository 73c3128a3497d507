//! One table file of the archive written batch by batch: opened under a
//! hidden temporary name in its partition directory, renamed into place by
//! [`TableFile::finish`], and removed again if it is dropped unfinished (an
//! error on the way), so a reader never sees half a file.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::datatypes::Schema;
use arrow::ipc::CompressionType;
use arrow::ipc::writer::{FileWriter, IpcWriteOptions};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression as Codec, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use super::{ArchiveError, ArchiveOptions, Compression, Format};

enum Writer {
    Parquet(ArrowWriter<BufWriter<File>>),
    Ipc(FileWriter<BufWriter<File>>),
}

/// An open table file (see the module docs).
pub(super) struct TableFile {
    table: &'static str,
    path: PathBuf,
    tmp: PathBuf,
    /// `None` once finished (or failed while finishing).
    writer: Option<Writer>,
    /// The schema the batches are written with: without the metadata for
    /// Parquet (they travel once, as the file's key-value metadata), the
    /// full one for Arrow IPC.
    batch_schema: Arc<Schema>,
}

impl TableFile {
    /// Creates `path` (its directory must exist) for batches of `schema`,
    /// whose metadata become the file's.
    pub(super) fn create(
        path: &Path,
        table: &'static str,
        schema: &Schema,
        options: &ArchiveOptions,
    ) -> Result<Self, ArchiveError> {
        let tmp = temporary(path);
        let file = File::create(&tmp).map_err(|source| ArchiveError::Io {
            path: tmp.clone(),
            source,
        })?;
        let out = BufWriter::new(file);
        let bare = Arc::new(schema.clone().with_metadata(HashMap::new()));
        let (opened, batch_schema) = match options.format {
            Format::Parquet => (
                parquet_writer(out, table, schema, &bare, options.compression),
                bare,
            ),
            Format::Arrow => (
                ipc_writer(out, table, schema, options.compression),
                Arc::new(schema.clone()),
            ),
        };
        match opened {
            Ok(w) => Ok(Self {
                table,
                path: path.to_path_buf(),
                tmp,
                writer: Some(w),
                batch_schema,
            }),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(e)
            }
        }
    }

    /// Appends one batch (its schema's metadata are ignored).
    pub(super) fn write(&mut self, batch: &RecordBatch) -> Result<(), ArchiveError> {
        let table = self.table;
        let batch = RecordBatch::try_new(self.batch_schema.clone(), batch.columns().to_vec())
            .map_err(|source| ArchiveError::Arrow { table, source })?;
        match self.writer.as_mut() {
            Some(Writer::Parquet(w)) => w
                .write(&batch)
                .map_err(|source| ArchiveError::Parquet { table, source }),
            Some(Writer::Ipc(w)) => w
                .write(&batch)
                .map_err(|source| ArchiveError::Ipc { table, source }),
            None => Ok(()),
        }
    }

    /// Closes the file, syncs it and renames it into place; returns its path.
    pub(super) fn finish(mut self) -> Result<PathBuf, ArchiveError> {
        let table = self.table;
        let out = match self.writer.take() {
            Some(Writer::Parquet(w)) => w
                .into_inner()
                .map_err(|source| ArchiveError::Parquet { table, source })?,
            Some(Writer::Ipc(mut w)) => {
                w.finish()
                    .map_err(|source| ArchiveError::Ipc { table, source })?;
                w.into_inner()
                    .map_err(|source| ArchiveError::Ipc { table, source })?
            }
            None => return Ok(self.path.clone()),
        };
        let io = |p: &Path| {
            let path = p.to_path_buf();
            move |source| ArchiveError::Io { path, source }
        };
        let file = out.into_inner().map_err(|e| ArchiveError::Io {
            path: self.tmp.clone(),
            source: e.into_error(),
        })?;
        file.sync_all().map_err(io(&self.tmp))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path).map_err(io(&self.path))?;
        // Renamed: nothing left to remove on drop.
        self.tmp = PathBuf::new();
        Ok(self.path.clone())
    }
}

impl Drop for TableFile {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            self.writer = None;
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

fn parquet_writer(
    out: BufWriter<File>,
    table: &'static str,
    schema: &Schema,
    bare: &Arc<Schema>,
    compression: Compression,
) -> Result<Writer, ArchiveError> {
    let err = |source| ArchiveError::Parquet { table, source };
    let codec = match compression {
        Compression::None => Codec::UNCOMPRESSED,
        Compression::Zstd => Codec::ZSTD(ZstdLevel::try_new(3).map_err(err)?),
    };
    let mut metadata: Vec<KeyValue> = schema
        .metadata()
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    metadata.sort_by(|a, b| a.key.cmp(&b.key));
    let props = WriterProperties::builder()
        .set_compression(codec)
        .set_key_value_metadata(Some(metadata))
        .build();
    // The metadata travel once, as key-value pairs, not again inside the
    // Arrow schema Parquet embeds.
    ArrowWriter::try_new(out, bare.clone(), Some(props))
        .map(Writer::Parquet)
        .map_err(err)
}

fn ipc_writer(
    out: BufWriter<File>,
    table: &'static str,
    schema: &Schema,
    compression: Compression,
) -> Result<Writer, ArchiveError> {
    let err = |source| ArchiveError::Ipc { table, source };
    let codec = match compression {
        Compression::None => None,
        Compression::Zstd => Some(CompressionType::ZSTD),
    };
    let options = IpcWriteOptions::default()
        .try_with_compression(codec)
        .map_err(err)?;
    FileWriter::try_new_with_options(out, schema, options)
        .map(Writer::Ipc)
        .map_err(err)
}

/// `<dir>/.<name>.tmp` for `<dir>/<name>`.
fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}
