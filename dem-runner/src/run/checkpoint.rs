//! Checkpoints of particle runs (`dem-runner run --checkpoint-every N`, `--resume FILE`): the
//! whole state a loop needs to continue bit for bit, in one HDF5 file written through a
//! temporary name. The DEM's state ([`DemState`]), the BEM march's history
//! ([`SavedStepper`]), the trackers of the loop, and the probe rows and frames recorded so far.
//!
//! Layout: root attributes `format` = "bemdem-checkpoint", `version`, `case_fingerprint`,
//! `step`; groups `/dem`, `/dem/contacts`, `/dem/breaks`, `/record` (times, rows),
//! `/frames/KKKKK`, `/march` (coupled runs).

use super::types::{ContactLine, Energy, Frame};
use crate::{Error, Result};
use bem_assembler::coupled_march::SavedStepper;
use bem_assembler::history::SavedHistory;
use bemdem_dem::contact::{ContactOut, ContactProps, ContactState, Contacts};
use bemdem_dem::{BondBreak, BreakMode, DemState, V2};
use hdf5::types::VarLenUnicode;
use std::path::{Path, PathBuf};

const FORMAT: &str = "bemdem-checkpoint";
const VERSION: u64 = 1;

/// When to write checkpoints, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckpointPlan {
    /// Every this many steps.
    pub every: usize,
    /// The file (replaced at each checkpoint).
    pub path: PathBuf,
}

/// The trackers of the work of the loads.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoadWorkState {
    /// x^(k-1) of the loaded particles.
    pub previous: Vec<V2>,
    /// x^(k) of the loaded particles.
    pub current: Vec<V2>,
    /// Work so far, J.
    pub work: f64,
}

/// The coupled march's part of a checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct MarchState {
    /// The interface stepper.
    pub stepper: SavedStepper,
    /// u_I^(n-1) of the next step.
    pub u_prev: Vec<f64>,
    /// Energy into the BEM so far, J.
    pub into_bem: f64,
}

/// Everything a particle run needs to continue from step `step`.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// Fingerprint of the resolved case it belongs to.
    pub case_fingerprint: String,
    /// Steps done.
    pub step: usize,
    /// The DEM.
    pub dem: DemState,
    /// Times recorded so far.
    pub times: Vec<f64>,
    /// Probe rows recorded so far.
    pub rows: Vec<Vec<f64>>,
    /// Frames taken so far.
    pub frames: Vec<Frame>,
    /// The load-work tracker.
    pub work: LoadWorkState,
    /// The coupled march (coupled runs).
    pub march: Option<MarchState>,
}

fn h5(path: &Path, what: &str) -> impl FnOnce(hdf5::Error) -> Error + use<> {
    let (path, what) = (path.to_path_buf(), format!("checkpoint: {what}"));
    move |source| Error::Assembler(bem_assembler::Error::Hdf5 { path, what, source })
}

fn put<T: hdf5::H5Type>(g: &hdf5::Group, name: &str, data: &[T]) -> hdf5::Result<()> {
    g.new_dataset::<T>().shape([data.len()]).create(name)?.write_raw(data)
}

fn get<T: hdf5::H5Type>(g: &hdf5::Group, name: &str) -> hdf5::Result<Vec<T>> {
    g.dataset(name)?.read_raw::<T>()
}

fn attr_u64(g: &hdf5::Group, name: &str, v: u64) -> hdf5::Result<()> {
    g.new_attr::<u64>().create(name)?.write_scalar(&v)
}

fn attr_f64(g: &hdf5::Group, name: &str, v: f64) -> hdf5::Result<()> {
    g.new_attr::<f64>().create(name)?.write_scalar(&v)
}

fn flat(v: &[V2]) -> Vec<f64> {
    v.iter().flat_map(|p| [p.x, p.y]).collect()
}

fn pairs(v: &[f64]) -> Vec<V2> {
    v.chunks_exact(2).map(|c| V2::new(c[0], c[1])).collect()
}

fn put_levels(g: &hdf5::Group, name: &str, levels: &[Vec<f64>]) -> hdf5::Result<()> {
    let width = levels.first().map_or(0, Vec::len);
    let data: Vec<f64> = levels.iter().flatten().copied().collect();
    g.new_dataset::<f64>().shape([levels.len(), width]).create(name)?.write_raw(&data)
}

fn get_levels(g: &hdf5::Group, name: &str) -> hdf5::Result<Vec<Vec<f64>>> {
    let ds = g.dataset(name)?;
    let shape = ds.shape();
    let data = ds.read_raw::<f64>()?;
    let width = shape.get(1).copied().unwrap_or(0).max(1);
    Ok(if shape.first().copied().unwrap_or(0) == 0 {
        vec![]
    } else {
        data.chunks(width).map(<[f64]>::to_vec).collect()
    })
}

fn write_contacts(g: &hdf5::Group, c: &Contacts) -> hdf5::Result<()> {
    put(g, "i", &c.props.iter().map(|p| p.i).collect::<Vec<_>>())?;
    put(g, "j", &c.props.iter().map(|p| p.j).collect::<Vec<_>>())?;
    put(g, "kn", &c.props.iter().map(|p| p.kn).collect::<Vec<_>>())?;
    put(g, "ks", &c.props.iter().map(|p| p.ks).collect::<Vec<_>>())?;
    put(g, "f_n", &c.state.iter().map(|s| s.f_n).collect::<Vec<_>>())?;
    put(g, "f_s", &c.state.iter().map(|s| s.f_s).collect::<Vec<_>>())?;
    put(
        g,
        "flags",
        &c.state.iter().map(|s| u8::from(s.bonded) | u8::from(s.alive) << 1).collect::<Vec<_>>(),
    )?;
    put(g, "dissipated", &c.state.iter().map(|s| s.dissipated).collect::<Vec<_>>())?;
    put(
        g,
        "out",
        &c.out.iter().flat_map(|o| [o.force_i.x, o.force_i.y, o.moment_i, o.moment_j]).collect::<Vec<_>>(),
    )?;
    attr_f64(g, "dropped_dissipation", c.dropped_dissipation)
}

fn read_contacts(g: &hdf5::Group) -> hdf5::Result<Contacts> {
    let (i, j) = (get::<u32>(g, "i")?, get::<u32>(g, "j")?);
    let (kn, ks) = (get::<f64>(g, "kn")?, get::<f64>(g, "ks")?);
    let (f_n, f_s, flags) = (get::<f64>(g, "f_n")?, get::<f64>(g, "f_s")?, get::<u8>(g, "flags")?);
    let dissipated = get::<f32>(g, "dissipated")?;
    let out = get::<f64>(g, "out")?;
    let n = i.len();
    if [j.len(), kn.len(), ks.len(), f_n.len(), f_s.len(), flags.len(), dissipated.len()]
        .iter()
        .any(|&l| l != n)
        || out.len() != 4 * n
    {
        return Err(hdf5::Error::from("the contact arrays have different lengths"));
    }
    Ok(Contacts {
        props: (0..n).map(|c| ContactProps { i: i[c], j: j[c], kn: kn[c], ks: ks[c] }).collect(),
        state: (0..n)
            .map(|c| ContactState {
                f_n: f_n[c],
                f_s: f_s[c],
                bonded: flags[c] & 1 != 0,
                alive: flags[c] & 2 != 0,
                dissipated: dissipated[c],
            })
            .collect(),
        out: out
            .chunks_exact(4)
            .map(|o| ContactOut { force_i: V2::new(o[0], o[1]), moment_i: o[2], moment_j: o[3] })
            .collect(),
        dropped_dissipation: g.attr("dropped_dissipation")?.read_scalar()?,
    })
}

fn write_breaks(g: &hdf5::Group, b: &[BondBreak]) -> hdf5::Result<()> {
    put(g, "step", &b.iter().map(|x| x.step as u64).collect::<Vec<_>>())?;
    put(g, "i", &b.iter().map(|x| x.i).collect::<Vec<_>>())?;
    put(g, "j", &b.iter().map(|x| x.j).collect::<Vec<_>>())?;
    put(g, "shear", &b.iter().map(|x| u8::from(x.mode == BreakMode::Shear)).collect::<Vec<_>>())?;
    put(
        g,
        "values",
        &b.iter().flat_map(|x| [x.f_n, x.f_s, x.point.x, x.point.y, x.energy_lost]).collect::<Vec<_>>(),
    )
}

fn read_breaks(g: &hdf5::Group) -> hdf5::Result<Vec<BondBreak>> {
    let (step, i, j, shear) =
        (get::<u64>(g, "step")?, get::<u32>(g, "i")?, get::<u32>(g, "j")?, get::<u8>(g, "shear")?);
    let values = get::<f64>(g, "values")?;
    if [i.len(), j.len(), shear.len()].iter().any(|&l| l != step.len()) || values.len() != 5 * step.len() {
        return Err(hdf5::Error::from("the break arrays have different lengths"));
    }
    Ok((0..step.len())
        .map(|k| {
            let v = &values[5 * k..5 * k + 5];
            BondBreak {
                step: step[k] as usize,
                i: i[k],
                j: j[k],
                mode: if shear[k] != 0 { BreakMode::Shear } else { BreakMode::Tension },
                f_n: v[0],
                f_s: v[1],
                point: V2::new(v[2], v[3]),
                energy_lost: v[4],
            }
        })
        .collect())
}

fn write_frame(g: &hdf5::Group, f: &Frame) -> hdf5::Result<()> {
    attr_u64(g, "step", f.step as u64)?;
    attr_f64(g, "time", f.time)?;
    attr_u64(g, "broken", f.broken as u64)?;
    for (name, v) in [
        ("position", &f.position),
        ("displacement", &f.displacement),
        ("velocity", &f.velocity),
        ("force", &f.force),
    ] {
        put(g, name, &flat(v))?;
    }
    put(g, "rotation", &f.rotation)?;
    put(g, "angular_velocity", &f.angular_velocity)?;
    put(g, "damage", &f.damage)?;
    put(g, "stress", &f.stress.iter().flatten().copied().collect::<Vec<_>>())?;
    put(g, "probe_stress", &f.probe_stress.iter().flatten().copied().collect::<Vec<_>>())?;
    let e = &f.energy;
    put(
        g,
        "energy",
        &[e.kinetic, e.rotational, e.elastic, e.friction, e.broken_bonds, e.work_of_loads, e.into_bem],
    )?;
    put(g, "contact_ij", &f.contacts.iter().flat_map(|c| [c.i, c.j]).collect::<Vec<_>>())?;
    put(g, "contact_bonded", &f.contacts.iter().map(|c| u8::from(c.bonded)).collect::<Vec<_>>())?;
    put(g, "contact_forces", &f.contacts.iter().flat_map(|c| [c.f_n, c.f_s]).collect::<Vec<_>>())
}

fn quads(v: &[f64]) -> Vec<[f64; 4]> {
    v.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect()
}

fn read_frame(g: &hdf5::Group) -> hdf5::Result<Frame> {
    let e = get::<f64>(g, "energy")?;
    if e.len() != 7 {
        return Err(hdf5::Error::from("a frame's energy has other fields"));
    }
    let ij = get::<u32>(g, "contact_ij")?;
    let bonded = get::<u8>(g, "contact_bonded")?;
    let forces = get::<f64>(g, "contact_forces")?;
    if ij.len() != 2 * bonded.len() || forces.len() != 2 * bonded.len() {
        return Err(hdf5::Error::from("a frame's contact arrays have different lengths"));
    }
    Ok(Frame {
        step: g.attr("step")?.read_scalar::<u64>()? as usize,
        time: g.attr("time")?.read_scalar()?,
        position: pairs(&get::<f64>(g, "position")?),
        displacement: pairs(&get::<f64>(g, "displacement")?),
        velocity: pairs(&get::<f64>(g, "velocity")?),
        rotation: get(g, "rotation")?,
        angular_velocity: get(g, "angular_velocity")?,
        force: pairs(&get::<f64>(g, "force")?),
        stress: quads(&get::<f64>(g, "stress")?),
        damage: get(g, "damage")?,
        contacts: (0..bonded.len())
            .map(|c| ContactLine {
                i: ij[2 * c],
                j: ij[2 * c + 1],
                bonded: bonded[c] != 0,
                f_n: forces[2 * c],
                f_s: forces[2 * c + 1],
            })
            .collect(),
        broken: g.attr("broken")?.read_scalar::<u64>()? as usize,
        probe_stress: quads(&get::<f64>(g, "probe_stress")?),
        energy: Energy {
            kinetic: e[0],
            rotational: e[1],
            elastic: e[2],
            friction: e[3],
            broken_bonds: e[4],
            work_of_loads: e[5],
            into_bem: e[6],
        },
    })
}

/// What a loop hands to [`write_checkpoint`]: the record so far borrowed, not copied.
pub struct Snapshot<'a> {
    /// Fingerprint of the resolved case.
    pub case_fingerprint: &'a str,
    /// The DEM, after its step.
    pub dem: &'a bemdem_dem::DemSystem,
    /// Times recorded so far.
    pub times: &'a [f64],
    /// Probe rows recorded so far.
    pub rows: &'a [Vec<f64>],
    /// Frames taken so far.
    pub frames: &'a [Frame],
    /// The load-work tracker.
    pub work: LoadWorkState,
    /// The coupled march (coupled runs).
    pub march: Option<MarchState>,
}

/// Writes `ck` to `path` through a temporary name: a run killed while writing leaves the
/// previous checkpoint.
pub fn write_checkpoint(path: &Path, ck: &Snapshot<'_>) -> Result<()> {
    let tmp = bemdem_model::files::temp_name(path);
    let e = |what: &str| h5(&tmp, what);
    {
        let file = bem_assembler::store::create_unlocked(&tmp).map_err(e("creating"))?;
        let text = |t: &str| -> VarLenUnicode { t.parse().unwrap_or_default() };
        for (name, value) in [("format", FORMAT), ("case_fingerprint", ck.case_fingerprint)] {
            file.new_attr::<VarLenUnicode>()
                .create(name)
                .and_then(|a| a.write_scalar(&text(value)))
                .map_err(e("attributes"))?;
        }
        attr_u64(&file, "version", VERSION).map_err(e("attributes"))?;
        attr_u64(&file, "step", ck.dem.steps_taken() as u64).map_err(e("attributes"))?;
        let d = &ck.dem.state();
        let dem = file.create_group("dem").map_err(e("/dem"))?;
        (|| -> hdf5::Result<()> {
            attr_u64(&dem, "step", d.step as u64)?;
            attr_u64(&dem, "rebuild", u64::from(d.rebuild))?;
            attr_u64(&dem, "stale", u64::from(d.stale))?;
            for (name, v) in [("x", &d.x), ("v", &d.v), ("force", &d.force), ("anchor", &d.anchor)] {
                put(&dem, name, &flat(v))?;
            }
            put(&dem, "omega", &d.omega)?;
            put(&dem, "theta", &d.theta)?;
            put(&dem, "moment", &d.moment)?;
            put(&dem, "candidates", &d.candidates.iter().flat_map(|&(i, j)| [i, j]).collect::<Vec<_>>())?;
            write_contacts(&dem.create_group("contacts")?, &d.contacts)?;
            write_breaks(&dem.create_group("breaks")?, &d.breaks)
        })()
        .map_err(e("writing /dem"))?;
        let rec = file.create_group("record").map_err(e("/record"))?;
        (|| -> hdf5::Result<()> {
            put(&rec, "times", ck.times)?;
            put_levels(&rec, "rows", ck.rows)?;
            put(&rec, "work_previous", &flat(&ck.work.previous))?;
            put(&rec, "work_current", &flat(&ck.work.current))?;
            attr_f64(&rec, "work", ck.work.work)?;
            let frames = file.create_group("frames")?;
            for (k, f) in ck.frames.iter().enumerate() {
                write_frame(&frames.create_group(&format!("{k:05}"))?, f)?;
            }
            Ok(())
        })()
        .map_err(e("writing /record"))?;
        if let Some(m) = &ck.march {
            let g = file.create_group("march").map_err(e("/march"))?;
            (|| -> hdf5::Result<()> {
                put(&g, "u_prev", &m.u_prev)?;
                attr_f64(&g, "into_bem", m.into_bem)?;
                let h = &m.stepper.history;
                attr_u64(&g, "block_start", h.block_start as u64)?;
                attr_u64(&g, "block_computed", u64::from(h.block_computed))?;
                attr_u64(&g, "inputs", h.inputs.len() as u64)?;
                for (t, input) in h.inputs.iter().enumerate() {
                    put_levels(&g, &format!("input{t}"), input)?;
                }
                put_levels(&g, "interface", &m.stepper.interface)?;
                put_levels(&g, "forces", &m.stepper.forces)
            })()
            .map_err(e("writing /march"))?;
        }
    }
    std::fs::rename(&tmp, path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        what: "renaming the checkpoint into place".into(),
        source,
    })
}

/// Reads a checkpoint, refusing a file that is not one or belongs to another case.
pub fn read_checkpoint(path: &Path, case_fingerprint: &str) -> Result<Checkpoint> {
    let e = |what: &str| h5(path, what);
    let file = bem_assembler::store::open_read_only(path).map_err(e("opening"))?;
    let text = |name: &str| -> Option<String> {
        file.attr(name).and_then(|a| a.read_scalar::<VarLenUnicode>()).ok().map(|s| s.as_str().to_owned())
    };
    if text("format").as_deref() != Some(FORMAT) {
        return Err(Error::case("--resume", format!("{} is not a bemdem checkpoint", path.display())));
    }
    let version = file.attr("version").and_then(|a| a.read_scalar::<u64>()).map_err(e("version"))?;
    if version != VERSION {
        return Err(Error::case(
            "--resume",
            format!("{}: checkpoint version {version}; this build reads {VERSION}", path.display()),
        ));
    }
    if text("case_fingerprint").as_deref() != Some(case_fingerprint) {
        return Err(Error::case(
            "--resume",
            format!(
                "{} was written for another case (or other --set values): resume with the case it came from",
                path.display()
            ),
        ));
    }
    let step = file.attr("step").and_then(|a| a.read_scalar::<u64>()).map_err(e("step"))? as usize;
    let dem = file.group("dem").map_err(e("/dem"))?;
    let flag =
        |g: &hdf5::Group, name: &str| g.attr(name).and_then(|a| a.read_scalar::<u64>()).map(|v| v != 0);
    let state = (|| -> hdf5::Result<DemState> {
        let cand = get::<u32>(&dem, "candidates")?;
        Ok(DemState {
            step: dem.attr("step")?.read_scalar::<u64>()? as usize,
            x: pairs(&get::<f64>(&dem, "x")?),
            v: pairs(&get::<f64>(&dem, "v")?),
            omega: get(&dem, "omega")?,
            theta: get(&dem, "theta")?,
            force: pairs(&get::<f64>(&dem, "force")?),
            moment: get(&dem, "moment")?,
            contacts: read_contacts(&dem.group("contacts")?)?,
            anchor: pairs(&get::<f64>(&dem, "anchor")?),
            candidates: cand.chunks_exact(2).map(|c| (c[0], c[1])).collect(),
            rebuild: flag(&dem, "rebuild")?,
            stale: flag(&dem, "stale")?,
            breaks: read_breaks(&dem.group("breaks")?)?,
        })
    })()
    .map_err(e("reading /dem"))?;
    let rec = file.group("record").map_err(e("/record"))?;
    let (times, rows, work) = (|| -> hdf5::Result<_> {
        let work = LoadWorkState {
            previous: pairs(&get::<f64>(&rec, "work_previous")?),
            current: pairs(&get::<f64>(&rec, "work_current")?),
            work: rec.attr("work")?.read_scalar()?,
        };
        Ok((get::<f64>(&rec, "times")?, get_levels(&rec, "rows")?, work))
    })()
    .map_err(e("reading /record"))?;
    let frames_group = file.group("frames").map_err(e("/frames"))?;
    let mut names = frames_group.member_names().map_err(e("/frames"))?;
    names.sort();
    let frames = names
        .iter()
        .map(|n| frames_group.group(n).and_then(|g| read_frame(&g)))
        .collect::<hdf5::Result<Vec<_>>>()
        .map_err(e("reading /frames"))?;
    let march = match file.group("march") {
        Ok(g) => Some(
            (|| -> hdf5::Result<MarchState> {
                let inputs = g.attr("inputs")?.read_scalar::<u64>()? as usize;
                let history = SavedHistory {
                    inputs: (0..inputs)
                        .map(|t| get_levels(&g, &format!("input{t}")))
                        .collect::<hdf5::Result<_>>()?,
                    block_start: g.attr("block_start")?.read_scalar::<u64>()? as usize,
                    block_computed: flag(&g, "block_computed")?,
                };
                Ok(MarchState {
                    stepper: SavedStepper {
                        history,
                        interface: get_levels(&g, "interface")?,
                        forces: get_levels(&g, "forces")?,
                    },
                    u_prev: get(&g, "u_prev")?,
                    into_bem: g.attr("into_bem")?.read_scalar()?,
                })
            })()
            .map_err(e("reading /march"))?,
        ),
        Err(_) => None,
    };
    if rows.len() != times.len() || state.step != step {
        return Err(Error::case(
            "--resume",
            format!("{} is inconsistent (rows, times and steps disagree)", path.display()),
        ));
    }
    Ok(Checkpoint {
        case_fingerprint: case_fingerprint.to_owned(),
        step,
        dem: state,
        times,
        rows,
        frames,
        work,
        march,
    })
}
