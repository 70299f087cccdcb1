//! `goalspace sweep --backend slurm`: a sweep's runs as one Slurm job array (several where the
//! cluster's MaxArraySize is smaller), `sweep status DIR` and `sweep cancel DIR`.
//!
//! Everything a submission needs lives in the experiment's `.slurm/` directory, so editing the
//! manifest or rebuilding goalspace later changes no queued run: `submit-K/` holds the manifest
//! as it was, each run's resolved manifest, the job script and the tasks' logs; `bin/` a copy of
//! the binary that submitted; `sweep.json` every submission's job ids and runs.

use crate::config::RunConfig;
use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;

pub use crate::config::slurm::SlurmConfig;

mod queue;
pub use queue::*;

#[cfg(test)]
mod tests;

/// The `#SBATCH` lines of a submission.
fn sbatch_options(cfg: &SlurmConfig) -> Vec<String> {
    let mut o = vec![
        "--open-mode=append".to_string(),
        "--requeue".to_string(),
        format!("--signal=B:USR1@{}", cfg.signal_lead_s),
        "--ntasks=1".to_string(),
        format!("--cpus-per-task={}", cfg.cpus_per_task),
    ];
    for (flag, v) in [
        ("partition", &cfg.partition),
        ("time", &cfg.time),
        ("mem", &cfg.mem),
        ("account", &cfg.account),
        ("qos", &cfg.qos),
    ] {
        if !v.is_empty() {
            o.push(format!("--{flag}={v}"));
        }
    }
    o.extend(cfg.extra.iter().cloned());
    o
}

/// One submission: its job arrays and the runs in their order.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Submission {
    pub number: usize,
    pub submitted: String,
    pub binary: String,
    /// One array per chunk of at most MaxArraySize runs.
    pub arrays: Vec<Array>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Array {
    pub job_id: String,
    /// Per task index: the run's directory, its resolved manifest and its log.
    pub tasks: Vec<Task>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Task {
    pub run_dir: PathBuf,
    pub manifest: PathBuf,
    pub log: PathBuf,
}

/// `.slurm/sweep.json`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SweepState {
    pub submissions: Vec<Submission>,
}

impl SweepState {
    fn read(dir: &Path) -> anyhow::Result<Self> {
        let p = dir.join("sweep.json");
        if !p.exists() {
            return Ok(Self::default());
        }
        let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} does not parse", p.display()))
    }
    fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let tmp = dir.join("sweep.json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(self)?)?;
        std::fs::rename(&tmp, dir.join("sweep.json"))?;
        Ok(())
    }
    /// Every array's job id, over all submissions.
    fn job_ids(&self) -> Vec<String> {
        self.submissions.iter().flat_map(|s| s.arrays.iter().map(|a| a.job_id.clone())).collect()
    }
    /// The last task of every run (a resubmitted run is in the later submission).
    fn latest_tasks(&self) -> Vec<(String, usize, Task)> {
        let mut out: Vec<(String, usize, Task)> = Vec::new();
        for s in &self.submissions {
            for a in &s.arrays {
                for (i, t) in a.tasks.iter().enumerate() {
                    out.retain(|(_, _, o)| o.run_dir != t.run_dir);
                    out.push((a.job_id.clone(), i, t.clone()));
                }
            }
        }
        out
    }
}

/// The `.slurm` directory of a sweep: DIR itself, DIR/.slurm, or the experiment directory of a
/// manifest's runs.
pub fn state_dir(dir: &Path) -> anyhow::Result<PathBuf> {
    for d in [dir.to_path_buf(), dir.join(".slurm")] {
        if d.join("sweep.json").is_file() {
            return Ok(d);
        }
    }
    bail!(
        "{} holds no Slurm sweep (no sweep.json there or in its .slurm/); give the experiment directory \
         (output.dir/experiment) of a sweep submitted with --backend slurm, or for `sweep status` a \
         sweep's manifest (a local sweep)",
        dir.display()
    )
}

fn run_cmd(cmd: &mut Command) -> anyhow::Result<String> {
    let what = format!("{cmd:?}");
    let o = cmd.output().with_context(|| format!("running {what} (is Slurm installed and on PATH?)"))?;
    if !o.status.success() {
        bail!("{what} failed ({}): {}", o.status, String::from_utf8_lossy(&o.stderr).trim());
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

/// The cluster's MaxArraySize (`scontrol show config`; 1001 where it does not say).
fn max_array_size() -> usize {
    run_cmd(Command::new("scontrol").args(["show", "config"]))
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.trim_start().starts_with("MaxArraySize"))
                .and_then(|l| l.split('=').nth(1))
                .and_then(|v| v.trim().parse().ok())
        })
        .unwrap_or(1001)
}

/// Per array task ("JOB_INDEX"), its state in the queue (`squeue -r`), for the given arrays.
fn queue_states(job_ids: &[String]) -> std::collections::HashMap<String, String> {
    let mut m = std::collections::HashMap::new();
    if job_ids.is_empty() {
        return m;
    }
    let out = run_cmd(Command::new("squeue").args(["-h", "-r", "-o", "%i|%T", "-j", &job_ids.join(",")]));
    for line in out.unwrap_or_default().lines() {
        if let Some((id, st)) = line.trim().split_once('|') {
            m.insert(id.to_string(), st.to_string());
        }
    }
    m
}

/// Per array task, its final state from accounting (`sacct`), where the cluster keeps any.
fn accounting_states(job_ids: &[String]) -> std::collections::HashMap<String, String> {
    let mut m = std::collections::HashMap::new();
    if job_ids.is_empty() {
        return m;
    }
    let out = run_cmd(Command::new("sacct").args([
        "-n",
        "-P",
        "-X",
        "-o",
        "JobID,State",
        "-j",
        &job_ids.join(","),
    ]));
    for line in out.unwrap_or_default().lines() {
        if let Some((id, st)) = line.trim().split_once('|') {
            m.insert(id.to_string(), st.split_whitespace().next().unwrap_or("").to_string());
        }
    }
    m
}

/// A copy of this binary under `.slurm/bin/`, named by its content, so that a rebuild does not
/// change what queued tasks run.
fn frozen_binary(state: &Path) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("finding this goalspace binary")?;
    let bytes = std::fs::read(&exe).with_context(|| format!("reading {}", exe.display()))?;
    let mut h = 0xcbf29ce484222325u64;
    for b in &bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    let bin = state.join("bin");
    std::fs::create_dir_all(&bin)?;
    let path = bin.join(format!("goalspace-{h:016x}"));
    if !path.exists() {
        let tmp = bin.join(format!(".goalspace-{h:016x}.tmp"));
        std::fs::write(&tmp, &bytes)?;
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o755))?;
        std::fs::rename(&tmp, &path)?;
    }
    Ok(std::fs::canonicalize(&path)?)
}

fn script(cfg: &SlurmConfig, experiment: &str, binary: &Path, logs: &Path) -> String {
    let mut s = String::from(
        "#!/bin/bash\n# Written by `goalspace sweep --backend slurm`: one array task per line of the runs file\n\
         # given as $1 (a resolved manifest each). The run replaces this shell (exec), so Slurm's\n\
         # signals reach it: SIGUSR1 before the time limit (checkpoint, requeue), SIGTERM on\n\
         # preemption or requeue (checkpoint, stop).\n",
    );
    s += &format!("#SBATCH --job-name=goalspace-{experiment}\n");
    s += &format!("#SBATCH --output={}/task-%a.log\n", logs.display());
    for o in sbatch_options(cfg) {
        s += &format!("#SBATCH {o}\n");
    }
    s += "set -eu\n";
    s += "# The runs' manifests are resolved already: no GOALSPACE_* override may apply twice.\n";
    s += "for v in $(compgen -e | grep '^GOALSPACE_' || true); do unset \"$v\"; done\n";
    s += "run=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" \"$1\")\n";
    s += &format!(
        "export GS_TASK_LOG={}/task-$SLURM_ARRAY_TASK_ID.log\n",
        shell_quote(&logs.display().to_string())
    );
    s += "echo \"[$(date -u +%FT%TZ)] task $SLURM_ARRAY_JOB_ID.$SLURM_ARRAY_TASK_ID (job $SLURM_JOB_ID, restart ${SLURM_RESTART_COUNT:-0}) on $(hostname): $run\"\n";
    s += &format!("exec {} run \"$run\" --quiet --slurm-task\n", shell_quote(&binary.display().to_string()));
    s
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// What `submit` did.
pub struct Submitted {
    pub state_dir: PathBuf,
    pub job_ids: Vec<String>,
    pub submitted: usize,
    /// (run directory, why it was not submitted).
    pub skipped: Vec<(PathBuf, String)>,
}

/// Submit every run of the sweep that is not done (or queued already) as job arrays.
pub fn submit(
    reg: &goalspace_core::Registry,
    manifest: &Path,
    runs: &[RunConfig],
    cfg: &SlurmConfig,
) -> anyhow::Result<Submitted> {
    let first = runs.first().context("the manifest has no runs")?;
    let exp_dir = Path::new(&first.output.dir).join(&first.output.experiment);
    if runs.iter().any(|r| Path::new(&r.output.dir).join(&r.output.experiment) != exp_dir) {
        bail!(
            "a Slurm sweep keeps its state in one experiment directory: every run needs the same output.dir and output.experiment"
        );
    }
    let mut dirs: Vec<PathBuf> = runs.iter().map(|r| r.run_dir()).collect();
    dirs.sort();
    if let Some(w) = dirs.windows(2).find(|w| w[0] == w[1]) {
        bail!("two runs of the sweep share {}; give them distinct seeds or variants", w[0].display());
    }
    let state = exp_dir.join(".slurm");
    std::fs::create_dir_all(&state).with_context(|| format!("creating {}", state.display()))?;
    let mut sweep = SweepState::read(&state)?;
    // Tasks of earlier submissions still in the queue are not submitted twice.
    let queued = queue_states(&sweep.job_ids());
    let in_queue: Vec<PathBuf> = sweep
        .latest_tasks()
        .into_iter()
        .filter(|(job, i, _)| queued.contains_key(&format!("{job}_{i}")))
        .map(|(_, _, t)| t.run_dir)
        .collect();
    let mut skipped = Vec::new();
    let mut todo: Vec<RunConfig> = Vec::new();
    for r in runs {
        let d = r.run_dir();
        if in_queue.contains(&d) {
            skipped.push((d, "queued already".into()));
            continue;
        }
        match crate::sweep::plan(reg, r) {
            crate::sweep::Start::Done => skipped.push((d, "done".into())),
            crate::sweep::Start::Conflict(why) => {
                skipped.push((d, format!("CONFLICT ({why}); --overwrite it or change output.variant")))
            }
            _ => todo.push(if cfg.cpus_per_task == 1 { crate::sweep::single_threaded(r) } else { r.clone() }),
        }
    }
    if todo.is_empty() {
        return Ok(Submitted { state_dir: state, job_ids: vec![], submitted: 0, skipped });
    }
    let number = sweep.submissions.len();
    let sub = state.join(format!("submit-{number}"));
    let (runs_dir, logs) = (sub.join("runs"), sub.join("logs"));
    std::fs::create_dir_all(&runs_dir)?;
    std::fs::create_dir_all(&logs)?;
    std::fs::copy(manifest, sub.join("manifest.toml"))
        .with_context(|| format!("copying {} into {}", manifest.display(), sub.display()))?;
    let binary = frozen_binary(&state)?;
    let max = max_array_size().max(1);
    let mut arrays = Vec::new();
    for (c, chunk) in todo.chunks(max).enumerate() {
        let clog = logs.join(format!("array-{c}"));
        std::fs::create_dir_all(&clog)?;
        let job = sub.join(format!("job-{c}.sh"));
        std::fs::write(&job, script(cfg, &first.output.experiment, &binary, &clog))?;
        let mut lines = String::new();
        let mut tasks = Vec::new();
        for (i, r) in chunk.iter().enumerate() {
            let m = std::fs::canonicalize(&runs_dir)?
                .join(format!("{}-seed-{}.toml", r.output.variant, r.train.seed));
            std::fs::write(&m, r.to_toml_string())?;
            lines += &format!("{}\n", m.display());
            tasks.push(Task { run_dir: r.run_dir(), manifest: m, log: clog.join(format!("task-{i}.log")) });
        }
        let list = sub.join(format!("runs-{c}.txt"));
        std::fs::write(&list, lines)?;
        let mut array = format!("--array=0-{}", chunk.len() - 1);
        if cfg.max_running > 0 {
            array += &format!("%{}", cfg.max_running);
        }
        let out = run_cmd(Command::new("sbatch").arg("--parsable").arg(&array).arg(&job).arg(&list))?;
        let job_id = out.trim().split(';').next().unwrap_or("").to_string();
        if job_id.is_empty() {
            bail!("sbatch printed no job id for {}", job.display());
        }
        arrays.push(Array { job_id, tasks });
    }
    let job_ids = arrays.iter().map(|a| a.job_id.clone()).collect();
    let submitted = todo.len();
    sweep.submissions.push(Submission {
        number,
        submitted: crate::rundir::provenance::now(),
        binary: binary.display().to_string(),
        arrays,
    });
    sweep.write(&state)?;
    Ok(Submitted { state_dir: state, job_ids, submitted, skipped })
}
