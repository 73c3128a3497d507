//! One small trajectory (2D, N = 32, P from 1e-6 (alpha = 2) or 1e-9 to
//! 1e-3, 2 targets per decade) in either protocol, printing every ladder
//! state (force balance, soft spots) and every contact change (event, pairs,
//! bracket in P and phi) and the run's counters:
//!
//! ```text
//! cargo run --release --example protocol_probe -- ALPHA SEED newton|reference
//! ```
use jamrec::protocol::{ProtocolMode, RunParams, run_trajectory};
use jamrec::record::MemorySink;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let alpha: f64 = a[1].parse().unwrap();
    let seed: u64 = a[2].parse().unwrap();
    let mut r = RunParams::new(2, 32, alpha, seed);
    r.protocol.pressure_min = if alpha > 2.0 { 1e-9 } else { 1e-6 };
    r.protocol.pressure_max = 1e-3;
    r.protocol.per_decade = 2;
    r.protocol.mode = if a[3] == "newton" {
        ProtocolMode::Newton
    } else {
        ProtocolMode::Reference
    };
    r.no_timings = true;
    let mut sink = MemorySink::new();
    let t = std::time::Instant::now();
    match run_trajectory::<2>(&r, &mut sink) {
        Ok(s) => {
            for m in sink.messages() {
                if let jamrec::record::Message::State(st) = m
                    && st.phase == 3
                {
                    println!(
                        "state {} P {:.9e} phi {:.12} exc {} rattlers {:?} status {} ratio {:.1e} floor {:.1e} lam {:.2e} gap {:.2e} ({},{}) next {:.2e} ({},{}) Pnext {:.3e}",
                        st.target_index,
                        st.pressure,
                        st.phi,
                        st.excess_contacts,
                        st.rattlers,
                        st.minimizer_status,
                        st.max_force_ratio,
                        st.force_floor_ratio,
                        st.lambda_min,
                        st.smallest_gap,
                        st.gap_i,
                        st.gap_j,
                        st.next_event_dlnphi,
                        st.next_event_i,
                        st.next_event_j,
                        st.next_event_pressure
                    );
                }
                if let jamrec::record::Message::Change(c) = m {
                    let l = c.lower.as_ref().unwrap();
                    let u = c.upper.as_ref().unwrap();
                    println!(
                        "change {} [{}->{}] event {} +{:?} -{:?} rattl +{:?} -{:?} P {:.9e} .. {:.9e} phi {:.12} w_phi {:.1e} steps {} disp {:.2e} solver {} {} lam {:.2e} {:.2e} exc {} {}",
                        c.change_index,
                        c.from_state_index,
                        c.to_state_index,
                        c.event,
                        c.added_i.iter().zip(&c.added_j).collect::<Vec<_>>(),
                        c.removed_i.iter().zip(&c.removed_j).collect::<Vec<_>>(),
                        c.rattlers_left,
                        c.rattlers_entered,
                        l.pressure,
                        u.pressure,
                        l.phi,
                        c.phi_rel_width,
                        c.bisection_steps,
                        c.max_nonaffine_displacement,
                        c.lower_moduli.as_ref().unwrap().solver,
                        c.upper_moduli.as_ref().unwrap().solver,
                        l.lambda_min,
                        u.lambda_min,
                        l.excess_contacts,
                        u.excess_contacts
                    );
                }
            }
            println!(
                "ok {} states {} changes {:?} in {:.2}s",
                s.rows.len(),
                s.n_changes,
                s.counters,
                t.elapsed().as_secs_f64()
            );
        }
        Err(e) => println!("error {e}"),
    }
}
