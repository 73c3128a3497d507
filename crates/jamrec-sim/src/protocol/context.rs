//! Shared state of one trajectory: the force field, the sink, the clock and
//! the counters.

use std::time::{Duration, Instant};

use super::{ProtocolError, ProtocolMode, RelaxedState, RunParams};
use crate::elastic::{NewtonReport, NewtonStatus, newton_polish};
use crate::energy::ForceField;
use crate::minimize::{
    FireReport, MinimizerStatus, StepControl, minimize, minimize_with_step_control,
};
use crate::record::{Message, Sink};
use crate::space::Packing;

/// A bracket state whose contact forces are within this factor of their
/// rounding error (`ForceBalance::floor_ratio` at least this) counts as
/// unjammed (see [`Context::bracket_network`]); at the lowest targets the
/// ratio is about 1e-8.
pub const UNJAMMED_FLOOR_RATIO: f64 = 1e-3;

/// Counters of a trajectory.
#[derive(Clone, Debug, Default)]
pub struct Counters {
    /// Compression steps emitted (the simulation clock).
    pub steps: u64,
    /// Minimizations run.
    pub minimizations: u64,
    /// FIRE iterations in all minimizations.
    pub fire_iterations: u64,
    /// Minimizations in which FIRE hit its iteration cap (once per
    /// minimization, however many FIRE runs it took; Newton may have
    /// finished the state after the cap: the step's `fire_iteration_cap`).
    pub iteration_caps: u64,
    /// Newton steps accepted.
    pub newton_steps: u64,
    /// Hessian factorizations by Newton's method.
    pub factorizations: u64,
    /// Force evaluations: FIRE's (one per iteration plus the first) and
    /// Newton's (one per trial step plus the first).
    pub force_evaluations: u64,
    /// Minimizations finished by Newton alone (no FIRE iteration).
    pub newton_only: u64,
    /// Minimizations where Newton failed after the hand-off and FIRE had to
    /// run to its floor.
    pub newton_fallbacks: u64,
    /// Analytic moduli that needed a fallback solver.
    pub solver_fallbacks: u64,
    /// Recorded trials Newton could not finish (steps with status
    /// `NewtonFailed`, the refinement's trials above an event included).
    pub newton_failed: u64,
    /// Recorded states (`PackingState` messages, change ends included)
    /// that are not converged.
    pub unconverged_states: u64,
    /// Time spent in minimizations.
    pub minimize_time: Duration,
    /// Time spent in moduli.
    pub moduli_time: Duration,
    /// Time spent bracketing changes.
    pub bracket_time: Duration,
}

impl Counters {
    /// Counts what a recorded message says about convergence: one place,
    /// used as messages go out and when a resumed run replays them, so both
    /// count the same.
    pub fn count_recorded(&mut self, m: &Message) {
        let unconverged = |s: &crate::msg::PackingState| !s.converged;
        match m {
            Message::Step(s)
                if s.minimizer_status == crate::msg::MinimizerStatus::NewtonFailed as i32 =>
            {
                self.newton_failed += 1;
            }
            Message::State(s) if unconverged(s) => self.unconverged_states += 1,
            Message::Moduli(m) => self.factorizations += u64::from(m.factorizations),
            Message::Change(c) => {
                self.factorizations += u64::from(c.pressure_max_factorizations);
                self.factorizations += u64::from(c.landing_factorizations);
                self.factorizations += [&c.lower_moduli, &c.upper_moduli]
                    .into_iter()
                    .flatten()
                    .map(|m| u64::from(m.factorizations))
                    .sum::<u64>();
                self.unconverged_states +=
                    [&c.lower, &c.upper, &c.lower_pressure_max, &c.upper_landing]
                        .into_iter()
                        .flatten()
                        .filter(|s| unconverged(s))
                        .count() as u64;
            }
            _ => {}
        }
    }
}

/// One trajectory's working state.
pub struct Context<'a, const D: usize> {
    /// Parameters.
    pub params: &'a RunParams,
    /// The force field (its potential is switched for alpha > 2).
    pub field: ForceField<D>,
    /// Where messages go.
    pub sink: &'a mut dyn Sink,
    /// Counters.
    pub counters: Counters,
    /// Whether the onset (the first seed or ladder state) is accepted. Until
    /// then the relaxations are the reference's; after it FIRE's time step
    /// follows the contacts' stiffness in the Newton protocol
    /// ([`StepControl`]).
    pub past_onset: bool,
}

impl<'a, const D: usize> Context<'a, D> {
    /// FIRE's time-step control of the Newton protocol's relaxations: on
    /// once the onset is accepted.
    fn fire_control(&self) -> Option<StepControl> {
        self.past_onset.then(StepControl::default)
    }

    /// Minimizes `packing`, counts it and measures the result. `warm`: the
    /// packing is a force-balanced state changed a little (compressed, or
    /// its potential switched), so Newton's method is tried on it first.
    pub fn relax(
        &mut self,
        packing: Packing<D>,
        warm: bool,
    ) -> Result<RelaxedState<D>, ProtocolError> {
        match self.params.protocol.mode {
            ProtocolMode::Reference => self.relax_fire(packing),
            ProtocolMode::Newton => self.relax_newton(packing, warm, self.fire_control()),
        }
    }

    /// Newton's method on `packing` in place, counted; `tally` (steps,
    /// factorizations) accumulates this trial's share.
    pub(super) fn newton(
        &mut self,
        packing: &mut Packing<D>,
        tally: &mut (u32, u32),
    ) -> NewtonReport {
        let r = newton_polish(packing, &mut self.field, &self.params.newton);
        self.counters.newton_steps += u64::from(r.steps);
        self.counters.factorizations += u64::from(r.factorizations);
        self.counters.force_evaluations += r.force_evals;
        tally.0 += r.steps;
        tally.1 += r.factorizations;
        r
    }

    /// Newton's method on `packing` in place on the fixed `network` with the
    /// continued energy ([`crate::elastic::newton_fixed`]), counted like
    /// [`Self::newton`].
    pub(super) fn newton_fixed(
        &mut self,
        packing: &mut Packing<D>,
        network: &[(u32, u32)],
        rattler: &[bool],
        chord: Option<&crate::elastic::PinnedFactor<D>>,
    ) -> NewtonReport {
        let r = crate::elastic::newton_fixed_from(
            packing,
            &mut self.field,
            network,
            rattler,
            &self.params.newton,
            chord,
        );
        self.counters.newton_steps += u64::from(r.steps);
        self.counters.factorizations += u64::from(r.factorizations);
        self.counters.force_evaluations += r.force_evals;
        r
    }

    fn count_fire(&mut self, r: &FireReport) {
        self.counters.fire_iterations += r.iterations;
        self.counters.force_evaluations += r.iterations + 1;
    }

    fn check_box(&self, packing: &Packing<D>) -> Result<(), ProtocolError> {
        let range = packing.max_diameter() + self.params.neighbors.skin;
        if packing.sim_box.box_len < 2.0 * range {
            return Err(ProtocolError::BoxTooSmall {
                box_len: packing.sim_box.box_len,
                range,
            });
        }
        Ok(())
    }

    /// Newton mode (see [`ProtocolMode::Newton`]): Newton alone on a warm
    /// start; otherwise FIRE to the hand-off, Newton; if Newton fails there,
    /// FIRE on to its floor and Newton once more. A state Newton could not
    /// finish is `NewtonFailed`, with Newton's outcome in `RelaxedState::newton`
    /// (format 1.3; before, it kept FIRE's status).
    ///
    /// `control` lets FIRE's time step follow the contacts' stiffness
    /// ([`StepControl`], issue 19 item 2): on in every relaxation of the
    /// Newton protocol after the onset (escapes past instabilities,
    /// re-jammings, steps below jamming after a collapse), off before it
    /// ([`Self::past_onset`]) and in [`Self::finish_fire_state`].
    fn relax_newton(
        &mut self,
        packing: Packing<D>,
        warm: bool,
        control: Option<StepControl>,
    ) -> Result<RelaxedState<D>, ProtocolError> {
        self.check_box(&packing)?;
        let t0 = Instant::now();
        self.counters.minimizations += 1;
        let evals0 = self.counters.force_evaluations;
        let mut tally = (0u32, 0u32);
        let mut last_newton: Option<NewtonStatus> = None;
        if warm {
            let mut p = packing.clone();
            let r = self.newton(&mut p, &mut tally);
            if r.status == NewtonStatus::Converged {
                self.counters.newton_only += 1;
                return Ok(self.finish(
                    p,
                    0,
                    (MinimizerStatus::Newton, Some(r.status)),
                    (tally.0, tally.1, evals0),
                    t0,
                ));
            }
        }
        let mut packing = packing;
        let handoff = Some(self.params.protocol.newton_handoff).filter(|&h| h > 0.0);
        let fr = minimize_with_step_control(
            &mut packing,
            &mut self.field,
            &self.params.fire,
            handoff,
            control,
        );
        self.count_fire(&fr);
        let mut iterations = fr.iterations;
        let mut status = fr.status;
        // Newton is tried after the iteration cap too (issue 18): a capped
        // FIRE state is often one Newton step from balance. `capped` keeps
        // the cap counted when Newton finishes it.
        let mut capped = status == MinimizerStatus::IterationCap;
        if status == MinimizerStatus::Unjammed {
            return Ok(self.finish(
                packing,
                iterations,
                (status, None),
                (tally.0, tally.1, evals0),
                t0,
            ));
        }
        let mut placed = false;
        for round in 0..3 {
            let mut p = packing.clone();
            let r = self.newton(&mut p, &mut tally);
            last_newton = Some(r.status);
            if r.status == NewtonStatus::Converged {
                let mut t = self.finish(
                    p,
                    iterations,
                    (MinimizerStatus::Newton, last_newton),
                    (tally.0, tally.1, evals0),
                    t0,
                );
                t.fire_capped = capped;
                self.counters.iteration_caps += u64::from(capped);
                return Ok(t);
            }
            if round == 2 {
                break;
            }
            if status == MinimizerStatus::Handoff {
                // Newton could not finish the hand-off state (wrong network
                // or a saddle): FIRE on to its own floor, then Newton once
                // more.
            } else if !placed && self.place_pressing(&mut packing) {
                // FIRE stopped on a saddle where a particle the rattler rule
                // removes is squeezed between neighbours (two collinear
                // compressed contacts: no net force on it, none on FIRE's
                // velocity). Placed at the centre of its cage it carries no
                // force, and the backbone it pressed on is out of balance:
                // FIRE relaxes the rearrangement from there.
                placed = true;
            } else {
                break;
            }
            self.counters.newton_fallbacks += 1;
            let fr = minimize_with_step_control(
                &mut packing,
                &mut self.field,
                &self.params.fire,
                None,
                control,
            );
            self.count_fire(&fr);
            iterations += fr.iterations;
            status = fr.status;
            capped |= status == MinimizerStatus::IterationCap;
        }
        // Newton was tried on FIRE's state and could not finish it: the
        // state is recorded as such, with Newton's reason, not under FIRE's
        // status (format 1.3), unless FIRE stopped at its iteration cap
        // (kept: the cap is the first thing wrong with it). An unjammed
        // state needs no Newton, and a state without a backbone has nothing
        // for it to balance.
        if !matches!(
            status,
            MinimizerStatus::Unjammed | MinimizerStatus::IterationCap
        ) && last_newton.is_some_and(|s| s != NewtonStatus::NoBackbone)
        {
            status = MinimizerStatus::NewtonFailed;
            // Its rattlers still go to the centre of their cages (Newton
            // placed them only on its own copy): a rattler carries no force
            // in a recorded state, balanced or not.
            let obs = crate::energy::Observables::measure(&packing, &mut self.field);
            if !obs.backbone.is_empty() {
                crate::minimize::place_rattlers(&mut packing, &obs.rattler);
            }
        }
        let mut t = self.finish(
            packing,
            iterations,
            (status, last_newton),
            (tally.0, tally.1, evals0),
            t0,
        );
        t.fire_capped = capped;
        self.counters.iteration_caps += u64::from(capped);
        Ok(t)
    }

    /// When a rattler of `packing` presses on a neighbour
    /// ([`crate::energy::Observables::rattler_pressing`]), places the
    /// rattlers at the centre of their cages and returns true.
    fn place_pressing(&mut self, packing: &mut Packing<D>) -> bool {
        let obs = crate::energy::Observables::measure(packing, &mut self.field);
        if obs.backbone.is_empty() || !obs.rattler_pressing() {
            return false;
        }
        crate::minimize::place_rattlers(packing, &obs.rattler);
        true
    }

    fn finish(
        &mut self,
        packing: Packing<D>,
        iterations: u64,
        (status, newton): (MinimizerStatus, Option<NewtonStatus>),
        (newton_steps, factorizations, evals0): (u32, u32, u64),
        t0: Instant,
    ) -> RelaxedState<D> {
        let report = FireReport {
            status,
            iterations,
            energy: 0.0,
            mean_force_sq: 0.0,
        };
        let mut t = RelaxedState::measure(packing, report, &mut self.field);
        t.newton_steps = newton_steps;
        t.factorizations = factorizations;
        t.force_evaluations = self.counters.force_evaluations - evals0;
        t.newton = newton;
        self.counters.minimize_time += t0.elapsed();
        t
    }

    /// A state FIRE relaxed to its floor, finished as [`Self::relax`]
    /// finishes one in the Newton protocol (Newton from it; FIRE again only
    /// if Newton cannot), counted as the same minimization.
    pub(super) fn finish_fire_state(
        &mut self,
        fire: RelaxedState<D>,
    ) -> Result<RelaxedState<D>, ProtocolError> {
        let (iterations, evaluations) = (fire.report.iterations, fire.force_evaluations);
        let capped = fire.report.status == MinimizerStatus::IterationCap;
        let mut t = self.relax_newton(fire.packing, true, None)?;
        self.counters.minimizations -= 1;
        // Newton alone finished it, but after FIRE's iterations: not a
        // Newton-only minimization (a resumed run counts those from the
        // messages, `fire_iterations == 0`).
        if t.report.iterations == 0 && t.report.status == MinimizerStatus::Newton && iterations > 0
        {
            self.counters.newton_only -= 1;
        }
        t.report.iterations += iterations;
        t.force_evaluations += evaluations;
        // One minimization, one cap at most: FIRE's cap (counted when it
        // happened) stays flagged on the finished state.
        if capped {
            if t.fire_capped || t.report.status == MinimizerStatus::IterationCap {
                self.counters.iteration_caps -= 1;
            }
            t.fire_capped = true;
        }
        Ok(t)
    }

    /// Reference mode: FIRE to its floor, then the rattlers placed at the
    /// centre of their cages ([`crate::minimize::place_rattlers`]).
    pub(super) fn relax_fire(
        &mut self,
        mut packing: Packing<D>,
    ) -> Result<RelaxedState<D>, ProtocolError> {
        self.check_box(&packing)?;
        let t0 = Instant::now();
        let report: FireReport = minimize(&mut packing, &mut self.field, &self.params.fire);
        // The rattler rule belongs to the observables (issue 18): FIRE stops
        // with rattlers wherever its last iterations left them, touching a
        // neighbour at its force tolerance; placed at the centre of their
        // cages they carry no force, and one that still presses shows.
        let obs = crate::energy::Observables::measure(&packing, &mut self.field);
        // An unjammed state (no backbone) has no cages.
        if !obs.backbone.is_empty() {
            crate::minimize::place_rattlers(&mut packing, &obs.rattler);
        }
        self.counters.minimizations += 1;
        self.count_fire(&report);
        if report.status == MinimizerStatus::IterationCap {
            self.counters.iteration_caps += 1;
        }
        let mut t = RelaxedState::measure(packing, report, &mut self.field);
        t.force_evaluations = report.iterations + 1;
        self.counters.minimize_time += t0.elapsed();
        Ok(t)
    }

    /// Emits one message.
    pub fn emit(&mut self, msg: impl Into<Message>) -> Result<(), ProtocolError> {
        let msg = msg.into();
        self.counters.count_recorded(&msg);
        self.sink.emit(&msg)?;
        Ok(())
    }

    /// Asks the sinks to make everything so far durable.
    pub fn flush(&mut self) -> Result<(), ProtocolError> {
        self.sink.flush()?;
        Ok(())
    }

    /// Next value of the step clock.
    pub fn next_step(&mut self) -> u64 {
        let s = self.counters.steps;
        self.counters.steps += 1;
        s
    }
}

impl<const D: usize> Context<'_, D> {
    /// The network a bracket compares: the backbone network, or (Newton
    /// protocol) none for a state whose contact forces are at the rounding
    /// level ([`UNJAMMED_FLOOR_RATIO`], no backbone included). After a
    /// collapse such a state's contacts carry overlaps of a few ulps and their
    /// network is noise; treated as unjammed, the collapse and the re-jamming
    /// are bracketed as one change each.
    #[allow(
        clippy::neg_cmp_op_on_partial_ord,
        reason = "a NaN floor ratio must count as not below the threshold"
    )]
    pub fn bracket_network(&self, t: &RelaxedState<D>) -> crate::energy::ContactNetwork {
        if self.params.protocol.mode == ProtocolMode::Newton
            && !(t.balance.floor_ratio < UNJAMMED_FLOOR_RATIO)
        {
            Vec::new()
        } else {
            t.network()
        }
    }

    /// The `PackingState` message of `t`, with its soft spots (one
    /// factorization, not counted here: the caller records it).
    pub fn state_message(
        &mut self,
        t: &RelaxedState<D>,
        label: super::encode::StateLabel,
    ) -> crate::msg::PackingState {
        let t0 = Instant::now();
        let soft = crate::elastic::soft_spots(&t.packing, &mut self.field, &t.obs);
        self.counters.moduli_time += t0.elapsed();
        super::encode::packing_state(t, label, &soft)
    }

    /// The `PackingState` message of `t` and its analytic moduli (and the
    /// numerical G when requested), the soft spots and the moduli from one
    /// factorization of its pinned Hessian: `factored` when the caller has
    /// it (the Newton trial that reached the state checked its stability
    /// with it), else a new one. `Moduli.factorizations` says how many this
    /// took, and counts them when the message goes out
    /// ([`Counters::count_recorded`]).
    pub fn state_and_moduli(
        &mut self,
        t: &RelaxedState<D>,
        label: super::encode::StateLabel,
        factored: Option<crate::elastic::Factored<D>>,
    ) -> (crate::msg::PackingState, crate::msg::Moduli) {
        let (state, moduli, _) = self.state_moduli_factored(t, label, factored);
        (state, moduli)
    }

    /// [`Self::state_and_moduli`], also giving back the factorization (for
    /// the state's tangent).
    pub fn state_moduli_factored(
        &mut self,
        t: &RelaxedState<D>,
        label: super::encode::StateLabel,
        factored: Option<crate::elastic::Factored<D>>,
    ) -> (
        crate::msg::PackingState,
        crate::msg::Moduli,
        crate::elastic::Factored<D>,
    ) {
        let t0 = Instant::now();
        let volume = t.packing.sim_box.volume();
        let (factored, fresh) = match factored {
            Some(f) => (f, 0),
            None => {
                let f = crate::elastic::Factored::new(&t.obs, volume);
                let fresh = u32::from(f.attempted());
                (f, fresh)
            }
        };
        let soft =
            crate::elastic::soft_spots_factored(&t.packing, &mut self.field, &t.obs, &factored);
        let (m, further) = crate::elastic::analytic_moduli_factored(
            &t.obs,
            volume,
            &self.params.moduli,
            &factored,
        );
        // A state without a backbone (a change end after a collapse) has G
        // = 0 with no solver: not a fallback. The resumed count (resume.rs)
        // uses the same rule on the recorded messages.
        if m.solver != crate::elastic::SolverKind::Cholesky
            && !(m.solver == crate::elastic::SolverKind::None && m.g == 0.0)
        {
            self.counters.solver_fallbacks += 1;
        }
        let p = &self.params.protocol;
        let g_numeric = p.numeric_g.then(|| {
            crate::elastic::numeric_shear_modulus(
                &t.packing,
                &mut self.field,
                &self.params.fire,
                p.numeric_dgamma,
            )
        });
        self.counters.moduli_time += t0.elapsed();
        let mut moduli = super::encode::moduli(t, &m, g_numeric, label, p.numeric_dgamma);
        moduli.factorizations = fresh + further;
        (
            super::encode::packing_state(t, label, &soft),
            moduli,
            factored,
        )
    }
}
