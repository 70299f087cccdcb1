//! `goalspace snapshot`: a run without its replay reads as the run does, and cannot be resumed.

mod common;

use common::*;
use std::path::Path;

/// A command's stdout with the two directories' names made the same.
fn out_of(args: &[&str], dir: &Path, name: &str) -> String {
    let o = bin().args(args).arg(dir).output().unwrap();
    assert!(o.status.success(), "{args:?} {}: {}", dir.display(), text(&o).1);
    text(&o).0.replace(&dir.display().to_string(), name)
}

#[test]
fn a_snapshot_reads_as_its_run_and_refuses_to_resume() {
    let d = tmp("snapshot");
    assert!(run_small(&d, &[]).status.success());
    let run = run_dir(&d);
    let snap = d.join("snaps/small/default/seed-3");
    let o = bin().arg("snapshot").arg(&run).arg("--out").arg(&snap).arg("--verify").output().unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    // The small run's last evaluation (step 1200, 2 episodes at each of its goals) again, from
    // the snapshot's networks alone.
    assert!(out.contains("at step 1200"), "{out}");
    assert!(out.contains("verified: its evaluation at step 1200 equals the run's"), "{out}");
    for f in
        ["config.toml", "provenance.json", "done", "eval.parquet", "eval.csv", "metrics.csv", "embedding.png"]
    {
        assert_eq!(std::fs::read(snap.join(f)).unwrap(), std::fs::read(run.join(f)).unwrap(), "{f}");
    }
    assert!(!snap.join("checkpoint").exists() && !snap.join("snapshot.tmp").exists());
    // No replay: the agent's snapshot is a fraction of its checkpoint (the buffers hold 5000
    // transitions), and nothing but the networks.
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    let (full, small) = (size(&run.join("checkpoint/agent.bin")), size(&snap.join("snapshot/agent.bin")));
    assert!(small * 5 < full, "snapshot agent {small} B, checkpoint agent {full} B");
    assert_eq!(
        std::fs::read(snap.join("snapshot/representation.bin")).unwrap(),
        std::fs::read(run.join("checkpoint/representation.bin")).unwrap()
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(snap.join("snapshot/meta.json")).unwrap()).unwrap();
    assert_eq!(meta["step"].as_u64(), Some(1200), "{meta}");
    assert_eq!(meta["snapshot_format"].as_u64(), Some(1), "{meta}");

    // Every reading command gives the run's answer.
    for args in [
        &["repr", "score", "--episodes", "2", "--pairs", "200"][..],
        &["trace", "--episodes", "2"],
        &["evals"],
        &["metrics"],
    ] {
        assert_eq!(out_of(args, &run, "RUN"), out_of(args, &snap, "RUN"), "{args:?}");
    }

    // --resume refuses it by name, and leaves it as it was.
    let before = std::fs::read(snap.join("config.toml")).unwrap();
    let o = run_manifest(
        bin(),
        &d.join("small.toml"),
        &d.join("snaps"),
        &["--resume", "--set", "train.steps=1500"],
    );
    let err = text(&o).1;
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("is a snapshot") && err.contains("cannot be resumed"), "{err}");
    assert_eq!(std::fs::read(snap.join("config.toml")).unwrap(), before);
    assert!(snap.join("snapshot/agent.bin").exists() && snap.join("done").exists());

    // A second snapshot into the same folder replaces the first; a snapshot of a snapshot, or of
    // a folder without a checkpoint, is refused.
    let o = bin().arg("snapshot").arg(&run).arg("--out").arg(&snap).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let o = bin().arg("snapshot").arg(&snap).arg("--out").arg(d.join("again")).output().unwrap();
    assert!(!o.status.success() && text(&o).1.contains("is a snapshot already"), "{}", text(&o).1);
    // A size limit the networks do not fit is refused by name; one that fits them but not the
    // recordings leaves those out and says so.
    let o = bin()
        .arg("snapshot")
        .arg(&run)
        .args(["--max-mb", "0.001", "--out"])
        .arg(d.join("tiny"))
        .output()
        .unwrap();
    assert!(!o.status.success() && text(&o).1.contains("over the snapshot's limit"), "{}", text(&o).1);
    assert!(!d.join("tiny/snapshot").exists());
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    let needed: u64 =
        std::fs::read_dir(snap.join("snapshot")).unwrap().map(|e| size(&e.unwrap().path())).sum::<u64>()
            + ["config.toml", "provenance.json", "done", "eval.parquet", "metrics.parquet", "embedding.png"]
                .iter()
                .map(|f| size(&run.join(f)))
                .sum::<u64>();
    let rrd = run.join("embeddings.rrd");
    assert!(size(&rrd) > 1000, "the small run records its embeddings");
    let mb = format!(
        "{}",
        (needed + size(&run.join("eval.csv")) + size(&run.join("metrics.csv")) + 10) as f64 / 1e6
    );
    let o =
        bin().arg("snapshot").arg(&run).args(["--max-mb", &mb, "--out"]).arg(d.join("fit")).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).0.contains("embeddings.rrd left out"), "{}", text(&o).0);
    assert!(d.join("fit/metrics.csv").exists() && !d.join("fit/embeddings.rrd").exists());
    assert_eq!(std::fs::read(snap.join("embeddings.rrd")).unwrap(), std::fs::read(&rrd).unwrap());
    let o = bin().arg("snapshot").arg(d.join("nowhere")).arg("--out").arg(d.join("x")).output().unwrap();
    assert!(!o.status.success() && text(&o).1.contains("not a run directory"), "{}", text(&o).1);
}

/// A snapshot as `[representation] from_run`: the transferred f is the run's, byte for byte
/// (transfer.json's hash of f as loaded is the same from either).
#[test]
fn a_snapshot_is_a_transfer_source() {
    let d = tmp("snapshot-transfer");
    let o = run_small(
        &d,
        &["--set", "representation.name=norl", "--set", "train.steps=300", "--set", "agent.warmup_steps=250"],
    );
    assert!(o.status.success(), "{}", text(&o).1);
    let run = d.join("runs/small/default/seed-3");
    let snap = d.join("snap");
    let o = bin().arg("snapshot").arg(&run).arg("--out").arg(&snap).output().unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let mut hashes = Vec::new();
    for (name, src) in [("from-run", &run), ("from-snapshot", &snap)] {
        let o = run_manifest(
            bin(),
            &d.join("small.toml"),
            &d.join(name),
            &[
                "--set",
                "representation.name=norl",
                "--set",
                &format!("representation.from_run={}", src.display()),
                "--set",
                "representation.trainable=false",
                "--set",
                "train.steps=250",
                "--set",
                "agent.warmup_steps=250",
            ],
        );
        assert!(o.status.success(), "{name}: {}", text(&o).1);
        let t: serde_json::Value = serde_json::from_slice(
            &std::fs::read(d.join(name).join("small/default/seed-3/transfer.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(t["source_step"].as_u64(), Some(300), "{name}: {t}");
        hashes.push(t["hash_loaded"].clone());
    }
    assert_eq!(hashes[0], hashes[1]);
    assert!(hashes[0].is_string());
}
