//! Numerical moduli by finite strain steps with re-minimization at each
//! strain (PHYSICS.md 3). Central differences: `G = (Sigma(+h) - Sigma(-h)) / 2h`
//! with `h = dgamma` (default 1e-9), each side reached by the affine step
//! `x_i += h y_i` from the packing and a FIRE minimization at fixed box. The
//! stress is taken over all contacts (`L^-d dU/dgamma`), independent of the
//! rattler bookkeeping of the analytic route.

use crate::energy::{ForceField, Observables};
use crate::minimize::{FireParams, MinimizerStatus, minimize};
use crate::space::Packing;

fn full_stress<const D: usize>(
    p: &Packing<D>,
    field: &mut ForceField<D>,
) -> nalgebra::SMatrix<f64, D, D> {
    let obs = Observables::measure(p, field);
    let mut s = nalgebra::SMatrix::<f64, D, D>::zeros();
    for c in &obs.contacts {
        s += c.rij * (-c.terms.du / c.r) * c.rij.transpose();
    }
    s / p.sim_box.volume()
}

/// Numerical shear modulus by central differences in strain. Returns `G` and
/// whether both minimizations converged.
pub fn numeric_shear_modulus<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    fire: &FireParams,
    dgamma: f64,
) -> (f64, bool) {
    let mut sigma = [0.0; 2];
    let mut ok = true;
    for (k, h) in [dgamma, -dgamma].into_iter().enumerate() {
        let mut q = packing.clone();
        q.shear_by(h);
        let r = minimize(&mut q, field, fire);
        ok &= r.status == MinimizerStatus::Converged;
        sigma[k] = -full_stress(&q, field)[(0, 1)];
    }
    ((sigma[0] - sigma[1]) / (2.0 * dgamma), ok)
}

/// Numerical bulk modulus `B = -V dP/dV` by central differences in the
/// volume strain `eps` (volume `V (1 +- eps)`), re-minimizing each side.
pub fn numeric_bulk_modulus<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    fire: &FireParams,
    eps: f64,
) -> (f64, bool) {
    let mut pv = [(0.0, 0.0); 2];
    let mut ok = true;
    for (k, e) in [eps, -eps].into_iter().enumerate() {
        let mut q = packing.clone();
        q.scale_to_phi(packing.phi() / (1.0 + e));
        let r = minimize(&mut q, field, fire);
        ok &= r.status == MinimizerStatus::Converged;
        pv[k] = (
            full_stress(&q, field).trace() / D as f64,
            q.sim_box.volume(),
        );
    }
    let v = packing.sim_box.volume();
    (-v * (pv[0].0 - pv[1].0) / (pv[0].1 - pv[1].1), ok)
}
