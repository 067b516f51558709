//! Distributed assembly (issue 18): parts sampled separately and merged give the operator file
//! of a one-process build, byte for byte; a merge of parts that are not one build's whole set is
//! refused naming the file and what is wrong.

use bem_assembler::operators::Wanted;
use bem_assembler::store::build::{Destination, build_operators};
use bem_assembler::store::parts::{Part, build_part, merge};
use bemdem_model::case::Case;
use bemdem_model::limits::Limits;
use std::path::{Path, PathBuf};

fn case(name: &str, set: &[&str]) -> Case {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases").join(name);
    Case::load(&path, &set.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap()
}

fn one_process(case: &Case, want: Wanted, path: &Path) {
    build_operators(
        case,
        Destination::File(path),
        true,
        want,
        &Limits::for_this_machine(),
        &|_| {},
        &|_, _| {},
    )
    .unwrap();
}

fn parts(case: &Case, want: Wanted, count: usize, dir: &Path) -> Vec<PathBuf> {
    (1..=count)
        .map(|index| {
            let p = dir.join(format!("part-{index}-of-{count}.h5"));
            build_part(
                case,
                Part { index, count },
                &p,
                want,
                &Limits::for_this_machine(),
                &|_| {},
                &|_, _| {},
            )
            .unwrap();
            p
        })
        .collect()
}

fn merged(paths: &[PathBuf], out: &Path) -> Result<(), String> {
    merge(paths, Destination::File(out), &|_| {}).map(|_| ()).map_err(|e| e.to_string())
}

#[test]
fn merged_parts_are_the_one_process_file_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    // A coupled case with the paper path's G and H, a BEM-only case, and Radau IIA stage
    // blocks with more parts than some slices can fill evenly.
    let cases = [
        (case("rod-coupled-regular-12.5cm.toml", &["time.duration=6e-5"]), true, 3),
        (case("cavity-bem.toml", &["time.duration=0.02"]), true, 4),
        (case("cavity-bem.toml", &["time.duration=0.02", "bem.cq=\"radau2\""]), false, 5),
        // A fast history: the parts sample its fitted lags' contour, the merge fits the tails.
        (
            case(
                "cavity-coupled-35cm.toml",
                &["time.dt=4e-3", "time.duration=1.6", "bem.dt=\"dem\"", "bem.history=\"fast\""],
            ),
            true,
            3,
        ),
    ];
    for (k, (case, g_and_h, count)) in cases.iter().enumerate() {
        let want = Wanted { g_and_h: *g_and_h };
        let sub = dir.path().join(format!("case{k}"));
        std::fs::create_dir_all(&sub).unwrap();
        let one = sub.join("one.h5");
        one_process(case, want, &one);
        let mut p = parts(case, want, *count, &sub);
        p.reverse(); // any order
        let out = sub.join("merged.h5");
        merged(&p, &out).unwrap();
        assert!(std::fs::read(&one).unwrap() == std::fs::read(&out).unwrap(), "case {k}: files differ");
        if k == 3 {
            let f = bem_assembler::store::operator_file::OperatorFile::open(&out).unwrap();
            assert!(f.meta.fast_history.is_some() && f.g_and_h.is_none(), "case {k}: not a fast history");
        }
    }
}

#[test]
fn a_merge_of_parts_that_are_not_one_whole_build_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let want = Wanted { g_and_h: false };
    let c = case("cavity-bem.toml", &["time.duration=0.02"]);
    let p = parts(&c, want, 3, dir.path());
    let out = dir.path().join("out.h5");

    let e = merged(&p[..2], &out).unwrap_err();
    assert!(e.contains("part 3/3 missing"), "{e}");
    let e = merged(&[p[0].clone(), p[1].clone(), p[1].clone(), p[2].clone()], &out).unwrap_err();
    assert!(e.contains("part 2/3 is given twice"), "{e}");

    // A part of another case (another duration: other contour points).
    let other_dir = dir.path().join("other");
    std::fs::create_dir_all(&other_dir).unwrap();
    let q = parts(&case("cavity-bem.toml", &["time.duration=0.03"]), want, 3, &other_dir);
    let e = merged(&[p[0].clone(), q[1].clone(), p[2].clone()], &out).unwrap_err();
    assert!(e.contains(&q[1].display().to_string()) && e.contains("not of one build"), "{e}");

    // A damaged part: one value's bit flipped.
    let mut bytes = std::fs::read(&p[1]).unwrap();
    let at = bytes.len() - 8;
    bytes[at] ^= 0x10;
    let damaged = dir.path().join("damaged.h5");
    std::fs::write(&damaged, bytes).unwrap();
    let e = merged(&[p[0].clone(), damaged.clone(), p[2].clone()], &out).unwrap_err();
    assert!(e.contains("damaged.h5") && e.contains("checksum mismatch"), "{e}");

    // An operator file is not a part file.
    let ops = dir.path().join("ops.h5");
    one_process(&c, want, &ops);
    let e = merged(&[ops], &out).unwrap_err();
    assert!(e.contains("ops.h5") && e.contains("expected \"bemdem-cq-part\""), "{e}");
    assert!(!out.exists(), "a refused merge leaves no output file");
}

#[test]
fn the_command_line_builds_parts_and_merges_them() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_bem-assembler");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-bem.toml");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(bin).args(args).current_dir(dir.path()).output().unwrap();
        (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let c = case.to_str().unwrap();
    let (ok, err) = run(&["build", c, "--set", "time.duration=0.02", "-o", "one.h5"]);
    assert!(ok, "{err}");
    for i in 1..=2 {
        let part = format!("{i}/2");
        let file = format!("p{i}.h5");
        let (ok, err) = run(&["build", c, "--set", "time.duration=0.02", "--part", &part, "-o", &file]);
        assert!(ok && err.contains(&format!("part {i}/2: contour points")), "{err}");
    }
    let (ok, err) = run(&["merge", "p2.h5", "p1.h5", "-o", "merged.h5"]);
    assert!(ok, "{err}");
    assert!(
        std::fs::read(dir.path().join("one.h5")).unwrap()
            == std::fs::read(dir.path().join("merged.h5")).unwrap()
    );
    let (ok, err) = run(&["build", c, "--part", "3/2", "-o", "x.h5"]);
    assert!(!ok && err.contains("expected I/N"), "{err}");
    let (ok, err) = run(&["merge", "p1.h5", "-o", "m.h5"]);
    assert!(!ok && err.contains("part 2/2 missing"), "{err}");
}

/// Whether a Slurm cluster answers here (started by the project's script when it can be).
fn slurm() -> bool {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/slurm/single-node.sh");
    let ok = std::process::Command::new("bash").arg(&script).status().is_ok_and(|s| s.success());
    if !ok {
        eprintln!(
            "skipped: the Slurm assembly test: {} could not start a one-node cluster here",
            script.display()
        );
    }
    ok
}

#[test]
fn a_four_part_assembly_on_slurm_is_the_one_process_file() {
    if !slurm() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let case_path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/rod-coupled-regular-12.5cm.toml");
    let one = dir.path().join("one.h5");
    one_process(
        &case("rod-coupled-regular-12.5cm.toml", &["time.duration=6e-5"]),
        Wanted { g_and_h: true },
        &one,
    );
    let out = dir.path().join("slurm.h5");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_bem-assembler"))
        .args(["build", case_path.to_str().unwrap(), "--set", "time.duration=6e-5", "--backend", "slurm"])
        .args(["--parts", "4", "--wait", "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("submitted 4 parts as Slurm job array"), "{err}");
    assert!(std::fs::read(&one).unwrap() == std::fs::read(&out).unwrap(), "the merged file differs");
    // The merge removed the part files; the logs stay.
    let parts = dir.path().join("slurm.h5.parts");
    assert!(!parts.join("part-1.h5").exists() && parts.join("part-4.log").is_file());
}
