//! The run directory's paths and markers: which checkpoint is the run's, where a snapshot is,
//! how goals and envs are labelled, where runs are found.

use super::*;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gs-rundir-unit-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn touch(p: &Path) {
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, b"x").unwrap();
}

#[test]
fn the_checkpoint_is_checkpoint_or_what_a_crashed_swap_left() {
    let d = dir("ck");
    assert!(!has_checkpoint(&d));
    assert_eq!(checkpoint_dir(&d), d.join("checkpoint"));
    // A crash between the two renames leaves only checkpoint.old: that one is the run's.
    touch(&d.join("checkpoint.old/run.bin"));
    assert_eq!(checkpoint_dir(&d), d.join("checkpoint.old"));
    assert!(has_checkpoint(&d));
    touch(&d.join("checkpoint/run.bin"));
    assert_eq!(checkpoint_dir(&d), d.join("checkpoint"));
}

#[test]
fn a_snapshot_counts_only_where_there_is_no_checkpoint() {
    let d = dir("snap");
    assert_eq!(snapshot::snapshot_of(&d), None);
    touch(&d.join("snapshot/meta.json"));
    assert_eq!(snapshot::snapshot_of(&d), Some(d.join("snapshot")));
    touch(&d.join("checkpoint/run.bin"));
    assert_eq!(snapshot::snapshot_of(&d), None, "a run with a checkpoint is read from it");
}

#[test]
fn labels_and_discovery() {
    assert_eq!(goal_label(&[16.0, 0.0]), "(16,0)");
    assert_eq!(goal_label(&[0.0, 27.0, 4.5]), "(0,27,4.5)");
    assert_eq!(env_label("ant_maze", true), "ant_maze (images)");
    assert_eq!(env_label("ant_maze", false), "ant_maze");
    let d = dir("find");
    for r in ["exp/a/seed-0", "exp/a/seed-1", "exp/b/seed-0"] {
        touch(&d.join(r).join("config.toml"));
    }
    touch(&d.join("exp/notes.txt"));
    let mut found = Vec::new();
    discover::find_runs(&d, &mut found).unwrap();
    found.sort();
    let rel: Vec<_> = found.iter().map(|p| p.strip_prefix(&d).unwrap().display().to_string()).collect();
    assert_eq!(rel, ["exp/a/seed-0", "exp/a/seed-1", "exp/b/seed-0"]);
}
