//! When each goal was first learned (learned_by.csv), censored where a run has not learned it yet.

#[allow(unused_imports)]
use super::*;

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
    pub(crate) fn of(a: Censored, b: Censored) -> Self {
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
pub(crate) fn learned_by(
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
