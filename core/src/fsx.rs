//! Files a run must not lose: written whole or not at all, with errors that name the file.

use std::io::Write;
use std::path::{Path, PathBuf};

/// `path` with `.tmp` appended to its file name (`eval.parquet` → `eval.parquet.tmp`).
pub fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Write `path` through its `.tmp` sibling: `fill` writes the contents, which are synced to disk
/// and renamed over `path` only when complete. On any failure (a full disk, a closed pipe) the
/// temporary file is removed and `path` keeps what it held; the error names `path` and the cause.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = tmp_path(path);
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        fill(&mut f)?;
        f.flush()?;
        f.sync_data()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    res.map_err(|e| {
        std::fs::remove_file(&tmp).ok();
        std::io::Error::new(
            e.kind(),
            format!("writing {}: {e} (its previous contents are kept)", path.display()),
        )
    })
}

/// [`write_atomic`] of a byte string.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic(path, |f| f.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_no_temporary() {
        let d = std::env::temp_dir().join(format!("gs-fsx-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("table.csv");
        write_bytes_atomic(&p, b"old").unwrap();
        let e = write_atomic(&p, |f| {
            f.write_all(b"half")?;
            Err(std::io::Error::new(std::io::ErrorKind::StorageFull, "no space left"))
        })
        .unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::StorageFull);
        assert!(e.to_string().contains("table.csv") && e.to_string().contains("no space left"), "{e}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert!(!tmp_path(&p).exists());
        write_bytes_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        std::fs::remove_dir_all(&d).ok();
    }
}
