//! The milestone table: each method's success at the headline goal at 1M, 2M, 3M…, the last, the best so far (HIRO's measure) and the mean over a window.

#[allow(unused_imports)]
use super::*;

/// HIRO's published success at each env's hard goal: the best policy within 10M steps over 10
/// seeds, mean ± sd (docs/paper.md, "Results to reproduce").
pub fn published_hiro(env: &str) -> Option<(f64, f64)> {
    match env {
        "ant_maze" => Some((0.99, 0.01)),
        "ant_push" => Some((0.92, 0.04)),
        "ant_fall" => Some((0.66, 0.07)),
        _ => None,
    }
}

/// The campaign's table: per env and method, success at the headline goal at chosen steps.
pub struct Milestones {
    pub steps: Vec<u64>,
    /// The window of the mean column (`MilestoneRow::window`).
    pub window: Option<u64>,
    pub rows: Vec<MilestoneRow>,
    pub csv: PathBuf,
}

/// One method's line of the milestone table.
pub struct MilestoneRow {
    pub env: String,
    pub representation: String,
    pub variant: String,
    pub goal: String,
    /// Seeds in the group, whether or not they reached a step.
    pub seeds: usize,
    /// The summary's row at each step, `None` where no seed reached it.
    pub cells: Vec<Option<Row>>,
    /// HIRO's measure at each step: each seed's best evaluation up to it, over the seeds that
    /// reached it.
    pub best: Vec<Option<Best>>,
    /// At each step, each seed's mean success over its evaluations in (step − window, step], over
    /// the seeds that reached it (empty without a window).
    pub window: Vec<Option<Best>>,
    /// The most steps the group's runs are meant to train: a milestone past it is never reached.
    pub planned: Option<u64>,
}

/// Median [p30, p70] over seeds of each seed's best success at the headline goal up to a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Best {
    pub n: usize,
    pub median: f64,
    pub p30: f64,
    pub p70: f64,
}

/// One run's success at its env's headline goal at one evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadlinePoint {
    pub env: String,
    pub representation: String,
    pub variant: String,
    pub seed: i64,
    pub step: u64,
    pub success: f64,
}

/// One run's (env, representation, variant), seed, and per evaluation (step, goal, median final
/// distance).
pub(crate) type RunDistances = ((String, String, String), i64, Vec<(u64, String, f64)>);

/// Every run's median final distance at its env's headline goal, per evaluation, in the shape of
/// the success series (for `paired`).
pub(crate) fn distance_series(
    runs: &[RunDistances],
    headline: &BTreeMap<String, String>,
) -> Vec<HeadlinePoint> {
    let mut out = Vec::new();
    for ((env, rep, var), sd, evals) in runs {
        let Some(h) = headline.get(env) else { continue };
        for (st, _, d) in evals.iter().filter(|(_, g, d)| g == h && d.is_finite()) {
            out.push(HeadlinePoint {
                env: env.clone(),
                representation: rep.clone(),
                variant: var.clone(),
                seed: *sd,
                step: *st,
                success: *d,
            });
        }
    }
    out
}

/// Per method and step, the median and p30/p70 over seeds of each run's median final distance to
/// its env's headline goal: where success (a threshold on that distance) is 0 or 1, this still
/// shows how near the runs come. In the shape of the summary's rows (`mean` is the mean, `iqm`
/// the interquartile mean, no interval), for `draw`.
pub(crate) fn distance_rows(runs: &[RunDistances], headline: &BTreeMap<String, String>) -> Vec<Row> {
    let mut groups: BTreeMap<(String, String, String, u64), Vec<f64>> = BTreeMap::new();
    for ((env, rep, var), _, evals) in runs {
        let Some(h) = headline.get(env) else { continue };
        for (st, g, d) in evals {
            if g == h && d.is_finite() {
                groups.entry((env.clone(), rep.clone(), var.clone(), *st)).or_default().push(*d);
            }
        }
    }
    groups
        .into_iter()
        .map(|((env, representation, variant, step), mut v)| {
            v.sort_by(f64::total_cmp);
            let q = |p: f64| aggregate::quantile_sorted(&v, p);
            Row {
                eval_goal: headline[&env].clone(),
                env,
                representation,
                variant,
                step,
                n: v.len() as u64,
                median: q(0.5),
                p30: q(0.3),
                p70: q(0.7),
                mean: v.iter().sum::<f64>() / v.len() as f64,
                iqm: aggregate::iqm(&v),
                iqm_low: f64::NAN,
                iqm_high: f64::NAN,
            }
        })
        .collect()
}

/// Every run's evaluations at its env's headline goal, from the per-run table.
pub(crate) fn headline_series(
    per_run: &goalspace_analysis::DataFrame,
    headline: &BTreeMap<String, String>,
) -> anyhow::Result<Vec<HeadlinePoint>> {
    let s = |c: &str| aggregate::str_column(per_run, c);
    let (env, rep, var, goal) = (s("env")?, s("representation")?, s("variant")?, s("eval_goal")?);
    let step = aggregate::u64_column(per_run, "step")?;
    let seed: Vec<i64> = per_run.column("seed")?.i64()?.iter().map(|v| v.unwrap_or(-1)).collect();
    let succ = aggregate::f64_column(per_run, "success")?;
    Ok((0..env.len())
        .filter(|&i| headline.get(&env[i]) == Some(&goal[i]))
        .map(|i| HeadlinePoint {
            env: env[i].clone(),
            representation: rep[i].clone(),
            variant: var[i].clone(),
            seed: seed[i],
            step: step[i],
            success: succ[i],
        })
        .collect())
}

/// HIRO reports "the best policy within 10M steps": per seed that reached `step`, the highest
/// success of its evaluations up to it; then median [p30, p70] over those seeds.
pub(crate) fn best_up_to(
    series: &[HeadlinePoint],
    (env, rep, var): (&str, &str, &str),
    step: u64,
) -> Option<Best> {
    let mut per_seed: BTreeMap<i64, (u64, f64)> = BTreeMap::new();
    for p in series.iter().filter(|p| p.env == env && p.representation == rep && p.variant == var) {
        let e = per_seed.entry(p.seed).or_insert((0, f64::NEG_INFINITY));
        e.0 = e.0.max(p.step);
        if p.step <= step && !p.success.is_nan() {
            e.1 = e.1.max(p.success);
        }
    }
    let mut v: Vec<f64> =
        per_seed.values().filter(|(last, b)| *last >= step && b.is_finite()).map(|x| x.1).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let q = |x| aggregate::quantile_sorted(&v, x);
    Some(Best { n: v.len(), median: q(0.5), p30: q(0.3), p70: q(0.7) })
}

/// The mean success of one run's evaluations in (step − w, step], `None` where it has none there.
pub(crate) fn mean_in_window<'a>(
    run: impl Iterator<Item = &'a HeadlinePoint>,
    step: u64,
    w: u64,
) -> Option<f64> {
    let (sum, n) = run
        .filter(|q| q.step <= step && q.step + w > step && !q.success.is_nan())
        .fold((0.0, 0usize), |(s, n), q| (s + q.success, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// Per seed that reached `step`, the mean success of its evaluations in (step − w, step]; then
/// median [p30, p70] over those seeds. One evaluation's success swings (xy seed 2 at (0,16): 0.80,
/// 0.10, 0.90 at 2.7–2.9M); the mean over a window says where a run stands with less of that.
pub(crate) fn window_mean(
    series: &[HeadlinePoint],
    (env, rep, var): (&str, &str, &str),
    step: u64,
    w: u64,
) -> Option<Best> {
    let mut per_seed: BTreeMap<i64, Vec<&HeadlinePoint>> = BTreeMap::new();
    for p in series.iter().filter(|p| p.env == env && p.representation == rep && p.variant == var) {
        per_seed.entry(p.seed).or_default().push(p);
    }
    let mut v: Vec<f64> = per_seed
        .values()
        .filter(|run| run.iter().any(|p| p.step >= step))
        .filter_map(|run| mean_in_window(run.iter().copied(), step, w))
        .collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let q = |x| aggregate::quantile_sorted(&v, x);
    Some(Best { n: v.len(), median: q(0.5), p30: q(0.3), p70: q(0.7) })
}

/// The series with each point's success replaced by its run's mean over the evaluations in
/// (step − w, step]: what `paired` compares for `Measure::Window`.
pub(crate) fn windowed(series: &[HeadlinePoint], w: u64) -> Vec<HeadlinePoint> {
    let same_run = |p: &HeadlinePoint, q: &HeadlinePoint| {
        (&p.env, &p.representation, &p.variant, p.seed) == (&q.env, &q.representation, &q.variant, q.seed)
    };
    series
        .iter()
        .map(|p| {
            let success =
                mean_in_window(series.iter().filter(|q| same_run(p, q)), p.step, w).unwrap_or(f64::NAN);
            HeadlinePoint { success, ..p.clone() }
        })
        .collect()
}

/// The paper reports 10M steps and this campaign stages 1M–3M first.
pub(crate) const DEFAULT_MILESTONES: [u64; 5] = [1_000_000, 2_000_000, 3_000_000, 5_000_000, 10_000_000];

/// What the milestone table knows of each (env, representation, variant): its seeds, the commits
/// that trained it, and the most steps its runs are meant to train.
pub(crate) struct Groups<'a> {
    pub(crate) seeds: &'a BTreeMap<(String, String, String), std::collections::BTreeSet<i64>>,
    pub(crate) commits: &'a BTreeMap<(String, String, String), std::collections::BTreeSet<String>>,
    pub(crate) planned: &'a BTreeMap<(String, String, String), u64>,
}

pub(crate) fn milestones(
    rows: &[Row],
    series: &[HeadlinePoint],
    headline: &BTreeMap<String, String>,
    groups: &Groups,
    (at, window): (Option<Vec<u64>>, Option<u64>),
    out: &Path,
) -> anyhow::Result<Milestones> {
    let &Groups { seeds: group_seeds, commits, planned } = groups;
    let reached = rows.iter().map(|r| r.step).max().unwrap_or(0);
    let steps = at.unwrap_or_else(|| DEFAULT_MILESTONES.iter().copied().filter(|s| *s <= reached).collect());
    let mut table = Vec::new();
    let mut csv = String::from(
        "env,representation,variant,goal,step,seeds,seeds_reached,median,p30,p70,iqm,iqm_low,iqm_high,hiro_published_best_10m,hiro_sd,commits,best_seeds,best_median,best_p30,best_p70,planned_steps,window,window_seeds,window_median,window_p30,window_p70\n",
    );
    for ((env, rep, var), seeds) in group_seeds {
        let goal = shown_goal(headline, env);
        let cells: Vec<Option<Row>> = steps
            .iter()
            .map(|s| {
                rows.iter()
                    .find(|r| {
                        &r.env == env
                            && &r.representation == rep
                            && &r.variant == var
                            && r.eval_goal == goal
                            && r.step == *s
                    })
                    .cloned()
            })
            .collect();
        let best: Vec<Option<Best>> = steps.iter().map(|s| best_up_to(series, (env, rep, var), *s)).collect();
        let in_window: Vec<Option<Best>> = match window {
            Some(w) => steps.iter().map(|s| window_mean(series, (env, rep, var), *s, w)).collect(),
            None => Vec::new(),
        };
        // The commits that trained the group's runs (provenance), space-separated.
        let key = (env.clone(), rep.clone(), var.clone());
        let trained_by =
            commits.get(&key).map(|c| c.iter().cloned().collect::<Vec<_>>().join(" ")).unwrap_or_default();
        let (hiro, sd) = match published_hiro(env) {
            Some((m, sd)) => (m.to_string(), sd.to_string()),
            None => (String::new(), String::new()),
        };
        let planned = planned.get(&key).copied();
        let planned_cell = planned.map(|p| p.to_string()).unwrap_or_default();
        for (i, ((s, c), b)) in steps.iter().zip(&cells).zip(&best).enumerate() {
            let vals = match c {
                Some(r) => {
                    format!("{},{},{},{},{},{},{}", r.n, r.median, r.p30, r.p70, r.iqm, r.iqm_low, r.iqm_high)
                }
                None => "0,,,,,,".to_string(),
            };
            let best = match b {
                Some(b) => format!("{},{},{},{}", b.n, b.median, b.p30, b.p70),
                None => "0,,,".to_string(),
            };
            let mean = match (window, in_window.get(i).and_then(Option::as_ref)) {
                (Some(w), Some(b)) => format!("{w},{},{},{},{}", b.n, b.median, b.p30, b.p70),
                (Some(w), None) => format!("{w},0,,,"),
                (None, _) => ",,,,".to_string(),
            };
            csv += &format!(
                "{env},{rep},{var},\"{goal}\",{s},{},{vals},{hiro},{sd},{trained_by},{best},{planned_cell},{mean}\n",
                seeds.len()
            );
        }
        table.push(MilestoneRow {
            env: env.clone(),
            representation: rep.clone(),
            variant: var.clone(),
            goal: goal.to_string(),
            seeds: seeds.len(),
            cells,
            best,
            window: in_window,
            planned,
        });
    }
    std::fs::create_dir_all(out)?;
    let path = out.join("milestones.csv");
    std::fs::write(&path, csv)?;
    Ok(Milestones { steps, window, rows: table, csv: path })
}

/// The milestone table: median [p30, p70] over the seeds that reached each step, and how many of
/// the group's seeds that is, next to HIRO's published best.
pub fn print_milestones(m: &Milestones) {
    if m.steps.is_empty() {
        println!(
            "success at the headline goal by step: no run has reached 1M steps yet (--at picks other steps)"
        );
        return;
    }
    println!(
        "success at the headline goal by step: median [p30, p70] over the seeds that reached it (reached/seeds)"
    );
    let mut head = format!("{:<22} {:<14} {:<22} {:<12}", "env", "representation", "variant", "goal");
    for s in &m.steps {
        head += &format!(" {:>24}", fmt_steps(*s));
    }
    head += "   HIRO published (best in 10M)";
    println!("{head}");
    // One line per method: its cells (median, p30, p70, seeds reached) after its names.
    let line = |r: &MilestoneRow, cells: Vec<Option<(f64, f64, f64, usize)>>| {
        let MilestoneRow { env, representation: rep, variant: var, goal, seeds, planned, .. } = r;
        let mut line = format!("{env:<22} {rep:<14} {var:<22} {goal:<12}");
        for (c, s) in cells.into_iter().zip(&m.steps) {
            let cell = match (c, planned) {
                (Some((m, lo, hi, n)), _) => format!("{m:.2} [{lo:.2}, {hi:.2}] {n}/{seeds}"),
                // Point Maze's runs stop at 1M: its 2M is no step they fell short of.
                (None, Some(p)) if p < s => format!("— (runs end at {})", fmt_steps(*p)),
                (None, _) => format!("not reached 0/{seeds}"),
            };
            line += &format!(" {cell:>24}");
        }
        line
    };
    for r in &m.rows {
        let mut l = line(
            r,
            r.cells.iter().map(|c| c.as_ref().map(|c| (c.median, c.p30, c.p70, c.n as usize))).collect(),
        );
        match published_hiro(&r.env) {
            Some((v, sd)) => l += &format!("   {v:.2} ± {sd:.2}"),
            None => l += "   —",
        }
        println!("{l}");
    }
    println!(
        "best evaluation up to the step (HIRO's measure): median [p30, p70] over the seeds that reached it"
    );
    println!("{}", head.trim_end_matches("   HIRO published (best in 10M)"));
    for r in &m.rows {
        println!(
            "{}",
            line(r, r.best.iter().map(|b| b.as_ref().map(|b| (b.median, b.p30, b.p70, b.n))).collect())
        );
    }
    if let Some(w) = m.window {
        println!(
            "mean success over each seed's evaluations in the last {} up to the step: median [p30, p70] over the seeds that reached it",
            fmt_steps(w)
        );
        println!("{}", head.trim_end_matches("   HIRO published (best in 10M)"));
        for r in &m.rows {
            println!(
                "{}",
                line(r, r.window.iter().map(|b| b.as_ref().map(|b| (b.median, b.p30, b.p70, b.n))).collect())
            );
        }
    }
    println!("wrote {}", m.csv.display());
}
