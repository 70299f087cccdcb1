//! A researcher's own binary with an observer of its own: the training loop calls it after every
//! step and its updates, after the standard observers (metrics, evaluation, Rerun, checkpoints),
//! as Stable-Baselines3 calls a callback. This one writes `success_log.csv` into each run's
//! directory: at every evaluation, the step and the success rate over all evaluation goals.
//!
//!     cargo run --release --example observer -- run experiments/quickstart.toml
//!
//! Every subcommand works as in `goalspace`; a sweep's runs are processes of this same binary,
//! so they get the observer too. An observer reads the run (`Training`: its config, directory,
//! plugins, counters and result rows) and may stop it with an error; it must not draw from the
//! run's random streams, or the run's numbers change.

use goalspace::train::Training;
use goalspace::train::rollout::Step;
use goalspace::{Observer, ObserverFactory};
use std::io::Write;
use std::sync::Arc;

struct SuccessLog {
    file: std::fs::File,
}

impl Observer for SuccessLog {
    fn on_step(&mut self, run: &mut Training, _step: &Step) -> anyhow::Result<()> {
        // The evaluation observer ran before this one: a step that evaluated ends the rows.
        let rows = &run.prog.eval_rows;
        let now: Vec<_> = rows.iter().rev().take_while(|r| r.step == run.prog.step).collect();
        if !now.is_empty() {
            let success = now.iter().filter(|r| r.success).count() as f64 / now.len() as f64;
            writeln!(self.file, "{},{success}", run.prog.step)?;
        }
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    let log: ObserverFactory = Arc::new(|cfg| {
        let dir = cfg.run_dir();
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("success_log.csv");
        let fresh = !path.exists();
        let mut file = std::fs::OpenOptions::new().create(true).append(true).open(&path)?;
        if fresh {
            writeln!(file, "step,success")?;
        }
        Ok(Box::new(SuccessLog { file }) as Box<dyn Observer>)
    });
    goalspace::main_with_observers(goalspace::registry(), vec![log])
}
