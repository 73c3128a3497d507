//! Bracketing contact-network changes in target pressure (PHYSICS.md 6).
//!
//! Between two consecutive accepted ladder states whose networks differ, the
//! target pressure is bisected geometrically (`P_mid = sqrt(P_lo P_hi)`: the
//! ladder is log-spaced), always compressing from the lower end, keeping as
//! the lower end the states whose network equals the lower end's. It stops
//! when `(P_hi - P_lo) / P_lo <= bracket_rel_width` (default 1e-4). If the
//! upper end's network still differs from the ladder state's, the next change
//! is bracketed from there, until the ladder state's network is reached.
//! When a midpoint target falls into an upward jump of `P(phi)` (an
//! instability), the bracket ends on the two states of the jump, which are a
//! few ulps of phi apart; its relative width in P is then finite.
//! From an unjammed lower end (P = 0, after a collapse) P gives no
//! midpoint: the re-jamming is bisected in phi ([`bisect_in_phi`]), in both
//! protocols, until the upper end's P is `bracket_rel_width` times the
//! interval's upper target. The Newton protocol locates every other change
//! on its path, in phi along the lower end's family ([`super::walk`]).

use std::time::Instant;

use super::compress::{SearchOutcome, TargetSearch, predicted_dphi, reach_target, secant};
use super::context::Context;
use super::encode::{StateLabel, displacements, flat, max_norm, max_norm_backbone};
use super::refine::{Cause, Event, Refinement, bisect_in_phi, classify_event};
use super::state::LabeledState;
use super::{ProtocolError, ProtocolMode};
use crate::msg;

/// Relative jump of P across a bracket a few ulps of phi wide above which the
/// Newton protocol calls the change an instability (P's own rounding error is
/// about 1e-9 relative at onset, 1e-12 at high pressure).
pub const P_JUMP_MIN: f64 = 1e-6;

/// Brackets every change between ladder states `lo` (index `from`) and `hi`
/// (index `to`) and emits one `ContactChange` per change (the reference
/// protocol; the Newton protocol locates its changes on the path,
/// [`super::walk`]). Returns how many.
pub fn bracket_interval<const D: usize>(
    ctx: &mut Context<'_, D>,
    lo: &LabeledState<D>,
    hi: &LabeledState<D>,
    from: u64,
    to: u64,
    change_index: &mut u64,
) -> Result<u64, ProtocolError> {
    let t0 = Instant::now();
    let width = ctx.params.protocol.bracket_rel_width;
    let goal = ctx.bracket_network(&hi.state);
    let mut start = lo.clone();
    let mut found = 0u64;
    while ctx.bracket_network(&start.state) != goal
        && found < u64::from(ctx.params.protocol.max_changes_per_interval)
    {
        let net_a = ctx.bracket_network(&start.state);
        // From an unjammed state (after a collapse) there is no pressure to
        // bisect in: bisect in phi to the re-jamming point.
        let cut = if net_a.is_empty() {
            rejamming_cut(ctx, &start, hi, *change_index as u32, width * hi.target)?
        } else {
            bisect_in_p(ctx, &start, hi, &net_a, *change_index as u32, width)?
        };
        found += 1;
        let truncated = found >= u64::from(ctx.params.protocol.max_changes_per_interval)
            && ctx.bracket_network(&cut.b.state) != goal;
        let change = change_message(
            ctx,
            &cut,
            &Refinement::default(),
            (from, to, *change_index),
            truncated,
        );
        ctx.emit(change)?;
        *change_index += 1;
        start = cut.b;
    }
    ctx.counters.bracket_time += t0.elapsed();
    Ok(found)
}

/// The re-jamming after a collapse, from `lo` (unjammed) towards `hi`
/// (jammed): bisected in phi ([`bisect_in_phi`]) to `p_resolved`.
pub fn rejamming_cut<const D: usize>(
    ctx: &mut Context<'_, D>,
    lo: &LabeledState<D>,
    hi: &LabeledState<D>,
    change: u32,
    p_resolved: f64,
) -> Result<Cut<D>, ProtocolError> {
    let mut cut = Cut::new(lo.clone(), hi.clone());
    let (steps, capped, lo_phi) = bisect_in_phi(ctx, &mut cut.a, &mut cut.b, change, p_resolved)?;
    cut.lo_phi = lo_phi;
    cut.steps = steps;
    cut.capped = capped;
    record_cut(&mut cut);
    Ok(cut)
}

/// The `ContactChange` of the change bracketed by `cut` (narrowed in phi
/// by `refined` in the Newton protocol), labelled `(from, to, index)`; its
/// `to_state_index` may be set later by the caller.
pub fn change_message<const D: usize>(
    ctx: &mut Context<'_, D>,
    cut: &Cut<D>,
    refined: &Refinement,
    (from, to, index): (u64, u64, u64),
    truncated: bool,
) -> msg::ContactChange {
    let newton = ctx.params.protocol.mode == ProtocolMode::Newton;
    let width = ctx.params.protocol.bracket_rel_width;
    let (a, b) = (&cut.a, &cut.b);
    let net_a = ctx.bracket_network(&a.state);
    let net_b = ctx.bracket_network(&b.state);
    let unjammed = net_a.is_empty();
    let in_p = !newton && !unjammed;
    // The cap, not the width or a jump, ended the bisection.
    let step_cap = if in_p {
        !cut.ended_on_jump && (b.state.pressure() - a.state.pressure()) / a.state.pressure() > width
    } else {
        cut.capped || refined.capped
    };
    let mut hist = (cut.hist_w.clone(), cut.hist_d.clone(), cut.hist_phi.clone());
    hist.0.extend_from_slice(&refined.p_widths);
    hist.1.extend_from_slice(&refined.displacements);
    hist.2.extend_from_slice(&refined.phi_widths);
    // A few ulps of phi apart, P still differs by far more than its
    // rounding (about 1e-9 relative at onset): an instability.
    let p_jump = (b.state.pressure() - a.state.pressure()).abs() / a.state.pressure();
    let event =
        if cut.ended_on_jump || (!in_p && !unjammed && !refined.capped && p_jump > P_JUMP_MIN) {
            msg::ChangeEvent::Instability
        } else {
            match classify_event(&net_a, &net_b) {
                Event::ContactFormed(..) => msg::ChangeEvent::ContactFormed,
                Event::ContactOpened(..) => msg::ChangeEvent::ContactOpened,
                Event::Other => msg::ChangeEvent::Rearrangement,
            }
        };
    // The mechanical cause: from the ends when one is unjammed, else as
    // the refinement met it (not judged by the reference's bisection).
    let cause = if unjammed {
        Cause::Rejamming
    } else if net_b.is_empty() {
        Cause::Collapse
    } else {
        refined.cause
    };
    let mechanics = Mechanics {
        cause: match cause {
            Cause::Unspecified => msg::ChangeCause::Unspecified,
            Cause::Continuous => msg::ChangeCause::Continuous,
            Cause::Fold => msg::ChangeCause::Fold,
            Cause::UnstableSuccessor => msg::ChangeCause::UnstableSuccessor,
            Cause::Collapse => msg::ChangeCause::Collapse,
            Cause::Rejamming => msg::ChangeCause::Rejamming,
            Cause::Relaxed => msg::ChangeCause::Relaxed,
        },
        escaped: refined.escaped,
        restarts: refined.restarts,
        escape_tries: refined.escape_tries,
    };
    let mut change = build_change(
        ctx,
        a,
        b,
        (from, to, index),
        cut.steps + refined.steps,
        hist,
        (step_cap, truncated),
        (event, refined.steps),
        mechanics,
    );
    // The bracket in phi runs from its lower bound, which unbalanced
    // re-jamming trials can have raised above `a`'s phi.
    let lo = cut.lo_phi.max(a.state.phi());
    change.phi_rel_width = (b.state.phi() - lo) / lo;
    change
}

/// How a change came about mechanically (format 1.3).
struct Mechanics {
    cause: msg::ChangeCause,
    escaped: bool,
    restarts: u32,
    escape_tries: u32,
}

/// A bracket `[a, b]` of one change and how it was narrowed.
pub struct Cut<const D: usize> {
    /// The lower end.
    pub a: LabeledState<D>,
    /// The upper end.
    pub b: LabeledState<D>,
    steps: u32,
    ended_on_jump: bool,
    capped: bool,
    hist_w: Vec<f64>,
    hist_d: Vec<f64>,
    hist_phi: Vec<f64>,
    /// The bracket's lower bound in phi: `a`'s, or above it when unbalanced
    /// trials of a re-jamming raised it ([`super::refine::bisect_in_phi`]).
    lo_phi: f64,
}

impl<const D: usize> Cut<D> {
    /// A bracket not yet narrowed.
    pub fn new(a: LabeledState<D>, b: LabeledState<D>) -> Self {
        Self {
            lo_phi: a.state.phi(),
            a,
            b,
            steps: 0,
            ended_on_jump: false,
            capped: false,
            hist_w: Vec::new(),
            hist_d: Vec::new(),
            hist_phi: Vec::new(),
        }
    }
}

/// Appends the bracket's widths and displacement to its history.
fn record_cut<const D: usize>(cut: &mut Cut<D>) {
    let (a, b) = (&cut.a.state, &cut.b.state);
    cut.hist_w
        .push((b.pressure() - a.pressure()) / a.pressure());
    cut.hist_phi.push((b.phi() - a.phi()) / a.phi());
    let (_, nonaffine) = displacements(&a.packing, &b.packing);
    cut.hist_d.push(max_norm_backbone(
        &nonaffine,
        &a.obs.rattler,
        &b.obs.rattler,
    ));
}

/// The bisection in target pressure of the module docs, from `start`
/// (network `net_a`) towards `hi`, until the relative width is `width`, a
/// jump ends it, or 200 steps.
fn bisect_in_p<const D: usize>(
    ctx: &mut Context<'_, D>,
    start: &LabeledState<D>,
    hi: &LabeledState<D>,
    net_a: &crate::energy::ContactNetwork,
    target_index: u32,
    width: f64,
) -> Result<Cut<D>, ProtocolError> {
    let newton = ctx.params.protocol.mode == ProtocolMode::Newton;
    let mut cut = Cut::new(start.clone(), hi.clone());
    while (cut.b.state.pressure() - cut.a.state.pressure()) / cut.a.state.pressure() > width
        && cut.steps < 200
    {
        let mid = (cut.a.target * cut.b.target).sqrt();
        // After a jump the lower end can lie above the next midpoint:
        // the Newton protocol then brackets in phi alone.
        if newton && mid <= cut.a.state.pressure() * (1.0 + ctx.params.protocol.zeta) {
            break;
        }
        let pa = (cut.a.state.phi(), cut.a.state.pressure());
        let pb = (cut.b.state.phi(), cut.b.state.pressure());
        let gap = pb.0 - pa.0;
        let dphi = predicted_dphi(pa.1, mid, secant(pa, pb), gap.max(0.0), 0.5 * gap.abs());
        let search = TargetSearch {
            target: mid,
            dphi,
            phase: msg::Phase::Bracket,
            target_index,
        };
        let jumped = match reach_target(ctx, &cut.a.state, search)? {
            SearchOutcome::Accepted(r) => {
                let next = LabeledState {
                    state: r.accepted,
                    target: mid,
                    step: r.step,
                };
                if ctx.bracket_network(&next.state) == *net_a {
                    cut.a = next;
                } else {
                    cut.b = next;
                }
                false
            }
            // P jumps over the window at this phi: the bracket is as narrow
            // in phi as floating point allows; end it on the jump.
            // If the last state below the jump has already left the
            // lower network, a change lies between `a` and it: bisect on
            // towards that one instead (the jump is bracketed later).
            SearchOutcome::Jump { below, above, step } => {
                let below = LabeledState {
                    state: below,
                    target: mid,
                    step: step.saturating_sub(1),
                };
                if ctx.bracket_network(&below.state) == *net_a {
                    cut.a = below;
                    cut.b = LabeledState {
                        state: above,
                        target: mid,
                        step,
                    };
                    true
                } else {
                    cut.b = below;
                    false
                }
            }
        };
        cut.steps += 1;
        record_cut(&mut cut);
        if jumped {
            cut.ended_on_jump = true;
            break;
        }
    }
    Ok(cut)
}

#[allow(clippy::too_many_arguments)]
fn build_change<const D: usize>(
    ctx: &mut Context<'_, D>,
    a: &LabeledState<D>,
    b: &LabeledState<D>,
    (from, to, index): (u64, u64, u64),
    steps: u32,
    history: (Vec<f64>, Vec<f64>, Vec<f64>),
    (bracket_step_cap, interval_truncated): (bool, bool),
    (event, refine_steps): (msg::ChangeEvent, u32),
    mut mechanics: Mechanics,
) -> msg::ContactChange {
    let label = |x: &LabeledState<D>| StateLabel {
        state_index: from,
        step: x.step,
        phase: msg::Phase::Bracket,
        target_index: index as u32,
        pressure_target: x.target,
    };
    let (la, lb) = (label(a), label(b));
    let (na, nb) = (ctx.bracket_network(&a.state), ctx.bracket_network(&b.state));
    let added: Vec<(u32, u32)> = nb
        .iter()
        .filter(|p| na.binary_search(p).is_err())
        .copied()
        .collect();
    let removed: Vec<(u32, u32)> = na
        .iter()
        .filter(|p| nb.binary_search(p).is_err())
        .copied()
        .collect();
    let (ra, rb) = (&a.state.obs.rattler, &b.state.obs.rattler);
    let entered = (0..ra.len())
        .filter(|&k| !ra[k] && rb[k])
        .map(|k| k as u32)
        .collect();
    let left = (0..ra.len())
        .filter(|&k| ra[k] && !rb[k])
        .map(|k| k as u32)
        .collect();
    let (total, nonaffine) = displacements(&a.state.packing, &b.state.packing);
    let (lower_state, lower_moduli) = ctx.state_and_moduli(&a.state, la, None);
    let (upper_state, upper_moduli) = ctx.state_and_moduli(&b.state, lb, None);
    // A lower end past its family's pressure maximum (B < 0 on a stable
    // state, Cholesky) is on the way to a fold: the fold is the cause of
    // anything but a continuation, a collapse or a re-jamming. Also when the
    // family still continues, stable, up to the upper end's phi: under
    // pressure control the packing leaves it at its pressure maximum.
    if matches!(
        mechanics.cause,
        msg::ChangeCause::UnstableSuccessor | msg::ChangeCause::Relaxed
    ) && lower_moduli.bulk < 0.0
        && lower_moduli.solver == msg::Solver::SparseCholesky as i32
    {
        mechanics.cause = msg::ChangeCause::Fold;
    }
    // Past the lower family's pressure maximum (B < 0 at the lower end, on
    // the way to a fold): that family's state at the maximum, where a
    // pressure-controlled protocol leaves it and G is finite.
    let pmax = if ctx.params.protocol.mode == ProtocolMode::Newton {
        let p = &ctx.params;
        super::pressure_max::pressure_maximum(
            &a.state,
            lower_moduli.bulk,
            &mut ctx.field,
            &p.newton,
            &p.moduli,
        )
    } else {
        (None, 0, 0)
    };
    let (pmax_state, pmax_moduli, pmax_factorizations, pmax_trials) =
        extremum_record(ctx, pmax, la);
    // The mirror case: an upper end with B < 0 on a stable state sits just
    // above a fold of the new family; a pressure-controlled protocol meets
    // that family first at P* on its rising side, past its pressure minimum.
    // Looked for on every such upper end; the trials are recorded also when
    // none is found (the family has another event first, so pressure control
    // never visits it).
    let pmin = if ctx.params.protocol.mode == ProtocolMode::Newton
        && upper_moduli.solver == msg::Solver::SparseCholesky as i32
    {
        let p = &ctx.params;
        super::pressure_max::pressure_landing(
            &b.state,
            upper_moduli.bulk,
            a.state.pressure(),
            &mut ctx.field,
            &p.newton,
            &p.moduli,
        )
    } else {
        (None, 0, 0)
    };
    let (pmin_state, pmin_moduli, pmin_factorizations, pmin_trials) =
        extremum_record(ctx, pmin, lb);
    msg::ContactChange {
        change_index: index,
        from_state_index: from,
        to_state_index: to,
        lower: Some(lower_state),
        upper: Some(upper_state),
        lower_moduli: Some(lower_moduli),
        upper_moduli: Some(upper_moduli),
        added_i: added.iter().map(|p| p.0).collect(),
        added_j: added.iter().map(|p| p.1).collect(),
        removed_i: removed.iter().map(|p| p.0).collect(),
        removed_j: removed.iter().map(|p| p.1).collect(),
        rattlers_entered: entered,
        rattlers_left: left,
        relative_width: (b.state.pressure() - a.state.pressure()) / a.state.pressure(),
        bisection_steps: steps,
        max_displacement: max_norm(&total),
        max_nonaffine_displacement: max_norm_backbone(&nonaffine, ra, rb),
        displacement: flat(&total),
        history_rel_width: history.0,
        history_max_displacement: history.1,
        history_phi_jump: history.2,
        bracket_step_cap,
        interval_truncated,
        event: event as i32,
        refine_steps,
        pressure_star: a.state.pressure(),
        phi_rel_width: (b.state.phi() - a.state.phi()) / a.state.phi(),
        lower_pressure_max: pmax_state,
        lower_pressure_max_moduli: pmax_moduli,
        pressure_max_factorizations: pmax_factorizations,
        pressure_max_trials: pmax_trials,
        upper_landing: pmin_state,
        upper_landing_moduli: pmin_moduli,
        landing_factorizations: pmin_factorizations,
        landing_trials: pmin_trials,
        cause: mechanics.cause as i32,
        escaped: mechanics.escaped,
        restarts: mechanics.restarts,
        escape_tries: mechanics.escape_tries,
    }
}

/// A pressure search's outcome (`found`, trials, factorizations spent) as
/// the change message records it: the state, its moduli, the
/// factorizations (the search's, also when it found nothing, plus the found
/// state's soft spots) and the trials.
fn extremum_record<const D: usize>(
    ctx: &mut Context<'_, D>,
    (found, trials, spent): (Option<super::pressure_max::PressureExtremum<D>>, u32, u32),
    label: StateLabel,
) -> (Option<msg::PackingState>, Option<msg::Moduli>, u32, u32) {
    match found {
        Some(m) => {
            let moduli = super::encode::moduli(
                &m.state,
                &m.moduli,
                None,
                label,
                ctx.params.protocol.numeric_dgamma,
            );
            // Its soft spots take one more factorization.
            let soft = u32::from(!m.state.obs.backbone.is_empty());
            (
                Some(ctx.state_message(&m.state, label)),
                Some(moduli),
                spent + soft,
                trials,
            )
        }
        None => (None, None, spent, trials),
    }
}
