//! Observables of a packing: contacts, rattlers, energy, virial stress,
//! pressure and shear stress (PHYSICS.md 2).

use nalgebra::SMatrix;

use super::{Contact, ContactNetwork, ForceField, find_contacts, isostatic_count, rattlers};
use crate::space::Packing;

/// Everything PHYSICS.md 2 defines for one packing.
#[derive(Clone, Debug)]
pub struct Observables<const D: usize> {
    /// All overlapping pairs, sorted.
    pub contacts: Vec<Contact<D>>,
    /// Rattler mask (iterative removal).
    pub rattler: Vec<bool>,
    /// Indices into `contacts` of backbone contacts (both ends non-rattlers).
    pub backbone: Vec<usize>,
    /// `N'`: number of non-rattlers.
    pub n_nonrattlers: usize,
    /// `N_c`: contacts among non-rattlers.
    pub n_contacts: usize,
    /// `N_c^0 = d N' - d + 1`.
    pub n_isostatic: usize,
    /// Total potential energy (all pairs).
    pub energy: f64,
    /// Virial stress `S_ab = L^-d sum_{i<j} f_ij,a r_ij,b` over backbone
    /// contacts (positive in compression).
    pub stress: SMatrix<f64, D, D>,
    /// `P = tr(S) / d`.
    pub pressure: f64,
    /// `Sigma = -S_xy = L^-d dU/dgamma`.
    pub shear_stress: f64,
    /// Box length `L` (the unit of [`Self::rattler_overlap_ulps`]).
    pub box_len: f64,
}

impl<const D: usize> Observables<D> {
    /// Measures a packing.
    #[must_use]
    pub fn measure(packing: &Packing<D>, field: &mut ForceField<D>) -> Self {
        let contacts = find_contacts(packing, field);
        let rattler = rattlers::<D>(packing.len(), &contacts);
        let backbone: Vec<usize> = (0..contacts.len())
            .filter(|&k| !rattler[contacts[k].i] && !rattler[contacts[k].j])
            .collect();
        let n_nonrattlers = rattler.iter().filter(|&&r| !r).count();
        let mut stress = SMatrix::<f64, D, D>::zeros();
        for &k in &backbone {
            let c = &contacts[k];
            let f = c.rij * (-c.terms.du / c.r);
            stress += f * c.rij.transpose();
        }
        stress /= packing.sim_box.volume();
        let energy = contacts.iter().fold(0.0, |u, c| u + c.terms.energy);
        Self {
            n_contacts: backbone.len(),
            n_isostatic: isostatic_count(D, n_nonrattlers),
            pressure: stress.trace() / D as f64,
            shear_stress: -stress[(0, 1)],
            box_len: packing.sim_box.box_len,
            contacts,
            rattler,
            backbone,
            n_nonrattlers,
            energy,
            stress,
        }
    }

    /// `N_c - N_c^0`.
    #[must_use]
    pub fn excess_contacts(&self) -> i64 {
        self.n_contacts as i64 - self.n_isostatic as i64
    }

    /// The backbone contact network (sorted pairs).
    #[must_use]
    pub fn network(&self) -> ContactNetwork {
        self.backbone
            .iter()
            .map(|&k| (self.contacts[k].i as u32, self.contacts[k].j as u32))
            .collect()
    }

    /// The largest overlap of a contact that involves a rattler, in units of
    /// `eps_mach L` (0 when no rattler touches anything). A rattler carries no
    /// force: above [`super::ROUNDING_OVERLAP_ULPS`] the particle still
    /// presses on its neighbours, and the state is not balanced.
    #[must_use]
    pub fn rattler_overlap_ulps(&self) -> f64 {
        self.contacts
            .iter()
            .filter(|c| self.rattler[c.i] || self.rattler[c.j])
            .fold(0.0f64, |m, c| m.max(c.overlap_in(self.box_len)))
    }

    /// Whether a rattler presses on a neighbour
    /// ([`Self::rattler_overlap_ulps`] above the rounding level).
    #[must_use]
    pub fn rattler_pressing(&self) -> bool {
        self.rattler_overlap_ulps() > super::ROUNDING_OVERLAP_ULPS
    }

    /// Indices of rattlers.
    #[must_use]
    pub fn rattler_indices(&self) -> Vec<u32> {
        (0..self.rattler.len())
            .filter(|&k| self.rattler[k])
            .map(|k| k as u32)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::PowerLaw;
    use crate::space::{NeighborParams, bidisperse_diameters};
    use rand::SeedableRng;

    /// `Sigma L^d = dU/dgamma` (affine shear, positions in reduced coordinates
    /// fixed) and `P = -dU/dV` (affine dilation), by central differences.
    fn check<const D: usize>(alpha: f64) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let p = Packing::<D>::random(bidisperse_diameters(30, 1.4), 0.95, &mut rng);
        let mut ff = ForceField::<D>::new(
            PowerLaw::new(alpha).expect("valid"),
            1.4,
            NeighborParams::default(),
        );
        let obs = Observables::measure(&p, &mut ff);
        // Stress over all contacts equals backbone stress only if no rattler
        // overlaps; use the full-contact stress for the derivative check.
        let mut s_all = SMatrix::<f64, D, D>::zeros();
        for c in &obs.contacts {
            s_all += c.rij * (-c.terms.du / c.r) * c.rij.transpose();
        }
        let vol = p.sim_box.volume();
        let h = 1e-7;
        let u_at = |g: f64, ff: &mut ForceField<D>| {
            let mut q = p.clone();
            q.shear_by(g);
            ff.energy(&q)
        };
        let du_dg = (u_at(h, &mut ff) - u_at(-h, &mut ff)) / (2.0 * h);
        assert!(
            (du_dg - (-s_all[(0, 1)])).abs() < 1e-7 * (1.0 + du_dg.abs()),
            "D={D} alpha={alpha}"
        );
        let u_at_v = |eps: f64, ff: &mut ForceField<D>| {
            let mut q = p.clone();
            q.scale_to_phi(p.phi() / (1.0 + eps));
            (ff.energy(&q), q.sim_box.volume())
        };
        let ((up, vp), (um, vm)) = (u_at_v(h, &mut ff), u_at_v(-h, &mut ff));
        let p_fd = -(up - um) / (vp - vm);
        let p_all = s_all.trace() / (D as f64 * vol);
        assert!(
            (p_fd - p_all).abs() < 1e-6 * p_all.abs(),
            "D={D} alpha={alpha}: {p_fd} vs {p_all}"
        );
        assert!(obs.pressure > 0.0);
    }

    #[test]
    fn stress_is_the_strain_derivative_of_energy() {
        for alpha in [2.0, 2.5, 3.0] {
            check::<2>(alpha);
            check::<3>(alpha);
        }
    }
}
