//! Output files written whole or not at all.
//!
//! Each file is written to a temporary file beside it (`.NAME.PID.tmp`, same
//! directory, so the same filesystem), flushed to the disk and then renamed
//! over its real name. A full disk, a failed write or a crash therefore never
//! leaves a partial trace, report or figure under the real name: either the
//! new file is there in full, or the old one (if any) is untouched and the
//! temporary file is removed. A full disk is reported as one line naming the
//! file: `disk full: DIR/trace.csv not written`.
//!
//! Several files that belong together (a run's `trace.csv` and
//! `summary.json`) are [`stage`]d first and renamed only when every one of
//! them was written, so a full disk leaves none of them half-new.

use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Buffer of the writer handed to a file's contents (bytes).
const BUFFER_BYTES: usize = 64 * 1024;

/// An output file that could not be written; nothing partial is left under
/// its name.
#[derive(Debug)]
pub struct WriteError {
    /// The file (or directory) that was to be written.
    pub path: PathBuf,
    /// The cause.
    pub source: io::Error,
}

impl WriteError {
    /// Whether the filesystem was full (ENOSPC) or the user's quota used up
    /// (EDQUOT).
    pub fn disk_full(&self) -> bool {
        is_disk_full(&self.source)
    }
}

impl fmt::Display for WriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.disk_full() {
            write!(f, "disk full: {} not written", self.path.display())
        } else {
            write!(f, "cannot write {}: {}", self.path.display(), self.source)
        }
    }
}

impl std::error::Error for WriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// Whether `e` says the filesystem is full (ENOSPC) or the quota used up
/// (EDQUOT).
pub fn is_disk_full(e: &io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::ENOSPC) | Some(libc::EDQUOT))
}

/// A file written in full under a temporary name, not yet in place:
/// [`Staged::commit`] renames it over its real name; dropping it removes it.
#[derive(Debug)]
pub struct Staged {
    tmp: PathBuf,
    path: PathBuf,
}

impl Staged {
    /// The real name the file will have.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the file into place (atomically replacing an older one).
    pub fn commit(self) -> Result<(), WriteError> {
        let result = std::fs::rename(&self.tmp, &self.path).map_err(|source| WriteError {
            path: self.path.clone(),
            source,
        });
        // Renamed or not, the temporary name is gone or about to be removed.
        drop(self);
        result
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        // After a successful rename the temporary name no longer exists.
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// The temporary name of `path`: `.NAME.PID.tmp` in its directory.
fn temporary_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes the contents `write` produces to a temporary file beside `path`
/// and flushes it to the disk, without putting it in place yet. On any
/// failure the temporary file is removed and the error names `path`.
pub fn stage(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> Result<Staged, WriteError> {
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    let tmp = temporary_name(path);
    let file = File::create(&tmp).map_err(err)?;
    // From here on the guard removes the temporary file on every failure.
    let staged = Staged {
        tmp,
        path: path.to_path_buf(),
    };
    let mut w = BufWriter::with_capacity(BUFFER_BYTES, file);
    write(&mut w).map_err(err)?;
    let file = w.into_inner().map_err(|e| err(e.into_error()))?;
    file.sync_all().map_err(err)?;
    Ok(staged)
}

/// Writes `path` whole or not at all (see the module documentation).
pub fn write_file(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> Result<(), WriteError> {
    stage(path, write)?.commit()
}

/// Writes `bytes` to `path` whole or not at all.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_file(path, |w| w.write_all(bytes))
}

/// Creates `dir` and its missing parents.
pub fn create_dir(dir: &Path) -> Result<(), WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError {
        path: dir.to_path_buf(),
        source,
    })
}

/// Makes `dir` (and its parents) and proves a file can be written in it, so
/// a command that runs for a while finds an unwritable output directory
/// before it starts, not after.
pub fn check_writable_dir(dir: &Path) -> Result<(), WriteError> {
    let err = |source| WriteError {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    let probe = dir.join(format!(".pointwise-write-test-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(err)?;
    std::fs::remove_file(&probe).map_err(err)
}

/// Puts every staged file in place, in order (all were written in full).
pub fn commit_all(files: impl IntoIterator<Item = Staged>) -> Result<(), WriteError> {
    files.into_iter().try_for_each(Staged::commit)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("pointwise-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = scratch("fail");
        let path = dir.join("trace.csv");
        std::fs::write(&path, "old\n").unwrap();
        let e = write_file(&path, |w| {
            w.write_all(b"new, partial")?;
            Err(io::Error::from_raw_os_error(libc::ENOSPC))
        })
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("disk full: {} not written", path.display())
        );
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old\n");
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            1,
            "no temporary left"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn staged_files_appear_only_when_committed() {
        let dir = scratch("stage");
        let (a, b) = (dir.join("a"), dir.join("b"));
        let sa = stage(&a, |w| w.write_all(b"A")).unwrap();
        let sb = stage(&b, |w| w.write_all(b"B")).unwrap();
        assert!(!a.exists() && !b.exists());
        commit_all([sa, sb]).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), b"A");
        assert_eq!(std::fs::read(&b).unwrap(), b"B");
        let dropped = stage(&a, |w| w.write_all(b"C")).unwrap();
        drop(dropped);
        assert_eq!(std::fs::read(&a).unwrap(), b"A");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn other_errors_keep_their_cause() {
        let e = WriteError {
            path: "/x/y".into(),
            source: io::Error::from_raw_os_error(libc::EACCES),
        };
        assert!(!e.disk_full());
        assert!(e.to_string().starts_with("cannot write /x/y: "), "{e}");
    }
}
