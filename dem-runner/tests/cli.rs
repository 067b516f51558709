//! The `dem-runner run` command as a user calls it: files written, errors worded.

use std::path::Path;
use std::process::Command;

fn rod_case() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-dem.toml")
}

#[test]
fn run_writes_every_output_file() {
    let out = tempfile::tempdir().unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args([
            "run",
            rod_case().to_str().unwrap(),
            "--out",
            out.path().to_str().unwrap(),
            "--set",
            "time.duration=2e-4",
        ])
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let csv = std::fs::read_to_string(out.path().join("probes.csv")).unwrap();
    assert!(csv.starts_with("t,tip.ux\n"));
    assert_eq!(csv.lines().count(), 1 + 201);
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["run"]["steps"], 200);
    assert!(summary["run"]["dt_ratio"].as_f64().unwrap() < 1.0);
    assert!(summary["resolved_case"].as_str().unwrap().contains("duration = 0.0002"));
    let h5 = hdf5::File::open(out.path().join("results.h5")).unwrap();
    let tip: Vec<f64> = h5.dataset("probes/tip.ux").unwrap().read_raw().unwrap();
    assert_eq!(tip.len(), 201);
    // Every dataset carries its unit and a description.
    let unit = |ds: &str| -> String {
        h5.dataset(ds)
            .unwrap()
            .attr("unit")
            .unwrap()
            .read_scalar::<hdf5::types::VarLenUnicode>()
            .unwrap()
            .to_string()
    };
    assert_eq!(unit("probes/tip.ux"), "m");
    assert_eq!(unit("time"), "s");
    assert_eq!(unit("frames/velocity"), "m/s");
    assert_eq!(unit("frames/stress"), "Pa");
    // Frames are stacked: (frames, particles, 2).
    let shape = h5.dataset("frames/position").unwrap().shape();
    let frames_in_h5 = h5.dataset("frames/time").unwrap().size();
    assert_eq!(shape, vec![frames_in_h5, 891, 2]);
    let what = h5.dataset("probes/tip.ux").unwrap().attr("description").unwrap();
    assert_eq!(
        what.read_scalar::<hdf5::types::VarLenUnicode>().unwrap().as_str(),
        "probe tip: x displacement"
    );
    let pvd = std::fs::read_to_string(out.path().join("frames.pvd")).unwrap();
    let frames = pvd.matches("<DataSet").count();
    assert!(frames >= 2);
    assert!(out.path().join("frames/frame_00000.vtp").exists());
    // No temporary files are left behind.
    assert!(
        std::fs::read_dir(out.path()).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp"))
    );
}

/// probe_velocity.csv against 1D rod theory: a step force F on the free end of a rod fixed
/// at the other sends v0 = F / (ρ c A) down it, so the tip moves at +v0 until the reflection
/// returns at 2L/c, then at -v0 until 4L/c. The DEM's lattice rings at the jumps, so the test
/// takes means over the middle of each plateau. summary.json's PPV is the largest |v| of the
/// same series.
#[test]
fn the_tip_velocity_of_the_dem_rod_is_the_impedance_velocity_of_its_step_force() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().to_str().unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["run", rod_case().to_str().unwrap(), "--out", dir, "--set", "time.duration=1.5e-3"])
        .args(["--set", "output.frames=0"])
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let csv = std::fs::read_to_string(out.path().join("probe_velocity.csv")).unwrap();
    assert!(csv.starts_with("t,tip.vx\n"), "{}", &csv[..40]);
    let rows: Vec<(f64, f64)> = csv
        .lines()
        .skip(1)
        .map(|l| l.split_once(',').map(|(t, v)| (t.parse().unwrap(), v.parse().unwrap())).unwrap())
        .collect();
    assert_eq!(rows.len(), 1501);
    let (young, density, area, force, length) = (210e9f64, 7850.0, 0.25, 21e3, 2.0);
    let c = (young / density).sqrt();
    let (v0, back) = (force / (density * c * area), 2.0 * length / c);
    let mean = |a: f64, b: f64| {
        let inside: Vec<f64> =
            rows.iter().filter(|(t, _)| *t >= a * back && *t <= b * back).map(|r| r.1).collect();
        inside.iter().sum::<f64>() / inside.len() as f64
    };
    let (first, second) = (mean(0.2, 0.8), mean(1.2, 1.8));
    assert!((first / v0 - 1.0).abs() < 5e-3, "first plateau {first:e}, v0 {v0:e}");
    assert!((second / v0 + 1.0).abs() < 5e-3, "second plateau {second:e}, -v0 {:e}", -v0);
    // The PPV of summary.json is the largest |v| of probe_velocity.csv, at its time.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("summary.json")).unwrap()).unwrap();
    let peak = &summary["probe_peaks"][0];
    let (ppv, at) =
        rows.iter().fold((0.0f64, 0.0), |m, &(t, v)| if v.abs() > m.0 { (v.abs(), t) } else { m });
    assert_eq!((peak["ppv"].as_f64().unwrap(), peak["ppv_time"].as_f64().unwrap()), (ppv, at));
    let h5 = hdf5::File::open(out.path().join("results.h5")).unwrap();
    let v: Vec<f64> = h5.dataset("probe_velocity/tip.ux").unwrap().read_raw().unwrap();
    assert_eq!(v.len(), 1501);
    assert!(v.iter().zip(&rows).all(|(a, b)| (a - b.1).abs() <= 1e-15 * v0.max(a.abs())));
}

#[test]
fn bad_case_values_fail_with_file_and_key_and_no_panic() {
    let out = tempfile::tempdir().unwrap();
    for (set, key) in [
        ("material.poisson=0.7", "material.poisson"),
        ("contact.bogus=1", "bogus"),
        ("packing.d_ref=1.0", "packing.d_ref"),
    ] {
        let r = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
            .args(["run", rod_case().to_str().unwrap(), "--out", out.path().to_str().unwrap(), "--set", set])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success());
        assert!(err.contains(key), "{set}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.path().join("probes.csv").exists());
    }
}

#[test]
fn calibrate_recovers_the_exact_f_e_of_a_regular_lattice() {
    // A regular square lattice is the continuum (E = kn / t_h) at f_e = 2 / D = 80 1/m: the
    // golden-section search against the exact rod solution must land next to it. 1 ms.
    let out = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["calibrate", rod_case().to_str().unwrap(), "--range", "40,160", "--probe", "tip"])
        .args(["--tolerance", "1e-3", "--set", "time.duration=1e-3"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let best: f64 = stdout.lines().last().unwrap().trim().parse().unwrap();
    eprintln!("{stderr}");
    assert!((best / 80.0 - 1.0).abs() < 0.02, "calibrated f_e = {best}");
    // A probe that does not exist is named.
    let out = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["calibrate", rod_case().to_str().unwrap(), "--range", "40,160", "--probe", "nope"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("nope") && stderr.contains("tip"), "{stderr}");
}

#[test]
fn demo_plots_are_written_as_png() {
    use dem_runner::demo::{Example, write_plots};
    use dem_runner::run::{RunOptions, run_dem};
    let case = bemdem_model::case::Case::load(&rod_case(), &["time.duration=2e-4".to_string()]).unwrap();
    let r = run_dem(&case, &RunOptions::default()).unwrap();
    let out = tempfile::tempdir().unwrap();
    write_plots(out.path(), &case, &r, Example::Rod).unwrap();
    let bytes = std::fs::read(out.path().join("plots/probes.png")).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
}

/// A Python with the given modules: target/pyenv (prepared by `make test`) or python3.
fn python_with(modules: &str) -> Option<String> {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/pyenv/bin/python");
    [venv.to_string_lossy().into_owned(), "python3".to_owned()].into_iter().find(|p| {
        Command::new(p)
            .args(["-c", &format!("import {modules}")])
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

#[test]
fn the_python_plot_script_draws_probes_and_frames_from_results_h5() {
    let Some(python) = python_with("h5py, matplotlib, numpy") else {
        eprintln!("skipped: python3 with h5py, matplotlib and numpy is not installed");
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["run", rod_case().to_str().unwrap(), "--out", out.path().to_str().unwrap()])
        .args(["--set", "time.duration=2e-4"])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/python/plot_results.py");
    let figures = out.path().join("figures");
    let plot = |extra: &[&str]| {
        Command::new(&python)
            .arg(&script)
            .arg(out.path().join("results.h5"))
            .args(["--out", figures.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap()
    };
    let ok = plot(&["--frames", "0,1", "--field", "speed"]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    for name in ["probes.png", "frame-00000-speed.png", "frame-00001-speed.png"] {
        let bytes = std::fs::read(figures.join(name)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{name}");
    }
    // A wrong probe name is named, with the ones there are.
    let bad = plot(&["--probes", "nope"]);
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && stderr.contains("nope") && stderr.contains("tip.ux"), "{stderr}");
}

#[test]
fn zero_frames_writes_no_frames_and_small_numbers_have_an_exponent() {
    let out = tempfile::tempdir().unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["run", rod_case().to_str().unwrap(), "--out", out.path().to_str().unwrap()])
        .args(["--set", "time.duration=2e-5", "--set", "output.frames=0"])
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    assert!(!out.path().join("frames").exists() && !out.path().join("frames.pvd").exists());
    let h5 = hdf5::File::open(out.path().join("results.h5")).unwrap();
    assert_eq!(h5.dataset("frames/position").unwrap().shape(), vec![0, 891, 2]);
    let csv = std::fs::read_to_string(out.path().join("probes.csv")).unwrap();
    // Small displacements come with an exponent, and read back exactly.
    let row: Vec<&str> = csv.lines().nth(5).unwrap().split(',').collect();
    assert!(row[1].contains('e') && row[1].len() < 26, "{row:?}");
    let v: f64 = row[1].parse().unwrap();
    assert_eq!(dem_runner::output::csv_number(v), row[1]);
}

#[test]
fn a_closed_pipe_ends_a_bench_quietly() {
    // `dem-runner bench-history | head -1`: the second row finds the pipe closed; the command
    // must end as a Unix filter does (SIGPIPE), not panic with "failed printing to stdout".
    use std::io::BufRead;
    use std::os::unix::process::ExitStatusExt;
    let mut child = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["bench-history", "--steps", "600,600,600", "--repeats", "1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut first).unwrap();
    assert!(first.starts_with("BENCH history"), "{first}");
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    const SIGPIPE: i32 = 13; // Linux
    assert_eq!(out.status.signal(), Some(SIGPIPE), "{:?}: {stderr}", out.status);
}

#[test]
fn bench_history_marches_only_the_kinds_asked_for() {
    let out = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["bench-history", "--steps", "300", "--repeats", "1", "--only", "single,direct"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let line = String::from_utf8_lossy(&out.stdout).lines().next().unwrap_or_default().to_string();
    let field = |key: &str| {
        line.split(' ').find_map(|f| f.strip_prefix(&format!("{key}="))).unwrap_or_default().to_string()
    };
    for (key, marched) in [
        ("direct_ms_per_step", true),
        ("fast_ms_per_step", false),
        ("decimated_ms_per_step", false),
        ("decimated_f32_ms_per_step", true),
    ] {
        let v = field(key);
        assert_eq!(v.parse::<f64>().is_ok_and(|t| t > 0.0), marched, "{key}={v} in {line}");
        assert!(marched || v == "-", "{key}={v}");
    }
    // An unknown kind is refused, naming the option and the value.
    let out = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["bench-history", "--only", "decimate"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("--only") && stderr.contains("decimate"), "{stderr}");
}
