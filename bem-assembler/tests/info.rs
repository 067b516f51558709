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
