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
