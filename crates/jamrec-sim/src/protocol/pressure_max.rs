//! The pressure maximum of the family below a jump (issue 18 item 5).
//!
//! Before a fold (saddle-node) of a geometrical family, `P(phi)` peaks
//! (`B = dP/d ln phi = 0`) and then falls steeply: `B` and `G` run to minus
//! infinity at the fold like `(phi* - phi)^(-1/2)`. The lower end of a
//! fold-type jump sits a few ulps below `phi*`, on that steep side, so its
//! `G` (about -3.5e5 at N = 32) says nothing about the family a pressure
//! controlled protocol leaves: any such protocol, the paper's bisection in
//! P included, leaves the family at its pressure maximum, where `G` is
//! finite. This locates that maximum on the lower end's family: continuation
//! down in phi at fixed network (the family tangent as predictor, Newton as
//! corrector) until `B > 0`, then the Illinois variant of regula falsi on
//! `B(ln phi)`, which is smooth there (`B` crosses zero with a finite slope).
//!
//! Its Hessian factorizations are not added to the run's counters here: they
//! go into the change message (`ContactChange.pressure_max_factorizations`)
//! and are counted from it ([`super::Counters::count_recorded`]), so that a
//! resumed run, which replays the message, counts the same.

use super::RelaxedState;
use crate::elastic::{
    Backbone, ModuliParams, ModuliResult, NewtonParams, NewtonStatus, PinnedFactor,
    analytic_moduli, family_tangent, newton_polish, predictor,
};
use crate::energy::ForceField;
use crate::minimize::{FireReport, MinimizerStatus};

/// First step down in phi from the lower end, relative (the fold's
/// neighbourhood: the maximum lies where `(phi* - phi)` is `B`'s scale
/// over its curvature, 1e-9 to 1e-4 in the runs measured).
pub const FIRST_STEP: f64 = 1e-12;

/// Growth of the step down per trial while `B < 0`.
pub const STEP_GROWTH: f64 = 4.0;

/// Most trials (steps down plus regula falsi).
pub const MAX_TRIALS: u32 = 60;

/// The regula falsi stops when `|B|` is this small against the larger of
/// its bracket ends' `|B|`, or the bracket in `ln phi` is this narrow
/// against its distance from the lower end (the maximum can lie within
/// 1e-12 of the fold) or a few ulps wide.
pub const TOLERANCE: f64 = 1e-10;

/// The lower family's state at its pressure maximum, with its moduli.
pub struct PressureMaximum<const D: usize> {
    /// The state (Newton-converged on the lower end's network).
    pub state: RelaxedState<D>,
    /// Its analytic moduli (`bulk` within the tolerance of 0).
    pub moduli: ModuliResult,
    /// Trials run (continuation steps, each with its moduli).
    pub trials: u32,
    /// Hessian factorizations of all trials (tangent, Newton, moduli).
    pub factorizations: u32,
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
/// fold). `None` when `bulk >= 0`, or the continuation down fails before `B`
/// turns positive (another event of the family lies between).
#[must_use]
pub fn pressure_maximum<const D: usize>(
    lower: &RelaxedState<D>,
    bulk: f64,
    field: &mut ForceField<D>,
    newton: &NewtonParams,
    moduli: &ModuliParams,
) -> Option<PressureMaximum<D>> {
    // A NaN bulk modulus is not a negative one.
    if bulk.is_nan() || bulk >= 0.0 || lower.obs.backbone.is_empty() {
        return None;
    }
    let phi0 = lower.phi();
    let (mut trials, mut factorizations) = (0u32, 0u32);
    // Down in phi until B > 0: (ln phi, B, state) of both bracket ends.
    let mut hi: (f64, f64, Option<(RelaxedState<D>, ModuliResult)>) = (phi0.ln(), bulk, None);
    let mut step = FIRST_STEP;
    let mut cache: TangentCache<D> = None;
    let mut lo = loop {
        if trials >= MAX_TRIALS || step > 0.5 {
            return None;
        }
        let from = hi.2.as_ref().map_or(lower, |s| &s.0);
        let phi = phi0 * (1.0 - step);
        let (s, n) = family_state(from, phi, &mut cache, field, (newton, moduli));
        trials += 1;
        factorizations += n;
        let (state, m) = s?;
        if m.bulk > 0.0 {
            break (state.phi().ln(), m.bulk, Some((state, m)));
        }
        hi = (state.phi().ln(), m.bulk, Some((state, m)));
        step *= STEP_GROWTH;
    };
    // Illinois regula falsi on B(ln phi) between lo (B > 0) and hi (B < 0).
    let mut side = 0i8;
    while trials < MAX_TRIALS {
        let (x0, f0) = (lo.0, lo.1);
        let (x1, f1) = (hi.0, hi.1);
        let distance = phi0.ln() - x0;
        if (x1 - x0).abs() <= (TOLERANCE * distance).max(4.0 * f64::EPSILON) {
            break;
        }
        let x = (x0 * f1 - x1 * f0) / (f1 - f0);
        let x = if x > x0 && x < x1 { x } else { 0.5 * (x0 + x1) };
        let from = &lo.2.as_ref()?.0;
        let (s, n) = family_state(from, x.exp(), &mut cache, field, (newton, moduli));
        trials += 1;
        factorizations += n;
        let (state, m) = s?;
        let f = m.bulk;
        let scale = f0.abs().max(f1.abs());
        let done = f.abs() <= TOLERANCE * scale;
        if f > 0.0 {
            lo = (x, f, Some((state, m)));
            if side == 1 {
                hi.1 *= 0.5;
            }
            side = 1;
        } else {
            hi = (x, f, Some((state, m)));
            if side == -1 {
                lo.1 *= 0.5;
            }
            side = -1;
        }
        if done {
            break;
        }
    }
    // The end nearer B = 0 (the halved values of Illinois are only weights:
    // compare the states' own moduli).
    let pick = |e: &Option<(RelaxedState<D>, ModuliResult)>| e.as_ref().map(|s| s.1.bulk.abs());
    let (ls, hs) = (pick(&lo.2), pick(&hi.2));
    let best = match (ls, hs) {
        (Some(a), Some(b)) if b < a => hi.2,
        (Some(_), _) => lo.2,
        _ => hi.2,
    }?;
    Some(PressureMaximum {
        state: best.0,
        moduli: best.1,
        trials,
        factorizations,
    })
}
