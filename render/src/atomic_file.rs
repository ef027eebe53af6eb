//! Writing a file so that nothing already on disk is lost or half-written: the new content goes
//! to a temporary file beside the target (same directory, so the rename cannot cross file
//! systems), which is renamed over the target only when it is complete. On failure the temporary
//! file is removed and the target is untouched.
//!
//! The temporary name is `.NAME.PID.N.tmp`: hidden, unique per process and call, so it never
//! clobbers a user's own `NAME.tmp` and two writers of the same target do not share one.
use crate::error::WriteError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A fresh temporary path beside `path` (module doc). Nothing is created.
pub fn temporary_path(path: &Path) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut name = std::ffi::OsString::from(".");
    name.push(
        path.file_name()
            .unwrap_or_else(|| std::ffi::OsStr::new("out")),
    );
    name.push(format!(".{}.{n}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// Runs `write` on a temporary path beside `path`, then renames the result over `path`.
/// `write`'s error is returned as [`WriteError::Write`] (`PATH: cannot write: MESSAGE`).
pub fn replace_with<E: std::fmt::Display>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), WriteError> {
    let tmp = temporary_path(path);
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(WriteError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        });
    }
    std::fs::rename(&tmp, path).map_err(|error| {
        let _ = std::fs::remove_file(&tmp);
        WriteError::Rename {
            path: path.to_path_buf(),
            error,
        }
    })
}

/// Writes `bytes` to `path` atomically (module doc), synced to disk before the rename.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temporary_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("melanin_atomic_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn leftovers(d: &Path) -> Vec<String> {
        std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect()
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_no_temporary() {
        let d = dir("fail");
        let target = d.join("out.json");
        std::fs::write(&target, "old").unwrap();
        let err = replace_with(&target, |tmp| {
            std::fs::write(tmp, "half").unwrap();
            Err("encoder failed")
        })
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("out.json") && err.contains("encoder failed"),
            "{err}"
        );
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "old");
        assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
    }

    #[test]
    fn a_users_own_tmp_file_is_never_touched() {
        let d = dir("user_tmp");
        let target = d.join("a.png");
        std::fs::write(d.join("a.png.tmp"), "mine").unwrap();
        write_bytes(&target, b"new").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        assert_eq!(
            std::fs::read_to_string(d.join("a.png.tmp")).unwrap(),
            "mine"
        );
        assert_eq!(leftovers(&d), vec!["a.png.tmp".to_string()]);
    }

    #[test]
    fn temporary_paths_are_unique_and_beside_the_target() {
        let p = Path::new("/some/dir/x.exr");
        let (a, b) = (temporary_path(p), temporary_path(p));
        assert_ne!(a, b);
        assert_eq!(a.parent(), p.parent());
    }

    #[test]
    fn writing_into_a_missing_directory_is_an_error_not_a_panic() {
        let d = dir("missing");
        assert!(write_bytes(&d.join("no/such/dir/f.bin"), b"x").is_err());
        assert!(replace_with(&d.join("no/f.bin"), |t| std::fs::write(t, "x")).is_err());
    }
}
