//! Files that are either wholly written or not there: reports, episode
//! logs, manifests and checkpoints are written through [`write_atomic`], so a
//! run killed mid-write never leaves half a file for the next one to read.

use std::path::{Path, PathBuf};

/// Writes `bytes` to a scratch file beside `path` (same folder, so the same
/// file system), then renames it onto `path`. On error the scratch file is
/// removed; the error is the I/O error alone, for the caller to name `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.tmp", std::process::id()));
    let tmp = PathBuf::from(tmp);
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_and_leaves_no_scratch() {
        let dir = std::env::temp_dir().join(format!("forefly-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let f = dir.join("a.json");
        write_atomic(&f, b"one").expect("write");
        write_atomic(&f, b"two").expect("write");
        assert_eq!(std::fs::read(&f).expect("read"), b"two");
        assert_eq!(std::fs::read_dir(&dir).expect("list").count(), 1);
        let missing = dir.join("no-such-folder").join("b.json");
        assert!(write_atomic(&missing, b"x").is_err());
        std::fs::remove_dir_all(&dir).expect("clean");
    }
}
