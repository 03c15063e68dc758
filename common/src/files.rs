//! Files that are whole or absent: written to a temporary name beside them, then renamed
//! over the old one, so that a reader (or a run that ends mid-write, or a full disk)
//! never sees half of one.

use std::path::{Path, PathBuf};

/// The temporary name `path` is written under before the rename.
fn temporary(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Writes `bytes` to `path` atomically: the old file (if any) stays until the new one is
/// whole; on failure the temporary file is removed and the old file is untouched.
pub fn write_atomically(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    let tmp = temporary(path);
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
    fn a_file_is_replaced_whole_and_no_temporary_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.json");
        write_atomically(&path, "old").unwrap();
        write_atomically(&path, "new").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary left");
        // Into a directory that does not exist: an error, nothing written.
        assert!(write_atomically(&dir.path().join("no/such/file"), "x").is_err());
    }
}
