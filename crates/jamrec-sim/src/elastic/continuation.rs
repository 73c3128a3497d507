//! One continuation step along a geometrical family (PHYSICS.md 9): the
//! predictor (affine compression plus the tangent's non-affine part) and,
//! in [`follow_family`], Newton's corrector at fixed network.

use super::newton::{NewtonParams, NewtonStatus, newton_polish};
use super::{Backbone, PinnedFactor, family_tangent};
use crate::energy::{ForceField, Observables};
use crate::space::{Packing, Vector};

/// `packing` compressed to `phi` along its family's tangent: affinely, then
/// shifted by the non-affine response `nonaffine` (per unit isotropic
/// strain, zero on rattlers) times the strain of the step, `dx = -(x + u) d
/// ln phi / d`, in the new box's units.
#[must_use]
pub fn predictor<const D: usize>(
    packing: &Packing<D>,
    nonaffine: &[Vector<D>],
    phi: f64,
) -> Packing<D> {
    let mut q = packing.clone();
    q.scale_to_phi(phi);
    let shift =
        (phi / packing.phi()).ln() / D as f64 * (q.sim_box.box_len / packing.sim_box.box_len);
    for (x, u) in q.positions.iter_mut().zip(nonaffine) {
        *x -= *u * shift;
    }
    q
}

/// The state of `packing`'s family at `phi`: its tangent (one
/// factorization), the [`predictor`], Newton's method. `None` when the
/// Hessian cannot be factored, Newton does not converge, or the backbone
/// network at `phi` is not `packing`'s (the family ended on the way).
#[must_use]
pub fn follow_family<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    phi: f64,
    params: &NewtonParams,
) -> Option<Packing<D>> {
    let obs = Observables::measure(packing, field);
    let bb = Backbone::new(&obs, packing.sim_box.volume());
    let tangent = family_tangent(packing, &bb, &PinnedFactor::new(&bb).ok()?);
    let mut q = predictor(packing, &tangent.nonaffine, phi);
    let report = newton_polish(&mut q, field, params);
    (report.status == NewtonStatus::Converged
        && Observables::measure(&q, field).network() == obs.network())
    .then_some(q)
}

/// How far `packing` is from its exact minimum at fixed network: the Newton
/// displacement `M^+ F` (pinned backbone Hessian, net forces on the
/// non-rattlers, translations removed; zero on rattlers). `None` without a
/// factorizable Hessian.
#[must_use]
pub fn residual_displacement<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
) -> Option<Vec<Vector<D>>> {
    let obs = Observables::measure(packing, field);
    let bb = Backbone::new(&obs, packing.sim_box.volume());
    let factor = PinnedFactor::new(&bb).ok()?;
    let mut forces = vec![Vector::<D>::zeros(); packing.len()];
    field.energy_forces(packing, &mut forces);
    for (f, &rattler) in forces.iter_mut().zip(&obs.rattler) {
        if rattler {
            *f = Vector::<D>::zeros();
        }
    }
    let mut dx = factor.solve(&forces);
    super::project_out_translations(&mut dx, &obs.rattler);
    Some(dx)
}
