//! Energy and forces of a packing: the hot kernel of every minimization.

use super::{PairTerms, PowerLaw};
use crate::space::{NeighborList, NeighborParams, Packing, Vector};

/// Scales of the pair forces over the overlapping pairs (all zero without).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ForceScales {
    /// Largest pair stiffness `max U''`.
    pub k_max: f64,
    /// Largest pair force `max |U'|`.
    pub f_max: f64,
    /// Mean pair force `<|U'|>`.
    pub f_mean: f64,
    /// Number of overlapping pairs.
    pub contacts: usize,
}

/// The potential together with the neighbour list it is evaluated on.
#[derive(Clone, Debug)]
pub struct ForceField<const D: usize> {
    potential: PowerLaw,
    neighbors: NeighborList<D>,
}

impl<const D: usize> ForceField<D> {
    /// A force field for `potential` with interaction range `cutoff` (the
    /// largest pair diameter of the packing).
    #[must_use]
    pub fn new(potential: PowerLaw, cutoff: f64, params: NeighborParams) -> Self {
        Self {
            potential,
            neighbors: NeighborList::new(cutoff, params),
        }
    }

    /// The pair potential.
    #[must_use]
    pub fn potential(&self) -> &PowerLaw {
        &self.potential
    }

    /// Replaces the potential (the alpha switch of PHYSICS.md 5.6).
    pub fn set_potential(&mut self, potential: PowerLaw) {
        self.potential = potential;
    }

    /// Brings the neighbour list up to date for `packing`.
    pub fn refresh(&mut self, packing: &Packing<D>) {
        self.neighbors.update(&packing.positions, &packing.sim_box);
    }

    /// Candidate pairs of the current neighbour list.
    #[must_use]
    pub fn pairs(&self) -> &[[u32; 2]] {
        self.neighbors.pairs()
    }

    /// Number of neighbour-list rebuilds so far.
    #[must_use]
    pub fn rebuilds(&self) -> u64 {
        self.neighbors.rebuilds()
    }

    /// Total potential energy `U = sum_{i<j} U(r_ij)`.
    #[must_use]
    pub fn energy(&mut self, packing: &Packing<D>) -> f64 {
        let mut u = 0.0;
        self.for_each_overlap(packing, |_, _, _, t| u += t.energy);
        u
    }

    /// Calls `f(i, j, r, terms)` for every overlapping pair `i < j` of the
    /// neighbour list, in its order (the list is refreshed first).
    fn for_each_overlap(
        &mut self,
        packing: &Packing<D>,
        mut f: impl FnMut(usize, usize, f64, PairTerms),
    ) {
        self.refresh(packing);
        let b = &packing.sim_box;
        for &[i, j] in self.neighbors.pairs() {
            let (i, j) = (i as usize, j as usize);
            let d = b.min_image(packing.positions[i] - packing.positions[j]);
            let sigma = 0.5 * (packing.diameters[i] + packing.diameters[j]);
            let r2 = d.norm_squared();
            if r2 < sigma * sigma {
                let r = r2.sqrt();
                f(i, j, r, self.potential.pair(r, sigma));
            }
        }
    }

    /// The largest pair stiffness `max U''` and pair force `max |U'|` over
    /// overlapping pairs (zeros without contacts): the scales of the
    /// floating-point error of the forces.
    #[must_use]
    pub fn stiffness_scale(&mut self, packing: &Packing<D>) -> (f64, f64) {
        let s = self.force_scales(packing);
        (s.k_max, s.f_max)
    }

    /// The force scales of the overlapping pairs in one pass: largest
    /// stiffness and force, mean force, count (see [`ForceScales`]).
    #[must_use]
    pub fn force_scales(&mut self, packing: &Packing<D>) -> ForceScales {
        let mut s = ForceScales::default();
        let mut sum = 0.0;
        self.for_each_overlap(packing, |_, _, _, t| {
            s.k_max = s.k_max.max(t.d2u);
            s.f_max = s.f_max.max(-t.du);
            sum += -t.du;
            s.contacts += 1;
        });
        if s.contacts > 0 {
            s.f_mean = sum / s.contacts as f64;
        }
        s
    }

    /// Gershgorin's bound on the largest eigenvalue of the Hessian: twice
    /// the largest sum, over one particle's overlapping pairs, of the pair
    /// block's norm `max(|U''|, |U'| / r)` (radial and transverse
    /// stiffness). Zero without contacts.
    #[must_use]
    pub fn hessian_row_bound(&mut self, packing: &Packing<D>) -> f64 {
        let mut rows = vec![0.0f64; packing.len()];
        self.for_each_overlap(packing, |i, j, r, t| {
            let k = t.d2u.abs().max(t.du.abs() / r);
            rows[i] += k;
            rows[j] += k;
        });
        2.0 * rows.into_iter().fold(0.0, f64::max)
    }

    /// Forces `f_i = -dU/dx_i` into `forces` (overwritten); returns `U`.
    pub fn energy_forces(&mut self, packing: &Packing<D>, forces: &mut [Vector<D>]) -> f64 {
        self.refresh(packing);
        for f in forces.iter_mut() {
            *f = Vector::<D>::zeros();
        }
        let b = &packing.sim_box;
        let x = &packing.positions;
        let s = &packing.diameters;
        let pot = self.potential;
        let mut u = 0.0;
        for &[i, j] in self.neighbors.pairs() {
            let (i, j) = (i as usize, j as usize);
            let d = b.min_image(x[i] - x[j]);
            let sigma = 0.5 * (s[i] + s[j]);
            // Branch free: pairs apart get delta = 0 and add exact zeros. The
            // overlap test mispredicts for a third of the pairs and was the
            // largest cost at large N (benches/kernels.rs).
            let r = d.norm();
            let delta = (1.0 - r / sigma).max(0.0);
            let p1 = pot.pow_am1(delta);
            u += delta * p1 / pot.alpha();
            // f_ij = -U'(r) r_ij / r = (delta^(alpha-1) / sigma) r_ij / r.
            let fij = d * (p1 / (sigma * r));
            forces[i] += fij;
            forces[j] -= fij;
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::space::{SimBox, bidisperse_diameters};
    use rand::SeedableRng;

    fn dense_packing<const D: usize>(n: usize, phi: f64, strain: f64, seed: u64) -> Packing<D> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut p = Packing::<D>::random(bidisperse_diameters(n, 1.4), phi, &mut rng);
        p.sim_box.strain = strain;
        p
    }

    fn check_forces<const D: usize>(alpha: f64) {
        let mut p = dense_packing::<D>(24, 0.9, 0.13, 3);
        let mut ff = ForceField::<D>::new(
            PowerLaw::new(alpha).expect("valid"),
            1.4,
            NeighborParams::default(),
        );
        let mut f = vec![Vector::<D>::zeros(); p.len()];
        let u0 = ff.energy_forces(&p, &mut f);
        assert!(u0 > 0.0);
        let h = 1e-6;
        for i in [0, 5, 17, 23] {
            for a in 0..D {
                let x0 = p.positions[i][a];
                p.positions[i][a] = x0 + h;
                let up = ff.energy(&p);
                p.positions[i][a] = x0 - h;
                let um = ff.energy(&p);
                p.positions[i][a] = x0;
                let fd = -(up - um) / (2.0 * h);
                assert!(
                    (fd - f[i][a]).abs() < 1e-7,
                    "D={D} alpha={alpha} i={i} a={a}: {fd} vs {}",
                    f[i][a]
                );
            }
        }
        // Newton's third law: the total force vanishes.
        let total: Vector<D> = f.iter().sum();
        assert!(total.norm() < 1e-12);
    }

    #[test]
    fn force_is_minus_gradient_of_energy() {
        for alpha in [2.0, 2.5, 3.0] {
            check_forces::<2>(alpha);
            check_forces::<3>(alpha);
        }
    }

    #[test]
    fn energy_is_translation_invariant_and_sheared_box_consistent() {
        let mut p = dense_packing::<2>(40, 0.95, 0.3, 9);
        let mut ff = ForceField::<2>::new(
            PowerLaw::new(2.0).expect("valid"),
            1.4,
            NeighborParams::default(),
        );
        let u0 = ff.energy(&p);
        for x in &mut p.positions {
            *x += Vector::<2>::new(0.37, -1.91);
        }
        assert!((ff.energy(&p) - u0).abs() < 1e-12 * u0);
        // A strain of 1 is the same periodic system as a strain of 0.
        p.sim_box = SimBox {
            box_len: p.sim_box.box_len,
            strain: 1.3,
        };
        let u13 = ff.energy(&p);
        p.sim_box.strain = 0.3;
        assert!((ff.energy(&p) - u13).abs() < 1e-12 * u13);
    }
}
