//! The operator store as users manage it (issue 19): shorter runs on longer files, list, rm,
//! gc (least recently used first, never a file in use), and the job service's view of it.

use bem_assembler::operators::Wanted;
use bem_assembler::store::build::assemble;
use bem_assembler::store::catalog;
use bem_assembler::store::operator_file::OperatorFile;
use bemdem_model::case::Case;
use dem_runner::run::{RunOptions, run_case};
use std::path::Path;
use std::time::{Duration, SystemTime};

fn case_file(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name)
}

/// Builds `case` into `dir/ID.h5`; returns the id.
fn build_into(case: &Case, dir: &Path) -> String {
    let built = assemble(case, Wanted { g_and_h: false }, &|_| {}).unwrap();
    built.write(&dir.join(format!("{}.h5", built.id)), case).unwrap();
    catalog::mark_store(dir).unwrap();
    built.id
}

fn probes(case: &Case, ops: &Path) -> Vec<Vec<f64>> {
    run_case(case, &RunOptions { operators: Some(ops.to_path_buf()), ..Default::default() }).unwrap().rows
}

#[test]
fn a_shorter_case_runs_on_a_longer_file_as_on_its_own() {
    let long_dir = tempfile::tempdir().unwrap();
    let short_dir = tempfile::tempdir().unwrap();
    let at = |d: &str| {
        Case::load(&case_file("cavity-coupled-35cm.toml"), &[format!("time.duration={d}")]).unwrap()
    };
    let id = build_into(&at("0.2"), long_dir.path());
    let long = long_dir.path().join(format!("{id}.h5"));
    for d in ["0.1", "0.15"] {
        let case = at(d);
        // The same store id: the step count is not part of the fingerprint.
        let own_id = build_into(&case, short_dir.path());
        assert_eq!(own_id, id);
        let own = short_dir.path().join(format!("{own_id}.h5"));
        let (a, b) = (probes(&case, &long), probes(&case, &own));
        let scale = b.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = a.iter().flatten().zip(b.iter().flatten()).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        eprintln!("{d} s on a 0.2 s file: max difference {:.2e} of the largest value", worst / scale);
        assert!(worst <= 1e-6 * scale, "{d} s: {:.2e}", worst / scale);
        std::fs::remove_file(&own).unwrap();
    }
    // What the run reports about the file it used.
    let case = at("0.1");
    let r = run_case(&case, &RunOptions { operators: Some(long.clone()), ..Default::default() }).unwrap();
    let used = r.stats.operator_file.unwrap();
    assert_eq!((used.steps_used, used.steps_in_file), (100, 200));
    // A longer case is refused, naming the key and the file's limit.
    let e = run_case(&at("0.3"), &RunOptions { operators: Some(long), ..Default::default() }).unwrap_err();
    let e = e.to_string();
    assert!(e.contains("time.duration") && e.contains("300") && e.contains("200"), "{e}");
}

/// Five small BEM-only files with distinct fingerprints.
fn five_files(dir: &Path) -> Vec<String> {
    let small = ["geometry.element_length=0.25", "time.duration=0.02"];
    (0..5)
        .map(|k| {
            let mut set: Vec<String> = small.iter().map(|s| s.to_string()).collect();
            set.push(format!("material.density={}", 1000 + 10 * k));
            build_into(&Case::load(&case_file("cavity-bem.toml"), &set).unwrap(), dir)
        })
        .collect()
}

#[test]
fn gc_removes_the_least_recently_used_and_never_a_file_in_use() {
    let dir = tempfile::tempdir().unwrap();
    let ids = five_files(dir.path());
    // Last used: ids[0] longest ago ... ids[4] most recently.
    let now = SystemTime::now();
    std::fs::create_dir_all(dir.path().join(".used")).unwrap();
    for (k, id) in ids.iter().enumerate() {
        let f = std::fs::File::create(dir.path().join(".used").join(id)).unwrap();
        f.set_modified(now - Duration::from_secs(3600 * (5 - k as u64))).unwrap();
    }
    // The oldest is open in a run (this process) while gc runs.
    let oldest = dir.path().join(format!("{}.h5", ids[0]));
    let open = OperatorFile::open(&oldest).unwrap();
    let entries = catalog::list(dir.path()).unwrap();
    assert_eq!(entries.len(), 5);
    assert!(entries.iter().any(|e| e.id == ids[0] && e.in_use));
    let size = entries[0].size;
    let removed = catalog::gc(dir.path(), 2 * size + size / 2).unwrap();
    let removed: Vec<&str> = removed.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(removed, [ids[1].as_str(), ids[2].as_str(), ids[3].as_str()]);
    let left: Vec<String> = catalog::list(dir.path()).unwrap().into_iter().map(|e| e.id).collect();
    assert_eq!(left, {
        let mut v = vec![ids[0].clone(), ids[4].clone()];
        v.sort();
        v
    });
    // rm refuses the file in use, and removes it once the run has let go.
    let e = catalog::remove(dir.path(), &ids[0]).unwrap_err().to_string();
    assert!(e.contains("in use"), "{e}");
    drop(open);
    catalog::remove(dir.path(), &ids[0]).unwrap();
    assert!(!oldest.exists());
    // Opening a file records its use.
    let newest = dir.path().join(format!("{}.h5", ids[4]));
    drop(OperatorFile::open(&newest).unwrap());
    let e = catalog::list(dir.path()).unwrap().into_iter().find(|e| e.id == ids[4]).unwrap();
    assert!(e.last_used >= now - Duration::from_secs(60), "last use not recorded");
}

/// A job service on the store `dir`, on 127.0.0.1; (client, stop, server task).
async fn serve_store(
    dir: &Path,
    workers: usize,
) -> (
    bemdem_service::Client,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<Result<(), bemdem_service::ServiceError>>,
) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let config = bemdem_service::ServeConfig {
        store: dir.to_path_buf(),
        workers,
        queue: 4,
        token: None,
        store_schema_version: bem_assembler::store::SCHEMA_VERSION,
        insecure: false,
    };
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let executor = std::sync::Arc::new(dem_runner::job::CaseExecutor::default());
    let server = tokio::spawn(bemdem_service::serve(config, executor, listener, async {
        let _ = rx.await;
    }));
    (bemdem_service::Client::connect(&url, None).await.unwrap(), tx, server)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_lists_use_and_refuses_to_delete_a_set_in_use() {
    let dir = tempfile::tempdir().unwrap();
    let ids = five_files(dir.path());
    let (mut c, tx, server) = serve_store(dir.path(), 0).await;
    let text = std::fs::read_to_string(case_file("cavity-bem.toml")).unwrap();
    let set = vec![
        "geometry.element_length=0.25".into(),
        "time.duration=0.02".into(),
        "material.density=1000".into(),
    ];
    let job = c.submit(text, ids[0].clone(), set).await.unwrap();
    let listed = c.operators().await.unwrap();
    assert_eq!(listed.len(), 5);
    let first = listed.iter().find(|o| o.id == ids[0]).unwrap();
    assert!(first.in_use && first.created_unix_ms > 0 && first.last_used_unix_ms >= first.created_unix_ms);
    let e = c.delete_operators(&ids[0]).await.unwrap_err().to_string();
    assert!(e.starts_with("FailedPrecondition") && e.contains("in use"), "{e}");
    c.cancel(&job).await.unwrap();
    c.delete_operators(&ids[0]).await.unwrap();
    assert_eq!(c.operators().await.unwrap().len(), 4);
    let _ = tx.send(());
    server.await.unwrap().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gc_never_removes_the_file_of_a_job_that_is_running() {
    let dir = tempfile::tempdir().unwrap();
    let mut ids = five_files(dir.path());
    // A sixth file, long enough for its job to be running while gc runs (2000 steps).
    let long_set =
        ["geometry.element_length=0.25", "time.duration=2.0", "material.density=1234"].map(String::from);
    let long_case = Case::load(&case_file("cavity-bem.toml"), &long_set).unwrap();
    let long_id = build_into(&long_case, dir.path());
    ids.push(long_id.clone());
    let (mut c, tx, server) = serve_store(dir.path(), 1).await;
    let text = std::fs::read_to_string(case_file("cavity-bem.toml")).unwrap();
    let job = c.submit(text, long_id.clone(), long_set.to_vec()).await.unwrap();
    // Wait until the job's run has the file open.
    let long_path = dir.path().join(format!("{long_id}.h5"));
    let t0 = std::time::Instant::now();
    while !catalog::entry(&long_path).unwrap().unwrap().in_use {
        assert!(t0.elapsed() < Duration::from_secs(30), "the job never opened its file");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    // gc to nothing: everything goes but the file the running job reads.
    let removed = tokio::task::spawn_blocking({
        let d = dir.path().to_path_buf();
        move || catalog::gc(&d, 0).unwrap()
    })
    .await
    .unwrap();
    assert_eq!(removed.len(), 5);
    assert!(long_path.exists());
    let last = c.watch(&job, |_| {}).await.unwrap();
    assert_eq!(last.state, bemdem_proto::v1::JobState::Done as i32, "{last:?}");
    let _ = tx.send(());
    server.await.unwrap().unwrap();
}
