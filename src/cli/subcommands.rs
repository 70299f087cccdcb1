//! The subcommands' own commands and flag groups: sweep, describe, render, repr, Slurm, theory.

#[allow(unused_imports)]
use super::*;

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Backend {
    Local,
    Slurm,
}

/// The `[slurm]` settings as flags (they win over the manifest's).
#[derive(clap::Args, Default)]
pub(crate) struct SlurmFlags {
    /// Slurm partition.
    #[arg(long)]
    pub(crate) partition: Option<String>,
    /// Time limit per task ("HH:MM:SS", "D-HH:MM", …).
    #[arg(long)]
    pub(crate) time: Option<String>,
    /// CPUs per task (1: each run on one thread).
    #[arg(long)]
    pub(crate) cpus_per_task: Option<u32>,
    /// Memory per task ("4G").
    #[arg(long)]
    pub(crate) mem: Option<String>,
    #[arg(long)]
    pub(crate) account: Option<String>,
    #[arg(long)]
    pub(crate) qos: Option<String>,
    /// Array tasks running at once.
    #[arg(long)]
    pub(crate) max_running: Option<u32>,
    /// Seconds before the time limit at which a run checkpoints and requeues.
    #[arg(long)]
    pub(crate) signal_lead_s: Option<u32>,
    /// A further sbatch option, `--name=value` (repeatable).
    #[arg(long = "sbatch-option", value_name = "OPTION", allow_hyphen_values = true)]
    pub(crate) sbatch_option: Vec<String>,
}

impl SlurmFlags {
    /// The flags as `--set slurm.KEY=VALUE` overrides (one validation path with the manifest's).
    pub(crate) fn sets(&self) -> Vec<String> {
        let s = |k: &str, v: &Option<String>| {
            v.as_ref().map(|v| format!("slurm.{k}={}", toml::Value::String(v.clone())))
        };
        let n = |k: &str, v: Option<u32>| v.map(|v| format!("slurm.{k}={v}"));
        let mut out: Vec<String> = [
            s("partition", &self.partition),
            s("time", &self.time),
            n("cpus_per_task", self.cpus_per_task),
            s("mem", &self.mem),
            s("account", &self.account),
            s("qos", &self.qos),
            n("max_running", self.max_running),
            n("signal_lead_s", self.signal_lead_s),
        ]
        .into_iter()
        .flatten()
        .collect();
        if !self.sbatch_option.is_empty() {
            let list =
                toml::Value::Array(self.sbatch_option.iter().cloned().map(toml::Value::String).collect());
            out.push(format!("slurm.extra={list}"));
        }
        out
    }
}

#[derive(Subcommand)]
pub(crate) enum SweepCmd {
    /// Per run of a sweep. Given its MANIFEST (a local sweep): done, running (with its pid),
    /// interrupted, failed (with its log) or not started, the steps reached, steps/s, the time
    /// left at that rate and the last success at the headline goal. Given a Slurm sweep's
    /// directory: done, running, pending, failed (with its log), preempted.
    Status {
        /// The sweep's manifest, or a Slurm sweep's experiment directory (output.dir/experiment)
        /// or its .slurm/.
        #[arg(value_name = "MANIFEST|DIR")]
        dir: PathBuf,
        /// As `sweep` takes them (a manifest only).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Project when each run ends with this many processes (a manifest only; default: as
        /// many as are running now, at least 1).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Cancel every job array of a Slurm sweep (finished runs stay).
    Cancel { dir: PathBuf },
}

#[derive(Subcommand)]
pub(crate) enum DescribeCmd {
    /// obs/action dims and bounds, observation names, episode length, goals, success rule;
    /// `--settings`: every setting with its default and doc instead.
    Env {
        name: String,
        /// An env setting, key=value (repeatable), e.g. `--set images=true`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        settings: bool,
    },
    /// Every setting of an agent with its default, its doc and the values a choice allows.
    Agent { name: String },
    /// Every setting of a representation learner with its default, its doc and the values a
    /// choice allows.
    Representation { name: String },
}

#[derive(Subcommand)]
pub(crate) enum RenderCmd {
    /// A top-down PNG of walls, chasms, blocks (start outline, end filled), a rolled-out
    /// trajectory (blue → red in time) and the evaluation goals (green crosses).
    Env {
        name: String,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 500)]
        steps: usize,
        /// `random` (uniform actions) or `zero`; ignored with --from.
        #[arg(long, default_value = "random")]
        policy: String,
        /// Draw a trained run's deterministic policy instead (one episode per evaluation goal, each
        /// its own path from a blue dot to a red one); NAME and --set are then taken from the run.
        #[arg(long)]
        from: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
}

#[derive(Subcommand)]
pub(crate) enum ReprCmd {
    /// Learn MANIFEST's representation offline on data from a behaviour; writes f
    /// (representation.bin), embedding.{parquet,csv} (episode, t, x, y, e0, e1) of held-out
    /// episodes, fit_metrics.{parquet,csv}, and prints the fidelity.
    Fit(fit::FitArgs),
    /// Fidelity of a run's representation: affine R² from f(s) to the true x,y on held-out states
    /// of the trained policy, and Spearman's ρ between embedding and in-maze shortest-path distances.
    Score {
        run: PathBuf,
        /// Deterministic episodes per evaluation goal.
        #[arg(long, default_value_t = 4)]
        episodes: usize,
        /// Random state pairs for the geodesic correlation.
        #[arg(long, default_value_t = 2000)]
        pairs: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Also draw the first episode of each evaluation goal as the paper's Figure 2 panel
        /// (x,y over the maze beside f(s)'s first two dims, black → yellow in time) to this PNG.
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
        /// Also write every scored state's embedding as a table, STEM.parquet and STEM.csv
        /// (episode, eval_goal, t, x, y, e0, e1, …), for analysis of your own.
        #[arg(long, value_name = "STEM")]
        table: Option<PathBuf>,
    },
    /// The paper's Figure 2 from offline fits of the same experience (`repr fit --out DIR`, one
    /// per method and seed): one held-out trajectory over the maze beside each method's f(s) of
    /// the same states, black → yellow in time (STEM.png), every panel its own entity (STEM.rrd),
    /// and per method the median fidelity over its seeds (STEM.csv and .parquet).
    Panels {
        /// Fit directories; a method's fits with several seeds give its median, its first seed
        /// is drawn.
        #[arg(required = true)]
        fits: Vec<PathBuf>,
        #[arg(long, value_name = "STEM")]
        out: PathBuf,
        /// The held-out episode drawn.
        #[arg(long, default_value_t = 0)]
        episode: u64,
    },
}

#[derive(clap::Args)]
pub(crate) struct TheoryArgs {
    /// A grid map file (`#` wall, `.` free, `G` goal); default: the ⊃ maze at 2 × 2 cells per block.
    #[arg(long)]
    pub(crate) map: Option<PathBuf>,
    /// The meta period c, or several (`1,3,5`): a row per c and representation.
    #[arg(long, value_delimiter = ',', default_value = "3")]
    pub(crate) c: Vec<usize>,
    #[arg(long, default_value_t = 0.9)]
    pub(crate) gamma: f64,
    /// The probability that a move is replaced by a uniformly random one (0: deterministic).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) slip: f64,
    /// `l2` or `huber` (with --kappa): D of the low-level objective.
    #[arg(long, default_value = "l2")]
    pub(crate) distance: String,
    #[arg(long, default_value_t = 0.1)]
    pub(crate) kappa: f64,
    /// Representations to compare (default: all of xy, x_only, shuffled, random, constant).
    #[arg(long, value_delimiter = ',')]
    pub(crate) representation: Vec<String>,
    /// Seed of the `shuffled` and `random` representations and of a learner's training.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// A registered learner (`--representation norl`) trains this many updates on random
    /// c-step segments of the grid before it is scored.
    #[arg(long, default_value_t = 2000)]
    pub(crate) updates: usize,
    /// Segments per update.
    #[arg(long, default_value_t = 100)]
    pub(crate) batch: usize,
    /// A setting of the registered learners, key=value (repeatable), e.g. `variant=paper`.
    #[arg(long, value_name = "KEY=VALUE")]
    pub(crate) repr_set: Vec<String>,
    /// One JSON object (the rows with V* and V^hier* per state) instead of the table.
    #[arg(long)]
    pub(crate) json: bool,
    /// Write DIR/<f>-c<c>.png per row: the optimal walk through the maze (left) and its
    /// f(s) (right), black to yellow in time, as the paper's Figure 2 (2-D f only).
    #[arg(long, value_name = "DIR")]
    pub(crate) plot: Option<PathBuf>,
}
