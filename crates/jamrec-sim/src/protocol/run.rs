//! One compression trajectory from a random dilute placement through the
//! ladder of target pressures (PHYSICS.md 5), with moduli at every accepted
//! state and the bracketing of every contact change (PHYSICS.md 6).
//!
//! The step each target starts with (PHYSICS.md 5.5): the secant prediction
//! `dphi = (P_t - P) / s` with `s` the slope `dP/dphi` between the two previous
//! accepted states (for the first target after onset: between the accepted
//! state and the last overshooting step), capped at `dphi_initial`. For
//! alpha > 2 the first target after the switch uses the local power law
//! `s = (alpha - 1) P / (phi - phi_J)` with `phi - phi_J` estimated from the
//! alpha = 2 seed as `P_seed / s_seed`.

use std::time::{Instant, SystemTime, UNIX_EPOCH};

use rand::SeedableRng;

use super::bracket::bracket_interval;
use super::compress::{
    Acceptance, SearchOutcome, TargetSearch, predicted_dphi, reach_target, secant,
};
use super::context::{Context, Counters};
use super::encode::{StateLabel, StepLabel, displacement_field, step_message};
use super::resume::ResumePoint;
use super::state::LabeledState;
use super::walk::{LegEnd, Path, Start, walk_to_target};
use super::{InvalidParams, ProtocolError, ProtocolMode, RelaxedState, RunParams};
use crate::energy::{ForceField, PowerLaw};
use crate::msg;
use crate::record::Sink;
use crate::space::Packing;

/// One accepted ladder state, for the human summary.
#[derive(Clone, Debug, PartialEq)]
pub struct StateRow {
    /// Ladder index.
    pub index: usize,
    /// Target pressure.
    pub target: f64,
    /// Measured pressure.
    pub pressure: f64,
    /// Packing fraction.
    pub phi: f64,
    /// `N_c - N_c^0`.
    pub excess_contacts: i64,
    /// Number of rattlers.
    pub n_rattlers: usize,
    /// Analytic G.
    pub g: f64,
    /// Numerical G when computed.
    pub g_numeric: Option<f64>,
    /// Bulk modulus.
    pub bulk: f64,
    /// Contact changes bracketed below this state.
    pub changes_below: u64,
    /// P jumped over this target's window (instability): the state is the
    /// first one above it.
    pub window_missed: bool,
}

/// What a finished trajectory reports.
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// Identifier.
    pub run_id: String,
    /// One row per accepted ladder state.
    pub rows: Vec<StateRow>,
    /// Contact changes bracketed.
    pub n_changes: u64,
    /// Counters (steps, minimizations, FIRE iterations, caps, timings).
    pub counters: Counters,
    /// Wall time of the run in seconds.
    pub wall_secs: f64,
}

fn secs(d: std::time::Duration, on: bool) -> f64 {
    if on { d.as_secs_f64() } else { 0.0 }
}

/// Runs one trajectory in dimension `D` (must equal `params.dim`), emitting
/// every message into `sink` (the caller finishes the sink).
pub fn run_trajectory<const D: usize>(
    params: &RunParams,
    sink: &mut dyn Sink,
) -> Result<RunSummary, ProtocolError> {
    run_inner::<D>(params, sink, None)
}

/// Continues a recorded trajectory after the state of `point` (see
/// [`resume_point`](super::resume_point)): re-emits the recording's messages
/// up to that state, then runs the rest of the ladder. `params` must be the
/// recording's own ([`params_from_header`](super::params_from_header)).
pub fn resume_trajectory<const D: usize>(
    params: &RunParams,
    sink: &mut dyn Sink,
    point: ResumePoint<D>,
) -> Result<RunSummary, ProtocolError> {
    run_inner::<D>(params, sink, Some(point))
}

/// Makes faer's linear algebra (the Hessian factorizations, the dense
/// fallbacks, the eigensolvers) run sequentially, so that a trajectory's
/// messages do not depend on the number of threads (rayon's, which faer
/// takes by default: its parallel kernels split and sum in an order that
/// depends on the thread count). The setting is process-wide, and the
/// protocol sets it wherever it starts; parallelism is across trajectories
/// (`jamrec study`), not within one. (faer's `rayon` feature cannot be
/// turned off instead: features unify across the dependency tree.)
pub(super) fn sequential_linear_algebra() {
    faer::set_global_parallelism(faer::Par::Seq);
}

fn run_inner<const D: usize>(
    params: &RunParams,
    sink: &mut dyn Sink,
    mut resume: Option<ResumePoint<D>>,
) -> Result<RunSummary, ProtocolError> {
    params.validate()?;
    sequential_linear_algebra();
    if params.dim != D {
        return Err(InvalidParams::RunEngineDim {
            dim: params.dim,
            engine: D,
        }
        .into());
    }
    let t_start = Instant::now();
    let timings = !params.no_timings;
    let p = &params.protocol;
    let targets = p.targets();
    let diameters = params.diameters();
    let seeded = params.alpha > 2.0;
    let wall_ms = if timings {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_millis() as u64)
            .unwrap_or(0)
    } else {
        0
    };
    if let Some(point) = resume.as_mut() {
        for m in std::mem::take(&mut point.prefix) {
            sink.emit(&m)?;
        }
        sink.flush()?;
    } else {
        sink.emit(&params.header(wall_ms).into())?;
    }
    let start_alpha = if seeded { 2.0 } else { params.alpha };
    let potential =
        PowerLaw::new(start_alpha).ok_or(InvalidParams::Alpha { alpha: start_alpha })?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(params.seed);
    let packing = Packing::<D>::random(diameters, p.phi_initial, &mut rng);
    let field = ForceField::new(potential, packing.max_diameter(), params.neighbors);
    let counters = resume
        .as_ref()
        .map(|r| r.counters.clone())
        .unwrap_or_default();
    let mut ctx = Context {
        params,
        field,
        sink,
        counters,
        past_onset: false,
    };
    if resume.is_some() {
        let potential = PowerLaw::new(params.alpha).ok_or(InvalidParams::Alpha {
            alpha: params.alpha,
        })?;
        ctx.field.set_potential(potential);
    }
    // The states and changes recorded so far, kept when the ladder fails:
    // the run's end counts what the recording holds.
    let mut rows = Vec::new();
    let mut n_changes = 0u64;
    let failure = match ladder(
        &mut ctx,
        packing,
        &targets,
        resume,
        (&mut rows, &mut n_changes),
    ) {
        Ok(()) => None,
        // A sink that fails cannot record the failure either.
        Err(e @ ProtocolError::Record(_)) => return Err(e),
        Err(e) => Some(e),
    };
    let warnings = warnings(&ctx.counters);
    let status = if failure.is_some() {
        msg::RunStatus::Failed
    } else if !warnings.is_empty() {
        msg::RunStatus::CompletedWithWarnings
    } else {
        msg::RunStatus::Completed
    };
    // The failure first, then the warnings in words.
    let message = failure
        .as_ref()
        .map(ToString::to_string)
        .into_iter()
        .chain(warnings)
        .collect::<Vec<_>>()
        .join("; ");
    let c = ctx.counters.clone();
    let wall = t_start.elapsed();
    ctx.emit(msg::RunEnd {
        status: status as i32,
        message,
        n_steps: c.steps,
        n_states: rows.len() as u64,
        n_changes,
        n_minimizations: c.minimizations,
        fire_iterations: c.fire_iterations,
        n_iteration_caps: c.iteration_caps,
        n_solver_fallbacks: c.solver_fallbacks,
        wall_secs: secs(wall, timings),
        wall_secs_minimize: secs(c.minimize_time, timings),
        wall_secs_moduli: secs(c.moduli_time, timings),
        wall_secs_brackets: secs(c.bracket_time, timings),
        newton_steps: c.newton_steps,
        factorizations: c.factorizations,
        force_evaluations: c.force_evaluations,
        n_newton_failed: c.newton_failed,
        n_unconverged_states: c.unconverged_states,
    })?;
    ctx.flush()?;
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(RunSummary {
        run_id: params.run_id(),
        rows,
        n_changes,
        counters: c,
        wall_secs: wall.as_secs_f64(),
    })
}

/// The run's warnings, one phrase each (empty: none). Newton trials that
/// failed inside a refinement are not warnings: they locate the event.
fn warnings(c: &Counters) -> Vec<String> {
    let plural = |n: u64, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
    let mut w = Vec::new();
    if c.iteration_caps > 0 {
        w.push(plural(
            c.iteration_caps,
            "FIRE minimization hit its iteration cap",
            "FIRE minimizations hit their iteration cap",
        ));
    }
    if c.solver_fallbacks > 0 {
        w.push(plural(
            c.solver_fallbacks,
            "moduli solve fell back from sparse Cholesky (the pinned Hessian did not factor)",
            "moduli solves fell back from sparse Cholesky (the pinned Hessian did not factor)",
        ));
    }
    if c.unconverged_states > 0 {
        w.push(plural(
            c.unconverged_states,
            "recorded state is not converged (PackingState.converged = false)",
            "recorded states are not converged (PackingState.converged = false)",
        ));
    }
    w
}

fn relaxed_step<const D: usize>(
    ctx: &mut Context<'_, D>,
    t: &RelaxedState<D>,
    phase: msg::Phase,
) -> Result<u64, ProtocolError> {
    let step = ctx.next_step();
    ctx.emit(step_message(
        t,
        StepLabel {
            step,
            phase,
            target_index: 0,
            pressure_target: 0.0,
            dphi: 0.0,
            outcome: msg::StepOutcome::Relaxed,
        },
    ))?;
    Ok(step)
}

/// The accepted state of a search: on a jump over the window, the state above
/// it, flagged.
fn accept<const D: usize>(s: SearchOutcome<D>) -> (Acceptance<D>, bool) {
    match s {
        SearchOutcome::Accepted(r) => (r, false),
        SearchOutcome::Jump { below, above, step } => {
            let o = Some((above.phi(), above.pressure()));
            let _ = below;
            (
                Acceptance {
                    accepted: above,
                    last_overshoot: o,
                    step,
                },
                true,
            )
        }
    }
}

/// The rows of the ladder states recorded and the count of changes
/// recorded, filled as the ladder goes (a failure keeps them).
type Recorded<'a> = (&'a mut Vec<StateRow>, &'a mut u64);

fn ladder<const D: usize>(
    ctx: &mut Context<'_, D>,
    packing: Packing<D>,
    targets: &[f64],
    resume: Option<ResumePoint<D>>,
    out: Recorded<'_>,
) -> Result<(), ProtocolError> {
    if let Some(point) = resume {
        let ResumePoint {
            k,
            state: resumed,
            slope,
            rows,
            n_changes,
            family_prev,
            family_start,
            ..
        } = point;
        *out.0 = rows;
        *out.1 = n_changes;
        let current = resumed.state.clone();
        return ladder_from(
            ctx,
            targets,
            k + 1,
            current,
            Some(Below::Ladder(resumed, k as u64)),
            slope,
            out,
            0.0,
            (family_prev, family_start),
        );
    }
    let params = ctx.params;
    let p = &params.protocol;
    let seeded = params.alpha > 2.0;
    let first_phase = if seeded {
        msg::Phase::Seed
    } else {
        msg::Phase::Ladder
    };
    let mut current = ctx.relax(packing, false)?;
    relaxed_step(ctx, &current, first_phase)?;
    let slope: Option<f64> = None;
    let mut first_dphi = p.dphi_initial;
    let mut switched: Option<LabeledState<D>> = None;
    if seeded {
        let search = TargetSearch {
            target: p.seed_pressure,
            dphi: p.dphi_initial,
            phase: msg::Phase::Seed,
            target_index: 0,
        };
        let (r, _) = accept(reach_target(ctx, &current, search)?);
        ctx.past_onset = true;
        // The seed state (alpha = 2) with its moduli.
        let seed_label = StateLabel {
            state_index: 0,
            step: r.step,
            phase: msg::Phase::Seed,
            target_index: 0,
            pressure_target: p.seed_pressure,
        };
        emit_state_with_moduli(ctx, &r.accepted, seed_label)?;
        let seed_p = r.accepted.pressure();
        let seed_slope = r
            .last_overshoot
            .and_then(|o| secant((r.accepted.phi(), seed_p), o));
        let potential = PowerLaw::new(params.alpha).ok_or(InvalidParams::Alpha {
            alpha: params.alpha,
        })?;
        ctx.field.set_potential(potential);
        current = ctx.relax(r.accepted.packing, true)?;
        let step = relaxed_step(ctx, &current, msg::Phase::Switch)?;
        // The switched state (alpha) with its moduli; its pressure labels it
        // (as a bracket end it must not share the first target's label).
        let switch_label = StateLabel {
            state_index: 0,
            step,
            phase: msg::Phase::Switch,
            target_index: 0,
            pressure_target: current.pressure(),
        };
        emit_state_with_moduli(ctx, &current, switch_label)?;
        switched = Some(LabeledState {
            state: current.clone(),
            target: current.pressure(),
            step,
        });
        if current.pressure() >= targets[0] {
            return Err(ProtocolError::SwitchAboveTarget {
                alpha: params.alpha,
                pressure: current.pressure(),
                target: targets[0],
            });
        }
        // Local power law P ~ (phi - phi_J)^(alpha-1).
        let switch_slope =
            seed_slope.map(|s| (params.alpha - 1.0) * current.pressure() / (seed_p / s));
        first_dphi = predicted_dphi(
            current.pressure(),
            targets[0],
            switch_slope,
            p.dphi_initial,
            p.dphi_initial,
        );
    }
    ladder_from(
        ctx,
        targets,
        0,
        current,
        switched.map(Below::Switched),
        slope,
        out,
        first_dphi,
        (None, None),
    )
}

/// Emits `t` as a `PackingState` with its `Moduli` (the seed's and the
/// switched state's: no ladder bookkeeping).
fn emit_state_with_moduli<const D: usize>(
    ctx: &mut Context<'_, D>,
    t: &RelaxedState<D>,
    label: StateLabel,
) -> Result<(), ProtocolError> {
    let (state, moduli) = ctx.state_and_moduli(t, label, None);
    ctx.emit(state)?;
    ctx.emit(moduli)
}

/// What lies below the next ladder state.
enum Below<const D: usize> {
    /// The previous ladder state and its index.
    Ladder(LabeledState<D>, u64),
    /// The alpha > 2 trajectory's switched state, below the first target:
    /// its changes to the first ladder state are bracketed (from and to
    /// state index 0), with no displacement field.
    Switched(LabeledState<D>),
}

/// The ladder from target `start` on, given the state before it.
///
/// The Newton protocol (with changes bracketed) walks from each state to
/// the next target along the path ([`super::walk`]), locating the changes
/// on the way; a target that a change carried P past is skipped (counted
/// in the next state's `targets_skipped`), and the changes are emitted
/// after the ladder state that ends their interval. The reference protocol
/// reaches each target by compression and brackets the changes between
/// the two ladder states afterwards.
#[allow(clippy::too_many_arguments)]
fn ladder_from<const D: usize>(
    ctx: &mut Context<'_, D>,
    targets: &[f64],
    start: usize,
    mut current: RelaxedState<D>,
    mut prev: Option<Below<D>>,
    mut slope: Option<f64>,
    (rows, n_changes): Recorded<'_>,
    first_dphi: f64,
    (mut family_prev, mut family_start): (Option<(f64, f64)>, Option<msg::PackingState>),
) -> Result<(), ProtocolError> {
    let p = &ctx.params.protocol;
    let walking = p.mode == ProtocolMode::Newton && p.bracket_changes;
    // A jammed start (the switched state, or a resumed ladder state) is
    // past the onset.
    if current.pressure() > 0.0 {
        ctx.past_onset = true;
    }
    let mut skipped = 0u32;
    // The walk's state (the last change's upper end when a target was
    // skipped) and the changes found since the last ladder state.
    let mut walker: Option<LabeledState<D>> = None;
    let mut path = Path::default();
    let mut walk_tangent: Option<Option<crate::elastic::NextEvent<D>>> = None;
    for (k, &target) in targets.iter().enumerate().skip(start) {
        let below = match &prev {
            Some(Below::Ladder(l, _) | Below::Switched(l)) => {
                Some(walker.clone().unwrap_or_else(|| l.clone()))
            }
            None => None,
        };
        let from_index = match &prev {
            Some(Below::Ladder(_, index)) => *index,
            _ => 0,
        };
        let last = k + 1 == targets.len();
        let (r, window_missed, factored, reached_tangent) = match below {
            Some(b) if walking => {
                let leg = walk_to_target(
                    ctx,
                    &b,
                    target,
                    k as u32,
                    from_index,
                    n_changes,
                    &mut path,
                    Start {
                        family_prev: family_prev.filter(|_| walker.is_none()),
                        tangent: if walker.is_none() {
                            walk_tangent.take()
                        } else {
                            None
                        },
                        ladder: walker.is_none() && matches!(prev, Some(Below::Ladder(..))),
                    },
                )?;
                match leg {
                    LegEnd::Reached(acc, factored, tangent) => (acc, false, factored, tangent),
                    // A change carried P past this target: the walk goes on
                    // to the next one from the state after it; past the last
                    // one that state is recorded, flagged.
                    LegEnd::Passed(after) if last => (
                        Acceptance {
                            last_overshoot: None,
                            step: after.step,
                            accepted: after.state,
                        },
                        true,
                        None,
                        None,
                    ),
                    LegEnd::Passed(after) => {
                        skipped += 1;
                        walker = Some(after);
                        continue;
                    }
                }
            }
            _ => {
                if current.pressure() >= target && k > 0 {
                    // A jump carried P past this target too.
                    skipped += 1;
                    continue;
                }
                let dphi = if k == 0 {
                    first_dphi
                } else {
                    predicted_dphi(
                        current.pressure(),
                        target,
                        slope,
                        p.dphi_initial,
                        1e-3 * current.phi(),
                    )
                };
                let search = TargetSearch {
                    target,
                    dphi,
                    phase: msg::Phase::Ladder,
                    target_index: k as u32,
                };
                let (acc, missed) = accept(reach_target(ctx, &current, search)?);
                (acc, missed, None, None)
            }
        };
        walker = None;
        ctx.past_onset = true;
        let label = StateLabel {
            state_index: k as u64,
            step: r.step,
            phase: msg::Phase::Ladder,
            target_index: k as u32,
            pressure_target: target,
        };
        let (mut state, moduli, factored) = ctx.state_moduli_factored(&r.accepted, label, factored);
        // The next walk starts from this state with its tangent, from the
        // same factorization (already computed when a walk trial reached it).
        walk_tangent = if walking {
            Some(reached_tangent.unwrap_or_else(|| {
                crate::elastic::next_event_factored(
                    &r.accepted.packing,
                    &mut ctx.field,
                    &r.accepted.obs,
                    &factored,
                )
            }))
        } else {
            None
        };
        state.window_missed = window_missed;
        state.targets_skipped = skipped;
        skipped = 0;
        // Kept for the families it opens or closes (only sampled ones).
        let state_copy = (ctx.params.protocol.family_samples > 0).then(|| state.clone());
        ctx.emit(state)?;
        rows.push(StateRow {
            index: k,
            target,
            pressure: r.accepted.pressure(),
            phi: r.accepted.phi(),
            excess_contacts: r.accepted.obs.excess_contacts(),
            n_rattlers: r.accepted.obs.rattler.iter().filter(|&&x| x).count(),
            g: moduli.g,
            g_numeric: moduli.g_numeric,
            bulk: moduli.bulk,
            changes_below: 0,
            window_missed,
        });
        ctx.emit(moduli)?;
        let here = LabeledState {
            state: r.accepted,
            target,
            step: r.step,
        };
        let mut changes_below = 0;
        if let Some(Below::Ladder(prev, index)) = &prev {
            ctx.emit(displacement_field(
                &prev.state.packing,
                &here.state.packing,
                *index,
                k as u64,
            ))?;
            slope = secant(
                (prev.state.phi(), prev.state.pressure()),
                (here.state.phi(), here.state.pressure()),
            );
        } else {
            slope = r
                .last_overshoot
                .and_then(|o| secant((here.state.phi(), here.state.pressure()), o));
        }
        if walking {
            path.ladder_state_reached();
            changes_below = path.pending.len() as u64;
            let sampling = ctx.params.protocol.family_samples > 0;
            for mut change in path.pending.drain(..) {
                // A change below the first ladder state (from the switched
                // state) keeps index 0 at both ends.
                change.to_state_index = if matches!(prev, Some(Below::Ladder(..))) {
                    k as u64
                } else {
                    0
                };
                // The family this change closes, and the one it opens.
                let closed = if sampling {
                    let opened = change.upper.clone().filter(|u| u.pressure > 0.0);
                    std::mem::replace(&mut family_start, opened)
                        .map(|s| (s, change.lower.clone(), change.lower_pressure_max.clone()))
                } else {
                    None
                };
                ctx.emit(change)?;
                if let Some((start, Some(lower), pmax)) = closed {
                    super::family::sample_family(ctx, &start, &lower, pmax.as_ref(), k as u64)?;
                }
            }
            if let Some(here_msg) = state_copy {
                // The first ladder state opens the first family when no
                // change came before it; the last closes the last family.
                if k == start && start == 0 && family_start.is_none() && changes_below == 0 {
                    family_start = Some(here_msg.clone());
                }
                if last && let Some(s) = family_start.take() {
                    super::family::sample_family(ctx, &s, &here_msg, None, k as u64)?;
                }
            }
        } else if p.bracket_changes {
            match &prev {
                Some(Below::Ladder(prev, index))
                    if prev.state.network() != here.state.network() =>
                {
                    changes_below =
                        bracket_interval(ctx, prev, &here, *index, k as u64, n_changes)?;
                }
                Some(Below::Switched(sw)) if sw.state.network() != here.state.network() => {
                    changes_below = bracket_interval(ctx, sw, &here, 0, 0, n_changes)?;
                }
                _ => {}
            }
        }
        if let Some(row) = rows.last_mut() {
            row.changes_below = changes_below;
        }
        // The previous ladder state is on this state's family when no
        // change lies between them (the walk's first step uses it).
        family_prev = match &prev {
            Some(Below::Ladder(l, _)) if changes_below == 0 => {
                Some((l.state.phi(), l.state.pressure()))
            }
            _ => None,
        };
        ctx.flush()?;
        current = here.state.clone();
        prev = Some(Below::Ladder(here, k as u64));
    }
    Ok(())
}
