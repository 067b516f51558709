//! ParaView frames of a run: particles (`frames.pvd` over `frames/frame_NNNNN.vtp`) and the
//! bond network (`bonds.pvd` over `frames/bonds_NNNNN.vtp`).

use super::vtk::{Array, PolyData, Values, collection, polydata_file};
use super::{io, write_atomic};
use crate::Result;
use crate::run::{Frame, RunResult};
use bemdem_dem::{BondBreak, BreakMode};
use bemdem_model::case::VtkEncoding;
use std::path::Path;

/// `state` of a bond cell.
pub const BONDED: i32 = 0;
/// `state` of a broken bond.
pub const BROKEN: i32 = 1;
/// `state` of a frictional contact (not a bond).
pub const FRICTIONAL: i32 = 2;

/// `mode` of a broken bond cell (0 for the others).
pub fn mode_code(m: BreakMode) -> i32 {
    match m {
        BreakMode::Tension => 1,
        BreakMode::Shear => 2,
    }
}

fn pairs(v: &[bemdem_dem::V2]) -> impl Iterator<Item = [f64; 2]> + '_ {
    v.iter().map(|p| [p.x, p.y])
}

/// One frame's particles: a vertex per particle with id, radius, displacement, velocity,
/// rotation, angular velocity, force, Love-Weber stress (a 3x3 tensor, zero out of plane) and
/// damage. In ParaView, glyph by `radius` (scale mode scalar, factor 2) for disks.
pub(crate) fn particles(f: &Frame, radius: &[f64]) -> PolyData {
    let n = f.position.len();
    let stress = f.stress.iter().flat_map(|s| [s[0], s[1], 0.0, s[2], s[3], 0.0, 0.0, 0.0, 0.0]).collect();
    PolyData {
        points: pairs(&f.position).collect(),
        verts: true,
        lines: vec![],
        point_data: vec![
            Array::scalar("id", Values::I32((0..n as i32).collect())),
            Array::scalar("radius", Values::F64(radius.to_vec())),
            Array::vector("displacement", pairs(&f.displacement)),
            Array::vector("velocity", pairs(&f.velocity)),
            Array::scalar("rotation", Values::F64(f.rotation.clone())),
            Array::scalar("angular_velocity", Values::F64(f.angular_velocity.clone())),
            Array::vector("force", pairs(&f.force)),
            Array { name: "stress", components: 9, values: Values::F64(stress) },
            Array::scalar("damage", Values::F64(f.damage.clone())),
        ],
        cell_data: vec![],
    }
}

/// One frame's bond network: a line between the centres of every live contact (state 0
/// bonded, 2 frictional, with its normal and shear force) and of every bond broken so far
/// (state 1, with the force that broke it, its break time and mode: 1 tension, 2 shear).
pub(crate) fn bonds(f: &Frame, breaks: &[BondBreak], dt: f64) -> PolyData {
    let broken = &breaks[..f.broken.min(breaks.len())];
    let mut lines = Vec::with_capacity(f.contacts.len() + broken.len());
    let (mut state, mut f_n, mut f_s, mut t_break, mut mode) = (vec![], vec![], vec![], vec![], vec![]);
    for c in &f.contacts {
        lines.push([c.i as i32, c.j as i32]);
        state.push(if c.bonded { BONDED } else { FRICTIONAL });
        f_n.push(c.f_n);
        f_s.push(c.f_s);
        t_break.push(-1.0);
        mode.push(0);
    }
    for b in broken {
        lines.push([b.i as i32, b.j as i32]);
        state.push(BROKEN);
        f_n.push(b.f_n);
        f_s.push(b.f_s);
        t_break.push(b.step as f64 * dt);
        mode.push(mode_code(b.mode));
    }
    PolyData {
        points: pairs(&f.position).collect(),
        verts: false,
        lines,
        point_data: vec![],
        cell_data: vec![
            Array::scalar("state", Values::I32(state)),
            Array::scalar("normal_force", Values::F64(f_n)),
            Array::scalar("shear_force", Values::F64(f_s)),
            Array::scalar("break_time", Values::F64(t_break)),
            Array::scalar("break_mode", Values::I32(mode)),
        ],
    }
}

/// The particle and bond files of one frame, as a run writes them into `frames/`.
pub fn frame_files(
    f: &Frame,
    radius: &[f64],
    breaks: &[BondBreak],
    dt: f64,
    encoding: VtkEncoding,
) -> (Vec<u8>, Vec<u8>) {
    (polydata_file(&particles(f, radius), encoding), polydata_file(&bonds(f, breaks, dt), encoding))
}

/// Writes every frame of `r` into `dir/frames/`, with `frames.pvd` and `bonds.pvd`; nothing
/// when the run has no frames (`output.frames = 0`, BEM-only runs).
pub(crate) fn write_frames(dir: &Path, r: &RunResult, encoding: VtkEncoding) -> Result<()> {
    if r.frames.is_empty() {
        return Ok(());
    }
    let fdir = dir.join("frames");
    std::fs::create_dir_all(&fdir).map_err(io(&fdir, "creating"))?;
    let (mut particle_set, mut bond_set) = (vec![], vec![]);
    for (k, f) in r.frames.iter().enumerate() {
        let name = format!("frame_{k:05}.vtp");
        write_atomic(&fdir.join(&name), &polydata_file(&particles(f, &r.radius), encoding))?;
        particle_set.push((f.time, format!("frames/{name}")));
        let name = format!("bonds_{k:05}.vtp");
        write_atomic(&fdir.join(&name), &polydata_file(&bonds(f, &r.breaks, r.stats.dt), encoding))?;
        bond_set.push((f.time, format!("frames/{name}")));
    }
    write_atomic(&dir.join("bonds.pvd"), collection(&bond_set).as_bytes())?;
    write_atomic(&dir.join("frames.pvd"), collection(&particle_set).as_bytes())
}
