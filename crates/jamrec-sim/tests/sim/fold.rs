//! A fold of a real family (issue 18's constructed cases): on 2D N = 32,
//! alpha 5/2, seed 4, the lower end of every change recorded with cause
//! `FOLD` and a pressure maximum below it is continued on its own network
//! with the continued energy (`newton_fixed`), a different code path from
//! the refinement that located it. The fold `phi*` is bisected on whether a
//! stable state of the family exists there, and below it the lowest
//! eigenvalue of the pinned Hessian vanishes like `(phi* - phi)^(1/2)` (a
//! saddle-node) over three decades, while `B (phi* - phi)^(1/2)` tends to a
//! negative constant. The located lower end lies within a few ulps of phi*.
//! (Three decades ending a tenth of the way to the pressure maximum, at most
//! 1e-6 below phi*.)

use jamrec_msg::msg;
use jamrec_msg::record::{MemorySink, Message};
use jamrec_sim::elastic::{
    Backbone, ModuliParams, NewtonParams, NewtonStatus, PinnedFactor, analytic_moduli,
    lowest_eigenvalue, newton_fixed,
};
use jamrec_sim::energy::{ForceField, Observables};
use jamrec_sim::protocol::{RunParams, packing_from_state, run_trajectory};
use jamrec_sim::space::Packing;

use crate::common;

/// The stable state of the family of `lower` (network `net`) at `phi`, by
/// Newton on the fixed network from `lower` compressed affinely; `None`
/// when there is none (past the fold) or Newton does not reach it.
fn on_family(
    lower: &Packing<2>,
    field: &mut ForceField<2>,
    net: &[(u32, u32)],
    rattler: &[bool],
    phi: f64,
) -> Option<(Packing<2>, Observables<2>)> {
    let mut q = lower.clone();
    q.scale_to_phi(phi);
    let params = NewtonParams {
        max_steps: 60,
        ..NewtonParams::default()
    };
    let r = newton_fixed(&mut q, field, net, rattler, &params);
    if r.status != NewtonStatus::Converged {
        return None;
    }
    let obs = Observables::measure(&q, field);
    if obs.network() != net {
        return None;
    }
    let bb = Backbone::new(&obs, q.sim_box.volume());
    PinnedFactor::new(&bb).ok()?;
    Some((q, obs))
}

/// [`on_family`] at `phi` from `from`, through the midpoint in phi first
/// when Newton does not reach it directly (the basin narrows at the fold).
fn reach(
    from: &Packing<2>,
    field: &mut ForceField<2>,
    net: &[(u32, u32)],
    rattler: &[bool],
    phi: f64,
    depth: u32,
) -> Option<(Packing<2>, Observables<2>)> {
    if let Some(s) = on_family(from, field, net, rattler, phi) {
        return Some(s);
    }
    if depth == 0 {
        return None;
    }
    let (mid, _) = reach(
        from,
        field,
        net,
        rattler,
        0.5 * (from.phi() + phi),
        depth - 1,
    )?;
    reach(&mid, field, net, rattler, phi, depth - 1)
}

/// The largest `k` (a power of 2, in ulps of phi) for which `lower`
/// compressed affinely by `k` ulps is still force balanced within the
/// convergence floor (4 floors, as `is_converged` judges recorded states):
/// how far in phi the force floor cannot tell states of the family apart.
fn floor_resolution(lower: &Packing<2>, field: &mut ForceField<2>) -> f64 {
    let mut k = 1.0;
    while k < 1e6 {
        let mut q = lower.clone();
        q.scale_to_phi(lower.phi() * (1.0 + k * f64::EPSILON));
        let obs = Observables::measure(&q, field);
        let bal = jamrec_sim::elastic::force_balance(&q, &obs);
        if bal.max_force_ratio > 4.0 * bal.floor_ratio {
            break;
        }
        k *= 2.0;
    }
    k
}

#[test]
fn a_fold_is_a_saddle_node_located_to_ulps() {
    let alpha = 2.5;
    let params = RunParams::new(2, 32, alpha, 4);
    let mut sink = MemorySink::new();
    run_trajectory::<2>(&params, &mut sink).expect("trajectory runs");
    let msgs = sink.into_messages();
    let mut checked = 0;
    for c in msgs.iter().filter_map(|m| match m {
        Message::Change(c) => Some(c),
        _ => None,
    }) {
        let (Some(lower), Some(top)) = (&c.lower, &c.lower_pressure_max) else {
            continue;
        };
        // A fold whose pressure maximum lies at least 1e-8 below it: the
        // three decades probed below phi* end a tenth of the way to it (at
        // most 1e-6), on its B < 0 side.
        let to_max = 1.0 - top.phi / lower.phi;
        if c.cause != msg::ChangeCause::Fold as i32 || to_max < 1e-8 {
            continue;
        }
        let delta_max = (0.1 * to_max).min(1e-6);
        let p = packing_from_state::<2>(lower);
        let mut field = common::field(&p, alpha);
        let obs = Observables::measure(&p, &mut field);
        let (net, rattler) = (obs.network(), obs.rattler.clone());
        // phi*: from the lower end up, doubling until no stable state of
        // the family exists, then bisection to an ulp.
        let phi0 = lower.phi;
        let (mut lo, mut hi) = (phi0, f64::NAN);
        let mut step = f64::EPSILON * phi0;
        for _ in 0..60 {
            let phi = lo + step;
            if on_family(&p, &mut field, &net, &rattler, phi).is_some() {
                lo = phi;
                step *= 2.0;
            } else {
                hi = phi;
                break;
            }
        }
        assert!(
            hi.is_finite(),
            "change {}: the family has an end",
            c.change_index
        );
        while hi - lo > f64::EPSILON * lo {
            let mid = 0.5 * (lo + hi);
            if !(mid > lo && mid < hi) {
                break;
            }
            if on_family(&p, &mut field, &net, &rattler, mid).is_some() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let phi_star = lo;
        let ulps = (phi_star - phi0) / (f64::EPSILON * phi0);
        // lambda_min and B at phi* (1 - delta), delta from delta_max down
        // to delta_max / 1e3, each state continued from the previous one,
        // from the recorded pressure maximum first (below all of them, on
        // the stable branch: continued down from a lower end within an ulp
        // of the fold, Newton can as well fall onto the unstable branch).
        let mut rows = Vec::new();
        let mut from = packing_from_state::<2>(top);
        for k in 0..=3 {
            let delta = delta_max * 10f64.powi(-k);
            let (q, obs) = reach(
                &from,
                &mut field,
                &net,
                &rattler,
                phi_star * (1.0 - delta),
                24,
            )
            .expect("a stable state below the fold");
            from = q.clone();
            let bb = Backbone::new(&obs, q.sim_box.volume());
            let f = PinnedFactor::new(&bb).expect("stable");
            let (lambda, _, _) = lowest_eigenvalue(&bb, &f, 2000, 1e-12);
            let b = analytic_moduli(&obs, q.sim_box.volume(), &ModuliParams::default()).bulk;
            rows.push((delta, lambda, b));
        }
        // From the nearest delta up.
        rows.reverse();
        // Least-squares slope of ln lambda against ln delta.
        let n = rows.len() as f64;
        let (sx, sy) = rows
            .iter()
            .fold((0.0, 0.0), |(a, b), r| (a + r.0.ln(), b + r.1.ln()));
        let (mx, my) = (sx / n, sy / n);
        let (sxy, sxx) = rows.iter().fold((0.0, 0.0), |(a, b), r| {
            (
                a + (r.0.ln() - mx) * (r.1.ln() - my),
                b + (r.0.ln() - mx).powi(2),
            )
        });
        let slope = sxy / sxx;
        let scaled: Vec<f64> = rows.iter().map(|r| r.2 * r.0.sqrt()).collect();
        eprintln!(
            "change {}: phi* {phi_star:.17} ({ulps:.1} ulps above the lower end), \
             lambda_min ~ delta^{slope:.3}; B sqrt(delta) {scaled:?}",
            c.change_index
        );
        assert!(
            (slope - 0.5).abs() <= 0.05,
            "change {}: exponent {slope}",
            c.change_index
        );
        assert!(
            scaled.iter().all(|s| *s < 0.0),
            "B < 0 below the fold: {scaled:?}"
        );
        // Tends to a constant (rows from the nearest delta up): the two
        // closest to the fold agree within 5 %; the next order is of
        // relative size (delta / (phi* - phi_max))^(1/2), so the farthest
        // differs from the nearest by at most 1.2 times that.
        let last = scaled.len() - 1;
        assert!(
            (scaled[1] / scaled[0] - 1.0).abs() <= 0.05,
            "change {}: B sqrt(delta) {scaled:?}",
            c.change_index
        );
        let next_order = 1.2 * (delta_max / to_max).sqrt();
        assert!(
            (scaled[last] / scaled[0] - 1.0).abs() <= next_order,
            "change {}: B sqrt(delta) {scaled:?}, next order {next_order}",
            c.change_index
        );
        // The refinement's lower end is at the fold, to a few ulps, or to
        // the resolution the force floor leaves there: near a fold the
        // lower end's affine compression stays force balanced within the
        // convergence floor (4 floors) over `resolution` ulps of phi (the
        // soft mode is too soft to show it), so states of the family there
        // are told apart only by rounding, and the same state written out
        // and read back (as here) or held in memory (as in the run) puts
        // the end of the stable family anywhere in that range (measured:
        // change 11 here, lambda_min 2e-11, resolution 128 ulps; the lower
        // end 111 ulps below this phi*, which from the recorded state
        // accepts states up to there).
        let resolution = floor_resolution(&p, &mut field);
        assert!(
            ulps <= 64f64.max(2.0 * resolution),
            "change {}: lower end {ulps} ulps below phi*, floor resolution {resolution} ulps",
            c.change_index
        );
        checked += 1;
    }
    eprintln!("{checked} folds checked");
    assert!(checked >= 2, "the test trajectory has folds");
}
