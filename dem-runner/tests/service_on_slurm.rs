//! The job service with `--backend slurm` (issue 18) against a one-node cluster started by
//! data/slurm/single-node.sh: a job's results are those of `dem-runner run`, byte for byte; a
//! job waiting in Slurm is cancelled (scancel); a server killed while its Slurm job runs comes
//! back and the job ends done, its probes those of the uninterrupted run. Skipped, saying so,
//! only when no cluster can be started here.

use bem_assembler::operators::Wanted;
use bem_assembler::store::build::assemble;
use bemdem_model::case::Case;
use bemdem_proto::v1 as pb;
use bemdem_service::Client;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn slurm() -> bool {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/slurm/single-node.sh");
    let ok = Command::new("bash").arg(&script).status().is_ok_and(|s| s.success());
    if !ok {
        eprintln!(
            "skipped: the service's Slurm backend tests: {} could not start a one-node cluster here",
            script.display()
        );
    }
    ok
}

fn case_text(name: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name)).unwrap()
}

/// The operators of `text` in the store `dir`; their id.
fn store_operators(dir: &Path, text: &str) -> String {
    let case = Case::from_toml(text, &[]).unwrap();
    let built = assemble(&case, Wanted { g_and_h: false }, &|_| {}).unwrap();
    built.write(&dir.join(format!("{}.h5", built.id)), &case).unwrap();
    built.id
}

fn spawn_server(store: &Path) -> (std::process::Child, String) {
    use std::io::BufRead;
    let mut child = Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["serve", "--store", store.to_str().unwrap(), "--listen", "127.0.0.1:0"])
        .args(["--workers", "4", "--backend", "slurm"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.trim().strip_prefix("listening on ").unwrap().to_owned();
    (child, format!("http://{addr}"))
}

/// probes.csv of the library call of `dem-runner run`.
fn local_probes(text: &str, overrides: &[String], ops: &Path) -> Vec<u8> {
    let case = Case::from_toml(text, overrides).unwrap();
    let opts = dem_runner::run::RunOptions { operators: Some(ops.to_path_buf()), ..Default::default() };
    let r = dem_runner::run::run_case(&case, &opts).unwrap();
    let out = tempfile::tempdir().unwrap();
    dem_runner::output::write_outputs(out.path(), &case, &r).unwrap();
    std::fs::read(out.path().join("probes.csv")).unwrap()
}

fn ops_path(dir: &Path, id: &str) -> PathBuf {
    dir.join(format!("{id}.h5"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_on_slurm_give_the_results_of_dem_runner_run_and_cancel_with_scancel() {
    if !slurm() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let text = case_text("cavity-bem.toml").replace("duration = 0.6", "duration = 0.05");
    let id = store_operators(dir.path(), &text);
    let (mut server, url) = spawn_server(dir.path());
    let mut c = Client::connect(&url, None).await.unwrap();
    let overrides = vec!["load.magnitude=2e3".to_owned()];
    let job = c.submit(text.clone(), id.clone(), overrides.clone()).await.unwrap();
    let last = c.watch(&job, |_| {}).await.unwrap();
    assert_eq!(last.state, pb::JobState::Done as i32, "{last:?}");
    let out = tempfile::tempdir().unwrap();
    let summary = c.fetch(&job, out.path()).await.unwrap();
    assert_eq!(summary.times.len(), 51);
    let got = std::fs::read(out.path().join("probes.csv")).unwrap();
    assert!(got == local_probes(&text, &overrides, &ops_path(dir.path(), &id)), "probes.csv differs");
    let slurm_job = std::fs::read_to_string(dir.path().join("jobs").join(&job).join("slurm/job")).unwrap();
    assert!(slurm_job.trim().parse::<u64>().is_ok(), "{slurm_job}");

    // A job waiting in Slurm behind a job that holds every CPU is cancelled by scancel.
    let blocker = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(blocker.path(), "#!/bin/sh\nsleep 60\n").unwrap();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get()).to_string();
    let o = Command::new("sbatch")
        .args([
            "--parsable",
            "--output=/dev/null",
            &format!("--cpus-per-task={cpus}"),
            blocker.path().to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let blocker_job = String::from_utf8_lossy(&o.stdout).trim().to_owned();
    let job = c.submit(text.clone(), id.clone(), vec![]).await.unwrap();
    let record = dir.path().join("jobs").join(&job).join("slurm/job");
    let t0 = Instant::now();
    while !record.exists() {
        assert!(t0.elapsed() < Duration::from_secs(60), "the job was not submitted to Slurm");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let queued = std::fs::read_to_string(&record).unwrap().trim().to_owned();
    c.cancel(&job).await.unwrap();
    let last = c.watch(&job, |_| {}).await.unwrap();
    assert_eq!(last.state, pb::JobState::Cancelled as i32, "{last:?}");
    let q = Command::new("squeue").args(["-h", "-o", "%i"]).output().unwrap();
    let q = String::from_utf8_lossy(&q.stdout);
    assert!(!q.lines().any(|l| l.trim() == queued), "Slurm job {queued} is still queued: {q}");
    let _ = Command::new("scancel").arg(&blocker_job).status();
    server.kill().unwrap();
    server.wait().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_killed_while_its_slurm_job_runs_comes_back_to_it_and_the_job_ends_done() {
    if !slurm() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let text = case_text("cavity-coupled-20cm.toml");
    let id = store_operators(dir.path(), &text);
    let (mut server, url) = spawn_server(dir.path());
    let mut c = Client::connect(&url, None).await.unwrap();
    let job = c.submit(text.clone(), id.clone(), vec![]).await.unwrap();
    let record = dir.path().join("jobs").join(&job).join("slurm/job");
    let t0 = Instant::now();
    while !record.exists() {
        assert!(t0.elapsed() < Duration::from_secs(60), "the job was not submitted to Slurm");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    server.kill().unwrap(); // SIGKILL, with the Slurm job queued or running
    server.wait().unwrap();
    let (mut server, url) = spawn_server(dir.path());
    let mut c = Client::connect(&url, None).await.unwrap();
    let last = c.watch(&job, |_| {}).await.unwrap();
    assert_eq!(last.state, pb::JobState::Done as i32, "{last:?}");
    assert_eq!(last.attempts, 2, "{last:?}");
    let out = tempfile::tempdir().unwrap();
    c.fetch(&job, out.path()).await.unwrap();
    let got = std::fs::read(out.path().join("probes.csv")).unwrap();
    assert!(
        got == local_probes(&text, &[], &ops_path(dir.path(), &id)),
        "probes.csv differs from the uninterrupted run"
    );
    server.kill().unwrap();
    server.wait().unwrap();
}
