//! `dem-runner demo cavity|rod|fracture`: the paper's examples end to end (DESIGN §7). The
//! case file is written into the output directory (rerun it with `dem-runner run`), the
//! operators are assembled into a cache directory unless they are there already (the store
//! id is the fingerprint of what they depend on), the case runs against them, and the outputs
//! of a run plus plots/*.png are written.

use crate::output::write_outputs_into;
use crate::plot::{
    BondState, ColourScale, PALETTE, Quantity, Series, crack_picture, line_plot, particle_picture,
};
use crate::run::{Monitor, RunOptions, RunResult, run_dem};
use crate::{Error, Result};
use bem_assembler::operators::Wanted;
use bem_assembler::store::build::{assemble_problem, problem_of};
use bemdem_model::case::Case;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The paper's examples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Example {
    /// §4.2: cavity under a sudden pressure, D_ref = 10 cm (data/cases/cavity-coupled-10cm.toml).
    Cavity,
    /// §4.1: rod, regular pack D_ref = 2.5 cm (data/cases/rod-coupled-regular-2.5cm.toml).
    Rod,
    /// §4.3: cavity fracturing under a 10 ms pulse (data/cases/cavity-fracture.toml).
    Fracture,
}

impl std::str::FromStr for Example {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "cavity" => Ok(Self::Cavity),
            "rod" => Ok(Self::Rod),
            "fracture" => Ok(Self::Fracture),
            _ => Err(format!("\"{s}\" is not cavity, rod or fracture")),
        }
    }
}

impl Example {
    fn case_text(self) -> (&'static str, &'static str) {
        match self {
            Self::Cavity => {
                ("cavity-coupled-10cm.toml", include_str!("../../data/cases/cavity-coupled-10cm.toml"))
            }
            Self::Rod => (
                "rod-coupled-regular-2.5cm.toml",
                include_str!("../../data/cases/rod-coupled-regular-2.5cm.toml"),
            ),
            Self::Fracture => ("cavity-fracture.toml", include_str!("../../data/cases/cavity-fracture.toml")),
        }
    }
}

fn io(path: &Path, what: &str) -> impl FnOnce(std::io::Error) -> Error {
    let (path, what) = (path.to_path_buf(), what.to_owned());
    move |source| Error::Io { path, what, source }
}

/// The operator file of `case` in `cache`, assembled first when it is not there; `say` gets
/// what is being done, for the user.
pub fn cached_operators(
    case: &Case,
    cache: &Path,
    say: &dyn Fn(&str),
    assembly: &(dyn Fn(usize, usize) + Sync),
) -> Result<PathBuf> {
    let (problem, coupled, id) = problem_of(case)?;
    let path = cache.join(format!("{id}.h5"));
    if path.exists() {
        // Reused only when whole and long enough: otherwise rebuilt.
        match bem_assembler::store::build::reusable(&path, problem.contour.steps) {
            Ok(_) => {
                say(&format!("operators: {} (cached, verified)", path.display()));
                return Ok(path);
            }
            Err(why) => say(&format!("operators: rebuilding {}: {why}", path.display())),
        }
    }
    std::fs::create_dir_all(cache).map_err(io(cache, "creating the operator cache"))?;
    say(&format!(
        "operators: assembling {} frequencies for {} boundary nodes into {} ...",
        problem.contour.samples_needed(),
        problem.mesh.node_count(),
        path.display()
    ));
    let t0 = Instant::now();
    let total = problem.contour.samples_needed();
    let built =
        assemble_problem(problem, coupled, id, Wanted { g_and_h: false }, &|done| assembly(done, total))?;
    built.write(&path, case)?;
    say(&format!("operators: assembled in {:.1} s", t0.elapsed().as_secs_f64()));
    Ok(path)
}

/// Runs `example` into `out`, with operators cached in `cache`, reporting to `monitor`;
/// `say` gets what is being done, for the user, `assembly` the contour points assembled of
/// all when the operators are built.
pub fn run_demo(
    example: Example,
    out: &Path,
    cache: &Path,
    monitor: Option<Monitor>,
    say: &dyn Fn(&str),
    assembly: &(dyn Fn(usize, usize) + Sync),
) -> Result<RunResult> {
    // Everything (case, outputs, plots) goes into one set, in place only when complete.
    let set = crate::output_set::OutputSet::begin(out)?;
    let (name, text) = example.case_text();
    let case_path = set.dir().join(name);
    crate::output::write_atomic(&case_path, text.as_bytes())?;
    let case = Case::load(&case_path, &[]).map_err(|e| Error::case("(demo case)", e.to_string()))?;
    let ops = cached_operators(&case, cache, say, assembly)?;
    let result = run_dem(&case, &RunOptions { operators: Some(ops), monitor, ..Default::default() })?;
    write_outputs_into(set.dir(), &case, &result)?;
    write_plots(set.dir(), &case, &result, example)?;
    set.commit()?;
    Ok(result)
}

/// The lines of a frame's crack picture: its contacts and the bonds broken so far.
pub fn crack_lines(
    f: &crate::run::Frame,
    breaks: &[bemdem_dem::BondBreak],
) -> Vec<(usize, usize, BondState)> {
    let contacts = f.contacts.iter().map(|c| {
        (c.i as usize, c.j as usize, if c.bonded { BondState::Bonded } else { BondState::Frictional })
    });
    let broken =
        breaks[..f.broken.min(breaks.len())].iter().map(|b| (b.i as usize, b.j as usize, BondState::Broken));
    contacts.chain(broken).collect()
}

/// plots/probes.png (every probe column, with the analytic solution dashed where there is
/// one) and, for the fracture example, velocity, damage and crack-network pictures of the
/// frames.
pub fn write_plots(out: &Path, case: &Case, r: &RunResult, example: Example) -> Result<()> {
    let dir = out.join("plots");
    std::fs::create_dir_all(&dir).map_err(io(&dir, "creating the plot directory"))?;
    let mut series = vec![];
    for (k, col) in r.columns.iter().enumerate() {
        // The transverse component of a point probe on a symmetry line is noise: skip it.
        if col.ends_with(".uy") && example != Example::Fracture {
            continue;
        }
        let colour = PALETTE[series.len() / 2 % PALETTE.len()];
        series.push(Series {
            name: col.clone(),
            x: &r.times,
            y: r.rows.iter().map(|row| row[k]).collect(),
            colour,
            dashed: false,
        });
        if let Some(exact) = &r.analytic {
            series.push(Series {
                name: format!("{col} analytic"),
                x: &r.times,
                y: exact.iter().map(|row| row[k]).collect(),
                colour: colour.map(|c| (f64::from(c) * 0.55) as u8),
                dashed: true,
            });
        }
    }
    let title = format!("{}: probes", case.model.name);
    let (t, u) = (Quantity { name: "t", unit: "s" }, Quantity { name: "u", unit: "m" });
    line_plot(&title, t, u, &series)?.save(&dir.join("probes.png"))?;
    if example == Example::Fracture {
        let speed = |f: &crate::run::Frame| f.velocity.iter().map(|v| v.norm()).collect::<Vec<f64>>();
        // One scale for every frame, so frames compare; the 99.5 % quantile keeps the few late
        // fast fragments from darkening the rest (they are drawn in the top colour).
        let q = Quantity { name: "speed", unit: "m/s" };
        let speed_scale = ColourScale::covering(r.frames.iter().flat_map(speed), 0.995, q);
        let intact_scale = ColourScale::fixed(1.0, Quantity { name: "intact bond fraction", unit: "" });
        for f in &r.frames {
            let centre: Vec<[f64; 2]> = f.position.iter().map(|p| [p.x, p.y]).collect();
            let ms = (f.time * 1e3).round();
            let title = format!("velocity at {ms} ms");
            particle_picture(&title, &centre, &r.radius, &speed(f), &speed_scale)?
                .save(&dir.join(format!("velocity-{:05}.png", f.step)))?;
            // As in the paper's Fig. 17: yellow intact, dark blue all bonds broken.
            let intact: Vec<f64> = f.damage.iter().map(|d| 1.0 - d).collect();
            let title = format!("damage at {ms} ms (dark = broken)");
            particle_picture(&title, &centre, &r.radius, &intact, &intact_scale)?
                .save(&dir.join(format!("damage-{:05}.png", f.step)))?;
            let title = format!("crack network at {ms} ms");
            crack_picture(&title, &centre, &r.radius, &crack_lines(f, &r.breaks))?
                .save(&dir.join(format!("cracks-{:05}.png", f.step)))?;
        }
    }
    Ok(())
}
