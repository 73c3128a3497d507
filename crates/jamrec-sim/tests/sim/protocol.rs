//! Jammed packings from the protocol (PHYSICS.md 5): isostatic at onset, P in
//! the acceptance window, force balanced; analytic G equals numerical G on
//! them; B > 0; alpha > 2 seeded from alpha = 2 keeps the isostatic network;
//! determinism of the message stream.

use jamrec_msg::msg;
use jamrec_msg::record::{MemorySink, Message};
use jamrec_sim::elastic::{ModuliParams, SolverKind, analytic_moduli, numeric_shear_modulus};
use jamrec_sim::energy::{ForceField, Observables, PowerLaw};
use jamrec_sim::minimize::FireParams;
use jamrec_sim::protocol::{RunParams, run_trajectory};
use jamrec_sim::space::{NeighborParams, Packing, SimBox, Vector};

/// Params reaching only the onset target `p` (the ladder `[p, 1.2 p]`).
fn onset_params(dim: usize, n: usize, alpha: f64, seed: u64, p: f64) -> RunParams {
    let mut r = RunParams::new(dim, n, alpha, seed);
    // Onset states by the Newton protocol: force balance at the floor.
    r.protocol.mode = jamrec_sim::protocol::ProtocolMode::Newton;
    r.protocol.pressure_min = p;
    r.protocol.pressure_max = 1.2 * p;
    r.protocol.per_decade = 1;
    r.protocol.bracket_changes = false;
    r.no_timings = true;
    r
}

fn run<const D: usize>(params: &RunParams) -> Vec<Message> {
    let mut sink = MemorySink::new();
    run_trajectory::<D>(params, &mut sink).expect("trajectory runs");
    sink.into_messages()
}

fn states(msgs: &[Message]) -> Vec<&msg::PackingState> {
    msgs.iter()
        .filter_map(|m| {
            if let Message::State(s) = m {
                Some(s)
            } else {
                None
            }
        })
        .collect()
}

/// Rebuilds a packing from its recorded state.
fn packing<const D: usize>(s: &msg::PackingState) -> Packing<D> {
    Packing {
        positions: s
            .positions
            .chunks(D)
            .map(Vector::<D>::from_column_slice)
            .collect(),
        diameters: s.diameters.clone(),
        sim_box: SimBox {
            box_len: s.box_len,
            strain: s.strain,
        },
    }
}

struct Onset {
    isostatic: bool,
    rel_g_diff: f64,
}

fn check_onset<const D: usize>(n: usize, seed: u64) -> Onset {
    let p_t = 1e-7;
    let params = onset_params(D, n, 2.0, seed, p_t);
    let msgs = run::<D>(&params);
    let s = states(&msgs)[0];
    // P in (P_t, (1 + zeta) P_t].
    assert!(
        s.pressure > p_t && s.pressure <= (1.0 + 1e-7) * p_t,
        "D={D} n={n} seed={seed}: P = {:e}",
        s.pressure
    );
    // Force balance on the physical scale, recomputed here from the recorded
    // positions (not the minimizer's own stop value): the largest net force
    // on a non-rattler within 4x the rounding floor of its ratio to the mean
    // contact force (PHYSICS.md 9).
    assert_eq!(s.minimizer_status, msg::MinimizerStatus::Newton as i32);
    {
        let p = packing::<D>(s);
        let mut field = ForceField::<D>::new(
            PowerLaw::new(2.0).expect("valid"),
            p.max_diameter(),
            NeighborParams::default(),
        );
        let obs = Observables::measure(&p, &mut field);
        let bal = jamrec_sim::elastic::force_balance(&p, &obs);
        assert!(
            bal.max_force_ratio <= 4.0 * bal.floor_ratio,
            "D={D} n={n} seed={seed}: residual {:e}, floor {:e}",
            bal.max_force_ratio,
            bal.floor_ratio
        );
    }
    // Rebuild from the recording and re-measure: the same network and pressure.
    let p = packing::<D>(s);
    let mut field = ForceField::<D>::new(
        PowerLaw::new(2.0).expect("valid"),
        p.max_diameter(),
        NeighborParams::default(),
    );
    let obs = Observables::measure(&p, &mut field);
    assert_eq!(obs.n_contacts as u32, s.n_contacts);
    assert_eq!(obs.pressure.to_bits(), s.pressure.to_bits());
    let m = analytic_moduli(&obs, p.sim_box.volume(), &ModuliParams::default());
    assert_eq!(m.solver, SolverKind::Cholesky);
    assert!(m.bulk > 0.0, "B = {}", m.bulk);
    let (g_num, ok) = numeric_shear_modulus(&p, &mut field, &FireParams::default(), 1e-6);
    assert!(ok, "numeric G: balanced within one network");
    // Relative to |G|, or to 1% of G_a where G nearly cancels (G_a ~ G_n): the
    // slope's absolute noise is ~1e-7 G_a (the force floor over dgamma).
    let rel = ((g_num - m.g) / m.g.abs().max(m.g_affine * 1e-2)).abs();
    if rel > 1e-6 {
        println!(
            "  D={D} n={n} seed={seed}: G {:.6e} G_a {:.3e} G_num {:.6e} rel {rel:.1e}",
            m.g, m.g_affine, g_num
        );
    }
    Onset {
        isostatic: s.excess_contacts == 0,
        rel_g_diff: rel,
    }
}

fn report(label: &str, cases: &[Onset]) {
    let iso = cases.iter().filter(|c| c.isostatic).count();
    let mut d: Vec<f64> = cases.iter().map(|c| c.rel_g_diff).collect();
    d.sort_by(f64::total_cmp);
    println!(
        "{label}: isostatic {iso}/{}; |G_num - G|/|G|: median {:.1e}, max {:.1e}",
        cases.len(),
        d[d.len() / 2],
        d[d.len() - 1]
    );
    assert_eq!(
        iso,
        cases.len(),
        "{label}: every onset packing must be isostatic"
    );
    // Measured: max 5e-5 (2D N = 32), median ~2e-7; see crates/jamrec-sim/src/elastic/numeric.rs.
    assert!(
        d[d.len() - 1] < 1e-4,
        "{label}: analytic and numerical G disagree: {d:?}"
    );
}

#[test]
fn onset_packings_2d_are_isostatic_balanced_and_analytic_g_equals_numeric_g() {
    for (n, seeds) in [(32usize, 0..8u64), (64, 0..4), (128, 0..2)] {
        let cases: Vec<Onset> = seeds.map(|s| check_onset::<2>(n, s)).collect();
        report(&format!("2D N={n}"), &cases);
    }
}

#[test]
fn onset_packings_3d_are_isostatic_balanced_and_analytic_g_equals_numeric_g() {
    for (n, seeds) in [(32usize, 0..4u64), (64, 0..2)] {
        let cases: Vec<Onset> = seeds.map(|s| check_onset::<3>(n, s)).collect();
        report(&format!("3D N={n}"), &cases);
    }
}

#[test]
fn alpha_above_two_is_seeded_from_the_alpha_two_network() {
    for alpha in [2.5, 3.0] {
        for seed in 0..3u64 {
            let mut params = onset_params(2, 32, alpha, seed, 1e-10);
            params.protocol.seed_pressure = 1e-7;
            let msgs = run::<2>(&params);
            let seed_net = {
                // The alpha = 2 seed packing is the last Seed-phase step's state:
                // rebuild it from the seed run with the same seed and check the network.
                let seed_msgs = run::<2>(&onset_params(2, 32, 2.0, seed, 1e-7));
                let s = states(&seed_msgs)[0].clone();
                (s.contact_i, s.contact_j)
            };
            let s = states(&msgs)[0];
            assert_eq!(s.excess_contacts, 0, "alpha {alpha} seed {seed}");
            assert_eq!(
                (s.contact_i.clone(), s.contact_j.clone()),
                seed_net,
                "alpha {alpha} seed {seed}"
            );
            let switch = msgs
                .iter()
                .any(|m| matches!(m, Message::Step(x) if x.phase == msg::Phase::Switch as i32));
            assert!(switch, "the potential switch is recorded");
        }
    }
}

#[test]
fn same_seed_gives_identical_messages_and_another_seed_does_not() {
    let mut p = onset_params(2, 16, 2.0, 5, 1e-6);
    p.protocol.pressure_max = 1e-5;
    p.protocol.bracket_changes = true;
    let a = run::<2>(&p);
    let b = run::<2>(&p);
    assert_eq!(a, b);
    let enc = |m: &[Message]| {
        m.iter()
            .flat_map(Message::encode_protobuf)
            .collect::<Vec<u8>>()
    };
    assert_eq!(enc(&a), enc(&b));
    p.seed = 6;
    assert_ne!(a, run::<2>(&p));
}

/// The fast protocol (regula falsi steps) against the reference protocol
/// (halving) on an ensemble: the same accepted contact networks, P in the
/// window, the same contact changes (networks on both sides of each bracket),
/// in fewer minimizations. The measured ratio is printed.
#[test]
fn the_secant_protocol_reaches_the_same_states_and_changes_in_fewer_steps() {
    let mut steps = [0u64; 2];
    for seed in 0..4u64 {
        let mut runs = Vec::new();
        for secant in [false, true] {
            let mut p = RunParams::new(2, 16, 2.0, seed);
            p.protocol.pressure_min = 1e-6;
            p.protocol.pressure_max = 1e-2;
            p.protocol.per_decade = 3;
            p.protocol.secant_steps = secant;
            // `--secant` is a variant of the reference protocol.
            p.protocol.mode = jamrec_sim::protocol::ProtocolMode::Reference;
            p.no_timings = true;
            let msgs = run::<2>(&p);
            steps[usize::from(secant)] += msgs
                .iter()
                .filter(|m| matches!(m, Message::Step(_)))
                .count() as u64;
            for s in states(&msgs) {
                assert!(
                    s.window_missed
                        || (s.pressure > s.pressure_target
                            && s.pressure < (1.0 + 1e-7) * s.pressure_target)
                );
            }
            let nets: Vec<(Vec<u32>, Vec<u32>)> = states(&msgs)
                .iter()
                .map(|s| (s.contact_i.clone(), s.contact_j.clone()))
                .collect();
            type Pairs = (Vec<u32>, Vec<u32>, Vec<u32>, Vec<u32>);
            let changes: Vec<Pairs> = msgs
                .iter()
                .filter_map(|m| match m {
                    Message::Change(c) => Some((
                        c.added_i.clone(),
                        c.added_j.clone(),
                        c.removed_i.clone(),
                        c.removed_j.clone(),
                    )),
                    _ => None,
                })
                .collect();
            runs.push((nets, changes));
        }
        assert_eq!(runs[0].0, runs[1].0, "seed {seed}: accepted networks");
        assert_eq!(runs[0].1, runs[1].1, "seed {seed}: contact changes");
    }
    println!(
        "compression steps: reference {} , secant {}, ratio {:.2}",
        steps[0],
        steps[1],
        steps[0] as f64 / steps[1] as f64
    );
    assert!(steps[1] < steps[0]);
}
