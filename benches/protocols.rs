//! The Newton protocol against the reference protocol, side by side on the
//! same trajectories: cost and equivalence.
//!
//! ```text
//! cargo bench --bench protocols -- [--dim 2] [--n 32,128] [--alpha 2,2.5] [--seeds 4] [--p-max 1e-2] [--per-decade 10]
//! ```
//!
//! For every (d, N, alpha, seed) both protocols run the same ladder (the
//! defaults of `jamrec run`, bracketing on) into memory; reported per
//! protocol: wall time, force evaluations (FIRE iterations plus Newton's
//! force calls) and Hessian factorizations per accepted state; and for the
//! pair, up to the first change of either that is not a point change (a
//! jump or a rattler contact) or the first window miss (after it the
//! minimum reached may depend on the path): the ladder states whose
//! networks agree, whether the changes have the same pairs, and whether
//! every exact P* lies inside the reference bracket, and whether the
//! positions agree (the Newton state followed along its family to the
//! reference state's phi, mean displacement removed, within
//! max(1e-9 sigma_s, 10x the reference state's own residual M^+ F)); then how many ladder
//! networks agree over the whole trajectory, the point and other changes of
//! each, and their ensemble means with standard errors.

use std::time::Instant;

use jamrec::elastic::{
    NewtonParams, follow_family, project_out_translations, residual_displacement,
};
use jamrec::energy::{ForceField, Observables, PowerLaw};
use jamrec::msg;
use jamrec::protocol::{ProtocolMode, RunParams, packing_from_state, run_trajectory};
use jamrec::record::{MemorySink, Message};
use jamrec::space::{NeighborParams, Packing, Vector};

/// Largest backbone norm of `v` after removing its mean over the backbone.
fn max_backbone_norm<const D: usize>(mut v: Vec<Vector<D>>, rattler: &[bool]) -> f64 {
    project_out_translations(&mut v, rattler);
    v.iter()
        .zip(rattler)
        .filter(|(_, r)| !**r)
        .map(|(x, _)| x.norm())
        .fold(0.0, f64::max)
}

/// The Newton state `newton` followed along its family (predictor: the
/// affine step plus the tangent's non-affine part; corrector: Newton's
/// method on its network) to the reference state's phi, against the
/// reference state: the largest backbone deviation of the positions with the
/// mean displacement removed, and the tolerance max(1e-9 sigma_s, 10 |M^+ F|)
/// with `M^+ F` the reference state's own residual (its distance from its
/// exact minimum, the pinned-Hessian solve of its net forces). `None` when
/// the family cannot be followed (no factorizable Hessian, Newton fails).
fn positions_agree<const D: usize>(
    reference: &msg::PackingState,
    newton: &msg::PackingState,
    alpha: f64,
) -> Option<(f64, f64)> {
    let potential = PowerLaw::new(alpha)?;
    let r: Packing<D> = packing_from_state(reference);
    let p: Packing<D> = packing_from_state(newton);
    let mut field = ForceField::new(potential, p.max_diameter(), NeighborParams::default());
    let q = follow_family(&p, &mut field, r.phi(), &NewtonParams::default())?;
    let obs = Observables::measure(&q, &mut field);
    // The reference state's own residual M^+ F: its distance from its
    // exact minimum.
    let obs_r = Observables::measure(&r, &mut field);
    let residual = max_backbone_norm(residual_displacement(&r, &mut field)?, &obs_r.rattler);
    let rattler: Vec<bool> = obs_r
        .rattler
        .iter()
        .zip(&obs.rattler)
        .map(|(a, b)| *a || *b)
        .collect();
    let diff: Vec<Vector<D>> = r
        .positions
        .iter()
        .zip(&q.positions)
        .map(|(a, b)| r.sim_box.min_image(*a - *b))
        .collect();
    Some((
        max_backbone_norm(diff, &rattler),
        (10.0 * residual).max(1e-9),
    ))
}

struct Outcome {
    secs: f64,
    states: usize,
    end: msg::RunEnd,
    ladder: Vec<(Vec<u32>, Vec<u32>, bool)>,
    /// The ladder states themselves (positions, for the comparison).
    states_msgs: Vec<msg::PackingState>,
    changes: Vec<msg::ContactChange>,
    /// G of the ladder states, in ladder order.
    g: Vec<f64>,
}

fn run<const D: usize>(params: &RunParams) -> Outcome {
    let mut sink = MemorySink::new();
    let t0 = Instant::now();
    run_trajectory::<D>(params, &mut sink).expect("trajectory runs");
    let secs = t0.elapsed().as_secs_f64();
    let msgs = sink.into_messages();
    let mut ladder = Vec::new();
    let mut states_msgs = Vec::new();
    let mut changes = Vec::new();
    let mut g = Vec::new();
    let mut end = None;
    for m in msgs {
        match m {
            Message::State(s) if s.phase == msg::Phase::Ladder as i32 => {
                ladder.push((s.contact_i.clone(), s.contact_j.clone(), s.window_missed));
                states_msgs.push(s);
            }
            Message::Change(c) => changes.push(c),
            Message::Moduli(m) if m.phase == msg::Phase::Ladder as i32 => g.push(m.g),
            Message::End(e) => end = Some(e),
            _ => {}
        }
    }
    Outcome {
        secs,
        states: ladder.len(),
        end: end.expect("run end"),
        ladder,
        states_msgs,
        changes,
        g,
    }
}

/// A point change: exactly one contact formed or opened, no rattler joined
/// or left the backbone. Anything else is a jump or a rattler contact, after
/// which the minimum reached can depend on the path.
fn is_point(c: &msg::ContactChange) -> bool {
    c.added_i.len() + c.removed_i.len() == 1
        && c.rattlers_entered.is_empty()
        && c.rattlers_left.is_empty()
}

fn pairs(c: &msg::ContactChange) -> (Vec<(u32, u32)>, Vec<(u32, u32)>) {
    let z = |a: &[u32], b: &[u32]| a.iter().copied().zip(b.iter().copied()).collect();
    (z(&c.added_i, &c.added_j), z(&c.removed_i, &c.removed_j))
}

fn arg(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|k| args.get(k + 1).cloned())
        .unwrap_or_else(|| default.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dim: usize = arg(&args, "--dim", "2").parse().expect("--dim");
    let sizes: Vec<usize> = arg(&args, "--n", "32,128")
        .split(',')
        .map(|s| s.parse().expect("--n"))
        .collect();
    let alphas: Vec<f64> = arg(&args, "--alpha", "2,2.5")
        .split(',')
        .map(|s| s.parse().expect("--alpha"))
        .collect();
    let seeds: u64 = arg(&args, "--seeds", "4").parse().expect("--seeds");
    let p_max: f64 = arg(&args, "--p-max", "1e-2").parse().expect("--p-max");
    let per_decade: u32 = arg(&args, "--per-decade", "10")
        .parse()
        .expect("--per-decade");
    println!(
        "| d | N | alpha | seed | ref s | newton s | speed-up | ref evals/state | newton evals/state | newton fact/state | networks agree before the first jump | positions agree (worst deviation / tolerance) | same changes (how many) | P* inside | networks agree, all states | ref point/all changes | newton point/all changes |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut tot = [0.0f64; 2];
    let mut totals = Vec::new();
    // Per target index of one (N, alpha) group: G of every trajectory,
    // reference and Newton.
    let mut gs: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    let mut targets = Vec::new();
    let mut g_tables = Vec::new();
    for &n in &sizes {
        for &alpha in &alphas {
            gs.clear();
            for seed in 1..=seeds {
                let mut p = RunParams::new(dim, n, alpha, seed);
                p.protocol.pressure_max = p_max;
                p.protocol.per_decade = per_decade;
                p.no_timings = true;
                let mut r = p.clone();
                r.protocol.mode = ProtocolMode::Reference;
                p.protocol.mode = ProtocolMode::Newton;
                let (a, b) = if dim == 2 {
                    (run::<2>(&r), run::<2>(&p))
                } else {
                    (run::<3>(&r), run::<3>(&p))
                };
                tot[0] += a.secs;
                tot[1] += b.secs;
                // Up to the first change of either that is not a point change
                // (a jump or a rattler contact), or the first window miss.
                let first = |o: &Outcome| o.changes.iter().position(|c| !is_point(c));
                let horizon_changes = first(&a)
                    .unwrap_or(a.changes.len())
                    .min(first(&b).unwrap_or(b.changes.len()));
                let from_state = |o: &Outcome| {
                    o.changes
                        .get(horizon_changes)
                        .map_or(usize::MAX, |c| c.from_state_index as usize)
                };
                let by_miss = |o: &Outcome| o.ladder.iter().position(|s| s.2).unwrap_or(usize::MAX);
                let horizon = from_state(&a)
                    .min(from_state(&b))
                    .min(by_miss(&a))
                    .min(by_miss(&b))
                    .min(a.states.min(b.states).saturating_sub(1));
                let before_jump = (0..=horizon)
                    .filter(|&k| a.ladder[k].0 == b.ladder[k].0 && a.ladder[k].1 == b.ladder[k].1)
                    .count();
                // Positions of the agreeing states before the first jump.
                let mut pos_ok = 0usize;
                let mut pos_n = 0usize;
                let mut worst = 0.0f64;
                for k in 0..=horizon {
                    if a.ladder[k].0 != b.ladder[k].0 || a.ladder[k].1 != b.ladder[k].1 {
                        continue;
                    }
                    let (sa, sb) = (&a.states_msgs[k], &b.states_msgs[k]);
                    let cmp = if dim == 2 {
                        positions_agree::<2>(sa, sb, alpha)
                    } else {
                        positions_agree::<3>(sa, sb, alpha)
                    };
                    pos_n += 1;
                    if let Some((dev, tol)) = cmp {
                        pos_ok += usize::from(dev <= tol);
                        worst = worst.max(dev / tol);
                    } else {
                        worst = f64::INFINITY;
                    }
                }
                let all_states = a.states.min(b.states);
                let overall = (0..all_states)
                    .filter(|&k| a.ladder[k].0 == b.ladder[k].0 && a.ladder[k].1 == b.ladder[k].1)
                    .count();
                let ca: Vec<_> = a.changes.iter().take(horizon_changes).collect();
                let cb: Vec<_> = b.changes.iter().take(horizon_changes).collect();
                let same_changes = ca.iter().zip(&cb).all(|(x, y)| pairs(x) == pairs(y));
                // Every exact P* (the Newton lower end) inside the reference
                // bracket [lower, upper], to P's rounding.
                let inside = ca.iter().zip(&cb).all(|(x, y)| {
                    let (lo, hi) = (
                        x.lower.as_ref().map_or(0.0, |s| s.pressure),
                        x.upper.as_ref().map_or(0.0, |s| s.pressure),
                    );
                    let star = y.pressure_star;
                    star >= lo * (1.0 - 1e-9) && star <= hi * (1.0 + 1e-9)
                });
                let points = |o: &Outcome| o.changes.iter().filter(|c| is_point(c)).count();
                totals.push((a.changes.len(), points(&a), b.changes.len(), points(&b)));
                if gs.len() < a.g.len().min(b.g.len()) {
                    gs.resize(a.g.len().min(b.g.len()), (Vec::new(), Vec::new()));
                }
                for (k, slot) in gs.iter_mut().enumerate() {
                    if let (Some(x), Some(y)) = (a.g.get(k), b.g.get(k)) {
                        slot.0.push(*x);
                        slot.1.push(*y);
                    }
                }
                targets = p.protocol.targets();
                let per = |o: &Outcome, v: u64| v as f64 / o.states.max(1) as f64;
                println!(
                    "| {dim} | {n} | {alpha} | {seed} | {:.2} | {:.2} | {:.1}x | {:.0} | {:.0} | {:.1} | {before_jump}/{} | {pos_ok}/{pos_n} ({worst:.2}) | {} ({}) | {} | {overall}/{all_states} | {}/{} | {}/{} |",
                    a.secs,
                    b.secs,
                    a.secs / b.secs,
                    per(&a, a.end.force_evaluations.max(a.end.fire_iterations)),
                    per(&b, b.end.force_evaluations),
                    per(&b, b.end.factorizations),
                    horizon + 1,
                    if same_changes { "yes" } else { "no" },
                    horizon_changes,
                    if inside { "yes" } else { "no" },
                    points(&a),
                    a.changes.len(),
                    points(&b),
                    b.changes.len(),
                );
            }
            g_tables.push((n, alpha, targets.clone(), gs.clone()));
        }
    }
    println!(
        "\ntotal wall time: reference {:.1} s, newton {:.1} s, speed-up {:.1}x",
        tot[0],
        tot[1],
        tot[0] / tot[1]
    );
    // Ensemble statistics of the changes: mean and standard error per
    // trajectory of the point and the other changes.
    let stat = |f: &dyn Fn(&(usize, usize, usize, usize)) -> f64| {
        let n = totals.len() as f64;
        let m = totals.iter().map(f).sum::<f64>() / n;
        let v = totals.iter().map(|t| (f(t) - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        (m, (v / n).sqrt())
    };
    let (rp, rps) = stat(&|t| t.1 as f64);
    let (rj, rjs) = stat(&|t| (t.0 - t.1) as f64);
    let (np, nps) = stat(&|t| t.3 as f64);
    let (nj, njs) = stat(&|t| (t.2 - t.3) as f64);
    let mean_se = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        (m, (var / n).sqrt())
    };
    println!(
        "\n| N | alpha | P_t | mean G reference | mean G newton | difference / combined s.e. |"
    );
    println!("|---|---|---|---|---|---|");
    for (n, alpha, targets, gs) in &g_tables {
        for (k, (r, nw)) in gs.iter().enumerate().step_by(5) {
            let ((mr, sr), (mn, sn)) = (mean_se(r), mean_se(nw));
            let z = (mn - mr) / (sr * sr + sn * sn).sqrt().max(f64::MIN_POSITIVE);
            println!(
                "| {n} | {alpha} | {:.2e} | {mr:.5e} +- {sr:.1e} | {mn:.5e} +- {sn:.1e} | {z:.2} |",
                targets.get(k).copied().unwrap_or(f64::NAN)
            );
        }
    }
    println!(
        "changes per trajectory: reference {rp:.2} +- {rps:.2} point, {rj:.2} +- {rjs:.2} other; \
         newton {np:.2} +- {nps:.2} point, {nj:.2} +- {njs:.2} other"
    );
}
