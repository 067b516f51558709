//! Checkpoints (issue 16, item 5): a coupled cavity run killed by SIGKILL after a checkpoint
//! and resumed from it writes probes.csv and frames bit for bit equal to the uninterrupted
//! run's; a checkpoint of another case is refused.

use std::path::Path;
use std::process::Command;

fn case() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-coupled-20cm.toml")
}

/// The cavity's operators in a store at `dir`, through the assembler's library.
fn operators(dir: &Path) -> std::path::PathBuf {
    let parsed = bemdem_model::case::Case::load(&case(), &[]).unwrap();
    let built = bem_assembler::store::build::build_operators(
        &parsed,
        bem_assembler::store::build::Destination::Store(dir),
        false,
        bem_assembler::operators::Wanted { g_and_h: false },
        &bemdem_model::limits::Limits::for_this_machine(),
        &|_| {},
        &|_, _| {},
    )
    .unwrap();
    built.path
}

fn same_files(a: &Path, b: &Path) {
    let mut names: Vec<String> = std::fs::read_dir(a.join("frames"))
        .unwrap()
        .map(|e| format!("frames/{}", e.unwrap().file_name().to_string_lossy()))
        .collect();
    names.sort();
    assert!(names.len() > 10);
    names.push("probes.csv".into());
    names.push("probe_velocity.csv".into());
    names.push("broken_bonds.csv".into());
    names.push("energy.csv".into());
    for n in names {
        assert!(std::fs::read(a.join(&n)).unwrap() == std::fs::read(b.join(&n)).unwrap(), "{n} differs");
    }
}

/// The case's own "end" keeps no forces; "average" (the default) keeps f_B^(n), f_B^(n-1).
const AVERAGE: [&str; 2] = ["--set", "bem.interface_force=\"average\""];

#[test]
fn a_coupled_run_killed_after_a_checkpoint_resumes_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let ops = operators(&dir.path().join("store"));
    let bin = env!("CARGO_BIN_EXE_dem-runner");
    let run = |out: &Path, extra: &[&str]| {
        let o = Command::new(bin)
            .args([
                "run",
                case().to_str().unwrap(),
                "--operators",
                ops.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .args(AVERAGE)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let whole = dir.path().join("whole");
    run(&whole, &[]);
    // Killed as soon as its first checkpoint is in place (step 10 of 600).
    let out = dir.path().join("killed");
    let ckpt = dir.path().join("run.checkpoint.h5");
    let mut child = Command::new(bin)
        .args([
            "run",
            case().to_str().unwrap(),
            "--operators",
            ops.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(AVERAGE)
        .args(["--checkpoint-every", "10", "--checkpoint", ckpt.to_str().unwrap()])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !ckpt.exists() {
        assert!(t0.elapsed().as_secs() < 60, "no checkpoint appeared");
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the run ended ({status}) before it could be killed");
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!out.exists(), "a killed run leaves no output folder");
    let step = hdf5::File::open(&ckpt).unwrap().attr("step").unwrap().read_scalar::<u64>().unwrap();
    assert!(step > 0 && step < 600, "checkpoint at step {step}");
    run(
        &out,
        &[
            "--resume",
            ckpt.to_str().unwrap(),
            "--checkpoint-every",
            "10",
            "--checkpoint",
            ckpt.to_str().unwrap(),
        ],
    );
    same_files(&whole, &out);
    assert!(!ckpt.exists(), "the checkpoint is removed when the run completes");
}

#[test]
fn a_checkpoint_of_another_case_or_a_missing_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let rod = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-dem.toml");
    let bin = env!("CARGO_BIN_EXE_dem-runner");
    let ckpt = dir.path().join("rod.checkpoint.h5");
    // A DEM-only checkpoint, kept: written at step 100 of 200 (the run completes and removes
    // it, so ask the library for one instead).
    let case = bemdem_model::case::Case::load(&rod, &["time.duration=2e-4".into()]).unwrap();
    let opts = dem_runner::run::RunOptions {
        checkpoint: Some(dem_runner::run::checkpoint::CheckpointPlan { every: 100, path: ckpt.clone() }),
        ..Default::default()
    };
    let whole = dem_runner::run::run_case(&case, &opts).unwrap();
    assert!(ckpt.exists());
    // Resumed in the library: the same rows as the whole run.
    let resumed = dem_runner::run::run_case(
        &case,
        &dem_runner::run::RunOptions { resume: Some(ckpt.clone()), ..Default::default() },
    )
    .unwrap();
    assert_eq!(resumed.rows, whole.rows);
    let o = Command::new(bin)
        .args(["run", rod.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()])
        .args(["--set", "contact.f_e=79", "--resume", ckpt.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("written for another case"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = Command::new(bin)
        .args(["run", rod.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()])
        .args(["--resume", dir.path().join("none.h5").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("none.h5"));
}
