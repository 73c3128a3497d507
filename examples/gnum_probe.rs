//! Analytic G against the numerical G (strain steps of several sizes, each
//! re-minimized with FIRE) on onset packings of seeds 5 to 7 (2D N = 32,
//! alpha 2): how the numerical estimate depends on its strain step.
//!
//! `cargo run --release --example gnum_probe`

use jamrec::elastic::{ModuliParams, analytic_moduli};
use jamrec::energy::{ForceField, Observables, PowerLaw};
use jamrec::minimize::{FireParams, minimize};
use jamrec::protocol::{RunParams, run_trajectory};
use jamrec::record::{MemorySink, Message};
use jamrec::space::NeighborParams;

fn main() {
    for seed in [5u64, 6, 7] {
        let mut r = RunParams::new(2, 32, 2.0, seed);
        r.protocol.pressure_max = 1.2e-7;
        r.protocol.per_decade = 1;
        r.protocol.bracket_changes = false;
        let mut sink = MemorySink::new();
        run_trajectory::<2>(&r, &mut sink).unwrap();
        let s = sink
            .messages()
            .iter()
            .find_map(|m| {
                if let Message::State(s) = m {
                    Some(s.clone())
                } else {
                    None
                }
            })
            .unwrap();
        let mut p = jamrec::protocol::packing_from_state::<2>(&s);
        p.sim_box.strain = 0.0;
        let mut ff =
            ForceField::<2>::new(PowerLaw::new(2.0).unwrap(), 1.4, NeighborParams::default());
        let obs = Observables::measure(&p, &mut ff);
        let m = analytic_moduli(&obs, p.sim_box.volume(), &ModuliParams::default());
        let v = p.sim_box.volume();
        let fire = FireParams::default();
        let mut relaxed = |h: f64| {
            let mut q = p.clone();
            q.shear_by(h);
            let rep = minimize(&mut q, &mut ff, &fire);
            let o = Observables::measure(&q, &mut ff);
            (
                o.shear_stress,
                ff.energy(&q),
                rep.mean_force_sq,
                o.n_contacts,
            )
        };
        let (s0, u0, _, _) = relaxed(0.0);
        println!("seed {seed}: G analytic {:.9e}  Ga {:.3e}", m.g, m.g_affine);
        for h in [1e-9, 1e-8, 1e-7, 1e-6] {
            let (sp, up, fp, np) = relaxed(h);
            let (sm, um, fm, nm) = relaxed(-h);
            let g_s = (sp - sm) / (2.0 * h);
            let g_u = (up - 2.0 * u0 + um) / (h * h * v);
            println!(
                "  h {h:e}: sigma-slope {:.9e} (rel {:.1e})  energy-curv {:.9e} (rel {:.1e}) nc {np} {nm} {} f {fp:.0e} {fm:.0e} s0 {s0:.2e}",
                g_s,
                ((g_s - m.g) / m.g).abs(),
                g_u,
                ((g_u - m.g) / m.g).abs(),
                obs.n_contacts
            );
        }
    }
}
