//! Newton's method on a fixed contact network with the continued pair
//! energy (issue 18 item 3): the corrector of a family's continuation
//! through the events that end it.
//!
//! The energy is `sum_{ij in network} U_c(r_ij)`
//! ([`crate::energy::PowerLaw::continued`], `U_c = (eps/alpha)|delta|^alpha`),
//! whatever the distance of the pairs: a network contact that would open
//! pulls, and a pair outside the network is unseen. So Newton converges on
//! both sides of a contact event, and the event function
//! ([`crate::energy::event_margin`]) can be bracketed with balanced states of
//! the one family on both sides of its root. On the family's own side of its
//! first event the continued energy is the physical one, and a state
//! converged here is a physical minimum (if its Hessian is positive
//! definite). Only a fold ends the continuation: past it there is no state
//! of the family (Newton meets a Hessian that is not positive definite, or
//! stalls), which confirms the branch has ended but does not locate it.
//!
//! Steps reuse the last factor while it contracts well ([`CHORD_CONTRACTION`]):
//! chord Newton, whose fixed point is the same balanced state (the step is
//! `H_k^{-1} F(x)` and stops only where `F(x)` is at the floor). A fresh
//! factorization at the current iterate decides positive definiteness.
//!
//! Rattlers (the `rattler` mask, kept fixed) are not in the network; at the
//! end each is placed at the centre of its cage with the backbone frozen
//! ([`crate::minimize::place_rattlers`]), so that the cage functions can be
//! read off the state. Force balance is judged on the network's contacts
//! ([`contact_balance`]) against the same floor as [`super::newton_polish`].

use super::Backbone;
use super::balance::contact_balance;
use super::hessian::{HessianError, PinnedFactor};
use super::newton::{NewtonParams, NewtonReport, NewtonStatus, merit};
use crate::energy::{ForceField, network_contacts, network_forces};
use crate::space::{Packing, Vector};

/// A factor is reused for the next step (a chord step: the Hessian of an
/// earlier iterate) while the step it made cut the merit `sum |F|^2` by at
/// least this factor (the force by 10). Near a converged state of a smooth
/// family the Hessian hardly moves within one Newton solve, and a chord
/// step costs a solve and a force evaluation where a Newton step costs a
/// factorization.
pub const CHORD_CONTRACTION: f64 = 1e-2;

/// Most steps per factorization allowed (with `max_steps`, the step cap).
pub const CHORD_STEPS_PER_FACTOR: u32 = 4;

/// Runs Newton's method on `packing` in place, on `network` (sorted pairs
/// of non-rattlers) with the continued energy; `rattler` is the mask of
/// particles outside it (see the module docs).
pub fn newton_fixed<const D: usize>(
    packing: &mut Packing<D>,
    field: &mut ForceField<D>,
    network: &[(u32, u32)],
    rattler: &[bool],
    params: &NewtonParams,
) -> NewtonReport {
    newton_fixed_from(packing, field, network, rattler, params, None)
}

/// [`newton_fixed`] whose first steps are chord steps with `chord`, the
/// factor of a state of the same family (the same network, rattler set and
/// pin: the start of a continuation step). It is not counted here (it was
/// counted where it was made); the iterate is factored afresh as soon as
/// it contracts poorly, and a fresh factor decides positive definiteness.
pub fn newton_fixed_from<const D: usize>(
    packing: &mut Packing<D>,
    field: &mut ForceField<D>,
    network: &[(u32, u32)],
    rattler: &[bool],
    params: &NewtonParams,
    chord: Option<&PinnedFactor<D>>,
) -> NewtonReport {
    let n = packing.len();
    let box_len = packing.sim_box.box_len;
    let volume = packing.sim_box.volume();
    let mut contacts = network_contacts(packing, field, network);
    let mut forces = vec![Vector::<D>::zeros(); n];
    network_forces(&contacts, &mut forces);
    let mut report = NewtonReport {
        status: NewtonStatus::StepCap,
        steps: 0,
        force_evals: 1,
        factorizations: 0,
        balance: contact_balance(contacts.iter(), rattler, box_len),
    };
    if network.is_empty() {
        report.status = NewtonStatus::NoBackbone;
        return report;
    }
    let mut trial_forces = vec![Vector::<D>::zeros(); n];
    // The factor in use, and whether it is the current iterate's own. A
    // factor is kept for the next step (a chord step) while its last step
    // cut the merit by at least CHORD_CONTRACTION; otherwise, or when a
    // chord step finds no descent, the current iterate is factored afresh.
    let mut held: Option<PinnedFactor<D>> = None;
    // Only a factor numbered for this rattler set (the same pin and blocks).
    let mut seed = chord.filter(|f| {
        super::hessian::PinnedIndex::new(rattler).is_some_and(|i| i.index == f.index.index)
    });
    let mut fresh = false;
    report.status = loop {
        let bal = report.balance;
        if bal.max_force_ratio <= params.converged_floor_units * bal.floor_ratio {
            break NewtonStatus::Converged;
        }
        if report.factorizations >= params.max_steps
            || report.steps >= CHORD_STEPS_PER_FACTOR * params.max_steps
        {
            break NewtonStatus::StepCap;
        }
        if held.is_none() && seed.is_none() {
            let bb = Backbone::from_contacts(contacts.clone(), rattler.to_vec(), volume);
            match PinnedFactor::new(&bb) {
                Ok(f) => held = Some(f),
                Err(HessianError::NoBackbone) => break NewtonStatus::NoBackbone,
                Err(_) => break NewtonStatus::NotPositiveDefinite,
            }
            report.factorizations += 1;
            fresh = true;
        }
        let factor = held.as_ref().or(seed).expect("a factor was just made");
        let dx = factor.solve(&forces);
        let m0 = merit(&forces, rattler);
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..=params.backtracks {
            let mut trial = packing.clone();
            for (x, d) in trial.positions.iter_mut().zip(&dx) {
                *x += *d * t;
            }
            let trial_contacts = network_contacts(&trial, field, network);
            network_forces(&trial_contacts, &mut trial_forces);
            report.force_evals += 1;
            if merit(&trial_forces, rattler) < m0 {
                accepted = Some((trial, trial_contacts));
                break;
            }
            t *= 0.5;
        }
        let Some((trial, trial_contacts)) = accepted else {
            if !fresh {
                // A stale factor: factor the current iterate and retry.
                held = None;
                seed = None;
                continue;
            }
            break if bal.in_floor_units() <= params.accept_floor_units {
                NewtonStatus::Converged
            } else {
                NewtonStatus::Stalled
            };
        };
        *packing = trial;
        contacts = trial_contacts;
        std::mem::swap(&mut forces, &mut trial_forces);
        report.steps += 1;
        report.balance = contact_balance(contacts.iter(), rattler, box_len);
        if merit(&forces, rattler) > CHORD_CONTRACTION * m0 {
            held = None;
            seed = None;
        }
        fresh = false;
    };
    crate::minimize::place_rattlers(packing, rattler);
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::PowerLaw;
    use crate::space::{NeighborParams, SimBox};

    /// A small periodic packing with a network that holds compressed and
    /// stretched pairs (some a hair either side of `delta = 0`).
    fn case(alpha: f64) -> (Packing<2>, ForceField<2>, Vec<(u32, u32)>) {
        let positions = vec![
            Vector::<2>::new(0.3, 0.4),
            Vector::<2>::new(1.25, 0.45),
            Vector::<2>::new(0.8, 1.3),
            Vector::<2>::new(1.9, 1.2),
            Vector::<2>::new(2.6, 0.3),
        ];
        let packing = Packing {
            positions,
            diameters: vec![1.0, 1.0, 1.0, 1.4, 1.0],
            sim_box: SimBox::new(3.1),
        };
        let field = ForceField::new(
            PowerLaw::new(alpha).expect("valid"),
            1.4,
            NeighborParams::default(),
        );
        let network = vec![(0, 1), (0, 2), (1, 2), (1, 3), (2, 3), (3, 4), (0, 4)];
        (packing, field, network)
    }

    fn energy(packing: &Packing<2>, field: &ForceField<2>, network: &[(u32, u32)]) -> f64 {
        network_contacts(packing, field, network)
            .iter()
            .map(|c| c.terms.energy)
            .sum()
    }

    #[test]
    fn continued_forces_and_hessian_match_finite_differences_across_zero_overlap() {
        for alpha in [2.0, 2.5, 3.0] {
            let (packing, field, network) = case(alpha);
            let contacts = network_contacts(&packing, &field, &network);
            // The case holds both signs of delta.
            let deltas: Vec<f64> = contacts.iter().map(|c| 1.0 - c.r / c.sigma).collect();
            assert!(deltas.iter().any(|d| *d > 0.0) && deltas.iter().any(|d| *d < 0.0));
            let n = packing.len();
            let mut forces = vec![Vector::<2>::zeros(); n];
            network_forces(&contacts, &mut forces);
            let bb = Backbone::from_contacts(contacts, vec![false; n], 1.0);
            let hessian = bb.dense_hessian();
            let h = 1e-6;
            for p in 0..n {
                for a in 0..2 {
                    let mut plus = packing.clone();
                    let mut minus = packing.clone();
                    plus.positions[p][a] += h;
                    minus.positions[p][a] -= h;
                    // Force = -dU/dx.
                    let fd = -(energy(&plus, &field, &network) - energy(&minus, &field, &network))
                        / (2.0 * h);
                    assert!(
                        (forces[p][a] - fd).abs() < 1e-8,
                        "alpha {alpha} force {p} {a}: {} vs {fd}",
                        forces[p][a]
                    );
                    // Hessian column = -dF/dx.
                    let mut fp = vec![Vector::<2>::zeros(); n];
                    let mut fm = vec![Vector::<2>::zeros(); n];
                    network_forces(&network_contacts(&plus, &field, &network), &mut fp);
                    network_forces(&network_contacts(&minus, &field, &network), &mut fm);
                    for q in 0..n {
                        for b in 0..2 {
                            let fd = -(fp[q][b] - fm[q][b]) / (2.0 * h);
                            let m = hessian[(2 * q + b, 2 * p + a)];
                            assert!(
                                (m - fd).abs() < 1e-6 * (1.0 + m.abs()),
                                "alpha {alpha} H[{q}{b},{p}{a}] = {m} vs {fd}"
                            );
                        }
                    }
                }
            }
        }
    }
}
