//! `analyze`, `metrics`, `evals`: tables over runs with known answers.

mod common;

#[allow(unused_imports)]
use common::*;
#[allow(unused_imports)]
use std::path::{Path, PathBuf};
#[allow(unused_imports)]
use std::process::{Command, Output};

#[test]
fn analyze_aggregates_known_values_and_lists_bad_runs() {
    let d = tmp("analyze");
    let runs = d.join("runs/exp/default");
    // Success at step 200 over two goals of 5 episodes each: 1, 3, 5, 6 and 10 of 10.
    for (seed, k) in [(0i64, 1usize), (1, 3), (2, 5), (3, 6), (4, 10)] {
        let (a, b) = (k.min(5), k.saturating_sub(5));
        synth_run(
            &runs.join(format!("seed-{seed}")),
            seed,
            &[(100, "(8,0)", 5, 0), (100, "(0,8)", 5, 0), (200, "(8,0)", 5, a), (200, "(0,8)", 5, b)],
            true,
        );
    }
    // An incomplete run, a corrupt table and one of another schema: listed, never averaged.
    synth_run(&runs.join("seed-5"), 5, &[(200, "(8,0)", 10, 10)], false);
    synth_run(&runs.join("seed-6"), 6, &[(200, "(8,0)", 10, 10)], true);
    std::fs::write(runs.join("seed-6/eval.parquet"), b"PAR1 this is not parquet").unwrap();
    synth_run(&runs.join("seed-7"), 7, &[(200, "(8,0)", 10, 10)], true);
    {
        use goalspace_analysis::{Column, ColumnData, write_table};
        write_table(&runs.join("seed-7/eval"), vec![Column::new("reward", ColumnData::F64(vec![Some(1.0)]))])
            .unwrap();
    }
    // Provenance: two runs name their commits, the rest have none; the group mixes three.
    for (seed, commit) in [(0, "aaaa"), (1, "bbbb")] {
        let seg = format!(
            "{{\"segments\": [{{\"first_step\": 0, \"last_step\": 200, \"commit\": \"{commit}\", \"dirty\": false, \
             \"version\": \"0\", \"rustc\": \"rustc\", \"cpu\": \"c\", \"cpu_flags\": [], \"kernel\": \"avx2\", \
             \"threads\": 1, \"host\": \"h\", \"started\": \"t\", \"ended\": \"t\", \"median_steps_per_s\": null}}]}}"
        );
        std::fs::write(runs.join(format!("seed-{seed}/provenance.json")), seg).unwrap();
    }
    let analyze = |seed: &str, out: &str| {
        let o =
            bin().arg("analyze").arg(d.join("runs")).args(["--out", out, "--seed", seed]).output().unwrap();
        let (so, se) = text(&o);
        assert!(o.status.success(), "{so}\n{se}");
        so
    };
    let out_a = d.join("a");
    let so = analyze("3", out_a.to_str().unwrap());
    assert!(so.contains("5 runs aggregated, 3 left out"), "{so}");
    assert!(so.contains("seed-5: incomplete"), "{so}");
    assert!(so.contains("seed-6: eval.parquet: corrupt"), "{so}");
    assert!(so.contains("seed-7: eval.parquet: another schema"), "{so}");
    let csv = std::fs::read_to_string(out_a.join("summary.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row = csv.lines().find(|l| l.contains(",all,200,")).unwrap_or_else(|| panic!("{csv}"));
    let v: Vec<&str> = row.split(',').collect();
    let get = |name: &str| v[header.iter().position(|h| *h == name).unwrap()].parse::<f64>().unwrap();
    // Rates 0.1, 0.3, 0.5, 0.6, 1.0. Linear quantiles: p30 at 1.2 → 0.34, p70 at 2.8 → 0.58;
    // IQM drops one at each end → (0.3 + 0.5 + 0.6)/3.
    assert_eq!(get("n"), 5.0);
    assert!((get("median") - 0.5).abs() < 1e-9);
    assert!((get("p30") - 0.34).abs() < 1e-9);
    assert!((get("p70") - 0.58).abs() < 1e-9);
    assert!((get("mean") - 0.5).abs() < 1e-9);
    assert!((get("iqm") - 1.4 / 3.0).abs() < 1e-9);
    assert!(get("iqm_low") <= get("iqm") && get("iqm") <= get("iqm_high"));
    // Per goal: (8,0) at step 200 succeeded 1, 3, 5, 5, 5 of 5 → median 1, mean 0.76.
    let row = csv.lines().find(|l| l.contains("\"(8,0)\",200,")).unwrap_or_else(|| panic!("{csv}"));
    let tail: Vec<&str> = row.split("\"(8,0)\",200,").nth(1).unwrap().split(',').collect();
    // After the key columns: n, median, p30, p70, mean, …
    assert_eq!(tail[0], "5");
    assert!((tail[1].parse::<f64>().unwrap() - 1.0).abs() < 1e-9, "{row}");
    assert!((tail[4].parse::<f64>().unwrap() - 0.76).abs() < 1e-9, "{row}");
    // The bootstrap is reproducible with its seed and changes with another.
    let out_b = d.join("b");
    analyze("3", out_b.to_str().unwrap());
    assert_eq!(csv, std::fs::read_to_string(out_b.join("summary.csv")).unwrap());
    let out_c = d.join("c");
    analyze("4", out_c.to_str().unwrap());
    assert_ne!(csv, std::fs::read_to_string(out_c.join("summary.csv")).unwrap());
    assert!(out_a.join("summary.parquet").exists() && out_a.join("figure3.png").exists());
    assert!(so.contains("final") && so.contains("best"), "{so}");
    assert!(so.contains("point_maze: headline goal (0,8)"), "{so}");
    assert!(so.contains("aaaa, bbbb, unknown (no provenance)") && so.contains("mixes 3 commits"), "{so}");
    // --partial takes the unfinished run as far as it got (a campaign in progress).
    let o = bin()
        .arg("analyze")
        .arg(d.join("runs"))
        .args(["--out", d.join("p").to_str().unwrap(), "--partial"])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("6 runs aggregated, 2 left out"), "{so}");
    // The unfinished seed has no evaluation at the headline goal: 5 of the group's 6 seeds.
    assert!(so.lines().any(|l| l.contains(" final ") && l.contains(" 5/6 ")), "{so}");
    // The milestone table: at the headline goal (0,8), step 200 scored 0, 0, 0, 1 and 5 of 5
    // over the five finished seeds (median 0, p70 at 2.8 → 0.16); no run reached 300.
    let m = d.join("m");
    let o = bin()
        .arg("analyze")
        .arg(d.join("runs"))
        .args(["--out", m.to_str().unwrap(), "--at", "200,300", "--no-figure"])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("0.00 [0.00, 0.16] 5/5") && so.contains("not reached 0/5"), "{so}");
    let csv = std::fs::read_to_string(m.join("milestones.csv")).unwrap();
    let at200 = csv.lines().find(|l| l.contains("\"(0,8)\",200,")).unwrap_or_else(|| panic!("{csv}"));
    let v: Vec<&str> = at200.split("\"(0,8)\",").nth(1).unwrap().split(',').collect();
    // step, seeds, reached, median, p30, p70, …, no published HIRO number for Point Maze.
    assert_eq!(&v[..5], ["200", "5", "5", "0", "0"], "{at200}");
    assert!((v[5].parse::<f64>().unwrap() - 0.16).abs() < 1e-9 && v[9..11] == ["", ""], "{at200}");
    // The commits that trained the group, from provenance (the other runs have none).
    assert_eq!(v[11], "aaaa bbbb unknown (no provenance)", "{at200}");
    // Each seed's best evaluation up to 200 (HIRO's measure): step 100 scored 0 everywhere, so the
    // same 5 seeds, median 0 and p70 0.16.
    assert_eq!(&v[12..15], ["5", "0", "0"], "{at200}");
    assert!((v[15].parse::<f64>().unwrap() - 0.16).abs() < 1e-9, "{at200}");
    assert!(so.contains("best evaluation up to the step (HIRO's measure)"), "{so}");
    assert!(csv.contains("point_maze,xy,default,\"(0,8)\",300,5,0,,"), "{csv}");
    let o = bin().arg("analyze").arg(d.join("runs")).args(["--at", "1X", "--no-figure"]).output().unwrap();
    let (so, se) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{so}\n{se}");
    assert!(se.contains("--at: `1X` is not a step count (e.g. 1M, 500k, 250000)"), "{se}");
}

/// `goalspace metrics RUN`: the run's logs averaged per window of steps, the low level's subgoal
/// progress derived from its two distances; `--out` writes the table; a bad column or window says
/// what there is.
#[test]
fn metrics_averages_a_runs_logs_per_window() {
    let d = tmp("metrics");
    let o = run_small(&d, &[]);
    assert!(o.status.success(), "{}", text(&o).1);
    let rd = run_dir(&d);
    let stem = d.join("w");
    let o = bin()
        .arg("metrics")
        .arg(&rd)
        .args(["--window", "400", "--out", stem.to_str().unwrap()])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("means per 400-step window") && so.contains("low/subgoal_progress"), "{so}");
    // 1200 steps logged every 100: three windows of four logs.
    let rows: Vec<&str> = so.lines().filter(|l| l.trim_start().starts_with(['4', '8', '1'])).collect();
    assert_eq!(rows.len(), 3, "{so}");
    assert!(rows.iter().all(|l| l.split_whitespace().nth(1) == Some("4")), "{so}");
    // The derived progress is the mean of initial − final over the window's logs.
    let csv = std::fs::read_to_string(stem.with_extension("csv")).unwrap();
    let m = std::fs::read_to_string(rd.join("metrics.csv")).unwrap();
    let head: Vec<&str> = m.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (ci, cf) = (col("low/subgoal_initial_distance"), col("low/subgoal_final_distance"));
    let last: Vec<f64> = m
        .lines()
        .skip(1)
        .filter(|l| l.split(',').next().unwrap().parse::<u64>().unwrap() > 800)
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            Some(v[ci].parse::<f64>().ok()? - v[cf].parse::<f64>().ok()?)
        })
        .filter(|x| x.is_finite())
        .collect();
    let want = last.iter().sum::<f64>() / last.len() as f64;
    let wh: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    assert_eq!(row[0], "1200", "{csv}");
    let got: f64 = row[wh.iter().position(|h| *h == "low/subgoal_progress").unwrap()].parse().unwrap();
    assert!((got - want).abs() < 1e-9, "{got} vs {want}\n{csv}");
    // `--plot`: one panel per column, one line per run; a run that cannot be read is said and
    // counted (exit 2), and the figure of the others is still drawn.
    let png = d.join("metrics.png");
    let o = bin()
        .arg("metrics")
        .arg(&rd)
        .arg(d.join("nowhere"))
        .args(["--window", "400", "--columns", "low/subgoal_progress,low/q,low/critic_loss,steps_per_s"])
        .args(["--plot", png.to_str().unwrap()])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{so}\n{se}");
    assert!(se.contains("1 of 2 runs could not be read") && so.contains("wrote"), "{so}\n{se}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    // Four panels, three to a row: 3 × 520 by 2 × 340.
    assert_eq!((be(16), be(20)), (1560, 680));
    let o =
        bin().arg("metrics").arg(d.join("nowhere")).args(["--plot", png.to_str().unwrap()]).output().unwrap();
    assert!(text(&o).1.contains("no run could be read"), "{}", text(&o).1);
    let o = bin().arg("metrics").arg(&rd).args(["--columns", "low/nothing"]).output().unwrap();
    let (_, se) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{se}");
    assert!(se.contains("no column `low/nothing`") && se.contains("low/critic_loss"), "{se}");
    let o = bin().arg("metrics").arg(&rd).args(["--window", "1k,2k"]).output().unwrap();
    assert!(text(&o).1.contains("--window takes one step count"), "{}", text(&o).1);
    let o = bin().arg("metrics").arg(d.join("nowhere")).output().unwrap();
    assert!(text(&o).1.contains("no metrics.parquet or metrics.csv"), "{}", text(&o).1);
    // `goalspace evals RUN`: per evaluation step, success and median final distance per goal,
    // the headline goal first; the same numbers as the eval table's.
    let o = bin().arg("evals").arg(&rd).args(["--last", "2"]).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    let lines: Vec<&str> = so.lines().collect();
    assert!(lines[0].contains("2 episodes per goal; * the headline goal"), "{so}");
    let goals: Vec<&str> = lines[1].split_whitespace().skip(1).collect();
    assert_eq!(goals.len(), 3, "{so}");
    assert_eq!(goals[0], "(0,8)*", "{so}");
    assert_eq!(lines.len(), 5, "two evaluations (800 and 1200) and the first steps: {so}");
    let eval = std::fs::read_to_string(rd.join("eval.csv")).unwrap();
    // After `step,"goal",`: episode, success, …
    let at: Vec<&str> = eval.lines().filter_map(|l| l.strip_prefix("1200,\"(0,8)\",")).collect();
    let rate = at.iter().filter(|l| l.split(',').nth(1) == Some("true")).count() as f64 / at.len() as f64;
    assert!(
        lines[3].trim_start().starts_with("1.2k ")
            && lines[3].split_whitespace().nth(1) == Some(&format!("{rate:.2}")[..]),
        "{so}\n{eval}"
    );
    // The last row: per goal, the first evaluation at ≥ the threshold, over all evaluations.
    let first: Vec<&str> = lines[4].split_whitespace().collect();
    assert_eq!(first[..2], ["≥", "0.50"], "{so}");
    assert_eq!(first[2..].iter().filter(|w| ["at", "not"].contains(w)).count(), 3, "{so}");
    let o = bin().arg("evals").arg(&rd).args(["--last", "1", "--threshold", "0"]).output().unwrap();
    let so = text(&o).0;
    let last = so.lines().last().unwrap();
    let first_step = eval.lines().nth(1).unwrap().split(',').next().unwrap().parse::<u64>().unwrap();
    assert_eq!(
        last.matches(&format!("at {}", goalspace::report::fmt_steps(first_step))).count(),
        3,
        "every goal reaches 0 at the first evaluation, before the rows --last shows: {so}"
    );
    // --smooth: the same as analyze's (a mean over the whole run's first evaluations, fewer at
    // its start): a threshold of 0 is reached at once, and the rule is said.
    let o = bin()
        .arg("evals")
        .arg(&rd)
        .args(["--last", "1", "--threshold", "0", "--smooth", "3"])
        .output()
        .unwrap();
    let so = text(&o).0;
    let rows: Vec<&str> = so.lines().collect();
    assert_eq!(rows[rows.len() - 2], last, "{so}");
    assert!(rows[rows.len() - 1].contains("(≥ 0.00: the mean success of the last 3 evaluations)"), "{so}");
    let o = bin().arg("evals").arg(&rd).args(["--smooth", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("--smooth 0: a number of evaluations"), "{}", text(&o).1);
    let o = bin().arg("evals").arg(d.join("nowhere")).output().unwrap();
    assert!(text(&o).1.contains("no eval.parquet or eval.csv"), "{}", text(&o).1);
    // A run before its first evaluation (its eval table has a header only) says so.
    let early = d.join("early");
    std::fs::create_dir_all(&early).unwrap();
    std::fs::copy(rd.join("config.toml"), early.join("config.toml")).unwrap();
    std::fs::write(early.join("eval.csv"), format!("{}\n", eval.lines().next().unwrap())).unwrap();
    let o = bin().arg("evals").arg(&early).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success() && so.trim_end().ends_with("early: no evaluation yet"), "{so}\n{se}");
    // A glob over run directories also matches their lock files: passed over in silence; any
    // other file is skipped with a word, neither fails.
    let lock = rd.with_extension("lock");
    assert!(lock.is_file());
    let o = bin().arg("evals").arg(&rd).arg(&lock).output().unwrap();
    assert!(o.status.success() && !text(&o).1.contains("not a run directory"), "{}", text(&o).1);
    let other = d.join("notes.txt");
    std::fs::write(&other, "x").unwrap();
    let o = bin().arg("evals").arg(&rd).arg(&other).output().unwrap();
    assert!(o.status.success() && text(&o).1.contains("notes.txt: not a run directory"), "{}", text(&o).1);
    let o = bin().arg("evals").arg(&rd).arg(d.join("nowhere")).output().unwrap();
    let (so, se) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{se}");
    assert!(so.contains("(0,8)*") && se.contains("1 of 2 runs could not be read"), "{so}\n{se}");
}

/// `analyze --pair xy,norl`: per seed, norl − xy at the headline goal, their mean and a
/// bootstrap interval over seeds, from runs with known success.
#[test]
fn analyze_pairs_two_methods_per_seed_at_the_headline_goal() {
    let d = tmp("pairs");
    // (0,8) is Point Maze's headline goal; (8,0) must not enter the difference.
    for (rep, succ) in [("xy", [2usize, 4, 6]), ("norl", [5, 4, 9])] {
        for (seed, k) in succ.iter().enumerate() {
            let run = d.join(format!("runs/exp/{rep}/seed-{seed}"));
            synth_run(&run, seed as i64, &[(100, "(0,8)", 10, *k), (100, "(8,0)", 10, 10 - *k)], true);
            let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
            std::fs::write(
                run.join("config.toml"),
                cfg.replace("name = \"xy\"", &format!("name = \"{rep}\"")),
            )
            .unwrap();
        }
    }
    // A seed only one method has is not paired, but counts in the unpaired comparison.
    synth_run(&d.join("runs/exp/xy/seed-7"), 7, &[(100, "(0,8)", 10, 10)], true);
    // norl's `paper` variant, seed 0: no xy run of that variant, so it pairs with nothing and
    // never stands in for the default variant's seed 0.
    let paper = d.join("runs/exp/norl-paper/seed-0");
    synth_run(&paper, 0, &[(100, "(0,8)", 10, 10)], true);
    let cfg = std::fs::read_to_string(paper.join("config.toml")).unwrap();
    let cfg = cfg.replace("name = \"xy\"", "name = \"norl\"");
    std::fs::write(
        paper.join("config.toml"),
        cfg.replace("variant = \"default\"", "variant = \"representation.variant=paper\""),
    )
    .unwrap();
    // Seed 0's two runs were trained on different kernel paths (another machine).
    for (rep, kernel) in [("xy", "avx512"), ("norl", "avx2")] {
        let seg = serde_json::json!({"segments": [{
            "first_step": 0, "last_step": 100, "commit": "abc", "dirty": false, "version": "0.1.0",
            "rustc": "rustc", "cpu": "cpu", "cpu_flags": [], "kernel": kernel, "threads": 1, "host": "h",
            "started": "2026-12-17T00:00:00Z", "ended": "2026-12-17T00:01:00Z", "median_steps_per_s": null}]});
        std::fs::write(d.join(format!("runs/exp/{rep}/seed-0/provenance.json")), seg.to_string()).unwrap();
    }
    let o =
        bin().arg("analyze").arg(d.join("runs")).args(["--pair", "xy,norl", "--no-figure"]).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    let line = so.lines().find(|l| l.contains("point_maze step 100:")).unwrap_or_else(|| panic!("{so}"));
    assert!(line.contains("seed 0 +0.30, seed 1 +0.00, seed 2 +0.30"), "{line}");
    assert!(line.contains("n 3, mean +0.200"), "{line}");
    // What three seeds can carry: the t interval (0.2 ± 4.303 · 0.1), the exact sign-flip p (4 of
    // the 8 patterns reach |0.6|: the 0 difference flips to itself), and a bootstrap that is not
    // called a 95% interval.
    assert!(line.contains("t 95% [-0.230, +0.630]") && line.contains("sign-flip p 0.500"), "{line}");
    assert!(line.contains("bootstrap [+0.000, +0.300] (n < 6: the values' range, not 95%)"), "{line}");
    // Unpaired: norl's mean 0.6 over 3 seeds against xy's 0.55 over 4 (seed 7's 1.0 included).
    assert!(line.contains("unpaired (4 xy, 3 norl) +0.050 ["), "{line}");
    let note = so.lines().find(|l| l.contains("note: point_maze seed 0")).unwrap_or_else(|| panic!("{so}"));
    assert!(note.contains("avx512") && note.contains("avx2"), "{note}");
    assert!(!so.contains("seed 1 pairs"), "{so}");
    assert!(!so.contains("variant=paper] step"), "{so}");
    let csv = std::fs::read_to_string(d.join("runs/pairs.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3, "{csv}");
    assert!(
        csv.starts_with("env,variant,step,seed,success_xy,success_norl,difference,kernel_xy,kernel_norl"),
        "{csv}"
    );
    assert!(csv.contains("point_maze,\"default\",100,0,0.2,0.5,") && csv.contains(",avx512,avx2\n"), "{csv}");
    assert!(csv.contains(",unknown,unknown\n"), "{csv}");
    // The same pairs in the median final distance (every synthetic episode ends 1.0 away): the
    // kernel note is said once, with the success pairs.
    let csv = std::fs::read_to_string(d.join("runs/pairs_distance.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3, "{csv}");
    assert!(csv.starts_with("env,variant,step,seed,distance_xy,distance_norl,difference,"), "{csv}");
    assert!(csv.contains("point_maze,\"default\",100,0,1,1,0,avx512,avx2\n"), "{csv}");
    assert!(
        so.contains("paired difference norl − xy in median final distance (negative: norl ends nearer"),
        "{so}"
    );
    assert_eq!(so.matches("note: point_maze seed 0").count(), 1, "{so}");
    let o = bin().arg("analyze").arg(d.join("runs")).args(["--pair", "xy"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
}

/// `analyze`: per run and evaluation goal, the first evaluation whose success reached the
/// threshold; the median over seeds only where the runs that have not learned yet cannot move
/// it; with `--pair`, steps(norl) − steps(xy) per seed, as a bound where one has not learned.
#[test]
fn analyze_tells_how_soon_each_goal_was_learned_per_seed() {
    let d = tmp("learned-by");
    // (step, [successes of 10 at (0,8), at (8,0)]) per evaluation.
    type Evals<'a> = &'a [(u64, [usize; 2])];
    let runs: [(&str, i64, Evals); 6] = [
        ("xy", 0, &[(100, [2, 10]), (200, [6, 10]), (300, [9, 10])]),
        ("xy", 1, &[(100, [5, 10]), (200, [9, 10]), (300, [9, 10])]),
        ("xy", 2, &[(100, [0, 10]), (200, [4, 10]), (300, [7, 10])]),
        // (0,8) at 300, (8,0) at 100.
        ("norl", 0, &[(100, [0, 6]), (200, [0, 9]), (300, [8, 9])]),
        // Stopped at 200: (0,8) not learned (>200), (8,0) at 200.
        ("norl", 1, &[(100, [1, 2]), (200, [1, 7])]),
        // (0,8) at 100 (and lost again: the first evaluation counts), (8,0) never (>300).
        ("norl", 2, &[(100, [9, 0]), (200, [3, 0]), (300, [3, 4])]),
    ];
    for (rep, seed, evals) in runs {
        let rows: Vec<(u64, &str, usize, usize)> =
            evals.iter().flat_map(|(st, k)| [(*st, "(0,8)", 10, k[0]), (*st, "(8,0)", 10, k[1])]).collect();
        let run = d.join(format!("runs/exp/{rep}/seed-{seed}"));
        synth_run(&run, seed, &rows, true);
        let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
        std::fs::write(run.join("config.toml"), cfg.replace("name = \"xy\"", &format!("name = \"{rep}\"")))
            .unwrap();
    }
    let o =
        bin().arg("analyze").arg(d.join("runs")).args(["--pair", "xy,norl", "--no-figure"]).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    let line = |rep: &str, goal: &str| {
        so.lines()
            .find(|l| l.starts_with("  point_maze") && l.contains(&format!(" {rep} ")) && l.contains(goal))
            .unwrap_or_else(|| panic!("{rep} {goal}: {so}"))
            .to_string()
    };
    // The headline goal (0,8) is starred. xy: 200, 100, 300 → median 200.
    let l = line("xy", "(0,8)*");
    assert!(l.contains("median    200 | seed 0 200, seed 1 100, seed 2 300"), "{l}");
    assert!(line("xy", "(8,0)").contains("median    100 |"), "{so}");
    // norl (0,8): 300, >200, 100: the median is 200 < m ≤ 300, not known yet.
    let l = line("norl", "(0,8)*");
    assert!(l.contains("median      — | seed 0 300, seed 1 >200, seed 2 100"), "{l}");
    // norl (8,0): 100, 200, >300: whatever seed 2 does, the median is 200.
    let l = line("norl", "(8,0)");
    assert!(l.contains("median    200 | seed 0 100, seed 1 200, seed 2 >300"), "{l}");
    assert!(!so.lines().any(|l| l.starts_with("  point_maze") && l.contains(" all ")), "{so}");
    // Paired norl − xy: (0,8) +100, > 200 − 100, 100 − 300; (8,0) all known but seed 2's.
    let p = |goal: &str| {
        so.lines()
            .find(|l| l.starts_with(&format!("  point_maze {goal}")))
            .unwrap_or_else(|| panic!("{goal}: {so}"))
            .to_string()
    };
    assert_eq!(p("(0,8)*:"), "  point_maze (0,8)*: seed 0 +100, seed 1 >+100, seed 2 −200");
    assert_eq!(p("(8,0):"), "  point_maze (8,0): seed 0 +0, seed 1 +100, seed 2 >+200");
    let csv = std::fs::read_to_string(d.join("runs/learned_by.csv")).unwrap();
    assert!(csv.starts_with(
        "env,representation,variant,goal,headline,seed,threshold,smooth,learned_at,last_step,median_over_seeds\n"
    ));
    assert_eq!(csv.lines().count(), 1 + 6 * 2, "{csv}");
    assert!(csv.contains("point_maze,norl,\"default\",\"(0,8)\",true,1,0.5,1,,200,\n"), "{csv}");
    assert!(csv.contains("point_maze,norl,\"default\",\"(8,0)\",false,0,0.5,1,100,300,200\n"), "{csv}");
    assert!(csv.contains("point_maze,xy,\"default\",\"(0,8)\",true,2,0.5,1,300,300,200\n"), "{csv}");
    // A higher threshold: xy's (0,8) at 300, 200, and never for seed 2 (0.7 < 0.8).
    let o = bin()
        .arg("analyze")
        .arg(d.join("runs"))
        .args(["--threshold", "0.8", "--no-figure", "--out"])
        .arg(d.join("t8"))
        .output()
        .unwrap();
    let so = text(&o).0;
    let l = so.lines().find(|l| l.contains(" xy ") && l.contains("(0,8)*")).unwrap_or_else(|| panic!("{so}"));
    assert!(l.contains("seed 0 300, seed 1 200, seed 2 >300"), "{l}");
    let o = bin().arg("analyze").arg(d.join("runs")).args(["--threshold", "1.5"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("--threshold 1.5: a success rate, between 0 and 1"), "{}", text(&o).1);
    // --smooth 2: the mean of each evaluation and the one before it (a run's first evaluation is
    // its own mean).
    let o = bin()
        .arg("analyze")
        .arg(d.join("runs"))
        .args(["--smooth", "2", "--pair", "xy,norl", "--no-figure", "--out"])
        .arg(d.join("s2"))
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("steps until the mean success of the last 2 evaluations ≥ 0.50"), "{so}");
    let l = |rep: &str, goal: &str| {
        so.lines()
            .find(|l| l.starts_with("  point_maze") && l.contains(&format!(" {rep} ")) && l.contains(goal))
            .unwrap_or_else(|| panic!("{rep} {goal}: {so}"))
            .to_string()
    };
    // xy (0,8): seed 0 (0.2, 0.6, 0.9) → 0.2, 0.4, 0.75: 300; seed 1 0.5: 100; seed 2 (0, 0.4,
    // 0.7) → 0, 0.2, 0.55: 300.
    assert!(l("xy", "(0,8)*").contains("median    300 | seed 0 300, seed 1 100, seed 2 300"), "{so}");
    // norl (0,8): seed 0 (0, 0, 0.8) → 0, 0, 0.4: >300 (300 alone); seed 1 >200; seed 2 0.9: 100.
    assert!(l("norl", "(0,8)*").contains("median      — | seed 0 >300, seed 1 >200, seed 2 100"), "{so}");
    assert!(so.contains("  point_maze (0,8)*: seed 0 >+0, seed 1 >+100, seed 2 −200"), "{so}");
    let csv = std::fs::read_to_string(d.join("s2/learned_by.csv")).unwrap();
    assert!(csv.contains("point_maze,norl,\"default\",\"(0,8)\",true,0,0.5,2,,300,\n"), "{csv}");
    // --window 200: each seed's mean success at (0,8) over its evaluations in (step − 200, step].
    // At 300 (the evaluations at 200 and 300): xy 0.75, 0.9, 0.55; norl 0.4, seed 1 stopped at
    // 200, 0.3. At 200 (100 and 200): xy 0.4, 0.7, 0.2; norl 0, 0.1, 0.6.
    let o = bin()
        .arg("analyze")
        .arg(d.join("runs"))
        .args(["--at", "200,300", "--window", "200", "--pair", "xy,norl", "--no-figure", "--out"])
        .arg(d.join("w"))
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    let block = so
        .split("mean success over each seed's evaluations in the last 200 up to the step")
        .nth(1)
        .unwrap_or_else(|| panic!("{so}"));
    let row = |rep: &str| {
        block
            .lines()
            .find(|l| l.contains(&format!(" {rep} ")))
            .unwrap_or_else(|| panic!("{rep}: {so}"))
            .to_string()
    };
    // Medians and linear p30/p70: xy at 200 [0.2, 0.4, 0.7], at 300 [0.55, 0.75, 0.9]; norl at
    // 300 over its two seeds that got there.
    assert!(
        row("xy").contains("0.40 [0.32, 0.52] 3/3") && row("xy").contains("0.75 [0.67, 0.81] 3/3"),
        "{so}"
    );
    assert!(
        row("norl").contains("0.10 [0.06, 0.30] 3/3") && row("norl").contains("0.35 [0.33, 0.37] 2/3"),
        "{so}"
    );
    let pairs = so
        .split("paired difference norl − xy in mean success over the evaluations in the last 200")
        .nth(1)
        .unwrap_or_else(|| panic!("{so}"));
    let at = |step: &str| {
        pairs
            .lines()
            .find(|l| l.contains(&format!("point_maze step {step}:")))
            .unwrap_or_else(|| panic!("{so}"))
    };
    assert!(at("200").contains("seed 0 -0.40, seed 1 -0.60, seed 2 +0.40 | n 3, mean -0.200"), "{so}");
    assert!(at("300").contains("seed 0 -0.35, seed 2 -0.25 | n 2, mean -0.300"), "{so}");
    let csv = std::fs::read_to_string(d.join("w/pairs_window.csv")).unwrap();
    assert!(
        csv.starts_with("env,variant,step,seed,window_success_xy,window_success_norl,difference,"),
        "{csv}"
    );
    assert!(csv.contains("point_maze,\"default\",300,0,0.75,0.4,"), "{csv}");
    let csv = std::fs::read_to_string(d.join("w/milestones.csv")).unwrap();
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .ends_with(",planned_steps,window,window_seeds,window_median,window_p30,window_p70")
    );
    let l = csv.lines().find(|l| l.starts_with("point_maze,xy,") && l.contains("\"(0,8)\",300,")).unwrap();
    assert!(l.contains(",200,3,0.75,"), "{l}");
    let o = bin().arg("analyze").arg(d.join("runs")).args(["--window", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("--window: `0`: a step count is positive"), "{}", text(&o).1);
    let o = bin().arg("analyze").arg(d.join("runs")).args(["--smooth", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("--smooth 0: a number of evaluations"), "{}", text(&o).1);
}
