//! `[slurm]`: how a sweep is submitted as a Slurm job array.

use goalspace_core::PluginConfig;
use serde::{Deserialize, Serialize};

/// `[slurm]`: how the sweep's runs are submitted. Every setting can also be given as a flag of
/// `sweep --backend slurm` (or `--set slurm.KEY=VALUE`).
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmConfig {
    /// `--partition`; empty: the cluster's default partition.
    pub partition: String,
    /// Time limit per task (`--time`, Slurm's format: "MM", "MM:SS", "HH:MM:SS", "D-HH",
    /// "D-HH:MM", "D-HH:MM:SS"; Slurm rounds it up to whole minutes); empty: the partition's. A
    /// run that reaches it checkpoints on the warning signal, requeues its task and continues.
    pub time: String,
    /// CPUs per task (`--cpus-per-task`); with 1 each run trains on one thread.
    pub cpus_per_task: u32,
    /// Memory per task (`--mem`, e.g. "4G"; an ant run with full replay buffers needs ≈ 2G);
    /// empty: the partition's default.
    pub mem: String,
    /// `--account`; empty: the user's default.
    pub account: String,
    /// `--qos`; empty: the default.
    pub qos: String,
    /// Array tasks running at once (`--array=…%N`); 0: no limit.
    pub max_running: u32,
    /// Seconds before the time limit at which the run is warned (`--signal=B:USR1@N`) to
    /// checkpoint and requeue. Slurm may send it up to 60 s earlier.
    pub signal_lead_s: u32,
    /// Further `sbatch` options, passed as they are (e.g. ["--constraint=avx512"]).
    pub extra: Vec<String>,
}

impl Default for SlurmConfig {
    fn default() -> Self {
        Self {
            partition: String::new(),
            time: String::new(),
            cpus_per_task: 1,
            mem: String::new(),
            account: String::new(),
            qos: String::new(),
            max_running: 0,
            signal_lead_s: 120,
            extra: Vec::new(),
        }
    }
}

/// Minutes in a Slurm time limit, or None if it is not one.
pub(crate) fn time_minutes(t: &str) -> Option<f64> {
    let num = |s: &str| s.parse::<u32>().ok().map(f64::from);
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (num(d)?, Some(r)),
        None => (0.0, None),
    };
    let parts: Vec<&str> = rest.unwrap_or(t).split(':').collect();
    if parts.iter().any(|p| p.is_empty() || !p.chars().all(|c| c.is_ascii_digit())) {
        return None;
    }
    let p: Vec<f64> = parts.iter().map(|s| num(s)).collect::<Option<_>>()?;
    let minutes = match (rest.is_some(), p.as_slice()) {
        (false, [m]) => *m,
        (false, [m, s]) => m + s / 60.0,
        (false, [h, m, s]) => h * 60.0 + m + s / 60.0,
        (true, [h]) => h * 60.0,
        (true, [h, m]) => h * 60.0 + m,
        (true, [h, m, s]) => h * 60.0 + m + s / 60.0,
        _ => return None,
    };
    // Slurm keeps time limits in whole minutes, rounded up.
    Some((days * 1440.0 + minutes).ceil())
}

impl PluginConfig for SlurmConfig {
    fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        for (k, v) in [("partition", &self.partition), ("account", &self.account), ("qos", &self.qos)] {
            if v.chars().any(|c| c.is_whitespace() || c == '\'' || c == '"') {
                p.push((
                    k.to_string(),
                    format!("must be one Slurm name without spaces or quotes, got {v:?}"),
                ));
            }
        }
        let limit = time_minutes(&self.time);
        if !self.time.is_empty() && limit.is_none() {
            p.push((
                "time".into(),
                format!(
                    "{:?} is not a Slurm time limit; allowed: \"MM\", \"MM:SS\", \"HH:MM:SS\", \"D-HH\", \"D-HH:MM\", \
                     \"D-HH:MM:SS\"",
                    self.time
                ),
            ));
        }
        // Slurm may send the warning up to 60 s early: with less margin it can arrive as a task
        // starts, and every allocation would end before any progress.
        if let Some(m) = limit
            && m * 60.0 <= self.signal_lead_s as f64 + 60.0
        {
            p.push((
                "signal_lead_s".into(),
                format!(
                    "is {} s but the time limit {:?} is {:.0} s: it must exceed signal_lead_s + 60 s (Slurm may \
                     warn up to 60 s early)",
                    self.signal_lead_s,
                    self.time,
                    m * 60.0
                ),
            ));
        }
        if self.cpus_per_task == 0 {
            p.push(("cpus_per_task".into(), "must be ≥ 1".into()));
        }
        let mem_ok = {
            let digits = self.mem.trim_end_matches(['K', 'M', 'G', 'T']);
            self.mem.len() - digits.len() <= 1
                && !digits.is_empty()
                && digits.chars().all(|c| c.is_ascii_digit())
        };
        if !self.mem.is_empty() && !mem_ok {
            p.push((
                "mem".into(),
                format!("{:?} is not a Slurm memory size; e.g. \"4G\", \"500M\"", self.mem),
            ));
        }
        if self.signal_lead_s < 10 {
            p.push((
                "signal_lead_s".into(),
                format!("must be ≥ 10 s to leave time for a checkpoint, got {}", self.signal_lead_s),
            ));
        }
        for e in &self.extra {
            if !e.starts_with("--") || e.contains(char::is_whitespace) {
                p.push(("extra".into(), format!("each option is one `--name=value` word, got {e:?}")));
            }
        }
        p
    }
}
