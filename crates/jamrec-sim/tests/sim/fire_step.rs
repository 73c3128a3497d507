//! FIRE's time step from the contacts' stiffness (issue 19 item 2,
//! `minimize::StepControl`): the Gershgorin bound it uses lies above the
//! Hessian's largest eigenvalue (computed here by a dense symmetric
//! eigensolver), and near jamming at alpha = 5/2 the controlled FIRE reaches
//! the same minimum as plain FIRE (network, and P to 1e-6) in fewer
//! iterations.

use jamrec_sim::energy::Observables;
use jamrec_sim::minimize::{
    FireParams, FireReport, MinimizerStatus, StepControl, minimize_with_step_control,
};
use jamrec_sim::space::Packing;

use crate::common::{dense, field, measure, packing};

fn bound_over_lambda_max<const D: usize>(alpha: f64, seed: u64) -> f64 {
    let p = dense::<D>(alpha, seed);
    let (_, bb) = measure(&p, alpha);
    let lmax = bb
        .dense_hessian()
        .symmetric_eigenvalues()
        .iter()
        .fold(f64::NEG_INFINITY, |m, &x| m.max(x));
    let bound = field(&p, alpha).hessian_row_bound(&p);
    bound / lmax
}

#[test]
fn the_gershgorin_bound_lies_above_the_largest_eigenvalue() {
    for alpha in [2.0, 2.5, 3.0] {
        for seed in 0..3 {
            let r2 = bound_over_lambda_max::<2>(alpha, seed);
            let r3 = bound_over_lambda_max::<3>(alpha, seed);
            eprintln!("alpha {alpha} seed {seed}: bound / lambda_max = {r2:.2} (2D), {r3:.2} (3D)");
            // Above (to rounding), and not so loose that the step is wasted.
            for r in [r2, r3] {
                assert!(
                    (1.0 - 1e-12..8.0).contains(&r),
                    "alpha {alpha} seed {seed}: {r}"
                );
            }
        }
    }
}

/// FIRE on a copy of `start`, with `control`: the report, P and the network.
fn relax(
    start: &Packing<2>,
    control: Option<StepControl>,
) -> (FireReport, f64, Vec<(u32, u32)>, Packing<2>) {
    let mut p = start.clone();
    let mut ff = field(&p, ALPHA);
    let r = minimize_with_step_control(&mut p, &mut ff, &FireParams::default(), None, control);
    let obs = Observables::measure(&p, &mut ff);
    (r, obs.pressure, obs.network(), p)
}

const ALPHA: f64 = 2.5;

#[test]
fn near_jamming_the_controlled_step_reaches_the_same_minimum_in_fewer_iterations() {
    let (mut plain_total, mut fast_total, mut cases) = (0u64, 0u64, 0);
    for seed in 1..=4 {
        // A jammed packing with 1e-9 <= P <= 1e-6 (the packing fraction of the
        // random start bisected, plain FIRE), where the alpha = 5/2 contacts
        // are soft: overlaps about 1e-4 and below.
        let (mut lo, mut hi) = (0.80, 0.88);
        let mut jammed = None;
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            let (r, p, _, q) = relax(&packing::<2>(32, mid, 0.0, ALPHA, seed, false), None);
            // P below 1e-9 counts as unjammed: FIRE's absolute force
            // tolerance is reached there with forces no smaller than the
            // contact forces (a state at P = 1.7e-15 is FIRE's noise).
            if r.status == MinimizerStatus::Unjammed || p < 1e-9 {
                lo = mid;
            } else if p > 1e-6 {
                hi = mid;
            } else {
                jammed = Some(q);
                break;
            }
        }
        let Some(base) = jammed else { continue };
        // Compressed affinely by 1e-5 in phi, as a protocol step: both
        // relaxations start inside the same basin.
        let mut start = base.clone();
        start.scale_to_phi(base.phi() * (1.0 + 1e-5));
        let (plain, p_plain, n_plain, _) = relax(&start, None);
        let (fast, p_fast, n_fast, _) = relax(&start, Some(StepControl::default()));
        eprintln!(
            "seed {seed}: P {p_plain:.6e} after {} plain iterations ({:?}), {p_fast:.6e} after {} controlled ({:?})",
            plain.iterations, plain.status, fast.iterations, fast.status
        );
        assert_ne!(fast.status, MinimizerStatus::IterationCap, "seed {seed}");
        assert_eq!(n_fast, n_plain, "seed {seed}: the same network");
        assert!(
            (p_fast / p_plain - 1.0).abs() < 1e-6,
            "seed {seed}: P {p_fast:e} against {p_plain:e}"
        );
        plain_total += plain.iterations;
        fast_total += fast.iterations;
        cases += 1;
    }
    eprintln!("iterations over {cases} packings: plain {plain_total}, controlled {fast_total}");
    assert!(cases >= 3, "near-jamming packings found: {cases}");
    assert!(
        2 * fast_total < plain_total,
        "{fast_total} against {plain_total}"
    );
}
