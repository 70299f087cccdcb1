//! `goalspace run`: the files a run writes, bitwise repeats, resume after a crash or a signal, every learner, transfer, Rerun, precision, and the golden numbers.

mod common;

#[allow(unused_imports)]
use common::*;
#[allow(unused_imports)]
use std::path::{Path, PathBuf};
#[allow(unused_imports)]
use std::process::{Command, Output};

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
    exe.env("GS_AMX", "off").env("GS_BF16", "off");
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
    let path = segment_paths(&run_dir(&on))[0]["agent.precision"].as_str().unwrap_or_default().to_string();
    if path != "amx-bf16" && path != "avx512-bf16" {
        eprintln!("neither AMX nor AVX512_BF16 on this machine: the bf16 kernel paths are not exercised");
        return;
    }
    assert_ne!(eval_results(&run_dir(&on)), eval_results(&run_dir(&f32_run)), "bf16 changes the numbers");
    let cut = tmp("prec-cut");
    assert!(!run_small(&cut, &[&bf16[..], &["--crash-after-checkpoint"]].concat()).status.success());
    let p = write(&cut, "small.toml", SMALL);
    let mut exe = bin();
    exe.env("GS_AMX", "off").env("GS_BF16", "off");
    let o = run_manifest(exe, &p, &cut.join("runs"), &[&bf16[..], &["--resume"]].concat());
    assert!(!o.status.success());
    assert!(text(&o).1.contains(&format!("agent.precision: {path} → f32-fallback")), "{}", text(&o).1);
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
