//! Packing generator (paper §4.1-4.2, DESIGN §3): disks that line every boundary with their
//! centres on it, and a dense interior fill, regular (square lattice) or irregular.
//!
//! Lining: each polygon edge is cut into round(length / d_ref) equal segments, each circle into
//! round(2 pi R / d_ref) equal chords; a node sits at every cut (and every vertex), and its disk's
//! diameter is the shorter adjacent segment, so neighbouring lining disks touch. On the DEM-BEM
//! interface these nodes are the BEM nodes.
//!
//! Irregular interior: diameters uniform in [(1 - spread) d_ref, (1 + spread) d_ref], random
//! centres, then overlaps are relaxed while the radii grow from half size to full size (a
//! position-based Lubachevsky-Stillinger-like compaction). Particles that still overlap after
//! the relaxation budget are removed one at a time, so the result never overlaps by more than
//! [`OVERLAP_TOLERANCE`] of the smaller radius. Interior disks lie wholly inside the region.

use crate::geometry::{Curve, P2, Region};
use crate::rng::SplitMix64;
use crate::{Error, Result};
use std::f64::consts::PI;

/// Largest overlap left between two disks of a generated packing, as a fraction of the smaller
/// radius.
pub const OVERLAP_TOLERANCE: f64 = 1e-3;

/// How the interior is filled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PackingKind {
    /// Square lattice of spacing d_ref, aligned with the region's bounding box.
    Regular,
    /// Random polydisperse disks, compacted.
    Irregular,
    /// The interior disks of a file ([`crate::packing_file`]); the lining is generated.
    File,
}

/// Widest diameter distribution (relative half-width) of an irregular packing. Wider, the holes
/// left by the relaxation fill with ever smaller disks: on the 35 cm cavity 378 disks at 0.8,
/// 1408 at 0.9, 4556 at 0.95, and no end within 100 s at 0.99.
pub const MAX_SPREAD: f64 = 0.8;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct PackingSpec {
    /// Regular or irregular.
    pub kind: PackingKind,
    /// Reference diameter D_ref, m.
    pub d_ref: f64,
    /// Relative half-width of the diameter distribution (irregular only). Default 0.25.
    pub spread: f64,
    /// Seed of the irregular fill.
    pub seed: u64,
    /// Target area fraction of the whole region covered by disks (relax fill only). Default
    /// 0.84; the relaxation removes what does not fit, so the result may be a little lower.
    pub solid_fraction: f64,
    /// How the irregular interior is filled.
    pub fill: FillMethod,
    /// The packing file of [`PackingKind::File`].
    pub file: Option<std::path::PathBuf>,
}

/// Irregular fill methods.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum FillMethod {
    /// Advancing front from the lining ([`crate::front_fill`]): every disk touches two others.
    Front,
    /// Random disks relaxed towards `solid_fraction`, jammed ones removed.
    #[default]
    Relax,
}

/// One boundary segment next to a lining node: half of it is the node's tributary share.
#[derive(Debug, Clone, PartialEq)]
pub struct Tributary {
    /// Name of the boundary the segment belongs to.
    pub boundary: String,
    /// Half the segment's length, m.
    pub half_length: f64,
    /// Unit normal of the segment pointing into the region.
    pub inward_normal: P2,
}

/// A lining node: a particle centred on a boundary.
#[derive(Debug, Clone, PartialEq)]
pub struct LiningNode {
    /// Index of the particle.
    pub particle: usize,
    /// The (one or two) adjacent boundary segments.
    pub tributaries: Vec<Tributary>,
}

impl LiningNode {
    /// Whether the node lies on the boundary called `name`.
    pub fn on(&self, name: &str) -> bool {
        self.tributaries.iter().any(|t| t.boundary == name)
    }
}

/// A generated packing. Particles 0..lining.len() line the boundaries, in order along each
/// curve (outer first, counter-clockwise); the interior fill follows.
#[derive(Debug, Clone, PartialEq)]
pub struct Packing {
    /// Centres, m.
    pub centre: Vec<P2>,
    /// Radii, m.
    pub radius: Vec<f64>,
    /// Exact fraction of each disk's area inside the region (alpha_p).
    pub alpha: Vec<f64>,
    /// The lining nodes, one per boundary particle.
    pub lining: Vec<LiningNode>,
}

impl Packing {
    /// The packing as the CSV that [`crate::packing_file`] reads: `x,y,r,lining`, shortest
    /// round-trip numbers, so that reading it back gives the same bits.
    pub fn to_csv(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::with_capacity(self.len() * 64);
        s.push_str("x,y,r,lining\n");
        let lining = self.lining.len();
        for (k, (c, r)) in self.centre.iter().zip(&self.radius).enumerate() {
            let _ = writeln!(s, "{:?},{:?},{:?},{}", c.x, c.y, r, u8::from(k < lining));
        }
        s
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.centre.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.centre.is_empty()
    }

    /// Sum of alpha_p * pi r_p^2: the disk area counted inside the region (eqs. 50, 52).
    pub fn counted_area(&self) -> f64 {
        self.radius.iter().zip(&self.alpha).map(|(r, a)| a * PI * r * r).sum()
    }

    /// Particle masses m_p = rho_bar alpha_p pi r_p^2 t_h, with the effective density of eqs.
    /// (50), (52), rho_bar = rho * area / sum(alpha_p pi r_p^2), so that the particles carry
    /// the continuum's mass. The assembler needs the interface masses for K (eq. 49) and the
    /// DEM needs all of them: both call this.
    pub fn masses(&self, region_area: f64, density: f64, thickness: f64) -> Vec<f64> {
        let rho_bar = density * region_area / self.counted_area();
        self.radius.iter().zip(&self.alpha).map(|(r, a)| rho_bar * a * PI * r * r * thickness).collect()
    }

    /// Particles lining the boundary called `name`, in order along it.
    pub fn lining_on<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a LiningNode> + 'a {
        self.lining.iter().filter(move |n| n.on(name))
    }
}

/// What a generated packing depends on, as text: the region and the spec, numbers by their
/// shortest round-trip form, so that equal keys mean the same packing. None for a packing
/// file, which is read anyway. An operator file keeps the assembler's packing under this key
/// so that the runner need not generate it again ([`from_generated`]).
pub fn packing_key(region: &Region, spec: &PackingSpec) -> Option<String> {
    (spec.kind != PackingKind::File).then(|| format!("{region:?}\n{spec:?}"))
}

/// The packing [`generate`] made, from its centres, radii and alpha (kept in an operator
/// file): the lining nodes are derived again as [`generate`] derives them, the disks are
/// taken as they are. An error when the arrays do not fit the region's lining.
pub fn from_generated(
    region: &Region,
    spec: &PackingSpec,
    centre: Vec<P2>,
    radius: Vec<f64>,
    alpha: Vec<f64>,
) -> Result<Packing> {
    // generate() lines (and fills) the region moved to its anchor, then moves the disks back.
    let anchor = region.anchor();
    let base = if anchor != P2::zeros() { region.translated(-anchor) } else { region.clone() };
    let (lining_centre, _, lining) = line_boundaries(&base, spec.d_ref);
    let n = centre.len();
    if radius.len() != n || alpha.len() != n || n < lining_centre.len() {
        return Err(Error::invalid(
            "packing",
            format!(
                "a kept packing of {n} centres, {} radii and {} alphas does not fit the {} lining disks of this region",
                radius.len(),
                alpha.len(),
                lining_centre.len()
            ),
        ));
    }
    Ok(Packing { centre, radius, alpha, lining })
}

/// Generates the packing of `region` described by `spec`.
pub fn generate(region: &Region, spec: &PackingSpec) -> Result<Packing> {
    generate_until(region, spec, &|| false)
}

/// [`generate`], giving up with [`Error::Stopped`] soon after `stop`
/// turns true (a cancelled job: a large fill takes minutes).
pub fn generate_until(region: &Region, spec: &PackingSpec, stop: &dyn Fn() -> bool) -> Result<Packing> {
    // Filled about the region's anchor and moved back, so that a moved cavity gets the same
    // packing, moved (a file's disks are where the file puts them).
    let anchor = region.anchor();
    if anchor != P2::zeros() && spec.kind != PackingKind::File {
        let mut packing = generate_until(&region.translated(-anchor), spec, stop)?;
        for c in &mut packing.centre {
            *c += anchor;
        }
        return Ok(packing);
    }
    if !(spec.d_ref.is_finite() && spec.d_ref > 0.0) {
        return Err(Error::invalid("packing.d_ref", format!("must be > 0, got {}", spec.d_ref)));
    }
    let (lo, hi) = region.bounding_box();
    let extent = (hi - lo).min();
    if spec.d_ref > extent / 2.0 {
        return Err(Error::invalid(
            "packing.d_ref",
            format!("{} m is larger than half the domain's smallest extent ({} m)", spec.d_ref, extent),
        ));
    }
    if !(0.0..=MAX_SPREAD).contains(&spec.spread) {
        return Err(Error::invalid(
            "packing.spread",
            format!("must be in [0, {MAX_SPREAD}], got {}", spec.spread),
        ));
    }
    let (mut centre, mut radius, lining) = line_boundaries(region, spec.d_ref);
    let (ic, ir) = match spec.kind {
        PackingKind::Regular => fill_regular(region, spec.d_ref, &centre, &radius),
        PackingKind::Irregular if spec.fill == FillMethod::Front => {
            let half = |f: f64| f * spec.d_ref / 2.0;
            let mut rng = SplitMix64::new(spec.seed);
            crate::front_fill::fill_front(
                region,
                &centre,
                &radius,
                (half(1.0 - spec.spread), half(1.0 + spec.spread)),
                &mut rng,
                stop,
            )?
        }
        PackingKind::Irregular => fill_irregular(region, spec, &centre, &radius, stop)?,
        PackingKind::File => {
            let path = spec.file.as_deref().ok_or_else(|| Error::invalid("packing.file", "no file given"))?;
            crate::packing_file::interior_disks(path, region, &centre, &radius)?
        }
    };
    centre.extend(ic);
    radius.extend(ir);
    let alpha = centre.iter().zip(&radius).map(|(&c, &r)| region.disk_fraction_inside(c, r)).collect();
    Ok(Packing { centre, radius, alpha, lining })
}

fn segments(len: f64, d_ref: f64) -> usize {
    ((len / d_ref).round() as usize).max(1)
}

/// Lining particles of every curve (outer first), with their tributary segments.
fn line_boundaries(region: &Region, d_ref: f64) -> (Vec<P2>, Vec<f64>, Vec<LiningNode>) {
    let (mut centre, mut radius, mut lining) = (Vec::new(), Vec::new(), Vec::new());
    for (ci, curve) in region.curves().enumerate() {
        let is_hole = ci > 0;
        // Points along the curve with, for each, the segment that starts there.
        let mut pts: Vec<(P2, String)> = Vec::new();
        match curve {
            Curve::Polygon { vertices, edge_names } => {
                let n = vertices.len();
                for k in 0..n {
                    let (a, b) = (vertices[k], vertices[(k + 1) % n]);
                    let m = segments((b - a).norm(), d_ref);
                    for j in 0..m {
                        pts.push((a + (b - a) * (j as f64 / m as f64), edge_names[k].clone()));
                    }
                }
            }
            Curve::Circle { centre: c0, radius: r0, name } => {
                let m = segments(2.0 * PI * r0, d_ref).max(8);
                for j in 0..m {
                    let t = 2.0 * PI * j as f64 / m as f64;
                    pts.push((c0 + P2::new(t.cos(), t.sin()) * *r0, name.clone()));
                }
            }
        }
        let n = pts.len();
        // Curves are counter-clockwise: the region lies left of an outer curve, right of a hole.
        let inward = |a: P2, b: P2| {
            let t = (b - a).normalize();
            let left = P2::new(-t.y, t.x);
            if is_hole { -left } else { left }
        };
        for j in 0..n {
            let (prev, here, next) = (&pts[(j + n - 1) % n], &pts[j], &pts[(j + 1) % n]);
            let (s_in, s_out) = ((here.0 - prev.0).norm(), (next.0 - here.0).norm());
            let tributaries = vec![
                Tributary {
                    boundary: prev.1.clone(),
                    half_length: s_in / 2.0,
                    inward_normal: inward(prev.0, here.0),
                },
                Tributary {
                    boundary: here.1.clone(),
                    half_length: s_out / 2.0,
                    inward_normal: inward(here.0, next.0),
                },
            ];
            lining.push(LiningNode { particle: centre.len(), tributaries });
            centre.push(here.0);
            radius.push(s_in.min(s_out) / 2.0);
        }
    }
    (centre, radius, lining)
}

/// A uniform grid of cells over a box, for neighbour queries among disks.
struct Grid {
    lo: P2,
    cell: f64,
    nx: usize,
    ny: usize,
    start: Vec<usize>,
    items: Vec<usize>,
}

impl Grid {
    fn new(lo: P2, hi: P2, cell: f64, points: &[P2]) -> Self {
        let nx = (((hi.x - lo.x) / cell).ceil() as usize).max(1);
        let ny = (((hi.y - lo.y) / cell).ceil() as usize).max(1);
        let mut grid = Self { lo, cell, nx, ny, start: vec![], items: vec![] };
        let keys: Vec<usize> = points.iter().map(|&p| grid.key(p)).collect();
        let mut count = vec![0usize; nx * ny + 1];
        for &k in &keys {
            count[k + 1] += 1;
        }
        for k in 0..nx * ny {
            count[k + 1] += count[k];
        }
        let mut fill = count.clone();
        let mut items = vec![0; points.len()];
        for (i, &k) in keys.iter().enumerate() {
            items[fill[k]] = i;
            fill[k] += 1;
        }
        grid.start = count;
        grid.items = items;
        grid
    }

    fn cell_of(&self, p: P2) -> (usize, usize) {
        let ix = ((p.x - self.lo.x) / self.cell).floor().clamp(0.0, (self.nx - 1) as f64) as usize;
        let iy = ((p.y - self.lo.y) / self.cell).floor().clamp(0.0, (self.ny - 1) as f64) as usize;
        (ix, iy)
    }

    fn key(&self, p: P2) -> usize {
        let (ix, iy) = self.cell_of(p);
        iy * self.nx + ix
    }

    /// Indices of points in the 3x3 cells around `p`.
    fn near(&self, p: P2, mut f: impl FnMut(usize)) {
        let (ix, iy) = self.cell_of(p);
        for y in iy.saturating_sub(1)..=(iy + 1).min(self.ny - 1) {
            for x in ix.saturating_sub(1)..=(ix + 1).min(self.nx - 1) {
                let k = y * self.nx + x;
                for &i in &self.items[self.start[k]..self.start[k + 1]] {
                    f(i);
                }
            }
        }
    }
}

fn fill_regular(region: &Region, d: f64, lc: &[P2], lr: &[f64]) -> (Vec<P2>, Vec<f64>) {
    let (lo, hi) = region.bounding_box();
    let r = d / 2.0;
    let rmax = lr.iter().copied().fold(r, f64::max);
    let grid = Grid::new(lo, hi, 2.0 * rmax, lc);
    let slack = 1e-9 * d;
    let (nx, ny) = (((hi.x - lo.x) / d).floor() as usize, ((hi.y - lo.y) / d).floor() as usize);
    let mut out = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let p = lo + P2::new(i as f64 * d, j as f64 * d);
            if !region.contains(p) || region.nearest_boundary(p).0 < r - slack {
                continue;
            }
            let mut clear = true;
            grid.near(p, |q| clear &= (p - lc[q]).norm() >= r + lr[q] - slack);
            if clear {
                out.push(p);
            }
        }
    }
    let radii = vec![r; out.len()];
    (out, radii)
}

/// Moves `p` inside the region so that a disk of radius `r` there lies wholly inside.
fn project_inside(region: &Region, p: P2, r: f64) -> P2 {
    let mut p = p;
    for _ in 0..4 {
        let inside = region.contains(p);
        let (dist, b) = region.nearest_boundary(p);
        if inside && dist >= r {
            return p;
        }
        let away = p - b;
        let dir = if away.norm() > 0.0 { away / away.norm() } else { P2::new(0.0, 0.0) };
        let dir = if inside { dir } else { -dir };
        p = b + dir * r * (1.0 + 1e-9);
    }
    p
}

/// Gap (relative to the smaller radius) within which a lining disk counts as attached to an
/// interior disk: the default bond tolerance (`contact.bond_gap`).
const ATTACH_GAP: f64 = 0.4;

/// Gives every lining disk an interior neighbour. A random fill leaves a few lining disks
/// with none (4 of the 31 on the cavity wall for one seed at D_ref = 20 cm): bonded only to
/// their lining neighbours, they swing under the load and the wall's response is far off.
/// For each such disk a disk is put in a dent next to it, touching it and a touching lining
/// neighbour, inside the region and clear of every other disk: the largest radius of the
/// distribution that fits, down to half the smallest (such patch disks are the only ones
/// outside the distribution, a handful per pack); failing that, the nearest interior disk is
/// moved towards it.
fn patch_lining(
    region: &Region,
    lc: &[P2],
    lr: &[f64],
    lining_grid: &Grid,
    centre: &mut Vec<P2>,
    radius: &mut Vec<f64>,
    (rmin, rmax): (f64, f64),
) {
    let (lo, hi) = region.bounding_box();
    let grid = Grid::new(lo, hi, lining_grid.cell, centre);
    let n_fill = centre.len();
    for i in 0..lc.len() {
        let attached = |centre: &[P2], radius: &[f64]| {
            let mut yes = false;
            let mut check = |q: usize| {
                let gap = (lc[i] - centre[q]).norm() - lr[i] - radius[q];
                yes |= gap < ATTACH_GAP * lr[i].min(radius[q]);
            };
            grid.near(lc[i], &mut check);
            (n_fill..centre.len()).for_each(check);
            yes
        };
        if attached(centre, radius) {
            continue;
        }
        let mut partners = vec![];
        lining_grid.near(lc[i], |j| {
            if j != i && (lc[i] - lc[j]).norm() <= (lr[i] + lr[j]) * (1.0 + 1e-9) {
                partners.push(j);
            }
        });
        partners.sort_unstable();
        let ctx = PatchContext { region, lc, lr, lining_grid, grid: &grid, n_fill };
        if !ctx.insert_in_dent(centre, radius, i, &partners, (rmin, rmax)) {
            ctx.pull_nearest(centre, radius, i);
        }
    }
}

/// What the lining patches look at: the region, the lining, and the fill (the first `n_fill`
/// disks of the fill are in `grid`, later ones are checked one by one).
#[derive(Clone, Copy)]
struct PatchContext<'a> {
    region: &'a Region,
    lc: &'a [P2],
    lr: &'a [f64],
    lining_grid: &'a Grid,
    grid: &'a Grid,
    n_fill: usize,
}

impl PatchContext<'_> {
    /// Moves one of the three interior disks nearest to lining disk i towards it, as far as it
    /// goes without overlapping anything (bisection on the distance), until the gap is within
    /// [`ATTACH_GAP`]: the fallback of [`patch_lining`] for a hole too small for a new disk.
    fn pull_nearest(&self, centre: &mut [P2], radius: &[f64], i: usize) {
        let Self { region, lc, lr, lining_grid, grid, n_fill } = *self;
        let mut near = vec![];
        grid.near(lc[i], |q| near.push(q));
        near.extend(n_fill..centre.len());
        let gap = |centre: &[P2], q: usize| (lc[i] - centre[q]).norm() - lr[i] - radius[q];
        near.sort_by(|&a, &b| gap(centre, a).total_cmp(&gap(centre, b)).then(a.cmp(&b)));
        for &q in near.iter().take(3) {
            let (c0, r) = (centre[q], radius[q]);
            let dir = (lc[i] - c0) / (lc[i] - c0).norm();
            let g0 = gap(centre, q);
            let slack = OVERLAP_TOLERANCE * r;
            let fits = |c: P2| {
                if !region.contains(c) || region.nearest_boundary(c).0 < r * (1.0 - 1e-9) {
                    return false;
                }
                // No overlap may grow beyond the tolerance or beyond what it is now.
                let allowed = |other: P2, ro: f64| slack.max(ro + r - (c0 - other).norm());
                let mut clear = true;
                lining_grid.near(c, |k| clear &= (c - lc[k]).norm() >= lr[k] + r - allowed(lc[k], lr[k]));
                let mut check = |k: usize| {
                    clear &= k == q || (c - centre[k]).norm() >= radius[k] + r - allowed(centre[k], radius[k])
                };
                grid.near(c, &mut check);
                (n_fill..centre.len()).for_each(check);
                clear
            };
            let (mut lo, mut hi) = (0.0, g0);
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                if fits(c0 + dir * mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            if g0 - lo < ATTACH_GAP * lr[i].min(r) {
                centre[q] = c0 + dir * lo;
                return;
            }
        }
    }

    /// Puts a new disk in a dent next to lining disk i (see [`patch_lining`]); false if none fits.
    fn insert_in_dent(
        &self,
        centre: &mut Vec<P2>,
        radius: &mut Vec<f64>,
        i: usize,
        partners: &[usize],
        (rmin, rmax): (f64, f64),
    ) -> bool {
        let Self { region, lc, lr, lining_grid, grid, n_fill } = *self;
        {
            // The distribution's radii first, then smaller ones down to half the smallest: a
            // small disk in a wedge beats a lining disk bonded to nothing inside.
            for k in 0..=8 {
                let r = if k <= 4 {
                    rmax - (rmax - rmin) * k as f64 / 4.0
                } else {
                    rmin * (1.0 - 0.125 * (k - 4) as f64)
                };
                for &j in partners {
                    let (a, b) = (lr[i] + r, lr[j] + r);
                    let v = lc[j] - lc[i];
                    let dist = v.norm();
                    let x = (a * a - b * b + dist * dist) / (2.0 * dist);
                    let h2 = a * a - x * x;
                    if h2 <= 0.0 {
                        continue;
                    }
                    let (e, n) = (v / dist, P2::new(-v.y, v.x) / dist);
                    for sign in [1.0, -1.0] {
                        let c = lc[i] + e * x + n * (sign * h2.sqrt());
                        if !region.contains(c) || region.nearest_boundary(c).0 < r * (1.0 - 1e-9) {
                            continue;
                        }
                        let slack = OVERLAP_TOLERANCE * r;
                        let mut clear = true;
                        lining_grid.near(c, |q| {
                            clear &= q == i || q == j || (c - lc[q]).norm() >= lr[q] + r - slack
                        });
                        let mut check = |q: usize| clear &= (c - centre[q]).norm() >= radius[q] + r - slack;
                        grid.near(c, &mut check);
                        (n_fill..centre.len()).for_each(check);
                        if clear {
                            centre.push(c);
                            radius.push(r);
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}

/// The fixed disks the fill relaxes against (the lining) and the region.
struct Walls<'a> {
    region: &'a Region,
    centre: &'a [P2],
    radius: &'a [f64],
    grid: &'a Grid,
}

/// One Gauss-Seidel sweep: each live fill disk (radius `lambda * radius`) moves at once out
/// of its overlaps, in index order (deterministic), then back inside the region. Returns the
/// largest overlap met, relative to the smaller radius; `worst` gets it per disk.
fn relax_sweep(
    walls: &Walls<'_>,
    grid: &Grid,
    centre: &mut [P2],
    radius: &[f64],
    lambda: f64,
    alive: &[bool],
    worst: &mut [f64],
) -> f64 {
    let mut max_rel = 0.0f64;
    for p in 0..centre.len() {
        worst[p] = 0.0;
        if !alive[p] {
            continue;
        }
        let (cp, rp) = (centre[p], lambda * radius[p]);
        let mut disp = P2::zeros();
        let mut w = 0.0f64;
        let mut push = |d: P2, o: f64, share: f64, rq: f64| {
            let dist = d.norm();
            let dir = if dist > 0.0 { d / dist } else { P2::new(1.0, 0.0) };
            disp += dir * (share * o);
            w = w.max(o / rp.min(rq));
        };
        grid.near(cp, |q| {
            if q != p && alive[q] {
                let d = cp - centre[q];
                let reach = rp + lambda * radius[q];
                if clearly_apart(d, reach) {
                    return;
                }
                let o = reach - d.norm();
                if o > 0.0 {
                    push(d, o, 0.5, lambda * radius[q]);
                }
            }
        });
        walls.grid.near(cp, |q| {
            let d = cp - walls.centre[q];
            let reach = rp + walls.radius[q];
            if clearly_apart(d, reach) {
                return;
            }
            let o = reach - d.norm();
            if o > 0.0 {
                push(d, o, 1.0, walls.radius[q]);
            }
        });
        worst[p] = w;
        max_rel = max_rel.max(w);
        if w > 0.0 {
            centre[p] = project_inside(walls.region, cp + disp, rp);
        }
    }
    max_rel
}

/// Whether two disks whose centres are `d` apart and whose radii sum to `reach` cannot overlap,
/// decided without the square root most pairs of a sweep would otherwise take: a margin of 1e-9
/// keeps the test on the safe side of the rounding, so the packing is the same bits as with
/// `reach - |d| <= 0` alone.
fn clearly_apart(d: P2, reach: f64) -> bool {
    d.norm_squared() > reach * reach * (1.0 + 1e-9)
}

/// Sweeps over which the radii grow from 70 % to full size.
const GROW_SWEEPS: usize = 1500;
/// Sweeps at full size before jammed particles start being removed.
const SETTLE_SWEEPS: usize = 4000;

fn fill_irregular(
    region: &Region,
    spec: &PackingSpec,
    lc: &[P2],
    lr: &[f64],
    stop: &dyn Fn() -> bool,
) -> Result<(Vec<P2>, Vec<f64>)> {
    if !(0.3..=0.9).contains(&spec.solid_fraction) {
        return Err(Error::invalid(
            "packing.solid_fraction",
            format!("must be in [0.3, 0.9], got {}", spec.solid_fraction),
        ));
    }
    let mut rng = SplitMix64::new(spec.seed);
    let lining_area: f64 =
        lc.iter().zip(lr).map(|(&c, &r)| region.disk_fraction_inside(c, r) * PI * r * r).sum();
    let target = spec.solid_fraction * region.area() - lining_area;
    let (rmin, rmax) = ((1.0 - spec.spread) * spec.d_ref / 2.0, (1.0 + spec.spread) * spec.d_ref / 2.0);
    let mut radius = Vec::new();
    let mut area = 0.0;
    while area < target {
        let r = rng.range(rmin, rmax);
        area += PI * r * r;
        radius.push(r);
    }
    // Larger disks first: they are the hardest to place late.
    radius.sort_by(|a, b| b.total_cmp(a));
    let (lo, hi) = region.bounding_box();
    let cell = 2.0 * lr.iter().copied().fold(rmax, f64::max);
    let lining_grid = Grid::new(lo, hi, cell, lc);
    let mut centre: Vec<P2> = Vec::with_capacity(radius.len());
    for &r in &radius {
        let mut p;
        loop {
            p = P2::new(rng.range(lo.x, hi.x), rng.range(lo.y, hi.y));
            if region.contains(p) && region.nearest_boundary(p).0 >= r * 0.5 {
                break;
            }
        }
        centre.push(project_inside(region, p, 0.5 * r));
    }
    let (grow, settle) = (GROW_SWEEPS, SETTLE_SWEEPS);
    let mut alive = vec![true; radius.len()];
    let mut worst = vec![0.0f64; radius.len()];
    let mut sweep = 0usize;
    let walls = Walls { region, centre: lc, radius: lr, grid: &lining_grid };
    let mut grid = Grid::new(lo, hi, cell, &centre);
    loop {
        let lambda = (0.7 + 0.3 * sweep as f64 / grow as f64).min(1.0);
        if sweep.is_multiple_of(8) {
            if stop() {
                return Err(Error::Stopped);
            }
            grid = Grid::new(lo, hi, cell, &centre);
        }
        let max_rel = relax_sweep(&walls, &grid, &mut centre, &radius, lambda, &alive, &mut worst);
        if lambda >= 1.0 && max_rel <= OVERLAP_TOLERANCE {
            break;
        }
        sweep += 1;
        if sweep >= grow + settle && (sweep - grow - settle).is_multiple_of(100) {
            // Jammed: drop the worst offender and let the others settle.
            let bad = (0..centre.len()).filter(|&i| alive[i]).max_by(|&a, &b| worst[a].total_cmp(&worst[b]));
            match bad {
                Some(bad) => alive[bad] = false,
                None => break,
            }
            if sweep > grow + settle + 100 * radius.len() {
                return Err(Error::invalid("packing", "irregular fill did not converge"));
            }
        }
    }
    let kept: Vec<usize> = (0..centre.len()).filter(|&i| alive[i]).collect();
    if std::env::var_os("BEMDEM_PACKING_DEBUG").is_some() {
        let bits = centre.iter().fold(0u64, |h, c| {
            (h ^ c.x.to_bits()).rotate_left(7) ^ c.y.to_bits().wrapping_mul(0x9e37_79b9_7f4a_7c15)
        });
        eprintln!(
            "fill: {} sweeps, {} of {} kept, centres' bits {bits:016x}",
            sweep,
            kept.len(),
            radius.len()
        );
    }
    let (mut centre, mut radius): (Vec<P2>, Vec<f64>) =
        (kept.iter().map(|&i| centre[i]).collect(), kept.iter().map(|&i| radius[i]).collect());
    // Removing jammed disks leaves holes; fill every hole that takes a disk of the
    // distribution with the advancing front, started from all the disks placed so far.
    let placed_c: Vec<P2> = lc.iter().chain(&centre).copied().collect();
    let placed_r: Vec<f64> = lr.iter().chain(&radius).copied().collect();
    let (hc, hr) = crate::front_fill::fill_front(region, &placed_c, &placed_r, (rmin, rmax), &mut rng, stop)?;
    if std::env::var_os("BEMDEM_PACKING_DEBUG").is_some() {
        eprintln!("fill: {} disks put in holes", hc.len());
    }
    centre.extend(hc);
    radius.extend(hr);
    patch_lining(region, lc, lr, &lining_grid, &mut centre, &mut radius, (rmin, rmax));
    Ok((centre, radius))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rod(length: f64, height: f64) -> Region {
        let v = vec![P2::new(0.0, 0.0), P2::new(length, 0.0), P2::new(length, height), P2::new(0.0, height)];
        let names = ["bottom", "end", "top", "fixed"].map(String::from).to_vec();
        Region { outer: Curve::polygon(v, names, "geometry").unwrap(), holes: vec![] }
    }

    fn annulus(r1: f64, r2: f64) -> Region {
        let o = P2::zeros();
        Region {
            outer: Curve::circle(o, r2, "interface", "g").unwrap(),
            holes: vec![Curve::circle(o, r1, "inner", "g").unwrap()],
        }
    }

    fn spec(kind: PackingKind, d_ref: f64, seed: u64) -> PackingSpec {
        PackingSpec {
            kind,
            d_ref,
            spread: 0.25,
            seed,
            solid_fraction: 0.84,
            fill: FillMethod::Relax,
            file: None,
        }
    }

    /// Largest overlap between any two disks, relative to the smaller radius (brute force).
    fn worst_overlap(p: &Packing) -> f64 {
        let mut worst = 0.0f64;
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                let o = p.radius[i] + p.radius[j] - (p.centre[i] - p.centre[j]).norm();
                worst = worst.max(o / p.radius[i].min(p.radius[j]));
            }
        }
        worst
    }

    /// Exact area fraction covered by disks inside `window` (a polygon region).
    fn fraction_in(p: &Packing, window: &Region) -> f64 {
        let covered: f64 = p
            .centre
            .iter()
            .zip(&p.radius)
            .map(|(&c, &r)| window.disk_fraction_inside(c, r) * PI * r * r)
            .sum();
        covered / window.area()
    }

    #[test]
    fn regular_rod_is_a_full_square_lattice_lined_on_its_edges() {
        let region = rod(2.0, 0.25);
        let p = generate(&region, &spec(PackingKind::Regular, 0.025, 1)).unwrap();
        assert_eq!(p.lining.len(), 2 * (80 + 10));
        assert_eq!(p.len(), 81 * 11);
        assert!(p.radius.iter().all(|&r| (r - 0.0125).abs() < 1e-15));
        let corners = p.alpha.iter().filter(|&&a| (a - 0.25).abs() < 1e-12).count();
        let edges = p.alpha.iter().filter(|&&a| (a - 0.5).abs() < 1e-12).count();
        let inner = p.alpha.iter().filter(|&&a| (a - 1.0).abs() < 1e-12).count();
        assert_eq!((corners, edges, inner), (4, 180 - 4, 79 * 9));
        // Sum of alpha-weighted disk areas is pi/4 of the rod: total mass = continuum mass.
        assert!((p.counted_area() - PI / 4.0 * 0.5).abs() < 1e-12);
        assert!(worst_overlap(&p) < 1e-9);
    }

    #[test]
    fn irregular_rod_is_dense_sized_and_free_of_overlaps() {
        let region = rod(1.0, 0.25);
        let d = 0.025;
        let p = generate(&region, &spec(PackingKind::Irregular, d, 3)).unwrap();
        let interior = &p.radius[p.lining.len()..];
        let in_distribution =
            interior.iter().filter(|&&r| r >= 0.75 * d / 2.0 && r <= 1.25 * d / 2.0).count();
        // Patch disks next to the lining may be down to half the smallest size.
        assert!(interior.iter().all(|&r| r >= 0.375 * d / 2.0 && r <= 1.25 * d / 2.0));
        assert!(
            in_distribution as f64 >= 0.99 * interior.len() as f64,
            "{in_distribution} of {}",
            interior.len()
        );
        assert!(worst_overlap(&p) <= OVERLAP_TOLERANCE * 1.0001, "overlap {}", worst_overlap(&p));
        for node in &p.lining {
            let c = p.centre[node.particle];
            assert!(region.nearest_boundary(c).0 < 1e-12, "lining particle off the boundary at {c:?}");
        }
        for &c in &p.centre[p.lining.len()..] {
            assert!(region.contains(c));
        }
        let inset = 2.0 * d;
        let window = rod_window(inset, 1.0 - inset, inset, 0.25 - inset);
        let phi = fraction_in(&p, &window);
        eprintln!(
            "irregular rod: {} particles, interior solid fraction {phi:.4}, whole {:.4}",
            p.len(),
            p.counted_area() / region.area()
        );
        assert!(phi >= 0.80, "interior solid fraction {phi}");
    }

    fn rod_window(x0: f64, x1: f64, y0: f64, y1: f64) -> Region {
        let v = vec![P2::new(x0, y0), P2::new(x1, y0), P2::new(x1, y1), P2::new(x0, y1)];
        Region { outer: Curve::polygon(v, vec!["w".into(); 4], "w").unwrap(), holes: vec![] }
    }

    #[test]
    fn irregular_annulus_is_dense_and_its_rings_are_lined() {
        let region = annulus(1.0, 2.0);
        let d = 0.1;
        let p = generate(&region, &spec(PackingKind::Irregular, d, 1)).unwrap();
        assert!(worst_overlap(&p) <= OVERLAP_TOLERANCE * 1.0001);
        let outer = p.lining_on("interface").count();
        let inner = p.lining_on("inner").count();
        assert_eq!(outer, (2.0 * PI * 2.0 / d).round() as usize);
        assert_eq!(inner, (2.0 * PI * 1.0 / d).round() as usize);
        // The first node of each ring sits at angle 0: probes A (1,0) and B (2,0) are nodes.
        assert!((p.centre[0] - P2::new(2.0, 0.0)).norm() < 1e-15);
        assert!((p.centre[outer] - P2::new(1.0, 0.0)).norm() < 1e-15);
        // Exact alpha on the rings: a little under and over one half by curvature.
        assert!(p.alpha[0] < 0.5 && p.alpha[0] > 0.49);
        assert!(p.alpha[outer] > 0.5 && p.alpha[outer] < 0.5 + p.radius[outer] / 1.0);
        let o = P2::zeros();
        let band = Region {
            outer: Curve::circle(o, 2.0 - 2.0 * d, "w", "w").unwrap(),
            holes: vec![Curve::circle(o, 1.0 + 2.0 * d, "w", "w").unwrap()],
        };
        let phi = fraction_in(&p, &band);
        eprintln!("irregular annulus: {} particles, interior solid fraction {phi:.4}", p.len());
        assert!(phi >= 0.80, "interior solid fraction {phi}");
    }

    #[test]
    fn both_irregular_fills_attach_the_lining_to_the_interior_without_overlaps() {
        let region = annulus(1.0, 2.0);
        for fill in [FillMethod::Relax, FillMethod::Front] {
            let p = generate(&region, &PackingSpec { fill, ..spec(PackingKind::Irregular, 0.2, 1) }).unwrap();
            assert!(worst_overlap(&p) <= OVERLAP_TOLERANCE, "{fill:?}: overlap {}", worst_overlap(&p));
            let n = p.lining.len();
            let attached = |i: usize| {
                (n..p.len()).any(|j| {
                    let gap = (p.centre[i] - p.centre[j]).norm() - p.radius[i] - p.radius[j];
                    gap < ATTACH_GAP * p.radius[i].min(p.radius[j])
                })
            };
            let loose: Vec<usize> = p.lining.iter().map(|l| l.particle).filter(|&i| !attached(i)).collect();
            assert!(loose.is_empty(), "{fill:?}: lining disks {loose:?} have no interior neighbour");
        }
    }

    #[test]
    fn same_seed_same_packing_other_seed_other_packing() {
        let region = rod(0.5, 0.25);
        let a = generate(&region, &spec(PackingKind::Irregular, 0.025, 9)).unwrap();
        let b = generate(&region, &spec(PackingKind::Irregular, 0.025, 9)).unwrap();
        let c = generate(&region, &spec(PackingKind::Irregular, 0.025, 10)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.centre, c.centre);
        // The lining does not depend on the seed: the interface (BEM nodes) stays put.
        assert_eq!(a.centre[..a.lining.len()], c.centre[..c.lining.len()]);
    }

    #[test]
    fn tributary_lengths_add_up_to_each_boundary() {
        let region = rod(2.0, 0.25);
        let p = generate(&region, &spec(PackingKind::Irregular, 0.03, 2)).unwrap();
        for (name, want) in [("end", 0.25), ("bottom", 2.0), ("top", 2.0), ("fixed", 0.25)] {
            let total: f64 = p
                .lining
                .iter()
                .flat_map(|n| &n.tributaries)
                .filter(|t| t.boundary == name)
                .map(|t| t.half_length)
                .sum();
            assert!((total - want).abs() < 1e-12, "{name}: {total}");
        }
        let end = p.lining_on("end").next().unwrap();
        let t = end.tributaries.iter().find(|t| t.boundary == "end").unwrap();
        assert!((t.inward_normal - P2::new(-1.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn oversized_d_ref_is_refused() {
        let e = generate(&rod(2.0, 0.25), &spec(PackingKind::Regular, 0.2, 1)).unwrap_err().to_string();
        assert!(e.starts_with("packing.d_ref:"), "{e}");
    }

    #[test]
    fn a_packing_rebuilt_from_its_disks_equals_the_generated_one() {
        // The cavity moved off the origin too: generate() fills it at the anchor.
        let spec = spec(PackingKind::Irregular, 0.3, 2);
        for shift in [P2::zeros(), P2::new(3.5, -1.25)] {
            let region = annulus(1.0, 2.0).translated(shift);
            let made = generate(&region, &spec).unwrap();
            let again =
                from_generated(&region, &spec, made.centre.clone(), made.radius.clone(), made.alpha.clone())
                    .unwrap();
            assert_eq!(made, again, "shift {shift:?}");
        }
        let region = annulus(1.0, 2.0);
        let e = from_generated(&region, &spec, vec![P2::zeros(); 3], vec![0.1; 3], vec![1.0; 3]).unwrap_err();
        assert!(e.to_string().contains("lining"), "{e}");
        assert_ne!(
            packing_key(&region, &spec),
            packing_key(&region, &PackingSpec { seed: 3, ..spec.clone() })
        );
        let file = PackingSpec { kind: PackingKind::File, ..spec.clone() };
        assert_eq!(packing_key(&region, &file), None);
    }
}

#[cfg(test)]
mod polygon_tests {
    use super::*;

    #[test]
    fn polygon_with_a_hole_is_packed_without_overlaps_and_with_exact_alpha() {
        let sq = |h: f64, c: P2| {
            vec![c + P2::new(-h, -h), c + P2::new(h, -h), c + P2::new(h, h), c + P2::new(-h, h)]
        };
        let outer = Curve::polygon(sq(0.5, P2::zeros()), vec!["outer".into(); 4], "g").unwrap();
        let hole = Curve::polygon(sq(0.15, P2::new(0.1, 0.0)), vec!["hole1".into(); 4], "g").unwrap();
        let region = Region { outer, holes: vec![hole] };
        let spec = PackingSpec {
            kind: PackingKind::Irregular,
            d_ref: 0.05,
            spread: 0.25,
            seed: 4,
            solid_fraction: 0.84,
            fill: FillMethod::Relax,
            file: None,
        };
        let p = generate(&region, &spec).unwrap();
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                let o = p.radius[i] + p.radius[j] - (p.centre[i] - p.centre[j]).norm();
                assert!(o <= OVERLAP_TOLERANCE * 1.0001 * p.radius[i].min(p.radius[j]), "overlap {i} {j}");
            }
        }
        // Corners of the outer square keep a quarter inside; the hole's corners three quarters.
        let quarter = p.alpha.iter().filter(|&&a| (a - 0.25).abs() < 1e-12).count();
        let three_quarters = p.alpha.iter().filter(|&&a| (a - 0.75).abs() < 1e-12).count();
        assert_eq!((quarter, three_quarters), (4, 4));
        assert_eq!(p.lining_on("hole1").count(), 4 * 6);
        assert!(p.centre[p.lining.len()..].iter().all(|&c| region.contains(c)));
    }
}
