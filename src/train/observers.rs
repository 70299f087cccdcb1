//! What hangs off the training loop (the way Stable-Baselines3's callbacks hang off `learn`):
//! each observer sees every training step after its updates, in the order `standard` gives.
//! None of them draws from a training stream, so adding or removing one changes no number.

use crate::train::rollout::Step;
use crate::train::{
    MetricRow, RunOptions, Training, evaluate, figure_trajectories, last_success_rate, streams,
};
use goalspace_core::{EnvSpec, MetricSink};
use indicatif::{ProgressBar, ProgressStyle};
use std::time::Instant;

pub trait Observer {
    /// After training step `run.prog.step` and its updates.
    fn on_step(&mut self, run: &mut Training, step: &Step) -> anyhow::Result<()>;
    /// After the last step, before the figure and `done` are written.
    fn on_end(&mut self, _run: &mut Training) -> anyhow::Result<()> {
        Ok(())
    }
}

/// A user's observer for each run, built after the standard ones and called after them at every
/// step (`train::run_with`, `goalspace::main_with_observers`; examples/observer.rs). It may read
/// everything in [`Training`] and stop the run with an error; it must not draw from the run's
/// random streams, or the run's numbers change.
pub type ObserverFactory =
    std::sync::Arc<dyn Fn(&crate::config::RunConfig) -> anyhow::Result<Box<dyn Observer>> + Send + Sync>;

/// A run's observers: metrics window, evaluation, Rerun logging, checkpoints, progress bar.
pub fn standard(
    run: &mut Training,
    spec: &EnvSpec,
    opts: RunOptions,
) -> anyhow::Result<Vec<Box<dyn Observer>>> {
    Ok(vec![
        Box::new(Metrics::new(run)),
        Box::new(Evaluation),
        Box::new(RerunLog::open(run, spec)?),
        Box::new(Checkpoints { crash_after_checkpoint: opts.crash_after_checkpoint }),
        Box::new(Bar::new(run, opts.quiet)),
    ])
}

/// Episode return and final distance into the window; every `log_every` steps its means, with
/// the steps per second, become a row of the metrics table.
pub struct Metrics {
    since: Instant,
    since_step: u64,
}

impl Metrics {
    fn new(run: &Training) -> Self {
        Self { since: Instant::now(), since_step: run.prog.step }
    }
}

impl Observer for Metrics {
    fn on_step(&mut self, run: &mut Training, step: &Step) -> anyhow::Result<()> {
        let prog = &mut run.prog;
        if step.ended {
            prog.window.record("train/episode_return", prog.ep_return);
            let task = &run.plugins.env.spec().task;
            prog.window
                .record("train/final_distance", task.distance(&prog.ep.obs, &prog.ep.task_goal) as f64);
        }
        if prog.step.is_multiple_of(run.cfg.train.log_every) {
            let sps = (prog.step - self.since_step) as f64 / self.since.elapsed().as_secs_f64().max(1e-9);
            let mut values = prog.window.drain_means();
            values.push(("steps_per_s".into(), sps));
            run.prov.advance(prog.step, Some(sps));
            run.steps_per_s = sps;
            prog.metric_rows.push(MetricRow { step: prog.step, episode: prog.episode, values });
            self.since = Instant::now();
            self.since_step = prog.step;
        }
        Ok(())
    }
}

/// Every `eval_every` steps and at the last: deterministic episodes toward each evaluation goal
/// (`evaluate`), appended to the eval table, both tables written.
pub struct Evaluation;

impl Observer for Evaluation {
    fn on_step(&mut self, run: &mut Training, _: &Step) -> anyhow::Result<()> {
        if !run.eval_now() {
            return Ok(());
        }
        let t = &run.cfg.train;
        let rows = evaluate(run.plugins, t.eval_episodes, run.prog.step, t.seed)?;
        run.prog.eval_rows.extend(rows);
        run.last_success = last_success_rate(&run.prog.eval_rows);
        run.write_tables()?;
        run.prov.write(run.dir)
    }
}

/// `[output.rerun]`: the metrics rows and, at each evaluation, success per goal and one
/// trajectory per goal with its embedding (the live Figure 2).
pub struct RerunLog {
    rr: crate::train::rerun::Recorder,
}

impl RerunLog {
    fn open(run: &Training, spec: &EnvSpec) -> anyhow::Result<Self> {
        let rr = crate::train::rerun::Recorder::open(
            &run.cfg.output.rerun,
            run.dir,
            &run.dir.display().to_string(),
            run.prog.step,
        )?;
        if let Some(map) = &spec.map {
            rr.log_map(map);
        }
        Ok(Self { rr })
    }
}

impl Observer for RerunLog {
    fn on_step(&mut self, run: &mut Training, _: &Step) -> anyhow::Result<()> {
        let step = run.prog.step;
        if let Some(row) = run.prog.metric_rows.last().filter(|r| r.step == step) {
            let named: Vec<(String, f64)> = row
                .values
                .iter()
                .map(|(k, v)| (if k.contains('/') { k.clone() } else { format!("train/{k}") }, *v))
                .collect();
            self.rr.log_scalars(step, &named);
        }
        if !(self.rr.enabled() && run.eval_now()) {
            return Ok(());
        }
        let episodes = run.cfg.train.eval_episodes.max(1) as f64;
        let mut per_goal: Vec<(String, f64)> = Vec::new();
        for r in run.prog.eval_rows.iter().filter(|r| r.step == step) {
            let k = format!("eval/success/{}", crate::train::rerun::goal_entity(&r.eval_goal));
            match per_goal.iter_mut().find(|(n, _)| *n == k) {
                Some((_, v)) => *v += r.success as u8 as f64,
                None => per_goal.push((k, r.success as u8 as f64)),
            }
        }
        for (_, v) in per_goal.iter_mut() {
            *v /= episodes;
        }
        self.rr.log_scalars(step, &per_goal);
        let trajs = figure_trajectories(run.plugins, run.cfg.train.seed, streams::FIGURE + 1 + step)?;
        self.rr.log_eval(step, &trajs);
        Ok(())
    }

    fn on_end(&mut self, _: &mut Training) -> anyhow::Result<()> {
        self.rr.flush();
        Ok(())
    }
}

/// Every `checkpoint_every` steps and at the last: the tables, then the checkpoint (swapped in
/// whole), provenance and the transfer record.
pub struct Checkpoints {
    /// Test hook: abort the process right after the first checkpoint (a crash).
    crash_after_checkpoint: bool,
}

impl Observer for Checkpoints {
    fn on_step(&mut self, run: &mut Training, _: &Step) -> anyhow::Result<()> {
        let t = &run.cfg.train;
        let step = run.prog.step;
        if !((t.checkpoint_every > 0 && step.is_multiple_of(t.checkpoint_every)) || step == t.steps) {
            return Ok(());
        }
        run.write_tables()?;
        run.write_checkpoint()?;
        run.prov.write(run.dir)?;
        run.write_transfer()?;
        if self.crash_after_checkpoint && step < t.steps {
            std::process::abort();
        }
        Ok(())
    }
}

/// The terminal's progress bar: steps, steps per second, the last success rate.
pub struct Bar {
    bar: ProgressBar,
    shown: (f64, Option<f64>),
}

impl Bar {
    fn new(run: &Training, quiet: bool) -> Self {
        let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(run.cfg.train.steps) };
        bar.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_position(run.prog.step);
        let shown = (run.steps_per_s, run.last_success);
        bar.set_message(Self::message(shown));
        Self { bar, shown }
    }

    fn message((sps, success): (f64, Option<f64>)) -> String {
        format!("{sps:.0} steps/s · success {}", success.map(|s| format!("{s:.2}")).unwrap_or("-".into()))
    }
}

impl Observer for Bar {
    fn on_step(&mut self, run: &mut Training, _: &Step) -> anyhow::Result<()> {
        if run.prog.step.is_multiple_of(100) {
            self.bar.set_position(run.prog.step);
        }
        let now = (run.steps_per_s, run.last_success);
        if now != self.shown {
            self.shown = now;
            self.bar.set_message(Self::message(now));
        }
        Ok(())
    }

    fn on_end(&mut self, _: &mut Training) -> anyhow::Result<()> {
        self.bar.finish_and_clear();
        Ok(())
    }
}
