//! One pass over an MCAP file, front to back: the data section's records
//! (chunks decompressed and checked whole before any of their messages is
//! handed out), then the summary section's framing, the footer and the end
//! magic. The first damage stops the messages; the framing is still followed
//! to the footer when it can be, so a finished file with a bad chunk is
//! still known to be indexed.
//!
//! This replaces the `mcap` crate's readers (0.25) for reading recordings:
//! `Summary::stream_chunk` and `ChunkReader` impose no record-length limit
//! inside a chunk and size their buffers from the chunk's
//! `uncompressed_size` and record lengths as the file states them (a large
//! value aborts the process with a failed allocation or a capacity
//! overflow), and `stream_chunk` adds the index's offset and length without
//! checking for overflow. Here every length is checked against the bytes
//! that hold it ([`super::mcap_format`]) and chunk sizes against the limits
//! of [`super::mcap_chunk`].

use std::collections::hash_map::Entry;
use std::collections::{BTreeMap, HashMap};

use super::damage::Damage;
use super::mcap_chunk::ChunkDecoder;
use super::mcap_format::{
    Channel, Chunk, FOOTER_CRC_PREFIX, Footer, Frame, Framed, Header, MAGIC, Malformed,
    McapMessage, Metadata, Schema, data_end_crc, frame, op, record_name,
};

/// A channel as the file declares it, with its schema's name and encoding
/// (empty without a schema).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct ChannelInfo {
    /// The topic.
    pub topic: String,
    /// How its messages are encoded.
    pub message_encoding: String,
    /// Its schema id (0: none).
    pub schema_id: u16,
    /// The schema's name.
    pub schema_name: String,
    /// The schema's encoding.
    pub schema_encoding: String,
}

/// What the scan hands out, in file order.
#[derive(Debug)]
pub(crate) enum Event<'a> {
    /// A message (its chunk, if any, checked whole).
    Message {
        /// Its channel id.
        channel_id: u16,
        /// Its channel.
        channel: &'a ChannelInfo,
        /// The writer's per-channel counter.
        sequence: u32,
        /// Its payload.
        data: &'a [u8],
    },
    /// A metadata record of the data section.
    Metadata {
        /// Its name.
        name: &'a str,
        /// Its pairs.
        metadata: BTreeMap<String, String>,
    },
}

/// How the file ends.
#[derive(Debug, PartialEq, Eq)]
pub(crate) struct Scanned {
    /// The data section is followed by a summary section, a footer whose
    /// offsets and CRC agree, and the end magic.
    pub indexed: bool,
    /// The first damage found (`None`: the file is whole).
    pub damage: Option<Damage>,
}

/// Scans `bytes` (a whole file that starts with [`MAGIC`]), handing every
/// message and metadata record before the first damage to `visit`. An error
/// of `visit` ends the scan with that error.
pub(crate) fn scan<E>(
    bytes: &[u8],
    visit: &mut dyn FnMut(Event<'_>) -> Result<(), E>,
) -> Result<Scanned, E> {
    let mut walk = Walk {
        bytes,
        schemas: HashMap::new(),
        channels: HashMap::new(),
        decoder: ChunkDecoder::default(),
        damage: None,
        visit,
    };
    let indexed = walk.file()?;
    Ok(Scanned {
        indexed,
        damage: walk.damage,
    })
}

/// A schema as first declared: name, encoding and CRC of its data (a
/// repeated declaration must be identical).
type SchemaInfo = (String, String, u32);

/// A record of the data section that carries messages or their channels.
enum Item<'a> {
    Schema(Schema<'a>),
    Channel(Channel<'a>),
    Message(McapMessage<'a>),
}

struct Walk<'f, 'v, E> {
    bytes: &'f [u8],
    schemas: HashMap<u16, SchemaInfo>,
    channels: HashMap<u16, ChannelInfo>,
    decoder: ChunkDecoder,
    damage: Option<Damage>,
    visit: &'v mut dyn FnMut(Event<'_>) -> Result<(), E>,
}

impl<'f, E> Walk<'f, '_, E> {
    /// Keeps the first damage only.
    fn damaged(&mut self, d: Damage) {
        self.damage.get_or_insert(d);
    }

    fn malformed(&mut self, at: usize, m: &Malformed) {
        self.damaged(Damage::corrupt(at, m.to_string()));
    }

    /// The next record of the file at `at`, or `None` (damage recorded) at
    /// the end of the file, in the data section or after it.
    fn next(&mut self, at: usize, in_data: bool) -> Option<Framed<'f>> {
        let bytes = self.bytes;
        match frame(bytes, at) {
            Frame::Record(r) => Some(r),
            Frame::End => {
                self.damaged(if in_data {
                    Damage::Unfinished { at: at as u64 }
                } else {
                    Damage::CutShort {
                        record: "footer record",
                        at: at as u64,
                        need: (FOOTER_CRC_PREFIX + 4 + MAGIC.len()) as u64,
                        have: 0,
                    }
                });
                None
            }
            Frame::CutShort { opcode, need, have } => {
                self.damaged(Damage::CutShort {
                    record: opcode.map_or("record", record_name),
                    at: at as u64,
                    need,
                    have,
                });
                None
            }
        }
    }

    /// The whole file; whether it is indexed.
    fn file(&mut self) -> Result<bool, E> {
        if !self.bytes.starts_with(MAGIC) {
            self.damaged(Damage::corrupt(0, "no mcap magic"));
            return Ok(false);
        }
        let Some(header) = self.next(MAGIC.len(), true) else {
            return Ok(false);
        };
        let mut at = header.end();
        if header.opcode != op::HEADER {
            let why = format!("the first record is a {}", record_name(header.opcode));
            self.damaged(Damage::corrupt(header.at, why));
        } else if let Err(m) = Header::parse(header.body) {
            self.malformed(header.at, &m);
        }
        // The data section, up to its DataEnd record.
        loop {
            let Some(r) = self.next(at, true) else {
                return Ok(false);
            };
            at = r.end();
            match r.opcode {
                op::DATA_END => {
                    self.data_end(r);
                    break;
                }
                _ if self.damage.is_some() => {}
                op::SCHEMA | op::CHANNEL | op::MESSAGE => match item(r.opcode, r.body) {
                    Ok(i) => self.items(r.at, vec![i])?,
                    Err(m) => self.malformed(r.at, &m),
                },
                op::CHUNK => self.chunk(r.at, r.body)?,
                op::METADATA => match Metadata::parse(r.body) {
                    Ok(m) => (self.visit)(Event::Metadata {
                        name: m.name,
                        metadata: m.metadata,
                    })?,
                    Err(m) => self.malformed(r.at, &m),
                },
                op::MESSAGE_INDEX | op::ATTACHMENT => {}
                op::HEADER
                | op::FOOTER
                | op::CHUNK_INDEX
                | op::ATTACHMENT_INDEX
                | op::STATISTICS
                | op::METADATA_INDEX
                | op::SUMMARY_OFFSET => {
                    let why = format!("a {} in the data section", record_name(r.opcode));
                    self.damaged(Damage::corrupt(r.at, why));
                }
                _ => {} // another writer's extension
            }
        }
        Ok(self.summary(at))
    }

    /// Checks the data section's CRC.
    fn data_end(&mut self, r: Framed<'_>) {
        match data_end_crc(r.body) {
            Err(m) => self.malformed(r.at, &m),
            Ok(0) => {}
            Ok(saved) => {
                let computed = crc32fast::hash(&self.bytes[..r.at]);
                if computed != saved {
                    let why = format!("data section crc {saved:#010x}, computed {computed:#010x}");
                    self.damaged(Damage::corrupt(r.at, why));
                }
            }
        }
    }

    /// The summary section from `start` (its records framed, not read), the
    /// footer and the end magic; whether they make the file indexed.
    fn summary(&mut self, start: usize) -> bool {
        let mut at = start;
        let footer = loop {
            let Some(r) = self.next(at, false) else {
                return false;
            };
            at = r.end();
            match r.opcode {
                op::FOOTER => break r,
                op::HEADER
                | op::MESSAGE
                | op::CHUNK
                | op::MESSAGE_INDEX
                | op::ATTACHMENT
                | op::METADATA
                | op::DATA_END => {
                    let why = format!("a {} in the summary section", record_name(r.opcode));
                    self.damaged(Damage::corrupt(r.at, why));
                    return false;
                }
                _ => {}
            }
        };
        let f = match Footer::parse(footer.body) {
            Ok(f) => f,
            Err(m) => {
                self.malformed(footer.at, &m);
                return false;
            }
        };
        if let Err(why) = footer_agrees(self.bytes, &f, start, footer.at) {
            self.damaged(Damage::corrupt(footer.at, why));
            return false;
        }
        if !self.end_magic(footer.end()) {
            return false;
        }
        if f.summary_start == 0 {
            self.damaged(Damage::NoSummary {
                at: footer.at as u64,
            });
            return false;
        }
        true
    }

    /// Whether exactly the end magic follows the footer.
    fn end_magic(&mut self, at: usize) -> bool {
        let rest = &self.bytes[at..];
        if rest == MAGIC {
            return true;
        }
        self.damaged(if rest.len() < MAGIC.len() && MAGIC.starts_with(rest) {
            Damage::CutShort {
                record: "end magic",
                at: at as u64,
                need: MAGIC.len() as u64,
                have: rest.len() as u64,
            }
        } else if rest.starts_with(MAGIC) {
            let extra = rest.len() - MAGIC.len();
            Damage::corrupt(at, format!("{extra} bytes after the end magic"))
        } else {
            Damage::corrupt(at, "no end magic after the footer")
        });
        false
    }

    /// A chunk record at `at`: decompressed, checked, its records parsed and
    /// their channels resolved before any message is handed out.
    fn chunk(&mut self, at: usize, body: &[u8]) -> Result<(), E> {
        let chunk = match Chunk::parse(body) {
            Ok(c) => c,
            Err(m) => {
                self.malformed(at, &m);
                return Ok(());
            }
        };
        let records = match self.decoder.records(&chunk) {
            Ok(r) => r,
            Err(why) => {
                self.damaged(Damage::corrupt(at, why));
                return Ok(());
            }
        };
        let mut items = Vec::new();
        let mut inner = 0;
        loop {
            let r = match frame(&records, inner) {
                Frame::End => break,
                Frame::Record(r) => r,
                Frame::CutShort { need, have, .. } => {
                    let why = format!(
                        "the record at offset {inner} of the chunk needs {need} bytes, {have} remain"
                    );
                    self.damaged(Damage::corrupt(at, why));
                    return Ok(());
                }
            };
            inner = r.end();
            match r.opcode {
                op::SCHEMA | op::CHANNEL | op::MESSAGE => match item(r.opcode, r.body) {
                    Ok(i) => items.push(i),
                    Err(m) => {
                        let why = format!("at offset {} of the chunk: {m}", r.at);
                        self.damaged(Damage::corrupt(at, why));
                        return Ok(());
                    }
                },
                opcode @ op::HEADER..=op::DATA_END => {
                    let why = format!("a {} inside a chunk", record_name(opcode));
                    self.damaged(Damage::corrupt(at, why));
                    return Ok(());
                }
                _ => {}
            }
        }
        self.items(at, items)
    }

    /// Declares the schemas and channels among `items` and, if all agree,
    /// hands out their messages.
    fn items(&mut self, at: usize, items: Vec<Item<'_>>) -> Result<(), E> {
        for i in &items {
            if let Err(why) = self.declare(i) {
                self.damaged(Damage::corrupt(at, why));
                return Ok(());
            }
        }
        for i in &items {
            if let Item::Message(m) = i {
                let channel = &self.channels[&m.channel_id];
                (self.visit)(Event::Message {
                    channel_id: m.channel_id,
                    channel,
                    sequence: m.sequence,
                    data: m.data,
                })?;
            }
        }
        Ok(())
    }

    /// Registers a schema or channel; checks a message's channel exists.
    fn declare(&mut self, item: &Item<'_>) -> Result<(), String> {
        match item {
            Item::Schema(s) => {
                if s.id == 0 {
                    return Err(format!("schema {:?} has the reserved id 0", s.name));
                }
                let info = (
                    s.name.to_owned(),
                    s.encoding.to_owned(),
                    crc32fast::hash(s.data),
                );
                declare_once(&mut self.schemas, s.id, info, "schema")
            }
            Item::Channel(c) => {
                let (schema_name, schema_encoding) = match c.schema_id {
                    0 => (String::new(), String::new()),
                    id => match self.schemas.get(&id) {
                        Some((name, encoding, _)) => (name.clone(), encoding.clone()),
                        None => {
                            return Err(format!(
                                "channel {} ({:?}) refers to undeclared schema {id}",
                                c.id, c.topic
                            ));
                        }
                    },
                };
                let info = ChannelInfo {
                    topic: c.topic.to_owned(),
                    message_encoding: c.message_encoding.to_owned(),
                    schema_id: c.schema_id,
                    schema_name,
                    schema_encoding,
                };
                declare_once(&mut self.channels, c.id, info, "channel")
            }
            Item::Message(m) if !self.channels.contains_key(&m.channel_id) => Err(format!(
                "message {} is on undeclared channel {}",
                m.sequence, m.channel_id
            )),
            Item::Message(_) => Ok(()),
        }
    }
}

/// Declares `id` as `info`; a repeated declaration must be identical.
fn declare_once<V: PartialEq>(
    map: &mut HashMap<u16, V>,
    id: u16,
    info: V,
    what: &str,
) -> Result<(), String> {
    match map.entry(id) {
        Entry::Occupied(e) if *e.get() != info => {
            Err(format!("{what} {id} is declared twice, differently"))
        }
        Entry::Occupied(_) => Ok(()),
        Entry::Vacant(e) => {
            e.insert(info);
            Ok(())
        }
    }
}

/// A schema, channel or message record.
fn item(opcode: u8, body: &[u8]) -> Result<Item<'_>, Malformed> {
    Ok(match opcode {
        op::SCHEMA => Item::Schema(Schema::parse(body)?),
        op::CHANNEL => Item::Channel(Channel::parse(body)?),
        _ => Item::Message(McapMessage::parse(body)?),
    })
}

/// Whether the footer at `at` agrees with a summary section starting at
/// `start` (right after the DataEnd record).
fn footer_agrees(bytes: &[u8], f: &Footer, start: usize, at: usize) -> Result<(), String> {
    let (start64, at64) = (start as u64, at as u64);
    if f.summary_start != 0 && f.summary_start != start64 {
        return Err(format!(
            "footer puts the summary at byte {}, it starts at {start}",
            f.summary_start
        ));
    }
    if f.summary_start == 0 && start != at {
        return Err(format!(
            "footer says there is no summary, but {} bytes of it precede the footer",
            at - start
        ));
    }
    let lower = if f.summary_start == 0 { at64 } else { start64 };
    if f.summary_offset_start != 0 && !(lower..=at64).contains(&f.summary_offset_start) {
        return Err(format!(
            "footer puts the summary offsets at byte {}, outside {lower}..{at}",
            f.summary_offset_start
        ));
    }
    if f.summary_crc != 0 {
        // The footer record is whole, so its first 25 bytes exist.
        let computed = crc32fast::hash(&bytes[start..at + FOOTER_CRC_PREFIX]);
        if computed != f.summary_crc {
            return Err(format!(
                "summary crc {:#010x}, computed {computed:#010x}",
                f.summary_crc
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::mcap_format::record_bytes as rec;
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    fn schema(id: u16, name: &str) -> Vec<u8> {
        let body = [
            &id.to_le_bytes()[..],
            &string(name),
            &string("protobuf"),
            &string(""),
        ]
        .concat();
        rec(op::SCHEMA, &body)
    }

    fn channel(id: u16, schema_id: u16, topic: &str) -> Vec<u8> {
        let body = [
            &id.to_le_bytes()[..],
            &schema_id.to_le_bytes(),
            &string(topic),
            &string("protobuf"),
            &0u32.to_le_bytes(),
        ]
        .concat();
        rec(op::CHANNEL, &body)
    }

    fn message(channel_id: u16, sequence: u32, data: &[u8]) -> Vec<u8> {
        let body = [
            &channel_id.to_le_bytes()[..],
            &sequence.to_le_bytes(),
            &7u64.to_le_bytes(),
            &0u64.to_le_bytes(),
            data,
        ]
        .concat();
        rec(op::MESSAGE, &body)
    }

    fn chunk(inner: &[u8], zstd: bool) -> Vec<u8> {
        let (compression, data) = if zstd {
            ("zstd", zstd::bulk::compress(inner, 3).expect("compress"))
        } else {
            ("", inner.to_vec())
        };
        let body = [
            &[0u8; 16][..],
            &(inner.len() as u64).to_le_bytes(),
            &crc32fast::hash(inner).to_le_bytes(),
            &string(compression),
            &(data.len() as u64).to_le_bytes(),
            &data,
        ]
        .concat();
        rec(op::CHUNK, &body)
    }

    /// Magic, header, `records`, and when `finished` the data end, an empty
    /// summary, the footer (offsets and CRCs right) and the end magic.
    fn file(records: &[Vec<u8>], finished: bool) -> Vec<u8> {
        let mut f = MAGIC.to_vec();
        f.extend(rec(op::HEADER, &[string(""), string("test")].concat()));
        for r in records {
            f.extend_from_slice(r);
        }
        if finished {
            let crc = crc32fast::hash(&f);
            f.extend(rec(op::DATA_END, &crc.to_le_bytes()));
            let start = f.len() as u64;
            let mut footer = rec(op::FOOTER, &[start.to_le_bytes(), [0; 8]].concat());
            footer.truncate(FOOTER_CRC_PREFIX);
            footer[1..9].copy_from_slice(&20u64.to_le_bytes());
            f.extend_from_slice(&footer);
            let crc = crc32fast::hash(&f[start as usize..]);
            f.extend_from_slice(&crc.to_le_bytes());
            f.extend_from_slice(MAGIC);
        }
        f
    }

    /// The messages (topic, sequence, data) and the outcome of a scan.
    fn run(bytes: &[u8]) -> (Vec<(String, u32, Vec<u8>)>, Scanned) {
        let mut got = Vec::new();
        let scanned = scan::<()>(bytes, &mut |e| {
            if let Event::Message {
                channel,
                sequence,
                data,
                ..
            } = e
            {
                got.push((channel.topic.clone(), sequence, data.to_vec()));
            }
            Ok(())
        })
        .expect("no visitor error");
        (got, scanned)
    }

    fn declared() -> Vec<u8> {
        [
            schema(1, "jamrec.v1.RunHeader"),
            channel(3, 1, "/run/header"),
        ]
        .concat()
    }

    #[test]
    fn a_finished_file_is_indexed_and_an_unfinished_one_is_not() {
        let records = [
            chunk(&[declared(), message(3, 0, b"a")].concat(), true),
            chunk(&message(3, 1, b"b"), false),
        ];
        let whole = file(&records, true);
        let (got, s) = run(&whole);
        assert_eq!(
            s,
            Scanned {
                indexed: true,
                damage: None
            }
        );
        assert_eq!(
            got,
            [
                ("/run/header".to_string(), 0, b"a".to_vec()),
                ("/run/header".into(), 1, b"b".to_vec())
            ]
        );
        let unfinished = file(&records, false);
        let (got, s) = run(&unfinished);
        assert_eq!(got.len(), 2);
        assert_eq!(
            s.damage,
            Some(Damage::Unfinished {
                at: unfinished.len() as u64
            })
        );
        assert!(!s.indexed);
        // Cut inside the second chunk: the first one's message only.
        let cut = &unfinished[..unfinished.len() - 3];
        let (got, s) = run(cut);
        assert_eq!(got.len(), 1);
        assert!(
            matches!(
                s.damage,
                Some(Damage::CutShort {
                    record: "chunk record",
                    ..
                })
            ),
            "{s:?}"
        );
    }

    /// The lengths that made the `mcap` crate abort (a failed allocation of
    /// about 2^62 bytes) or panic (capacity overflow) are corruption here.
    #[test]
    fn huge_record_lengths_inside_a_chunk_are_corruption() {
        for len in [1u64 << 62, 1 << 63, u64::MAX, u64::MAX - 8] {
            for zstd in [true, false] {
                let mut bad = message(3, 1, b"b");
                bad[1..9].copy_from_slice(&len.to_le_bytes());
                let records = [
                    chunk(&[declared(), message(3, 0, b"a")].concat(), true),
                    chunk(&bad, zstd),
                ];
                let bytes = file(&records, true);
                let (got, s) = run(&bytes);
                assert_eq!(got.len(), 1, "{len} {zstd}");
                let at = (MAGIC.len() + 9 + 8 + 4 + records[0].len()) as u64;
                match s.damage {
                    Some(Damage::Corrupt { at: a, why }) => {
                        assert_eq!(a, at);
                        assert!(why.contains("offset 0 of the chunk"), "{why}");
                    }
                    other => panic!("{other:?}"),
                }
                // The framing around the chunk is whole: still indexed.
                assert!(s.indexed);
            }
        }
    }

    #[test]
    fn a_chunk_that_fails_its_crc_or_claims_too_much_gives_none_of_its_messages() {
        let good = chunk(&[declared(), message(3, 0, b"hello")].concat(), true);
        let mut crc = good.clone();
        crc[9 + 24] ^= 1;
        let mut size = good.clone();
        size[9 + 16..9 + 24].copy_from_slice(&(1u64 << 40).to_le_bytes());
        for (bad, needle) in [(crc, "chunk crc"), (size, "claims 1099511627776 bytes")] {
            let (got, s) = run(&file(&[bad], true));
            assert!(got.is_empty());
            match s.damage {
                Some(Damage::Corrupt { why, .. }) => assert!(why.contains(needle), "{why}"),
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn undeclared_or_conflicting_channels_and_misplaced_records_are_corruption() {
        let cases = [
            (
                vec![chunk(&message(9, 0, b"x"), false)],
                "undeclared channel 9",
            ),
            (
                vec![chunk(
                    &[declared(), channel(3, 1, "/other")].concat(),
                    false,
                )],
                "channel 3 is declared twice",
            ),
            (
                vec![chunk(&channel(4, 2, "/x"), false)],
                "undeclared schema 2",
            ),
            (
                vec![rec(op::FOOTER, &[0; 20])],
                "a footer record in the data section",
            ),
            (
                vec![chunk(&rec(op::CHUNK, &[]), false)],
                "a chunk record inside a chunk",
            ),
        ];
        for (records, needle) in cases {
            let (got, s) = run(&file(&records, true));
            assert!(got.is_empty(), "{needle}");
            match s.damage {
                Some(Damage::Corrupt { why, .. }) => assert!(why.contains(needle), "{why}"),
                other => panic!("{needle}: {other:?}"),
            }
        }
    }

    #[test]
    fn the_footer_and_end_magic_must_agree_with_the_file() {
        let whole = file(
            &[chunk(&[declared(), message(3, 0, b"a")].concat(), true)],
            true,
        );
        let footer_at = whole.len() - MAGIC.len() - 29;
        // Footer offsets, up to values whose sum with anything would wrap.
        for (field, value, needle) in [
            (9, u64::MAX - 20, "puts the summary at byte"),
            (17, u64::MAX, "summary offsets"),
            (9, 0, "footer says there is no summary"),
        ] {
            let mut b = whole.clone();
            b[footer_at + field..footer_at + field + 8].copy_from_slice(&value.to_le_bytes());
            let (got, s) = run(&b);
            assert_eq!(got.len(), 1);
            assert!(!s.indexed);
            let d = s.damage.expect("damage").to_string();
            assert!(d.contains(needle) || d.contains("summary crc"), "{d}");
        }
        let mut extra = whole.clone();
        extra.extend_from_slice(b"xyz");
        let (_, s) = run(&extra);
        assert_eq!(
            s.damage.map(|d| d.to_string()),
            Some(format!(
                "corrupt at byte {}: 3 bytes after the end magic",
                whole.len() - 8
            ))
        );
        let (_, s) = run(&whole[..whole.len() - 2]);
        assert!(matches!(
            s.damage,
            Some(Damage::CutShort {
                record: "end magic",
                need: 8,
                have: 6,
                ..
            })
        ));
        // A flipped byte in the data section fails the data end's CRC.
        let mut flip = whole.clone();
        flip[26] ^= 0x20; // "test" -> "tEst" in the header record
        let (got, s) = run(&flip);
        assert_eq!(got.len(), 1);
        assert!(
            s.damage
                .expect("damage")
                .to_string()
                .contains("data section crc")
        );
    }
}
