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

use anyhow::{Context, Result, bail};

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
                .with_context(|| format!("opening the lock file {}", path.display()))?;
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
                    let holder = holder.trim();
                    bail!(
                        "{} is in use by raceway ({}): one command at a time writes a results folder; \
                         wait for it to finish or stop it, or use --out DIR for another folder (nothing was changed)",
                        dir.display(),
                        if holder.is_empty() {
                            "another process"
                        } else {
                            holder
                        }
                    );
                }
                Err(std::fs::TryLockError::Error(e)) => {
                    return Err(e).with_context(|| format!("locking {}", path.display()));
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
                .with_context(|| format!("writing {}", path.display()))?;
            return Ok(FolderLock { file, path });
        }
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
        let err = FolderLock::acquire(tmp.path()).unwrap_err().to_string();
        assert!(err.contains("is in use by raceway (pid "), "{err}");
        assert!(err.contains(&std::process::id().to_string()), "{err}");
        drop(first);
        assert!(!tmp.path().join(LOCK_FILE).exists(), "removed on release");
        let again = FolderLock::acquire(tmp.path()).unwrap();
        drop(again);
    }
}
