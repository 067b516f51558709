//! Contact detection: a cell list builds a Verlet list of near pairs (gap below a skin), rebuilt
//! only when some particle has moved more than half the skin since the last build.

use crate::V2;

/// Near pairs (i < j, gap < skin), sorted, with the positions they were found at.
#[derive(Debug, Clone, Default)]
pub struct VerletList {
    /// Pairs (i, j), i < j, sorted.
    pub pairs: Vec<(u32, u32)>,
    /// Positions at the last build.
    anchor: Vec<V2>,
    /// Skin distance, m.
    pub skin: f64,
}

impl VerletList {
    /// An empty list that is stale at once.
    pub fn empty(skin: f64) -> Self {
        Self { pairs: vec![], anchor: vec![], skin }
    }

    /// Builds the list for `x`, `radius` with `skin`.
    pub fn build(x: &[V2], radius: &[f64], skin: f64) -> Self {
        Self { pairs: near_pairs(x, radius, skin), anchor: x.to_vec(), skin }
    }

    /// Whether a particle now at `x`, at `anchor` when the list was built, moved more than
    /// skin/2 since.
    pub fn moved_too_far(&self, x: V2, anchor: V2) -> bool {
        (x - anchor).norm_squared() > 0.25 * self.skin * self.skin
    }

    /// Positions at the last build.
    pub fn anchor(&self) -> &[V2] {
        &self.anchor
    }
}

/// Most cells of the contact grid.
const MAX_CELLS: usize = 1 << 22;
/// Most cells along one side.
const MAX_SIDE: usize = 1 << 16;

/// All pairs i < j with |x_i - x_j| < r_i + r_j + skin, sorted, by a cell list of cell size
/// 2 r_max + skin (larger when the particles spread over more than `MAX_CELLS` cells).
pub fn near_pairs(x: &[V2], radius: &[f64], skin: f64) -> Vec<(u32, u32)> {
    let n = x.len();
    if n < 2 {
        return vec![];
    }
    let rmax = radius.iter().copied().fold(0.0, f64::max);
    // Only finite positions span the grid; a diverged particle (the runner stops the run on
    // the next check) must not make the grid overflow. At most MAX_CELLS cells: a run whose
    // particles fly far apart gets larger cells, not an allocation failure.
    let finite = x.iter().filter(|p| p.x.is_finite() && p.y.is_finite());
    let lo = finite.clone().fold(V2::repeat(f64::INFINITY), |m, p| m.inf(p));
    let hi = finite.fold(V2::repeat(f64::NEG_INFINITY), |m, p| m.sup(p));
    let (lo, hi) = if lo.x <= hi.x { (lo, hi) } else { (V2::zeros(), V2::zeros()) };
    let area_cell = ((hi.x - lo.x) * (hi.y - lo.y) / MAX_CELLS as f64).sqrt();
    let cell = (2.0 * rmax + skin).max(area_cell).max((hi.x - lo.x).max(hi.y - lo.y) / MAX_SIDE as f64);
    let nx = (((hi.x - lo.x) / cell).floor() as usize + 1).clamp(1, MAX_SIDE + 1);
    let ny = (((hi.y - lo.y) / cell).floor() as usize + 1).clamp(1, MAX_SIDE + 1);
    let key = |p: &V2| {
        let ix = (((p.x - lo.x) / cell) as usize).min(nx - 1);
        let iy = (((p.y - lo.y) / cell) as usize).min(ny - 1);
        (ix, iy)
    };
    let mut start = vec![0u32; nx * ny + 1];
    let keys: Vec<(usize, usize)> = x.iter().map(key).collect();
    for &(ix, iy) in &keys {
        start[iy * nx + ix + 1] += 1;
    }
    for k in 0..nx * ny {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut items = vec![0u32; n];
    for (i, &(ix, iy)) in keys.iter().enumerate() {
        let k = iy * nx + ix;
        items[fill[k] as usize] = i as u32;
        fill[k] += 1;
    }
    let mut pairs = Vec::new();
    for (i, &(ix, iy)) in keys.iter().enumerate() {
        for cy in iy.saturating_sub(1)..=(iy + 1).min(ny - 1) {
            for cx in ix.saturating_sub(1)..=(ix + 1).min(nx - 1) {
                let k = cy * nx + cx;
                for &j in &items[start[k] as usize..start[k + 1] as usize] {
                    let j = j as usize;
                    if j > i && (x[i] - x[j]).norm() < radius[i] + radius[j] + skin {
                        pairs.push((i as u32, j as u32));
                    }
                }
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;
    use bemdem_model::rng::SplitMix64;

    #[test]
    fn cell_list_finds_exactly_the_brute_force_pairs() {
        let mut g = SplitMix64::new(5);
        let x: Vec<V2> = (0..600).map(|_| V2::new(g.range(0.0, 3.0), g.range(-1.0, 0.5))).collect();
        let r: Vec<f64> = (0..600).map(|_| g.range(0.02, 0.06)).collect();
        let skin = 0.01;
        let mut brute = vec![];
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                if (x[i] - x[j]).norm() < r[i] + r[j] + skin {
                    brute.push((i as u32, j as u32));
                }
            }
        }
        assert!(!brute.is_empty());
        assert_eq!(near_pairs(&x, &r, skin), brute);
    }
}
