//! The MCAP container (<https://mcap.dev/spec>) as jamrec's reader sees it:
//! record framing and the records it reads, parsed from byte slices.
//!
//! Nothing here trusts a length from the file: a record's content length is
//! checked against the bytes left in its buffer (the file, or a decompressed
//! chunk) before it is sliced, every length-prefixed field against the bytes
//! left in its record, and offsets are only ever added when the sum is known
//! to stay inside a buffer that exists. Nothing is allocated from a length.

use std::collections::BTreeMap;

/// The bytes that open and close every MCAP file (major version `0`).
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Every record starts with its opcode (1 byte) and content length (u64 LE).
pub(crate) const RECORD_PREFIX: usize = 9;

/// Record opcodes of the spec; 0x10 and up are other writers' extensions,
/// skipped.
pub(crate) mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// The name of a record type, for messages.
#[must_use]
pub(crate) fn record_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header record",
        op::FOOTER => "footer record",
        op::SCHEMA => "schema record",
        op::CHANNEL => "channel record",
        op::MESSAGE => "message record",
        op::CHUNK => "chunk record",
        op::MESSAGE_INDEX => "message index record",
        op::CHUNK_INDEX => "chunk index record",
        op::ATTACHMENT => "attachment record",
        op::ATTACHMENT_INDEX => "attachment index record",
        op::STATISTICS => "statistics record",
        op::METADATA => "metadata record",
        op::METADATA_INDEX => "metadata index record",
        op::SUMMARY_OFFSET => "summary offset record",
        op::DATA_END => "data end record",
        _ => "record",
    }
}

/// One record, its content inside the buffer it was framed in.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Framed<'a> {
    /// The record type.
    pub opcode: u8,
    /// Where the record (its opcode) starts in the buffer.
    pub at: usize,
    /// Its content.
    pub body: &'a [u8],
}

impl Framed<'_> {
    /// Where the next record starts.
    #[must_use]
    pub(crate) fn end(&self) -> usize {
        self.at + RECORD_PREFIX + self.body.len()
    }
}

/// What [`frame`] found.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Frame<'a> {
    /// A whole record.
    Record(Framed<'a>),
    /// The buffer ends exactly here.
    End,
    /// A record starts here but the buffer ends before it does.
    CutShort {
        /// Its opcode, when that byte is there.
        opcode: Option<u8>,
        /// Bytes the record needs (prefix and content; saturated).
        need: u64,
        /// Bytes left in the buffer.
        have: u64,
    },
}

/// The record starting at `at` in `buf` (`at <= buf.len()`).
#[must_use]
pub(crate) fn frame(buf: &[u8], at: usize) -> Frame<'_> {
    let rest = buf.get(at..).unwrap_or_default();
    if rest.is_empty() {
        return Frame::End;
    }
    let have = rest.len() as u64;
    let Some((prefix, content)) = rest.split_first_chunk::<RECORD_PREFIX>() else {
        return Frame::CutShort {
            opcode: Some(rest[0]),
            need: RECORD_PREFIX as u64,
            have,
        };
    };
    let opcode = prefix[0];
    let mut len = [0; 8];
    len.copy_from_slice(&prefix[1..]);
    let len = u64::from_le_bytes(len);
    if len > content.len() as u64 {
        return Frame::CutShort {
            opcode: Some(opcode),
            need: len.saturating_add(RECORD_PREFIX as u64),
            have,
        };
    }
    Frame::Record(Framed {
        opcode,
        at,
        // `len <= content.len()`, so it fits a usize.
        body: &content[..len as usize],
    })
}

/// A record's content does not hold the fields its type needs.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum Malformed {
    /// A field (or the bytes a length field announces) runs past the record.
    #[error("{record}: {field} needs {need} bytes, {have} remain")]
    Short {
        /// The record type.
        record: &'static str,
        /// The field.
        field: &'static str,
        /// Bytes needed.
        need: u64,
        /// Bytes left in the record.
        have: u64,
    },
    /// A string field is not UTF-8.
    #[error("{record}: {field} is not utf-8")]
    Utf8 {
        /// The record type.
        record: &'static str,
        /// The field.
        field: &'static str,
    },
    /// A map field repeats a key.
    #[error("{record}: {field} repeats the key {key:?}")]
    DuplicateKey {
        /// The record type.
        record: &'static str,
        /// The field.
        field: &'static str,
        /// The repeated key.
        key: String,
    },
}

/// Reads the fields of one record's content, front to back.
struct Fields<'a> {
    rest: &'a [u8],
    record: &'static str,
}

impl<'a> Fields<'a> {
    fn new(body: &'a [u8], opcode: u8) -> Self {
        Self {
            rest: body,
            record: record_name(opcode),
        }
    }

    fn take(&mut self, n: u64, field: &'static str) -> Result<&'a [u8], Malformed> {
        if n > self.rest.len() as u64 {
            return Err(Malformed::Short {
                record: self.record,
                field,
                need: n,
                have: self.rest.len() as u64,
            });
        }
        let (head, tail) = self.rest.split_at(n as usize);
        self.rest = tail;
        Ok(head)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], Malformed> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N as u64, field)?);
        Ok(out)
    }

    fn u16(&mut self, field: &'static str) -> Result<u16, Malformed> {
        self.array(field).map(u16::from_le_bytes)
    }

    fn u32(&mut self, field: &'static str) -> Result<u32, Malformed> {
        self.array(field).map(u32::from_le_bytes)
    }

    fn u64(&mut self, field: &'static str) -> Result<u64, Malformed> {
        self.array(field).map(u64::from_le_bytes)
    }

    /// `uint32` length, then that many bytes.
    fn bytes32(&mut self, field: &'static str) -> Result<&'a [u8], Malformed> {
        let n = self.u32(field)?;
        self.take(u64::from(n), field)
    }

    /// `uint64` length, then that many bytes.
    fn bytes64(&mut self, field: &'static str) -> Result<&'a [u8], Malformed> {
        let n = self.u64(field)?;
        self.take(n, field)
    }

    /// `uint32` length, then that many bytes of UTF-8.
    fn string(&mut self, field: &'static str) -> Result<&'a str, Malformed> {
        let b = self.bytes32(field)?;
        std::str::from_utf8(b).map_err(|_| Malformed::Utf8 {
            record: self.record,
            field,
        })
    }

    /// `uint32` byte length, then string key and value pairs filling it.
    fn string_map(&mut self, field: &'static str) -> Result<BTreeMap<String, String>, Malformed> {
        let mut inner = Fields {
            rest: self.bytes32(field)?,
            record: self.record,
        };
        let mut map = BTreeMap::new();
        while !inner.rest.is_empty() {
            let k = inner.string(field)?;
            let v = inner.string(field)?;
            if map.insert(k.to_owned(), v.to_owned()).is_some() {
                return Err(Malformed::DuplicateKey {
                    record: self.record,
                    field,
                    key: k.to_owned(),
                });
            }
        }
        Ok(map)
    }
}

/// The Header record (profile and library strings).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Header<'a> {
    /// The profile (`""` for jamrec).
    pub profile: &'a str,
    /// The writing library.
    pub library: &'a str,
}

impl<'a> Header<'a> {
    pub(crate) fn parse(body: &'a [u8]) -> Result<Self, Malformed> {
        let mut f = Fields::new(body, op::HEADER);
        Ok(Self {
            profile: f.string("profile")?,
            library: f.string("library")?,
        })
    }
}

/// A Schema record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Schema<'a> {
    /// Its id (0 is reserved for "no schema").
    pub id: u16,
    /// The type name, e.g. `jamrec.v1.RunHeader`.
    pub name: &'a str,
    /// `protobuf` for jamrec.
    pub encoding: &'a str,
    /// The schema itself (a `FileDescriptorSet` for protobuf).
    pub data: &'a [u8],
}

impl<'a> Schema<'a> {
    pub(crate) fn parse(body: &'a [u8]) -> Result<Self, Malformed> {
        let mut f = Fields::new(body, op::SCHEMA);
        Ok(Self {
            id: f.u16("id")?,
            name: f.string("name")?,
            encoding: f.string("encoding")?,
            data: f.bytes32("data")?,
        })
    }
}

/// A Channel record (its metadata map is checked and dropped).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Channel<'a> {
    /// Its id, referenced by messages.
    pub id: u16,
    /// Its schema (0: none).
    pub schema_id: u16,
    /// The topic, e.g. `/run/header`.
    pub topic: &'a str,
    /// `protobuf` for jamrec.
    pub message_encoding: &'a str,
}

impl<'a> Channel<'a> {
    pub(crate) fn parse(body: &'a [u8]) -> Result<Self, Malformed> {
        let mut f = Fields::new(body, op::CHANNEL);
        let c = Self {
            id: f.u16("id")?,
            schema_id: f.u16("schema_id")?,
            topic: f.string("topic")?,
            message_encoding: f.string("message_encoding")?,
        };
        f.string_map("metadata")?;
        Ok(c)
    }
}

/// A Message record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct McapMessage<'a> {
    /// The channel it was published on.
    pub channel_id: u16,
    /// The writer's per-channel counter.
    pub sequence: u32,
    /// The simulation clock for jamrec.
    pub log_time: u64,
    /// The payload (the rest of the record).
    pub data: &'a [u8],
}

impl<'a> McapMessage<'a> {
    pub(crate) fn parse(body: &'a [u8]) -> Result<Self, Malformed> {
        let mut f = Fields::new(body, op::MESSAGE);
        let channel_id = f.u16("channel_id")?;
        let sequence = f.u32("sequence")?;
        let log_time = f.u64("log_time")?;
        f.u64("publish_time")?;
        Ok(Self {
            channel_id,
            sequence,
            log_time,
            data: f.rest,
        })
    }
}

/// A Chunk record: records, possibly compressed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Chunk<'a> {
    /// Size of `records` once decompressed (as the file says).
    pub uncompressed_size: u64,
    /// CRC-32 of the decompressed records (0: not computed).
    pub uncompressed_crc: u32,
    /// `""` (none), `zstd` or `lz4`.
    pub compression: &'a str,
    /// The (compressed) records.
    pub records: &'a [u8],
}

impl<'a> Chunk<'a> {
    /// Parses the chunk's fields; bytes after `records` (padding some
    /// compressors leave) are allowed and ignored, as the spec's reference
    /// readers do.
    pub(crate) fn parse(body: &'a [u8]) -> Result<Self, Malformed> {
        let mut f = Fields::new(body, op::CHUNK);
        f.u64("message_start_time")?;
        f.u64("message_end_time")?;
        Ok(Self {
            uncompressed_size: f.u64("uncompressed_size")?,
            uncompressed_crc: f.u32("uncompressed_crc")?,
            compression: f.string("compression")?,
            records: f.bytes64("records")?,
        })
    }
}

/// A Metadata record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Metadata<'a> {
    /// Its name (`jamrec` for ours).
    pub name: &'a str,
    /// Its key-value pairs.
    pub metadata: BTreeMap<String, String>,
}

impl<'a> Metadata<'a> {
    pub(crate) fn parse(body: &'a [u8]) -> Result<Self, Malformed> {
        let mut f = Fields::new(body, op::METADATA);
        Ok(Self {
            name: f.string("name")?,
            metadata: f.string_map("metadata")?,
        })
    }
}

/// The DataEnd record's CRC-32 of the data section (from the leading magic
/// up to this record; 0: not computed).
pub(crate) fn data_end_crc(body: &[u8]) -> Result<u32, Malformed> {
    Fields::new(body, op::DATA_END).u32("data_section_crc")
}

/// The Footer record.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Footer {
    /// Where the summary section starts (0: none).
    pub summary_start: u64,
    /// Where the summary offset section starts (0: none).
    pub summary_offset_start: u64,
    /// CRC-32 from the summary start through this record's
    /// `summary_offset_start` field (0: not computed).
    pub summary_crc: u32,
}

/// Bytes of a footer record covered by its own CRC: opcode, length and the
/// two offsets.
pub(crate) const FOOTER_CRC_PREFIX: usize = RECORD_PREFIX + 16;

impl Footer {
    pub(crate) fn parse(body: &[u8]) -> Result<Self, Malformed> {
        let mut f = Fields::new(body, op::FOOTER);
        Ok(Self {
            summary_start: f.u64("summary_start")?,
            summary_offset_start: f.u64("summary_offset_start")?,
            summary_crc: f.u32("summary_crc")?,
        })
    }
}

/// A record's bytes: opcode, length, content (for tests).
#[cfg(test)]
pub(crate) fn record_bytes(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut v = vec![opcode];
    v.extend_from_slice(&(body.len() as u64).to_le_bytes());
    v.extend_from_slice(body);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framing_checks_lengths_against_the_buffer() {
        let mut buf = record_bytes(op::DATA_END, &7u32.to_le_bytes());
        match frame(&buf, 0) {
            Frame::Record(r) => {
                assert_eq!(
                    (r.opcode, r.at, r.body, r.end()),
                    (0x0F, 0, &[7, 0, 0, 0][..], 13)
                );
                assert!(matches!(frame(&buf, r.end()), Frame::End));
            }
            other => panic!("{other:?}"),
        }
        // A length that is larger than what is left, up to u64::MAX.
        for len in [5u64, 1 << 40, u64::MAX] {
            buf[1..9].copy_from_slice(&len.to_le_bytes());
            match frame(&buf, 0) {
                Frame::CutShort { opcode, need, have } => {
                    assert_eq!(opcode, Some(0x0F));
                    assert_eq!(need, len.saturating_add(9));
                    assert_eq!(have, 13);
                }
                other => panic!("{other:?}"),
            }
        }
        // Fewer bytes than a prefix.
        assert!(matches!(
            frame(&buf[..4], 0),
            Frame::CutShort {
                need: 9,
                have: 4,
                ..
            }
        ));
    }

    #[test]
    fn length_prefixed_fields_cannot_reach_past_their_record() {
        let mut body = Vec::new();
        body.extend_from_slice(&3u16.to_le_bytes());
        body.extend_from_slice(&u32::MAX.to_le_bytes()); // name length
        body.extend_from_slice(b"abc");
        assert_eq!(
            Schema::parse(&body),
            Err(Malformed::Short {
                record: "schema record",
                field: "name",
                need: u64::from(u32::MAX),
                have: 3
            })
        );
        let mut chunk = vec![0; 24];
        chunk.extend_from_slice(&0u32.to_le_bytes());
        chunk.extend_from_slice(&4u32.to_le_bytes());
        chunk.extend_from_slice(b"zstd");
        chunk.extend_from_slice(&u64::MAX.to_le_bytes());
        chunk.extend_from_slice(b"xyz");
        assert!(matches!(
            Chunk::parse(&chunk),
            Err(Malformed::Short {
                field: "records",
                need: u64::MAX,
                have: 3,
                ..
            })
        ));
    }

    #[test]
    fn maps_are_read_inside_their_byte_length_and_keys_are_unique() {
        let pair = |k: &str, v: &str| {
            let mut b = Vec::new();
            for s in [k, v] {
                b.extend_from_slice(&(s.len() as u32).to_le_bytes());
                b.extend_from_slice(s.as_bytes());
            }
            b
        };
        let mut map = pair("n", "16");
        map.extend(pair("dim", "2"));
        let mut body = Vec::new();
        body.extend_from_slice(&6u32.to_le_bytes());
        body.extend_from_slice(b"jamrec");
        body.extend_from_slice(&(map.len() as u32).to_le_bytes());
        body.extend_from_slice(&map);
        let m = Metadata::parse(&body).expect("metadata");
        assert_eq!(m.name, "jamrec");
        assert_eq!(m.metadata.get("dim").map(String::as_str), Some("2"));
        assert_eq!(m.metadata.len(), 2);
        let mut dup = body.clone();
        dup.truncate(10);
        let twice = [pair("n", "1"), pair("n", "2")].concat();
        dup.extend_from_slice(&(twice.len() as u32).to_le_bytes());
        dup.extend_from_slice(&twice);
        assert!(matches!(
            Metadata::parse(&dup),
            Err(Malformed::DuplicateKey { .. })
        ));
        // A pair cut by the map's byte length.
        let mut cut = body[..10].to_vec();
        cut.extend_from_slice(&5u32.to_le_bytes());
        cut.extend_from_slice(&map);
        assert!(matches!(
            Metadata::parse(&cut),
            Err(Malformed::Short { .. })
        ));
    }
}
