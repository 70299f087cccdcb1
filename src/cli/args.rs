//! The command line: the top-level commands and their flags (clap).

#[allow(unused_imports)]
use super::*;

#[derive(Parser)]
#[command(
    name = "goalspace",
    version,
    about = "Goal-conditioned hierarchical RL with learned goal representations"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) cmd: Cmd,
}

#[derive(Subcommand)]
pub(crate) enum Cmd {
    /// One line per registered plugin: kind, name, summary.
    List,
    /// Print the fully resolved manifest (and a sweep's runs), or every problem (exit 2).
    Check(CheckArgs),
    /// Train and evaluate every run of a manifest.
    Run(RunArgs),
    /// Run a manifest's [sweep] grid, N runs at a time as separate processes; done runs are
    /// skipped, interrupted ones resumed from their checkpoints, failures do not stop the rest.
    ///
    /// `sweep status DIR` and `sweep cancel DIR` follow and stop a Slurm sweep.
    #[command(args_conflicts_with_subcommands = true)]
    Sweep {
        #[command(subcommand)]
        action: Option<SweepCmd>,
        manifest: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Runs at a time (local backend).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Print what each run would do and stop.
        #[arg(long)]
        dry_run: bool,
        /// `local`: child processes on this machine; `slurm`: one job array, the `[slurm]`
        /// section's settings (or the flags below).
        #[arg(long, value_enum, default_value = "local")]
        backend: Backend,
        #[command(flatten)]
        slurm: SlurmFlags,
    },
    /// A run's training metrics per window of steps: the low level's subgoal progress (initial −
    /// final distance per meta period), |g|, Q values and critic losses, relabelling, the
    /// representation's loss, the final distance of training episodes, steps/s. Reads the run
    /// directory only (a running run too).
    Metrics(MetricsArgs),
    /// The paper's bound (§3) checked exactly on a small grid world: per representation, the
    /// hierarchy's sub-optimality (eq. 2), the theorem's ε (weighted TV) and its bound C·ε, and
    /// the KL claim's ε.
    Theory(TheoryArgs),
    /// A run's evaluations: per step, the success rate and the median final distance at each
    /// evaluation goal (* marks the headline goal). Reads the run directory only.
    Evals(EvalsArgs),
    /// Success across seeds for every run under DIR: summary.{parquet,csv}, a table at the final
    /// and the best step, figure3.png. Incomplete, corrupt or foreign runs are listed, not used.
    Analyze(AnalyzeArgs),
    /// Write synthetic finished runs for benchmarking `analyze` (hidden).
    #[command(hide = true)]
    SynthRuns(SynthRunsArgs),
    /// Figure 4 for Block tasks: f along a trajectory and with the ant's or the block's x,y moved
    /// over a grid, at four time steps; perturb.rrd, perturb.{parquet,csv} and the sensitivity ratio.
    Perturb(PerturbArgs),
    /// What a trained run's high level asks of its low level: deterministic episodes toward a
    /// goal from the checkpoint; per meta period the subgoal's target f(s) + g in maze units
    /// (through the affine map f → x,y fitted on the traced states), whether it lies in a wall
    /// or behind one (a wall on the straight line to it), and how close the agent came to it;
    /// where each episode ends, how far random actions move the agent (is a still agent held by
    /// the world or by its policy). Reads the run's checkpoint only; `--set env.KEY=VALUE` puts
    /// the same policy in a changed env.
    Trace(TraceArgs),
    /// Open a run's .rrd recordings in the Rerun viewer (or say how to install it).
    View(ViewArgs),
    /// A run without its replay buffers, small enough to commit: config, provenance, tables,
    /// recordings and the trained networks (f and the learner's, both levels' actors and critics
    /// with their targets). Every command that reads a run takes it in the run's place; it
    /// cannot be resumed.
    Snapshot(SnapshotArgs),
    /// What an .rrd holds: per entity path, rows, timelines and 2-D points.
    RrdInfo(RrdInfoArgs),
    /// Representation tools.
    #[command(subcommand)]
    Repr(ReprCmd),
    /// Print a plugin's description as JSON.
    #[command(subcommand)]
    Describe(DescribeCmd),
    /// Draw a world top-down.
    #[command(subcommand)]
    Render(RenderCmd),
    /// Env steps/s with random actions on one thread, per env (e.g. `ant_maze ant_push`).
    BenchEnv(BenchEnvArgs),
    /// How far action noise moves the agent: mean ‖Δx,y‖ after 10 and 100 steps of
    /// clip(N(0, sd²)) actions from a settled reset, per sd (the signal a low level explores
    /// with; DIFFERENCES.md compares the ant with MuJoCo's).
    NoiseProbe(NoiseProbeArgs),
    /// GFLOP/s of each matrix-multiply shape of the ant step, f32 against bf16 on AMX, one thread.
    BenchKernels(BenchKernelsArgs),
    /// Time the full training step and its parts (agent steps/s, µs per part; `--env`, default Point Maze).
    Bench(BenchArgs),
}

#[derive(clap::Args)]
pub struct CheckArgs {
    pub manifest: PathBuf,
    /// Override a setting: key.path=value (repeatable; wins over the file and GOALSPACE_*).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(clap::Args)]
pub struct RunArgs {
    pub manifest: PathBuf,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Continue from the run directory's last checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Delete an existing run directory and start over.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar (for scripts).
    #[arg(long)]
    pub quiet: bool,
    #[arg(long, hide = true)]
    pub crash_after_checkpoint: bool,
    /// Test hook: the Nth table file written stops the process halfway through it.
    #[arg(long, hide = true, value_name = "N")]
    pub crash_in_table_write: Option<usize>,
    /// As a Slurm array task: skip a done run, resume one with a checkpoint, start the rest;
    /// record a failure in the run directory; requeue on the time-limit warning.
    #[arg(long, hide = true)]
    pub slurm_task: bool,
    /// With --resume: go on although the precision settings or their kernel path (AMX bf16
    /// or its f32 fallback) differ from the checkpoint's.
    #[arg(long)]
    pub allow_precision_change: bool,
}

#[derive(clap::Args)]
pub struct MetricsArgs {
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Steps per window (`100k`, `25000`, …).
    #[arg(long, default_value = "100k")]
    pub window: String,
    /// Columns to show, comma-separated (default: the diagnostics above that the run logs).
    #[arg(long, value_delimiter = ',')]
    pub columns: Vec<String>,
    /// Also write the table to STEM.parquet and STEM.csv (one run only).
    #[arg(long, value_name = "STEM")]
    pub out: Option<PathBuf>,
    /// Also draw the window means against steps to a PNG: one panel per column, one line per
    /// run (the runs side by side).
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct EvalsArgs {
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Only the last N evaluations.
    #[arg(long)]
    pub last: Option<usize>,
    /// The last row gives, per goal, the first evaluation whose success reached this rate
    /// (over all evaluations, `--last` or not): how soon each goal was learned.
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f64,
    /// Judge the threshold on the mean success of the last K evaluations (as `analyze
    /// --smooth`). 1: each evaluation alone.
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub smooth: usize,
}

#[derive(clap::Args)]
pub struct AnalyzeArgs {
    pub dir: PathBuf,
    /// Where the summary and figure go (default: DIR).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Bootstrap resamples for the IQM interval.
    #[arg(long, default_value_t = 2000)]
    pub bootstrap: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Skip the figure.
    #[arg(long)]
    pub no_figure: bool,
    /// Take runs without a `done` marker too, as far as they got (a campaign in progress).
    #[arg(long)]
    pub partial: bool,
    /// `A,B`: per seed, success(B) − success(A) at the headline goal, its mean and a bootstrap
    /// interval over seeds (e.g. `--pair xy,norl`), beside the unpaired difference over every
    /// seed of each; writes pairs.csv (with each run's kernel path).
    #[arg(long, value_name = "A,B")]
    pub pair: Option<String>,
    /// Steps of the milestone table (success at the headline goal per method; milestones.csv),
    /// e.g. `1M,2M,3M`; default: whichever of 1M, 2M, 3M, 5M and 10M some run has reached.
    #[arg(long, value_name = "STEPS")]
    pub at: Option<String>,
    /// The success rate that counts a goal as learned: per run and evaluation goal, the first
    /// evaluation that reached it (learned_by.csv; with `--pair`, the paired differences).
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f64,
    /// Judge the threshold on the mean success of the last K evaluations (the one judged and
    /// the K − 1 before it): one good evaluation between failures then does not count as
    /// learned. 1: each evaluation alone.
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub smooth: usize,
    /// A span of steps, e.g. `500k`: beside the milestone table, each seed's mean success
    /// over its evaluations in (step − W, step] (one evaluation's success swings), and with
    /// `--pair` the paired differences of those means (pairs_window.csv).
    #[arg(long, value_name = "W")]
    pub window: Option<String>,
}

#[derive(clap::Args)]
pub struct SynthRunsArgs {
    pub dir: PathBuf,
    #[arg(long, default_value_t = 700)]
    pub runs: usize,
    #[arg(long, default_value_t = 200)]
    pub evals: usize,
    #[arg(long, default_value_t = 3)]
    pub goals: usize,
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
}

#[derive(clap::Args)]
pub struct PerturbArgs {
    pub run: PathBuf,
    #[arg(long, default_value_t = 4)]
    pub times: usize,
    /// Offsets per axis.
    #[arg(long, default_value_t = 9)]
    pub grid: usize,
    /// Largest offset (world units).
    #[arg(long, default_value_t = 4.0)]
    pub radius: f32,
    /// The goal of the traced episode, `x,y`; default the env's headline goal (Figure 4's).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub goal: Option<Vec<f32>>,
}

#[derive(clap::Args)]
pub struct TraceArgs {
    pub run: PathBuf,
    /// The goal, `x,y` (the env's goal dims); default the env's headline goal.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub goal: Option<Vec<f32>>,
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A top-down PNG: the maze, the paths and each meta period's subgoal.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
    /// Every meta period to STEM.parquet and STEM.csv.
    #[arg(long, value_name = "STEM")]
    pub table: Option<PathBuf>,
    /// Change an env setting for the trace (repeatable), e.g. `--set env.wall_push_out=0.1`:
    /// what the run's policy does there. A last line names the changes.
    #[arg(long = "set", value_name = "env.KEY=VALUE")]
    pub sets: Vec<String>,
}

#[derive(clap::Args)]
pub struct ViewArgs {
    pub run: PathBuf,
}

#[derive(clap::Args)]
pub struct SnapshotArgs {
    pub run: PathBuf,
    /// The snapshot's folder (created; earlier snapshot files there are replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// Re-evaluate the snapshot at its step and require the run's own evaluation rows there,
    /// bit for bit (on the kernel path the run was trained on).
    #[arg(long)]
    pub verify: bool,
    /// Size limit in MB: the networks and the Parquet tables must fit; the CSV tables and
    /// the .rrd recordings are copied while they fit.
    #[arg(long, default_value_t = 10.0)]
    pub max_mb: f64,
}

#[derive(clap::Args)]
pub struct RrdInfoArgs {
    pub file: PathBuf,
}

#[derive(clap::Args)]
pub struct BenchEnvArgs {
    /// Env names; `name:key=value,key=value` sets env settings (e.g. `ant_maze:images=true`).
    #[arg(required = true)]
    pub envs: Vec<String>,
    #[arg(long, default_value_t = 20000)]
    pub steps: usize,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct NoiseProbeArgs {
    pub env: String,
    /// An env setting, key=value (repeatable), e.g. `--set contact_hz=10`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Action noise stds, in action units.
    #[arg(long, value_delimiter = ',', default_value = "1,3,10")]
    pub sd: Vec<f32>,
    /// Episodes per sd.
    #[arg(long, default_value_t = 40)]
    pub trials: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct BenchKernelsArgs {
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Timed training steps.
    #[arg(long, default_value_t = 2000)]
    pub steps: u64,
    /// Also fill both replay buffers to capacity and report peak memory.
    #[arg(long)]
    pub fill_replay: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// One thread (agent.parallel = false, and the representation's `parallel` where it has one).
    #[arg(long)]
    pub serial: bool,
    /// The env (`point_maze`, `ant_maze`, …).
    #[arg(long, default_value = "point_maze")]
    pub env: String,
    /// A representation setting, key=value (repeatable), e.g. `variant=paper`.
    #[arg(long = "repr-set", value_name = "KEY=VALUE")]
    pub repr_set: Vec<String>,
    /// An agent setting, key=value (repeatable), e.g. `critic_action=hidden`.
    #[arg(long = "agent-set", value_name = "KEY=VALUE")]
    pub agent_set: Vec<String>,
    /// As `run` takes them: `agent.KEY=VALUE` or `representation.KEY=VALUE` (repeatable),
    /// e.g. `--set agent.precision=bf16`; the same as `--agent-set` / `--repr-set`.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
    /// The agent (any registered one; `hiro` is built in).
    #[arg(long, default_value = "hiro")]
    pub agent: String,
    /// Also time the full step by component (env, act, observe, each update, relabelling;
    /// forward, backward, Adam, Polyak inside each).
    #[arg(long)]
    pub profile: bool,
    /// The representation (`xy`, or `norl` to include its update in every step).
    #[arg(long, default_value = "xy")]
    pub representation: String,
}
