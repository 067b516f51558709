//! `bem-assembler info` as a user reads it.

use std::path::Path;
use std::process::Command;

/// Builds `case` (under data/cases) with `--set` for each of `set` and `--no-g-h`, and returns
/// the build's stderr and `info`'s stdout (the temporary directory goes with them).
fn build_and_info(case: &str, set: &[&str]) -> (String, String) {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_bem-assembler");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(case);
    let ops = dir.path().join("ops.h5");
    let built = Command::new(bin)
        .arg("build")
        .arg(&case)
        .args(set.iter().flat_map(|s| ["--set", s]))
        .args(["--no-g-h", "-o"])
        .arg(&ops)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&built.stderr).into_owned();
    assert!(built.status.success(), "{said}");
    let info = Command::new(bin).arg("info").arg(&ops).output().unwrap();
    (said, String::from_utf8_lossy(&info.stdout).into_owned())
}

/// The line of `text` that starts with `start`.
fn line<'a>(text: &'a str, start: &str) -> &'a str {
    text.lines().find(|l| l.starts_with(start)).unwrap_or_else(|| panic!("{text}"))
}

#[test]
fn info_says_that_a_coupled_file_keeps_its_packing() {
    let (_, text) = build_and_info("rod-coupled-regular-12.5cm.toml", &["time.duration=6e-5"]);
    let packing = line(&text, "packing");
    assert!(packing.contains("particles kept") && packing.contains("kind: Regular"), "{packing}");
}

/// A decimated history in single precision: the build says so and what it saved, and info
/// names the f32 stacks and the history.
#[test]
fn info_says_that_a_decimated_history_is_in_single_precision() {
    let set = [
        "time.dt=2e-3",
        "time.duration=0.6",
        "geometry.element_length=0.2",
        "bem.history=\"decimated\"",
        "bem.history_precision=\"f32\"",
    ];
    let (said, text) = build_and_info("cavity-bem.toml", &set);
    assert!(said.contains("single precision: the window and coarse samples of S in f32"), "{said}");
    assert!(line(&text, "stacks").contains("S32") && line(&text, "stacks").contains("(f32)"), "{text}");
    let history = line(&text, "history");
    assert!(history.starts_with("history        decimated") && history.contains("in f32"), "{text}");
}
