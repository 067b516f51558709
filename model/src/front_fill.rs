//! Advancing-front fill of an irregular pack (in the spirit of Feng, Han and Owen 2003, "An
//! advancing front packing of polygons, ellipses and spheres"): the front starts at the
//! lining; every new disk is placed touching two disks already placed, inside the region and
//! clear of every other disk. Candidate pairs are the disks close enough for a fill disk to
//! touch both; they are tried first in, first out (each new disk adds its own), so the pack
//! grows in layers from every boundary inwards.
//!
//! Unlike a random fill relaxed towards a target density, every disk is in contact with at
//! least two others from the start and the lining is bonded to the interior like any other
//! disk: the bonded network has no rattlers and no soft boundary layer, which is what makes
//! the DEM's elastic response close to the continuum's after calibrating a single f_E.

use crate::Result;
use crate::geometry::{P2, Region};
use crate::rng::SplitMix64;
use std::collections::{HashMap, VecDeque};

/// Disks placed so far, with a hash grid for neighbour queries.
struct Disks {
    centre: Vec<P2>,
    radius: Vec<f64>,
    cell: f64,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

impl Disks {
    fn key(&self, p: P2) -> (i64, i64) {
        ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64)
    }

    fn push(&mut self, c: P2, r: f64) -> usize {
        let k = self.centre.len();
        self.centre.push(c);
        self.radius.push(r);
        let key = self.key(c);
        self.cells.entry(key).or_default().push(k);
        k
    }

    /// Calls `f` with every disk whose cell is next to that of `p`.
    fn near(&self, p: P2, mut f: impl FnMut(usize)) {
        let (x, y) = self.key(p);
        for dy in -1..=1 {
            for dx in -1..=1 {
                if let Some(v) = self.cells.get(&(x + dx, y + dy)) {
                    v.iter().for_each(|&k| f(k));
                }
            }
        }
    }

    /// Whether a disk (c, r) overlaps none of the disks, apart from `skip`.
    fn clear(&self, c: P2, r: f64, skip: [usize; 2]) -> bool {
        let mut ok = true;
        self.near(c, |k| {
            if ok && !skip.contains(&k) && (c - self.centre[k]).norm() < (r + self.radius[k]) * (1.0 - 1e-9) {
                ok = false;
            }
        });
        ok
    }
}

/// The centres of the disks of radius r touching both a and b.
fn touching_both(d: &Disks, a: usize, b: usize, r: f64) -> Option<[P2; 2]> {
    let (ca, cb) = (d.centre[a], d.centre[b]);
    let (ra, rb) = (d.radius[a] + r, d.radius[b] + r);
    let v = cb - ca;
    let dist = v.norm();
    if dist <= 0.0 || dist > ra + rb {
        return None;
    }
    let x = (ra * ra - rb * rb + dist * dist) / (2.0 * dist);
    let h2 = ra * ra - x * x;
    if h2 < 0.0 {
        return None;
    }
    let (e, n) = (v / dist, P2::new(-v.y, v.x) / dist);
    let h = h2.sqrt();
    Some([ca + e * x + n * h, ca + e * x - n * h])
}

/// Fills `region` around the disks already placed (`lc`, `lr`: the lining, whose neighbours
/// touch, and whatever else is fixed) with disks of radii uniform in [rmin, rmax]. Returns
/// the new disks' centres and radii.
pub(crate) fn fill_front(
    region: &Region,
    lc: &[P2],
    lr: &[f64],
    (rmin, rmax): (f64, f64),
    rng: &mut SplitMix64,
    stop: &dyn Fn() -> bool,
) -> Result<(Vec<P2>, Vec<f64>)> {
    let largest = lr.iter().copied().fold(rmax, f64::max);
    let mut d = Disks { centre: vec![], radius: vec![], cell: 2.0 * largest, cells: HashMap::new() };
    for (&c, &r) in lc.iter().zip(lr) {
        d.push(c, r);
    }
    let n_lining = lc.len();
    // Candidate pairs: any two disks close enough for a fill disk to touch both.
    let reach = 2.0 * rmax;
    let mut front: VecDeque<(usize, usize)> = VecDeque::new();
    let pairs_of = |d: &Disks, a: usize, only_later: bool| {
        let mut partners = vec![];
        d.near(d.centre[a], |b| {
            if b != a
                && (!only_later || b > a)
                && (d.centre[a] - d.centre[b]).norm() <= d.radius[a] + d.radius[b] + reach
            {
                partners.push(b);
            }
        });
        partners.sort_unstable();
        partners.into_iter().map(move |b| (a, b))
    };
    for a in 0..n_lining {
        front.extend(pairs_of(&d, a, true));
    }
    let fits = |d: &Disks, c: P2, r: f64, skip: [usize; 2]| {
        region.contains(c) && region.nearest_boundary(c).0 >= r * (1.0 - 1e-9) && d.clear(c, r, skip)
    };
    let mut popped = 0usize;
    while let Some((a, b)) = front.pop_front() {
        popped += 1;
        if popped.is_multiple_of(4096) && stop() {
            return Err(crate::Error::Stopped);
        }
        let drawn = rng.range(rmin, rmax);
        let mut placed = None;
        'sizes: for r in [drawn, rmin] {
            if let Some(cands) = touching_both(&d, a, b, r) {
                for c in cands {
                    if fits(&d, c, r, [a, b]) {
                        placed = Some((c, r));
                        break 'sizes;
                    }
                }
            }
        }
        if let Some((c, r)) = placed {
            let k = d.push(c, r);
            front.extend(pairs_of(&d, k, false));
        }
    }
    Ok((d.centre.split_off(n_lining), d.radius.split_off(n_lining)))
}
