//! Sweeps: local child processes, a killed or failed sweep, the campaign's scripts, Slurm job arrays (with the test cluster).

mod common;

#[allow(unused_imports)]
use common::*;
#[allow(unused_imports)]
use std::path::{Path, PathBuf};
#[allow(unused_imports)]
use std::process::{Command, Output};

/// Three small runs, one at a time; the sweep is killed while the second runs (after its first
/// checkpoint). The restarted sweep skips the first, resumes the second and runs the third; no
/// evaluation is recorded twice and every run ends done.
#[test]
fn killed_sweep_resumes_and_finishes_with_no_run_done_twice() {
    let d = tmp("sweepkill");
    let body = SMALL
        .replace("steps = 1200", "steps = 2400")
        .replace("checkpoint_every = 600", "checkpoint_every = 400")
        + "\n[sweep]\n\"train.seed\" = [1, 2, 3]\n";
    let p = write(&d, "sk.toml", &body);
    let out_dir = format!("output.dir={}", d.join("runs").display());
    let mut child = bin()
        .arg("sweep")
        .arg(&p)
        .args(["--set", &out_dir, "--jobs", "1"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let run = |s: u64| d.join(format!("runs/sk/default/seed-{s}"));
    let t0 = std::time::Instant::now();
    while !(run(1).join("done").exists() && run(2).join("checkpoint").join("run.bin").exists()) {
        assert!(t0.elapsed().as_secs() < 300, "the sweep made no progress");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(!run(2).join("done").exists(), "the killed sweep's child must die with it");
    let o = bin().arg("sweep").arg(&p).args(["--set", &out_dir, "--jobs", "2"]).output().unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("seed-1 [train.seed=1] skipped (already done)"), "{out}");
    assert!(out.contains("seed-2 [train.seed=2] done (resumed from its checkpoint)"), "{out}");
    assert!(out.contains("seed-3 [train.seed=3] done"), "{out}");
    // Two at a time, each run is on one thread (seed 2 was started on two: resuming it is fine).
    let cfg3 = std::fs::read_to_string(run(3).join("config.toml")).unwrap();
    assert!(cfg3.contains("parallel = false"), "{cfg3}");
    for s in 1..=3 {
        assert!(run(s).join("done").exists());
        let csv = std::fs::read_to_string(run(s).join("eval.csv")).unwrap();
        let mut keys: Vec<&str> = csv.lines().skip(1).map(|l| l.rsplitn(4, ',').last().unwrap()).collect();
        let n = keys.len();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), n, "seed {s}: an evaluation row appears twice");
        // 6 evaluations (every 400 of 2400 steps) × 3 goals × 2 episodes.
        assert_eq!(n, 6 * 3 * 2, "seed {s}");
    }
}

#[test]
fn a_failed_sweep_run_does_not_stop_the_others() {
    let d = tmp("sweepfail");
    // Seed 5's run dir is made unusable (a file where its directory should be).
    let body = SMALL.replace("steps = 1200", "steps = 400") + "\n[sweep]\n\"train.seed\" = [4, 5]\n";
    let p = write(&d, "sf.toml", &body);
    std::fs::create_dir_all(d.join("runs/sf/default")).unwrap();
    std::fs::write(d.join("runs/sf/default/seed-5"), "not a directory").unwrap();
    let o = bin()
        .arg("sweep")
        .arg(&p)
        .args(["--set", &format!("output.dir={}", d.join("runs").display()), "--jobs", "2"])
        .output()
        .unwrap();
    let (out, _) = text(&o);
    assert!(!o.status.success());
    assert!(out.contains("seed-4 [train.seed=4] done"), "{out}");
    assert!(out.contains("seed-5 [train.seed=5] FAILED"), "{out}");
    assert!(out.contains("log:"), "{out}");
    assert!(out.contains("2 runs, 1 failed"), "{out}");
    assert!(d.join("runs/sf/default/seed-4/done").exists());
    // `sweep status MANIFEST`: where each run stands. Seed 6 is running (its lock is held, here
    // by this test), seed 7 was interrupted after a checkpoint, seed 8 has not started.
    let runs = d.join("runs/sf/default");
    let lock = std::fs::File::create(runs.join("seed-6.lock")).unwrap();
    lock.lock().unwrap();
    let s7 = runs.join("seed-7");
    std::fs::create_dir_all(s7.join("checkpoint")).unwrap();
    std::fs::write(s7.join("checkpoint/run.bin"), b"").unwrap();
    std::fs::write(s7.join("checkpoint/meta.json"), r#"{"step": 200}"#).unwrap();
    std::fs::write(s7.join("metrics.csv"), "step,episode\n100,1\n250,2\n").unwrap();
    // Seed 7 was resumed once and its new segment has no log yet: its rate before stands in.
    let seg = |last: u64, rate: Option<f64>| {
        serde_json::json!({
            "first_step": 0, "last_step": last, "commit": "abc", "dirty": false, "version": "0.1.0",
            "rustc": "rustc", "cpu": "cpu", "cpu_flags": [], "kernel": "avx2", "threads": 1, "host": "h",
            "started": "2026-12-17T00:00:00Z", "ended": "2026-12-17T00:01:00Z", "median_steps_per_s": rate})
    };
    let prov = serde_json::json!({"segments": [seg(200, Some(48.6)), seg(250, None)]});
    std::fs::write(s7.join("provenance.json"), prov.to_string()).unwrap();
    // `sweep status` of the sweep over these seeds: its stdout.
    let status = |seeds: &str| {
        let o = bin()
            .args(["sweep", "status"])
            .arg(&p)
            .args(["--set", &format!("output.dir={}", d.join("runs").display())])
            .args(["--set", &format!("sweep.train.seed=[{seeds}]")])
            .output()
            .unwrap();
        let (out, err) = text(&o);
        assert!(o.status.success(), "{out}\n{err}");
        out
    };
    let out = status("4, 5, 6, 7, 8");
    let line = |seed: u32| {
        out.lines()
            .find(|l| l.contains(&format!("seed-{seed}")))
            .unwrap_or_else(|| panic!("{out}"))
            .to_string()
    };
    let (l4, l5) = (line(4), line(5));
    assert!(l4.starts_with("done") && l4.contains("400 / 400 (100%)") && l4.contains("(0,8) "), "{out}");
    assert!(l4.contains(" at 400"), "the last evaluation at the headline goal: {out}");
    assert!(l5.starts_with("failed") && l5.contains("log:"), "{out}");
    assert!(
        line(6).starts_with("running") && line(6).contains(&format!("pid {}", std::process::id())),
        "{out}"
    );
    // The step is the last logged one, past the checkpoint's.
    assert!(line(7).starts_with("interrupted") && line(7).contains("250 / 400 (62%)"), "{out}");
    assert!(line(7).contains("~49 "), "its own earlier rate, marked as an estimate: {out}");
    assert!(line(8).starts_with("not started") && line(8).contains("- / 400"), "{out}");
    // Without a rate of its own, a run is timed at the rate of its sweep's finished run (`~`).
    let rate4 = l4.split_whitespace().nth(5).unwrap().to_string();
    assert!(line(8).contains(&format!("~{rate4}")), "{out}");
    assert!(out.contains("5 runs: 1 done, 1 failed, 1 running, 1 interrupted, 1 not started"), "{out}");
    // When everything ends with the one process running now (every run has a rate or an estimate).
    assert!(out.contains("with 1 process in the sweep's order: everything ends in ≈ "), "{out}");
    // Just after a resume no peer has a rate of this segment: a peer's earlier rate stands in.
    let out = status("7, 8");
    let l8 = out.lines().find(|l| l.contains("seed-8")).unwrap_or_else(|| panic!("{out}"));
    assert!(l8.contains("~49 "), "seed 7's earlier rate: {out}");
    assert!(!out.contains("without a rate yet"), "{out}");
    drop(lock);
}

/// A sweep that varies one setting names its run directories `key=value`; `analyze` on its
/// output must read them as runs, not as hive partitions, report the headline goal
/// and the commits; a re-run sweep with another setting lists the finished runs as conflicts
/// and leaves them as they were.
#[test]
fn sweep_over_one_setting_then_analyze_reports_the_headline_goal() {
    let d = tmp("sweep-analyze");
    let body = SMALL.replace("steps = 1200", "steps = 400").replace("eval_every = 400", "eval_every = 200")
        + "\n[sweep]\n\"representation.name\" = [\"xy\", \"whole_obs\"]\n";
    let p = write(&d, "sa.toml", &body);
    let out_dir = format!("output.dir={}", d.join("runs").display());
    let o = bin().arg("sweep").arg(&p).args(["--set", &out_dir, "--jobs", "2"]).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(d.join("runs/sa/representation.name=xy/seed-3/done").exists(), "{so}");
    let o = bin().arg("analyze").arg(d.join("runs")).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("2 runs aggregated, 0 left out"), "{so}");
    assert!(so.contains("point_maze: headline goal (0,8)"), "{so}");
    let table: Vec<&str> = so.lines().filter(|l| l.starts_with("point_maze ")).collect();
    assert_eq!(table.len(), 4, "final and best for xy and whole_obs: {so}");
    assert!(table.iter().all(|l| l.contains(" (0,8) ")), "the table reports the headline goal: {so}");
    assert!(so.contains("commits per group:") && !so.contains("mixes"), "{so}");
    let csv = std::fs::read_to_string(d.join("runs/summary.csv")).unwrap();
    for g in [",all,", "\"(8,0)\"", "\"(0,8)\""] {
        assert!(csv.contains(g), "summary.csv keeps every goal and all: {g}\n{csv}");
    }
    let before = std::fs::read(d.join("runs/sa/representation.name=xy/seed-3/eval.parquet")).unwrap();
    let o = bin()
        .arg("sweep")
        .arg(&p)
        .args(["--set", &out_dir, "--set", "agent.batch_size=16", "--jobs", "2"])
        .output()
        .unwrap();
    let (so, _) = text(&o);
    assert!(!o.status.success(), "{so}");
    assert_eq!(so.matches("CONFLICT").count(), 2, "{so}");
    assert!(so.contains("agent.batch_size: saved 32 → now 16"), "{so}");
    assert_eq!(before, std::fs::read(d.join("runs/sa/representation.name=xy/seed-3/eval.parquet")).unwrap());
}

/// The campaign manifest: several `[[sweep]]` grids, run in their order; train.steps is not
/// part of a run's directory (later stages raise it and resume the same runs).
#[test]
fn campaign_manifest_lists_its_grids_in_priority_order() {
    let d = tmp("campaign");
    let o = bin()
        .args(["sweep", "experiments/campaign.toml", "--dry-run"])
        .args(["--set", &format!("output.dir={}", d.display())])
        .current_dir(root())
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    let runs: Vec<&str> = so.lines().filter(|l| l.starts_with("run ")).collect();
    assert_eq!(runs.len(), 1 + 2 + 2 + 4 + 3 + 2 + 2 + 1, "{so}");
    // The unfinished runs first (Ant Maze norl seed 2, then Point Maze's seeds 1 and 2), the
    // finished runs of the lost machines last (campaign.toml, items 1b, 2b and 3c).
    assert!(runs[0].contains("env.name=ant_maze,representation.name=norl/seed-2"), "{so}");
    for (i, run) in ["norl/seed-1", "xy/seed-1", "norl/seed-2", "xy/seed-2"].iter().enumerate() {
        assert!(runs[1 + i].contains(&format!("env.name=point_maze,representation.name={run}")), "{so}");
    }
    for (i, seed) in [(9, 0), (10, 1), (11, 2)] {
        assert!(runs[i].contains(&format!("env.name=ant_maze,representation.name=xy/seed-{seed}")), "{so}");
    }
    assert!(runs[12].contains("env.name=ant_maze,representation.name=norl/seed-0"), "{so}");
    assert!(runs[13].contains("env.name=ant_maze,representation.name=norl/seed-1"), "{so}");
    assert!(runs[14].contains("env.name=point_maze,representation.name=norl/seed-0"), "{so}");
    assert!(runs[15].contains("env.name=point_maze,representation.name=xy/seed-0"), "{so}");
    assert!(runs[16].contains("representation.variant=paper/seed-0"), "{so}");
    assert!(runs.iter().all(|l| l.contains(": start")), "{so}");
    let dirs: Vec<&str> = runs.iter().map(|l| l.split(" -> ").nth(1).unwrap()).collect();
    assert!(dirs.iter().all(|p| !p.contains("train.steps")), "{so}");
    // A sweep that is neither a table nor an array of tables is refused with what is allowed.
    let bad = write(&d, "bad.toml", "sweep = 3\n[env]\nname = \"point_maze\"\n");
    let o = bin().args(["check"]).arg(&bad).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("[[sweep]]"), "{}", text(&o).1);
}

/// campaign_order_check.sh (campaign_start.sh's guard on a new machine): a run the evidence holds
/// finished but that has no directory where the sweep runs would be trained again from step 0;
/// refused, and named, while it comes before a run still to do.
#[test]
fn campaign_order_check_refuses_a_finished_run_before_the_runs_to_do() {
    let d = tmp("order");
    let out = d.join("out");
    let manifest = |first: u64, second: u64| {
        let body = format!(
            "[env]\nname = \"point_maze\"\n[agent]\nname = \"hiro\"\n[representation]\nname = \"xy\"\n\
             [train]\nsteps = 1000\n[output]\ndir = \"{}\"\n\
             [[sweep]]\n\"train.seed\" = [{first}]\n[[sweep]]\n\"train.seed\" = [{second}]\n",
            out.display()
        );
        write(&d, "m.toml", &body)
    };
    // Seed 0 finished on a lost machine: its evidence has `done`, this machine has no directory.
    std::fs::create_dir_all(d.join("evidence/default/seed-0")).unwrap();
    std::fs::write(d.join("evidence/default/seed-0/done"), "").unwrap();
    let check = |m: &Path| {
        Command::new("bash")
            .arg(root().join("experiments/campaign_order_check.sh"))
            .arg(m)
            .env("CAMPAIGN_EVIDENCE", d.join("evidence"))
            .env("GOALSPACE", env!("CARGO_BIN_EXE_goalspace"))
            .output()
            .unwrap()
    };
    let o = check(&manifest(0, 1));
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("default/seed-0") && !err.contains("default/seed-1"), "{err}");
    assert!(err.contains("re-run group at the end"), "{err}");
    // The finished run last: the runs to do come first, nothing is trained twice before them.
    let o = check(&manifest(1, 0));
    assert!(o.status.success(), "{}", text(&o).1);
    // The finished run has its directory here (the machine was kept): the sweep skips it.
    std::fs::create_dir_all(out.join("m/default/seed-0")).unwrap();
    let o = check(&manifest(0, 1));
    assert!(o.status.success(), "{}", text(&o).1);
    // A manifest the binary cannot expand is an error of its own, not a pass.
    let o = check(&write(&d, "bad.toml", "[env]\nname = 3\n"));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
}

/// The campaign's export (experiments/campaign_export.sh) refreshes the runs it holds, but never
/// replaces a finished run's evidence with another run in the same directory: a restart after a
/// lost machine, whose first provenance segment started elsewhen.
#[test]
fn campaign_export_keeps_a_finished_run_against_a_restart() {
    let d = tmp("export");
    let o = run_small(&d, &[]);
    assert!(o.status.success(), "{}", text(&o).1);
    let (src, ev) = (d.join("runs/small"), d.join("evidence"));
    let export = || {
        Command::new("bash")
            .arg(root().join("experiments/campaign_export.sh"))
            .arg(&src)
            .env("CAMPAIGN_EVIDENCE", &ev)
            .env("GOALSPACE", env!("CARGO_BIN_EXE_goalspace"))
            .current_dir(root())
            .output()
            .unwrap()
    };
    let read = |p: PathBuf| std::fs::read_to_string(p).unwrap();
    let o = export();
    assert!(o.status.success(), "{}", text(&o).1);
    let (rd, kept) = (run_dir(&d), ev.join("default/seed-3"));
    assert!(kept.join("done").exists() && ev.join("summary.csv").exists(), "{}", text(&o).0);
    // The campaign's table: the headline goal at 1M, 2M and 3M, past this 1200-step run's end.
    let table = read(ev.join("table.md"));
    let past = "— (runs end at 1.2k)";
    assert!(
        table.contains(&format!("| point_maze | xy | (0,8) | {past} | {past} | {past} | — |")),
        "{table}"
    );
    // How soon each goal was learned: every goal of the one seed, the headline goal first.
    let learned = table
        .split("| task | method | goal | median | per seed |")
        .nth(1)
        .unwrap_or_else(|| panic!("{table}"));
    assert!(
        learned.trim_start().lines().nth(1).is_some_and(|l| l.starts_with("| point_maze | xy | (0,8)* |")),
        "{table}"
    );
    assert_eq!(learned.lines().filter(|l| l.starts_with("| point_maze | xy |")).count(), 3, "{table}");
    // And on the mean of the last 3 evaluations: its own table and learned_by_smooth3.csv.
    assert!(table.contains("Steps until the mean success of the last 3 evaluations ≥ 0.5"), "{table}");
    assert_eq!(table.matches("| task | method | goal | median | per seed |").count(), 2, "{table}");
    assert!(read(ev.join("learned_by_smooth3.csv")).contains(",0.5,3,"), "{}", text(&o).0);
    assert!(read(ev.join("analyze.txt")).contains("the mean success of the last 3 evaluations ≥ 0.50"));
    // The final distance at the headline goal, per evaluation: one seed, so its own median of
    // the evaluation's episodes.
    assert!(ev.join("figure3_distance.png").exists(), "{}", text(&o).0);
    let dist = read(ev.join("distance.csv"));
    assert!(dist.starts_with("env,representation,variant,eval_goal,step,seeds,median,p30,p70\n"), "{dist}");
    let rows = csv_rows(&rd.join("eval.csv"));
    let cell = |r: &[(String, String)], c: &str| r.iter().find(|(k, _)| k == c).unwrap().1.clone();
    let last_step = rows.iter().map(|r| cell(r, "step").parse::<u64>().unwrap()).max().unwrap();
    let mut d: Vec<f64> = rows
        .iter()
        .filter(|r| cell(r, "step") == last_step.to_string() && cell(r, "eval_goal") == "(0,8)")
        .map(|r| cell(r, "final_distance").parse().unwrap())
        .collect();
    assert!(!d.is_empty(), "no (0,8) episodes at {last_step}");
    d.sort_by(f64::total_cmp);
    let median = if d.len() % 2 == 1 { d[d.len() / 2] } else { (d[d.len() / 2 - 1] + d[d.len() / 2]) / 2.0 };
    let row = dist
        .lines()
        .find(|l| l.contains(&format!(",\"(0,8)\",{last_step},1,")))
        .unwrap_or_else(|| panic!("{dist}"));
    // median, p30, p70 are the last three cells.
    let got: f64 = row.rsplit(',').nth(2).unwrap().parse().unwrap();
    assert!((got - median).abs() < 1e-4 * median.max(1.0), "{row} vs {median} of {d:?}");
    assert!(table.contains("| task | method | goal | best by 1M | best by 2M | best by 3M |"), "{table}");
    let (eval, metrics) = (read(kept.join("eval.csv")), read(kept.join("metrics.csv")));
    assert_eq!(eval, read(rd.join("eval.csv")));
    // f's fidelity at the checkpoint's step, one row per step however often the export runs:
    // the x,y oracle maps states to their x,y exactly (affine R² 1).
    let score = read(kept.join("repr_score.csv"));
    let rows: Vec<&str> = score.lines().collect();
    assert_eq!(rows.len(), 2, "{score}\n{}", text(&o).0);
    assert!(
        rows[0] == "step,run_started,states,affine_r2,geodesic_spearman,pairs,f_per_xy_1,f_per_xy_2",
        "{score}"
    );
    let v: Vec<&str> = rows[1].split(',').collect();
    let meta: serde_json::Value = serde_json::from_str(&read(rd.join("checkpoint/meta.json"))).unwrap();
    assert_eq!(v[0], meta["step"].to_string(), "{score}");
    assert!(v[2].parse::<usize>().unwrap() > 0 && v[3] == "1.0000", "{score}");
    // x,y is one f-unit per maze unit along both axes.
    assert!(v[6] == "1.0000" && v[7] == "1.0000", "{score}");
    // The trace of the same checkpoint: its first line names the step.
    let trace = read(kept.join("trace.txt"));
    assert!(trace.lines().next().unwrap().contains(&format!("checkpoint at step {},", v[0])), "{trace}");
    assert!(trace.contains("10 episodes toward") && kept.join("trace.png").exists(), "{trace}");
    assert!(!trace.contains("trace.tmp"), "the temporary file's name is not kept: {trace}");
    // The same run again with newer tables: refreshed.
    let first_rows: String = metrics.lines().take(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(rd.join("metrics.csv"), &first_rows).unwrap();
    assert!(export().status.success());
    assert_eq!(read(kept.join("metrics.csv")), first_rows);
    assert_eq!(read(kept.join("repr_score.csv")), score);
    // A table of an older export, without f's scale: the two columns are added, an older step's
    // row keeps its cells with the scale empty, and the checkpoint's step is scored again.
    let old_row = v[..6].join(",");
    std::fs::write(
        kept.join("repr_score.csv"),
        format!(
            "step,run_started,states,affine_r2,geodesic_spearman,pairs\n{old_row}\n7,{}\n",
            v[1..6].join(",")
        ),
    )
    .unwrap();
    assert!(export().status.success());
    let upgraded = format!("{}\n7,{},,\n{}\n", rows[0], v[1..6].join(","), rows[1]);
    assert_eq!(read(kept.join("repr_score.csv")), upgraded);
    std::fs::write(kept.join("repr_score.csv"), &score).unwrap();
    // The same run resumed for more steps (a later stage): unfinished again in the evidence.
    std::fs::rename(rd.join("done"), src.join("done.saved")).unwrap();
    assert!(export().status.success());
    assert!(!kept.join("done").exists(), "a resumed run's evidence still says finished");
    std::fs::rename(src.join("done.saved"), rd.join("done")).unwrap();
    assert!(export().status.success());
    assert!(kept.join("done").exists());
    // A restart in that directory: another first segment, not finished, no evaluation yet.
    let prov = read(rd.join("provenance.json"));
    let mut p: serde_json::Value = serde_json::from_str(&prov).unwrap();
    p["segments"][0]["started"] = serde_json::json!("2099-01-01T00:00:00Z");
    std::fs::write(rd.join("provenance.json"), p.to_string()).unwrap();
    std::fs::remove_file(rd.join("done")).unwrap();
    std::fs::write(rd.join("eval.csv"), eval.lines().next().unwrap()).unwrap();
    let o = export();
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).0.contains(&format!("kept {}", kept.display())), "{}", text(&o).0);
    assert_eq!(read(kept.join("eval.csv")), eval);
    assert_eq!(read(kept.join("provenance.json")), prov);
    assert!(kept.join("done").exists());
    // After a lost machine (experiments/campaign_lost.sh): a finished run's evidence stays; an
    // unfinished one moves to campaign_lost/<label>/, named in a README with its steps, and the
    // restarted run's next export says whether it repeats it (repeats.txt).
    let lost = |label: &str| {
        Command::new("bash")
            .arg(root().join("experiments/campaign_lost.sh"))
            .arg(label)
            .env("CAMPAIGN_EVIDENCE", &ev)
            .output()
            .unwrap()
    };
    let o = lost("machine9");
    assert!(o.status.success() && text(&o).0.contains("nothing to keep"), "{}{}", text(&o).0, text(&o).1);
    std::fs::remove_file(kept.join("done")).unwrap();
    let o = lost("machine9");
    assert!(o.status.success(), "{}", text(&o).1);
    let moved = ev.parent().unwrap().join("campaign_lost/machine9/default/seed-3");
    assert!(!kept.exists() && moved.join("eval.csv").exists(), "{}", text(&o).0);
    let readme = read(ev.parent().unwrap().join("campaign_lost/machine9/README.md"));
    // Its steps as exported (the metrics' last step, the last evaluation), in thousands: "1 200".
    let spaced = |n: u64| {
        let t = n.to_string();
        let c: Vec<String> =
            t.as_bytes().rchunks(3).rev().map(|b| String::from_utf8_lossy(b).into_owned()).collect();
        c.join(" ")
    };
    let steps: u64 =
        read(moved.join("metrics.csv")).lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
    let want = format!("| `default/seed-3` | {} | {} | 1 segment, ", spaced(steps), spaced(last_step));
    assert!(readme.contains(&want), "{want}\n{readme}");
    let o = lost("machine9");
    assert!(!o.status.success() && text(&o).1.contains("pick another label"), "{}", text(&o).1);
    let o = export();
    assert!(o.status.success(), "{}", text(&o).1);
    let repeats = read(ev.join("default/seed-3/repeats.txt"));
    assert!(repeats.starts_with("== against campaign_lost/machine9/default/seed-3\n"), "{repeats}");
    assert!(
        repeats.ends_with("REPEATS\n") && repeats.contains("eval.csv: restarted table has no rows"),
        "{repeats}"
    );
}

/// A 3-run sweep (two arrays: the test cluster's MaxArraySize is 2) finishes and `analyze`
/// reads it; resubmitting submits nothing, a grown grid only its new run; a failing run is
/// reported failed with its log.
#[test]
fn slurm_sweep_runs_as_job_arrays_resubmits_only_unfinished_runs_and_reports_failures() {
    if !slurm_cluster() {
        return;
    }
    let d = tmp("slurm-sweep");
    let out = d.join("runs");
    let small = SMALL.replace("steps = 1200", "steps = 400");
    let p = write(&d, "sl.toml", &(small.clone() + "\n[sweep]\n\"train.seed\" = [0, 1, 2]\n"));
    let (so, _) = slurm_submit(&p, &out, &[]);
    // The test cluster's MaxArraySize is 2: two arrays.
    let ids = so.split("job array(s) ").nth(1).and_then(|r| r.split(" (").next()).unwrap_or("");
    assert!(so.contains("submitted 3 run(s)") && ids.split(", ").count() == 2, "{so}");
    let exp = out.join("sl");
    let s = wait_status(&exp, 300, |s| s.contains("3 runs: 3 done"));
    assert_eq!(s.lines().filter(|l| l.starts_with("done")).count(), 3, "{s}");
    let o = bin().arg("analyze").arg(&exp).arg("--no-figure").output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).0.contains("3 runs aggregated"), "{}", text(&o).0);
    // Nothing left to do.
    let (so, _) = slurm_submit(&p, &out, &[]);
    assert!(so.contains("nothing to submit"), "{so}");
    // A grown grid: only its new run.
    let p4 = write(&d, "sl.toml", &(small.clone() + "\n[sweep]\n\"train.seed\" = [0, 1, 2, 3]\n"));
    let (so, _) = slurm_submit(&p4, &out, &[]);
    assert!(so.contains("submitted 1 run(s)") && so.contains("seed-0 (done)"), "{so}");
    // A run that diverges fails; the sweep's other runs are unaffected.
    let bad = d.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    let pb = write(&bad, "sl.toml", &small);
    slurm_submit(
        &pb,
        &out,
        &["--set", "agent.critic_lr=1e30", "--set", "agent.actor_lr=1e30", "--set", "output.variant=broken"],
    );
    let s = wait_status(&exp, 300, |s| s.contains("5 runs: 4 done, 1 failed"));
    let line = s.lines().find(|l| l.starts_with("failed")).unwrap();
    assert!(line.contains("broken") && line.contains("non-finite") && line.contains("log: "), "{line}");
    let log = line.rsplit("log: ").next().unwrap().trim();
    assert!(std::fs::read_to_string(log).unwrap().contains("non-finite"), "{log}");
    // `sweep cancel`: the long run stops on Slurm's SIGTERM with a checkpoint, and `status`
    // says it is preempted and how to continue.
    let long = d.join("long");
    std::fs::create_dir_all(&long).unwrap();
    let pl = write(&long, "sl.toml", &SMALL.replace("steps = 1200", "steps = 10000000"));
    slurm_submit(&pl, &out, &["--set", "output.variant=long"]);
    let ld = exp.join("long/seed-3");
    wait_status(&exp, 120, |s| {
        s.lines().any(|l| l.starts_with("running") && l.contains("long"))
            && ld.join("provenance.json").exists()
    });
    let o = bin().args(["sweep", "cancel"]).arg(&exp).output().unwrap();
    assert!(o.status.success() && text(&o).0.contains("cancelled job array(s)"), "{}", text(&o).1);
    let s = wait_status(&exp, 120, |s| s.lines().any(|l| l.starts_with("preempted") && l.contains("long")));
    assert!(s.contains("stopped by SIGTERM") && s.contains("resubmit the sweep to continue"), "{s}");
    assert!(ld.join("checkpoint/run.bin").exists());
}

/// `scontrol requeue` of a running task: it checkpoints on SIGTERM, comes back, finishes, and its
/// eval table equals an uninterrupted run's byte for byte.
#[test]
fn slurm_requeued_task_resumes_and_matches_an_uninterrupted_run() {
    if !slurm_cluster() {
        return;
    }
    let d = tmp("slurm-requeue");
    let out = d.join("runs");
    // Long enough (≈ 10 s here) that the requeue lands while it trains.
    let body = SMALL
        .replace("steps = 1200", "steps = 60000")
        .replace("eval_every = 400", "eval_every = 6000")
        .replace("checkpoint_every = 600", "checkpoint_every = 12000");
    let p = write(&d, "rq.toml", &body);
    let (so, _) = slurm_submit(&p, &out, &[]);
    assert!(so.contains("submitted 1 run(s)"), "{so}");
    let exp = out.join("rq");
    let rd = exp.join("default/seed-3");
    let s = wait_status(&exp, 120, |s| s.starts_with("running") && rd.join("provenance.json").exists());
    let task = s.split_whitespace().nth(1).unwrap().to_string();
    let o = Command::new("scontrol").args(["requeue", &task]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    wait_status(&exp, 300, |s| s.starts_with("done"));
    let prov: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rd.join("provenance.json")).unwrap()).unwrap();
    assert_eq!(prov["segments"].as_array().unwrap().len(), 2, "{prov}");
    let log = std::fs::read_to_string(exp.join(".slurm/submit-0/logs/array-0/task-0.log")).unwrap();
    assert!(log.contains("stopped by SIGTERM") && log.contains("restart 1"), "{log}");
    // The same resolved manifest, uninterrupted, elsewhere.
    let runs = exp.join(".slurm/submit-0/runs");
    let m = std::fs::read_dir(&runs).unwrap().next().unwrap().unwrap().path();
    let o = run_manifest(bin(), &m, &d.join("ref"), &[]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert_eq!(
        std::fs::read(d.join("ref/rq/default/seed-3/eval.csv")).unwrap(),
        std::fs::read(rd.join("eval.csv")).unwrap()
    );
}

/// A time limit shorter than the run: the warning signal makes it checkpoint and requeue its
/// task, and it finishes over several allocations.
#[test]
fn slurm_time_limit_checkpoints_on_the_warning_requeues_and_finishes() {
    if !slurm_cluster() {
        return;
    }
    let d = tmp("slurm-limit");
    // A 2-minute task is warned 65–85 s in (Slurm may signal up to 60 s before the lead). The run
    // should train about 120 s, two allocations: its steps come from a short run of the same
    // manifest timed here (a fixed count took 130 s on one machine and 530 s on another). Other
    // tests' Slurm jobs can slow that short run more than the real one, which then ends before
    // its warning; it is then run again, sized from the rate it trained at under Slurm.
    let cal = 24_000;
    let t0 = std::time::Instant::now();
    let o = run_manifest(bin(), &write(&d, "cal.toml", &time_limit_body(cal)), &d.join("cal"), &[]);
    assert!(o.status.success(), "{}", text(&o).1);
    let rate = cal as f64 / t0.elapsed().as_secs_f64();
    // About 120 s of training at `rate`, in multiples of 4000 (the fractions above stay whole).
    let sized = |rate: f64| ((rate * 120.0 / 4000.0).ceil() as u64).max(10) * 4000;
    let mut steps = sized(rate);
    let mut basis = format!("{rate:.0} steps/s on the calibration run");
    for attempt in 0..4 {
        eprintln!("time-limit run {attempt}: {steps} steps ({basis})");
        let out = d.join(format!("runs-{attempt}"));
        let p = write(&d, "tl.toml", &time_limit_body(steps));
        let (so, _) = slurm_submit(&p, &out, &["--time", "2", "--signal-lead-s", "30"]);
        assert!(so.contains("submitted 1 run(s)"), "{so}");
        let exp = out.join("tl");
        wait_status(&exp, 900, |s| s.starts_with("done"));
        let rd = exp.join("default/seed-3");
        let prov: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(rd.join("provenance.json")).unwrap()).unwrap();
        let segments = prov["segments"].as_array().unwrap().len();
        if segments == 1 {
            // Sized again from the rate it trained at under Slurm.
            let slurm_rate = prov["segments"][0]["median_steps_per_s"].as_f64().unwrap_or(0.0);
            eprintln!(
                "it trained in one allocation ({slurm_rate:.0} steps/s), before Slurm's warning: again"
            );
            steps = (2 * steps).max(sized(slurm_rate));
            basis = format!("{slurm_rate:.0} steps/s under Slurm, or twice the last run");
            continue;
        }
        let log = std::fs::read_to_string(exp.join(".slurm/submit-0/logs/array-0/task-0.log")).unwrap();
        assert!(log.contains("stopped by SIGUSR1") && log.contains("its Slurm task is requeued"), "{log}");
        // Every segment but the last ended on the warning, at a checkpoint.
        assert_eq!(log.matches("stopped by SIGUSR1").count(), segments - 1, "{log}\n{prov}");
        let csv = std::fs::read_to_string(rd.join("eval.csv")).unwrap();
        assert_eq!(csv.lines().filter(|l| l.starts_with(&format!("{steps},"))).count(), 6, "{csv}");
        return;
    }
    panic!("four runs, each longer than the one before, trained in one allocation");
}

/// Bad Slurm settings are refused before anything is submitted, with the key named.
#[test]
fn slurm_settings_are_checked_before_submitting() {
    let d = tmp("slurm-bad");
    let p = write(&d, "s.toml", &(SMALL.to_string() + "\n[slurm]\ntime = \"1h\"\n"));
    let o = bin().arg("sweep").arg(&p).args(["--backend", "slurm"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
    assert!(text(&o).1.contains("slurm.time") && text(&o).1.contains("HH:MM:SS"), "{}", text(&o).1);
    let o = bin()
        .arg("sweep")
        .arg(&p)
        .args(["--backend", "slurm", "--set", "slurm.time=\"2:00:00\"", "--mem", "4GB"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
    assert!(text(&o).1.contains("slurm.mem"), "{}", text(&o).1);
    let o = bin().arg("sweep").arg(&p).args(["--partition", "cpu"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
    assert!(text(&o).1.contains("--backend slurm"), "{}", text(&o).1);
    assert!(!d.join("runs").exists(), "nothing was written");
}
