//! Soft spots of a state (recorded with every accepted state): the lowest
//! non-trivial Hessian eigenvalue, the closest non-contacting pair and the
//! weakest contact. They are the three event functions of PHYSICS.md 9 at
//! this state: a gap closes, a contact opens, or the eigenvalue vanishes.

use super::Backbone;
use super::factored::Factored;
use super::tangent::{family_tangent, largest_eigenvalue, lowest_eigenvalue};
use crate::energy::{ForceField, Observables};
use crate::space::Packing;

/// The soft spots of one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftSpots {
    /// Lowest non-trivial eigenvalue of the backbone Hessian (NaN when the
    /// pinned Hessian cannot be factored or there is no backbone).
    pub lambda_min: f64,
    /// Largest eigenvalue of the backbone Hessian (power iteration to 1e-6
    /// relative; NaN without a backbone): `lambda_min / lambda_max` is the
    /// Hessian's conditioning, and how close the state is to a fold on
    /// the scale of its stiffest mode.
    pub lambda_max: f64,
    /// Smallest gap `r - sigma` among the non-overlapping neighbour pairs
    /// (infinite if none) and the pair.
    pub smallest_gap: (f64, u32, u32),
    /// Smallest backbone contact force `|U'|` (infinite if none) and the pair.
    pub weakest_contact: (f64, u32, u32),
    /// The next event predicted linearly along the family tangent: the
    /// smallest `d ln phi > 0` at which a gap between two non-rattlers closes
    /// or a contact's overlap vanishes (infinite if none), the pair, and the
    /// pressure there, `P + B d ln phi` (NaN without a factorizable Hessian).
    pub next_event: (f64, u32, u32, f64),
}

/// Most power iterations for [`SoftSpots::lambda_max`].
pub const LAMBDA_MAX_ITERATIONS: u32 = 500;

/// Measures the soft spots of `packing` (its observables `obs`).
#[must_use]
pub fn soft_spots<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    obs: &Observables<D>,
) -> SoftSpots {
    soft_spots_factored(
        packing,
        field,
        obs,
        &Factored::new(obs, packing.sim_box.volume()),
    )
}

/// [`soft_spots`] with the state's pinned factorization at hand.
#[must_use]
pub fn soft_spots_factored<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    obs: &Observables<D>,
    factored: &Factored<D>,
) -> SoftSpots {
    field.refresh(packing);
    let b = &packing.sim_box;
    let mut gap = (f64::INFINITY, 0u32, 0u32);
    for &[i, j] in field.pairs() {
        let (iu, ju) = (i as usize, j as usize);
        let r = b
            .min_image(packing.positions[iu] - packing.positions[ju])
            .norm();
        let h = r - 0.5 * (packing.diameters[iu] + packing.diameters[ju]);
        if h >= 0.0 && h < gap.0 {
            gap = (h, i.min(j), i.max(j));
        }
    }
    let mut weak = (f64::INFINITY, 0u32, 0u32);
    for &k in &obs.backbone {
        let c = &obs.contacts[k];
        if -c.terms.du < weak.0 {
            weak = (-c.terms.du, c.i as u32, c.j as u32);
        }
    }
    let bb = &factored.bb;
    let (lambda_min, next_event) = match &factored.factor {
        Ok(f) => (
            lowest_eigenvalue(bb, f, 300, 1e-12).0,
            predict_event(
                packing,
                field,
                obs,
                bb,
                &family_tangent(packing, bb, f).nonaffine,
            )
            .0,
        ),
        Err(_) => (f64::NAN, (f64::INFINITY, 0, 0, f64::NAN)),
    };
    SoftSpots {
        lambda_min,
        lambda_max: if obs.backbone.is_empty() {
            f64::NAN
        } else {
            largest_eigenvalue(bb, LAMBDA_MAX_ITERATIONS, 1e-6)
        },
        smallest_gap: gap,
        weakest_contact: weak,
        next_event,
    }
}

/// The next event along the family from a state, with the family's
/// non-affine response (the predictor of a continuation step).
#[derive(Clone, Debug)]
pub struct NextEvent<const D: usize> {
    /// As [`SoftSpots::next_event`]: `(d ln phi, i, j, P there)`.
    pub event: (f64, u32, u32, f64),
    /// The bulk modulus `B = dP/d ln phi` along the family, from the same
    /// tangent.
    pub bulk: f64,
    /// The non-affine response `u` per unit isotropic strain (zero on
    /// rattlers): along the family `dx/d ln phi = -(x + u) / d`.
    pub nonaffine: Vec<crate::space::Vector<D>>,
    /// The factor of the state it was predicted from: the first factor of
    /// the chord Newton that finishes a continuation step from that state
    /// (a function of the state alone, so a resumed run uses the same).
    pub factor: Option<std::sync::Arc<super::hessian::PinnedFactor<D>>>,
}

/// [`SoftSpots::next_event`] and the tangent it was predicted along: `None`
/// without a factorizable Hessian.
#[must_use]
pub fn next_event<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    obs: &Observables<D>,
) -> Option<NextEvent<D>> {
    next_event_factored(
        packing,
        field,
        obs,
        &Factored::new(obs, packing.sim_box.volume()),
    )
}

/// [`next_event`] with the state's pinned factorization at hand.
#[must_use]
pub fn next_event_factored<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    obs: &Observables<D>,
    factored: &Factored<D>,
) -> Option<NextEvent<D>> {
    let f = factored.factor.as_ref().ok()?;
    let tangent = family_tangent(packing, &factored.bb, f);
    let (event, bulk) = predict_event(packing, field, obs, &factored.bb, &tangent.nonaffine);
    Some(NextEvent {
        event,
        bulk,
        nonaffine: tangent.nonaffine,
        factor: Some(std::sync::Arc::clone(f)),
    })
}

/// The first root of the linearised event functions along the tangent (see
/// [`SoftSpots::next_event`]): `dr_ij / d ln phi = -(r + n . (u_i - u_j)) / d`
/// with `u` the non-affine response per unit strain (zero on rattlers); and
/// the family's bulk modulus `B`.
fn predict_event<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    obs: &Observables<D>,
    bb: &Backbone<D>,
    u: &[crate::space::Vector<D>],
) -> ((f64, u32, u32, f64), f64) {
    let d = D as f64;
    // B = (1/(d^2 V)) [sum (r^2 U'' + r U') + Xi_B . u] + P, with u = -M^+ Xi_B.
    let (_, xib) = bb.mixed_derivatives();
    let quad: f64 = xib.iter().zip(u).map(|(a, b)| a.dot(b)).sum();
    let volume = packing.sim_box.volume();
    let bulk = (bb.bulk_affine_sum() + quad) / (d * d * volume) + obs.pressure;
    let b = &packing.sim_box;
    let mut best = (f64::INFINITY, 0u32, 0u32);
    field.refresh(packing);
    for &[i, j] in field.pairs() {
        let (iu, ju) = (i as usize, j as usize);
        // A rattler follows the box affinely in the tangent but is relaxed
        // alone in every state: its gaps predict nothing (a rattler joins
        // the backbone when its cage closes, which the Hessian does not see).
        if obs.rattler[iu] || obs.rattler[ju] {
            continue;
        }
        let rij = b.min_image(packing.positions[iu] - packing.positions[ju]);
        let r = rij.norm();
        let sigma = 0.5 * (packing.diameters[iu] + packing.diameters[ju]);
        let drate = -(r + rij.dot(&(u[iu] - u[ju])) / r) / d;
        // Gap h = r - sigma closes when it shrinks; overlap sigma - r
        // vanishes when r grows.
        let root = if r >= sigma {
            (drate < 0.0).then(|| (r - sigma) / -drate)
        } else {
            (drate > 0.0).then(|| (sigma - r) / drate)
        };
        // A pair exactly at contact (r = sigma in f64, the gap closing)
        // is the next event, at 0.
        if let Some(x) = root
            && x >= 0.0
            && x < best.0
        {
            best = (x, i.min(j), i.max(j));
        }
    }
    ((best.0, best.1, best.2, obs.pressure + bulk * best.0), bulk)
}
