//! Finite-difference checks of every second-order quantity of the moduli
//! (PHYSICS.md 3), in 2D and 3D for alpha = 2, 5/2, 3, on sheared boxes.
//!
//! Packings (`common`): "dense" ones are perturbed away from force balance,
//! large unbalanced forces, and free of rattlers (then backbone quantities
//! and all-pair forces and energies describe the same pairs); "relaxed"
//! ones are minimized, and checks on them skip particles near rattlers.
//!
//! Finite differences are central; steps and tolerances are given where used
//! (truncation `~h^2 U'''`, roundoff `~1e-16 |f| / h`).

use crate::common::{clean, dense, dilate, field, forces, measure, relaxed};
use jamrec_sim::elastic::{ModuliParams, analytic_moduli};
use jamrec_sim::energy::{ForceField, Observables};
use jamrec_sim::space::{Packing, Vector};
use nalgebra::{DMatrix, SymmetricEigen};

const ALPHAS: [f64; 3] = [2.0, 2.5, 3.0];

/// Largest `|Xi_i + df_i/dt|` over clean particles for the affine strain
/// `deform(p, t)`, relative to `max |Xi|`, with step `h`.
fn mixed_error<const D: usize>(
    p: &Packing<D>,
    alpha: f64,
    xi: &[Vector<D>],
    ok: &[bool],
    h: f64,
    deform: impl Fn(&mut Packing<D>, f64),
) -> f64 {
    let mut ff = field(p, alpha);
    let at = |t: f64, ff: &mut ForceField<D>| {
        let mut q = p.clone();
        deform(&mut q, t);
        forces(&q, ff)
    };
    let (fp, fm) = (at(h, &mut ff), at(-h, &mut ff));
    let scale = xi.iter().map(|v| v.amax()).fold(0.0, f64::max);
    (0..p.len())
        .filter(|&i| ok[i])
        .map(|i| (xi[i] + (fp[i] - fm[i]) / (2.0 * h)).amax() / scale)
        .fold(0.0, f64::max)
}

fn check_hessian<const D: usize>(p: &Packing<D>, alpha: f64, what: &str) -> f64 {
    let (obs, bb) = measure(p, alpha);
    let m = bb.dense_hessian();
    let ok = clean(p, &obs);
    let h = 1e-6;
    let mut ff = field(p, alpha);
    let mut q = p.clone();
    let scale = m.amax();
    let mut worst: f64 = 0.0;
    for j in 0..p.len() {
        for b in 0..D {
            let x0 = q.positions[j][b];
            q.positions[j][b] = x0 + h;
            let fp = forces(&q, &mut ff);
            q.positions[j][b] = x0 - h;
            let fm = forces(&q, &mut ff);
            q.positions[j][b] = x0;
            for i in (0..p.len()).filter(|&i| ok[i] && (ok[j] || i != j) && !obs.rattler[j]) {
                for a in 0..D {
                    let fd = -(fp[i][a] - fm[i][a]) / (2.0 * h);
                    worst = worst.max((fd - m[(D * i + a, D * j + b)]).abs() / scale);
                }
            }
        }
    }
    println!("hessian d={D} alpha={alpha} {what}: max |M - (-df/dx)| / max|M| = {worst:.1e}");
    worst
}

#[test]
fn hessian_equals_minus_finite_difference_of_forces() {
    // h = 1e-6; measured worst 1.6e-9 relative to max |M| (3D dense alpha =
    // 5/2, where U''' ~ delta^-1/2 of shallow overlaps dominates; roundoff
    // ~2e-10 elsewhere); asserted 2e-8, 10x that. Rattler columns, and rows
    // of particles near a rattler, are skipped (see `clean`).
    for alpha in ALPHAS {
        for seed in 0..2 {
            let p2 = dense::<2>(alpha, seed);
            let p3 = dense::<3>(alpha, seed);
            assert!(
                measure(&p2, alpha).0.rattler.iter().all(|r| !r)
                    && measure(&p3, alpha).0.rattler.iter().all(|r| !r)
            );
            assert!(check_hessian(&p2, alpha, "dense") < 2e-8);
            assert!(check_hessian(&p3, alpha, "dense") < 2e-8);
            assert!(check_hessian(&relaxed::<2>(32, alpha, seed), alpha, "minimized") < 2e-8);
            assert!(check_hessian(&relaxed::<3>(32, alpha, seed), alpha, "minimized") < 2e-8);
        }
    }
}

/// Relative errors of the mixed derivatives on one packing: `Xi` against
/// `-df/dgamma` (affine shear), `Xi` against `V dSigma/dx_i` (the stress
/// route), `Xi_B` against `-df/ds` (dilation by `e^s`). Clean particles only.
fn mixed_errors<const D: usize>(p: &Packing<D>, alpha: f64) -> [f64; 3] {
    let (obs, bb) = measure(p, alpha);
    let ok = clean(p, &obs);
    let (xi, xib) = bb.mixed_derivatives();
    let h = 1e-6;
    let shear = mixed_error(p, alpha, &xi, &ok, h, |q, t| q.shear_by(t));
    let bulk = mixed_error(p, alpha, &xib, &ok, h, dilate);
    // The stress route: V Sigma = -sum f_x r_y over pairs, with the current
    // r_y, so moving particle i changes r_y too: V dSigma/dx_i = Xi_i -
    // f_i,x e_y (f_i the net force on i; the two agree at force balance).
    let vol = p.sim_box.volume();
    let scale = xi.iter().map(|v| v.amax()).fold(0.0, f64::max);
    let mut q = p.clone();
    let mut ff = field(p, alpha);
    let f0 = forces(p, &mut ff);
    let mut stress_route: f64 = 0.0;
    for i in (0..p.len()).filter(|&i| ok[i]) {
        for a in 0..D {
            let x0 = q.positions[i][a];
            q.positions[i][a] = x0 + h;
            let sp = Observables::measure(&q, &mut ff).shear_stress;
            q.positions[i][a] = x0 - h;
            let sm = Observables::measure(&q, &mut ff).shear_stress;
            q.positions[i][a] = x0;
            let correction = if a == 1 { f0[i][0] } else { 0.0 };
            let fd = vol * (sp - sm) / (2.0 * h) + correction;
            stress_route = stress_route.max((fd - xi[i][a]).abs() / scale);
        }
    }
    [shear, stress_route, bulk]
}

fn check_mixed<const D: usize>(p: &Packing<D>, alpha: f64, what: &str) {
    let [shear, stress, bulk] = mixed_errors(p, alpha);
    println!(
        "mixed d={D} alpha={alpha} {what}: Xi vs -df/dgamma {shear:.1e}, Xi vs V dSigma/dx {stress:.1e}, Xi_B vs -df/ds {bulk:.1e}"
    );
    // h = 1e-6; measured worst 5.4e-9 relative to max |Xi| (3D dense alpha =
    // 5/2); asserted 5e-8, 10x that.
    assert!(
        shear < 5e-8 && stress < 5e-8 && bulk < 5e-8,
        "d={D} alpha={alpha} {what}"
    );
}

#[test]
fn xi_and_xi_b_are_minus_the_affine_strain_derivatives_of_the_forces() {
    for alpha in ALPHAS {
        for seed in 0..2 {
            check_mixed(&dense::<2>(alpha, seed), alpha, "dense");
            check_mixed(&dense::<3>(alpha, seed), alpha, "dense");
            check_mixed(&relaxed::<2>(32, alpha, seed), alpha, "minimized");
            check_mixed(&relaxed::<3>(32, alpha, seed), alpha, "minimized");
        }
    }
}

/// `(U(+h) - 2 U(0) + U(-h)) / h^2` under `deform`.
fn second_difference<const D: usize>(
    p: &Packing<D>,
    alpha: f64,
    h: f64,
    deform: impl Fn(&mut Packing<D>, f64),
) -> f64 {
    let mut ff = field(p, alpha);
    let mut u = |t: f64| {
        let mut q = p.clone();
        deform(&mut q, t);
        ff.energy(&q)
    };
    (u(h) - 2.0 * u(0.0) + u(-h)) / (h * h)
}

fn check_affine<const D: usize>(p: &Packing<D>, alpha: f64) {
    let (obs, bb) = measure(p, alpha);
    assert!(
        obs.rattler.iter().all(|r| !r),
        "the energy must be the backbone's"
    );
    // h = 2e-5: truncation ~h^2 U''''/U'' (large for alpha = 5/2 and shallow
    // overlaps) against roundoff ~1e-17 / h^2.
    let h = 2e-5;
    let shear_fd = second_difference(p, alpha, h, |q, t| q.shear_by(t));
    let shear = bb.shear_affine_sum();
    // bulk_affine_sum = sum (r^2 U'' + r U') = d^2U/ds^2 for r -> e^s r, the
    // second derivative in the logarithmic linear strain s (in the linear
    // factor lambda = 1 + eps it is d^2U/deps^2 + dU/deps).
    let bulk_fd = second_difference(p, alpha, h, dilate);
    let bulk = bb.bulk_affine_sum();
    // And the affine B of analytic_moduli, (1/(d^2 V)) sum + P, is V d^2U/dV^2
    // at fixed reduced coordinates (V -> V (1 + t)): with V = V_0 e^(d s),
    // V U_VV = (U_ss / d^2 - U_s / d) / V and P = -U_s / (d V).
    let vol = p.sim_box.volume();
    let to_volume = |q: &mut Packing<D>, t: f64| dilate(q, (1.0 + t).ln() / D as f64);
    let b_affine_fd = second_difference(p, alpha, h, to_volume) / vol;
    let b_affine = analytic_moduli(&obs, vol, &ModuliParams::default()).bulk_affine;
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    let (es, eb, ev) = (
        rel(shear_fd, shear),
        rel(bulk_fd, bulk),
        rel(b_affine_fd, b_affine),
    );
    println!(
        "affine d={D} alpha={alpha}: shear {shear:.6e} rel {es:.1e}; bulk {bulk:.6e} rel {eb:.1e}; B_a rel {ev:.1e}"
    );
    // Measured worst 1.7e-7 (roundoff of the second difference); asserted
    // 2e-6, 10x that.
    assert!(es < 2e-6 && eb < 2e-6 && ev < 2e-6, "d={D} alpha={alpha}");
}

#[test]
fn affine_sums_are_second_strain_derivatives_of_the_energy_at_fixed_reduced_coordinates() {
    for alpha in ALPHAS {
        for seed in 0..3 {
            check_affine(&dense::<2>(alpha, seed), alpha);
            check_affine(&dense::<3>(alpha, seed), alpha);
        }
    }
}

#[test]
fn backbone_hessian_is_exactly_symmetric() {
    for alpha in ALPHAS {
        let m2 = [dense::<2>(alpha, 0), relaxed::<2>(64, alpha, 1)]
            .map(|p| measure(&p, alpha).1.dense_hessian());
        let m3 = [dense::<3>(alpha, 0), relaxed::<3>(32, alpha, 1)]
            .map(|p| measure(&p, alpha).1.dense_hessian());
        for m in m2.iter().chain(&m3) {
            assert!(m.amax() > 0.0);
            assert_eq!(*m, m.transpose(), "alpha={alpha}");
        }
    }
}

/// Eigenvalues of the backbone Hessian restricted to non-rattlers, ascending.
fn nonrattler_spectrum<const D: usize>(p: &Packing<D>, alpha: f64) -> Vec<f64> {
    let (obs, bb) = measure(p, alpha);
    let keep: Vec<usize> = (0..p.len()).filter(|&i| !obs.rattler[i]).collect();
    let full = bb.dense_hessian();
    let k = D * keep.len();
    let sub = DMatrix::<f64>::from_fn(k, k, |r, c| {
        full[(D * keep[r / D] + r % D, D * keep[c / D] + c % D)]
    });
    let mut ev: Vec<f64> = SymmetricEigen::new(sub)
        .eigenvalues
        .iter()
        .copied()
        .collect();
    ev.sort_by(f64::total_cmp);
    ev
}

fn check_zero_modes<const D: usize>(n: usize, alpha: f64, seed: u64) {
    let ev = nonrattler_spectrum(&relaxed::<D>(n, alpha, seed), alpha);
    let max = ev.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let zero = ev.iter().filter(|x| x.abs() < 1e-10 * max).count();
    let largest_zero = ev[..D].iter().fold(0.0f64, |m, x| m.max(x.abs())) / max;
    println!(
        "d={D} N={n} alpha={alpha} seed={seed}: {zero} zero modes (largest |lambda|/max {largest_zero:.1e}), next {:.1e}",
        ev[D] / max
    );
    assert_eq!(zero, D, "d={D} N={n} alpha={alpha} seed={seed}");
    assert!(ev[D] > 0.0, "a negative mode: the minimum is unstable");
}

#[test]
fn minimized_backbone_hessian_has_exactly_d_zero_modes_and_no_negative_ones() {
    for alpha in ALPHAS {
        for seed in 0..3 {
            check_zero_modes::<2>(16, alpha, seed);
            check_zero_modes::<2>(32, alpha, seed);
            check_zero_modes::<3>(32, alpha, seed);
        }
    }
}
