//! What the MCAP scan found wrong with a file, as one line.

/// Why a scan did not reach a clean end (data section, summary, footer, end
/// magic). Offsets are bytes from the start of the file.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum Damage {
    /// The data section stops at a record boundary, with no summary: what a
    /// crashed run's `.partial` file looks like (its last chunk complete).
    #[error("no summary: the data section stops after byte {at}")]
    Unfinished {
        /// Where the file ends.
        at: u64,
    },
    /// The footer says the file has no summary section.
    #[error("no summary: the footer at byte {at} says the file has none")]
    NoSummary {
        /// The footer record.
        at: u64,
    },
    /// A record (or the end magic) runs past the end of the file: a file
    /// cut short (a crash in the middle of a write, a truncated copy), or a
    /// length field that is wrong.
    #[error("cut short: the {record} at byte {at} needs {need} bytes, {have} remain")]
    CutShort {
        /// What was being read (`chunk record`, `end magic`, ...).
        record: &'static str,
        /// Where it starts.
        at: u64,
        /// Bytes it needs (opcode, length and content).
        need: u64,
        /// Bytes left in the file from `at`.
        have: u64,
    },
    /// The bytes contradict the format: a checksum mismatch, a malformed or
    /// misplaced record, a length that does not fit, a decompression error.
    #[error("corrupt at byte {at}: {why}")]
    Corrupt {
        /// The record (for chunk contents: the chunk record) at fault.
        at: u64,
        /// What is wrong.
        why: String,
    },
}

impl Damage {
    /// A [`Damage::Corrupt`] at `at`.
    pub(crate) fn corrupt(at: usize, why: impl Into<String>) -> Self {
        Self::Corrupt {
            at: at as u64,
            why: why.into(),
        }
    }

    /// Whether the bytes are wrong, as opposed to just missing at the end (a
    /// file that is unfinished or cut short is what a crash leaves).
    #[must_use]
    pub(crate) fn is_corrupt(&self) -> bool {
        matches!(self, Self::Corrupt { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_is_one_line_with_its_offset() {
        let cut = Damage::CutShort {
            record: "chunk record",
            at: 1200,
            need: 5000,
            have: 300,
        };
        assert_eq!(
            cut.to_string(),
            "cut short: the chunk record at byte 1200 needs 5000 bytes, 300 remain"
        );
        assert!(!cut.is_corrupt());
        let bad = Damage::corrupt(77, "chunk crc 0x00000001, computed 0x00000002");
        assert_eq!(
            bad.to_string(),
            "corrupt at byte 77: chunk crc 0x00000001, computed 0x00000002"
        );
        assert!(bad.is_corrupt());
        assert_eq!(
            Damage::Unfinished { at: 9 }.to_string(),
            "no summary: the data section stops after byte 9"
        );
    }
}
