//! Packings from files (issue 16, item 6): a packing of 1e5 particles written by `dem-runner
//! packing` and read back with `packing.kind = "file"` runs bit for bit like the generated one.

use std::process::Command;

fn rod_case() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-dem.toml")
}

#[test]
fn a_packing_of_1e5_particles_read_back_from_csv_runs_identically() {
    let dir = tempfile::tempdir().unwrap();
    // The rod at D_ref = 2.5 mm and height 0.32 m: 800 x 128 lattice sites plus the lining.
    let set = [
        "packing.d_ref=0.0025",
        "geometry.height=0.32",
        "time.dt=1e-7",
        "time.duration=2e-6",
        "output.frames=1",
    ];
    let bin = env!("CARGO_BIN_EXE_dem-runner");
    let pack = dir.path().join("pack.csv");
    let mut write = Command::new(bin);
    write.args(["packing", rod_case().to_str().unwrap(), "--out", pack.to_str().unwrap()]);
    for s in set {
        write.args(["--set", s]);
    }
    let o = write.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = std::fs::read_to_string(&pack).unwrap().lines().count() - 1;
    assert!(rows >= 100_000, "{rows} particles");
    let run = |out: &str, extra: &[String]| {
        let mut c = Command::new(bin);
        c.args(["run", rod_case().to_str().unwrap(), "--out", dir.path().join(out).to_str().unwrap()]);
        for s in set.iter().map(|s| s.to_string()).chain(extra.iter().cloned()) {
            c.args(["--set", &s]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run("generated", &[]);
    run("from-file", &["packing.kind=\"file\"".into(), format!("packing.file=\"{}\"", pack.display())]);
    let read = |out: &str, file: &str| std::fs::read(dir.path().join(out).join(file)).unwrap();
    assert!(read("generated", "probes.csv") == read("from-file", "probes.csv"), "probes differ");
    for frame in ["frames/frame_00001.vtp", "frames/bonds_00001.vtp"] {
        assert!(read("generated", frame) == read("from-file", frame), "{frame} differs");
    }
    let summary: serde_json::Value = serde_json::from_slice(&read("from-file", "summary.json")).unwrap();
    assert_eq!(summary["run"]["particles"].as_u64().unwrap() as usize, rows);
}
