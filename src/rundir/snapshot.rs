//! A run's snapshot folder (`goalspace snapshot`, tools/snapshot.rs): its name, format, size
//! limit and the run files it copies; `snapshot_of` finds it.

use std::path::{Path, PathBuf};

/// The snapshot's folder inside its run directory.
pub const DIR: &str = "snapshot";
/// `meta.json`'s `snapshot_format`: what this binary writes and reads.
pub const FORMAT: u64 = 1;

/// The run's files every snapshot copies beside its networks, where present: what the reading
/// commands read (the tables as Parquet).
pub(crate) const RUN_FILES: [&str; 7] = [
    "config.toml",
    "provenance.json",
    "transfer.json",
    "done",
    "eval.parquet",
    "metrics.parquet",
    "embedding.png",
];

/// The default size limit of a snapshot (a committed file should stay under 10 MB).
pub const DEFAULT_MAX_BYTES: u64 = 10_000_000;

/// The snapshot folder of a run directory that holds one and no checkpoint.
pub fn snapshot_of(dir: &Path) -> Option<PathBuf> {
    let s = dir.join(DIR);
    (s.join("meta.json").exists() && !super::has_checkpoint(dir)).then_some(s)
}
