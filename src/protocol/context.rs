//! Shared state of one trajectory: the force field, the sink, the clock and
//! the counters.

use std::time::{Duration, Instant};

use super::{ProtocolError, RunParams, Trial};
use crate::energy::ForceField;
use crate::minimize::{FireReport, MinimizerStatus, minimize};
use crate::record::{Message, Sink};
use crate::space::Packing;

/// Counters of a trajectory.
#[derive(Clone, Debug, Default)]
pub struct Counters {
    /// Compression steps emitted (the simulation clock).
    pub steps: u64,
    /// Minimizations run.
    pub minimizations: u64,
    /// FIRE iterations in all minimizations.
    pub fire_iterations: u64,
    /// Minimizations that hit the iteration cap.
    pub iteration_caps: u64,
    /// Analytic moduli that needed a fallback solver.
    pub solver_fallbacks: u64,
    /// Time spent in minimizations.
    pub minimize_time: Duration,
    /// Time spent in moduli.
    pub moduli_time: Duration,
    /// Time spent bracketing changes.
    pub bracket_time: Duration,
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
}

impl<'a, const D: usize> Context<'a, D> {
    /// Minimizes `packing`, counts it and measures the result.
    pub fn relax(&mut self, mut packing: Packing<D>) -> Result<Trial<D>, ProtocolError> {
        let range = packing.max_diameter() + crate::space::NeighborParams::default().skin;
        if packing.sim_box.box_len < 2.0 * range {
            return Err(ProtocolError::BoxTooSmall {
                box_len: packing.sim_box.box_len,
                range,
            });
        }
        let t0 = Instant::now();
        let report: FireReport = minimize(&mut packing, &mut self.field, &self.params.fire);
        self.counters.minimize_time += t0.elapsed();
        self.counters.minimizations += 1;
        self.counters.fire_iterations += report.iterations;
        if report.status == MinimizerStatus::IterationCap {
            self.counters.iteration_caps += 1;
        }
        Ok(Trial::measure(packing, report, &mut self.field))
    }

    /// Emits one message.
    pub fn emit(&mut self, msg: impl Into<Message>) -> Result<(), ProtocolError> {
        self.sink.emit(&msg.into())?;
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
    /// Analytic moduli of a state (and the numerical G when requested).
    pub fn moduli(
        &mut self,
        t: &Trial<D>,
        label: super::messages::StateLabel,
    ) -> crate::msg::Moduli {
        let t0 = Instant::now();
        let m = crate::elastic::analytic_moduli(
            &t.obs,
            t.packing.sim_box.volume(),
            &crate::elastic::ModuliParams::default(),
        );
        if m.solver != crate::elastic::SolverKind::Cholesky {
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
            .0
        });
        self.counters.moduli_time += t0.elapsed();
        super::messages::moduli(t, &m, g_numeric, label, p.numeric_dgamma)
    }
}
