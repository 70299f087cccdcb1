//! Integration tests that drive the real binary on real manifests.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[test]
fn list_prints_kind_name_summary() {
    let o = bin().arg("list").output().unwrap();
    assert!(o.status.success());
    let (out, _) = text(&o);
    let lines: Vec<&str> = out.lines().collect();
    for want in [
        "env\tpoint_maze\t",
        "agent\thiro\t",
        "representation\txy\t",
        "representation\thiro_orig\t",
        "representation\twhole_obs\t",
        "representation\tnorl\t",
    ] {
        assert!(lines.iter().any(|l| l.starts_with(want)), "missing {want:?} in\n{out}");
    }
    assert!(lines.iter().all(|l| l.split('\t').count() == 3 && !l.split('\t').nth(2).unwrap().is_empty()));
}

#[test]
fn check_prints_the_resolved_manifest_with_defaults() {
    let o = bin().args(["check", "experiments/point_maze.toml"]).current_dir(root()).output().unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let t: toml::Table = toml::from_str(&out).expect("check prints TOML");
    assert_eq!(t["agent"]["batch_size"].as_integer(), Some(100));
    assert_eq!(t["agent"]["relabel_candidates"].as_integer(), Some(10));
    assert_eq!(t["agent"]["tau"].as_float(), Some(0.005));
    assert_eq!(t["env"]["success_threshold"].as_float(), Some(5.0));
    assert_eq!(t["output"]["experiment"].as_str(), Some("point_maze"));
    assert_eq!(t["train"]["eval_episodes"].as_integer(), Some(50));
}

fn check_err(body: &str, sets: &[&str]) -> (i32, String) {
    let d = tmp("err");
    let p = write(&d, "bad.toml", body);
    let mut c = bin();
    c.arg("check").arg(&p);
    for s in sets {
        c.args(["--set", s]);
    }
    let o = c.output().unwrap();
    (o.status.code().unwrap_or(-1), text(&o).1)
}

#[test]
fn unknown_key_is_named_with_its_file() {
    let (code, err) = check_err("[env]\nname = \"point_maze\"\nsucess_rule = \"any\"\n", &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("env.sucess_rule"), "{err}");
    assert!(err.contains("bad.toml"), "{err}");
    assert!(err.contains("success_rule"), "lists the allowed keys: {err}");
}

#[test]
fn unknown_plugin_lists_the_registered_ones() {
    let (code, err) = check_err("[env]\nname = \"point_maze\"\n[representation]\nname = \"nope\"\n", &[]);
    assert_eq!(code, 2);
    assert!(err.contains("representation.name"), "{err}");
    assert!(err.contains("xy") && err.contains("hiro_orig") && err.contains("whole_obs"), "{err}");
}

#[test]
fn wrong_type_and_impossible_values_name_the_key() {
    let (code, err) = check_err("[env]\nname = \"point_maze\"\n[train]\nsteps = \"many\"\n", &[]);
    assert_eq!(code, 2);
    assert!(err.contains("train.steps"), "{err}");
    let (code, err) = check_err("[env]\nname = \"point_maze\"\n[train]\nsteps = -5\n", &[]);
    assert_eq!(code, 2);
    assert!(err.contains("train.steps"), "{err}");
    // Every problem is reported, not just the first.
    let (code, err) = check_err("[env]\nname = \"point_maze\"\nscale = -1.0\n[agent]\ngamma = 2.0\n", &[]);
    assert_eq!(code, 2);
    assert!(err.contains("env.scale") && err.contains("agent.gamma"), "{err}");
    // A --set value names its source.
    let (code, err) = check_err("[env]\nname = \"point_maze\"\n", &["agent.batch_size=lots"]);
    assert_eq!(code, 2);
    assert!(err.contains("agent.batch_size") && err.contains("--set"), "{err}");
    let (code, err) = check_err("[env]\nname = \"point_maze\"\n[trian]\nsteps = 3\n", &[]);
    assert_eq!(code, 2);
    assert!(err.contains("trian"), "{err}");
}

#[test]
fn layering_file_then_environment_then_set() {
    let d = tmp("layers");
    let p = write(&d, "m.toml", "[env]\nname = \"point_maze\"\n[train]\nsteps = 10\nseed = 1\n");
    let get = |c: &mut Command| -> toml::Table {
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", text(&o).1);
        toml::from_str(&text(&o).0).unwrap()
    };
    let t = get(bin().arg("check").arg(&p));
    assert_eq!(t["train"]["steps"].as_integer(), Some(10));
    let t = get(bin().arg("check").arg(&p).env("GOALSPACE_TRAIN__STEPS", "20"));
    assert_eq!(t["train"]["steps"].as_integer(), Some(20));
    assert_eq!(t["train"]["seed"].as_integer(), Some(1));
    let t =
        get(bin().arg("check").arg(&p).env("GOALSPACE_TRAIN__STEPS", "20").args(["--set", "train.steps=30"]));
    assert_eq!(t["train"]["steps"].as_integer(), Some(30));
    let t = get(bin().arg("check").arg(&p).args([
        "--set",
        "agent.hidden=[64, 64]",
        "--set",
        "env.success_rule=any",
    ]));
    assert_eq!(t["agent"]["hidden"].as_array().unwrap().len(), 2);
    assert_eq!(t["env"]["success_rule"].as_str(), Some("any"));
}

#[test]
fn sweep_expands_to_the_cartesian_product() {
    let d = tmp("sweep");
    let p = write(
        &d,
        "s.toml",
        "[env]\nname = \"point_maze\"\n[sweep]\n\"train.seed\" = [0, 1, 2]\n\"agent.relabel\" = [\"hiro\", \"none\"]\n",
    );
    let o = bin().arg("check").arg(&p).output().unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("# sweep: 6 runs"), "{out}");
    assert!(out.contains("relabel=none/seed-2"), "{out}");
    // A bad value inside a sweep is caught by check.
    let p = write(
        &d,
        "s2.toml",
        "[env]\nname = \"point_maze\"\n[sweep]\n\"agent.relabel\" = [\"hiro\", \"fun\"]\n",
    );
    let o = bin().arg("check").arg(&p).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("agent.relabel"));
    // So is one that only building the run finds: an observation entry the env does not have.
    let p = write(
        &d,
        "s3.toml",
        "[env]\nname = \"point_maze\"\n[representation]\nname = \"norl\"\n[sweep]\n\"representation.hide\" = [[\"theta\"], [\"heading\"]]\n",
    );
    let o = bin().arg("check").arg(&p).output().unwrap();
    let err = text(&o).1;
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("run 1 (") && err.contains("`heading`") && err.contains("x, y, theta"), "{err}");
    assert!(!err.contains("run 0 ("), "{err}");
}

/// The commit label the tables write for a provenance segment.
fn commit_label(seg: &serde_json::Value) -> String {
    let c = seg["commit"].as_str().unwrap().to_string();
    if seg["dirty"].as_bool().unwrap() { c + "+dirty" } else { c }
}

#[test]
fn a_run_writes_every_promised_file_and_prints_the_table() {
    let d = tmp("files");
    let o = run_small(&d, &[]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let rd = run_dir(&d);
    for f in [
        "config.toml",
        "metrics.parquet",
        "metrics.csv",
        "eval.parquet",
        "eval.csv",
        "checkpoint/agent.bin",
        "checkpoint/representation.bin",
        "checkpoint/env.bin",
        "checkpoint/run.bin",
        "checkpoint/meta.json",
        "embedding.png",
        "provenance.json",
        "done",
    ] {
        assert!(rd.join(f).exists(), "missing {f}");
    }
    assert!(out.contains("evaluation at step 1200"), "{out}");
    // Provenance: one segment for one start, naming the code, the compiler and the machine.
    let prov: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rd.join("provenance.json")).unwrap()).unwrap();
    let segs = prov["segments"].as_array().unwrap();
    assert_eq!(segs.len(), 1, "{prov}");
    let seg = &segs[0];
    assert_eq!((seg["first_step"].as_u64(), seg["last_step"].as_u64()), (Some(0), Some(1200)), "{seg}");
    let commit = seg["commit"].as_str().unwrap();
    assert!(commit.len() == 40 || commit.starts_with("unknown"), "{seg}");
    assert!(seg["rustc"].as_str().unwrap().starts_with("rustc "), "{seg}");
    assert!(!seg["cpu"].as_str().unwrap().is_empty() && !seg["host"].as_str().unwrap().is_empty(), "{seg}");
    assert!(["avx512", "avx2", "scalar"].contains(&seg["kernel"].as_str().unwrap()), "{seg}");
    assert!(seg["median_steps_per_s"].as_f64().unwrap() > 0.0, "{seg}");
    assert!(seg["dirty"].is_boolean() && seg["started"].as_str().unwrap().ends_with('Z'), "{seg}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rd.join("checkpoint/meta.json")).unwrap()).unwrap();
    assert_eq!(meta["format"].as_u64(), Some(2), "{meta}");
    assert_eq!(meta["kernel"], seg["kernel"], "{meta}");
    assert!(out.contains("embedding.png"), "{out}");
    let png = std::fs::read(rd.join("embedding.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(png.len() > 2000, "a real picture, {} bytes", png.len());
    for g in ["(8,0)", "(8,8)", "(0,8)"] {
        assert!(out.contains(g), "{out}");
    }
    // eval: 3 evaluations × 3 goals × 2 episodes.
    let csv = std::fs::read_to_string(rd.join("eval.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "step,eval_goal,episode,success,final_distance,return,env,representation,variant,repr_variant,seed,commit"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 18);
    // A table copied out of its run directory still says what it is and which code made it.
    assert!(
        rows.iter().all(|r| r.contains(",point_maze,xy,default,\"\",3,") && r.ends_with(&commit_label(seg))),
        "{csv}"
    );
    let m = std::fs::read_to_string(rd.join("metrics.csv")).unwrap();
    let header = m.lines().next().unwrap();
    for col in ["step", "low/critic_loss", "low/actor_loss", "meta/critic_loss", "low/reward", "steps_per_s"]
    {
        assert!(header.split(',').any(|c| c == col), "metrics lacks {col}: {header}");
    }
    assert_eq!(m.lines().count(), 1 + 12);
    // The resolved config round-trips through check.
    let cfg: toml::Table = toml::from_str(&std::fs::read_to_string(rd.join("config.toml")).unwrap()).unwrap();
    assert_eq!(cfg["agent"]["batch_size"].as_integer(), Some(32));
    // A second run of a finished manifest is skipped, not redone.
    let o = run_small(&d, &[]);
    assert!(o.status.success());
    assert!(text(&o).0.contains("done already"));
    // Asked again with another setting, a finished run is refused by name, with or without
    // --resume, and its result stays as it was.
    for extra in [&["--set", "agent.batch_size=64"][..], &["--set", "agent.batch_size=64", "--resume"]] {
        let o = run_small(&d, extra);
        let (so, se) = text(&o);
        assert!(!o.status.success(), "{so}");
        assert!(se.contains("agent.batch_size: saved 32 → now 64") && se.contains("--overwrite"), "{se}");
    }
    assert_eq!(csv, std::fs::read_to_string(rd.join("eval.csv")).unwrap());
    let o = run_small(&d, &["--set", "train.steps=2400"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("--resume"), "{}", text(&o).1);
    // A run finished by a goalspace that lacked a setting (its config.toml does not name it)
    // is still shown, with a warning naming the setting.
    let cfg_path = rd.join("config.toml");
    let saved = std::fs::read_to_string(&cfg_path).unwrap();
    let older: String =
        saved.lines().filter(|l| !l.starts_with("critic_action")).map(|l| format!("{l}\n")).collect();
    std::fs::write(&cfg_path, older).unwrap();
    let o = run_small(&d, &[]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).0.contains("done already") && text(&o).1.contains("critic_action"), "{}", text(&o).1);
    // One whose missing setting ran under an old behaviour (point_maze without velocity_decay
    // kept vx, vy: 1.0, against today's default 0.82) differs by a default, not by the manifest:
    // refused, saying so and how to take it as it is; `sweep status` names the run's commit.
    let older: String =
        saved.lines().filter(|l| !l.starts_with("velocity_decay")).map(|l| format!("{l}\n")).collect();
    assert_ne!(older, saved);
    std::fs::write(&cfg_path, older).unwrap();
    let o = run_small(&d, &[]);
    let se = text(&o).1;
    assert!(!o.status.success());
    assert!(
        se.contains("env.velocity_decay: saved 1.0 → now 0.82")
            && se.contains("made by a goalspace without these settings")
            && se.contains("--set them to the saved values"),
        "{se}"
    );
    let o = run_small(&d, &["--set", "env.velocity_decay=1.0"]);
    assert!(o.status.success() && text(&o).0.contains("done already"), "{}", text(&o).1);
    let o = bin()
        .args(["sweep", "status"])
        .arg(d.join("small.toml"))
        .args(["--set", &format!("output.dir={}", d.join("runs").display())])
        .output()
        .unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{se}");
    assert!(
        so.contains("conflict")
            && so.contains(&format!("commit {}", &commit_label(seg)[..7]))
            && so.contains("that binary takes it as done"),
        "{so}"
    );
    std::fs::write(&cfg_path, saved).unwrap();
    // Starting over on an unfinished directory needs --resume or --overwrite.
    std::fs::remove_file(rd.join("done")).unwrap();
    let o = run_small(&d, &[]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("--resume"));
}

#[test]
fn same_seed_gives_a_bitwise_identical_eval_table() {
    let (a, b) = (tmp("det-a"), tmp("det-b"));
    assert!(run_small(&a, &[]).status.success());
    assert!(run_small(&b, &[]).status.success());
    let ea = std::fs::read(run_dir(&a).join("eval.parquet")).unwrap();
    let eb = std::fs::read(run_dir(&b).join("eval.parquet")).unwrap();
    assert_eq!(ea, eb);
    // The second thread (twin critics, relabelling) changes no number.
    let s = tmp("det-serial");
    assert!(run_small(&s, &["--set", "agent.parallel=false"]).status.success());
    assert_eq!(ea, std::fs::read(run_dir(&s).join("eval.parquet")).unwrap());
    // And a different seed gives a different one.
    let c = tmp("det-c");
    assert!(run_small(&c, &["--set", "train.seed=4"]).status.success());
    // (The results only: the identity columns name the seed.)
    let results = |p: PathBuf| -> Vec<String> {
        let t = std::fs::read_to_string(p).unwrap();
        t.lines().map(|l| l.split(',').take(6).collect::<Vec<_>>().join(",")).collect()
    };
    let ec = results(c.join("runs/small/default/seed-4/eval.csv"));
    assert_ne!(results(run_dir(&a).join("eval.csv")), ec);
    // The campaign's check that a run restarted after a lost machine repeats the lost one
    // (experiments/campaign_repeat_check.sh): the same seed repeats, another seed does not.
    let repeat = |x: PathBuf, y: PathBuf| {
        Command::new("bash")
            .arg(root().join("experiments/campaign_repeat_check.sh"))
            .arg(x)
            .arg(y)
            .output()
            .unwrap()
    };
    let o = repeat(run_dir(&a), run_dir(&b));
    let (so, se) = text(&o);
    assert!(o.status.success() && so.ends_with("REPEATS\n"), "{so}{se}");
    assert!(so.contains("metrics.csv: ") && so.contains("eval.csv: ") && so.contains(" equal ("), "{so}");
    assert!(so.starts_with("kernels: lost ") && !so.contains("(differ"), "{so}");
    let o = repeat(run_dir(&a), c.join("runs/small/default/seed-4"));
    let (so, se) = text(&o);
    assert!(!o.status.success() && so.ends_with("DIFFERS\n"), "{so}{se}");
    assert!(so.contains("first difference at row 2 ("), "{so}");
}

#[test]
fn crash_after_checkpoint_then_resume_matches_an_uninterrupted_run() {
    let (full, cut) = (tmp("full"), tmp("cut"));
    assert!(run_small(&full, &[]).status.success());
    let o = run_small(&cut, &["--crash-after-checkpoint"]);
    assert!(!o.status.success(), "the hook aborts the process");
    let rd = run_dir(&cut);
    assert!(rd.join("checkpoint/run.bin").exists());
    assert!(!rd.join("done").exists());
    // A checkpoint written on another matmul path resumes with a warning that says so.
    let meta_path = rd.join("checkpoint/meta.json");
    let meta = std::fs::read_to_string(&meta_path).unwrap();
    let kernel =
        serde_json::from_str::<serde_json::Value>(&meta).unwrap()["kernel"].as_str().unwrap().to_string();
    std::fs::write(&meta_path, meta.replace(&format!("\"{kernel}\""), "\"other-path\"")).unwrap();
    let o = run_small(&cut, &["--resume"]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).1.contains("written on the other-path matmul path"), "{}", text(&o).1);
    assert_eq!(
        std::fs::read(run_dir(&full).join("eval.parquet")).unwrap(),
        std::fs::read(rd.join("eval.parquet")).unwrap()
    );
    // Two starts, two provenance segments: the resume starts at the checkpoint's step.
    let prov: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rd.join("provenance.json")).unwrap()).unwrap();
    let segs = prov["segments"].as_array().unwrap();
    assert_eq!(segs.len(), 2, "{prov}");
    assert_eq!(segs[1]["first_step"].as_u64(), Some(600), "{prov}");
    assert_eq!(segs[1]["last_step"].as_u64(), Some(1200), "{prov}");
    // Resuming under other settings is refused.
    std::fs::remove_file(rd.join("done")).unwrap();
    let o = run_small(&cut, &["--resume", "--set", "agent.batch_size=16"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("config.toml"), "{}", text(&o).1);
    assert!(text(&o).1.contains("agent.batch_size: saved 32 → now 16"), "{}", text(&o).1);
    // Thread settings are not: they change no number.
    let o = run_small(&cut, &["--resume", "--set", "agent.parallel=false"]);
    assert!(o.status.success(), "{}", text(&o).1);
}

#[test]
fn resume_without_a_checkpoint_says_so() {
    let d = tmp("nock");
    let rd = run_dir(&d);
    std::fs::create_dir_all(&rd).unwrap();
    // A config.toml equal to what the manifest resolves to, but no checkpoint.
    let p = write(&d, "small.toml", SMALL);
    let o = bin()
        .arg("check")
        .arg(&p)
        .args(["--set", &format!("output.dir={}", d.join("runs").display())])
        .output()
        .unwrap();
    std::fs::write(rd.join("config.toml"), &o.stdout).unwrap();
    let o = run_small(&d, &["--resume"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("no checkpoint"), "{}", text(&o).1);
}

#[test]
fn quickstart_with_few_steps_writes_every_file() {
    let d = tmp("quick");
    let o = bin()
        .current_dir(root())
        .args(["run", "experiments/quickstart.toml", "--quiet"])
        .args(["--set", &format!("output.dir={}", d.display())])
        .args([
            "--set",
            "train.steps=3000",
            "--set",
            "train.eval_every=3000",
            "--set",
            "train.eval_episodes=1",
        ])
        .args(["--set", "agent.warmup_steps=2500"])
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("evaluation at step 3000"), "{out}");
    let rd = d.join("quickstart/default/seed-0");
    for f in [
        "config.toml",
        "metrics.parquet",
        "eval.parquet",
        "eval.csv",
        "metrics.csv",
        "checkpoint/agent.bin",
        "done",
    ] {
        assert!(rd.join(f).exists(), "missing {f}");
    }
}

#[test]
fn every_representation_trains_and_a_nan_stops_the_run_with_a_clear_error() {
    let all =
        ["xy", "hiro_orig", "whole_obs", "norl", "vae", "beta_vae", "cpc", "e2c", "e2e", "temporal_nce"];
    for (repr, images) in all.iter().flat_map(|r| [(r, false), (r, true)]) {
        let d = tmp(&format!("repr-{repr}-{images}"));
        let o = run_small(
            &d,
            &[
                "--set",
                &format!("representation.name={repr}"),
                "--set",
                &format!("env.images={images}"),
                "--set",
                "train.steps=400",
                "--set",
                "train.eval_every=400",
            ],
        );
        assert!(o.status.success(), "{repr} (images {images}): {}", text(&o).1);
        let cfg = std::fs::read_to_string(run_dir(&d).join("config.toml")).unwrap();
        assert!(cfg.contains(&format!("name = \"{repr}\"")));
        let metrics = std::fs::read_to_string(run_dir(&d).join("metrics.csv")).unwrap();
        let key = match *repr {
            "e2e" => Some("repr/grad_norm"),
            "e2c" => Some("repr/transition_kl"),
            "cpc" => Some("repr/accuracy"),
            "norl" | "vae" | "beta_vae" | "temporal_nce" => Some("repr/loss"),
            _ => None,
        };
        if let Some(k) = key {
            // The learner trains: its loss (or gradient) column has values, and they move.
            let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
            let col = header
                .iter()
                .position(|h| *h == k)
                .unwrap_or_else(|| panic!("{repr}: no {k} in metrics.csv"));
            let vals: Vec<f64> =
                metrics.lines().skip(1).filter_map(|l| l.split(',').nth(col)?.parse().ok()).collect();
            assert!(
                vals.len() >= 2 && vals.iter().all(|v| v.is_finite()),
                "{repr} (images {images}): {k} {vals:?}"
            );
            let (lo, hi) =
                vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
            assert!(
                hi - lo > 1e-4 * hi.abs().max(lo.abs()).max(1e-6),
                "{repr} (images {images}): {k} does not move: {vals:?}"
            );
        }
        // The run's own config.toml reads back (unset norl choices were once written as "").
        if !images && ["norl", "e2e", "cpc"].contains(repr) {
            let o =
                bin().args(["repr", "score"]).arg(run_dir(&d)).args(["--episodes", "1"]).output().unwrap();
            assert!(o.status.success() && text(&o).0.contains("affine_r2"), "{repr}: {}", text(&o).1);
        }
    }
    // The paper's norl: batch partition, weighted horizons and eq. 18 from segments.
    let d = tmp("norl-paper");
    let o = run_small(
        &d,
        &[
            "--set",
            "representation.name=norl",
            "--set",
            "representation.variant=paper",
            "--set",
            "train.steps=400",
        ],
    );
    assert!(o.status.success(), "{}", text(&o).1);
    let metrics = std::fs::read_to_string(run_dir(&d).join("metrics.csv")).unwrap();
    assert!(metrics.lines().count() > 2 && metrics.contains("low/reward"), "{metrics}");
    // e2e has no offline loss: `repr fit` says how to score it instead.
    let p = write(&tmp("e2e-fit"), "e2e.toml", &SMALL.replace("name = \"xy\"", "name = \"e2e\""));
    let o =
        bin().args(["repr", "fit"]).arg(&p).args(["--updates", "10", "--episodes", "2"]).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("--representation-from"), "{}", text(&o).1);
    // The meta period is the agent's alone: norl's segments take its length, and a learner's own
    // `meta_period` (as older config.toml files hold it) must agree with it.
    let p = write(&tmp("c-once"), "c.toml", &SMALL.replace("name = \"xy\"", "name = \"norl\""));
    let o = bin().arg("check").arg(&p).args(["--set", "agent.meta_period=5"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let t: toml::Table = toml::from_str(&text(&o).0).unwrap();
    assert_eq!(t["agent"]["meta_period"].as_integer(), Some(5));
    assert!(t["representation"].get("meta_period").is_none(), "{t}");
    let o = bin()
        .arg("check")
        .arg(&p)
        .args(["--set", "agent.meta_period=5", "--set", "representation.meta_period=10"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        text(&o).1.contains("representation.meta_period: is 10 but agent.meta_period is 5"),
        "{}",
        text(&o).1
    );
    // An absurd learning rate blows the critic up; the run stops and says where.
    let d = tmp("nan");
    let o = run_small(&d, &["--set", "agent.critic_lr=1e30", "--set", "agent.actor_lr=1e30"]);
    assert!(!o.status.success());
    let err = text(&o).1;
    assert!(err.contains("non-finite") && err.contains("training step"), "{err}");
    assert!(!run_dir(&d).join("done").exists());
}

/// The number after `key` in `repr score`'s output.
fn score_value(out: &str, key: &str) -> f64 {
    out.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no {key} in {out}"))
}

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

#[test]
fn describe_env_prints_the_spec_as_json() {
    let o = bin().args(["describe", "env", "ant_maze"]).output().unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["obs_dim"], 30);
    assert_eq!(v["action_dim"], 8);
    assert_eq!(v["action_high"][0], 30.0);
    assert_eq!(v["episode_len"], 500);
    assert_eq!(v["obs_names"][7], "hip_1");
    assert_eq!(v["eval_goals"], serde_json::json!([[16.0, 0.0], [16.0, 16.0], [0.0, 16.0]]));
    assert_eq!(v["success_rule"], "final");
    let o = bin().args(["describe", "env", "ant_push", "--set", "images=true"]).output().unwrap();
    let v: serde_json::Value = serde_json::from_str(&text(&o).0).unwrap();
    assert_eq!(v["obs_dim"], 105);
    assert_eq!(v["relative_goal"], true);
    assert_eq!(v["train_goal_low"], serde_json::json!([-16.0, -4.0]));
    // A wrong setting names the key and what is allowed.
    let o = bin().args(["describe", "env", "ant_fall", "--set", "imagez=true"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = text(&o).1;
    assert!(err.contains("env.imagez") && err.contains("images"), "{err}");
}

#[test]
fn render_env_writes_a_png() {
    let d = tmp("render");
    let out = d.join("push.png");
    let o = bin().args(["render", "env", "ant_push", "--steps", "30", "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    assert!(bytes.len() > 2000);
    // A trained run's policy.
    let o = run_small(&d, &["--set", "train.steps=400"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let out = d.join("run.png");
    let o = bin()
        .args(["render", "env", "point_maze", "--from"])
        .arg(run_dir(&d))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    assert_eq!(&std::fs::read(&out).unwrap()[1..4], b"PNG");
}

/// Train a manifest for 400 steps into `d/runs`, evaluating and checkpointing at the end.
fn run_400(d: &Path, manifest: &Path) -> Output {
    bin()
        .arg("run")
        .arg(manifest)
        .arg("--quiet")
        .args(["--set", &format!("output.dir={}", d.join("runs").display()), "--set", "train.steps=400"])
        .args(["--set", "train.eval_every=400", "--set", "train.checkpoint_every=400"])
        .output()
        .unwrap()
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
    let d: f32 = before.rsplit(", ").next().unwrap().parse().unwrap_or_else(|_| panic!("{ep0}"));
    assert!((0.0..=4.0).contains(&d), "{so}");
    let csv = std::fs::read_to_string(stem.with_extension("csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",moved,at_bound,line_blocked,upside_down"), "{csv}");
}

/// The ant trains through the whole pipeline, Images variant included (relative goals, 105-D
/// observations with x,y masked).
#[test]
fn hiro_trains_on_the_ant_maze_images_variant() {
    for repr in ["xy", "norl", "cpc", "e2c", "e2e", "vae"] {
        let d = tmp(&format!("ant-{repr}"));
        let body = SMALL
            .replace("name = \"point_maze\"", "name = \"ant_maze\"\nimages = true")
            .replace("name = \"xy\"", &format!("name = \"{repr}\""));
        let o = run_400(&d, &write(&d, "ant.toml", &body));
        let (out, err) = text(&o);
        assert!(o.status.success(), "{repr}: {out}\n{err}");
        let dir = d.join("runs/ant/default/seed-3");
        for f in ["eval.parquet", "metrics.csv", "embedding.png", "done"] {
            assert!(dir.join(f).exists(), "{repr}: {f} missing");
        }
        let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        assert!(csv.contains("low/subgoal_final_distance"), "{csv}");
    }
}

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

/// A synthetic run directory: config.toml, an eval table and (if `done`) the done marker.
fn synth_run(dir: &Path, seed: i64, evals: &[(u64, &str, usize, usize)], done: bool) {
    use goalspace_analysis::{Column, ColumnData, write_table};
    std::fs::create_dir_all(dir).unwrap();
    let cfg = format!(
        "[env]\nname = \"point_maze\"\nsuccess_rule = \"final\"\nsuccess_threshold = 5.0\nscale = 4.0\n\
         [representation]\nname = \"xy\"\n[train]\nseed = {seed}\n[output]\nvariant = \"default\"\n"
    );
    std::fs::write(dir.join("config.toml"), cfg).unwrap();
    let (mut step, mut goal, mut ep, mut succ, mut dist, mut ret) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for &(s, g, episodes, successes) in evals {
        for e in 0..episodes {
            step.push(s);
            goal.push(g.to_string());
            ep.push(e as u64);
            succ.push(e < successes);
            dist.push(Some(1.0));
            ret.push(Some(-1.0));
        }
    }
    write_table(
        &dir.join("eval"),
        vec![
            Column::new("step", ColumnData::U64(step)),
            Column::new("eval_goal", ColumnData::Str(goal)),
            Column::new("episode", ColumnData::U64(ep)),
            Column::new("success", ColumnData::Bool(succ)),
            Column::new("final_distance", ColumnData::F64(dist)),
            Column::new("return", ColumnData::F64(ret)),
        ],
    )
    .unwrap();
    if done {
        std::fs::write(dir.join("done"), "").unwrap();
    }
}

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

/// A run made before a setting existed (its config.toml lacks the key) resumes when the new
/// setting is at its default, and refuses when it is not.
#[test]
fn resume_accepts_a_run_from_before_a_new_setting_at_its_default() {
    let d = tmp("newkey");
    let o = run_small(&d, &[]);
    assert!(o.status.success(), "{}", text(&o).1);
    let cfg = run_dir(&d).join("config.toml");
    let old: String = std::fs::read_to_string(&cfg)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("images =") && !l.starts_with("view ="))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&cfg, old).unwrap();
    let o = run_small(&d, &["--resume", "--set", "env.images=true", "--set", "train.steps=1800"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("other settings"), "{}", text(&o).1);
    let o = run_small(&d, &["--resume", "--set", "train.steps=1800"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let csv = std::fs::read_to_string(run_dir(&d).join("eval.csv")).unwrap();
    assert!(csv.contains("\n1800,"), "{csv}");
    // A norl run whose config.toml has the old "" for its unset choices resumes as "auto".
    let d = tmp("oldauto");
    let norl = GOLDEN_NORL;
    let o = run_small(&d, &norl);
    assert!(o.status.success(), "{}", text(&o).1);
    let cfg = run_dir(&d).join("config.toml");
    let text_now = std::fs::read_to_string(&cfg).unwrap();
    assert!(text_now.contains("partition = \"auto\""), "{text_now}");
    // As written before `partition_targets` existed, too: the resume says it takes the default.
    let old = text_now.replace("\"auto\"", "\"\"").replace("partition_targets = true\n", "");
    std::fs::write(&cfg, old).unwrap();
    let o = run_small(&d, &[&norl[..], &["--resume", "--set", "train.steps=1800"]].concat());
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).1.contains("resuming with representation.partition_targets = true"), "{}", text(&o).1);
}

fn rrd_info(file: &Path) -> String {
    let o = bin().arg("rrd-info").arg(file).output().unwrap();
    let (so, se) = text(&o);
    assert!(o.status.success(), "{so}\n{se}");
    so
}

/// The .rrd is written while the run goes: a run that crashes right after its first checkpoint
/// (step 600, after the evaluation at 400) leaves a recording with the Figure 2 entities.
#[test]
fn rerun_recording_is_written_during_the_run_and_decodes() {
    let d = tmp("rrd");
    let o = run_small(&d, &["--crash-after-checkpoint"]);
    assert!(!o.status.success(), "the run should have aborted");
    let rrd = run_dir(&d).join("embeddings.rrd");
    assert!(rrd.exists(), "no embeddings.rrd after the crash");
    let info = rrd_info(&rrd);
    let line = |path: &str| {
        info.lines()
            .find(|l| l.starts_with(&format!("{path}\t")))
            .unwrap_or_else(|| panic!("{path} missing:\n{info}"))
    };
    // One evaluation (step 400): 100 states per goal as points, the agent along episode_step.
    for g in ["goal_8_0", "goal_8_8", "goal_0_8"] {
        let l = line(&format!("/embedding/{g}"));
        assert!(l.contains("points 100") && l.contains("step"), "{l}");
        let l = line(&format!("/maze/agent/{g}"));
        assert!(l.contains("episode_step") && l.contains("rows 100"), "{l}");
        assert!(line(&format!("/eval/success/{g}")).contains("rows 1"));
    }
    assert!(line("/maze/walls").contains("rows 1"));
    assert!(line("/train/steps_per_s").contains("step"));
    assert!(line("/low/critic_loss").contains("rows"));
    // Off writes nothing.
    let d2 = tmp("rrd-off");
    let o = run_small(&d2, &["--set", "output.rerun.mode=off", "--set", "train.steps=400"]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(
        !std::fs::read_dir(run_dir(&d2)).unwrap().any(|e| e
            .unwrap()
            .path()
            .extension()
            .is_some_and(|x| x == "rrd"))
    );
    // `view` without a viewer says how to get the matching one.
    let o = bin().arg("view").arg(run_dir(&d)).env("PATH", d.join("no-bin")).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o).1.contains("pip install rerun-sdk==0.36.3"), "{}", text(&o).1);
}

/// Connect mode reaches a gRPC server on loopback: the run opens an HTTP/2 connection to it.
#[test]
fn rerun_connect_mode_reaches_a_server_on_loopback() {
    use std::io::Read;
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let d = tmp("rrd-connect");
    let p = write(&d, "small.toml", SMALL);
    let mut child = bin()
        .arg("run")
        .arg(&p)
        .arg("--quiet")
        .args(["--set", &format!("output.dir={}", d.join("runs").display())])
        .args(["--set", "output.rerun.mode=connect"])
        .args(["--set", &format!("output.rerun.url=rerun+http://127.0.0.1:{port}/proxy")])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    listener.set_nonblocking(true).unwrap();
    let t0 = std::time::Instant::now();
    let mut stream = loop {
        match listener.accept() {
            Ok((s, _)) => break s,
            Err(_) if t0.elapsed().as_secs() < 60 => std::thread::sleep(std::time::Duration::from_millis(20)),
            Err(e) => {
                let _ = child.kill();
                panic!("no connection from the run: {e}");
            }
        }
    };
    stream.set_nonblocking(false).unwrap();
    stream.set_read_timeout(Some(std::time::Duration::from_secs(30))).unwrap();
    let mut buf = [0u8; 24];
    let r = stream.read_exact(&mut buf);
    let _ = child.kill();
    let _ = child.wait();
    r.unwrap();
    assert_eq!(&buf, b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n", "not an HTTP/2 (gRPC) client preface");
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

#[test]
fn a_meta_period_longer_than_an_episode_is_refused_with_both_numbers() {
    let d = tmp("metaperiod");
    let o = run_small(&d, &["--set", "agent.meta_period=150"]);
    let (_, se) = text(&o);
    assert!(!o.status.success());
    assert!(se.contains("agent.meta_period") && se.contains("150") && se.contains("100 steps"), "{se}");
    assert!(!run_dir(&d).join("done").exists());
}

#[test]
fn a_bad_auto_setting_names_what_is_allowed() {
    let (code, err) = check_err(
        "[env]\nname = \"point_maze\"\n[agent]\nname = \"hiro\"\nmeta_explore_std = \"fast\"\n",
        &[],
    );
    assert_ne!(code, 0, "{err}");
    assert!(err.contains("meta_explore_std") && err.contains("\"auto\"") && err.contains("fast"), "{err}");
    let (code, err) = check_err(
        "[env]\nname = \"point_maze\"\n[representation]\nname = \"norl\"\npartition = \"bach\"\n",
        &[],
    );
    assert_ne!(code, 0, "{err}");
    assert!(err.contains("partition") && err.contains("\"auto\"") && err.contains("batch"), "{err}");
    assert!(!err.contains("untagged"), "{err}");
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

/// The transfer experiment (the paper's Appendix): f from a finished norl run, frozen, trains
/// HIRO on the reflected maze; its parameters do not move (hash before and after) and the run
/// writes its tables. A trainable transfer moves them; another observation layout or learner is
/// refused with the reason.
#[test]
fn a_frozen_representation_from_another_run_trains_hiro_on_the_reflected_maze() {
    let d = tmp("transfer");
    let norl =
        ["--set", "representation.name=norl", "--set", "train.steps=600", "--set", "train.eval_every=600"];
    let o = run_small(&d, &norl);
    assert!(o.status.success(), "{}", text(&o).1);
    let src = run_dir(&d);
    let from = format!("representation.from_run={:?}", src.display().to_string());
    let mut args = norl.to_vec();
    args.extend([
        "--set",
        "env.maze=\"maze_reflected\"",
        "--set",
        &from,
        "--set",
        "representation.trainable=false",
    ]);
    args.extend(["--set", "output.variant=frozen"]);
    let o = run_small(&d, &args);
    assert!(o.status.success(), "{}", text(&o).1);
    let rd = d.join("runs/small/frozen/seed-3");
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rd.join("transfer.json")).unwrap()).unwrap();
    let loaded = t["hash_loaded"].as_str().unwrap();
    assert_eq!(t["source_step"].as_u64(), Some(600), "{t}");
    let at = t["hash_at"].as_array().unwrap();
    assert!(at.len() >= 2 && at.iter().all(|h| h["hash"] == loaded), "f moved while frozen: {t}");
    assert_eq!(t["trainable"], false);
    assert!(rd.join("eval.csv").exists() && rd.join("done").exists());
    let cfg = std::fs::read_to_string(rd.join("config.toml")).unwrap();
    assert!(cfg.contains("trainable = false") && cfg.contains("from_run = "), "{cfg}");
    // After the start, f lives in the run's own checkpoint: the run opens without its source.
    std::fs::rename(&src, d.join("moved")).unwrap();
    let o = bin().args(["repr", "score"]).arg(&rd).args(["--episodes", "1"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    std::fs::rename(d.join("moved"), &src).unwrap();
    // The same transfer, trainable: f moves on.
    let mut args = norl.to_vec();
    args.extend(["--set", "env.maze=\"maze_reflected\"", "--set", &from, "--set", "output.variant=tuned"]);
    let o = run_small(&d, &args);
    assert!(o.status.success(), "{}", text(&o).1);
    let t: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join("runs/small/tuned/seed-3/transfer.json")).unwrap(),
    )
    .unwrap();
    assert_ne!(t["hash_at"].as_array().unwrap().last().unwrap()["hash"], t["hash_loaded"], "{t}");
    // Another observation layout (the ant) or another learner is refused, saying why.
    let mut args = norl.to_vec();
    args.extend(["--set", "env.name=\"ant_maze\"", "--set", &from, "--set", "output.variant=ant"]);
    let o = run_small(&d, &args);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("observation layouts differ"), "{}", text(&o).1);
    let o = run_small(&d, &["--set", &from, "--set", "output.variant=xy"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("must be the same learner"), "{}", text(&o).1);
}

/// The campaign's committed fs (norl seeds 0 and 2 at 3M, experiments/evidence/transfer_source/)
/// stay transfer sources for HEAD's code: each loads into a frozen norl on the reflected maze with
/// the hash it had when the campaign's binary saved it, and stays there.
#[test]
fn the_committed_campaign_f_loads_as_a_transfer_source() {
    // FNV-1a of the saved learner, as each f's README records it.
    for (name, hash) in
        [("ant_maze-norl-seed0-3M", "206951f17bb206e0"), ("ant_maze-norl-seed2-3M", "14102cfc96598506")]
    {
        let d = tmp(&format!("committed-f-{name}"));
        let src = root().join("experiments/evidence/transfer_source").join(name);
        let body = format!(
            "[env]\nname = \"ant_maze_reflected\"\n[agent]\nname = \"hiro\"\n[representation]\nname = \"norl\"\n\
             from_run = {:?}\ntrainable = false\n[train]\nsteps = 200\nseed = 0\neval_every = 200\n\
             eval_episodes = 1\ncheckpoint_every = 200\nlog_every = 100\n",
            src.display().to_string()
        );
        let p = write(&d, "t.toml", &body);
        let o = run_manifest(bin(), &p, &d.join("runs"), &[]);
        assert!(o.status.success(), "{name}: {}", text(&o).1);
        let rd = d.join("runs/t/default/seed-0");
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(rd.join("transfer.json")).unwrap()).unwrap();
        assert_eq!(t["hash_loaded"], hash, "{name}: {t}");
        assert_eq!(t["source_step"].as_u64(), Some(3_000_000), "{name}: {t}");
        assert_eq!(t["source_commits"][0], "a8ac026da4b5e56efd1d6e8eca771438a1635b81", "{name}: {t}");
        assert!(t["hash_at"].as_array().unwrap().iter().all(|h| h["hash"] == hash), "{name}: {t}");
    }
}

/// A researcher's own binary (examples/custom_learner.rs): goalspace as a library with one more
/// learner registered; `list` names it and a manifest naming it trains and scores.
#[test]
fn a_custom_binary_with_one_more_plugin_runs_a_manifest_naming_it() {
    // `cargo test` builds the examples beside the test binaries: target/<profile>/examples/.
    let exe = std::env::current_exe().unwrap();
    let example = exe.parent().unwrap().parent().unwrap().join("examples").join("custom_learner");
    assert!(example.exists(), "{} not built", example.display());
    let o = Command::new(&example).arg("list").output().unwrap();
    assert!(text(&o).0.lines().any(|l| l.starts_with("representation\tscaled_xy\t")), "{}", text(&o).0);
    let d = tmp("custom");
    let p = write(&d, "custom.toml", &SMALL.replace("name = \"xy\"", "name = \"scaled_xy\"\nscale = 0.5"));
    let o = run_manifest(Command::new(&example), &p, &d.join("runs"), &["--set", "train.steps=400"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let rd = d.join("runs/custom/default/seed-3");
    assert!(rd.join("done").exists() && rd.join("eval.csv").exists());
    assert!(std::fs::read_to_string(rd.join("config.toml")).unwrap().contains("name = \"scaled_xy\""));
    // f = 0.5·(x, y) is affine in x, y: R² = 1.
    let o =
        Command::new(&example).args(["repr", "score"]).arg(&rd).args(["--episodes", "1"]).output().unwrap();
    assert!(o.status.success() && text(&o).0.contains("affine_r2 1.0000"), "{}", text(&o).0);
    // The stock binary does not know it, and says which learners it has.
    let o = bin().arg("check").arg(&p).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("scaled_xy") && text(&o).1.contains("norl"), "{}", text(&o).1);
    // A bad setting of the new plugin is named like a built-in's.
    let o = Command::new(&example)
        .arg("check")
        .arg(&p)
        .args(["--set", "representation.scale=0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("representation.scale"), "{}", text(&o).1);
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

/// `describe agent|representation NAME` and `describe env NAME --settings`: every setting of
/// every registered plugin, with its default (the section reads back as the plugin's defaults)
/// and a doc comment; choices list their allowed values.
#[test]
fn describe_prints_every_setting_of_every_plugin_with_its_default_and_doc() {
    let o = bin().arg("list").output().unwrap();
    let list = text(&o).0;
    let mut seen = 0;
    for line in list.lines() {
        let mut it = line.split('\t');
        let (kind, name) = (it.next().unwrap(), it.next().unwrap());
        let mut c = bin();
        c.args(["describe", kind, name]);
        if kind == "env" {
            c.arg("--settings");
        }
        let o = c.output().unwrap();
        let (out, err) = text(&o);
        assert!(o.status.success(), "{kind} {name}: {err}");
        assert!(!out.contains("(undocumented)"), "{kind} {name} has a setting without a doc comment:\n{out}");
        let t: toml::Table =
            toml::from_str(&out).unwrap_or_else(|e| panic!("{kind} {name}: not TOML: {e}\n{out}"));
        let section = t[kind].as_table().unwrap();
        assert_eq!(section["name"].as_str(), Some(name));
        // Each setting line follows its comment block.
        let lines: Vec<&str> = out.lines().collect();
        for (i, l) in lines.iter().enumerate().skip(4) {
            if l.contains(" = ") && !l.starts_with('#') {
                assert!(lines[i - 1].starts_with('#'), "{kind} {name}: `{l}` has no doc");
            }
        }
        // The printed section is the plugin's defaults: a manifest made of it resolves unchanged.
        let d = tmp(&format!("describe-{name}"));
        let mut manifest = out.clone();
        if kind != "env" {
            manifest = format!("[env]\nname = \"point_maze\"\n{out}");
        }
        if kind != "agent" {
            manifest += "\n[agent]\nname = \"hiro\"\n";
        }
        let p = write(&d, "m.toml", &manifest);
        let o = bin().arg("check").arg(&p).output().unwrap();
        assert!(o.status.success(), "{kind} {name}: {}", text(&o).1);
        let resolved: toml::Table = toml::from_str(&text(&o).0).unwrap();
        for (k, v) in section {
            assert_eq!(resolved[kind].get(k), Some(v), "{kind} {name}: {k}");
        }
        seen += 1;
    }
    assert!(seen >= 17, "{list}");
    let o = bin().args(["describe", "agent", "hiro"]).output().unwrap();
    let out = text(&o).0;
    assert!(
        out.contains("# allowed: \"input_and_hidden\", \"hidden\"\ncritic_action = \"input_and_hidden\""),
        "{out}"
    );
    let o = bin().args(["describe", "representation", "norl"]).output().unwrap();
    assert!(
        text(&o).0.contains("# allowed: \"auto\", \"memory\", \"batch\"\npartition = \"auto\""),
        "{}",
        text(&o).0
    );
    let o = bin().args(["describe", "agent", "nope"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("hiro"), "{}", text(&o).1);
}

/// One CSV table as rows of (column, cell), without the columns that may differ between
/// binaries and machines (throughput, the commit that wrote a row).
fn csv_rows(path: &Path) -> Vec<Vec<(String, String)>> {
    let split = |line: &str| {
        let (mut cells, mut cell, mut quoted) = (Vec::new(), String::new(), false);
        for ch in line.chars() {
            match ch {
                '"' => quoted = !quoted,
                ',' if !quoted => cells.push(std::mem::take(&mut cell)),
                c => cell.push(c),
            }
        }
        cells.push(cell);
        cells
    };
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = split(lines.next().unwrap());
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(split(l))
                .filter(|(k, _)| k != "steps_per_s" && k != "commit")
                .collect()
        })
        .collect()
}

fn assert_same_table(got: &Path, want: &Path) {
    let (g, w) = (csv_rows(got), csv_rows(want));
    assert_eq!(
        g.len(),
        w.len(),
        "{} has {} rows, {} has {}",
        got.display(),
        g.len(),
        want.display(),
        w.len()
    );
    for (i, (a, b)) in g.iter().zip(&w).enumerate() {
        assert_eq!(a, b, "row {} of {} differs from {}", i + 1, got.display(), want.display());
    }
}

const GOLDEN_NORL: [&str; 6] = [
    "--set",
    "representation.name=norl",
    "--set",
    "representation.f_hidden=[16]",
    "--set",
    "representation.phi_hidden=[16]",
];

/// The golden runs were made before point_maze's velocity_decay became MuJoCo's 0.82 (with 1)
/// and before its wall_push_out (with 0).
const GOLDEN_ENV: &[&str] = &["--set", "env.velocity_decay=1.0", "--set", "env.wall_push_out=0"];

/// The golden runs of this machine's matmul path (`tests/golden/<kernel>/<v>`); each path gives
/// its own bits by design, so each has its own set. None for a path without one (said on stderr).
fn golden_for(v: &str, kernel: &str) -> Option<PathBuf> {
    let d = root().join(format!("tests/golden/{kernel}/{v}"));
    if d.is_dir() {
        let meta = std::fs::read_to_string(d.join("run/checkpoint/meta.json")).unwrap();
        let made_on =
            serde_json::from_str::<serde_json::Value>(&meta).unwrap()["kernel"].as_str().unwrap().to_string();
        assert_eq!(made_on, kernel, "{}: made on another path", d.display());
        return Some(d);
    }
    eprintln!(
        "{v}: no golden runs for the matmul path {kernel} (tests/golden/make.sh makes them): bits not compared"
    );
    None
}

fn run_kernel(run: &Path) -> String {
    let prov: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("provenance.json")).unwrap()).unwrap();
    prov["segments"].as_array().unwrap().last().unwrap()["kernel"].as_str().unwrap().to_string()
}

/// A checkpoint written by an earlier goalspace (tests/golden/<kernel>/*/run, cut at step 600 by the
/// binary of its provenance.json) resumes with this one and finishes with the numbers that
/// binary gave uninterrupted: refactors keep long runs resumable, bit for bit.
#[test]
fn a_committed_checkpoint_continues_bit_identically() {
    let kernel = goalspace::rundir::provenance::kernel();
    let mut compared = 0;
    for v in ["xy", "norl"] {
        let Some(golden) = golden_for(v, kernel) else { continue };
        let d = tmp(&format!("golden-resume-{v}"));
        let rd = run_dir(&d);
        std::fs::create_dir_all(&rd).unwrap();
        let src = golden.join("run");
        for e in std::fs::read_dir(&src).unwrap() {
            let e = e.unwrap().path();
            let to = rd.join(e.file_name().unwrap());
            if e.is_dir() {
                std::fs::create_dir_all(&to).unwrap();
                for f in std::fs::read_dir(&e).unwrap() {
                    let f = f.unwrap().path();
                    std::fs::copy(&f, to.join(f.file_name().unwrap())).unwrap();
                }
            } else {
                std::fs::copy(&e, &to).unwrap();
            }
        }
        let extra: Vec<&str> = if v == "norl" { GOLDEN_NORL.to_vec() } else { vec![] };
        let o = run_small(&d, &[&extra[..], GOLDEN_ENV, &["--resume"]].concat());
        assert!(o.status.success(), "{v}: {}", text(&o).1);
        assert_eq!(run_kernel(&rd), kernel, "{v}");
        let csv = std::fs::read_to_string(rd.join("eval.csv")).unwrap();
        assert!(csv.contains("\n1200,"), "{v}: {csv}");
        assert_same_table(&rd.join("eval.csv"), &golden.join("expected/eval.csv"));
        assert_same_table(&rd.join("metrics.csv"), &golden.join("expected/metrics.csv"));
        compared += 1;
    }
    eprintln!("{compared} golden runs compared on {kernel}");
}

/// A setting whose default changed (point_maze's velocity_decay: 1 before, MuJoCo's 0.82 now)
/// reads, in a run saved before the setting existed, as the value that run had: a manifest that
/// means today's default is refused by name, and the run's own config.toml resumes it as it began.
#[test]
fn a_run_saved_before_a_default_changed_keeps_its_value() {
    let d = tmp("saved-default");
    assert!(!run_small(&d, &[GOLDEN_ENV, &["--crash-after-checkpoint"]].concat()).status.success());
    let rd = run_dir(&d);
    let cfg = std::fs::read_to_string(rd.join("config.toml")).unwrap();
    assert!(cfg.contains("\nvelocity_decay = 1.0\n"), "{cfg}");
    // As a binary without the setting saved it.
    let old: String = cfg
        .lines()
        .filter(|l| !l.starts_with("velocity_decay") && !l.starts_with("wall_push_out"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(rd.join("config.toml"), &old).unwrap();
    // The manifest (SMALL, not naming them) means today's defaults.
    let o = run_small(&d, &["--resume"]);
    let err = text(&o).1;
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("env.velocity_decay: saved 1.0 → now 0.82"), "{err}");
    assert!(err.contains("env.wall_push_out: saved 0.0 → now 0.1"), "{err}");
    let o = bin().arg("run").arg(rd.join("config.toml")).args(["--quiet", "--resume"]).output().unwrap();
    let err = text(&o).1;
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resuming with env.velocity_decay = 1.0"), "{err}");
    assert!(err.contains("env.wall_push_out = 0.0"), "{err}");
    assert!(std::fs::read_to_string(rd.join("config.toml")).unwrap().contains("\nvelocity_decay = 1.0\n"));
    assert!(std::fs::read_to_string(rd.join("eval.csv")).unwrap().contains("\n1200,"));
}

/// A fresh run gives the numbers the golden runs' binary gave: no refactor changes a number.
#[test]
fn fresh_small_runs_give_the_committed_numbers() {
    let kernel = goalspace::rundir::provenance::kernel();
    for v in ["xy", "norl"] {
        let Some(golden) = golden_for(v, kernel) else { continue };
        let d = tmp(&format!("golden-fresh-{v}"));
        let extra: Vec<&str> = if v == "norl" { GOLDEN_NORL.to_vec() } else { vec![] };
        let o = run_small(&d, &[&extra[..], GOLDEN_ENV].concat());
        assert!(o.status.success(), "{v}: {}", text(&o).1);
        assert_eq!(run_kernel(&run_dir(&d)), kernel, "{v}");
        assert_same_table(&run_dir(&d).join("eval.csv"), &golden.join("expected/eval.csv"));
        assert_same_table(&run_dir(&d).join("metrics.csv"), &golden.join("expected/metrics.csv"));
    }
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

/// A run stopped by SIGTERM checkpoints at the next step, says so, and `--resume` finishes it
/// with the eval table an uninterrupted run writes.
#[test]
fn sigterm_checkpoints_and_resume_matches_an_uninterrupted_run() {
    let (full, cut) = (tmp("term-full"), tmp("term-cut"));
    let long = ["--set", "train.steps=30000", "--set", "train.eval_every=3000"];
    assert!(run_small(&full, &long).status.success());
    let p = write(&cut, "small.toml", SMALL);
    let child = bin()
        .arg("run")
        .arg(&p)
        .arg("--quiet")
        .args(["--set", &format!("output.dir={}", cut.join("runs").display())])
        .args(long)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let rd = run_dir(&cut);
    let t0 = std::time::Instant::now();
    while !rd.join("provenance.json").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    // SAFETY: a plain kill(2) of our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(128 + 15), "{}", text(&o).1);
    assert!(text(&o).1.contains("stopped by SIGTERM at step"), "{}", text(&o).1);
    let marker: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rd.join("preempted")).unwrap()).unwrap();
    let step = marker["step"].as_u64().unwrap();
    assert!(step > 0 && step < 30000, "{marker}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rd.join("checkpoint/meta.json")).unwrap()).unwrap();
    assert_eq!(meta["step"].as_u64(), Some(step), "the checkpoint is the signal's step");
    let o = run_small(&cut, &[&long[..], &["--resume"]].concat());
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(!rd.join("preempted").exists());
    assert_eq!(
        std::fs::read(run_dir(&full).join("eval.csv")).unwrap(),
        std::fs::read(rd.join("eval.csv")).unwrap()
    );
}

/// The Slurm tests need the single-node cluster of tests/slurm/start.sh; `.ci/run` starts it
/// and sets GS_TEST_SLURM=1. Without the variable they say so and pass; with it, a
/// cluster that does not answer fails them.
fn slurm_cluster() -> bool {
    if std::env::var("GS_TEST_SLURM").is_err() {
        eprintln!("Slurm test skipped: run tests/slurm/start.sh and set GS_TEST_SLURM=1 (as .ci/run does)");
        return false;
    }
    let ok = Command::new("sinfo").arg("-h").output().map(|o| o.status.success()).unwrap_or(false);
    assert!(ok, "GS_TEST_SLURM is set but `sinfo` does not answer: start tests/slurm/start.sh");
    true
}

/// `goalspace sweep status DIR`'s output.
fn slurm_status(exp: &Path) -> String {
    let o = bin().args(["sweep", "status"]).arg(exp).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    text(&o).0
}

/// Requeued tasks wait 120 s before Slurm starts them again (its cleanup delay); the tests
/// release them sooner, but only once a task has been pending for 5 s: released at once, Slurm
/// may start it while its last allocation is still ending, and kills it ("Job credential
/// revoked") instead of running it.
fn release_requeued(status: &str, pending_since: &mut std::collections::HashMap<String, std::time::Instant>) {
    let pending: Vec<&str> = status
        .lines()
        .filter(|l| l.starts_with("pending"))
        .filter_map(|l| l.split_whitespace().nth(1))
        .collect();
    pending_since.retain(|t, _| pending.contains(&t.as_str()));
    for task in pending {
        let since = *pending_since.entry(task.to_string()).or_insert_with(std::time::Instant::now);
        if since.elapsed().as_secs() >= 5 {
            let _ =
                Command::new("scontrol").args(["update", &format!("jobid={task}"), "StartTime=now"]).output();
            pending_since.remove(task);
        }
    }
}

/// Poll `sweep status` until `done(status)` or `secs` pass (then panic with the last status).
fn wait_status(exp: &Path, secs: u64, done: impl Fn(&str) -> bool) -> String {
    let t0 = std::time::Instant::now();
    let mut pending_since = std::collections::HashMap::new();
    loop {
        let s = slurm_status(exp);
        if done(&s) {
            return s;
        }
        assert!(t0.elapsed().as_secs() < secs, "after {secs} s:\n{s}");
        release_requeued(&s, &mut pending_since);
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
}

fn slurm_submit(manifest: &Path, out: &Path, extra: &[&str]) -> (String, String) {
    let o = bin()
        .arg("sweep")
        .arg(manifest)
        .args(["--backend", "slurm", "--set", &format!("output.dir={}", out.display())])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}\n{}", text(&o).0, text(&o).1);
    text(&o)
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

/// The time-limit test's manifest for a run of `steps` steps (evaluations, checkpoints and logs
/// at fixed fractions of it, so that its time per step does not depend on `steps`).
fn time_limit_body(steps: u64) -> String {
    SMALL
        .replace("steps = 1200", &format!("steps = {steps}"))
        .replace("eval_every = 400", &format!("eval_every = {}", steps / 4))
        .replace("checkpoint_every = 600", &format!("checkpoint_every = {}", steps / 8))
        .replace("log_every = 100", &format!("log_every = {}", steps / 40))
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

/// `cpc` and `vae` on the autodiff engine train through a manifest like the native ones, and
/// the dot energy, which cpc lacks there, is refused with the setting named.
#[test]
fn cpc_and_vae_on_the_dfdx_backend_train_and_the_dot_energy_is_refused() {
    for learner in ["cpc", "vae"] {
        let d = tmp(&format!("{learner}-dfdx"));
        let name = format!("representation.name={learner}");
        let o = run_small(
            &d,
            &["--set", &name, "--set", "representation.backend=dfdx", "--set", "train.steps=600"],
        );
        assert!(o.status.success(), "{learner}: {}", text(&o).1);
        let m = std::fs::read_to_string(run_dir(&d).join("metrics.csv")).unwrap();
        let col =
            m.lines().next().unwrap().split(',').position(|c| c == "repr/loss").expect("repr/loss column");
        let losses: Vec<f64> =
            m.lines().skip(1).filter_map(|l| l.split(',').nth(col)?.parse().ok()).collect();
        assert!(losses.len() >= 2 && losses.first() != losses.last(), "{learner}: {losses:?}");
    }
    let sets = [
        "--set",
        "representation.name=cpc",
        "--set",
        "representation.backend=dfdx",
        "--set",
        "train.steps=600",
    ];
    let d = tmp("cpc-dfdx-dot");
    let o = run_small(&d, &[&sets[..], &["--set", "representation.energy=dot"]].concat());
    assert!(!o.status.success());
    assert!(
        text(&o).1.contains("representation.backend") && text(&o).1.contains("distance energy only"),
        "{}",
        text(&o).1
    );
}

/// The result columns of a run's eval.csv (the identity columns name settings and commits).
fn eval_results(run: &Path) -> Vec<String> {
    let t = std::fs::read_to_string(run.join("eval.csv")).unwrap();
    t.lines().map(|l| l.split(',').take(6).collect::<Vec<_>>().join(",")).collect()
}

fn segment_paths(run: &Path) -> Vec<serde_json::Value> {
    let prov: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("provenance.json")).unwrap()).unwrap();
    prov["segments"].as_array().unwrap().iter().map(|s| s["precision"].clone()).collect()
}

#[test]
fn bf16_runs_on_amx_or_falls_back_to_the_f32_numbers_and_a_path_change_is_refused() {
    // Hidden layers of 64: sums at least `AMX_MIN_DEPTH` deep, so the tiles are used.
    let bf16 = ["--set", "agent.precision=bf16", "--set", "agent.hidden=[64, 64]"];
    let f32_run = tmp("prec-f32");
    assert!(run_small(&f32_run, &bf16[2..]).status.success());
    assert_eq!(segment_paths(&run_dir(&f32_run))[0]["agent.precision"], "f32");
    // Without AMX (here: turned off), bf16 takes the f32 path, says so once, and gives its numbers.
    let off = tmp("prec-off");
    let p = write(&off, "small.toml", SMALL);
    let mut exe = bin();
    exe.env("GS_AMX", "off");
    let o = run_manifest(exe, &p, &off.join("runs"), &bf16);
    let err = text(&o).1;
    assert!(o.status.success(), "{err}");
    let warning = "precision = \"bf16\" asked for, but AMX is turned off by GS_AMX";
    assert_eq!(err.matches(warning).count(), 1, "{err}");
    assert_eq!(eval_results(&run_dir(&off)), eval_results(&run_dir(&f32_run)));
    let paths = &segment_paths(&run_dir(&off))[0];
    assert_eq!(paths["agent.precision"], "f32-fallback", "{paths}");
    assert_eq!(paths["agent.relabel_precision"], "f32-fallback", "{paths}");
    // On AMX: a bf16 run trains, the same seed gives the same bits, and a cut run resumes to
    // them; resuming on the fallback path or with another precision is refused unless asked.
    let on = tmp("prec-on");
    let o = run_small(&on, &bf16);
    assert!(o.status.success(), "{}", text(&o).1);
    if segment_paths(&run_dir(&on))[0]["agent.precision"] != "amx-bf16" {
        eprintln!("no AMX on this machine: the bf16 kernel path is not exercised");
        return;
    }
    assert_ne!(eval_results(&run_dir(&on)), eval_results(&run_dir(&f32_run)), "bf16 changes the numbers");
    let cut = tmp("prec-cut");
    assert!(!run_small(&cut, &[&bf16[..], &["--crash-after-checkpoint"]].concat()).status.success());
    let p = write(&cut, "small.toml", SMALL);
    let mut exe = bin();
    exe.env("GS_AMX", "off");
    let o = run_manifest(exe, &p, &cut.join("runs"), &[&bf16[..], &["--resume"]].concat());
    assert!(!o.status.success());
    assert!(text(&o).1.contains("agent.precision: amx-bf16 → f32-fallback"), "{}", text(&o).1);
    assert!(text(&o).1.contains("--allow-precision-change"), "{}", text(&o).1);
    let o = run_small(&cut, &["--resume", "--set", "agent.precision=f32", bf16[2], bf16[3]]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("agent.precision: saved \"bf16\" → now \"f32\""), "{}", text(&o).1);
    let o = run_small(&cut, &[&bf16[..], &["--resume"]].concat());
    assert!(o.status.success(), "{}", text(&o).1);
    assert_eq!(eval_results(&run_dir(&cut)), eval_results(&run_dir(&on)));
    // Asked for, another precision resumes (and provenance says which segment ran which).
    std::fs::remove_file(run_dir(&cut).join("done")).unwrap();
    let o = run_small(
        &cut,
        &["--resume", "--allow-precision-change", "--set", "agent.precision=f32", bf16[2], bf16[3]],
    );
    assert!(o.status.success(), "{}", text(&o).1);
    let segs = segment_paths(&run_dir(&cut));
    assert_eq!(segs.last().unwrap()["agent.precision"], "f32", "{segs:?}");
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
