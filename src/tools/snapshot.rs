//! `goalspace snapshot RUN --out DIR`: a run's result and trained networks without its replay
//! buffers, small enough to commit (an ant run's checkpoint is 65–400 MB, nearly all replay).
//!
//! DIR is a run directory that every reading command takes in the run's place (`evals`,
//! `metrics`, `trace`, `repr score`, `repr fit --from`, `perturb`, `view`, `[representation]
//! from_run`): the run's `config.toml`, `provenance.json`, `transfer.json`, `done`, its eval and
//! metrics tables, and `snapshot/` with
//! - `agent.bin`: both levels' actors and twin critics with their targets, parameters only
//!   (`Agent::save_snapshot`);
//! - `representation.bin`: the learner exactly as checkpointed (f, its own networks and their
//!   optimiser state: a transfer from a snapshot loads the same bytes as from the run);
//! - `meta.json`: the checkpoint's step, format, kernel path and commit, and this binary's.
//!
//! It has no replay, no optimiser state for the agent and no training streams, so `--resume`
//! refuses it. The env's training state is left out too: reading commands evaluate on fresh
//! resets of the evaluation env.

use crate::rundir::snapshot::{DIR, FORMAT, RUN_FILES, snapshot_of};
use crate::train::{self, EvalRow};
use anyhow::{Context, bail};
use goalspace_core::Registry;
use std::path::{Path, PathBuf};

/// The run's files a snapshot copies while the whole stays under its size limit, in this order:
/// the tables as CSV, then the `.rrd` recordings (`view`).
fn extra_files(run: &Path) -> Vec<String> {
    let mut names: Vec<String> = ["eval.csv", "metrics.csv"].iter().map(|n| n.to_string()).collect();
    let mut rrd: Vec<String> = std::fs::read_dir(run)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with(".rrd"))
        .collect();
    rrd.sort();
    names.extend(rrd);
    names
}

pub struct SnapshotReport {
    pub out: PathBuf,
    pub step: u64,
    /// Bytes of each file written under `out`, as (name, bytes).
    pub files: Vec<(String, u64)>,
    /// `--verify`: episodes re-evaluated at `step` that equal the run's own rows there.
    pub verified: Option<usize>,
    /// The run's optional files left out to stay under the size limit, with their bytes.
    pub left_out: Vec<(String, u64)>,
}

impl SnapshotReport {
    pub fn total_bytes(&self) -> u64 {
        self.files.iter().map(|f| f.1).sum()
    }
}

/// Write the snapshot of `run` to `out`. `out` may hold an earlier snapshot or copies of the
/// run's tables (the campaign's evidence folders): the files named above are replaced, the
/// rest are left alone. The networks go to `snapshot.tmp/` first and replace `snapshot/` only
/// when complete, so a failed write leaves the earlier snapshot as it was.
pub fn snapshot(
    reg: &Registry,
    run: &Path,
    out: &Path,
    verify: bool,
    max_bytes: u64,
) -> anyhow::Result<SnapshotReport> {
    if !run.join("config.toml").exists() {
        bail!("{} is not a run directory (no config.toml)", run.display());
    }
    if snapshot_of(run).is_some() {
        bail!(
            "{} is a snapshot already; it has nothing more to leave out (copy the folder instead)",
            run.display()
        );
    }
    if !train::has_checkpoint(run) {
        bail!(
            "{} has no checkpoint (expected {}): a snapshot is made from a run's last checkpoint",
            run.display(),
            run.join("checkpoint/run.bin").display()
        );
    }
    if let (Ok(a), Ok(b)) = (run.canonicalize(), out.canonicalize())
        && a == b
    {
        bail!("--out {} is the run directory itself: give the snapshot a folder of its own", out.display());
    }
    let (_, p, step) = train::open_run_at(reg, run)?;
    let Some(agent) = p.agent.save_snapshot() else {
        bail!("{}: its agent writes no snapshot (only `save`, with its replay)", run.display());
    };
    let repr = p.repr.save();
    let ck_meta_path = train::checkpoint_dir(run).join("meta.json");
    let ck_meta: serde_json::Value = serde_json::from_slice(
        &std::fs::read(&ck_meta_path).with_context(|| format!("reading {}", ck_meta_path.display()))?,
    )
    .with_context(|| format!("{} does not parse", ck_meta_path.display()))?;
    let meta = serde_json::json!({
        "snapshot_format": FORMAT,
        "step": step,
        "episode": ck_meta.get("episode"),
        "checkpoint": ck_meta,
        "made_by": crate::rundir::provenance::commit_label(),
        "kernel_made_on": crate::rundir::provenance::kernel(),
        "source": run.display().to_string(),
    });

    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let tmp = out.join(format!("{DIR}.tmp"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).with_context(|| format!("removing the stale {}", tmp.display()))?;
    }
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        let f = tmp.join(name);
        std::fs::write(&f, bytes).with_context(|| {
            format!("writing the snapshot of {} at step {step}: {}", run.display(), f.display())
        })
    };
    write("agent.bin", &agent)?;
    write("representation.bin", &repr)?;
    write("meta.json", serde_json::to_string_pretty(&meta)?.as_bytes())?;
    // The run's files, each through a temporary name so no half-copied table is left behind;
    // the optional ones while the snapshot stays under `max_bytes`.
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    let mut total = agent.len() as u64 + repr.len() as u64 + size(&tmp.join("meta.json"));
    let mut names = Vec::new();
    let mut left_out = Vec::new();
    for name in RUN_FILES.iter().map(|n| n.to_string()) {
        total += size(&run.join(&name));
        names.push(name);
    }
    if total > max_bytes {
        bail!(
            "{}: its networks and tables alone take {:.2} MB, over the snapshot's limit of {:.2} MB (--max-mb)",
            run.display(),
            total as f64 / 1e6,
            max_bytes as f64 / 1e6
        );
    }
    for name in extra_files(run) {
        let b = size(&run.join(&name));
        if total + b <= max_bytes {
            total += b;
            names.push(name);
        } else {
            left_out.push((name, b));
        }
    }
    for name in names.iter().chain(left_out.iter().map(|l| &l.0)) {
        let src = run.join(name);
        let dst = out.join(name);
        if !src.exists() || !names.contains(name) {
            // A file the run no longer has (a transfer.json of an older snapshot) would not be its.
            std::fs::remove_file(&dst).ok();
            continue;
        }
        let part = out.join(format!(".{name}.part"));
        std::fs::copy(&src, &part)
            .and_then(|_| std::fs::rename(&part, &dst))
            .with_context(|| format!("copying {} to {}", src.display(), dst.display()))?;
    }
    let fin = out.join(DIR);
    let old = out.join(format!("{DIR}.old"));
    if fin.exists() {
        std::fs::remove_dir_all(&old).ok();
        std::fs::rename(&fin, &old).with_context(|| format!("moving {} aside", fin.display()))?;
    }
    std::fs::rename(&tmp, &fin).with_context(|| format!("moving {} into place", tmp.display()))?;
    std::fs::remove_dir_all(&old).ok();

    let mut files = Vec::new();
    for name in names
        .iter()
        .cloned()
        .chain(["agent.bin", "representation.bin", "meta.json"].iter().map(|n| format!("{DIR}/{n}")))
    {
        if let Ok(m) = std::fs::metadata(out.join(&name)) {
            files.push((name, m.len()));
        }
    }
    let trained_on = ck_meta.get("kernel").and_then(|k| k.as_str()).unwrap_or("unknown").to_string();
    let verified = if verify { Some(verify_eval(reg, run, out, step, &trained_on)?) } else { None };
    Ok(SnapshotReport { out: out.to_path_buf(), step, files, verified, left_out })
}

/// Re-evaluate the snapshot at its step as the run did (its `eval_episodes`, its seed's
/// evaluation stream) and require every row to equal the run's eval table there.
fn verify_eval(reg: &Registry, run: &Path, out: &Path, step: u64, trained_on: &str) -> anyhow::Result<usize> {
    let rows =
        train::read_eval_rows(run).with_context(|| format!("reading {}'s eval table", run.display()))?;
    let want: Vec<&EvalRow> = rows.iter().filter(|r| r.step == step).collect();
    if want.is_empty() {
        bail!(
            "--verify: {} has no evaluation at its checkpoint's step {step}, so there is nothing to compare with",
            run.display()
        );
    }
    let (cfg, mut p, s) = train::open_run_at(reg, out)?;
    let got = train::evaluate(&mut p, cfg.train.eval_episodes, s, cfg.train.seed)?;
    if got.len() != want.len() {
        bail!(
            "--verify: the snapshot gave {} evaluation rows at step {step}, the run has {}",
            got.len(),
            want.len()
        );
    }
    for (g, w) in got.iter().zip(&want) {
        let same = g.eval_goal == w.eval_goal
            && g.episode == w.episode
            && g.success == w.success
            && g.final_distance.to_bits() == w.final_distance.to_bits()
            && g.ret.to_bits() == w.ret.to_bits();
        if !same {
            bail!(
                "--verify: the snapshot's evaluation at step {step} differs from the run's at goal {} episode {}: \
                 final distance {} against {}, return {} against {} (trained on the {} kernel path, evaluated \
                 on {}: another path gives other bits)",
                w.eval_goal,
                w.episode,
                g.final_distance,
                w.final_distance,
                g.ret,
                w.ret,
                trained_on,
                crate::rundir::provenance::kernel()
            );
        }
    }
    Ok(got.len())
}
