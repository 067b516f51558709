//! The long studies' scripts on a small instance: data/studies/paper-tables.sh writes a row of
//! the paper's Table 2 layout whose mean and spread are those of its per-pack values.

use std::path::Path;
use std::process::Command;

#[test]
fn the_paper_tables_script_writes_per_pack_values_with_their_mean_and_spread() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let tmp = tempfile::tempdir().unwrap();
    let bin = Path::new(env!("CARGO_BIN_EXE_dem-runner")).parent().unwrap().to_path_buf();
    let out = Command::new("sh")
        .arg("data/studies/paper-tables.sh")
        .arg("cavity")
        .current_dir(&root)
        .env("SIZES", "35")
        .env("SEEDS", "1..2")
        .env("SET", "time.duration=0.1")
        .env("OUT", tmp.path())
        .env("STORE", tmp.path().join("store"))
        .env("BIN", &bin)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = std::fs::read_to_string(tmp.path().join("table-2-cavity.md")).unwrap();
    let row = table.lines().last().unwrap();
    let cells: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
    assert_eq!(cells[0], "35 cm", "{table}");
    let packs: Vec<f64> = cells[1].split(", ").map(|v| v.parse().unwrap()).collect();
    assert_eq!(packs.len(), 2, "{table}");
    let (mean, spread) = cells[2].split_once(" ± ").unwrap();
    let m = (packs[0] + packs[1]) / 2.0;
    assert!((mean.parse::<f64>().unwrap() - m).abs() < 1e-4, "{table}");
    assert!(
        (spread.parse::<f64>().unwrap() - (packs[0] - packs[1]).abs() / 2f64.sqrt()).abs() < 1e-4,
        "{table}"
    );
    let ensemble: f64 = cells[3].parse().unwrap();
    assert!(
        ensemble > 3.0 && ensemble < 50.0 && cells[4].ends_with('%') && cells[5].ends_with('%'),
        "{table}"
    );
}
