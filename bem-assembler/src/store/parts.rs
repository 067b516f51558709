//! Distributed assembly: `bem-assembler build --part i/n` samples one slice of the CQ contour
//! into a part file, `bem-assembler merge` turns the parts into the operator file.
//!
//! The contour points l = 0..L/2 are independent (each is sequential inside), so a part is
//! the samples of a contiguous slice ([`Part::range`]) and the merge runs the one-process
//! build's own FFT and coupling on the samples of every part in order: the operator file is
//! the same bits as `bem-assembler build` writes.
//!
//! Part file layout (HDF5, written through a temporary name): root attributes `format` =
//! "bemdem-cq-part", `part`, `parts` (1-based i of n), `first`, `end` (its contour points),
//! `points_total` (L/2 + 1), `fingerprint` (the store id), `g_and_h`, `case_toml` (the resolved
//! case); datasets `s`, `p` and, with `g_and_h`, `g`, `h`, each (points, rows, cols, 2) f64
//! (real, imaginary) with its `xxh3` checksum.

use super::build::{Built, Destination, describe, destination_path, problem_of};
use super::mapped::{CHECKSUM_ATTR, checksum, create_aligned, write_contiguous_f64};
use super::operator_file::{
    attr_str, attr_u64, h5err, read_attr_f64, read_attr_str, read_f64, write, write_through_temp,
};
use crate::operators::{Sample, Wanted, runge_kutta_wants};
use crate::{Error, Result};
use bemdem_model::case::Case;
use faer::{Mat, c64};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Value of a part file's `format` attribute.
pub const PART_FORMAT: &str = "bemdem-cq-part";

/// Part `index` of `count` (1-based, as `--part 2/4` and a Slurm array `1-4` count them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Part {
    /// 1..=count.
    pub index: usize,
    /// Number of parts.
    pub count: usize,
}

impl std::str::FromStr for Part {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("--part {s}: expected I/N with 1 <= I <= N, e.g. 2/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl Part {
    /// The contour points of this part among `total`: contiguous, in order, every point in
    /// exactly one part; a part past the points (count > total) is empty.
    pub fn range(&self, total: usize) -> Range<usize> {
        (total * (self.index - 1) / self.count)..(total * self.index / self.count)
    }
}

/// What [`build_part`] wrote.
#[derive(Debug, Clone)]
pub struct PartBuilt {
    /// The store id of the operators the parts make.
    pub id: String,
    /// The contour points sampled.
    pub range: Range<usize>,
    /// Seconds of assembly.
    pub seconds: f64,
}

/// Samples part `part` of the contour of `case` into the part file `path` (through a
/// temporary name). `say` and `progress(done, total)` as for [`super::build::build_operators`].
pub fn build_part(
    case: &Case,
    part: Part,
    path: &Path,
    want: Wanted,
    limits: &bemdem_model::limits::Limits,
    say: &dyn Fn(&str),
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<PartBuilt> {
    use bemdem_model::limits::{Estimate, Use};
    limits.check(&Estimate::of(case), Use::Build { g_and_h: want.g_and_h })?;
    let (problem, coupled, id) = problem_of(case)?;
    describe(&problem, coupled.as_ref(), say);
    let want = fast_history_wants(&problem, want);
    // A fast history samples the contour of its fitted lags only.
    let contour = problem.history.map_or(problem.contour, |f| f.sampled_contour(&problem.contour));
    let total = contour.samples_needed();
    let range = part.range(total);
    say(&format!(
        "part {}/{}: contour points {}..{} of {total}",
        part.index, part.count, range.start, range.end
    ));
    let target = match &coupled {
        Some(cp) => cp.target(),
        None => problem.target(None),
    };
    let target = crate::operators::Target { contour: &contour, ..target };
    let t0 = std::time::Instant::now();
    let n = range.len();
    let samples = target.samples(want, range.clone(), &|done| progress(done, n))?;
    let seconds = t0.elapsed().as_secs_f64();
    let head = PartHead {
        part,
        range: range.clone(),
        total,
        id: id.clone(),
        g_and_h: runge_kutta_wants(&problem.contour, want).g_and_h,
        case_toml: case.to_toml(),
    };
    write_through_temp(path, |tmp| write_part(tmp, &head, &samples))?;
    Ok(PartBuilt { id, range, seconds })
}

/// The root attributes of a part file.
#[derive(Debug, Clone, PartialEq)]
struct PartHead {
    part: Part,
    range: Range<usize>,
    total: usize,
    id: String,
    g_and_h: bool,
    case_toml: String,
}

/// The stacked (points, rows, cols, 2) values of one operator of every sample.
fn interleaved(samples: &[Sample], pick: impl Fn(&Sample) -> &Mat<c64>) -> (Vec<usize>, Vec<f64>) {
    let (rows, cols) = samples.first().map_or((0, 0), |x| (pick(x).nrows(), pick(x).ncols()));
    let mut data = Vec::with_capacity(samples.len() * rows * cols * 2);
    for m in samples.iter().map(pick) {
        for i in 0..rows {
            for j in 0..cols {
                data.extend([m[(i, j)].re, m[(i, j)].im]);
            }
        }
    }
    (vec![samples.len(), rows, cols, 2], data)
}

/// One operator of a sample.
type Pick = dyn Fn(&Sample) -> &Mat<c64>;

fn write_part(path: &Path, head: &PartHead, samples: &[Sample]) -> Result<()> {
    let file = create_aligned(path)?;
    attr_str(&file, path, "format", PART_FORMAT)?;
    for (name, v) in [
        ("part", head.part.index),
        ("parts", head.part.count),
        ("first", head.range.start),
        ("end", head.range.end),
        ("points_total", head.total),
        ("g_and_h", usize::from(head.g_and_h)),
    ] {
        attr_u64(&file, path, name, v as u64)?;
    }
    attr_str(&file, path, "fingerprint", &head.id)?;
    attr_str(&file, path, "case_toml", &head.case_toml)?;
    let mut ops: Vec<(&str, &Pick)> = vec![("s", &|x| &x.s), ("p", &|x| &x.p)];
    if head.g_and_h {
        ops.push(("g", &|x| &x.gh.as_ref().expect("g_and_h samples").0));
        ops.push(("h", &|x| &x.gh.as_ref().expect("g_and_h samples").1));
    }
    for (name, pick) in ops {
        let (shape, data) = interleaved(samples, pick);
        write_contiguous_f64(&file, path, name, &shape, &data)?;
    }
    file.flush().map_err(h5err(path, "flushing"))
}

fn bad(path: &Path, problem: impl Into<String>) -> Error {
    Error::Dataset { path: path.to_path_buf(), dataset: "/".into(), problem: problem.into() }
}

fn read_head(file: &hdf5::File, path: &Path) -> Result<PartHead> {
    let format = read_attr_str(file, path, "format")
        .map_err(|_| bad(path, "not a bemdem part file (no `format` attribute)"))?;
    if format != PART_FORMAT {
        return Err(bad(
            path,
            format!(
                "format is \"{format}\", expected \"{PART_FORMAT}\" (a file of bem-assembler build --part)"
            ),
        ));
    }
    let int = |name: &str| read_attr_f64(file, path, name).map(|v| v as usize);
    let part = Part { index: int("part")?, count: int("parts")? };
    Ok(PartHead {
        part,
        range: int("first")?..int("end")?,
        total: int("points_total")?,
        id: read_attr_str(file, path, "fingerprint")?,
        g_and_h: int("g_and_h")? != 0,
        case_toml: read_attr_str(file, path, "case_toml")?,
    })
}

/// Reads dataset `name` as (points) complex matrices, checking its checksum and shape.
fn read_matrices(file: &hdf5::File, path: &Path, name: &str, points: usize) -> Result<Vec<Mat<c64>>> {
    let damaged =
        |problem: String| Error::Dataset { path: path.to_path_buf(), dataset: name.into(), problem };
    let ds = file.dataset(name).map_err(h5err(path, &format!("opening dataset {name}")))?;
    let shape = ds.shape();
    let data = read_f64(file, path, name)?;
    let stored = ds
        .attr(CHECKSUM_ATTR)
        .and_then(|a| a.read_scalar::<u64>())
        .map_err(|_| damaged("no checksum attribute".into()))?;
    if stored != checksum(&data) {
        return Err(damaged("checksum mismatch: the part file is damaged; build this part again".into()));
    }
    if shape.len() != 4 || shape[0] != points || shape[3] != 2 {
        return Err(damaged(format!("shape {shape:?}, expected ({points}, rows, cols, 2)")));
    }
    let (rows, cols) = (shape[1], shape[2]);
    Ok((0..points)
        .map(|k| {
            let at = |i: usize, j: usize| 2 * ((k * rows + i) * cols + j);
            Mat::from_fn(rows, cols, |i, j| c64::new(data[at(i, j)], data[at(i, j) + 1]))
        })
        .collect())
}

/// One part file, read.
struct ReadPart {
    path: PathBuf,
    head: PartHead,
    samples: Vec<Sample>,
}

fn read_part(path: &Path) -> Result<ReadPart> {
    let file = super::open_read_only(path).map_err(h5err(path, "opening part file"))?;
    let head = read_head(&file, path)?;
    let points = head.range.len();
    let s = read_matrices(&file, path, "s", points)?;
    let p = read_matrices(&file, path, "p", points)?;
    let gh = if head.g_and_h {
        let g = read_matrices(&file, path, "g", points)?;
        let h = read_matrices(&file, path, "h", points)?;
        g.into_iter().zip(h).map(Some).collect()
    } else {
        vec![None; points]
    };
    let samples = s.into_iter().zip(p).zip(gh).map(|((s, p), gh)| Sample { s, p, gh }).collect();
    Ok(ReadPart { path: path.to_path_buf(), head, samples })
}

/// Checks that `parts` are every part of one build exactly once, and puts them in order.
fn in_order(mut parts: Vec<ReadPart>) -> Result<Vec<ReadPart>> {
    let Some(first) = parts.first() else {
        return Err(Error::Case { key: "merge".into(), problem: "no part files given".into() });
    };
    let (h0, p0) = (first.head.clone(), first.path.clone());
    for r in &parts[1..] {
        let h = &r.head;
        let other = |what: &str| {
            bad(&r.path, format!("{what} differs from {}'s: the parts are not of one build", p0.display()))
        };
        if h.id != h0.id || h.case_toml != h0.case_toml {
            return Err(other("the case (fingerprint or resolved case)"));
        }
        if h.part.count != h0.part.count || h.total != h0.total {
            return Err(other("the number of parts or contour points"));
        }
        if h.g_and_h != h0.g_and_h {
            return Err(other("whether G and H were sampled (--no-g-h)"));
        }
    }
    for r in &parts {
        if r.head.range != r.head.part.range(r.head.total) {
            return Err(bad(&r.path, "its contour points are not those of its part number"));
        }
    }
    parts.sort_by_key(|r| r.head.part.index);
    for w in parts.windows(2) {
        if w[0].head.part.index == w[1].head.part.index {
            return Err(Error::Case {
                key: "merge".into(),
                problem: format!(
                    "part {}/{} is given twice: {} and {}",
                    w[0].head.part.index,
                    h0.part.count,
                    w[0].path.display(),
                    w[1].path.display()
                ),
            });
        }
    }
    let have: Vec<usize> = parts.iter().map(|r| r.head.part.index).collect();
    let missing: Vec<String> =
        (1..=h0.part.count).filter(|i| !have.contains(i)).map(|i| format!("{i}/{}", h0.part.count)).collect();
    if !missing.is_empty() {
        return Err(Error::Case {
            key: "merge".into(),
            problem: format!("part {} missing (build it with --part)", missing.join(", ")),
        });
    }
    Ok(parts)
}

/// Merges the part files `paths` of one build into the operator file at `dest` (through a
/// temporary name): the same bits as the one-process build of their case.
pub fn merge(paths: &[PathBuf], dest: Destination<'_>, say: &dyn Fn(&str)) -> Result<Built> {
    let t0 = std::time::Instant::now();
    let parts = in_order(paths.iter().map(|p| read_part(p)).collect::<Result<Vec<_>>>()?)?;
    let head = parts[0].head.clone();
    let case = Case::from_toml(&head.case_toml, &[])
        .map_err(|e| bad(&parts[0].path, format!("its resolved case does not read back: {e}")))?;
    let (problem, coupled, id) = problem_of(&case)?;
    let contour = problem.history.map_or(problem.contour, |f| f.sampled_contour(&problem.contour));
    if id != head.id || contour.samples_needed() != head.total {
        return Err(bad(
            &parts[0].path,
            "its case gives other operators with this build of bem-assembler (another version wrote the parts?)",
        ));
    }
    say(&format!("merging {} parts: {} contour points", parts.len(), head.total));
    let samples: Vec<Sample> = parts.into_iter().flat_map(|r| r.samples).collect();
    let want = Wanted { g_and_h: head.g_and_h };
    let target = match &coupled {
        Some(cp) => cp.target(),
        None => problem.target(None),
    };
    let mut ops = crate::operators::Target { contour: &contour, ..target }.operators(want, &samples);
    if let Some(plan) = problem.history {
        ops.contour = problem.contour;
        ops = crate::fast_history::finish(ops, plan)?;
    }
    let coupling = match &coupled {
        Some(cp) => Some(cp.coupling_data(ops.stiffness.view().matrix(0))?),
        None => None,
    };
    let path = destination_path(dest, &id)?;
    write(&path, &problem, coupling.as_ref(), &ops, &head.case_toml)?;
    Ok(Built { id, path, reused: None, seconds: t0.elapsed().as_secs_f64() })
}

/// A fast history stores no G^(k), H^(k) (the paper's path sums its history directly).
fn fast_history_wants(problem: &crate::problem::BemProblem, want: Wanted) -> Wanted {
    Wanted { g_and_h: want.g_and_h && problem.history.is_none() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_cover_every_contour_point_once_in_order() {
        for total in [1, 2, 7, 601] {
            for count in 1..=9 {
                let mut next = 0;
                for index in 1..=count {
                    let r = Part { index, count }.range(total);
                    assert_eq!(r.start, next);
                    next = r.end;
                }
                assert_eq!(next, total);
            }
        }
    }

    #[test]
    fn a_part_is_i_of_n_from_one() {
        assert_eq!("2/4".parse::<Part>(), Ok(Part { index: 2, count: 4 }));
        for bad in ["0/4", "5/4", "2", "a/4", "2/"] {
            let e = bad.parse::<Part>().unwrap_err();
            assert!(e.contains("expected I/N"), "{e}");
        }
    }
}
