//! The run directory: its files and markers, checkpoints, tables, provenance, snapshots.

pub mod discover;
pub mod provenance;
pub mod snapshot;

use std::path::{Path, PathBuf};

/// A goal as the tables name it: `(16,0)`.
pub fn goal_label(g: &[f32]) -> String {
    let parts: Vec<String> = g.iter().map(|v| format!("{v}")).collect();
    format!("({})", parts.join(","))
}

/// An env as tables and figures name it: Images variants are their own env (`ant_maze (images)`).
pub fn env_label(name: &str, images: bool) -> String {
    if images { format!("{name} (images)") } else { name.to_string() }
}

/// The run's last complete checkpoint: `checkpoint/`, or `checkpoint.old/` where a crash during
/// the swap left only that one (the one `load_checkpoint` loads).
pub fn checkpoint_dir(dir: &Path) -> PathBuf {
    let ck = dir.join("checkpoint");
    if !ck.join("run.bin").exists() && dir.join("checkpoint.old").join("run.bin").exists() {
        return dir.join("checkpoint.old");
    }
    ck
}

/// Whether the run directory holds a complete checkpoint (`checkpoint/` or `checkpoint.old/`).
pub fn has_checkpoint(dir: &Path) -> bool {
    checkpoint_dir(dir).join("run.bin").exists()
}

#[cfg(test)]
mod tests;
