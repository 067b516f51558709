//! The DEM-only run loop: step the particles, record probes and frames, compare with the
//! analytic solution where the case has one.

use super::checkpoint::{Snapshot, read_checkpoint, write_checkpoint};
use super::checks::{
    FrameSchedule, FrameTaker, LoadWork, Recorded, check_finite, checkpoint, checkpoint_due,
};
use super::types::{RunOptions, RunResult, RunStats};
use crate::probe::{Probe, particle_probes};
use crate::{Error, Result};
use bemdem_dem::DemSystem;
use bemdem_dem::setup::build_system;
use bemdem_model::case::Case;
use bemdem_model::packing::Packing;
use std::time::Instant;

/// Runs a DEM-only case on `packing` (the case's own, or one with the same geometry and
/// packing keys). `t0` is when the set-up began (for the timings).
pub fn run_dem_only(case: &Case, packing: &Packing, opts: &RunOptions, t0: Instant) -> Result<RunResult> {
    let mut sys = build_system(case, packing)?;
    let dt_cr = sys.critical_time_step();
    let ratio = case.time.dt / dt_cr;
    if ratio > 1.0 && !opts.allow_unstable {
        return Err(Error::Unstable { dt: case.time.dt, dt_cr, ratio });
    }
    let probes = particle_probes(case, sys.particles(), &[])?;
    let columns: Vec<String> = probes.iter().flat_map(Probe::columns).collect();
    let steps = case.time.steps();
    let schedule = FrameSchedule::new(case.output.frames, steps);
    let frame = FrameTaker::new(case, &probes);
    let setup_seconds = t0.elapsed().as_secs_f64();
    let (mut times, mut rows, mut frames) =
        (Vec::with_capacity(steps + 1), Vec::with_capacity(steps + 1), Vec::new());
    let record = |sys: &DemSystem, times: &mut Vec<f64>, rows: &mut Vec<Vec<f64>>| {
        let mut row = Vec::with_capacity(columns.len());
        for p in &probes {
            p.sample(sys.particles(), &mut row);
        }
        times.push(sys.time());
        rows.push(row);
    };
    let fingerprint = crate::output::fingerprint(&case.to_toml());
    let (start, mut work) = match &opts.resume {
        Some(path) => {
            let ck = read_checkpoint(path, &fingerprint)?;
            if ck.march.is_some() {
                return Err(Error::case("--resume", "the checkpoint is of a coupled run"));
            }
            sys.restore(ck.dem)?;
            (times, rows, frames) = (ck.times, ck.rows, ck.frames);
            (ck.step, LoadWork::resumed(&sys, ck.work)?)
        }
        None => {
            record(&sys, &mut times, &mut rows);
            if schedule.at_start() {
                frames.push(frame.take(&sys, 0.0, 0.0));
            }
            (0, LoadWork::new(&sys))
        }
    };
    let t1 = Instant::now();
    for n in start..steps {
        checkpoint(opts, n, steps)?;
        check_finite(&sys, n, ratio, false)?;
        sys.step();
        work.after_step(&sys);
        record(&sys, &mut times, &mut rows);
        if schedule.after_step(n) {
            frames.push(frame.take(&sys, work.work, 0.0));
        }
        if let Some(plan) = checkpoint_due(opts, n + 1, steps) {
            let (times, rows, frames) = (&times, &rows, &frames);
            let ck = Snapshot {
                case_fingerprint: &fingerprint,
                dem: &sys,
                times,
                rows,
                frames,
                work: work.state(),
                march: None,
            };
            write_checkpoint(&plan.path, &ck)?;
        }
    }
    let step_seconds = t1.elapsed().as_secs_f64();
    let mut stats = RunStats::of(&sys, steps, dt_cr, setup_seconds, step_seconds, step_seconds, None);
    stats.resumed_from = opts.resume.is_some().then_some(start);
    let radius = sys.particles().radius.clone();
    let (breaks, stress_probes) = (sys.breaks().to_vec(), frame.probe_names());
    Recorded { columns, times, rows, frames, radius, breaks, stress_probes }.finish(case, stats, vec![])
}
