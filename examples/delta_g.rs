//! |Delta G| / |G| across point changes, at several distances from the event
//! (PHYSICS.md 9: for alpha > 2 the jump of G at a point change shrinks like
//! the distance^(alpha - 2); for alpha = 2 it stays finite).
//!
//! ```text
//! cargo run --release --example delta_g -- [SEEDS] [N]
//! ```
//!
//! For 2D, alpha = 2 (P 1e-7 .. 1e-2) and alpha = 2.5 (P 1e-10 .. 1e-2), 10
//! targets per decade, seeds 1..=SEEDS (default 4), N (default 32), the
//! Newton protocol runs into memory. For every point change (one contact
//! formed or opened, no rattler joining or leaving) whose two ends are
//! Newton states, the lower end's family is followed down to
//! `phi* (1 - delta)` and the upper end's up to `phi* (1 + delta)` by Newton
//! at fixed network (a step that changes the network skips that distance),
//! and `|G_up - G_low| / |G_low|` is taken there; `delta = 0` is the pair of
//! recorded ends, a few ulps apart. Printed: per alpha and delta, how many
//! changes, and the 10 %, 50 % and 90 % quantiles; then the force balance of
//! every recorded jammed state in units of its rounding floor.
use jamrec::elastic::{ModuliParams, NewtonParams, NewtonStatus, analytic_moduli, newton_polish};
use jamrec::energy::{ForceField, Observables, PowerLaw};
use jamrec::msg;
use jamrec::protocol::{ProtocolMode, RunParams, packing_from_state, run_trajectory};
use jamrec::record::{MemorySink, Message};
use jamrec::space::{NeighborParams, Packing};

/// G of `p` followed along its family to `phi` (None if Newton leaves it).
fn g_at(p: &Packing<2>, phi: f64, field: &mut ForceField<2>) -> Option<f64> {
    let mut q = p.clone();
    let network = |q: &Packing<2>, f: &mut ForceField<2>| {
        let o = Observables::measure(q, f);
        let mut v: Vec<(usize, usize)> = o
            .backbone
            .iter()
            .map(|&k| (o.contacts[k].i, o.contacts[k].j))
            .collect();
        v.sort_unstable();
        v
    };
    let before = network(&q, field);
    if phi != q.phi() {
        q.scale_to_phi(phi);
        let r = newton_polish(&mut q, field, &NewtonParams::default());
        if r.status != NewtonStatus::Converged || network(&q, field) != before {
            return None;
        }
    }
    let o = Observables::measure(&q, field);
    let m = analytic_moduli(&o, q.sim_box.volume(), &ModuliParams::default());
    Some(m.g)
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let seeds: u64 = a.get(1).map_or(4, |s| s.parse().expect("SEEDS"));
    let n: usize = a.get(2).map_or(32, |s| s.parse().expect("N"));
    let deltas = [0.0, 1e-8, 1e-6, 1e-4];
    println!("| alpha | delta | point changes | 10 % | median | 90 % |");
    println!("|---|---|---|---|---|---|");
    let mut balance = Vec::new();
    for alpha in [2.0, 2.5] {
        let mut jumps: Vec<Vec<f64>> = vec![Vec::new(); deltas.len()];
        let mut floors: Vec<f64> = Vec::new();
        let mut by_status = [0usize; 2];
        for seed in 1..=seeds {
            let mut r = RunParams::new(2, n, alpha, seed);
            r.protocol.mode = ProtocolMode::Newton;
            r.no_timings = true;
            let mut sink = MemorySink::new();
            if let Err(e) = run_trajectory::<2>(&r, &mut sink) {
                eprintln!("alpha {alpha} seed {seed}: {e}");
                continue;
            }
            let mut field = ForceField::new(
                PowerLaw::new(alpha).expect("alpha"),
                1.4,
                NeighborParams::default(),
            );
            let mut note = |st: &msg::PackingState| {
                if st.minimizer_status == msg::MinimizerStatus::Newton as i32 {
                    by_status[0] += 1;
                } else {
                    by_status[1] += 1;
                }
                if st.force_floor_ratio > 0.0 && st.pressure > 0.0 {
                    floors.push(st.max_force_ratio / st.force_floor_ratio);
                }
            };
            for m in sink.messages() {
                match m {
                    Message::State(st) => note(st),
                    Message::Change(c) => {
                        c.lower.iter().chain(&c.upper).for_each(&mut note);
                    }
                    _ => {}
                }
            }
            for m in sink.messages() {
                let Message::Change(c) = m else { continue };
                let point = c.added_i.len() + c.removed_i.len() == 1
                    && c.rattlers_entered.is_empty()
                    && c.rattlers_left.is_empty();
                let (Some(lo), Some(up)) = (&c.lower, &c.upper) else {
                    continue;
                };
                let newton = msg::MinimizerStatus::Newton as i32;
                if !point || lo.minimizer_status != newton || up.minimizer_status != newton {
                    continue;
                }
                let (pl, pu) = (packing_from_state::<2>(lo), packing_from_state::<2>(up));
                for (k, &d) in deltas.iter().enumerate() {
                    let gl = g_at(&pl, lo.phi * (1.0 - d), &mut field);
                    let gu = g_at(&pu, up.phi * (1.0 + d), &mut field);
                    if let (Some(gl), Some(gu)) = (gl, gu) {
                        jumps[k].push((gu - gl).abs() / gl.abs());
                    }
                }
            }
        }
        balance.push((alpha, floors, by_status));
        for (k, &d) in deltas.iter().enumerate() {
            let v = &mut jumps[k];
            let count = v.len();
            println!(
                "| {alpha} | {d:.0e} | {count} | {:.2e} | {:.2e} | {:.2e} |",
                quantile(v, 0.1),
                quantile(v, 0.5),
                quantile(v, 0.9)
            );
        }
    }
    println!(
        "\nForce balance of every recorded jammed state (ladder and change ends): \
         max residual force / mean contact force, in units of its rounding floor\n"
    );
    println!("| alpha | states (Newton / other) | median | 90 % | 99 % | max | above 4 floors |");
    println!("|---|---|---|---|---|---|---|");
    for (alpha, mut f, st) in balance {
        let above = f.iter().filter(|&&x| x > 4.0).count();
        println!(
            "| {alpha} | {} / {} | {:.2} | {:.2} | {:.2} | {:.2} | {above} |",
            st[0],
            st[1],
            quantile(&mut f, 0.5),
            quantile(&mut f, 0.9),
            quantile(&mut f, 0.99),
            quantile(&mut f, 1.0),
        );
    }
}
