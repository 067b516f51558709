//! Operator files that were damaged or changed underneath (issue 12): a flipped bit anywhere is
//! refused before a result exists (or, where it lands in bytes no value depends on, changes
//! nothing); a file truncated while mapped fails its run without taking the process down.

use bem_assembler::operators::Wanted;
use bem_assembler::store::build::assemble;
use bem_assembler::store::operator_file::OperatorFile;
use bemdem_model::case::Case;
use dem_runner::run::{RunOptions, run_case};
use std::path::{Path, PathBuf};

fn coupled_case() -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-coupled-regular-12.5cm.toml");
    Case::load(&path, &["time.duration=6e-5".into()]).unwrap()
}

fn build(case: &Case, path: &Path) {
    assemble(case, Wanted { g_and_h: true }, &|_| {}).unwrap().write(path, case).unwrap();
}

fn rows_with(case: &Case, ops: &Path) -> Result<Vec<Vec<f64>>, String> {
    let opts = RunOptions { operators: Some(ops.to_path_buf()), ..Default::default() };
    run_case(case, &opts).map(|r| r.rows).map_err(|e| e.to_string())
}

/// Byte ranges of every dataset's values in the file.
fn data_ranges(path: &Path) -> Vec<(String, std::ops::Range<usize>)> {
    let f = hdf5::File::open(path).unwrap();
    let mut out = vec![];
    for name in ["/cq/S", "/cq/P", "/cq/G", "/cq/H", "/N", "/mesh/nodes", "/mesh/elements", "/probes/points"]
        .into_iter()
        .chain(
            ["interface", "fixed", "particles", "masses", "K_lu", "K_perm"]
                .map(|n| Box::leak(format!("/coupling/{n}").into_boxed_str()) as &str),
        )
    {
        let ds = f.dataset(name).unwrap();
        let bytes = 8 * ds.shape().iter().product::<usize>();
        if let (Some(off), true) = (ds.offset(), bytes > 0) {
            out.push((name.to_owned(), off as usize..off as usize + bytes));
        }
    }
    out
}

/// A copy of `src` with bit `bit` of byte `at` flipped.
fn flipped(src: &[u8], dir: &Path, k: usize, at: usize, bit: u8) -> PathBuf {
    let mut bytes = src.to_vec();
    bytes[at] ^= 1 << bit;
    let p = dir.join(format!("flip-{k:04}.h5"));
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn a_flipped_bit_anywhere_is_refused_or_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let case = coupled_case();
    let good = dir.path().join("good.h5");
    build(&case, &good);
    let baseline = rows_with(&case, &good).unwrap();
    let src = std::fs::read(&good).unwrap();
    // A plain copy runs, with the same answer.
    let copy = dir.path().join("copy.h5");
    std::fs::write(&copy, &src).unwrap();
    assert_eq!(rows_with(&case, &copy).unwrap(), baseline);
    let mut rng = bemdem_model::rng::SplitMix64::new(12);
    let mut k = 0;
    let mut reasons = std::collections::BTreeMap::<String, usize>::new();
    // One flip inside the values of every dataset: always refused, naming the dataset.
    for (name, range) in data_ranges(&good) {
        let at = range.start + (rng.range(0.0, 1.0) * range.len() as f64) as usize % range.len();
        let p = flipped(&src, dir.path(), k, at, (k % 8) as u8);
        k += 1;
        let e = rows_with(&case, &p).expect_err(&format!("a flip in {name} was not detected"));
        assert!(e.contains("damaged") || e.contains("checksum"), "{name}: {e}");
    }
    // Flips at random positions of the whole file (HDF5's own structures included).
    let (mut refused, mut harmless) = (0, 0);
    for _ in 0..300 {
        let at = (rng.range(0.0, 1.0) * src.len() as f64) as usize % src.len();
        let p = flipped(&src, dir.path(), k, at, (rng.range(0.0, 8.0) as u8).min(7));
        k += 1;
        match rows_with(&case, &p) {
            Err(e) => {
                refused += 1;
                let kind = if e.contains("checksum") { "by a checksum" } else { "by HDF5 or a shape check" };
                *reasons.entry(kind.to_owned()).or_default() += 1;
            }
            Ok(rows) => {
                assert!(rows == baseline, "byte {at}: a flip changed the answer without an error");
                harmless += 1;
            }
        }
        std::fs::remove_file(&p).unwrap();
    }
    eprintln!("random flips: {refused} refused ({reasons:?}), {harmless} in bytes nothing reads");
    assert!(refused > 200, "{refused} of 300 refused");
}

#[test]
fn a_file_truncated_while_mapped_fails_its_reader_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let case = coupled_case();
    let path = dir.path().join("ops.h5");
    build(&case, &path);
    let file = OperatorFile::open(&path).unwrap();
    assert!(file.unchanged().is_ok());
    // Someone truncates the file in place (as `truncate` or `cp` onto it would).
    let len = std::fs::metadata(&path).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&path).unwrap().set_len(len / 4).unwrap();
    // Reading every mapped value past the new end would raise SIGBUS and end the process.
    let (g, _) = file.g_and_h_views().unwrap();
    let sum: f64 = g.data.iter().sum();
    assert!(sum.is_finite());
    let stacks = file.g_and_h.as_ref().unwrap();
    assert!(stacks.0.damaged() || stacks.1.damaged(), "the fault was not seen");
    let e = file.unchanged().unwrap_err().to_string();
    assert!(e.contains("changed while it was in use"), "{e}");
    // The next run on it is refused at open.
    assert!(rows_with(&case, &path).is_err());
}

#[test]
fn verification_reads_every_dataset_and_names_a_damaged_one() {
    let dir = tempfile::tempdir().unwrap();
    let case = coupled_case();
    let path = dir.path().join("ops.h5");
    build(&case, &path);
    let v = bem_assembler::store::verify::verify_file(&path).unwrap();
    // The 17 datasets of a coupled file with G, H (empty ones included: fixed, probe points;
    // the kept packing's three).
    assert_eq!(v.datasets, 17, "every dataset is covered");
    let src = std::fs::read(&path).unwrap();
    let (_, s) = data_ranges(&path).into_iter().find(|(n, _)| n == "/cq/S").unwrap();
    let bad = flipped(&src, dir.path(), 0, s.start + 3, 2);
    let e = bem_assembler::store::verify::verify_file(&bad).unwrap_err().to_string();
    assert!(e.contains("/cq/S") && e.contains("checksum mismatch"), "{e}");
}
