//! States sampled inside the families (`family_samples`, issue 20 item 2).
//!
//! A family runs from the upper end of the change that opens it (or the
//! first ladder state) to the lower end of the change that closes it (or the
//! last ladder state). At N >= 128 most families are shorter than the
//! ladder's spacing, so the ladder alone leaves them with no state inside;
//! a fit of the family law then rests on its two ends. With `K =
//! family_samples`, every family whose range in P is at least
//! `family_min_decades` gets `K` states evenly spaced in ln phi between its
//! two ends, reached by Newton continuation on its network from the opening
//! end (the tangent predictor, then Newton at fixed network; no FIRE), each
//! recorded as a `PackingState` and its `Moduli` in phase FAMILY after the
//! compression step that reached it.
//!
//! A family that ends at a fold (its closing change recorded the lower
//! family's pressure maximum) is sampled up to that maximum, where `B = 0`,
//! with one state more half way (in ln phi) between the maximum and the
//! closing end: the family law `A P^e - B P` holds on the `B > 0` side only.
//!
//! Both ends come from the recorded messages (the change's states, the
//! ladder state), rebuilt the same way in a fresh and in a resumed run
//! ([`super::resume`] finds the opening end in the recording), so a resumed
//! run samples the same states. A trial that leaves the family (Newton does
//! not converge on it, or reaches another network or an unstable state)
//! ends the sampling of that family; its step is recorded all the same.

use super::context::Context;
use super::encode::{StateLabel, StepLabel, packing_from_state, step_message};
use super::refine::family_trial;
use super::{ProtocolError, RelaxedState};
use crate::minimize::FireReport;
use crate::msg;

/// The phis at which a family from `phi_lo` to `phi_top` is sampled: `k`
/// evenly spaced in ln phi strictly between them, then, when the family
/// goes on past its pressure maximum `phi_top` to `phi_end`, one half way
/// (in ln phi) between the two.
#[must_use]
pub fn sample_phis(phi_lo: f64, phi_top: f64, phi_end: Option<f64>, k: u32) -> Vec<f64> {
    let span = (phi_top / phi_lo).ln();
    let mut phis: Vec<f64> = (1..=k)
        .map(|i| phi_lo * (span * f64::from(i) / f64::from(k + 1)).exp())
        .collect();
    if let Some(end) = phi_end.filter(|&e| e > phi_top) {
        phis.push((phi_top * end).sqrt());
    }
    phis
}

/// The state a recorded `PackingState` holds, measured again (the resumed
/// run's rule: the same positions give the same observables).
fn rebuilt<const D: usize>(ctx: &mut Context<'_, D>, s: &msg::PackingState) -> RelaxedState<D> {
    let report = FireReport {
        status: super::resume::recorded_status(s.minimizer_status),
        iterations: 0,
        energy: s.energy,
        mean_force_sq: s.mean_force_sq,
    };
    RelaxedState::measure(packing_from_state::<D>(s), report, &mut ctx.field)
}

/// Samples the family from `start` (its opening end) to `end` (its closing
/// end; `pressure_max`, when given, the closing change's record of the
/// family's pressure maximum), recording the samples as states of phase
/// FAMILY labelled with ladder index `k`. Returns how many were recorded.
///
/// # Errors
/// Only from writing the messages.
pub(super) fn sample_family<const D: usize>(
    ctx: &mut Context<'_, D>,
    start: &msg::PackingState,
    end: &msg::PackingState,
    pressure_max: Option<&msg::PackingState>,
    k: u64,
) -> Result<u32, ProtocolError> {
    let p = &ctx.params.protocol;
    let (samples, min_decades) = (p.family_samples, p.family_min_decades);
    let top = pressure_max.unwrap_or(end);
    if samples == 0
        || !(start.pressure > 0.0 && top.pressure > start.pressure && top.phi > start.phi)
        || (top.pressure / start.pressure).log10() < min_decades
    {
        return Ok(0);
    }
    let phis = sample_phis(start.phi, top.phi, pressure_max.map(|_| end.phi), samples);
    let mut a = rebuilt(ctx, start);
    let band = crate::energy::band_pairs(&a.packing, &mut ctx.field, &a.obs.rattler);
    // The opening end's tangent: one factorization, counted with the first
    // trial (so that its step message carries it).
    let mut next = crate::elastic::next_event(&a.packing, &mut ctx.field, &a.obs);
    ctx.counters.factorizations += 1;
    let mut owed = 1;
    let mut recorded = 0;
    for phi in phis {
        let t = family_trial(ctx, &a, next.as_ref(), phi, &band);
        let mut trial = t.trial;
        trial.factorizations += std::mem::take(&mut owed);
        let step = ctx.next_step();
        ctx.emit(step_message(
            &trial,
            StepLabel {
                step,
                phase: msg::Phase::Family,
                target_index: k as u32,
                pressure_target: 0.0,
                dphi: trial.phi() - a.phi(),
                outcome: if t.on_a {
                    msg::StepOutcome::Accepted
                } else {
                    msg::StepOutcome::Overshoot
                },
            },
        ))?;
        if !t.on_a {
            break;
        }
        let label = StateLabel {
            state_index: k,
            step,
            phase: msg::Phase::Family,
            target_index: k as u32,
            pressure_target: 0.0,
        };
        let (state, moduli) = ctx.state_and_moduli(&trial, label, t.factored);
        ctx.emit(state)?;
        ctx.emit(moduli)?;
        recorded += 1;
        next = t.next.flatten();
        a = trial;
    }
    Ok(recorded)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_evenly_spaced_in_ln_phi_with_one_past_the_maximum() {
        let phis = sample_phis(0.84, 0.85, None, 4);
        assert_eq!(phis.len(), 4);
        let steps: Vec<f64> = std::iter::once(0.84)
            .chain(phis.iter().copied())
            .chain(std::iter::once(0.85))
            .collect::<Vec<_>>()
            .windows(2)
            .map(|w| (w[1] / w[0]).ln())
            .collect();
        for s in &steps {
            assert!((s - (0.85f64 / 0.84).ln() / 5.0).abs() < 1e-15, "{steps:?}");
        }
        let past = sample_phis(0.84, 0.85, Some(0.86), 2);
        assert_eq!(past.len(), 3);
        assert!((past[2] - (0.85f64 * 0.86).sqrt()).abs() < 1e-15);
        assert!(sample_phis(0.84, 0.85, Some(0.85), 2).len() == 2);
    }
}
