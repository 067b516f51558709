//! A run's output folder, replaced whole (issue 12): the files go into a hidden sibling
//! `.NAME.partial-PID`, which becomes `NAME` by a rename only when every file is written. A
//! previous output folder is moved aside just before and removed after, so a reader finds the
//! old set, no set, or the new set, never a mix; a run killed at any moment leaves at most a
//! hidden partial folder (removed by the next run into the same place). Every set holds
//! [`MARKER`]; a folder that is neither empty nor a bemdem output is never replaced.

use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// The file that marks a complete bemdem output folder.
pub const MARKER: &str = ".bemdem-output";

/// An output folder being written.
#[derive(Debug)]
pub struct OutputSet {
    target: PathBuf,
    partial: PathBuf,
    committed: bool,
}

fn io(path: &Path, what: &str) -> impl FnOnce(std::io::Error) -> Error {
    let (path, what) = (path.to_path_buf(), what.to_owned());
    move |source| Error::Io { path, what, source }
}

/// `.NAME.KIND-PID` beside `target`.
fn sibling(target: &Path, kind: &str, pid: u32) -> PathBuf {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    target.with_file_name(format!(".{name}.{kind}-{pid}"))
}

/// Whether a process of this id is alive (Linux; elsewhere, assume it is).
fn alive(pid: u32) -> bool {
    !Path::new("/proc/self").exists() || Path::new(&format!("/proc/{pid}")).exists()
}

impl OutputSet {
    /// Starts a set that will replace `target`. Refuses a `target` that is a file, or a folder
    /// that holds files but no [`MARKER`] (nor `summary.json`, which outputs had before the
    /// marker): it is somebody's folder, not a previous run.
    pub fn begin(target: &Path) -> Result<Self> {
        if target.is_file() {
            return Err(Error::case("--out", format!("{} is a file, not a folder", target.display())));
        }
        if target.is_dir() && !is_replaceable(target)? {
            return Err(Error::case(
                "--out",
                format!(
                    "{} holds files that are not a bemdem output (no {MARKER}); choose an empty or new folder",
                    target.display()
                ),
            ));
        }
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(io(&parent, "creating the output folder's parent"))?;
        remove_stale_partials(target);
        let partial = sibling(target, "partial", std::process::id());
        let _ = std::fs::remove_dir_all(&partial);
        std::fs::create_dir(&partial).map_err(io(&partial, "creating"))?;
        Ok(Self { target: target.to_path_buf(), partial, committed: false })
    }

    /// Where to write the set's files.
    pub fn dir(&self) -> &Path {
        &self.partial
    }

    /// Marks the set complete and puts it in place of any previous one.
    pub fn commit(mut self) -> Result<()> {
        let marker = self.partial.join(MARKER);
        let text = format!("bemdem {}\n", env!("CARGO_PKG_VERSION"));
        std::fs::write(&marker, text).map_err(io(&marker, "writing"))?;
        let old = sibling(&self.target, "old", std::process::id());
        let had_old = self.target.exists();
        if had_old {
            let _ = std::fs::remove_dir_all(&old);
            std::fs::rename(&self.target, &old)
                .map_err(io(&self.target, "moving the previous outputs aside"))?;
        }
        std::fs::rename(&self.partial, &self.target)
            .map_err(io(&self.target, "renaming the outputs into place"))?;
        self.committed = true;
        if had_old {
            let _ = std::fs::remove_dir_all(&old);
        }
        Ok(())
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.partial);
        }
    }
}

/// Empty, or a previous bemdem output.
fn is_replaceable(dir: &Path) -> Result<bool> {
    let mut entries = std::fs::read_dir(dir).map_err(io(dir, "reading"))?;
    Ok(entries.next().is_none() || dir.join(MARKER).is_file() || dir.join("summary.json").is_file())
}

/// Removes `.NAME.partial-PID` and `.NAME.old-PID` folders of runs that are no longer alive.
fn remove_stale_partials(target: &Path) {
    let Some(name) = target.file_name().map(|n| n.to_string_lossy().into_owned()) else { return };
    let Some(parent) = target.parent().map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p })
    else {
        return;
    };
    let Ok(entries) = std::fs::read_dir(parent) else { return };
    for e in entries.filter_map(|e| e.ok()) {
        let file = e.file_name().to_string_lossy().into_owned();
        for kind in ["partial", "old"] {
            let prefix = format!(".{name}.{kind}-");
            if let Some(pid) = file.strip_prefix(&prefix).and_then(|p| p.parse::<u32>().ok())
                && pid != std::process::id()
                && !alive(pid)
            {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_set_replaces_the_old_one_whole() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("out");
        let first = OutputSet::begin(&out).unwrap();
        std::fs::write(first.dir().join("frame_00009.vtp"), "old").unwrap();
        first.commit().unwrap();
        let second = OutputSet::begin(&out).unwrap();
        std::fs::write(second.dir().join("probes.csv"), "new").unwrap();
        // Until the commit, readers see the old set.
        assert!(out.join("frame_00009.vtp").exists());
        second.commit().unwrap();
        assert!(!out.join("frame_00009.vtp").exists(), "a stale file of the previous run survived");
        assert!(out.join("probes.csv").exists() && out.join(MARKER).exists());
        let left: Vec<_> = std::fs::read_dir(root.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, vec![std::ffi::OsString::from("out")], "no partial or old folders left");
    }

    #[test]
    fn an_abandoned_set_leaves_nothing_and_the_old_one_untouched() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("out");
        let first = OutputSet::begin(&out).unwrap();
        std::fs::write(first.dir().join("probes.csv"), "old").unwrap();
        first.commit().unwrap();
        {
            let failed = OutputSet::begin(&out).unwrap();
            std::fs::write(failed.dir().join("probes.csv"), "half").unwrap();
        }
        assert_eq!(std::fs::read_to_string(out.join("probes.csv")).unwrap(), "old");
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_folder_that_is_not_an_output_is_never_replaced() {
        let root = tempfile::tempdir().unwrap();
        std::fs::write(root.path().join("thesis.tex"), "years of work").unwrap();
        let e = OutputSet::begin(root.path()).unwrap_err().to_string();
        assert!(e.contains("not a bemdem output"), "{e}");
        assert!(root.path().join("thesis.tex").exists());
        let file = root.path().join("thesis.tex");
        assert!(OutputSet::begin(&file).unwrap_err().to_string().contains("is a file"));
    }

    #[test]
    fn partial_folders_of_dead_runs_are_cleaned_up() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("out");
        // A pid that cannot be alive (above the kernel's pid_max of 2^22).
        let stale = sibling(&out, "partial", 4_999_999);
        std::fs::create_dir_all(&stale).unwrap();
        OutputSet::begin(&out).unwrap().commit().unwrap();
        assert!(!stale.exists());
    }
}
