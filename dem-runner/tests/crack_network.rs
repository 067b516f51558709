//! The crack network and the new frame data (issue 16): broken bonds recorded once each, in
//! broken_bonds.csv, summary.json and the bond frames alike; the same for any thread count; and
//! the Love-Weber stress behind the first wave front of the rod equal to the applied traction.

use bemdem_model::case::Case;
use dem_runner::run::{RunOptions, RunResult, run_case};
use std::path::Path;

const ROD: &str = include_str!("../../data/cases/rod-dem.toml");

/// The DEM-only rod with weak bonds: the pulled end breaks off within 1 ms.
fn weak_rod(extra: &[&str]) -> Case {
    let mut o: Vec<String> =
        ["contact.normal_cohesion=600", "contact.shear_cohesion=1800", "time.duration=1e-3"]
            .iter()
            .map(|s| s.to_string())
            .collect();
    o.extend(extra.iter().map(|s| s.to_string()));
    Case::from_toml(ROD, &o).unwrap()
}

fn run_in(threads: usize, case: &Case) -> RunResult {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| run_case(case, &RunOptions::default()).unwrap())
}

/// The values of the appended Int32 array `name` of a binary .vtp.
fn binary_i32(file: &[u8], name: &str) -> Vec<i32> {
    let text_end = file.windows(2).position(|w| w == b"\n_").unwrap();
    let xml = std::str::from_utf8(&file[..text_end]).unwrap();
    let at = xml.find(&format!("Name=\"{name}\"")).unwrap();
    let o = at + xml[at..].find("offset=\"").unwrap() + 8;
    let offset: usize = xml[o..o + xml[o..].find('"').unwrap()].parse().unwrap();
    let start = text_end + 2 + offset;
    let len = u64::from_le_bytes(file[start..start + 8].try_into().unwrap()) as usize;
    file[start + 8..start + 8 + len].chunks(4).map(|c| i32::from_le_bytes(c.try_into().unwrap())).collect()
}

/// The values of the ASCII array `name` of a .vtp.
fn ascii_i32(file: &str, name: &str) -> Vec<i32> {
    let at = file.find(&format!("Name=\"{name}\"")).unwrap();
    let body = &file[at + file[at..].find('>').unwrap() + 1..];
    body[..body.find("</DataArray>").unwrap()].split_whitespace().map(|x| x.parse().unwrap()).collect()
}

fn last_bonds_file(out: &Path) -> std::path::PathBuf {
    let mut files: Vec<_> = std::fs::read_dir(out.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("bonds_"))
        .collect();
    files.sort();
    files.pop().unwrap()
}

#[test]
fn every_broken_bond_is_in_the_csv_the_summary_and_the_bond_frames() {
    let case = weak_rod(&[]);
    let r = run_in(2, &case);
    let broken = r.stats.broken_bonds;
    assert!(broken > 0, "the weak rod should crack");
    assert_eq!(r.breaks.len(), broken);
    // Each bond breaks once.
    let mut pairs: Vec<(u32, u32)> = r.breaks.iter().map(|b| (b.i, b.j)).collect();
    pairs.sort();
    pairs.dedup();
    assert_eq!(pairs.len(), broken);
    // In tension, at a trial force at or above the strength, in the order they broke.
    assert!(
        r.breaks.iter().all(|b| b.mode == bemdem_dem::BreakMode::Tension && b.f_n >= 600.0),
        "{:?}",
        r.breaks
    );
    assert!(r.breaks.windows(2).all(|w| w[0].step <= w[1].step));

    let out = tempfile::tempdir().unwrap();
    dem_runner::output::write_outputs(out.path(), &case, &r).unwrap();
    let csv = std::fs::read_to_string(out.path().join("broken_bonds.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + broken);
    assert!(csv.starts_with("t,step,i,j,x,y,mode,normal_force,shear_force\n"));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["broken_bonds"]["total"], broken);
    assert_eq!(summary["run"]["broken_bonds"], broken);
    let last = std::fs::read(last_bonds_file(out.path())).unwrap();
    let state = binary_i32(&last, "state");
    assert_eq!(state.iter().filter(|&&s| s == dem_runner::output::BROKEN).count(), broken);
    assert!(
        std::fs::read_to_string(out.path().join("bonds.pvd")).unwrap().contains("frames/bonds_00000.vtp")
    );

    // The ASCII frames hold the same cells.
    let ascii_case = weak_rod(&["output.vtk=\"ascii\""]);
    let ascii_out = tempfile::tempdir().unwrap();
    dem_runner::output::write_outputs(ascii_out.path(), &ascii_case, &r).unwrap();
    let text = std::fs::read_to_string(last_bonds_file(ascii_out.path())).unwrap();
    assert_eq!(ascii_i32(&text, "state"), state);
}

#[test]
fn breaks_and_stresses_are_the_same_for_any_thread_count() {
    let case = weak_rod(&[]);
    let (one, two) = (run_in(1, &case), run_in(2, &case));
    assert_eq!(one.breaks, two.breaks);
    let (a, b) = (one.frames.last().unwrap(), two.frames.last().unwrap());
    assert_eq!(a.stress, b.stress);
    assert_eq!(a.contacts, b.contacts);
    assert_eq!(a.rotation, b.rotation);
}

#[test]
fn love_weber_stress_behind_the_first_wave_front_is_the_applied_traction() {
    // At t = 0.2 ms the step's front has travelled c t = 1.03 m from the pulled end (x = 2):
    // behind it the rod carries the applied traction F / (h t) = 21 kN / 0.25 m^2 = 84 kPa.
    // The disks of a square lattice fill pi / 4 of it, so the stress in the solid of the
    // particles is 84 kPa / (pi / 4).
    let case = Case::from_toml(ROD, &["time.duration=2e-4".into(), "output.frames=1".into()]).unwrap();
    let r = run_case(&case, &RunOptions::default()).unwrap();
    let f = r.frames.last().unwrap();
    assert!((f.time - 2e-4).abs() < 1e-12);
    let expected = 21e3 / 0.25 / (std::f64::consts::PI / 4.0);
    let x0: Vec<f64> = f.position.iter().zip(&f.displacement).map(|(p, u)| p.x - u.x).collect();
    // Inner columns between 1.3 and 1.8 m: away from the load and from the front's ringing.
    let picked: Vec<usize> = (0..x0.len()).filter(|&q| (1.3..1.8).contains(&x0[q])).collect();
    assert!(picked.len() > 100);
    let mean_xx = picked.iter().map(|&q| f.stress[q][0]).sum::<f64>() / picked.len() as f64;
    let mean_yy = picked.iter().map(|&q| f.stress[q][3]).sum::<f64>() / picked.len() as f64;
    let mean_xy = picked.iter().map(|&q| f.stress[q][1]).sum::<f64>() / picked.len() as f64;
    let err = (mean_xx - expected).abs() / expected;
    eprintln!("σxx behind the front: {mean_xx:.1} Pa, expected {expected:.1} Pa ({:.2} %)", 100.0 * err);
    assert!(err < 0.03, "σxx {mean_xx} vs {expected}");
    // Uniaxial with ν = 0: no lateral or shear stress.
    assert!(mean_yy.abs() < 1e-3 * expected && mean_xy.abs() < 1e-3 * expected, "{mean_yy} {mean_xy}");
}
