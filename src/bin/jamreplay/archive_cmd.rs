//! `jamreplay archive`: the tables of the recordings as Parquet or Arrow IPC
//! files (see `jamrec::analysis::archive`).

use clap::{Args, ValueEnum};
use jamrec::analysis::archive::{
    ArchiveInput, ArchiveOptions, Compression as Codec, Format as FileFormat, write_archive,
};

use crate::Output;
use crate::load::Loaded;

/// `archive`'s arguments.
#[derive(Debug, Args)]
pub struct ArchiveArgs {
    #[command(flatten)]
    pub output: Output,
    /// File format of the tables: Parquet (.parquet) or Arrow IPC (.arrow, Feather v2)
    #[arg(long, value_enum, default_value_t = Format::Parquet)]
    pub format: Format,
    /// Column compression [default: zstd for parquet, none for arrow, whose
    /// uncompressed files can be memory-mapped]
    #[arg(long, value_enum)]
    pub compression: Option<Compression>,
}

/// `--format`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Format {
    /// Parquet
    Parquet,
    /// Arrow IPC file format (Feather v2)
    Arrow,
}

/// `--compression`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Compression {
    /// Uncompressed
    None,
    /// Zstandard (level 3)
    Zstd,
}

impl ArchiveArgs {
    fn options(&self) -> ArchiveOptions {
        let options = ArchiveOptions::new(match self.format {
            Format::Parquet => FileFormat::Parquet,
            Format::Arrow => FileFormat::Arrow,
        });
        match self.compression {
            None => options,
            Some(Compression::None) => options.with_compression(Codec::None),
            Some(Compression::Zstd) => options.with_compression(Codec::Zstd),
        }
    }
}

/// Writes the archive of `runs`; returns what to print.
pub fn archive(runs: &[Loaded], a: &ArchiveArgs) -> anyhow::Result<String> {
    let o = &a.output;
    let inputs: Vec<ArchiveInput<'_>> = runs
        .iter()
        .map(|r| ArchiveInput {
            path: &r.path,
            analysis: &r.analysis,
            complete: r.complete,
        })
        .collect();
    // Each recording is read again when its rows are written: the archive
    // never holds more than a batch of them.
    let files = write_archive(&o.out, &inputs, crate::load::rows_of, &a.options())?;
    let mut text = format!(
        "{} recordings archived into {} files under {}\n",
        runs.len(),
        files.len(),
        o.out.display()
    );
    for f in &files {
        text.push_str(&format!("  {}\n", f.display()));
    }
    Ok(text)
}
