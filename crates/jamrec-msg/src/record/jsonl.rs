//! JSON Lines recordings: [`JsonlSink`] writes them, [`read_jsonl`] reads them.
//!
//! One record per line, `{"topic":"/packing/state","message":{...}}`, doubles
//! in shortest round-trip form (see [`Message`] for the encoding's limits).

use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::io::{BufRead as _, BufReader, BufWriter, ErrorKind, Write};
use std::path::{Path, PathBuf};

use super::{Message, RecordError, Sink};

/// Where the lines go.
enum Target {
    /// A file that can be synced, renamed to `final_path` by `finish`.
    File {
        writer: BufWriter<File>,
        final_path: PathBuf,
    },
    /// Any writer (stdout, a test buffer): flushed, never synced or renamed.
    Stream { writer: BufWriter<Box<dyn Write>> },
}

/// Writes every message as one JSON line.
///
/// A file recording is written to `<path>.partial` and only renamed to `path`
/// by [`finish`](Sink::finish), so `path` exists only for complete runs.
/// [`flush`](Sink::flush) flushes and `fsync`s (`sync_data`) the partial file,
/// so after a crash it holds every message up to the last flush. A sink
/// dropped without `finish` leaves the `.partial` file as the crash record.
pub struct JsonlSink {
    target: Target,
    /// The file being written (`<path>.partial`), or `<writer>`; named in errors.
    current: PathBuf,
    /// Reused buffer for one encoded line.
    line: Vec<u8>,
    finished: bool,
}

impl JsonlSink {
    /// Starts a recording that [`finish`](Sink::finish) moves to `path`.
    ///
    /// Without `force` it refuses to start if `path` or `<path>.partial`
    /// already exists (a previous recording or crash record). With `force`
    /// the partial file is truncated and an existing `path` is replaced only
    /// when the new recording finishes.
    ///
    /// # Errors
    /// [`RecordError::Exists`] (naming the existing file),
    /// [`RecordError::InvalidPath`] if `path` has no file name,
    /// [`RecordError::Io`] if the partial file cannot be created.
    pub fn create(path: &Path, force: bool) -> Result<Self, RecordError> {
        let (file, partial) = open_partial(path, force)?;
        Ok(Self {
            target: Target::File {
                writer: BufWriter::new(file),
                final_path: path.to_owned(),
            },
            current: partial,
            line: Vec::new(),
            finished: false,
        })
    }

    /// A sink writing lines to `writer` (stdout, a buffer in tests). `flush`
    /// flushes it; nothing is synced or renamed. Errors name it `<writer>`.
    pub fn to_writer(writer: impl Write + 'static) -> Self {
        let writer: Box<dyn Write> = Box::new(writer);
        Self {
            target: Target::Stream {
                writer: BufWriter::new(writer),
            },
            current: PathBuf::from("<writer>"),
            line: Vec::new(),
            finished: false,
        }
    }

    /// `path` with `.partial` appended to its file name: `out.jsonl` ->
    /// `out.jsonl.partial`.
    ///
    /// # Errors
    /// [`RecordError::InvalidPath`] if `path` has no file name (`/`, `..`).
    pub fn partial_path(path: &Path) -> Result<PathBuf, RecordError> {
        let name = path.file_name().ok_or_else(|| RecordError::InvalidPath {
            path: path.to_owned(),
        })?;
        let mut partial = OsString::from(name);
        partial.push(".partial");
        Ok(path.with_file_name(partial))
    }

    /// The file currently written: `<path>.partial` until finished, then
    /// `path`; `<writer>` for a stream.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.current
    }

    /// Flushes the buffer and, for a file, syncs its data to disk.
    fn flush_and_sync(&mut self) -> Result<(), RecordError> {
        let io = |source| RecordError::io(&self.current, source);
        match &mut self.target {
            Target::File { writer, .. } => {
                writer.flush().map_err(io)?;
                writer.get_ref().sync_data().map_err(io)
            }
            Target::Stream { writer } => writer.flush().map_err(io),
        }
    }
}

impl Sink for JsonlSink {
    fn emit(&mut self, msg: &Message) -> Result<(), RecordError> {
        if self.finished {
            return Err(RecordError::Finished {
                path: self.current.clone(),
            });
        }
        self.line.clear();
        serde_json::to_writer(&mut self.line, msg).map_err(|source| RecordError::JsonEncode {
            topic: msg.topic(),
            source,
        })?;
        self.line.push(b'\n');
        let written = match &mut self.target {
            Target::File { writer, .. } => writer.write_all(&self.line),
            Target::Stream { writer } => writer.write_all(&self.line),
        };
        written.map_err(|source| RecordError::io(&self.current, source))
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.flush_and_sync()
    }

    /// Flushes and syncs, then renames `<path>.partial` to `path` and syncs
    /// the directory. A second call does nothing.
    fn finish(&mut self) -> Result<(), RecordError> {
        if self.finished {
            return Ok(());
        }
        self.flush_and_sync()?;
        if let Target::File { final_path, .. } = &self.target {
            std::fs::rename(&self.current, final_path)
                .map_err(|source| RecordError::io(final_path, source))?;
            self.current = final_path.clone();
            sync_parent_dir(final_path)?;
        }
        self.finished = true;
        Ok(())
    }
}

/// Creates `<path>.partial` for a recording that will be renamed to `path`.
/// Without `force` it refuses if `path` or `<path>.partial` exists; with
/// `force` the partial file is truncated.
pub(crate) fn open_partial(path: &Path, force: bool) -> Result<(File, PathBuf), RecordError> {
    let partial = JsonlSink::partial_path(path)?;
    if !force {
        for existing in [path, partial.as_path()] {
            match existing.try_exists() {
                Ok(false) => {}
                Ok(true) => {
                    return Err(RecordError::Exists {
                        path: existing.to_owned(),
                    });
                }
                Err(source) => return Err(RecordError::io(existing, source)),
            }
        }
    }
    let mut options = OpenOptions::new();
    options.write(true);
    if force {
        options.create(true).truncate(true);
    } else {
        options.create_new(true);
    }
    let file = options
        .open(&partial)
        .map_err(|source| match source.kind() {
            ErrorKind::AlreadyExists => RecordError::Exists {
                path: partial.clone(),
            },
            _ => RecordError::io(&partial, source),
        })?;
    Ok((file, partial))
}

/// Makes a rename in `path`'s directory durable (Unix; a no-op elsewhere).
pub(crate) fn sync_parent_dir(path: &Path) -> Result<(), RecordError> {
    #[cfg(unix)]
    {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|source| RecordError::io(dir, source))?;
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

/// Reads a JSON Lines recording (complete or `.partial`) written by
/// [`JsonlSink`]. Every line must be one record.
///
/// # Errors
/// [`RecordError::Io`] if the file cannot be read (or is not UTF-8),
/// [`RecordError::Json`] with the 1-based number of the first malformed line
/// (bad JSON, unknown topic, or a payload that does not match its topic).
pub fn read_jsonl(path: impl AsRef<Path>) -> Result<Vec<Message>, RecordError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|source| RecordError::io(path, source))?;
    let mut messages = Vec::new();
    for (index, line) in BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|source| RecordError::io(path, source))?;
        let message = serde_json::from_str(&line).map_err(|source| RecordError::Json {
            path: path.to_owned(),
            line: index + 1,
            source,
        })?;
        messages.push(message);
    }
    Ok(messages)
}

#[cfg(test)]
mod tests;
