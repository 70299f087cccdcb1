//! Manifests and settings: resolution, layering, errors that name the key, `list`, `describe`, `render`.

mod common;

#[allow(unused_imports)]
use common::*;
#[allow(unused_imports)]
use std::path::{Path, PathBuf};
#[allow(unused_imports)]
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
