//! Newton-converged states (PHYSICS.md 9): force balance judged by an
//! independent brute-force force sum (no neighbour list) against the
//! rounding floor; Newton's state equals a long FIRE run of the same packing;
//! the family tangent against finite differences in phi; the lowest
//! eigenvalue against a dense eigensolver; FIRE's stall test no longer cuts
//! a steady convergence short; the Newton protocol's accepted networks equal
//! the reference protocol's.

use jamrec_msg::msg;
use jamrec_msg::record::{MemorySink, Message};
use jamrec_sim::elastic::{
    Backbone, ModuliParams, NewtonParams, NewtonStatus, PinnedFactor, analytic_moduli,
    family_tangent, follow_family, lowest_eigenvalue, newton_polish, project_out_translations,
    residual_displacement,
};
use jamrec_sim::energy::Observables;
use jamrec_sim::minimize::{FireParams, minimize};
use jamrec_sim::protocol::{ProtocolMode, RunParams, run_trajectory};
use jamrec_sim::space::{Packing, Vector};

use crate::common;

/// `x_i - x_j` with the Lees-Edwards minimum image written out here,
/// independent of the library's.
fn brute_min_image<const D: usize>(p: &Packing<D>, i: usize, j: usize) -> Vector<D> {
    let (l, gamma) = (p.sim_box.box_len, p.sim_box.strain);
    let mut d = p.positions[i] - p.positions[j];
    let ky = (d[1] / l).round();
    d[1] -= ky * l;
    d[0] -= ky * gamma * l;
    for a in 0..D {
        if a != 1 {
            d[a] -= (d[a] / l).round() * l;
        }
    }
    d
}

/// Net forces by a brute-force O(N^2) sum over all pairs with the Lees-Edwards
/// minimum image written out here, independent of the neighbour list and the
/// force kernel.
fn brute_forces<const D: usize>(p: &Packing<D>, alpha: f64) -> Vec<Vector<D>> {
    let mut f = vec![Vector::<D>::zeros(); p.len()];
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = brute_min_image(p, i, j);
            let r = d.norm();
            let sigma = 0.5 * (p.diameters[i] + p.diameters[j]);
            if r < sigma {
                let delta = 1.0 - r / sigma;
                let fij = d * (delta.powf(alpha - 1.0) / (sigma * r));
                f[i] += fij;
                f[j] -= fij;
            }
        }
    }
    f
}

/// Pressure `P = (1 / (d V)) sum_ij r_ij |U'(r_ij)|` by a brute-force sum over
/// all pairs, the minimum image written out as in [`brute_forces`].
fn brute_pressure<const D: usize>(p: &Packing<D>, alpha: f64) -> f64 {
    let l = p.sim_box.box_len;
    let mut virial = 0.0;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = brute_min_image(p, i, j);
            let r = d.norm();
            let sigma = 0.5 * (p.diameters[i] + p.diameters[j]);
            if r < sigma {
                virial += r * (1.0 - r / sigma).powf(alpha - 1.0) / sigma;
            }
        }
    }
    virial / (D as f64 * l.powi(D as i32))
}

/// `(max_i |F_i| / <|f_ij|>, floor)` over non-rattlers from the brute-force
/// forces, with the contact forces and stiffnesses of the backbone.
fn independent_balance<const D: usize>(p: &Packing<D>, alpha: f64) -> (f64, f64) {
    let f = brute_forces(p, alpha);
    let mut ff = common::field(p, alpha);
    let obs = Observables::measure(p, &mut ff);
    let (mut sum, mut kmax, mut fmax) = (0.0, 0.0f64, 0.0f64);
    for &k in &obs.backbone {
        let c = &obs.contacts[k];
        let delta = 1.0 - c.r / c.sigma;
        let force = delta.powf(alpha - 1.0) / c.sigma;
        let stiff = (alpha - 1.0) * delta.powf(alpha - 2.0) / (c.sigma * c.sigma);
        sum += force;
        fmax = fmax.max(force);
        kmax = kmax.max(stiff);
    }
    let mean = sum / obs.backbone.len() as f64;
    let worst = (0..p.len())
        .filter(|&i| !obs.rattler[i])
        .map(|i| f[i].norm())
        .fold(0.0, f64::max);
    (
        worst / mean,
        f64::EPSILON * (p.sim_box.box_len * kmax + fmax) / mean,
    )
}

fn run<const D: usize>(params: &RunParams) -> Vec<Message> {
    let mut sink = MemorySink::new();
    run_trajectory::<D>(params, &mut sink).expect("trajectory runs");
    sink.into_messages()
}

fn packing_of<const D: usize>(s: &msg::PackingState) -> Packing<D> {
    jamrec_sim::protocol::packing_from_state::<D>(s)
}

fn contact_changes(msgs: &[Message]) -> Vec<&msg::ContactChange> {
    msgs.iter()
        .filter_map(|m| match m {
            Message::Change(c) => Some(c),
            _ => None,
        })
        .collect()
}

fn ladder_states(msgs: &[Message]) -> Vec<&msg::PackingState> {
    msgs.iter()
        .filter_map(|m| match m {
            Message::State(s) if s.phase == msg::Phase::Ladder as i32 => Some(s),
            _ => None,
        })
        .collect()
}

fn small_run(dim: usize, n: usize, alpha: f64, seed: u64, mode: ProtocolMode) -> RunParams {
    let mut r = RunParams::new(dim, n, alpha, seed);
    r.protocol.pressure_min = if alpha > 2.0 { 1e-9 } else { 1e-6 };
    r.protocol.pressure_max = 1e-3;
    r.protocol.per_decade = 2;
    r.protocol.mode = mode;
    r.no_timings = true;
    r
}

/// A packing minimized by FIRE at `phi` (the starting point of the checks).
fn fire_state<const D: usize>(n: usize, phi: f64, alpha: f64, seed: u64) -> Packing<D> {
    common::packing::<D>(n, phi, 0.0, alpha, seed, true)
}

fn mean_removed<const D: usize>(d: &mut [Vector<D>], rattler: &[bool]) {
    project_out_translations(d, rattler);
}

/// A packing FIRE has brought to the hand-off (largest force 1e-3 of the
/// mean contact force): Newton's starting point in the protocol.
fn handoff_state<const D: usize>(n: usize, phi: f64, alpha: f64, seed: u64) -> Packing<D> {
    let mut p = common::packing::<D>(n, phi, 0.0, alpha, seed, false);
    let mut ff = common::field(&p, alpha);
    let r = jamrec_sim::minimize::minimize_to_handoff(
        &mut p,
        &mut ff,
        &FireParams::default(),
        Some(1e-3),
    );
    assert_eq!(r.status, jamrec_sim::minimize::MinimizerStatus::Handoff);
    p
}

#[test]
fn newton_reaches_the_rounding_floor_by_an_independent_force_sum() {
    for (alpha, phi, seed) in [(2.0, 0.86, 3u64), (2.5, 0.86, 4), (3.0, 0.87, 6)] {
        let mut p = handoff_state::<2>(64, phi, alpha, seed);
        let (before, _) = independent_balance(&p, alpha);
        let mut ff = common::field(&p, alpha);
        let r = newton_polish(&mut p, &mut ff, &NewtonParams::default());
        assert_eq!(r.status, NewtonStatus::Converged, "alpha {alpha}: {r:?}");
        let (ratio, floor) = independent_balance(&p, alpha);
        eprintln!(
            "alpha {alpha}: hand-off {before:.2e} -> Newton {ratio:.2e} (floor {floor:.2e}) in {} steps",
            r.steps
        );
        assert!(
            before > 1e-5,
            "the start is a hand-off state, not a minimum"
        );
        assert!(
            ratio <= 4.0 * floor,
            "alpha {alpha}: residual {ratio:e} above 4x floor {floor:e}"
        );
        // Quadratic convergence: from 1e-3 to the floor in a few steps.
        assert!(r.factorizations <= 6, "{r:?}");
    }
}

#[test]
fn newton_state_equals_a_long_fire_run() {
    for (alpha, seed) in [(2.0, 11u64), (2.5, 12)] {
        let start = common::packing::<2>(32, 0.87, 0.0, alpha, seed, false);
        // Long FIRE: no stall exit, no force criterion, a large cap.
        let mut fire = start.clone();
        let mut ff = common::field(&fire, alpha);
        let long = FireParams {
            force_tol_sq: 0.0_f64.max(1e-300),
            stall_window: u64::MAX,
            max_iterations: 200_000,
            ..FireParams::default()
        };
        minimize(&mut fire, &mut ff, &long);
        let mut newton = start.clone();
        let handoff = FireParams::default();
        jamrec_sim::minimize::minimize_to_handoff(&mut newton, &mut ff, &handoff, Some(1e-3));
        let r = newton_polish(&mut newton, &mut ff, &NewtonParams::default());
        assert_eq!(r.status, NewtonStatus::Converged, "{r:?}");
        // FIRE's own distance from the exact minimum: |M^+ F| at its state.
        let obs = Observables::measure(&fire, &mut ff);
        let bb = Backbone::new(&obs, fire.sim_box.volume());
        let factor = PinnedFactor::new(&bb).expect("stable");
        let mut own = factor.solve(&common::forces(&fire, &mut ff));
        mean_removed(&mut own, &obs.rattler);
        let own_err = own.iter().map(|v| v.norm()).fold(0.0, f64::max);
        let mut diff: Vec<Vector<2>> = newton
            .positions
            .iter()
            .zip(&fire.positions)
            .map(|(a, b)| a - b)
            .collect();
        for (d, r) in diff.iter_mut().zip(&obs.rattler) {
            if *r {
                *d = Vector::<2>::zeros();
            }
        }
        mean_removed(&mut diff, &obs.rattler);
        let max_diff = diff.iter().map(|v| v.norm()).fold(0.0, f64::max);
        let tol = 1e-10f64.max(10.0 * own_err);
        eprintln!("alpha {alpha}: |x_N - x_FIRE| = {max_diff:.2e}, FIRE's |M^+ F| = {own_err:.2e}");
        assert!(max_diff <= tol, "alpha {alpha}: {max_diff:e} > {tol:e}");
    }
}

#[test]
fn tangent_matches_finite_differences_in_phi() {
    for alpha in [2.0, 2.5] {
        let mut p0 = fire_state::<2>(64, 0.87, alpha, 21);
        let mut ff = common::field(&p0, alpha);
        let params = NewtonParams::default();
        assert_eq!(
            newton_polish(&mut p0, &mut ff, &params).status,
            NewtonStatus::Converged
        );
        let obs0 = Observables::measure(&p0, &mut ff);
        let bb = Backbone::new(&obs0, p0.sim_box.volume());
        let factor = PinnedFactor::new(&bb).expect("stable");
        let tangent = family_tangent(&p0, &bb, &factor);
        let bulk = analytic_moduli(&obs0, p0.sim_box.volume(), &ModuliParams::default()).bulk;
        let mut errs = Vec::new();
        for dlnphi in [1e-5, 1e-6] {
            let mut p1 = p0.clone();
            p1.scale_to_phi(p0.phi() * f64::exp(dlnphi));
            assert_eq!(
                newton_polish(&mut p1, &mut ff, &params).status,
                NewtonStatus::Converged
            );
            let obs1 = Observables::measure(&p1, &mut ff);
            assert_eq!(obs1.network(), obs0.network(), "same family");
            let mut fd: Vec<Vector<2>> = p1
                .positions
                .iter()
                .zip(&p0.positions)
                .zip(&tangent.dx_dlnphi)
                .map(|((a, b), t)| (a - b) / dlnphi - t)
                .collect();
            for (d, r) in fd.iter_mut().zip(&obs0.rattler) {
                if *r {
                    *d = Vector::<2>::zeros();
                }
            }
            mean_removed(&mut fd, &obs0.rattler);
            let scale = tangent
                .dx_dlnphi
                .iter()
                .map(|v| v.norm())
                .fold(0.0, f64::max);
            let err = fd.iter().map(|v| v.norm()).fold(0.0, f64::max) / scale;
            let dp = (obs1.pressure - obs0.pressure) / dlnphi;
            let perr = (dp - bulk).abs() / bulk;
            eprintln!(
                "alpha {alpha} dlnphi {dlnphi:e}: tangent rel err {err:.2e}, dP/dlnphi vs B {perr:.2e}"
            );
            errs.push((err, perr));
        }
        // First-order differences: the error shrinks with the step and is small.
        assert!(errs[1].0 < 1e-3 && errs[1].1 < 1e-3, "{errs:?}");
        assert!(errs[1].0 < errs[0].0, "{errs:?}");
    }
}

#[test]
fn lowest_eigenvalue_matches_a_dense_eigensolver() {
    for (d2, alpha, seed) in [(true, 2.0, 31u64), (true, 2.5, 32), (false, 2.0, 33)] {
        let ((lam, dense), (top, dense_top)) = if d2 {
            eig_pair::<2>(fire_state::<2>(48, 0.87, alpha, seed), alpha)
        } else {
            eig_pair::<3>(fire_state::<3>(48, 0.68, alpha, seed), alpha)
        };
        eprintln!(
            "lambda_min {lam:.10e} dense {dense:.10e}; lambda_max {top:.8e} dense {dense_top:.8e}"
        );
        assert!(
            (lam - dense).abs() <= 1e-8 * dense.abs(),
            "{lam} vs {dense}"
        );
        // The recorded lambda_max: power iteration to 1e-6 in the Rayleigh
        // quotient, which lies below the top eigenvalue and converges
        // quadratically in the eigenvector's error.
        assert!(
            top <= dense_top * (1.0 + 1e-12) && top >= dense_top * (1.0 - 1e-4),
            "{top} vs {dense_top}"
        );
    }
}

fn eig_pair<const D: usize>(mut p: Packing<D>, alpha: f64) -> ((f64, f64), (f64, f64)) {
    let mut ff = common::field(&p, alpha);
    newton_polish(&mut p, &mut ff, &NewtonParams::default());
    let obs = Observables::measure(&p, &mut ff);
    let bb = Backbone::new(&obs, p.sim_box.volume());
    let factor = PinnedFactor::new(&bb).expect("stable");
    let (lam, _, _) = lowest_eigenvalue(&bb, &factor, 2000, 1e-14);
    let ev = dense_backbone_eigenvalues(&bb, &obs.rattler);
    let soft = jamrec_sim::elastic::soft_spots(&p, &mut ff, &obs);
    ((lam, ev[D]), (soft.lambda_max, ev[ev.len() - 1]))
}

/// The eigenvalues of the backbone Hessian (rattlers' rows and columns
/// dropped), ascending, by nalgebra's dense symmetric eigensolver.
fn dense_backbone_eigenvalues<const D: usize>(bb: &Backbone<D>, rattler: &[bool]) -> Vec<f64> {
    let full = bb.dense_hessian();
    let keep: Vec<usize> = (0..rattler.len()).filter(|&i| !rattler[i]).collect();
    let dim = D * keep.len();
    let sub = nalgebra::DMatrix::<f64>::from_fn(dim, dim, |r, c| {
        full[(D * keep[r / D] + r % D, D * keep[c / D] + c % D)]
    });
    let mut ev: Vec<f64> = sub.symmetric_eigen().eigenvalues.iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ev
}

#[test]
fn fire_stall_exit_no_longer_cuts_a_steady_convergence_short() {
    // An onset packing (alpha = 2.5, P = 1e-9, where the absolute force
    // criterion means nothing), its positions perturbed by 1e-7: the default
    // FIRE against one that never declares a stall. At the default's exit
    // the force ratio must be within a small factor of the long run's
    // (before the fix the stall was declared after 500 iterations of steady
    // convergence, at the first value below the loose floor bound).
    let mut params = RunParams::new(2, 32, 2.5, 7);
    params.protocol.pressure_min = 1e-9;
    params.protocol.pressure_max = 1.2e-9;
    params.protocol.per_decade = 1;
    params.protocol.bracket_changes = false;
    params.protocol.mode = ProtocolMode::Reference;
    params.no_timings = true;
    let msgs = run::<2>(&params);
    let state = ladder_states(&msgs)[0];
    let mut start = packing_of::<2>(state);
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    for x in &mut start.positions {
        for a in 0..2 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            x[a] += 1e-7 * ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
        }
    }
    let alpha = 2.5;
    let mut a = start.clone();
    let mut ff = common::field(&a, alpha);
    let ra = minimize(&mut a, &mut ff, &FireParams::default());
    let mut b = start.clone();
    let rb = minimize(
        &mut b,
        &mut ff,
        &FireParams {
            stall_window: u64::MAX,
            max_iterations: 400_000,
            ..FireParams::default()
        },
    );
    let (ia, _) = independent_balance(&a, alpha);
    let (ib, floor) = independent_balance(&b, alpha);
    eprintln!(
        "default {:?} after {} its, ratio {ia:.2e}; long {} its, ratio {ib:.2e}; floor {floor:.2e}",
        ra.status, ra.iterations, rb.iterations
    );
    assert!(ia <= 30.0 * ib.max(floor), "default {ia:e} vs long {ib:e}");
}

/// One change: pairs added, pairs removed, the bracket's two pressures.
type Change = (Vec<(u32, u32)>, Vec<(u32, u32)>, f64, f64);

/// The changes of a run: pairs added and removed, event, bracket in P.
fn changes(msgs: &[Message]) -> Vec<Change> {
    msgs.iter()
        .filter_map(|m| match m {
            Message::Change(c) => Some((
                c.added_i
                    .iter()
                    .copied()
                    .zip(c.added_j.iter().copied())
                    .collect(),
                c.removed_i
                    .iter()
                    .copied()
                    .zip(c.removed_j.iter().copied())
                    .collect(),
                c.lower.as_ref().map_or(f64::NAN, |s| s.pressure),
                c.upper.as_ref().map_or(f64::NAN, |s| s.pressure),
            )),
            _ => None,
        })
        .collect()
}

#[test]
fn newton_protocol_equals_the_reference_and_is_exact() {
    // Up to the first jump (a change of more than one contact, in either
    // protocol): the same ladder networks, the same changes with the same
    // pairs, every exact point-change P* inside the reference bracket, and
    // located brackets a few ulps of phi wide. After a jump the minimum
    // reached depends on the path (the reference's FIRE leaves a family at a
    // finite step, continuation follows it to its fold).
    for (alpha, seed) in [(2.0, 3u64), (2.5, 1)] {
        let newton = run::<2>(&small_run(2, 32, alpha, seed, ProtocolMode::Newton));
        let reference = run::<2>(&small_run(2, 32, alpha, seed, ProtocolMode::Reference));
        let (cn, cr) = (changes(&newton), changes(&reference));
        let point = |c: &Change| c.0.len() + c.1.len() == 1;
        let first_jump = |c: &[Change]| c.iter().position(|c| !point(c)).unwrap_or(c.len());
        let upto = first_jump(&cn).min(first_jump(&cr));
        assert!(upto >= 1, "a test with point changes before the first jump");
        // Ladder states accepted before the first jump's interval.
        let jump_from = |m: &[Message], k: usize| {
            m.iter()
                .filter_map(|m| match m {
                    Message::Change(c) => Some(c.from_state_index),
                    _ => None,
                })
                .nth(k)
                .unwrap_or(u64::MAX)
        };
        let before = jump_from(&newton, upto).min(jump_from(&reference, upto));
        let (sn, sr) = (ladder_states(&newton), ladder_states(&reference));
        let ladder = |v: &[&msg::PackingState]| -> Vec<(Vec<u32>, Vec<u32>)> {
            v.iter()
                .filter(|s| s.phase == msg::Phase::Ladder as i32 && s.state_index <= before)
                .map(|s| (s.contact_i.clone(), s.contact_j.clone()))
                .collect()
        };
        assert_eq!(
            ladder(&sn),
            ladder(&sr),
            "alpha {alpha} seed {seed}: ladder networks"
        );
        // The positions: the Newton state followed along its family to the
        // reference state's phi equals the reference state, mean
        // displacement removed, within max(1e-9 sigma_s, 10 |M^+ F|) of the
        // reference state's own residual, on every backbone particle.
        let mut worst_position: f64 = 0.0;
        for (n, r) in sn.iter().zip(&sr).filter(|(n, _)| n.state_index <= before) {
            let (pn, pr) = (packing_of::<2>(n), packing_of::<2>(r));
            let mut field = common::field(&pr, alpha);
            let q = follow_family(&pn, &mut field, pr.phi(), &NewtonParams::default())
                .expect("the Newton state's family reaches the reference phi");
            let obs = Observables::measure(&pr, &mut field);
            let rattler = &obs.rattler;
            let norm_max = |mut v: Vec<Vector<2>>| {
                mean_removed(&mut v, rattler);
                v.iter()
                    .zip(rattler)
                    .filter(|(_, r)| !**r)
                    .map(|(x, _)| x.norm())
                    .fold(0.0, f64::max)
            };
            let residual = norm_max(residual_displacement(&pr, &mut field).expect("factor"));
            let diff = pr
                .positions
                .iter()
                .zip(&q.positions)
                .map(|(a, b)| pr.sim_box.min_image(*a - *b))
                .collect();
            let ratio = norm_max(diff) / (10.0 * residual).max(1e-9);
            assert!(
                ratio <= 1.0,
                "alpha {alpha} seed {seed} state {}: positions at {ratio} tolerances",
                n.state_index
            );
            worst_position = worst_position.max(ratio);
        }
        eprintln!(
            "alpha {alpha} seed {seed}: positions agree, worst {worst_position:.3} tolerances"
        );
        for (k, (n, r)) in cn.iter().zip(&cr).take(upto).enumerate() {
            assert_eq!((&n.0, &n.1), (&r.0, &r.1), "change {k}: pairs");
            // A point change located exactly lies in the reference bracket
            // (its P* is the lower end; P's rounding is far below the
            // bracket).
            assert!(
                n.2 >= r.2 * (1.0 - 1e-9) && n.2 <= r.3 * (1.0 + 1e-9),
                "change {k}: P* {} outside [{}, {}]",
                n.2,
                r.2,
                r.3
            );
        }
        eprintln!(
            "alpha {alpha} seed {seed}: {upto} point changes agree before the first jump; \
             {} changes (newton) vs {} (reference) in all",
            cn.len(),
            cr.len()
        );
        let mut worst: f64 = 0.0;
        let mut worst_fire: f64 = 0.0;
        let mut widths = Vec::new();
        for m in &newton {
            match m {
                Message::State(s) => {
                    assert_eq!(s.minimizer_status, msg::MinimizerStatus::Newton as i32);
                    // The seed state is the alpha = 2 one.
                    let a = if s.phase == msg::Phase::Seed as i32 {
                        2.0
                    } else {
                        alpha
                    };
                    let (ratio, floor) = independent_balance(&packing_of::<2>(s), a);
                    worst = worst.max(ratio / floor);
                    // The recorded ratio is the independent one (to rounding).
                    assert!(
                        (s.max_force_ratio - ratio).abs() <= 2.0 * floor,
                        "recorded {} vs independent {ratio}",
                        s.max_force_ratio
                    );
                }
                Message::Change(c) => {
                    for s in [&c.lower, &c.upper].into_iter().flatten() {
                        let (ratio, floor) = independent_balance(&packing_of::<2>(s), alpha);
                        if s.minimizer_status == msg::MinimizerStatus::Newton as i32 {
                            worst = worst.max(ratio / floor);
                        } else {
                            // An upper end a few ulps past a contact's birth:
                            // the new contact's overlap is at the rounding
                            // level, Newton sees its network flicker and the
                            // state is FIRE's (recorded with FIRE's status).
                            eprintln!(
                                "change {}: upper end by FIRE (status {}) at {:.1} floors",
                                c.change_index,
                                s.minimizer_status,
                                ratio / floor
                            );
                            worst_fire = worst_fire.max(ratio / floor);
                        }
                    }
                    // Point changes: located to a few ulps (up to 8 ulps x
                    // 10^k where FIRE's end state flickers at the rounding
                    // level and the upper end is found by stepping past).
                    // Zero is possible: a trial 1.5 ulps of phi above the
                    // lower end can round to the same box length (L moves by
                    // dphi / (d phi)), and both networks then hold at that L
                    // within rounding (seen on alpha 2 seed 3, contact
                    // (5, 17) opening).
                    if c.added_i.len() + c.removed_i.len() == 1 {
                        assert!(!c.bracket_step_cap, "change {}", c.change_index);
                        widths.push(c.phi_rel_width);
                    }
                }
                _ => {}
            }
        }
        eprintln!(
            "alpha {alpha} seed {seed}: worst residual {worst:.2} floors; phi widths {widths:?}"
        );
        assert!(worst <= 4.0, "worst state at {worst} floors");
        assert!(
            worst_fire <= 50.0,
            "worst FIRE end state at {worst_fire} floors"
        );
        assert!(
            !widths.is_empty() && widths.iter().all(|&w| (0.0..=1e-12).contains(&w)),
            "{widths:?}"
        );
        let end = |m: &[Message]| {
            m.iter()
                .find_map(|m| match m {
                    Message::End(e) => Some(e.clone()),
                    _ => None,
                })
                .expect("run end")
        };
        let (en, er) = (end(&newton), end(&reference));
        eprintln!(
            "alpha {alpha} seed {seed}: force evaluations newton {} vs reference {}",
            en.force_evaluations, er.force_evaluations
        );
        assert!(en.force_evaluations * 5 < er.force_evaluations);
    }
}

#[test]
fn newton_protocol_crosses_instabilities_without_ping_pong_or_step_caps() {
    // 2D N = 32, alpha 2, seed 1 up to P = 1e-2: near P = 4.15e-4 a contact
    // opens into a state with no stable family (Newton fails on it at every
    // phi above, FIRE from just above re-forms the contact), and near
    // P = 8.3e-3 P(phi) jumps over the acceptance window. Before the fixes
    // the first cycled open/form at the same phi and the second stalled a
    // regula falsi on a rounded phi until the 20 000-step cap.
    let mut r = small_run(2, 32, 2.0, 1, ProtocolMode::Newton);
    r.protocol.pressure_max = 1e-2;
    r.protocol.per_decade = 3;
    let msgs = run::<2>(&r);
    let steps = msgs
        .iter()
        .filter(|m| matches!(m, Message::Step(_)))
        .count();
    let ladder = ladder_states(&msgs)
        .into_iter()
        .filter(|s| s.phase == msg::Phase::Ladder as i32)
        .count();
    assert_eq!(ladder, 13, "every target 1e-6 .. 1e-2 accepted");
    assert!(steps < 3_000, "{steps} compression steps");
    let all = contact_changes(&msgs);
    let instabilities = all
        .iter()
        .filter(|c| c.event == msg::ChangeEvent::Instability as i32)
        .count();
    assert!(instabilities >= 1, "{instabilities} instabilities");
    for w in all.windows(2) {
        let (p, q) = (w[0], w[1]);
        let undoes = p.added_i == q.removed_i
            && p.added_j == q.removed_j
            && p.removed_i == q.added_i
            && p.removed_j == q.added_j;
        let (pp, qp) = (
            p.upper.as_ref().expect("upper").phi,
            q.upper.as_ref().expect("upper").phi,
        );
        assert!(
            !(undoes && (qp - pp).abs() <= 64.0 * f64::EPSILON * pp),
            "changes {} and {} undo each other at phi {pp}",
            p.change_index,
            q.change_index
        );
    }
    // A bracket from an unjammed lower end (after a collapse) is bisected in
    // phi to the re-jamming point (bisected in P it repeated one trial to
    // its 200-step cap), and a refinement restarted at a fold gallops up
    // from the marginal state (bisecting down from the ladder state again
    // ran into the 120-trial cap): none is capped here (1 of 20 before).
    let capped: Vec<u64> = all
        .iter()
        .filter(|c| c.bracket_step_cap)
        .map(|c| c.change_index)
        .collect();
    eprintln!("{} changes, capped {capped:?}", all.len());
    assert!(capped.is_empty(), "capped {capped:?} of {}", all.len());
}

/// The lowest non-trivial eigenvalue of the backbone Hessian of `s` (after
/// the `D` translations) relative to the largest, by a dense eigensolver.
fn dense_lowest_ratio<const D: usize>(s: &msg::PackingState, alpha: f64) -> f64 {
    let p = packing_of::<D>(s);
    let mut ff = common::field(&p, alpha);
    let obs = Observables::measure(&p, &mut ff);
    let bb = Backbone::new(&obs, p.sim_box.volume());
    let ev = dense_backbone_eigenvalues(&bb, &obs.rattler);
    ev[D] / ev[ev.len() - 1]
}

#[test]
fn an_opening_that_takes_the_backbones_stability_is_one_jump_change() {
    // 2D N = 32, alpha 2, seed 14 on the default ladder: twice a contact
    // opens and the backbone without it is not stable (the opened contact
    // held a floppy region; the prestress makes it a saddle). Newton
    // converges on that saddle a few ulps past the opening: before the fix
    // each was recorded as a point change (one contact opened) whose upper
    // end's pinned Hessian is not positive definite (lambda_min recorded as
    // 0), followed at the same phi by an instability. Now every change ends
    // on a stable state (judged by a dense eigensolver, not the Cholesky
    // test the protocol uses), and the two are one jump change.
    let mut r = RunParams::new(2, 32, 2.0, 14);
    r.protocol.mode = ProtocolMode::Newton;
    r.no_timings = true;
    let msgs = run::<2>(&r);
    let all = contact_changes(&msgs);
    assert!(all.len() > 10, "{} changes", all.len());
    let mut worst = f64::INFINITY;
    for c in &all {
        let upper = c.upper.as_ref().expect("upper end");
        let ratio = dense_lowest_ratio::<2>(upper, 2.0);
        worst = worst.min(ratio);
        assert!(
            ratio > 1e-9,
            "change {}: upper end unstable (lowest eigenvalue / largest {ratio:.3e}, \
             recorded lambda_min {:.3e})",
            c.change_index,
            upper.lambda_min
        );
        assert!(upper.lambda_min > 0.0, "change {}", c.change_index);
    }
    for w in all.windows(2) {
        let (p, q) = (w[0], w[1]);
        let (pp, qp) = (
            p.upper.as_ref().expect("upper").phi,
            q.lower.as_ref().expect("lower").phi,
        );
        assert!(
            !(p.event == msg::ChangeEvent::ContactOpened as i32
                && q.event == msg::ChangeEvent::Instability as i32
                && (qp - pp).abs() <= 64.0 * f64::EPSILON * pp),
            "change {} (an opening) and {} (an instability) at one phi {pp}",
            p.change_index,
            q.change_index
        );
    }
    let events = |e: msg::ChangeEvent| all.iter().filter(|c| c.event == e as i32).count();
    eprintln!(
        "{} changes: formed {} opened {} instability {} rearrangement {}; worst upper-end \
         lowest/largest eigenvalue {worst:.3e}",
        all.len(),
        events(msg::ChangeEvent::ContactFormed),
        events(msg::ChangeEvent::ContactOpened),
        events(msg::ChangeEvent::Instability),
        events(msg::ChangeEvent::Rearrangement)
    );
}

/// An L1_2 (Cu3Au) crystal of 3 x 3 x 3 cells with lattice constant `a`:
/// 27 A spheres (diameter 1, indices 0..27) at the cube corners, 81 B
/// spheres (diameter 0.72) at the face centres. A-B and B-B neighbours sit at
/// `a / sqrt 2` (in contact for `a` near 1: overlaps 18 % and 2 %), the A-A
/// next neighbours at `a`. Every site is a centre of inversion, so the net
/// force on each sphere vanishes by symmetry and compression is affine; the
/// 81 A-A gaps close together at `a = 1`, `phi* = V_particles / 27`. With
/// the contacts of `a` in [0.99, 1.01] the crystal is stable for alpha 2 and
/// 2.5 (lowest non-trivial Hessian eigenvalue above 0.05, checked here below
/// with the library's and by a dense numpy diagonalisation when the case was
/// built).
fn l12_crystal(a: f64) -> Packing<3> {
    let cells = 3usize;
    let mut corners = Vec::new();
    let mut faces = Vec::new();
    for cx in 0..cells {
        for cy in 0..cells {
            for cz in 0..cells {
                let c = Vector::<3>::new(cx as f64, cy as f64, cz as f64);
                corners.push(c * a);
                for half in [[0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]] {
                    faces.push((c + Vector::<3>::from(half)) * a);
                }
            }
        }
    }
    let diameters: Vec<f64> = corners
        .iter()
        .map(|_| 1.0)
        .chain(faces.iter().map(|_| 0.72))
        .collect();
    corners.extend(faces);
    Packing {
        positions: corners,
        diameters,
        sim_box: jamrec_sim::space::SimBox::new(cells as f64 * a),
    }
}

#[test]
fn refinement_locates_a_crystals_gap_closing_phi_to_a_few_ulps() {
    use jamrec_sim::protocol::{Event, REFINE_ULPS, locate_change};
    let eps = f64::EPSILON;
    for alpha in [2.0, 2.5] {
        let start = l12_crystal(1.01);
        // phi* in closed form: the box side is 3 sigma_A when the A-A gaps
        // close.
        let unit = std::f64::consts::PI / 6.0;
        let v_particles = 27.0 * unit * (1.0 + 3.0 * 0.72f64.powi(3));
        let phi_star = v_particles / 27.0;
        let phi_end = l12_crystal(0.995).phi();
        let mut params = RunParams::new(3, 108, alpha, 1);
        params.protocol.mode = ProtocolMode::Newton;
        let located = locate_change(start.clone(), &params, phi_end)
            .expect("locate")
            .expect("the A-A contacts form below phi_end");
        let (lo, hi) = (&located.lower, &located.upper);
        // The starting state is the crystal itself: stable, affine, balanced.
        let obs0 = Observables::measure(&start, &mut common::field(&start, alpha));
        assert_eq!(
            obs0.network().len(),
            648,
            "alpha {alpha}: A-B and B-B contacts"
        );
        let bb = Backbone::new(&obs0, start.sim_box.volume());
        let pf = PinnedFactor::new(&bb).expect("the crystal's Hessian factors");
        let (lambda, _, _) = lowest_eigenvalue(&bb, &pf, 300, 1e-12);
        assert!(lambda > 0.05, "alpha {alpha}: lowest eigenvalue {lambda}");
        // The two ends bracket phi* to a few ulps.
        let (pa, pb) = (lo.phi(), hi.phi());
        assert!(
            pa < pb && (pb - pa) / phi_star <= (REFINE_ULPS + 1.0) * eps,
            "alpha {alpha}: width {:.2} ulps",
            (pb - pa) / phi_star / eps
        );
        // The positions are rescaled (rounded) at every trial and the A-A
        // distance is a difference of rounded positions: the located phi
        // sits 6 to 15 ulps from phi* here (3 to 5 ulps of the box side).
        for (name, p) in [("lower", pa), ("upper", pb)] {
            assert!(
                ((p - phi_star) / phi_star).abs() <= 32.0 * eps,
                "alpha {alpha}: {name} end {:.2} ulps from phi*",
                (p - phi_star) / phi_star / eps
            );
        }
        // Below: the 648 contacts; above: they and some of the A-A pairs
        // (the 81 close within rounding of one another), nothing else.
        let (na, nb) = (lo.network(), hi.network());
        assert_eq!(na, obs0.network(), "alpha {alpha}: the lower network");
        assert!(na.iter().all(|p| nb.binary_search(p).is_ok()));
        let added: Vec<_> = nb.iter().filter(|p| na.binary_search(p).is_err()).collect();
        assert!(
            !added.is_empty() && added.len() <= 81,
            "alpha {alpha}: {} added",
            added.len()
        );
        assert!(
            added.iter().all(|&&(i, j)| i < 27 && j < 27),
            "alpha {alpha}: A-A pairs only"
        );
        if added.len() == 1 {
            assert!(matches!(
                located.refinement.event,
                Some(Event::ContactFormed(..))
            ));
        }
        // Both ends are Newton-converged, within 4 floors of force balance.
        for t in [lo, hi] {
            assert!(
                t.balance.max_force_ratio <= 4.0 * t.balance.floor_ratio,
                "alpha {alpha}: balance {:.3e} floor {:.3e}",
                t.balance.max_force_ratio,
                t.balance.floor_ratio
            );
        }
        eprintln!(
            "alpha {alpha}: {} trials, {} A-A pairs added, ends {:.2} and {:.2} ulps from phi*, width {:.2} ulps",
            located.refinement.steps,
            added.len(),
            (pa - phi_star) / phi_star / eps,
            (pb - phi_star) / phi_star / eps,
            (pb - pa) / phi_star / eps
        );
        // Along an affine family the tangent predicts the root to second
        // order: a handful of trials (8 for alpha 2, 12 for 2.5 here; a
        // bisection from the start to 4 ulps would take 45), a few more
        // where the 81 gaps, closing within rounding of one another, make
        // Newton fail on either side.
        assert!(
            !located.refinement.capped && located.refinement.steps <= 16,
            "alpha {alpha}: {} trials",
            located.refinement.steps
        );
    }
}

/// The alpha > 2 start (review defects): the alpha = 2 seed state and the
/// switched state are recorded as states with moduli, and the changes
/// between the switched state and the first ladder state are bracketed
/// (from and to state index 0): applied to the switched state's network they
/// give the first ladder state's. For alpha = 3 the switched state's
/// pressure lies orders of magnitude below the first target; with the
/// default first target (1e-10) none of 16 N = 16 or 16 N = 32 trajectories
/// tried here changed network on the way (all start isostatic), so the
/// first target is raised to 1e-6, where seeds 3 and 5 do.
#[test]
fn alpha_above_two_records_the_seed_and_switch_and_brackets_the_way_to_the_first_target() {
    let mut with_changes = 0;
    for seed in 1..=6 {
        let mut params = RunParams::new(2, 16, 3.0, seed);
        params.protocol.pressure_min = 1e-6;
        params.protocol.pressure_max = 1e-5;
        params.protocol.per_decade = 2;
        params.no_timings = true;
        let msgs = run::<2>(&params);
        let state = |phase: msg::Phase| {
            msgs.iter().find_map(|m| match m {
                Message::State(s) if s.phase == phase as i32 => Some(s),
                _ => None,
            })
        };
        let moduli = |phase: msg::Phase| {
            msgs.iter()
                .any(|m| matches!(m, Message::Moduli(x) if x.phase == phase as i32))
        };
        let seed_state = state(msg::Phase::Seed).expect("seed state");
        let switched = state(msg::Phase::Switch).expect("switched state");
        let first = state(msg::Phase::Ladder).expect("first ladder state");
        assert!(
            moduli(msg::Phase::Seed) && moduli(msg::Phase::Switch),
            "seed {seed}"
        );
        // The recorded pressures by an independent O(N^2) virial sum: the
        // seed state's with alpha = 2, the switched state's with alpha = 3
        // (the two differ by orders of magnitude at these overlaps).
        for (s, a) in [(seed_state, 2.0), (switched, 3.0)] {
            let p = brute_pressure(&packing_of::<2>(s), a);
            assert!(
                (s.pressure - p).abs() <= 1e-10 * p,
                "seed {seed}: phase {} recorded P {} vs independent {p}",
                s.phase,
                s.pressure
            );
        }
        assert!(switched.pressure < first.pressure, "seed {seed}");
        let pairs = |s: &msg::PackingState| -> Vec<(u32, u32)> {
            s.contact_i
                .iter()
                .copied()
                .zip(s.contact_j.iter().copied())
                .collect()
        };
        let mut net = pairs(switched);
        let below: Vec<&msg::ContactChange> = msgs
            .iter()
            .filter_map(|m| match m {
                Message::Change(c) if c.to_state_index == 0 => Some(c),
                _ => None,
            })
            .collect();
        for c in &below {
            assert_eq!(c.from_state_index, 0);
            net.retain(|p| {
                !c.removed_i
                    .iter()
                    .zip(&c.removed_j)
                    .any(|(i, j)| (*i, *j) == *p)
            });
            net.extend(c.added_i.iter().copied().zip(c.added_j.iter().copied()));
            net.sort_unstable();
        }
        // Rattler pairs are not in the recorded networks; compare backbones.
        assert_eq!(
            net,
            pairs(first),
            "seed {seed}: {} changes below state 0",
            below.len()
        );
        with_changes += usize::from(!below.is_empty());
    }
    assert!(
        with_changes >= 1,
        "no trajectory changed network before its first target"
    );
}

/// FIRE from `start` to its own stop, then Newton at fixed network (the
/// protocol's full relaxation, written out from the library's parts): the
/// state, its backbone network and FIRE's iterations.
fn relax_fire_newton<const D: usize>(
    mut start: Packing<D>,
    alpha: f64,
) -> (Packing<D>, Vec<(u32, u32)>, u64) {
    let mut ff = common::field(&start, alpha);
    let r = minimize(&mut start, &mut ff, &FireParams::default());
    newton_polish(&mut start, &mut ff, &NewtonParams::default());
    let net = Observables::measure(&start, &mut ff).network();
    (start, net, r.iterations)
}

#[test]
fn a_fold_is_left_along_its_soft_mode_to_one_state_whatever_the_push() {
    // 2D N = 32, alpha 2, seed 1 (the instability test's trajectory): every
    // instability whose lower end sits just below a fold of its family (the
    // soft mode is the tangent's direction, `fold_push` is Some; 2 here, at
    // P = 4.1e-4 and 6.4e-3). At such a lower end: the lowest non-trivial
    // eigenvalue is small against the largest (dense eigensolver); the push
    // points the way the family was moving (finite difference of the family
    // below it in phi); and a full relaxation (FIRE, then Newton) at the
    // recorded upper end's phi reaches the recorded upper end's network
    // from pushes of 1e-4 to 100 times the protocol's amplitude, and, at a
    // fold (cause FOLD), from a small push backwards (past a fold the flow along the soft mode is
    // one way on both sides). Unpushed, from the affine compression alone,
    // FIRE crawls off the marginal state on rounding-level forces, and where
    // it goes then depends on its own adaptive step: at both folds here
    // another network (measured while writing this test: 727 and 620 FIRE
    // iterations unpushed, 1,938 and 1,571 pushed; the push buys a
    // destination, not speed).
    let alpha = 2.0;
    let mut r = small_run(2, 32, alpha, 1, ProtocolMode::Newton);
    r.protocol.pressure_max = 1e-2;
    r.protocol.per_decade = 3;
    let msgs = run::<2>(&r);
    let all = contact_changes(&msgs);
    let mut folds = 0;
    for c in all
        .iter()
        .filter(|c| c.event == msg::ChangeEvent::Instability as i32)
    {
        let lower = packing_of::<2>(c.lower.as_ref().expect("lower end"));
        let upper = packing_of::<2>(c.upper.as_ref().expect("upper end"));
        let mut ff = common::field(&lower, alpha);
        let obs = Observables::measure(&lower, &mut ff);
        let Some(push) = jamrec_sim::elastic::fold_push(&lower, &obs) else {
            continue;
        };
        folds += 1;
        let bb = Backbone::new(&obs, lower.sim_box.volume());
        let ev = dense_backbone_eigenvalues(&bb, &obs.rattler);
        let ratio = ev[2] / ev[ev.len() - 1];
        assert!(
            ratio > 0.0 && ratio < 1e-2,
            "change {}: lowest / largest eigenvalue {ratio:.3e} at a fold",
            c.change_index
        );
        // The family a little below, by its own tangent and Newton; the
        // non-affine part of the motion from there to the lower end.
        let h = 1e-7;
        let below = follow_family(
            &lower,
            &mut ff,
            lower.phi() * (1.0 - h),
            &NewtonParams::default(),
        )
        .expect("the family continues below a fold");
        let ratio_l = lower.sim_box.box_len / below.sim_box.box_len;
        let mut motion: Vec<Vector<2>> = lower
            .positions
            .iter()
            .zip(&below.positions)
            .map(|(x, y)| lower.sim_box.min_image(*x - *y * ratio_l))
            .collect();
        mean_removed(&mut motion, &obs.rattler);
        let along: f64 = motion
            .iter()
            .zip(&push.displacement)
            .map(|(m, p)| m.dot(p))
            .sum();
        assert!(
            along > 0.0,
            "change {}: the push points against the family's motion ({along:.3e})",
            c.change_index
        );
        let mut ffu = common::field(&upper, alpha);
        let recorded = Observables::measure(&upper, &mut ffu).network();
        for factor in [1e-4, 1e-2, 1.0, 1e2, -1e-2] {
            let mut scaled = push.clone();
            for d in &mut scaled.displacement {
                *d *= factor;
            }
            let (_, net, iterations) = relax_fire_newton(scaled.apply(&lower, upper.phi()), alpha);
            // Backwards, the family's own basin may still hold the state an
            // ulp above the lower end: Newton gave up there without the
            // fold's lambda_min -> 0 (lambda_min / largest is 1e-4 at this
            // collapse; measured on 2026-12-21 after rattlers were placed in
            // their cages, which moved the located end by ulps). Locating
            // the event at the fold itself is the events issue's phase C.
            if factor < 0.0 && net == obs.network() {
                eprintln!(
                    "change {}: a push backwards returns to the lower end's family",
                    c.change_index
                );
                continue;
            }
            // Backwards, the flow is one way only past a fold. An opening
            // whose successor is unstable (cause UNSTABLE_SUCCESSOR: change 9
            // here, lambda_min / largest 1.5e-3, no fold) has a saddle
            // between basins, and a push against the family's motion may
            // cross into another (measured 2026-12-21, with the lower end
            // located by the continuation-driven ladder).
            if factor < 0.0 && c.cause != msg::ChangeCause::Fold as i32 {
                eprintln!(
                    "change {}: not a fold; a push backwards reaches {} contacts",
                    c.change_index,
                    net.len()
                );
                continue;
            }
            assert_eq!(
                net, recorded,
                "change {}: a push {factor:e} times the protocol's goes elsewhere",
                c.change_index
            );
            eprintln!(
                "change {} at P {:.4e}: lambda_min / largest {ratio:.2e}, alignment {:.3}; push \
                 x {factor:e}: {iterations} FIRE iterations",
                c.change_index,
                c.lower.as_ref().expect("lower").pressure,
                push.alignment
            );
        }
        let mut plain = lower.clone();
        plain.scale_to_phi(upper.phi());
        let (_, net, iterations) = relax_fire_newton(plain, alpha);
        eprintln!(
            "change {}: unpushed {iterations} FIRE iterations, {} the recorded network",
            c.change_index,
            if net == recorded { "to" } else { "not to" }
        );
    }
    assert!(folds >= 2, "{folds} folds among {} changes", all.len());
}
