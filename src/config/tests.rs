//! Manifest layering and resolution, without the binary: defaults < the file < `--set`, problems
//! named with their key and file, a sweep's grid, the declared contracts.

use super::*;

fn manifest(name: &str, body: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gs-config-unit-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(format!("{name}.toml"));
    std::fs::write(&p, body).unwrap();
    p
}

const BODY: &str = "[env]\nname = \"point_maze\"\n[agent]\nname = \"hiro\"\n[representation]\nname = \"norl\"\n[train]\nsteps = 1234\n";

#[test]
fn defaults_then_the_file_then_set() {
    let reg = crate::registry();
    let p = manifest("layers", BODY);
    let runs = Manifest::load(&p, &[]).unwrap().runs(&reg).unwrap();
    assert_eq!(runs.len(), 1);
    let r = &runs[0];
    assert_eq!(r.train.steps, 1234, "the file over the default");
    assert_eq!(r.train.eval_every, TrainConfig::default().eval_every, "a default where the file is silent");
    // Every plugin setting resolved with its default.
    assert_eq!(r.agent.settings["meta_period"], 10);
    let set = vec!["train.steps=99".to_string(), "agent.meta_period=5".to_string()];
    let r = Manifest::load(&p, &set).unwrap().runs(&reg).unwrap().remove(0);
    assert_eq!(
        (r.train.steps, r.agent.settings["meta_period"].as_u64()),
        (99, Some(5)),
        "--set over the file"
    );
}

#[test]
fn a_wrong_key_or_value_is_named_with_its_file() {
    let reg = crate::registry();
    let p = manifest("bad", &BODY.replace("steps = 1234", "steps = 1234\nstepz = 3"));
    let e = Manifest::load(&p, &[]).and_then(|m| m.runs(&reg)).unwrap_err().to_string();
    assert!(e.contains("train.stepz") && e.contains("bad.toml"), "{e}");
    let p = manifest("badval", BODY);
    let e = Manifest::load(&p, &["agent.meta_period=0".into()])
        .and_then(|m| m.runs(&reg))
        .unwrap_err()
        .to_string();
    assert!(e.contains("agent.meta_period"), "{e}");
}

#[test]
fn a_grid_is_the_cartesian_product_and_each_section_carries_its_contract() {
    let reg = crate::registry();
    let body =
        format!("{BODY}[sweep]\n\"train.seed\" = [0, 1, 2]\n\"representation.name\" = [\"norl\", \"xy\"]\n");
    let p = manifest("grid", &body);
    let m = Manifest::load(&p, &[]).unwrap();
    assert!(m.is_sweep());
    let runs = m.runs(&reg).unwrap();
    assert_eq!(runs.len(), 6);
    let dirs: std::collections::BTreeSet<_> = runs.iter().map(|r| r.run_dir()).collect();
    assert_eq!(dirs.len(), 6, "each run its own directory");
    // hiro declares its thread switch and its number formats; xy has neither.
    assert!(runs[0].agent.contract.execution.contains(&"parallel"));
    assert!(runs[0].agent.contract.precision.contains(&"relabel_precision"));
    let xy = runs.iter().find(|r| r.representation.name == "xy").unwrap();
    assert!(
        xy.representation.contract.execution.is_empty() && xy.representation.contract.precision.is_empty()
    );
    assert_eq!(
        xy.kernel_paths().keys().cloned().collect::<Vec<_>>(),
        ["agent.precision", "agent.relabel_precision"]
    );
}
