//! A contact network held fixed (issue 18 item 3): its contacts with the
//! continued pair energy ([`super::PowerLaw::continued`]), and the event
//! functions whose first root ends the network's family.
//!
//! On a family the network is fixed, so the energy is the sum over the
//! network's pairs of `U_c`, whatever their distance: a stretched network
//! contact pulls, and a pair outside the network is unseen, overlapping or
//! not. The family then continues smoothly through the events that end it,
//! and each event is the sign change of a smooth function of the state:
//! - a network contact opens: its overlap `(sigma - r)/sigma` reaches 0;
//! - two backbone particles outside the network touch: their gap
//!   `(r - sigma)/sigma` reaches 0;
//! - a rattler's cage closes: the `(d+1)`-th smallest gap of the rattler
//!   (placed at the centre of its cage, where its `d + 1` nearest gaps are
//!   equal) reaches 0, and it joins the backbone.
//!
//! [`EventMargin`] is the smallest of these over the packing: positive on
//! the family's own side of its first event, negative past it.

use super::{Contact, ContactNetwork, ForceField};
use crate::space::{Packing, Vector};

/// The network's contacts at the packing's positions, with the continued
/// pair terms (any distance), in the network's order.
#[must_use]
pub fn network_contacts<const D: usize>(
    packing: &Packing<D>,
    field: &ForceField<D>,
    network: &[(u32, u32)],
) -> Vec<Contact<D>> {
    let b = &packing.sim_box;
    network
        .iter()
        .map(|&(i, j)| {
            let (i, j) = (i as usize, j as usize);
            let rij = b.min_image(packing.positions[i] - packing.positions[j]);
            let sigma = 0.5 * (packing.diameters[i] + packing.diameters[j]);
            let r = rij.norm();
            Contact {
                i,
                j,
                rij,
                r,
                sigma,
                terms: field.potential().continued(r, sigma),
            }
        })
        .collect()
}

/// Net forces `F_i = -dU_c/dx_i` of the network's contacts.
pub fn network_forces<const D: usize>(contacts: &[Contact<D>], forces: &mut [Vector<D>]) {
    for f in forces.iter_mut() {
        *f = Vector::<D>::zeros();
    }
    for c in contacts {
        let f = c.rij * (-c.terms.du / c.r);
        forces[c.i] += f;
        forces[c.j] -= f;
    }
}

/// Which event function is the smallest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventKind {
    /// A network contact's overlap.
    Opening,
    /// The gap of two backbone particles outside the network.
    Forming,
    /// A rattler's cage: its `(d+1)`-th smallest gap.
    Cage,
}

/// The smallest event function of a state on a fixed network.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventMargin {
    /// Its value, relative to the pair's contact distance: positive before
    /// the first event, negative past it (`+inf` with nothing to watch).
    pub value: f64,
    /// The pair it belongs to (`i < j`); for a cage, the rattler and the
    /// neighbour with its `(d+1)`-th smallest gap.
    pub pair: (u32, u32),
    /// Which function it is.
    pub kind: EventKind,
}

/// Half-width of the band, in units of `eps_mach L / sigma_ij`, inside
/// which a pair's event function is not resolved: the gap of two
/// coordinates of size `L` carries a rounding error of a few `eps_mach L`
/// (measured: up to 4 on a just-opened pair, with either sign). 16.
pub const EVENT_BAND_ULPS: f64 = 16.0;

/// The band of `EVENT_BAND_ULPS` for a pair of contact distance `sigma`.
#[must_use]
pub fn event_band(box_len: f64, sigma: f64) -> f64 {
    EVENT_BAND_ULPS * f64::EPSILON * box_len / sigma
}

/// The non-rattler pairs whose event function lies inside its rounding
/// band ([`event_band`]): at the upper end of a change just
/// located, the pair that changed. Their sign is not resolved there, so a
/// refinement starting from such a state watches them with the band
/// subtracted ([`event_margin`]) and keeps them on the network's side of
/// their root while they stay inside it ([`settle_band_pairs`]).
#[must_use]
pub fn band_pairs<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    rattler: &[bool],
) -> Vec<(u32, u32)> {
    field.refresh(packing);
    let b = &packing.sim_box;
    let mut out = Vec::new();
    for &[i, j] in field.pairs() {
        let (lo, hi) = (i.min(j), i.max(j));
        let (iu, ju) = (lo as usize, hi as usize);
        if rattler[iu] || rattler[ju] {
            continue;
        }
        let rij = b.min_image(packing.positions[iu] - packing.positions[ju]);
        let sigma = 0.5 * (packing.diameters[iu] + packing.diameters[ju]);
        if ((rij.norm() - sigma) / sigma).abs() <= event_band(b.box_len, sigma) {
            out.push((lo, hi));
        }
    }
    out.sort_unstable();
    out
}

/// Moves the two particles of each `band` pair (see [`band_pairs`]) whose
/// event function is inside its band but on the wrong side of zero for
/// `network` (a network pair not overlapping, another pair overlapping)
/// along their separation, each by half the distance to one ulp past
/// contact on the network's side: a move at the rounding level of the
/// coordinates, below the force floor. Returns the pairs moved.
pub fn settle_band_pairs<const D: usize>(
    packing: &mut Packing<D>,
    network: &ContactNetwork,
    band: &[(u32, u32)],
) -> usize {
    let mut moved = 0;
    for &(i, j) in band {
        let (iu, ju) = (i as usize, j as usize);
        let inside = network.binary_search(&(i, j)).is_ok();
        for _ in 0..8 {
            let b = &packing.sim_box;
            let rij = b.min_image(packing.positions[iu] - packing.positions[ju]);
            let sigma = 0.5 * (packing.diameters[iu] + packing.diameters[ju]);
            let r = rij.norm();
            let gap = (r - sigma) / sigma;
            let wrong = if inside { r >= sigma } else { r < sigma };
            if !wrong || gap.abs() > event_band(b.box_len, sigma) {
                break;
            }
            // Target separation one coordinate ulp past contact.
            let ulp = f64::EPSILON * b.box_len;
            let target = if inside { sigma - ulp } else { sigma + ulp };
            let shift = rij * (0.5 * (target - r) / r);
            packing.positions[iu] += shift;
            packing.positions[ju] -= shift;
            moved += 1;
        }
    }
    moved
}

/// The [`EventMargin`] of `packing` on `network` (sorted pairs) with the
/// rattler set `rattler`; the pairs in `band` (sorted: [`band_pairs`]) count
/// with their rounding band subtracted, so that they end the family only
/// once past it.
#[must_use]
pub fn event_margin<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
    network: &ContactNetwork,
    rattler: &[bool],
    band: &[(u32, u32)],
) -> EventMargin {
    field.refresh(packing);
    let b = &packing.sim_box;
    let mut best = EventMargin {
        value: f64::INFINITY,
        pair: (0, 0),
        kind: EventKind::Forming,
    };
    // Per rattler: its gaps to every neighbour in range, for the cage.
    let mut gaps: Vec<Vec<(f64, u32)>> = vec![Vec::new(); packing.len()];
    for &[i, j] in field.pairs() {
        let (lo, hi) = (i.min(j), i.max(j));
        let (iu, ju) = (lo as usize, hi as usize);
        let rij = b.min_image(packing.positions[iu] - packing.positions[ju]);
        let sigma = 0.5 * (packing.diameters[iu] + packing.diameters[ju]);
        let gap = (rij.norm() - sigma) / sigma;
        if rattler[iu] || rattler[ju] {
            if rattler[iu] {
                gaps[iu].push((gap, hi));
            }
            if rattler[ju] {
                gaps[ju].push((gap, lo));
            }
            continue;
        }
        let (mut value, kind) = if network.binary_search(&(lo, hi)).is_ok() {
            (-gap, EventKind::Opening)
        } else {
            (gap, EventKind::Forming)
        };
        if band.binary_search(&(lo, hi)).is_ok() {
            value += event_band(b.box_len, sigma);
        }
        if value < best.value {
            best = EventMargin {
                value,
                pair: (lo, hi),
                kind,
            };
        }
    }
    for (k, g) in gaps.iter_mut().enumerate() {
        if g.len() <= D {
            continue;
        }
        g.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
        let (value, other) = g[D];
        if value < best.value {
            let k = k as u32;
            best = EventMargin {
                value,
                pair: (k.min(other), k.max(other)),
                kind: EventKind::Cage,
            };
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::{Observables, PowerLaw};
    use crate::space::{NeighborParams, SimBox};

    /// An `m x m` square lattice of large disks (diameter 1.4, spacing `a`,
    /// every neighbour pair overlapping for `a < 1.4`) with one small disk
    /// (diameter `s`) in a hole, placed off-centre by `(dx, dy)`. Compressed
    /// affinely, the lattice stays balanced by symmetry.
    fn caged(m: usize, a: f64, s: f64, dx: f64, dy: f64) -> Packing<2> {
        let mut positions = Vec::new();
        let mut diameters = Vec::new();
        for i in 0..m {
            for j in 0..m {
                positions.push(Vector::<2>::new((i as f64 + 0.5) * a, (j as f64 + 0.5) * a));
                diameters.push(1.4);
            }
        }
        positions.push(Vector::<2>::new(a + dx, a + dy));
        diameters.push(s);
        Packing {
            positions,
            diameters,
            sim_box: SimBox::new(m as f64 * a),
        }
    }

    #[test]
    fn a_caged_disk_joins_where_the_closed_form_says() {
        let (m, s) = (4usize, 0.5);
        // The cage closes when the hole's four large disks at a/sqrt 2 touch
        // the small one: a* = (1.4 + s)/2 * sqrt 2, phi* from the areas.
        let sigma = 0.5 * (1.4 + s);
        let a_star = sigma * std::f64::consts::SQRT_2;
        let area =
            (m * m) as f64 * std::f64::consts::PI * 0.49 + std::f64::consts::PI * s * s / 4.0;
        let phi_star = area / (m as f64 * a_star).powi(2);
        let mut field = ForceField::new(
            PowerLaw::new(2.0).expect("valid"),
            1.4,
            NeighborParams::default(),
        );
        let margin_at = |phi: f64, field: &mut ForceField<2>| {
            let mut p = caged(m, 1.38, s, 0.02, -0.01);
            p.scale_to_phi(phi);
            let obs = Observables::measure(&p, field);
            // Placed at the centre of its cage (a hole centre by symmetry).
            crate::minimize::place_rattlers(&mut p, &obs.rattler);
            let e = event_margin(&p, field, &obs.network(), &obs.rattler, &[]);
            (e, p, obs)
        };
        for phi in [0.97 * phi_star, 0.995 * phi_star, 0.9999 * phi_star] {
            let (e, p, obs) = margin_at(phi, &mut field);
            assert!(obs.rattler[m * m], "the small disk is a rattler below phi*");
            assert_eq!(obs.rattler.iter().filter(|r| **r).count(), 1);
            assert_eq!(e.kind, EventKind::Cage);
            let a = p.sim_box.box_len / m as f64;
            let closed = (a / std::f64::consts::SQRT_2 - sigma) / sigma;
            assert!(
                (e.value - closed).abs() <= 1e-12,
                "phi {phi}: cage function {} vs closed form {closed}",
                e.value
            );
            let centre = Vector::<2>::new(a, a);
            assert!(
                (p.positions[m * m] - centre).norm() <= 1e-12,
                "placed at the hole centre"
            );
        }
        // The root of the cage function, bisected on the function itself, is
        // phi* to rounding.
        let (mut lo, mut hi) = (0.99 * phi_star, 1.01 * phi_star);
        assert!(margin_at(lo, &mut field).0.value > 0.0 && margin_at(hi, &mut field).0.value < 0.0);
        while hi - lo > 4.0 * f64::EPSILON * phi_star {
            let mid = 0.5 * (lo + hi);
            if margin_at(mid, &mut field).0.value > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        assert!(
            ((lo - phi_star) / phi_star).abs() <= 1e-13,
            "cage closes at {lo}, closed form {phi_star}"
        );
        // Past it the small disk has four contacts and joins the backbone.
        let (e, p, _) = margin_at(1.001 * phi_star, &mut field);
        assert!(e.value < 0.0 && e.kind == EventKind::Cage);
        let placed = Observables::measure(&p, &mut field);
        assert!(!placed.rattler[m * m]);
        assert_eq!(placed.contacts.iter().filter(|c| c.j == m * m).count(), 4);
    }
}
