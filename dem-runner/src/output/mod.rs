//! Output files of a run (DESIGN §7): probes.csv, summary.json, results.h5 and ParaView frames.
//! Every file is written under a temporary name and renamed when complete, so an interrupted
//! run never leaves a file that looks finished.

mod frames;
mod peaks;
mod results_h5;
mod velocity;
mod vtk;

pub use frames::{BONDED, BROKEN, FRICTIONAL, frame_files, mode_code};
pub use peaks::{ProbePeak, peak_and_ppv, probe_peaks};
pub use results_h5::{Series, read_analytic, read_series};
pub use velocity::{derivative, velocity_column, velocity_rows};

use crate::run::RunResult;
use crate::{Error, Result};
use bemdem_model::case::Case;
use std::fmt::Write as _;
use std::path::Path;

pub(crate) fn io(path: &Path, what: &str) -> impl FnOnce(std::io::Error) -> Error {
    let (path, what) = (path.to_path_buf(), what.to_owned());
    move |source| Error::Io { path, what, source }
}

/// Writes `bytes` to `path` through a temporary file in the same directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    bemdem_model::files::write_atomic(path, bytes).map_err(io(path, "writing"))
}

/// A hex fingerprint of the resolved case text (first 16 hex digits of SHA-256).
pub fn fingerprint(text: &str) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(text.as_bytes()).iter().take(8).fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// probes.csv: header `t,COL,...`, one row per step, shortest round-trip decimal floats
/// ([`csv_number`]).
pub fn probes_csv(result: &RunResult) -> String {
    series_csv(&result.columns, &result.times, &result.rows)
}

/// probe_velocity.csv: the velocity of every probe column ([`velocity_column`] names it,
/// [`derivative`] computes it), in the layout of probes.csv, m/s.
pub fn probe_velocity_csv(result: &RunResult) -> String {
    let columns: Vec<String> = result.columns.iter().map(|c| velocity_column(c)).collect();
    series_csv(&columns, &result.times, &velocity_rows(&result.times, &result.rows))
}

fn series_csv(columns: &[String], times: &[f64], rows: &[Vec<f64>]) -> String {
    let mut s = String::from("t");
    for c in columns {
        s.push(',');
        s.push_str(c);
    }
    s.push('\n');
    for (t, row) in times.iter().zip(rows) {
        let _ = write!(s, "{}", csv_number(*t));
        for v in row {
            let _ = write!(s, ",{}", csv_number(*v));
        }
        s.push('\n');
    }
    s
}

/// broken_bonds.csv: `t,step,i,j,x,y,mode,normal_force,shear_force`, one row per bond broken
/// over the run, in the order they broke (`mode`: tension or shear; the forces are the trial
/// forces that exceeded the strength, N; x, y the contact point, m).
pub fn broken_bonds_csv(result: &RunResult) -> String {
    let mut s = String::from("t,step,i,j,x,y,mode,normal_force,shear_force\n");
    for b in &result.breaks {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            csv_number(b.step as f64 * result.stats.dt),
            b.step,
            b.i,
            b.j,
            csv_number(b.point.x),
            csv_number(b.point.y),
            b.mode.name(),
            csv_number(b.f_n),
            csv_number(b.f_s)
        );
    }
    s
}

/// energy.csv: the energy account at each frame, J: `t,kinetic,rotational,elastic,friction,
/// broken_bonds,work_of_loads,into_bem,residual` (residual: stored + dissipated + transmitted
/// - work; [`crate::run::Energy`]).
pub fn energy_csv(result: &RunResult) -> String {
    let mut s = String::from("t");
    for (name, _, _) in crate::run::ENERGY_FIELDS {
        let _ = write!(s, ",{name}");
    }
    s.push('\n');
    for f in &result.frames {
        s.push_str(&csv_number(f.time));
        for (_, get, _) in crate::run::ENERGY_FIELDS {
            let _ = write!(s, ",{}", csv_number(get(&f.energy)));
        }
        s.push('\n');
    }
    s
}

/// The energy balance of a run: its residual at the end and its largest over the frames,
/// each divided by the largest work of the loads (None without frames or without work).
pub fn energy_balance(result: &RunResult) -> Option<serde_json::Value> {
    let last = result.frames.last()?;
    let work = result.frames.iter().map(|f| f.energy.work_of_loads.abs()).fold(0.0, f64::max);
    if work == 0.0 {
        return None;
    }
    let worst = result.frames.iter().map(|f| f.energy.residual().abs()).fold(0.0, f64::max);
    Some(serde_json::json!({
        "work_of_loads": last.energy.work_of_loads,
        "into_bem": last.energy.into_bem,
        "final_error": last.energy.residual() / work,
        "max_error": worst / work,
    }))
}

/// probe_stress.csv: `t,NAME.sxx,NAME.sxy,NAME.syx,NAME.syy,...` at each frame, the mean
/// Love-Weber stress (Pa, tension positive) of the particles each particle probe reads.
pub fn probe_stress_csv(result: &RunResult) -> String {
    let mut s = String::from("t");
    for name in &result.stress_probes {
        for c in ["sxx", "sxy", "syx", "syy"] {
            let _ = write!(s, ",{name}.{c}");
        }
    }
    s.push('\n');
    for f in &result.frames {
        s.push_str(&csv_number(f.time));
        for v in f.probe_stress.iter().flatten() {
            let _ = write!(s, ",{}", csv_number(*v));
        }
        s.push('\n');
    }
    s
}

/// The shortest decimal that reads back to the same f64, with an exponent where a plain one
/// would be long (`8.560507858135225e-10`, not `0.0000000008560507858135225`).
pub fn csv_number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Writes every output of a run as the folder `dir`, replacing a previous output there whole
/// ([`OutputSet`](crate::output_set::OutputSet)).
pub fn write_outputs(dir: &Path, case: &Case, result: &RunResult) -> Result<()> {
    let set = crate::output_set::OutputSet::begin(dir)?;
    write_outputs_into(set.dir(), case, result)?;
    set.commit()
}

/// What summary.json holds: the case, the version, the fingerprint of the resolved case, the
/// run's figures, its errors against the analytic solution and each probe's peak displacement
/// and PPV with their times.
pub fn summary(case: &Case, result: &RunResult) -> serde_json::Value {
    let resolved = case.to_toml();
    serde_json::json!({
        "case": case.model.name,
        "version": env!("CARGO_PKG_VERSION"),
        "fingerprint": fingerprint(&resolved),
        "run": result.stats,
        "broken_bonds": {
            "total": result.breaks.len(),
            "tension": result.breaks.iter().filter(|b| b.mode == bemdem_dem::BreakMode::Tension).count(),
            "shear": result.breaks.iter().filter(|b| b.mode == bemdem_dem::BreakMode::Shear).count(),
        },
        "errors_vs_analytic": result.errors,
        "probe_peaks": probe_peaks(&result.columns, &result.times, &result.rows),
        "energy_balance": energy_balance(result),
        "resolved_case": resolved,
    })
}

/// Writes every output of a run into the existing folder `dir`.
pub fn write_outputs_into(dir: &Path, case: &Case, result: &RunResult) -> Result<()> {
    let resolved = case.to_toml();
    write_atomic(&dir.join("probes.csv"), probes_csv(result).as_bytes())?;
    write_atomic(&dir.join("probe_velocity.csv"), probe_velocity_csv(result).as_bytes())?;
    let text = serde_json::to_string_pretty(&summary(case, result)).unwrap_or_default();
    write_atomic(&dir.join("summary.json"), text.as_bytes())?;
    results_h5::write_results_h5(&dir.join("results.h5"), &resolved, result)?;
    if !result.radius.is_empty() {
        write_atomic(&dir.join("broken_bonds.csv"), broken_bonds_csv(result).as_bytes())?;
    }
    if !result.stress_probes.is_empty() && !result.frames.is_empty() {
        write_atomic(&dir.join("probe_stress.csv"), probe_stress_csv(result).as_bytes())?;
    }
    if !result.frames.is_empty() {
        write_atomic(&dir.join("energy.csv"), energy_csv(result).as_bytes())?;
    }
    frames::write_frames(dir, result, case.output.vtk)
}

/// What a probe column holds, from its suffix.
pub(crate) fn probe_description(column: &str) -> String {
    let (name, part) = column.rsplit_once('.').unwrap_or((column, ""));
    let what = match part {
        "ur" => "mean radial displacement",
        "ux" => "x displacement",
        "uy" => "y displacement",
        _ => "displacement",
    };
    format!("probe {name}: {what}")
}
