//! Verlet neighbour list with a skin, built in O(N) from a cell list.
//!
//! Cells are laid out in reduced (lattice) coordinates `s = h^-1 x`, in which
//! the Lees-Edwards box is an ordinary periodic unit cube. A pair closer than
//! `r_c` in real space has `|ds_y| <= r_c / L` and
//! `|ds_x| <= (1 + |gamma|) r_c / L` (gamma reduced to [-1/2, 1/2)), so cells
//! that wide along each axis make the 3^D neighbouring cells sufficient.
//! When fewer than 3 cells fit along an axis the list falls back to the
//! all-pairs loop, which is exact and fast for the small systems concerned.
//!
//! Safety of reuse: the list is rebuilt whenever the box (side or strain)
//! differs from the one it was built for, or when some particle has moved more
//! than half the skin since the build. Between rebuilds, every pair within
//! `r_c` is then guaranteed to be in the list.

use super::{SimBox, Vector};

/// Settings of the neighbour list.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeighborParams {
    /// Skin added to the interaction range (units of sigma_s). Default 0.3:
    /// near a minimum particles barely move, so the list is rarely rebuilt
    /// within a minimization, while the list stays short (the usual 0.2-0.4
    /// range of MD codes).
    pub skin: f64,
}

impl Default for NeighborParams {
    fn default() -> Self {
        Self { skin: 0.3 }
    }
}

/// Candidate interacting pairs `(i, j)`, `i < j`, within `r_c + skin`.
#[derive(Clone, Debug)]
pub struct NeighborList<const D: usize> {
    params: NeighborParams,
    /// Interaction range: the largest pair diameter.
    cutoff: f64,
    pairs: Vec<[u32; 2]>,
    built_box: Option<SimBox<D>>,
    built_positions: Vec<Vector<D>>,
    rebuilds: u64,
}

impl<const D: usize> NeighborList<D> {
    /// An empty list for interaction range `cutoff` (the largest `sigma_ij`).
    #[must_use]
    pub fn new(cutoff: f64, params: NeighborParams) -> Self {
        Self {
            params,
            cutoff,
            pairs: Vec::new(),
            built_box: None,
            built_positions: Vec::new(),
            rebuilds: 0,
        }
    }

    /// The candidate pairs, `i < j`, sorted by `i`.
    #[must_use]
    pub fn pairs(&self) -> &[[u32; 2]] {
        &self.pairs
    }

    /// Number of rebuilds so far.
    #[must_use]
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Forces a rebuild at the next [`update`](Self::update).
    pub fn invalidate(&mut self) {
        self.built_box = None;
    }

    /// Rebuilds the list if needed; returns whether it did.
    pub fn update(&mut self, positions: &[Vector<D>], sim_box: &SimBox<D>) -> bool {
        if self.is_valid(positions, sim_box) {
            return false;
        }
        self.build(positions, sim_box);
        // Canonical order: a list built from other positions (within the
        // skin) then sums the same forces in the same order, bit for bit
        // (pairs beyond the cutoff add exact zeros), so a state read back
        // from a recording continues exactly as the run that recorded it.
        self.pairs.sort_unstable();
        true
    }

    fn is_valid(&self, positions: &[Vector<D>], sim_box: &SimBox<D>) -> bool {
        let Some(b) = self.built_box else {
            return false;
        };
        if b != *sim_box || positions.len() != self.built_positions.len() {
            return false;
        }
        let limit_sq = 0.25 * self.params.skin * self.params.skin;
        positions
            .iter()
            .zip(&self.built_positions)
            // Positions are unwrapped and the box is the build's: the plain
            // difference is the displacement.
            .all(|(x, x0)| (x - x0).norm_squared() < limit_sq)
    }

    fn build(&mut self, positions: &[Vector<D>], sim_box: &SimBox<D>) {
        self.rebuilds += 1;
        self.pairs.clear();
        self.built_box = Some(*sim_box);
        self.built_positions.clear();
        self.built_positions.extend_from_slice(positions);
        let range = self.cutoff + self.params.skin;
        let range_sq = range * range;
        let l = sim_box.box_len;
        let mut ncell = [1usize; D];
        for (a, n) in ncell.iter_mut().enumerate() {
            let width = if a == 0 {
                (1.0 + sim_box.reduced_strain().abs()) * range
            } else {
                range
            };
            *n = (l / width).floor() as usize;
        }
        let n = positions.len();
        if ncell.iter().any(|&c| c < 3) {
            for i in 0..n {
                for j in (i + 1)..n {
                    if sim_box
                        .min_image(positions[i] - positions[j])
                        .norm_squared()
                        < range_sq
                    {
                        self.pairs.push([i as u32, j as u32]);
                    }
                }
            }
            return;
        }
        // Bin particles by reduced coordinates (counting sort into cells).
        let total: usize = ncell.iter().product();
        let cell_of = |x: &Vector<D>| -> [usize; D] {
            let s = sim_box.reduced(x);
            let mut c = [0usize; D];
            for a in 0..D {
                c[a] = ((s[a] * ncell[a] as f64) as usize).min(ncell[a] - 1);
            }
            c
        };
        let flat = |c: &[usize; D]| -> usize {
            let mut k = 0;
            for a in (0..D).rev() {
                k = k * ncell[a] + c[a];
            }
            k
        };
        let cells: Vec<[usize; D]> = positions.iter().map(cell_of).collect();
        let mut start = vec![0usize; total + 1];
        for c in &cells {
            start[flat(c) + 1] += 1;
        }
        for k in 0..total {
            start[k + 1] += start[k];
        }
        let mut fill = start.clone();
        let mut members = vec![0u32; n];
        for (i, c) in cells.iter().enumerate() {
            let k = flat(c);
            members[fill[k]] = i as u32;
            fill[k] += 1;
        }
        // Visit the 3^D neighbouring cells of each particle's cell.
        let offsets: Vec<[isize; D]> = (0..3usize.pow(D as u32))
            .map(|mut m| {
                let mut o = [0isize; D];
                for oa in o.iter_mut() {
                    *oa = (m % 3) as isize - 1;
                    m /= 3;
                }
                o
            })
            .collect();
        for (i, ci) in cells.iter().enumerate() {
            for o in &offsets {
                let mut c = [0usize; D];
                for a in 0..D {
                    c[a] = (ci[a] as isize + o[a]).rem_euclid(ncell[a] as isize) as usize;
                }
                let k = flat(&c);
                for &j in &members[start[k]..start[k + 1]] {
                    let j = j as usize;
                    if j > i
                        && sim_box
                            .min_image(positions[i] - positions[j])
                            .norm_squared()
                            < range_sq
                    {
                        self.pairs.push([i as u32, j as u32]);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn brute<const D: usize>(x: &[Vector<D>], b: &SimBox<D>, range: f64) -> Vec<[u32; 2]> {
        let mut v = Vec::new();
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                if b.min_image(x[i] - x[j]).norm() < range {
                    v.push([i as u32, j as u32]);
                }
            }
        }
        v
    }

    fn check<const D: usize>(n: usize, l: f64, strain: f64, seed: u64) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let b = SimBox::<D> { box_len: l, strain };
        let x: Vec<Vector<D>> = (0..n)
            .map(|_| Vector::<D>::from_fn(|_, _| rng.random_range(-l..2.0 * l)))
            .collect();
        let mut nl = NeighborList::<D>::new(1.4, NeighborParams::default());
        assert!(nl.update(&x, &b));
        let mut got = nl.pairs().to_vec();
        got.sort_unstable();
        assert_eq!(got, brute(&x, &b, 1.7), "D={D} n={n} L={l} strain={strain}");
        // No rebuild without motion; a rebuild after a strain change.
        assert!(!nl.update(&x, &b));
        assert!(nl.update(
            &x,
            &SimBox {
                box_len: l,
                strain: strain + 1e-12
            }
        ));
    }

    #[test]
    fn cell_list_equals_all_pairs_2d_and_3d_under_shear() {
        for (k, &g) in [0.0, 0.3, -0.5, 0.77, 2.4].iter().enumerate() {
            check::<2>(400, 20.0, g, k as u64);
            check::<2>(30, 4.0, g, k as u64);
            check::<3>(300, 9.0, g, k as u64);
        }
    }
}
