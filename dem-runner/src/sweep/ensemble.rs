//! The ensemble of a sweep, gathered from its finished runs: `ensemble.csv` (one row per run),
//! `ensemble.h5` (every run's probes, and per group the ensemble mean, min and max) and
//! `plots/` (each probe's mean with its min-max envelope over the analytic solution, the
//! paper's Figs. 10-12; the RMS error against D_ref when the sweep spans `packing.d_ref`,
//! Fig. 13).
//!
//! A group is the runs that share every swept value but the seed: the envelope of a group is
//! over its packings. PPV is the peak of |Δu / Δt| over consecutive rows of a probe's series
//! (the probes record displacements).

use super::{Plan, PlannedRun, is_done, run_dir};
use crate::output::read_series;
use crate::plot::{PALETTE, Quantity, Series, line_plot};
use crate::{Error, Result};
use hdf5::types::VarLenUnicode;
use std::path::Path;

/// What one finished run gave.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The planned run.
    pub run: PlannedRun,
    /// Row times, s.
    pub time: Vec<f64>,
    /// (column, series) of its probes.
    pub probes: Vec<(String, Vec<f64>)>,
    /// (column, series) of the analytic solution, where the case has one.
    pub analytic: Vec<(String, Vec<f64>)>,
    /// (column, RMS, max) errors against the analytic solution, relative to the static value.
    pub errors: Vec<(String, f64, f64)>,
    /// Bonds broken during the run.
    pub broken_bonds: u64,
    /// Seconds the run measured (setup and steps).
    pub run_seconds: f64,
}

fn bad(path: &Path, problem: impl Into<String>) -> Error {
    Error::case("sweep", format!("{}: {}", path.display(), problem.into()))
}

/// Reads the outcome of finished run `r` from its output folder.
pub fn read_outcome(dir: &Path, r: &PlannedRun) -> Result<RunOutcome> {
    let out = run_dir(dir, r);
    let summary_path = out.join("summary.json");
    let text = std::fs::read_to_string(&summary_path).map_err(|e| bad(&summary_path, e.to_string()))?;
    let summary: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(&summary_path, e.to_string()))?;
    let errors = summary["errors_vs_analytic"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|e| {
                    Some((e["column"].as_str()?.to_owned(), e["rms"].as_f64()?, e["max"].as_f64()?))
                })
                .collect()
        })
        .unwrap_or_default();
    let stats = &summary["run"];
    let run_seconds =
        stats["setup_seconds"].as_f64().unwrap_or(0.0) + stats["step_seconds"].as_f64().unwrap_or(0.0);
    let results = out.join("results.h5");
    let (time, probes) = read_series(&results).map_err(|e| bad(&results, e))?;
    let analytic = crate::output::read_analytic(&results, probes.iter().map(|(c, _)| c.as_str()))
        .map_err(|e| bad(&results, e))?;
    Ok(RunOutcome {
        run: r.clone(),
        time,
        probes,
        analytic,
        errors,
        broken_bonds: stats["broken_bonds"].as_u64().unwrap_or(0),
        run_seconds,
    })
}

/// The runs of one group: same swept values but the seed.
#[derive(Debug, Clone)]
pub struct Group {
    /// The swept (key, value) pairs but the seed.
    pub params: Vec<(String, String)>,
    /// Indices into the outcomes.
    pub members: Vec<usize>,
}

impl Group {
    /// `key=value` pairs joined, or "all runs".
    pub fn label(&self) -> String {
        if self.params.is_empty() {
            "all runs".into()
        } else {
            self.params.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
        }
    }
}

/// Groups `outcomes` by their swept values but the seed, in plan order.
pub fn groups(outcomes: &[RunOutcome]) -> Vec<Group> {
    let mut out: Vec<Group> = vec![];
    for (i, o) in outcomes.iter().enumerate() {
        match out.iter_mut().find(|g| g.params == o.run.params) {
            Some(g) => g.members.push(i),
            None => out.push(Group { params: o.run.params.clone(), members: vec![i] }),
        }
    }
    out
}

/// Mean, min and max over the members of `g` of column `col`, when they share one time axis.
fn envelope(outcomes: &[RunOutcome], g: &Group, col: &str) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let first = &outcomes[g.members[0]];
    let series: Vec<&Vec<f64>> = g
        .members
        .iter()
        .map(|&i| &outcomes[i])
        .filter(|o| o.time == first.time)
        .filter_map(|o| o.probes.iter().find(|(c, _)| c == col).map(|(_, v)| v))
        .collect();
    if series.len() != g.members.len() {
        return None;
    }
    let n = first.time.len();
    let at = |k: usize| series.iter().map(move |s| s[k]);
    let mean = (0..n).map(|k| at(k).sum::<f64>() / series.len() as f64).collect();
    let min = (0..n).map(|k| at(k).fold(f64::INFINITY, f64::min)).collect();
    let max = (0..n).map(|k| at(k).fold(f64::NEG_INFINITY, f64::max)).collect();
    Some((mean, min, max))
}

/// What [`collect`] wrote.
#[derive(Debug, Clone)]
pub struct Collected {
    /// Runs in the ensemble (finished).
    pub done: usize,
    /// Runs of the plan that have not finished.
    pub missing: Vec<String>,
    /// The outcomes, in plan order.
    pub outcomes: Vec<RunOutcome>,
}

/// Gathers the finished runs of the sweep in `dir` into `ensemble.csv`, `ensemble.h5` and
/// `plots/` (each written through a temporary name).
pub fn collect(plan: &Plan, dir: &Path) -> Result<Collected> {
    let mut outcomes = vec![];
    let mut missing = vec![];
    for r in &plan.runs {
        if is_done(dir, r) {
            outcomes.push(read_outcome(dir, r)?);
        } else {
            missing.push(r.name.clone());
        }
    }
    write_csv(plan, dir, &outcomes, &missing)?;
    write_h5(plan, dir, &outcomes)?;
    write_plots(plan, dir, &outcomes)?;
    Ok(Collected { done: outcomes.len(), missing, outcomes })
}

fn write_csv(plan: &Plan, dir: &Path, outcomes: &[RunOutcome], missing: &[String]) -> Result<()> {
    use std::fmt::Write as _;
    let error_cols: Vec<String> =
        outcomes.first().map(|o| o.errors.iter().map(|e| e.0.clone()).collect()).unwrap_or_default();
    let probe_cols: Vec<String> =
        outcomes.first().map(|o| o.probes.iter().map(|p| p.0.clone()).collect()).unwrap_or_default();
    let mut s = String::from("run,state,seed");
    for a in &plan.axes {
        let _ = write!(s, ",{}", a.key);
    }
    for c in &error_cols {
        let _ = write!(s, ",{c}.rms,{c}.max");
    }
    for c in &probe_cols {
        let _ = write!(s, ",{c}.peak,{c}.ppv");
    }
    s.push_str(",broken_bonds,run_seconds\n");
    let seed = |r: &PlannedRun| r.seed.map(|x| x.to_string()).unwrap_or_default();
    let params = |r: &PlannedRun| {
        r.params.iter().map(|(_, v)| format!(",{}", v.replace(',', ";"))).collect::<String>()
    };
    for o in outcomes {
        let _ = write!(s, "{},done,{}{}", o.run.name, seed(&o.run), params(&o.run));
        for c in &error_cols {
            match o.errors.iter().find(|e| &e.0 == c) {
                Some((_, rms, max)) => {
                    let _ = write!(s, ",{rms:?},{max:?}");
                }
                None => s.push_str(",,"),
            }
        }
        for c in &probe_cols {
            match o.probes.iter().find(|p| &p.0 == c) {
                Some((_, u)) => {
                    let p = crate::output::peak_and_ppv(&o.time, &[u]);
                    let (peak, ppv) = (p.peak, p.ppv);
                    let _ = write!(s, ",{peak:?},{ppv:?}");
                }
                None => s.push_str(",,"),
            }
        }
        let _ = writeln!(s, ",{},{:.3}", o.broken_bonds, o.run_seconds);
    }
    for name in missing {
        let r = plan.runs.iter().find(|r| &r.name == name).expect("a planned run");
        let empty = ",".repeat(2 * (error_cols.len() + probe_cols.len()) + 2);
        let _ = writeln!(s, "{name},missing,{}{}{empty}", seed(r), params(r));
    }
    let path = dir.join("ensemble.csv");
    bemdem_model::files::write_atomic(&path, s.as_bytes()).map_err(|source| Error::Io {
        path,
        what: "writing".into(),
        source,
    })
}

fn text(t: &str) -> VarLenUnicode {
    t.parse().unwrap_or_default()
}

fn put(g: &hdf5::Group, name: &str, data: &[f64], unit: &str, description: &str) -> hdf5::Result<()> {
    let ds = g.new_dataset::<f64>().shape([data.len()]).create(name)?;
    ds.write_raw(data)?;
    for (k, v) in [("unit", unit), ("description", description)] {
        ds.new_attr::<VarLenUnicode>().create(k)?.write_scalar(&text(v))?;
    }
    Ok(())
}

fn put_text(loc: &hdf5::Location, name: &str, value: &str) -> hdf5::Result<()> {
    loc.new_attr::<VarLenUnicode>().create(name)?.write_scalar(&text(value))
}

/// ensemble.h5: `/runs/NAME/{time, probes/COL, analytic/COL}` with the run's `overrides`
/// attribute; `/groups/gNNNN/{time, COL/mean, COL/min, COL/max}` with `params` and `runs`.
fn write_h5(plan: &Plan, dir: &Path, outcomes: &[RunOutcome]) -> Result<()> {
    let path = dir.join("ensemble.h5");
    let tmp = bemdem_model::files::temp_name(&path);
    let h5 = |what: &str| {
        let (p, what) = (tmp.clone(), what.to_owned());
        move |source| Error::Assembler(bem_assembler::Error::Hdf5 { path: p, what, source })
    };
    let written = (|| -> hdf5::Result<()> {
        let file = bem_assembler::store::create_unlocked(&tmp)?;
        put_text(&file, "case", &plan.case.display().to_string())?;
        put_text(&file, "set", &plan.set.join("\n"))?;
        put_text(&file, "version", env!("CARGO_PKG_VERSION"))?;
        let runs = file.create_group("runs")?;
        for o in outcomes {
            let g = runs.create_group(&o.run.name)?;
            put_text(&g, "overrides", &o.run.overrides().join("\n"))?;
            put(&g, "time", &o.time, "s", "time of each row")?;
            let p = g.create_group("probes")?;
            for (c, v) in &o.probes {
                put(&p, c, v, "m", &format!("probe {c} of this run"))?;
            }
            let a = g.create_group("analytic")?;
            for (c, v) in &o.analytic {
                put(&a, c, v, "m", &format!("analytic solution at probe {c}"))?;
            }
        }
        let groups_g = file.create_group("groups")?;
        for (k, grp) in groups(outcomes).iter().enumerate() {
            let g = groups_g.create_group(&format!("g{k:04}"))?;
            put_text(&g, "params", &grp.label())?;
            let names: Vec<&str> = grp.members.iter().map(|&i| outcomes[i].run.name.as_str()).collect();
            put_text(&g, "runs", &names.join(","))?;
            let first = &outcomes[grp.members[0]];
            put(&g, "time", &first.time, "s", "time of each row")?;
            for (c, _) in &first.probes {
                if let Some((mean, min, max)) = envelope(outcomes, grp, c) {
                    let cg = g.create_group(c)?;
                    put(&cg, "mean", &mean, "m", &format!("mean of {c} over the group's runs"))?;
                    put(&cg, "min", &min, "m", &format!("least {c} over the group's runs"))?;
                    put(&cg, "max", &max, "m", &format!("largest {c} over the group's runs"))?;
                }
            }
        }
        file.flush()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(h5("writing")(e));
    }
    std::fs::rename(&tmp, &path).map_err(|source| Error::Io {
        path: path.clone(),
        what: "renaming into place".into(),
        source,
    })
}

/// `colour` a third as strong, for the min and max curves beside a mean.
fn lighter(colour: crate::plot::Rgb) -> crate::plot::Rgb {
    colour.map(|x| (255.0 - (255.0 - f64::from(x)) * 0.35) as u8)
}

/// A file-name form of a group label.
fn file_stem(label: &str) -> String {
    label.chars().map(|c| if c.is_ascii_alphanumeric() || c == '.' || c == '-' { c } else { '_' }).collect()
}

fn write_plots(plan: &Plan, dir: &Path, outcomes: &[RunOutcome]) -> Result<()> {
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots).map_err(|source| Error::Io {
        path: plots.clone(),
        what: "creating".into(),
        source,
    })?;
    let (t, u) = (Quantity { name: "t", unit: "s" }, Quantity { name: "u", unit: "m" });
    let groups = groups(outcomes);
    for grp in &groups {
        let first = &outcomes[grp.members[0]];
        for (c, _) in &first.probes {
            let Some((mean, min, max)) = envelope(outcomes, grp, c) else { continue };
            let colour = PALETTE[0];
            let light = lighter(colour);
            let n = grp.members.len();
            let mut series = vec![
                Series { name: format!("mean of {n} runs"), x: &first.time, y: mean, colour, dashed: false },
                Series { name: "min".into(), x: &first.time, y: min, colour: light, dashed: false },
                Series { name: "max".into(), x: &first.time, y: max, colour: light, dashed: false },
            ];
            if let Some((_, exact)) = first.analytic.iter().find(|(a, _)| a == c) {
                series.push(Series {
                    name: "analytic".into(),
                    x: &first.time,
                    y: exact.clone(),
                    colour: [0, 0, 0],
                    dashed: true,
                });
            }
            let title = format!("{c}: ensemble ({})", grp.label());
            let name = if groups.len() == 1 {
                format!("{c}.png")
            } else {
                format!("{c}-{}.png", file_stem(&grp.label()))
            };
            line_plot(&title, t, u, &series)?.save(&plots.join(name))?;
        }
    }
    if plan.axes.iter().any(|a| a.key == "packing.d_ref") {
        write_error_against_d_ref(&plots, outcomes)?;
    }
    Ok(())
}

/// Fig. 13: the mean RMS error of each column against D_ref, with the least and largest over
/// the runs of each D_ref.
fn write_error_against_d_ref(plots: &Path, outcomes: &[RunOutcome]) -> Result<()> {
    let d_ref = |o: &RunOutcome| {
        o.run.params.iter().find(|(k, _)| k == "packing.d_ref").and_then(|(_, v)| v.parse::<f64>().ok())
    };
    let mut sizes: Vec<f64> = outcomes.iter().filter_map(d_ref).collect();
    sizes.sort_by(f64::total_cmp);
    sizes.dedup();
    let cols: Vec<String> =
        outcomes.first().map(|o| o.errors.iter().map(|e| e.0.clone()).collect()).unwrap_or_default();
    if sizes.is_empty() || cols.is_empty() {
        return Ok(());
    }
    let mut series = vec![];
    for (k, c) in cols.iter().enumerate() {
        let stats: Vec<(f64, f64, f64)> = sizes
            .iter()
            .map(|&d| {
                let v: Vec<f64> = outcomes
                    .iter()
                    .filter(|o| d_ref(o) == Some(d))
                    .filter_map(|o| o.errors.iter().find(|e| &e.0 == c).map(|e| 100.0 * e.1))
                    .collect();
                let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
                (
                    mean,
                    v.iter().copied().fold(f64::INFINITY, f64::min),
                    v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                )
            })
            .collect();
        let colour = PALETTE[k % PALETTE.len()];
        let light = lighter(colour);
        series.push(Series {
            name: format!("{c} mean"),
            x: &sizes,
            y: stats.iter().map(|s| s.0).collect(),
            colour,
            dashed: false,
        });
        series.push(Series {
            name: format!("{c} min"),
            x: &sizes,
            y: stats.iter().map(|s| s.1).collect(),
            colour: light,
            dashed: false,
        });
        series.push(Series {
            name: format!("{c} max"),
            x: &sizes,
            y: stats.iter().map(|s| s.2).collect(),
            colour: light,
            dashed: false,
        });
    }
    let (x, y) = (Quantity { name: "D_ref", unit: "m" }, Quantity { name: "RMS error", unit: "%" });
    line_plot("RMS error against D_ref", x, y, &series)?.save(&plots.join("error-vs-d_ref.png"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(name: &str, seed: u64, f_e: &str, u: Vec<f64>) -> RunOutcome {
        let time: Vec<f64> = (0..u.len()).map(|k| k as f64 * 1e-3).collect();
        RunOutcome {
            run: PlannedRun {
                name: name.into(),
                seed: Some(seed),
                params: vec![("contact.f_e".into(), f_e.into())],
                operators: None,
            },
            time,
            probes: vec![("A.ur".into(), u)],
            analytic: vec![],
            errors: vec![],
            broken_bonds: 0,
            run_seconds: 0.0,
        }
    }

    #[test]
    fn groups_are_the_runs_of_one_value_and_their_envelope_is_over_the_seeds() {
        let runs = vec![
            outcome("run-0000", 1, "9", vec![0.0, 1.0, 4.0]),
            outcome("run-0001", 2, "9", vec![0.0, 3.0, 2.0]),
            outcome("run-0002", 1, "11", vec![0.0, 5.0, 5.0]),
        ];
        let g = groups(&runs);
        assert_eq!(g.len(), 2);
        assert_eq!((g[0].members.clone(), g[1].members.clone()), (vec![0, 1], vec![2]));
        assert_eq!(g[0].label(), "contact.f_e=9");
        let (mean, min, max) = envelope(&runs, &g[0], "A.ur").unwrap();
        assert_eq!((mean, min, max), (vec![0.0, 2.0, 3.0], vec![0.0, 1.0, 2.0], vec![0.0, 3.0, 4.0]));
        // Runs of other lengths share no envelope.
        let mut other = runs.clone();
        other[1] = outcome("run-0001", 2, "9", vec![0.0, 3.0]);
        assert!(envelope(&other, &g[0], "A.ur").is_none());
    }
}
