//! States sampled inside the families (`family_samples`, issue 20 item 2),
//! checked on a real trajectory (2D N = 64, alpha 5/2, seed 1: 68 changes)
//! against the recording's own families, rebuilt here from the change ends
//! in phi order:
//! - the sampling leaves the path alone: the ladder states and the changes
//!   are the same, payload for payload, as without samples;
//! - every sample lies strictly inside one family, holds that family's
//!   contact network (the network of both its ends), and is balanced to the
//!   rounding floor, computed from its positions
//!   (`common::backbone_balance_floors`);
//! - every family whose range in P reaches `family_min_decades` is sampled,
//!   `K` times (one more when its closing change recorded a pressure
//!   maximum), and no shorter one;
//! - on the B > 0 side P rises with phi from sample to sample, and the
//!   samples' B is positive there.

use std::collections::BTreeSet;

use jamrec_msg::msg::{self, Phase};
use jamrec_msg::record::{MemorySink, Message};
use jamrec_sim::energy::Observables;
use jamrec_sim::protocol::{RunParams, packing_from_state, run_trajectory};

use crate::common;

fn run(samples: u32) -> Vec<Message> {
    let mut params = RunParams::new(2, 64, 2.5, 1);
    params.protocol.family_samples = samples;
    params.no_timings = true;
    let mut sink = MemorySink::new();
    run_trajectory::<2>(&params, &mut sink).expect("trajectory runs");
    sink.into_messages()
}

fn network(s: &msg::PackingState) -> BTreeSet<(u32, u32)> {
    s.contact_i
        .iter()
        .copied()
        .zip(s.contact_j.iter().copied())
        .collect()
}

/// A state without its step clock (samples shift the clock of what follows).
fn unclocked(s: &msg::PackingState) -> msg::PackingState {
    msg::PackingState {
        step: 0,
        ..s.clone()
    }
}

#[test]
fn every_long_family_is_sampled_on_its_own_network_and_the_path_is_unchanged() {
    let (k, min_decades) = (3u32, 0.1);
    let plain = run(0);
    let sampled = run(k);
    // The path: ladder states and changes equal.
    let path = |ms: &[Message]| -> Vec<(msg::PackingState, Option<msg::PackingState>)> {
        ms.iter()
            .filter_map(|m| match m {
                Message::State(s) if s.phase == Phase::Ladder as i32 => Some((unclocked(s), None)),
                Message::Change(c) => Some((
                    unclocked(c.lower.as_ref().expect("lower")),
                    c.upper.as_ref().map(unclocked),
                )),
                _ => None,
            })
            .collect()
    };
    assert_eq!(path(&plain), path(&sampled));
    // The families along the path: from the first ladder state or a
    // change's (jammed) upper end to the next change's lower end, the last
    // to the last ladder state.
    let ladder: Vec<&msg::PackingState> = sampled
        .iter()
        .filter_map(|m| match m {
            Message::State(s) if s.phase == Phase::Ladder as i32 => Some(s),
            _ => None,
        })
        .collect();
    type Family<'a> = (
        &'a msg::PackingState,
        &'a msg::PackingState,
        Option<&'a msg::PackingState>,
    );
    let mut families: Vec<Family<'_>> = Vec::new();
    let mut open = Some(ladder[0]);
    for m in &sampled {
        if let Message::Change(c) = m {
            if let (Some(s), Some(lower)) = (open, &c.lower) {
                families.push((s, lower, c.lower_pressure_max.as_ref()));
            }
            open = c.upper.as_ref().filter(|u| u.pressure > 0.0);
        }
    }
    if let Some(s) = open {
        families.push((s, ladder[ladder.len() - 1], None));
    }
    let samples: Vec<&msg::PackingState> = sampled
        .iter()
        .filter_map(|m| match m {
            Message::State(s) if s.phase == Phase::Family as i32 => Some(s),
            _ => None,
        })
        .collect();
    let moduli: Vec<&msg::Moduli> = sampled
        .iter()
        .filter_map(|m| match m {
            Message::Moduli(md) if md.phase == Phase::Family as i32 => Some(md),
            _ => None,
        })
        .collect();
    assert_eq!(samples.len(), moduli.len());
    let failed = sampled
        .iter()
        .filter(|m| {
            matches!(m, Message::Step(s) if s.phase == Phase::Family as i32
                && s.outcome != msg::StepOutcome::Accepted as i32)
        })
        .count();
    let mut per_family = vec![Vec::new(); families.len()];
    for (s, md) in samples.iter().zip(&moduli) {
        let inside: Vec<usize> = (0..families.len())
            .filter(|&f| families[f].0.phi < s.phi && s.phi < families[f].1.phi)
            .collect();
        assert_eq!(inside.len(), 1, "sample at phi {} in one family", s.phi);
        let (a, b, _) = families[inside[0]];
        assert_eq!(network(s), network(a), "sample at phi {}: network", s.phi);
        assert_eq!(network(s), network(b), "sample at phi {}: network", s.phi);
        let p = packing_from_state::<2>(s);
        let mut field = common::field(&p, 2.5);
        let obs = Observables::measure(&p, &mut field);
        let floors = common::backbone_balance_floors(&p, &obs);
        assert!(floors <= 4.0, "sample at phi {}: {floors} floors", s.phi);
        assert!(s.converged);
        per_family[inside[0]].push((s.phi, s.pressure, md.bulk));
    }
    let mut long = 0;
    for (f, (a, b, pmax)) in families.iter().enumerate() {
        let top = pmax.unwrap_or(b);
        let decades = (top.pressure / a.pressure).log10();
        let got = &per_family[f];
        if decades < min_decades {
            assert!(got.is_empty(), "family {f} ({decades} decades) sampled");
            continue;
        }
        long += 1;
        let want = k as usize + usize::from(pmax.is_some());
        assert!(
            got.len() == want || (got.len() < want && failed > 0),
            "family {f}: {} samples of {want}",
            got.len()
        );
        // The B > 0 side: P rises from the opening end through the
        // samples below the maximum.
        let mut last = a.pressure;
        for &(phi, pressure, bulk) in got.iter().take(k as usize) {
            assert!(
                phi <= top.phi && pressure > last && bulk > 0.0,
                "family {f}"
            );
            last = pressure;
        }
    }
    assert!(long >= 10, "{long} families long enough");
    assert!(failed <= 1, "{failed} samples left their family");
}
