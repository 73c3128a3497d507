//! What several modules of this binary share: the two binaries under test,
//! the test data directory, the MCAP magic and a sink that tees a run.

use std::path::PathBuf;

use jamrec::record::{FanOut, MemorySink, Message, RecordError, Sink};

/// The `jamrec` binary of this build.
pub const JAMREC: &str = env!("CARGO_BIN_EXE_jamrec");

/// The `jamreplay` binary of this build.
pub const JAMREPLAY: &str = env!("CARGO_BIN_EXE_jamreplay");

/// The 8-byte magic that opens and closes every MCAP file.
pub const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// `tests/data/<rel>` of the workspace (hand-made inputs, golden recordings,
/// reference packings).
pub fn data(rel: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data")).join(rel)
}

/// Emits into a fan-out of sinks and keeps a copy in memory; flushes the
/// fan-out when the run flushes.
pub struct Tee<'a>(pub &'a mut FanOut, pub &'a mut MemorySink);

impl Sink for Tee<'_> {
    fn emit(&mut self, m: &Message) -> Result<(), RecordError> {
        self.0.emit(m)?;
        self.1.emit(m)
    }
    fn flush(&mut self) -> Result<(), RecordError> {
        self.0.flush()
    }
}
