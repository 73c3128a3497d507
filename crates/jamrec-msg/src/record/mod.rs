//! Recording: every message a run emits goes through one [`Sink`].
//!
//! - [`Message`] wraps the generated [`crate::msg`] types with their topic
//!   ([`TOPICS`]) and their protobuf and JSON encodings.
//! - [`Sink`] is the destination trait; [`FanOut`] feeds several sinks from one
//!   stream, [`MemorySink`] keeps messages for tests and replay, [`NullSink`]
//!   drops them.
//! - [`JsonlSink`] writes JSON Lines, one `{"topic": ..., "message": {...}}`
//!   record per line, into `<path>.partial` until [`Sink::finish`] renames it;
//!   [`read_jsonl`] reads such a file back.
//! - [`McapSink`] writes the MCAP recording (one protobuf channel per topic,
//!   zstd chunks, crash safe); [`read_recording`] reads it back, tolerating
//!   an unfinished file and never crashing on a damaged one (its own MCAP
//!   parser: `mcap_format` for records, `mcap_chunk` for bounded chunk
//!   decompression, `mcap_scan` for the walk through the file).
//! - The Rerun sink lives in `jamrec-view` (`RerunSink`): this crate does
//!   not depend on the Rerun SDK.
//!
//! The sink contract: [`Sink::flush`] at every accepted state makes everything
//! emitted so far durable, so a crash leaves a readable `.partial` record up to
//! the last accepted state; [`Sink::finish`] once at a clean end.

mod damage;
mod error;
mod jsonl;
mod mcap_chunk;
mod mcap_format;
mod mcap_reader;
mod mcap_scan;
mod mcap_sink;
#[cfg(test)]
pub(crate) mod samples;
mod sink;

/// The recorded message, defined in [`crate::msg`]; here too because every
/// sink and reader takes it.
pub use crate::msg::{Message, TOPICS};
pub use error::{RecordError, SchemaMismatch};
pub use jsonl::{JsonlSink, read_jsonl};
pub use mcap_reader::{
    ReadFilter, Recording, read_recording, read_recording_bytes, read_recording_filtered,
};
pub use mcap_sink::{McapOptions, McapSink};
pub use sink::{FanOut, MemorySink, NullSink, Sink};
