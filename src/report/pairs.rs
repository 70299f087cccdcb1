//! The paired test of the paper's claim (norl − xy per seed) and the unpaired one, with the small-n statistics of goalspace_analysis::small_n.

#[allow(unused_imports)]
use super::*;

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
pub(crate) fn env_variant(env: &str, variant: &str) -> String {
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
    pub(crate) fn column(self) -> &'static str {
        match self {
            Measure::Success => "success",
            Measure::Distance => "distance",
            Measure::Window(_) => "window_success",
        }
    }
    pub(crate) fn file(self) -> &'static str {
        match self {
            Measure::Success => "pairs.csv",
            Measure::Distance => "pairs_distance.csv",
            Measure::Window(_) => "pairs_window.csv",
        }
    }
    pub(crate) fn what(self) -> String {
        match self {
            Measure::Success => "success".into(),
            Measure::Distance => "median final distance (negative: b ends nearer the goal)".into(),
            Measure::Window(w) => format!("mean success over the evaluations in the last {}", fmt_steps(w)),
        }
    }
}

pub(crate) fn paired(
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

/// How the paired cells read (printed above them).
pub(crate) const SMALL_N_LEGEND: &str = "n, the mean over seeds, Student's t 95% interval, the exact sign-flip p of the mean \
     (two-sided, over all 2^n sign patterns; at n = 3 it cannot go below 0.25), and the percentile bootstrap, \
     which below 6 seeds is the range of the values and is not called a 95% interval";

/// One paired summary as n seeds can carry it: mean, t interval, exact sign-flip p, and the
/// bootstrap named for what it is at that n (`small_n`). `fmt` prints a difference.
pub(crate) fn small_n_cell(ci: &MeanCi, d: &[f64], fmt: &dyn Fn(f64) -> String) -> String {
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
