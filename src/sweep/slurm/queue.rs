//! A Slurm sweep's runs as they stand (`sweep status DIR`), and `sweep cancel DIR`.

#[allow(unused_imports)]
use super::*;

/// One run's state in a Slurm sweep.
pub struct RunState {
    pub run_dir: PathBuf,
    pub task: String,
    pub state: String,
    pub detail: String,
}

pub(crate) fn checkpoint_step(run: &Path) -> Option<u64> {
    for ck in ["checkpoint", "checkpoint.old"] {
        let meta = run.join(ck).join("meta.json");
        if let Some(s) = std::fs::read_to_string(&meta)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["step"].as_u64())
        {
            return Some(s);
        }
    }
    None
}

/// Every run's state: from the queue (`squeue`), the run directories (done, failed, preempted,
/// a checkpoint) and accounting (`sacct`) where the cluster keeps it.
pub fn status(dir: &Path) -> anyhow::Result<Vec<RunState>> {
    let state = state_dir(dir)?;
    let sweep = SweepState::read(&state)?;
    let jobs = sweep.job_ids();
    let (queue, acct) = (queue_states(&jobs), accounting_states(&jobs));
    let mut out = Vec::new();
    for (job, i, t) in sweep.latest_tasks() {
        let id = format!("{job}_{i}");
        let d = &t.run_dir;
        let preempted = std::fs::read_to_string(d.join("preempted"))
            .ok()
            .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok());
        let ck = checkpoint_step(d)
            .map(|s| format!("checkpoint at step {s}"))
            .unwrap_or_else(|| "no checkpoint".into());
        let (st, detail) = if let Some(q) = queue.get(&id) {
            match q.as_str() {
                "RUNNING" | "COMPLETING" | "CONFIGURING" => ("running", ck),
                _ if preempted.is_some() => ("pending", format!("preempted and requeued, {ck}")),
                other => ("pending", format!("{} in the queue, {ck}", other.to_lowercase())),
            }
        } else if d.join("done").exists() {
            ("done", String::new())
        } else if let Ok(why) = std::fs::read_to_string(d.join("failed")) {
            ("failed", format!("{} — log: {}", why.trim(), t.log.display()))
        } else if let Some(p) = &preempted {
            (
                "preempted",
                format!(
                    "stopped by {} at step {}, not in the queue: resubmit the sweep to continue",
                    p["signal"].as_str().unwrap_or("?"),
                    p["step"]
                ),
            )
        } else if let Some(a) = acct.get(&id).filter(|a| !a.is_empty()) {
            ("failed", format!("Slurm says {a}, {ck} — log: {}", t.log.display()))
        } else if d.exists() {
            (
                "interrupted",
                format!("{ck}, not in the queue: resubmit the sweep to continue — log: {}", t.log.display()),
            )
        } else {
            ("lost", format!("never started and not in the queue — log: {}", t.log.display()))
        };
        out.push(RunState { run_dir: d.clone(), task: id, state: st.to_string(), detail });
    }
    Ok(out)
}

/// `scancel` every array of the sweep; returns the job ids.
pub fn cancel(dir: &Path) -> anyhow::Result<Vec<String>> {
    let state = state_dir(dir)?;
    let jobs = SweepState::read(&state)?.job_ids();
    if !jobs.is_empty() {
        run_cmd(Command::new("scancel").args(&jobs))?;
    }
    Ok(jobs)
}
