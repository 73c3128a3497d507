//! Force balance judged on the physical scale (PHYSICS.md 9): the largest
//! net force on a backbone particle relative to the mean contact force
//! `<|f_ij|>`, and the rounding floor of that ratio.

use crate::energy::{Contact, Observables};
use crate::space::{Packing, Vector};

/// How well a state is force balanced.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ForceBalance {
    /// `max_i |F_i| / <|f_ij|>` over non-rattlers `i`, backbone contacts
    /// `ij` (0 without a backbone).
    pub max_force_ratio: f64,
    /// The rounding floor of that ratio,
    /// `eps_mach (L k_max + f_max) / <|f_ij|>`: a one-ulp move of a
    /// coordinate of size `L` changes a force by `k_max eps L`, and each pair
    /// force carries a rounding error of about `eps f_max`.
    pub floor_ratio: f64,
    /// `<|f_ij|>` over the backbone contacts.
    pub mean_contact_force: f64,
}

impl ForceBalance {
    /// The ratio in units of its floor (`max_force_ratio / floor_ratio`).
    #[must_use]
    pub fn in_floor_units(&self) -> f64 {
        if self.floor_ratio > 0.0 {
            self.max_force_ratio / self.floor_ratio
        } else {
            0.0
        }
    }
}

/// Force balance of a measured packing: the net force on each non-rattler
/// from its backbone contacts alone. Forces from rattlers are left out, as
/// they are from P: a rattler carries no force, and one that presses on its
/// neighbours (two collinear compressed contacts) would otherwise balance
/// them and hide the imbalance its removal from the backbone leaves (issue
/// 18). With every rattler's overlaps at the rounding level this is the net
/// force of all contacts.
#[must_use]
pub fn force_balance<const D: usize>(packing: &Packing<D>, obs: &Observables<D>) -> ForceBalance {
    contact_balance(
        obs.backbone.iter().map(|&k| &obs.contacts[k]),
        &obs.rattler,
        packing.sim_box.box_len,
    )
}

/// The [`ForceBalance`] of the net forces that `contacts` alone exert, on
/// the particles that are not `rattler`s, in a box of side `box_len`; pair
/// forces are taken by magnitude (a stretched contact of a fixed network
/// pulls: `crate::energy::PowerLaw::continued`).
#[must_use]
pub fn contact_balance<'c, const D: usize>(
    contacts: impl Iterator<Item = &'c Contact<D>>,
    rattler: &[bool],
    box_len: f64,
) -> ForceBalance {
    let mut forces = vec![Vector::<D>::zeros(); rattler.len()];
    let (mut sum, mut k_max, mut f_max, mut count) = (0.0, 0.0f64, 0.0f64, 0usize);
    for c in contacts {
        let f = c.rij * (-c.terms.du / c.r);
        forces[c.i] += f;
        forces[c.j] -= f;
        let t = c.terms;
        sum += t.du.abs();
        k_max = k_max.max(t.d2u);
        f_max = f_max.max(t.du.abs());
        count += 1;
    }
    if count == 0 || sum <= 0.0 {
        return ForceBalance::default();
    }
    let mean = sum / count as f64;
    let worst = forces
        .iter()
        .zip(rattler)
        .filter(|(_, r)| !**r)
        .fold(0.0f64, |m, (f, _)| m.max(f.norm()));
    ForceBalance {
        max_force_ratio: worst / mean,
        floor_ratio: f64::EPSILON * (box_len * k_max + f_max) / mean,
        mean_contact_force: mean,
    }
}
