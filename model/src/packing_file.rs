//! Packings from files (`packing.kind = "file"`): disks brought from another generator, or a
//! packing written by `dem-runner packing` and read back.
//!
//! Two formats, told apart by their first data line:
//! - CSV with a header naming the columns `x,y,r` and optionally `lining` (1 for a disk that
//!   lines a boundary, as `dem-runner packing` writes them; 0 or absent for the interior);
//! - YADE's text export (`yade.export.text`): whitespace-separated `x y z r` (or `x y r`), `#`
//!   comment lines; every disk is interior.
//!
//! The lining is always the case's own (generated from the geometry and `d_ref`: its disks are
//! the boundaries' load points and, on the interface, the BEM nodes); lining rows of a file
//! must match it, so a file written for another geometry is refused. Interior disks must have
//! a positive radius and a centre inside the region.

use crate::geometry::{P2, Region};
use crate::{Error, Result};
use std::path::Path;

/// Largest packing file read, bytes (2e7 particles at about 80 bytes a row).
pub const MAX_PACKING_BYTES: u64 = 2 << 30;

/// One disk of a packing file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FileDisk {
    /// Centre, m.
    pub centre: P2,
    /// Radius, m.
    pub radius: f64,
    /// A lining disk (CSV `lining = 1`).
    pub lining: bool,
    /// Line of the file, from 1.
    pub line: usize,
}

fn bad(path: &Path, line: usize, problem: impl std::fmt::Display) -> Error {
    Error::invalid("packing.file", format!("{}: line {line}: {problem}", path.display()))
}

/// Reads the disks of a packing file.
pub fn read_disks(path: &Path) -> Result<Vec<FileDisk>> {
    let text = crate::files::read_text_capped(path, MAX_PACKING_BYTES)
        .map_err(|e| Error::invalid("packing.file", format!("{}: {e}", path.display())))?;
    let lines = text.lines().enumerate().map(|(k, l)| (k + 1, l.trim())).filter(|(_, l)| !l.is_empty());
    let Some((first_no, first)) = lines.clone().find(|(_, l)| !l.starts_with('#')) else {
        return Err(Error::invalid("packing.file", format!("{}: no disks in the file", path.display())));
    };
    let number = |no: usize, s: &str, what: &str| -> Result<f64> {
        let v: f64 =
            s.trim().parse().map_err(|_| bad(path, no, format!("{what} \"{s}\" is not a number")))?;
        if v.is_finite() { Ok(v) } else { Err(bad(path, no, format!("{what} is {v}"))) }
    };
    let mut disks = vec![];
    if first.contains(',') {
        // CSV: the first line is the header.
        let header: Vec<String> = first.split(',').map(|h| h.trim().to_ascii_lowercase()).collect();
        let col = |name: &str| header.iter().position(|h| h == name);
        let (Some(x), Some(y), Some(r)) = (col("x"), col("y"), col("r")) else {
            return Err(bad(
                path,
                first_no,
                format!("the header names the columns x, y and r (and optionally lining); it is \"{first}\""),
            ));
        };
        let lining = col("lining");
        for (no, l) in lines.filter(|(no, l)| *no > first_no && !l.starts_with('#')) {
            let f: Vec<&str> = l.split(',').collect();
            if f.len() != header.len() {
                return Err(bad(path, no, format!("{} fields, the header has {}", f.len(), header.len())));
            }
            let is_lining = match lining.map(|k| f[k].trim()) {
                None | Some("0") => false,
                Some("1") => true,
                Some(v) => return Err(bad(path, no, format!("lining is 0 or 1, not \"{v}\""))),
            };
            let centre = P2::new(number(no, f[x], "x")?, number(no, f[y], "y")?);
            disks.push(FileDisk { centre, radius: number(no, f[r], "r")?, lining: is_lining, line: no });
        }
    } else {
        // YADE text: x y z r, or x y r.
        for (no, l) in lines.filter(|(_, l)| !l.starts_with('#')) {
            let f: Vec<&str> = l.split_whitespace().collect();
            let (x, y, r) = match f.len() {
                4 => (f[0], f[1], f[3]),
                3 => (f[0], f[1], f[2]),
                n => return Err(bad(path, no, format!("{n} columns; a YADE export has x y z r"))),
            };
            let centre = P2::new(number(no, x, "x")?, number(no, y, "y")?);
            disks.push(FileDisk { centre, radius: number(no, r, "r")?, lining: false, line: no });
        }
    }
    for d in &disks {
        if d.radius <= 0.0 {
            return Err(bad(path, d.line, format!("radius {} is not positive", d.radius)));
        }
    }
    Ok(disks)
}

/// The interior disks of a file, checked against the region and its generated lining
/// (`lining_centre`, `lining_radius`).
pub fn interior_disks(
    path: &Path,
    region: &Region,
    lining_centre: &[P2],
    lining_radius: &[f64],
) -> Result<(Vec<P2>, Vec<f64>)> {
    let disks = read_disks(path)?;
    let lined: Vec<&FileDisk> = disks.iter().filter(|d| d.lining).collect();
    if !lined.is_empty() {
        let scale = lining_radius.iter().fold(0.0f64, |a, &r| a.max(r));
        let same = lined.len() == lining_centre.len()
            && lined.iter().zip(lining_centre.iter().zip(lining_radius)).all(|(d, (c, r))| {
                (d.centre - c).norm() <= 1e-9 * scale && (d.radius - r).abs() <= 1e-9 * scale
            });
        if !same {
            return Err(Error::invalid(
                "packing.file",
                format!(
                    "{}: its {} lining disks are not the lining of this case's geometry and d_ref ({} disks): was it written for another case?",
                    path.display(),
                    lined.len(),
                    lining_centre.len()
                ),
            ));
        }
    }
    let mut centre = vec![];
    let mut radius = vec![];
    for d in disks.iter().filter(|d| !d.lining) {
        if !region.contains(d.centre) {
            return Err(bad(
                path,
                d.line,
                format!("the disk at ({}, {}) is outside the DEM region", d.centre.x, d.centre.y),
            ));
        }
        centre.push(d.centre);
        radius.push(d.radius);
    }
    if centre.is_empty() {
        return Err(Error::invalid("packing.file", format!("{}: no interior disks", path.display())));
    }
    Ok((centre, radius))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::case::Case;
    use crate::packing::generate;

    const ROD: &str = include_str!("../../data/cases/rod-dem.toml");

    fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn file_case(file: &Path) -> Case {
        Case::from_toml(
            ROD,
            &["packing.kind=\"file\"".into(), format!("packing.file=\"{}\"", file.display())],
        )
        .unwrap()
    }

    #[test]
    fn a_packing_written_as_csv_reads_back_to_the_same_bits() {
        let dir = tempfile::tempdir().unwrap();
        let irregular =
            Case::from_toml(ROD, &["packing.kind=\"irregular\"".into(), "packing.seed=7".into()]).unwrap();
        let region = irregular.region().unwrap().unwrap();
        let generated = generate(&region, &irregular.packing_spec().unwrap()).unwrap();
        let path = write(dir.path(), "pack.csv", &generated.to_csv());
        let case = file_case(&path);
        let read = generate(&region, &case.packing_spec().unwrap()).unwrap();
        assert_eq!(read, generated);
    }

    #[test]
    fn a_yade_text_export_is_the_interior_and_the_lining_is_the_cases() {
        let dir = tempfile::tempdir().unwrap();
        let text = "#format x_y_z_r\n1.0 0.1 0 0.01\n1.5\t0.12 0.0 0.012\n\n# a comment\n0.5 0.2 0 0.011\n";
        let path = write(dir.path(), "pack.txt", text);
        let case = file_case(&path);
        let region = case.region().unwrap().unwrap();
        let p = generate(&region, &case.packing_spec().unwrap()).unwrap();
        let lining = p.lining.len();
        assert_eq!(p.len(), lining + 3);
        assert_eq!(p.centre[lining], P2::new(1.0, 0.1));
        assert_eq!(p.radius[lining + 2], 0.011);
    }

    #[test]
    fn bad_packing_files_name_the_file_the_line_and_the_problem() {
        let dir = tempfile::tempdir().unwrap();
        let err = |name: &str, text: &str| -> String {
            let path = write(dir.path(), name, text);
            let case = file_case(&path);
            let region = case.region().unwrap().unwrap();
            generate(&region, &case.packing_spec().unwrap()).unwrap_err().to_string()
        };
        let e = err("a.csv", "x,y,r\n1.0,0.1,0.01\n1.0,zero,0.01\n");
        assert!(e.contains("a.csv: line 3") && e.contains("y \"zero\" is not a number"), "{e}");
        let e = err("b.csv", "x,y,radius\n1,0.1,0.01\n");
        assert!(e.contains("b.csv: line 1") && e.contains("x, y and r"), "{e}");
        let e = err("c.csv", "x,y,r\n1.0,0.1,-0.01\n");
        assert!(e.contains("line 2") && e.contains("not positive"), "{e}");
        let e = err("d.csv", "x,y,r\n5.0,0.1,0.01\n");
        assert!(e.contains("line 2") && e.contains("outside the DEM region"), "{e}");
        let e = err("e.csv", "x,y,r,lining\n0,0,0.01,1\n1,0.1,0.01,0\n");
        assert!(e.contains("lining disks are not the lining"), "{e}");
        let e = err("f.txt", "1.0 0.1 0.01 3 4\n");
        assert!(e.contains("5 columns"), "{e}");
        let e = err("g.csv", "# nothing\n");
        assert!(e.contains("no disks"), "{e}");
        let e = err("h.csv", "x,y,r\n1.0,0.1\n");
        assert!(e.contains("2 fields, the header has 3"), "{e}");
        let missing =
            Case::from_toml(ROD, &["packing.kind=\"file\"".into(), "packing.file=\"/no/such.csv\"".into()])
                .unwrap();
        let region = missing.region().unwrap().unwrap();
        let e = generate(&region, &missing.packing_spec().unwrap()).unwrap_err().to_string();
        assert!(e.starts_with("packing.file: /no/such.csv"), "{e}");
    }

    #[test]
    fn the_case_asks_for_a_file_with_kind_file_and_only_then() {
        let e = Case::from_toml(ROD, &["packing.kind=\"file\"".into()]).unwrap_err().to_string();
        assert!(e.starts_with("packing.file:"), "{e}");
        let e = Case::from_toml(ROD, &["packing.file=\"p.csv\"".into()]).unwrap_err().to_string();
        assert!(e.contains("only with packing.kind"), "{e}");
    }

    #[test]
    fn a_relative_file_is_relative_to_the_case_file() {
        let dir = tempfile::tempdir().unwrap();
        let text = ROD.replace("kind = \"regular\"", "kind = \"file\"\nfile = \"packs/p.csv\"");
        let case_path = write(dir.path(), "case.toml", &text);
        let case = Case::load(&case_path, &[]).unwrap();
        let file = case.packing.unwrap().file.unwrap();
        assert_eq!(Path::new(&file), std::path::absolute(dir.path().join("packs/p.csv")).unwrap());
    }
}
