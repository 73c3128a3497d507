//! The messages: the types generated at build time from
//! `schemas/jamrec/v1/*.proto` and [`Message`], one recorded message of any
//! of them tagged with its topic (the one module about messages; `record`
//! writes and reads them).

mod message;

pub use message::{Message, TOPICS};

/// Major version of the recording format; readers refuse other majors.
pub const FORMAT_MAJOR: u32 = 1;
/// Minor version: fields added under new tags; older minors stay readable.
pub const FORMAT_MINOR: u32 = 4;

/// The generated `jamrec.v1` package.
#[allow(missing_docs, clippy::all)]
pub mod v1 {
    include!(concat!(env!("OUT_DIR"), "/jamrec.v1.rs"));
}

/// Encoded `FileDescriptorSet` of the schemas (MCAP channel schemas use it).
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/jamrec_v1_descriptor.bin"));

pub use v1::*;

/// The current format version as a message.
#[must_use]
pub fn format_version() -> FormatVersion {
    FormatVersion {
        major: FORMAT_MAJOR,
        minor: FORMAT_MINOR,
    }
}
