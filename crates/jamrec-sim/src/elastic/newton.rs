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
//! Rattlers are not in the Hessian. Before every step each rattler that
//! still touches a neighbour is relaxed alone, by Newton steps on its own
//! `d x d` stiffness with the neighbours fixed (at most
//! [`RATTLER_ITERATIONS`]; a single contact is opened exactly), so that no
//! rattler pushes on the backbone; the network compared between steps is the
//! backbone's (with the rattler set), and a rattler that still carries a
//! force above the floor at the end makes the result [`NewtonStatus::Stalled`].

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

fn merit<const D: usize>(forces: &[Vector<D>], rattler: &[bool]) -> f64 {
    forces
        .iter()
        .zip(rattler)
        .filter(|(_, r)| !**r)
        .map(|(f, _)| f.norm_squared())
        .sum()
}

/// Iterations of the relaxation of one rattler.
pub const RATTLER_ITERATIONS: u32 = 50;

/// The backbone network and the rattler set: what Newton keeps fixed.
fn network<const D: usize>(obs: &Observables<D>) -> (Vec<(u32, u32)>, Vec<u32>) {
    (obs.network(), obs.rattler_indices())
}

/// Relaxes every rattler in contact alone, neighbours fixed (see the module
/// docs). Returns whether anything moved.
fn relax_rattlers<const D: usize>(
    packing: &mut Packing<D>,
    field: &mut ForceField<D>,
    obs: &Observables<D>,
) -> bool {
    let mut touching: Vec<usize> = obs
        .contacts
        .iter()
        .flat_map(|c| [c.i, c.j])
        .filter(|&k| obs.rattler[k])
        .collect();
    touching.sort_unstable();
    touching.dedup();
    if touching.is_empty() {
        return false;
    }
    field.refresh(packing);
    let potential = *field.potential();
    let neighbours = |k: usize, pairs: &[[u32; 2]]| -> Vec<usize> {
        pairs
            .iter()
            .filter_map(|&[i, j]| {
                let (i, j) = (i as usize, j as usize);
                if i == k {
                    Some(j)
                } else if j == k {
                    Some(i)
                } else {
                    None
                }
            })
            .collect()
    };
    let mut moved = false;
    for k in touching {
        let near = neighbours(k, field.pairs());
        for _ in 0..RATTLER_ITERATIONS {
            let mut f = Vector::<D>::zeros();
            let mut h = nalgebra::SMatrix::<f64, D, D>::zeros();
            let mut contacts = 0;
            let mut last = (Vector::<D>::zeros(), 0.0, 0.0);
            for &j in &near {
                let rij = packing
                    .sim_box
                    .min_image(packing.positions[k] - packing.positions[j]);
                let r = rij.norm();
                let sigma = 0.5 * (packing.diameters[k] + packing.diameters[j]);
                let t = potential.pair(r, sigma);
                if t.du == 0.0 {
                    continue;
                }
                contacts += 1;
                let n = rij / r;
                f -= n * t.du;
                h += n * n.transpose() * t.d2u
                    + (nalgebra::SMatrix::<f64, D, D>::identity() - n * n.transpose()) * (t.du / r);
                last = (n, r, sigma);
            }
            if contacts == 0 || f.norm() == 0.0 {
                break;
            }
            let step = if contacts == 1 {
                // One contact: open it exactly (plus one ulp of sigma).
                last.0 * ((last.2 - last.1) + f64::EPSILON * last.2)
            } else {
                match h.cholesky() {
                    Some(c) => c.solve(&f),
                    None => f * (1.0 / h.norm().max(f64::MIN_POSITIVE)),
                }
            };
            if step.norm() == 0.0 || !step.iter().all(|x| x.is_finite()) {
                break;
            }
            packing.positions[k] += step;
            moved = true;
        }
    }
    moved
}

/// Converged, unless a rattler still carries a force above the floor.
fn rattlers_status<const D: usize>(
    forces: &[Vector<D>],
    obs: &Observables<D>,
    bal: &ForceBalance,
    params: &NewtonParams,
) -> NewtonStatus {
    let worst = forces
        .iter()
        .zip(&obs.rattler)
        .filter(|(_, r)| **r)
        .fold(0.0f64, |m, (f, _)| m.max(f.norm()));
    if worst <= params.accept_floor_units * bal.floor_ratio * bal.mean_contact_force {
        NewtonStatus::Converged
    } else {
        NewtonStatus::Stalled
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
    if relax_rattlers(packing, field, &obs) {
        field.energy_forces(packing, &mut forces);
        report.force_evals += 1;
        obs = Observables::measure(packing, field);
        if network(&obs) != fixed {
            report.status = NewtonStatus::NetworkChanged;
            return report;
        }
    }
    report.balance = force_balance(packing, &obs, &forces);
    let volume = packing.sim_box.volume();
    let mut trial_forces = vec![Vector::<D>::zeros(); n];
    loop {
        let bal = report.balance;
        if bal.max_force_ratio <= params.converged_floor_units * bal.floor_ratio {
            report.status = rattlers_status(&forces, &obs, &bal, params);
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
            // A backbone particle may close on a rattler: the rattler gives
            // way (it is relaxed alone) before the step is judged.
            let trial_obs = Observables::measure(&trial, field);
            relax_rattlers(&mut trial, field, &trial_obs);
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
                rattlers_status(&forces, &obs, &bal, params)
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
        report.balance = force_balance(packing, &obs, &forces);
    }
}
