//! The one decision per run: skip it (done), resume it (a checkpoint), start it, or refuse it (a conflict).

#[allow(unused_imports)]
use super::*;

/// How a run starts: skip, resume, or fresh (a directory without a checkpoint holds nothing to
/// keep, so it is started over).
pub(crate) enum Start {
    Done,
    /// Finished under other settings: neither skipped nor overwritten.
    Conflict(String),
    Resume,
    Fresh,
    Overwrite,
}

/// Why a finished run is not this manifest's answer. Where every difference is a setting the
/// run's config.toml does not name, the run was made by a goalspace without it, under the old
/// behaviour: that binary (provenance.json names it) takes the run as done; this one cannot.
pub(crate) fn conflict_reason(d: &Path, s: &crate::train::Saved) -> String {
    let diffs = s.differences.as_deref().unwrap_or_default();
    if !s.differences_unnamed {
        return format!("finished with other settings: {diffs}");
    }
    let by = crate::rundir::provenance::Provenance::read(d)
        .ok()
        .and_then(|p| p.segments.last().map(|g| g.commit.chars().take(7).collect::<String>()))
        .unwrap_or_else(|| "?".into());
    format!(
        "finished by a goalspace without these settings (commit {by}, provenance.json; its config.toml \
         does not name them): {diffs}; that binary takes it as done, this one with them --set to the saved values"
    )
}

pub(crate) fn plan(reg: &goalspace_core::Registry, r: &RunConfig) -> Start {
    let d = r.run_dir();
    if d.join("done").exists() {
        match crate::train::compare_saved(reg, r, false) {
            Ok(s) if s.differences.is_none() => {}
            Ok(s) => return Start::Conflict(conflict_reason(&d, &s)),
            Err(e) => {
                return Start::Conflict(format!("finished, but its config.toml cannot be compared: {e:#}"));
            }
        }
        // Same steps: finished. A raised train.steps continues from the checkpoint.
        let same = std::fs::read_to_string(d.join("config.toml"))
            .ok()
            .and_then(|s| s.parse::<toml::Table>().ok())
            .and_then(|t| t.get("train")?.get("steps")?.as_integer())
            == Some(r.train.steps as i64);
        return if same { Start::Done } else { Start::Resume };
    }
    let has_ckpt =
        d.join("checkpoint").join("run.bin").exists() || d.join("checkpoint.old").join("run.bin").exists();
    if has_ckpt {
        Start::Resume
    } else if d.exists() {
        Start::Overwrite
    } else {
        Start::Fresh
    }
}

/// Print the plan without running anything.
pub fn dry_run(reg: &goalspace_core::Registry, runs: &[RunConfig]) {
    for (i, r) in runs.iter().enumerate() {
        let conflict;
        let what = match plan(reg, r) {
            Start::Done => "skip (done)",
            Start::Conflict(why) => {
                conflict =
                    format!("CONFLICT, left as it is ({why}; --overwrite it or change output.variant)");
                conflict.as_str()
            }
            Start::Resume => "resume from its checkpoint",
            Start::Fresh => "start",
            Start::Overwrite => "start over (no checkpoint)",
        };
        println!("run {i}: {} -> {}: {what}", describe_overrides(&r.overrides), r.run_dir().display());
    }
}
