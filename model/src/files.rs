//! Writing files so that no reader ever sees half of one: write a temporary file in the same
//! directory, then rename it into place (one home for the runner's outputs, the demo's case and
//! the job service's records).

use std::path::{Path, PathBuf};

/// The temporary name `path` is written under: `.NAME.tmp` in the same directory.
pub fn temp_name(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

/// Writes `bytes` to `path` through [`temp_name`] and a rename; on failure (a full disk) the
/// temporary file is removed and `path` is untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temp_name(path);
    let done = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

/// Reads a text file of at most `cap` bytes: a directory, a device (`/dev/zero`), a larger
/// file or one that is not UTF-8 is refused with the reason, without reading past `cap`.
pub fn read_text_capped(path: &Path, cap: u64) -> Result<String, String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let meta = file.metadata().map_err(|e| format!("cannot read: {e}"))?;
    if !meta.is_file() {
        return Err("is not a regular file".into());
    }
    if meta.len() > cap {
        return Err(format!("is {} bytes, more than the {cap} a case file may have", meta.len()));
    }
    let mut bytes = Vec::new();
    file.take(cap + 1).read_to_end(&mut bytes).map_err(|e| format!("cannot read: {e}"))?;
    if bytes.len() as u64 > cap {
        return Err(format!("grew beyond {cap} bytes while being read"));
    }
    String::from_utf8(bytes).map_err(|e| format!("is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()))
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

    #[test]
    fn a_capped_read_refuses_devices_directories_and_large_files() {
        assert!(
            read_text_capped(Path::new("/dev/zero"), 1 << 20).unwrap_err().contains("not a regular file")
        );
        assert!(read_text_capped(Path::new("/"), 1 << 20).unwrap_err().contains("not a regular file"));
        let dir = std::env::temp_dir().join(format!("bemdem-capped-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("big.toml");
        std::fs::write(&p, vec![b'#'; 2048]).unwrap();
        assert!(read_text_capped(&p, 1024).unwrap_err().contains("2048 bytes"));
        assert_eq!(read_text_capped(&p, 4096).unwrap().len(), 2048);
        std::fs::write(&p, [0xff, 0xfe]).unwrap();
        assert!(read_text_capped(&p, 4096).unwrap_err().contains("UTF-8"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
