//! Analytic moduli (`analytic_moduli`, PHYSICS.md 3) against the numerical
//! ones (strain steps with FIRE re-minimization) on minimized jammed packings:
//! 2D N = 32, 64 and 3D N = 32, alpha = 2, 5/2, 3, four seeds each.
//!
//! Precision of the numerical route. With `dgamma = 1e-9` the stress change
//! is `~1e-9 G`, so the residual forces of the minimizations limit the
//! agreement. Measured for alpha = 3 (relative `|G_num - G| / |G|`, worst
//! over seeds): FIRE stopped at `((1/N) sum |f|)^2 < 1e-30` gives up to 1e-3;
//! at 1e-32, 8e-5; driven to the floating-point floor, 1e-6. Over all 36
//! packings at the floor the median is 2e-7, a noise of about 1e-7 G_a. The
//! analytic value is the limit, so the numerical steps here run FIRE to the
//! floor (`common::floor_fire`: `force_tol_sq = 1e-36`, unreachable, and the
//! precision-floor stop disabled, so FIRE runs to its 20,000-step cap). For
//! alpha = 2 the floor, about 1e-31 in `((1/N) sum |f|)^2`, lies above the
//! 1e-32 of PHYSICS.md 4: the stiffness is O(1) and positions carry O(L ulp)
//! error.

use crate::common::{field, floor_fire, packing};
use jamrec_sim::elastic::{
    ModuliParams, SolverKind, analytic_moduli, numeric_bulk_modulus, numeric_shear_modulus,
};
use jamrec_sim::energy::Observables;
use jamrec_sim::minimize::FireParams;

/// Shear step of PHYSICS.md 3.
const DGAMMA: f64 = 1e-9;
/// Volume strain of the numerical bulk modulus: `B ~ 0.01-0.4`, so the
/// pressure change `~1e-9` is far above the stress noise (~1e-17) while the
/// curvature error `~eps^2` is negligible.
const EPS_BULK: f64 = 1e-8;
/// Asserted bound on `|G_num - G| / |G|`: 10x the largest value measured
/// over the 36 packings (7.1e-6, 3D N = 32 alpha = 2 seed 202, where
/// `|G| ~ 0.03 G_a`; median 2.3e-7, 90th percentile 2.4e-6).
const G_REL_TOL: f64 = 7e-5;
/// Asserted bound on `|G_num - G| / G_a`, the scale of the cancellation
/// `G = G_a - G_n` and so of the noise: 10x the largest measured (7.6e-7).
const G_AFFINE_REL_TOL: f64 = 8e-6;
/// Asserted bound on `|B_num - B| / B`: 10x the largest measured (1.7e-8).
const B_REL_TOL: f64 = 2e-7;

/// One comparison: (label, G, G_num, G_a, B, B_num).
type Row = (String, f64, f64, f64, f64, f64);

fn measure<const D: usize>(n: usize, phi: f64, alpha: f64, seed: u64) -> Row {
    let p = packing::<D>(n, phi, 0.0, alpha, seed, true);
    let mut field = field(&p, alpha);
    let obs = Observables::measure(&p, &mut field);
    assert!(
        obs.pressure > 1e-4,
        "packing is jammed: P = {}",
        obs.pressure
    );
    let m = analytic_moduli(&obs, p.sim_box.volume(), &ModuliParams::default());
    assert_eq!(m.solver, SolverKind::Cholesky, "{}", m.solver_note);
    assert!(m.solver_note.is_empty());
    assert!(m.bulk > 0.0, "B = {}", m.bulk);
    assert!(m.g_affine > 0.0 && m.g_nonaffine > 0.0);
    let (g_num, _) = numeric_shear_modulus(&p, &mut field, &floor_fire(), DGAMMA);
    let (b_num, _) = numeric_bulk_modulus(&p, &mut field, &floor_fire(), EPS_BULK);
    let label = format!(
        "d={D} N={n} alpha={alpha} seed={seed} rattlers={}",
        p.len() - obs.n_nonrattlers
    );
    (label, m.g, g_num, m.g_affine, m.bulk, b_num)
}

fn all_rows() -> Vec<Row> {
    let mut rows = Vec::new();
    for alpha in [2.0, 2.5, 3.0] {
        for seed in 0..4 {
            rows.push(measure::<2>(32, 0.90, alpha, seed));
            rows.push(measure::<2>(64, 0.90, alpha, 100 + seed));
            rows.push(measure::<3>(32, 0.70, alpha, 200 + seed));
        }
    }
    rows
}

fn quantiles(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    format!(
        "min {:.1e} median {:.1e} 90% {:.1e} max {:.1e}",
        q(0.0),
        q(0.5),
        q(0.9),
        q(1.0)
    )
}

#[test]
fn analytic_shear_and_bulk_moduli_equal_numeric_ones_on_minimized_packings() {
    let rows = all_rows();
    let mut rel_g = Vec::new();
    let mut rel_b = Vec::new();
    let mut rel_ga = Vec::new();
    for (label, g, g_num, g_a, b, b_num) in &rows {
        let rg = (g_num - g).abs() / g.abs();
        let rb = (b_num - b).abs() / b;
        println!(
            "{label}: G {g:+.9e} G_num {g_num:+.9e} rel {rg:.1e} (rel to G_a {:.1e}); B {b:.9e} rel {rb:.1e}",
            (g_num - g).abs() / g_a
        );
        rel_g.push(rg);
        rel_ga.push((g_num - g).abs() / g_a);
        rel_b.push(rb);
    }
    println!(
        "|G_num - G|/|G| over {} packings: {}",
        rows.len(),
        quantiles(rel_g.clone())
    );
    println!(
        "|G_num - G|/G_a over {} packings: {}",
        rows.len(),
        quantiles(rel_ga)
    );
    println!(
        "|B_num - B|/B over {} packings: {}",
        rows.len(),
        quantiles(rel_b.clone())
    );
    for ((label, g, g_num, g_a, ..), (rg, rb)) in rows.iter().zip(rel_g.iter().zip(&rel_b)) {
        assert!(*rg < G_REL_TOL, "{label}: relative G difference {rg:.2e}");
        assert!(
            (g_num - g).abs() < G_AFFINE_REL_TOL * g_a,
            "{label}: G difference relative to G_a"
        );
        assert!(*rb < B_REL_TOL, "{label}: relative B difference {rb:.2e}");
    }
}

#[test]
fn loose_minimization_degrades_numeric_g_and_the_floor_recovers_it() {
    // The module doc's claim, on one alpha = 3 packing: the numerical G
    // converges to the analytic one as the FIRE tolerance tightens.
    let p = packing::<2>(32, 0.90, 0.0, 3.0, 0, true);
    let mut field = field(&p, 3.0);
    let obs = Observables::measure(&p, &mut field);
    let g = analytic_moduli(&obs, p.sim_box.volume(), &ModuliParams::default()).g;
    let loose = FireParams {
        force_tol_sq: 1e-30,
        ..FireParams::default()
    };
    let (g_loose, ok) = numeric_shear_modulus(&p, &mut field, &loose, DGAMMA);
    assert!(ok);
    let (g_floor, _) = numeric_shear_modulus(&p, &mut field, &floor_fire(), DGAMMA);
    let (r_loose, r_floor) = ((g_loose - g).abs() / g.abs(), (g_floor - g).abs() / g.abs());
    println!("G {g:.9e}: tol 1e-30 rel {r_loose:.1e}, floor rel {r_floor:.1e}");
    assert!(
        r_floor < G_REL_TOL && r_floor < 0.1 * r_loose,
        "{r_loose:.1e} vs {r_floor:.1e}"
    );
}

/// The symbolic analysis kept per thread (`elastic::hessian`) gives the
/// factor a fresh analysis gives, bit for bit: a backbone factored after
/// another with the same pattern (the same packing compressed by 1e-9, so
/// the same contacts) solves exactly as the same backbone factored first in
/// a new thread, whose cache is empty.
#[test]
fn a_reused_symbolic_analysis_gives_the_same_factor_bit_for_bit() {
    use jamrec_sim::elastic::{Backbone, PinnedFactor};
    use jamrec_sim::energy::Observables;
    use jamrec_sim::space::Vector;
    for (d2, alpha) in [(true, 2.0), (true, 2.5), (false, 2.0)] {
        fn solve<const D: usize>(alpha: f64) -> (Vec<f64>, Vec<f64>) {
            let p = crate::common::relaxed::<D>(64, alpha, 1);
            let mut q = p.clone();
            q.scale_to_phi(p.phi() * (1.0 + 1e-9));
            let backbone = |x: &jamrec_sim::space::Packing<D>| {
                let obs = Observables::measure(x, &mut crate::common::field(x, alpha));
                (obs.network(), Backbone::new(&obs, x.sim_box.volume()))
            };
            let ((n1, b1), (n2, b2)) = (backbone(&p), backbone(&q));
            assert_eq!(n1, n2, "the compression keeps the contacts");
            let rhs: Vec<Vector<D>> = (0..p.len())
                .map(|i| Vector::<D>::from_fn(|a, _| ((i * D + a) as f64 * 0.37).sin()))
                .collect();
            let flat = |u: Vec<Vector<D>>| {
                u.iter()
                    .flat_map(|v| v.iter().copied())
                    .collect::<Vec<f64>>()
            };
            // This thread: b1 first, then b2 with b1's analysis.
            PinnedFactor::new(&b1).expect("stable");
            let cached = flat(PinnedFactor::new(&b2).expect("stable").solve(&rhs));
            // A new thread: b2 analysed afresh.
            let fresh = std::thread::scope(|s| {
                s.spawn(|| flat(PinnedFactor::new(&b2).expect("stable").solve(&rhs)))
                    .join()
                    .expect("the thread runs")
            });
            (cached, fresh)
        }
        let (cached, fresh) = if d2 {
            solve::<2>(alpha)
        } else {
            solve::<3>(alpha)
        };
        assert!(
            cached
                .iter()
                .zip(&fresh)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "2D {d2} alpha {alpha}: the solutions differ"
        );
    }
}
