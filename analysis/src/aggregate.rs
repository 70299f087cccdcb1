//! Success across seeds: per run, a lazy scan of its eval.parquet reduced to success
//! per (step, eval goal); across runs, n, median, p30, p70, mean and the interquartile mean with
//! a seeded bootstrap interval per (env, representation, variant, eval goal, step).
//!
//! Quantiles interpolate linearly between order statistics (numpy's default, type 7: position
//! q·(n−1)). The IQM is scipy's `trim_mean(x, 0.25)`, as rliable uses: sort, drop ⌊n/4⌋ scores at
//! each end, average the rest. Its 95 % interval is the percentile bootstrap over runs (seeds),
//! resampled within each group: every group is one task, so this is rliable's stratified
//! bootstrap with a single stratum.

use polars::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// One run found under the analysed directory.
#[derive(Clone, Debug)]
pub struct RunMeta {
    pub dir: PathBuf,
    pub env: String,
    pub representation: String,
    pub variant: String,
    pub seed: i64,
}

/// Columns an eval table must have, with their types.
const SCHEMA: [(&str, DataType); 4] = [
    ("step", DataType::UInt64),
    ("eval_goal", DataType::String),
    ("success", DataType::Boolean),
    ("final_distance", DataType::Float64),
];

/// Success per (step, eval_goal) of one run, plus `eval_goal = "all"` (every goal's episodes
/// together). An unreadable file or a wrong schema is an error that says which.
pub fn run_success(meta: &RunMeta) -> Result<DataFrame, String> {
    let path = meta.dir.join("eval.parquet");
    // Run directories are not hive partitions: a sweep's `representation.name=xy` folder must
    // not be parsed as a column (polars would try to infer its type and panic).
    let args = ScanArgsParquet { hive_options: HiveOptions::new_disabled(), ..Default::default() };
    let lf = LazyFrame::scan_parquet(PlRefPath::new(path.to_string_lossy().as_ref()), args)
        .map_err(|e| format!("corrupt: {e}"))?;
    let mut lf = lf;
    let schema = lf.collect_schema().map_err(|e| format!("corrupt: {e}"))?;
    for (name, ty) in SCHEMA.iter() {
        match schema.get(name) {
            None => return Err(format!("another schema: no column `{name}`")),
            Some(t) if t != ty => {
                return Err(format!("another schema: column `{name}` is {t}, expected {ty}"));
            }
            _ => {}
        }
    }
    let per_goal = lf
        .clone()
        .group_by([col("step"), col("eval_goal")])
        .agg([col("success").cast(DataType::Float64).mean().alias("success")]);
    let all = lf
        .group_by([col("step")])
        .agg([col("success").cast(DataType::Float64).mean().alias("success")])
        .with_column(lit("all").alias("eval_goal"))
        .select([col("step"), col("eval_goal"), col("success")]);
    concat([per_goal, all], UnionArgs::default())
        .map_err(|e| e.to_string())?
        .with_columns([
            lit(meta.env.clone()).alias("env"),
            lit(meta.representation.clone()).alias("representation"),
            lit(meta.variant.clone()).alias("variant"),
            lit(meta.seed).cast(DataType::Int64).alias("seed"),
        ])
        .collect()
        .map_err(|e| format!("corrupt: {e}"))
}

/// Linear-interpolation quantile of sorted data (numpy's default).
pub fn quantile_sorted(x: &[f64], q: f64) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let pos = q * (x.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    x[lo] + (x[hi] - x[lo]) * (pos - lo as f64)
}

/// Interquartile mean: drop ⌊n/4⌋ from each end of the sorted scores, average the rest.
pub fn iqm(x: &[f64]) -> f64 {
    iqm_in_place(&mut x.to_vec())
}

/// [`iqm`] that sorts its argument (no allocation: the bootstrap calls it millions of times).
fn iqm_in_place(v: &mut [f64]) -> f64 {
    v.sort_unstable_by(|a, b| a.total_cmp(b));
    let k = v.len() / 4;
    let mid = &v[k..v.len() - k];
    mid.iter().sum::<f64>() / mid.len() as f64
}

/// 95 % percentile-bootstrap interval of the IQM over `reps` resamples (with replacement).
pub fn iqm_interval(x: &[f64], reps: usize, seed: u64) -> (f64, f64) {
    if x.is_empty() || reps == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = vec![0.0; x.len()];
    let mut stats: Vec<f64> = (0..reps)
        .map(|_| {
            for v in s.iter_mut() {
                *v = x[rng.gen_range(0..x.len())];
            }
            iqm_in_place(&mut s)
        })
        .collect();
    stats.sort_by(|a, b| a.total_cmp(b));
    (quantile_sorted(&stats, 0.025), quantile_sorted(&stats, 0.975))
}

/// 95 % percentile-bootstrap interval of the mean over `reps` resamples (with replacement).
pub fn mean_interval(x: &[f64], reps: usize, seed: u64) -> (f64, f64) {
    if x.is_empty() || reps == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut stats: Vec<f64> = (0..reps)
        .map(|_| (0..x.len()).map(|_| x[rng.gen_range(0..x.len())]).sum::<f64>() / x.len() as f64)
        .collect();
    stats.sort_by(|a, b| a.total_cmp(b));
    (quantile_sorted(&stats, 0.025), quantile_sorted(&stats, 0.975))
}

/// The 95 % percentile bootstrap interval of mean(b) − mean(a) for two independent samples
/// (each resampled with replacement on its own): the comparison that needs no pairing.
pub fn diff_interval(a: &[f64], b: &[f64], reps: usize, seed: u64) -> (f64, f64) {
    if a.is_empty() || b.is_empty() || reps == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut mean_of =
        |x: &[f64]| (0..x.len()).map(|_| x[rng.gen_range(0..x.len())]).sum::<f64>() / x.len() as f64;
    let mut stats: Vec<f64> = (0..reps).map(|_| mean_of(b) - mean_of(a)).collect();
    stats.sort_by(|a, b| a.total_cmp(b));
    (quantile_sorted(&stats, 0.025), quantile_sorted(&stats, 0.975))
}

/// The summary table: one row per (env, representation, variant, eval_goal, step) with n,
/// median, p30, p70, mean, iqm, iqm_low, iqm_high (polars for the order statistics, the bootstrap
/// by hand). `per_run` is the concatenation of [`run_success`] frames.
pub fn summarize(per_run: DataFrame, reps: usize, seed: u64) -> anyhow::Result<DataFrame> {
    let keys = ["env", "representation", "variant", "eval_goal", "step"];
    let stats = per_run.clone().lazy().group_by(keys.map(col)).agg([
        len().cast(DataType::UInt64).alias("n"),
        col("success").median().alias("median"),
        col("success").quantile(lit(0.3), QuantileMethod::Linear).alias("p30"),
        col("success").quantile(lit(0.7), QuantileMethod::Linear).alias("p70"),
        col("success").mean().alias("mean"),
    ]);
    // IQM and its interval per group, in Rust.
    let s = |c: &str| -> anyhow::Result<Vec<String>> {
        Ok(per_run.column(c)?.str()?.iter().map(|v| v.unwrap_or("").to_string()).collect())
    };
    let (env, rep, var, goal) = (s("env")?, s("representation")?, s("variant")?, s("eval_goal")?);
    let step: Vec<u64> = per_run.column("step")?.u64()?.iter().map(|v| v.unwrap_or(0)).collect();
    let succ: Vec<f64> = per_run.column("success")?.f64()?.iter().map(|v| v.unwrap_or(f64::NAN)).collect();
    let mut groups: BTreeMap<(String, String, String, String, u64), Vec<f64>> = BTreeMap::new();
    for i in 0..succ.len() {
        groups
            .entry((env[i].clone(), rep[i].clone(), var[i].clone(), goal[i].clone(), step[i]))
            .or_default()
            .push(succ[i]);
    }
    // Groups are independent: split them over the cores.
    let groups: Vec<_> = groups.into_iter().collect();
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(groups.len().max(1));
    let chunk = groups.len().div_ceil(threads).max(1);
    let results: Vec<(f64, f64, f64)> = std::thread::scope(|sc| {
        let handles: Vec<_> = groups
            .chunks(chunk)
            .map(|part| {
                sc.spawn(move || {
                    part.iter()
                        .map(|((e, r, v, gl, st), xs)| {
                            // One seed per group, derived from the analysis seed, so a group's
                            // interval does not depend on which other groups exist.
                            let gseed = seed ^ hash(&(e.as_str(), r.as_str(), v.as_str(), gl.as_str(), *st));
                            let (a, b) = iqm_interval(xs, reps, gseed);
                            (iqm(xs), a, b)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("bootstrap thread")).collect()
    });
    let mut cols: [Vec<String>; 4] = Default::default();
    let (mut steps, mut iq, mut lo, mut hi) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (((e, r, v, gl, st), _), (m, a, b)) in groups.into_iter().zip(results) {
        iq.push(m);
        lo.push(a);
        hi.push(b);
        for (c, x) in cols.iter_mut().zip([e, r, v, gl]) {
            c.push(x);
        }
        steps.push(st);
    }
    let [e, r, v, g] = cols;
    let iqm_df = DataFrame::new_infer_height(vec![
        Series::new("env".into(), e).into(),
        Series::new("representation".into(), r).into(),
        Series::new("variant".into(), v).into(),
        Series::new("eval_goal".into(), g).into(),
        Series::new("step".into(), steps).into(),
        Series::new("iqm".into(), iq).into(),
        Series::new("iqm_low".into(), lo).into(),
        Series::new("iqm_high".into(), hi).into(),
    ])?;
    let k: Vec<Expr> = keys.map(col).to_vec();
    Ok(stats
        .join(iqm_df.lazy(), k.clone(), k, JoinArgs::new(JoinType::Left))
        .sort(keys, Default::default())
        .collect()?)
}

/// A stable 64-bit hash (FNV-1a over the Debug text) for per-group bootstrap seeds.
fn hash(x: &impl std::fmt::Debug) -> u64 {
    let mut h = 0xcbf29ce484222325u64;
    for b in format!("{x:?}").bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// Concatenate per-run frames (all of one schema).
pub fn concat_runs(frames: Vec<DataFrame>) -> anyhow::Result<DataFrame> {
    let lfs: Vec<LazyFrame> = frames.into_iter().map(|f| f.lazy()).collect();
    Ok(concat(lfs, UnionArgs::default())?.collect()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_sample_interval_covers_the_difference_and_collapses_without_spread() {
        // Constant samples: every resample gives the same difference.
        let (lo, hi) = diff_interval(&[0.2, 0.2], &[0.5, 0.5, 0.5], 500, 1);
        assert!((lo - 0.3).abs() < 1e-12 && (hi - 0.3).abs() < 1e-12, "[{lo}, {hi}]");
        let (a, b) = ([0.0, 0.1, 0.2, 0.3], [0.5, 0.6, 0.7, 0.8, 0.9]);
        let (lo, hi) = diff_interval(&a, &b, 2000, 3);
        // mean(b) − mean(a) = 0.55; the resampled means move by at most the ranges.
        assert!(lo < 0.55 && 0.55 < hi && lo > 0.2 && hi < 0.9, "[{lo}, {hi}]");
        assert!(diff_interval(&[], &b, 100, 0).0.is_nan());
    }

    #[test]
    fn quantiles_and_iqm_match_hand_computation() {
        let x = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0];
        // p30: position 0.3·9 = 2.7 → 0.2 + 0.7·0.1 = 0.27; p70: 6.3 → 0.6 + 0.3·0.1 = 0.63.
        assert!((quantile_sorted(&x, 0.3) - 0.27).abs() < 1e-12);
        assert!((quantile_sorted(&x, 0.7) - 0.63).abs() < 1e-12);
        assert!((quantile_sorted(&x, 0.5) - 0.45).abs() < 1e-12);
        // IQM of 10: drop 2 at each end → mean(0.2..0.7) = 0.45.
        assert!((iqm(&x) - 0.45).abs() < 1e-12);
        // IQM of 5 scores: drop 1 each end.
        assert!((iqm(&[5.0, 1.0, 3.0, 2.0, 100.0]) - (2.0 + 3.0 + 5.0) / 3.0).abs() < 1e-12);
        // Fewer than 4: nothing dropped.
        assert_eq!(iqm(&[1.0, 2.0, 6.0]), 3.0);
    }

    #[test]
    fn bootstrap_interval_is_reproducible_and_brackets_the_iqm() {
        let x: Vec<f64> = (0..10).map(|i| i as f64 / 10.0).collect();
        let a = iqm_interval(&x, 2000, 7);
        let b = iqm_interval(&x, 2000, 7);
        assert_eq!(a, b);
        let c = iqm_interval(&x, 2000, 8);
        assert_ne!(a, c);
        let m = iqm(&x);
        assert!(a.0 < m && m < a.1, "{a:?} vs {m}");
        // Identical scores: a degenerate interval.
        assert_eq!(iqm_interval(&[0.5; 6], 100, 1), (0.5, 0.5));
    }
}

/// One row of the summary table, for printing and drawing.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub env: String,
    pub representation: String,
    pub variant: String,
    pub eval_goal: String,
    pub step: u64,
    pub n: u64,
    pub median: f64,
    pub p30: f64,
    pub p70: f64,
    pub mean: f64,
    pub iqm: f64,
    pub iqm_low: f64,
    pub iqm_high: f64,
}

/// A string column as owned values (null → "").
pub fn str_column(df: &DataFrame, c: &str) -> anyhow::Result<Vec<String>> {
    Ok(df.column(c)?.str()?.iter().map(|v| v.unwrap_or("").to_string()).collect())
}

/// A u64 column (null → 0).
pub fn u64_column(df: &DataFrame, c: &str) -> anyhow::Result<Vec<u64>> {
    Ok(df.column(c)?.u64()?.iter().map(|v| v.unwrap_or(0)).collect())
}

/// An f64 column (null → NaN).
pub fn f64_column(df: &DataFrame, c: &str) -> anyhow::Result<Vec<f64>> {
    Ok(df.column(c)?.f64()?.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
}

/// The summary table's rows, in its order.
pub fn rows(df: &DataFrame) -> anyhow::Result<Vec<Row>> {
    let s = |c: &str| str_column(df, c);
    let u = |c: &str| u64_column(df, c);
    let f = |c: &str| f64_column(df, c);
    let (env, rep, var, goal) = (s("env")?, s("representation")?, s("variant")?, s("eval_goal")?);
    let (step, n) = (u("step")?, u("n")?);
    let (med, p30, p70, mean, iq, lo, hi) =
        (f("median")?, f("p30")?, f("p70")?, f("mean")?, f("iqm")?, f("iqm_low")?, f("iqm_high")?);
    Ok((0..env.len())
        .map(|i| Row {
            env: env[i].clone(),
            representation: rep[i].clone(),
            variant: var[i].clone(),
            eval_goal: goal[i].clone(),
            step: step[i],
            n: n[i],
            median: med[i],
            p30: p30[i],
            p70: p70[i],
            mean: mean[i],
            iqm: iq[i],
            iqm_low: lo[i],
            iqm_high: hi[i],
        })
        .collect())
}
