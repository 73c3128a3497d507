//! The one error type of the recording layer.

use std::path::PathBuf;

/// Why recording, encoding or reading back messages failed.
///
/// Every message is one lower-case line naming the file (or topic) involved.
/// Following the Rust API guidelines the message does not repeat the
/// underlying cause: that is [`std::error::Error::source`], so print the whole
/// chain (`{:#}` with `anyhow`) to see, e.g.,
/// `i/o error on out.jsonl.partial: No space left on device`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// Reading, writing, syncing or renaming `path` failed.
    #[error("i/o error on {}", path.display())]
    Io {
        /// The file (or `<writer>` for a plain stream) being accessed.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The output file already exists and overwriting was not asked for.
    #[error("{} already exists; refusing to overwrite it without force", path.display())]
    Exists {
        /// The existing file (the recording or its `.partial` crash record).
        path: PathBuf,
    },
    /// The output path has no file name to append `.partial` to.
    #[error("{} is not a file path", path.display())]
    InvalidPath {
        /// The offending path.
        path: PathBuf,
    },
    /// A message was emitted after the sink writing `path` was finished.
    #[error("{} is already finished; no more messages can be written", path.display())]
    Finished {
        /// The finished recording.
        path: PathBuf,
    },
    /// A topic that is not one of [`TOPICS`](super::TOPICS).
    #[error("unknown topic {topic:?}")]
    UnknownTopic {
        /// The topic as found.
        topic: String,
    },
    /// Protobuf bytes on `topic` do not decode as that topic's message type.
    #[error("cannot decode protobuf message on topic {topic}")]
    Decode {
        /// The topic whose message type was expected.
        topic: String,
        /// The decoder's error.
        source: prost::DecodeError,
    },
    /// A message could not be written as JSON.
    #[error("cannot encode message on topic {topic} as json")]
    JsonEncode {
        /// The topic of the message.
        topic: &'static str,
        /// The serializer's error.
        source: serde_json::Error,
    },
    /// A JSON value is not a `{"topic": ..., "message": {...}}` record.
    #[error("json value is not a {{\"topic\", \"message\"}} record")]
    JsonEnvelope {
        /// The deserializer's error.
        source: serde_json::Error,
    },
    /// The `message` of a JSON record does not match its topic's type.
    #[error("json message on topic {topic} does not match type {type_name}")]
    JsonMessage {
        /// The record's topic.
        topic: &'static str,
        /// The message type the topic carries.
        type_name: &'static str,
        /// The deserializer's error.
        source: serde_json::Error,
    },
    /// Line `line` (1 based) of the JSON Lines file `path` is not a valid record.
    #[error("{}:{line}: malformed json record", path.display())]
    Json {
        /// The file being read.
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// The deserializer's error (it names the column).
        source: serde_json::Error,
    },
    /// Writing the MCAP container failed (the `mcap` crate's writer; the
    /// reader reports damage in [`Recording::damage`](super::Recording)).
    #[error("mcap error on {}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The mcap crate's error.
        source: mcap::McapError,
    },
    /// The file is empty.
    #[error("{} is empty: not a recording", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file is not an MCAP file (bad magic).
    #[error("{} is not an mcap recording (bad magic bytes)", path.display())]
    Foreign {
        /// The file.
        path: PathBuf,
    },
    /// An MCAP file whose channels are not jamrec's.
    #[error("{} is not a jamrec recording: {reason}", path.display())]
    WrongSchema {
        /// The file.
        path: PathBuf,
        /// What does not match.
        reason: SchemaMismatch,
    },
    /// The recording's format major version is not this reader's.
    #[error("{} has recording format {found_major}.{found_minor}; this jamrec reads format {supported_major}.x", path.display())]
    VersionMismatch {
        /// The file.
        path: PathBuf,
        /// Major version found.
        found_major: u32,
        /// Minor version found.
        found_minor: u32,
        /// Major version supported.
        supported_major: u32,
    },
    /// The Rerun SDK failed.
    #[error("rerun: {reason}")]
    Rerun {
        /// What failed.
        reason: String,
    },
}

/// How an MCAP file's channel is not one of jamrec's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SchemaMismatch {
    /// The channel's topic is not one of [`TOPICS`](super::TOPICS).
    #[error("unknown topic {topic:?}")]
    UnknownTopic {
        /// The topic as found.
        topic: String,
    },
    /// A jamrec topic with another schema or message encoding.
    #[error("topic {topic} has schema {schema:?} ({encoding}), expected {expected}")]
    Schema {
        /// The topic.
        topic: String,
        /// The schema name found.
        schema: String,
        /// The message encoding found.
        encoding: String,
        /// The schema name the topic carries.
        expected: &'static str,
    },
}

impl RecordError {
    /// An [`RecordError::Io`] on `path`.
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn messages_are_one_lower_case_line_naming_the_file() {
        let e = RecordError::io("dir/out.jsonl.partial", std::io::Error::other("disk full"));
        assert_eq!(e.to_string(), "i/o error on dir/out.jsonl.partial");
        assert_eq!(
            e.source().map(ToString::to_string).as_deref(),
            Some("disk full")
        );
        let e = RecordError::Exists {
            path: "out.jsonl".into(),
        };
        assert_eq!(
            e.to_string(),
            "out.jsonl already exists; refusing to overwrite it without force"
        );
        let e = RecordError::UnknownTopic {
            topic: "/nope".into(),
        };
        assert_eq!(e.to_string(), "unknown topic \"/nope\"");
        let source = serde_json::from_str::<u8>("x").err();
        let e = RecordError::Json {
            path: "a.jsonl".into(),
            line: 7,
            source: source.expect("bad json"),
        };
        assert_eq!(e.to_string(), "a.jsonl:7: malformed json record");
        assert!(!e.to_string().contains('\n'));
    }
}
