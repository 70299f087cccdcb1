//! Hostile manifests: mutations of every shipped manifest through `goalspace check`, each a
//! process of its own so that an abort or a hang shows. Every case must end with exit 0 (a
//! mutation that is still valid) or 2 with a message, never a panic, a signal or a hang. And a
//! valid manifest's resolution, checked again, resolves to itself.

mod common;

use common::*;
use goalspace_core::Rng as ChaCha;
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Cases in all; seeded, so a failure repeats.
const CASES: usize = 2000;
/// A case that takes longer is a hang.
const LIMIT: Duration = Duration::from_secs(20);

/// The shipped manifests, each sweep grid cut to its first value (the mutations are what is
/// tested, not the size of Figure 3's grid).
fn manifests() -> Vec<(String, toml::Table)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("experiments"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.push(root().join("tests/golden/small.toml"));
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            // `[sweep]` (one grid) or `[[sweep]]` (several).
            let grids: Vec<&mut toml::Value> = match t.get_mut("sweep") {
                Some(toml::Value::Array(grids)) => grids.iter_mut().collect(),
                Some(g) => vec![g],
                None => Vec::new(),
            };
            for g in grids {
                if let toml::Value::Table(g) = g {
                    for (_, v) in g.iter_mut() {
                        if let toml::Value::Array(a) = v {
                            a.truncate(1);
                        }
                    }
                }
            }
            (p.file_stem().unwrap().to_string_lossy().into_owned(), t)
        })
        .collect()
}

/// Every key path of a table down to its leaves (through arrays of tables by index).
fn leaves(v: &toml::Value, at: Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let mut p = at.clone();
                p.push(k.clone());
                leaves(x, p, out);
            }
        }
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for (i, x) in a.iter().enumerate() {
                let mut p = at.clone();
                p.push(i.to_string());
                leaves(x, p, out);
            }
        }
        _ => out.push(at),
    }
}

fn slot<'a>(v: &'a mut toml::Value, path: &[String]) -> &'a mut toml::Value {
    path.iter().fold(v, |v, k| match v {
        toml::Value::Table(t) => t.get_mut(k).unwrap(),
        toml::Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
        _ => unreachable!(),
    })
}

/// One mutation of `t`, and what it was.
fn mutate(t: &toml::Table, rng: &mut ChaCha) -> (toml::Table, String) {
    let mut v = toml::Value::Table(t.clone());
    let mut paths = Vec::new();
    leaves(&v, Vec::new(), &mut paths);
    let path = paths[rng.gen_range(0..paths.len())].clone();
    let name = path.join(".");
    let kind = rng.gen_range(0..12);
    let what = match kind {
        0..=6 => {
            let new = match kind {
                0 => toml::Value::Integer(0),
                1 => toml::Value::Integer(-1),
                2 => toml::Value::Integer(i64::MAX),
                3 => toml::Value::Float(
                    [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300][rng.gen_range(0..4)],
                ),
                4 => toml::Value::String("not-a-value".into()),
                5 => toml::Value::Array(vec![
                    toml::Value::Integer(429_496_729_600),
                    toml::Value::Boolean(true),
                ]),
                _ => toml::Value::Boolean(rng.r#gen()),
            };
            let shown = new.to_string();
            // Arrays of numbers (layer widths, sweep values): sometimes one element only.
            let target = slot(&mut v, &path);
            match target {
                toml::Value::Array(a) if !a.is_empty() && rng.gen_bool(0.5) => {
                    let i = rng.gen_range(0..a.len());
                    a[i] = new;
                    format!("{name}[{i}] = {shown}")
                }
                _ => {
                    *target = new;
                    format!("{name} = {shown}")
                }
            }
        }
        7 | 8 => {
            // A key misspelt (a letter dropped or doubled).
            let (parent, key) = path.split_at(path.len() - 1);
            let key = &key[0];
            let bad = if kind == 7 && key.len() > 1 {
                key[1..].to_string()
            } else {
                format!("{key}{}", &key[key.len() - 1..])
            };
            if let toml::Value::Table(t) = slot(&mut v, parent) {
                let x = t.remove(key).unwrap();
                t.insert(bad.clone(), x);
            }
            format!("{name} spelt {bad}")
        }
        9 => {
            // A whole section dropped.
            let top = path[0].clone();
            v.as_table_mut().unwrap().remove(&top);
            format!("[{top}] dropped")
        }
        10 => {
            // A section replaced by a scalar.
            let top = path[0].clone();
            v.as_table_mut().unwrap().insert(top.clone(), toml::Value::Integer(3));
            format!("{top} = 3")
        }
        _ => {
            // A key dropped.
            let (parent, key) = path.split_at(path.len() - 1);
            if let toml::Value::Table(t) = slot(&mut v, parent) {
                t.remove(&key[0]);
            }
            format!("{name} dropped")
        }
    };
    (v.as_table().unwrap().clone(), what)
}

/// `goalspace check FILE` with a deadline: (exit code, stdout, stderr), or a failure message.
/// Its output goes to files beside FILE (a pipe that nobody reads fills and stalls the child).
fn check(file: &Path) -> Result<(i32, String, String), String> {
    let (out_path, err_path) = (file.with_extension("out"), file.with_extension("err"));
    let mut child = bin()
        .arg("check")
        .arg(file)
        .current_dir(root())
        .stdout(Stdio::from(std::fs::File::create(&out_path).unwrap()))
        .stderr(Stdio::from(std::fs::File::create(&err_path).unwrap()))
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let read = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap_or_default()).into_owned();
            let (out, err) = (read(&out_path), read(&err_path));
            return match status.code() {
                Some(c) => Ok((c, out, err)),
                None => Err(format!("killed by a signal ({status}): {err}")),
            };
        }
        if start.elapsed() > LIMIT {
            child.kill().ok();
            return Err(format!("no answer in {LIMIT:?}"));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn mutated_manifests_get_exit_0_or_a_clear_error_never_a_crash() {
    let base = manifests();
    assert!(base.len() >= 10, "{} manifests", base.len());
    let d = tmp("fuzz");
    let start = Instant::now();
    let threads = 2;
    let results: Vec<(usize, usize, Vec<String>)> = std::thread::scope(|s| {
        (0..threads)
            .map(|w| {
                let (base, d) = (&base, &d);
                s.spawn(move || {
                    let (mut valid, mut refused, mut bad) = (0, 0, Vec::new());
                    for case in (w..CASES).step_by(threads) {
                        let mut rng = ChaCha::seed_from_u64(case as u64);
                        let (name, t) = &base[case % base.len()];
                        let (m, what) = mutate(t, &mut rng);
                        // The stem names the experiment, as the original's does.
                        let dir = d.join(format!("case-{case}"));
                        std::fs::create_dir_all(&dir).unwrap();
                        let file = dir.join(format!("{name}.toml"));
                        std::fs::write(&file, toml::to_string(&m).unwrap()).unwrap();
                        match check(&file) {
                            Ok((0, _, _)) => valid += 1,
                            Ok((2, _, err)) if !err.trim().is_empty() && !err.contains("panicked") => {
                                refused += 1
                            }
                            Ok((c, _, err)) => {
                                bad.push(format!("case {case} ({name}: {what}): exit {c}: {err}"))
                            }
                            Err(e) => bad.push(format!("case {case} ({name}: {what}): {e}")),
                        }
                        std::fs::remove_dir_all(&dir).ok();
                    }
                    (valid, refused, bad)
                })
            })
            .collect::<Vec<_>>()
            .into_iter()
            .map(|h| h.join().unwrap())
            .collect()
    });
    let (valid, refused): (usize, usize) = results.iter().fold((0, 0), |a, r| (a.0 + r.0, a.1 + r.1));
    let bad: Vec<&String> = results.iter().flat_map(|r| &r.2).collect();
    eprintln!(
        "{CASES} mutated manifests in {:.1} s: {valid} still valid, {refused} refused with exit 2, {} panics, aborts or hangs",
        start.elapsed().as_secs_f64(),
        bad.len()
    );
    assert!(
        bad.is_empty(),
        "{} of {CASES} cases failed:\n{}",
        bad.len(),
        bad.iter().take(20).map(|s| s.as_str()).collect::<Vec<_>>().join("\n")
    );
    assert!(refused > CASES / 2, "most mutations should be refused: {refused}");
}

/// A valid manifest's resolution (what `check` prints) is itself a manifest that resolves to
/// the same: nothing is lost or reinterpreted on the way (single-run manifests).
#[test]
fn a_resolution_checks_back_to_itself() {
    let d = tmp("fuzz-roundtrip");
    let mut n = 0;
    for (name, t) in manifests() {
        if t.contains_key("sweep") {
            continue;
        }
        let first = d.join(format!("{name}.toml"));
        std::fs::write(&first, toml::to_string(&t).unwrap()).unwrap();
        let (c, once, err) = check(&first).unwrap();
        assert_eq!(c, 0, "{name}: {err}");
        let again = d.join(format!("again/{name}.toml"));
        std::fs::create_dir_all(again.parent().unwrap()).unwrap();
        std::fs::write(&again, &once).unwrap();
        let (c, twice, err) = check(&again).unwrap();
        assert_eq!(c, 0, "{name} resolved: {err}");
        assert_eq!(once, twice, "{name}: the resolution resolves to something else");
        n += 1;
    }
    assert!(n >= 5, "{n} single-run manifests");
}
