//! The gRPC job service on 127.0.0.1 with an OS-assigned port: results equal to `dem-runner
//! run`, status codes of bad requests, the token, a SIGKILL restart, and a load of 100 jobs.

use bem_assembler::operators::Wanted;
use bem_assembler::store::build::assemble;
use bemdem_model::case::Case;
use bemdem_proto::v1 as pb;
use bemdem_service::{Client, ServeConfig, serve};
use std::path::Path;
use std::time::{Duration, Instant};
use tonic::Code;

fn cavity_text(overrides: &[(&str, &str)]) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-bem.toml");
    let mut text = std::fs::read_to_string(path).unwrap();
    // Small and quick: 31 nodes, 40 steps.
    text = text
        .replace("element_length = 0.05", "element_length = 0.2")
        .replace("duration = 0.6", "duration = 0.04");
    for (from, to) in overrides {
        text = text.replace(from, to);
    }
    text
}

/// A store with the operators of the small cavity; returns (store dir guard, operator id).
fn store() -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let case = Case::from_toml(&cavity_text(&[]), &[]).unwrap();
    let built = assemble(&case, Wanted { g_and_h: false }, &|_| {}).unwrap();
    built.write(&dir.path().join(format!("{}.h5", built.id)), &case).unwrap();
    (dir, built.id)
}

struct Server {
    url: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

async fn start(store: &Path, workers: usize, queue: usize, token: Option<&str>) -> Server {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let config = ServeConfig {
        store: store.to_path_buf(),
        workers,
        queue,
        token: token.map(str::to_owned),
        store_schema_version: bem_assembler::store::SCHEMA_VERSION,
        insecure: false,
    };
    let task = tokio::spawn(async move {
        serve(config, std::sync::Arc::new(dem_runner::job::CaseExecutor::default()), listener, async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    Server { url, stop: Some(tx), task }
}

impl Server {
    async fn stop(mut self) {
        let _ = self.stop.take().unwrap().send(());
        let _ = self.task.await;
    }
}

fn code_of(message: &str) -> &str {
    message.split(':').next().unwrap_or("")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_gives_the_probes_of_dem_runner_run_bitwise() {
    let (dir, id) = store();
    let server = start(dir.path(), 1, 8, None).await;
    let mut c = Client::connect(&server.url, None).await.unwrap();
    let ops = c.operators().await.unwrap();
    assert_eq!(ops.len(), 1);
    assert_eq!((ops[0].id.as_str(), ops[0].kind.as_str(), ops[0].steps), (id.as_str(), "bem", 40));
    let job = c.submit(cavity_text(&[]), id.clone(), vec!["load.magnitude=2e3".into()]).await.unwrap();
    let last = c.watch(&job, |_| {}).await.unwrap();
    assert_eq!(last.state, pb::JobState::Done as i32, "{last:?}");
    let out = tempfile::tempdir().unwrap();
    let summary = c.fetch(&job, out.path()).await.unwrap();
    assert_eq!(summary.probes.iter().map(|p| p.name.as_str()).collect::<Vec<_>>(), ["A.ur", "C.ux", "C.uy"]);
    assert_eq!(summary.times.len(), 41);
    // The same case and operators through the library call of `dem-runner run`.
    let case = Case::from_toml(&cavity_text(&[]), &["load.magnitude=2e3".into()]).unwrap();
    let opts = dem_runner::run::RunOptions {
        operators: Some(dir.path().join(format!("{id}.h5"))),
        ..Default::default()
    };
    let r = dem_runner::run::run_case(&case, &opts).unwrap();
    let local = tempfile::tempdir().unwrap();
    dem_runner::output::write_outputs(local.path(), &case, &r).unwrap();
    let a = std::fs::read(out.path().join("probes.csv")).unwrap();
    let b = std::fs::read(local.path().join("probes.csv")).unwrap();
    assert!(a == b, "probes.csv differs");
    // The summary's series are the run's own values, bit for bit (read from results.h5).
    assert_eq!(summary.times, r.times);
    for (k, p) in summary.probes.iter().enumerate() {
        let own: Vec<f64> = r.rows.iter().map(|row| row[k]).collect();
        assert!(p.values.iter().zip(&own).all(|(a, b)| a.to_bits() == b.to_bits()), "{}", p.name);
    }
    assert!(out.path().join("results.h5").exists() && out.path().join("summary.json").exists());
    // Health is served.
    let channel =
        tonic::transport::Channel::from_shared(server.url.clone()).unwrap().connect().await.unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let h = health
        .check(tonic_health::pb::HealthCheckRequest { service: "bemdem.v1.Bemdem".into() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(h.status, tonic_health::pb::health_check_response::ServingStatus::Serving as i32);
    // Reflection lists the service (what grpcurl asks first).
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    let channel =
        tonic::transport::Channel::from_shared(server.url.clone()).unwrap().connect().await.unwrap();
    let mut refl = ServerReflectionClient::new(channel);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = refl.server_reflection_info(tokio_stream::iter(vec![req])).await.unwrap().into_inner();
    let resp = stream.message().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = resp.message_response else { panic!("{resp:?}") };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(
        names.contains(&"bemdem.v1.Bemdem".to_owned()) && names.contains(&"grpc.health.v1.Health".to_owned()),
        "{names:?}"
    );
    // And v1alpha, which Python's stock reflection client uses.
    {
        use tonic_reflection::pb::v1alpha::ServerReflectionRequest;
        use tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::v1alpha::server_reflection_response::MessageResponse;
        let channel =
            tonic::transport::Channel::from_shared(server.url.clone()).unwrap().connect().await.unwrap();
        let req = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut refl = ServerReflectionClient::new(channel);
        let mut stream =
            refl.server_reflection_info(tokio_stream::iter(vec![req])).await.unwrap().into_inner();
        let resp = stream.message().await.unwrap().unwrap();
        let Some(MessageResponse::ListServicesResponse(list)) = resp.message_response else {
            panic!("{resp:?}")
        };
        assert!(list.service.iter().any(|s| s.name == "bemdem.v1.Bemdem"));
    }
    // A bare host:port is a server address too.
    let bare = server.url.trim_start_matches("http://").to_owned();
    assert_eq!(Client::connect(&bare, None).await.unwrap().operators().await.unwrap().len(), 1);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_their_status_codes_with_readable_messages() {
    let (dir, id) = store();
    // No workers: jobs stay queued, so the queue fills deterministically.
    let server = start(dir.path(), 0, 1, None).await;
    let mut c = Client::connect(&server.url, None).await.unwrap();
    let e = c
        .submit(cavity_text(&[("[time]", "[time]\nbogus = 1")]), id.clone(), vec![])
        .await
        .unwrap_err()
        .to_string();
    assert!(code_of(&e) == format!("{:?}", Code::InvalidArgument) && e.contains("bogus"), "{e}");
    let e =
        c.submit(cavity_text(&[]), id.clone(), vec!["time.dt=5e-4".into()]).await.unwrap_err().to_string();
    assert!(e.starts_with("InvalidArgument") && e.contains("time.dt"), "operator mismatch: {e}");
    let e = c.submit(cavity_text(&[]), "0123456789abcdef".into(), vec![]).await.unwrap_err().to_string();
    assert!(e.starts_with("NotFound") && e.contains("0123456789abcdef"), "{e}");
    let e = c.submit(cavity_text(&[]), "../../etc/passwd".into(), vec![]).await.unwrap_err().to_string();
    assert!(e.starts_with("InvalidArgument"), "{e}");
    let e = c.show("fedcba9876543210").await.unwrap_err().to_string();
    assert!(e.starts_with("NotFound"), "{e}");
    let queued = c.submit(cavity_text(&[]), id.clone(), vec![]).await.unwrap();
    let e = c.submit(cavity_text(&[]), id.clone(), vec![]).await.unwrap_err().to_string();
    assert!(e.starts_with("ResourceExhausted"), "{e}");
    let s = c.cancel(&queued).await.unwrap();
    assert_eq!(s.state, pb::JobState::Cancelled as i32);
    let e = c.fetch(&queued, dir.path()).await.unwrap_err().to_string();
    assert!(e.starts_with("FailedPrecondition") && e.contains("Cancelled"), "{e}");
    // The queue has room again.
    c.submit(cavity_text(&[]), id.clone(), vec![]).await.unwrap();
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_guards_every_call() {
    let (dir, _) = store();
    let server = start(dir.path(), 0, 4, Some("s3cret")).await;
    for token in [None, Some("wrong".to_owned())] {
        let mut c = Client::connect(&server.url, token).await.unwrap();
        let e = c.operators().await.unwrap_err().to_string();
        assert!(e.starts_with("Unauthenticated") && e.contains("token"), "{e}");
        assert!(c.list().await.unwrap_err().to_string().starts_with("Unauthenticated"));
    }
    let mut c = Client::connect(&server.url, Some("s3cret".into())).await.unwrap();
    assert_eq!(c.operators().await.unwrap().len(), 1);
    server.stop().await;
}

/// Starts `dem-runner serve` as a process; returns it and its URL.
fn spawn_server(store: &Path, workers: usize) -> (std::process::Child, String) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_dem-runner"))
        .args(["serve", "--store", store.to_str().unwrap(), "--listen", "127.0.0.1:0"])
        .args(["--workers", &workers.to_string(), "--queue", "100"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.trim().strip_prefix("listening on ").unwrap().to_owned();
    (child, format!("http://{addr}"))
}

async fn wait_all_final(c: &mut Client, n: usize) -> Vec<pb::JobStatus> {
    let t0 = Instant::now();
    loop {
        let jobs = c.list().await.unwrap();
        let done = jobs.iter().filter(|j| [3, 4, 5].contains(&j.state)).count();
        if jobs.len() == n && done == n {
            return jobs;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "jobs not finished: {jobs:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sigkilled_server_loses_no_accepted_job_and_keeps_finished_results() {
    let (dir, id) = store();
    let (mut child, url) = spawn_server(dir.path(), 1);
    let mut c = Client::connect(&url, None).await.unwrap();
    // Longer jobs (400 steps), so that some are queued and one is running at the kill.
    let text = cavity_text(&[("duration = 0.04", "duration = 0.4")]);
    // Operators are for 40 steps: build a store entry for 400.
    let case = Case::from_toml(&text, &[]).unwrap();
    let built = assemble(&case, Wanted { g_and_h: false }, &|_| {}).unwrap();
    built.write(&dir.path().join(format!("{}.h5", built.id)), &case).unwrap();
    let first = c.submit(cavity_text(&[]), id.clone(), vec![]).await.unwrap();
    c.watch(&first, |_| {}).await.unwrap();
    let before = std::fs::read(dir.path().join("jobs").join(&first).join("out/probes.csv")).unwrap();
    let mut ids = vec![first.clone()];
    for _ in 0..5 {
        ids.push(c.submit(text.clone(), built.id.clone(), vec![]).await.unwrap());
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let (mut child, url) = spawn_server(dir.path(), 2);
    let mut c = Client::connect(&url, None).await.unwrap();
    let jobs = wait_all_final(&mut c, ids.len()).await;
    for j in &jobs {
        assert!(ids.contains(&j.job_id));
        assert!(
            j.state == pb::JobState::Done as i32
                || (j.state == pb::JobState::Failed as i32 && !j.reason.is_empty()),
            "{j:?}"
        );
    }
    let rerun = jobs.iter().filter(|j| j.attempts > 1).count();
    eprintln!("after the SIGKILL: {} jobs done, {rerun} of them started a second time", jobs.len());
    let after = std::fs::read(dir.path().join("jobs").join(&first).join("out/probes.csv")).unwrap();
    assert!(before == after, "a finished result changed");
    child.kill().unwrap();
    child.wait().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_clients_submit_a_hundred_jobs_none_lost_none_duplicated() {
    let (dir, id) = store();
    let server = start(dir.path(), 2, 200, None).await;
    let t0 = Instant::now();
    let mut tasks = vec![];
    for _ in 0..10 {
        let (url, id) = (server.url.clone(), id.clone());
        tasks.push(tokio::spawn(async move {
            let mut c = Client::connect(&url, None).await.unwrap();
            let mut out = vec![];
            for _ in 0..10 {
                let t = Instant::now();
                let job = c.submit(cavity_text(&[]), id.clone(), vec![]).await.unwrap();
                out.push((job, t.elapsed()));
            }
            out
        }));
    }
    let mut submitted: Vec<(String, Duration)> = vec![];
    for t in tasks {
        submitted.extend(t.await.unwrap());
    }
    let mut c = Client::connect(&server.url, None).await.unwrap();
    let jobs = wait_all_final(&mut c, 100).await;
    let secs = t0.elapsed().as_secs_f64();
    let mut ids: Vec<&String> = submitted.iter().map(|(j, _)| j).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 100, "duplicated ids");
    assert!(jobs.iter().all(|j| j.state == pb::JobState::Done as i32), "{jobs:?}");
    let mut lat: Vec<f64> = submitted.iter().map(|(_, d)| d.as_secs_f64() * 1e3).collect();
    lat.sort_by(f64::total_cmp);
    eprintln!(
        "load: 100 jobs in {secs:.2} s ({:.1} jobs/s), submit latency p50 {:.1} ms, p99 {:.1} ms",
        100.0 / secs,
        lat[49],
        lat[98]
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_python_example_submits_and_reads_a_probe_when_grpcio_is_installed() {
    // `make test` tries to prepare target/pyenv; a python3 that has grpcio does too.
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/pyenv/bin/python");
    let python = [venv.to_string_lossy().into_owned(), "python3".to_owned()].into_iter().find(|p| {
        std::process::Command::new(p)
            .args(["-c", "import grpc, grpc_tools"])
            .stderr(std::process::Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    });
    let Some(python) = python else {
        eprintln!(
            "skipped: python3 with grpcio and grpcio-tools is not installed (pip install grpcio grpcio-tools)"
        );
        return;
    };
    let (dir, id) = store();
    let server = start(dir.path(), 1, 8, None).await;
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-bem.toml");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/python/submit_and_plot.py");
    let addr = server.url.trim_start_matches("http://").to_owned();
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(python)
            .arg(script)
            .args([
                "--server",
                &addr,
                "--case",
                case.to_str().unwrap(),
                "--operators",
                &id,
                "--probe",
                "A.ur",
            ])
            .args(["--set", "geometry.element_length=0.2", "--set", "time.duration=0.04"])
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1 + 41, "{stdout}");
    let last: Vec<f64> = lines[41].split(' ').map(|x| x.parse().unwrap()).collect();
    assert!((last[0] - 0.04).abs() < 1e-9 && last[1] > 0.0, "{stdout}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_client_commands_submit_wait_list_and_show() {
    let (dir, id) = store();
    let (mut child, url) = spawn_server(dir.path(), 1);
    let case = dir.path().join("case.toml");
    std::fs::write(&case, cavity_text(&[])).unwrap();
    let out = dir.path().join("fetched");
    let bin = env!("CARGO_BIN_EXE_dem-runner");
    let run = |args: Vec<String>| {
        let o = std::process::Command::new(bin).args(args).output().unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let s = |x: &str| x.to_owned();
    let (ok, stdout, stderr) =
        tokio::task::block_in_place(|| run(vec![s("operators"), s("--server"), url.clone()]));
    assert!(ok && stdout.starts_with(&id) && stdout.contains("bem"), "{stdout}{stderr}");
    let (ok, stdout, stderr) = tokio::task::block_in_place(|| {
        run(vec![
            s("submit"),
            s("--server"),
            url.clone(),
            case.display().to_string(),
            s("--operators"),
            id.clone(),
        ]
        .into_iter()
        .chain([s("--wait"), s("--out"), out.display().to_string()])
        .collect())
    });
    assert!(ok, "{stderr}");
    let job = stdout.lines().last().unwrap().to_owned();
    assert!(
        out.join("probes.csv").exists() && out.join("summary.json").exists() && stderr.contains("done"),
        "{stderr}"
    );
    let (ok, stdout, _) =
        tokio::task::block_in_place(|| run(vec![s("jobs"), s("--server"), url.clone(), s("list")]));
    assert!(ok && stdout.trim() == format!("{job} done 100%"), "{stdout}");
    let (ok, stdout, _) = tokio::task::block_in_place(|| {
        run(vec![s("jobs"), s("--server"), url.clone(), s("show"), job.clone()])
    });
    assert!(ok && stdout.contains("attempts 1"), "{stdout}");
    let (ok, _, stderr) = tokio::task::block_in_place(|| {
        run(vec![s("jobs"), s("--server"), url.clone(), s("show"), s("nope")])
    });
    assert!(!ok && stderr.contains("InvalidArgument"), "{stderr}");
    child.kill().unwrap();
    child.wait().unwrap();
}

/// A store with the operators of a small coupled cavity (35 cm packing, 20 steps).
fn coupled_store() -> (tempfile::TempDir, String, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-coupled-35cm.toml");
    let text = std::fs::read_to_string(path).unwrap().replace("duration = 0.6", "duration = 0.02");
    let case = Case::from_toml(&text, &[]).unwrap();
    let built = assemble(&case, Wanted { g_and_h: false }, &|_| {}).unwrap();
    built.write(&dir.path().join(format!("{}.h5", built.id)), &case).unwrap();
    (dir, built.id, text)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_submits_are_refused_at_once_or_stopped_and_other_jobs_run_on() {
    let (dir, id, text) = coupled_store();
    let server = start(dir.path(), 2, 8, None).await;
    let mut c = Client::connect(&server.url, None).await.unwrap();
    // Refused by the cheap checks, each in well under a second (they used to abort the
    // server or pin a core).
    for (set, key) in [
        ("packing.d_ref=1e-5", "packing.d_ref"),
        ("bem.cq_points=1000000000", "bem.cq_points"),
        ("time.duration=1e9", "time.duration"),
    ] {
        let t0 = Instant::now();
        let e = c.submit(text.clone(), id.clone(), vec![set.into()]).await.unwrap_err().to_string();
        assert!(e.starts_with("InvalidArgument") && e.contains(key), "{set}: {e}");
        assert!(t0.elapsed() < Duration::from_secs(5), "{set}: {:?}", t0.elapsed());
    }
    // A case that names a file on the server is refused before anything reads it.
    let sets = vec!["load.history=\"table\"".to_string(), "load.file=\"/etc/passwd\"".to_string()];
    let e = c.submit(text.clone(), id.clone(), sets).await.unwrap_err().to_string();
    assert!(e.starts_with("InvalidArgument") && e.contains("load.file") && !e.contains("root"), "{e}");
    let sets = vec!["packing.kind=\"file\"".to_string(), "packing.file=\"/etc/passwd\"".to_string()];
    let e = c.submit(text.clone(), id.clone(), sets).await.unwrap_err().to_string();
    assert!(e.starts_with("InvalidArgument") && e.contains("packing.file") && !e.contains("root"), "{e}");
    // d_ref = 4 mm is within the limits (about a million disks): accepted at once, its fill
    // runs in the job, and a cancel stops it there.
    let t0 = Instant::now();
    let big = c.submit(text.clone(), id.clone(), vec!["packing.d_ref=0.004".into()]).await.unwrap();
    assert!(t0.elapsed() < Duration::from_secs(5), "the submit took {:?}", t0.elapsed());
    // Meanwhile an ordinary job on the other worker finishes.
    let small = c.submit(text.clone(), id.clone(), vec![]).await.unwrap();
    let done = c.watch(&small, |_| {}).await.unwrap();
    assert_eq!(done.state, pb::JobState::Done as i32, "{done:?}");
    assert_eq!(c.show(&big).await.unwrap().state, pb::JobState::Running as i32);
    c.cancel(&big).await.unwrap();
    let t0 = Instant::now();
    let last = c.watch(&big, |_| {}).await.unwrap();
    assert_eq!(last.state, pb::JobState::Cancelled as i32, "{last:?}");
    assert!(t0.elapsed() < Duration::from_secs(20), "the cancel took {:?}", t0.elapsed());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_submits_never_exceed_the_queue_bound() {
    let (dir, id) = store();
    // No workers: accepted jobs stay queued, so exactly `queue` of each burst fit.
    let server = start(dir.path(), 0, 4, None).await;
    let c = Client::connect(&server.url, None).await.unwrap();
    for round in 0..20 {
        let mut tasks = tokio::task::JoinSet::new();
        for _ in 0..200 {
            let (mut c, id) = (c.clone(), id.clone());
            tasks.spawn(async move { c.submit(cavity_text(&[]), id, vec![]).await });
        }
        let mut accepted = vec![];
        while let Some(r) = tasks.join_next().await {
            match r.unwrap() {
                Ok(job) => accepted.push(job),
                Err(e) => assert!(e.to_string().starts_with("ResourceExhausted"), "{e}"),
            }
        }
        assert_eq!(accepted.len(), 4, "round {round}: {} accepted against a queue of 4", accepted.len());
        let mut c = c.clone();
        for job in accepted {
            c.cancel(&job).await.unwrap();
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_public_address_without_a_token_needs_insecure() {
    let (dir, _) = store();
    let config = |insecure| ServeConfig {
        store: dir.path().to_path_buf(),
        workers: 0,
        queue: 1,
        token: None,
        store_schema_version: bem_assembler::store::SCHEMA_VERSION,
        insecure,
    };
    let executor = || std::sync::Arc::new(dem_runner::job::CaseExecutor::default());
    let listener = tokio::net::TcpListener::bind("0.0.0.0:0").await.unwrap();
    let e = serve(config(false), executor(), listener, async {}).await.unwrap_err().to_string();
    assert!(e.contains("without a token") && e.contains("--insecure"), "{e}");
    let listener = tokio::net::TcpListener::bind("0.0.0.0:0").await.unwrap();
    // With --insecure it serves (and stops at once here).
    assert!(serve(config(true), executor(), listener, async {}).await.is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_whose_record_cannot_be_written_fails_visibly() {
    let (dir, id) = store();
    let server = start(dir.path(), 0, 4, None).await;
    let mut c = Client::connect(&server.url, None).await.unwrap();
    let job = c.submit(cavity_text(&[]), id.clone(), vec![]).await.unwrap();
    // The job's folder becomes unwritable (here: a file stands where the folder was; a full
    // disk does the same to the record).
    let folder = dir.path().join("jobs").join(&job);
    std::fs::remove_dir_all(&folder).unwrap();
    std::fs::write(&folder, "in the way").unwrap();
    let e = c.cancel(&job).await.unwrap_err().to_string();
    assert!(e.starts_with("Internal"), "{e}");
    // Watchers see it end, failed, with the reason.
    let last = c.watch(&job, |_| {}).await.unwrap();
    assert_eq!(last.state, pb::JobState::Failed as i32, "{last:?}");
    assert!(last.reason.contains("could not be written"), "{}", last.reason);
    // A DEM-only case is refused by name, not by a packing message.
    let rod =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-dem.toml"))
            .unwrap();
    let e = c.submit(rod, id, vec![]).await.unwrap_err().to_string();
    assert!(e.starts_with("InvalidArgument") && e.contains("DEM-only") && !e.contains("d_ref"), "{e}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_interrupted_by_a_server_kill_resumes_from_its_checkpoint_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    // The coupled 20 cm cavity (600 steps; a checkpoint every 60).
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-coupled-20cm.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let case = Case::from_toml(&text, &[]).unwrap();
    let built = assemble(&case, Wanted { g_and_h: false }, &|_| {}).unwrap();
    let ops = dir.path().join(format!("{}.h5", built.id));
    built.write(&ops, &case).unwrap();
    // The uninterrupted run, through the library call of `dem-runner run`.
    let opts = dem_runner::run::RunOptions { operators: Some(ops.clone()), ..Default::default() };
    let whole = dem_runner::run::run_case(&case, &opts).unwrap();
    let local = tempfile::tempdir().unwrap();
    dem_runner::output::write_outputs(local.path(), &case, &whole).unwrap();

    let (mut child, url) = spawn_server(dir.path(), 1);
    let mut c = Client::connect(&url, None).await.unwrap();
    let job = c.submit(text.clone(), built.id.clone(), vec![]).await.unwrap();
    let ckpt = dir.path().join("jobs").join(&job).join("checkpoint.h5");
    let t0 = Instant::now();
    while !ckpt.exists() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no checkpoint appeared");
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    child.kill().unwrap(); // SIGKILL, with the job running
    child.wait().unwrap();
    let (mut child, url) = spawn_server(dir.path(), 1);
    let mut c = Client::connect(&url, None).await.unwrap();
    let last = c.watch(&job, |_| {}).await.unwrap();
    assert_eq!(last.state, pb::JobState::Done as i32, "{last:?}");
    assert_eq!(last.attempts, 2, "{last:?}");
    let out = tempfile::tempdir().unwrap();
    let summary = c.fetch(&job, out.path()).await.unwrap();
    let s: serde_json::Value = serde_json::from_str(&summary.summary_json).unwrap();
    let from = s["run"]["resumed_from"].as_u64().expect("the job resumed from a checkpoint");
    assert!(from > 0 && from < 600, "resumed from step {from}");
    for file in ["probes.csv", "energy.csv", "frames/frame_00020.vtp", "frames/bonds_00020.vtp"] {
        let a = std::fs::read(out.path().join(file)).unwrap();
        let b = std::fs::read(local.path().join(file)).unwrap();
        assert!(a == b, "{file} differs from the uninterrupted run");
    }
    assert!(!ckpt.exists(), "the checkpoint is removed when the job is done");
    child.kill().unwrap();
    child.wait().unwrap();
}
