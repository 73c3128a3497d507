//! Reaching one target pressure by compression (PHYSICS.md 5.2-5.4):
//! while `P <= P_t` compress by `dphi` and minimize; on `P >= (1 + zeta) P_t`
//! go back to the last state below, halve `dphi` and compress again; accept
//! when `P_t < P < (1 + zeta) P_t`. Every step is emitted.
//!
//! Discontinuities: at a mechanical instability `P(phi)` can jump upwards
//! across the whole acceptance window. The halving then ends with a step of
//! a few ulps of phi (`dphi < 16 eps_mach phi`) that still jumps from below
//! the target to above the window: no state on this path has P in the
//! window. The search then returns both states of the jump
//! ([`SearchOutcome::Jump`]) instead of halving forever; the caller decides (the
//! ladder accepts the state above and flags it, a bracket ends on it).

use super::context::Context;
use super::encode::{StepLabel, step_message};
use super::{ProtocolError, ProtocolMode, RelaxedState};
use crate::msg;

/// Steps in a row kept below the target with no overshoot above them, once
/// the search has overshot, after which an unjammed step grows again
/// (doubling, up to `dphi_initial`). On 100 default runs each at 2D N = 32,
/// 64 and 128 (alpha 2) the most unjammed steps past an overshoot, in all,
/// of one run are 7, 10 and 55, so no onset packing there changes; 2D N = 128 seed 30 crept 2.4e-11 a step
/// into the 20,000-step cap before (and N = 512 seed 3 by 3 ulps a step).
pub const CREEP_STEPS: u32 = 128;
/// One search for a target pressure, as [`reach_target`] runs it: the
/// target, the first compression step, and the labels of the steps it emits.
#[derive(Clone, Copy, Debug)]
pub struct TargetSearch {
    /// Target pressure `P_t`.
    pub target: f64,
    /// First step in packing fraction.
    pub dphi: f64,
    /// Phase label of the emitted steps.
    pub phase: msg::Phase,
    /// Target index label of the emitted steps.
    pub target_index: u32,
}

/// How a search accepted its target: the accepted state, the step that
/// accepted it, and the last overshoot on the way (for the next slope).
#[derive(Clone, Debug)]
pub struct Acceptance<const D: usize> {
    /// The accepted state.
    pub accepted: RelaxedState<D>,
    /// The last overshooting state's `(phi, P)`, if any (used for a slope).
    pub last_overshoot: Option<(f64, f64)>,
    /// Step clock value of the accepting step.
    pub step: u64,
}

/// How a search ended: its target accepted, or a jump of `P(phi)` over the
/// acceptance window found.
#[derive(Clone, Debug)]
#[allow(
    clippy::large_enum_variant,
    reason = "one outcome per target search, matched at once and never stored in bulk"
)]
pub enum SearchOutcome<const D: usize> {
    /// The target was accepted.
    Accepted(Acceptance<D>),
    /// `P(phi)` jumps over the acceptance window between these two states,
    /// a few ulps of phi apart.
    Jump {
        /// Last state below the target.
        below: RelaxedState<D>,
        /// First state above the window.
        above: RelaxedState<D>,
        /// Step clock of `above`.
        step: u64,
    },
}

/// The last trial above the window.
#[derive(Clone, Copy, Debug)]
struct Overshoot {
    phi: f64,
    pressure: f64,
    /// It has the network of the state below it (Newton protocol; always
    /// true in the reference protocol, which does not compare).
    same_network: bool,
}

/// Compresses from `from` (which must have `P <= P_t`) until the target is
/// accepted or a jump over the window is found.
pub fn reach_target<const D: usize>(
    ctx: &mut Context<'_, D>,
    from: &RelaxedState<D>,
    search: TargetSearch,
) -> Result<SearchOutcome<D>, ProtocolError> {
    let zeta = ctx.params.protocol.zeta;
    let upper = (1.0 + zeta) * search.target;

    let mut below = from.clone();
    let mut dphi = search.dphi;
    let mut last_overshoot = None;
    // The search for the onset (the first target, from an unjammed state)
    // is the reference's in both protocols: FIRE to its floor at every
    // trial, and the reference's steps, so that both reach the same onset
    // packing; the Newton protocol then finishes the state it accepts by
    // Newton. Its own relaxation (FIRE to a hand-off, then Newton) ended
    // elsewhere on near-unjammed trials: at 2D N = 512 seeds 2 and 6 the
    // two protocols' onset packings differed (seed 6: a trial at
    // P = 1.1e-12 for the reference's FIRE came out unjammed).
    let onset = ctx.params.protocol.mode == ProtocolMode::Newton
        && !ctx.past_onset
        && from.pressure() == 0.0;
    let newton = ctx.params.protocol.mode == ProtocolMode::Newton && !onset;
    // Below jamming (P = 0) the Newton protocol steps exactly as the
    // reference does, so that FIRE reaches the same onset packing.
    let secant = ctx.params.protocol.secant_steps;
    let mut expanding = false;
    // Steps in a row kept below the target with no overshoot above them,
    // after one overshot in this search (see CREEP_STEPS).
    let mut unbracketed = 0u32;
    let mut overshot = false;
    for _ in 0..ctx.params.protocol.max_steps_per_target {
        let phi0 = below.phi();
        let phi = phi0 + dphi;
        if phi <= phi0 {
            return Err(ProtocolError::Resolution {
                target: search.target,
                phi: phi0,
                dphi,
            });
        }
        let inside_steps = secant || (newton && below.pressure() > 0.0);
        let mut packing = below.packing.clone();
        packing.scale_to_phi(phi);
        let mut trial = if onset {
            ctx.relax_fire(packing)?
        } else {
            ctx.relax(packing, true)?
        };
        // The onset search accepts a state finished by Newton (the window
        // is judged on it; Newton moves P by FIRE's floor at most).
        if onset && trial.pressure() > search.target && trial.pressure() < upper {
            trial = ctx.finish_fire_state(trial)?;
        }
        let p = trial.pressure();
        // The box length is rounded, so the trial's phi can differ from the
        // one asked for by a few ulps. Halving always reaches `tiny`; a
        // secant or B step aimed inside a bracket can stall on a rounded
        // phi, so for those a trial that lands no closer than the last
        // overshoot is the finest too.
        let tiny = 16.0 * f64::EPSILON * phi0;
        let finest = dphi < tiny
            || (inside_steps
                && (trial.phi() - phi0 < tiny
                    || last_overshoot.is_some_and(|o: Overshoot| trial.phi() >= o.phi)));
        let outcome = if p > search.target && p < upper {
            msg::StepOutcome::Accepted
        } else if p <= search.target {
            msg::StepOutcome::Below
        } else {
            msg::StepOutcome::Overshoot
        };
        // The Newton protocol's next step comes from this state's B (one
        // more factorization, counted with the trial so a resumed run's
        // counters add up).
        let b_step = if newton && outcome == msg::StepOutcome::Below && p > 0.0 {
            trial.factorizations += 1;
            bulk_step(ctx, &trial, search.target * (1.0 + 0.5 * zeta))
        } else {
            None
        };
        let step = ctx.next_step();
        ctx.emit(step_message(
            &trial,
            StepLabel {
                step,
                phase: search.phase,
                target_index: search.target_index,
                pressure_target: search.target,
                dphi,
                outcome,
            },
        ))?;
        // Steps kept below with no overshoot above them, once one overshot.
        if outcome == msg::StepOutcome::Below {
            unbracketed =
                if !overshot || last_overshoot.is_some_and(|o: Overshoot| o.phi > trial.phi()) {
                    0
                } else {
                    unbracketed + 1
                };
        }
        match outcome {
            msg::StepOutcome::Accepted => {
                return Ok(SearchOutcome::Accepted(Acceptance {
                    accepted: trial,
                    last_overshoot: last_overshoot.map(|o| (o.phi, o.pressure)),
                    step,
                }));
            }
            msg::StepOutcome::Below if newton && trial.pressure() > 0.0 => {
                below = trial;
                // Continuation along the family: dP/d ln phi = B, so the
                // window's middle is d ln phi = (P_aim - P) / B away; inside a
                // bracket the step stays in its 5 % .. 95 %.
                let bracket = last_overshoot.filter(|o| o.phi > below.phi());
                if last_overshoot.is_some() && bracket.is_none() {
                    last_overshoot = None;
                }
                // Without B (unjammed, or at a fold) bisect the bracket; once
                // it is a few ulps wide, step onto the overshoot, which then
                // shows the jump of P at floating-point resolution.
                let tiny = 16.0 * f64::EPSILON * below.phi();
                // An overshoot on another network lies past a contact change
                // or a jump of P: B predicts nothing beyond it, so a step past
                // the bracket's middle becomes a bisection.
                dphi = match (b_step, bracket) {
                    (_, Some(o)) if o.phi - below.phi() <= tiny => o.phi - below.phi(),
                    (Some(d), Some(o)) => {
                        let gap = o.phi - below.phi();
                        let cap = if o.same_network { 0.95 } else { 0.5 };
                        d.clamp(0.05 * gap, cap * gap)
                    }
                    (Some(d), None) => d.min(4.0 * dphi.max(search.dphi)),
                    (None, Some(o)) => 0.5 * (o.phi - below.phi()),
                    // No B and no bracket (past a fold, P still below):
                    // grow the step until P overshoots.
                    (None, None) => (2.0 * dphi).min(ctx.params.protocol.dphi_initial),
                }
                .max(4.0 * f64::EPSILON * below.phi());
            }
            msg::StepOutcome::Below => {
                below = trial;
                // Compressed unjammed past every overshoot for CREEP_STEPS
                // steps in a row: the basin that overshot is gone (FIRE's
                // path dependence near onset), and a step halved towards it
                // would creep on by ulps. Grow it again, as from the start.
                if !secant && unbracketed >= CREEP_STEPS {
                    dphi = (2.0 * dphi).min(ctx.params.protocol.dphi_initial);
                }
                if secant {
                    match last_overshoot {
                        // The bracket still holds: interpolate inside it.
                        Some(o) if o.phi > below.phi() => {
                            dphi = regula_falsi(&below, (o.phi, o.pressure), search.target, zeta)
                        }
                        // Compressed past the old overshoot and still below
                        // (the instability is path dependent): forget it and
                        // grow the step again until P overshoots anew.
                        Some(_) => {
                            last_overshoot = None;
                            expanding = true;
                        }
                        None if expanding => dphi *= 2.0,
                        None => {}
                    }
                }
            }
            _ if finest => {
                return Ok(SearchOutcome::Jump {
                    below,
                    above: trial,
                    step,
                });
            }
            _ => {
                unbracketed = 0;
                overshot = true;
                let same_network = !newton || trial.network() == below.network();
                last_overshoot = Some(Overshoot {
                    phi: trial.phi(),
                    pressure: p,
                    same_network,
                });
                expanding = false;
                // Regula falsi assumes P continuous across the bracket; the
                // Newton protocol bisects one whose ends differ in network
                // (regula falsi across a jump of P shrinks it by only a few
                // per cent a step).
                dphi = if secant || (newton && same_network && below.pressure() > 0.0) {
                    regula_falsi(&below, (trial.phi(), p), search.target, zeta)
                } else {
                    dphi * 0.5
                };
            }
        }
    }
    Err(ProtocolError::TargetNotReached {
        target: search.target,
        steps: ctx.params.protocol.max_steps_per_target,
    })
}

/// The Newton step in phi towards pressure `aim_p` from a force-balanced
/// state, from its bulk modulus (`dP/d ln phi = B` along the family); `None`
/// when B is not positive (near a fold) or not finite.
fn bulk_step<const D: usize>(
    ctx: &mut Context<'_, D>,
    t: &RelaxedState<D>,
    aim_p: f64,
) -> Option<f64> {
    let m = crate::elastic::analytic_moduli(&t.obs, t.packing.sim_box.volume(), &ctx.params.moduli);
    ctx.counters.factorizations += 1;
    let b = m.bulk;
    if !(b.is_finite() && b > 0.0) || m.solver != crate::elastic::SolverKind::Cholesky {
        return None;
    }
    let dlnphi = (aim_p - t.pressure()) / b;
    (dlnphi > 0.0).then(|| t.phi() * dlnphi.exp_m1())
}

/// The secant (regula falsi) step of the fast protocol: from the last state
/// below the target to the point of the bracket `[below, over]` where the
/// linear interpolation of `P(phi)` meets the middle of the acceptance window,
/// kept inside 5 % .. 95 % of the bracket so it shrinks every step (a bracket
/// across a jump of `P` then still closes onto the jump).
pub(super) fn regula_falsi<const D: usize>(
    below: &RelaxedState<D>,
    over: (f64, f64),
    target: f64,
    zeta: f64,
) -> f64 {
    let (pb, phib) = (below.pressure(), below.phi());
    let gap = over.0 - phib;
    let aim = target * (1.0 + 0.5 * zeta);
    let frac = if over.1 > pb {
        (aim - pb) / (over.1 - pb)
    } else {
        0.5
    };
    // At floating-point resolution the next step is the finest one, which
    // either lands in the window or reveals a jump of P (see the module docs).
    (gap * frac.clamp(0.05, 0.95)).max(4.0 * f64::EPSILON * phib)
}

/// First step towards `target` from a state at `(phi, p)` given a slope
/// estimate `dP/dphi`: the secant prediction `(target - p) / slope`, capped at
/// `cap`; `fallback` when the slope is unusable.
#[must_use]
pub fn predicted_dphi(p: f64, target: f64, slope: Option<f64>, cap: f64, fallback: f64) -> f64 {
    match slope {
        Some(s) if s.is_finite() && s > 0.0 => ((target - p) / s).min(cap).max(f64::MIN_POSITIVE),
        _ => fallback,
    }
}

/// Secant slope between two `(phi, P)` points, if they are distinct.
#[must_use]
pub fn secant(a: (f64, f64), b: (f64, f64)) -> Option<f64> {
    let dphi = b.0 - a.0;
    if dphi == 0.0 {
        None
    } else {
        Some((b.1 - a.1) / dphi)
    }
}
