//! The training loop (the paper's Algorithm 1 as the reference schedules it, reference §3.3): warm-up, steps, evaluations, checkpoints, signals.

#[allow(unused_imports)]
use super::*;

/// Run (or resume) one configuration to completion.
pub fn run(reg: &Registry, cfg: &RunConfig, opts: RunOptions) -> anyhow::Result<Outcome> {
    run_with(reg, cfg, opts, &[])
}

/// [`run`] with the user's observers after the standard ones (SB3's callbacks, in spirit).
pub fn run_with(
    reg: &Registry,
    cfg: &RunConfig,
    opts: RunOptions,
    extra: &[observers::ObserverFactory],
) -> anyhow::Result<Outcome> {
    let dir = cfg.run_dir();
    let config_path = dir.join("config.toml");
    let resolved = cfg.to_toml_string();
    let mut p = build(reg, cfg)?;
    // One writer per run directory: a second process (another sweep, a second terminal) is
    // refused instead of interleaving checkpoints. The lock sits beside the directory, which
    // --overwrite may delete; the OS drops it when this process ends, however it ends.
    let parent = dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let lock_path = dir.with_extension("lock");
    let lock =
        std::fs::File::create(&lock_path).with_context(|| format!("creating {}", lock_path.display()))?;
    if lock.try_lock().is_err() {
        bail!("{} is in use by another goalspace process (lock {})", dir.display(), lock_path.display());
    }
    if dir.join("done").exists() && !opts.overwrite {
        // A finished run is the answer only to the settings that made it: any other
        // setting is refused by name, and more steps need --resume.
        let saved = compare_saved(reg, cfg, false)?;
        if let Some(diffs) = &saved.differences {
            // A default changed since the run's binary: the saved values, set, take it as it is.
            let older = if saved.differences_unnamed {
                "; it was made by a goalspace without these settings (its config.toml does not name them): \
                 --set them to the saved values to take it as it is"
            } else {
                ""
            };
            bail!(
                "{} is a finished run made by other settings than this manifest resolves to: {diffs}{older}; \
                 its result is kept: give this run another output.variant, or use --overwrite to replace it",
                dir.display()
            );
        }
        let saved_steps =
            saved.resolved.get("train").and_then(|t| t.get("steps")).and_then(|s| s.as_integer());
        if saved_steps == Some(cfg.train.steps as i64) {
            // Settings added to goalspace since the run finished compare as their defaults,
            // which the run's binary may not have had: say so (provenance.json names it).
            if !saved.added.is_empty() {
                eprintln!(
                    "warning: {} was made by a goalspace without {} (its config.toml does not name {}); \
                     the result shown is that run's — see its provenance.json, or --overwrite to redo it",
                    dir.display(),
                    if saved.added.len() == 1 { "this setting" } else { "these settings" },
                    saved.added.join(", ")
                );
            }
            let rows = read_eval_rows(&dir).unwrap_or_default();
            return Ok(Outcome { dir, eval_rows: rows, skipped: true });
        }
        if !opts.resume {
            bail!(
                "{} finished at train.steps = {}; this manifest asks for {}: use --resume to train it on \
                 from its checkpoint, or --overwrite to start over",
                dir.display(),
                saved_steps.map_or("?".into(), |s| s.to_string()),
                cfg.train.steps
            );
        }
    }
    // A run that starts again is neither preempted nor failed any more.
    for marker in ["preempted", "failed"] {
        std::fs::remove_file(dir.join(marker)).ok();
    }
    let prog = if opts.resume && config_path.exists() {
        let saved = compare_saved(reg, cfg, opts.allow_precision_change)?;
        if let Some(diffs) = &saved.differences {
            bail!(
                "{} was made by other settings than this manifest resolves to (only train.steps may change on --resume): {diffs}; \
                 compare it with `goalspace check`, or use --overwrite to start over",
                config_path.display()
            );
        }
        if !saved.added.is_empty() {
            eprintln!(
                "warning: {} does not name {} (settings added since the run started); resuming with {}",
                config_path.display(),
                if saved.added.len() == 1 { "this setting" } else { "these settings" },
                saved.added.join(", ")
            );
        }
        check_kernel_paths(&dir, cfg, opts.allow_precision_change)?;
        let prog = load_checkpoint(&dir, &mut p).context("--resume needs a complete checkpoint")?;
        std::fs::remove_file(dir.join("done")).ok();
        goalspace_core::fsx::write_bytes_atomic(&config_path, resolved.as_bytes())?;
        prog
    } else {
        // The source's f first: a refused transfer leaves the run directory as it was.
        let source_step =
            if cfg.transfer.from_run.is_empty() { None } else { transfer_in(reg, cfg, &mut p)? };
        if dir.exists() {
            if !opts.overwrite && std::fs::read_dir(&dir)?.next().is_some() {
                bail!(
                    "run directory {} already holds a run; use --resume to continue it or --overwrite to start over",
                    dir.display()
                );
            }
            std::fs::remove_dir_all(&dir)?;
        }
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        goalspace_core::fsx::write_bytes_atomic(&config_path, resolved.as_bytes())?;
        write_transfer(&dir, cfg, &p, 0, Some((repr_hash(p.repr.as_ref()), source_step)))?;
        let seed = cfg.train.seed;
        Progress {
            step: 0,
            episode: 0,
            ep: Episode::new(p.env.spec()),
            env_rng: rng_stream(seed, streams::ENV),
            agent_rng: rng_stream(seed, streams::AGENT),
            goal_rng: rng_stream(seed, streams::GOALS),
            ep_return: 0.0,
            window: Window::default(),
            metric_rows: Vec::new(),
            eval_rows: Vec::new(),
        }
    };
    train_loop(&mut p, cfg, &dir, prog, opts, extra)
}

/// Algorithm 1: each step the agent acts with exploration noise, the world steps, the agent
/// stores the transition and both levels update; the observers (metrics, evaluation, Rerun,
/// checkpoints, the progress bar) see every step after that.
pub(crate) fn train_loop(
    p: &mut Plugins,
    cfg: &RunConfig,
    dir: &Path,
    prog: Progress,
    opts: RunOptions,
    extra: &[observers::ObserverFactory],
) -> anyhow::Result<Outcome> {
    let spec = p.env.spec().clone();
    let mut run = Training::start(cfg, dir, p, prog)?;
    let mut observers = observers::standard(&mut run, &spec, opts)?;
    for make in extra {
        observers.push(make(cfg).with_context(|| format!("building an observer of {}", dir.display()))?);
    }
    let mut rollout = Rollout::new(&spec, Mode::Train);
    while run.prog.step < cfg.train.steps {
        let (p, prog) = (&mut *run.plugins, &mut run.prog);
        let mut a = Actors { env: p.env.as_mut(), agent: p.agent.as_mut(), repr: p.repr.as_mut() };
        let mut rng =
            TrainStreams { env: &mut prog.env_rng, goals: &mut prog.goal_rng, agent: &mut prog.agent_rng };
        let began = prog.ep.t == 0;
        let step = rollout.train_step(&mut a, &mut rng, &mut prog.ep).with_context(|| {
            format!(
                "training step {} of {} (the last checkpoint and tables are kept)",
                prog.step + 1,
                dir.display()
            )
        })?;
        prog.step += 1;
        p.agent
            .update(prog.step, p.repr.as_mut(), &mut prog.agent_rng, &mut prog.window)
            .with_context(|| format!("training step {} of {}", prog.step, dir.display()))?;
        if began {
            prog.ep_return = 0.0;
        }
        prog.ep_return += step.reward as f64;
        if step.ended {
            prog.episode += 1;
        }
        for o in observers.iter_mut() {
            let at = run.prog.step;
            o.on_step(&mut run, &step)
                .with_context(|| format!("at training step {at} of {}", dir.display()))?;
        }
        if let Some(signal) = crate::train::preempt::requested() {
            return Err(stop_on_signal(&mut run, signal, opts));
        }
    }
    for o in observers.iter_mut() {
        o.on_end(&mut run)?;
    }
    write_figure(run.plugins, dir, cfg.train.seed).context("drawing embedding.png")?;
    run.prov.advance(run.prog.step, None);
    run.prov.write(dir)?;
    let summary = serde_json::json!({
        "steps": run.prog.step,
        "episodes": run.prog.episode,
        "last_success": run.last_success,
    });
    goalspace_core::fsx::write_bytes_atomic(
        &dir.join("done"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(Outcome { dir: dir.to_path_buf(), eval_rows: std::mem::take(&mut run.prog.eval_rows), skipped: false })
}

/// A signal arrived: the checkpoint and tables as of this step, a `preempted` marker, and for
/// a Slurm task's time-limit warning (SIGUSR1) a requeue of the task, which resumes from here.
pub(crate) fn stop_on_signal(run: &mut Training, signal: i32, opts: RunOptions) -> anyhow::Error {
    let step = run.prog.step;
    let written = (|| -> anyhow::Result<()> {
        run.write_tables()?;
        run.write_checkpoint()?;
        run.prov.write(run.dir)?;
        run.write_transfer()?;
        let marker = serde_json::json!({
            "step": step,
            "signal": crate::train::preempt::name(signal),
            "at": crate::rundir::provenance::now(),
            "slurm_job": std::env::var("SLURM_JOB_ID").ok(),
        });
        std::fs::write(run.dir.join("preempted"), serde_json::to_string_pretty(&marker)?)?;
        Ok(())
    })();
    if let Err(e) = written {
        return e.context(format!("stopping on {} at step {step}", crate::train::preempt::name(signal)));
    }
    let mut requeued = false;
    if opts.slurm_task
        && signal == libc::SIGUSR1
        && let Ok(job) = std::env::var("SLURM_JOB_ID")
    {
        match crate::train::preempt::status_ignoring_sigterm(
            std::process::Command::new("scontrol").args(["requeue", &job]),
        ) {
            Ok(s) if s.success() => requeued = true,
            Ok(s) => {
                eprintln!("warning: `scontrol requeue {job}` exited with {s}; resubmit the sweep to continue")
            }
            Err(e) => eprintln!("warning: `scontrol requeue {job}`: {e}; resubmit the sweep to continue"),
        }
    }
    crate::train::preempt::Preempted { signal, step, dir: run.dir.to_path_buf(), requeued }.into()
}

/// A run in training, as the observers see it.
pub struct Training<'a> {
    pub cfg: &'a RunConfig,
    pub dir: &'a Path,
    pub plugins: &'a mut Plugins,
    pub prog: Progress,
    pub prov: Provenance,
    pub id: Identity,
    /// Agent steps per second over the last logging window.
    pub steps_per_s: f64,
    /// Success over every goal at the last evaluation.
    pub last_success: Option<f64>,
}

impl<'a> Training<'a> {
    /// A provenance segment opens at the step the run starts (or resumes) from.
    pub(crate) fn start(
        cfg: &'a RunConfig,
        dir: &'a Path,
        plugins: &'a mut Plugins,
        prog: Progress,
    ) -> anyhow::Result<Self> {
        let mut prov = Provenance::read(dir)?;
        let threads = cfg.threads();
        prov.start_segment(prog.step, threads, cfg.kernel_paths());
        prov.write(dir)?;
        let last_success = last_success_rate(&prog.eval_rows);
        let id = Identity::of(cfg, plugins.env.spec());
        Ok(Self { cfg, dir, plugins, prog, prov, id, steps_per_s: 0.0, last_success })
    }

    /// Whether the step just taken is followed by an evaluation.
    pub fn eval_now(&self) -> bool {
        let t = &self.cfg.train;
        self.prog.step.is_multiple_of(t.eval_every) || self.prog.step == t.steps
    }

    /// eval and metrics tables, each row with the commit of the binary that produced it.
    pub fn write_tables(&mut self) -> anyhow::Result<()> {
        self.prov.advance(self.prog.step, None);
        write_eval(self.dir, &self.prog.eval_rows, &self.id, &self.prov)?;
        write_metrics(self.dir, &self.prog.metric_rows, &self.id, &self.prov)
    }

    pub fn write_checkpoint(&self) -> anyhow::Result<()> {
        write_checkpoint(self.dir, self.plugins, &self.prog, &self.cfg.kernel_paths())
    }

    pub fn write_transfer(&self) -> anyhow::Result<()> {
        write_transfer(self.dir, self.cfg, self.plugins, self.prog.step, None)
    }
}
