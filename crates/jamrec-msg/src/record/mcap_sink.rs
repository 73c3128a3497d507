//! The MCAP sink: one channel per topic, protobuf schemas (the
//! `FileDescriptorSet` of `schemas/`) and protobuf messages, zstd chunks.
//!
//! - File: written as `<name>.partial`, renamed to `<name>` by
//!   [`Sink::finish`]; existing files are never replaced without `force`.
//! - Chunks: the current chunk is closed and handed to the OS (then
//!   `sync_data`) at every [`Sink::flush`], i.e. at every accepted state, and
//!   also when it exceeds `chunk_bytes` (uncompressed; default 8 MiB) or, when
//!   `flush_secs` is set, when the last flush is older than that. Chunks are
//!   built in memory and written whole (`disable_seeking`), so a killed run
//!   leaves a file that ends on a complete chunk: at most the work since the
//!   last accepted state is lost.
//! - Times: `log_time` is the simulation clock, the compression-step counter
//!   (one step = one tick; messages between steps carry the last step's value,
//!   so it is monotone); `publish_time` is the wall clock in ns since the Unix
//!   epoch (0 with `wall_clock: false`, for byte-identical files).
//! - A metadata record `jamrec` carries the run's identity and versions.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use mcap::records::{MessageHeader, Metadata};

use super::jsonl::{open_partial, sync_parent_dir};
use super::{Message, RecordError, Sink, TOPICS};
use crate::msg::FILE_DESCRIPTOR_SET;

/// Settings of the MCAP writer.
#[derive(Clone, Debug, PartialEq)]
pub struct McapOptions {
    /// zstd level. Default 3 (see the README's size measurements).
    pub zstd_level: u32,
    /// Uncompressed size at which a chunk is closed. Default 8 MiB.
    pub chunk_bytes: u64,
    /// Close a chunk at the next message once the last flush is older.
    /// Default `Some(10.0)` seconds; `None` for byte-identical files.
    pub flush_secs: Option<f64>,
    /// Stamp `publish_time` with the wall clock. Default true.
    pub wall_clock: bool,
}

impl Default for McapOptions {
    fn default() -> Self {
        Self {
            zstd_level: 3,
            chunk_bytes: 8 << 20,
            flush_secs: Some(10.0),
            wall_clock: true,
        }
    }
}

/// Writes messages into an MCAP file.
pub struct McapSink {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    sync: File,
    partial: PathBuf,
    final_path: PathBuf,
    channels: BTreeMap<&'static str, u16>,
    sequence: BTreeMap<&'static str, u32>,
    clock: u64,
    options: McapOptions,
    last_flush: Instant,
}

impl McapSink {
    /// Starts a recording that [`finish`](Sink::finish) moves to `path`.
    pub fn create(path: &Path, force: bool, options: McapOptions) -> Result<Self, RecordError> {
        let (file, partial) = open_partial(path, force)?;
        let err = |source| RecordError::Mcap {
            path: partial.clone(),
            source,
        };
        let sync = file.try_clone().map_err(|e| RecordError::io(&partial, e))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            .compression_threads(0)
            .chunk_size(Some(options.chunk_bytes))
            .disable_seeking(true)
            .profile("")
            .library(format!("jamrec {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(err)?;
        let mut channels = BTreeMap::new();
        for (topic, type_name) in TOPICS {
            let schema = writer
                .add_schema(type_name, "protobuf", FILE_DESCRIPTOR_SET)
                .map_err(err)?;
            let channel = writer
                .add_channel(schema, topic, "protobuf", &BTreeMap::new())
                .map_err(err)?;
            channels.insert(topic, channel);
        }
        Ok(Self {
            writer: Some(writer),
            sync,
            partial,
            final_path: path.to_owned(),
            channels,
            sequence: BTreeMap::new(),
            clock: 0,
            options,
            last_flush: Instant::now(),
        })
    }

    /// The file being written (`.partial` until finished).
    #[must_use]
    pub fn path(&self) -> &Path {
        if self.writer.is_some() {
            &self.partial
        } else {
            &self.final_path
        }
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, RecordError> {
        self.writer.as_mut().ok_or_else(|| RecordError::Finished {
            path: self.final_path.clone(),
        })
    }

    fn mcap_err(&self, source: mcap::McapError) -> RecordError {
        RecordError::Mcap {
            path: self.partial.clone(),
            source,
        }
    }
}

impl Sink for McapSink {
    fn emit(&mut self, message: &Message) -> Result<(), RecordError> {
        let topic = message.topic();
        let channel = *self
            .channels
            .get(topic)
            .ok_or_else(|| RecordError::UnknownTopic {
                topic: topic.into(),
            })?;
        if let Message::Step(s) = message {
            self.clock = self.clock.max(s.step);
        }
        let publish_time = if self.options.wall_clock {
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0)
        } else {
            0
        };
        let seq = self.sequence.entry(topic).or_insert(0);
        let header = MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: self.clock,
            publish_time,
        };
        *seq += 1;
        let data = message.encode_protobuf();
        if let Message::Header(h) = message {
            let metadata = Metadata {
                name: "jamrec".into(),
                metadata: BTreeMap::from([
                    ("run_id".to_string(), h.run_id.clone()),
                    ("crate_version".to_string(), h.crate_version.clone()),
                    (
                        "format_version".to_string(),
                        h.format
                            .as_ref()
                            .map_or(String::new(), |f| format!("{}.{}", f.major, f.minor)),
                    ),
                    ("dim".to_string(), h.dim.to_string()),
                    ("n".to_string(), h.n.to_string()),
                    ("alpha".to_string(), h.alpha.to_string()),
                    ("seed".to_string(), h.seed.to_string()),
                    ("command_line".to_string(), h.command_line.clone()),
                ]),
            };
            let r = self.writer()?.write_metadata(&metadata);
            r.map_err(|e| self.mcap_err(e))?;
        }
        let r = self.writer()?.write_to_known_channel(&header, &data);
        r.map_err(|e| self.mcap_err(e))?;
        if let Some(secs) = self.options.flush_secs
            && self.last_flush.elapsed().as_secs_f64() > secs
        {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        let r = self.writer()?.flush();
        r.map_err(|e| self.mcap_err(e))?;
        self.sync
            .sync_data()
            .map_err(|e| RecordError::io(&self.partial, e))?;
        self.last_flush = Instant::now();
        Ok(())
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        let Some(mut writer) = self.writer.take() else {
            return Ok(());
        };
        writer.finish().map_err(|e| self.mcap_err(e))?;
        drop(writer);
        self.sync
            .sync_all()
            .map_err(|e| RecordError::io(&self.partial, e))?;
        std::fs::rename(&self.partial, &self.final_path)
            .map_err(|e| RecordError::io(&self.final_path, e))?;
        sync_parent_dir(&self.final_path)
    }
}

impl Drop for McapSink {
    /// A sink dropped without [`Sink::finish`] is a crash record: its chunks so
    /// far stay in `<name>.partial`, without a summary (the mcap writer would
    /// otherwise finish the file on drop and make it look complete).
    fn drop(&mut self) {
        if let Some(w) = self.writer.take() {
            std::mem::forget(w);
        }
    }
}
