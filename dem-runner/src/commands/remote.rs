//! The service commands: `serve`, and the client commands `submit`, `jobs`, `operators`.
use anyhow::{Context, Result};
use bemdem_model::case::Case;
use bemdem_service::Client;
use std::path::PathBuf;

/// Arguments of `dem-runner serve`.
#[derive(clap::Args)]
pub(crate) struct ServeArgs {
    /// Store directory (operator files DIR/ID.h5 from `bem-assembler build --store`).
    #[arg(long)]
    pub(crate) store: PathBuf,
    /// Address to listen on (port 0: any free port; the address is printed).
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub(crate) listen: String,
    /// Jobs run at once.
    #[arg(long, default_value_t = 1)]
    pub(crate) workers: usize,
    /// Jobs that may wait in the queue.
    #[arg(long, default_value_t = 64)]
    pub(crate) queue: usize,
    /// File holding a bearer token that every call must carry.
    #[arg(long)]
    pub(crate) token_file: Option<PathBuf>,
    /// Serve an address other than loopback without a token (anyone who reaches it can run
    /// jobs); refused without this flag.
    #[arg(long)]
    pub(crate) insecure: bool,
    /// Memory one job may use (e.g. 4GiB); larger cases are refused at submit. Default: the
    /// memory available at start-up divided by the workers.
    #[arg(long, value_name = "SIZE", value_parser = bemdem_model::limits::parse_bytes)]
    pub(crate) max_memory_per_job: Option<f64>,
    /// Where jobs run: in this process (local), or each as a Slurm batch job (slurm; --workers
    /// is then the number of Slurm jobs in flight at once).
    #[arg(long, value_enum, default_value = "local")]
    pub(crate) backend: super::sweep::Backend,
    /// Slurm: threads (and CPUs) of each batch job.
    #[arg(long, default_value_t = 1)]
    pub(crate) job_threads: usize,
    /// Slurm: an option for sbatch, e.g. --sbatch-arg=--partition=long (repeatable).
    #[arg(long = "sbatch-arg", value_name = "OPTION", allow_hyphen_values = true)]
    pub(crate) sbatch_args: Vec<String>,
    /// The one directory whose files submitted cases may name (load.file, packing.file,
    /// geometry.mesh, relative to it); without it such cases are refused.
    #[arg(long, value_name = "DIR")]
    pub(crate) files: Option<PathBuf>,
}

/// Serves until SIGINT or SIGTERM.
pub(crate) fn serve(args: ServeArgs) -> Result<()> {
    let ServeArgs {
        store,
        listen,
        workers,
        queue,
        token_file,
        insecure,
        max_memory_per_job,
        backend,
        job_threads,
        sbatch_args,
        files,
    } = args;
    // The service reports skipped files and the like through `tracing`.
    tracing_subscriber::fmt().with_writer(std::io::stderr).with_target(false).init();
    let token = token_file.as_deref().map(bemdem_service::client::read_token).transpose()?;
    if !store.is_dir() {
        anyhow::bail!("{}: the store directory does not exist", store.display());
    }
    eprintln!(
        "serving {} with {workers} workers, queue {queue}{}",
        store.display(),
        if token.is_some() { ", token required" } else { "" }
    );
    let store_schema_version = bem_assembler::store::SCHEMA_VERSION;
    let config = bemdem_service::ServeConfig { store, workers, queue, token, store_schema_version, insecure };
    let machine = bemdem_model::limits::Limits::for_this_machine();
    let per_job = max_memory_per_job.unwrap_or(machine.max_memory / workers.max(1) as f64);
    eprintln!("each job may use {} of memory", bemdem_model::limits::bytes(per_job));
    let limits = bemdem_model::limits::Limits { max_memory: per_job, ..machine };
    if let Some(dir) = &files {
        if !dir.is_dir() {
            anyhow::bail!("--files {}: not a directory", dir.display());
        }
        eprintln!("cases may name files in {}", dir.display());
    }
    let local = dem_runner::job::CaseExecutor { limits, files };
    let executor: std::sync::Arc<dyn bemdem_service::Executor> = match backend {
        super::sweep::Backend::Local => std::sync::Arc::new(local),
        super::sweep::Backend::Slurm => {
            eprintln!("jobs run as Slurm batch jobs ({workers} at once)");
            std::sync::Arc::new(dem_runner::job_on_slurm::SlurmExecutor {
                local,
                exe: std::env::current_exe()?,
                threads: job_threads.max(1),
                sbatch_args,
            })
        }
    };
    bemdem_service::serve_until_signalled(config, executor, &listen, |addr| {
        use std::io::Write;
        println!("listening on {addr}");
        let _ = std::io::stdout().flush();
    })?;
    eprintln!("stopped");
    Ok(())
}

/// Arguments of `dem-runner submit`.
#[derive(clap::Args)]
pub(crate) struct SubmitArgs {
    /// Server URL, e.g. http://127.0.0.1:50051.
    #[arg(long)]
    pub(crate) server: String,
    /// The case file (TOML).
    pub(crate) case: PathBuf,
    /// Operator set id on the server (see `dem-runner operators`).
    #[arg(long)]
    pub(crate) operators: String,
    /// Override a case key (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Follow the job and, when it is done, write its outputs to --out.
    #[arg(long)]
    pub(crate) wait: bool,
    /// Output directory for --wait.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// File holding the server's bearer token.
    #[arg(long)]
    pub(crate) token_file: Option<PathBuf>,
}

/// Submits the case, and with --wait follows it and fetches its outputs.
pub(crate) fn submit(args: SubmitArgs) -> Result<()> {
    let SubmitArgs { server, case, operators, set, wait, out, token_file } = args;
    let text = std::fs::read_to_string(&case).with_context(|| format!("reading {}", case.display()))?;
    // Checked here first, so that a typo is reported with the file's name.
    Case::from_toml(&text, &set).map_err(|e| anyhow::anyhow!("{}: {e}", case.display()))?;
    if wait && out.is_none() {
        anyhow::bail!("--wait needs --out DIR for the outputs");
    }
    client_call(&server, token_file.as_deref(), async move |c| {
        let id = c.submit(text, operators, set).await?;
        if wait {
            eprintln!("job {id} accepted");
            let last = c.watch(&id, |s| eprintln!("{}", bemdem_service::client::job_line(s))).await?;
            if last.state != bemdem_proto::v1::JobState::Done as i32 {
                return Err(bemdem_service::ClientError::Protocol(format!(
                    "job {id} ended {}: {}",
                    bemdem_service::client::state_name(last.state),
                    last.reason
                )));
            }
            let dir = out.expect("checked");
            c.fetch(&id, &dir).await?;
            eprintln!("outputs in {}", dir.display());
        }
        println!("{id}");
        Ok(())
    })
}

/// Arguments of `dem-runner jobs`.
#[derive(clap::Args)]
pub(crate) struct JobsArgs {
    /// Server URL.
    #[arg(long)]
    pub(crate) server: String,
    /// File holding the server's bearer token.
    #[arg(long)]
    pub(crate) token_file: Option<PathBuf>,
    /// list | show ID | cancel ID
    #[arg(num_args = 1..=2, value_names = ["ACTION", "ID"])]
    pub(crate) action: Vec<String>,
}

/// Lists, shows or cancels jobs.
pub(crate) fn jobs(args: JobsArgs) -> Result<()> {
    let JobsArgs { server, token_file, action } = args;
    let action: Vec<String> = action;
    client_call(&server, token_file.as_deref(), async move |c| {
        match action.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
            ["list"] => {
                for j in c.list().await? {
                    println!("{}", bemdem_service::client::job_line(&j));
                }
            }
            ["show", id] => {
                let j = c.show(id).await?;
                println!("{}", bemdem_service::client::job_line(&j));
                println!(
                    "case {}, operators {}, step {} of {}, attempts {}",
                    j.case_name, j.operator_id, j.step, j.steps, j.attempts
                );
            }
            ["cancel", id] => println!("{}", bemdem_service::client::job_line(&c.cancel(id).await?)),
            other => {
                return Err(bemdem_service::ClientError::Protocol(format!(
                    "expected list, show ID or cancel ID, got {}",
                    other.join(" ")
                )));
            }
        }
        Ok(())
    })
}

/// Arguments of `dem-runner operators`.
#[derive(clap::Args)]
pub(crate) struct OperatorsArgs {
    /// Server URL.
    #[arg(long)]
    pub(crate) server: String,
    /// File holding the server's bearer token.
    #[arg(long)]
    pub(crate) token_file: Option<PathBuf>,
}

/// Lists the server's operator sets.
pub(crate) fn operators(args: OperatorsArgs) -> Result<()> {
    let OperatorsArgs { server, token_file } = args;
    client_call(&server, token_file.as_deref(), async move |c| {
        for o in c.operators().await? {
            println!(
                "{} {} {} dt={:e} N={} E={:e} nu={} rho={} {} ({:.1} MiB)",
                o.id,
                o.kind,
                o.case_name,
                o.dt,
                o.steps,
                o.young,
                o.poisson,
                o.density,
                o.geometry,
                o.size_bytes as f64 / 1048576.0
            );
        }
        Ok(())
    })
}

/// Connects to a server and runs one client call.
fn client_call(
    server: &str,
    token_file: Option<&std::path::Path>,
    f: impl AsyncFnOnce(&mut Client) -> bemdem_service::client::Result<()>,
) -> Result<()> {
    let token = token_file.map(bemdem_service::client::read_token).transpose()?;
    Ok(bemdem_service::client::call(server, token, f)?)
}
