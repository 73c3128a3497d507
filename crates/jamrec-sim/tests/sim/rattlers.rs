//! Rattlers that carry no force (PHYSICS.md 2, issue 18 phase B): after
//! Newton's method every rattler sits at the centre of its cage with no
//! overlap above the rounding of a coordinate, the backbone balanced on its
//! own contacts, and where a rattler started inside its cage changes
//! nothing: not its final position, nor the network, nor P.

use jamrec_sim::elastic::{NewtonParams, NewtonStatus, newton_polish};
use jamrec_sim::energy::Observables;
use jamrec_sim::space::{Packing, Vector};
use rand::{RngExt, SeedableRng};

use crate::common;

/// Smallest surface gap of particle `k` to every other particle, by brute
/// force over all particles (independent of the simulator's cage search).
fn smallest_gap<const D: usize>(p: &Packing<D>, k: usize) -> f64 {
    (0..p.len())
        .filter(|&j| j != k)
        .map(|j| {
            let r = p.sim_box.min_image(p.positions[k] - p.positions[j]).norm();
            r - 0.5 * (p.diameters[k] + p.diameters[j])
        })
        .fold(f64::INFINITY, f64::min)
}

/// A Newton-converged packing near jamming with at least one rattler.
fn with_rattlers<const D: usize>(alpha: f64) -> (Packing<D>, Observables<D>) {
    let phi = if D == 2 { 0.86 } else { 0.66 };
    for seed in 1..40 {
        let mut p = common::packing::<D>(64, phi, 0.0, alpha, seed, true);
        let mut ff = common::field(&p, alpha);
        let r = newton_polish(&mut p, &mut ff, &NewtonParams::default());
        let obs = Observables::measure(&p, &mut ff);
        if r.status == NewtonStatus::Converged
            && !obs.backbone.is_empty()
            && obs.rattler.iter().any(|&x| x)
        {
            return (p, obs);
        }
    }
    panic!("no converged jammed packing with rattlers among 40 seeds");
}

fn check<const D: usize>(alpha: f64) {
    let (p, obs) = with_rattlers::<D>(alpha);
    let rattlers: Vec<usize> = (0..p.len()).filter(|&k| obs.rattler[k]).collect();
    let l = p.sim_box.box_len;
    // No rattler overlaps anything beyond the rounding of a coordinate.
    for &k in &rattlers {
        let g = smallest_gap(&p, k);
        assert!(
            g >= -4.0 * f64::EPSILON * l,
            "D={D} alpha={alpha}: rattler {k} overlaps by {:e} = {} eps L",
            -g,
            -g / (f64::EPSILON * l)
        );
    }
    let floors = common::backbone_balance_floors(&p, &obs);
    assert!(floors <= 4.0, "D={D} alpha={alpha}: {floors} floors");
    // Move every rattler at random inside its cage (by up to 0.4 of its
    // smallest gap, so it overlaps nothing) and run Newton again: every
    // rattler returns to the same place, and the network and P are the same.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for trial in 0..3 {
        let mut q = p.clone();
        for &k in &rattlers {
            let g = smallest_gap(&p, k).max(0.0);
            let dir = Vector::<D>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            q.positions[k] += dir.normalize() * (0.4 * g * rng.random_range(0.2..1.0));
        }
        let mut ff = common::field(&q, alpha);
        let r = newton_polish(&mut q, &mut ff, &NewtonParams::default());
        assert_eq!(r.status, NewtonStatus::Converged, "trial {trial}");
        let oq = Observables::measure(&q, &mut ff);
        assert_eq!(oq.network(), obs.network(), "D={D} trial {trial}");
        assert_eq!(oq.rattler_indices(), obs.rattler_indices());
        assert!(
            (oq.pressure - obs.pressure).abs() <= 1e-12 * obs.pressure,
            "D={D} trial {trial}: P {} vs {}",
            oq.pressure,
            obs.pressure
        );
        for &k in &rattlers {
            let d = p.sim_box.min_image(q.positions[k] - p.positions[k]).norm();
            assert!(
                d <= 64.0 * f64::EPSILON * l,
                "D={D} alpha={alpha} trial {trial}: rattler {k} ends {d:e} away"
            );
        }
    }
}

#[test]
fn rattlers_carry_no_force_and_sit_where_their_cage_puts_them() {
    check::<2>(2.0);
    check::<2>(2.5);
    check::<3>(2.0);
}
