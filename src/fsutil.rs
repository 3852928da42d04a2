//! Files that appear whole or not at all: write a `.<name>.partial` sibling, fsync it, rename it into place.
//! A crash or an error never leaves a truncated file under the final name. And input files read whole:
//! regular files only, at most [`MAX_INPUT_BYTES`], so a device, a FIFO or a huge file is an error.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The largest input file (knowledge, track, scene, sidecar, URDF, mesh) read whole, in bytes.
pub const MAX_INPUT_BYTES: u64 = 512 * 1024 * 1024;

/// Reads a whole input file: a regular file (after symlinks) of at most `limit` bytes.
///
/// Errors: the file's own I/O error, or [`std::io::ErrorKind::InvalidInput`] for a directory, device, FIFO
/// or socket and for a file larger than `limit`.
pub fn read_limited(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    let invalid = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, m);
    // Checked before opening: opening a FIFO would wait for a writer.
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(invalid(format!(
            "not a regular file (a {})",
            file_kind(&meta.file_type())
        )));
    }
    let too_big = |n: u64| invalid(format!("{n} bytes, more than the limit of {limit} bytes"));
    if meta.len() > limit {
        return Err(too_big(meta.len()));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(meta.len()).unwrap_or(0));
    // The file may grow after the check: never read more than the limit.
    std::fs::File::open(path)?
        .take(limit.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_big(bytes.len() as u64));
    }
    Ok(bytes)
}

/// [`read_limited`] with [`MAX_INPUT_BYTES`], as UTF-8 text.
///
/// Errors: as [`read_limited`], and [`std::io::ErrorKind::InvalidData`] for text that is not UTF-8.
pub fn read_input(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read_limited(path, MAX_INPUT_BYTES)?).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "stream did not contain valid UTF-8",
        )
    })
}

fn file_kind(t: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if t.is_dir() {
        "directory"
    } else if t.is_char_device() || t.is_block_device() {
        "device"
    } else if t.is_fifo() {
        "FIFO"
    } else if t.is_socket() {
        "socket"
    } else {
        "special file"
    }
}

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

    #[test]
    fn only_regular_files_within_the_limit_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("k.json");
        std::fs::write(&p, b"0123456789").unwrap();
        assert_eq!(read_limited(&p, 10).unwrap(), b"0123456789");
        let e = read_limited(&p, 9).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
        assert!(
            e.to_string().contains("10 bytes, more than the limit of 9"),
            "{e}"
        );
        let e = read_input(Path::new("/dev/zero")).unwrap_err();
        assert!(
            e.to_string().contains("not a regular file (a device)"),
            "{e}"
        );
        let e = read_input(dir.path()).unwrap_err();
        assert!(e.to_string().contains("(a directory)"), "{e}");
        std::fs::write(&p, [0xff, 0xfe]).unwrap();
        assert_eq!(
            read_input(&p).unwrap_err().kind(),
            std::io::ErrorKind::InvalidData
        );
    }
}
