//! Case files (DESIGN §8): TOML, SI units, every section documented with its defaults.
//!
//! Reading a case is three steps, each failing with the file and the key at fault:
//! parse the TOML, apply `--set key=value` overrides to the parsed tree, deserialise into
//! [`Case`] (unknown keys refused) and [`Case::validate`] the values.

use crate::geometry::{Curve, P2, Region};
use crate::history::History;
use crate::packing::{PackingKind, PackingSpec};
use crate::{Error, Result};
use serde::{Deserialize, Deserializer, Serialize};
use std::path::{Path, PathBuf};

/// A whole case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// `[model]`.
    pub model: ModelSection,
    /// `[material]`: the macroscopic continuum.
    pub material: Material,
    /// `[geometry]`.
    pub geometry: Geometry,
    /// `[packing]`: absent for BEM-only cases.
    #[serde(default)]
    pub packing: Option<PackingSection>,
    /// `[contact]`: micro-parameters of the DEM (required with `[packing]`).
    #[serde(default)]
    pub contact: Option<ContactSection>,
    /// `[time]`.
    pub time: TimeSection,
    /// `[bem]`: options of the CQ-BEM.
    #[serde(default)]
    pub bem: BemSection,
    /// `[load]`, or `[[load]]` for several loads applied together ([`Loads`]).
    pub load: Loads,
    /// `[[probe]]`: what to record.
    #[serde(default, rename = "probe")]
    pub probes: Vec<ProbeSection>,
    /// `[output]`.
    #[serde(default)]
    pub output: OutputSection,
}

/// `[model]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// Name of the case, used in output metadata.
    pub name: String,
    /// Out-of-plane thickness t_h, m. Default 1.
    #[serde(default = "one")]
    pub thickness: f64,
}

fn one() -> f64 {
    1.0
}

/// `[material]`: the continuum that the DEM represents and the BEM models.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Young's modulus E, Pa.
    pub young: f64,
    /// Poisson's ratio nu, in [0, 0.5).
    pub poisson: f64,
    /// Mass density rho, kg/m^3.
    pub density: f64,
}

impl Material {
    /// Shear modulus mu.
    pub fn shear_modulus(&self) -> f64 {
        self.young / (2.0 * (1.0 + self.poisson))
    }

    /// Plane-strain P-wave modulus lambda + 2 mu.
    pub fn p_modulus(&self) -> f64 {
        let nu = self.poisson;
        self.young * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
    }

    /// P-wave speed c_p (plane strain).
    pub fn c_p(&self) -> f64 {
        (self.p_modulus() / self.density).sqrt()
    }

    /// S-wave speed c_s.
    pub fn c_s(&self) -> f64 {
        (self.shear_modulus() / self.density).sqrt()
    }
}

/// `[geometry]`: what the domain is, by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Geometry {
    /// A rectangular rod [0, length] x [0, height], fixed at x = 0, loaded at x = length.
    Rod {
        /// Length L, m.
        length: f64,
        /// Height h, m.
        height: f64,
        /// Length of the DEM part at the loaded end, x in [length - dem_length, length].
        /// Equal to `length`: DEM only, x = 0 fixed. Absent: BEM only.
        #[serde(default)]
        dem_length: Option<f64>,
        /// Target BEM element length, m (BEM boundaries not lined by particles).
        #[serde(default)]
        element_length: Option<f64>,
    },
    /// A circular cavity of radius inner_radius in an infinite plane. With `[packing]`, the
    /// DEM fills the annulus up to outer_radius and the BEM models the rest.
    Cavity {
        /// Cavity radius R1, m.
        inner_radius: f64,
        /// Outer radius of the DEM annulus R2, m (coupled and DEM-only cases).
        #[serde(default)]
        outer_radius: Option<f64>,
        /// Target BEM element length, m. Coupled cases: the length of the BEM elements along
        /// the interface; longer than the particle spacing makes the interface non-conforming
        /// (L2 projection, `bem_assembler::mortar`); absent, one element between each pair of
        /// neighbouring interface particles (conforming, the paper's).
        #[serde(default)]
        element_length: Option<f64>,
        /// Centre of the cavity [x, y], m. Default the origin. Ring probes are centred here;
        /// point probes are where they say.
        #[serde(default, skip_serializing_if = "is_origin")]
        centre: [f64; 2],
    },
    /// Polygonal cavities in an infinite plane (issue 14). BEM only (no `[packing]`): the BEM
    /// region is the exterior of the holes. With `[packing]` and `outer`: the DEM fills the
    /// region inside `outer` and outside the holes, and the infinite BEM region lies beyond
    /// `outer` (the interface, lined by particles). Holes are named `hole1`, `hole2`, ... or
    /// by `hole_names` (for loads).
    Domain {
        /// The DEM region's outer loop [[x, y], ...] (coupled cases only).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        outer: Option<Vec<[f64; 2]>>,
        /// The holes, each a loop of vertices (either orientation).
        #[serde(default)]
        holes: Vec<Vec<[f64; 2]>>,
        /// The holes' boundary names, one per hole. Default `hole1`, `hole2`, ...
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        hole_names: Vec<String>,
        /// Target BEM element length, m, without `mesh`: on the holes (BEM only), or along the
        /// interface `outer` (coupled; as for a coupled cavity: non-conforming when longer than
        /// the particle spacing).
        #[serde(default)]
        element_length: Option<f64>,
        /// A Gmsh MSH 4.1 file ([`crate::gmsh`]) instead of `outer` and `holes`: its closed
        /// loops of line elements, named by Physical Curve; the loop named `interface` is
        /// `outer`, the others are holes whose edges keep their names, and its elements are the
        /// BEM's. Relative to the case file's folder; read by [`Case::load`].
        #[serde(default, skip_serializing_if = "Option::is_none")]
        mesh: Option<String>,
        /// The name of each edge of each hole (from `mesh`; else every edge has its hole's
        /// name).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        edge_names: Vec<Vec<String>>,
        /// A free ground surface: the open polyline [[x, y], ...] with the BEM region on its
        /// right as it runs (below it when it runs from left to right), a half-plane with the
        /// holes inside (BEM only) or with the DEM region `outer` inside (with `[packing]`).
        /// Its first and last edges lie on one straight line, along which the ground goes on
        /// past the mesh; waves that reach the mesh's ends come back, after the time
        /// `bem-assembler build` prints per probe. Cut at `surface_element_length`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        surface: Option<Vec<[f64; 2]>>,
        /// The name of each edge of `surface` (for loads). Default `surface`.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        surface_names: Vec<String>,
        /// The length of the free surface's BEM elements, m. Default: `element_length`, and
        /// in a coupled case without it the particles' spacing along the interface; a Gmsh
        /// mesh's surface keeps its own elements unless one of the two is given.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        surface_element_length: Option<f64>,
    },
    /// A polygon with polygonal holes (DEM only): boundaries are named `outer` and `hole1`,
    /// `hole2`, ... for loads and fixities.
    Polygon {
        /// Outer vertices [[x, y], ...].
        outer: Vec<[f64; 2]>,
        /// Holes, each a list of vertices.
        #[serde(default)]
        holes: Vec<Vec<[f64; 2]>>,
        /// Boundaries whose particles are held fixed.
        #[serde(default)]
        fixed: Vec<String>,
    },
}

impl Geometry {
    /// The point ring probes are centred on and the cavity's analytic solution is about: the
    /// cavity's centre, else the origin.
    pub fn centre(&self) -> P2 {
        match self {
            Self::Cavity { centre: [x, y], .. } => P2::new(*x, *y),
            _ => P2::zeros(),
        }
    }
}

/// `[packing]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PackingSection {
    /// "regular" or "irregular".
    pub kind: PackingKindName,
    /// Reference diameter D_ref, m.
    pub d_ref: f64,
    /// Relative half-width of the diameter distribution. Default 0.25 (paper §4.1).
    #[serde(default = "default_spread")]
    pub spread: f64,
    /// Seed of the irregular fill. Default 1.
    /// Any u64: TOML integers stop at 2^63 - 1, so larger seeds are written as strings
    /// (`seed = "18446744073709551615"`), and are written back that way.
    #[serde(default = "default_seed", deserialize_with = "seed_de", serialize_with = "seed_ser")]
    pub seed: u64,
    /// Target solid fraction of the "relax" fill. Default 0.84.
    #[serde(default = "default_solid_fraction")]
    pub solid_fraction: f64,
    /// How an irregular pack is filled: "relax" (random disks relaxed towards `solid_fraction`,
    /// default) or "front" (advancing front from the lining).
    #[serde(default)]
    pub fill: FillName,
    /// The packing file of `kind = "file"`: CSV `x,y,r[,lining]` or YADE's text export
    /// `x y z r`; a relative path is relative to the case file's folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
}

/// Irregular fill methods as written in case files.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FillName {
    /// Advancing front.
    Front,
    /// Random fill relaxed towards a solid fraction.
    #[default]
    Relax,
}

fn default_spread() -> f64 {
    0.25
}
fn default_seed() -> u64 {
    1
}

fn seed_de<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<u64, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Seed {
        Int(i64),
        Text(String),
    }
    match Seed::deserialize(d)? {
        Seed::Int(i) => {
            u64::try_from(i).map_err(|_| serde::de::Error::custom(format!("a seed is at least 0, got {i}")))
        }
        Seed::Text(t) => t
            .trim()
            .parse::<u64>()
            .map_err(|_| serde::de::Error::custom(format!("\"{t}\" is not a whole number in [0, 2^64)"))),
    }
}

fn seed_ser<S: serde::Serializer>(seed: &u64, s: S) -> std::result::Result<S::Ok, S::Error> {
    match i64::try_from(*seed) {
        Ok(i) => s.serialize_i64(i),
        Err(_) => s.serialize_str(&seed.to_string()),
    }
}
fn default_solid_fraction() -> f64 {
    0.84
}

/// Packing kinds as written in case files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PackingKindName {
    /// Square lattice.
    Regular,
    /// Random polydisperse.
    Irregular,
    /// The interior disks of a file (`packing.file`; [`crate::packing_file`]).
    File,
}

/// A force limit that may be infinite: a number (N) or the string "inf".
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Strength(pub f64);

impl<'de> Deserialize<'de> for Strength {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(f64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Num(x) => Ok(Self(x)),
            Raw::Text(s) if matches!(s.as_str(), "inf" | "infinity" | "unbreakable") => {
                Ok(Self(f64::INFINITY))
            }
            Raw::Text(s) => {
                Err(serde::de::Error::custom(format!("expected a force in N or \"inf\", got \"{s}\"")))
            }
        }
    }
}

/// Prefactor c of the contact stiffness k_n = c E_p r_p E_i r_i / (E_p r_p + E_i r_i).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StiffnessPrefactor {
    /// c = 2, as YADE computes it; consistent with the calibrated f_E of the paper's tables.
    #[default]
    Yade,
    /// c = 4, the paper's eq. (23) as printed.
    Paper,
}

impl StiffnessPrefactor {
    /// The factor c.
    pub fn value(self) -> f64 {
        match self {
            Self::Yade => 2.0,
            Self::Paper => 4.0,
        }
    }
}

/// How stiffness is reduced where particles straddle a boundary (DESIGN §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StiffnessScaling {
    /// Per bond: k scaled by max(alpha_p, alpha_i), E_p = E f_E for all particles (default).
    #[default]
    Bond,
    /// Per particle, the paper's eq. (51): E_p = E f_E alpha_p.
    Particle,
}

/// `[contact]`: micro-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSection {
    /// Micro Young's modulus factor f_E, 1/m: E_p = E f_E (eq. 51), and eq. (23) then gives a
    /// stiffness per unit thickness, multiplied by t_h. A regular square lattice with the YADE
    /// prefactor is exact for f_E = 2 / D (the values of the paper's Tables 1-2 are of this kind).
    pub f_e: f64,
    /// Micro Poisson ratio eta = k_s / k_n. Default 1.
    #[serde(default = "one")]
    pub eta: f64,
    /// Normal (tensile) cohesion phi_n, N, or "inf".
    pub normal_cohesion: Strength,
    /// Shear cohesion phi_s, N, or "inf".
    pub shear_cohesion: Strength,
    /// Friction angle theta_s, degrees, in [0, 90).
    pub friction_angle: f64,
    /// Stiffness prefactor: "yade" (default) or "paper".
    #[serde(default)]
    pub stiffness_prefactor: StiffnessPrefactor,
    /// Boundary scaling: "bond" (default) or "particle".
    #[serde(default)]
    pub stiffness_scaling: StiffnessScaling,
    /// Bonds are made at t = 0 between particles whose gap is below this fraction of the
    /// smaller radius. Default 0.4, about YADE's interaction radius factor 1.2 for cohesive
    /// samples: with 0.05 an irregular annulus keeps 3.2-3.7 bonds per particle and behaves
    /// 2.4 times too soft; a square lattice bonds the same either way (diagonal gap 0.83 r).
    #[serde(default = "default_bond_gap")]
    pub bond_gap: f64,
}

fn default_bond_gap() -> f64 {
    0.4
}

/// `[time]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSection {
    /// Time step, s.
    pub dt: f64,
    /// Simulated time, s; rounded to a whole number of steps (the rounding is reported).
    pub duration: f64,
}

impl TimeSection {
    /// Number of steps N = round(duration / dt).
    pub fn steps(&self) -> usize {
        self.steps_of(self.dt)
    }

    /// Number of steps of another size, round(duration / dt) (the BEM's of a sub-stepped run).
    pub fn steps_of(&self, dt: f64) -> usize {
        (self.duration / dt).round() as usize
    }

    /// A notice when the duration is not a whole number of steps (the run uses N steps).
    pub fn rounding_note(&self) -> Option<String> {
        let n = self.steps();
        let simulated = n as f64 * self.dt;
        ((simulated - self.duration).abs() > 1e-9 * self.duration).then(|| {
            format!("time.duration = {} s is not a whole number of steps of {} s: running N = {n} steps ({simulated} s)", self.duration, self.dt)
        })
    }
}

/// `[bem]`: options of the convolution quadrature and the boundary integrals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BemSection {
    /// Linear multistep method of the CQ: "bdf2" (default) or "bdf1".
    #[serde(default)]
    pub cq: CqMethod,
    /// Target accuracy eps of the CQ contour: R^L = sqrt(eps). Default 1e-10.
    #[serde(default = "default_cq_eps")]
    pub cq_eps: f64,
    /// Number of contour points L (>= N + 1). Default N + 1.
    #[serde(default)]
    pub cq_points: Option<usize>,
    /// The BEM's time step Δt_B: a whole multiple k of `time.dt` in seconds (the DEM sub-steps
    /// k times per BEM step), "dem" (k = 1, the paper's scheme), or "auto" (default): k from
    /// β = c_p Δt_B / element length (`bem_assembler::coupled_problem::bem_substeps`).
    /// BEM-only cases step at `time.dt`.
    #[serde(default)]
    pub dt: BemStep,
    /// Which BEM force the DEM's central-difference update at level n sees (coupled cases):
    /// "average" (default), (f_B^(n+1) + f_B^(n-1)) / 2, or "end", f_B^(n+1) as in the paper's
    /// eq. (43). docs/multirate.md says why the default is not the paper's.
    #[serde(default)]
    pub interface_force: InterfaceForce,
    /// The history the march sums (docs/fast-history.md): "direct" (default), every lag's
    /// weight; "fast", a near window of direct weights and a tail of geometric sequences; or
    /// "decimated", a near window and every d-th weight beyond it, interpolated.
    #[serde(default, skip_serializing_if = "HistoryKind::is_direct")]
    pub history: HistoryKind,
    /// Fast history: the near window J of S, in BEM steps. Default: the time an S wave takes
    /// to cross the interface, with a margin (`bem_assembler::history_tail::plan`); for a
    /// decimated history, the smallest window within `history_tol`
    /// (`bem_assembler::history_tail::choose_decimation`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_window: Option<usize>,
    /// Fast history: the tail's real poles. Default 16.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_poles: Option<usize>,
    /// Fast history: the lags the tails are fitted over, the only ones the assembly computes.
    /// Default min(N, 3 times the longer window).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_fit_lags: Option<usize>,
    /// Fast history: the fit error accepted (the sum over the fitted lags of the weights'
    /// largest error, over the largest weight); the build fails above it. Default 0.5: the
    /// radiating 20 cm cavity measures 0.037 at N = 2400 and 0.20 at 24000, the rod's bounded
    /// BEM region, which rings on, 1.4 at N = 2000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_tol: Option<f64>,
    /// Decimated history: the stride d (2 to 16). Default: the one of 8, 6, 4, 3, 2 that stores
    /// the fewest weights within `history_tol` (default 1e-7 for a decimated history: the coupled
    /// 20 and 35 cm cavities' probes are then within 2e-6 of the direct history's, at 1e-6 the
    /// 35 cm one's were 6e-5 off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_stride: Option<usize>,
    /// Decimated history: the precision its weights are stored and summed in, "f64" (default)
    /// or "f32" (half the operator file and faster sums; on the 20 cm cavity the probes move
    /// by about 1e-6 of their largest value: docs/fast-history.md, "Single precision").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_precision: Option<HistoryPrecision>,
    /// Fast or decimated history: how the runner sums its lags of at least one block, "fft"
    /// (default: about half the history's time, spectra of about twice those weights' size in
    /// memory) or "products" (matrix products per lag, the runner's memory the file's weights):
    /// docs/fast-history.md, "The far part by FFT". Not an operator's setting: one file serves
    /// both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_sum: Option<HistorySum>,
}

/// `bem.history_sum`: how the runner sums a fast or decimated history's far lags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HistorySum {
    /// By FFT, in dyadic partitions of the lags.
    #[default]
    Fft,
    /// One matrix product per lag and block of levels.
    Products,
}

/// `bem.history_precision`: the floating-point type of a decimated history's weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HistoryPrecision {
    /// Double precision, as every other operator.
    #[default]
    F64,
    /// Single precision: the window and coarse samples rounded to f32 (lag 0, which enters
    /// the step's system, stays f64), their products summed in f32 per lag and in f64 over
    /// the lags.
    F32,
}

/// `bem.history`: how the march sums the CQ history.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HistoryKind {
    /// Every lag's weight: work per step grows with the step.
    #[default]
    Direct,
    /// A near window plus a tail of geometric sequences: constant work per step.
    Fast,
    /// A near window plus every d-th weight, interpolated: the direct history's accuracy at
    /// about a d-th of its far lags' work and memory.
    Decimated,
}

impl HistoryKind {
    /// Whether it is the default, direct history.
    pub fn is_direct(&self) -> bool {
        *self == Self::Direct
    }
}

/// A fast history's settings as the case gives them ([`BemSection::fast_history`]); the
/// windows that follow from the geometry are chosen by the assembler.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FastHistory {
    /// The near window J of S, when given.
    pub window: Option<usize>,
    /// The tail's poles.
    pub poles: usize,
    /// The lags the tail is fitted over, when given.
    pub fit_lags: Option<usize>,
    /// The fit error accepted.
    pub tol: f64,
    /// Some for a decimated history: its stride, when given.
    pub decimated: Option<Option<usize>>,
    /// A decimated history's weights in single precision (`bem.history_precision = "f32"`).
    pub single: bool,
}

impl BemSection {
    /// The fast history's settings, defaults filled in where they need no geometry; None for
    /// a direct history.
    pub fn fast_history(&self) -> Option<FastHistory> {
        (!self.history.is_direct()).then_some(FastHistory {
            window: self.history_window,
            poles: self.history_poles.unwrap_or(16),
            fit_lags: self.history_fit_lags,
            tol: self.history_tol.unwrap_or(if self.history == HistoryKind::Decimated { 1e-7 } else { 0.5 }),
            decimated: (self.history == HistoryKind::Decimated).then_some(self.history_stride),
            single: self.history_precision == Some(HistoryPrecision::F32),
        })
    }
}

impl BemSection {
    /// Whether a fast or decimated history's far lags are summed by FFT (`bem.history_sum`).
    pub fn history_by_fft(&self) -> bool {
        self.history_sum.unwrap_or_default() == HistorySum::Fft
    }
}

impl Case {
    /// The fast history's keys: only with `bem.history = "fast"`, and in range.
    fn validate_history(&self) -> Result<()> {
        let b = &self.bem;
        let given = [
            ("bem.history_window", b.history_window.is_some()),
            ("bem.history_poles", b.history_poles.is_some()),
            ("bem.history_fit_lags", b.history_fit_lags.is_some()),
            ("bem.history_tol", b.history_tol.is_some()),
            ("bem.history_stride", b.history_stride.is_some()),
            ("bem.history_precision", b.history_precision.is_some()),
            ("bem.history_sum", b.history_sum.is_some()),
        ];
        if b.history.is_direct() {
            if let Some((key, _)) = given.iter().find(|(_, g)| *g) {
                return Err(Error::invalid(
                    *key,
                    "is a fast history's setting: give bem.history = \"fast\" or \"decimated\" too",
                ));
            }
            return Ok(());
        }
        let decimated = b.history == HistoryKind::Decimated;
        for (key, given, needs) in [
            ("bem.history_poles", b.history_poles.is_some(), "fast"),
            ("bem.history_fit_lags", b.history_fit_lags.is_some(), "fast"),
            ("bem.history_stride", b.history_stride.is_some(), "decimated"),
            ("bem.history_precision", b.history_precision.is_some(), "decimated"),
        ] {
            if given && (needs == "decimated") != decimated {
                return Err(Error::invalid(key, format!("is a setting of bem.history = \"{needs}\" only")));
            }
        }
        if b.history_stride.is_some_and(|d| !(2..=16).contains(&d)) {
            return Err(Error::invalid(
                "bem.history_stride",
                format!("must be in 2..=16, got {}", b.history_stride.unwrap_or(0)),
            ));
        }
        if b.history_window.is_some_and(|j| j == 0) {
            return Err(Error::invalid("bem.history_window", "must be at least 1 step"));
        }
        if b.history_poles.is_some_and(|r| !(1..=64).contains(&r)) {
            return Err(Error::invalid(
                "bem.history_poles",
                format!("must be in 1..=64, got {}", b.history_poles.unwrap_or(0)),
            ));
        }
        let (window, poles) = (b.history_window.unwrap_or(0), b.history_poles.unwrap_or(16));
        if let Some(m) = b.history_fit_lags
            && m <= window + poles
        {
            return Err(Error::invalid(
                "bem.history_fit_lags",
                format!("must exceed the window plus the poles ({window} + {poles}), got {m}"),
            ));
        }
        if let Some(t) = b.history_tol
            && !(t > 0.0 && t.is_finite())
        {
            return Err(Error::invalid("bem.history_tol", format!("must be positive, got {t}")));
        }
        Ok(())
    }
}

impl Default for BemSection {
    fn default() -> Self {
        Self {
            cq: CqMethod::default(),
            cq_eps: default_cq_eps(),
            cq_points: None,
            dt: BemStep::Auto,
            interface_force: InterfaceForce::default(),
            history: HistoryKind::Direct,
            history_window: None,
            history_poles: None,
            history_fit_lags: None,
            history_tol: None,
            history_stride: None,
            history_precision: None,
            history_sum: None,
        }
    }
}

/// `bem.interface_force`: the BEM force in the DEM's update of the interface particles,
/// m (u^(n+1) - 2 u^(n) + u^(n-1)) / Δt^2 = f_D^(n) - f_B.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum InterfaceForce {
    /// f_B = (f_B^(n+1) + f_B^(n-1)) / 2: second order, and no energy drawn from a BEM region
    /// that stores it (the bounded BEM region of the rod grows modes under "end").
    #[default]
    Average,
    /// f_B = f_B^(n+1), the paper's eq. (43): first order in the coupling (the force one step
    /// ahead of the update it enters).
    End,
}

impl InterfaceForce {
    /// The share w of f_B^(n+1) in the update (the rest, 1 - w, is f_B^(n-1)): the factor of
    /// S^(0) in K = w S^(0) + K_D.
    pub fn weight_of_next(self) -> f64 {
        match self {
            Self::Average => 0.5,
            Self::End => 1.0,
        }
    }
}

/// `bem.dt`: the BEM's step in seconds, or chosen by the assembler.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum BemStep {
    /// k chosen from β (see [`BemSection::dt`]).
    #[default]
    Auto,
    /// "dem": the BEM steps with the DEM, k = 1 (the paper's scheme), whatever `time.dt` is.
    Dem,
    /// Δt_B in seconds, a whole multiple of `time.dt`.
    Seconds(f64),
}

impl BemStep {
    /// k = Δt_B / time.dt when it is given in seconds (checked whole by [`Case::validate`]).
    pub fn given_substeps(self, dem_dt: f64) -> Option<usize> {
        match self {
            Self::Auto => None,
            Self::Dem => Some(1),
            Self::Seconds(s) => Some((s / dem_dt).round().max(1.0) as usize),
        }
    }
}

impl Serialize for BemStep {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Self::Auto => s.serialize_str("auto"),
            Self::Dem => s.serialize_str("dem"),
            Self::Seconds(x) => s.serialize_f64(*x),
        }
    }
}

impl<'de> Deserialize<'de> for BemStep {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = BemStep;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a time step in seconds, \"auto\" or \"dem\"")
            }
            fn visit_f64<E: serde::de::Error>(self, x: f64) -> std::result::Result<BemStep, E> {
                Ok(BemStep::Seconds(x))
            }
            fn visit_i64<E: serde::de::Error>(self, x: i64) -> std::result::Result<BemStep, E> {
                Ok(BemStep::Seconds(x as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, x: u64) -> std::result::Result<BemStep, E> {
                Ok(BemStep::Seconds(x as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> std::result::Result<BemStep, E> {
                if v == "auto" {
                    Ok(BemStep::Auto)
                } else if v == "dem" {
                    Ok(BemStep::Dem)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// The time scheme behind the convolution quadrature (`bem.cq`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CqMethod {
    /// Backward Euler, first order.
    Bdf1,
    /// Second-order backward differences (default; the paper's choice).
    #[default]
    Bdf2,
    /// Radau IIA, 2 stages (order 3).
    Radau2,
    /// Radau IIA, 3 stages (order 5).
    Radau3,
}
impl CqMethod {
    /// Stages per step: 1 for BDF.
    pub fn stages(self) -> usize {
        match self {
            Self::Bdf1 | Self::Bdf2 => 1,
            Self::Radau2 => 2,
            Self::Radau3 => 3,
        }
    }

    /// The smallest β = c_p Δt_B / h_I that `bem.dt = "auto"` aims at (docs/multirate.md
    /// gives the measurements): BDF 0.2, the β of the paper's own rod runs (the 1.25 cm
    /// irregular rod at k = 1: damped at 0.21, growing slowly at 0.17, diverging at 0.10);
    /// Radau IIA 0.4 (2 stages) and 0.8 (3 stages), the floors seen stable on rod-bem (0.0625 m elements).
    pub fn beta_floor(self) -> f64 {
        match self {
            Self::Bdf1 | Self::Bdf2 => 0.2,
            Self::Radau2 => 0.4,
            Self::Radau3 => 0.8,
        }
    }
}

fn default_cq_eps() -> f64 {
    1e-10
}

/// `[load]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSection {
    /// "pressure" (Pa, pushing into the domain) or "force" (N, total, along the outward normal
    /// of the boundary: positive pulls, shared by tributary length).
    pub kind: LoadKind,
    /// Name of the loaded boundary.
    pub boundary: String,
    /// Magnitude, Pa or N.
    pub magnitude: f64,
    /// "step", "pulse" or "table".
    pub history: HistoryName,
    /// Pulse duration, s ("pulse").
    #[serde(default)]
    pub duration: Option<f64>,
    /// Table points [[t, factor], ...] ("table").
    #[serde(default)]
    pub points: Option<Vec<[f64; 2]>>,
    /// The table's points from a file instead ("table"): `t, factor` per line
    /// ([`crate::table_file`]), relative to the case file's folder.
    #[serde(default)]
    pub file: Option<String>,
}

/// Load kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LoadKind {
    /// Pressure, Pa.
    Pressure,
    /// Total force, N.
    Force,
}

/// History kinds as written in case files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HistoryName {
    /// Heaviside.
    Step,
    /// Rectangular pulse.
    Pulse,
    /// Piecewise-linear table.
    Table,
}

impl LoadSection {
    /// The checked time factor of `[load]`.
    pub fn history(&self) -> Result<History> {
        self.history_at("load")
    }

    /// The checked time factor, errors naming `prefix.duration` etc. (`load`, `load[1]`).
    pub fn history_at(&self, prefix: &str) -> Result<History> {
        let key = |field: &str| format!("{prefix}.{field}");
        match self.history {
            HistoryName::Step => Ok(History::Step),
            HistoryName::Pulse => {
                let d = self
                    .duration
                    .ok_or_else(|| Error::invalid(key("duration"), "a pulse needs a duration"))?;
                History::pulse(d, &key("duration"))
            }
            HistoryName::Table => match (&self.points, &self.file) {
                (Some(p), None) => History::table(p.iter().map(|&[t, g]| (t, g)).collect(), &key("points")),
                (None, Some(f)) => History::table(crate::table_file::read_table(Path::new(f))?, &key("file")),
                (Some(_), Some(_)) => {
                    Err(Error::invalid(key("file"), "give the table as points or as file, not both"))
                }
                (None, None) => Err(Error::invalid(key("points"), "a table needs points (or file)")),
            },
        }
    }
}

/// The loads of a case: `[load]` (one) or `[[load]]` (several, applied together; each on its
/// boundary with its own history). Linear problems superpose them; the DEM sums their forces.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Loads {
    /// `[load]`.
    One(LoadSection),
    /// `[[load]]`.
    Several(Vec<LoadSection>),
}

impl<'de> Deserialize<'de> for Loads {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error as _;
        // Dispatch on the shape first, so that an error inside a load keeps its own message.
        match toml::Value::deserialize(d)? {
            toml::Value::Array(items) => {
                let loads = items
                    .into_iter()
                    .enumerate()
                    .map(|(i, v)| {
                        LoadSection::deserialize(v)
                            .map_err(|e| D::Error::custom(nested_error(i, &e.to_string())))
                    })
                    .collect::<std::result::Result<Vec<_>, _>>()?;
                if loads.is_empty() {
                    return Err(D::Error::custom("[[load]] needs at least one load"));
                }
                Ok(Self::Several(loads))
            }
            v @ toml::Value::Table(_) => LoadSection::deserialize(v).map(Self::One).map_err(D::Error::custom),
            other => Err(D::Error::custom(format!(
                "load is a table or an array of tables, not {}",
                other.type_str()
            ))),
        }
    }
}

/// An error inside `[[load]]` entry `i` as `"load[i].FIELD: problem"` ([`schema_error`] reads
/// the key back from it).
fn nested_error(i: usize, text: &str) -> String {
    match text.trim_end().rsplit_once("\nin `") {
        Some((problem, field)) => {
            format!("load[{i}].{}: {}", field.trim_end_matches('`'), problem.trim_end())
        }
        None => format!("load[{i}]: {}", text.trim_end()),
    }
}

impl Loads {
    /// Every load.
    pub fn all(&self) -> &[LoadSection] {
        match self {
            Self::One(l) => std::slice::from_ref(l),
            Self::Several(v) => v,
        }
    }

    /// Every load, to change.
    pub fn all_mut(&mut self) -> &mut [LoadSection] {
        match self {
            Self::One(l) => std::slice::from_mut(l),
            Self::Several(v) => v,
        }
    }

    /// The load when there is exactly one (analytic solutions and calibration need it).
    pub fn single(&self) -> Option<&LoadSection> {
        match self.all() {
            [one] => Some(one),
            _ => None,
        }
    }

    /// How errors name load `i`: `load` for `[load]`, `load[i]` for `[[load]]`.
    pub fn key(&self, i: usize) -> String {
        match self {
            Self::One(_) => "load".into(),
            Self::Several(_) => format!("load[{i}]"),
        }
    }

    /// Each load with its key ([`Self::key`]).
    pub fn keyed(&self) -> impl Iterator<Item = (String, &LoadSection)> {
        self.all().iter().enumerate().map(|(i, l)| (self.key(i), l))
    }
}

/// `[[probe]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSection {
    /// Column prefix in probes.csv.
    pub name: String,
    /// "point", "ring" or "section".
    pub kind: ProbeKind,
    /// Point probes: [x, y]; section probes: x of the section.
    #[serde(default)]
    pub at: Option<At>,
    /// Ring probes: radius of the circle about the origin.
    #[serde(default)]
    pub radius: Option<f64>,
}

/// Probe kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProbeKind {
    /// Displacement (ux, uy) at a point: nearest particle, or an internal BEM point.
    Point,
    /// Mean radial displacement ur of the particles or nodes centred on a circle.
    Ring,
    /// Mean x-displacement ux of the particles or nodes centred on the line x = at.
    Section,
}

/// A probe position: a point or a coordinate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum At {
    /// x of a section.
    X(f64),
    /// A point.
    Point([f64; 2]),
}

/// `[output]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Number of ParaView frames written over the run (0: none). Default 20.
    #[serde(default = "default_frames")]
    pub frames: usize,
    /// How the ParaView frames store their arrays. Default binary.
    #[serde(default)]
    pub vtk: VtkEncoding,
}

/// `output.vtk`: the data encoding of the VTK XML frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VtkEncoding {
    /// Raw little-endian arrays appended after the XML (ParaView's own default): small and fast.
    #[default]
    Binary,
    /// Numbers as text inside the XML: readable, about three times larger and slower.
    Ascii,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self { frames: default_frames(), vtk: VtkEncoding::default() }
    }
}

fn default_frames() -> usize {
    20
}

/// A case-file error with the file it came from.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct CaseFileError {
    /// The case file.
    pub path: PathBuf,
    /// What is wrong.
    #[source]
    pub source: Error,
}

impl Case {
    /// Reads, overrides, parses and validates a case file.
    pub fn load(path: &Path, overrides: &[String]) -> std::result::Result<Self, CaseFileError> {
        let wrap = |source| CaseFileError { path: path.to_path_buf(), source };
        let text = crate::files::read_text_capped(path, MAX_CASE_BYTES)
            .map_err(|e| wrap(Error::invalid("(file)", e)))?;
        let mut case = Self::from_toml(&text, overrides).map_err(wrap)?;
        case.resolve_paths(path.parent().unwrap_or(Path::new("")));
        case.read_named_files().map_err(wrap)?;
        Ok(case)
    }

    /// Reads what the named files hold into the case (load tables are read once to check
    /// them, a mesh's loops become the geometry), their paths resolved.
    fn read_named_files(&mut self) -> Result<()> {
        for (key, l) in self.load.keyed().filter(|(_, l)| l.file.is_some()) {
            l.history_at(&key)?;
        }
        self.read_mesh()
    }

    /// The files the case names, with their keys: `packing.file`, each load's `file`,
    /// `geometry.mesh`.
    pub fn named_files(&self) -> Vec<(String, &str)> {
        let mut out = vec![];
        if let Some(f) = self.packing.as_ref().and_then(|p| p.file.as_deref()) {
            out.push(("packing.file".to_owned(), f));
        }
        for (key, l) in self.load.keyed() {
            if let Some(f) = l.file.as_deref() {
                out.push((format!("{key}.file"), f));
            }
        }
        if let Geometry::Domain { mesh: Some(f), .. } = &self.geometry {
            out.push(("geometry.mesh".to_owned(), f.as_str()));
        }
        out
    }

    /// For a server that reads case files from one directory only: resolves the files the
    /// case names relative to `dir`, refuses any that is outside it (links followed) or
    /// unreadable, naming the key, and reads them as [`Case::load`] does.
    pub fn read_files_within(&mut self, dir: &Path) -> Result<()> {
        let root = dir.canonicalize().map_err(|e| {
            Error::invalid("(server)", format!("{}: cannot read the files directory: {e}", dir.display()))
        })?;
        self.resolve_paths(&root);
        for (key, f) in self.named_files() {
            let real = Path::new(f)
                .canonicalize()
                .map_err(|e| Error::invalid(&key, format!("{f}: cannot read: {e}")))?;
            if !real.starts_with(&root) {
                return Err(Error::invalid(
                    &key,
                    format!(
                        "{f} is outside {}, the only directory this server reads case files from",
                        root.display()
                    ),
                ));
            }
        }
        self.read_named_files()
    }

    /// Makes the files a case names (`packing.file`, `load.file`) absolute, relative to `dir` (the case
    /// file's folder), so that the resolved case in the outputs says which file was read.
    pub fn resolve_paths(&mut self, dir: &Path) {
        let mesh = match &mut self.geometry {
            Geometry::Domain { mesh, .. } => mesh.as_mut(),
            _ => None,
        };
        let files = self
            .packing
            .as_mut()
            .and_then(|p| p.file.as_mut())
            .into_iter()
            .chain(self.load.all_mut().iter_mut().filter_map(|l| l.file.as_mut()))
            .chain(mesh);
        for file in files {
            let p = Path::new(file.as_str());
            if p.is_relative() {
                let joined = dir.join(p);
                let abs = std::path::absolute(&joined).unwrap_or(joined);
                *file = abs.display().to_string();
            }
        }
    }

    /// Parses and validates case text with `key=value` overrides.
    pub fn from_toml(text: &str, overrides: &[String]) -> Result<Self> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| Error::invalid("(syntax)", e.to_string().trim_end().to_owned()))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let case: Case = Case::deserialize(toml::Value::Table(table)).map_err(schema_error)?;
        case.validate()?;
        Ok(case)
    }

    /// The case as TOML text, fully resolved (defaults filled in): written into every output.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# could not serialise the case: {e}"))
    }

    /// Whether the case has a BEM region (BEM-only or coupled): a rod with no or a partial
    /// `dem_length`, a cavity; not a polygon or a rod that is DEM over its whole length.
    pub fn has_bem(&self) -> bool {
        match &self.geometry {
            Geometry::Rod { length, dem_length, .. } => dem_length.is_none_or(|d| d < length * (1.0 - 1e-12)),
            Geometry::Cavity { .. } | Geometry::Domain { .. } => true,
            Geometry::Polygon { .. } => false,
        }
    }

    /// Whether the case has a DEM part.
    pub fn has_dem(&self) -> bool {
        self.packing.is_some()
    }

    /// Checks every value; errors name the key.
    pub fn validate(&self) -> Result<()> {
        // Ranges wide enough for any rock, soil or lab material, narrow enough that no product
        // of them overflows (a young of 1e308 would otherwise surface as a singular matrix).
        within("model.thickness", self.model.thickness, LENGTH, "m")?;
        within("material.young", self.material.young, (1.0, 1e13), "Pa")?;
        within("material.density", self.material.density, (1e-3, 1e6), "kg/m^3")?;
        let nu = self.material.poisson;
        if !(0.0..0.5).contains(&nu) {
            return Err(Error::invalid("material.poisson", format!("must be in [0, 0.5), got {nu}")));
        }
        within("time.dt", self.time.dt, (1e-12, 1e6), "s")?;
        within("time.duration", self.time.duration, (1e-12, 1e9), "s")?;
        let steps = self.time.duration / self.time.dt;
        if steps > MAX_STEPS {
            return Err(Error::invalid(
                "time.duration",
                format!("N = duration / dt = {steps:.3e} steps; at most {MAX_STEPS:e} (raise time.dt)"),
            ));
        }
        if self.time.steps() == 0 {
            return Err(Error::invalid("time.duration", "shorter than half a time step"));
        }
        if let BemStep::Seconds(b) = self.bem.dt {
            within("bem.dt", b, (1e-12, 1e6), "s")?;
            let k = b / self.time.dt;
            if (k - k.round()).abs() > 1e-9 * k || k.round() < 1.0 {
                return Err(Error::invalid(
                    "bem.dt",
                    format!(
                        "must be a whole multiple of time.dt = {} s (the DEM sub-steps k times per BEM step), got {b} s = {k:.6} time.dt",
                        self.time.dt
                    ),
                ));
            }
            if !self.has_dem() && k.round() != 1.0 {
                return Err(Error::invalid(
                    "bem.dt",
                    format!(
                        "a BEM-only case steps at time.dt = {} s; give bem.dt = \"auto\" or leave it out",
                        self.time.dt
                    ),
                ));
            }
        }
        if !(1e-16..1e-2).contains(&self.bem.cq_eps) {
            return Err(Error::invalid(
                "bem.cq_eps",
                format!("must be in [1e-16, 0.01), got {}", self.bem.cq_eps),
            ));
        }
        self.validate_history()?;
        self.validate_geometry()?;
        if let Some(p) = &self.packing {
            within("packing.d_ref", p.d_ref, LENGTH, "m")?;
            if !(0.0..=crate::packing::MAX_SPREAD).contains(&p.spread) {
                return Err(Error::invalid(
                    "packing.spread",
                    format!(
                        "must be in [0, {}], got {} (wider, the holes fill with ever smaller disks: counts and fill time grow without bound)",
                        crate::packing::MAX_SPREAD,
                        p.spread
                    ),
                ));
            }
            match (p.kind, &p.file) {
                (PackingKindName::File, None) => {
                    return Err(Error::invalid(
                        "packing.file",
                        "kind = \"file\" reads the disks from a file: give packing.file (CSV x,y,r or a YADE text export)",
                    ));
                }
                (PackingKindName::File, Some(f)) if f.trim().is_empty() => {
                    return Err(Error::invalid("packing.file", "is empty"));
                }
                (PackingKindName::Regular | PackingKindName::Irregular, Some(_)) => {
                    return Err(Error::invalid("packing.file", "is read only with packing.kind = \"file\""));
                }
                _ => {}
            }
            if self.contact.is_none() {
                return Err(Error::invalid("contact", "a case with [packing] needs a [contact] section"));
            }
            if self.region_opt().is_none() && !self.mesh_unread() {
                return Err(Error::invalid(
                    "geometry",
                    "this geometry has no DEM region: give dem_length (rod), outer_radius (cavity) or outer (domain)",
                ));
            }
        }
        self.validate_contact()?;
        for (key, l) in self.load.keyed() {
            if !bounded(l.magnitude, 1e15) {
                return Err(Error::invalid(
                    format!("{key}.magnitude"),
                    format!("must be finite and at most 1e15 in size, got {}", l.magnitude),
                ));
            }
        }
        if self.output.frames > 100_000 {
            return Err(Error::invalid(
                "output.frames",
                format!("at most 100000, got {}", self.output.frames),
            ));
        }
        for (key, l) in self.load.keyed() {
            if l.file.is_none() || l.points.is_some() {
                // A table file is read by `Case::load`, once its path is resolved.
                l.history_at(&key)?;
            }
        }
        self.validate_probes()
    }

    /// The `[geometry]` sizes.
    fn validate_geometry(&self) -> Result<()> {
        match &self.geometry {
            Geometry::Rod { length, height, dem_length, element_length } => {
                within("geometry.length", *length, LENGTH, "m")?;
                within("geometry.height", *height, LENGTH, "m")?;
                if let Some(d) = dem_length {
                    within("geometry.dem_length", *d, LENGTH, "m")?;
                    if *d > *length * (1.0 + 1e-12) {
                        return Err(Error::invalid(
                            "geometry.dem_length",
                            format!("{d} exceeds length {length}"),
                        ));
                    }
                }
                if let Some(e) = element_length {
                    within("geometry.element_length", *e, LENGTH, "m")?;
                }
            }
            Geometry::Cavity { inner_radius, outer_radius, element_length, centre } => {
                within("geometry.inner_radius", *inner_radius, LENGTH, "m")?;
                if centre.iter().any(|&x| !bounded(x, LENGTH.1)) {
                    return Err(Error::invalid(
                        "geometry.centre",
                        format!("must be finite and within ±{:e} m, got {centre:?}", LENGTH.1),
                    ));
                }
                if let Some(r2) = outer_radius {
                    within("geometry.outer_radius", *r2, LENGTH, "m")?;
                }
                if let Some(r2) = outer_radius
                    && *r2 <= *inner_radius
                {
                    return Err(Error::invalid(
                        "geometry.outer_radius",
                        format!("{r2} is not above inner_radius"),
                    ));
                }
                if let Some(e) = element_length {
                    within("geometry.element_length", *e, LENGTH, "m")?;
                }
            }
            Geometry::Domain {
                outer,
                holes,
                hole_names,
                element_length,
                mesh,
                edge_names,
                surface,
                surface_names,
                surface_element_length,
            } => {
                if self.mesh_unread() {
                    // Read by `Case::load` once the path is resolved, then validated again.
                    return Ok(());
                }
                // A BEM-only mesh's line elements are the BEM's; a coupled one's BEM is the
                // interface, whose elements element_length sets as for any domain.
                if mesh.is_some() && element_length.is_some() && self.packing.is_none() {
                    return Err(Error::invalid(
                        "geometry.element_length",
                        "a BEM-only mesh's line elements are the BEM's: leave element_length out",
                    ));
                }
                let per_edge = edge_names.len() == holes.len()
                    && edge_names.iter().zip(holes).all(|(n, h)| n.len() == h.len());
                if !edge_names.is_empty() && !per_edge {
                    return Err(Error::invalid("geometry.edge_names", "one name per edge of each hole"));
                }
                if let Some(surface) = surface {
                    let dem = if self.packing.is_some() { outer.as_deref() } else { None };
                    let key = mesh
                        .as_ref()
                        .map_or(String::new(), |m| format!("geometry.mesh ({m}: its open chain of lines)"));
                    check_surface(surface, surface_names, &key, dem)?;
                } else if !surface_names.is_empty() || surface_element_length.is_some() {
                    let key =
                        if surface_names.is_empty() { "surface_element_length" } else { "surface_names" };
                    return Err(Error::invalid(
                        format!("geometry.{key}"),
                        "given for a surface the case does not have",
                    ));
                }
                if let Some(h) = surface_element_length {
                    within("geometry.surface_element_length", *h, LENGTH, "m")?;
                }
                if holes.is_empty() && surface.is_none() {
                    return Err(Error::invalid(
                        "geometry.holes",
                        "a domain needs at least one hole or a surface",
                    ));
                }
                check_loop_coordinates(outer.as_ref(), holes)?;
                if !hole_names.is_empty() && hole_names.len() != holes.len() {
                    return Err(Error::invalid(
                        "geometry.hole_names",
                        format!("{} names for {} holes", hole_names.len(), holes.len()),
                    ));
                }
                let mut names = self.hole_names();
                let mut on_surface: Vec<String> = vec![];
                for n in self.surface_edge_names() {
                    if !on_surface.contains(&n) {
                        on_surface.push(n);
                    }
                }
                names.extend(on_surface);
                for (k, n) in names.iter().enumerate() {
                    let reserved = n.is_empty() || n == crate::geometry::INTERFACE || n == "fixed";
                    if reserved || names[..k].contains(n) {
                        return Err(Error::invalid(
                            "geometry.hole_names",
                            format!("\"{n}\" is empty, reserved or used twice"),
                        ));
                    }
                }
                match (outer.is_some(), self.packing.is_some()) {
                    (true, false) => {
                        return Err(Error::invalid(
                            "geometry.outer",
                            "an outer loop bounds a DEM region: give [packing], or leave outer out for a BEM-only case",
                        ));
                    }
                    (false, true) => {
                        return Err(Error::invalid(
                            "geometry.outer",
                            "a domain with [packing] needs the DEM region's outer loop",
                        ));
                    }
                    _ => {}
                }
                if let Some(e) = element_length {
                    within("geometry.element_length", *e, LENGTH, "m")?;
                }
                if outer.is_some() {
                    self.region()?;
                } else {
                    self.hole_curves()?;
                }
            }
            Geometry::Polygon { outer, holes, .. } => {
                check_loop_coordinates(Some(outer), holes)?;
                self.region()?;
            }
        }
        Ok(())
    }

    /// The `[contact]` law's parameters.
    fn validate_contact(&self) -> Result<()> {
        if let Some(c) = &self.contact {
            within("contact.f_e", c.f_e, (1e-6, 1e6), "")?;
            within("contact.eta", c.eta, (1e-6, 1e6), "")?;
            if c.normal_cohesion.0.is_nan() || c.normal_cohesion.0 <= 0.0 {
                return Err(Error::invalid("contact.normal_cohesion", "must be > 0 N or \"inf\""));
            }
            if c.shear_cohesion.0.is_nan() || c.shear_cohesion.0 <= 0.0 {
                return Err(Error::invalid("contact.shear_cohesion", "must be > 0 N or \"inf\""));
            }
            if !(0.0..90.0).contains(&c.friction_angle) {
                return Err(Error::invalid(
                    "contact.friction_angle",
                    format!("must be in [0, 90) degrees, got {}", c.friction_angle),
                ));
            }
            if !(0.0..=0.5).contains(&c.bond_gap) {
                return Err(Error::invalid(
                    "contact.bond_gap",
                    format!("must be in [0, 0.5], got {}", c.bond_gap),
                ));
            }
        }
        Ok(())
    }

    /// Probe names (usable as columns, unique) and the fields each kind needs.
    fn validate_probes(&self) -> Result<()> {
        let mut names = std::collections::BTreeSet::new();
        for (i, p) in self.probes.iter().enumerate() {
            let key = |k: &str| format!("probe[{i}].{k}");
            if p.name.is_empty() || p.name.contains([',', '"', '\n']) {
                return Err(Error::invalid(
                    key("name"),
                    format!("\"{}\" is not a usable column name", p.name),
                ));
            }
            if !names.insert(p.name.clone()) {
                return Err(Error::invalid(key("name"), format!("\"{}\" is used twice", p.name)));
            }
            match (p.kind, &p.at, p.radius) {
                (ProbeKind::Point, Some(At::Point(x)), None) => {
                    if x.iter().any(|&v| !bounded(v, LENGTH.1)) {
                        return Err(Error::invalid(
                            key("at"),
                            format!("coordinates must be finite and at most {:e} m", LENGTH.1),
                        ));
                    }
                }
                (ProbeKind::Section, Some(At::X(x)), None) => {
                    if !bounded(*x, LENGTH.1) {
                        return Err(Error::invalid(
                            key("at"),
                            format!("must be finite and at most {:e} m", LENGTH.1),
                        ));
                    }
                }
                (ProbeKind::Ring, None, Some(r)) => within(&key("radius"), r, LENGTH, "m")?,
                (ProbeKind::Point, ..) => {
                    return Err(Error::invalid(key("at"), "a point probe needs at = [x, y]"));
                }
                (ProbeKind::Section, ..) => {
                    return Err(Error::invalid(key("at"), "a section probe needs at = x"));
                }
                (ProbeKind::Ring, ..) => {
                    return Err(Error::invalid(key("radius"), "a ring probe needs radius"));
                }
            }
        }
        Ok(())
    }

    /// The packing spec of `[packing]`.
    pub fn packing_spec(&self) -> Option<PackingSpec> {
        self.packing.as_ref().map(|p| PackingSpec {
            kind: match p.kind {
                PackingKindName::Regular => PackingKind::Regular,
                PackingKindName::Irregular => PackingKind::Irregular,
                PackingKindName::File => PackingKind::File,
            },
            file: p.file.as_ref().map(PathBuf::from),
            d_ref: p.d_ref,
            spread: p.spread,
            seed: p.seed,
            solid_fraction: p.solid_fraction,
            fill: match p.fill {
                FillName::Front => crate::packing::FillMethod::Front,
                FillName::Relax => crate::packing::FillMethod::Relax,
            },
        })
    }

    fn region_opt(&self) -> Option<Region> {
        self.region().ok().flatten()
    }

    /// The DEM region, when the geometry has one.
    ///
    /// Boundary names: rod: `bottom`, `end` (x = length), `top`, and `fixed` (x = 0, DEM only)
    /// or `interface`; cavity: `inner` and `interface` (the ring at outer_radius); polygon:
    /// `outer`, `hole1`, `hole2`, ...
    pub fn region(&self) -> Result<Option<Region>> {
        Ok(match &self.geometry {
            Geometry::Rod { length, height, dem_length: Some(d), .. } => {
                let x0 = length - d;
                let start = if x0.abs() <= 1e-12 * length { "fixed" } else { crate::geometry::INTERFACE };
                let v = vec![
                    P2::new(x0, 0.0),
                    P2::new(*length, 0.0),
                    P2::new(*length, *height),
                    P2::new(x0, *height),
                ];
                let names = ["bottom", "end", "top", start].map(String::from).to_vec();
                Some(Region { outer: Curve::polygon(v, names, "geometry")?, holes: vec![] })
            }
            Geometry::Cavity { inner_radius, outer_radius: Some(r2), centre, .. } => {
                let o = P2::new(centre[0], centre[1]);
                Some(Region {
                    outer: Curve::circle(o, *r2, crate::geometry::INTERFACE, "geometry.outer_radius")?,
                    holes: vec![Curve::circle(o, *inner_radius, "inner", "geometry.inner_radius")?],
                })
            }
            Geometry::Domain { outer: Some(outer), .. } => {
                let outer = Curve::polygon(
                    points(outer),
                    vec![crate::geometry::INTERFACE.into(); outer.len()],
                    "geometry.outer",
                )?;
                Some(polygon_region(outer, self.hole_curves()?)?)
            }
            Geometry::Polygon { outer, .. } => {
                let outer =
                    Curve::polygon(points(outer), vec!["outer".into(); outer.len()], "geometry.outer")?;
                Some(polygon_region(outer, self.hole_curves()?)?)
            }
            _ => None,
        })
    }

    /// Names of the boundaries whose particles are held fixed (DEM): the rod's x = 0 end in a
    /// DEM-only rod, the polygon's `fixed` list.
    pub fn fixed_boundaries(&self) -> Vec<String> {
        match &self.geometry {
            Geometry::Polygon { fixed, .. } => fixed.clone(),
            Geometry::Rod { .. } => vec!["fixed".into()],
            Geometry::Cavity { .. } | Geometry::Domain { .. } => vec![],
        }
    }

    /// The names of a domain's free-surface edges, in order (`surface_names`, or `surface`
    /// for every edge); none without a surface.
    pub fn surface_edge_names(&self) -> Vec<String> {
        match &self.geometry {
            Geometry::Domain { surface: Some(_), surface_names, .. } if !surface_names.is_empty() => {
                surface_names.clone()
            }
            Geometry::Domain { surface: Some(pts), .. } => {
                vec![SURFACE.to_owned(); pts.len().saturating_sub(1)]
            }
            _ => vec![],
        }
    }

    /// Whether load `l` acts on the BEM side of a coupled case: on an edge of its free surface
    /// (the BEM region's only boundary besides the interface). The DEM applies the others.
    pub fn load_on_bem_side(&self, l: &LoadSection) -> bool {
        self.has_dem() && self.surface_edge_names().contains(&l.boundary)
    }

    /// Whether the case names a mesh file that has not been read yet ([`Case::load`] reads it).
    pub fn mesh_unread(&self) -> bool {
        matches!(&self.geometry, Geometry::Domain { mesh: Some(_), holes, outer: None, surface: None, .. } if holes.is_empty())
    }

    /// Fills a domain's `outer`, `holes` and `edge_names` from its `mesh` file (once; a
    /// resolved case has them and keeps the file's name as a record).
    fn read_mesh(&mut self) -> Result<()> {
        let Geometry::Domain { outer, holes, edge_names, mesh: Some(path), surface, surface_names, .. } =
            &mut self.geometry
        else {
            return Ok(());
        };
        if !holes.is_empty() || outer.is_some() || surface.is_some() {
            return Ok(());
        }
        let path = Path::new(path.as_str()).to_path_buf();
        let found = crate::gmsh::read_boundaries(&path)?;
        for (k, l) in found.loops.into_iter().enumerate() {
            let lined = l.edge_names.iter().filter(|n| *n == crate::geometry::INTERFACE).count();
            if lined == l.edge_names.len() {
                if outer.replace(l.vertices).is_some() {
                    return Err(Error::invalid(
                        "geometry.mesh",
                        format!("{}: two loops are named \"interface\"", path.display()),
                    ));
                }
            } else if lined > 0 {
                return Err(Error::invalid(
                    "geometry.mesh",
                    format!(
                        "{}: loop {k} is partly \"interface\": the interface is a whole loop",
                        path.display()
                    ),
                ));
            } else {
                holes.push(l.vertices);
                edge_names.push(l.edge_names);
            }
        }
        if let Some(chain) = found.surface {
            *surface = Some(chain.vertices);
            *surface_names = chain.edge_names;
        }
        self.validate()
    }

    /// The boundary names of a domain's or a polygon's holes, in order: `hole_names`, or
    /// `hole1`, `hole2`, ...
    pub fn hole_names(&self) -> Vec<String> {
        match &self.geometry {
            Geometry::Domain { hole_names, .. } if !hole_names.is_empty() => hole_names.clone(),
            Geometry::Domain { holes, .. } | Geometry::Polygon { holes, .. } => {
                (1..=holes.len()).map(|k| format!("hole{k}")).collect()
            }
            _ => vec![],
        }
    }

    /// The holes of a domain or polygon as checked curves (simple polygons, counter-clockwise),
    /// each edge named after its hole, and apart from one another.
    pub fn hole_curves(&self) -> Result<Vec<Curve>> {
        let (Geometry::Domain { holes, .. } | Geometry::Polygon { holes, .. }) = &self.geometry else {
            return Ok(vec![]);
        };
        let names = self.hole_names();
        let edges = match &self.geometry {
            Geometry::Domain { edge_names, .. } if !edge_names.is_empty() => edge_names.clone(),
            _ => holes.iter().zip(&names).map(|(h, n)| vec![n.clone(); h.len()]).collect(),
        };
        let curves = holes
            .iter()
            .zip(edges)
            .enumerate()
            .map(|(k, (h, e))| Curve::polygon(points(h), e, &format!("geometry.holes[{k}]")))
            .collect::<Result<Vec<_>>>()?;
        for (k, a) in curves.iter().enumerate() {
            for (j, b) in curves.iter().enumerate().skip(k + 1) {
                if crate::geometry::curves_meet(a, b) {
                    return Err(Error::invalid(
                        format!("geometry.holes[{j}]"),
                        format!("hole {} overlaps or touches hole {}", j + 1, k + 1),
                    ));
                }
            }
        }
        Ok(curves)
    }
}

/// The default name of a free surface's edges.
pub const SURFACE: &str = "surface";

/// A free surface: at least one edge, one name per edge, no zero-length edge, its first and
/// last edges on one straight line, and a DEM region (`dem`, the domain's outer loop when it
/// is packed) wholly below it. `key` names where the surface came from.
fn check_surface(pts: &[[f64; 2]], names: &[String], key: &str, dem: Option<&[[f64; 2]]>) -> Result<()> {
    const KEY: &str = "geometry.surface";
    let key = if key.is_empty() { KEY } else { key };
    if pts.len() < 2 || pts.iter().flatten().any(|&x| !bounded(x, LENGTH.1)) {
        return Err(Error::invalid(key, "needs at least two points [x, y] with finite coordinates"));
    }
    if !names.is_empty() && names.len() + 1 != pts.len() {
        return Err(Error::invalid(
            "geometry.surface_names",
            format!("{} names for {} edges", names.len(), pts.len() - 1),
        ));
    }
    let p = points(pts);
    if let Some(k) = p.windows(2).position(|w| (w[1] - w[0]).norm() == 0.0) {
        return Err(Error::invalid(key, format!("edge {k} has zero length")));
    }
    if !crate::geometry::ends_collinear(&p) {
        return Err(Error::invalid(
            key,
            "its first and last edges must lie on one straight line (the ground goes on along it past the mesh)",
        ));
    }
    if let Some(outer) = dem {
        let region = crate::geometry::Curve::polygon(
            points(outer),
            vec![String::new(); outer.len()],
            "geometry.outer",
        )?;
        let below = points(outer).iter().all(|&q| crate::geometry::below_surface(&p, q));
        if !below || crate::geometry::polyline_crosses(&p, &region) {
            return Err(Error::invalid(
                key,
                "crosses the DEM region (geometry.outer): the particles must lie wholly below the free surface, under its meshed part",
            ));
        }
    }
    Ok(())
}

/// Every vertex of `outer` and `holes` finite and within the length bound, else the loop's key.
fn check_loop_coordinates(outer: Option<&Vec<[f64; 2]>>, holes: &[Vec<[f64; 2]>]) -> Result<()> {
    let loops = outer
        .map(|o| ("geometry.outer".to_owned(), o))
        .into_iter()
        .chain(holes.iter().enumerate().map(|(k, h)| (format!("geometry.holes[{k}]"), h)));
    for (key, v) in loops {
        if v.iter().flatten().any(|&x| !bounded(x, LENGTH.1)) {
            return Err(Error::invalid(
                key,
                format!("coordinates must be finite and at most {:e} m", LENGTH.1),
            ));
        }
    }
    Ok(())
}

/// Vertices [[x, y], ...] as points.
fn points(v: &[[f64; 2]]) -> Vec<P2> {
    v.iter().map(|&[x, y]| P2::new(x, y)).collect()
}

/// The region inside `outer` and outside `holes`, each hole checked to lie inside `outer`
/// without touching it.
fn polygon_region(outer: Curve, holes: Vec<Curve>) -> Result<Region> {
    for (k, h) in holes.iter().enumerate() {
        let Curve::Polygon { vertices, .. } = h else { unreachable!() };
        if !vertices.iter().all(|&v| outer.contains(v)) || crate::geometry::curves_cross(&outer, h) {
            return Err(Error::invalid(
                format!("geometry.holes[{k}]"),
                "hole is not inside the outer polygon",
            ));
        }
    }
    Ok(Region { outer, holes })
}

/// A serde error as `key: problem`; toml words the place as a trailing "in `a.b`" line.
fn schema_error(e: toml::de::Error) -> Error {
    let text = e.to_string();
    let text = text.trim_end();
    match text.rsplit_once("\nin `") {
        // An error inside a `[[load]]` entry names its own key ([`nested_error`]).
        Some((problem, "load`")) if problem.starts_with("load[") => match problem.split_once(": ") {
            Some((key, problem)) => Error::invalid(key, problem.trim_end()),
            None => Error::invalid("load", problem.trim_end()),
        },
        Some((problem, key)) => Error::invalid(key.trim_end_matches('`'), problem.trim_end()),
        None => Error::invalid("(case)", text),
    }
}

/// Largest case file read, bytes (the paper's cases are about 2 KB).
pub const MAX_CASE_BYTES: u64 = 1 << 20;

/// Lengths a case may give, m: a micrometre to a thousand kilometres.
const LENGTH: (f64, f64) = (1e-6, 1e6);
/// Most time steps a case may ask for (a bound that keeps every count far from overflow; the
/// machine's limits, `limits`, are usually lower).
pub const MAX_STEPS: f64 = 1e9;

/// `x` finite and in `[lo, hi]` (unit for the message).
fn is_origin(p: &[f64; 2]) -> bool {
    *p == [0.0, 0.0]
}

fn within(key: &str, x: f64, (lo, hi): (f64, f64), unit: &str) -> Result<()> {
    if x >= lo && x <= hi {
        Ok(())
    } else {
        // A unitless value has no space before the comma.
        let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
        Err(Error::invalid(key, format!("must be in [{lo:e}, {hi:e}]{unit}, got {}", short(x))))
    }
}

/// `x` finite and at most `max` in size.
fn bounded(x: f64, max: f64) -> bool {
    x.is_finite() && x.abs() <= max
}

/// A number as a user would write it: `1e-300`, not three hundred zeros.
fn short(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e7).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Applies `a.b.c=value` to a parsed case. The value is read as TOML (`2.5`, `"irregular"`,
/// `[1, 2]`), or as a bare string when it does not parse. `probe.0.at=...` indexes arrays.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<()> {
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| Error::invalid(assignment, "an override is key=value, e.g. contact.f_e=75"))?;
    let key = key.trim();
    let value = parse_value(raw.trim());
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(Error::invalid(key, "empty part in a dotted key"));
    }
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = set_path(&mut root, key, &parts, value);
    if let toml::Value::Table(t) = root {
        *table = t;
    }
    result
}

fn set_path(root: &mut toml::Value, key: &str, parts: &[&str], value: toml::Value) -> Result<()> {
    let mut node = root;
    for (depth, part) in parts.iter().enumerate() {
        let last = depth + 1 == parts.len();
        node = match node {
            toml::Value::Table(t) => {
                if last {
                    t.insert((*part).to_owned(), value);
                    return Ok(());
                }
                t.entry((*part).to_owned()).or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let i: usize = part
                    .parse()
                    .map_err(|_| Error::invalid(key, format!("\"{part}\" is not an index into an array")))?;
                let len = a.len();
                let slot = a
                    .get_mut(i)
                    .ok_or_else(|| Error::invalid(key, format!("index {i} past the {len} entries")))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => return Err(Error::invalid(key, format!("\"{part}\" is below a value, not a section"))),
        };
    }
    Ok(())
}

fn parse_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match doc.parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(raw.to_owned())),
        Err(_) => toml::Value::String(raw.to_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROD: &str = include_str!("../../data/cases/rod-dem.toml");

    fn err(text: &str, overrides: &[&str]) -> String {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Case::from_toml(text, &o).unwrap_err().to_string()
    }

    #[test]
    fn the_rod_case_reads_with_its_defaults() {
        let case = Case::from_toml(ROD, &[]).unwrap();
        assert_eq!(case.time.steps(), 5000);
        let c = case.contact.as_ref().unwrap();
        assert_eq!(c.normal_cohesion.0, f64::INFINITY);
        assert_eq!(c.stiffness_prefactor, StiffnessPrefactor::Yade);
        assert_eq!(c.stiffness_scaling, StiffnessScaling::Bond);
        assert_eq!(case.packing.as_ref().unwrap().spread, 0.25);
        let region = case.region().unwrap().unwrap();
        assert!((region.area() - 0.5).abs() < 1e-15);
        assert_eq!(case.fixed_boundaries(), vec!["fixed".to_string()]);
        // The resolved text reads back to the same case.
        assert_eq!(Case::from_toml(&case.to_toml(), &[]).unwrap(), case);
    }

    /// A square hole in an infinite plane (BEM only), for the domain's errors below.
    const DOMAIN: &str = r#"
[model]
name = "square"
[material]
young = 1e5
poisson = 0.0
density = 1000
[geometry]
kind = "domain"
holes = [[[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]]
element_length = 0.2
[time]
dt = 1e-3
duration = 0.1
[load]
kind = "pressure"
boundary = "hole1"
magnitude = 1e3
history = "step"
"#;

    #[test]
    fn a_domain_reads_back_and_bad_loops_are_refused_by_key() {
        let case = Case::from_toml(DOMAIN, &[]).unwrap();
        assert_eq!(case.hole_names(), ["hole1"]);
        assert!(case.has_bem() && !case.has_dem());
        assert_eq!(Case::from_toml(&case.to_toml(), &[]).unwrap(), case);
        let second = |hole: &str| {
            format!("geometry.holes=[[[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]], {hole}]")
        };
        let packing = "packing={kind=\"regular\", d_ref=0.1}";
        let outer = "geometry.outer=[[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]]";
        for (set, key, says) in [
            (vec![second("[[3.0, 0.0], [4.0, 0.0], [4.0, 1.0]]")], "", ""),
            (vec![second("[[0.5, 0.0], [4.0, 0.0], [4.0, 1.0]]")], "geometry.holes[1]", "overlaps"),
            (vec![second("[[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]]")], "geometry.holes[1]", "overlaps"),
            (
                vec!["geometry.holes=[[[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]]".into()],
                "geometry.holes[0]",
                "intersects itself",
            ),
            (vec!["geometry.holes=[]".into()], "geometry.holes", "at least one hole"),
            (
                vec!["geometry.holes=[[[0.0, 0.0], [1.0, nan], [1.0, 1.0]]]".into()],
                "geometry.holes[0]",
                "finite",
            ),
            (vec![outer.into()], "geometry.outer", "give [packing]"),
            (vec![packing.into()], "geometry.outer", "needs the DEM region's outer loop"),
            (
                vec![packing.into(), "geometry.outer=[[2.0, -3.0], [3.0, -3.0], [3.0, 3.0]]".into()],
                "geometry.holes[0]",
                "not inside",
            ),
            (
                vec![
                    packing.into(),
                    "geometry.outer=[[0.0, -3.0], [3.0, -3.0], [3.0, 3.0], [0.0, 3.0]]".into(),
                ],
                "geometry.holes[0]",
                "not inside",
            ),
            (vec!["geometry.hole_names=[\"a\", \"b\"]".into()], "geometry.hole_names", "2 names for 1 holes"),
            (vec!["geometry.hole_names=[\"interface\"]".into()], "geometry.hole_names", "reserved"),
        ] {
            let o: Vec<String> = set.clone();
            match Case::from_toml(DOMAIN, &o) {
                Ok(_) => assert!(key.is_empty(), "{set:?} was accepted"),
                Err(e) => {
                    let e = e.to_string();
                    assert!(!key.is_empty() && e.starts_with(key) && e.contains(says), "{set:?}: {e}");
                }
            }
        }
        // A coupled domain: the outer loop is the interface, the hole keeps its name.
        let o = [packing.to_string(), outer.to_string(), "contact={f_e=20.0, eta=1.0, normal_cohesion=\"inf\", shear_cohesion=\"inf\", friction_angle=30.0}".into()];
        let coupled = Case::from_toml(DOMAIN, &o).unwrap();
        let region = coupled.region().unwrap().unwrap();
        assert!((region.area() - 32.0).abs() < 1e-12);
        assert!(
            region.curves().count() == 2
                && region.contains(P2::new(2.0, 0.0))
                && !region.contains(P2::zeros())
        );
    }

    /// ROD with its `[load]` replaced by two `[[load]]` entries, the second as `second`.
    fn two_loads(second: &str) -> String {
        let at = ROD.find("[load]").unwrap();
        let end = ROD[at..].find("\n\n").map_or(ROD.len(), |e| at + e);
        let first = "[[load]]\nkind = \"force\"\nboundary = \"end\"\nmagnitude = 1.0\nhistory = \"step\"\n";
        format!("{}{first}\n[[load]]\n{second}\n{}", &ROD[..at], &ROD[end..])
    }

    #[test]
    fn several_loads_read_keep_their_order_round_trip_and_are_named_in_errors() {
        let pulse = "kind = \"pressure\"\nboundary = \"top\"\nmagnitude = 5.0\nhistory = \"pulse\"\nduration = 1e-4\n";
        let case = Case::from_toml(&two_loads(pulse), &[]).unwrap();
        let all = case.load.all();
        assert_eq!((all.len(), all[0].boundary.as_str(), all[1].boundary.as_str()), (2, "end", "top"));
        assert!(case.load.single().is_none());
        assert_eq!(all[1].history_at("load[1]").unwrap(), History::Pulse { duration: 1e-4 });
        assert_eq!(Case::from_toml(&case.to_toml(), &[]).unwrap(), case);
        // An override reaches one load by its index.
        let c = Case::from_toml(&two_loads(pulse), &["load.1.magnitude=7".into()]).unwrap();
        assert_eq!(c.load.all()[1].magnitude, 7.0);
        // Errors name the load.
        let no_duration = pulse.replace("duration = 1e-4\n", "");
        assert!(err(&two_loads(&no_duration), &[]).starts_with("load[1].duration:"));
        let e = err(&two_loads(pulse), &["load.1.magnitude=1e300"]);
        assert!(e.starts_with("load[1].magnitude:"), "{e}");
        let e = err(&two_loads(&pulse.replace("pressure", "suction")), &[]);
        assert!(e.starts_with("load[1].kind: unknown variant `suction`"), "{e}");
        let e = err(ROD, &["load=3"]);
        assert!(e.contains("a table or an array of tables"), "{e}");
    }

    #[test]
    fn overrides_set_numbers_strings_and_array_entries() {
        let o = [
            "contact.f_e=75",
            "packing.kind=irregular",
            "probe.0.at=1.5",
            "load.history=\"pulse\"",
            "load.duration=1e-3",
        ]
        .map(String::from);
        let case = Case::from_toml(ROD, &o).unwrap();
        assert_eq!(case.contact.unwrap().f_e, 75.0);
        assert_eq!(case.packing.unwrap().kind, PackingKindName::Irregular);
        assert_eq!(case.probes[0].at, Some(At::X(1.5)));
        assert_eq!(case.load.single().unwrap().history().unwrap(), History::Pulse { duration: 1e-3 });
    }

    #[test]
    fn a_load_table_from_a_file_beside_the_case_is_the_inline_table() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("loads")).unwrap();
        std::fs::write(dir.path().join("loads/blast.csv"), "t,factor\n0,0\n1e-3,1\n4e-3,0\n").unwrap();
        let case_path = dir.path().join("rod.toml");
        std::fs::write(&case_path, ROD).unwrap();
        let table = ["load.history=\"table\""].map(String::from);
        let from_file = [table[0].clone(), "load.file=\"loads/blast.csv\"".into()];
        let inline = [table[0].clone(), "load.points=[[0.0, 0.0], [1e-3, 1.0], [4e-3, 0.0]]".into()];
        let a = Case::load(&case_path, &from_file).unwrap();
        let b = Case::load(&case_path, &inline).unwrap();
        assert_eq!(a.load.single().unwrap().history().unwrap(), b.load.single().unwrap().history().unwrap());
        // The resolved case names the file by its absolute path, and reads back anywhere.
        let f = a.load.single().unwrap().file.clone().unwrap();
        assert!(Path::new(&f).is_absolute() && f.ends_with("loads/blast.csv"), "{f}");
        assert_eq!(
            Case::from_toml(&a.to_toml(), &[]).unwrap().load.single().unwrap().history().unwrap(),
            b.load.single().unwrap().history().unwrap()
        );
        // Refused, naming the case file, the key and the table file.
        std::fs::write(dir.path().join("loads/bad.csv"), "0,0\n2e-3,1\n1e-3,0\n").unwrap();
        for (file, says) in [("loads/none.csv", "cannot read"), ("loads/bad.csv", "times must increase")] {
            let o = [table[0].clone(), format!("load.file=\"{file}\"")];
            let e = Case::load(&case_path, &o).unwrap_err().to_string();
            assert!(e.contains("rod.toml") && e.contains("load.file") && e.contains(says), "{e}");
        }
        let both = [from_file[0].clone(), from_file[1].clone(), inline[1].clone()];
        let e = Case::load(&case_path, &both).unwrap_err().to_string();
        assert!(e.contains("load.file") && e.contains("not both"), "{e}");
    }

    #[test]
    fn bad_values_name_their_key() {
        assert!(err(ROD, &["material.poisson=0.5"]).starts_with("material.poisson:"));
        assert!(err(ROD, &["material.poisson=-0.1"]).starts_with("material.poisson:"));
        assert!(err(ROD, &["contact.friction_angle=90"]).starts_with("contact.friction_angle:"));
        assert!(err(ROD, &["geometry.height=0"]).starts_with("geometry.height:"));
        assert!(err(ROD, &["packing.d_ref=-1"]).starts_with("packing.d_ref:"));
        assert!(err(ROD, &["time.dt=0"]).starts_with("time.dt:"));
        assert!(err(ROD, &["load.history=pulse"]).starts_with("load.duration:"));
        assert!(err(ROD, &["contact.normal_cohesion=\"strong\""]).contains("\"inf\""));
        assert!(err(ROD, &["geometry.dem_length=3"]).starts_with("geometry.dem_length:"));
        assert!(err(ROD, &["probe.0.kind=point"]).starts_with("probe[0].at:"));
        assert!(err(ROD, &["contact.f_e"]).contains("key=value"));
    }

    #[test]
    fn unknown_keys_and_missing_sections_are_refused() {
        let e = err(ROD, &["contact.f_E=75"]);
        assert!(e.contains("unknown field `f_E`"), "{e}");
        let no_time = ROD.replace("[time]\ndt = 1.0e-6\nduration = 5.0e-3\n", "");
        let e = err(&no_time, &[]);
        assert!(e.contains("missing field `time`"), "{e}");
        let no_contact: String = ROD.split("[contact]").next().unwrap().to_owned()
            + "[time]\ndt = 1e-6\nduration = 1e-3\n[load]\nkind = \"force\"\nboundary = \"end\"\nmagnitude = 1.0\nhistory = \"step\"\n";
        assert!(err(&no_contact, &[]).starts_with("contact:"));
        assert!(err("[model\nname=1", &[]).starts_with("(syntax):"));
    }

    #[test]
    fn unreadable_files_are_named() {
        let e = Case::load(Path::new("/nonexistent/case.toml"), &[]).unwrap_err().to_string();
        assert!(e.starts_with("/nonexistent/case.toml:") && e.contains("cannot read"), "{e}");
    }
}
