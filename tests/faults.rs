//! Faults a run must survive: a full disk at the first checkpoint and at a later one, and a kill
//! in the middle of a table write. Nothing finished is lost, the error names the file and the
//! step, and a resume after the fault ends with the tables of an uninterrupted run.
//!
//! The disk tests need a small filesystem of their own: `.ci/run` mounts a tmpfs and sets
//! GS_TEST_TMPFS to it (root is available there). Without the variable they say so and pass.

mod common;

use common::*;
use std::path::{Path, PathBuf};

/// The disk tests fill the one test filesystem, so they take turns.
static DISK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A fresh folder on the test tmpfs, or `None` (and a note) where there is none.
fn small_fs(name: &str) -> Option<PathBuf> {
    let Some(root) = std::env::var("GS_TEST_TMPFS").ok().filter(|r| !r.is_empty()) else {
        eprintln!("disk-full test skipped: mount a tmpfs and set GS_TEST_TMPFS to it (as .ci/run does)");
        return None;
    };
    // Never fill a real disk: the test filesystem must be small (.ci/run mounts 16 MB).
    let free = free_bytes(Path::new(&root));
    if free > 256 << 20 {
        eprintln!(
            "disk-full test skipped: GS_TEST_TMPFS={root} has {free} bytes free; it fills only a small filesystem"
        );
        return None;
    }
    let d = Path::new(&root).join(format!("{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Some(d)
}

/// Bytes free on the filesystem of `p`.
fn free_bytes(p: &Path) -> u64 {
    let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap();
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    assert_eq!(unsafe { libc::statvfs(c.as_ptr(), &mut s) }, 0, "statvfs {}", p.display());
    s.f_bavail as u64 * s.f_frsize as u64
}

/// Fill the filesystem of `dir` until `leave` bytes are free; the filler is `dir/filler`.
fn fill_leaving(dir: &Path, leave: u64) -> PathBuf {
    let filler = dir.join("filler");
    let free = free_bytes(dir);
    assert!(free > leave + (1 << 20), "the test tmpfs has {free} bytes free; it needs more than {leave}");
    std::fs::write(&filler, vec![1u8; (free - leave) as usize]).unwrap();
    filler
}

/// Bytes the files directly in `d` take on a tmpfs (whole 4 KiB pages).
fn dir_bytes(d: &Path) -> u64 {
    std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap())
        .filter(|m| m.is_file())
        .map(|m| m.len().div_ceil(4096) * 4096)
        .sum()
}

/// Bytes of the four table files of a run directory: the most a table write holds twice.
fn table_bytes(d: &Path) -> u64 {
    ["eval.parquet", "eval.csv", "metrics.parquet", "metrics.csv"]
        .iter()
        .map(|f| std::fs::metadata(d.join(f)).map_or(0, |m| m.len().div_ceil(4096) * 4096))
        .sum()
}

/// Removes the filler (and the test's folder) however the test ends, so the next one has room.
struct Cleanup(PathBuf);
impl Drop for Cleanup {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.0).ok();
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// The small run's checkpoint size, and a run directory stopped right after its first
/// checkpoint (step 600 of 1200), made on the ordinary disk.
fn first_checkpoint(name: &str) -> (u64, PathBuf) {
    let d = tmp(name);
    let o = run_small(&d, &["--crash-after-checkpoint"]);
    assert!(!o.status.success());
    let rd = run_dir(&d);
    (dir_bytes(&rd.join("checkpoint")), rd)
}

#[test]
fn a_full_disk_at_the_first_checkpoint_names_it_and_leaves_nothing_half_written() {
    let _turn = DISK.lock().unwrap_or_else(|e| e.into_inner());
    let Some(fs) = small_fs("first") else { return };
    let _clean = Cleanup(fs.clone());
    let (ck, cut) = first_checkpoint("full-first-ref");
    // Room for the files written up to step 600, a table written twice, and half a checkpoint.
    let filler = fill_leaving(&fs, dir_bytes(&cut) + table_bytes(&cut) + ck / 2);
    let out = fs.join("runs");
    let o = run_manifest(bin(), &write(&fs, "small.toml", SMALL), &out, &[]);
    let err = text(&o).1;
    assert_eq!(o.status.code(), Some(1), "{err}");
    let rd = out.join("small/default/seed-3");
    assert!(err.contains("writing the checkpoint of") && err.contains("at step 600"), "{err}");
    assert!(err.contains("No space left on device") && err.contains("cannot be resumed"), "{err}");
    assert!(!rd.join("checkpoint.tmp").exists() && !rd.join("checkpoint").exists(), "{err}");
    // The tables written before the checkpoint are whole and read.
    let o = bin().arg("evals").arg(&rd).output().unwrap();
    assert!(o.status.success() && text(&o).0.contains("400"), "{}", text(&o).1);
    // With space again, --resume says there is nothing to resume from, once; --overwrite runs.
    std::fs::remove_file(&filler).unwrap();
    let o = run_manifest(bin(), &fs.join("small.toml"), &out, &["--resume"]);
    let err = text(&o).1;
    assert!(!o.status.success() && err.contains("no checkpoint in") && err.contains("--overwrite"), "{err}");
    assert_eq!(err.matches("--overwrite").count(), 1, "{err}");
    let o = run_manifest(bin(), &fs.join("small.toml"), &out, &["--overwrite"]);
    assert!(o.status.success(), "{}", text(&o).1);
}

#[test]
fn a_full_disk_at_a_later_checkpoint_keeps_the_last_and_resumes_to_the_same_tables() {
    let _turn = DISK.lock().unwrap_or_else(|e| e.into_inner());
    let Some(fs) = small_fs("later") else { return };
    let full = tmp("full-later-ref");
    assert!(run_small(&full, &[]).status.success());
    let _clean = Cleanup(fs.clone());
    let (ck, cut) = first_checkpoint("full-later-cut");
    let out = fs.join("runs");
    let rd = out.join("small/default/seed-3");
    copy_dir(&cut, &rd);
    // The run goes on from step 600; what it writes until 1200 fits (with a table written twice),
    // but the checkpoint of step 1200 needs a second checkpoint's room beside the first and
    // finds half.
    let grows = dir_bytes(&run_dir(&full)).saturating_sub(dir_bytes(&cut));
    let filler = fill_leaving(&fs, grows + table_bytes(&run_dir(&full)) + ck / 2);
    let manifest = write(&fs, "small.toml", SMALL);
    let o = run_manifest(bin(), &manifest, &out, &["--resume"]);
    let err = text(&o).1;
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("at step 1200") && err.contains("the checkpoint of step 600 is kept"), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(rd.join("checkpoint/run.bin").exists() && !rd.join("checkpoint.tmp").exists(), "{err}");
    assert!(!rd.join("done").exists());
    std::fs::remove_file(&filler).unwrap();
    let o = run_manifest(bin(), &manifest, &out, &["--resume"]);
    assert!(o.status.success(), "{}", text(&o).1);
    for t in ["eval.parquet", "eval.csv"] {
        assert_eq!(std::fs::read(run_dir(&full).join(t)).unwrap(), std::fs::read(rd.join(t)).unwrap(), "{t}");
    }
}

/// Killed halfway through writing a table (after the first checkpoint): the table on disk is
/// the previous one, whole; the resumed run ends with the uninterrupted run's tables.
#[test]
fn a_kill_in_the_middle_of_a_table_write_loses_nothing() {
    let (full, cut) = (tmp("kill-full"), tmp("kill-cut"));
    assert!(run_small(&full, &[]).status.success());
    let rd = run_dir(&cut);
    // Table files are written in pairs (Parquet, CSV) per table, eval and metrics at every
    // evaluation and checkpoint: the 9th is after the checkpoint of step 600.
    let o = run_small(&cut, &["--crash-in-table-write", "9"]);
    let err = text(&o).1;
    assert!(!o.status.success() && err.contains("halfway through writing"), "{err}");
    assert!(rd.join("checkpoint/run.bin").exists(), "the hook fired before the first checkpoint: {err}");
    let half =
        err.lines().find_map(|l| l.split("halfway through writing ").nth(1)).unwrap().trim().to_string();
    assert!(half.ends_with(".tmp") && Path::new(&half).exists(), "{err}");
    let table = Path::new(half.trim_end_matches(".tmp"));
    assert!(table.exists(), "{}", table.display());
    // The table itself is whole: the readers read it.
    for cmd in ["evals", "metrics"] {
        let o = bin().arg(cmd).arg(&rd).output().unwrap();
        assert!(o.status.success(), "{cmd}: {}", text(&o).1);
    }
    let o = run_small(&cut, &["--resume"]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(!Path::new(&half).exists(), "the resumed run's write replaced the stale temporary");
    for t in ["eval.parquet", "eval.csv"] {
        assert_eq!(std::fs::read(run_dir(&full).join(t)).unwrap(), std::fs::read(rd.join(t)).unwrap(), "{t}");
    }
}
