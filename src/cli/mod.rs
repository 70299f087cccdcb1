//! The command line: every subcommand is a function that returns `Result<(), Failure>`, and
//! [`main_with`] prints a failure in one place. A researcher's own binary calls
//! `goalspace::main_with(registry)` with one more plugin registered (examples/custom_learner.rs).

use crate::config::{Manifest, describe_overrides};
use crate::sweep::{self, slurm};
use crate::tools::{bench, fit, perturb, repr_score, world};
use crate::{report, train};
use clap::{Parser, Subcommand};
use goalspace_core::{Kind, Registry};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "goalspace",
    version,
    about = "Goal-conditioned hierarchical RL with learned goal representations"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// One line per registered plugin: kind, name, summary.
    List,
    /// Print the fully resolved manifest (and a sweep's runs), or every problem (exit 2).
    Check {
        manifest: PathBuf,
        /// Override a setting: key.path=value (repeatable; wins over the file and GOALSPACE_*).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Train and evaluate every run of a manifest.
    Run {
        manifest: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Continue from the run directory's last checkpoint.
        #[arg(long)]
        resume: bool,
        /// Delete an existing run directory and start over.
        #[arg(long)]
        overwrite: bool,
        /// No progress bar (for scripts).
        #[arg(long)]
        quiet: bool,
        #[arg(long, hide = true)]
        crash_after_checkpoint: bool,
        /// Test hook: the Nth table file written stops the process halfway through it.
        #[arg(long, hide = true, value_name = "N")]
        crash_in_table_write: Option<usize>,
        /// As a Slurm array task: skip a done run, resume one with a checkpoint, start the rest;
        /// record a failure in the run directory; requeue on the time-limit warning.
        #[arg(long, hide = true)]
        slurm_task: bool,
        /// With --resume: go on although the precision settings or their kernel path (AMX bf16
        /// or its f32 fallback) differ from the checkpoint's.
        #[arg(long)]
        allow_precision_change: bool,
    },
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
    Metrics {
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Steps per window (`100k`, `25000`, …).
        #[arg(long, default_value = "100k")]
        window: String,
        /// Columns to show, comma-separated (default: the diagnostics above that the run logs).
        #[arg(long, value_delimiter = ',')]
        columns: Vec<String>,
        /// Also write the table to STEM.parquet and STEM.csv (one run only).
        #[arg(long, value_name = "STEM")]
        out: Option<PathBuf>,
        /// Also draw the window means against steps to a PNG: one panel per column, one line per
        /// run (the runs side by side).
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
    },
    /// The paper's bound (§3) checked exactly on a small grid world: per representation, the
    /// hierarchy's sub-optimality (eq. 2), the theorem's ε (weighted TV) and its bound C·ε, and
    /// the KL claim's ε.
    Theory(TheoryArgs),
    /// A run's evaluations: per step, the success rate and the median final distance at each
    /// evaluation goal (* marks the headline goal). Reads the run directory only.
    Evals {
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Only the last N evaluations.
        #[arg(long)]
        last: Option<usize>,
        /// The last row gives, per goal, the first evaluation whose success reached this rate
        /// (over all evaluations, `--last` or not): how soon each goal was learned.
        #[arg(long, default_value_t = 0.5)]
        threshold: f64,
        /// Judge the threshold on the mean success of the last K evaluations (as `analyze
        /// --smooth`). 1: each evaluation alone.
        #[arg(long, default_value_t = 1, value_name = "K")]
        smooth: usize,
    },
    /// Success across seeds for every run under DIR: summary.{parquet,csv}, a table at the final
    /// and the best step, figure3.png. Incomplete, corrupt or foreign runs are listed, not used.
    Analyze {
        dir: PathBuf,
        /// Where the summary and figure go (default: DIR).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Bootstrap resamples for the IQM interval.
        #[arg(long, default_value_t = 2000)]
        bootstrap: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Skip the figure.
        #[arg(long)]
        no_figure: bool,
        /// Take runs without a `done` marker too, as far as they got (a campaign in progress).
        #[arg(long)]
        partial: bool,
        /// `A,B`: per seed, success(B) − success(A) at the headline goal, its mean and a bootstrap
        /// interval over seeds (e.g. `--pair xy,norl`), beside the unpaired difference over every
        /// seed of each; writes pairs.csv (with each run's kernel path).
        #[arg(long, value_name = "A,B")]
        pair: Option<String>,
        /// Steps of the milestone table (success at the headline goal per method; milestones.csv),
        /// e.g. `1M,2M,3M`; default: whichever of 1M, 2M, 3M, 5M and 10M some run has reached.
        #[arg(long, value_name = "STEPS")]
        at: Option<String>,
        /// The success rate that counts a goal as learned: per run and evaluation goal, the first
        /// evaluation that reached it (learned_by.csv; with `--pair`, the paired differences).
        #[arg(long, default_value_t = 0.5)]
        threshold: f64,
        /// Judge the threshold on the mean success of the last K evaluations (the one judged and
        /// the K − 1 before it): one good evaluation between failures then does not count as
        /// learned. 1: each evaluation alone.
        #[arg(long, default_value_t = 1, value_name = "K")]
        smooth: usize,
        /// A span of steps, e.g. `500k`: beside the milestone table, each seed's mean success
        /// over its evaluations in (step − W, step] (one evaluation's success swings), and with
        /// `--pair` the paired differences of those means (pairs_window.csv).
        #[arg(long, value_name = "W")]
        window: Option<String>,
    },
    /// Write synthetic finished runs for benchmarking `analyze` (hidden).
    #[command(hide = true)]
    SynthRuns {
        dir: PathBuf,
        #[arg(long, default_value_t = 700)]
        runs: usize,
        #[arg(long, default_value_t = 200)]
        evals: usize,
        #[arg(long, default_value_t = 3)]
        goals: usize,
        #[arg(long, default_value_t = 10)]
        episodes: usize,
    },
    /// Figure 4 for Block tasks: f along a trajectory and with the ant's or the block's x,y moved
    /// over a grid, at four time steps; perturb.rrd, perturb.{parquet,csv} and the sensitivity ratio.
    Perturb {
        run: PathBuf,
        #[arg(long, default_value_t = 4)]
        times: usize,
        /// Offsets per axis.
        #[arg(long, default_value_t = 9)]
        grid: usize,
        /// Largest offset (world units).
        #[arg(long, default_value_t = 4.0)]
        radius: f32,
        /// The goal of the traced episode, `x,y`; default the env's headline goal (Figure 4's).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        goal: Option<Vec<f32>>,
    },
    /// What a trained run's high level asks of its low level: deterministic episodes toward a
    /// goal from the checkpoint; per meta period the subgoal's target f(s) + g in maze units
    /// (through the affine map f → x,y fitted on the traced states), whether it lies in a wall
    /// or behind one (a wall on the straight line to it), and how close the agent came to it;
    /// where each episode ends, how far random actions move the agent (is a still agent held by
    /// the world or by its policy). Reads the run's checkpoint only; `--set env.KEY=VALUE` puts
    /// the same policy in a changed env.
    Trace {
        run: PathBuf,
        /// The goal, `x,y` (the env's goal dims); default the env's headline goal.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        goal: Option<Vec<f32>>,
        #[arg(long, default_value_t = 5)]
        episodes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// A top-down PNG: the maze, the paths and each meta period's subgoal.
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
        /// Every meta period to STEM.parquet and STEM.csv.
        #[arg(long, value_name = "STEM")]
        table: Option<PathBuf>,
        /// Change an env setting for the trace (repeatable), e.g. `--set env.wall_push_out=0.1`:
        /// what the run's policy does there. A last line names the changes.
        #[arg(long = "set", value_name = "env.KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Open a run's .rrd recordings in the Rerun viewer (or say how to install it).
    View { run: PathBuf },
    /// A run without its replay buffers, small enough to commit: config, provenance, tables,
    /// recordings and the trained networks (f and the learner's, both levels' actors and critics
    /// with their targets). Every command that reads a run takes it in the run's place; it
    /// cannot be resumed.
    Snapshot {
        run: PathBuf,
        /// The snapshot's folder (created; earlier snapshot files there are replaced).
        #[arg(long)]
        out: PathBuf,
        /// Re-evaluate the snapshot at its step and require the run's own evaluation rows there,
        /// bit for bit (on the kernel path the run was trained on).
        #[arg(long)]
        verify: bool,
        /// Size limit in MB: the networks and the Parquet tables must fit; the CSV tables and
        /// the .rrd recordings are copied while they fit.
        #[arg(long, default_value_t = 10.0)]
        max_mb: f64,
    },
    /// What an .rrd holds: per entity path, rows, timelines and 2-D points.
    RrdInfo { file: PathBuf },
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
    BenchEnv {
        /// Env names; `name:key=value,key=value` sets env settings (e.g. `ant_maze:images=true`).
        #[arg(required = true)]
        envs: Vec<String>,
        #[arg(long, default_value_t = 20000)]
        steps: usize,
        #[arg(long)]
        json: bool,
    },
    /// How far action noise moves the agent: mean ‖Δx,y‖ after 10 and 100 steps of
    /// clip(N(0, sd²)) actions from a settled reset, per sd (the signal a low level explores
    /// with; DIFFERENCES.md compares the ant with MuJoCo's).
    NoiseProbe {
        env: String,
        /// An env setting, key=value (repeatable), e.g. `--set contact_hz=10`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Action noise stds, in action units.
        #[arg(long, value_delimiter = ',', default_value = "1,3,10")]
        sd: Vec<f32>,
        /// Episodes per sd.
        #[arg(long, default_value_t = 40)]
        trials: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
    /// GFLOP/s of each matrix-multiply shape of the ant step, f32 against bf16 on AMX, one thread.
    BenchKernels {
        #[arg(long)]
        json: bool,
    },
    /// Time the full training step and its parts (agent steps/s, µs per part; `--env`, default Point Maze).
    Bench {
        /// Timed training steps.
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Also fill both replay buffers to capacity and report peak memory.
        #[arg(long)]
        fill_replay: bool,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// One thread (agent.parallel = false, and the representation's `parallel` where it has one).
        #[arg(long)]
        serial: bool,
        /// The env (`point_maze`, `ant_maze`, …).
        #[arg(long, default_value = "point_maze")]
        env: String,
        /// A representation setting, key=value (repeatable), e.g. `variant=paper`.
        #[arg(long = "repr-set", value_name = "KEY=VALUE")]
        repr_set: Vec<String>,
        /// An agent setting, key=value (repeatable), e.g. `critic_action=hidden`.
        #[arg(long = "agent-set", value_name = "KEY=VALUE")]
        agent_set: Vec<String>,
        /// As `run` takes them: `agent.KEY=VALUE` or `representation.KEY=VALUE` (repeatable),
        /// e.g. `--set agent.precision=bf16`; the same as `--agent-set` / `--repr-set`.
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
        /// The agent (any registered one; `hiro` is built in).
        #[arg(long, default_value = "hiro")]
        agent: String,
        /// Also time the full step by component (env, act, observe, each update, relabelling;
        /// forward, backward, Adam, Polyak inside each).
        #[arg(long)]
        profile: bool,
        /// The representation (`xy`, or `norl` to include its update in every step).
        #[arg(long, default_value = "xy")]
        representation: String,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Backend {
    Local,
    Slurm,
}

/// The `[slurm]` settings as flags (they win over the manifest's).
#[derive(clap::Args, Default)]
struct SlurmFlags {
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Time limit per task ("HH:MM:SS", "D-HH:MM", …).
    #[arg(long)]
    time: Option<String>,
    /// CPUs per task (1: each run on one thread).
    #[arg(long)]
    cpus_per_task: Option<u32>,
    /// Memory per task ("4G").
    #[arg(long)]
    mem: Option<String>,
    #[arg(long)]
    account: Option<String>,
    #[arg(long)]
    qos: Option<String>,
    /// Array tasks running at once.
    #[arg(long)]
    max_running: Option<u32>,
    /// Seconds before the time limit at which a run checkpoints and requeues.
    #[arg(long)]
    signal_lead_s: Option<u32>,
    /// A further sbatch option, `--name=value` (repeatable).
    #[arg(long = "sbatch-option", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch_option: Vec<String>,
}

impl SlurmFlags {
    /// The flags as `--set slurm.KEY=VALUE` overrides (one validation path with the manifest's).
    fn sets(&self) -> Vec<String> {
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
enum SweepCmd {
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
enum DescribeCmd {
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
enum RenderCmd {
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
enum ReprCmd {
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
}

/// Why a command failed, and the exit status that says so.
pub enum Failure {
    /// A manifest or a setting is wrong: its problems, printed as they are; exit 2.
    Problems(String),
    /// Bad input other than a manifest (an unknown env, a bad `--set`): exit 2.
    Usage(anyhow::Error),
    /// Anything else: exit 1.
    Error(anyhow::Error),
    /// The command printed its own report (a sweep with failed runs): exit 1.
    Reported,
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Error(e)
    }
}

type Done = Result<(), Failure>;

/// Parse the command line and run it with `reg`'s plugins.
pub fn main_with(reg: Registry) -> ExitCode {
    // `goalspace check big.toml | head` should stop quietly, not panic on a closed pipe.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Denormals flushed to zero, as in the reference's TensorFlow (DIFFERENCES.md): the numbers
    // of every command are computed on this thread or in its mode.
    goalspace_core::flush_denormals();
    let cli = Cli::parse();
    match dispatch(&reg, cli.cmd) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Problems(p)) => {
            eprint!("{p}");
            ExitCode::from(2)
        }
        Err(Failure::Usage(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Error(e)) => match e.downcast_ref::<crate::train::preempt::Preempted>() {
            // Stopped on a signal, cleanly: the conventional 128 + signal.
            Some(p) => {
                eprintln!("{p}");
                ExitCode::from(128 + p.signal as u8)
            }
            None => {
                eprintln!("error: {e:#}");
                ExitCode::FAILURE
            }
        },
        Err(Failure::Reported) => ExitCode::FAILURE,
    }
}

/// The manifest's runs, or its problems as a failure.
fn load_runs(
    manifest: &std::path::Path,
    set: &[String],
    reg: &Registry,
) -> Result<(bool, Vec<crate::config::RunConfig>), Failure> {
    Manifest::load_any(reg, manifest, set)
        .and_then(|m| m.runs(reg).map(|r| (m.is_sweep(), r)))
        .map_err(|p| Failure::Problems(format!("{}: {p}", manifest.display())))
}

fn dispatch(reg: &Registry, cmd: Cmd) -> Done {
    match cmd {
        Cmd::List => {
            for (k, n, s) in reg.list() {
                println!("{}\t{n}\t{s}", k.section());
            }
            Ok(())
        }
        Cmd::Check { manifest, set } => check(reg, &manifest, &set),
        Cmd::Run {
            manifest,
            set,
            resume,
            overwrite,
            quiet,
            crash_after_checkpoint,
            crash_in_table_write,
            slurm_task,
            allow_precision_change,
        } => {
            if let Some(n) = crash_in_table_write {
                goalspace_analysis::CRASH_AT_TABLE_WRITE.store(n, std::sync::atomic::Ordering::SeqCst);
            }
            let opts = train::RunOptions {
                resume,
                overwrite,
                quiet,
                crash_after_checkpoint,
                slurm_task,
                allow_precision_change,
            };
            crate::train::preempt::install();
            if slurm_task {
                slurm_task_run(reg, &manifest, &set, opts)
            } else {
                run(reg, &manifest, &set, opts)
            }
        }
        Cmd::Repr(ReprCmd::Fit(args)) => repr_fit(reg, args),
        Cmd::Repr(ReprCmd::Score { run, episodes, pairs, seed, plot, table }) => {
            let outputs = repr_score::ScoreOutputs { plot: plot.as_deref(), table: table.as_deref() };
            let s = repr_score::score(reg, &run, episodes, pairs, seed, outputs)?;
            println!("step {}", s.step);
            println!("states {}", s.states);
            println!("affine_r2 {:.4}", s.affine_r2);
            match s.geodesic_spearman {
                Some(r) => println!("geodesic_spearman {r:.4} ({} pairs)", s.pairs),
                None => println!("geodesic_spearman - (the env has no maze map)"),
            }
            let [a, b] = s.f_per_xy;
            println!("f_per_xy_unit {a:.4} {b:.4} (the affine map x,y -> f: its singular values)");
            print_sensitivity(&s.sensitivity);
            if let Some(png) = &plot {
                println!(
                    "embedding plot (x,y over the maze | f(s), black → yellow in time): {}",
                    png.display()
                );
            }
            if let Some(stem) = &table {
                println!("embedding table: {} (and .csv)", stem.with_extension("parquet").display());
            }
            Ok(())
        }
        Cmd::Sweep { action: Some(SweepCmd::Status { dir, set, jobs }), .. } if dir.is_file() => {
            local_status(reg, &dir, &set, jobs)
        }
        Cmd::Sweep { action: Some(SweepCmd::Status { dir, .. }), .. } if !dir.exists() => {
            Err(Failure::Usage(anyhow::anyhow!(
                "{}: no such file or directory; `sweep status` takes a sweep's manifest or a Slurm sweep's \
                 experiment directory",
                dir.display()
            )))
        }
        Cmd::Sweep { action: Some(SweepCmd::Status { dir, .. }), .. } => slurm_status(&dir),
        Cmd::Sweep { action: Some(SweepCmd::Cancel { dir }), .. } => {
            let jobs = slurm::cancel(&dir).map_err(Failure::Usage)?;
            println!("cancelled job array(s) {}", jobs.join(", "));
            Ok(())
        }
        Cmd::Sweep { action: None, manifest, set, jobs, dry_run, backend, slurm } => {
            let Some(manifest) = manifest else {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "sweep needs a MANIFEST (or `sweep status DIR`, `sweep cancel DIR`)"
                )));
            };
            let flags = slurm.sets();
            match backend {
                Backend::Local if !flags.is_empty() => Err(Failure::Usage(anyhow::anyhow!(
                    "the Slurm flags ({}) need --backend slurm",
                    flags.join(", ")
                ))),
                Backend::Local => sweep_cmd(reg, &manifest, &set, jobs, dry_run),
                Backend::Slurm => slurm_submit(reg, &manifest, &[set, flags].concat(), dry_run),
            }
        }
        Cmd::Analyze {
            dir,
            out,
            bootstrap,
            seed,
            no_figure,
            partial,
            pair,
            at,
            threshold,
            smooth,
            window,
        } => {
            if !(0.0..=1.0).contains(&threshold) {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "--threshold {threshold}: a success rate, between 0 and 1"
                )));
            }
            if smooth == 0 {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "--smooth 0: a number of evaluations, 1 (each alone) or more"
                )));
            }
            let out = out.unwrap_or_else(|| dir.clone());
            let pair = match pair.as_deref().map(|p| p.split_once(',')) {
                None => None,
                Some(Some((a, b))) if !a.is_empty() && !b.is_empty() => Some((a.trim(), b.trim())),
                Some(_) => {
                    return Err(Failure::Usage(anyhow::anyhow!(
                        "--pair takes two representation names, A,B (e.g. xy,norl)"
                    )));
                }
            };
            let at = match at.as_deref().map(report::parse_steps) {
                None => None,
                Some(Ok(v)) => Some(v),
                Some(Err(e)) => return Err(Failure::Usage(anyhow::anyhow!("--at: {e}"))),
            };
            let window = window.as_deref().map(|w| one_step_count("--window", w, "500k")).transpose()?;
            let opts = report::Options {
                reps: bootstrap,
                seed,
                figure: !no_figure,
                partial,
                pair,
                at,
                threshold,
                smooth,
                window,
            };
            let rep = report::analyze(reg, &dir, &out, opts)?;
            println!("{} runs aggregated, {} left out", rep.runs, rep.skipped.len());
            for s in &rep.skipped {
                println!("left out: {}: {}", s.dir.display(), s.why);
            }
            for (env, g) in &rep.headline {
                println!("{env}: headline goal {g}");
            }
            report::print_table(&rep.rows, &rep.headline, &rep.seeds);
            report::print_milestones(&rep.milestones);
            report::print_commits(&rep.commits);
            if let Some(p) = &rep.pairs {
                report::print_pairs(p);
            }
            if let Some(p) = &rep.pairs_window {
                report::print_pairs(p);
            }
            if let Some(p) = &rep.pairs_distance {
                report::print_pairs(p);
            }
            report::print_learned(&rep.learned);
            println!("wrote {} (and .csv)", rep.summary.display());
            if let Some(m) = bench::peak_rss_mib() {
                println!("peak resident memory {m:.0} MiB");
            }
            if let Some(f) = rep.figure {
                println!("wrote {}", f.display());
            }
            println!("wrote {}", rep.distances.display());
            if let Some(f) = rep.figure_distance {
                println!("wrote {}", f.display());
            }
            Ok(())
        }
        Cmd::Metrics { runs, window, columns, out, plot } => {
            let window = one_step_count("--window", &window, "100k")?;
            if out.is_some() && runs.len() > 1 {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "--out writes one run's table; {} runs given",
                    runs.len()
                )));
            }
            let mut drawn = Vec::new();
            let read = each_run(&runs, |run| {
                let df = goalspace_analysis::read_run_table(run, "metrics")?;
                let w = goalspace_analysis::windows::windows(&df, window, &columns)?;
                print_windows(run, &w);
                if let Some(stem) = &out {
                    goalspace_analysis::write_table(stem, w.columns())?;
                    println!("wrote {} (and .csv)", stem.with_extension("parquet").display());
                }
                if plot.is_some() {
                    drawn.push((report::run_label(run), w));
                }
                Ok(())
            });
            // The figure of the runs that could be read, even when some could not (said above).
            if let Some(png) = &plot {
                if drawn.is_empty() {
                    return Err(Failure::Usage(anyhow::anyhow!(
                        "no run could be read; {} not drawn",
                        png.display()
                    )));
                }
                report::metrics_png(png, &drawn)?;
                println!("wrote {}", png.display());
            }
            read
        }
        Cmd::Theory(o) => theory_cmd(reg, o),
        Cmd::Evals { runs, last, threshold, smooth } => {
            if smooth == 0 {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "--smooth 0: a number of evaluations, 1 (each alone) or more"
                )));
            }
            each_run(&runs, |run| {
                let df = goalspace_analysis::read_run_table(run, "eval")?;
                let summary = goalspace_analysis::eval_summary(&df)
                    .map_err(|e| anyhow::anyhow!("{}: eval table: {e}", run.display()))?;
                let headline = report::headline_label(reg, run);
                print_evals(run, &summary, headline.as_deref(), last, (threshold, smooth))
            })
        }
        Cmd::SynthRuns { dir, runs, evals, goals, episodes } => {
            Ok(report::synth_runs(&dir, runs, evals, goals, episodes)?)
        }
        Cmd::Perturb { run, times, grid, radius, goal } => {
            let r = perturb::perturb(reg, &run, times, grid, radius, goal)?;
            println!("trajectory toward {}", train::goal_label(&r.goal));
            println!("mean shift of f: ant x,y moved {:.4}, block x,y moved {:.4}", r.ant_mean, r.block_mean);
            println!("sensitivity ratio (block / ant) {:.3}", r.ratio);
            println!("wrote {} (and .csv), {}", r.table.display(), r.rrd.display());
            Ok(())
        }
        Cmd::Trace { run, goal, episodes, seed, plot, table, sets } => {
            let t = crate::tools::trace::trace(reg, &run, goal, episodes, seed, &sets)?;
            t.print(&run);
            if !sets.is_empty() {
                println!("env changed from the run's: {}", sets.join(" "));
            }
            if let Some(stem) = &table {
                t.write(stem)?;
                println!("wrote {} (and .csv)", stem.with_extension("parquet").display());
            }
            if let Some(png) = &plot {
                t.png(png)?;
                println!("wrote {}", png.display());
            }
            Ok(())
        }
        Cmd::View { run } => Ok(perturb::view(&run)?),
        Cmd::Snapshot { run, out, verify, max_mb } => {
            if max_mb.is_nan() || max_mb <= 0.0 {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "--max-mb must be a positive number of MB, got {max_mb}"
                )));
            }
            let r = crate::rundir::snapshot::snapshot(reg, &run, &out, verify, (max_mb * 1e6) as u64)?;
            for (name, bytes) in &r.files {
                println!("{:>12}  {name}", bytes);
            }
            for (name, bytes) in &r.left_out {
                println!("{:>12}  {name} left out (over --max-mb {max_mb})", bytes);
            }
            println!(
                "snapshot of {} at step {} in {}: {:.2} MB",
                run.display(),
                r.step,
                r.out.display(),
                r.total_bytes() as f64 / 1e6
            );
            if let Some(n) = r.verified {
                println!(
                    "verified: its evaluation at step {} equals the run's, {n} episodes bit for bit",
                    r.step
                );
            }
            Ok(())
        }
        Cmd::RrdInfo { file } => {
            for (path, (rows, timelines, points)) in perturb::rrd_info(&file)? {
                println!("{path}\trows {rows}\ttimelines {}\tpoints {points}", timelines.join(","));
            }
            Ok(())
        }
        Cmd::Describe(DescribeCmd::Env { name, settings: true, .. }) => {
            describe_settings(reg, Kind::Env, &name)
        }
        Cmd::Describe(DescribeCmd::Agent { name }) => describe_settings(reg, Kind::Agent, &name),
        Cmd::Describe(DescribeCmd::Representation { name }) => {
            describe_settings(reg, Kind::Representation, &name)
        }
        Cmd::Describe(DescribeCmd::Env { name, set, .. }) => {
            let env = world::build(reg, &name, &set).map_err(Failure::Usage)?;
            println!(
                "{}",
                serde_json::to_string_pretty(&world::describe(env.as_ref())).unwrap_or_default()
            );
            Ok(())
        }
        Cmd::Render(RenderCmd::Env { name, out, steps, policy, seed, set, from }) => {
            match &from {
                Some(run) => world::render_run(reg, run, &out, seed)?,
                None => world::build(reg, &name, &set)
                    .and_then(|mut env| world::render(env.as_mut(), &out, steps, &policy, seed))?,
            }
            println!("wrote {}", out.display());
            Ok(())
        }
        Cmd::BenchEnv { envs, steps, json } => bench_env(reg, &envs, steps, json),
        Cmd::NoiseProbe { env, set, sd, trials, seed, json } => {
            if trials == 0 || sd.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "--trials must be ≥ 1 and every --sd a finite number ≥ 0 (got {trials}, {sd:?})"
                )));
            }
            let mut e =
                world::build(reg, &env, &set).map_err(|e| Failure::Usage(e.context(env.clone())))?;
            let rows = world::noise_probe(e.as_mut(), &sd, trials, seed);
            if json {
                let rows: Vec<_> = rows
                    .iter()
                    .map(|(sd, d10, d100)| serde_json::json!({"sd": sd, "after_10": d10, "after_100": d100}))
                    .collect();
                println!("{}", serde_json::json!({"env": env, "set": set, "trials": trials, "rows": rows}));
            } else {
                let sets: String = set.iter().map(|s| format!(" {s}")).collect();
                println!("{env}{sets}: mean ‖Δx,y‖ over {trials} episodes per sd");
                println!("{:>8} {:>14} {:>15}", "sd", "after 10 steps", "after 100 steps");
                for (sd, d10, d100) in rows {
                    println!("{sd:>8} {d10:>14.4} {d100:>15.4}");
                }
            }
            Ok(())
        }
        Cmd::BenchKernels { json } => Ok(bench::kernels(json)?),
        Cmd::Bench {
            steps,
            fill_replay,
            json,
            serial,
            agent,
            profile,
            representation,
            env,
            mut repr_set,
            mut agent_set,
            set,
        } => {
            for raw in set {
                match raw.split_once('.') {
                    Some(("agent", rest)) => agent_set.push(rest.to_string()),
                    Some(("representation", rest)) => repr_set.push(rest.to_string()),
                    _ => {
                        return Err(Failure::Usage(anyhow::anyhow!(
                            "--set {raw}: bench takes agent.KEY=VALUE or representation.KEY=VALUE (the env is --env)"
                        )));
                    }
                }
            }
            let args = bench::BenchArgs {
                steps,
                fill_replay,
                json,
                serial,
                agent: &agent,
                repr: &representation,
                env_name: &env,
                repr_sets: &repr_set,
                agent_sets: &agent_set,
                profile,
            };
            Ok(bench::run(reg, args)?)
        }
    }
}

/// Every setting of a plugin with its default and doc.
fn describe_settings(reg: &Registry, kind: Kind, name: &str) -> Done {
    print!("{}", crate::tools::describe::settings(reg, kind, name).map_err(Failure::Usage)?);
    Ok(())
}

/// The fully resolved manifest, or a sweep's runs and each one's resolved manifest.
fn check(reg: &Registry, manifest: &std::path::Path, set: &[String]) -> Done {
    let (sweep, runs) = load_runs(manifest, set, reg)?;
    // What only building the plugins finds (a setting that depends on the env, e.g. an
    // observation entry named in representation.hide): each run is built once, nothing written.
    // Only the plugins' settings decide whether a build succeeds (the seed only draws the initial
    // weights), so each distinct combination is built once (Figure 3: 1080 runs, 1.2 s).
    let mut seen = std::collections::HashSet::new();
    let problems: Vec<String> = runs
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            let key = format!("{:?} {:?} {:?} {:?}", r.env, r.agent, r.representation, r.transfer);
            if !seen.insert(key) {
                return None;
            }
            let e = train::build(reg, r).err()?;
            Some(if sweep {
                format!("run {i} ({}): {e:#}", describe_overrides(&r.overrides))
            } else {
                format!("{e:#}")
            })
        })
        .collect();
    if !problems.is_empty() {
        return Err(Failure::Problems(format!("{}: {}", manifest.display(), problems.join("\n"))));
    }
    if !sweep {
        print!("{}", runs[0].to_toml_string());
        return Ok(());
    }
    println!("# sweep: {} runs", runs.len());
    for (i, r) in runs.iter().enumerate() {
        println!("# run {i}: {} -> {}", describe_overrides(&r.overrides), r.run_dir().display());
    }
    for (i, r) in runs.iter().enumerate() {
        println!("\n# ---- run {i}: {}\n{}", describe_overrides(&r.overrides), r.to_toml_string());
    }
    Ok(())
}

/// Every run of a manifest, one after another, each ending with its success table.
fn run(reg: &Registry, manifest: &std::path::Path, set: &[String], opts: train::RunOptions) -> Done {
    let (_, runs) = load_runs(manifest, set, reg)?;
    let n = runs.len();
    for (i, cfg) in runs.iter().enumerate() {
        if n > 1 {
            println!("run {}/{n}: {}", i + 1, describe_overrides(&cfg.overrides));
        }
        let out = train::run(reg, cfg, opts)?;
        if out.skipped {
            println!("{} is done already (use --overwrite to redo it)", out.dir.display());
        }
        println!("{}", out.dir.display());
        print!("{}", train::success_table(&out.eval_rows));
        let png = out.dir.join("embedding.png");
        if png.exists() {
            println!("embedding plot (x,y over the maze | f(s), black → yellow in time): {}", png.display());
        }
    }
    Ok(())
}

fn repr_fit(reg: &Registry, args: fit::FitArgs) -> Done {
    let r = fit::fit(reg, args)?;
    if r.segments > 0 {
        println!("segments {}", r.segments);
    }
    if let (Some(a), Some(b)) = (r.first_loss, r.last_loss) {
        println!("repr_loss {a:.4} -> {b:.4}");
    }
    println!("held-out states {}", r.states);
    println!("affine_r2 {:.4}", r.affine_r2);
    match r.geodesic {
        Some((rho, n)) => println!("geodesic_spearman {rho:.4} ({n} pairs)"),
        None => println!("geodesic_spearman - (the env has no maze map)"),
    }
    print_sensitivity(&r.sensitivity);
    println!("wrote {}", r.out.display());
    Ok(())
}

/// What f encodes: the entries f moves most for, a line each (the rest summed).
fn print_sensitivity(s: &[(String, f64, f64)]) {
    println!("sensitivity: mean |f(s + std_j e_j) - f(s)| per observation entry j, largest first");
    for (name, d, sd) in s.iter().take(8) {
        println!("sensitivity {name} {d:.4} (std {sd:.4})");
    }
    if s.len() > 8 {
        let rest: f64 = s[8..].iter().map(|x| x.1).sum();
        println!("sensitivity the other {} entries {rest:.4} in all", s.len() - 8);
    }
}

/// A sweep's runs, `jobs` at a time; one line per run at the end, exit 1 if any failed or
/// conflicts with a finished run.
fn sweep_cmd(reg: &Registry, manifest: &std::path::Path, set: &[String], jobs: usize, dry_run: bool) -> Done {
    let (_, runs) = load_runs(manifest, set, reg)?;
    if dry_run {
        sweep::dry_run(reg, &runs);
        return Ok(());
    }
    let st = sweep::run(reg, &runs, jobs)?;
    let failed =
        st.iter().filter(|s| ["FAILED", "failed", "CONFLICT"].iter().any(|p| s.state.starts_with(p))).count();
    for (i, s) in st.iter().enumerate() {
        println!("run {i}: {} [{}] {} ({:.0} s)", s.dir.display(), s.overrides, s.state, s.seconds);
    }
    println!("{} runs, {} failed", st.len(), failed);
    if failed > 0 { Err(Failure::Reported) } else { Ok(()) }
}

/// `sweep --backend slurm`: validate everything, then submit the runs that are not done.
fn slurm_submit(reg: &Registry, manifest: &std::path::Path, set: &[String], dry_run: bool) -> Done {
    let m = Manifest::load_any(reg, manifest, set)
        .map_err(|p| Failure::Problems(format!("{}: {p}", manifest.display())))?;
    let cfg = m.slurm().map_err(|p| Failure::Problems(format!("{}: {p}", manifest.display())))?;
    let runs = m.runs(reg).map_err(|p| Failure::Problems(format!("{}: {p}", manifest.display())))?;
    if dry_run {
        sweep::dry_run(reg, &runs);
        return Ok(());
    }
    let s = slurm::submit(reg, manifest, &runs, &cfg)?;
    for (d, why) in &s.skipped {
        println!("not submitted: {} ({why})", d.display());
    }
    if s.submitted == 0 {
        println!("nothing to submit: all {} runs are done or queued already", runs.len());
        return Ok(());
    }
    let exp = s.state_dir.parent().unwrap_or(&s.state_dir);
    println!(
        "submitted {} run(s) as job array(s) {} (state in {})",
        s.submitted,
        s.job_ids.join(", "),
        s.state_dir.display()
    );
    println!("follow it: goalspace sweep status {}   (squeue -j {})", exp.display(), s.job_ids.join(","));
    println!("stop it:   goalspace sweep cancel {}", exp.display());
    Ok(())
}

/// Run `each` on every run directory; one that cannot be read is reported and the rest go on;
/// files are skipped (a glob like `*/seed-*` also matches the runs' lock files). Any failure
/// makes the exit 2.
fn each_run(runs: &[PathBuf], mut each: impl FnMut(&std::path::Path) -> anyhow::Result<()>) -> Done {
    let (mut failed, mut shown) = (0, 0);
    for run in runs {
        // A file is no run: said, not counted as a failure; a run's own lock file (`seed-0.lock`
        // beside `seed-0/`, which a glob also matches) is passed over in silence.
        if run.exists() && !run.is_dir() {
            let is_lock_of_a_run =
                run.extension().is_some_and(|e| e == "lock") && run.with_extension("").is_dir();
            if !is_lock_of_a_run {
                eprintln!("skipped {}: not a run directory", run.display());
            }
            continue;
        }
        if shown > 0 {
            println!();
        }
        shown += 1;
        if let Err(e) = each(run) {
            eprintln!("error: {e:#}");
            failed += 1;
        }
    }
    if failed > 0 {
        return Err(Failure::Usage(anyhow::anyhow!("{failed} of {} runs could not be read", runs.len())));
    }
    Ok(())
}

#[derive(clap::Args)]
struct TheoryArgs {
    /// A grid map file (`#` wall, `.` free, `G` goal); default: the ⊃ maze at 2 × 2 cells per block.
    #[arg(long)]
    map: Option<PathBuf>,
    /// The meta period c, or several (`1,3,5`): a row per c and representation.
    #[arg(long, value_delimiter = ',', default_value = "3")]
    c: Vec<usize>,
    #[arg(long, default_value_t = 0.9)]
    gamma: f64,
    /// The probability that a move is replaced by a uniformly random one (0: deterministic).
    #[arg(long, default_value_t = 0.0)]
    slip: f64,
    /// `l2` or `huber` (with --kappa): D of the low-level objective.
    #[arg(long, default_value = "l2")]
    distance: String,
    #[arg(long, default_value_t = 0.1)]
    kappa: f64,
    /// Representations to compare (default: all of xy, x_only, shuffled, random, constant).
    #[arg(long, value_delimiter = ',')]
    representation: Vec<String>,
    /// Seed of the `shuffled` and `random` representations and of a learner's training.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A registered learner (`--representation norl`) trains this many updates on random
    /// c-step segments of the grid before it is scored.
    #[arg(long, default_value_t = 2000)]
    updates: usize,
    /// Segments per update.
    #[arg(long, default_value_t = 100)]
    batch: usize,
    /// A setting of the registered learners, key=value (repeatable), e.g. `variant=paper`.
    #[arg(long, value_name = "KEY=VALUE")]
    repr_set: Vec<String>,
    /// One JSON object (the rows with V* and V^hier* per state) instead of the table.
    #[arg(long)]
    json: bool,
    /// Write DIR/<f>-c<c>.png per row: the optimal walk through the maze (left) and its
    /// f(s) (right), black to yellow in time, as the paper's Figure 2 (2-D f only).
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

/// `goalspace theory`: a row per meta period and representation, the bound checked on each.
fn theory_cmd(reg: &Registry, a: TheoryArgs) -> Done {
    use crate::tools::theory;
    let usage = |e: anyhow::Error| Failure::Usage(e);
    let (text, label) = match &a.map {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|e| usage(anyhow::anyhow!("{}: {e}", p.display())))?,
            p.display().to_string(),
        ),
        None => (theory::MAZE.to_string(), "the ⊃ maze".to_string()),
    };
    let mdp = theory::Mdp::grid_slip(&text, a.slip).map_err(|e| usage(anyhow::anyhow!("{label}: {e}")))?;
    let distance = match a.distance.as_str() {
        "l2" => theory::Distance::L2,
        "huber" if a.kappa > 0.0 => theory::Distance::Huber(a.kappa),
        "huber" => return Err(usage(anyhow::anyhow!("--kappa must be positive, not {}", a.kappa))),
        other => return Err(usage(anyhow::anyhow!("--distance `{other}`: l2 or huber"))),
    };
    let learners = reg.names(goalspace_core::registry::Kind::Representation);
    let names: Vec<String> = if a.representation.is_empty() {
        theory::REPRESENTATIONS.iter().map(|s| s.to_string()).collect()
    } else {
        a.representation.clone()
    };
    if let Some(bad) = names
        .iter()
        .find(|n| !theory::REPRESENTATIONS.contains(&n.as_str()) && !learners.contains(&n.as_str()))
    {
        return Err(usage(anyhow::anyhow!(
            "unknown representation `{bad}`; `theory` knows {} and the registered learners ({})",
            theory::REPRESENTATIONS.join(", "),
            learners.join(", ")
        )));
    }
    if !a.json {
        println!(
            "{label}: {} states, {} actions, slip {}, R_max {}, γ = {}, D = {distance:?}; goals: every state's f(s)",
            mdp.n,
            mdp.m,
            a.slip,
            mdp.r_max(),
            a.gamma
        );
        println!(
            "{:<12} {:>3} {:>10} {:>8} {:>8} {:>10} {:>12} {:>6} {:>12} {:>12} {:>8}",
            "f",
            "c",
            "SubOpt",
            "ε (TV)",
            "ε*",
            "C",
            "bound C·ε*",
            "holds",
            "SubOpt best",
            "SubOpt unif",
            "ε (KL)"
        );
    }
    let mut rows = Vec::new();
    for &c in &a.c {
        for name in &names {
            let f = if theory::REPRESENTATIONS.contains(&name.as_str()) {
                theory::representation(name, &mdp, a.seed).map_err(usage)?
            } else {
                let settings = crate::tools::bench::settings(
                    reg,
                    goalspace_core::registry::Kind::Representation,
                    name,
                    "--repr-set",
                    &a.repr_set,
                )
                .map_err(usage)?;
                let t = theory::Training { updates: a.updates, batch: a.batch, seed: a.seed };
                theory::learned(reg, name, settings, &mdp, c, t)?
            };
            if let Some(dir) = &a.plot {
                std::fs::create_dir_all(dir).map_err(|e| usage(anyhow::anyhow!("{}: {e}", dir.display())))?;
                let png = dir.join(format!("{name}-c{c}.png"));
                if f[0].len() == 2 {
                    let walk = mdp.optimal_path(a.gamma);
                    let traj = crate::report::figure::Trajectory {
                        xy: walk.iter().map(|&s| (mdp.xy[s].0 as f32, mdp.xy[s].1 as f32)).collect(),
                        emb: walk.iter().map(|&s| (f[s][0] as f32, f[s][1] as f32)).collect(),
                    };
                    crate::report::figure::embedding_png(&png, None, &[traj])?;
                    if !a.json {
                        println!("wrote {}", png.display());
                    }
                } else {
                    eprintln!("no plot of {name}: its f is {}-D", f[0].len());
                }
            }
            let goals = theory::goals_of(&f);
            let r = theory::Hierarchy { mdp: &mdp, c, gamma: a.gamma, f, goals, distance }
                .check()
                .map_err(usage)?;
            let (bound, holds) = (r.bound(), r.holds());
            if a.json {
                let case = |t: &theory::TieCase| {
                    serde_json::json!({
                        "subopt": t.subopt.max(0.0), "eps_tv": t.eps_tv, "eps_opt": t.eps_opt,
                        "bound": r.c_const * t.eps_opt, "holds": t.subopt <= r.c_const * t.eps_opt + 1e-9,
                        "v_hier": t.v_hier,
                    })
                };
                rows.push(serde_json::json!({
                    "representation": name, "c": c, "tie_break": "worst", "subopt": r.subopt.max(0.0),
                    "eps_tv": r.eps_tv, "eps_opt": r.eps_opt, "c_const": r.c_const, "w_bar": r.w_bar,
                    "bound": bound, "holds": holds, "eps_kl": r.eps_kl, "v_star": r.v_star, "v_hier": r.v_hier,
                    "best": case(&r.best), "uniform": case(&r.uniform),
                }));
                continue;
            }
            println!(
                "{name:<12} {c:>3} {:>10.4} {:>8.4} {:>8.4} {:>10.4} {bound:>12.4} {:>6} {:>12.4} {:>12.4} {:>8.4}",
                r.subopt.max(0.0),
                r.eps_tv,
                r.eps_opt,
                r.c_const,
                if holds { "yes" } else { "NO" },
                r.best.subopt.max(0.0),
                r.uniform.subopt.max(0.0),
                r.eps_kl
            );
        }
    }
    if a.json {
        let out = serde_json::json!({
            "map": label, "states": mdp.n, "actions": mdp.m, "slip": a.slip, "r_max": mdp.r_max(), "gamma": a.gamma,
            "distance": format!("{distance:?}"), "xy": mdp.xy, "rows": rows,
        });
        println!("{}", serde_json::to_string_pretty(&out).map_err(anyhow::Error::from)?);
    } else {
        println!("C = 2γ/(1−γ^c)·R_max·W̄, W̄ = Σ_k γ^(k−1) w_k (w_k = 1 for k < c, w_c = 1/(1−γ))");
        println!(
            "ε (TV): sup over states and c-step action sequences; ε*: at the optimal policy's c-step segments, \
             the ε the theorem's proof uses (holds: SubOpt ≤ C·ε*)"
        );
        println!(
            "SubOpt, ε, ε*, holds: for the worst optimal low level Ψ (among actions that tie for the low-level \
             objective, those that minimise the hierarchy's value: exact, by max-min value iteration); SubOpt \
             best: the luckiest tie-break; SubOpt unif: every tied action with equal probability"
        );
    }
    Ok(())
}

/// One run's evaluations, a row per step: success (median final distance) per goal.
fn print_evals(
    run: &std::path::Path,
    s: &goalspace_analysis::DataFrame,
    headline: Option<&str>,
    last: Option<usize>,
    (threshold, smooth): (f64, usize),
) -> anyhow::Result<()> {
    let rows = goalspace_analysis::eval_rows(s)?;
    if rows.is_empty() {
        // A run that has trained but not reached its first evaluation (train.eval_every).
        println!("{}: no evaluation yet", run.display());
        return Ok(());
    }
    let mut names: Vec<String> = rows.iter().map(|r| r.1.clone()).collect();
    names.sort();
    names.dedup();
    // The headline goal first: the one the paper reports.
    if let Some(h) = headline
        && let Some(i) = names.iter().position(|g| g == h)
    {
        let g = names.remove(i);
        names.insert(0, g);
    }
    let mut table: std::collections::BTreeMap<u64, Vec<Option<(f64, f64)>>> = Default::default();
    let (mut lo, mut hi) = (u64::MAX, 0);
    for (st, g, v, d, e) in &rows {
        let k = names.iter().position(|n| n == g).unwrap_or(0);
        table.entry(*st).or_insert_with(|| vec![None; names.len()])[k] = Some((*v, *d));
        (lo, hi) = (lo.min(*e), hi.max(*e));
    }
    let episodes = if lo == hi { format!("{lo}") } else { format!("{lo}–{hi}") };
    println!(
        "{}: success (median final distance) per evaluation, {episodes} episodes per goal{}",
        run.display(),
        if headline.is_some() { "; * the headline goal" } else { "" }
    );
    let mut head = format!("{:>8}", "step");
    for g in &names {
        let mark = if Some(g.as_str()) == headline { "*" } else { "" };
        head += &format!(" {:>16}", format!("{g}{mark}"));
    }
    println!("{head}");
    let skip = last.map(|n| table.len().saturating_sub(n)).unwrap_or(0);
    for (st, cells) in table.iter().skip(skip) {
        let mut line = format!("{:>8}", report::fmt_steps(*st));
        for c in cells {
            line += &match c {
                Some((v, d)) => format!(" {:>16}", format!("{v:.2} ({d:.1})")),
                None => format!(" {:>16}", "-"),
            };
        }
        println!("{line}");
    }
    // Per goal, the first step at which success (the mean of the last `smooth` evaluations)
    // reached the threshold.
    let mut line = format!("{:>8}", format!("≥ {threshold:.2}"));
    for k in 0..names.len() {
        let evals: Vec<(u64, f64)> = table.iter().filter_map(|(st, c)| c[k].map(|(v, _)| (*st, v))).collect();
        let first = report::first_learned(&evals, threshold, smooth);
        line += &format!(
            " {:>16}",
            first.map_or("not yet".into(), |st| format!("at {}", report::fmt_steps(st)))
        );
    }
    println!("{line}");
    if smooth > 1 {
        println!("{:>8} (≥ {threshold:.2}: the mean success of the last {smooth} evaluations)", "");
    }
    Ok(())
}

/// One run's metrics per window: a row per window, each column as wide as its name.
fn print_windows(run: &std::path::Path, w: &goalspace_analysis::windows::Windows) {
    println!("{}: means per {}-step window", run.display(), report::fmt_steps(w.window));
    let widths: Vec<usize> = w.columns.iter().map(|c| c.len().max(9)).collect();
    let mut head = format!("{:>8} {:>5}", "to step", "logs");
    for (c, n) in w.columns.iter().zip(&widths) {
        head += &format!(" {c:>n$}");
    }
    println!("{head}");
    for (step, logs, means) in &w.rows {
        let mut line = format!("{:>8} {logs:>5}", report::fmt_steps(*step));
        for (m, n) in means.iter().zip(&widths) {
            line += &match m {
                Some(v) => format!(" {v:>n$.4}"),
                None => format!(" {:>n$}", "-"),
            };
        }
        println!("{line}");
    }
}

/// `sweep status MANIFEST`: where each run of a local sweep stands, one line each, then the
/// counts and the time the unfinished runs need at their own rates.
fn local_status(reg: &Registry, manifest: &std::path::Path, set: &[String], jobs: Option<usize>) -> Done {
    let (_, runs) = load_runs(manifest, set, reg)?;
    let states = sweep::local_status(reg, &runs);
    let running = states.iter().filter(|p| p.state == "running").count();
    let jobs = jobs.unwrap_or(running).max(1);
    let ends = sweep::projected_ends(&states, jobs);
    println!(
        "{:<12} {:>22} {:>8} {:>10} {:>10}  {:<22} run",
        "state", "step / steps", "steps/s", "left", "ends in", "headline (last eval)"
    );
    let hours = |s: f64| match s {
        s if s >= 3600.0 => format!("{:.1} h", s / 3600.0),
        s if s >= 60.0 => format!("{:.0} min", s / 60.0),
        s => format!("{s:.0} s"),
    };
    let mut counts: Vec<(&str, usize)> = Vec::new();
    let (mut left, mut estimated, mut unknown) = (0.0, 0.0, 0usize);
    for (p, end) in states.iter().zip(&ends) {
        let step = match p.step {
            Some(s) => format!(
                "{} / {} ({:.0}%)",
                report::fmt_steps(s),
                report::fmt_steps(p.steps),
                100.0 * s as f64 / p.steps.max(1) as f64
            ),
            None => format!("- / {}", report::fmt_steps(p.steps)),
        };
        let est = if p.rate.is_none() { "~" } else { "" };
        let rate = p.rate.or(p.estimated_rate).map(|r| format!("{est}{r:.0}")).unwrap_or_else(|| "-".into());
        let rem = p.remaining_s();
        match (p.state, rem) {
            ("done" | "conflict", _) => {}
            (_, Some(r)) => {
                left += r;
                if p.rate.is_none() {
                    estimated += r;
                }
            }
            (_, None) => unknown += 1,
        }
        let head = match &p.headline {
            Some((g, s, v)) => format!("{g} {v:.2} at {}", report::fmt_steps(*s)),
            None => "-".into(),
        };
        let detail = if p.detail.is_empty() { String::new() } else { format!("  [{}]", p.detail) };
        let end = match end {
            Some((s, lower)) => format!("{}{}", if *lower { "≥" } else { "" }, hours(*s)),
            None => "-".into(),
        };
        println!(
            "{:<12} {step:>22} {rate:>8} {:>10} {end:>10}  {head:<22} {}{detail}",
            p.state,
            rem.map(|r| format!("{est}{}", hours(r))).unwrap_or_else(|| "-".into()),
            p.dir.display()
        );
        match counts.iter_mut().find(|(k, _)| *k == p.state) {
            Some((_, n)) => *n += 1,
            None => counts.push((p.state, 1)),
        }
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    let mut line = format!("{} runs: {}", states.len(), summary.join(", "));
    if left > 0.0 {
        line += &format!("; {} of one core left", hours(left));
        if estimated > 0.0 {
            line += &format!(
                " ({} of it at estimated rates (~): a run's own before its resume, or its sweep's runs' of the same env and representation, or env, or body: ant_push from ant_maze)",
                hours(estimated)
            );
        }
    }
    if unknown > 0 {
        line += &format!(", {unknown} without a rate yet (not in that sum)");
    }
    println!("{line}");
    if let Some((s, lower)) = ends.iter().flatten().copied().reduce(|a, b| (a.0.max(b.0), a.1 || b.1)) {
        println!(
            "with {jobs} process{} in the sweep's order: everything ends in {}{} (ends in: from now, at the rates above{})",
            if jobs == 1 { "" } else { "es" },
            if lower { "≥ " } else { "≈ " },
            hours(s),
            if lower { "; ≥ where a run without a rate counts as no time" } else { "" }
        );
    }
    Ok(())
}

fn slurm_status(dir: &std::path::Path) -> Done {
    let states = slurm::status(dir).map_err(Failure::Usage)?;
    let mut counts: Vec<(String, usize)> = Vec::new();
    for s in &states {
        println!("{:<12} {:<10} {} {}", s.state, s.task, s.run_dir.display(), s.detail);
        match counts.iter_mut().find(|(k, _)| *k == s.state) {
            Some((_, n)) => *n += 1,
            None => counts.push((s.state.clone(), 1)),
        }
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    println!("{} runs: {}", states.len(), summary.join(", "));
    Ok(())
}

/// One run as a Slurm array task: skip a done run, resume an interrupted one, start the rest;
/// a failure is written into the run directory (`failed`) for `sweep status`.
fn slurm_task_run(
    reg: &Registry,
    manifest: &std::path::Path,
    set: &[String],
    opts: train::RunOptions,
) -> Done {
    let (_, runs) = load_runs(manifest, set, reg)?;
    let [cfg] = &runs[..] else {
        return Err(Failure::Usage(anyhow::anyhow!(
            "a Slurm task runs one run; {} has {}",
            manifest.display(),
            runs.len()
        )));
    };
    let (resume, overwrite) = match sweep::plan(reg, cfg) {
        sweep::Start::Done => {
            println!("{} is done already", cfg.run_dir().display());
            return Ok(());
        }
        sweep::Start::Conflict(why) => {
            return Err(Failure::Error(anyhow::anyhow!("{}: {why}", cfg.run_dir().display())));
        }
        sweep::Start::Resume => (true, false),
        sweep::Start::Overwrite => (false, true),
        sweep::Start::Fresh => (false, false),
    };
    let opts = train::RunOptions { resume, overwrite, ..opts };
    match train::run(reg, cfg, opts) {
        Ok(out) => {
            print!("{}", train::success_table(&out.eval_rows));
            Ok(())
        }
        Err(e) => {
            if e.downcast_ref::<crate::train::preempt::Preempted>().is_none() && cfg.run_dir().is_dir() {
                let why = format!("{e:#}");
                let log = std::env::var("GS_TASK_LOG").map(|l| format!(" (log: {l})")).unwrap_or_default();
                let first = why.lines().next().unwrap_or("");
                std::fs::write(cfg.run_dir().join("failed"), format!("{first}{log}\n")).ok();
            }
            Err(e.into())
        }
    }
}

/// Env steps/s per env, `name:key=value,…` setting env settings.
fn bench_env(reg: &Registry, envs: &[String], steps: usize, json: bool) -> Done {
    let mut rows = Vec::new();
    for spec in envs {
        let (name, sets) = match spec.split_once(':') {
            Some((n, s)) => (n, s.split(',').map(String::from).collect::<Vec<_>>()),
            None => (spec.as_str(), vec![]),
        };
        let mut env =
            world::build(reg, name, &sets).map_err(|e| Failure::Usage(e.context(spec.clone())))?;
        let sps = world::bench_env(env.as_mut(), steps, 0);
        if !json {
            println!("{spec:<40} {sps:>9.0} env steps/s  (obs {}-D, {steps} steps)", env.spec().obs_dim());
        }
        rows.push(serde_json::json!({"env": spec, "env_steps_per_s": sps, "steps": steps}));
    }
    if json {
        println!("{}", serde_json::Value::Array(rows));
    }
    Ok(())
}

/// A flag that takes one step count (`500k`, `1M`): its value, or a usage error naming the flag.
fn one_step_count(flag: &str, text: &str, example: &str) -> Result<u64, Failure> {
    match report::parse_steps(text).as_deref() {
        Ok([w]) => Ok(*w),
        Ok(_) => Err(Failure::Usage(anyhow::anyhow!("{flag} takes one step count, e.g. {example}"))),
        Err(e) => Err(Failure::Usage(anyhow::anyhow!("{flag}: {e}"))),
    }
}
