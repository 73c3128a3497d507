//! The ladder driven by the continuation (Newton protocol, issue 18 item 4).
//!
//! From the current state `a` (stable, network `N_a`) the next target is
//! reached on `a`'s family, every event on the way located and crossed:
//! - the tangent at `a` (one factorization) predicts the family's next
//!   contact event (`crate::elastic::next_event`) and gives its bulk modulus
//!   `B = dP/d ln phi`; the step aims at the window's middle, linearly in
//!   `P^(1/(alpha-1))` (linear in phi near onset: P grows like
//!   `(phi - phi_J)^(alpha-1)`), or by regula falsi between `a` and a state of
//!   the family above the window; when the predicted event comes first, the
//!   step aims [`super::refine::AIM_ULPS`] ulps past it instead;
//! - every trial is the family's state there: the predictor (affine plus
//!   the tangent's non-affine part), then Newton on `N_a` with the continued
//!   energy ([`crate::elastic::newton_fixed`]), emitted as a ladder step;
//! - a trial that is a stable state on `N_a` moves `a` (below the target),
//!   bounds the regula falsi (above the window) or is the ladder state (in
//!   the window);
//! - any other trial is an upper bound of `a`'s family: the event below it
//!   is located by [`super::refine::refine_in_phi`] (a contact event as the
//!   root of its event function; a fold where no stable state of the family
//!   lies above), crossed (onto the new network, or by a relaxation past an
//!   instability), and the walk goes on from the change's upper end. A trial
//!   whose Newton did not converge is first tried again an eighth of the way
//!   up, since the predictor may have been too far;
//! - from an unjammed state (after a collapse) there is no family: FIRE
//!   compresses to the target as below jamming, the re-jamming between is
//!   bisected in phi, and the walk goes on from the re-jammed state.
//!
//! So the ladder state is reached along the path: no jump is recorded
//! between two coexisting minima, a contact that forms and opens again
//! between two ladder states is found when a step lands past it, and FIRE
//! runs only in escapes past instabilities and below jamming. The changes
//! found on the way are returned, to be emitted after the ladder state that
//! ends the interval (their `to_state_index`), as the reference protocol's
//! are.

use std::time::Instant;

use super::bracket::{Cut, change_message, rejamming_cut};
use super::compress::{Acceptance, SearchOutcome, TargetSearch, reach_target, regula_falsi};
use super::context::Context;
use super::encode::{StepLabel, step_message};
use super::refine::{
    AIM_ULPS, Cause, ESCAPE_FIRST_STEP, Upper, escape, family_trial, refine_in_phi,
};
use super::state::LabeledState;
use super::{ProtocolError, RelaxedState};
use crate::elastic::{Factored, NewtonStatus, NextEvent};
use crate::energy::ContactNetwork;
use crate::msg;

/// How a walk to one target ended.
#[allow(
    clippy::large_enum_variant,
    reason = "one outcome per target, matched at once and never stored in bulk"
)]
pub enum LegEnd<const D: usize> {
    /// The target reached on the path: the ladder state, with the
    /// factorization its stability was checked with (for its soft spots
    /// and moduli) and the tangent computed from it (for the next walk).
    Reached(
        Acceptance<D>,
        Option<Factored<D>>,
        Option<Option<NextEvent<D>>>,
    ),
    /// A change carried P to or past the target: the state after it, from
    /// which the walk to the next target starts.
    Passed(LabeledState<D>),
}

/// What the walk carries from one target to the next: the changes found
/// since the last ladder state, and the network before the last change with
/// the phi it was located at (to recognise a change undoing it).
#[derive(Default)]
pub struct Path {
    /// Changes found since the last ladder state (their `to_state_index`
    /// is set when that state is recorded).
    pub pending: Vec<msg::ContactChange>,
    last: Option<(ContactNetwork, f64)>,
    /// Changes taken back (touches) since the last ladder state.
    touches: u32,
    /// Refinements that found the family going on past their bound since
    /// the last ladder state.
    backs: u32,
}

impl Path {
    /// A ladder state ends the interval: its touches are forgotten.
    pub fn ladder_state_reached(&mut self) {
        self.touches = 0;
        self.backs = 0;
    }
}

/// Most touches taken back between two ladder states. A pair that keeps
/// touching and parting at the rounding level (a contact held at zero
/// force over a range of phi: 2D N = 256 seed 8 touched one pair 20,000
/// times over 1e-8 in phi) is then crossed as an instability: FIRE from a
/// finite step past it decides, as before touches were taken back.
pub const MAX_TOUCHES: u32 = 8;

/// The upper bound a trial off `a`'s family gives the refinement.
pub fn upper_bound<const D: usize>(
    ctx: &Context<'_, D>,
    a: &RelaxedState<D>,
    trial: RelaxedState<D>,
    target: f64,
    escape_limit: f64,
    allow_back: bool,
) -> Upper<D> {
    let converged = trial.newton == Some(NewtonStatus::Converged);
    let same = ctx.bracket_network(&trial) == ctx.bracket_network(a);
    Upper {
        phi: trial.phi(),
        failed: !converged || same,
        past: (converged && !same).then_some(trial),
        target,
        escape_limit,
        allow_back,
    }
}

/// The step in phi from a state at `phi` (pressure `p`, bulk modulus `b`)
/// to pressure `aim` on its family, linear in `P^(1/(alpha-1))`; `None`
/// when B is not positive or the step is not finite.
fn power_step(phi: f64, p: f64, b: f64, aim: f64, alpha: f64) -> Option<f64> {
    if !(b > 0.0 && b.is_finite() && p > 0.0) {
        return None;
    }
    let e = 1.0 / (alpha - 1.0);
    // d P^e / d phi = e P^(e-1) B / phi.
    let d = phi * (aim.powf(e) - p.powf(e)) / (e * p.powf(e - 1.0) * b);
    (d.is_finite() && d > 0.0).then_some(d)
}

/// The step in phi from a state at `phi` (pressure `p`, bulk modulus `b`)
/// to pressure `aim` on its family, quadratic in `y = P^(1/(alpha-1))`
/// through an earlier state `(phi_0, p_0)` of the same family (the
/// previous ladder state): `y` is linear in phi near onset, and its
/// curvature, measured between two ladder states, makes the first trial of
/// a target land in its window (a linear step leaves about 1e-5 relative
/// at the golden run's targets, and takes a second trial). `None` where
/// the parabola does not reach the aim ahead.
fn quadratic_step(
    phi: f64,
    p: f64,
    b: f64,
    (phi_0, p_0): (f64, f64),
    aim: f64,
    alpha: f64,
) -> Option<f64> {
    if !(b > 0.0 && b.is_finite() && p > 0.0 && p_0 > 0.0 && phi_0 < phi) {
        return None;
    }
    let e = 1.0 / (alpha - 1.0);
    let (y, y0, ya) = (p.powf(e), p_0.powf(e), aim.powf(e));
    let slope = e * y / p * b / phi;
    let h = phi_0 - phi;
    let c = (y0 - y - slope * h) / (h * h);
    let dy = ya - y;
    let disc = slope * slope + 4.0 * c * dy;
    // A NaN discriminant is not a real root either.
    if disc.is_nan() || disc < 0.0 {
        return None;
    }
    let d = 2.0 * dy / (slope + disc.sqrt());
    (d.is_finite() && d > 0.0).then_some(d)
}

/// What the walk knows of its starting state.
pub struct Start<const D: usize> {
    /// The `(phi, P)` of an earlier state of its family (the ladder state
    /// before it, when no change lies between), for the first step's
    /// curvature.
    pub family_prev: Option<(f64, f64)>,
    /// Its tangent, when the caller has it.
    pub tangent: Option<Option<NextEvent<D>>>,
    /// It is a ladder state: its tangent comes from the factorization its
    /// moduli were computed with and counted in (a resumed run recomputes
    /// it without counting it, so that it counts what the uninterrupted
    /// run did).
    pub ladder: bool,
}

/// Walks from `from` to `target` (ladder index `k`) as the module docs
/// say; the changes found go to `path.pending`, labelled from ladder state
/// `from_index`, numbered from `*change_index` on.
#[allow(clippy::too_many_arguments)]
pub fn walk_to_target<const D: usize>(
    ctx: &mut Context<'_, D>,
    from: &LabeledState<D>,
    target: f64,
    k: u32,
    from_index: u64,
    change_index: &mut u64,
    path: &mut Path,
    start: Start<D>,
) -> Result<LegEnd<D>, ProtocolError> {
    let family_prev = start.family_prev;
    let p = &ctx.params.protocol;
    let (zeta, dphi_cap, max_trials) = (p.zeta, p.dphi_initial, p.max_steps_per_target);
    let alpha = ctx.params.alpha;
    let width = p.bracket_rel_width;
    let window = (1.0 + zeta) * target;
    let aim = target * (1.0 + 0.5 * zeta);
    let label = |state: RelaxedState<D>, step: u64| LabeledState {
        state,
        target,
        step,
    };
    let mut a = from.clone();
    // A state of a's family above the window (for the regula falsi), the
    // last step that moved `a`, a shrunken step after Newton failed.
    let mut over: Option<(f64, f64)> = None;
    let mut last_dphi = dphi_cap;
    let mut shrink: Option<f64> = None;
    let mut retried = false;
    let mut band =
        crate::energy::band_pairs(&a.state.packing, &mut ctx.field, &a.state.obs.rattler);
    let mut next: Option<Option<NextEvent<D>>> = start.tangent;
    // The starting ladder state's tangent is counted with its moduli.
    let mut counted_elsewhere = start.ladder;
    let mut trials = 0u64;
    // The last state of a's family with B > 0, and whether the family's
    // pressure maximum has been located since it turned (B < 0).
    let mut rising: Option<LabeledState<D>> = None;
    let mut max_checked = false;
    // Factorizations done outside a trial, counted with the next one.
    let mut owed = 0u32;
    loop {
        if a.state.pressure() >= target {
            return Ok(LegEnd::Passed(a));
        }
        if trials >= max_trials {
            return Err(ProtocolError::TargetNotReached {
                target,
                steps: max_trials,
            });
        }
        if ctx.bracket_network(&a.state).is_empty() {
            // Below jamming: FIRE to the target, then the re-jamming in phi.
            let search = TargetSearch {
                target,
                dphi: dphi_cap,
                phase: msg::Phase::Ladder,
                target_index: k,
            };
            let hi = match reach_target(ctx, &a.state, search)? {
                SearchOutcome::Accepted(r) => label(r.accepted, r.step),
                SearchOutcome::Jump { above, step, .. } => label(above, step),
            };
            let t0 = Instant::now();
            let cut = rejamming_cut(ctx, &a, &hi, *change_index as u32, width * target)?;
            ctx.counters.bracket_time += t0.elapsed();
            let change = change_message(
                ctx,
                &cut,
                &super::refine::Refinement::default(),
                (from_index, u64::from(k), *change_index),
                false,
            );
            path.pending.push(change);
            *change_index += 1;
            path.last = None;
            a = cut.b;
            trials += 1;
            (over, shrink, next) = (None, None, None);
            band =
                crate::energy::band_pairs(&a.state.packing, &mut ctx.field, &a.state.obs.rattler);
            continue;
        }
        let (pa, press) = (a.state.phi(), a.state.pressure());
        let fresh = next.is_none();
        let tangent = next
            .get_or_insert_with(|| {
                crate::elastic::next_event(&a.state.packing, &mut ctx.field, &a.state.obs)
            })
            .clone();
        if fresh && !counted_elsewhere {
            ctx.counters.factorizations += 1;
            owed += 1;
        }
        counted_elsewhere = false;
        let bulk = tangent.as_ref().map_or(f64::NAN, |e| e.bulk);
        if bulk > 0.0 {
            rising = Some(a.clone());
        } else if bulk < 0.0 && over.is_none() && !max_checked {
            // Past the family's pressure maximum below the target: a
            // target under the maximum is taken on the B > 0 side (under
            // pressure control the packing never sees the falling side);
            // one above it lies past the fold.
            max_checked = true;
            if let Some(r) = rising.clone() {
                let prm = &ctx.params;
                let (m, _, spent) = super::pressure_max::pressure_maximum(
                    &a.state,
                    bulk,
                    &mut ctx.field,
                    &prm.newton,
                    &prm.moduli,
                );
                ctx.counters.factorizations += u64::from(spent);
                owed += spent;
                if let Some(m) = m.filter(|m| m.state.pressure() > window) {
                    over = Some((m.state.phi(), m.state.pressure()));
                    a = r;
                    next = None;
                    continue;
                }
            }
        }
        // Towards the window's middle; from `from` itself, through the
        // curvature its family showed since the ladder state before.
        let first = trials == 0;
        let to_target = match over {
            Some(o) => regula_falsi(&a.state, o, target, zeta),
            None => tangent
                .as_ref()
                .and_then(|e| {
                    family_prev
                        .filter(|_| first)
                        .and_then(|q| quadratic_step(pa, press, e.bulk, q, aim, alpha))
                        .or_else(|| power_step(pa, press, e.bulk, aim, alpha))
                })
                .map_or((2.0 * last_dphi).min(dphi_cap), |d| {
                    d.min(4.0 * last_dphi.max(1e-3 * dphi_cap))
                })
                .min(dphi_cap),
        };
        // Just past the next predicted contact event, if it comes first.
        let aside = AIM_ULPS * f64::EPSILON * pa;
        let to_event = tangent
            .as_ref()
            .map(|e| pa * e.event.0.exp_m1() + aside)
            .filter(|d| d.is_finite() && *d > 0.0);
        let mut dphi = match to_event {
            Some(d) if d < to_target => d,
            _ => to_target,
        };
        if let Some(s) = shrink.take() {
            dphi = dphi.min(s);
        }
        dphi = dphi.max(ESCAPE_FIRST_STEP * pa);
        let phi = pa + dphi;
        let t = family_trial(ctx, &a.state, tangent.as_ref(), phi, &band);
        let (mut trial, on_a) = (t.trial, t.on_a);
        let (factored, next_here) = (t.factored, t.next);
        trial.factorizations += std::mem::take(&mut owed);
        trials += 1;
        let pt = trial.pressure();
        let accepted = on_a && pt > target && pt < window;
        let step = ctx.next_step();
        ctx.emit(step_message(
            &trial,
            StepLabel {
                step,
                phase: msg::Phase::Ladder,
                target_index: k,
                pressure_target: target,
                dphi: trial.phi() - pa,
                outcome: if accepted {
                    msg::StepOutcome::Accepted
                } else if on_a && pt <= target {
                    msg::StepOutcome::Below
                } else {
                    msg::StepOutcome::Overshoot
                },
            },
        ))?;
        if accepted {
            return Ok(LegEnd::Reached(
                Acceptance {
                    accepted: trial,
                    last_overshoot: over,
                    step,
                },
                factored,
                next_here,
            ));
        }
        if on_a {
            if pt <= target {
                last_dphi = trial.phi() - pa;
                a = LabeledState {
                    state: trial,
                    target: a.target,
                    step,
                };
                next = next_here;
                retried = false;
            } else {
                over = Some((trial.phi(), pt));
            }
            continue;
        }
        if trial.newton != Some(NewtonStatus::Converged)
            && !retried
            && dphi > 64.0 * ESCAPE_FIRST_STEP * pa
        {
            // Newton may have failed from a predictor too far: an eighth of
            // the way up first (once per lower state).
            shrink = Some(0.125 * dphi);
            retried = true;
            continue;
        }
        // Off a's family: the event below this trial.
        let t0 = Instant::now();
        let net_a = ctx.bracket_network(&a.state);
        // Found back on its own network past a bound at most MAX_TOUCHES
        // times per interval (a family that FIRE finds stable ulps above
        // where Newton on it fails creeps on by ulps otherwise: 2D N = 512
        // seed 6); then escapes step on to another network.
        let upper = upper_bound(
            ctx,
            &a.state,
            trial,
            target,
            phi.max(pa + dphi_cap),
            path.backs < MAX_TOUCHES,
        );
        let (mut refined, located) = refine_in_phi(ctx, &mut a, upper, *change_index as u32)?;
        let Some(mut b) = located else {
            // Stable on N_a up to the bound after all: go on from there.
            path.backs += 1;
            ctx.counters.bracket_time += t0.elapsed();
            (over, next, retried) = (None, None, false);
            continue;
        };
        // Ping-pong: the change found undoes the last one at the same phi (a
        // contact opened and the family without it closes the gap at once,
        // or the reverse). Neither family continues past this phi: an
        // instability, FIRE decides where the packing goes from a finite
        // step past it.
        let undoes_last = path.last.as_ref().is_some_and(|(net, phi)| {
            ctx.bracket_network(&b.state) == *net
                && (b.state.phi() - phi).abs() <= 64.0 * f64::EPSILON * phi
        });
        if undoes_last {
            // Relaxed from a finite step past it, the packing goes to a
            // third network (an instability), or back to the one before
            // the last change, stable above this phi: the last change's
            // pair touched and parted within ulps (a tangential contact at
            // the rounding level, seen or not depending on where the
            // trials fall). That is no change of the family: the last
            // change is taken back (when it is still to be emitted) and
            // the walk goes on from the state reached.
            let before = path.last.as_ref().map(|l| l.0.clone()).unwrap_or_default();
            let (up, steps, back) = escape(
                ctx,
                &a,
                (pa + dphi_cap, target),
                *change_index as u32,
                &|net| *net != net_a && *net != before,
                false,
                (path.touches < MAX_TOUCHES).then_some(&before),
            )?;
            refined.steps += steps;
            refined.escape_tries += steps;
            refined.cause = Cause::UnstableSuccessor;
            let touch = back
                && path
                    .pending
                    .last()
                    .is_some_and(|c| c.change_index + 1 == *change_index);
            if let (Some(u), true) = (&up, touch) {
                let dropped = path.pending.pop().expect("the last change is pending");
                path.touches += 1;
                *change_index -= 1;
                // Its moduli's factorizations count with the next trial.
                owed += dropped.pressure_max_factorizations
                    + dropped.landing_factorizations
                    + [&dropped.lower_moduli, &dropped.upper_moduli]
                        .into_iter()
                        .flatten()
                        .map(|m| m.factorizations)
                        .sum::<u32>();
                path.last = None;
                ctx.counters.bracket_time += t0.elapsed();
                a = LabeledState {
                    target: a.target,
                    ..u.clone()
                };
                (over, shrink, next, retried) = (None, None, None, false);
                (rising, max_checked) = (None, false);
                band = crate::energy::band_pairs(
                    &a.state.packing,
                    &mut ctx.field,
                    &a.state.obs.rattler,
                );
                continue;
            }
            if let Some(u) = up {
                b = u;
                refined.escaped = true;
                if back {
                    refined.cause = Cause::Continuous;
                }
            }
        }
        let cut = Cut::new(a.clone(), b);
        let change = change_message(
            ctx,
            &cut,
            &refined,
            (from_index, u64::from(k), *change_index),
            false,
        );
        ctx.counters.bracket_time += t0.elapsed();
        path.pending.push(change);
        *change_index += 1;
        path.last = Some((net_a, cut.b.state.phi()));
        a = cut.b;
        (over, shrink, next, retried) = (None, None, None, false);
        (rising, max_checked) = (None, false);
        band = crate::energy::band_pairs(&a.state.packing, &mut ctx.field, &a.state.obs.rattler);
    }
}

#[cfg(test)]
mod tests {
    use super::power_step;

    #[test]
    fn the_power_step_is_exact_on_a_power_law_family() {
        // P = c (phi - phi_j)^(alpha - 1): P^(1/(alpha-1)) is linear in phi,
        // so one step from any point lands on the aim (to rounding).
        for alpha in [2.0, 2.5, 3.0] {
            let (c, phi_j) = (3.0, 0.84);
            let pressure = |phi: f64| c * (phi - phi_j).powf(alpha - 1.0);
            let phi = 0.8401;
            let p = pressure(phi);
            let b = phi * c * (alpha - 1.0) * (phi - phi_j).powf(alpha - 2.0);
            let aim = 100.0 * p;
            let d = power_step(phi, p, b, aim, alpha).unwrap();
            let got = pressure(phi + d);
            assert!(
                (got / aim - 1.0).abs() < 1e-9,
                "alpha {alpha}: {got} vs {aim}"
            );
        }
        assert!(power_step(0.84, 1e-3, -1.0, 1e-2, 2.0).is_none());
    }

    #[test]
    fn the_quadratic_step_is_exact_on_a_parabola_in_y() {
        use super::quadratic_step;
        // y = P^(1/(alpha-1)) = y1 (phi - phi_j) + c2 (phi - phi_j)^2: the
        // step through an earlier point lands on the aim to rounding.
        for alpha in [2.0, 2.5] {
            let e = 1.0 / (alpha - 1.0);
            let (phi_j, y1, c2) = (0.84, 0.5, 3.0);
            let y = |phi: f64| y1 * (phi - phi_j) + c2 * (phi - phi_j).powi(2);
            let p = |phi: f64| y(phi).powf(1.0 / e);
            let (phi0, phi) = (0.8402, 0.8405);
            // dP/dphi = (1/e) y^(1/e - 1) y'; B = phi dP/dphi.
            let dy = y1 + 2.0 * c2 * (phi - phi_j);
            let b = phi * (1.0 / e) * y(phi).powf(1.0 / e - 1.0) * dy;
            let aim = p(0.8409);
            let d = quadratic_step(phi, p(phi), b, (phi0, p(phi0)), aim, alpha).unwrap();
            assert!(
                (phi + d - 0.8409).abs() < 1e-12,
                "alpha {alpha}: {}",
                phi + d
            );
        }
    }
}
