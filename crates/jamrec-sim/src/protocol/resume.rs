//! Resuming or forking a trajectory from a recorded accepted state.
//!
//! Everything the protocol carries from one target to the next is in the
//! recording: the accepted state's raw positions, box and minimizer outcome;
//! the previous accepted state's `(phi, P)` (the secant slope of the next
//! step); the step clock, the change counter and the counters of the run end.
//! The continuation re-emits the recording's messages up to and including the
//! processing of state `K` (its moduli, displacement and contact changes),
//! then continues with target `K + 1`, so the new recording carries the same
//! payloads as an uninterrupted run (wall-clock fields aside). This works
//! because nothing else is history dependent: the neighbour list is rebuilt at
//! every change of the box, i.e. at the start of every minimization.

use super::context::Counters;
use super::run::StateRow;
use super::state::LabeledState;
use super::{InvalidParams, ProtocolError, RelaxedState, ResumeError, RunParams};
use crate::energy::{ForceField, PowerLaw};
use crate::minimize::{FireReport, MinimizerStatus};
use crate::msg;
use crate::record::Message;

/// The state of a trajectory after processing accepted state `k`.
#[derive(Clone, Debug)]
pub struct ResumePoint<const D: usize> {
    /// Messages to re-emit first (header to the end of state `k`).
    pub prefix: Vec<Message>,
    /// Ladder index of the state resumed from.
    pub k: usize,
    /// The accepted state `k`.
    pub state: LabeledState<D>,
    /// Secant slope for the next target.
    pub slope: Option<f64>,
    /// Counters up to here (timings zero).
    pub counters: Counters,
    /// Rows of the states up to `k`.
    pub rows: Vec<StateRow>,
    /// Contact changes so far.
    pub n_changes: u64,
    /// The `(phi, P)` of the ladder state before `k` when no change lies
    /// between them (the same family: the walk's first step uses it).
    pub family_prev: Option<(f64, f64)>,
    /// The opening end of the family `k` lies on (the last change's upper
    /// end, or the first ladder state when no change came before; `None`
    /// after a collapse), whose samples are recorded when it closes
    /// ([`super::family`]).
    pub family_start: Option<msg::PackingState>,
}

/// The minimizer status recorded as `code`, for a state the run itself
/// wrote (a family's opening end): an unknown code reads as converged.
pub(super) fn recorded_status(code: i32) -> MinimizerStatus {
    status(code, 0).unwrap_or(MinimizerStatus::Converged)
}

/// The minimizer status recorded with state `k`; an unspecified or unknown
/// code is refused (a state's status is never guessed).
fn status(code: i32, state: usize) -> Result<MinimizerStatus, ResumeError> {
    Ok(match msg::MinimizerStatus::try_from(code) {
        Ok(msg::MinimizerStatus::Converged) => MinimizerStatus::Converged,
        Ok(msg::MinimizerStatus::Unjammed) => MinimizerStatus::Unjammed,
        Ok(msg::MinimizerStatus::IterationCap) => MinimizerStatus::IterationCap,
        Ok(msg::MinimizerStatus::PrecisionFloor) => MinimizerStatus::PrecisionFloor,
        Ok(msg::MinimizerStatus::Newton) => MinimizerStatus::Newton,
        Ok(msg::MinimizerStatus::Handoff) => MinimizerStatus::Handoff,
        Ok(msg::MinimizerStatus::NewtonFailed) => MinimizerStatus::NewtonFailed,
        Ok(msg::MinimizerStatus::Unspecified) | Err(_) => {
            return Err(ResumeError::UnknownMinimizerStatus { state, code });
        }
    })
}

/// Rebuilds the state of a recorded run after ladder state `from_state`
/// (default: the last complete one).
///
/// # Errors
/// [`ProtocolError::Resume`] when that state is not complete, does not fit
/// `params` or does not reproduce its recorded pressure.
pub fn resume_point<const D: usize>(
    messages: &[Message],
    params: &RunParams,
    from_state: Option<usize>,
) -> Result<ResumePoint<D>, ProtocolError> {
    let is_ladder_state =
        |m: &Message| matches!(m, Message::State(s) if s.phase == msg::Phase::Ladder as i32);
    // A state is complete when its processing ended: the next target's first
    // step, a later state, or the run end follows it.
    let mut complete: Vec<usize> = Vec::new();
    let mut open: Option<usize> = None;
    for m in messages {
        match m {
            Message::State(s) if is_ladder_state(m) => {
                if let Some(k) = open.replace(s.target_index as usize) {
                    complete.push(k);
                }
            }
            Message::Step(s) if s.phase == msg::Phase::Ladder as i32 => {
                if let Some(k) = open
                    && s.target_index as usize > k
                {
                    complete.push(k);
                    open = None;
                }
            }
            Message::End(_) => {
                if let Some(k) = open.take() {
                    complete.push(k);
                }
            }
            _ => {}
        }
    }
    let k = match from_state {
        Some(k) if complete.contains(&k) => k,
        Some(k) => {
            return Err(ResumeError::NotComplete { state: k }.into());
        }
        None => *complete.last().ok_or(ResumeError::NoCompleteState)?,
    };
    // The prefix: everything before the first message of a later target.
    let end = messages
        .iter()
        .position(|m| match m {
            Message::Step(s) => s.phase == msg::Phase::Ladder as i32 && s.target_index as usize > k,
            Message::State(s) => is_ladder_state(m) && s.target_index as usize > k,
            Message::End(_) => true,
            _ => false,
        })
        .unwrap_or(messages.len());
    let mut counters = Counters::default();
    let mut rows: Vec<StateRow> = Vec::new();
    let mut n_changes = 0u64;
    let mut last_overshoot0: Option<(f64, f64)> = None;
    let mut states: Vec<&msg::PackingState> = Vec::new();
    let mut family_start: Option<&msg::PackingState> = None;
    let mut any_change = false;
    let count_moduli = |m: &msg::Moduli, c: &mut Counters| {
        // As `Context::moduli`: a state without a backbone is no fallback.
        if m.solver != msg::Solver::SparseCholesky as i32
            && !(m.solver == msg::Solver::None as i32 && m.g == 0.0)
        {
            c.solver_fallbacks += 1;
        }
    };
    for m in &messages[..end] {
        counters.count_recorded(m);
        match m {
            Message::Step(s) => {
                counters.steps = counters.steps.max(s.step + 1);
                counters.minimizations += 1;
                counters.fire_iterations += s.fire_iterations;
                counters.newton_steps += u64::from(s.newton_steps);
                counters.factorizations += u64::from(s.factorizations);
                counters.force_evaluations += s.force_evaluations;
                if s.minimizer_status == msg::MinimizerStatus::Newton as i32
                    && s.fire_iterations == 0
                {
                    counters.newton_only += 1;
                }
                if s.minimizer_status == msg::MinimizerStatus::IterationCap as i32
                    || s.fire_iteration_cap
                {
                    counters.iteration_caps += 1;
                }
                if s.phase == msg::Phase::Ladder as i32
                    && s.target_index == 0
                    && s.outcome == msg::StepOutcome::Overshoot as i32
                {
                    last_overshoot0 = Some((s.phi, s.pressure));
                }
            }
            Message::State(s) if is_ladder_state(m) => {
                states.push(s);
                rows.push(StateRow {
                    index: s.target_index as usize,
                    target: s.pressure_target,
                    pressure: s.pressure,
                    phi: s.phi,
                    excess_contacts: i64::from(s.excess_contacts),
                    n_rattlers: s.rattlers.len(),
                    g: f64::NAN,
                    g_numeric: None,
                    bulk: f64::NAN,
                    changes_below: 0,
                    window_missed: s.window_missed,
                });
            }
            // The seed's and the switched state's moduli count too.
            Message::Moduli(md) if md.phase != msg::Phase::Ladder as i32 => {
                count_moduli(md, &mut counters);
            }
            Message::Moduli(md) => {
                count_moduli(md, &mut counters);
                if let Some(row) = rows.last_mut() {
                    row.g = md.g;
                    row.g_numeric = md.g_numeric;
                    row.bulk = md.bulk;
                }
            }
            Message::Change(c) => {
                n_changes += 1;
                any_change = true;
                family_start = c.upper.as_ref().filter(|u| u.pressure > 0.0);
                for md in [&c.lower_moduli, &c.upper_moduli].into_iter().flatten() {
                    count_moduli(md, &mut counters);
                }
                if let Some(row) = rows.iter_mut().find(|r| r.index as u64 == c.to_state_index) {
                    row.changes_below += 1;
                }
            }
            _ => {}
        }
    }
    let s = *states.last().ok_or(ResumeError::NoStateBefore)?;
    if s.dim as usize != D || s.positions.len() != D * params.n || s.diameters.len() != params.n {
        return Err(ResumeError::ShapeMismatch { state: k }.into());
    }
    let packing = super::encode::packing_from_state::<D>(s);
    let potential = PowerLaw::new(params.alpha).ok_or(InvalidParams::Alpha {
        alpha: params.alpha,
    })?;
    let mut field = ForceField::<D>::new(potential, packing.max_diameter(), params.neighbors);
    let report = FireReport {
        status: status(s.minimizer_status, k)?,
        iterations: 0,
        energy: s.energy,
        mean_force_sq: s.mean_force_sq,
    };
    let trial = RelaxedState::measure(packing, report, &mut field);
    if trial.pressure().to_bits() != s.pressure.to_bits() {
        return Err(ResumeError::PressureNotReproduced {
            state: k,
            recorded: s.pressure,
            measured: trial.pressure(),
        }
        .into());
    }
    let slope = if states.len() >= 2 {
        let p = states[states.len() - 2];
        super::compress::secant((p.phi, p.pressure), (trial.phi(), trial.pressure()))
    } else {
        last_overshoot0.and_then(|o| super::compress::secant((trial.phi(), trial.pressure()), o))
    };
    let family_prev = match (states.len(), rows.last()) {
        (2.., Some(row)) if row.changes_below == 0 => {
            let p = states[states.len() - 2];
            Some((p.phi, p.pressure))
        }
        _ => None,
    };
    // As the run keeps it: the first ladder state opens the first family
    // when no change came before it.
    if !any_change {
        family_start = states.first().copied();
    }
    Ok(ResumePoint {
        family_prev,
        family_start: family_start.cloned(),
        prefix: messages[..end].to_vec(),
        k,
        state: LabeledState {
            state: trial,
            target: s.pressure_target,
            step: s.step,
        },
        slope,
        counters,
        rows,
        n_changes,
    })
}
