//! `goalspace analyze DIR`: success across seeds for every run under DIR, the summary
//! table, a printed table at the final and best step, and Figure-3-style panels.

pub use crate::train::figure;

use anyhow::Context;
use goalspace_analysis::aggregate::{self, Row};
use goalspace_analysis::small_n;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub(crate) use crate::rundir::discover::*;
mod steps;
pub use steps::*;
mod milestones;
pub use milestones::*;
mod pairs;
pub use pairs::*;
mod learned;
pub use learned::*;
mod print;
pub use print::*;
pub(crate) mod plot;
pub use plot::*;
mod synthetic;
pub use synthetic::*;

#[cfg(test)]
mod tests;

/// A run directory left out of the aggregates, and why.
pub struct Skipped {
    pub dir: PathBuf,
    pub why: String,
}

pub struct Report {
    pub runs: usize,
    pub skipped: Vec<Skipped>,
    pub rows: Vec<Row>,
    /// Per env, the label of its headline evaluation goal (the paper's single hard goal).
    pub headline: BTreeMap<String, String>,
    /// `--pair a,b`: the paired differences b − a per seed.
    pub pairs: Option<Paired>,
    /// The same on each seed's mean success over the window before each step (`--window`;
    /// pairs_window.csv).
    pub pairs_window: Option<Paired>,
    /// The same in the median final distance to the headline goal (pairs_distance.csv).
    pub pairs_distance: Option<Paired>,
    /// Per (env, representation, variant), the commits that trained its runs.
    pub commits: BTreeMap<(String, String, String), std::collections::BTreeSet<String>>,
    pub summary: PathBuf,
    pub figure: Option<PathBuf>,
    /// distance.csv: per method and step, the median over seeds of each run's median final
    /// distance to the headline goal (with p30, p70); `figure_distance` draws it.
    pub distances: PathBuf,
    pub figure_distance: Option<PathBuf>,
    /// Success at the headline goal at chosen steps (`--at`), per method.
    pub milestones: Milestones,
    /// Per (env, representation, variant), how many seeds (runs) the group has.
    pub seeds: BTreeMap<(String, String, String), usize>,
    /// Per run and evaluation goal, the first evaluation at which the goal was learned.
    pub learned: LearnedBy,
}

/// Analyse every run under `dir`; write `out/summary.{parquet,csv}` and `out/figure3.png`.
/// What `analyze` does besides the summary.
pub struct Options<'a> {
    /// Bootstrap resamples and their seed.
    pub reps: usize,
    pub seed: u64,
    pub figure: bool,
    /// Take unfinished runs as far as they got.
    pub partial: bool,
    /// The paired comparison b − a (representation names).
    pub pair: Option<(&'a str, &'a str)>,
    /// The steps of the milestone table; `None`: the paper's 1M, 2M, 3M, 5M and 10M, those that
    /// some run has reached.
    pub at: Option<Vec<u64>>,
    /// The success rate that counts a goal as learned (the steps-until table, learned_by.csv).
    pub threshold: f64,
    /// Judge `threshold` on the mean success of the last `smooth` evaluations (1: each alone).
    pub smooth: usize,
    /// The window of the milestone table's mean column and of pairs_window.csv: each seed's mean
    /// success over its evaluations in (step − window, step]. `None`: neither.
    pub window: Option<u64>,
}

pub fn analyze(reg: &goalspace_core::Registry, dir: &Path, out: &Path, o: Options) -> anyhow::Result<Report> {
    let Options { reps, seed, figure, partial, pair, at, threshold, smooth, window } = o;
    let mut dirs = Vec::new();
    find_runs(dir, &mut dirs).with_context(|| format!("reading {}", dir.display()))?;
    let mut skipped = Vec::new();
    let mut frames = Vec::new();
    let mut scoring: BTreeMap<String, (Scoring, std::collections::BTreeSet<i64>)> = BTreeMap::new();
    let mut headline: BTreeMap<String, String> = BTreeMap::new();
    let mut unfinished_envs = std::collections::BTreeSet::new();
    let mut commits: BTreeMap<(String, String, String), std::collections::BTreeSet<String>> = BTreeMap::new();
    let mut group_seeds: BTreeMap<(String, String, String), std::collections::BTreeSet<i64>> =
        BTreeMap::new();
    // Per group, the most steps any of its runs is meant to train (`train.steps`).
    let mut planned: BTreeMap<(String, String, String), u64> = BTreeMap::new();
    // (env, representation, variant, seed) → kernel path(s), for the paired comparison.
    let mut kernels: BTreeMap<(String, String, String, i64), String> = BTreeMap::new();
    // Per run, its evaluations' median final distance per goal (for distance.csv).
    let mut distances: Vec<RunDistances> = Vec::new();
    for d in dirs {
        let (meta, sc) = match meta_of(reg, &d) {
            Ok(m) => m,
            Err(why) => {
                skipped.push(Skipped { dir: d, why });
                continue;
            }
        };
        let unfinished = !d.join("done").exists();
        if unfinished && !partial {
            skipped.push(Skipped {
                dir: d,
                why: "incomplete (no `done` marker; --partial takes it as far as it got)".into(),
            });
            continue;
        }
        if unfinished {
            unfinished_envs.insert(meta.env.clone());
        }
        match aggregate::run_success(&meta) {
            Ok(f) => {
                if let Some(n) = sc.steps {
                    let e = planned
                        .entry((meta.env.clone(), meta.representation.clone(), meta.variant.clone()))
                        .or_default();
                    *e = (*e).max(n);
                }
                let e = scoring.entry(meta.env.clone()).or_insert((sc, Default::default()));
                e.1.insert(meta.seed);
                match headline_of(reg, &d) {
                    Ok(h) => match headline.get(&meta.env) {
                        Some(prev) if *prev != h => eprintln!(
                            "warning: {} has headline goal {h}, other {} runs {prev} (another maze scale?); \
                             the table and figure use {prev}",
                            d.display(),
                            meta.env
                        ),
                        _ => {
                            headline.entry(meta.env.clone()).or_insert(h);
                        }
                    },
                    Err(why) => eprintln!("warning: no headline goal for {}: {why}", d.display()),
                }
                commits
                    .entry((meta.env.clone(), meta.representation.clone(), meta.variant.clone()))
                    .or_default()
                    .extend(commits_of(&d));
                group_seeds
                    .entry((meta.env.clone(), meta.representation.clone(), meta.variant.clone()))
                    .or_default()
                    .insert(meta.seed);
                kernels.insert(
                    (meta.env.clone(), meta.representation.clone(), meta.variant.clone(), meta.seed),
                    kernels_of(&d),
                );
                frames.push(f);
                let rows = goalspace_analysis::read_run_table(&d, "eval")
                    .and_then(|df| goalspace_analysis::eval_summary(&df))
                    .and_then(|t| goalspace_analysis::eval_rows(&t));
                match rows {
                    Ok(rows) => distances.push((
                        (meta.env.clone(), meta.representation.clone(), meta.variant.clone()),
                        meta.seed,
                        rows.into_iter().map(|(st, g, _, dist, _)| (st, g, dist)).collect(),
                    )),
                    Err(e) => eprintln!("warning: {}: no final distances: {e}", d.display()),
                }
            }
            Err(why) => skipped.push(Skipped { dir: d, why: format!("eval.parquet: {why}") }),
        }
    }
    let runs = frames.len();
    if runs == 0 {
        anyhow::bail!(
            "no complete run under {} to aggregate ({} left out{})",
            dir.display(),
            skipped.len(),
            skipped.first().map(|s| format!(", e.g. {}: {}", s.dir.display(), s.why)).unwrap_or_default()
        );
    }
    let per_run = aggregate::concat_runs(frames)?;
    let series = headline_series(&per_run, &headline)?;
    let learned = learned_by(&per_run, &headline, threshold, smooth, pair, reps, seed, out)?;
    let pairs = match pair {
        Some((a, b)) => Some(paired(&series, &kernels, (a, b), reps, seed, out, Measure::Success)?),
        None => None,
    };
    let pairs_window = match (pair, window) {
        (Some((a, b)), Some(w)) => {
            Some(paired(&windowed(&series, w), &kernels, (a, b), reps, seed, out, Measure::Window(w))?)
        }
        _ => None,
    };
    let pairs_distance = match pair {
        Some((a, b)) => {
            let d = distance_series(&distances, &headline);
            Some(paired(&d, &kernels, (a, b), reps, seed, out, Measure::Distance)?)
        }
        None => None,
    };
    let mut summary = aggregate::summarize(per_run, reps, seed)?;
    std::fs::create_dir_all(out)?;
    let stem = out.join("summary");
    goalspace_analysis::write_frame(&stem, &mut summary)?;
    let rows = aggregate::rows(&summary)?;
    let groups = Groups { seeds: &group_seeds, commits: &commits, planned: &planned };
    let milestones = milestones(&rows, &series, &headline, &groups, (at, window), out)?;
    let dist_rows = distance_rows(&distances, &headline);
    let dist_csv = out.join("distance.csv");
    let mut text = String::from("env,representation,variant,eval_goal,step,seeds,median,p30,p70\n");
    for r in &dist_rows {
        text += &format!(
            "{},{},\"{}\",\"{}\",{},{},{},{},{}\n",
            r.env, r.representation, r.variant, r.eval_goal, r.step, r.n, r.median, r.p30, r.p70
        );
    }
    std::fs::write(&dist_csv, text)?;
    let mut fig_distance = None;
    let fig = if figure {
        let p = out.join("figure3.png");
        let labels: BTreeMap<String, (String, String)> = scoring
            .keys()
            .map(|env| {
                let s = &scoring[env].0;
                let scale = s.scale.map(|v| format!(", maze scale {v}")).unwrap_or_default();
                let part = if unfinished_envs.contains(env) { ", runs unfinished" } else { "" };
                (
                    env.clone(),
                    (part.to_string(), format!("success: {} distance < {}{scale}", s.rule, s.threshold)),
                )
            })
            .collect();
        draw(&p, &rows, &labels, &headline, &YAxis::success())?;
        if !dist_rows.is_empty() {
            let pd = out.join("figure3_distance.png");
            let radius: BTreeMap<String, f64> =
                scoring.iter().map(|(env, (s, _))| (env.clone(), s.threshold)).collect();
            draw(&pd, &dist_rows, &labels, &headline, &YAxis::distance(&radius))?;
            fig_distance = Some(pd);
        }
        Some(p)
    } else {
        None
    };
    Ok(Report {
        runs,
        skipped,
        rows,
        headline,
        commits,
        pairs,
        pairs_window,
        pairs_distance,
        summary: stem.with_extension("parquet"),
        figure: fig,
        distances: dist_csv,
        figure_distance: fig_distance,
        milestones,
        seeds: group_seeds.iter().map(|(k, v)| (k.clone(), v.len())).collect(),
        learned,
    })
}
