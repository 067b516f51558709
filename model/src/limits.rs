//! What a case will cost, estimated from the case alone before anything is allocated, and the
//! limits it must stay under (DESIGN §8; issue 12). The estimates are upper-leaning and within
//! a factor of about two: they exist to refuse a case that cannot run here with an error that
//! names the key, not to plan memory to the byte.

use crate::case::{BemStep, Case, Geometry, PackingKindName};
use crate::{Error, Result};
use std::f64::consts::PI;

/// Sizes a case implies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Time steps N.
    pub steps: f64,
    /// CQ contour points L (BEM cases).
    pub frequencies: f64,
    /// DEM particles.
    pub particles: f64,
    /// DEM contacts (bonded and frictional).
    pub contacts: f64,
    /// BEM boundary nodes.
    pub bem_nodes: f64,
    /// Frames kept and written.
    pub frames: f64,
    /// Memory of the fast path's stacks S^(k), P^(k) (in memory, or mapped from a file), bytes.
    pub stack_bytes: f64,
    /// Memory the paper path's G^(k), H^(k) stacks add, bytes.
    pub gh_bytes: f64,
    /// Memory of the run itself besides the stacks, bytes.
    pub run_bytes: f64,
    /// Output written by a run, bytes.
    pub output_bytes: f64,
}

/// Limits a case must stay under. `Default` is generous but finite; [`Limits::for_this_machine`]
/// takes the memory limit from the memory available now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Memory a run or a build may need, bytes (`--max-memory`).
    pub max_memory: f64,
    /// Time steps. Default 1e8.
    pub max_steps: f64,
    /// DEM particles. Default 2e7.
    pub max_particles: f64,
    /// BEM nodes. Default 2e4 (the dense operators grow as n^2 per step).
    pub max_bem_nodes: f64,
    /// CQ contour points. Default 4e6.
    pub max_frequencies: f64,
    /// Output of one run, bytes. Default 200 GiB.
    pub max_output: f64,
}

/// Bytes in a GiB.
pub const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_memory: 16.0 * GIB,
            max_steps: 1e8,
            max_particles: 2e7,
            max_bem_nodes: 2e4,
            max_frequencies: 4e6,
            max_output: 200.0 * GIB,
        }
    }
}

impl Limits {
    /// The defaults with `max_memory` = the memory available now (`MemAvailable` of
    /// /proc/meminfo; the default where that cannot be read).
    pub fn for_this_machine() -> Self {
        let available = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
            line.split_whitespace().nth(1)?.parse::<f64>().ok()
        });
        Self {
            max_memory: available.map_or(Self::default().max_memory, |kib| kib * 1024.0),
            ..Self::default()
        }
    }

    /// These limits with `max_memory` instead, when given (`--max-memory`).
    pub fn with_max_memory(self, max_memory: Option<f64>) -> Self {
        Self { max_memory: max_memory.unwrap_or(self.max_memory), ..self }
    }

    /// Checks `e` for what `use_` will do with it: the first size above its limit is an error
    /// naming the key that sets it, the estimate and the limit.
    pub fn check(&self, e: &Estimate, use_: Use) -> Result<()> {
        let over =
            |key: &'static str, what: &'static str, est: f64, lim: f64, hint: &'static str| -> Result<()> {
                if est > lim {
                    return Err(Error::TooLarge { key, what, estimate: count(est), limit: count(lim), hint });
                }
                Ok(())
            };
        over(
            "time.duration",
            "N = duration / dt steps",
            e.steps,
            self.max_steps,
            "shorten the run or raise time.dt",
        )?;
        over(
            "packing.d_ref",
            "the number of particles",
            e.particles,
            self.max_particles,
            "raise d_ref or shrink the DEM region",
        )?;
        over(
            "geometry.element_length",
            "the number of BEM nodes",
            e.bem_nodes,
            self.max_bem_nodes,
            "raise element_length (or d_ref, whose particles line the interface)",
        )?;
        over(
            "bem.cq_points",
            "the number of CQ frequencies",
            e.frequencies,
            self.max_frequencies,
            "leave cq_points unset (N + 1)",
        )?;
        let gh = |g_and_h: bool| if g_and_h { 1.0 } else { 0.0 };
        let memory = match use_ {
            Use::Build { g_and_h } => e.assembly(g_and_h),
            Use::RunInMemory { g_and_h } => {
                e.assembly(g_and_h).max(e.stack_bytes + gh(g_and_h) * e.gh_bytes + e.run_bytes)
            }
            Use::RunMapped => e.run_bytes,
        };
        if memory > self.max_memory {
            let (key, hint) = if memory > 2.0 * e.run_bytes {
                (
                    "time.duration",
                    "the BEM operators grow as N n^2: shorten the run, raise time.dt or coarsen the BEM mesh; --max-memory sets the limit",
                )
            } else {
                (
                    "packing.d_ref",
                    "the particles and frames: raise d_ref, shorten the run or lower output.frames; --max-memory sets the limit",
                )
            };
            return Err(Error::TooLarge {
                key,
                what: "memory",
                estimate: bytes(memory),
                limit: bytes(self.max_memory),
                hint,
            });
        }
        over("output.frames", "output bytes", e.output_bytes, self.max_output, "lower output.frames")
    }
}

/// What the estimate is checked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Use {
    /// `bem-assembler build`: the assembly's peak, with or without G^(k), H^(k).
    Build {
        /// The paper path's stacks are built too.
        g_and_h: bool,
    },
    /// A run that assembles its operators in memory.
    RunInMemory {
        /// The paper path's stacks are built too.
        g_and_h: bool,
    },
    /// A run against an operator file (mapped, not allocated).
    RunMapped,
}

/// A size in bytes as given on a command line: `8GiB`, `512MiB`, `16G` (G, M, K are binary
/// here too), `2.5e9` (bytes).
pub fn parse_bytes(s: &str) -> std::result::Result<f64, String> {
    let t = s.trim();
    // The unit is the trailing letters (an exponent's `e` is followed by digits).
    let split = t.rfind(|c: char| !c.is_ascii_alphabetic()).map_or(0, |i| i + 1);
    let (num, unit) = t.split_at(split);
    let scale = match unit.to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kib" | "kb" => 1024.0,
        "m" | "mib" | "mb" => 1024.0 * 1024.0,
        "g" | "gib" | "gb" => GIB,
        "t" | "tib" | "tb" => 1024.0 * GIB,
        other => return Err(format!("unknown unit \"{other}\" in \"{s}\" (use KiB, MiB, GiB, TiB)")),
    };
    match num.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v * scale),
        _ => Err(format!("\"{s}\" is not a positive size such as 8GiB")),
    }
}

fn count(v: f64) -> String {
    if v < 1e6 { format!("{v:.0}") } else { format!("{v:.2e}") }
}

/// `v` bytes in MiB, GiB or TiB.
pub fn bytes(v: f64) -> String {
    let mib = v / 1024.0 / 1024.0;
    if mib < 1024.0 {
        format!("{mib:.1} MiB")
    } else if mib < 1024.0 * 1024.0 {
        format!("{:.1} GiB", mib / 1024.0)
    } else {
        format!("{:.1} TiB", mib / 1024.0 / 1024.0)
    }
}

/// The BEM's steps and stages: N_B = duration / Δt_B, Δt_B = k time.dt from `bem.dt` (for
/// "auto", k from β on an interface spacing of d_ref, as the assembler chooses it).
fn bem_steps(case: &Case) -> (f64, f64) {
    let stages = case.bem.cq.stages() as f64;
    let dt = case.time.dt;
    let k = match (case.bem.dt, &case.packing) {
        (BemStep::Seconds(b), _) if case.has_dem() => (b / dt).round().max(1.0),
        (BemStep::Auto, Some(p)) if case.has_dem() => {
            (case.bem.cq.beta_floor() / (case.material.c_p() * dt / p.d_ref)).ceil().max(1.0)
        }
        _ => 1.0,
    };
    (case.time.duration / (k * dt), stages)
}

/// Bytes of memory per particle (state, neighbour lists, bins) and per contact, measured on
/// the lattice benchmark with headroom.
const BYTES_PER_PARTICLE: f64 = 600.0;
const BYTES_PER_CONTACT: f64 = 160.0;

impl Estimate {
    /// The sizes `case` implies. Pure arithmetic on the case's numbers (in f64, so that nothing
    /// overflows); validated cases only.
    pub fn of(case: &Case) -> Self {
        let steps = case.time.duration / case.time.dt;
        let (bem_steps, stages) = bem_steps(case);
        let frequencies = case.bem.cq_points.map_or(bem_steps + 1.0, |l| l as f64);
        let (particles, lined) = dem_size(case);
        let contacts = 3.0 * particles;
        let bem_nodes = bem_nodes(case, lined);
        let frames = if case.output.frames == 0 { 2.0 } else { (case.output.frames as f64).min(steps) + 1.0 };
        let points = case.probes.len() as f64;
        let columns = 2.0 * points.max(1.0);
        // Per step: S (2n x 2n), P (2p x 2n); the paper path adds G and H (nt ~ n + 4 corners).
        // Stage blocks of a Runge-Kutta CQ: stages x the DOFs each way, no G and H.
        let dofs = 2.0 * bem_nodes * stages;
        let has_bem = if bem_nodes > 0.0 { 1.0 } else { 0.0 };
        let stack_bytes = has_bem * 8.0 * (bem_steps + 1.0) * (dofs * dofs + 2.0 * stages * points * dofs);
        let has_gh = if stages == 1.0 { has_bem } else { 0.0 };
        let gh_bytes = has_gh * 8.0 * (bem_steps + 1.0) * 2.0 * (dofs + 8.0) * (dofs + 8.0);
        let frame_bytes = frames * particles * 8.0 * 7.0;
        let history_bytes = has_bem * 2.0 * 8.0 * (bem_steps + 1.0) * dofs;
        let run_bytes = particles * BYTES_PER_PARTICLE
            + contacts * BYTES_PER_CONTACT
            + frame_bytes
            + history_bytes
            + 8.0 * (steps + 1.0) * (columns + 1.0);
        // results.h5 and the .vtp frames hold each frame about twice; probes.csv ~ 25 B a value.
        let output_bytes = 2.0 * frame_bytes + 25.0 * (steps + 1.0) * (columns + 1.0);
        Self {
            steps,
            frequencies,
            particles,
            contacts,
            bem_nodes,
            frames,
            stack_bytes,
            gh_bytes,
            run_bytes,
            output_bytes,
        }
    }
}

impl Estimate {
    /// Peak memory of assembling the operators, bytes (0 without BEM): the samples at
    /// L/2 + 1 frequencies (complex), then one FFT per entry into the stacks (twice their size
    /// at the peak).
    pub fn assembly(&self, g_and_h: bool) -> f64 {
        let stacks = self.stack_bytes + if g_and_h { self.gh_bytes } else { 0.0 };
        let per_step = stacks / (self.steps + 1.0);
        2.0 * (self.frequencies / 2.0 + 1.0) * per_step + 2.0 * stacks
    }
}

/// Particles of the DEM region and the length of its boundary that particles line towards
/// the BEM (0 without DEM).
fn dem_size(case: &Case) -> (f64, f64) {
    let Some(p) = &case.packing else { return (0.0, 0.0) };
    let (area, interface) = match &case.geometry {
        Geometry::Cavity { inner_radius, outer_radius: Some(r2), .. } => {
            (PI * (r2 * r2 - inner_radius * inner_radius), 2.0 * PI * r2)
        }
        Geometry::Rod { length, height, dem_length: Some(d), .. } => {
            (height * d, if *d < *length * (1.0 - 1e-12) { *height } else { 0.0 })
        }
        Geometry::Polygon { outer, holes, .. } => {
            (loop_area(outer) - holes.iter().map(|h| loop_area(h)).sum::<f64>(), 0.0)
        }
        Geometry::Domain { outer: Some(outer), holes, .. } => {
            (loop_area(outer) - holes.iter().map(|h| loop_area(h)).sum::<f64>(), perimeter(outer))
        }
        _ => (0.0, 0.0),
    };
    let r = p.d_ref / 2.0;
    let particles = match p.kind {
        PackingKindName::Regular => area / (p.d_ref * p.d_ref),
        // E[r^2] of radii uniform in [(1 - s) r, (1 + s) r] is r^2 (1 + s^2 / 3); the holes
        // left by the relaxation are filled with disks down to (1 - s) r, which adds up to
        // 1.3 / (1 - s) (measured on the 35 cm cavity: 107, 127, 378 disks at s = 0.25, 0.5,
        // 0.8 against 140, 197, 440 estimated).
        PackingKindName::Irregular => {
            let mean = p.solid_fraction * area / (PI * r * r * (1.0 + p.spread * p.spread / 3.0));
            mean * 1.3 / (1.0 - p.spread)
        }
        // A row of shortest round-trip numbers is about 60 bytes (an unreadable file is
        // reported when the packing is read, not here).
        PackingKindName::File => {
            let bytes = p.file.as_ref().and_then(|f| std::fs::metadata(f).ok()).map_or(0, |m| m.len());
            (area / (p.d_ref * p.d_ref)).max(bytes as f64 / 60.0)
        }
    };
    let lining = interface / (p.d_ref * (1.0 - p.spread).max(0.05));
    (particles.max(1.0), lining)
}

/// The area enclosed by a loop of vertices.
fn loop_area(v: &[[f64; 2]]) -> f64 {
    let n = v.len();
    0.5 * (0..n).map(|i| v[i][0] * v[(i + 1) % n][1] - v[(i + 1) % n][0] * v[i][1]).sum::<f64>().abs()
}

/// The length of a closed loop of vertices.
fn perimeter(v: &[[f64; 2]]) -> f64 {
    let n = v.len();
    (0..n).map(|i| (v[(i + 1) % n][0] - v[i][0]).hypot(v[(i + 1) % n][1] - v[i][1])).sum()
}

/// BEM nodes: the lined interface plus the boundaries meshed at `element_length`.
fn bem_nodes(case: &Case, lined: f64) -> f64 {
    let d_ref = case.packing.as_ref().map(|p| p.d_ref);
    match (&case.geometry, d_ref) {
        (Geometry::Cavity { inner_radius, element_length, .. }, None) => {
            element_length.map_or(0.0, |h| (2.0 * PI * inner_radius / h).max(8.0))
        }
        (Geometry::Cavity { .. } | Geometry::Domain { .. }, Some(_)) => lined,
        (Geometry::Domain { holes, element_length, .. }, None) => match element_length {
            Some(h) => holes.iter().map(|l| (perimeter(l) / h).max(3.0)).sum(),
            None => holes.iter().map(|l| l.len() as f64).sum(), // a mesh's own elements
        },
        (Geometry::Rod { length, height, element_length, .. }, None) => {
            element_length.map_or(0.0, |h| 2.0 * (length + height) / h + 4.0)
        }
        (Geometry::Rod { length, height, dem_length: Some(d), element_length }, Some(d_ref))
            if *d < *length =>
        {
            let h = element_length.unwrap_or(d_ref);
            lined + (2.0 * (length - d) + height) / h + 4.0
        }
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cavity(extra: &str) -> Case {
        let text = format!(
            r#"
[model]
name = "t"
[material]
young = 5e6
poisson = 0.25
density = 2000
[geometry]
kind = "cavity"
inner_radius = 1.0
outer_radius = 2.0
[packing]
kind = "irregular"
d_ref = 0.1
[contact]
f_e = 75
eta = 1
normal_cohesion = "inf"
shear_cohesion = "inf"
friction_angle = 30
[time]
dt = 1e-3
duration = 0.6
[load]
kind = "pressure"
boundary = "inner"
magnitude = 1000
history = "step"
{extra}"#
        );
        Case::from_toml(&text, &[]).unwrap()
    }

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_bytes("8GiB"), Ok(8.0 * GIB));
        assert_eq!(parse_bytes("512 MiB"), Ok(512.0 * 1024.0 * 1024.0));
        assert_eq!(parse_bytes("2.5e9"), Ok(2.5e9));
        assert!(parse_bytes("8 parsecs").unwrap_err().contains("unknown unit"));
        assert!(parse_bytes("-1G").is_err() && parse_bytes("").is_err());
    }

    #[test]
    fn the_estimate_counts_what_the_case_implies() {
        let e = Estimate::of(&cavity(""));
        assert!((e.steps - 600.0).abs() < 1e-9);
        assert!((e.frequencies - 601.0).abs() < 1e-9);
        // This is data/cases/cavity-coupled-10cm.toml at dt = 1e-3. Its packing has 1084
        // particles and 126 interface nodes; the estimates lean above, within a factor of two.
        assert!(e.particles > 1084.0 && e.particles < 2.0 * 1084.0, "{}", e.particles);
        assert!(e.bem_nodes > 126.0 && e.bem_nodes < 2.0 * 126.0, "{}", e.bem_nodes);
        // S^(k) (P^(k) is empty: no probes): 601 steps of (2n)^2 values of 8 B.
        let dofs = 2.0 * e.bem_nodes;
        assert!((e.stack_bytes - 601.0 * 8.0 * dofs * dofs).abs() < 1.0);
    }

    #[test]
    fn a_case_above_a_limit_is_refused_naming_the_key_the_estimate_and_the_limit() {
        let e = Estimate::of(&cavity(""));
        let small = Limits { max_memory: 0.1 * GIB, ..Limits::default() };
        let err = small.check(&e, Use::RunInMemory { g_and_h: false }).unwrap_err().to_string();
        assert!(err.starts_with("time.duration: memory") && err.contains("102.4 MiB"), "{err}");
        // The same case against a mapped operator file needs only the DEM's memory.
        assert!(small.check(&e, Use::RunMapped).is_ok());
        let few = Limits { max_particles: 500.0, ..Limits::default() };
        let err = few.check(&e, Use::RunMapped).unwrap_err().to_string();
        assert!(err.starts_with("packing.d_ref:") && err.contains("1712") && err.contains("500"), "{err}");
    }
}
