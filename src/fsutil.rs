//! Files that appear whole or not at all: write a `.<name>.partial` sibling, fsync it, rename it into place.
//! A crash or an error never leaves a truncated file under the final name.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The temporary sibling of `final_path`: `.<name>.partial` in the same directory.
pub fn partial_path(final_path: &Path) -> PathBuf {
    let name = final_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    final_path.with_file_name(format!(".{name}.partial"))
}

/// Writes `bytes` to `path` atomically; on error the partial file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let partial = partial_path(path);
    let result = (|| {
        let mut file = std::fs::File::create(&partial)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&partial, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_whole_files_and_leaves_no_partial() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("summary.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert!(!partial_path(&p).exists());
        // A directory that does not exist: an error, and nothing left behind.
        let q = dir.path().join("missing").join("x.json");
        assert!(write_atomic(&q, b"x").is_err());
        assert!(!partial_path(&q).exists());
    }
}
