//! The operator sets of a store directory (files `DIR/ID.h5` written by `bem-assembler build
//! --store DIR`) and the ids that name them and the jobs. Ids are checked before they touch
//! the file system: 16 lowercase hex digits, nothing else.

use crate::error::ServiceError;
use crate::executor::{Executor, OperatorSummary};
use std::path::{Path, PathBuf};

/// Whether `id` is a well-formed store or job id.
pub fn valid_id(id: &str) -> bool {
    id.len() == 16 && id.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// Refuses a malformed id with INVALID_ARGUMENT naming `what`.
pub fn check_id(id: &str, what: &'static str) -> Result<(), ServiceError> {
    if valid_id(id) { Ok(()) } else { Err(ServiceError::MalformedId { what, id: id.to_owned() }) }
}

/// The store directory.
#[derive(Debug, Clone)]
pub struct Store {
    dir: PathBuf,
}

impl Store {
    /// The store at `dir`.
    pub fn new(dir: &Path) -> Self {
        Self { dir: dir.to_path_buf() }
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The path of operator set `id`, if it exists.
    pub fn path_of(&self, id: &str) -> Result<PathBuf, ServiceError> {
        check_id(id, "operator id")?;
        let path = self.dir.join(format!("{id}.h5"));
        if path.is_file() { Ok(path) } else { Err(ServiceError::UnknownOperators(id.to_owned())) }
    }

    /// Every readable operator set, ordered by id, described by `executor` (unreadable files
    /// are skipped with a warning: a store may hold a file being written by hand).
    pub fn list(&self, executor: &dyn Executor) -> Vec<OperatorSummary> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else { return vec![] };
        let mut ids: Vec<String> = entries
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_suffix(".h5")).map(str::to_owned))
            .filter(|id| valid_id(id))
            .collect();
        ids.sort();
        ids.into_iter()
            .filter_map(|id| {
                let path = self.dir.join(format!("{id}.h5"));
                match executor.describe(&path) {
                    Ok(summary) => {
                        let size_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
                        Some(OperatorSummary { id, size_bytes, ..summary })
                    }
                    Err(e) => {
                        tracing::warn!("store: skipping {}: {e}", path.display());
                        None
                    }
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_with_path_characters_are_refused() {
        assert!(valid_id("0123456789abcdef"));
        for bad in [
            "../../etc/passwd",
            "0123456789ABCDEF",
            "0123456789abcde",
            "0123456789abcdef0",
            "01234567/9abcdef",
        ] {
            assert!(!valid_id(bad), "{bad}");
        }
        let store = Store::new(Path::new("/nonexistent"));
        assert!(matches!(store.path_of("../x"), Err(ServiceError::MalformedId { .. })));
        assert!(matches!(store.path_of("0123456789abcdef"), Err(ServiceError::UnknownOperators(_))));
    }
}
