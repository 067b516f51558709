//! Output files of a run (DESIGN §7): probes.csv, summary.json, results.h5 and ParaView frames.
//! Every file is written under a temporary name and renamed when complete, so an interrupted
//! run never leaves a file that looks finished.

use crate::run::{Frame, RunResult};
use crate::{Error, Result};
use bemdem_model::case::Case;
use bemdem_model::files::temp_name;
use std::fmt::Write as _;
use std::path::Path;

fn io(path: &Path, what: &str) -> impl FnOnce(std::io::Error) -> Error {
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
    let mut s = String::from("t");
    for c in &result.columns {
        s.push(',');
        s.push_str(c);
    }
    s.push('\n');
    for (t, row) in result.times.iter().zip(&result.rows) {
        let _ = write!(s, "{}", csv_number(*t));
        for v in row {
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
/// run's figures and its errors against the analytic solution.
pub fn summary(case: &Case, result: &RunResult) -> serde_json::Value {
    let resolved = case.to_toml();
    serde_json::json!({
        "case": case.model.name,
        "version": env!("CARGO_PKG_VERSION"),
        "fingerprint": fingerprint(&resolved),
        "run": result.stats,
        "errors_vs_analytic": result.errors,
        "resolved_case": resolved,
    })
}

/// Writes every output of a run into the existing folder `dir`.
pub fn write_outputs_into(dir: &Path, case: &Case, result: &RunResult) -> Result<()> {
    let resolved = case.to_toml();
    write_atomic(&dir.join("probes.csv"), probes_csv(result).as_bytes())?;
    let text = serde_json::to_string_pretty(&summary(case, result)).unwrap_or_default();
    write_atomic(&dir.join("summary.json"), text.as_bytes())?;
    write_results_h5(&dir.join("results.h5"), &resolved, result)?;
    write_frames(dir, result)
}

fn write_results_h5(path: &Path, resolved: &str, r: &RunResult) -> Result<()> {
    let tmp = temp_name(path);
    let h5 = |what: &str| {
        let (path, what) = (tmp.clone(), what.to_owned());
        move |source| Error::Assembler(bem_assembler::Error::Hdf5 { path, what, source })
    };
    {
        let file = hdf5::File::create(&tmp).map_err(h5("creating"))?;
        let s: hdf5::types::VarLenUnicode =
            resolved.parse().map_err(|_| Error::case("(case)", "resolved case is not valid text"))?;
        file.new_attr::<hdf5::types::VarLenUnicode>()
            .create("case_toml")
            .and_then(|a| a.write_scalar(&s))
            .map_err(h5("writing attribute case_toml"))?;
        let v: hdf5::types::VarLenUnicode = env!("CARGO_PKG_VERSION").parse().unwrap_or_default();
        file.new_attr::<hdf5::types::VarLenUnicode>()
            .create("version")
            .and_then(|a| a.write_scalar(&v))
            .map_err(h5("writing attribute version"))?;
        let text = |t: &str| -> hdf5::types::VarLenUnicode { t.parse().unwrap_or_default() };
        // Every dataset says its unit and what it holds (h5py: ds.attrs["unit"]).
        let describe = |ds: &hdf5::Dataset, unit: &str, description: &str| -> hdf5::Result<()> {
            for (name, value) in [("unit", unit), ("description", description)] {
                ds.new_attr::<hdf5::types::VarLenUnicode>().create(name)?.write_scalar(&text(value))?;
            }
            Ok(())
        };
        let time =
            file.new_dataset_builder().with_data(&r.times).create("time").map_err(h5("writing /time"))?;
        describe(&time, "s", "time of each probe row").map_err(h5("describing /time"))?;
        let probes = file.create_group("probes").map_err(h5("creating /probes"))?;
        for (k, col) in r.columns.iter().enumerate() {
            let series: Vec<f64> = r.rows.iter().map(|row| row[k]).collect();
            let ds = probes
                .new_dataset_builder()
                .with_data(&series)
                .create(col.as_str())
                .map_err(h5("writing a probe series"))?;
            describe(&ds, "m", &probe_description(col)).map_err(h5("describing a probe series"))?;
        }
        if let Some(exact) = &r.analytic {
            let g = file.create_group("analytic").map_err(h5("creating /analytic"))?;
            for (k, col) in r.columns.iter().enumerate() {
                let series: Vec<f64> = exact.iter().map(|row| row[k]).collect();
                let ds = g
                    .new_dataset_builder()
                    .with_data(&series)
                    .create(col.as_str())
                    .map_err(h5("writing an analytic series"))?;
                let what = format!("analytic solution of {}", probe_description(col));
                describe(&ds, "m", &what).map_err(h5("describing an analytic series"))?;
            }
        }
        let frames = file.create_group("frames").map_err(h5("creating /frames"))?;
        let radius = file
            .new_dataset_builder()
            .with_data(&r.radius)
            .create("radius")
            .map_err(h5("writing /radius"))?;
        describe(&radius, "m", "particle radii, in particle order").map_err(h5("describing /radius"))?;
        for (k, f) in r.frames.iter().enumerate() {
            let g = frames.create_group(&format!("{k:05}")).map_err(h5("creating a frame"))?;
            g.new_attr::<f64>()
                .create("time")
                .and_then(|a| a.write_scalar(&f.time))
                .map_err(h5("writing frame time"))?;
            g.new_attr::<u64>()
                .create("step")
                .and_then(|a| a.write_scalar(&(f.step as u64)))
                .map_err(h5("writing frame step"))?;
            let flat = |v: &[bemdem_dem::V2]| v.iter().flat_map(|p| [p.x, p.y]).collect::<Vec<f64>>();
            for (name, data, unit, what) in [
                ("position", flat(&f.position), "m", "particle centres (x, y)"),
                ("displacement", flat(&f.displacement), "m", "particle displacements from the start (x, y)"),
                ("velocity", flat(&f.velocity), "m/s", "particle velocities (x, y), at the half step"),
            ] {
                let ds = g
                    .new_dataset::<f64>()
                    .shape([data.len() / 2, 2])
                    .create(name)
                    .map_err(h5("writing frame data"))?;
                ds.write_raw(&data).map_err(h5("writing frame data"))?;
                describe(&ds, unit, what).map_err(h5("describing frame data"))?;
            }
            let ds = g
                .new_dataset_builder()
                .with_data(&f.damage)
                .create("damage")
                .map_err(h5("writing frame damage"))?;
            describe(&ds, "1", "fraction of each particle's initial bonds that are broken")
                .map_err(h5("describing frame damage"))?;
        }
    }
    std::fs::rename(&tmp, path).map_err(io(path, "renaming into place"))
}

/// What a probe column holds, from its suffix.
fn probe_description(column: &str) -> String {
    let (name, part) = column.rsplit_once('.').unwrap_or((column, ""));
    let what = match part {
        "ur" => "mean radial displacement",
        "ux" => "x displacement",
        "uy" => "y displacement",
        _ => "displacement",
    };
    format!("probe {name}: {what}")
}

fn write_frames(dir: &Path, r: &RunResult) -> Result<()> {
    if r.frames.is_empty() {
        return Ok(()); // output.frames = 0
    }
    let fdir = dir.join("frames");
    std::fs::create_dir_all(&fdir).map_err(io(&fdir, "creating"))?;
    let mut pvd = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n",
    );
    for (k, f) in r.frames.iter().enumerate() {
        let name = format!("frame_{k:05}.vtp");
        write_atomic(&fdir.join(&name), vtp(f, &r.radius).as_bytes())?;
        let _ = writeln!(pvd, "<DataSet timestep=\"{}\" file=\"frames/{name}\"/>", f.time);
    }
    pvd.push_str("</Collection>\n</VTKFile>\n");
    write_atomic(&dir.join("frames.pvd"), pvd.as_bytes())
}

/// One frame as VTK XML PolyData (ASCII): one vertex per particle with radius, displacement,
/// velocity and damage. In ParaView, glyph by `radius` (scale mode scalar, factor 2) for disks.
fn vtp(f: &Frame, radius: &[f64]) -> String {
    let n = f.position.len();
    let mut s = String::with_capacity(n * 160);
    let _ = write!(
        s,
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>\n<Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\">\n<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n"
    );
    for p in &f.position {
        let _ = writeln!(s, "{} {} 0", p.x, p.y);
    }
    s.push_str("</DataArray>\n</Points>\n<Verts>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    for q in 0..n {
        let _ = writeln!(s, "{q}");
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    for q in 1..=n {
        let _ = writeln!(s, "{q}");
    }
    s.push_str("</DataArray>\n</Verts>\n<PointData Scalars=\"radius\">\n");
    let _ = writeln!(s, "<DataArray type=\"Float64\" Name=\"radius\" format=\"ascii\">");
    for r in radius {
        let _ = writeln!(s, "{r}");
    }
    s.push_str("</DataArray>\n");
    for (name, v) in [("displacement", &f.displacement), ("velocity", &f.velocity)] {
        let _ = writeln!(
            s,
            "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"3\" format=\"ascii\">"
        );
        for p in v {
            let _ = writeln!(s, "{} {} 0", p.x, p.y);
        }
        s.push_str("</DataArray>\n");
    }
    s.push_str("<DataArray type=\"Float64\" Name=\"damage\" format=\"ascii\">\n");
    for d in &f.damage {
        let _ = writeln!(s, "{d}");
    }
    s.push_str("</DataArray>\n</PointData>\n</Piece>\n</PolyData>\n</VTKFile>\n");
    s
}
