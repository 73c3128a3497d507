//! Reading recordings back: a typed reader over MCAP files that checks the
//! format version and returns every complete message before any damage,
//! saying what was lost.
//!
//! No input can crash it: the file is walked by [`super::mcap_scan`] (our
//! own validating parser, not the `mcap` crate's readers; that module says
//! why), which checks every length against the bytes that hold it and every
//! chunk's decompressed size against the limits of [`super::mcap_chunk`]
//! before allocating. A chunk's messages are used only once the whole chunk
//! has decompressed and matched its CRC, each topic's messages must carry
//! the writer's sequence numbers 0, 1, 2, ... in order, and the run end
//! counts only as the last message, so a chunk repeated, moved or left out
//! by the damage ends the messages too: what is returned is a prefix of what
//! was written (given the CRCs, which jamrec's writer always computes).

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use super::damage::Damage;
use super::mcap_format::MAGIC;
use super::mcap_scan::{ChannelInfo, Event, scan};
use super::{Message, RecordError, SchemaMismatch, TOPICS};
use crate::msg::{FORMAT_MAJOR, FORMAT_MINOR};

/// Which messages to return.
#[derive(Clone, Debug, Default)]
pub struct ReadFilter {
    /// Only these topics (all when `None`). The header is always read (it
    /// carries the format version) but returned only if asked for.
    pub topics: Option<Vec<String>>,
    /// Only messages of accepted states in this range (`state_index` of
    /// states, moduli and displacements; `to_state_index` of contact
    /// changes; compression steps by their target index). Header and run end
    /// pass.
    pub states: Option<RangeInclusive<u64>>,
}

impl ReadFilter {
    fn wants_topic(&self, topic: &str) -> bool {
        self.topics
            .as_ref()
            .is_none_or(|t| t.iter().any(|x| x == topic))
    }

    fn wants_state(&self, m: &Message) -> bool {
        let Some(r) = &self.states else { return true };
        match m {
            Message::State(s) => r.contains(&s.state_index),
            Message::Moduli(s) => r.contains(&s.state_index),
            Message::Displacement(s) => r.contains(&s.state_index),
            Message::Change(c) => r.contains(&c.to_state_index),
            Message::Step(s) => r.contains(&u64::from(s.target_index)),
            Message::Header(_) | Message::End(_) => true,
        }
    }
}

/// A recording read back.
#[derive(Clone, Debug)]
pub struct Recording {
    /// The file.
    pub path: PathBuf,
    /// The messages that passed the filter, in file order.
    pub messages: Vec<Message>,
    /// Whether the file ends with a summary section, a footer that agrees
    /// with it and the end magic (it was finished cleanly).
    pub indexed: bool,
    /// Whether the stream ends with a `/run/end` message.
    pub has_end: bool,
    /// What was lost, for a damaged or unfinished file (`None` if intact):
    /// one line saying where reading stopped and why, and how many messages
    /// came before.
    pub damage: Option<String>,
    /// The damage is corruption (a checksum mismatch, a malformed or
    /// misplaced record, a message out of sequence or that does not decode),
    /// not just a file that ends early as a crash leaves it.
    pub corrupt: bool,
    /// Format minor version of the file, when newer than this reader's.
    pub newer_minor: Option<u32>,
    /// The `jamrec` metadata record, when present.
    pub metadata: BTreeMap<String, String>,
    /// Messages decoded in total (before the filter).
    pub decoded: usize,
}

impl Recording {
    /// Complete: finished cleanly, nothing lost, ends with the run end.
    #[must_use]
    pub fn is_complete(&self) -> bool {
        self.indexed && self.damage.is_none() && self.has_end
    }

    /// Damaged: corrupt, or not finished although its name says it is. The
    /// writer renames `<name>.partial` to `<name>` only once the summary is
    /// written, so an unfinished `<name>.partial` is a crash record (not
    /// damaged) while an unfinished `<name>` was cut short afterwards.
    #[must_use]
    pub fn is_damaged(&self) -> bool {
        let crash_record = self
            .path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().ends_with(".partial"));
        self.corrupt || (self.damage.is_some() && !crash_record)
    }

    /// The run header, if it was asked for.
    #[must_use]
    pub fn header(&self) -> Option<&crate::msg::RunHeader> {
        self.messages.iter().find_map(|m| {
            if let Message::Header(h) = m {
                Some(h)
            } else {
                None
            }
        })
    }
}

/// Reads every message of a recording.
pub fn read_recording(path: &Path) -> Result<Recording, RecordError> {
    read_recording_filtered(path, &ReadFilter::default())
}

/// Reads the messages of a recording that pass `filter`.
///
/// A damaged or unfinished file is not an error: it gives the complete
/// messages before the damage, with [`Recording::damage`] saying what was
/// lost. The errors are for files that are not jamrec recordings at all or
/// cannot be read: [`RecordError::Io`], [`RecordError::Empty`],
/// [`RecordError::Foreign`] (no MCAP magic), [`RecordError::WrongSchema`] (a
/// channel that is not one of [`TOPICS`] with its protobuf schema) and
/// [`RecordError::VersionMismatch`] (another format major version).
pub fn read_recording_filtered(path: &Path, filter: &ReadFilter) -> Result<Recording, RecordError> {
    let bytes = read_mcap(path)?;
    read_recording_bytes(path, &bytes, filter)
}

/// Reads the messages that pass `filter` from a recording held in memory,
/// as [`read_recording_filtered`] reads a file; `path` names it (in errors,
/// [`Recording::path`], and for [`Recording::is_damaged`]).
pub fn read_recording_bytes(
    path: &Path,
    bytes: &[u8],
    filter: &ReadFilter,
) -> Result<Recording, RecordError> {
    check_magic(path, bytes)?;
    let mut reader = Reader {
        path,
        filter,
        rec: Recording {
            path: path.to_owned(),
            messages: Vec::new(),
            indexed: false,
            has_end: false,
            damage: None,
            corrupt: false,
            newer_minor: None,
            metadata: BTreeMap::new(),
            decoded: 0,
        },
        next_sequence: HashMap::new(),
        pending_end: None,
        stopped: None,
    };
    let scanned = scan(bytes, &mut |e| reader.event(e))?;
    if let Some(end) = reader.pending_end.take() {
        reader.accept(end);
    }
    let mut rec = reader.rec;
    rec.indexed = scanned.indexed;
    let n = rec.decoded;
    (rec.damage, rec.corrupt) = match (reader.stopped, scanned.damage) {
        (Some(why), _) => (
            Some(format!(
                "corrupt: {why}; {n} complete messages read before it"
            )),
            true,
        ),
        (None, Some(Damage::Unfinished { .. })) => (
            Some(format!(
                "no summary (unfinished recording); {n} complete messages read, nothing after them"
            )),
            false,
        ),
        (None, Some(d)) => (
            Some(format!("{d}; {n} complete messages read before it")),
            d.is_corrupt(),
        ),
        (None, None) => (None, false),
    };
    Ok(rec)
}

/// The file's bytes, read once its first bytes say it is an MCAP file.
fn read_mcap(path: &Path) -> Result<Vec<u8>, RecordError> {
    let io = |e| RecordError::io(path, e);
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    (&mut file)
        .take(MAGIC.len() as u64)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    check_magic(path, &bytes)?;
    file.read_to_end(&mut bytes).map_err(io)?;
    Ok(bytes)
}

/// [`RecordError::Empty`] or [`RecordError::Foreign`] unless `bytes` starts
/// with the MCAP magic.
fn check_magic(path: &Path, bytes: &[u8]) -> Result<(), RecordError> {
    if bytes.is_empty() {
        return Err(RecordError::Empty {
            path: path.to_owned(),
        });
    }
    if !bytes.starts_with(MAGIC) {
        return Err(RecordError::Foreign {
            path: path.to_owned(),
        });
    }
    Ok(())
}

/// Turns the scan's messages into a [`Recording`].
struct Reader<'p> {
    path: &'p Path,
    filter: &'p ReadFilter,
    rec: Recording,
    /// The sequence number each channel's next message must carry.
    next_sequence: HashMap<u16, u32>,
    /// The run end, held until the scan ends: a chunk holding just the run
    /// end (the writer's last) is the only one whose sequence numbers would
    /// fit anywhere, so a run end followed by a message that continues its
    /// topic's sequence was moved there by the damage, and is dropped. (A
    /// message out of sequence after it is the damage; the run end stays.)
    pending_end: Option<Message>,
    /// Why messages stopped being accepted before the scan's own damage.
    stopped: Option<String>,
}

impl Reader<'_> {
    fn event(&mut self, event: Event<'_>) -> Result<(), RecordError> {
        if self.stopped.is_some() {
            return Ok(());
        }
        match event {
            Event::Metadata { name, metadata } => {
                if name == "jamrec" {
                    self.rec.metadata = metadata;
                }
                Ok(())
            }
            Event::Message {
                channel_id,
                channel,
                sequence,
                data,
            } => self.message(channel_id, channel, sequence, data),
        }
    }

    fn message(
        &mut self,
        channel_id: u16,
        channel: &ChannelInfo,
        sequence: u32,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let topic = channel.topic.as_str();
        let wrong = |reason| RecordError::WrongSchema {
            path: self.path.to_owned(),
            reason,
        };
        let Some(&(_, expected)) = TOPICS.iter().find(|(t, _)| *t == topic) else {
            return Err(wrong(SchemaMismatch::UnknownTopic {
                topic: topic.into(),
            }));
        };
        if channel.schema_name != expected || channel.message_encoding != "protobuf" {
            return Err(wrong(SchemaMismatch::Schema {
                topic: topic.into(),
                schema: channel.schema_name.clone(),
                encoding: channel.message_encoding.clone(),
                expected,
            }));
        }
        let next = self.next_sequence.entry(channel_id).or_insert(0);
        if sequence != *next {
            self.stopped = Some(format!(
                "message {sequence} on {topic} out of sequence (expected {next})"
            ));
            return Ok(());
        }
        if self.pending_end.take().is_some() {
            self.stopped = Some(format!("message {sequence} on {topic} after the run end"));
            return Ok(());
        }
        *next = next.saturating_add(1);
        let msg = match Message::decode_protobuf(topic, data) {
            Ok(m) => m,
            Err(e) => {
                let cause =
                    std::error::Error::source(&e).map_or(String::new(), |c| format!(": {c}"));
                self.stopped = Some(format!("message {sequence} on {topic}: {e}{cause}"));
                return Ok(());
            }
        };
        if let Message::Header(h) = &msg {
            let (major, minor) = h.format.as_ref().map_or((0, 0), |f| (f.major, f.minor));
            if major != FORMAT_MAJOR {
                return Err(RecordError::VersionMismatch {
                    path: self.path.to_owned(),
                    found_major: major,
                    found_minor: minor,
                    supported_major: FORMAT_MAJOR,
                });
            }
            if minor > FORMAT_MINOR {
                self.rec.newer_minor = Some(minor);
            }
        }
        if matches!(msg, Message::End(_)) {
            self.pending_end = Some(msg);
        } else {
            self.accept(msg);
        }
        Ok(())
    }

    /// Counts a decoded message and keeps it if the filter wants it.
    fn accept(&mut self, msg: Message) {
        self.rec.decoded += 1;
        if matches!(msg, Message::End(_)) {
            self.rec.has_end = true;
        }
        if self.filter.wants_topic(msg.topic()) && self.filter.wants_state(&msg) {
            self.rec.messages.push(msg);
        }
    }
}
