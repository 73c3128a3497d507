//! Is a recorded change where its lower end's family ends? An independent
//! look at one change of any recording (either protocol), by Newton
//! continuation on the lower end's own network, outside the protocol.
//!
//! ```text
//! cargo run --release --example family_check -- RUN.mcap CHANGE [STEPS]
//! ```
//!
//! From the change's lower end (a FIRE state at its floor in the reference
//! protocol), prints:
//! - the lower end finished by Newton at its own phi: whether its network
//!   stays, how far P moves, and its event margin (the smallest overlap of
//!   its contacts and gap of the other near pairs, relative to the pair's
//!   contact distance: negative means the state is already past an event);
//! - the family followed in STEPS (default 8) equal steps of ln phi up to the
//!   upper end's phi and as far again above it: at each, P, whether the
//!   pinned Hessian is positive definite and the event margin with its pair.
//!
//! A family that goes on, stable and on its network, past the upper end's
//! phi was not ended by the change: the recorded change is a jump between
//! basins that coexist there (in the reference protocol, where FIRE lands).
//! Used for the reference protocol at 2D N = 512 (README, "The reference at
//! N = 512").
use std::path::Path;

use jamrec::elastic::{
    Backbone, NewtonParams, NewtonStatus, PinnedFactor, follow_family, newton_polish,
};
use jamrec::energy::{ForceField, Observables, PowerLaw, event_margin};
use jamrec::protocol::packing_from_state;
use jamrec::record::{Message, read_recording};
use jamrec::space::{NeighborParams, Packing};

fn margin<const D: usize>(p: &Packing<D>, field: &mut ForceField<D>) -> (f64, (u32, u32), bool) {
    let obs = Observables::measure(p, field);
    let m = event_margin(p, field, &obs.network(), &obs.rattler, &[]);
    let stable = PinnedFactor::new(&Backbone::new(&obs, p.sim_box.volume())).is_ok();
    (m.value, m.pair, stable)
}

fn check<const D: usize>(
    lower: &jamrec::msg::PackingState,
    upper: &jamrec::msg::PackingState,
    alpha: f64,
    steps: u32,
) {
    let p0 = packing_from_state::<D>(lower);
    let mut field = ForceField::new(
        PowerLaw::new(alpha).expect("the header's alpha is valid"),
        p0.max_diameter(),
        NeighborParams::default(),
    );
    let obs0 = Observables::measure(&p0, &mut field);
    let net0 = obs0.network();
    let (m, pair, _) = margin(&p0, &mut field);
    println!(
        "lower end as recorded: phi {:.17}, P {:.6e}, {} contacts, margin {m:.3e} at {pair:?}",
        p0.phi(),
        obs0.pressure,
        net0.len()
    );
    let mut q = p0.clone();
    let r = newton_polish(&mut q, &mut field, &NewtonParams::default());
    let obs = Observables::measure(&q, &mut field);
    let (m, pair, stable) = margin(&q, &mut field);
    println!(
        "lower end by Newton:   {:?} in {} steps, network {}, P {:.6e} ({:+.2e} relative), positive definite {stable}, margin {m:.3e} at {pair:?}",
        r.status,
        r.steps,
        if obs.network() == net0 {
            "kept"
        } else {
            "changed"
        },
        obs.pressure,
        obs.pressure / obs0.pressure - 1.0
    );
    // Stalled: no descent left at the rounding level (a FIRE state at its
    // floor is often there already); followed on if it kept its network.
    if !matches!(r.status, NewtonStatus::Converged | NewtonStatus::Stalled) || obs.network() != net0
    {
        return;
    }
    let ratio = (upper.phi / lower.phi).ln();
    println!(
        "upper end as recorded: phi {:.17}, P {:.6e}",
        upper.phi, upper.pressure
    );
    for k in 1..=2 * steps {
        let phi = lower.phi * (ratio * f64::from(k) / f64::from(steps)).exp();
        match follow_family(&q, &mut field, phi, &NewtonParams::default()) {
            Some(next) => {
                q = next;
                let p = Observables::measure(&q, &mut field).pressure;
                let (m, pair, stable) = margin(&q, &mut field);
                println!(
                    "  {:>5.2} of the way: phi {phi:.17}, P {p:.6e}, positive definite {stable}, margin {m:.3e} at {pair:?}",
                    f64::from(k) / f64::from(steps)
                );
            }
            None => {
                println!(
                    "  {:>5.2} of the way: phi {phi:.17}: the family ends below (Newton fails or the network changes)",
                    f64::from(k) / f64::from(steps)
                );
                return;
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: family_check RUN.mcap CHANGE [STEPS]");
        std::process::exit(2);
    }
    let rec = read_recording(Path::new(&args[1])).unwrap_or_else(|e| {
        eprintln!("{}: {e}", args[1]);
        std::process::exit(1)
    });
    let index: u64 = args[2].parse().expect("CHANGE is a change index");
    let steps: u32 = args
        .get(3)
        .map_or(8, |s| s.parse().expect("STEPS is a count"));
    let header = rec.header().expect("the recording has a header").clone();
    let change = rec
        .messages
        .iter()
        .find_map(|m| match m {
            Message::Change(c) if c.change_index == index => Some(c.clone()),
            _ => None,
        })
        .unwrap_or_else(|| {
            eprintln!("{}: no change {index}", args[1]);
            std::process::exit(1)
        });
    let (Some(lower), Some(upper)) = (&change.lower, &change.upper) else {
        eprintln!("change {index} has no end states");
        std::process::exit(1)
    };
    let pairs = |i: &[u32], j: &[u32]| i.iter().zip(j).map(|(a, b)| (*a, *b)).collect::<Vec<_>>();
    println!(
        "change {index}: pairs added {:?}, removed {:?}",
        pairs(&change.added_i, &change.added_j),
        pairs(&change.removed_i, &change.removed_j)
    );
    if lower.pressure <= 0.0 {
        eprintln!("change {index} starts unjammed: no family to follow");
        std::process::exit(1)
    }
    match header.dim {
        2 => check::<2>(lower, upper, header.alpha, steps),
        3 => check::<3>(lower, upper, header.alpha, steps),
        d => eprintln!("dimension {d} not supported"),
    }
}
