//! The re-jamming after a collapse ends on a balanced jammed state (issue
//! 18). Just above the re-jamming point FIRE can stop on its absolute force
//! tolerance in a state that has contacts but is not balanced: 2D N = 64,
//! alpha 5/2, seed 9 met one with 100 contacts, P = 4.5e-16 and a largest
//! net force of 0.86 mean contact forces (Newton cannot finish it: its
//! Hessian is not positive definite). Taken as the re-jammed end, it sent
//! the walk onto a family it could not follow, and the run looped (10,000
//! steps in 8 minutes). With FIRE's step from the contacts' stiffness seed 9
//! no longer meets such a state; seed 81 does, twice, in the re-jamming of
//! its change 13. Checked here on the recorded messages: such trials are
//! kept below, and every re-jammed end is stable (its pinned Hessian
//! factors), its family can be followed by Newton outside the protocol,
//! and its balance, computed from the contact list
//! (`common::backbone_balance_floors`), is at the rounding floor.

use jamrec_msg::msg::{ChangeCause, Phase, StepOutcome};
use jamrec_msg::record::{MemorySink, Message};
use jamrec_sim::elastic::{Backbone, NewtonParams, PinnedFactor, follow_family};
use jamrec_sim::energy::Observables;
use jamrec_sim::protocol::{RunParams, packing_from_state, run_trajectory};

use crate::common;

#[test]
fn every_rejamming_ends_on_a_balanced_jammed_state() {
    let alpha = 2.5;
    let params = RunParams::new(2, 64, alpha, 81);
    let mut sink = MemorySink::new();
    run_trajectory::<2>(&params, &mut sink).expect("trajectory runs");
    let msgs = sink.into_messages();
    // The case arises: refinement trials kept below that are jammed but
    // out of balance by more than 1e-3 mean contact forces.
    let unbalanced = msgs
        .iter()
        .filter(|m| match m {
            Message::Step(s) => {
                s.phase == Phase::Bracket as i32
                    && s.outcome == StepOutcome::Below as i32
                    && s.pressure > 0.0
                    && s.max_force_ratio > 1e-3
            }
            _ => false,
        })
        .count();
    assert!(unbalanced >= 1, "no unbalanced trial kept below");
    let mut rejammings = 0;
    for c in msgs.iter().filter_map(|m| match m {
        Message::Change(c) => Some(c),
        _ => None,
    }) {
        // The Newton protocol's unjammed lower end can carry P > 0 from
        // overlaps of a few ulps (`Context::bracket_network`): the cause
        // says what the change is.
        if c.cause != ChangeCause::Rejamming as i32 {
            continue;
        }
        let Some(upper) = &c.upper else {
            continue;
        };
        rejammings += 1;
        let p = packing_from_state::<2>(upper);
        let mut field = common::field(&p, alpha);
        let obs = Observables::measure(&p, &mut field);
        assert!(
            !obs.backbone.is_empty() && obs.pressure > 0.0,
            "change {}: the re-jammed end is jammed",
            c.change_index
        );
        // A family starts there: the pinned Hessian factors (positive
        // definite), and Newton follows it a little way up (what the walk
        // could not do from the unbalanced state).
        let bb = Backbone::new(&obs, p.sim_box.volume());
        assert!(
            PinnedFactor::new(&bb).is_ok(),
            "change {}: the re-jammed end is stable",
            c.change_index
        );
        assert!(
            follow_family(
                &p,
                &mut field,
                p.phi() * (1.0 + 1e-6),
                &NewtonParams::default()
            )
            .is_some(),
            "change {}: its family can be followed",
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
