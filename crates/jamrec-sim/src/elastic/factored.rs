//! One factorization of a state's pinned backbone Hessian, shared by what
//! needs it at that state: the stability check, the family tangent (and the
//! next event predicted along it), the soft spots and the analytic moduli.
//! Each would factor the same matrix again; built once, it is one Hessian
//! factorization per state.

use super::Backbone;
use super::hessian::{HessianError, PinnedFactor};
use crate::energy::Observables;

/// A state's backbone and the Cholesky factorization of its pinned Hessian
/// (or why there is none).
pub struct Factored<const D: usize> {
    /// The backbone.
    pub bb: Backbone<D>,
    /// Its pinned Hessian's factorization: `Err(NoBackbone)` when there is
    /// nothing to factor, another error when it is not positive definite.
    /// Shared, so that the next event predicted from it can carry it to the
    /// continuation's trials (their chord Newton, [`super::newton_fixed`]).
    pub factor: Result<std::sync::Arc<PinnedFactor<D>>, HessianError>,
}

impl<const D: usize> Factored<D> {
    /// Builds the backbone of `obs` (box volume `volume`) and factors it.
    #[must_use]
    pub fn new(obs: &Observables<D>, volume: f64) -> Self {
        let bb = Backbone::new(obs, volume);
        let factor = PinnedFactor::new(&bb).map(std::sync::Arc::new);
        Self { bb, factor }
    }

    /// Whether a factorization was attempted (there is a backbone).
    #[must_use]
    pub fn attempted(&self) -> bool {
        !matches!(self.factor, Err(HessianError::NoBackbone))
    }

    /// The pinned Hessian is positive definite, or there is no backbone
    /// (nothing to be unstable).
    #[must_use]
    pub fn stable(&self) -> bool {
        matches!(self.factor, Ok(_) | Err(HessianError::NoBackbone))
    }
}
