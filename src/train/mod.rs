//! The training/evaluation loop that drives the traits, with checkpoints and result tables.
//!
//! Run directory (docs/design.md): `config.toml` (resolved), `metrics.parquet|csv`,
//! `eval.parquet|csv`, `provenance.json`, `checkpoint/`, and `done`, written last.

pub mod figure;
pub mod observers;
pub mod preempt;
pub mod rerun;
pub mod rollout;

use crate::config::RunConfig;
use crate::rundir::provenance::{self, Provenance};
use crate::train::rollout::{Actors, Episode, Goal, Rollout, TrainStreams};
use anyhow::{Context, bail};
use goalspace_analysis::{Column, ColumnData, write_table};
use goalspace_core::{
    Agent, Env, MetricSink, Mode, Registry, RepresentationLearner, Rng, SuccessRule, rng_stream,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod plugins;
pub use plugins::*;
pub(crate) mod transfer;
pub(crate) use transfer::*;
mod metrics;
pub use metrics::*;
mod eval;
pub use eval::*;
mod tables;
pub use tables::*;
mod checkpoint;
pub use checkpoint::*;
mod saved;
pub use saved::*;
mod engine;
pub use engine::*;

/// Random streams of a run (see `rng_stream`).
pub mod streams {
    pub const INIT: u64 = 1;
    pub const ENV: u64 = 2;
    pub const AGENT: u64 = 3;
    pub const GOALS: u64 = 4;
    pub const FIGURE: u64 = 5;
    /// Evaluation at step s uses stream EVAL + s, so it needs no checkpointed state.
    pub const EVAL: u64 = 1 << 40;
}

#[derive(Clone, Serialize, Deserialize)]
pub struct MetricRow {
    pub step: u64,
    pub episode: u64,
    pub values: Vec<(String, f64)>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EvalRow {
    pub step: u64,
    pub eval_goal: String,
    pub episode: u64,
    pub success: bool,
    pub final_distance: f64,
    pub ret: f64,
}

/// Counters, random streams, the current episode and the result rows: the runner's part of a
/// checkpoint.
#[derive(Clone, Serialize, Deserialize)]
/// (Its serialized form is the checkpoint's `run.bin`: fields keep their order.)
pub struct Progress {
    pub step: u64,
    pub episode: u64,
    pub ep: Episode,
    pub env_rng: Rng,
    pub agent_rng: Rng,
    pub goal_rng: Rng,
    pub ep_return: f64,
    pub window: Window,
    pub metric_rows: Vec<MetricRow>,
    pub eval_rows: Vec<EvalRow>,
}

#[derive(Clone, Copy, Default)]
pub struct RunOptions {
    pub resume: bool,
    pub overwrite: bool,
    pub quiet: bool,
    /// Test hook: abort the process right after the first checkpoint (a crash).
    pub crash_after_checkpoint: bool,
    /// A task of a Slurm array: on the time-limit warning (SIGUSR1) the run requeues its task.
    pub slurm_task: bool,
    /// Resume with other precision settings or another kernel path than the checkpoint's.
    pub allow_precision_change: bool,
}

/// What a finished run reports.
pub struct Outcome {
    pub dir: PathBuf,
    pub eval_rows: Vec<EvalRow>,
    pub skipped: bool,
}
