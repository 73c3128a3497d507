//! FIRE, the Fast Inertial Relaxation Engine: Bitzek, Koskinen, Gähler,
//! Moseler and Gumbsch, PRL 97, 170201 (2006), integrated with the
//! semi-implicit Euler scheme and the half-step correction of "FIRE 2.0",
//! Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020).
//!
//! Stopping criteria (PHYSICS.md 4), checked before every step in this order:
//! 1. unjammed: potential energy per particle below
//!    `unjammed_energy_per_particle` (1e-30 eps by default, i.e. all overlaps
//!    have practically vanished: at the lowest pressure the protocol targets,
//!    1e-10, the energy per particle is still ~1e-17 for alpha = 2.5);
//!    checked first because a fully separated state also has zero force;
//! 2. converged: `((1/N) sum_i |f_i|)^2 < force_tol_sq` (1e-32 by default);
//! 3. the floating-point floor: the criterion of PHYSICS.md 4 asks for a mean
//!    force of 1e-16, which is at or below what double precision can represent
//!    for positions of magnitude `L`: moving a particle by one ulp of its
//!    coordinate (8.9e-16 for coordinates in [4, 8)) changes its force by
//!    about that much, and every pair force carries a rounding error of
//!    ~1e-16. Measured at N = 32 in 2D (L = 6.6): FIRE reaches
//!    `((1/N) sum |f|)^2` of 5e-32 to 1.2e-31 and then only fluctuates. So the
//!    minimization also stops, as [`MinimizerStatus::PrecisionFloor`], when
//!    the best value has not halved for `stall_window` iterations (halved
//!    relative to the value at the last halving, so a steady convergence is
//!    never taken for a stall) while it is already below the floor bound
//!    `(floor_factor eps_mach (L k_max + f_max))^2`, refreshed every
//!    `stall_window / 4` iterations as the contacts change,
//!    with `k_max = max U''` and `f_max = max |U'|` over the current contacts:
//!    the force change of a one-ulp move plus the rounding of a pair force.
//!    For alpha = 2 at L = 6.6 that is 5.5e-28 (observed floor 1e-31); for
//!    alpha > 2 the contacts are softer and the bound drops with them, so a
//!    slow but genuine convergence is never cut short.
//!    The best state seen is returned. Both outcomes are recorded per
//!    minimization, with the value reached;
//! 4. the iteration cap `max_iterations`: reported as
//!    [`MinimizerStatus::IterationCap`], never silent.
//!
//! [`minimize_to_handoff`] also stops, as [`MinimizerStatus::Handoff`], once
//! the largest force is below a given fraction of the mean contact force
//! (checked every [`HANDOFF_CHECK_EVERY`] iterations): the state is then close
//! enough for Newton's method (`crate::elastic::newton`) to finish it.
//!
//! [`minimize_with_step_control`] lets the time step follow the contacts'
//! stiffness ([`StepControl`]): the fixed `dt_max = 0.5` is the stability
//! limit of the stiffest alpha = 2 contacts, but for alpha > 2 the pair
//! stiffness `(alpha - 1) delta^(alpha - 2)` vanishes with the overlap, and
//! near jamming the limit `2 / sqrt(lambda_max)` lies 1e1 to 1e3 above it.

use crate::energy::ForceField;
use crate::space::{Packing, Vector};

/// FIRE settings. Masses are 1; times are in units of `sqrt(m sigma_s^2 / eps)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FireParams {
    /// Initial time step. Default 0.05: well inside the stability limit
    /// `2 / omega_max ~ 0.6` of the stiffest (alpha = 2, small-small) contacts.
    pub dt_start: f64,
    /// Largest time step, `10 dt_start` as Bitzek et al. recommend. Default 0.5.
    pub dt_max: f64,
    /// Smallest time step the decrease may reach, `0.02 dt_start` (FIRE 2.0).
    pub dt_min: f64,
    /// Steps with `F.v > 0` before dt may grow (`N_min`, Bitzek et al.: 5).
    pub n_min: u32,
    /// Time-step growth factor (Bitzek et al.: 1.1).
    pub f_inc: f64,
    /// Time-step decrease factor on `F.v <= 0` (Bitzek et al.: 0.5).
    pub f_dec: f64,
    /// Initial velocity-mixing parameter (Bitzek et al.: 0.1).
    pub alpha_start: f64,
    /// Decay of the mixing parameter (Bitzek et al.: 0.99).
    pub f_alpha: f64,
    /// Convergence: `((1/N) sum |f_i|)^2` below this (PHYSICS.md 4: 1e-32).
    pub force_tol_sq: f64,
    /// Unjammed exit: energy per particle below this (1e-30 eps).
    pub unjammed_energy_per_particle: f64,
    /// Iteration cap per minimization (default 2,000,000).
    pub max_iterations: u64,
    /// Iterations without halving the best mean force before the
    /// floating-point floor is declared (default 500: measured at N = 32, FIRE
    /// reaches the floor in a few hundred iterations and then only fluctuates).
    pub stall_window: u64,
    /// The floor may only be declared below
    /// `(floor_factor eps_mach (L k_max + f_max))^2` (default 16).
    pub floor_factor: f64,
}

impl Default for FireParams {
    fn default() -> Self {
        Self {
            dt_start: 0.05,
            dt_max: 0.5,
            dt_min: 0.001,
            n_min: 5,
            f_inc: 1.1,
            f_dec: 0.5,
            alpha_start: 0.1,
            f_alpha: 0.99,
            force_tol_sq: 1e-32,
            unjammed_energy_per_particle: 1e-30,
            max_iterations: 2_000_000,
            stall_window: 500,
            floor_factor: 16.0,
        }
    }
}

/// Why a [`FireParams`] is unusable.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FireParamsError {
    /// A setting that must be positive and finite is not.
    #[error("fire.{name} must be a positive finite number, got {value}")]
    NotPositive {
        /// The setting's field name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The time steps are out of order.
    #[error("fire time steps must satisfy dt_min <= dt_start <= dt_max")]
    TimeStepOrder {
        /// `dt_min`.
        dt_min: f64,
        /// `dt_start`.
        dt_start: f64,
        /// `dt_max`.
        dt_max: f64,
    },
    /// A growth factor is not above 1 or a decay factor not below 1.
    #[error("fire needs f_inc > 1 and f_dec, f_alpha, alpha_start < 1")]
    Factors,
    /// `max_iterations` is 0.
    #[error("fire.max_iterations must be at least 1")]
    NoIterations,
}

impl FireParams {
    /// Checks that every setting is finite and in range; the error names the
    /// offender.
    pub fn validate(&self) -> Result<(), FireParamsError> {
        let pos = [
            ("dt_start", self.dt_start),
            ("dt_max", self.dt_max),
            ("dt_min", self.dt_min),
            ("f_inc", self.f_inc),
            ("f_dec", self.f_dec),
            ("alpha_start", self.alpha_start),
            ("f_alpha", self.f_alpha),
            ("force_tol_sq", self.force_tol_sq),
            (
                "unjammed_energy_per_particle",
                self.unjammed_energy_per_particle,
            ),
            ("floor_factor", self.floor_factor),
        ];
        for (name, value) in pos {
            if !(value.is_finite() && value > 0.0) {
                return Err(FireParamsError::NotPositive { name, value });
            }
        }
        if self.dt_min > self.dt_start || self.dt_start > self.dt_max {
            return Err(FireParamsError::TimeStepOrder {
                dt_min: self.dt_min,
                dt_start: self.dt_start,
                dt_max: self.dt_max,
            });
        }
        if self.f_inc <= 1.0 || self.f_dec >= 1.0 || self.f_alpha >= 1.0 || self.alpha_start >= 1.0
        {
            return Err(FireParamsError::Factors);
        }
        if self.max_iterations == 0 {
            return Err(FireParamsError::NoIterations);
        }
        Ok(())
    }
}

/// A time-step ceiling from the Hessian's largest eigenvalue, and a cap on
/// how far a particle moves in one step (issue 19 item 2). The ceiling is
/// `courant * 2 / sqrt(lambda_bound)`, where `lambda_bound >= lambda_max`
/// is Gershgorin's bound on the Hessian (twice the largest sum over one
/// particle's contacts of the pair block's norm,
/// [`ForceField::hessian_row_bound`]), refreshed every `stall_window / 4`
/// iterations with the floor; it is never below `FireParams::dt_max` (for
/// alpha = 2 the ceiling is about `dt_max` already) and at most
/// `dt_ceiling`. A step that would move some particle further than
/// `max_move` (in small diameters) is shortened to that distance, so a new
/// contact deepens by at most that much per step between two refreshes of
/// the ceiling (FIRE's `F.v <= 0` reset catches a step that turns out too
/// long), and FIRE 2.0's half step back is never longer than half the
/// last move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepControl {
    /// Fraction of the stability limit `2 / sqrt(lambda_bound)`. Default
    /// 0.8: the bound is 1.9 to 2.2 times `lambda_max` in 2D and 2.7 to 3.5
    /// times in 3D (`tests/sim/fire_step.rs`), so the step stays below 0.6
    /// of the true limit `2 / sqrt(lambda_max)`.
    pub courant: f64,
    /// Largest move of a particle in one step, in small diameters.
    /// Default 0.02 (the neighbour skin is 0.3).
    pub max_move: f64,
    /// Largest time step. Default 50 (100 `dt_max`).
    pub dt_ceiling: f64,
}

impl Default for StepControl {
    fn default() -> Self {
        Self {
            courant: 0.8,
            max_move: 0.02,
            dt_ceiling: 50.0,
        }
    }
}

/// How a minimization ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MinimizerStatus {
    /// The force criterion was met.
    Converged,
    /// The energy per particle fell below the unjammed threshold.
    Unjammed,
    /// The force stopped decreasing at the floating-point floor (below
    /// `(floor_factor eps_mach L)^2`, see the module docs).
    PrecisionFloor,
    /// The iteration cap was reached first.
    IterationCap,
    /// Stopped early for Newton's method: the largest force fell below the
    /// hand-off fraction of the mean contact force.
    Handoff,
    /// Finished by Newton's method at fixed network: force balance at the
    /// rounding floor (see `crate::elastic::newton`).
    Newton,
    /// Newton's method was tried and could not finish the state (the
    /// protocol records why, format 1.3).
    NewtonFailed,
}

/// How often (in iterations) the hand-off test of [`minimize_to_handoff`]
/// measures the contact forces (it costs about one force evaluation).
pub const HANDOFF_CHECK_EVERY: u64 = 25;

/// Result of one minimization.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FireReport {
    /// Why it stopped.
    pub status: MinimizerStatus,
    /// FIRE steps taken (force evaluations minus one).
    pub iterations: u64,
    /// Final potential energy.
    pub energy: f64,
    /// Final `((1/N) sum_i |f_i|)^2`.
    pub mean_force_sq: f64,
}

/// `((1/N) sum_i |f_i|)^2`.
fn mean_force_sq<const D: usize>(forces: &[Vector<D>]) -> f64 {
    let m = forces.iter().map(|f| f.norm()).sum::<f64>() / forces.len().max(1) as f64;
    m * m
}

/// Minimizes the energy of `packing` at fixed box, in place, from rest.
pub fn minimize<const D: usize>(
    packing: &mut Packing<D>,
    field: &mut ForceField<D>,
    params: &FireParams,
) -> FireReport {
    minimize_to_handoff(packing, field, params, None)
}

/// [`minimize`], stopping early with [`MinimizerStatus::Handoff`] once
/// `max_i |f_i| < handoff * <|f_ij|>` (mean over the contacts) when
/// `handoff` is given.
pub fn minimize_to_handoff<const D: usize>(
    packing: &mut Packing<D>,
    field: &mut ForceField<D>,
    params: &FireParams,
    handoff: Option<f64>,
) -> FireReport {
    minimize_with_step_control(packing, field, params, handoff, None)
}

/// [`minimize_to_handoff`] with the time step following the contacts'
/// stiffness when `control` is given ([`StepControl`]).
pub fn minimize_with_step_control<const D: usize>(
    packing: &mut Packing<D>,
    field: &mut ForceField<D>,
    params: &FireParams,
    handoff: Option<f64>,
    control: Option<StepControl>,
) -> FireReport {
    let n = packing.len();
    // The largest time step: FIRE's own, or the stiffness ceiling.
    let ceiling = |packing: &Packing<D>, field: &mut ForceField<D>| match control {
        None => params.dt_max,
        Some(c) => {
            let bound = field.hessian_row_bound(packing);
            let limit = if bound > 0.0 {
                c.courant * 2.0 / bound.sqrt()
            } else {
                c.dt_ceiling
            };
            limit.clamp(params.dt_max, c.dt_ceiling.max(params.dt_max))
        }
    };
    let mut dt_top = ceiling(packing, field);
    let small = packing
        .diameters
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    // The last move's time step (the move cap may shorten it below dt).
    let mut last_step = f64::INFINITY;
    let mut v = vec![Vector::<D>::zeros(); n];
    let mut f = vec![Vector::<D>::zeros(); n];
    let mut energy = field.energy_forces(packing, &mut f);
    let mut dt = params.dt_start;
    let mut mix = params.alpha_start;
    let mut n_positive = 0u32;
    let unjammed = params.unjammed_energy_per_particle * n as f64;
    let mut iterations = 0u64;
    // Floor bound, evaluated when a stall is seen (see the module docs).
    let floor_bound = |packing: &Packing<D>, field: &mut ForceField<D>| {
        let (k, f) = field.stiffness_scale(packing);
        (params.floor_factor * f64::EPSILON * (packing.sim_box.box_len * k + f)).powi(2)
    };
    let mut floor = floor_bound(packing, field);
    // Best value so far, the iteration at which it last halved, and the best
    // state among those below the floor bound (the one a floor exit returns).
    let mut best = f64::INFINITY;
    let mut at_last_halving = f64::INFINITY;
    let mut last_halving = 0u64;
    let refresh_every = (params.stall_window / 4).max(1);
    let mut kept: Option<(f64, f64, Vec<Vector<D>>)> = None;
    loop {
        let fsq = mean_force_sq(&f);
        if iterations > 0 && iterations.is_multiple_of(refresh_every) {
            floor = floor_bound(packing, field);
            if control.is_some() {
                dt_top = ceiling(packing, field);
                dt = dt.min(dt_top);
            }
        }
        if let Some(h) = handoff
            && iterations.is_multiple_of(HANDOFF_CHECK_EVERY)
            && energy >= unjammed
        {
            let scales = field.force_scales(packing);
            let fmax = f.iter().fold(0.0f64, |m, f| m.max(f.norm()));
            if scales.contacts > 0 && fmax < h * scales.f_mean {
                return FireReport {
                    status: MinimizerStatus::Handoff,
                    iterations,
                    energy,
                    mean_force_sq: fsq,
                };
            }
        }
        if fsq < best {
            if fsq < 0.5 * at_last_halving {
                last_halving = iterations;
                at_last_halving = fsq;
            }
            best = fsq;
            if fsq < floor {
                match &mut kept {
                    Some(k) => {
                        k.0 = fsq;
                        k.1 = energy;
                        k.2.copy_from_slice(&packing.positions);
                    }
                    None => kept = Some((fsq, energy, packing.positions.clone())),
                }
            }
        }
        let stalled = iterations - last_halving >= params.stall_window;
        let status = if energy < unjammed {
            Some(MinimizerStatus::Unjammed)
        } else if fsq < params.force_tol_sq {
            Some(MinimizerStatus::Converged)
        } else if stalled && kept.as_ref().is_some_and(|k| k.0 == best) && {
            floor = floor_bound(packing, field);
            best < floor
        } {
            let (value, energy, positions) = kept.take().unwrap_or_default();
            packing.positions = positions;
            return FireReport {
                status: MinimizerStatus::PrecisionFloor,
                iterations,
                energy,
                mean_force_sq: value,
            };
        } else if iterations >= params.max_iterations {
            Some(MinimizerStatus::IterationCap)
        } else {
            None
        };
        if let Some(status) = status {
            return FireReport {
                status,
                iterations,
                energy,
                mean_force_sq: fsq,
            };
        }
        let power: f64 = f.iter().zip(&v).map(|(f, v)| f.dot(v)).sum();
        if power > 0.0 {
            n_positive += 1;
            if n_positive > params.n_min {
                dt = (dt * params.f_inc).min(dt_top);
                mix *= params.f_alpha;
            }
        } else {
            n_positive = 0;
            dt = (dt * params.f_dec).max(params.dt_min);
            mix = params.alpha_start;
            // FIRE 2.0: step back half a step before stopping (half the
            // last move at most, when the move cap shortened it).
            let back = (0.5 * dt).min(0.5 * last_step);
            for (x, v) in packing.positions.iter_mut().zip(&mut v) {
                *x -= *v * back;
                *v = Vector::<D>::zeros();
            }
        }
        // Semi-implicit Euler with velocity mixing v <- (1-a) v + a |v| F^.
        for (v, f) in v.iter_mut().zip(&f) {
            *v += *f * dt;
        }
        let vnorm: f64 = v.iter().map(|v| v.norm_squared()).sum::<f64>().sqrt();
        let fnorm: f64 = f.iter().map(|f| f.norm_squared()).sum::<f64>().sqrt();
        if fnorm > 0.0 {
            let scale = mix * vnorm / fnorm;
            for (v, f) in v.iter_mut().zip(&f) {
                *v = *v * (1.0 - mix) + *f * scale;
            }
        }
        // The move cap shortens this step only; dt itself is kept.
        let step = match control {
            Some(c) => {
                let vmax = v.iter().fold(0.0f64, |m, v| m.max(v.norm()));
                let reach = c.max_move * small;
                if vmax * dt > reach { reach / vmax } else { dt }
            }
            None => dt,
        };
        for (x, v) in packing.positions.iter_mut().zip(&v) {
            *x += *v * step;
        }
        last_step = step;
        energy = field.energy_forces(packing, &mut f);
        iterations += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::PowerLaw;
    use crate::space::{NeighborParams, SimBox};

    #[test]
    fn relaxes_an_overlapping_pair_to_contact_and_reports_the_cap() {
        let mut p = Packing::<2> {
            positions: vec![Vector::<2>::new(1.0, 1.0), Vector::<2>::new(1.5, 1.0)],
            diameters: vec![1.0, 1.0],
            sim_box: SimBox::new(10.0),
        };
        let mut ff = ForceField::new(
            PowerLaw::new(2.0).expect("valid"),
            1.0,
            NeighborParams::default(),
        );
        let r = minimize(&mut p, &mut ff, &FireParams::default());
        assert_eq!(r.status, MinimizerStatus::Unjammed);
        assert!((p.positions[1] - p.positions[0]).norm() >= 1.0 - 1e-14);
        let mut q = Packing::<2> {
            positions: vec![Vector::<2>::new(1.0, 1.0), Vector::<2>::new(1.5, 1.0)],
            diameters: vec![1.0, 1.0],
            sim_box: SimBox::new(10.0),
        };
        let capped = FireParams {
            max_iterations: 3,
            ..FireParams::default()
        };
        let r = minimize(&mut q, &mut ff, &capped);
        assert_eq!(r.status, MinimizerStatus::IterationCap);
        assert_eq!(r.iterations, 3);
        assert!(FireParams::default().validate().is_ok());
        assert!(
            FireParams {
                f_dec: 1.5,
                ..FireParams::default()
            }
            .validate()
                == Err(FireParamsError::Factors)
        );
    }
}
