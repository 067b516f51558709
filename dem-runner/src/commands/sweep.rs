//! `dem-runner sweep`: a case over seeds and parameter values against one operator file, on
//! this machine's cores or as a Slurm job array; `sweep collect` gathers the ensemble.
use anyhow::{Context, Result, bail};
use dem_runner::sweep::ensemble::collect;
use dem_runner::sweep::slurm::{self, SubmitOptions};
use dem_runner::sweep::{Axis, Plan, local, parse_grid, parse_seeds, parse_values};
use std::path::{Path, PathBuf};

/// Where the runs of a sweep run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Backend {
    /// Child processes on this machine, one per core.
    Local,
    /// One Slurm job array (`sbatch`); needs a shared file system.
    Slurm,
}

/// The seeds of `--seeds` (one argument, a list).
#[derive(Debug, Clone)]
pub(crate) struct Seeds(Vec<u64>);

/// Arguments of `dem-runner sweep`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub(crate) struct Args {
    #[command(subcommand)]
    action: Option<Action>,
    /// The case file (TOML).
    #[arg(required_unless_present = "resume", conflicts_with = "resume")]
    case: Option<PathBuf>,
    /// The sweep folder (plan, runs, ensemble).
    #[arg(long, required_unless_present = "resume", conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Continue the sweep of this folder: runs that finished are not repeated.
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    /// The operator file every run reads (none: each run assembles its own, or --store).
    #[arg(long, conflicts_with_all = ["resume", "store"])]
    operators: Option<PathBuf>,
    /// An operator store: each run reads the file of its geometry, built there first when it
    /// is missing (a sweep over packing.d_ref needs one per size).
    #[arg(long, value_name = "DIR", conflicts_with = "resume")]
    store: Option<PathBuf>,
    /// Packing seeds: FIRST..LAST (inclusive), FIRST-LAST or A,B,C.
    #[arg(long, value_parser = |s: &str| parse_seeds(s).map(Seeds), conflicts_with = "resume")]
    seeds: Option<Seeds>,
    /// KEY=LO:HI:N, N values evenly from LO to HI (repeatable: several keys make a product).
    #[arg(long = "grid", value_name = "KEY=LO:HI:N", value_parser = parse_grid, conflicts_with = "resume")]
    grid: Vec<Axis>,
    /// KEY=A,B,C (repeatable; TOML values as in --set, strings quoted).
    #[arg(long = "values", value_name = "KEY=A,B,C", value_parser = parse_values, conflicts_with = "resume")]
    values: Vec<Axis>,
    /// Override a case key in every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE", conflicts_with = "resume")]
    set: Vec<String>,
    /// Where the runs run.
    #[arg(long, value_enum, default_value = "local")]
    backend: Backend,
    /// Runs at once on the local backend (default: the cores of this machine).
    #[arg(long)]
    jobs: Option<usize>,
    /// Slurm: wait for the array to end, then collect.
    #[arg(long)]
    wait: bool,
    /// Slurm: an option for sbatch, e.g. --sbatch-arg=--partition=long (repeatable).
    #[arg(long = "sbatch-arg", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

/// `dem-runner sweep collect | status | cancel DIR`.
#[derive(clap::Subcommand)]
enum Action {
    /// Gather the finished runs of DIR into ensemble.csv, ensemble.h5 and plots/.
    Collect {
        /// The sweep folder.
        dir: PathBuf,
    },
    /// The state of every run of DIR (done, Slurm's state, failed or cancelled).
    Status {
        /// The sweep folder.
        dir: PathBuf,
    },
    /// Cancel the Slurm tasks of DIR (scancel); --resume submits what did not finish.
    Cancel {
        /// The sweep folder.
        dir: PathBuf,
    },
}

/// Runs the sweep command.
pub(crate) fn run(args: Args) -> Result<()> {
    match args.action {
        Some(Action::Collect { dir }) => return collect_and_say(&Plan::load(&dir)?, &dir),
        Some(Action::Status { dir }) => {
            for (name, state) in slurm::states(&Plan::load(&dir)?, &dir)? {
                println!("{name} {state}");
            }
            return Ok(());
        }
        Some(Action::Cancel { dir }) => {
            Plan::load(&dir)?;
            return Ok(slurm::cancel(&dir)?);
        }
        None => {}
    }
    let (plan, dir) = match (&args.resume, &args.case, &args.out) {
        (Some(dir), _, _) => (Plan::load(dir)?, dir.clone()),
        (None, Some(case), Some(out)) => {
            let axes: Vec<Axis> = args.grid.iter().chain(&args.values).cloned().collect();
            let seeds = args.seeds.clone().map(|s| s.0).unwrap_or_default();
            let mut plan = Plan::new(case, &args.set, args.operators.as_deref(), axes, seeds)
                .with_context(|| format!("planning the sweep of {}", case.display()))?;
            if let Some(store) = &args.store {
                plan.use_store(store, &|line| eprintln!("{line}"))
                    .context("building the sweep's operators")?;
            }
            plan.create(out)?;
            (plan, out.clone())
        }
        _ => bail!("give CASE and --out DIR, or --resume DIR"),
    };
    if plan.operators.is_none() && plan.runs[0].operators.is_none() && plan.case_of(&plan.runs[0])?.has_bem()
    {
        eprintln!("notice: no --operators: every run assembles its own BEM operators");
    }
    let exe = std::env::current_exe().context("finding the dem-runner executable")?;
    let pending = plan.pending(&dir).len();
    eprintln!("sweep {}: {} runs, {pending} to run", dir.display(), plan.runs.len());
    match args.backend {
        Backend::Local => run_local(&plan, &dir, &exe, args.jobs),
        Backend::Slurm => {
            let opts = SubmitOptions { wait: args.wait, sbatch_args: args.sbatch_args.clone() };
            match slurm::submit(&plan, &dir, &exe, &opts)? {
                Some(s) => eprintln!("submitted {} runs as Slurm job array {}", s.runs.len(), s.job),
                None => eprintln!("nothing to submit: every run is done or in the queue"),
            }
            if args.wait {
                report_states(&plan, &dir)?;
                collect_and_say(&plan, &dir)
            } else {
                eprintln!(
                    "follow it with: dem-runner sweep status {0}; gather it with: dem-runner sweep collect {0}",
                    dir.display()
                );
                Ok(())
            }
        }
    }
}

fn run_local(plan: &Plan, dir: &Path, exe: &Path, jobs: Option<usize>) -> Result<()> {
    let jobs = jobs
        .filter(|&j| j > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let ended = local::run_pending(plan, dir, exe, jobs, &|f, done, total| match &f.failure {
        None => eprintln!("{done}/{total} {} done in {:.1} s", f.name, f.seconds),
        Some(why) => eprintln!("{done}/{total} {} FAILED: {why}", f.name),
    })?;
    let failed: Vec<_> = ended.iter().filter(|f| f.failure.is_some()).collect();
    collect_and_say(plan, dir)?;
    if !failed.is_empty() {
        let names: Vec<&str> = failed.iter().map(|f| f.name.as_str()).collect();
        bail!(
            "{} runs failed ({}); their logs are in {}/runs; --resume {} runs them again",
            failed.len(),
            names.join(", "),
            dir.display(),
            dir.display()
        );
    }
    Ok(())
}

/// Prints the runs that did not finish, with their Slurm state.
fn report_states(plan: &Plan, dir: &Path) -> Result<()> {
    for (name, state) in slurm::states(plan, dir)? {
        if state != "done" {
            eprintln!("{name}: {state}");
        }
    }
    Ok(())
}

fn collect_and_say(plan: &Plan, dir: &Path) -> Result<()> {
    let c = collect(plan, dir).with_context(|| format!("collecting the sweep of {}", dir.display()))?;
    eprintln!(
        "ensemble of {} runs: {}/ensemble.csv, ensemble.h5, plots/{}",
        c.done,
        dir.display(),
        if c.missing.is_empty() {
            String::new()
        } else {
            format!("; not finished: {}", c.missing.join(", "))
        }
    );
    println!("{}", dir.display());
    Ok(())
}
