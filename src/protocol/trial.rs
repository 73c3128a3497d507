//! A minimized packing with its measurements.

use crate::energy::{ContactNetwork, ForceField, Observables};
use crate::minimize::FireReport;
use crate::space::Packing;

/// A packing after a minimization, measured.
#[derive(Clone, Debug)]
pub struct Trial<const D: usize> {
    /// The minimized packing.
    pub packing: Packing<D>,
    /// Its observables.
    pub obs: Observables<D>,
    /// How its minimization ended.
    pub report: FireReport,
}

impl<const D: usize> Trial<D> {
    /// Measures a minimized packing.
    #[must_use]
    pub fn measure(packing: Packing<D>, report: FireReport, field: &mut ForceField<D>) -> Self {
        let obs = Observables::measure(&packing, field);
        Self {
            packing,
            obs,
            report,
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
