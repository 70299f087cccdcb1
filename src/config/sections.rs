//! The `[train]` and `[output]` sections: their settings, defaults and checks.

#[allow(unused_imports)]
use super::*;

/// `[train]`: the schedule of a run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Env steps to train for.
    pub steps: u64,
    /// Seed of every random stream of the run (init, env, agent, goals, evaluation).
    pub seed: u64,
    /// Evaluate every this many env steps (and at the end).
    pub eval_every: u64,
    /// Episodes per evaluation goal (reference: 50).
    pub eval_episodes: usize,
    /// Checkpoint every this many env steps; 0 = only at the end.
    pub checkpoint_every: u64,
    /// One metrics row every this many env steps.
    pub log_every: u64,
}

impl PluginConfig for TrainConfig {
    fn validate(&self) -> Vec<(String, String)> {
        [
            ("steps", self.steps >= 1),
            ("eval_every", self.eval_every >= 1),
            ("eval_episodes", self.eval_episodes >= 1),
            ("log_every", self.log_every >= 1),
        ]
        .into_iter()
        .filter(|(_, ok)| !ok)
        .map(|(k, _)| (k.to_string(), "must be ≥ 1".to_string()))
        .chain((self.eval_episodes > 1_000_000).then(|| {
            (
                "eval_episodes".to_string(),
                format!("{} is over 10^6: every episode is a row the run keeps", self.eval_episodes),
            )
        }))
        .collect()
    }
}

impl PluginConfig for OutputConfig {
    fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        if self.dir.is_empty() {
            p.push(("dir".into(), "must not be empty".into()));
        }
        for (k, v) in [("experiment", &self.experiment), ("variant", &self.variant)] {
            if v.contains(['/', '\\']) || v == ".." {
                p.push((k.to_string(), format!("`{v}` must be a plain name, not a path")));
            }
        }
        p.extend(self.rerun.validate());
        p
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            steps: 1_000_000,
            seed: 0,
            eval_every: 50_000,
            eval_episodes: 50,
            checkpoint_every: 50_000,
            log_every: 1_000,
        }
    }
}

/// `[output]`: where results go: `dir/experiment/variant/seed-<seed>/`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Results go to dir/experiment/variant/seed-<seed>/ (`~/` is the home directory).
    pub dir: String,
    /// Empty = the manifest's file stem.
    pub experiment: String,
    /// Empty = `default`, or the sweep's settings for a sweep run.
    pub variant: String,
    /// `[output.rerun]`: the live Figure 2.
    pub rerun: crate::config::rerun::RerunConfig,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            dir: "runs".into(),
            experiment: String::new(),
            variant: String::new(),
            rerun: crate::config::rerun::RerunConfig::default(),
        }
    }
}
