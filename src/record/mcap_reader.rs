//! Reading recordings back: a typed reader over MCAP files that checks the
//! format version, uses the summary and chunk index when the file has them,
//! and falls back to a linear scan for a crashed run's file without them,
//! returning every complete message before the damage and saying what was
//! lost.

use std::collections::{BTreeMap, HashSet};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use super::{Message, RecordError, TOPICS};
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
    /// Whether the file had a summary (it was finished cleanly).
    pub indexed: bool,
    /// Whether the stream ends with a `/run/end` message.
    pub has_end: bool,
    /// What was lost, for a damaged or unfinished file (`None` if intact).
    pub damage: Option<String>,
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
pub fn read_recording_filtered(path: &Path, filter: &ReadFilter) -> Result<Recording, RecordError> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::io(path, e))?;
    if bytes.is_empty() {
        return Err(RecordError::Empty {
            path: path.to_owned(),
        });
    }
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecordError::Foreign {
            path: path.to_owned(),
        });
    }
    let mut rec = Recording {
        path: path.to_owned(),
        messages: Vec::new(),
        indexed: false,
        has_end: false,
        damage: None,
        newer_minor: None,
        metadata: BTreeMap::new(),
        decoded: 0,
    };
    let summary = match mcap::Summary::read(&bytes) {
        Ok(Some(s)) => Some(s),
        Ok(None) => None,
        // No footer: a crashed or unfinished file; scan linearly.
        Err(_) => None,
    };
    let accept = |rec: &mut Recording, m: mcap::Message<'_>| -> Result<(), RecordError> {
        let topic = m.channel.topic.as_str();
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or("");
        let Some((_, expected)) = TOPICS.iter().find(|(t, _)| *t == topic) else {
            return Err(RecordError::WrongSchema {
                path: path.to_owned(),
                reason: format!("unknown topic {topic:?}"),
            });
        };
        if schema != *expected || m.channel.message_encoding != "protobuf" {
            return Err(RecordError::WrongSchema {
                path: path.to_owned(),
                reason: format!(
                    "topic {topic} has schema {schema:?} ({}), expected {expected}",
                    m.channel.message_encoding
                ),
            });
        }
        let msg = Message::decode_protobuf(topic, &m.data)?;
        rec.decoded += 1;
        if let Message::Header(h) = &msg {
            let (major, minor) = h.format.as_ref().map_or((0, 0), |f| (f.major, f.minor));
            if major != FORMAT_MAJOR {
                return Err(RecordError::VersionMismatch {
                    path: path.to_owned(),
                    found_major: major,
                    found_minor: minor,
                    supported_major: FORMAT_MAJOR,
                });
            }
            if minor > FORMAT_MINOR {
                rec.newer_minor = Some(minor);
            }
        }
        if matches!(msg, Message::End(_)) {
            rec.has_end = true;
        }
        if filter.wants_topic(topic) && filter.wants_state(&msg) {
            rec.messages.push(msg);
        }
        Ok(())
    };
    if let Some(summary) = summary {
        rec.indexed = true;
        for index in &summary.metadata_indexes {
            if index.name == "jamrec" {
                if let Ok(m) = mcap::read::metadata(&bytes, index) {
                    rec.metadata = m.metadata;
                }
            }
        }
        // Chunks in file order; skip those holding none of the wanted channels
        // (the header's chunk is always read for the version check).
        let wanted: Option<HashSet<u16>> = filter.topics.as_ref().map(|t| {
            summary
                .channels
                .values()
                .filter(|c| c.topic == "/run/header" || t.iter().any(|x| *x == c.topic))
                .map(|c| c.id)
                .collect()
        });
        let mut chunks = summary.chunk_indexes.clone();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        for chunk in &chunks {
            if let Some(w) = &wanted {
                if !chunk.message_index_offsets.keys().any(|id| w.contains(id)) {
                    continue;
                }
            }
            let stream =
                summary
                    .stream_chunk(&bytes, chunk)
                    .map_err(|source| RecordError::Mcap {
                        path: path.to_owned(),
                        source,
                    })?;
            for m in stream {
                match m {
                    Ok(m) => accept(&mut rec, m)?,
                    Err(e) => {
                        rec.damage =
                            Some(format!("chunk at byte {}: {e}", chunk.chunk_start_offset));
                        return Ok(rec);
                    }
                }
            }
        }
        return Ok(rec);
    }
    // Linear scan of a file without summary.
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|source| RecordError::Mcap {
            path: path.to_owned(),
            source,
        })?;
    let mut error = None;
    for m in stream {
        match m {
            Ok(m) => accept(&mut rec, m)?,
            Err(e) => {
                error = Some(e.to_string());
                break;
            }
        }
    }
    rec.damage = Some(match error {
        Some(e) => format!(
            "no summary (unfinished recording); {} complete messages read, the rest is damaged or missing: {e}",
            rec.decoded
        ),
        None => format!(
            "no summary (unfinished recording); {} complete messages read, nothing after them",
            rec.decoded
        ),
    });
    Ok(rec)
}
