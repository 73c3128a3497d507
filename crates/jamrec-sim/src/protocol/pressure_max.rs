//! The pressure extrema of the families on either side of a change (issue
//! 18 item 5).
//!
//! Before a fold (saddle-node) of a geometrical family, `P(phi)` peaks
//! (`B = dP/d ln phi = 0`) and then falls steeply: `B` and `G` run to minus
//! infinity at the fold like `(phi* - phi)^(-1/2)`. The lower end of a
//! fold-type jump sits a few ulps below `phi*`, on that steep side, so its
//! `G` (about -3.5e5 at N = 32) says nothing about the family a pressure
//! controlled protocol leaves: any such protocol, the paper's bisection in
//! P included, leaves the family at its pressure maximum, where `G` is
//! finite. [`pressure_maximum`] locates that maximum on the lower end's
//! family: continuation down in phi at fixed network (the family tangent as
//! predictor, Newton as corrector) until `B > 0`, then the Illinois variant
//! of regula falsi on `B(ln phi)`, which is smooth there (`B` crosses zero
//! with a finite slope).
//!
//! The mirror case: a contact opening (or a jump) whose new network is
//! stable but close to a fold of its own *below* the change (its family
//! begins, in increasing phi, just above a saddle-node: `B` and `G` again
//! run to minus infinity like `(phi - phi_f)^(-1/2)` towards it). Its upper
//! end has `B < 0`: `P` first falls along the new family, down to a
//! pressure minimum, and rises only beyond it. A pressure-controlled
//! protocol never sees the falling side; it meets the family first where
//! `B >= 0`, and visits it first at the pressure `P*` where it left the
//! family below, on the rising side. [`pressure_landing`] locates that
//! state by the same continuation, up in phi from the upper end: first the
//! minimum (the root of `B`), then the root of `P - P*` beyond it. There
//! `DeltaG = G(P*+) - G(P*-)` at one pressure, as PHYSICS.md 7 defines it. On 100 default 2D N = 32
//! alpha 2 runs such openings carried the largest `DeltaG` of their
//! trajectories (-16.5 at seed 90 change 17, where a trajectory's `G` is a
//! few 1e-2), taken from the divergence, not from a modulus the family has
//! under pressure control.
//!
//! Their Hessian factorizations are not added to the run's counters here:
//! they go into the change message (`ContactChange.pressure_max_factorizations`,
//! `landing_factorizations`) and are counted from it
//! ([`super::Counters::count_recorded`]), so that a resumed run, which replays
//! the message, counts the same.

use super::RelaxedState;
use crate::elastic::{
    Backbone, ModuliParams, ModuliResult, NewtonParams, NewtonStatus, PinnedFactor,
    analytic_moduli, family_tangent, newton_polish, predictor,
};
use crate::energy::ForceField;
use crate::minimize::{FireReport, MinimizerStatus};

/// First step away from the change's end in phi, relative (the fold's
/// neighbourhood: the maximum lies where `(phi* - phi)` is `B`'s scale
/// over its curvature, 1e-9 to 1e-4 in the runs measured).
pub const FIRST_STEP: f64 = 1e-12;

/// Growth of the step per trial while `B < 0`.
pub const STEP_GROWTH: f64 = 4.0;

/// Closest relative gap between the last step on the family and a step
/// off it before the family is taken to end between them.
pub const MIN_BOUND_GAP: f64 = 1e-3;

/// Most trials (steps down plus regula falsi).
pub const MAX_TRIALS: u32 = 60;

/// The regula falsi stops when `|B|` is this small against the larger of
/// its bracket ends' `|B|`, or the bracket in `ln phi` is this narrow
/// against its distance from the lower end (the maximum can lie within
/// 1e-12 of the fold) or a few ulps wide.
pub const TOLERANCE: f64 = 1e-10;

/// A family's state at its pressure maximum (below a change) or minimum
/// (above one), with its moduli.
pub struct PressureExtremum<const D: usize> {
    /// The state (Newton-converged on the change end's network).
    pub state: RelaxedState<D>,
    /// Its analytic moduli (`bulk` within the tolerance of 0).
    pub moduli: ModuliResult,
}

/// The non-affine tangent of a start state, kept with the phi it belongs to:
/// the regula falsi starts several trials from one bracket end.
type TangentCache<const D: usize> = Option<(f64, Vec<crate::space::Vector<D>>)>;

/// One state of the family of `from` at `phi`, with its moduli and the
/// factorizations it took; `None` when Newton does not converge there or the
/// network changes (the family has another event on the way). `cache` holds
/// `from`'s tangent once computed.
fn family_state<const D: usize>(
    from: &RelaxedState<D>,
    phi: f64,
    cache: &mut TangentCache<D>,
    field: &mut ForceField<D>,
    params: (&NewtonParams, &ModuliParams),
) -> (Option<(RelaxedState<D>, ModuliResult)>, u32) {
    let (newton, moduli) = params;
    let mut count = 0;
    if cache.as_ref().is_none_or(|(p, _)| *p != from.phi()) {
        let bb = Backbone::new(&from.obs, from.packing.sim_box.volume());
        count += 1;
        let Ok(factor) = PinnedFactor::new(&bb) else {
            return (None, count);
        };
        *cache = Some((
            from.phi(),
            family_tangent(&from.packing, &bb, &factor).nonaffine,
        ));
    }
    let nonaffine = &cache.as_ref().expect("the tangent was just computed").1;
    let mut q = predictor(&from.packing, nonaffine, phi);
    let mut r = newton_polish(&mut q, field, newton);
    count += r.factorizations;
    if r.status != NewtonStatus::Converged {
        // Within 1e-11 of a fold the tangent is as large as 1 / lambda_min
        // and its predictor overshoots: Newton from the affine step instead.
        q = from.packing.clone();
        q.scale_to_phi(phi);
        r = newton_polish(&mut q, field, newton);
        count += r.factorizations;
        if r.status != NewtonStatus::Converged {
            return (None, count);
        }
    }
    let report = FireReport {
        status: MinimizerStatus::Newton,
        iterations: 0,
        energy: 0.0,
        mean_force_sq: 0.0,
    };
    let mut state = RelaxedState::measure(q, report, field);
    state.newton = Some(r.status);
    state.newton_steps = r.steps;
    state.factorizations = r.factorizations;
    if state.obs.network() != from.obs.network() {
        return (None, count);
    }
    let m = analytic_moduli(&state.obs, state.packing.sim_box.volume(), moduli);
    count += 1;
    (Some((state, m)), count)
}

/// The pressure maximum of the family below `lower` (a change's lower end
/// whose bulk modulus `bulk` is negative: past the maximum, on the way to a
/// fold). The first value is `None` when `bulk >= 0`, or the continuation
/// down fails before `B` turns positive (another event of the family lies
/// between); the second and third count the trials and their
/// factorizations, also when none was found.
#[must_use]
pub fn pressure_maximum<const D: usize>(
    lower: &RelaxedState<D>,
    bulk: f64,
    field: &mut ForceField<D>,
    newton: &NewtonParams,
    moduli: &ModuliParams,
) -> (Option<PressureExtremum<D>>, u32, u32) {
    extremum(lower, bulk, -1.0, field, (newton, moduli))
}

/// The first state of the family above `upper` that a pressure-controlled
/// protocol visits, when `upper` (a change's upper end) has a negative bulk
/// modulus `bulk` (just above a fold of the new family, where `P` falls
/// with phi): the family's pressure minimum (the root of `B`), then up the
/// rising side to the pressure `p_star` at which the protocol left the
/// family below (the change's `P*`): the state at `P*+` on the B > 0 side,
/// or the minimum itself if it lies above `p_star`. The first value is
/// `None` when `bulk >= 0` or the continuation up meets another event of
/// the family first (under pressure control the family is never visited).
/// The second counts the trials run, also when none was found (0: not
/// looked for), and the third their factorizations.
#[must_use]
pub fn pressure_landing<const D: usize>(
    upper: &RelaxedState<D>,
    bulk: f64,
    p_star: f64,
    field: &mut ForceField<D>,
    newton: &NewtonParams,
    moduli: &ModuliParams,
) -> (Option<PressureExtremum<D>>, u32, u32) {
    let (mut trials, mut factorizations) = (0u32, 0u32);
    let params = (newton, moduli);
    let found = root(
        upper,
        bulk,
        1.0,
        |_, m| m.bulk,
        field,
        params,
        (&mut trials, &mut factorizations),
    )
    .and_then(|(min, m)| {
        let below = min.pressure() - p_star;
        if below >= 0.0 {
            return Some((min, m));
        }
        root(
            &min,
            below,
            1.0,
            |s, _| s.pressure() - p_star,
            field,
            params,
            (&mut trials, &mut factorizations),
        )
    });
    found_with_counts(found, trials, factorizations)
}

/// A search's result with the trials and the Hessian factorizations
/// (tangent, Newton, moduli) it spent, also when it found nothing.
fn found_with_counts<const D: usize>(
    found: Option<(RelaxedState<D>, ModuliResult)>,
    trials: u32,
    factorizations: u32,
) -> (Option<PressureExtremum<D>>, u32, u32) {
    (
        found.map(|(state, moduli)| PressureExtremum { state, moduli }),
        trials,
        factorizations,
    )
}

/// The root of `B` on the family of `end` (whose `B` is `bulk < 0`), looked
/// for in the direction `side` (-1 down in phi, +1 up), with the trials and
/// factorizations spent.
fn extremum<const D: usize>(
    end: &RelaxedState<D>,
    bulk: f64,
    side: f64,
    field: &mut ForceField<D>,
    params: (&NewtonParams, &ModuliParams),
) -> (Option<PressureExtremum<D>>, u32, u32) {
    let (mut trials, mut factorizations) = (0u32, 0u32);
    let found = root(
        end,
        bulk,
        side,
        |_, m| m.bulk,
        field,
        params,
        (&mut trials, &mut factorizations),
    );
    found_with_counts(found, trials, factorizations)
}

/// The root of `objective` on the family of `end`, where it is `value < 0`,
/// looked for in the direction `side` (-1 down in phi, +1 up): steps from
/// `end` growing by [`STEP_GROWTH`] until the objective is positive, then
/// the Illinois variant of regula falsi in `ln phi`. `None` when `value` is
/// not negative, a trial leaves the family, or [`MAX_TRIALS`] run out
/// before a sign change. `spent` counts trials and factorizations.
fn root<const D: usize>(
    end: &RelaxedState<D>,
    value: f64,
    side: f64,
    objective: impl Fn(&RelaxedState<D>, &ModuliResult) -> f64,
    field: &mut ForceField<D>,
    params: (&NewtonParams, &ModuliParams),
    spent: (&mut u32, &mut u32),
) -> Option<(RelaxedState<D>, ModuliResult)> {
    let (trials, factorizations) = spent;
    // A NaN value is not a negative one.
    if value.is_nan() || value >= 0.0 || end.obs.backbone.is_empty() {
        return None;
    }
    let phi0 = end.phi();
    // Away from the end until the objective is positive: (ln phi, value,
    // state) of both bracket ends, `pos` beyond the root, `neg` on the
    // end's side.
    let mut neg: (f64, f64, Option<(RelaxedState<D>, ModuliResult)>) = (phi0.ln(), value, None);
    // The steps grow by STEP_GROWTH; a trial off the family (the family's
    // next event lies within the step) bounds them, and the step is halved
    // between the last step on the family and that bound.
    let (mut good, mut bad, mut step) = (0.0f64, None::<f64>, FIRST_STEP);
    let mut cache: TangentCache<D> = None;
    let mut pos = loop {
        if *trials >= MAX_TRIALS || step > 0.5 {
            return None;
        }
        let from = neg.2.as_ref().map_or(end, |s| &s.0);
        let phi = phi0 * (1.0 + side * step);
        let (s, n) = family_state(from, phi, &mut cache, field, params);
        *trials += 1;
        *factorizations += n;
        match s {
            Some((state, m)) => {
                let f = objective(&state, &m);
                if f > 0.0 {
                    break (state.phi().ln(), f, Some((state, m)));
                }
                neg = (state.phi().ln(), f, Some((state, m)));
                good = step;
            }
            None => bad = Some(step),
        }
        step = match bad {
            // The bound is within the event's own resolution of the last
            // step on the family: the family ends there.
            Some(b) if b - good <= MIN_BOUND_GAP * b => return None,
            Some(b) => 0.5 * (good + b),
            None => step * STEP_GROWTH,
        };
    };
    // Illinois regula falsi between pos (> 0) and neg (< 0).
    let mut last = 0i8;
    while *trials < MAX_TRIALS {
        let (x0, f0) = (pos.0, pos.1);
        let (x1, f1) = (neg.0, neg.1);
        let distance = (phi0.ln() - x0).abs();
        if (x1 - x0).abs() <= (TOLERANCE * distance).max(4.0 * f64::EPSILON) {
            break;
        }
        let x = (x0 * f1 - x1 * f0) / (f1 - f0);
        let x = if x > x0.min(x1) && x < x0.max(x1) {
            x
        } else {
            0.5 * (x0 + x1)
        };
        let from = &pos.2.as_ref()?.0;
        let (s, n) = family_state(from, x.exp(), &mut cache, field, params);
        *trials += 1;
        *factorizations += n;
        let (state, m) = s?;
        let f = objective(&state, &m);
        let scale = f0.abs().max(f1.abs());
        let done = f.abs() <= TOLERANCE * scale;
        if f > 0.0 {
            pos = (x, f, Some((state, m)));
            if last == 1 {
                neg.1 *= 0.5;
            }
            last = 1;
        } else {
            neg = (x, f, Some((state, m)));
            if last == -1 {
                pos.1 *= 0.5;
            }
            last = -1;
        }
        if done {
            break;
        }
    }
    // The end nearer the root (the halved values of Illinois are only
    // weights: compare the states' own values).
    let pick = |e: &Option<(RelaxedState<D>, ModuliResult)>| {
        e.as_ref().map(|(s, m)| objective(s, m).abs())
    };
    let (ps, ns) = (pick(&pos.2), pick(&neg.2));
    match (ps, ns) {
        (Some(a), Some(b)) if b < a => neg.2,
        (Some(_), _) => pos.2,
        _ => neg.2,
    }
}
