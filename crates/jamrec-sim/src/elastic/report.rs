//! Everything `jamrec moduli` reports for one packing: the observables of
//! PHYSICS.md 2 and the moduli of PHYSICS.md 3.

use super::{
    ModuliParams, RelaxReport, SolverKind, analytic_moduli, force_balance, numeric_shear_modulus,
};
use crate::energy::{ForceField, Observables, PowerLaw};
use crate::minimize::FireParams;
use crate::space::{NeighborParams, Packing, Vector};

/// Observables and moduli of one packing, as measured (the packing is not
/// re-minimized: the moduli assume it is force balanced, which
/// `force_balance_floors` lets the reader check; `jamrec moduli --relax`
/// relaxes it first, [`super::relax_packing`]). Units of PHYSICS.md 1: energy in `eps`, stress,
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
    /// Force balance in units of its rounding floor: the largest net force
    /// on a backbone particle (from its backbone contacts) over the mean
    /// contact force, `max_force_ratio`, divided by that ratio's rounding
    /// floor `force_floor_ratio` ([`super::ForceBalance`], the measure the
    /// protocol records and calls converged within
    /// `protocol::encode::CONVERGED_FLOOR_UNITS` = 4 floors). `None`
    /// without a backbone (nothing to balance).
    pub force_balance_floors: Option<f64>,
    /// `max_i |F_i| / <|f_ij|>` over non-rattlers `i`, backbone contacts
    /// `ij` (`None` without a backbone).
    pub max_force_ratio: Option<f64>,
    /// Its rounding floor `eps_mach (L k_max + f_max) / <|f_ij|>`.
    pub force_floor_ratio: Option<f64>,
    /// `<|f_ij|>` over the backbone contacts.
    pub mean_contact_force: Option<f64>,
    /// How `--relax` relaxed the packing before it was measured (`None`:
    /// measured as given). Set by the caller ([`super::relax_packing`]).
    pub relax: Option<RelaxReport>,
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
    let balance = force_balance(packing, &obs);
    let backbone = balance.mean_contact_force > 0.0;
    let some = |v: f64| backbone.then_some(v);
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
        force_balance_floors: some(balance.in_floor_units()),
        max_force_ratio: some(balance.max_force_ratio),
        force_floor_ratio: some(balance.floor_ratio),
        mean_contact_force: some(balance.mean_contact_force),
        relax: None,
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
