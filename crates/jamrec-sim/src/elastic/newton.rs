//! Newton's method at fixed contact network (PHYSICS.md 9).
//!
//! Between contact changes the energy is smooth, so from a state close to a
//! minimum (a FIRE hand-off, or an accepted state compressed by a small step)
//! Newton steps `x <- x + t dx`, `M dx = F`, with `M` the pinned backbone
//! Hessian ([`PinnedFactor`]) and `F` the net forces, reach force balance at
//! the rounding floor in a few iterations. Safeguards:
//! - merit function: the squared force norm over non-rattlers (the energy
//!   cannot resolve the last digits: `dU < eps_mach U` there); a step is
//!   halved (up to `backtracks` times) until the merit decreases;
//! - a Hessian that is not positive definite (a saddle, an instability) ends
//!   the iteration with [`NewtonStatus::NotPositiveDefinite`];
//! - a step that changes the contact network (any overlapping pair, rattlers
//!   included) is refused and ends it with [`NewtonStatus::NetworkChanged`];
//!   the packing is left at the last state of the old network.
//!
//! It stops when the largest backbone force is at most
//! `converged_floor_units` times its rounding floor ([`ForceBalance`]), or
//! when no step decreases the merit any more (then converged if within
//! `accept_floor_units` of the floor, stalled otherwise).
//!
//! Rattlers are not in the Hessian. At the start and before every step is
//! judged, every rattler is placed at the centre of its cage with the
//! backbone frozen ([`crate::minimize::place_rattlers`]): it then carries no
//! force, and where it sits depends on the cage alone, not on the history
//! of the minimization. The network compared between steps is the
//! backbone's (with the rattler set); a rattler that still presses on a
//! neighbour at the end (no force-free place in its cage) makes the result
//! [`NewtonStatus::RattlerPressing`]. Force balance is judged on the
//! backbone's own contacts ([`force_balance`]).

use super::Backbone;
use super::balance::{ForceBalance, force_balance};
use super::hessian::{HessianError, PinnedFactor};
use crate::energy::{ForceField, Observables};
use crate::space::{Packing, Vector};

/// Settings of Newton's method.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NewtonParams {
    /// Largest number of Newton steps (factorizations). Default 12.
    pub max_steps: u32,
    /// Step halvings before a step is given up. Default 6.
    pub backtracks: u32,
    /// Stop as soon as the force ratio is within this many floors. Default 1.
    pub converged_floor_units: f64,
    /// When no step helps any more, converged if within this many floors
    /// (the target, 4), stalled otherwise.
    pub accept_floor_units: f64,
}

impl Default for NewtonParams {
    fn default() -> Self {
        Self {
            max_steps: 12,
            backtracks: 6,
            converged_floor_units: 1.0,
            accept_floor_units: 4.0,
        }
    }
}

/// How Newton's method ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NewtonStatus {
    /// Force balance within the floor criterion. Not a test of stability:
    /// the state it ends on is not factored (a saddle just past a contact
    /// opening converges too; the Newton protocol checks a change's upper
    /// end itself, `protocol::refine`).
    Converged,
    /// No step decreased the force any more, above `accept_floor_units`.
    Stalled,
    /// The pinned Hessian was not positive definite.
    NotPositiveDefinite,
    /// A step would change the contact network.
    NetworkChanged,
    /// No backbone (all rattlers): nothing to balance.
    NoBackbone,
    /// `max_steps` reached above the floor criterion.
    StepCap,
    /// Balanced, but a particle the rattler rule removes still presses on a
    /// neighbour after it was placed in its cage (an overlap above the
    /// rounding level): a saddle, not a balanced state (issue 18).
    RattlerPressing,
}

/// Result of one Newton solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonReport {
    /// Why it stopped.
    pub status: NewtonStatus,
    /// Newton steps accepted.
    pub steps: u32,
    /// Force evaluations.
    pub force_evals: u64,
    /// Hessian factorizations.
    pub factorizations: u32,
    /// Force balance of the final state.
    pub balance: ForceBalance,
}

/// Newton's merit function: the squared net force over the non-rattlers.
pub(super) fn merit<const D: usize>(forces: &[Vector<D>], rattler: &[bool]) -> f64 {
    forces
        .iter()
        .zip(rattler)
        .filter(|(_, r)| !**r)
        .map(|(f, _)| f.norm_squared())
        .sum()
}

/// The backbone network and the rattler set: what Newton keeps fixed.
fn network<const D: usize>(obs: &Observables<D>) -> (Vec<(u32, u32)>, Vec<u32>) {
    (obs.network(), obs.rattler_indices())
}

/// Places every rattler at the centre of its cage, the backbone frozen
/// ([`crate::minimize::place_rattlers`]). Returns whether anything moved.
fn place<const D: usize>(packing: &mut Packing<D>, obs: &Observables<D>) -> bool {
    // The first sweep moves every rattler that moves at all (the sweeps stop
    // once one moves none).
    crate::minimize::place_rattlers(packing, &obs.rattler).max_move > 0.0
}

/// Converged, unless a rattler still presses on a neighbour: an overlap
/// above the rounding level after it was placed in its cage
/// ([`Observables::rattler_pressing`]). The rule removed it, yet it carries
/// force: no force-free place is left to it with the backbone where it is,
/// and the state is a saddle, not a balanced state.
fn rattlers_status<const D: usize>(obs: &Observables<D>) -> NewtonStatus {
    if obs.rattler_pressing() {
        NewtonStatus::RattlerPressing
    } else {
        NewtonStatus::Converged
    }
}

/// Runs Newton's method on `packing` in place (see the module docs).
pub fn newton_polish<const D: usize>(
    packing: &mut Packing<D>,
    field: &mut ForceField<D>,
    params: &NewtonParams,
) -> NewtonReport {
    let n = packing.len();
    let mut forces = vec![Vector::<D>::zeros(); n];
    field.energy_forces(packing, &mut forces);
    let mut report = NewtonReport {
        status: NewtonStatus::StepCap,
        steps: 0,
        force_evals: 1,
        factorizations: 0,
        balance: ForceBalance::default(),
    };
    let mut obs = Observables::measure(packing, field);
    if obs.backbone.is_empty() {
        // Nothing rigid to balance (an unjammed packing): FIRE's business.
        report.status = NewtonStatus::NoBackbone;
        return report;
    }
    let fixed = network(&obs);
    if place(packing, &obs) {
        field.energy_forces(packing, &mut forces);
        report.force_evals += 1;
        obs = Observables::measure(packing, field);
        if network(&obs) != fixed {
            report.status = NewtonStatus::NetworkChanged;
            return report;
        }
    }
    report.balance = force_balance(packing, &obs);
    let volume = packing.sim_box.volume();
    let mut trial_forces = vec![Vector::<D>::zeros(); n];
    loop {
        let bal = report.balance;
        if bal.max_force_ratio <= params.converged_floor_units * bal.floor_ratio {
            report.status = rattlers_status(&obs);
            return report;
        }
        if report.factorizations >= params.max_steps {
            report.status = NewtonStatus::StepCap;
            return report;
        }
        let bb = Backbone::new(&obs, volume);
        let factor = match PinnedFactor::new(&bb) {
            Ok(f) => f,
            Err(HessianError::NoBackbone) => {
                report.status = NewtonStatus::NoBackbone;
                return report;
            }
            Err(_) => {
                report.status = NewtonStatus::NotPositiveDefinite;
                return report;
            }
        };
        report.factorizations += 1;
        let dx = factor.solve(&forces);
        let m0 = merit(&forces, &obs.rattler);
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..=params.backtracks {
            let mut trial = packing.clone();
            for (x, d) in trial.positions.iter_mut().zip(&dx) {
                *x += *d * t;
            }
            // A backbone particle may close on a rattler: the rattlers are
            // placed in their cages again before the step is judged.
            let trial_obs = Observables::measure(&trial, field);
            place(&mut trial, &trial_obs);
            field.energy_forces(&trial, &mut trial_forces);
            report.force_evals += 1;
            if merit(&trial_forces, &obs.rattler) < m0 {
                accepted = Some(trial);
                break;
            }
            t *= 0.5;
        }
        let Some(trial) = accepted else {
            report.status = if bal.in_floor_units() <= params.accept_floor_units {
                rattlers_status(&obs)
            } else {
                NewtonStatus::Stalled
            };
            return report;
        };
        let trial_obs = Observables::measure(&trial, field);
        if network(&trial_obs) != fixed {
            report.status = NewtonStatus::NetworkChanged;
            return report;
        }
        *packing = trial;
        std::mem::swap(&mut forces, &mut trial_forces);
        obs = trial_obs;
        report.steps += 1;
        report.balance = force_balance(packing, &obs);
    }
}
