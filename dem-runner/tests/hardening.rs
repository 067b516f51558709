//! Issue 12's reproducers, as a user would type them: each ends with a clear error naming the
//! key and exit code 1, within a bounded time, and never a panic or an abort. And output
//! folders stay whole when a run is killed at any moment.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn case(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name)
}

/// Runs a program with a deadline; (exit code, stderr, seconds).
fn run_bounded(program: &str, args: &[&str], limit: Duration) -> (Option<i32>, String, f64) {
    let t0 = Instant::now();
    let mut child =
        Command::new(program).args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            return (status.code(), err, t0.elapsed().as_secs_f64());
        }
        if t0.elapsed() > limit {
            child.kill().unwrap();
            panic!("{program} {args:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn every_reproducer_of_issue_12_ends_with_a_clear_error_and_exit_code_1() {
    let out = tempfile::tempdir().unwrap();
    let o = out.path().join("o");
    let o = o.to_str().unwrap();
    let runner = env!("CARGO_BIN_EXE_dem-runner");
    let cavity = case("cavity-coupled-35cm.toml");
    let bem = case("cavity-bem.toml");
    let (cavity, bem) = (cavity.to_str().unwrap(), bem.to_str().unwrap());
    // (case, override, what the message must name)
    let table: &[(&str, &str, &[&str])] = &[
        (cavity, "time.dt=1e-300", &["time.dt", "1e-300"]),
        (cavity, "time.duration=1e9", &["time.duration", "steps"]),
        (cavity, "packing.d_ref=1e-5", &["packing.d_ref", "particles", "limit"]),
        (cavity, "bem.cq_points=1000000000", &["bem.cq_points", "limit"]),
        (cavity, "packing.spread=0.99", &["packing.spread", "0.8"]),
        (cavity, "material.young=1e308", &["material.young", "1e308"]),
        (bem, "geometry.element_length=1e-6", &["geometry.element_length", "BEM nodes"]),
        (bem, "time.duration=1000", &["time.duration", "memory", "TiB"]),
        (bem, "load.magnitude=1e300", &["load.magnitude"]),
        (cavity, "output.frames=100000000", &["output.frames"]),
    ];
    for (file, set, names) in table {
        let (code, err, secs) =
            run_bounded(runner, &["run", file, "--out", o, "--set", set], Duration::from_secs(60));
        assert_eq!(code, Some(1), "{set}: exit code {code:?}, {err}");
        assert!(err.starts_with("error: ") && !err.contains("panicked"), "{set}: {err}");
        for n in *names {
            assert!(err.contains(n), "{set}: the message does not name {n}: {err}");
        }
        assert!(secs < 10.0, "{set}: took {secs:.1} s to refuse");
        assert!(!Path::new(o).exists(), "{set}: an output folder was written");
    }
    // A case file that is a device is not read.
    let (code, err, _) = run_bounded(runner, &["run", "/dev/zero", "--out", o], Duration::from_secs(10));
    assert_eq!(code, Some(1));
    assert!(err.contains("/dev/zero") && err.contains("not a regular file"), "{err}");
    // A memory limit given on the command line is the one applied and named.
    let (code, err, _) =
        run_bounded(runner, &["run", cavity, "--out", o, "--max-memory", "1MiB"], Duration::from_secs(10));
    assert_eq!(code, Some(1));
    assert!(err.contains("memory") && err.contains("1.0 MiB"), "{err}");
    // The assembler: a DEM-only case needs no operators, and says so.
    let assembler = env!("CARGO_BIN_EXE_dem-runner").replace("dem-runner", "bem-assembler");
    if Path::new(&assembler).exists() {
        let h5 = out.path().join("x.h5");
        let rod = case("rod-dem.toml");
        let args = ["build", rod.to_str().unwrap(), "-o", h5.to_str().unwrap()];
        let (code, err, _) = run_bounded(&assembler, &args, Duration::from_secs(10));
        assert_eq!(code, Some(1));
        assert!(err.contains("DEM-only") && !err.contains("d_ref"), "{err}");
    }
}

#[test]
fn a_seed_above_i64_max_is_accepted_and_written_back() {
    let text = std::fs::read_to_string(case("cavity-coupled-35cm.toml")).unwrap();
    let c =
        bemdem_model::case::Case::from_toml(&text, &["packing.seed=18446744073709551615".into()]).unwrap();
    assert_eq!(c.packing.as_ref().unwrap().seed, u64::MAX);
    let again = bemdem_model::case::Case::from_toml(&c.to_toml(), &[]).unwrap();
    assert_eq!(again.packing.unwrap().seed, u64::MAX);
    let e = bemdem_model::case::Case::from_toml(&text, &["packing.seed=-1".into()]).unwrap_err();
    assert!(e.to_string().contains("packing.seed"), "{e}");
}

/// The run's output folder, if there is one, is one whole set: the marker, a summary whose
/// step count matches probes.csv and results.h5, and every frame frames.pvd lists.
fn check_whole(out: &Path) -> Option<usize> {
    if !out.exists() {
        return None;
    }
    assert!(out.join(".bemdem-output").is_file(), "{}: no marker", out.display());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let steps = summary["run"]["steps"].as_u64().unwrap() as usize;
    let csv = std::fs::read_to_string(out.join("probes.csv")).unwrap();
    assert_eq!(csv.lines().count(), steps + 2, "probes.csv of another run");
    let h5 = hdf5::File::open(out.join("results.h5")).unwrap();
    assert_eq!(h5.dataset("time").unwrap().size(), steps + 1, "results.h5 of another run");
    let pvd = std::fs::read_to_string(out.join("frames.pvd")).unwrap();
    for f in pvd.split("file=\"").skip(1) {
        let name = f.split('"').next().unwrap();
        assert!(out.join(name).is_file(), "{name} listed but missing");
    }
    let bonds = std::fs::read_to_string(out.join("bonds.pvd")).unwrap();
    let frames = std::fs::read_dir(out.join("frames")).unwrap().count();
    assert_eq!(bonds.matches("<DataSet").count(), pvd.matches("<DataSet").count());
    // A particle file and a bond file per frame, and nothing else.
    assert_eq!(frames, 2 * pvd.matches("<DataSet").count(), "stale frames beside the new ones");
    Some(steps)
}

#[test]
fn a_run_killed_at_any_moment_never_leaves_a_folder_that_looks_complete_but_is_not() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let runner = env!("CARGO_BIN_EXE_dem-runner");
    let rod = case("rod-dem.toml");
    let dt = bemdem_model::case::Case::load(&rod, &[]).unwrap().time.dt;
    let run = |steps: usize, frames: usize| {
        Command::new(runner)
            .args(["run", rod.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .args(["--set", &format!("time.duration={:e}", steps as f64 * dt)])
            .args(["--set", &format!("output.frames={frames}")])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    // How long a whole run takes here, to spread the kills over it.
    let t0 = Instant::now();
    assert!(run(2000, 200).wait().unwrap().success());
    let whole = t0.elapsed();
    assert_eq!(check_whole(&out), Some(2000));
    let trials = 20;
    for k in 0..trials {
        // Each trial has its own step count and fewer frames, so a mix would show.
        let steps = 1000 + 50 * k;
        let mut child = run(steps, 100 + k);
        std::thread::sleep(whole.mul_f64((k as f64 + 0.5) / trials as f64));
        let _ = child.kill();
        let _ = child.wait();
        if let Some(found) = check_whole(&out) {
            assert!(found == steps || found == 2000, "trial {k}: a set of {found} steps");
        }
        // Bring back a known previous set for the next trial.
        assert!(run(2000, 200).wait().unwrap().success());
    }
    let left: Vec<_> = std::fs::read_dir(root.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, vec![std::ffi::OsString::from("out")], "partial folders left: {left:?}");
}
