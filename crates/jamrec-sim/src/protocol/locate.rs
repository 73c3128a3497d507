//! The next contact change along one state's family, located on its own
//! (outside a trajectory): the refinement of [`super::refine`] run from a
//! given packing towards a given packing fraction.
//!
//! It is what the Newton protocol does between two ladder states, offered
//! for a packing the caller built (a crystal whose gap-closing phi is known
//! in closed form, a state read from a recording). The messages the
//! refinement emits are counted, not kept.

use super::context::{Context, Counters};
use super::refine::{Refinement, refine_in_phi};
use super::state::LabeledState;
use super::{InvalidParams, ProtocolError, ProtocolMode, RelaxedState, RunParams};
use crate::energy::{ForceField, PowerLaw};
use crate::record::NullSink;
use crate::space::Packing;

/// A located change: the two states a few ulps of phi apart around it.
#[derive(Clone, Debug)]
pub struct LocatedChange<const D: usize> {
    /// The last state on the starting state's network.
    pub lower: RelaxedState<D>,
    /// The first state on another network.
    pub upper: RelaxedState<D>,
    /// How the refinement went (trials, widths, the event).
    pub refinement: Refinement,
    /// Work done (minimizations, Newton steps, factorizations).
    pub counters: Counters,
}

/// Relaxes `packing` (Newton's method, FIRE if needed) with `params`'
/// potential and protocol settings, relaxes it compressed affinely to
/// `phi_max`, and when the two networks differ locates the first change
/// between them to [`super::refine::REFINE_ULPS`] ulps of phi. `Ok(None)`:
/// the network at `phi_max` is the starting one.
///
/// # Errors
/// [`ProtocolError::InvalidParams`] for a `params` that does not validate,
/// another dimension, a reference-mode `params` or `phi_max` not above the
/// packing's phi; the minimizers' errors (a box too small for the cutoff).
pub fn locate_change<const D: usize>(
    packing: Packing<D>,
    params: &RunParams,
    phi_max: f64,
) -> Result<Option<LocatedChange<D>>, ProtocolError> {
    params.validate()?;
    if params.dim != D {
        return Err(InvalidParams::LocateEngineDim {
            dim: params.dim,
            engine: D,
        }
        .into());
    }
    if params.protocol.mode != ProtocolMode::Newton {
        return Err(InvalidParams::LocateNeedsNewton.into());
    }
    if phi_max.partial_cmp(&packing.phi()) != Some(std::cmp::Ordering::Greater) {
        return Err(InvalidParams::PhiMaxNotAbove {
            phi_max,
            phi: packing.phi(),
        }
        .into());
    }
    super::run::sequential_linear_algebra();
    let potential = PowerLaw::new(params.alpha).ok_or(InvalidParams::Alpha {
        alpha: params.alpha,
    })?;
    let field = ForceField::new(potential, packing.max_diameter(), params.neighbors);
    let mut sink = NullSink;
    let mut ctx = Context {
        params,
        field,
        sink: &mut sink,
        counters: Counters::default(),
    };
    let lower = ctx.relax(packing, true)?;
    let mut compressed = lower.packing.clone();
    compressed.scale_to_phi(phi_max);
    let upper = ctx.relax(compressed, true)?;
    if ctx.bracket_network(&upper) == ctx.bracket_network(&lower) {
        return Ok(None);
    }
    let label = |trial: RelaxedState<D>| LabeledState {
        state: trial,
        target: 0.0,
        step: 0,
    };
    let (mut a, mut b) = (label(lower), label(upper));
    let refinement = refine_in_phi(&mut ctx, &mut a, &mut b, 0)?;
    Ok(Some(LocatedChange {
        lower: a.state,
        upper: b.state,
        refinement,
        counters: ctx.counters,
    }))
}
