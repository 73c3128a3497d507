//! jamrec-sim's integration tests: one binary (one link), a module per topic,
//! on the crate's public API and its own dependencies only. The shared test
//! packings are in `common`. Run one module with a filter, e.g.
//! `cargo test --release -p jamrec-sim --test sim newton::`.

mod common;
mod derivatives;
mod family_samples;
mod fire_step;
mod fold;
mod moduli;
mod newton;
mod pressure_max;
mod protocol;
mod rattlers;
mod reference;
mod rejamming;
mod space;
