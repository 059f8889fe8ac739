//! Scratch folders for tests, removed when the test is done, and scratch
//! copies of shipped fixtures for tests that edit them.

use std::ffi::OsStr;
use std::ops::Deref;
use std::path::{Path, PathBuf};

/// A path in a fresh folder of the system's temporary directory
/// (`forefly-<name>-XXXXXX`), removed with everything in it when the
/// `Scratch` is dropped (a test's end, pass or fail), so tests leave nothing
/// behind. It derefs to its [`Path`], so `&scratch` goes wherever a `&Path`
/// does.
#[derive(Debug)]
pub struct Scratch {
    root: tempfile::TempDir,
    path: PathBuf,
}

impl Scratch {
    /// A new, empty folder.
    ///
    /// # Panics
    /// When the folder cannot be created: a test without scratch space is a
    /// broken test.
    pub fn dir(name: &str) -> Self {
        let root = tempfile::Builder::new()
            .prefix(&format!("forefly-{name}-"))
            .tempdir()
            .expect("create a scratch folder");
        let path = root.path().to_path_buf();
        Self { root, path }
    }

    /// A path that does not exist yet (`<new folder>/<name>`), for what must
    /// create its own folder (a run that refuses an existing one).
    pub fn fresh(name: &str) -> Self {
        Self::dir(name).within(name)
    }

    /// The same scratch folder, the path moved to `child` inside it (not
    /// created).
    pub fn within(mut self, child: impl AsRef<Path>) -> Self {
        self.path = self.path.join(child);
        self
    }

    /// The folder removed on drop (the path's outermost scratch folder).
    pub fn root(&self) -> &Path {
        self.root.path()
    }
}

impl Deref for Scratch {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<OsStr> for Scratch {
    fn as_ref(&self) -> &OsStr {
        self.path.as_os_str()
    }
}

/// Copies the folder `from` into `to` (created), recursively.
///
/// # Panics
/// On any I/O error: a test fixture that cannot be copied is a broken test.
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create the copy's folder");
    for e in std::fs::read_dir(from).expect("list the fixture") {
        let e = e.expect("a fixture entry");
        let target = to.join(e.file_name());
        if e.file_type().expect("its type").is_dir() {
            copy_tree(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).expect("copy a fixture file");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scratch_folder_is_gone_after_its_test() {
        let kept;
        {
            let d = Scratch::dir("scratch-test");
            std::fs::write(d.join("a.txt"), b"x").expect("write");
            assert!(d.is_dir());
            kept = d.to_path_buf();
            let f = Scratch::fresh("scratch-fresh");
            assert!(!f.exists() && f.parent().is_some_and(Path::is_dir));
            assert_eq!(f.parent(), Some(f.root()));
        }
        assert!(!kept.exists());
    }
}
