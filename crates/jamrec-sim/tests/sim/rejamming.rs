//! The re-jamming after a collapse ends on a balanced jammed state (issue
//! 18): 2D N = 64, alpha 5/2, seed 9 collapses near P = 1.7e-5, and on the
//! way back FIRE stops at phi = 0.8384581 on its absolute force tolerance in
//! a state with 100 contacts, P = 4.5e-16 and a largest net force of 0.86
//! mean contact forces (Newton cannot finish it: its Hessian is not
//! positive definite). Taken as the re-jammed end, it sent the walk onto a
//! family it could not follow, and the run looped there (10,000 steps in
//! 8 minutes with the reference's onset search). Checked here on the
//! recorded messages, with the balance computed from the contact list
//! (`common::backbone_balance_floors`), not by the simulator's own test.

use jamrec_msg::record::{MemorySink, Message};
use jamrec_sim::energy::Observables;
use jamrec_sim::protocol::{RunParams, packing_from_state, run_trajectory};

use crate::common;

#[test]
fn every_rejamming_ends_on_a_balanced_jammed_state() {
    let alpha = 2.5;
    let mut params = RunParams::new(2, 64, alpha, 9);
    params.protocol.pressure_max = 3e-5;
    let mut sink = MemorySink::new();
    run_trajectory::<2>(&params, &mut sink).expect("trajectory runs");
    let msgs = sink.into_messages();
    let steps = msgs
        .iter()
        .filter(|m| matches!(m, Message::Step(_)))
        .count();
    // 451 steps today; the loop ran to the 10,000-step cap.
    assert!(steps < 2_000, "{steps} compression steps");
    let mut rejammings = 0;
    for c in msgs.iter().filter_map(|m| match m {
        Message::Change(c) => Some(c),
        _ => None,
    }) {
        let (Some(lower), Some(upper)) = (&c.lower, &c.upper) else {
            continue;
        };
        if lower.pressure > 0.0 {
            continue;
        }
        rejammings += 1;
        let p = packing_from_state::<2>(upper);
        let mut field = common::field(&p, alpha);
        let obs = Observables::measure(&p, &mut field);
        assert!(
            !obs.backbone.is_empty() && obs.pressure > 0.0,
            "change {}: the re-jammed end is jammed",
            c.change_index
        );
        let floors = common::backbone_balance_floors(&p, &obs);
        assert!(
            floors <= 64.0,
            "change {}: re-jammed end at P = {:e} is balanced to {floors} floors",
            c.change_index,
            obs.pressure
        );
    }
    assert!(rejammings >= 1, "the trajectory re-jams after its collapse");
}
