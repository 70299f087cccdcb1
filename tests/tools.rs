//! The tools that read a run or a world: `repr score`, `repr fit`, `trace`, `perturb`, `theory`, `bench`, `noise-probe`.

mod common;

#[allow(unused_imports)]
use common::*;
#[allow(unused_imports)]
use std::path::{Path, PathBuf};
#[allow(unused_imports)]
use std::process::{Command, Output};

#[test]
fn repr_score_reads_a_finished_run() {
    let d = tmp("score");
    assert!(run_small(&d, &[]).status.success());
    let o = bin()
        .args(["repr", "score"])
        .arg(run_dir(&d))
        .args(["--episodes", "2", "--pairs", "300", "--plot"])
        .arg(d.join("score.png"))
        .arg("--table")
        .arg(d.join("scored"))
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let get = |k: &str| score_value(&out, k);
    // It says which checkpoint it scored, and draws that checkpoint's Figure 2 panel.
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run_dir(&d).join("checkpoint/meta.json")).unwrap()).unwrap();
    assert_eq!(get("step ") as u64, meta["step"].as_u64().unwrap(), "{out}");
    let png = std::fs::read(d.join("score.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(png.len() > 2000, "a real picture, {} bytes", png.len());
    assert!(out.contains("score.png"), "{out}");
    // The table holds every scored state; xy's f(s) is the position itself, row for row.
    let table = std::fs::read_to_string(d.join("scored.csv")).unwrap();
    let mut lines = table.lines();
    assert_eq!(lines.next(), Some("episode,eval_goal,t,x,y,e0,e1"), "{table}");
    // episode,"(gx,gy)",t,x,y,e0,e1: the goal is quoted (it holds a comma).
    let rows: Vec<(&str, Vec<&str>)> = lines
        .map(|l| {
            let (head, rest) = l.split_once("\",").unwrap_or_else(|| panic!("{l}"));
            (head, rest.split(',').collect())
        })
        .collect();
    assert_eq!(rows.len() as f64, get("states "), "{out}");
    assert!(rows.iter().all(|(_, r)| r.len() == 5 && r[1] == r[3] && r[2] == r[4]), "e0,e1 = x,y: {table}");
    assert!(rows.iter().any(|(h, r)| h.ends_with("\"(0,8)") && r[0] == "0"), "{table}");
    assert!(d.join("scored.parquet").exists());
    // xy is the position itself: the affine fit is exact, and its distances follow the maze's
    // shortest paths (0.59 here, on the few cells two short episodes visit).
    assert!(get("affine_r2 ") > 0.999, "{out}");
    assert!(out.contains("f_per_xy_unit 1.0000 1.0000"), "x,y is its own scale: {out}");
    // f = (x, y) moves by exactly the std of x (of y) when x (y) moves by it, and for nothing else.
    let sens: Vec<(&str, f64, f64)> = out
        .lines()
        .filter_map(|l| {
            let w: Vec<&str> = l.strip_prefix("sensitivity ")?.split_whitespace().collect();
            Some((w[0], w[1].parse().ok()?, w.get(3)?.trim_end_matches(')').parse().ok()?))
        })
        .collect();
    assert!(sens.len() >= 4, "{out}");
    let mut top: Vec<&str> = sens[..2].iter().map(|s| s.0).collect();
    top.sort();
    assert_eq!(top, ["x", "y"], "{out}");
    assert!(sens[..2].iter().all(|s| s.2 > 0.0 && (s.1 - s.2).abs() < 1e-3 * s.2), "{out}");
    assert!(sens[2..].iter().all(|s| s.1 == 0.0), "{out}");
    let rho = get("geodesic_spearman ");
    assert!(rho > 0.45 && rho <= 1.0, "{out}");
    // A random f (norl after 50 updates) fails both thresholds (R² −1.0, ρ 0.19 here).
    let o = run_small(
        &d,
        &[
            "--set",
            "representation.name=norl",
            "--set",
            "output.variant=norl",
            "--set",
            "train.steps=300",
            "--set",
            "agent.warmup_steps=250",
        ],
    );
    assert!(o.status.success(), "{}", text(&o).1);
    let o = bin()
        .args(["repr", "score"])
        .arg(d.join("runs/small/norl/seed-3"))
        .args(["--episodes", "2", "--pairs", "300"])
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let get = |k: &str| score_value(&out, k);
    assert!(get("affine_r2 ") < 0.999 && get("geodesic_spearman ") < 0.45, "a random f passes: {out}");
    let o = bin().args(["repr", "score"]).arg(d.join("nowhere")).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("not a run directory"));
}

/// `goalspace trace RUN`: per meta period of deterministic episodes toward the headline goal, the
/// subgoal's target in maze units (x,y: f is x,y itself, so the map is exact), how far the agent
/// was asked to go and how far it moved; the table's columns agree with each other; for the ant,
/// whether it is upside down.
#[test]
fn trace_shows_what_the_high_level_asks() {
    let d = tmp("trace");
    assert!(run_small(&d, &[]).status.success());
    let (png, stem) = (d.join("trace.png"), d.join("trace"));
    let o = bin()
        .arg("trace")
        .arg(run_dir(&d))
        .args(["--episodes", "2", "--plot", png.to_str().unwrap(), "--table", stem.to_str().unwrap()])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("2 episodes toward (0,8), meta period 10"), "{so}");
    assert!(so.contains("affine R² 1.0000"), "x,y maps onto itself: {so}");
    assert!(!so.contains("upside_down"), "the point has no orientation: {so}");
    // The goal transition keeps a period's target fixed: the drift is rounding.
    let drift = score_value(&so, "target_drift ");
    assert!(drift < 1e-4, "{so}");
    // Random actions move the point from its start (the probe of a still agent's ends).
    let line = so.lines().find(|l| l.starts_with("mobility ")).unwrap_or_else(|| panic!("{so}"));
    let from_start: f64 =
        line.split(" from the first start").next().unwrap().rsplit(' ').next().unwrap().parse().unwrap();
    assert!(from_start > 0.5, "{line}");
    let csv = std::fs::read_to_string(stem.with_extension("csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        head,
        [
            "episode",
            "t",
            "x",
            "y",
            "target_x",
            "target_y",
            "end_x",
            "end_y",
            "asked",
            "missed_by",
            "in_wall",
            "moved",
            "at_bound",
            "line_blocked"
        ]
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let periods = score_value(&so, "periods ") as usize;
    assert_eq!(rows.len(), periods, "{so}");
    let v = |r: &Vec<&str>, i: usize| r[i].parse::<f64>().unwrap();
    for r in &rows {
        assert_eq!(v(r, 1) as usize % 10, 0, "periods start every 10 steps: {r:?}");
        let asked = (v(r, 4) - v(r, 2)).hypot(v(r, 5) - v(r, 3));
        let missed = (v(r, 4) - v(r, 6)).hypot(v(r, 5) - v(r, 7));
        let moved = (v(r, 6) - v(r, 2)).hypot(v(r, 7) - v(r, 3));
        assert!((asked - v(r, 8)).abs() < 1e-3 && (missed - v(r, 9)).abs() < 1e-3, "{r:?}");
        assert!((moved - v(r, 11)).abs() < 1e-3, "{r:?}");
        // Beyond the maze's outer wall (the ⊃ maze spans −6..14 here) is never free.
        if v(r, 4).abs() > 20.0 || v(r, 5).abs() > 20.0 {
            assert_eq!(r[10], "true", "{r:?}");
        }
        // A target in a wall is behind one too.
        assert!(r[10] != "true" || r[13] == "true", "{r:?}");
    }
    let blocked = rows.iter().filter(|r| r[13] == "true").count();
    let blocked_still = rows.iter().filter(|r| r[13] == "true" && v(r, 11) < 0.1).count();
    let still = rows.iter().filter(|r| v(r, 11) < 0.1).count();
    assert!(
        so.contains(&format!(
            "line_blocked {blocked} of {} targets, {blocked_still} of the {still} still periods",
            rows.len()
        )),
        "{so}"
    );
    // The first period starts at the start cell: a target straight above it behind the inner
    // wall (x in −2..6, y in 2..6) is blocked, one down the corridor to (8,0) is not.
    for r in rows.iter().filter(|r| v(r, 2).abs() < 1.0 && v(r, 3).abs() < 1.0) {
        if v(r, 4).abs() < 1.0 && v(r, 5) > 7.0 && v(r, 5) < 9.0 {
            assert_eq!(r[13], "true", "{r:?}");
        }
        if v(r, 5).abs() < 0.5 && v(r, 4) > 1.0 && v(r, 4) < 9.0 {
            assert_eq!(r[13], "false", "{r:?}");
        }
    }
    assert!(rows.iter().all(|r| ["0", "1"].contains(&r[0])), "two episodes");
    // xy's goals are bounded by ±10 (reference §2): no target is farther than 10√2 from its start.
    assert!(rows.iter().all(|r| v(r, 8) <= 10.0 * 2f64.sqrt() + 1e-3), "a goal beyond the action bound");
    let bound = rows.iter().filter(|r| r[12] == "true").count();
    assert_eq!(bound, score_value(&so, "at_bound ") as usize, "{so}");
    let mean = rows.iter().map(|r| v(r, 8)).sum::<f64>() / rows.len() as f64;
    assert!((mean - score_value(&so, "asked ")).abs() < 1e-3, "{so}");
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    // A goal of the wrong size is refused with what the env's goals are.
    let o = bin().arg("trace").arg(run_dir(&d)).args(["--goal", "1,2,3"]).output().unwrap();
    assert!(!o.status.success() && text(&o).1.contains("--goal has 3 values"), "{}", text(&o).1);
    // The same policy in a changed env: named in a last line; the same env gives the same trace,
    // another (the reset noise) another; only env settings may change.
    let tr = |sets: &[&str]| {
        let mut c = bin();
        c.arg("trace").arg(run_dir(&d)).args(["--episodes", "2"]);
        for s in sets {
            c.args(["--set", s]);
        }
        let o = c.output().unwrap();
        (o.status.success(), text(&o).0, text(&o).1)
    };
    let same = tr(&["env.reset_pos_noise=0.1"]);
    assert!(
        same.0 && same.1.ends_with("env changed from the run's: env.reset_pos_noise=0.1\n"),
        "{}",
        same.1
    );
    let final_line = |s: &str| s.lines().find(|l| l.starts_with("final distance")).unwrap().to_string();
    assert_eq!(final_line(&same.1), final_line(&so), "the run's own value changes nothing");
    let moved = tr(&["env.reset_pos_noise=1.5"]);
    assert!(moved.0 && final_line(&moved.1) != final_line(&so), "{}", moved.1);
    for bad in ["agent.batch_size=8", "env.name=ant_maze"] {
        let (ok, _, err) = tr(&[bad]);
        assert!(!ok && err.contains("trace changes env settings only"), "{err}");
    }
    let (ok, _, err) = tr(&["env.wall_push_out=9"]);
    assert!(!ok && err.contains("wall_push_out"), "{err}");
    // The ant: its orientation is in the observation, so upside-down periods are counted.
    let body = SMALL.replace("name = \"point_maze\"", "name = \"ant_maze\"");
    let o = run_400(&d, &write(&d, "ant.toml", &body));
    assert!(o.status.success(), "{}", text(&o).1);
    let o = bin()
        .arg("trace")
        .arg(d.join("runs/ant/default/seed-3"))
        .args(["--episodes", "1", "--table", stem.to_str().unwrap()])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("toward (0,16)") && so.contains("upside_down "), "{so}");
    // Where each episode ends, how near a wall (the ant's start cell is 8 wide: at most 4).
    let ep0 = so.lines().find(|l| l.starts_with("episode 0: ends at (")).unwrap_or_else(|| panic!("{so}"));
    let before = ep0.split(" from a wall").next().unwrap();
    let w: f32 = before.rsplit(", ").next().unwrap().parse().unwrap_or_else(|_| panic!("{ep0}"));
    assert!((0.0..=4.0).contains(&w), "{so}");
    let csv = std::fs::read_to_string(stem.with_extension("csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",moved,at_bound,line_blocked,upside_down"), "{csv}");
    assert!(!so.contains("blocks_moved"), "Ant Maze has no movable block: {so}");
    // Ant Push: where its movable block starts (the cell (0,8), reference §1.3) and whether an
    // episode moved it; a 400-step ant does not reach it.
    let body = SMALL.replace("name = \"point_maze\"", "name = \"ant_push\"");
    let o = run_400(&d, &write(&d, "push.toml", &body));
    assert!(o.status.success(), "{}", text(&o).1);
    let o = bin()
        .arg("trace")
        .arg(d.join("runs/push/default/seed-3"))
        .args(["--episodes", "1"])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("toward (0,19)"), "{so}");
    let line = so.lines().find(|l| l.starts_with("blocks_moved ")).unwrap_or_else(|| panic!("{so}"));
    assert!(
        line.starts_with("blocks_moved 0 of 1 episodes") && line.ends_with("at the start: (0.0,8.0))"),
        "{so}"
    );
    assert!(!so.contains("block 0 ("), "{so}");
}

#[test]
fn repr_fit_learns_offline_and_writes_f_and_the_embedding_table() {
    let d = tmp("fit");
    // A short trained run supplies the low level for the random high-level behaviour.
    let o = run_small(&d, &[]);
    assert!(o.status.success(), "{}", text(&o).1);
    let run = run_dir(&d);
    let p = write(
        &d,
        "fit.toml",
        &SMALL.replace("name = \"xy\"", "name = \"norl\"\nf_hidden = [32, 32]\nphi_hidden = [32, 32]"),
    );
    let out = d.join("fit-out");
    let o = bin()
        .args(["repr", "fit"])
        .arg(&p)
        .args([
            "--behaviour",
            "random-high",
            "--episodes",
            "6",
            "--updates",
            "300",
            "--eval-episodes",
            "4",
            "--from",
        ])
        .arg(&run)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("affine_r2") && so.contains("geodesic_spearman") && so.contains("repr_loss"), "{so}");
    for f in ["representation.bin", "embedding.parquet", "embedding.csv", "embedding.png", "fit_metrics.csv"]
    {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // The schedule that made f is saved beside it.
    let fit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["behaviour"], "RandomHigh", "{fit}");
    assert_eq!(
        (fit["episodes"].as_u64(), fit["updates"].as_u64(), fit["batch"].as_u64()),
        (Some(6), Some(300), Some(100))
    );
    assert_eq!((fit["seed"].as_u64(), fit["meta_period"].as_u64()), (Some(0), Some(10)), "{fit}");
    assert_eq!(fit["representation_settings"]["f_hidden"], serde_json::json!([32, 32]), "{fit}");
    assert!(fit["from"].as_str().unwrap().ends_with("seed-3"), "{fit}");
    let emb = std::fs::read_to_string(out.join("embedding.csv")).unwrap();
    assert_eq!(emb.lines().next().unwrap(), "episode,t,x,y,e0,e1");
    // 4 held-out episodes of 101 states (100 steps).
    assert_eq!(emb.lines().count(), 1 + 4 * 101);
    let fm = std::fs::read_to_string(out.join("fit_metrics.csv")).unwrap();
    assert_eq!(fm.lines().count(), 1 + 3, "{fm}");
    // Without --updates a fit gets one update per collected state (2 episodes of 100 steps).
    let out2 = d.join("fit-default");
    let o = bin()
        .args(["repr", "fit"])
        .arg(&p)
        .args(["--episodes", "2", "--eval-episodes", "1", "--out"])
        .arg(&out2)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let fit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["updates"].as_u64(), Some(200), "{fit}");
    // --representation-from scores a run's own learner on the same data, untrained further:
    // the run's xy oracle gives R² = 1.
    let o = bin()
        .args(["repr", "fit"])
        .arg(&p)
        .args(["--behaviour", "random-high", "--episodes", "3", "--eval-episodes", "4", "--from"])
        .arg(&run)
        .arg("--representation-from")
        .arg(&run)
        .arg("--out")
        .arg(d.join("fit-from"))
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    let r2 = so.lines().find(|l| l.starts_with("affine_r2")).expect(&so);
    assert!(r2.contains("1.000"), "{so}");
    // A behaviour that needs a run says so; a run of another env is refused.
    let o = bin().args(["repr", "fit"]).arg(&p).args(["--behaviour", "policy"]).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("needs --from"), "{}", text(&o).1);
    let ant = write(&d, "ant.toml", &SMALL.replace("name = \"point_maze\"", "name = \"ant_maze\""));
    let o = bin()
        .args(["repr", "fit"])
        .arg(&ant)
        .args(["--behaviour", "policy", "--from"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        text(&o).1.contains("was trained on point_maze") && text(&o).1.contains("another env"),
        "{}",
        text(&o).1
    );
}

#[test]
fn repr_panels_draws_figure_2_from_fits_of_the_same_experience() {
    let d = tmp("panels");
    let o = run_small(&d, &[]);
    assert!(o.status.success(), "{}", text(&o).1);
    let run = run_dir(&d);
    let p = write(&d, "fit.toml", SMALL);
    // Each method fitted on the trained policy's experience, held-out episodes toward (0,8).
    let fit = |name: &str, seed: &str, images: bool, goal: &str| {
        let out = d.join(format!("fit-{name}-{images}-{seed}"));
        let o = bin()
            .args(["repr", "fit"])
            .arg(&p)
            .args(["--behaviour", "policy", "--episodes", "3", "--updates", "50", "--eval-episodes", "2"])
            .args(["--seed", seed, "--held-out-goal", goal, "--set"])
            .arg(format!("representation.name={name}"))
            .args(["--set", &format!("env.images={images}"), "--from"])
            .arg(&run)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let (so, se) = text(&o);
        assert!(o.status.success(), "{so}\n{se}");
        out
    };
    let xy = fit("xy", "0", false, "0,8");
    let norl = fit("norl", "0", false, "0,8");
    let norl_img = fit("norl", "0", true, "0,8");
    let norl_1 = fit("norl", "1", false, "0,8");
    // The same experience whatever the learner and whether it sees images; another seed, other.
    let json = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("fit.json")).unwrap()).unwrap()
    };
    let (a, b, c, e) = (json(&xy), json(&norl), json(&norl_img), json(&norl_1));
    for k in ["data_fingerprint", "held_out_fingerprint"] {
        assert_eq!(a[k], b[k], "{k}");
        assert_eq!(a[k], c[k], "{k}");
        assert_ne!(a[k], e[k], "{k}");
    }
    assert_eq!(a["held_out_goal"], serde_json::json!([0.0, 8.0]), "{a}");
    // The x,y oracle is x,y itself: its affine R² is 1.
    assert!(a["affine_r2"].as_f64().unwrap() > 0.999, "{a}");
    let stem = d.join("fig/figure2");
    let o = bin()
        .args(["repr", "panels"])
        .args([&xy, &norl, &norl_img, &norl_1])
        .arg("--out")
        .arg(&stem)
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    // Three methods, norl with two seeds (its median over both), the walls drawn.
    assert!(so.lines().any(|l| l.starts_with("xy 1 1.0000")), "{so}");
    assert!(so.lines().any(|l| l.starts_with("norl 2 ")), "{so}");
    assert!(so.lines().any(|l| l.starts_with("norl (Images) 1 ")), "{so}");
    assert!(so.contains("held-out episode 0 (101 states)") && !so.contains("no walls"), "{so}");
    let rows = csv_rows(&stem.with_extension("csv"));
    assert_eq!(rows.len(), 3);
    let cell = |r: &Vec<(String, String)>, k: &str| r.iter().find(|(c, _)| c == k).unwrap().1.clone();
    assert_eq!(cell(&rows[1], "method"), "norl");
    assert_eq!(cell(&rows[1], "seeds"), "0 1");
    let each: Vec<f64> = cell(&rows[1], "affine_r2_each").split(' ').map(|v| v.parse().unwrap()).collect();
    let med: f64 = cell(&rows[1], "affine_r2_median").parse().unwrap();
    assert!((med - 0.5 * (each[0] + each[1])).abs() < 1e-3, "{rows:?}");
    assert!(std::fs::metadata(stem.with_extension("png")).unwrap().len() > 1000);
    let info = rrd_info(&stem.with_extension("rrd"));
    for e in [
        "maze/walls",
        "maze/trajectory",
        "panels/xy/embedding",
        "panels/norl/embedding",
        "panels/norl_images/embedding",
    ] {
        assert!(info.contains(e), "{e} not in\n{info}");
    }
    // Drawn fits of other experience are refused, as are a wrong episode and a fit dir without fit.json.
    let o = bin().args(["repr", "panels"]).args([&xy, &norl_1]).arg("--out").arg(&stem).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("other experience") && text(&o).1.contains("--seed"), "{}", text(&o).1);
    let o = bin()
        .args(["repr", "panels"])
        .arg(&xy)
        .args(["--episode", "7", "--out"])
        .arg(&stem)
        .output()
        .unwrap();
    assert!(!o.status.success() && text(&o).1.contains("--episode 7"), "{}", text(&o).1);
    let o = bin().args(["repr", "panels"]).arg(&run).arg("--out").arg(&stem).output().unwrap();
    assert!(!o.status.success() && text(&o).1.contains("fit.json"), "{}", text(&o).1);
    // --held-out-goal needs a policy and a goal of the task's size.
    let o = bin()
        .args(["repr", "fit"])
        .arg(&p)
        .args(["--held-out-goal", "0,8", "--episodes", "1"])
        .output()
        .unwrap();
    assert!(!o.status.success() && text(&o).1.contains("--behaviour policy"), "{}", text(&o).1);
    let o = bin()
        .args(["repr", "fit"])
        .arg(&p)
        .args(["--behaviour", "policy", "--held-out-goal", "0,8,1", "--from"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(!o.status.success() && text(&o).1.contains("2-D goals"), "{}", text(&o).1);
}

#[test]
fn perturb_measures_block_versus_ant_sensitivity() {
    let d = tmp("perturb");
    let body =
        SMALL.replace("name = \"point_maze\"", "name = \"ant_block\"").replace("steps = 1200", "steps = 400");
    let p = write(&d, "blk.toml", &body);
    let o = run_manifest(bin(), &p, &d.join("runs"), &["--set", "train.eval_every=400"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let run = d.join("runs/blk/default/seed-3");
    let o = bin().arg("perturb").arg(&run).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("sensitivity ratio (block / ant)"), "{so}");
    // Toward the headline goal unless --goal says otherwise; a goal of the wrong size is refused.
    assert!(so.lines().any(|l| l.starts_with("trajectory toward (")), "{so}");
    let o = bin()
        .arg("perturb")
        .arg(&run)
        .args(["--goal", "1,2,3", "--times", "1", "--grid", "2"])
        .output()
        .unwrap();
    assert!(!o.status.success() && text(&o).1.contains("--goal has 3 values"), "{}", text(&o).1);
    let o = bin()
        .arg("perturb")
        .arg(&run)
        .args(["--goal", "2,-1", "--times", "1", "--grid", "2"])
        .output()
        .unwrap();
    assert!(o.status.success() && text(&o).0.contains("trajectory toward (2,-1)"), "{}", text(&o).0);
    let o = bin().arg("perturb").arg(&run).output().unwrap();
    assert!(o.status.success());
    // f = the ant's x,y: moving the ant moves f, moving the block cannot, so the ratio is
    // finite and on the ant's side of 1 (exactly 0).
    let line = so.lines().find(|l| l.contains("sensitivity ratio (block / ant)")).unwrap();
    let ratio: f64 = line.rsplit(' ').next().unwrap().trim().parse().unwrap_or_else(|_| panic!("{line}"));
    assert!(ratio.is_finite() && ratio < 1.0 && ratio == 0.0, "{line}");
    let info = rrd_info(&run.join("perturb.rrd"));
    assert!(info.lines().any(|l| l.starts_with("/perturb/t0/ant\t") && l.contains("points 81")), "{info}");
    assert!(info.lines().any(|l| l.starts_with("/perturb/t0/block\t") && l.contains("points 81")), "{info}");
    let csv = std::fs::read_to_string(run.join("perturb.csv")).unwrap();
    // 4 times × 2 kinds × 81 offsets.
    assert_eq!(csv.lines().count(), 1 + 4 * 2 * 81);
    // A task without a block is refused with a reason.
    let o = run_small(&d, &["--set", "train.steps=400"]);
    assert!(o.status.success());
    let o = bin().arg("perturb").arg(run_dir(&d)).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("needs a Block task"), "{}", text(&o).1);
    // An Images variant hides the x,y that perturb moves: refused with the reason.
    let img = [
        "--set",
        "env.images=true",
        "--set",
        "train.steps=200",
        "--set",
        "train.eval_every=200",
        "--set",
        "agent.warmup_steps=100",
    ];
    let o = run_manifest(bin(), &p, &d.join("img"), &img);
    assert!(o.status.success(), "{}", text(&o).1);
    let o = bin().arg("perturb").arg(d.join("img/blk/default/seed-3")).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("Images variant"), "{}", text(&o).1);
}

/// `goalspace theory`: the paper's bound checked exactly on the grid ⊃ maze; the oracle has no
/// sub-optimality, a constant f loses the most, the bound holds for both; a bad map or name says
/// what is allowed.
#[test]
fn theory_checks_the_bound_on_a_grid_maze() {
    let o = bin().args(["theory", "--c", "1,5", "--representation", "xy,constant"]).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    assert!(so.contains("28 states, 5 actions, slip 0, R_max 1"), "{so}");
    let row = |name: &str, c: &str| -> Vec<String> {
        let l = so
            .lines()
            .map(|l| l.split_whitespace().map(String::from).collect::<Vec<_>>())
            .find(|t| t.len() > 2 && t[0] == name && t[1] == c);
        l.unwrap_or_else(|| panic!("{so}"))
    };
    // f, c, SubOpt, ε, ε*, C, bound, holds, ε (KL). With c = 1 the oracle's ε is 0; C = 2γ/(1−γ)².
    let (xy1, xy5, constant5) = (row("xy", "1"), row("xy", "5"), row("constant", "5"));
    assert_eq!((xy1[2].as_str(), xy1[3].as_str(), xy1[5].as_str()), ("0.0000", "0.0000", "180.0000"), "{so}");
    assert_eq!((xy5[2].as_str(), xy5[7].as_str()), ("0.0000", "yes"), "{so}");
    assert_eq!((constant5[2].as_str(), constant5[7].as_str()), ("10.0000", "yes"), "{so}");
    // A constant f: ε* = 1 (no goal steers), so the bound is C itself.
    assert_eq!((constant5[4].as_str(), constant5[5].as_str()), ("1.0000", constant5[6].as_str()), "{so}");
    // --slip: moves go astray, so even the oracle loses a little (Ψ seeks distance, not reward),
    // and the bound still holds.
    let o = bin().args(["theory", "--json", "--slip", "0.2", "--representation", "xy"]).output().unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o).0));
    let r = &v["rows"][0];
    assert_eq!((v["slip"].as_f64(), r["holds"].as_bool()), (Some(0.2), Some(true)), "{v}");
    let (subopt, eps) = (r["subopt"].as_f64().unwrap(), r["eps_opt"].as_f64().unwrap());
    assert!(subopt > 0.01 && eps > 0.0 && subopt <= r["bound"].as_f64().unwrap(), "{v}");
    let o = bin().args(["theory", "--slip", "2"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("slip probability is in [0, 1]"), "{}", text(&o).1);
    // --json: the same rows with V* and V^hier* per state.
    let o = bin().args(["theory", "--json", "--c", "5", "--representation", "constant"]).output().unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o).0));
    let r = &v["rows"][0];
    assert_eq!(
        (v["states"].as_u64(), r["c"].as_u64(), r["holds"].as_bool()),
        (Some(28), Some(5), Some(true))
    );
    assert!(
        (r["subopt"].as_f64().unwrap() - 10.0).abs() < 1e-6 && r["v_hier"].as_array().unwrap().len() == 28,
        "{v}"
    );
    let d = tmp("theory");
    // --plot: the Figure 2 panel of the corridor walk per row.
    let o = bin().args(["theory", "--representation", "xy", "--plot"]).arg(d.join("plots")).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let png = std::fs::read(d.join("plots/xy-c3.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG") && text(&o).0.contains("xy-c3.png"), "{}", text(&o).0);
    let map = write(&d, "bad.txt", "#####\n#G.x#\n#####\n");
    let o = bin().args(["theory", "--map"]).arg(&map).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("`x` is not a cell"), "{}", text(&o).1);
    let o = bin().args(["theory", "--representation", "nosuch"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let se = text(&o).1;
    assert!(se.contains("unknown representation `nosuch`") && se.contains("norl"), "{se}");
    let o = bin()
        .args(["theory", "--representation", "norl", "--updates", "1", "--repr-set", "nosuch=1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("unknown field `nosuch`, expected one of `variant`"), "{}", text(&o).1);
}

/// `bench` builds its plugins through the registry: every part of the agent's update is timed,
/// the representation's only when it learns, and an unknown agent is refused by name.
#[test]
fn bench_times_each_part_of_the_registered_agents_update() {
    let parts = |repr: &str| -> Vec<String> {
        let o = bin()
            .args(["bench", "--steps", "20", "--serial", "--json", "--representation", repr])
            .args(["--agent-set", "warmup_steps=300", "--agent-set", "hidden=[16,16]"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o).1);
        let v: serde_json::Value = serde_json::from_str(text(&o).0.trim()).unwrap();
        assert!(v["agent_steps_per_s"].as_f64().unwrap() > 0.0, "{v}");
        assert_eq!(v["threads"].as_u64(), Some(1), "{v}");
        v["parts_us"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                assert!(p["us"].as_f64().unwrap() > 0.0, "{v}");
                p["part"].as_str().unwrap().to_string()
            })
            .collect()
    };
    assert_eq!(parts("xy"), ["low-level TD3 update", "meta update + relabelling"]);
    assert_eq!(parts("norl"), ["low-level TD3 update", "representation update", "meta update + relabelling"]);
    // --profile: the budget's top-level components add up to the profiled step, and the
    // networks' passes are charged to the updates they run in.
    let o = bin()
        .args(["bench", "--steps", "30", "--serial", "--json", "--profile", "--representation", "norl"])
        .args(["--agent-set", "warmup_steps=300", "--agent-set", "hidden=[16,16]"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let v: serde_json::Value = serde_json::from_str(text(&o).0.trim()).unwrap();
    let rows = v["budget_us_per_step"].as_array().unwrap();
    let row =
        |name: &str| rows.iter().find(|r| r["component"] == name).unwrap_or_else(|| panic!("{name}: {v}"));
    let wall = row("full step (wall)")["total"].as_f64().unwrap();
    let top: f64 = rows
        .iter()
        .filter(|r| !["full step (wall)", "relabelling"].contains(&r["component"].as_str().unwrap()))
        .map(|r| r["total"].as_f64().unwrap())
        .sum();
    assert!((top - wall).abs() < 0.02 * wall, "components {top} µs against the step's {wall} µs: {v}");
    for (c, op) in [
        ("low-level update", "forward"),
        ("low-level update", "adam"),
        ("representation update", "backward"),
        ("relabelling", "forward"),
    ] {
        assert!(row(c)[op].as_f64().unwrap() > 0.0, "{c} {op}: {v}");
    }
    let o = bin().args(["bench", "--steps", "5", "--agent", "nope"]).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("hiro"), "{}", text(&o).1);
    // `--set` as `run` takes it, for the agent's and the learner's settings.
    let o = bin()
        .args([
            "bench",
            "--steps",
            "5",
            "--serial",
            "--set",
            "agent.precision=bf16",
            "--set",
            "agent.warmup_steps=300",
        ])
        .args(["--set", "agent.hidden=[16,16]", "--set", "representation.goal_range=5"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).0.contains(r#"hiro ["precision=bf16", "warmup_steps=300""#), "{}", text(&o).0);
    let o = bin().args(["bench", "--steps", "5", "--set", "train.steps=3"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("agent.KEY=VALUE or representation.KEY=VALUE"), "{}", text(&o).1);
}

/// `goalspace noise-probe`: without noise the settled ant stays put, with σ = 10 torques it moves;
/// a bad sd or env setting says what is wrong.
#[test]
fn noise_probe_measures_how_far_action_noise_moves_the_ant() {
    let o = bin()
        .args(["noise-probe", "ant_maze", "--sd", "0,10", "--trials", "2", "--json"])
        .args(["--set", "reset_pos_noise=0", "--set", "reset_vel_noise=0"])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    let v: serde_json::Value = serde_json::from_str(&so).unwrap_or_else(|e| panic!("{e}: {so}"));
    let row = |i: usize, k: &str| v["rows"][i][k].as_f64().unwrap();
    assert!(row(0, "after_10") < 0.005 && row(0, "after_100") < 0.05, "{v}");
    assert!(row(1, "after_10") > 0.05 && row(1, "after_100") > 0.2, "{v}");
    let o = bin().args(["noise-probe", "ant_maze", "--sd=-1"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("--sd"), "{}", text(&o).1);
    let o = bin().args(["noise-probe", "ant_maze", "--set", "contact_hz=-1"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("contact_hz"), "{}", text(&o).1);
}
