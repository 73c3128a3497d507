//! What the archive's files are: their format and compression.

/// The file format of every table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum Format {
    /// Parquet files (`.parquet`).
    #[default]
    Parquet,
    /// Arrow IPC files (`.arrow`: the Arrow file format, also known as
    /// Feather v2): one record batch per [`BATCH_ROWS`](super::BATCH_ROWS)
    /// rows or fewer, so one for all but the largest partitions.
    Arrow,
}

impl Format {
    /// The file name extension, without the dot.
    #[must_use]
    pub fn extension(self) -> &'static str {
        match self {
            Self::Parquet => "parquet",
            Self::Arrow => "arrow",
        }
    }

    /// The compression used when none is asked for: zstd for Parquet, none
    /// for Arrow IPC (uncompressed IPC files can be memory-mapped and read
    /// without a copy).
    #[must_use]
    pub fn default_compression(self) -> Compression {
        match self {
            Self::Parquet => Compression::Zstd,
            Self::Arrow => Compression::None,
        }
    }
}

/// How the column data are compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Compression {
    /// Stored as is.
    None,
    /// Zstandard at level 3 (Parquet pages; Arrow IPC buffers).
    Zstd,
}

/// The format and compression of an archive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArchiveOptions {
    /// The file format.
    pub format: Format,
    /// The compression.
    pub compression: Compression,
}

impl ArchiveOptions {
    /// `format` with its default compression.
    #[must_use]
    pub fn new(format: Format) -> Self {
        Self {
            format,
            compression: format.default_compression(),
        }
    }

    /// The same format with `compression`.
    #[must_use]
    pub fn with_compression(self, compression: Compression) -> Self {
        Self {
            compression,
            ..self
        }
    }
}

impl Default for ArchiveOptions {
    /// Parquet with zstd.
    fn default() -> Self {
        Self::new(Format::default())
    }
}
