//! goalspace as a library: a researcher's own binary with one more plugin, or with an observer of its own.

mod common;

#[allow(unused_imports)]
use common::*;
#[allow(unused_imports)]
use std::path::{Path, PathBuf};
#[allow(unused_imports)]
use std::process::{Command, Output};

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

/// A researcher's own binary with an observer (examples/observer.rs): it sees every step after
/// the standard observers, so at each evaluation it logs the same success as eval.csv holds, and
/// the run's numbers are those of the stock binary.
#[test]
fn an_observer_of_ones_own_sees_every_evaluation_and_changes_no_number() {
    let exe = std::env::current_exe().unwrap();
    let example = exe.parent().unwrap().parent().unwrap().join("examples").join("observer");
    assert!(example.exists(), "{} not built", example.display());
    let d = tmp("observer");
    let p = write(&d, "small.toml", SMALL);
    let o = run_manifest(Command::new(&example), &p, &d.join("mine"), &["--set", "train.steps=600"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let o = run_manifest(bin(), &p, &d.join("stock"), &["--set", "train.steps=600"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let mine = d.join("mine/small/default/seed-3");
    let stock = d.join("stock/small/default/seed-3");
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    // The observer's log: one row per evaluation, the mean success over that evaluation's rows.
    let log = read(&mine.join("success_log.csv"));
    let logged: Vec<(u64, f64)> = log
        .lines()
        .skip(1)
        .map(|l| {
            let (s, v) = l.split_once(',').unwrap();
            (s.parse().unwrap(), v.parse().unwrap())
        })
        .collect();
    let mut by_step: std::collections::BTreeMap<u64, (usize, usize)> = Default::default();
    let eval = read(&mine.join("eval.csv"));
    let cols: Vec<&str> = eval.lines().next().unwrap().split(',').collect();
    let (si, ok) =
        (cols.iter().position(|c| *c == "step").unwrap(), cols.iter().position(|c| *c == "success").unwrap());
    for l in eval.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let e = by_step.entry(f[si].parse().unwrap()).or_default();
        e.0 += usize::from(f[ok] == "true");
        e.1 += 1;
    }
    let expected: Vec<(u64, f64)> = by_step.iter().map(|(s, (k, n))| (*s, *k as f64 / *n as f64)).collect();
    assert!(!expected.is_empty(), "no evaluation in {}", mine.display());
    assert_eq!(logged, expected, "the observer's log against eval.csv");
    // Adding an observer changes no number (every column but the commit, which names each
    // binary's build).
    let numbers = |p: &Path| -> Vec<String> {
        let t = read(p);
        assert!(t.lines().next().unwrap().ends_with(",commit"), "eval.csv's last column is the commit");
        t.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
    };
    assert_eq!(numbers(&mine.join("eval.csv")), numbers(&stock.join("eval.csv")));
}
