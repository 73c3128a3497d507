//! The states the protocol handles: a minimized packing with its
//! measurements ([`RelaxedState`]), and the same with the labels it is
//! recorded under ([`LabeledState`]).

use crate::elastic::{ForceBalance, NewtonStatus, force_balance};
use crate::energy::{ContactNetwork, ForceField, Observables};
use crate::minimize::FireReport;
use crate::space::{Packing, Vector};

/// A packing after a minimization (FIRE, Newton's method or both), measured:
/// what every relaxation of the protocol returns, whether the state is then
/// accepted, rejected as an overshoot or kept as a bracket end.
#[derive(Clone, Debug)]
pub struct RelaxedState<const D: usize> {
    /// The minimized packing.
    pub packing: Packing<D>,
    /// Its observables.
    pub obs: Observables<D>,
    /// How its minimization ended (FIRE iterations; status `Newton` when
    /// Newton's method finished it).
    pub report: FireReport,
    /// Force balance on the physical scale.
    pub balance: ForceBalance,
    /// Newton steps of this minimization.
    pub newton_steps: u32,
    /// Hessian factorizations of this minimization.
    pub factorizations: u32,
    /// Force evaluations of this minimization (FIRE and Newton).
    pub force_evaluations: u64,
    /// How its last Newton solve ended (`None`: Newton was not tried).
    pub newton: Option<NewtonStatus>,
    /// FIRE reached its iteration cap on the way (Newton may have finished
    /// the state after it).
    pub fire_capped: bool,
}

impl<const D: usize> RelaxedState<D> {
    /// Measures a minimized packing.
    #[must_use]
    pub fn measure(packing: Packing<D>, report: FireReport, field: &mut ForceField<D>) -> Self {
        let obs = Observables::measure(&packing, field);
        let mut forces = vec![Vector::<D>::zeros(); packing.len()];
        field.energy_forces(&packing, &mut forces);
        let balance = force_balance(&packing, &obs);
        let m = forces.iter().map(|f| f.norm()).sum::<f64>() / forces.len().max(1) as f64;
        let report = FireReport {
            mean_force_sq: m * m,
            energy: obs.energy,
            ..report
        };
        Self {
            packing,
            obs,
            report,
            balance,
            newton_steps: 0,
            factorizations: 0,
            force_evaluations: 0,
            newton: None,
            fire_capped: report.status == crate::minimize::MinimizerStatus::IterationCap,
        }
    }

    /// Pressure `P`.
    #[must_use]
    pub fn pressure(&self) -> f64 {
        self.obs.pressure
    }

    /// Packing fraction.
    #[must_use]
    pub fn phi(&self) -> f64 {
        self.packing.phi()
    }

    /// Backbone contact network.
    #[must_use]
    pub fn network(&self) -> ContactNetwork {
        self.obs.network()
    }
}

/// A relaxed state with the labels its messages carry: the target pressure
/// it was reached for and the step clock of the step that produced it. The
/// ladder's accepted states, the state a run resumes from and the ends of a
/// bracket are labeled states (an end moved in phi by the refinement keeps
/// the target of the end it replaces; a change located on its own, by
/// [`locate_change`](super::locate_change), labels its ends with target and
/// step 0).
#[derive(Clone, Debug)]
pub struct LabeledState<const D: usize> {
    /// The state.
    pub state: RelaxedState<D>,
    /// The target pressure it was reached for.
    pub target: f64,
    /// The step clock of the step that produced it.
    pub step: u64,
}
