//! `goalspace analyze DIR`: success across seeds for every run under DIR, the summary
//! table, a printed table at the final and best step, and Figure-3-style panels.

pub mod figure;

use anyhow::Context;
use goalspace_analysis::aggregate::{self, Row, RunMeta};
use goalspace_analysis::small_n;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a run's config says about how it was scored (written on the figure).
#[derive(Clone, Debug, Default)]
struct Scoring {
    rule: String,
    threshold: f64,
    scale: Option<f64>,
    /// `train.steps`: how far the run is meant to go.
    steps: Option<u64>,
}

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

fn find_runs(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    if dir.join("config.toml").is_file() {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    let mut entries: Vec<_> = std::fs::read_dir(dir)?.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        let hidden = p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if p.is_dir() && !hidden {
            find_runs(&p, out)?;
        }
    }
    Ok(())
}

/// The headline goal's label (as the eval table writes goals) of the env a run's config.toml
/// builds, or why it cannot be had.
fn headline_of(reg: &goalspace_core::Registry, dir: &Path) -> Result<String, String> {
    let text = std::fs::read_to_string(dir.join("config.toml")).map_err(|e| format!("config.toml: {e}"))?;
    let t: toml::Table = text.parse().map_err(|e| format!("config.toml does not parse: {e}"))?;
    let mut env = t.get("env").and_then(|v| v.as_table()).cloned().ok_or("config.toml has no [env]")?;
    let name =
        env.remove("name").and_then(|v| v.as_str().map(String::from)).ok_or("config.toml lacks env.name")?;
    let settings = serde_json::to_value(&env).map_err(|e| e.to_string())?;
    let env = reg.build_env(&name, settings).map_err(|e| e.to_string())?;
    env.spec().task.headline().map(crate::train::goal_label).ok_or("the env has no evaluation goal".into())
}

/// The commits that trained a run: provenance.json's segments, else the eval table's `commit`
/// column; runs from before provenance say so.
fn commits_of(dir: &Path) -> Vec<String> {
    let from_prov = crate::rundir::provenance::Provenance::read(dir).map(|p| p.commits()).unwrap_or_default();
    if !from_prov.is_empty() {
        return from_prov;
    }
    let from_table = goalspace_analysis::read_parquet(&dir.join("eval.parquet")).ok().and_then(|df| {
        let c = df.column("commit").ok()?.str().ok()?.clone();
        let mut v: Vec<String> = c.iter().flatten().map(String::from).collect();
        v.sort();
        v.dedup();
        Some(v)
    });
    from_table.filter(|v| !v.is_empty()).unwrap_or_else(|| vec!["unknown (no provenance)".into()])
}

/// The matmul kernel paths a run was trained on (`avx512`, `avx2`, …; several if it moved), from
/// its provenance: the same seed on another path gives other numbers from the first update on.
fn kernels_of(dir: &Path) -> String {
    let segs = crate::rundir::provenance::Provenance::read(dir).map(|p| p.segments).unwrap_or_default();
    let mut k: Vec<&str> = segs.iter().map(|s| s.kernel.as_str()).collect();
    k.dedup();
    if k.is_empty() { "unknown".into() } else { k.join("+") }
}

/// The variant a run is compared under: its `output.variant` less what names the env and the
/// method, which have their own columns. That is the sweep's `env.name=`, `env.images=` and
/// `representation.name=` keys, and a hand-named variant's leading `<method>_` (`norl_wrapped`
/// and `xy_wrapped` are one variant of two methods: their directories must differ, their
/// comparison must pair).
fn variant_label(variant: &str, representation: &str) -> String {
    let rest: Vec<&str> = variant
        .split(',')
        .filter(|p| !["env.name=", "env.images=", "representation.name="].iter().any(|k| p.starts_with(k)))
        .map(|p| p.strip_prefix(representation).and_then(|r| r.strip_prefix('_')).unwrap_or(p))
        .filter(|p| !p.is_empty() && *p != representation)
        .collect();
    if rest.is_empty() { "default".to_string() } else { rest.join(",") }
}

fn meta_of(dir: &Path) -> Result<(RunMeta, Scoring), String> {
    let text = std::fs::read_to_string(dir.join("config.toml")).map_err(|e| format!("config.toml: {e}"))?;
    let t: toml::Table = text.parse().map_err(|e| format!("config.toml does not parse: {e}"))?;
    let get = |sec: &str, key: &str| t.get(sec).and_then(|s| s.get(key)).cloned();
    let s = |sec: &str, key: &str| {
        get(sec, key)
            .and_then(|v| v.as_str().map(String::from))
            .ok_or(format!("config.toml lacks {sec}.{key}"))
    };
    let num = |v: Option<toml::Value>| v.and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)));
    // Images variants are their own envs (their own Figure 3 panels); the sweep keys that name
    // the env and the method are already in those columns, so the variant keeps the rest.
    let images = get("env", "images").and_then(|v| v.as_bool()).unwrap_or(false);
    let env = crate::train::env_label(&s("env", "name")?, images);
    let representation = s("representation", "name")?;
    let variant =
        variant_label(&s("output", "variant").unwrap_or_else(|_| "default".into()), &representation);
    let meta = RunMeta {
        dir: dir.to_path_buf(),
        env,
        representation,
        variant,
        seed: get("train", "seed").and_then(|v| v.as_integer()).ok_or("config.toml lacks train.seed")?,
    };
    let scoring = Scoring {
        rule: s("env", "success_rule").unwrap_or_else(|_| "final".into()),
        threshold: num(get("env", "success_threshold")).unwrap_or(f64::NAN),
        scale: num(get("env", "scale")),
        steps: get("train", "steps").and_then(|v| v.as_integer()).and_then(|v| u64::try_from(v).ok()),
    };
    Ok((meta, scoring))
}

/// The label of the headline goal of the env a run's config.toml builds, if it can be had.
pub(crate) fn headline_label(reg: &goalspace_core::Registry, dir: &Path) -> Option<String> {
    headline_of(reg, dir).ok()
}

/// A run's last evaluation at its env's headline goal: (goal, step, success); `None` before its
/// first evaluation or where its tables cannot be read.
pub(crate) fn last_headline(reg: &goalspace_core::Registry, dir: &Path) -> Option<(String, u64, f64)> {
    let (meta, _) = meta_of(dir).ok()?;
    if !dir.join("eval.parquet").exists() {
        return None;
    }
    let goal = headline_of(reg, dir).ok()?;
    let df = aggregate::run_success(&meta).ok()?;
    let steps = df.column("step").ok()?.u64().ok()?.clone();
    let goals = df.column("eval_goal").ok()?.str().ok()?.clone();
    let succ = df.column("success").ok()?.f64().ok()?.clone();
    (0..df.height())
        .filter_map(|i| Some((steps.get(i)?, goals.get(i)?, succ.get(i)?)))
        .filter(|(_, g, _)| *g == goal)
        .max_by_key(|(s, _, _)| *s)
        .map(|(s, _, v)| (goal.clone(), s, v))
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
        let (meta, sc) = match meta_of(&d) {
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

/// Steps as the figure and tables write them: 600k, 1M, 2.5M.
pub fn fmt_steps(step: u64) -> String {
    if step >= 1_000_000 {
        let m = format!("{:.2}", step as f64 / 1e6);
        format!("{}M", m.trim_end_matches('0').trim_end_matches('.'))
    } else if step >= 1_000 {
        let k = format!("{:.1}", step as f64 / 1e3);
        format!("{}k", k.trim_end_matches('0').trim_end_matches('.'))
    } else {
        step.to_string()
    }
}

/// `1M,2M,3M`, `500k` or plain numbers: the steps of `--at`.
pub fn parse_steps(text: &str) -> Result<Vec<u64>, String> {
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (num, mult) = match part.as_bytes().last() {
            Some(b'M' | b'm') => (&part[..part.len() - 1], 1e6),
            Some(b'k' | b'K') => (&part[..part.len() - 1], 1e3),
            _ => (part, 1.0),
        };
        let v: f64 =
            num.parse().map_err(|_| format!("`{part}` is not a step count (e.g. 1M, 500k, 250000)"))?;
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("`{part}`: a step count is positive"));
        }
        out.push((v * mult).round() as u64);
    }
    if out.is_empty() {
        return Err("no steps given (e.g. --at 1M,2M,3M)".into());
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// What one method's curve on a panel stands on: its seeds and how far each got, from the seed
/// count of every evaluation step: "3 seeds to 600k, 2 to 3M" (three seeds evaluated up to
/// 600k, two of them on to 3M); one seed says it has no band.
fn reach_label(points: &[(u64, u64)]) -> String {
    let mut pts = points.to_vec();
    pts.sort_unstable();
    let max_n = pts.iter().map(|p| p.1).max().unwrap_or(0);
    // For c seeds, the last step at least c seeds reached; equal reaches merge into the largest c.
    let mut groups: Vec<(u64, u64)> = Vec::new();
    for c in (1..=max_n).rev() {
        let reach = pts.iter().filter(|p| p.1 >= c).map(|p| p.0).max().unwrap_or(0);
        match groups.last() {
            Some(&(_, r)) if r == reach => {}
            _ => groups.push((c, reach)),
        }
    }
    let mut text = String::new();
    for (i, (c, reach)) in groups.iter().enumerate() {
        let seeds = if i > 0 {
            format!(", {c}")
        } else if *c == 1 {
            "1 seed".to_string()
        } else {
            format!("{c} seeds")
        };
        text += &format!("{seeds} to {}", fmt_steps(*reach));
    }
    match groups.as_slice() {
        [(1, _)] => text += " (no band)",
        [.., (_, before), (1, _)] => text += &format!(" (no band past {})", fmt_steps(*before)),
        _ => {}
    }
    text
}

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
type RunDistances = ((String, String, String), i64, Vec<(u64, String, f64)>);

/// Every run's median final distance at its env's headline goal, per evaluation, in the shape of
/// the success series (for `paired`).
fn distance_series(runs: &[RunDistances], headline: &BTreeMap<String, String>) -> Vec<HeadlinePoint> {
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
fn distance_rows(runs: &[RunDistances], headline: &BTreeMap<String, String>) -> Vec<Row> {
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
fn headline_series(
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
fn best_up_to(series: &[HeadlinePoint], (env, rep, var): (&str, &str, &str), step: u64) -> Option<Best> {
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
fn mean_in_window<'a>(run: impl Iterator<Item = &'a HeadlinePoint>, step: u64, w: u64) -> Option<f64> {
    let (sum, n) = run
        .filter(|q| q.step <= step && q.step + w > step && !q.success.is_nan())
        .fold((0.0, 0usize), |(s, n), q| (s + q.success, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// Per seed that reached `step`, the mean success of its evaluations in (step − w, step]; then
/// median [p30, p70] over those seeds. One evaluation's success swings (xy seed 2 at (0,16): 0.80,
/// 0.10, 0.90 at 2.7–2.9M); the mean over a window says where a run stands with less of that.
fn window_mean(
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
fn windowed(series: &[HeadlinePoint], w: u64) -> Vec<HeadlinePoint> {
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
const DEFAULT_MILESTONES: [u64; 5] = [1_000_000, 2_000_000, 3_000_000, 5_000_000, 10_000_000];

/// What the milestone table knows of each (env, representation, variant): its seeds, the commits
/// that trained it, and the most steps its runs are meant to train.
struct Groups<'a> {
    seeds: &'a BTreeMap<(String, String, String), std::collections::BTreeSet<i64>>,
    commits: &'a BTreeMap<(String, String, String), std::collections::BTreeSet<String>>,
    planned: &'a BTreeMap<(String, String, String), u64>,
}

fn milestones(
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

/// The paired test of the campaign's claim (norl against xy): per env and step where both methods have
/// a run of the same seed, success(b) − success(a) at the headline goal per seed, their mean and
/// a 95 % percentile bootstrap interval of the mean over seeds. Written to `out/pairs.csv`.
/// Beside it, the unpaired comparison over every seed of each method at that step: a pair whose
/// runs were trained on different kernel paths (another machine) shares only its seed number,
/// not its numbers, and the unpaired comparison assumes no pairing at all.
pub struct Paired {
    pub a: String,
    pub b: String,
    pub measure: Measure,
    /// (env, variant, step, seed, success a, success b): a run pairs with the other method's run
    /// of the same env, variant and seed (Point Maze's norl `paper` variant has no xy partner).
    pub rows: Vec<PairRow>,
    /// (env, variant, seed) → (kernel path of a's run, of b's run), for the paired seeds.
    pub kernels: BTreeMap<(String, String, i64), (String, String)>,
    /// (env, variant, step) → (seeds, mean difference, low, high).
    pub summary: BTreeMap<PairAt, MeanCi>,
    /// (env, variant, step) → every seed of each method at that step.
    pub unpaired: BTreeMap<PairAt, Unpaired>,
    pub csv: PathBuf,
}

/// mean(b) − mean(a) over every seed of each at one step, with its two-sample bootstrap interval.
pub struct Unpaired {
    pub seeds_a: usize,
    pub seeds_b: usize,
    pub difference: f64,
    pub low: f64,
    pub high: f64,
}

/// One seed's pair: env, variant, step, seed, success of a, success of b.
pub type PairRow = (String, String, u64, i64, f64, f64);
/// (env, variant, step): where a pair's seeds are compared.
pub type PairAt = (String, String, u64);
/// (seeds, mean, low, high): a mean over seeds with its 95 % bootstrap interval.
pub type MeanCi = (usize, f64, f64, f64);
/// A run's (first step at which it learned a goal, if it has, its last evaluation's step).
pub type Censored = (Option<u64>, u64);
/// (env, representation, variant, goal).
pub type GoalOf = (String, String, String, String);

/// An env's label, with its variant where that is not the default (`ant_maze [tau=1]`).
fn env_variant(env: &str, variant: &str) -> String {
    if variant == "default" { env.to_string() } else { format!("{env} [{variant}]") }
}

/// What `paired` compares: success, or the median final distance (where success is a threshold
/// on it, and near 0 or 1 says little).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Measure {
    Success,
    Distance,
    /// Each seed's mean success over its evaluations in (step − window, step].
    Window(u64),
}

impl Measure {
    fn column(self) -> &'static str {
        match self {
            Measure::Success => "success",
            Measure::Distance => "distance",
            Measure::Window(_) => "window_success",
        }
    }
    fn file(self) -> &'static str {
        match self {
            Measure::Success => "pairs.csv",
            Measure::Distance => "pairs_distance.csv",
            Measure::Window(_) => "pairs_window.csv",
        }
    }
    fn what(self) -> String {
        match self {
            Measure::Success => "success".into(),
            Measure::Distance => "median final distance (negative: b ends nearer the goal)".into(),
            Measure::Window(w) => format!("mean success over the evaluations in the last {}", fmt_steps(w)),
        }
    }
}

fn paired(
    series: &[HeadlinePoint],
    kernels: &BTreeMap<(String, String, String, i64), String>,
    (a, b): (&str, &str),
    reps: usize,
    seed: u64,
    out: &Path,
    measure: Measure,
) -> anyhow::Result<Paired> {
    // (env, variant, step, seed) → (success of a, success of b) at the env's headline goal.
    type Cell = (Option<f64>, Option<f64>);
    let mut cell: BTreeMap<(String, String, u64, i64), Cell> = BTreeMap::new();
    for p in series {
        let e = cell.entry((p.env.clone(), p.variant.clone(), p.step, p.seed)).or_default();
        if p.representation == a {
            e.0 = Some(p.success);
        } else if p.representation == b {
            e.1 = Some(p.success);
        }
    }
    // Every seed of each method per (env, variant, step), paired or not.
    let mut each: BTreeMap<PairAt, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
    for ((e, var, st, _), (x, y)) in &cell {
        let v = each.entry((e.clone(), var.clone(), *st)).or_default();
        v.0.extend(x);
        v.1.extend(y);
    }
    let unpaired = each
        .into_iter()
        .filter(|(_, (x, y))| !x.is_empty() && !y.is_empty())
        .map(|(k, (x, y))| {
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let (low, high) = aggregate::diff_interval(&x, &y, reps, seed);
            let difference = mean(&y) - mean(&x);
            (k, Unpaired { seeds_a: x.len(), seeds_b: y.len(), difference, low, high })
        })
        .collect();
    let rows: Vec<PairRow> =
        cell.into_iter().filter_map(|((e, var, st, sd), (x, y))| Some((e, var, st, sd, x?, y?))).collect();
    let kernel = |e: &str, var: &str, r: &str, sd: i64| {
        kernels
            .get(&(e.to_string(), r.to_string(), var.to_string(), sd))
            .cloned()
            .unwrap_or_else(|| "unknown".into())
    };
    let kernels: BTreeMap<(String, String, i64), (String, String)> = rows
        .iter()
        .map(|(e, var, _, sd, _, _)| {
            ((e.clone(), var.clone(), *sd), (kernel(e, var, a, *sd), kernel(e, var, b, *sd)))
        })
        .collect();
    let mut by: BTreeMap<PairAt, Vec<f64>> = BTreeMap::new();
    for (e, var, st, _, x, y) in &rows {
        by.entry((e.clone(), var.clone(), *st)).or_default().push(y - x);
    }
    let summary = by
        .into_iter()
        .map(|(k, d)| {
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            let (lo, hi) = aggregate::mean_interval(&d, reps, seed);
            (k, (d.len(), mean, lo, hi))
        })
        .collect();
    let csv = out.join(measure.file());
    let m = measure.column();
    let mut text = format!("env,variant,step,seed,{m}_{a},{m}_{b},difference,kernel_{a},kernel_{b}\n");
    for (e, var, st, sd, x, y) in &rows {
        let (ka, kb) = &kernels[&(e.clone(), var.clone(), *sd)];
        text += &format!("{e},\"{var}\",{st},{sd},{x},{y},{},{ka},{kb}\n", y - x);
    }
    std::fs::create_dir_all(out)?;
    std::fs::write(&csv, text)?;
    Ok(Paired { a: a.into(), b: b.into(), measure, rows, kernels, summary, unpaired, csv })
}

/// How soon each goal was learned: per run and evaluation goal, the first evaluation whose
/// success reached `threshold`. A fixed step's success swings between evaluations (norl seed 0
/// scored 0.38, 0.24, 0.74 at 2.7–2.9M), while the step a goal is first learned compares the
/// methods' sample efficiency at every goal, the easy ones included. A run that has not learned a
/// goal is censored at its last evaluation: it is only known to need more.
pub struct LearnedBy {
    pub threshold: f64,
    /// Success is the mean over this many evaluations (the one judged and those before it).
    pub smooth: usize,
    /// (env, representation, variant, goal) → seed → (first step at ≥ threshold, last step).
    pub runs: BTreeMap<GoalOf, BTreeMap<i64, Censored>>,
    pub headline: BTreeMap<String, String>,
    /// `--pair a,b`: per (env, goal), per seed both methods have, steps(b) − steps(a).
    pub pairs: Option<LearnedPairs>,
    pub csv: PathBuf,
}

impl LearnedBy {
    /// What counts as learned: `success ≥ 0.50`, or with smoothing `the mean success of the last 3
    /// evaluations ≥ 0.50`.
    pub fn criterion(&self) -> String {
        match self.smooth {
            1 => format!("success ≥ {:.2}", self.threshold),
            k => format!("the mean success of the last {k} evaluations ≥ {:.2}", self.threshold),
        }
    }
}

/// The paired steps-until differences b − a.
pub struct LearnedPairs {
    pub a: String,
    pub b: String,
    /// (env, variant, goal) → seed → the difference.
    pub rows: BTreeMap<(String, String, String), BTreeMap<i64, StepDiff>>,
    /// (env, variant, goal) → (seeds, mean, low, high) where every paired seed's difference is known.
    pub summary: BTreeMap<(String, String, String), MeanCi>,
}

/// steps(b) − steps(a) for one seed, where censoring may leave only a bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepDiff {
    Exact(i64),
    /// b has not learned by its last evaluation: the difference exceeds this.
    Above(i64),
    /// a has not learned by its last evaluation, b has: the difference is below this.
    Below(i64),
    /// Neither bound says anything (both censored, or a censored bound on the wrong side).
    Unknown,
}

impl StepDiff {
    fn of(a: Censored, b: Censored) -> Self {
        match (a, b) {
            ((Some(x), _), (Some(y), _)) => StepDiff::Exact(y as i64 - x as i64),
            // b > last_b, so b − x > last_b − x.
            ((Some(x), _), (None, lb)) => StepDiff::Above(lb as i64 - x as i64),
            // a > last_a, so y − a < y − last_a.
            ((None, la), (Some(y), _)) => StepDiff::Below(y as i64 - la as i64),
            _ => StepDiff::Unknown,
        }
    }

    pub fn label(&self) -> String {
        match self {
            StepDiff::Exact(d) => fmt_signed_steps(*d),
            StepDiff::Above(d) => format!(">{}", fmt_signed_steps(*d)),
            StepDiff::Below(d) => format!("<{}", fmt_signed_steps(*d)),
            StepDiff::Unknown => "?".into(),
        }
    }
}

/// +400k, −1.2M, +0.
pub fn fmt_signed_steps(d: i64) -> String {
    let sign = if d < 0 { "−" } else { "+" };
    format!("{sign}{}", fmt_steps(d.unsigned_abs()))
}

/// The median over seeds of a censored sample ((learned at, last step) per seed), `Some` only
/// where the censoring cannot move it: the median with each censored value at its bound equals
/// the median with it at infinity.
pub fn censored_median(v: &[Censored]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let median = |at: &dyn Fn(u64) -> f64| {
        let mut x: Vec<f64> = v.iter().map(|(s, last)| s.map_or(at(*last), |s| s as f64)).collect();
        x.sort_by(f64::total_cmp);
        let n = x.len();
        if n % 2 == 1 { x[n / 2] } else { (x[n / 2 - 1] + x[n / 2]) / 2.0 }
    };
    // Just above the bound (a censored run learns after its last evaluation, if ever).
    let (low, high) = (median(&|last| last as f64 + 0.5), median(&|_| f64::INFINITY));
    (high.is_finite() && low == high).then_some(high)
}

/// The step of the first evaluation (of `evals`, (step, success) in step order) whose mean
/// success over it and the `smooth − 1` before it (fewer at the run's start) reaches `threshold`.
/// Causal: a run's later evaluations never move it; with smooth > 1, one lucky evaluation between
/// failures does not count as learned.
pub fn first_learned(evals: &[(u64, f64)], threshold: f64, smooth: usize) -> Option<u64> {
    (0..evals.len())
        .find(|&j| {
            let w = &evals[j + 1 - smooth.clamp(1, j + 1)..=j];
            w.iter().map(|e| e.1).sum::<f64>() / w.len() as f64 >= threshold
        })
        .map(|j| evals[j].0)
}

#[allow(clippy::too_many_arguments)]
fn learned_by(
    per_run: &goalspace_analysis::DataFrame,
    headline: &BTreeMap<String, String>,
    threshold: f64,
    smooth: usize,
    pair: Option<(&str, &str)>,
    reps: usize,
    seed: u64,
    out: &Path,
) -> anyhow::Result<LearnedBy> {
    let s = |c: &str| aggregate::str_column(per_run, c);
    let (env, rep, var, goal) = (s("env")?, s("representation")?, s("variant")?, s("eval_goal")?);
    let step = aggregate::u64_column(per_run, "step")?;
    let seeds: Vec<i64> = per_run.column("seed")?.i64()?.iter().map(|v| v.unwrap_or(-1)).collect();
    let succ = aggregate::f64_column(per_run, "success")?;
    // The last evaluation of each run, over all its goals.
    let mut last: BTreeMap<(String, String, String, i64), u64> = BTreeMap::new();
    for i in 0..env.len() {
        let e = last.entry((env[i].clone(), rep[i].clone(), var[i].clone(), seeds[i])).or_default();
        *e = (*e).max(step[i]);
    }
    // The goals one by one: "all" pools their episodes, which is no goal to learn.
    let mut series: BTreeMap<(GoalOf, i64), Vec<(u64, f64)>> = BTreeMap::new();
    for i in (0..env.len()).filter(|&i| goal[i] != "all") {
        series
            .entry(((env[i].clone(), rep[i].clone(), var[i].clone(), goal[i].clone()), seeds[i]))
            .or_default()
            .push((step[i], succ[i]));
    }
    let mut runs: BTreeMap<GoalOf, BTreeMap<i64, Censored>> = BTreeMap::new();
    for ((g, sd), mut evals) in series {
        evals.sort_by_key(|e| e.0);
        let l = last[&(g.0.clone(), g.1.clone(), g.2.clone(), sd)];
        runs.entry(g).or_default().insert(sd, (first_learned(&evals, threshold, smooth), l));
    }
    let pairs = pair.map(|(a, b)| {
        let mut rows: BTreeMap<(String, String, String), BTreeMap<i64, StepDiff>> = BTreeMap::new();
        for ((e, r, v, g), per_seed) in &runs {
            // A run pairs with the other method's run of the same env, variant and seed.
            if r != a {
                continue;
            }
            let Some(other) = runs.get(&(e.clone(), b.to_string(), v.clone(), g.clone())) else { continue };
            for (sd, x) in per_seed {
                if let Some(y) = other.get(sd) {
                    rows.entry((e.clone(), v.clone(), g.clone()))
                        .or_default()
                        .insert(*sd, StepDiff::of(*x, *y));
                }
            }
        }
        let summary = rows
            .iter()
            .filter_map(|(k, per)| {
                let d: Vec<f64> = per
                    .values()
                    .map(|d| match d {
                        StepDiff::Exact(d) => Some(*d as f64),
                        _ => None,
                    })
                    .collect::<Option<_>>()?;
                let mean = d.iter().sum::<f64>() / d.len() as f64;
                let (lo, hi) = aggregate::mean_interval(&d, reps, seed);
                Some((k.clone(), (d.len(), mean, lo, hi)))
            })
            .collect();
        LearnedPairs { a: a.into(), b: b.into(), rows, summary }
    });
    // One row per run and goal; the group's censored median repeats on each of its rows (empty
    // where a run that has not learned yet could still move it).
    let mut csv = String::from(
        "env,representation,variant,goal,headline,seed,threshold,smooth,learned_at,last_step,median_over_seeds\n",
    );
    for ((e, r, v, g), per_seed) in &runs {
        let head = headline.get(e) == Some(g);
        let median = censored_median(&per_seed.values().copied().collect::<Vec<_>>())
            .map(|m| m.to_string())
            .unwrap_or_default();
        for (sd, (at, l)) in per_seed {
            let at = at.map(|s| s.to_string()).unwrap_or_default();
            csv += &format!("{e},{r},\"{v}\",\"{g}\",{head},{sd},{threshold},{smooth},{at},{l},{median}\n");
        }
    }
    std::fs::create_dir_all(out)?;
    let path = out.join("learned_by.csv");
    std::fs::write(&path, csv)?;
    Ok(LearnedBy { threshold, smooth, runs, headline: headline.clone(), pairs, csv: path })
}

/// The steps-until table: per method and goal (the headline first), the median over seeds and
/// each seed's step; then, with `--pair`, the paired differences per seed.
pub fn print_learned(l: &LearnedBy) {
    println!(
        "steps until {} per evaluation goal (* the headline goal): median over seeds, \
         then per seed; >L: not learned by its last evaluation L; — : the median waits on such a run",
        l.criterion()
    );
    // The headline goal first within each method, then the others in name order.
    let mut keys: Vec<&GoalOf> = l.runs.keys().collect();
    keys.sort_by_key(|(e, r, v, g)| (e, r, v, l.headline.get(e) != Some(g), g));
    for k in keys {
        let (e, r, v, g) = k;
        let per = &l.runs[k];
        let star = if l.headline.get(e) == Some(g) { "*" } else { "" };
        let v_: Vec<Censored> = per.values().copied().collect();
        let median = censored_median(&v_).map(|m| fmt_steps(m.round() as u64)).unwrap_or_else(|| "—".into());
        let seeds: Vec<String> = per
            .iter()
            .map(|(sd, (at, last))| match at {
                Some(s) => format!("seed {sd} {}", fmt_steps(*s)),
                None => format!("seed {sd} >{}", fmt_steps(*last)),
            })
            .collect();
        println!(
            "  {e:<22} {r:<14} {v:<22} {:<12} median {median:>6} | {}",
            format!("{g}{star}"),
            seeds.join(", ")
        );
    }
    if let Some(p) = &l.pairs {
        println!(
            "paired steps until {}, {} − {}, per seed (>x, <x: bounds where a run has not \
             learned the goal yet; where every seed's difference is known: {SMALL_N_LEGEND}):",
            l.criterion(),
            p.b,
            p.a
        );
        for ((e, v, g), per) in &p.rows {
            let star = if l.headline.get(e) == Some(g) { "*" } else { "" };
            let seeds: Vec<String> = per.iter().map(|(sd, d)| format!("seed {sd} {}", d.label())).collect();
            let mut line = format!("  {} {g}{star}: {}", env_variant(e, v), seeds.join(", "));
            if let Some(ci) = p.summary.get(&(e.clone(), v.clone(), g.clone())) {
                let d: Vec<f64> = per
                    .values()
                    .filter_map(|d| match d {
                        StepDiff::Exact(x) => Some(*x as f64),
                        _ => None,
                    })
                    .collect();
                let f = |x: f64| fmt_signed_steps(x.round() as i64);
                line += &format!(" | {}", small_n_cell(ci, &d, &f));
            }
            println!("{line}");
        }
    }
    println!("wrote {}", l.csv.display());
}

/// How the paired cells read (printed above them).
const SMALL_N_LEGEND: &str = "n, the mean over seeds, Student's t 95% interval, the exact sign-flip p of the mean \
     (two-sided, over all 2^n sign patterns; at n = 3 it cannot go below 0.25), and the percentile bootstrap, \
     which below 6 seeds is the range of the values and is not called a 95% interval";

/// One paired summary as n seeds can carry it: mean, t interval, exact sign-flip p, and the
/// bootstrap named for what it is at that n (`small_n`). `fmt` prints a difference.
fn small_n_cell(ci: &MeanCi, d: &[f64], fmt: &dyn Fn(f64) -> String) -> String {
    let (n, mean, lo, hi) = *ci;
    let t = match small_n::t_interval(d, 0.95) {
        Some((a, b)) => format!("t 95% [{}, {}]", fmt(a), fmt(b)),
        None => "t 95% —".into(),
    };
    let p = small_n::sign_flip_p(d).map_or("—".into(), |p| format!("{p:.3}"));
    let boot = if n < small_n::MIN_N_FOR_BOOTSTRAP {
        format!("bootstrap [{}, {}] (n < 6: the values' range, not 95%)", fmt(lo), fmt(hi))
    } else {
        format!("bootstrap 95% [{}, {}]", fmt(lo), fmt(hi))
    };
    format!("n {n}, mean {}, {t}, sign-flip p {p}, {boot}", fmt(mean))
}

/// The paired differences, per env at every step both methods reached.
pub fn print_pairs(p: &Paired) {
    println!(
        "paired difference {} − {} in {} at the headline goal, per seed ({SMALL_N_LEGEND}):",
        p.b,
        p.a,
        p.measure.what().replace("b ends", &format!("{} ends", p.b))
    );
    for ((env, var, step), (n, mean, lo, hi)) in &p.summary {
        let per: Vec<String> = p
            .rows
            .iter()
            .filter(|r| &r.0 == env && &r.1 == var && r.2 == *step)
            .map(|r| format!("seed {} {:+.2}", r.3, r.5 - r.4))
            .collect();
        let d: Vec<f64> =
            p.rows.iter().filter(|r| &r.0 == env && &r.1 == var && r.2 == *step).map(|r| r.5 - r.4).collect();
        let mut line = format!(
            "  {} step {step}: {} | {}",
            env_variant(env, var),
            per.join(", "),
            small_n_cell(&(*n, *mean, *lo, *hi), &d, &|x| format!("{x:+.3}"))
        );
        if let Some(u) = p.unpaired.get(&(env.clone(), var.clone(), *step)) {
            let what = if u.seeds_a.min(u.seeds_b) < small_n::MIN_N_FOR_BOOTSTRAP {
                "bootstrap, < 6 seeds a side: not a 95% interval"
            } else {
                "95% bootstrap"
            };
            line += &format!(
                " | unpaired ({} {}, {} {}) {:+.3} [{:+.3}, {:+.3}] ({what})",
                u.seeds_a, p.a, u.seeds_b, p.b, u.difference, u.low, u.high
            );
        }
        println!("{line}");
    }
    // Pairs trained on different kernel paths share their seed number only (said once, with
    // the success pairs).
    for ((env, var, seed), (ka, kb)) in p.kernels.iter().filter(|_| p.measure == Measure::Success) {
        if ka != kb && ka != "unknown" && kb != "unknown" {
            let env = env_variant(env, var);
            println!(
                "  note: {env} seed {seed} pairs its {} run ({ka} kernel path) with its {} run ({kb}): another \
                 machine's numbers, so the pair shares its seed number only; the unpaired column assumes no pairing",
                p.a, p.b
            );
        }
    }
    println!("wrote {}", p.csv.display());
}

/// The goal an env's table row and panel report: its headline goal, or every goal pooled
/// ("all") where the headline is unknown.
fn shown_goal<'a>(headline: &'a BTreeMap<String, String>, env: &str) -> &'a str {
    headline.get(env).map(String::as_str).unwrap_or("all")
}

/// The commits behind each group, with a warning where a group mixes several.
pub fn print_commits(commits: &BTreeMap<(String, String, String), std::collections::BTreeSet<String>>) {
    println!("commits per group:");
    for ((env, rep, var), cs) in commits {
        let list: Vec<&str> = cs.iter().map(String::as_str).collect();
        println!("  {env} / {rep} / {var}: {}", list.join(", "));
        if cs.len() > 1 {
            println!(
                "  warning: {env} / {rep} / {var} mixes {} commits; its numbers may not come from one code",
                cs.len()
            );
        }
    }
}

/// The rows of the printed table: per method, success at the env's headline goal at the final
/// step and at the step with the best median (summary.csv keeps every goal and "all"); `n` is
/// the seeds behind the row out of the group's (`2/3`: one seed has not got that far).
pub fn print_table(
    rows: &[Row],
    headline: &BTreeMap<String, String>,
    seeds: &BTreeMap<(String, String, String), usize>,
) {
    let mut by: BTreeMap<(String, String, String), Vec<&Row>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.eval_goal == shown_goal(headline, &r.env)) {
        by.entry((r.env.clone(), r.representation.clone(), r.variant.clone())).or_default().push(r);
    }
    println!(
        "{:<22} {:<14} {:<22} {:<12} {:>5} {:>9} {:>5} {:>7} {:>15} {:>6} {:>21}",
        "env",
        "representation",
        "variant",
        "goal",
        "at",
        "step",
        "n",
        "median",
        "[p30, p70]",
        "mean",
        "IQM [bootstrap]"
    );
    let mut any_few = false;
    for ((env, rep, var), rs) in by {
        let last = rs.iter().max_by_key(|r| r.step).unwrap();
        let best = rs.iter().max_by(|a, b| a.median.total_cmp(&b.median).then(b.step.cmp(&a.step))).unwrap();
        let of = seeds.get(&(env.clone(), rep.clone(), var.clone())).copied();
        for (at, r) in [("final", last), ("best", best)] {
            let n = match of {
                Some(all) if all as u64 != r.n => format!("{}/{all}", r.n),
                _ => r.n.to_string(),
            };
            let few = (r.n as usize) < small_n::MIN_N_FOR_BOOTSTRAP;
            any_few |= few;
            println!(
                "{env:<22} {rep:<14} {var:<22} {:<12} {at:>5} {:>9} {n:>5} {:>7.3} [{:>5.3}, {:>5.3}] {:>6.3} {:>5.3} [{:.3}, {:.3}]{}",
                r.eval_goal,
                r.step,
                r.median,
                r.p30,
                r.p70,
                r.mean,
                r.iqm,
                r.iqm_low,
                r.iqm_high,
                if few { "†" } else { "" }
            );
        }
    }
    if any_few {
        println!(
            "† fewer than 6 seeds: the IQM's bracket is its percentile bootstrap, which at this n spans about the \
             values' range and is not a 95% interval"
        );
    }
}

/// A font for the figure's text: `GOALSPACE_FONT`, else DejaVu Sans where distributions put it.
fn load_font() -> bool {
    let mut paths: Vec<PathBuf> = std::env::var_os("GOALSPACE_FONT").map(PathBuf::from).into_iter().collect();
    paths.extend(
        [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
            "/Library/Fonts/Arial.ttf",
            "/System/Library/Fonts/Supplemental/Arial.ttf",
        ]
        .map(PathBuf::from),
    );
    static LOADED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *LOADED.get_or_init(|| {
        for p in paths {
            if let Ok(bytes) = std::fs::read(&p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A white PNG of `n` panels, three to a row, each `w` × `h` pixels.
fn panel_grid(path: &Path, n: usize, w: u32, h: u32) -> anyhow::Result<(Area<'_>, Vec<Area<'_>>)> {
    let cols = n.clamp(1, 3);
    let nrows = n.div_ceil(cols);
    let root = BitMapBackend::new(path, (w * cols as u32, h * nrows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    let panels = root.split_evenly((nrows, cols));
    Ok((root, panels))
}

/// The legend of a panel's labelled series, at `at`.
fn legend<'a, 'b: 'a>(c: &mut Chart<'a, 'b>, at: SeriesLabelPosition) -> Result<(), String> {
    c.configure_series_labels()
        .label_font(("sans-serif", 11))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(at)
        .draw()
        .map_err(|e| e.to_string())
}

/// Write the PNG; without a font (`text` false) its captions go to a `.txt` beside it.
fn finish(root: Area, path: &Path, text: bool, captions: &[String]) -> anyhow::Result<()> {
    root.present().map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
    if !text {
        std::fs::write(path.with_extension("txt"), captions.join("\n") + "\n")?;
    }
    Ok(())
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Figure 3: one panel per env, one colour per method (representation and variant), the median
/// over seeds as a line with its p30–p70 band where two or more seeds stand behind it, steps on
/// the x axis; each legend entry says how many seeds the curve has and how far each got. Text
/// (titles, the success rule, threshold, maze scale, legend) needs a font; without one the
/// panels are drawn bare and the captions are written to `figure3.txt` beside the PNG.
/// What a Figure-3 panel plots: success in [0, 1], or the final distance from 0 to a bit above
/// the highest p70 of the panel, with the env's success radius drawn across.
struct YAxis<'a> {
    desc: &'static str,
    top: Option<f64>,
    radius: Option<&'a BTreeMap<String, f64>>,
    /// Where the curves are not: success starts low, distance high, at the left.
    legend: SeriesLabelPosition,
}

impl<'a> YAxis<'a> {
    fn success() -> Self {
        YAxis { desc: "success", top: Some(1.0), radius: None, legend: SeriesLabelPosition::UpperLeft }
    }
    fn distance(radius: &'a BTreeMap<String, f64>) -> Self {
        YAxis {
            desc: "median final distance to the goal",
            top: None,
            radius: Some(radius),
            legend: SeriesLabelPosition::LowerLeft,
        }
    }
}

fn draw(
    path: &Path,
    rows: &[Row],
    labels: &BTreeMap<String, (String, String)>,
    headline: &BTreeMap<String, String>,
    y: &YAxis,
) -> anyhow::Result<()> {
    let err = |e: String| anyhow::anyhow!("drawing {}: {e}", path.display());
    let text = load_font();
    let envs: Vec<String> = labels.keys().cloned().collect();
    let methods: Vec<(String, String)> = {
        let mut m: Vec<_> = rows.iter().map(|r| (r.representation.clone(), r.variant.clone())).collect();
        m.sort();
        m.dedup();
        m
    };
    let curves: Vec<Vec<(usize, Vec<&Row>)>> =
        envs.iter().map(|env| panel_curves(rows, env, shown_goal(headline, env), &methods)).collect();
    // A panel is wide enough for its longest legend entry (11 px text, ≈ 6.5 px a character,
    // beside the axis, the margins and the entry's line): hand-named variants make long ones.
    let longest = curves
        .iter()
        .flatten()
        .map(|(k, pts)| curve_label(&methods[*k], pts).chars().count())
        .max()
        .unwrap_or(0);
    let (root, panels) = panel_grid(path, envs.len(), 520.max(100 + (longest as f64 * 6.5) as u32), 360)?;
    let mut captions = Vec::new();
    for ((env, panel), mut order) in envs.iter().zip(panels.iter()).zip(curves) {
        let goal = shown_goal(headline, env);
        let (part, rule) = &labels[env];
        let rs: Vec<&Row> = rows.iter().filter(|r| &r.env == env && r.eval_goal == goal).collect();
        let xmax = rs.iter().map(|r| r.step).max().unwrap_or(1).max(1) as f64;
        let mut b = ChartBuilder::on(panel);
        b.margin(8);
        if text {
            b.caption(format!("{env}, goal {goal}{part}"), ("sans-serif", 13))
                .x_label_area_size(28)
                .y_label_area_size(34);
        }
        let radius = y.radius.and_then(|r| r.get(env)).copied().filter(|r| r.is_finite());
        let ymax = y.top.unwrap_or_else(|| {
            let top = rs.iter().map(|r| r.p70.max(r.median)).chain(radius).fold(0.0, f64::max);
            if top > 0.0 { top * 1.05 } else { 1.0 }
        });
        let mut c = b.build_cartesian_2d(0.0..xmax, 0.0..ymax).map_err(|e| err(e.to_string()))?;
        if text {
            c.configure_mesh()
                .x_desc(format!("environment steps ({rule})"))
                .y_desc(y.desc)
                .label_style(("sans-serif", 11))
                .x_labels(5)
                .x_label_formatter(&|x| fmt_steps(x.max(0.0).round() as u64))
                .y_labels(6)
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
        captions.push(format!("{env}, goal {goal}{part}; {rule}"));
        if let Some(r) = radius {
            // The success radius: a run below this line at an evaluation succeeded in half of it.
            c.draw_series(LineSeries::new([(0.0, r), (xmax, r)], BLACK.mix(0.4).stroke_width(1)))
                .map_err(|e| err(e.to_string()))?;
        }
        // Colours follow the methods' order on every panel; the shorter curves are drawn last,
        // so that one that stops early is not hidden under a longer one at the same values.
        order.sort_by_key(|(k, pts)| (std::cmp::Reverse(pts.last().map(|r| r.step)), *k));
        for (k, pts) in order {
            let m = &methods[k];
            let colour = PALETTE[k % PALETTE.len()];
            // One seed has no spread to show: a band would pretend there is one, so the band
            // covers only the stretches with two or more seeds.
            for seg in pts.split(|r| r.n < 2).filter(|seg| seg.len() > 1) {
                let band: Vec<(f64, f64)> = seg
                    .iter()
                    .map(|r| (r.step as f64, r.p70))
                    .chain(seg.iter().rev().map(|r| (r.step as f64, r.p30)))
                    .collect();
                c.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.2).filled())))
                    .map_err(|e| err(e.to_string()))?;
            }
            let label = curve_label(m, &pts);
            // A curve of one evaluation is a point: a line through it would draw nothing.
            let dot = if pts.len() == 1 { 4 } else { 0 };
            let s = c
                .draw_series(
                    LineSeries::new(pts.iter().map(|r| (r.step as f64, r.median)), colour.stroke_width(2))
                        .point_size(dot),
                )
                .map_err(|e| err(e.to_string()))?;
            if text {
                s.label(label.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                });
            }
            captions.push(format!("  colour {k}: {label}"));
        }
        if text {
            legend(&mut c, y.legend.clone()).map_err(err)?;
        }
    }
    finish(root, path, text, &captions)
}

/// The curves of one panel: per method (its index in `methods`) with rows of `env` at `goal`,
/// those rows in step order.
fn panel_curves<'r>(
    rows: &'r [Row],
    env: &str,
    goal: &str,
    methods: &[(String, String)],
) -> Vec<(usize, Vec<&'r Row>)> {
    methods
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let mut pts: Vec<&Row> = rows
                .iter()
                .filter(|r| {
                    r.env == env && r.eval_goal == goal && (&r.representation, &r.variant) == (&m.0, &m.1)
                })
                .collect();
            pts.sort_by_key(|r| r.step);
            (k, pts)
        })
        .filter(|(_, pts)| !pts.is_empty())
        .collect()
}

/// A curve's legend entry: its method (and variant) and how far its seeds got.
fn curve_label(m: &(String, String), pts: &[&Row]) -> String {
    let name = if m.1 == "default" { m.0.clone() } else { format!("{} ({})", m.0, m.1) };
    format!("{name}: {}", reach_label(&pts.iter().map(|r| (r.step, r.n)).collect::<Vec<_>>()))
}

/// A run's name on a figure: env, method and seed from its config.toml, else its directory.
pub(crate) fn run_label(dir: &Path) -> String {
    match meta_of(dir) {
        Ok((m, _)) if m.variant == "default" => format!("{} {} seed {}", m.env, m.representation, m.seed),
        Ok((m, _)) => format!("{} {} ({}) seed {}", m.env, m.representation, m.variant, m.seed),
        Err(_) => dir.display().to_string(),
    }
}

/// One run's line on a metrics panel: (window end, mean), `None` where the window has no value.
type Points = Vec<(f64, Option<f64>)>;

/// `goalspace metrics --plot`: one panel per metric, one line per run (its window means against
/// steps; a window without a value breaks the line), so the diagnostics of several runs can be
/// read side by side. Without a font the panels are drawn bare and their captions go to a `.txt`
/// beside the PNG, as figure3's.
pub fn metrics_png(
    path: &Path,
    runs: &[(String, goalspace_analysis::windows::Windows)],
) -> anyhow::Result<()> {
    let err = |e: String| anyhow::anyhow!("drawing {}: {e}", path.display());
    let mut columns: Vec<&str> = Vec::new();
    for (_, w) in runs {
        for c in &w.columns {
            if !columns.contains(&c.as_str()) {
                columns.push(c);
            }
        }
    }
    anyhow::ensure!(!columns.is_empty(), "nothing to plot: the runs have none of the columns");
    let text = load_font();
    let (root, panels) = panel_grid(path, columns.len(), 520, 340)?;
    let mut captions = Vec::new();
    for (col, panel) in columns.iter().zip(panels.iter()) {
        let series: Vec<(usize, Points)> = runs
            .iter()
            .enumerate()
            .filter_map(|(k, (_, w))| {
                let i = w.columns.iter().position(|c| c == col)?;
                Some((k, w.rows.iter().map(|r| (r.0 as f64, r.2[i])).collect()))
            })
            .collect();
        let values = series.iter().flat_map(|(_, p)| p.iter().filter_map(|p| p.1));
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let (lo, hi) = match (lo.is_finite(), hi - lo) {
            (false, _) => (0.0, 1.0),
            (true, d) if d <= 1e-12 => (lo - 0.5, hi + 0.5),
            (true, d) => (lo - 0.05 * d, hi + 0.05 * d),
        };
        let xmax = series.iter().flat_map(|(_, p)| p.iter().map(|p| p.0)).fold(1.0, f64::max);
        let mut b = ChartBuilder::on(panel);
        b.margin(8);
        if text {
            b.caption(col, ("sans-serif", 13)).x_label_area_size(28).y_label_area_size(48);
        }
        let mut c = b.build_cartesian_2d(0.0..xmax, lo..hi).map_err(|e| err(e.to_string()))?;
        if text {
            c.configure_mesh()
                .x_desc(format!("environment steps (means per {}-step window)", fmt_steps(runs[0].1.window)))
                .label_style(("sans-serif", 11))
                .x_labels(5)
                .x_label_formatter(&|x| fmt_steps(x.max(0.0).round() as u64))
                .y_labels(6)
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
        captions.push(col.to_string());
        for (k, pts) in &series {
            let colour = PALETTE[k % PALETTE.len()];
            let mut labelled = false;
            for seg in pts.split(|p| p.1.is_none()).filter(|s| !s.is_empty()) {
                let s = c
                    .draw_series(LineSeries::new(
                        seg.iter().map(|p| (p.0, p.1.unwrap_or(0.0))),
                        colour.stroke_width(2),
                    ))
                    .map_err(|e| err(e.to_string()))?;
                if text && !labelled {
                    s.label(runs[*k].0.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                    });
                    labelled = true;
                }
            }
            captions.push(format!("  colour {k}: {}", runs[*k].0));
        }
        if text {
            // The legend goes in the corner with the fewest points under it.
            let pts = || {
                series
                    .iter()
                    .flat_map(|(_, p)| p.iter().filter_map(|p| Some((p.0 / xmax, (p.1? - lo) / (hi - lo)))))
            };
            let corners = [
                (SeriesLabelPosition::UpperLeft, false, true),
                (SeriesLabelPosition::UpperRight, true, true),
                (SeriesLabelPosition::LowerRight, true, false),
                (SeriesLabelPosition::LowerLeft, false, false),
            ];
            let under = |right: bool, upper: bool| {
                let side = |v: f64, high: bool, at: f64| if high { v > at } else { v < 1.0 - at };
                pts().filter(|(x, y)| side(*x, right, 0.55) && side(*y, upper, 0.6)).count()
            };
            let corner = corners.into_iter().min_by_key(|(_, r, u)| under(*r, *u)).map(|c| c.0);
            legend(&mut c, corner.unwrap_or(SeriesLabelPosition::UpperLeft)).map_err(err)?;
        }
    }
    finish(root, path, text, &captions)
}

/// Synthetic finished runs (for the `analyze` benchmark): `runs` runs spread over 7 envs × 5
/// methods × seeds, each with `evals` evaluations of `goals` × `episodes` episodes whose success
/// probability rises with the step.
pub fn synth_runs(
    dir: &Path,
    runs: usize,
    evals: usize,
    goals: usize,
    episodes: usize,
) -> anyhow::Result<()> {
    use goalspace_analysis::{Column, ColumnData, write_table};
    use rand::{Rng, SeedableRng};
    let mut rng = goalspace_core::Rng::seed_from_u64(0);
    for i in 0..runs {
        let (env, method, seed) = (i % 7, (i / 7) % 5, i / 35);
        let d = dir.join(format!("synth/env{env}-m{method}/seed-{seed}"));
        std::fs::create_dir_all(&d)?;
        std::fs::write(
            d.join("config.toml"),
            format!(
                "[env]\nname = \"env{env}\"\nsuccess_rule = \"final\"\nsuccess_threshold = 5.0\n\
                 [representation]\nname = \"m{method}\"\n[train]\nseed = {seed}\n[output]\nvariant = \"default\"\n"
            ),
        )?;
        let n = evals * goals * episodes;
        let (mut step, mut goal, mut ep, mut succ, mut dist, mut ret) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for e in 0..evals {
            let p = (e as f64 / evals as f64) * (method as f64 + 1.0) / 5.0;
            for g in 0..goals {
                for k in 0..episodes {
                    step.push((e as u64 + 1) * 50_000);
                    goal.push(format!("goal{g}"));
                    ep.push(k as u64);
                    succ.push(rng.gen_bool(p.clamp(0.0, 1.0)));
                    dist.push(Some(rng.gen_range(0.0..20.0)));
                    ret.push(Some(-rng.gen_range(0.0..5000.0)));
                }
            }
        }
        write_table(
            &d.join("eval"),
            vec![
                Column::new("step", ColumnData::U64(step)),
                Column::new("eval_goal", ColumnData::Str(goal)),
                Column::new("episode", ColumnData::U64(ep)),
                Column::new("success", ColumnData::Bool(succ)),
                Column::new("final_distance", ColumnData::F64(dist)),
                Column::new("return", ColumnData::F64(ret)),
            ],
        )?;
        std::fs::write(d.join("done"), "")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(repr: &str, step: u64, n: u64) -> aggregate::Row {
        aggregate::Row {
            env: "ant_maze".into(),
            representation: repr.into(),
            variant: "default".into(),
            eval_goal: "(0,16)".into(),
            step,
            n,
            median: 0.0,
            p30: 0.0,
            p70: 0.0,
            mean: 0.0,
            iqm: 0.0,
            iqm_low: 0.0,
            iqm_high: 0.0,
        }
    }

    /// A panel widens to its longest legend entry: a hand-named variant's label is not cut off.
    #[test]
    fn a_long_legend_entry_widens_the_panel() {
        let d = std::env::temp_dir().join(format!("gs-legend-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let labels = BTreeMap::from([("ant_maze".to_string(), (String::new(), "final < 5".to_string()))]);
        let headline = BTreeMap::from([("ant_maze".to_string(), "(0,16)".to_string())]);
        let width = |variant: &str| {
            let mut rows = vec![row("norl", 100_000, 1), row("norl", 200_000, 1)];
            rows.iter_mut().for_each(|r| r.variant = variant.into());
            let path = d.join("f.png");
            draw(&path, &rows, &labels, &headline, &YAxis::success()).unwrap();
            let png = std::fs::read(&path).unwrap();
            u32::from_be_bytes(png[16..20].try_into().unwrap())
        };
        assert_eq!(width("default"), 520);
        let long = "velocity_decay_0.82_wrapped_heading_and_a_much_longer_name";
        let label = format!("norl ({long}): 1 seed to 200k (no band)");
        assert!(width(long) as f64 >= 6.5 * label.chars().count() as f64, "{label}");
        std::fs::remove_dir_all(&d).ok();
    }

    /// Two methods' runs of one hand-named variant pair: the method's own name leaves the label.
    #[test]
    fn a_variant_named_after_its_method_is_one_variant_of_both() {
        let l = variant_label;
        assert_eq!(
            l("norl_velocity_decay_0.82_wrapped_heading", "norl"),
            "velocity_decay_0.82_wrapped_heading"
        );
        assert_eq!(l("xy_velocity_decay_0.82_wrapped_heading", "xy"), "velocity_decay_0.82_wrapped_heading");
        assert_eq!(
            l("env.name=point_maze,representation.name=norl,representation.variant=paper", "norl"),
            "representation.variant=paper"
        );
        assert_eq!(l("env.name=ant_maze,representation.name=xy", "xy"), "default");
        assert_eq!(l("norl", "norl"), "default");
        // Another method's name, or the name not followed by `_`, stays.
        assert_eq!(l("xy_wrapped", "norl"), "xy_wrapped");
        assert_eq!(l("norlish", "norl"), "norlish");
    }

    /// A curve's legend says how many seeds stand behind it and how far each got, from the
    /// seed count at each evaluation step.
    #[test]
    fn legends_say_how_far_each_curves_seeds_got() {
        let pts = |v: &[(u64, u64)]| reach_label(v);
        assert_eq!(pts(&[(100_000, 2), (200_000, 2)]), "2 seeds to 200k");
        assert_eq!(pts(&[(100_000, 1), (500_000, 1)]), "1 seed to 500k (no band)");
        // Three seeds to 600k, two of them on to 3M (the campaign's xy group at session 4).
        let mut xy: Vec<(u64, u64)> = (1..=6).map(|i| (i * 100_000, 3)).collect();
        xy.extend((7..=30).map(|i| (i * 100_000, 2)));
        assert_eq!(pts(&xy), "3 seeds to 600k, 2 to 3M");
        assert_eq!(
            pts(&[(1_000_000, 3), (2_000_000, 2), (2_500_000, 1)]),
            "3 seeds to 1M, 2 to 2M, 1 to 2.5M (no band past 2M)"
        );
    }

    /// The milestone table takes each method's row at each step, counts the seeds that reached it
    /// against the group's, and leaves a step nobody reached out unless asked for.
    #[test]
    fn milestones_take_each_methods_seeds_at_each_step() {
        let d = std::env::temp_dir().join(format!("gs-milestones-{}", std::process::id()));
        let mut rows = vec![row("xy", 1_000_000, 3), row("xy", 2_000_000, 2), row("norl", 1_000_000, 1)];
        rows[1].median = 0.5;
        let headline = BTreeMap::from([("ant_maze".to_string(), "(0,16)".to_string())]);
        let key = |r: &str| ("ant_maze".to_string(), r.to_string(), "default".to_string());
        let seeds = BTreeMap::from([(key("xy"), [0, 1, 2].into()), (key("norl"), [0].into())]);
        let commits = BTreeMap::from([(key("xy"), ["aaaa".to_string(), "bbbb".to_string()].into())]);
        // Headline evaluations: xy seed 0 peaks at 1.5M and falls, seed 1 stops at 1.5M.
        let pt = |rep: &str, seed, step, success| HeadlinePoint {
            env: "ant_maze".into(),
            representation: rep.into(),
            variant: "default".into(),
            seed,
            step,
            success,
        };
        let series = vec![
            pt("xy", 0, 1_000_000, 0.2),
            pt("xy", 0, 1_500_000, 0.9),
            pt("xy", 0, 2_000_000, 0.1),
            pt("xy", 1, 1_000_000, 0.4),
            pt("xy", 1, 1_500_000, 0.3),
            pt("xy", 2, 1_000_000, 0.0),
            pt("xy", 2, 2_000_000, 0.6),
            pt("norl", 0, 1_000_000, 0.5),
        ];
        let planned = BTreeMap::from([(key("norl"), 1_500_000)]);
        let groups = Groups { seeds: &seeds, commits: &commits, planned: &planned };
        let m = milestones(&rows, &series, &headline, &groups, (None, None), &d).unwrap();
        assert_eq!(m.steps, vec![1_000_000, 2_000_000]);
        let norl = &m.rows[0];
        assert_eq!((norl.representation.as_str(), norl.seeds), ("norl", 1));
        assert!(norl.cells[0].is_some() && norl.cells[1].is_none());
        let xy = &m.rows[1];
        assert_eq!(xy.cells[1].as_ref().map(|r| (r.n, r.median)), Some((2, 0.5)));
        // Best up to 1M: 0.2, 0.4, 0.0 → median 0.2, p30 0.12, p70 0.28; up to 2M over the two
        // seeds that reached it: 0.9 (seed 0's peak, not its last 0.1) and 0.6 → median 0.75.
        let b = |x: &Option<Best>| x.as_ref().map(|b| (b.n, b.median, b.p30, b.p70));
        let close = |a: Option<(usize, f64, f64, f64)>, e: (usize, f64, f64, f64)| {
            a.is_some_and(|a| {
                a.0 == e.0
                    && (a.1 - e.1).abs() < 1e-12
                    && (a.2 - e.2).abs() < 1e-12
                    && (a.3 - e.3).abs() < 1e-12
            })
        };
        assert!(close(b(&xy.best[0]), (3, 0.2, 0.12, 0.28)), "{:?}", xy.best);
        assert!(close(b(&xy.best[1]), (2, 0.75, 0.69, 0.81)), "{:?}", xy.best);
        assert!(close(b(&norl.best[0]), (1, 0.5, 0.5, 0.5)) && norl.best[1].is_none(), "{:?}", norl.best);
        let csv = std::fs::read_to_string(&m.csv).unwrap();
        assert!(
            csv.contains(
                "ant_maze,xy,default,\"(0,16)\",2000000,3,2,0.5,0,0,0,0,0,0.99,0.01,aaaa bbbb,2,0.75,"
            ),
            "{csv}"
        );
        assert!(
            csv.contains("ant_maze,norl,default,\"(0,16)\",2000000,1,0,,,,,,,0.99,0.01,,0,,,,1500000,,,,,\n"),
            "{csv}"
        );
        assert_eq!((norl.planned, xy.planned), (Some(1_500_000), None));
        // The mean over (step − 600k, step]: at 2M, xy seed 0 (0.9 + 0.1) / 2 and seed 2 0.6 (seed
        // 1 stopped at 1.5M) → median 0.55; at 1M each seed's one evaluation.
        let m = milestones(&rows, &series, &headline, &groups, (None, Some(600_000)), &d).unwrap();
        let (norl, xy) = (&m.rows[0], &m.rows[1]);
        assert!(close(b(&xy.window[1]), (2, 0.55, 0.53, 0.57)), "{:?}", xy.window);
        assert!(close(b(&xy.window[0]), (3, 0.2, 0.12, 0.28)), "{:?}", xy.window);
        assert!(
            close(b(&norl.window[0]), (1, 0.5, 0.5, 0.5)) && norl.window[1].is_none(),
            "{:?}",
            norl.window
        );
        let csv = std::fs::read_to_string(&m.csv).unwrap();
        assert!(csv.contains(",600000,2,0.55,"), "{csv}");
        let m = milestones(&rows, &series, &headline, &groups, (Some(vec![3_000_000]), None), &d).unwrap();
        assert_eq!(m.steps, vec![3_000_000]);
        assert!(m.rows.iter().all(|r| r.cells[0].is_none()));
        std::fs::remove_dir_all(&d).ok();
    }

    /// A censored median is known only where the runs that have not learned cannot move it.
    #[test]
    fn distance_rows_take_quantiles_over_seeds_at_the_headline_goal() {
        let k = |rep: &str| ("point_maze".to_string(), rep.to_string(), "default".to_string());
        let ev = |d: &[(u64, &str, f64)]| d.iter().map(|(s, g, x)| (*s, g.to_string(), *x)).collect();
        let runs: Vec<RunDistances> = vec![
            (k("xy"), 0, ev(&[(100, "(0,8)", 2.0), (100, "(8,0)", 0.5), (200, "(0,8)", 1.0)])),
            (k("xy"), 1, ev(&[(100, "(0,8)", 4.0), (200, "(0,8)", f64::NAN)])),
            (k("xy"), 2, ev(&[(100, "(0,8)", 9.0)])),
            (("ant_maze".into(), "xy".into(), "default".into()), 0, ev(&[(100, "(0,16)", 3.0)])),
        ];
        let headline: BTreeMap<String, String> = [("point_maze".to_string(), "(0,8)".to_string())].into();
        let r = distance_rows(&runs, &headline);
        // Only the headline goal of an env that has one; a NaN distance is no seed's value.
        assert_eq!(r.len(), 2);
        let (a, b) = (&r[0], &r[1]);
        assert_eq!((a.step, a.n, a.eval_goal.as_str()), (100, 3, "(0,8)"));
        // [2, 4, 9]: linear quantiles 3.2, 4, 6.
        assert!((a.p30 - 3.2).abs() < 1e-12 && a.median == 4.0 && (a.p70 - 6.0).abs() < 1e-12);
        assert!((a.mean - 5.0).abs() < 1e-12);
        assert_eq!((b.step, b.n, b.median), (200, 1, 1.0));
        // The paired distance norl − xy: seeds 0 and 2 have both at 100 (3 − 2, 5 − 9), seed 1
        // only xy; at 200 seed 0's pair is 0.5 − 1.
        let mut runs = runs;
        runs.push((k("norl"), 0, ev(&[(100, "(0,8)", 3.0), (200, "(0,8)", 0.5)])));
        runs.push((k("norl"), 2, ev(&[(100, "(0,8)", 5.0)])));
        let series = distance_series(&runs, &headline);
        assert_eq!(series.len(), 3 + 1 + 3, "the NaN and the goals that are not the headline are left out");
        let out = std::env::temp_dir().join(format!("goalspace-pairs-distance-{}", std::process::id()));
        let p = paired(&series, &BTreeMap::new(), ("xy", "norl"), 200, 1, &out, Measure::Distance).unwrap();
        let at = |st: u64| p.summary[&("point_maze".to_string(), "default".to_string(), st)];
        assert_eq!((at(100).0, at(100).1), (2, -1.5));
        assert_eq!((at(200).0, at(200).1), (1, -0.5));
        let csv = std::fs::read_to_string(out.join("pairs_distance.csv")).unwrap();
        assert!(csv.starts_with("env,variant,step,seed,distance_xy,distance_norl,difference,"), "{csv}");
        assert!(csv.contains("point_maze,\"default\",100,2,9,5,-4,unknown,unknown\n"), "{csv}");
        std::fs::remove_dir_all(&out).ok();
    }

    #[test]
    fn first_learned_judges_the_mean_of_the_last_evaluations() {
        let e = [(100, 0.0), (200, 0.7), (300, 0.1), (400, 0.6), (500, 0.6)];
        assert_eq!(first_learned(&e, 0.5, 1), Some(200));
        // Means of two: 0, 0.35, 0.4, 0.35, 0.6.
        assert_eq!(first_learned(&e, 0.5, 2), Some(500));
        // Means of three: 0, 0.35, 0.27, 0.47, 0.43.
        assert_eq!(first_learned(&e, 0.5, 3), None);
        // A run's first evaluations average over fewer.
        assert_eq!(first_learned(&[(100, 0.9), (200, 0.0)], 0.5, 3), Some(100));
        assert_eq!(first_learned(&[], 0.5, 3), None);
    }

    #[test]
    fn censored_median_is_given_only_where_censoring_cannot_move_it() {
        assert_eq!(censored_median(&[(Some(300), 300), (Some(100), 300), (Some(200), 300)]), Some(200.0));
        assert_eq!(censored_median(&[(Some(100), 300), (Some(200), 200), (None, 300)]), Some(200.0));
        // The censored run stopped at 150: it may yet learn at 160 and be the median.
        assert_eq!(censored_median(&[(Some(100), 300), (Some(200), 200), (None, 150)]), None);
        assert_eq!(censored_median(&[(Some(100), 300), (Some(300), 300)]), Some(200.0));
        assert_eq!(censored_median(&[(Some(100), 300), (None, 900)]), None);
        assert_eq!(censored_median(&[]), None);
        assert_eq!(StepDiff::of((Some(100), 300), (Some(400), 500)), StepDiff::Exact(300));
        assert_eq!(StepDiff::of((Some(100), 300), (None, 600)), StepDiff::Above(500));
        assert_eq!(StepDiff::of((None, 300), (Some(200), 600)), StepDiff::Below(-100));
        assert_eq!(StepDiff::of((None, 300), (None, 600)), StepDiff::Unknown);
        assert_eq!(StepDiff::Below(-1_500_000).label(), "<−1.5M");
        assert_eq!(StepDiff::Above(0).label(), ">+0");
    }

    #[test]
    fn steps_are_written_and_read_in_k_and_m() {
        assert_eq!(fmt_steps(600_000), "600k");
        assert_eq!(fmt_steps(2_500_000), "2.5M");
        assert_eq!(fmt_steps(10_000_000), "10M");
        assert_eq!(fmt_steps(25_500), "25.5k");
        assert_eq!(fmt_steps(900), "900");
        assert_eq!(
            parse_steps("3M, 1M,500k,250000,1m").unwrap(),
            vec![250_000, 500_000, 1_000_000, 3_000_000]
        );
        assert!(parse_steps("1X").unwrap_err().contains("`1X` is not a step count"));
        assert!(parse_steps("-1M").is_err() && parse_steps(",").is_err());
    }
}
