//! The lower family's pressure maximum below a fold-type jump (issue 18 item
//! 5): on a real trajectory (2D N = 32, alpha 5/2, seed 4, whose folds have
//! lower ends with B down to -8e4 and G down to -1e4), every recorded
//! maximum is on the lower end's network, is a maximum of P(phi) along the
//! family (checked by continuation on both sides, a different code path from
//! the regula falsi on B that found it), and has a finite G.

use jamrec_msg::record::{MemorySink, Message};
use jamrec_sim::elastic::{NewtonParams, follow_family};
use jamrec_sim::energy::Observables;
use jamrec_sim::protocol::{RunParams, packing_from_state, run_trajectory};

use crate::common;

#[test]
fn the_pressure_maximum_below_a_fold_is_a_maximum_of_p_with_a_finite_g() {
    let alpha = 2.5;
    let params = RunParams::new(2, 32, alpha, 4);
    let mut sink = MemorySink::new();
    run_trajectory::<2>(&params, &mut sink).expect("trajectory runs");
    let msgs = sink.into_messages();
    let (mut past, mut found) = (0, 0);
    for c in msgs.iter().filter_map(|m| match m {
        Message::Change(c) => Some(c),
        _ => None,
    }) {
        let (Some(lower), Some(lm)) = (&c.lower, &c.lower_moduli) else {
            continue;
        };
        if lm.bulk >= 0.0 {
            assert!(c.lower_pressure_max.is_none(), "change {}", c.change_index);
            continue;
        }
        past += 1;
        let (Some(top), Some(tm)) = (&c.lower_pressure_max, &c.lower_pressure_max_moduli) else {
            continue;
        };
        found += 1;
        // On the lower end's family, below it, at a higher P.
        assert_eq!(
            (&top.contact_i, &top.contact_j),
            (&lower.contact_i, &lower.contact_j),
            "change {}",
            c.change_index
        );
        assert!(top.phi < lower.phi && top.pressure >= lower.pressure);
        // B vanishes there on the scale of the lower end's B; G is finite
        // and far from the fold's divergence.
        assert!(
            tm.bulk.abs() <= 1e-3 * lm.bulk.abs(),
            "change {}: B {} at the maximum, {} at the lower end",
            c.change_index,
            tm.bulk,
            lm.bulk
        );
        assert!(tm.g.is_finite() && tm.g.abs() < lm.g.abs().max(1.0));
        // A maximum of P along the family: its neighbours a fraction of the
        // way to the lower end, on either side, have lower P.
        let p = packing_from_state::<2>(top);
        let mut field = common::field(&p, alpha);
        let h = 1e-2 * (1.0 - top.phi / lower.phi);
        for side in [-1.0, 1.0] {
            let q = follow_family(
                &p,
                &mut field,
                top.phi * (1.0 + side * h),
                &NewtonParams::default(),
            )
            .expect("the family continues around its maximum");
            let pq = Observables::measure(&q, &mut field).pressure;
            assert!(
                pq <= top.pressure * (1.0 + 1e-12),
                "change {}: P {pq} at {side} x {h:e} above the maximum {}",
                c.change_index,
                top.pressure
            );
        }
    }
    eprintln!("{past} lower ends past their pressure maximum, {found} maxima located");
    assert!(past >= 3, "the test trajectory has folds");
    assert!(found * 10 >= past * 8, "{found} of {past} maxima located");
}

/// The mirror case, on a real trajectory (2D N = 32, alpha 2, seed 90,
/// whose change 17 opens a contact onto a network just above its own fold:
/// B = -7.2 and G = -16.5 at the upper end): every recorded landing is on
/// the upper end's network, above it in phi, at the change's `P*` on the
/// rising side (checked by continuation on both sides, a different code
/// path from the regula falsi that found it), with a finite G; every
/// family looked for and not found is confirmed by the next change (its
/// lower end still past its maximum, with none found).
#[test]
fn the_landing_above_a_fold_of_the_new_family_is_at_p_star_on_the_rising_side() {
    let alpha = 2.0;
    let params = RunParams::new(2, 32, alpha, 90);
    let mut sink = MemorySink::new();
    run_trajectory::<2>(&params, &mut sink).expect("trajectory runs");
    let msgs = sink.into_messages();
    let changes: Vec<_> = msgs
        .iter()
        .filter_map(|m| match m {
            Message::Change(c) => Some(c),
            _ => None,
        })
        .collect();
    let (mut landed, mut unvisited) = (0, 0);
    for (k, c) in changes.iter().enumerate() {
        let (Some(upper), Some(um)) = (&c.upper, &c.upper_moduli) else {
            continue;
        };
        if um.bulk >= 0.0 || upper.pressure == 0.0 {
            assert_eq!(c.landing_trials, 0, "change {}", c.change_index);
            assert!(c.upper_landing.is_none(), "change {}", c.change_index);
            continue;
        }
        assert!(c.landing_trials > 0, "change {}", c.change_index);
        let (Some(land), Some(lm)) = (&c.upper_landing, &c.upper_landing_moduli) else {
            // Never visited under pressure control: the family's next
            // event comes while B < 0, so the next change's lower end is
            // past a maximum that its own search does not find.
            unvisited += 1;
            let next = changes.get(k + 1).expect("a change follows");
            let nb = next.lower_moduli.as_ref().map_or(f64::NAN, |m| m.bulk);
            assert!(nb < 0.0, "change {}: B {nb} below the next", c.change_index);
            assert!(next.pressure_max_trials > 0 && next.lower_pressure_max.is_none());
            continue;
        };
        landed += 1;
        assert_eq!(
            (&land.contact_i, &land.contact_j),
            (&upper.contact_i, &upper.contact_j),
            "change {}",
            c.change_index
        );
        assert!(land.phi > upper.phi, "change {}", c.change_index);
        let p_star = c.pressure_star;
        assert!(
            (land.pressure / p_star - 1.0).abs() < 1e-9,
            "change {}: P {} at the landing, P* {p_star}",
            c.change_index,
            land.pressure
        );
        assert!(lm.bulk > 0.0 && lm.g.is_finite() && lm.g.abs() < um.g.abs());
        // The rising side: a little below the landing P is under P*, a
        // little above it over.
        let p = packing_from_state::<2>(land);
        let mut field = common::field(&p, alpha);
        let h = 1e-3 * (land.phi / upper.phi - 1.0);
        for side in [-1.0, 1.0] {
            let q = follow_family(
                &p,
                &mut field,
                land.phi * (1.0 + side * h),
                &NewtonParams::default(),
            )
            .expect("the family continues around its landing");
            let pq = Observables::measure(&q, &mut field).pressure;
            assert!(
                side * (pq - p_star) > 0.0,
                "change {}: P {pq} at {side} x {h:e} from the landing, P* {p_star}",
                c.change_index
            );
        }
    }
    eprintln!("{landed} landings, {unvisited} families never visited");
    assert!(landed >= 1, "the test trajectory has a landing");
}
