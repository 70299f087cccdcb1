//! `sweep`, `sweep status`, `sweep cancel`: local and Slurm.

#[allow(unused_imports)]
use super::*;

/// `sweep`, `sweep status` and `sweep cancel` (`c` is a `Cmd::Sweep`).
pub(crate) fn cmd_sweep(reg: &Registry, c: Cmd) -> Done {
    match c {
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
        _ => unreachable!("cmd_sweep is given Cmd::Sweep only"),
    }
}

/// A sweep's runs, `jobs` at a time; one line per run at the end, exit 1 if any failed or
/// conflicts with a finished run.
pub(crate) fn sweep_cmd(
    reg: &Registry,
    manifest: &std::path::Path,
    set: &[String],
    jobs: usize,
    dry_run: bool,
) -> Done {
    let (_, runs) = load_runs(manifest, set, reg)?;
    if dry_run {
        sweep::dry_run(reg, &runs);
        return Ok(());
    }
    let st = sweep::run(reg, &runs, jobs)?;
    let failed = st.iter().filter(|s| s.state.failed()).count();
    for (i, s) in st.iter().enumerate() {
        println!("run {i}: {} [{}] {} ({:.0} s)", s.dir.display(), s.overrides, s.state, s.seconds);
    }
    println!("{} runs, {} failed", st.len(), failed);
    if failed > 0 { Err(Failure::Reported) } else { Ok(()) }
}

/// `sweep --backend slurm`: validate everything, then submit the runs that are not done.
pub(crate) fn slurm_submit(
    reg: &Registry,
    manifest: &std::path::Path,
    set: &[String],
    dry_run: bool,
) -> Done {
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

/// `sweep status MANIFEST`: where each run of a local sweep stands, one line each, then the
/// counts and the time the unfinished runs need at their own rates.
pub(crate) fn local_status(
    reg: &Registry,
    manifest: &std::path::Path,
    set: &[String],
    jobs: Option<usize>,
) -> Done {
    let (_, runs) = load_runs(manifest, set, reg)?;
    let states = sweep::local_status(reg, &runs);
    let running = states.iter().filter(|p| p.state == sweep::Stand::Running).count();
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
            (s, _) if s.finished() => {}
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
        match counts.iter_mut().find(|(k, _)| *k == p.state.as_str()) {
            Some((_, n)) => *n += 1,
            None => counts.push((p.state.as_str(), 1)),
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

pub(crate) fn slurm_status(dir: &std::path::Path) -> Done {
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
