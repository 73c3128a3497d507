//! Numerical moduli by finite strain steps with re-minimization at each
//! strain (PHYSICS.md 3). Central differences: `G = (Sigma(+h) - Sigma(-h)) / 2h`
//! with `h = dgamma`, each side reached by the affine step
//! `x_i += h y_i` from the packing and a FIRE minimization at fixed box. The
//! stress is taken over all contacts (`L^-d dU/dgamma`), independent of the
//! rattler bookkeeping of the analytic route.
//!
//! The strain step. PHYSICS.md suggests 1e-9; the protocol's default is 1e-6,
//! from a measurement: FIRE stops at the double-precision force floor
//! (`((1/N) sum |f|)^2 ~ 1e-31`), which leaves a noise of ~1e-16 in Sigma, and
//! at onset (P = 1e-7) `G ~ 1e-5..1e-2`, so the slope's error scales as 1/h.
//! Max relative difference to the analytic G over the onset packings of
//! `crates/jamrec-sim/tests/sim/protocol.rs` (2D N = 32 x 8 seeds, 3D N = 32 x 4): 7e-3 / 5e-3 at
//! `h = 1e-9`, 1e-4 / 4e-4 at `h = 1e-7`, 5e-5 / 3e-7 at `h = 1e-6` (medians
//! 1e-4, 2e-6, 2e-7). Along one contact network Sigma(gamma) is smooth, so the
//! O(h^2) truncation error stays below the noise; `examples/gnum_probe.rs`
//! prints the comparison for three packings. The contact
//! network at `+-h` is checked against the unstrained one; if a contact opens
//! or closes, `h` is divided by 10 (at most 3 times) so the slope stays within
//! one network, and the result is flagged.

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

/// Whether a minimization ended force balanced (the criterion or the
/// documented floating-point floor).
fn balanced(s: MinimizerStatus) -> bool {
    matches!(
        s,
        MinimizerStatus::Converged | MinimizerStatus::PrecisionFloor | MinimizerStatus::Newton
    )
}

/// Numerical shear modulus by central differences in strain. Returns `G` and
/// whether both minimizations ended force balanced within one contact network.
pub fn numeric_shear_modulus<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    fire: &FireParams,
    dgamma: f64,
) -> (f64, bool) {
    let network = Observables::measure(packing, field).network();
    let mut h = dgamma;
    let mut result = (f64::NAN, false);
    for _ in 0..4 {
        let mut sigma = [0.0; 2];
        let mut ok = true;
        let mut same_network = true;
        for (k, step) in [h, -h].into_iter().enumerate() {
            let mut q = packing.clone();
            q.shear_by(step);
            let r = minimize(&mut q, field, fire);
            ok &= balanced(r.status);
            same_network &= Observables::measure(&q, field).network() == network;
            sigma[k] = -full_stress(&q, field)[(0, 1)];
        }
        result = ((sigma[0] - sigma[1]) / (2.0 * h), ok && same_network);
        if same_network {
            break;
        }
        h /= 10.0;
    }
    result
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
        ok &= balanced(r.status);
        pv[k] = (
            full_stress(&q, field).trace() / D as f64,
            q.sim_box.volume(),
        );
    }
    let v = packing.sim_box.volume();
    (-v * (pv[0].0 - pv[1].0) / (pv[0].1 - pv[1].1), ok)
}
