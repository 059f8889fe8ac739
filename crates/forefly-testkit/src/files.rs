//! Scratch copies of shipped fixtures for tests that edit them.

use std::path::Path;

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
