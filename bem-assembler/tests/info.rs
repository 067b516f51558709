//! `bem-assembler info` as a user reads it.

use std::path::Path;
use std::process::Command;

#[test]
fn info_says_that_a_coupled_file_keeps_its_packing() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_bem-assembler");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-coupled-regular-12.5cm.toml");
    let ops = dir.path().join("ops.h5");
    let built = Command::new(bin)
        .args(["build", case.to_str().unwrap(), "--set", "time.duration=6e-5", "--no-g-h", "-o"])
        .arg(&ops)
        .output()
        .unwrap();
    assert!(built.status.success(), "{}", String::from_utf8_lossy(&built.stderr));
    let info = Command::new(bin).arg("info").arg(&ops).output().unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    let line = text.lines().find(|l| l.starts_with("packing")).unwrap_or_else(|| panic!("{text}"));
    assert!(line.contains("particles kept") && line.contains("kind: Regular"), "{line}");
}

/// A decimated history in single precision: the build says so and what it saved, and info
/// names the f32 stacks and the history.
#[test]
fn info_says_that_a_decimated_history_is_in_single_precision() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_bem-assembler");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-bem.toml");
    let ops = dir.path().join("ops.h5");
    let set = [
        "time.dt=2e-3",
        "time.duration=0.6",
        "geometry.element_length=0.2",
        "bem.history=\"decimated\"",
        "bem.history_precision=\"f32\"",
    ];
    let built = Command::new(bin)
        .arg("build")
        .arg(&case)
        .args(set.iter().flat_map(|s| ["--set", s]))
        .args(["--no-g-h", "-o"])
        .arg(&ops)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&built.stderr);
    assert!(built.status.success(), "{said}");
    assert!(said.contains("single precision: the window and coarse samples of S in f32"), "{said}");
    let info = Command::new(bin).arg("info").arg(&ops).output().unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    let line = |start: &str| text.lines().find(|l| l.starts_with(start)).unwrap_or_else(|| panic!("{text}"));
    assert!(line("stacks").contains("S32") && line("stacks").contains("(f32)"), "{text}");
    assert!(
        line("history").starts_with("history        decimated") && line("history").contains("in f32"),
        "{text}"
    );
}
