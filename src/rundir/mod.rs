//! The run directory: its files and markers, checkpoints, tables, provenance, snapshots.

pub mod provenance;
pub mod snapshot;
