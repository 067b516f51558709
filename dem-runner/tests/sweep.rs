//! Sweeps (issue 18): every run of a sweep writes the probes.csv of a single `dem-runner run`
//! with its values, byte for byte, on the local and on the Slurm backend; an interrupted
//! sweep (killed, or Slurm tasks cancelled) resumes with every run done once and none lost.
//! The Slurm tests use a one-node cluster started by data/slurm/single-node.sh; they say so
//! and skip only when it cannot be started here.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_dem-runner");

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn case() -> PathBuf {
    root().join("data/cases/cavity-coupled-20cm.toml")
}

/// The cavity's operators for `duration`, built once per test in `dir`.
fn operators(dir: &Path, duration: &str) -> PathBuf {
    let parsed = bemdem_model::case::Case::load(&case(), &[format!("time.duration={duration}")]).unwrap();
    let path = dir.join("ops.h5");
    bem_assembler::store::build::build_operators(
        &parsed,
        bem_assembler::store::build::Destination::File(&path),
        true,
        bem_assembler::operators::Wanted { g_and_h: false },
        &bemdem_model::limits::Limits::for_this_machine(),
        &|_| {},
        &|_, _| {},
    )
    .unwrap();
    path
}

fn dem_runner(args: &[&str]) -> (bool, String) {
    let out = Command::new(BIN).args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Whether a Slurm cluster answers here (started by the project's script when it can be).
fn slurm() -> bool {
    static UP: OnceLock<bool> = OnceLock::new();
    *UP.get_or_init(|| {
        let script = root().join("data/slurm/single-node.sh");
        let ok = Command::new("bash").arg(&script).status().is_ok_and(|s| s.success());
        if !ok {
            eprintln!(
                "skipped: the Slurm backend's tests: {} could not start a one-node cluster here",
                script.display()
            );
        }
        ok
    })
}

fn done_runs(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join(".bemdem-output").is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// (modification time, inode) of each done run's marker: a run done again would change them.
fn markers(dir: &Path, runs: &[String]) -> Vec<(std::time::SystemTime, u64)> {
    use std::os::unix::fs::MetadataExt;
    runs.iter()
        .map(|r| {
            let m = std::fs::metadata(dir.join("runs").join(r).join(".bemdem-output")).unwrap();
            (m.modified().unwrap(), m.ino())
        })
        .collect()
}

fn wait_until(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !ok() {
        assert!(t0.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

#[test]
fn every_run_of_a_sweep_is_a_single_run_byte_for_byte_on_both_backends() {
    let tmp = tempfile::tempdir().unwrap();
    let ops = operators(tmp.path(), "0.1");
    let (case, ops_s) = (case().display().to_string(), ops.display().to_string());
    let sweep = |out: &Path, backend: &[&str]| {
        let mut args = vec![
            "sweep",
            &case,
            "--operators",
            &ops_s,
            "--set",
            "time.duration=0.1",
            "--seeds",
            "1..2",
            "--values",
            "contact.f_e=9,11",
            "--out",
        ];
        let out_s = out.display().to_string();
        args.push(&out_s);
        args.extend(backend);
        let (ok, err) = dem_runner(&args);
        assert!(ok, "{err}");
    };
    let local = tmp.path().join("local");
    sweep(&local, &[]);
    let mut backends = vec![local.clone()];
    if slurm() {
        let on_slurm = tmp.path().join("slurm");
        sweep(&on_slurm, &["--backend", "slurm", "--wait"]);
        backends.push(on_slurm);
    }
    // Run k: f_e (slowest) then seed.
    for (k, (f_e, seed)) in [("9", "1"), ("9", "2"), ("11", "1"), ("11", "2")].into_iter().enumerate() {
        let single = tmp.path().join(format!("single-{k}"));
        let (ok, err) = dem_runner(&[
            "run",
            &case,
            "--operators",
            &ops_s,
            "--out",
            single.to_str().unwrap(),
            "--set",
            "time.duration=0.1",
            "--set",
            &format!("contact.f_e={f_e}"),
            "--set",
            &format!("packing.seed={seed}"),
        ]);
        assert!(ok, "{err}");
        let want = std::fs::read(single.join("probes.csv")).unwrap();
        for b in &backends {
            let got = std::fs::read(b.join(format!("runs/run-{k:04}/probes.csv"))).unwrap();
            assert!(got == want, "{}: run {k} differs from its single run", b.display());
        }
    }
    // The ensemble: one row per run with its values and errors; mean and envelope per f_e.
    let rows = csv_rows(&local.join("ensemble.csv"));
    assert_eq!(rows.len(), 5);
    let col = |name: &str| rows[0].iter().position(|c| c == name).unwrap();
    assert_eq!((rows[3][col("seed")].as_str(), rows[3][col("contact.f_e")].as_str()), ("1", "11"));
    assert!(
        rows[1..]
            .iter()
            .all(|r| r[col("state")] == "done" && r[col("A.ur.rms")].parse::<f64>().unwrap() > 0.0)
    );
    let h5 = hdf5::File::open(local.join("ensemble.h5")).unwrap();
    let mean = h5.dataset("groups/g0000/A.ur/mean").unwrap().read_raw::<f64>().unwrap();
    let a = h5.dataset("runs/run-0000/probes/A.ur").unwrap().read_raw::<f64>().unwrap();
    let b = h5.dataset("runs/run-0001/probes/A.ur").unwrap().read_raw::<f64>().unwrap();
    let last = a.len() - 1;
    assert_eq!(mean[last], (a[last] + b[last]) / 2.0);
    assert!(local.join("plots/A.ur-contact.f_e_9.png").is_file());
    // A folder that holds a sweep is not overwritten.
    let (ok, err) = dem_runner(&[
        "sweep",
        &case,
        "--operators",
        &ops_s,
        "--seeds",
        "1..2",
        "--out",
        local.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("holds a sweep already"), "{err}");
}

#[test]
fn a_killed_sweep_resumes_and_every_run_is_done_once() {
    let tmp = tempfile::tempdir().unwrap();
    let ops = operators(tmp.path(), "0.05");
    let dir = tmp.path().join("sweep");
    let mut child = {
        use std::os::unix::process::CommandExt;
        Command::new(BIN)
            .args([
                "sweep",
                case().to_str().unwrap(),
                "--operators",
                ops.to_str().unwrap(),
                "--set",
                "time.duration=0.05",
            ])
            .args(["--seeds", "1..8", "--jobs", "1", "--out", dir.to_str().unwrap()])
            .stderr(std::process::Stdio::null())
            .process_group(0)
            .spawn()
            .unwrap()
    };
    wait_until("three runs", Duration::from_secs(120), || {
        dir.join("runs").is_dir() && done_runs(&dir).len() >= 3
    });
    // The sweep and the run it has started, as Ctrl-C or a lost session would stop them.
    Command::new("kill").args(["-KILL", "--", &format!("-{}", child.id())]).status().unwrap();
    let _ = child.wait();
    let before = done_runs(&dir);
    assert!(before.len() < 8, "the sweep ended before it was killed");
    let stamps = markers(&dir, &before);
    let (ok, err) = dem_runner(&["sweep", "--resume", dir.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(err.contains(&format!("8 runs, {} to run", 8 - before.len())), "{err}");
    assert_eq!(done_runs(&dir).len(), 8);
    assert_eq!(markers(&dir, &before), stamps, "a run done before the kill was run again");
    let rows = csv_rows(&dir.join("ensemble.csv"));
    assert_eq!(rows.len(), 9);
    assert!(rows[1..].iter().all(|r| r[1] == "done"));
}

#[test]
fn a_slurm_sweep_with_cancelled_tasks_resumes_with_every_run_once() {
    if !slurm() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let ops = operators(tmp.path(), "0.05");
    let dir = tmp.path().join("sweep");
    let d = dir.to_str().unwrap();
    let (ok, err) = dem_runner(&[
        "sweep",
        case().to_str().unwrap(),
        "--operators",
        ops.to_str().unwrap(),
        "--set",
        "time.duration=0.05",
        "--seeds",
        "1..8",
        "--values",
        "contact.f_e=9,10,11,12",
        "--out",
        d,
        "--backend",
        "slurm",
    ]);
    assert!(ok, "{err}");
    let job = std::fs::read_to_string(dir.join("slurm/jobs.txt")).unwrap();
    let job = job.split_whitespace().next().unwrap().to_owned();
    wait_until("four runs", Duration::from_secs(120), || done_runs(&dir).len() >= 4);
    // Eight tasks cancelled mid-way (the last eight: still queued on a 2-CPU node).
    let out = Command::new("scancel").arg(format!("{job}_[24-31]")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Wait for the tasks that were not cancelled to end.
    wait_until("the queue to drain", Duration::from_secs(240), || {
        let q = Command::new("squeue").args(["-h", "-j", &job]).output().unwrap();
        String::from_utf8_lossy(&q.stdout).trim().is_empty()
    });
    let status = Command::new(BIN).args(["sweep", "status", d]).output().unwrap();
    let status = String::from_utf8_lossy(&status.stdout).into_owned();
    let lost: Vec<&str> = status.lines().filter(|l| l.contains("failed or cancelled")).collect();
    assert!(!lost.is_empty() && lost.len() <= 8, "{status}");
    let before = done_runs(&dir);
    assert_eq!(before.len() + lost.len(), 32, "{status}");
    let stamps = markers(&dir, &before);
    let (ok, err) = dem_runner(&["sweep", "--resume", d, "--backend", "slurm", "--wait"]);
    assert!(ok, "{err}");
    assert_eq!(done_runs(&dir).len(), 32);
    assert_eq!(markers(&dir, &before), stamps, "a finished run was run again");
    // The second submission holds exactly the runs that were lost.
    let jobs = std::fs::read_to_string(dir.join("slurm/jobs.txt")).unwrap();
    let resubmitted: Vec<String> = jobs
        .lines()
        .nth(1)
        .unwrap()
        .split_whitespace()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|i| format!("run-{:04}", i.parse::<usize>().unwrap()))
        .collect();
    let lost_names: Vec<String> =
        lost.iter().map(|l| l.split_whitespace().next().unwrap().to_owned()).collect();
    assert_eq!(resubmitted, lost_names);
}

#[test]
fn a_sweep_over_d_ref_builds_one_operator_file_per_size_in_its_store() {
    let tmp = tempfile::tempdir().unwrap();
    let (store, dir) = (tmp.path().join("store"), tmp.path().join("sweep"));
    let case = root().join("data/cases/cavity-coupled-35cm.toml");
    let (ok, err) = dem_runner(&[
        "sweep",
        case.to_str().unwrap(),
        "--store",
        store.to_str().unwrap(),
        "--set",
        "time.duration=0.05",
        "--seeds",
        "1..2",
        "--values",
        "packing.d_ref=0.3,0.35",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let files = std::fs::read_dir(&store)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "h5"))
        .count();
    assert_eq!(files, 2, "one operator file per D_ref");
    assert_eq!(done_runs(&dir).len(), 4);
    assert!(dir.join("plots/error-vs-d_ref.png").is_file());
    // Each run used its size's file: the same as a single run against it.
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    let ops: Vec<&str> =
        plan["runs"].as_array().unwrap().iter().map(|r| r["operators"].as_str().unwrap()).collect();
    assert!(ops[0] == ops[1] && ops[2] == ops[3] && ops[0] != ops[2], "{ops:?}");
    let single = tmp.path().join("single");
    let (ok, err) = dem_runner(&[
        "run",
        case.to_str().unwrap(),
        "--operators",
        ops[3],
        "--out",
        single.to_str().unwrap(),
        "--set",
        "time.duration=0.05",
        "--set",
        "packing.d_ref=0.35",
        "--set",
        "packing.seed=2",
    ]);
    assert!(ok, "{err}");
    assert!(
        std::fs::read(single.join("probes.csv")).unwrap()
            == std::fs::read(dir.join("runs/run-0003/probes.csv")).unwrap()
    );
}
