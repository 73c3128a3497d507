//! A packing: positions, diameters and the box they live in.

use rand::{Rng, RngExt};

use super::{SimBox, Vector, sphere_volume};

/// Particle positions (unwrapped; the minimum image is applied to every pair
/// separation), per-particle diameters and the box.
#[derive(Clone, Debug, PartialEq)]
pub struct Packing<const D: usize> {
    /// Positions `x_i` (units of sigma_s).
    pub positions: Vec<Vector<D>>,
    /// Diameters `sigma_i` (units of sigma_s).
    pub diameters: Vec<f64>,
    /// The periodic Lees-Edwards box.
    pub sim_box: SimBox<D>,
}

/// Diameters of the bidisperse mixture: the first half small (1), the second
/// half large (`size_ratio`, 1.4 by default in the protocol).
#[must_use]
pub fn bidisperse_diameters(n: usize, size_ratio: f64) -> Vec<f64> {
    (0..n)
        .map(|i| if i < n / 2 { 1.0 } else { size_ratio })
        .collect()
}

impl<const D: usize> Packing<D> {
    /// Number of particles.
    #[must_use]
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no particles.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Total particle volume `sum_i v(sigma_i)`.
    #[must_use]
    pub fn particle_volume(&self) -> f64 {
        self.diameters.iter().map(|&s| sphere_volume::<D>(s)).sum()
    }

    /// Packing fraction `phi = sum_i v(sigma_i) / L^D`.
    #[must_use]
    pub fn phi(&self) -> f64 {
        self.particle_volume() / self.sim_box.volume()
    }

    /// The largest pair diameter `max sigma_ij` (the interaction range).
    #[must_use]
    pub fn max_diameter(&self) -> f64 {
        self.diameters.iter().copied().fold(0.0, f64::max)
    }

    /// Uniformly random positions (seeded) in a box sized for packing
    /// fraction `phi`, particles at rest.
    pub fn random(diameters: Vec<f64>, phi: f64, rng: &mut impl Rng) -> Self {
        let vol: f64 = diameters.iter().map(|&s| sphere_volume::<D>(s)).sum();
        let box_len = (vol / phi).powf(1.0 / D as f64);
        let positions = (0..diameters.len())
            .map(|_| Vector::<D>::from_fn(|_, _| rng.random::<f64>() * box_len))
            .collect();
        Self {
            positions,
            diameters,
            sim_box: SimBox::new(box_len),
        }
    }

    /// Affinely rescales box and positions to packing fraction `phi`.
    pub fn scale_to_phi(&mut self, phi: f64) {
        let new_len = (self.particle_volume() / phi).powf(1.0 / D as f64);
        let s = new_len / self.sim_box.box_len;
        for x in &mut self.positions {
            *x *= s;
        }
        self.sim_box.box_len = new_len;
    }

    /// Affine simple shear by `dgamma`: `x_i += dgamma * y_i`, `gamma += dgamma`.
    pub fn shear_by(&mut self, dgamma: f64) {
        for x in &mut self.positions {
            x[0] += dgamma * x[1];
        }
        self.sim_box.strain += dgamma;
    }

    /// Positions mapped into the primary cell (for output and display).
    #[must_use]
    pub fn wrapped_positions(&self) -> Vec<Vector<D>> {
        self.positions
            .iter()
            .map(|x| self.sim_box.wrap(*x))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn phi_and_rescaling() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut p = Packing::<2>::random(bidisperse_diameters(32, 1.4), 0.005, &mut rng);
        assert!((p.phi() - 0.005).abs() < 1e-15);
        p.scale_to_phi(0.8);
        assert!((p.phi() - 0.8).abs() < 1e-14);
        let p3 = Packing::<3>::random(bidisperse_diameters(16, 1.4), 0.3, &mut rng);
        let v = 8.0 * std::f64::consts::PI / 6.0 * (1.0 + 1.4f64.powi(3));
        assert!((p3.sim_box.volume() - v / 0.3).abs() < 1e-12);
    }
}
