//! Writing files so that no reader ever sees half of one: write a temporary file in the same
//! directory, then rename it into place (one home for the runner's outputs, the demo's case and
//! the job service's records).

use std::path::{Path, PathBuf};

/// The temporary name `path` is written under: `.NAME.tmp` in the same directory.
pub fn temp_name(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

/// Writes `bytes` to `path` through [`temp_name`] and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temp_name(path);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_atomic_write_leaves_the_file_and_no_temporary() {
        let dir = std::env::temp_dir().join(format!("bemdem-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        write_atomic(&p, b"{}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}");
        assert!(!temp_name(&p).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
