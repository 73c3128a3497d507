//! A minimized packing with its measurements.

use crate::elastic::{ForceBalance, force_balance};
use crate::energy::{ContactNetwork, ForceField, Observables};
use crate::minimize::FireReport;
use crate::space::{Packing, Vector};

/// A packing after a minimization, measured.
#[derive(Clone, Debug)]
pub struct Trial<const D: usize> {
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
}

impl<const D: usize> Trial<D> {
    /// Measures a minimized packing.
    #[must_use]
    pub fn measure(packing: Packing<D>, report: FireReport, field: &mut ForceField<D>) -> Self {
        let obs = Observables::measure(&packing, field);
        let mut forces = vec![Vector::<D>::zeros(); packing.len()];
        field.energy_forces(&packing, &mut forces);
        let balance = force_balance(&packing, &obs, &forces);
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
