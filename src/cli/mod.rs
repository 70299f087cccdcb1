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

mod args;
pub use args::*;
mod subcommands;
pub(crate) use subcommands::*;
mod run;
pub(crate) use run::*;
mod sweeps;
pub(crate) use sweeps::*;
mod analyze;
pub(crate) use analyze::*;
mod inspect;
pub(crate) use inspect::*;
mod worlds;
pub(crate) use worlds::*;
mod theory;
pub(crate) use theory::*;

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
    main_with_observers(reg, Vec::new())
}

/// [`main_with`] with observers of the user's own on every run this process trains (`run`, and a
/// sweep's runs, which are processes of this same binary): examples/observer.rs.
pub fn main_with_observers(reg: Registry, observers: Vec<train::observers::ObserverFactory>) -> ExitCode {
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
    match dispatch(&reg, &observers, cli.cmd) {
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

fn dispatch(reg: &Registry, observers: &[train::observers::ObserverFactory], cmd: Cmd) -> Done {
    match cmd {
        Cmd::List => cmd_list(reg),
        Cmd::Check(a) => cmd_check(reg, a),
        Cmd::Run(a) => cmd_run(reg, observers, a),
        Cmd::Repr(c) => cmd_repr(reg, c),
        c @ Cmd::Sweep { .. } => cmd_sweep(reg, c),
        Cmd::Analyze(a) => cmd_analyze(reg, a),
        Cmd::Metrics(a) => cmd_metrics(reg, a),
        Cmd::Theory(o) => theory_cmd(reg, o),
        Cmd::Evals(a) => cmd_evals(reg, a),
        Cmd::SynthRuns(a) => cmd_synth_runs(reg, a),
        Cmd::Perturb(a) => cmd_perturb(reg, a),
        Cmd::Trace(a) => cmd_trace(reg, a),
        Cmd::View(a) => cmd_view(reg, a),
        Cmd::Snapshot(a) => cmd_snapshot(reg, a),
        Cmd::RrdInfo(a) => cmd_rrd_info(reg, a),
        Cmd::Describe(c) => cmd_describe(reg, c),
        Cmd::Render(c) => cmd_render(reg, c),
        Cmd::BenchEnv(a) => cmd_bench_env(reg, a),
        Cmd::NoiseProbe(a) => cmd_noise_probe(reg, a),
        Cmd::BenchKernels(a) => cmd_bench_kernels(reg, a),
        Cmd::Bench(a) => cmd_bench(reg, a),
    }
}
