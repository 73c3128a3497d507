//! Prints every compression step and contact change of one trajectory as it
//! runs (for diagnosing a protocol):
//!
//! ```text
//! cargo run --release --example step_trace -- DIM N ALPHA SEED P_MIN P_MAX PER_DECADE newton|reference
//! ```
use jamrec::protocol::{ProtocolMode, RunParams, run_trajectory};
use jamrec::record::{Message, RecordError, Sink};

struct Trace;

impl Sink for Trace {
    fn emit(&mut self, m: &Message) -> Result<(), RecordError> {
        match m {
            Message::Step(s) => println!(
                "step {} ph {} t {} phi {:.17} dphi {:.3e} P {:.9e} out {} st {} fire {} newton {} fact {} ratio {:.1e} z {}",
                s.step,
                s.phase,
                s.target_index,
                s.phi,
                s.dphi,
                s.pressure,
                s.outcome,
                s.minimizer_status,
                s.fire_iterations,
                s.newton_steps,
                s.factorizations,
                s.max_force_ratio,
                s.n_contacts_all
            ),
            Message::Change(c) => println!(
                "change {} event {} +{:?} -{:?} rattlers left {:?} entered {:?} P* {:.9e} w {:.1e}",
                c.change_index,
                c.event,
                c.added_i.iter().zip(&c.added_j).collect::<Vec<_>>(),
                c.removed_i.iter().zip(&c.removed_j).collect::<Vec<_>>(),
                c.rattlers_left,
                c.rattlers_entered,
                c.pressure_star,
                c.phi_rel_width
            ),
            _ => {}
        }
        Ok(())
    }
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let dim: usize = a[1].parse().expect("DIM");
    let mut r = RunParams::new(
        dim,
        a[2].parse().expect("N"),
        a[3].parse().expect("ALPHA"),
        a[4].parse().expect("SEED"),
    );
    r.protocol.pressure_min = a[5].parse().expect("P_MIN");
    r.protocol.pressure_max = a[6].parse().expect("P_MAX");
    r.protocol.per_decade = a[7].parse().expect("PER_DECADE");
    r.protocol.mode = if a[8] == "newton" {
        ProtocolMode::Newton
    } else {
        ProtocolMode::Reference
    };
    r.no_timings = true;
    let res = if dim == 3 {
        run_trajectory::<3>(&r, &mut Trace).map(|_| ())
    } else {
        run_trajectory::<2>(&r, &mut Trace).map(|_| ())
    };
    if let Err(e) = res {
        println!("error: {e}");
    }
}
