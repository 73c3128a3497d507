//! Everything `jamrec moduli` reports for one packing: the observables of
//! PHYSICS.md 2 and the moduli of PHYSICS.md 3.

use super::{ModuliParams, SolverKind, analytic_moduli, numeric_shear_modulus};
use crate::energy::{ForceField, Observables, PowerLaw};
use crate::minimize::FireParams;
use crate::space::{NeighborParams, Packing, Vector};

/// Observables and moduli of one packing, as measured (the packing is not
/// re-minimized: the moduli assume it is force balanced, which `mean_force`
/// lets the reader check). Units of PHYSICS.md 1: energy in `eps`, stress,
/// pressure and moduli in `eps / sigma_s^d`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PackingReport {
    /// Number of particles `N`.
    pub n: usize,
    /// Dimension `d`.
    pub dim: usize,
    /// All overlapping pairs, rattlers' included.
    pub n_contacts_all: usize,
    /// `N_c`: backbone contacts (both particles non-rattlers).
    pub n_contacts: usize,
    /// Number of rattlers (iterative removal, fewer than `d + 1` contacts).
    pub n_rattlers: usize,
    /// `N'`: non-rattlers.
    pub n_nonrattlers: usize,
    /// `N_c^0 = d N' - d + 1`.
    pub n_isostatic: usize,
    /// `N_c - N_c^0`.
    pub excess_contacts: i64,
    /// Potential energy `U` over all pairs.
    pub energy: f64,
    /// Mean force magnitude `(1/N) sum_i |f_i|` (all pairs), the force-balance
    /// measure of PHYSICS.md 4 (its square is compared with 1e-32).
    pub mean_force: f64,
    /// Backbone virial stress `S_ab` (positive in compression), row-major `d x d`.
    pub stress: Vec<f64>,
    /// `P = tr(S) / d`.
    pub pressure: f64,
    /// `Sigma = -S_xy`.
    pub shear_stress: f64,
    /// Analytic shear modulus `G = G_a - G_n` at fixed volume (simple shear).
    pub g: f64,
    /// Affine part `G_a`.
    pub g_affine: f64,
    /// Non-affine part `G_n`.
    pub g_nonaffine: f64,
    /// Numerical `G` from strain steps `+-dgamma` with re-minimization
    /// (central difference), when requested.
    pub g_numeric: Option<f64>,
    /// Whether both minimizations of the numerical `G` converged (when requested).
    pub g_numeric_converged: Option<bool>,
    /// Analytic bulk modulus `B`.
    pub bulk: f64,
    /// Linear solver of the non-affine terms: `cholesky`, `lu`, `dense_eigen`
    /// or `none`.
    pub solver: String,
    /// Why a fallback solver was needed (empty for Cholesky).
    pub solver_note: String,
    /// Packing fraction `phi`.
    pub phi: f64,
    /// Indices of the rattlers, ascending.
    pub rattlers: Vec<usize>,
}

/// The name of a solver as reported.
fn solver_name(kind: SolverKind) -> &'static str {
    match kind {
        SolverKind::Cholesky => "cholesky",
        SolverKind::Lu => "lu",
        SolverKind::DenseEigen => "dense_eigen",
        SolverKind::None => "none",
    }
}

/// Measures a packing with the power law of exponent `alpha`: contacts,
/// rattlers, stress, the analytic `G`, `G_a`, `G_n`, `B` (default
/// [`ModuliParams`]) and, when `numeric_dgamma` is `Some(h)`, the numerical
/// `G` by central differences with FIRE (`fire`) at strains `+-h`.
///
/// # Panics
/// If `alpha` is not a finite number `>= 2` (packing files are validated).
#[must_use]
pub fn measure_packing<const D: usize>(
    packing: &Packing<D>,
    alpha: f64,
    fire: &FireParams,
    numeric_dgamma: Option<f64>,
) -> PackingReport {
    let potential = PowerLaw::new(alpha)
        .unwrap_or_else(|| panic!("alpha must be finite and >= 2, got {alpha}"));
    let mut field = ForceField::new(potential, packing.max_diameter(), NeighborParams::default());
    let obs = Observables::measure(packing, &mut field);
    let mut forces = vec![Vector::<D>::zeros(); packing.len()];
    field.energy_forces(packing, &mut forces);
    let mean_force = forces.iter().map(|f| f.norm()).sum::<f64>() / packing.len().max(1) as f64;
    let moduli = analytic_moduli(&obs, packing.sim_box.volume(), &ModuliParams::default());
    let numeric = numeric_dgamma.map(|h| numeric_shear_modulus(packing, &mut field, fire, h));
    let rattlers: Vec<usize> = (0..packing.len()).filter(|&k| obs.rattler[k]).collect();
    PackingReport {
        n: packing.len(),
        dim: D,
        n_contacts_all: obs.contacts.len(),
        n_contacts: obs.n_contacts,
        n_rattlers: rattlers.len(),
        n_nonrattlers: obs.n_nonrattlers,
        n_isostatic: obs.n_isostatic,
        excess_contacts: obs.excess_contacts(),
        energy: obs.energy,
        mean_force,
        stress: (0..D * D).map(|k| obs.stress[(k / D, k % D)]).collect(),
        pressure: obs.pressure,
        shear_stress: obs.shear_stress,
        g: moduli.g,
        g_affine: moduli.g_affine,
        g_nonaffine: moduli.g_nonaffine,
        g_numeric: numeric.map(|(g, _)| g),
        g_numeric_converged: numeric.map(|(_, ok)| ok),
        bulk: moduli.bulk,
        solver: solver_name(moduli.solver).into(),
        solver_note: moduli.solver_note,
        phi: packing.phi(),
        rattlers,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::minimize::minimize;
    use crate::space::bidisperse_diameters;
    use rand::SeedableRng;

    #[test]
    fn report_is_consistent_with_its_parts() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut p = Packing::<2>::random(bidisperse_diameters(32, 1.4), 0.9, &mut rng);
        let mut field = ForceField::new(
            PowerLaw::new(2.0).expect("valid"),
            p.max_diameter(),
            NeighborParams::default(),
        );
        // 1e-30: the default 1e-32 lies below the floating-point floor of
        // alpha = 2 at this pressure (FIRE would run to its cap).
        let fire = FireParams {
            force_tol_sq: 1e-30,
            ..FireParams::default()
        };
        minimize(&mut p, &mut field, &fire);
        let r = measure_packing(&p, 2.0, &fire, Some(1e-9));
        assert_eq!((r.n, r.dim, r.stress.len()), (32, 2, 4));
        assert_eq!(r.n_rattlers + r.n_nonrattlers, r.n);
        assert_eq!(r.n_isostatic, 2 * r.n_nonrattlers - 1);
        assert_eq!(
            r.excess_contacts,
            r.n_contacts as i64 - r.n_isostatic as i64
        );
        assert!(r.n_contacts <= r.n_contacts_all);
        assert!((r.pressure - 0.5 * (r.stress[0] + r.stress[3])).abs() < 1e-15);
        assert_eq!(r.shear_stress, -r.stress[1]);
        assert!((r.g - (r.g_affine - r.g_nonaffine)).abs() < 1e-15);
        assert_eq!(r.solver, "cholesky");
        assert!(
            r.mean_force < 1e-15 && r.mean_force > 0.0,
            "{}",
            r.mean_force
        );
        let gn = r.g_numeric.expect("requested");
        assert!((gn - r.g).abs() < 1e-4 * r.g.abs(), "{gn} vs {}", r.g);
        assert_eq!(r.g_numeric_converged, Some(true));
        assert!((r.phi - p.phi()).abs() < 1e-15);
        let json = serde_json::to_value(&r).expect("serializes");
        assert_eq!(json["solver"], "cholesky");
        assert!(measure_packing(&p, 2.0, &fire, None).g_numeric.is_none());
    }
}
