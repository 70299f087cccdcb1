//! What the integration test files share: the binary, scratch folders, the small run.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_goalspace"));
    // A developer's own GOALSPACE_* variables must not leak into the tests.
    for (k, _) in std::env::vars() {
        if k.starts_with("GOALSPACE_") {
            c.env_remove(k);
        }
    }
    c
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("goalspace-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

pub fn write(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, body).unwrap();
    p
}

/// A small but complete training run: short episodes, small nets, a short warm-up. The golden
/// runs (tests/golden/<kernel>/) were made from it.
pub const SMALL: &str = include_str!("../golden/small.toml");

/// `exe run MANIFEST --quiet --set output.dir=OUT` plus `extra`.
pub fn run_manifest(mut exe: Command, manifest: &Path, out: &Path, extra: &[&str]) -> Output {
    exe.arg("run").arg(manifest).arg("--quiet").args(["--set", &format!("output.dir={}", out.display())]);
    exe.args(extra).output().unwrap()
}

pub fn run_small(dir: &Path, extra: &[&str]) -> Output {
    let p = write(dir, "small.toml", SMALL);
    run_manifest(bin(), &p, &dir.join("runs"), extra)
}

pub fn run_dir(dir: &Path) -> PathBuf {
    dir.join("runs/small/default/seed-3")
}
