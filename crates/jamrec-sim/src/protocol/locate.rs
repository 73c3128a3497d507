//! The next contact change along one state's family, located on its own
//! (outside a trajectory): the refinement of [`super::refine`] run from a
//! given packing towards a given packing fraction.
//!
//! It is what the Newton protocol does on its way to a ladder target, offered
//! for a packing the caller built (a crystal whose gap-closing phi is known
//! in closed form, a state read from a recording). The messages the
//! refinement emits are counted, not kept.

use super::context::{Context, Counters};
use super::refine::{Refinement, family_trial, refine_in_phi};
use super::state::LabeledState;
use super::walk::upper_bound;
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
/// potential and protocol settings, continues its family to `phi_max` (as
/// the Newton protocol's walk does, [`super::walk`]), and when that is not
/// a stable state of the starting network locates the family's first event
/// below it to [`super::refine::REFINE_ULPS`] ulps of phi. `Ok(None)`: the
/// family is stable on the starting network up to `phi_max`.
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
        past_onset: true,
    };
    let lower = ctx.relax(packing, true)?;
    let band = crate::energy::band_pairs(&lower.packing, &mut ctx.field, &lower.obs.rattler);
    let next = crate::elastic::next_event(&lower.packing, &mut ctx.field, &lower.obs);
    ctx.counters.factorizations += 1;
    // The family's state at `phi_max` (as the walk's trial there).
    let t = family_trial(&mut ctx, &lower, next.as_ref(), phi_max, &band);
    let trial = t.trial;
    if t.on_a {
        return Ok(None);
    }
    let mut a = LabeledState {
        state: lower,
        target: 0.0,
        step: 0,
    };
    let upper = upper_bound(&ctx, &a.state, trial, 0.0, phi_max, true);
    let (refinement, located) = refine_in_phi(&mut ctx, &mut a, upper, 0)?;
    Ok(located.map(|b| LocatedChange {
        lower: a.state,
        upper: b.state,
        refinement,
        counters: ctx.counters,
    }))
}
