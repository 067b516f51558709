//! results.h5: the run's series and frames for h5py, every dataset with `unit` and
//! `description` attributes.
//!
//! Layout: `/time` (N+1), `/probes/COL`, `/probe_velocity/COL` (the velocity of probe
//! column COL, m/s, [`super::velocity`]), `/analytic/COL` (N+1 each), `/radius` (P);
//! `/frames/{time (F), step (F, uint64), position, displacement, velocity, force (F, P, 2),
//! rotation, angular_velocity, damage (F, P), stress (F, P, 4: σxx, σxy, σyx, σyy)}`;
//! `/broken_bonds/{time, step, i, j, mode (1 tension, 2 shear), x, y, normal_force,
//! shear_force}` (one entry per broken bond); `/energy/{kinetic, rotational, elastic, friction,
//! broken_bonds, work_of_loads, into_bem, residual}` (F); `/probe_stress/NAME` (F, 4) for the particle
//! probes. Attributes `case_toml` and `version` on the root.

use super::{io, mode_code, probe_description};
use crate::run::RunResult;
use crate::{Error, Result};
use bemdem_model::files::temp_name;
use hdf5::types::VarLenUnicode;
use std::path::Path;

/// A dataset to write: name, shape, unit, description.
struct Described<'a> {
    name: &'a str,
    unit: &'a str,
    description: &'a str,
}

fn text(t: &str) -> VarLenUnicode {
    t.parse().unwrap_or_default()
}

fn describe(ds: &hdf5::Dataset, d: &Described<'_>) -> hdf5::Result<()> {
    for (name, value) in [("unit", d.unit), ("description", d.description)] {
        ds.new_attr::<VarLenUnicode>().create(name)?.write_scalar(&text(value))?;
    }
    Ok(())
}

fn put_f64(g: &hdf5::Group, d: Described<'_>, shape: &[usize], data: &[f64]) -> hdf5::Result<()> {
    let ds = g.new_dataset::<f64>().shape(shape).create(d.name)?;
    ds.write_raw(data)?;
    describe(&ds, &d)
}

fn put_u64(g: &hdf5::Group, d: Described<'_>, data: &[u64]) -> hdf5::Result<()> {
    let ds = g.new_dataset::<u64>().shape([data.len()]).create(d.name)?;
    ds.write_raw(data)?;
    describe(&ds, &d)
}

/// Times and `(column, values)` of a run.
pub type Series = (Vec<f64>, Vec<(String, Vec<f64>)>);

/// The times and probe series of a results.h5, in the run's column order.
pub fn read_series(path: &Path) -> std::result::Result<Series, String> {
    let err = |what: &str| {
        let what = what.to_owned();
        move |e: hdf5::Error| format!("{}: {what}: {e}", path.display())
    };
    let file = bem_assembler::store::open_read_only(path).map_err(err("opening"))?;
    let times = file.dataset("time").and_then(|d| d.read_raw::<f64>()).map_err(err("reading /time"))?;
    let probes = file.group("probes").map_err(err("opening /probes"))?;
    let columns: Vec<String> = match probes.attr("columns").and_then(|a| a.read_scalar::<VarLenUnicode>()) {
        Ok(c) if !c.as_str().is_empty() => c.as_str().split(',').map(str::to_owned).collect(),
        Ok(_) => vec![],
        // Files from before the attribute: name order.
        Err(_) => {
            let mut names = probes.member_names().map_err(err("listing /probes"))?;
            names.sort();
            names
        }
    };
    let series = columns
        .into_iter()
        .map(|c| {
            let v = probes
                .dataset(&c)
                .and_then(|d| d.read_raw::<f64>())
                .map_err(err(&format!("reading /probes/{c}")))?;
            Ok((c, v))
        })
        .collect::<std::result::Result<Vec<_>, String>>()?;
    Ok((times, series))
}

/// The analytic series of `columns` in a results.h5 (those it has; none for a case without an
/// analytic solution).
pub fn read_analytic<'a>(
    path: &Path,
    columns: impl Iterator<Item = &'a str>,
) -> std::result::Result<Vec<(String, Vec<f64>)>, String> {
    let file = bem_assembler::store::open_read_only(path)
        .map_err(|e| format!("{}: opening: {e}", path.display()))?;
    let Ok(group) = file.group("analytic") else { return Ok(vec![]) };
    columns
        .filter(|c| group.link_exists(c))
        .map(|c| {
            let v = group
                .dataset(c)
                .and_then(|d| d.read_raw::<f64>())
                .map_err(|e| format!("{}: reading /analytic/{c}: {e}", path.display()))?;
            Ok((c.to_owned(), v))
        })
        .collect()
}

/// Writes results.h5 at `path` through a temporary name.
pub(crate) fn write_results_h5(path: &Path, resolved: &str, r: &RunResult) -> Result<()> {
    let tmp = temp_name(path);
    let h5 = |what: &str| {
        let (path, what) = (tmp.clone(), what.to_owned());
        move |source| Error::Assembler(bem_assembler::Error::Hdf5 { path, what, source })
    };
    {
        let file = bem_assembler::store::create_unlocked(&tmp).map_err(h5("creating"))?;
        for (name, value) in [("case_toml", resolved), ("version", env!("CARGO_PKG_VERSION"))] {
            file.new_attr::<VarLenUnicode>()
                .create(name)
                .and_then(|a| a.write_scalar(&text(value)))
                .map_err(h5(&format!("writing attribute {name}")))?;
        }
        let root: &hdf5::Group = &file;
        put_f64(
            root,
            Described { name: "time", unit: "s", description: "time of each probe row" },
            &[r.times.len()],
            &r.times,
        )
        .map_err(h5("writing /time"))?;
        let column = |rows: &[Vec<f64>], k: usize| rows.iter().map(|row| row[k]).collect::<Vec<f64>>();
        let probes = file.create_group("probes").map_err(h5("creating /probes"))?;
        // HDF5 lists members by name; the column order of probes.csv is kept here.
        probes
            .new_attr::<VarLenUnicode>()
            .create("columns")
            .and_then(|a| a.write_scalar(&text(&r.columns.join(","))))
            .map_err(h5("writing attribute /probes/columns"))?;
        for (k, col) in r.columns.iter().enumerate() {
            let what = probe_description(col);
            put_f64(
                &probes,
                Described { name: col, unit: "m", description: &what },
                &[r.times.len()],
                &column(&r.rows, k),
            )
            .map_err(h5("writing a probe series"))?;
        }
        let velocity = file.create_group("probe_velocity").map_err(h5("creating /probe_velocity"))?;
        let v = super::velocity_rows(&r.times, &r.rows);
        for (k, col) in r.columns.iter().enumerate() {
            let what = format!("velocity ({}) of {}", super::velocity_column(col), probe_description(col));
            put_f64(
                &velocity,
                Described { name: col, unit: "m/s", description: &what },
                &[r.times.len()],
                &column(&v, k),
            )
            .map_err(h5("writing a probe velocity"))?;
        }
        if let Some(exact) = &r.analytic {
            let g = file.create_group("analytic").map_err(h5("creating /analytic"))?;
            for (k, col) in r.columns.iter().enumerate() {
                let what = format!("analytic solution of {}", probe_description(col));
                put_f64(
                    &g,
                    Described { name: col, unit: "m", description: &what },
                    &[r.times.len()],
                    &column(exact, k),
                )
                .map_err(h5("writing an analytic series"))?;
            }
        }
        let p = r.radius.len();
        put_f64(
            root,
            Described { name: "radius", unit: "m", description: "particle radii, in particle order" },
            &[p],
            &r.radius,
        )
        .map_err(h5("writing /radius"))?;
        write_frames(&file, r).map_err(h5("writing /frames"))?;
        write_breaks(&file, r).map_err(h5("writing /broken_bonds"))?;
        write_energy(&file, r).map_err(h5("writing /energy"))?;
        if !r.stress_probes.is_empty() && !r.frames.is_empty() {
            let g = file.create_group("probe_stress").map_err(h5("creating /probe_stress"))?;
            for (k, name) in r.stress_probes.iter().enumerate() {
                let data: Vec<f64> = r.frames.iter().flat_map(|f| f.probe_stress[k]).collect();
                let what = format!(
                    "mean Love-Weber stress (σxx, σxy, σyx, σyy) of the particles of probe {name}, per frame"
                );
                put_f64(&g, Described { name, unit: "Pa", description: &what }, &[r.frames.len(), 4], &data)
                    .map_err(h5("writing a probe stress"))?;
            }
        }
    }
    std::fs::rename(&tmp, path).map_err(io(path, "renaming into place"))
}

/// A per-particle field of a frame.
type VectorField = fn(&crate::run::Frame) -> &Vec<bemdem_dem::V2>;
type ScalarField = fn(&crate::run::Frame) -> &Vec<f64>;

/// `/frames`: every frame's arrays stacked along a first axis of length F.
fn write_frames(file: &hdf5::File, r: &RunResult) -> hdf5::Result<()> {
    let g = file.create_group("frames")?;
    let (f, p) = (r.frames.len(), r.radius.len());
    let times: Vec<f64> = r.frames.iter().map(|x| x.time).collect();
    put_f64(&g, Described { name: "time", unit: "s", description: "time of each frame" }, &[f], &times)?;
    let steps: Vec<u64> = r.frames.iter().map(|x| x.step as u64).collect();
    put_u64(&g, Described { name: "step", unit: "1", description: "step number of each frame" }, &steps)?;
    let vectors: [(&str, VectorField, &str, &str); 4] = [
        ("position", |x| &x.position, "m", "particle centres (x, y)"),
        ("displacement", |x| &x.displacement, "m", "particle displacements from the start (x, y)"),
        ("velocity", |x| &x.velocity, "m/s", "particle velocities (x, y), at the half step"),
        ("force", |x| &x.force, "N", "resultant force on each particle (contacts and loads)"),
    ];
    for (name, get, unit, description) in vectors {
        let data: Vec<f64> = r.frames.iter().flat_map(|x| get(x).iter().flat_map(|v| [v.x, v.y])).collect();
        put_f64(&g, Described { name, unit, description }, &[f, p, 2], &data)?;
    }
    let scalars: [(&str, ScalarField, &str, &str); 3] = [
        ("rotation", |x| &x.rotation, "rad", "rotation of each particle from the start"),
        (
            "angular_velocity",
            |x| &x.angular_velocity,
            "rad/s",
            "angular velocity of each particle, at the half step",
        ),
        ("damage", |x| &x.damage, "1", "fraction of each particle's initial bonds that are broken"),
    ];
    for (name, get, unit, description) in scalars {
        let data: Vec<f64> = r.frames.iter().flat_map(|x| get(x).iter().copied()).collect();
        put_f64(&g, Described { name, unit, description }, &[f, p], &data)?;
    }
    let stress: Vec<f64> = r.frames.iter().flat_map(|x| x.stress.iter().flatten().copied()).collect();
    let description = "Love-Weber stress of each particle (σxx, σxy, σyx, σyy), tension positive";
    put_f64(&g, Described { name: "stress", unit: "Pa", description }, &[f, p, 4], &stress)
}

/// `/energy`: the energy account at each frame (J), as energy.csv.
fn write_energy(file: &hdf5::File, r: &RunResult) -> hdf5::Result<()> {
    let g = file.create_group("energy")?;
    let f = r.frames.len();
    for (name, get, description) in crate::run::ENERGY_FIELDS {
        let data: Vec<f64> = r.frames.iter().map(|x| get(&x.energy)).collect();
        put_f64(&g, Described { name, unit: "J", description }, &[f], &data)?;
    }
    Ok(())
}

/// `/broken_bonds`: one entry per bond broken over the run, in the order they broke.
fn write_breaks(file: &hdf5::File, r: &RunResult) -> hdf5::Result<()> {
    let g = file.create_group("broken_bonds")?;
    let b = &r.breaks;
    let f = |get: fn(&bemdem_dem::BondBreak) -> f64| b.iter().map(get).collect::<Vec<f64>>();
    let u = |get: fn(&bemdem_dem::BondBreak) -> u64| b.iter().map(get).collect::<Vec<u64>>();
    let dt = r.stats.dt;
    let times: Vec<f64> = b.iter().map(|x| x.step as f64 * dt).collect();
    put_f64(
        &g,
        Described { name: "time", unit: "s", description: "time the bond broke" },
        &[b.len()],
        &times,
    )?;
    put_u64(
        &g,
        Described { name: "step", unit: "1", description: "step whose contact evaluation broke it" },
        &u(|x| x.step as u64),
    )?;
    put_u64(&g, Described { name: "i", unit: "1", description: "first particle" }, &u(|x| u64::from(x.i)))?;
    put_u64(&g, Described { name: "j", unit: "1", description: "second particle" }, &u(|x| u64::from(x.j)))?;
    put_u64(
        &g,
        Described { name: "mode", unit: "1", description: "1: tension (eq. 15), 2: shear (eq. 16)" },
        &u(|x| mode_code(x.mode) as u64),
    )?;
    put_f64(
        &g,
        Described { name: "x", unit: "m", description: "contact point, x" },
        &[b.len()],
        &f(|x| x.point.x),
    )?;
    put_f64(
        &g,
        Described { name: "y", unit: "m", description: "contact point, y" },
        &[b.len()],
        &f(|x| x.point.y),
    )?;
    let what = "trial normal force that exceeded the strength (tension positive)";
    put_f64(&g, Described { name: "normal_force", unit: "N", description: what }, &[b.len()], &f(|x| x.f_n))?;
    let what = "trial shear force at the break";
    put_f64(&g, Described { name: "shear_force", unit: "N", description: what }, &[b.len()], &f(|x| x.f_s))
}
