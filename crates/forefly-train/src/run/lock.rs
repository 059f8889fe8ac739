//! One writer per run folder: [`RunLock`], an advisory lock (`flock`) on the
//! folder's `run.lock`, held for as long as a run writes there.
//!
//! The operating system drops the lock when its holder exits, however it
//! exits (a `kill -9` included), so a dead run never blocks `--resume`; a
//! live one makes a second writer fail at once with
//! [`TrainError::RunLocked`], naming the holder's process id (written into
//! the file).

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Result, TrainError, io};

/// The lock file in a run (or dataset) folder.
pub const LOCK_FILE: &str = "run.lock";

/// Holds `dir`'s lock until dropped.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    path: PathBuf,
}

impl RunLock {
    /// Takes `dir`'s lock (creating `dir`), or fails with
    /// [`TrainError::RunLocked`] while another process (or another
    /// [`RunLock`] of this one) holds it.
    pub fn acquire(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| {
            io(dir)(std::io::Error::new(
                e.kind(),
                format!("cannot create this folder: {e}"),
            ))
        })?;
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let pid = std::fs::read_to_string(&path)
                    .ok()
                    .and_then(|s| s.trim().parse::<u32>().ok());
                return Err(TrainError::RunLocked {
                    dir: dir.to_path_buf(),
                    pid,
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(&path)(e)),
        }
        file.set_len(0)
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .and_then(|()| file.flush())
            .map_err(io(&path))?;
        Ok(Self { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_refused_until_the_first_lets_go() {
        let dir = forefly_testkit::files::Scratch::fresh("run-lock");
        let first = RunLock::acquire(&dir).expect("first");
        assert_eq!(
            std::fs::read_to_string(first.path()).expect("pid").trim(),
            std::process::id().to_string()
        );
        match RunLock::acquire(&dir) {
            Err(TrainError::RunLocked { dir: d, pid }) => {
                assert_eq!(d, dir.to_path_buf());
                assert_eq!(pid, Some(std::process::id()));
            }
            other => panic!("expected RunLocked, got {other:?}"),
        }
        drop(first);
        RunLock::acquire(&dir).expect("free again");
    }
}
