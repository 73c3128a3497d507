//! Locating a contact change in phi to a few ulps (Newton mode, PHYSICS.md 9).
//!
//! The walk to a ladder target ([`super::walk`]) met a trial above the state
//! `a` (network `N_a`) that is not a stable state of `a`'s family: the
//! [`Upper`] bound. This narrows `[phi_a, phi_hi]`, with a converged state at
//! every trial, until the two ends are at most [`REFINE_ULPS`] ulps of phi
//! apart, and crosses the event. Events are roots of event functions on
//! `a`'s family, never the places where Newton gives up (issue 18 item 3):
//! - a trial at `phi` starts from `a`'s state compressed along its family
//!   tangent to `phi`, and Newton's method runs on `N_a` *with the continued
//!   energy* ([`crate::elastic::newton_fixed`]: a stretched network contact
//!   pulls, a pair outside `N_a` is unseen), so it converges on both sides
//!   of the family's first contact event; the event function
//!   ([`crate::energy::event_margin`]: the smallest of the network's
//!   overlaps, the other backbone pairs' gaps and the rattlers' cage
//!   functions) is positive before the event and negative past it;
//! - a trial converged on `N_a`, with the physical network `N_a` and a
//!   positive definite Hessian, becomes `a`; any other lowers the upper
//!   bound. Once both ends carry an event-function value of opposite signs
//!   the next trial is the Illinois step between them (no factorization for
//!   the aim); before that, Newton's step on the event functions from the
//!   left (the first gap to close or contact to open predicted linearly
//!   along the tangent, `crate::elastic::next_event`, aimed [`AIM_ULPS`] past
//!   the predicted root, then before it), the fold extrapolated from the
//!   tangents of the last two lower ends, or a bisection;
//! - the pairs whose event function lies inside its rounding band at the
//!   start (the pair of the change just located, when `a` is its upper end)
//!   are watched past their band only, and kept on `N_a`'s side while inside
//!   it ([`crate::energy::settle_band_pairs`]): their sign is not resolved;
//! - once the bracket is a few ulps wide and the upper bound is a state of
//!   `a`'s family past its event, the new network's state is found from
//!   there ([`successor`]): if it is stable the change is continuous (a
//!   point or degenerate change, cause `Continuous`); if the pair came back
//!   to `N_a`'s side the search goes on above it; if the new network cannot
//!   hold the packing, the state at the upper bound is relaxed in full (FIRE,
//!   then Newton) from `a` and the change is a jump with cause
//!   `UnstableSuccessor` (if FIRE stops on the saddle past the event,
//!   [`escape`] steps on until it leaves). A relaxed state onto another
//!   network with P and the backbone continuous ([`CONTINUOUS_MOVE`]) is a
//!   continuation after all;
//! - when Newton found no state of `a`'s family at the upper bound (it met a
//!   Hessian that is not positive definite, or converged on the unstable
//!   branch), the family ended below it: a fold (cause `Fold`). Every
//!   relaxation past it starts from `a`'s state pushed along the soft mode,
//!   the way the family was moving ([`crate::elastic::fold_push`]). If FIRE
//!   finds `N_a` again there, the search goes on above it, the trials
//!   galloping up from `a` (8 ulps, 16 times more per trial); if that
//!   happens at the walk's own bound, nothing is known above it and the
//!   walk goes on from there (no change);
//! - at most [`REFINE_MAX_STEPS`] trials (reported if reached).
//!
//! Every trial is emitted as a compression step (phase `Bracket`, outcome
//! `Below` on `a`'s side, `Overshoot` on the other).

use super::context::Context;
use super::encode::{StepLabel, displacements, max_norm_backbone, step_message};
use super::state::LabeledState;
use super::{ProtocolError, ProtocolMode, RelaxedState};
use crate::elastic::{FoldPush, NewtonStatus};
use crate::msg;

/// Target width of a located change, in ulps of phi.
pub const REFINE_ULPS: f64 = 4.0;
/// How far past (then before) the predicted root a trial is aimed, in ulps
/// of phi: the two sides of a root predicted to within an ulp end
/// `2 AIM_ULPS` ulps apart, inside [`REFINE_ULPS`].
pub const AIM_ULPS: f64 = 1.5;
/// Aims below a predicted root before a bisection: by twice the
/// prediction's estimated error (at least [`AIM_ULPS`] ulps), then 32 times
/// that. The error is estimated from the previous lower end's prediction of
/// the same pair, `|r_prev - r| (d / d_prev)^2` (the linear prediction's error
/// is quadratic in the distance `d` from the root).
pub const AIM_BELOW_TRIES: u8 = 2;
/// Most trials of one refinement.
pub const REFINE_MAX_STEPS: u32 = 120;
/// Largest non-affine displacement of a backbone particle (in units of the
/// diameters, about 1) across a change relaxed in full that still counts as
/// a continuation: positions continuous to far below any jump (1e-3 and
/// more) and far above their rounding (1e-15).
pub const CONTINUOUS_MOVE: f64 = 1e-9;

/// What triggered a change, judged from the two bracket ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// One pair came into contact.
    ContactFormed(u32, u32),
    /// One contact opened.
    ContactOpened(u32, u32),
    /// Anything else: several contacts at once, or rattlers joining or
    /// leaving (a mechanical instability or a rearrangement).
    Other,
}

/// The event between networks `a` and `b` (sorted pair lists).
#[must_use]
pub fn classify_event(a: &[(u32, u32)], b: &[(u32, u32)]) -> Event {
    let added: Vec<_> = b.iter().filter(|p| a.binary_search(p).is_err()).collect();
    let removed: Vec<_> = a.iter().filter(|p| b.binary_search(p).is_err()).collect();
    match (added.as_slice(), removed.as_slice()) {
        ([p], []) => Event::ContactFormed(p.0, p.1),
        ([], [p]) => Event::ContactOpened(p.0, p.1),
        _ => Event::Other,
    }
}

/// The mechanical cause of a change, as the refinement met it (format 1.3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Cause {
    /// Not judged (the reference protocol's bisection in P).
    #[default]
    Unspecified,
    /// None: Newton continued the family onto the new network from the
    /// lower end's predictor, and the state there is stable (a point or
    /// degenerate change; the replay judges continuity on its own).
    Continuous,
    /// A fold of the lower end's family: the lower end lies past the
    /// family's pressure maximum (`B < 0`, judged where the change is
    /// emitted, from its moduli).
    Fold,
    /// The network after the event cannot hold the packing: a state on it
    /// was Newton-converged but not stable, Newton met a Hessian that is not
    /// positive definite or a pressing rattler there, or FIRE and Newton
    /// stopped on a saddle past the event.
    UnstableSuccessor,
    /// FIRE relaxed the packing past the event and Newton saw no mechanism
    /// (it stopped on a network change, a stall or its step cap).
    Relaxed,
    /// The upper end is unjammed.
    Collapse,
    /// The lower end is unjammed.
    Rejamming,
}

/// How a refinement went.
#[derive(Clone, Debug, Default)]
pub struct Refinement {
    /// Trials run.
    pub steps: u32,
    /// The step cap ended it before the width was reached.
    pub capped: bool,
    /// Relative width in phi at the start and at the end.
    pub phi_widths: Vec<f64>,
    /// Relative width in P at the start and at the end.
    pub p_widths: Vec<f64>,
    /// Largest non-affine displacement of a backbone particle between the
    /// two ends, at the start and at the end.
    pub displacements: Vec<f64>,
    /// The event judged from the final ends.
    pub event: Option<Event>,
    /// The upper end was found by stepping past a fold ([`escape`]).
    pub escaped: bool,
    /// The mechanical cause of the change.
    pub cause: Cause,
    /// Times the search went on above a FIRE state that kept the lower
    /// network.
    pub restarts: u32,
    /// Relaxations [`escape`] ran.
    pub escape_tries: u32,
}

/// Smallest relative step in phi past an instability at which FIRE decides
/// where the packing goes ([`escape`]), 8 ulps; it grows tenfold per try.
pub const ESCAPE_FIRST_STEP: f64 = 8.0 * f64::EPSILON;

/// Times the search goes on above a FIRE state that kept `N_a` before it
/// steps past a fold instead ([`escape`]).
pub const REFINE_MAX_RESTARTS: u32 = 2;

/// Past an instability at `from`'s phi, where FIRE started a few ulps above
/// stays on the marginal state: relaxes `from` compressed by
/// [`ESCAPE_FIRST_STEP`], ten times more each try, below `hi`'s phi, until
/// the state reached has a network that `left` accepts. With `fold` (the
/// instability is a fold of `from`'s family: Newton found no state on it
/// above) each start is pushed along `from`'s soft mode, if it has one
/// ([`crate::elastic::fold_push`]). Returns the state (if any) and the
/// trials run; each is emitted as a compression step.
pub fn escape<const D: usize>(
    ctx: &mut Context<'_, D>,
    from: &LabeledState<D>,
    (phi_limit, target): (f64, f64),
    target_index: u32,
    left: &dyn Fn(&crate::energy::ContactNetwork) -> bool,
    fold: bool,
    back: Option<&crate::energy::ContactNetwork>,
) -> Result<(Option<LabeledState<D>>, u32, bool), ProtocolError> {
    let phi0 = from.state.phi();
    let mut step = ESCAPE_FIRST_STEP;
    let mut trials = 0;
    let push = if fold {
        fold_push_of(ctx, &from.state)
    } else {
        None
    };
    while phi0 * (1.0 + step) < phi_limit {
        let phi = phi0 * (1.0 + step);
        let mut trial = ctx.relax(start_past(&from.state, phi, push.as_ref()), false)?;
        // The push's factorization counts with the first trial.
        trial.factorizations += u32::from(fold && trials == 0);
        let clock = ctx.next_step();
        // Away means on a network `left` accepts and stable: FIRE can also
        // stop on the saddle past an instability (Newton converges there).
        let net = ctx.bracket_network(&trial);
        let stable = (left(&net) || back == Some(&net)) && check_stable(ctx, &mut trial);
        let away = left(&net) && stable;
        // Back on `from`'s own network, stable, past the point: that family
        // continues after all (the event below was not one it ends at).
        let returned = !away && stable && back == Some(&net);
        emit_trial(ctx, &trial, clock, target_index, target, phi - phi0, !away)?;
        trials += 1;
        if away || returned {
            let upper = LabeledState {
                state: trial,
                target,
                step: clock,
            };
            return Ok((Some(upper), trials, returned));
        }
        step *= 10.0;
    }
    Ok((None, trials, false))
}

/// Where [`escape_above`] went.
#[allow(
    clippy::large_enum_variant,
    reason = "one outcome per escape, matched at once and never stored"
)]
enum Escaped<const D: usize> {
    /// To a stable state on another network.
    Away(LabeledState<D>),
    /// Back to `a`'s network, stable above the event: `a` is that state.
    Back,
    /// Nowhere below the escape limit.
    Nowhere,
}

/// [`escape`] from `a` past the event below `upper`, to another network or
/// back to `a`'s, counted in `out`; `a` becomes the state found back on its
/// own network.
fn escape_above<const D: usize>(
    ctx: &mut Context<'_, D>,
    a: &mut LabeledState<D>,
    upper: &Upper<D>,
    target_index: u32,
    fold: bool,
    out: &mut Refinement,
) -> Result<Escaped<D>, ProtocolError> {
    let net_a = ctx.bracket_network(&a.state);
    let (up, steps, returned) = escape(
        ctx,
        a,
        (upper.escape_limit, upper.target),
        target_index,
        &|net| *net != net_a,
        fold,
        upper.allow_back.then_some(&net_a),
    )?;
    out.steps += steps;
    out.escape_tries += steps;
    Ok(match up {
        Some(u) if returned => {
            *a = LabeledState {
                target: a.target,
                ..u
            };
            Escaped::Back
        }
        Some(u) => {
            out.escaped = true;
            Escaped::Away(u)
        }
        None => Escaped::Nowhere,
    })
}

/// The start of a relaxation at `phi` past the event above `from`: `from`
/// compressed affinely, pushed along its soft mode past a fold.
fn start_past<const D: usize>(
    from: &RelaxedState<D>,
    phi: f64,
    push: Option<&FoldPush<D>>,
) -> crate::space::Packing<D> {
    match push {
        Some(p) => p.apply(&from.packing, phi),
        None => {
            let mut packing = from.packing.clone();
            packing.scale_to_phi(phi);
            packing
        }
    }
}

/// The push past a fold ahead of `from` ([`crate::elastic::fold_push`]);
/// its factorization is counted in the run's counters here and with the
/// trial it starts by the caller (`trial.factorizations += 1`), so that a
/// resumed run counts the same.
fn fold_push_of<const D: usize>(
    ctx: &mut Context<'_, D>,
    from: &RelaxedState<D>,
) -> Option<FoldPush<D>> {
    ctx.counters.factorizations += 1;
    crate::elastic::fold_push(&from.packing, &from.obs)
}

/// Whether `trial` is a stable state: converged (force balanced on the
/// backbone's own contacts, no rattler pressing on a neighbour:
/// [`super::encode::is_converged`]) and its pinned backbone Hessian is
/// positive definite. A state without a backbone (unjammed) has nothing to
/// be unstable. The one Cholesky factorization is counted with `trial`, so
/// that the step message carries it and a resumed run counts the same.
pub(super) fn check_stable<const D: usize>(
    ctx: &mut Context<'_, D>,
    trial: &mut RelaxedState<D>,
) -> bool {
    stability(ctx, trial).is_some_and(|f| f.stable())
}

/// [`check_stable`]'s factorization of a converged `trial` (`None` when it
/// is not converged), kept for what else needs it at that state.
pub(super) fn stability<const D: usize>(
    ctx: &mut Context<'_, D>,
    trial: &mut RelaxedState<D>,
) -> Option<crate::elastic::Factored<D>> {
    if !super::encode::is_converged(trial) {
        return None;
    }
    ctx.counters.factorizations += 1;
    trial.factorizations += 1;
    Some(crate::elastic::Factored::new(
        &trial.obs,
        trial.packing.sim_box.volume(),
    ))
}

fn record_states<const D: usize>(out: &mut Refinement, a: &RelaxedState<D>, b: &RelaxedState<D>) {
    out.phi_widths.push((b.phi() - a.phi()) / a.phi());
    out.p_widths
        .push((b.pressure() - a.pressure()) / a.pressure());
    let (_, nonaffine) = displacements(&a.packing, &b.packing);
    out.displacements.push(max_norm_backbone(
        &nonaffine,
        &a.obs.rattler,
        &b.obs.rattler,
    ));
}

/// The upper bound a refinement starts from: the continuation's first
/// trial above `a` that is not a stable state of `a`'s family
/// ([`super::walk`]).
#[derive(Clone, Debug)]
pub struct Upper<const D: usize> {
    /// Its packing fraction.
    pub phi: f64,
    /// The trial when Newton on `N_a` with the continued energy converged
    /// there off `N_a` (a state of `a`'s family past its event).
    pub past: Option<RelaxedState<D>>,
    /// No state of `a`'s family there: Newton did not converge, or
    /// converged on a state that is not stable (past a fold).
    pub failed: bool,
    /// The target label of the upper end.
    pub target: f64,
    /// Most packing fraction an escape past an instability steps to.
    pub escape_limit: f64,
    /// An escape that finds `a`'s network again, stable, may end the
    /// search there (the family goes on); otherwise it steps on to another
    /// network.
    pub allow_back: bool,
}

/// One trial of a family: `a` compressed to `phi` along `next`'s tangent
/// (affinely without one), finished by Newton on `N_a` with the continued
/// energy: a state of a's family whichever side of its first contact event
/// it lies; one Newton could not finish lies past a fold (or its predictor
/// was too far), recorded as such with the reason.
pub(super) struct FamilyTrial<const D: usize> {
    pub trial: RelaxedState<D>,
    /// Newton converged.
    pub converged: bool,
    /// Converged with the physical network `N_a`.
    pub same: bool,
    /// A stable state of a's family: converged on `N_a` and its pinned
    /// Hessian positive definite. Newton converges on saddles too, and
    /// below a fold the family of `a` has an unstable branch (a Newton
    /// state there has a pinned Hessian that is not positive definite, and
    /// its moduli diverge with the opposite sign): such a trial lies beyond
    /// the stable family, as a failed one does (issue 18 item 5).
    pub on_a: bool,
    /// The event function there, when converged.
    pub margin: Option<f64>,
    /// For a stable state of a's family: the factorization its stability
    /// was checked with, and the next event predicted along its tangent
    /// from it (so that the state's tangent, soft spots and moduli need no
    /// other).
    pub factored: Option<crate::elastic::Factored<D>>,
    pub next: Option<Option<crate::elastic::NextEvent<D>>>,
}

/// [`FamilyTrial`] of `a` at `phi`; `band` as [`crate::energy::band_pairs`]
/// at the start of the family. When Newton from the tangent's predictor
/// finds no stable state (near a fold the tangent diverges like
/// `(phi* - phi)^(-1/2)`, and its predictor lands on the unstable side, where
/// Newton meets a Hessian that is not positive definite or converges on the
/// saddle), it is tried again from `a` compressed affinely, which starts on
/// the stable side; both attempts count with the trial.
pub(super) fn family_trial<const D: usize>(
    ctx: &mut Context<'_, D>,
    a: &RelaxedState<D>,
    next: Option<&crate::elastic::NextEvent<D>>,
    phi: f64,
    band: &[(u32, u32)],
) -> FamilyTrial<D> {
    let first = fixed_newton_trial(ctx, a, next, phi, band);
    if first.on_a || (first.converged && !first.same) || next.is_none() {
        return first;
    }
    let mut second = fixed_newton_trial(ctx, a, None, phi, band);
    // One minimization, two Newton runs.
    ctx.counters.minimizations -= 1;
    second.trial.newton_steps += first.trial.newton_steps;
    second.trial.factorizations += first.trial.factorizations;
    second.trial.force_evaluations += first.trial.force_evaluations;
    if second.on_a || (second.converged && !second.same) {
        second
    } else {
        FamilyTrial {
            trial: RelaxedState {
                newton_steps: second.trial.newton_steps,
                factorizations: second.trial.factorizations,
                force_evaluations: second.trial.force_evaluations,
                ..first.trial
            },
            ..first
        }
    }
}

fn fixed_newton_trial<const D: usize>(
    ctx: &mut Context<'_, D>,
    a: &RelaxedState<D>,
    next: Option<&crate::elastic::NextEvent<D>>,
    phi: f64,
    band: &[(u32, u32)],
) -> FamilyTrial<D> {
    let net_a = ctx.bracket_network(a);
    let mut q = match next {
        Some(e) => crate::elastic::predictor(&a.packing, &e.nonaffine, phi),
        None => {
            let mut q = a.packing.clone();
            q.scale_to_phi(phi);
            q
        }
    };
    ctx.counters.minimizations += 1;
    // Chord steps with the factor of `a` the tangent came from.
    let chord = next.and_then(|e| e.factor.as_deref());
    let r = ctx.newton_fixed(&mut q, &net_a, &a.obs.rattler, chord);
    crate::energy::settle_band_pairs(&mut q, &net_a, band);
    let mut trial = RelaxedState::measure(q, newton_report(r.status), &mut ctx.field);
    trial.newton_steps = r.steps;
    trial.factorizations = r.factorizations;
    trial.force_evaluations = r.force_evals;
    trial.newton = Some(r.status);
    let converged = r.status == NewtonStatus::Converged;
    let margin = converged.then(|| {
        crate::energy::event_margin(&trial.packing, &mut ctx.field, &net_a, &a.obs.rattler, band)
            .value
    });
    let same = converged && ctx.bracket_network(&trial) == net_a;
    let factored = if same {
        stability(ctx, &mut trial).filter(|f| f.stable())
    } else {
        None
    };
    let on_a = factored.is_some();
    let next = factored.as_ref().map(|f| {
        crate::elastic::next_event_factored(&trial.packing, &mut ctx.field, &trial.obs, f)
    });
    FamilyTrial {
        trial,
        converged,
        same,
        on_a,
        margin,
        factored,
        next,
    }
}

/// Locates the first event of `a`'s family below `upper` (see the module
/// docs): `a` becomes the change's lower end and the upper end is returned.
/// `None` when the search found `a`'s family stable up to `upper` after all
/// (Newton failed there only from the predictor of a state too far below):
/// `a` is then its state there.
pub fn refine_in_phi<const D: usize>(
    ctx: &mut Context<'_, D>,
    a: &mut LabeledState<D>,
    upper: Upper<D>,
    target_index: u32,
) -> Result<(Refinement, Option<LabeledState<D>>), ProtocolError> {
    let net_a = ctx.bracket_network(&a.state);
    let rattler_a = a.state.obs.rattler.clone();
    // Pairs at the rounding level of their event at the start (the pair of
    // the change just located, when `a` is its upper end): watched past
    // their band only, and kept on N_a's side while inside it.
    let band = crate::energy::band_pairs(&a.state.packing, &mut ctx.field, &rattler_a);
    let mut out = Refinement::default();
    let mut b: Option<LabeledState<D>> = None;
    let mut passed = false;
    // The event function at `a` and at `phi_hi` (when the trial there is
    // a state of `a`'s family past its first event: Newton on `N_a` with the
    // continued energy converged, off `N_a`), for the Illinois step, and
    // the Illinois weights of the two ends with the side kept last.
    let mut margin_a = Some(
        crate::energy::event_margin(&a.state.packing, &mut ctx.field, &net_a, &rattler_a, &band)
            .value,
    );
    let upper_margin: Option<f64> = upper.past.as_ref().and_then(|p| {
        let m = crate::energy::event_margin(&p.packing, &mut ctx.field, &net_a, &rattler_a, &band)
            .value;
        (m <= 0.0).then_some(m)
    });
    let mut margin_hi = upper_margin;
    // The bound last confirmed from a lower end a few ulps below it.
    let mut confirmed: Option<u64> = None;
    if let Some(p) = &upper.past {
        record_states(&mut out, &a.state, p);
    }
    let (mut weight_a, mut weight_hi, mut kept_a, mut kept_hi) = (1.0f64, 1.0f64, 0u32, 0u32);
    // That state of `a`'s family past the event, at `phi_hi`.
    let mut past: Option<RelaxedState<D>> = upper.past.clone();
    let ulps = REFINE_ULPS * f64::EPSILON;
    // Upper bound in phi: no stable state of a's family there.
    let mut phi_hi = upper.phi;
    // The event predicted from `a` and a's tangent, recomputed when `a` moves
    // (one factorization, counted with the next trial).
    let mut tangent: Option<Option<crate::elastic::NextEvent<D>>> = None;
    let mut restarts = 0u32;
    // Predicted trials from the current `a` (past the root, then before it).
    let mut tries = 0u8;
    // The root predicted from the previous `a`: (phi, distance from that
    // `a`, pair). Against the current prediction of the same pair it
    // estimates the prediction's error, quadratic in the distance.
    let mut previous: Option<(f64, f64, (u32, u32))> = None;
    // The previous `a`'s phi and `1 / |u|^2` (u its non-affine tangent),
    // and whether the fold it extrapolates to has been tried from this `a`.
    let mut softening: Option<(f64, f64)> = None;
    let mut fold_tried = false;
    // After a restart (FIRE kept `N_a` at the upper bound), where the family
    // may end within ulps of `a`: trials gallop up from `a`, 8 ulps times 16
    // per trial, until one leaves `N_a` (then bisection), instead of
    // bisecting down from `b` again.
    let mut gallop: Option<i32> = None;
    // Newton found no state at `phi_hi` (neither on `N_a` nor another
    // network): the family of `a` ends below it, a fold if `a`'s soft mode
    // is the tangent's direction.
    let mut hi_failed = upper.failed;
    // Some upper bound had no state of a's family (before a restart).
    let mut fold_seen = false;
    // The upper end came from Newton's continuation onto the new network;
    // the trial at `phi_hi` showed the successor unstable; a relaxation past
    // the event stopped on a saddle.
    let (mut continued, mut successor_unstable, mut saddle) = (false, false, false);
    loop {
        while phi_hi - a.state.phi() > ulps * a.state.phi() {
            if out.steps >= REFINE_MAX_STEPS {
                out.capped = true;
                break;
            }
            let pa = a.state.phi();
            let w = phi_hi - pa;
            let fresh = tangent.is_none();
            let next = tangent.get_or_insert_with(|| {
                crate::elastic::next_event(&a.state.packing, &mut ctx.field, &a.state.obs)
            });
            if fresh {
                ctx.counters.factorizations += 1;
            }
            // Newton on the event function from the left: the first gap to
            // close or contact to open predicted along a's tangent, aimed
            // just past the root; when that overshoots (it lands on another
            // network), just before it, so that the bracket closes from both
            // sides in two trials once the prediction is within an ulp.
            let root = next
                .as_ref()
                .map(|e| pa * e.event.0.exp_m1())
                .filter(|d| d.is_finite() && *d >= 0.0);
            let pair = next.as_ref().map(|e| (e.event.1, e.event.2));
            let aside = AIM_ULPS * f64::EPSILON * pa;
            let error = match (previous, root, pair) {
                (Some((r0, d0, p0)), Some(d), Some(p)) if p0 == p && d0 > 0.0 => {
                    (r0 - (pa + d)).abs() * (d / d0).powi(2)
                }
                _ => 0.0,
            };
            let below = aside.max(2.0 * error);
            let mut aimed = None;
            // Both ends carry a value of the event function of opposite
            // signs: Illinois (regula falsi, the weight of an end kept twice
            // halved), aimed at least `aside` inside the bracket. No
            // factorization is needed for the aim; the event is located
            // by the sign change of a smooth function on both sides, never
            // by where Newton gives up.
            if let (Some(fa), Some(fb)) = (margin_a, margin_hi)
                && fa > 0.0
                && fb <= 0.0
                && w > 2.0 * aside
            {
                let d = w * (weight_a * fa) / (weight_a * fa - weight_hi * fb);
                aimed = Some(d.clamp(aside, w - aside));
            }
            // After a restart the event lies within ulps of `a` and is not
            // one the prediction sees (a rattler caged by three closing
            // gaps, or a fold): the predicted root is a later event, and
            // aiming at it would bisect down from there. Gallop first.
            if let Some(k) = gallop.filter(|_| aimed.is_none()) {
                aimed = Some(8.0 * f64::EPSILON * pa * 16f64.powi(k)).filter(|d| *d < 0.5 * w);
                gallop = aimed.map(|_| k + 1);
            }
            while aimed.is_none() && tries <= AIM_BELOW_TRIES {
                let d = root.map(|d| match tries {
                    0 => d + aside,
                    k => d - below * 32f64.powi(i32::from(k) - 1),
                });
                aimed = d.filter(|d| *d > 0.0 && *d < w);
                tries += 1;
            }
            // A fold (saddle-node): the lowest eigenvalue vanishes like
            // sqrt(phi_c - phi), the tangent diverges like its inverse, so
            // `1 / |u|^2` is linear in phi near it: its secant through this
            // and the previous `a` is the fold's estimate, tried once per
            // `a` when no contact event is aimed at (bisection otherwise).
            let y = next.as_ref().map(|e| inverse_norm_sq(&e.nonaffine));
            if aimed.is_none() && !fold_tried {
                if let (Some((p0, y0)), Some(y)) = (softening, y)
                    && y0 > y
                    && y > 0.0
                {
                    aimed = Some((pa - p0) * y / (y0 - y)).filter(|d| *d > 0.0 && *d < w);
                }
                fold_tried = aimed.is_some();
            }
            let dphi = aimed.unwrap_or(0.5 * w);
            let mut phi = pa + dphi;
            if !(phi > pa && phi < phi_hi) {
                phi = pa + 0.5 * w;
                if !(phi > pa && phi < phi_hi) {
                    break;
                }
            }
            let FamilyTrial {
                mut trial,
                converged,
                same,
                on_a,
                margin,
                next: next_here,
                ..
            } = family_trial(ctx, &a.state, next.as_ref(), phi, &band);
            // A fresh prediction's factorization counts with the trial.
            trial.factorizations += u32::from(fresh);
            let past_fold = same && !on_a;
            let step = ctx.next_step();
            emit_trial(ctx, &trial, step, target_index, a.target, phi - pa, on_a)?;
            if on_a {
                *a = LabeledState {
                    state: trial,
                    target: a.target,
                    step,
                };
                tangent = next_here;
                tries = 0;
                margin_a = margin;
                kept_hi += 1;
                kept_a = 0;
                weight_a = 1.0;
                if kept_hi >= 2 {
                    weight_hi *= 0.5;
                }
                previous = root.zip(pair).map(|(d, p)| (pa + d, d, p));
                softening = y.map(|y| (pa, y));
                fold_tried = false;
            } else {
                phi_hi = phi;
                // No state of a's family there: past a fold (on its unstable
                // branch, or none at all).
                hi_failed = !converged || past_fold;
                gallop = None;
                margin_hi = margin.filter(|m| *m <= 0.0 && !same);
                kept_a += 1;
                kept_hi = 0;
                weight_hi = 1.0;
                if kept_a >= 2 {
                    weight_a *= 0.5;
                }
                // The family past its event: where the new network is tried
                // from once the bracket is narrow.
                past = (converged && !same).then_some(trial);
            }
            out.steps += 1;
        }
        // No state of a's family at `phi_hi`, from a lower end that may have
        // been far: tried once more from the lower end a few ulps below,
        // whose predictor is exact to far below Newton's basin (near a fold
        // the basin shrinks like sqrt(phi* - phi), and a predictor from far
        // below, along a tangent that diverges there, can miss it). A
        // failure from there confirms the bound; a stable state moves the
        // lower end past it, and the search goes on above, galloping up.
        if hi_failed && !out.capped && confirmed != Some(phi_hi.to_bits()) {
            confirmed = Some(phi_hi.to_bits());
            let fresh = tangent.is_none();
            let next = tangent
                .get_or_insert_with(|| {
                    crate::elastic::next_event(&a.state.packing, &mut ctx.field, &a.state.obs)
                })
                .clone();
            if fresh {
                ctx.counters.factorizations += 1;
            }
            let pa = a.state.phi();
            let t = family_trial(ctx, &a.state, next.as_ref(), phi_hi, &band);
            let mut trial = t.trial;
            trial.factorizations += u32::from(fresh);
            let step = ctx.next_step();
            emit_trial(
                ctx,
                &trial,
                step,
                target_index,
                a.target,
                phi_hi - pa,
                t.on_a,
            )?;
            out.steps += 1;
            if t.on_a {
                *a = LabeledState {
                    state: trial,
                    target: a.target,
                    step,
                };
                tangent = t.next;
                tries = 0;
                previous = None;
                softening = None;
                fold_tried = false;
                margin_a = t.margin;
                margin_hi = upper_margin;
                past = upper.past.clone();
                (weight_a, weight_hi, kept_a, kept_hi) = (1.0, 1.0, 0, 0);
                phi_hi = upper.phi;
                hi_failed = upper.failed;
                gallop = Some(0);
                continue;
            }
            if t.converged && !t.same {
                // Past a contact event after all.
                hi_failed = false;
                past = Some(trial);
            }
        }
        // The family past its event, a few ulps above it: Newton with the
        // physical energy from there finds the new network's state, and if
        // that is stable the change is continuous (a point change); if not
        // (the network after the event cannot hold the packing), it is
        // relaxed in full from there.
        if let Some(p) = past.take().filter(|_| !out.capped) {
            let dphi = phi_hi - a.state.phi();
            out.steps += 1;
            match successor(ctx, &p, &net_a, target_index, upper.target, dphi)? {
                Successor::Continuous(u) => {
                    b = Some(u);
                    continued = true;
                    break;
                }
                Successor::Before(lower) if out.steps < REFINE_MAX_STEPS => {
                    // Not resolved a few ulps past the root: go on above,
                    // galloping up from the new lower end.
                    *a = LabeledState {
                        target: a.target,
                        ..lower
                    };
                    tangent = None;
                    tries = 0;
                    previous = None;
                    softening = None;
                    fold_tried = false;
                    margin_a = Some(
                        crate::energy::event_margin(
                            &a.state.packing,
                            &mut ctx.field,
                            &net_a,
                            &rattler_a,
                            &band,
                        )
                        .value,
                    );
                    margin_hi = None;
                    (weight_a, weight_hi, kept_a, kept_hi) = (1.0, 1.0, 0, 0);
                    phi_hi = upper.phi;
                    hi_failed = upper.failed;
                    gallop = Some(0);
                    continue;
                }
                _ => successor_unstable = true,
            }
        }
        // The state just past the event: relaxed in full from the family
        // past it, or from a's state pushed along its soft mode past a fold.
        {
            let pushing = hi_failed && !successor_unstable;
            let push = if pushing {
                fold_push_of(ctx, &a.state)
            } else {
                None
            };
            let mut trial = ctx.relax(start_past(&a.state, phi_hi, push.as_ref()), false)?;
            trial.factorizations += u32::from(pushing);
            let step = ctx.next_step();
            let on_a = ctx.bracket_network(&trial) == net_a;
            let settled = on_a || out.capped || check_stable(ctx, &mut trial);
            // Stopped on a saddle past the event (balanced on a network
            // that cannot hold the packing): its negative mode, signed
            // along the family's motion, is the way off (one sparse LU,
            // counted with this trial).
            let saddle_off = if !on_a && !settled && super::encode::is_converged(&trial) {
                let fresh = tangent.is_none();
                let motion: Vec<crate::space::Vector<D>> = tangent
                    .get_or_insert_with(|| {
                        crate::elastic::next_event(&a.state.packing, &mut ctx.field, &a.state.obs)
                    })
                    .as_ref()
                    .map(|e| e.nonaffine.iter().map(|u| -*u).collect())
                    .unwrap_or_else(|| {
                        vec![crate::space::Vector::<D>::zeros(); trial.packing.len()]
                    });
                let owed = 1 + u32::from(fresh);
                ctx.counters.factorizations += u64::from(owed);
                trial.factorizations += owed;
                crate::elastic::saddle_push(&trial.packing, &trial.obs, &motion)
            } else {
                None
            };
            emit_trial(
                ctx,
                &trial,
                step,
                target_index,
                upper.target,
                phi_hi - a.state.phi(),
                on_a,
            )?;
            out.steps += 1;
            if on_a && !out.capped {
                // Newton failed there without a change of network (FIRE
                // found the lower network): go on above it. After
                // REFINE_MAX_RESTARTS of these it is FIRE stuck on a marginal
                // state at a fold (Newton fails on the softened Hessian) or a
                // new contact flickering at the rounding level: step past.
                *a = LabeledState {
                    state: trial,
                    target: a.target,
                    step,
                };
                tangent = None;
                tries = 0;
                previous = None;
                softening = None;
                fold_tried = false;
                // Newton found no state of a's family above: what ends it
                // there is a fold, whether FIRE finds N_a past it or not.
                fold_seen |= hi_failed;
                // FIRE found N_a at the walk's own bound: nothing is known
                // above it, the walk goes on from there.
                if phi_hi >= upper.phi {
                    passed = true;
                    break;
                }
                if restarts >= REFINE_MAX_RESTARTS {
                    match escape_above(ctx, a, &upper, target_index, hi_failed, &mut out)? {
                        Escaped::Away(u) => b = Some(u),
                        Escaped::Back => passed = true,
                        Escaped::Nowhere => {}
                    }
                    break;
                }
                restarts += 1;
                phi_hi = upper.phi;
                hi_failed = upper.failed;
                margin_a = None;
                margin_hi = None;
                (weight_a, weight_hi, kept_a, kept_hi) = (1.0, 1.0, 0, 0);
                gallop = Some(0);
                continue;
            }
            if !on_a {
                // Each end keeps its own target label: equal targets on both
                // ends mark a bracket that ended on a jump over the window
                // (the replay's criterion), which this is not.
                let relaxed = LabeledState {
                    state: trial,
                    target: upper.target,
                    step,
                };
                if settled {
                    // Relaxed onto another network with P and the backbone
                    // continuous (the event's pair within its rounding band
                    // on both sides, where Newton on N_a saw no state past
                    // it): a continuation after all, whatever Newton met.
                    let (_, nonaffine) = displacements(&a.state.packing, &relaxed.state.packing);
                    let moved =
                        max_norm_backbone(&nonaffine, &rattler_a, &relaxed.state.obs.rattler);
                    let p_jump =
                        (relaxed.state.pressure() - a.state.pressure()).abs() / a.state.pressure();
                    continued = p_jump <= super::bracket::P_JUMP_MIN && moved <= CONTINUOUS_MOVE;
                    b = Some(relaxed);
                } else {
                    // FIRE, then Newton, stopped on the saddle just past the
                    // event (a contact opened and the backbone lost the
                    // stability it gave): step past it until FIRE leaves.
                    saddle = true;
                    let off = match saddle_off {
                        Some(push) => {
                            let phi = relaxed.state.phi();
                            let mut t =
                                ctx.relax(push.apply(&relaxed.state.packing, phi), false)?;
                            let away =
                                ctx.bracket_network(&t) != net_a && check_stable(ctx, &mut t);
                            let step = ctx.next_step();
                            emit_trial(
                                ctx,
                                &t,
                                step,
                                target_index,
                                upper.target,
                                phi - a.state.phi(),
                                !away,
                            )?;
                            out.steps += 1;
                            out.escape_tries += 1;
                            away.then_some(LabeledState {
                                state: t,
                                target: upper.target,
                                step,
                            })
                        }
                        None => None,
                    };
                    if let Some(u) = off {
                        out.escaped = true;
                        b = Some(u);
                    } else {
                        match escape_above(ctx, a, &upper, target_index, hi_failed, &mut out)? {
                            Escaped::Away(u) => b = Some(u),
                            Escaped::Back => passed = true,
                            Escaped::Nowhere => b = Some(relaxed),
                        }
                    }
                }
            }
        }
        break;
    }
    out.restarts = restarts;
    let Some(b) = b.filter(|_| !passed) else {
        return Ok((out, None));
    };
    record_states(&mut out, &a.state, &b.state);
    let net_b = ctx.bracket_network(&b.state);
    out.event = Some(classify_event(&net_a, &net_b));
    out.cause = if net_b.is_empty() {
        Cause::Collapse
    } else if continued {
        Cause::Continuous
    } else if successor_unstable || saddle {
        Cause::UnstableSuccessor
    } else if hi_failed || fold_seen {
        // No state of a's family a few ulps above it: the family ended
        // there, a fold (the only generic end of a smooth family).
        Cause::Fold
    } else {
        Cause::Relaxed
    };
    Ok((out, Some(b)))
}

/// Most trials of [`bisect_in_phi`].
pub const UNJAMMED_MAX_STEPS: u32 = 64;

/// Re-jamming after a collapse: from `a`, unjammed (no network, P = 0), to
/// `b`, jammed, there is no family to follow and no pressure to bisect in
/// (every midpoint target lies above P = 0 and the same trial came back
/// each time, to the 200-step cap). Bisects in phi instead, every trial
/// relaxed in full from `a`'s state compressed affinely (FIRE decides the
/// basin), until the upper end's pressure is at most `p_resolved` (the
/// caller's resolution of the pressure scale: near the jamming point FIRE
/// needs tens of thousands of iterations per trial at alpha = 2.5) or the
/// ends are [`REFINE_ULPS`] ulps of phi apart. Returns the trials run,
/// whether [`UNJAMMED_MAX_STEPS`] ended it first, and the bracket's lower
/// bound in phi (above `a`'s when an unbalanced trial raised it); each trial
/// is emitted as a compression step (`Below`: not re-jammed).
///
/// In the Newton protocol a trial re-jams only into a balanced state
/// ([`super::encode::is_converged`]). Just above the re-jamming point FIRE
/// stops on its absolute force tolerance while the contact forces are no
/// larger than that tolerance (2D N = 64 alpha 5/2 seed 9 on the
/// reference's onset: P = 4.5e-16, the largest net force 0.86 of the mean
/// contact force, its Hessian not positive definite, so Newton cannot
/// finish it). Such a state is no jammed packing: it raises the bracket's
/// lower bound in phi, and `a` stays the last unjammed state. Taken as the
/// re-jammed end it sent the walk onto a family it could not follow, and
/// the run looped there.
pub fn bisect_in_phi<const D: usize>(
    ctx: &mut Context<'_, D>,
    a: &mut LabeledState<D>,
    b: &mut LabeledState<D>,
    target_index: u32,
    p_resolved: f64,
) -> Result<(u32, bool, f64), ProtocolError> {
    let net_a = ctx.bracket_network(&a.state);
    let newton = ctx.params.protocol.mode == ProtocolMode::Newton;
    // The bracket's lower bound: `a`, or an unbalanced trial above it.
    let mut lo_phi = a.state.phi();
    let mut steps = 0;
    while b.state.phi() - lo_phi > REFINE_ULPS * f64::EPSILON * lo_phi
        && b.state.pressure() > p_resolved
    {
        if steps >= UNJAMMED_MAX_STEPS {
            return Ok((steps, true, lo_phi));
        }
        let phi = 0.5 * (lo_phi + b.state.phi());
        if !(phi > lo_phi && phi < b.state.phi()) {
            break;
        }
        let mut packing = a.state.packing.clone();
        packing.scale_to_phi(phi);
        let trial = ctx.relax(packing, false)?;
        let step = ctx.next_step();
        let on_a = ctx.bracket_network(&trial) == net_a;
        let unbalanced = !on_a && newton && !super::encode::is_converged(&trial);
        let below = on_a || unbalanced;
        let dphi = phi - a.state.phi();
        let target = if below { a.target } else { b.target };
        emit_trial(ctx, &trial, step, target_index, target, dphi, below)?;
        steps += 1;
        // The box is rounded: a trial's phi can land a few ulps below the
        // midpoint, so the lower bound never moves down.
        if below {
            lo_phi = lo_phi.max(trial.phi());
        }
        if unbalanced {
            continue;
        }
        let next = LabeledState {
            state: trial,
            target,
            step,
        };
        if on_a {
            *a = next;
        } else {
            *b = next;
        }
    }
    Ok((steps, false, lo_phi))
}

/// The state of the network that `a`'s family reached past its event,
/// from `past` (the family continued on `N_a` a few ulps past the event's
/// root): `past` itself when it is balanced with the physical energy on
/// another network (the event's pair at the rounding level: its force is
/// below the floor), else Newton on `past`'s network with the continued
/// energy (a contact at the rounding level cannot flicker out of it on the
/// way). `Some` when that state is on another network than `net_a` and
/// stable (a continuous change); `None` when the new network cannot hold
/// the packing. Each state tried is emitted as a trial; returns the trials.
fn successor<const D: usize>(
    ctx: &mut Context<'_, D>,
    past: &RelaxedState<D>,
    net_a: &crate::energy::ContactNetwork,
    target_index: u32,
    target: f64,
    dphi: f64,
) -> Result<Successor<D>, ProtocolError> {
    let net_past = ctx.bracket_network(past);
    let mut trial = if super::encode::is_converged(past) && net_past != *net_a {
        // A step without a minimization still counts as one (every step
        // message does, also in a resumed run's tally).
        ctx.counters.minimizations += 1;
        let mut t = past.clone();
        (t.newton_steps, t.factorizations, t.force_evaluations) = (0, 0, 0);
        t
    } else {
        let mut q = past.packing.clone();
        ctx.counters.minimizations += 1;
        let r = ctx.newton_fixed(&mut q, &net_past, &past.obs.rattler, None);
        let mut t = RelaxedState::measure(q, newton_report(r.status), &mut ctx.field);
        t.newton_steps = r.steps;
        t.factorizations = r.factorizations;
        t.force_evaluations = r.force_evals;
        t.newton = Some(r.status);
        t
    };
    let other = ctx.bracket_network(&trial) != *net_a;
    let stable = check_stable(ctx, &mut trial);
    let step = ctx.next_step();
    emit_trial(
        ctx,
        &trial,
        step,
        target_index,
        target,
        dphi,
        !other && stable,
    )?;
    let state = LabeledState {
        state: trial,
        target,
        step,
    };
    Ok(match (other, stable) {
        (true, true) => Successor::Continuous(state),
        (false, true) => Successor::Before(state),
        _ => Successor::Unstable,
    })
}

/// What [`successor`] found.
enum Successor<const D: usize> {
    /// A stable state on another network: the change is continuous.
    Continuous(LabeledState<D>),
    /// Balanced, the event's pair came back to its side of the root: a
    /// stable state of `a`'s own network (the event was not resolved at
    /// that width: the search goes on above it).
    Before(LabeledState<D>),
    /// The new network cannot hold the packing.
    Unstable,
}

/// The minimizer report of a Newton trial: status `Newton` when it
/// converged, `NewtonFailed` otherwise (the reason is the trial's Newton
/// status).
pub(super) fn newton_report(status: NewtonStatus) -> crate::minimize::FireReport {
    crate::minimize::FireReport {
        status: if status == NewtonStatus::Converged {
            crate::minimize::MinimizerStatus::Newton
        } else {
            crate::minimize::MinimizerStatus::NewtonFailed
        },
        iterations: 0,
        energy: 0.0,
        mean_force_sq: 0.0,
    }
}

/// `1 / sum |u_i|^2` (infinite for a zero tangent).
fn inverse_norm_sq<const D: usize>(u: &[crate::space::Vector<D>]) -> f64 {
    1.0 / u.iter().map(|v| v.norm_squared()).sum::<f64>()
}

/// Emits one refinement trial as a compression step.
fn emit_trial<const D: usize>(
    ctx: &mut Context<'_, D>,
    trial: &RelaxedState<D>,
    step: u64,
    target_index: u32,
    target: f64,
    dphi: f64,
    on_a: bool,
) -> Result<(), ProtocolError> {
    ctx.emit(step_message(
        trial,
        StepLabel {
            step,
            phase: msg::Phase::Bracket,
            target_index,
            pressure_target: target,
            dphi,
            outcome: if on_a {
                msg::StepOutcome::Below
            } else {
                msg::StepOutcome::Overshoot
            },
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_are_classified_by_the_pairs_that_differ() {
        let a = vec![(0, 1), (0, 2), (1, 3)];
        assert_eq!(
            classify_event(&a, &[(0, 1), (0, 2), (1, 3), (2, 3)]),
            Event::ContactFormed(2, 3)
        );
        assert_eq!(
            classify_event(&a, &[(0, 1), (1, 3)]),
            Event::ContactOpened(0, 2)
        );
        assert_eq!(classify_event(&a, &[(0, 1), (2, 3)]), Event::Other);
        assert_eq!(classify_event(&a, &a), Event::Other);
    }
}
