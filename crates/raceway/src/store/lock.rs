//! One writer per results folder: an exclusive OS advisory lock (`flock`)
//! on `DIR/.raceway.lock`, taken by every command that writes the folder
//! (run, resume, `--force`, merge into it) before it touches anything, and
//! held until the command ends. The OS drops it with the process, so a
//! SIGKILLed run leaves no stale lock (its file may stay; the next run
//! reuses it). The file holds the holder's pid and start time, for the
//! message the second writer gets.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The lock file's name in a results folder.
pub const LOCK_FILE: &str = ".raceway.lock";

/// A held lock on a results folder; released (and its file removed) when
/// dropped.
#[derive(Debug)]
pub struct FolderLock {
    file: File,
    path: PathBuf,
}

impl FolderLock {
    /// Takes the lock on `dir` (which must exist), or fails at once with
    /// "DIR is in use by raceway (pid N, started T)" when another process
    /// holds it.
    pub fn acquire(dir: &Path) -> Result<FolderLock> {
        let path = dir.join(LOCK_FILE);
        loop {
            let mut file = File::options()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| Error::io("opening the lock file", &path, e))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    // The holder writes its pid just after it takes the
                    // lock: give it a moment before saying "another process".
                    let mut holder = String::new();
                    for _ in 0..20 {
                        holder.clear();
                        let _ = file
                            .rewind()
                            .and_then(|()| file.read_to_string(&mut holder));
                        if !holder.trim().is_empty() {
                            break;
                        }
                        std::thread::sleep(std::time::Duration::from_millis(5));
                    }
                    let (pid, started) = holder_of(&holder);
                    return Err(Error::FolderInUse {
                        dir: dir.to_path_buf(),
                        pid,
                        started,
                    });
                }
                Err(std::fs::TryLockError::Error(e)) => {
                    return Err(Error::io("locking", &path, e));
                }
            }
            // The holder before us may have removed the file between our
            // open and our lock: then we hold a lock on a name nobody else
            // sees, and must take the new file instead.
            let same = match (file.metadata(), std::fs::metadata(&path)) {
                (Ok(a), Ok(b)) => {
                    use std::os::unix::fs::MetadataExt;
                    a.ino() == b.ino() && a.dev() == b.dev()
                }
                _ => false,
            };
            if !same {
                continue;
            }
            let started = crate::store::output::rfc3339(std::time::SystemTime::now());
            file.set_len(0)
                .and_then(|()| file.rewind())
                .and_then(|()| write!(file, "pid {}, started {started}", std::process::id()))
                .and_then(|()| file.flush())
                .map_err(|e| Error::io("writing", &path, e))?;
            return Ok(FolderLock { file, path });
        }
    }
}

/// The pid and start time in a lock file's "pid N, started T" (None for
/// what it does not say).
fn holder_of(text: &str) -> (Option<u32>, Option<String>) {
    let text = text.trim();
    let Some(rest) = text.strip_prefix("pid ") else {
        return (None, None);
    };
    match rest.split_once(", started ") {
        Some((pid, started)) => (pid.parse().ok(), Some(started.to_string())),
        None => (rest.parse().ok(), None),
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // Removed while still held (see `acquire`'s check), then released.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_a_folder_is_refused_naming_the_holder() {
        let tmp = tempfile::tempdir().unwrap();
        let first = FolderLock::acquire(tmp.path()).unwrap();
        let err = FolderLock::acquire(tmp.path()).unwrap_err();
        let Error::FolderInUse { dir, pid, started } = &err else {
            panic!("{err}");
        };
        assert_eq!(
            (dir.as_path(), *pid),
            (tmp.path(), Some(std::process::id()))
        );
        assert!(started.is_some(), "{err}");
        let err = err.to_string();
        assert!(err.contains("is in use by raceway (pid "), "{err}");
        assert!(err.contains(&std::process::id().to_string()), "{err}");
        drop(first);
        assert!(!tmp.path().join(LOCK_FILE).exists(), "removed on release");
        let again = FolderLock::acquire(tmp.path()).unwrap();
        drop(again);
    }

    #[test]
    fn a_lock_file_names_its_holder_or_nothing() {
        assert_eq!(
            holder_of("pid 7, started 2026-12-21T15:00:00Z\n"),
            (Some(7), Some("2026-12-21T15:00:00Z".to_string()))
        );
        assert_eq!(holder_of("pid 7"), (Some(7), None));
        assert_eq!(holder_of(""), (None, None));
        assert_eq!(holder_of("garbage"), (None, None));
    }
}
