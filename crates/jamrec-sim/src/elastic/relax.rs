//! `jamrec moduli --relax`: a packing brought from elsewhere relaxed to
//! force balance on jamrec's potential before it is measured, with the
//! minimizers of the protocol (PHYSICS.md 4 and 9): Newton's method at
//! fixed network first (a packing that is balanced up to the rounding of
//! another code or of a file is one or two Newton steps from jamrec's
//! floor); where Newton cannot finish it (a network that changes, a
//! saddle, too far from balance), FIRE to its own stop and Newton once more
//! from there. Rattlers end at the centre of their cages either way.

use super::newton::{NewtonParams, NewtonStatus, newton_polish};
use crate::energy::{ForceField, Observables, PowerLaw};
use crate::minimize::{FireParams, MinimizerStatus, minimize, place_rattlers};
use crate::space::{NeighborParams, Packing};

/// How a relaxation went (`jamrec moduli --relax`; part of its report).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RelaxReport {
    /// What finished the packing: `newton` (Newton alone), `fire+newton`,
    /// or `fire` (Newton could not finish FIRE's state: the force balance
    /// of the report says how far from balance it is).
    pub method: &'static str,
    /// How the last Newton solve ended ([`NewtonStatus`] in snake case).
    pub newton: &'static str,
    /// Newton steps accepted (both solves).
    pub newton_steps: u32,
    /// Hessian factorizations (both solves).
    pub factorizations: u32,
    /// FIRE iterations (0 when Newton alone finished it).
    pub fire_iterations: u64,
    /// How FIRE stopped, when it ran ([`MinimizerStatus`] in snake case).
    pub fire: Option<&'static str>,
    /// Largest displacement of a particle from the packing as given (units
    /// of sigma_s; rattlers included).
    pub max_displacement: f64,
}

/// Why a packing could not be relaxed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RelaxError {
    /// FIRE relaxed every overlap away (or no particle keeps a backbone):
    /// the packing does not jam at this packing fraction, and there is no
    /// force-balanced state to measure.
    #[error(
        "--relax: the packing does not jam at phi = {phi}: relaxed, it has no contacts left to carry a pressure (P = 0), so there is no force-balanced state to measure"
    )]
    Unjammed {
        /// Its packing fraction.
        phi: f64,
    },
}

/// Snake-case name of a Newton outcome, as reported.
#[must_use]
pub fn newton_status_name(s: NewtonStatus) -> &'static str {
    match s {
        NewtonStatus::Converged => "converged",
        NewtonStatus::Stalled => "stalled",
        NewtonStatus::NotPositiveDefinite => "not_positive_definite",
        NewtonStatus::NetworkChanged => "network_changed",
        NewtonStatus::NoBackbone => "no_backbone",
        NewtonStatus::StepCap => "step_cap",
        NewtonStatus::RattlerPressing => "rattler_pressing",
    }
}

/// Snake-case name of a FIRE outcome, as reported.
#[must_use]
pub fn fire_status_name(s: MinimizerStatus) -> &'static str {
    match s {
        MinimizerStatus::Converged => "converged",
        MinimizerStatus::Unjammed => "unjammed",
        MinimizerStatus::IterationCap => "iteration_cap",
        MinimizerStatus::PrecisionFloor => "precision_floor",
        MinimizerStatus::Handoff => "handoff",
        MinimizerStatus::Newton => "newton",
        MinimizerStatus::NewtonFailed => "newton_failed",
    }
}

/// Adds a Newton solve to `report`.
fn tally(r: &super::NewtonReport, report: &mut RelaxReport) {
    report.newton = newton_status_name(r.status);
    report.newton_steps += r.steps;
    report.factorizations += r.factorizations;
}

/// Relaxes `packing` in place at fixed box with the power law of exponent
/// `alpha` (see the module docs): Newton (`newton`), else FIRE (`fire`)
/// and Newton again; when the second Newton fails too, FIRE's state with
/// its rattlers placed.
///
/// # Errors
/// [`RelaxError::Unjammed`] when FIRE finds the packing unjammed or the
/// relaxed packing has no backbone; `packing` is left as given.
///
/// # Panics
/// If `alpha` is not a finite number `>= 2` (packing files are validated).
pub fn relax_packing<const D: usize>(
    packing: &mut Packing<D>,
    alpha: f64,
    fire: &FireParams,
    newton: &NewtonParams,
) -> Result<RelaxReport, RelaxError> {
    let potential = PowerLaw::new(alpha)
        .unwrap_or_else(|| panic!("alpha must be finite and >= 2, got {alpha}"));
    let mut field = ForceField::new(potential, packing.max_diameter(), NeighborParams::default());
    let given = packing.clone();
    let unjammed = || RelaxError::Unjammed { phi: given.phi() };
    let mut report = RelaxReport {
        method: "newton",
        newton: "",
        newton_steps: 0,
        factorizations: 0,
        fire_iterations: 0,
        fire: None,
        max_displacement: 0.0,
    };
    let mut p = given.clone();
    let r = newton_polish(&mut p, &mut field, newton);
    tally(&r, &mut report);
    let relaxed = if r.status == NewtonStatus::Converged {
        p
    } else {
        let mut q = given.clone();
        let fr = minimize(&mut q, &mut field, fire);
        report.fire_iterations = fr.iterations;
        report.fire = Some(fire_status_name(fr.status));
        if fr.status == MinimizerStatus::Unjammed {
            return Err(unjammed());
        }
        let mut p = q.clone();
        let r = newton_polish(&mut p, &mut field, newton);
        tally(&r, &mut report);
        if r.status == NewtonStatus::Converged {
            report.method = "fire+newton";
            p
        } else {
            report.method = "fire";
            let obs = Observables::measure(&q, &mut field);
            if !obs.backbone.is_empty() {
                place_rattlers(&mut q, &obs.rattler);
            }
            q
        }
    };
    if Observables::measure(&relaxed, &mut field)
        .backbone
        .is_empty()
    {
        return Err(unjammed());
    }
    report.max_displacement = relaxed
        .positions
        .iter()
        .zip(&given.positions)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    *packing = relaxed;
    Ok(report)
}
