//! Studies: many trajectories described by one TOML file, run in parallel,
//! resumable, and shardable across a cluster job array.
//!
//! A study expands into a deterministic list of trajectories ([`Job`]s). Each
//! trajectory's seed is derived from `(study seed, d, N, index)` by
//! [`derive_seed`] (SplitMix64 mixing), *not* from alpha: the alpha > 2
//! trajectories of an initial condition start from the same random placement
//! and therefore from the same alpha = 2 onset packing (PHYSICS.md 5.6), and
//! any trajectory can be rerun alone and gives the same messages.

mod spec;

pub use spec::{
    GroupSpec, InvalidStudy, Job, Shard, ShardError, StudyError, StudySpec, derive_seed,
};
