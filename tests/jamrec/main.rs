//! The jamrec package's integration tests: one binary (one link), a module
//! per command or topic, the shared harness in `common`. They need the whole
//! workspace (the binaries, the simulator and the analyses together, arrow
//! and parquet to read archives); tests of jamrec-sim alone are in that
//! crate's own binary (`crates/jamrec-sim/tests/sim`). Run one module with a
//! filter, e.g. `cargo test --release --test jamrec cli::`.

mod analysis;
mod archive_ipc;
mod cli;
mod common;
mod families;
mod fuzz_reader;
mod golden;
mod recording;
mod replay_cli;
mod study;
