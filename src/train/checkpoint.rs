//! Checkpoints: written whole or not at all, loaded with their format and kernel path checked.

#[allow(unused_imports)]
use super::*;
pub use crate::rundir::{checkpoint_dir, has_checkpoint};

pub(crate) fn write_checkpoint(
    dir: &Path,
    p: &Plugins,
    prog: &Progress,
    kernel_paths: &std::collections::BTreeMap<String, String>,
) -> anyhow::Result<()> {
    let tmp = dir.join("checkpoint.tmp");
    let fin = dir.join("checkpoint");
    let old = dir.join("checkpoint.old");
    // What a failure keeps: the last complete checkpoint, whose step the error names.
    let kept = || match std::fs::read_to_string(checkpoint_dir(dir).join("meta.json")) {
        Ok(m) => serde_json::from_str::<serde_json::Value>(&m)
            .ok()
            .and_then(|m| m["step"].as_u64())
            .map_or("the previous checkpoint is kept".to_string(), |s| {
                format!("the checkpoint of step {s} is kept")
            }),
        Err(_) => "there is no earlier checkpoint, so the run cannot be resumed".to_string(),
    };
    let written = (|| -> anyhow::Result<()> {
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).with_context(|| format!("removing the stale {}", tmp.display()))?;
        }
        std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let meta = serde_json::json!({
            "step": prog.step,
            "episode": prog.episode,
            "format": provenance::CHECKPOINT_FORMAT,
            "kernel": provenance::kernel(),
            "precision": kernel_paths,
            "commit": provenance::commit_label(),
        });
        let files: [(&str, Vec<u8>); 5] = [
            ("agent.bin", p.agent.save()),
            ("representation.bin", p.repr.save()),
            ("env.bin", p.env.save_state()),
            ("run.bin", goalspace_core::to_bytes(prog)),
            ("meta.json", serde_json::to_string_pretty(&meta)?.into_bytes()),
        ];
        for (name, bytes) in files {
            let f = tmp.join(name);
            let mut h = std::fs::File::create(&f).with_context(|| format!("creating {}", f.display()))?;
            std::io::Write::write_all(&mut h, &bytes)
                .and_then(|_| h.sync_data())
                .with_context(|| format!("writing {}", f.display()))?;
        }
        Ok(())
    })();
    if let Err(e) = written {
        std::fs::remove_dir_all(&tmp).ok();
        return Err(e.context(format!(
            "writing the checkpoint of {} at step {}: {}; free space and --resume",
            dir.display(),
            prog.step,
            kept()
        )));
    }
    // Swap in: the old checkpoint stays until the new one is complete (a crash in between
    // leaves `checkpoint.old`, which `checkpoint_dir` loads).
    let swap = (|| -> std::io::Result<()> {
        if fin.exists() {
            if old.exists() {
                std::fs::remove_dir_all(&old)?;
            }
            std::fs::rename(&fin, &old)?;
        }
        std::fs::rename(&tmp, &fin)?;
        if old.exists() {
            std::fs::remove_dir_all(&old)?;
        }
        Ok(())
    })();
    swap.with_context(|| {
        format!("moving the checkpoint of step {} into place in {}", prog.step, dir.display())
    })
}

/// The checkpoint's precision kernel paths (none named: all f32, written before precision
/// settings existed) against this process's: another path is refused unless `allow`, since the
/// run would go on from other numbers than it was trained with.
pub(crate) fn check_kernel_paths(dir: &Path, cfg: &RunConfig, allow: bool) -> anyhow::Result<()> {
    let meta = checkpoint_dir(dir).join("meta.json");
    let Ok(text) = std::fs::read_to_string(&meta) else { return Ok(()) };
    let saved: std::collections::BTreeMap<String, String> = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| v.get("precision").cloned())
        .and_then(|v| serde_json::from_value(v).ok())
        .unwrap_or_default();
    let now = cfg.kernel_paths();
    let differs: Vec<String> = now
        .iter()
        .filter_map(|(k, v)| {
            let was = saved.get(k).map(String::as_str).unwrap_or("f32");
            (was != v).then(|| format!("{k}: {was} → {v}"))
        })
        .collect();
    if differs.is_empty() {
        return Ok(());
    }
    let what = differs.join(", ");
    if allow {
        eprintln!("warning: {} resumes on other kernel paths than its checkpoint's ({what})", dir.display());
        return Ok(());
    }
    bail!(
        "{}: its checkpoint was trained on other kernel paths than this process would resume it on ({what}); \
         the numbers would change mid-run. Resume on a machine with the same path, or pass \
         --allow-precision-change (provenance.json records the paths of each segment)",
        dir.display()
    )
}

/// Where a reading command finds the run's f: its checkpoint, or its snapshot where it has no
/// checkpoint (`goalspace snapshot`); both hold `representation.bin` and `meta.json` (the step).
pub(crate) fn reading_dir(dir: &Path) -> PathBuf {
    crate::rundir::snapshot::snapshot_of(dir).unwrap_or_else(|| checkpoint_dir(dir))
}

pub fn load_checkpoint(dir: &Path, p: &mut Plugins) -> anyhow::Result<Progress> {
    let ck = checkpoint_dir(dir);
    if crate::rundir::snapshot::snapshot_of(dir).is_some() {
        bail!(
            "{} is a snapshot (`goalspace snapshot`: the trained networks without the replay buffers, the \
             agent's optimiser state or the training streams), so it cannot be resumed; resume the run \
             directory it was made from (its snapshot/meta.json names it), or start over with --overwrite",
            dir.display()
        );
    }
    if !ck.join("run.bin").exists() {
        let partial =
            if dir.join("checkpoint.tmp").exists() { " (only a partial checkpoint.tmp)" } else { "" };
        bail!(
            "no checkpoint in {}{partial} (expected {}); start it over with --overwrite",
            dir.display(),
            ck.join("run.bin").display()
        );
    }
    let read = |n: &str| {
        std::fs::read(ck.join(n)).with_context(|| format!("reading checkpoint file {}", ck.join(n).display()))
    };
    // Format and kernel path: another format does not load; another matmul path
    // loads, but the run's bits then differ from what the old path would have given.
    let meta: serde_json::Value = serde_json::from_slice(&read("meta.json")?)
        .with_context(|| format!("{} does not parse", ck.join("meta.json").display()))?;
    let format = meta.get("format").and_then(|v| v.as_u64()).unwrap_or(0);
    if format != provenance::CHECKPOINT_FORMAT {
        bail!(
            "the checkpoint in {} has format {format}; this goalspace ({}) reads format {} (format 1 predates the \
             reference TD3 critic). Finish that run with the binary that wrote it (provenance.json \
             names its commit), or start over with --overwrite",
            ck.display(),
            provenance::commit_label(),
            provenance::CHECKPOINT_FORMAT
        );
    }
    if let Some(k) = meta.get("kernel").and_then(|v| v.as_str())
        && k != provenance::kernel()
    {
        eprintln!(
            "warning: the checkpoint in {} was written on the {k} matmul path and resumes on {}: the numbers \
             from here on will not match bit for bit what the {k} path gives (provenance.json records both)",
            ck.display(),
            provenance::kernel()
        );
    }
    p.agent.load(&read("agent.bin")?)?;
    p.repr.load(&read("representation.bin")?)?;
    p.env.load_state(&read("env.bin")?)?;
    Ok(goalspace_core::from_bytes(&read("run.bin")?, "run progress")?)
}
