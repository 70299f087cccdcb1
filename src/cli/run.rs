//! `check` and `run`, and a run as a Slurm array task.

#[allow(unused_imports)]
use super::*;

pub(crate) fn cmd_check(reg: &Registry, a: CheckArgs) -> Done {
    let CheckArgs { manifest, set } = a;
    check(reg, &manifest, &set)
}

pub(crate) fn cmd_run(reg: &Registry, observers: &[train::observers::ObserverFactory], a: RunArgs) -> Done {
    let RunArgs {
        manifest,
        set,
        resume,
        overwrite,
        quiet,
        crash_after_checkpoint,
        crash_in_table_write,
        slurm_task,
        allow_precision_change,
    } = a;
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
        slurm_task_run(reg, &manifest, &set, opts, observers)
    } else {
        run(reg, &manifest, &set, opts, observers)
    }
}

/// The fully resolved manifest, or a sweep's runs and each one's resolved manifest.
pub(crate) fn check(reg: &Registry, manifest: &std::path::Path, set: &[String]) -> Done {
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
pub(crate) fn run(
    reg: &Registry,
    manifest: &std::path::Path,
    set: &[String],
    opts: train::RunOptions,
    observers: &[train::observers::ObserverFactory],
) -> Done {
    let (_, runs) = load_runs(manifest, set, reg)?;
    let n = runs.len();
    for (i, cfg) in runs.iter().enumerate() {
        if n > 1 {
            println!("run {}/{n}: {}", i + 1, describe_overrides(&cfg.overrides));
        }
        let out = train::run_with(reg, cfg, opts, observers)?;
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

/// One run as a Slurm array task: skip a done run, resume an interrupted one, start the rest;
/// a failure is written into the run directory (`failed`) for `sweep status`.
pub(crate) fn slurm_task_run(
    reg: &Registry,
    manifest: &std::path::Path,
    set: &[String],
    opts: train::RunOptions,
    observers: &[train::observers::ObserverFactory],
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
    match train::run_with(reg, cfg, opts, observers) {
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
