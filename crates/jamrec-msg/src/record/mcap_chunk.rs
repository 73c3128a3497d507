//! A chunk's records: decompressed within stated limits and checked against
//! the chunk's CRC before any of them is read.
//!
//! The limits: a chunk may claim at most [`MAX_CHUNK_BYTES`] uncompressed,
//! and at most [`MAX_RATIO`] times its compressed size (plus
//! [`RATIO_SLACK`]). The output buffer is reserved fallibly for exactly the
//! claimed size and zstd decompresses into it in one call, which fails
//! instead of growing the buffer when the data would overflow it; the
//! result must then be exactly the claimed size.

use std::borrow::Cow;

use super::mcap_format::Chunk;

/// The largest uncompressed chunk accepted: 1 GiB. jamrec's writer closes a
/// chunk once it holds more than `McapOptions::chunk_bytes` (8 MiB by
/// default) and at every accepted state, so its chunks are that plus one
/// message at most (a `/packing/displacement` of N = 10^6 in 3D is 24 MiB).
pub(crate) const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// The largest compression ratio accepted. jamrec's chunks (protobuf
/// doubles, zstd level 3) compress 1.9 to 2.7 times, the first one (it holds
/// the seven copies of the schema) 15 times (measured on an N = 16 run);
/// zstd's format itself cannot go beyond about 32 000, even for zeros.
pub(crate) const MAX_RATIO: u64 = 1024;

/// Added to the ratio bound so that tiny chunks (a frame header and a few
/// bytes) are not held to it.
pub(crate) const RATIO_SLACK: u64 = 64 << 10;

/// The most a chunk of `compressed` bytes may claim uncompressed.
#[must_use]
pub(crate) fn uncompressed_limit(compressed: usize) -> u64 {
    (compressed as u64)
        .saturating_mul(MAX_RATIO)
        .saturating_add(RATIO_SLACK)
        .min(MAX_CHUNK_BYTES)
}

/// Decompresses chunks, reusing one zstd context.
#[derive(Default)]
pub(crate) struct ChunkDecoder {
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

impl ChunkDecoder {
    /// The records of `chunk`, or why they cannot be had (one line).
    pub(crate) fn records<'a>(&mut self, chunk: &Chunk<'a>) -> Result<Cow<'a, [u8]>, String> {
        let claimed = chunk.uncompressed_size;
        let limit = uncompressed_limit(chunk.records.len());
        if claimed > limit {
            return Err(format!(
                "chunk claims {claimed} bytes uncompressed from {} (at most {limit} accepted)",
                chunk.records.len()
            ));
        }
        // `claimed <= MAX_CHUNK_BYTES`, so it fits a usize.
        let claimed = claimed as usize;
        let records = match chunk.compression {
            "" if claimed == chunk.records.len() => Cow::Borrowed(chunk.records),
            "" => {
                return Err(format!(
                    "uncompressed chunk of {} bytes claims {claimed}",
                    chunk.records.len()
                ));
            }
            "zstd" => Cow::Owned(self.zstd(chunk.records, claimed)?),
            other => return Err(format!("unsupported chunk compression {other:?}")),
        };
        if chunk.uncompressed_crc != 0 {
            let computed = crc32fast::hash(&records);
            if computed != chunk.uncompressed_crc {
                return Err(format!(
                    "chunk crc {:#010x}, computed {computed:#010x}",
                    chunk.uncompressed_crc
                ));
            }
        }
        Ok(records)
    }

    fn zstd(&mut self, data: &[u8], claimed: usize) -> Result<Vec<u8>, String> {
        let zstd = match &mut self.zstd {
            Some(z) => z,
            none => none.insert(
                zstd::bulk::Decompressor::new()
                    .map_err(|e| format!("cannot create a zstd decoder: {e}"))?,
            ),
        };
        let mut out = Vec::new();
        out.try_reserve_exact(claimed)
            .map_err(|_| format!("cannot allocate {claimed} bytes for a chunk"))?;
        let n = zstd
            .decompress_to_buffer(data, &mut out)
            .map_err(|e| format!("zstd: {e} (chunk claims {claimed} bytes)"))?;
        if n != claimed {
            return Err(format!("chunk decompresses to {n} bytes, claims {claimed}"));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk<'a>(records: &'a [u8], uncompressed_size: u64, compression: &'a str) -> Chunk<'a> {
        Chunk {
            uncompressed_size,
            uncompressed_crc: 0,
            compression,
            records,
        }
    }

    #[test]
    fn the_limit_is_a_ratio_plus_slack_capped_absolutely() {
        assert_eq!(uncompressed_limit(0), RATIO_SLACK);
        assert_eq!(uncompressed_limit(1000), 1000 * MAX_RATIO + RATIO_SLACK);
        assert_eq!(uncompressed_limit(usize::MAX), MAX_CHUNK_BYTES);
    }

    #[test]
    fn claims_beyond_the_limit_or_the_data_are_refused_before_allocating() {
        let data: Vec<u8> = (0..300_000u32).map(|i| (i * i % 251) as u8).collect();
        let z = zstd::bulk::compress(&data, 3).expect("compress");
        let mut d = ChunkDecoder::default();
        let ok = d
            .records(&chunk(&z, data.len() as u64, "zstd"))
            .expect("decompress");
        assert_eq!(&ok[..], &data[..]);
        for claim in [u64::MAX, 1 << 40, MAX_CHUNK_BYTES + 1] {
            let e = d
                .records(&chunk(&z, claim, "zstd"))
                .expect_err("huge claim");
            assert!(e.contains("at most"), "{e}");
        }
        // Within the limit but wrong either way.
        for claim in [data.len() as u64 - 1, data.len() as u64 + 1] {
            assert!(d.records(&chunk(&z, claim, "zstd")).is_err(), "{claim}");
        }
        assert!(d.records(&chunk(b"abc", 4, "")).is_err());
        assert_eq!(
            &d.records(&chunk(b"abc", 3, "")).expect("plain")[..],
            b"abc"
        );
        let e = d.records(&chunk(b"abc", 3, "lz4")).expect_err("lz4");
        assert_eq!(e, "unsupported chunk compression \"lz4\"");
        let mut bad = z.clone();
        let mid = bad.len() / 2;
        bad[mid] ^= 0xff;
        let mut c = chunk(&bad, data.len() as u64, "zstd");
        c.uncompressed_crc = crc32fast::hash(&data);
        assert!(d.records(&c).is_err(), "a flipped byte is caught");
    }
}
