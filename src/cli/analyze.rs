//! `analyze`, `metrics`, `evals`, `synth-runs`: the tables over runs.

#[allow(unused_imports)]
use super::*;

pub(crate) fn cmd_analyze(reg: &Registry, a: AnalyzeArgs) -> Done {
    let AnalyzeArgs { dir, out, bootstrap, seed, no_figure, partial, pair, at, threshold, smooth, window } =
        a;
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

pub(crate) fn cmd_metrics(reg: &Registry, a: MetricsArgs) -> Done {
    let MetricsArgs { runs, window, columns, out, plot } = a;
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
            drawn.push((report::run_label(reg, run), w));
        }
        Ok(())
    });
    // The figure of the runs that could be read, even when some could not (said above).
    if let Some(png) = &plot {
        if drawn.is_empty() {
            return Err(Failure::Usage(anyhow::anyhow!("no run could be read; {} not drawn", png.display())));
        }
        report::metrics_png(png, &drawn)?;
        println!("wrote {}", png.display());
    }
    read
}

pub(crate) fn cmd_evals(reg: &Registry, a: EvalsArgs) -> Done {
    let EvalsArgs { runs, last, threshold, smooth } = a;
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

pub(crate) fn cmd_synth_runs(_reg: &Registry, a: SynthRunsArgs) -> Done {
    let SynthRunsArgs { dir, runs, evals, goals, episodes } = a;
    Ok(report::synth_runs(&dir, runs, evals, goals, episodes)?)
}

/// Run `each` on every run directory; one that cannot be read is reported and the rest go on;
/// files are skipped (a glob like `*/seed-*` also matches the runs' lock files). Any failure
/// makes the exit 2.
pub(crate) fn each_run(
    runs: &[PathBuf],
    mut each: impl FnMut(&std::path::Path) -> anyhow::Result<()>,
) -> Done {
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

/// One run's evaluations, a row per step: success (median final distance) per goal.
pub(crate) fn print_evals(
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
        line +=
            &format!(" {:>16}", first.map_or("not yet".into(), |st| format!("at {}", report::fmt_steps(st))));
    }
    println!("{line}");
    if smooth > 1 {
        println!("{:>8} (≥ {threshold:.2}: the mean success of the last {smooth} evaluations)", "");
    }
    Ok(())
}

/// One run's metrics per window: a row per window, each column as wide as its name.
pub(crate) fn print_windows(run: &std::path::Path, w: &goalspace_analysis::windows::Windows) {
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

/// A flag that takes one step count (`500k`, `1M`): its value, or a usage error naming the flag.
pub(crate) fn one_step_count(flag: &str, text: &str, example: &str) -> Result<u64, Failure> {
    match report::parse_steps(text).as_deref() {
        Ok([w]) => Ok(*w),
        Ok(_) => Err(Failure::Usage(anyhow::anyhow!("{flag} takes one step count, e.g. {example}"))),
        Err(e) => Err(Failure::Usage(anyhow::anyhow!("{flag}: {e}"))),
    }
}
