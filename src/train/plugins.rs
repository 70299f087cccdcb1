//! The plugins of one run, built from its config, or opened from a run directory or a snapshot.

#[allow(unused_imports)]
use super::*;

/// The plugins of one run, built from the registry.
pub struct Plugins {
    pub env: Box<dyn Env>,
    pub eval_env: Box<dyn Env>,
    pub repr: Box<dyn RepresentationLearner>,
    pub agent: Box<dyn Agent>,
}

/// Build env, representation and agent. Network initialisation draws from its own stream.
pub fn build(reg: &Registry, cfg: &RunConfig) -> anyhow::Result<Plugins> {
    let env = reg.build_env(&cfg.env.name, cfg.env.settings.clone())?;
    let eval_env = reg.build_env(&cfg.env.name, cfg.env.settings.clone())?;
    let mut init = rng_stream(cfg.train.seed, streams::INIT);
    let repr = reg.build_representation(
        &cfg.representation.name,
        cfg.representation.settings.clone(),
        env.spec(),
        &cfg.agent.settings,
        &mut init,
    )?;
    // A transferred f held fixed; its parameters come from the source run on a fresh start
    // (`transfer_in`) and from the run's own checkpoint after that.
    let mut repr =
        if cfg.transfer.trainable { repr } else { Box::new(goalspace_core::Frozen::new(repr)) as Box<_> };
    let agent =
        reg.build_agent(&cfg.agent.name, cfg.agent.settings.clone(), env.spec(), repr.as_mut(), &mut init)?;
    Ok(Plugins { env, eval_env, repr, agent })
}

/// A finished or interrupted run, rebuilt from its `config.toml` with its last checkpoint loaded
/// (for `repr score`, `repr fit --from`, `perturb`, `render --from`).
pub fn open_run(reg: &Registry, run: &Path) -> anyhow::Result<(RunConfig, Plugins)> {
    open_run_at(reg, run).map(|(cfg, p, _)| (cfg, p))
}

/// `open_run`, with the step of the checkpoint it loaded.
pub fn open_run_at(reg: &Registry, run: &Path) -> anyhow::Result<(RunConfig, Plugins, u64)> {
    open_run_with(reg, run, &[])
}

/// `open_run_at` with `--set`-style changes to the run's saved settings (`trace --set env.…`:
/// the same policy in a changed env).
pub fn open_run_with(
    reg: &Registry,
    run: &Path,
    sets: &[String],
) -> anyhow::Result<(RunConfig, Plugins, u64)> {
    let cfg_path = run.join("config.toml");
    if !cfg_path.exists() {
        bail!("{} is not a run directory (no config.toml)", run.display());
    }
    let m = crate::config::Manifest::load_saved(reg, &cfg_path, sets)
        .map_err(|p| anyhow::anyhow!("{}: {p}", cfg_path.display()))?;
    let cfg = m.runs(reg).map_err(|p| anyhow::anyhow!("{}: {p}", cfg_path.display()))?.remove(0);
    let mut p = build(reg, &cfg)?;
    if let Some(snap) = crate::rundir::snapshot::snapshot_of(run) {
        let step = load_snapshot(&snap, &mut p)
            .with_context(|| format!("loading the snapshot {}", snap.display()))?;
        return Ok((cfg, p, step));
    }
    let progress = load_checkpoint(run, &mut p)
        .with_context(|| format!("loading the checkpoint of {}", run.display()))?;
    Ok((cfg, p, progress.step))
}

/// A snapshot's networks into freshly built plugins; its step.
pub(crate) fn load_snapshot(snap: &Path, p: &mut Plugins) -> anyhow::Result<u64> {
    let read =
        |n: &str| std::fs::read(snap.join(n)).with_context(|| format!("reading {}", snap.join(n).display()));
    let meta: serde_json::Value = serde_json::from_slice(&read("meta.json")?)
        .with_context(|| format!("{} does not parse", snap.join("meta.json").display()))?;
    let format = meta.get("snapshot_format").and_then(|v| v.as_u64()).unwrap_or(0);
    if format != crate::rundir::snapshot::FORMAT {
        bail!(
            "{} has snapshot format {format}; this goalspace ({}) reads format {}",
            snap.display(),
            provenance::commit_label(),
            crate::rundir::snapshot::FORMAT
        );
    }
    p.agent.load_snapshot(&read("agent.bin")?)?;
    p.repr.load(&read("representation.bin")?)?;
    meta.get("step")
        .and_then(|v| v.as_u64())
        .with_context(|| format!("{}: no step", snap.join("meta.json").display()))
}
