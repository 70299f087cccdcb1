//! Build provenance (issue 13): the git commit, whether tracked files differed from it, and the
//! rustc that compiled this binary, as compile-time environment variables for `provenance.rs`.
//! Their prefix is not `GOALSPACE_`: cargo also sets them for `cargo run` and `cargo test`, and
//! `GOALSPACE_*` variables are manifest settings.

use std::process::Command;

fn run(cmd: &str, args: &[&str]) -> Option<String> {
    let o = Command::new(cmd).args(args).output().ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    // `--no-optional-locks`: status must not rewrite .git/index, which this script watches.
    let git = |args: &[&str]| {
        let mut a = vec!["--no-optional-locks"];
        a.extend_from_slice(args);
        run("git", &a)
    };
    let commit = git(&["rev-parse", "HEAD"]);
    let dirty = match &commit {
        Some(_) => git(&["status", "--porcelain", "--untracked-files=no"]).is_none_or(|s| !s.is_empty()),
        None => false,
    };
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let rustc_version = run(&rustc, &["--version"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=GSBUILD_COMMIT={}", commit.as_deref().unwrap_or("unknown (built outside git)"));
    println!("cargo:rustc-env=GSBUILD_DIRTY={dirty}");
    println!("cargo:rustc-env=GSBUILD_RUSTC={rustc_version}");
    // Rerun when the commit or the sources change (a directory is scanned recursively).
    if let Some(gd) = git(&["rev-parse", "--git-dir"]) {
        for f in ["HEAD", "index", "refs", "packed-refs"] {
            let p = std::path::Path::new(&gd).join(f);
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
    for p in ["build.rs", "Cargo.toml", "Cargo.lock", "src", "core", "plugins", "analysis"] {
        println!("cargo:rerun-if-changed={p}");
    }
}
