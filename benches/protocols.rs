//! The Newton protocol against the reference protocol, side by side on the
//! same trajectories: cost and equivalence.
//!
//! ```text
//! cargo bench --bench protocols -- [--dim 2] [--n 32,128] [--alpha 2,2.5] [--seeds 4] [--first-seed 1] [--p-max 1e-2] [--per-decade 10] [--records FILE] [--reference-dir DIR]
//! cargo bench --bench protocols -- --combine FILE,FILE,...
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

use std::path::Path;
use std::time::Instant;

use jamrec::elastic::{
    NewtonParams, follow_family, project_out_translations, residual_displacement,
};
use jamrec::energy::{ForceField, Observables, PowerLaw};
use jamrec::msg;
use jamrec::protocol::{ProtocolMode, RunParams, packing_from_state, run_trajectory};
use jamrec::record::{McapOptions, McapSink, MemorySink, Message, Sink, read_recording};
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
/// exact minimum, the pinned-Hessian solve of its net forces); then, for
/// the report of a miss, that residual and the followed Newton state's
/// own. `None`
/// when the family cannot be followed (no factorizable Hessian, Newton
/// fails).
fn positions_agree<const D: usize>(
    reference: &msg::PackingState,
    newton: &msg::PackingState,
    alpha: f64,
) -> Option<(f64, f64, f64, f64)> {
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
    let own = max_backbone_norm(residual_displacement(&q, &mut field)?, &obs.rattler);
    Some((
        max_backbone_norm(diff, &rattler),
        (10.0 * residual).max(1e-9),
        residual,
        own,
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

/// The messages of one trajectory, run into memory, and its wall time.
fn timed<const D: usize>(params: &RunParams) -> (Vec<Message>, f64) {
    let mut sink = MemorySink::new();
    let t0 = Instant::now();
    run_trajectory::<D>(params, &mut sink).expect("trajectory runs");
    (sink.into_messages(), t0.elapsed().as_secs_f64())
}

fn run<const D: usize>(params: &RunParams) -> Outcome {
    let (msgs, secs) = timed::<D>(params);
    outcome(msgs, secs)
}

/// The reference trajectory of `params`, from `dir` when it holds it (a
/// complete `.mcap` written by an earlier run of this bench, with its wall
/// time beside it in `.secs`), else run and stored there. The reference
/// protocol is deterministic, so a change to the Newton protocol can be
/// compared again without rerunning it; the speed-up is then taken across
/// two runs (the row's `ref_cached` says so).
fn reference<const D: usize>(params: &RunParams, dir: Option<&Path>) -> (Outcome, bool) {
    let Some(dir) = dir else {
        return (run::<D>(params), false);
    };
    let pr = &params.protocol;
    let name = format!(
        "d{D}-n{}-a{}-s{}-pmax{:e}-k{}",
        params.n, params.alpha, params.seed, pr.pressure_max, pr.per_decade
    );
    let path = dir.join(format!("{name}.mcap"));
    let secs_path = dir.join(format!("{name}.secs"));
    if let (Ok(rec), Ok(secs)) = (read_recording(&path), std::fs::read_to_string(&secs_path))
        && rec.is_complete()
    {
        let secs: f64 = secs
            .trim()
            .parse()
            .expect("a .secs file holds the wall time");
        return (outcome(rec.messages, secs), true);
    }
    let (msgs, secs) = timed::<D>(params);
    std::fs::create_dir_all(dir).expect("--reference-dir: creatable");
    let options = McapOptions {
        flush_secs: None,
        wall_clock: false,
        ..McapOptions::default()
    };
    let mut mcap = McapSink::create(&path, true, options).expect("--reference-dir: writable");
    for m in &msgs {
        mcap.emit(m).expect("reference recording written");
    }
    mcap.finish().expect("reference recording finished");
    std::fs::write(&secs_path, format!("{secs}\n")).expect("reference wall time written");
    (outcome(msgs, secs), false)
}

fn outcome(msgs: Vec<Message>, secs: f64) -> Outcome {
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

/// A point change: exactly one contact formed or opened at a gap or force
/// root (not an instability), no rattler joined or left the backbone.
/// Anything else is a jump or a rattler contact, after which the minimum
/// reached can depend on the path.
fn is_point(c: &msg::ContactChange) -> bool {
    c.added_i.len() + c.removed_i.len() == 1
        && c.rattlers_entered.is_empty()
        && c.rattlers_left.is_empty()
        && c.event != msg::ChangeEvent::Instability as i32
}

/// Changes per triggering event: unspecified (the reference protocol before
/// format 1.1), contact formed, contact opened, instability, rearrangement.
fn by_event(changes: &[msg::ContactChange]) -> [usize; 5] {
    let mut k = [0; 5];
    for c in changes {
        k[(c.event.clamp(0, 4)) as usize] += 1;
    }
    k
}

/// Contact pairs `(i, j)`.
type Pairs = Vec<(u32, u32)>;

fn pairs(c: &msg::ContactChange) -> (Pairs, Pairs) {
    let z = |a: &[u32], b: &[u32]| a.iter().copied().zip(b.iter().copied()).collect();
    (z(&c.added_i, &c.added_j), z(&c.removed_i, &c.removed_j))
}

fn arg(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|k| args.get(k + 1).cloned())
        .unwrap_or_else(|| default.to_string())
}

/// One trajectory run by both protocols: what the table row prints and what
/// the ensemble statistics need. Written as one JSON line per trajectory with
/// `--records FILE`, read back with `--combine`.
#[derive(serde::Serialize, serde::Deserialize)]
struct Row {
    dim: usize,
    n: usize,
    alpha: f64,
    seed: u64,
    ref_secs: f64,
    newton_secs: f64,
    /// The reference trajectory was read from `--reference-dir` (its wall
    /// time is from the run that stored it), not run beside the Newton one.
    #[serde(default)]
    ref_cached: bool,
    ref_evals_per_state: f64,
    newton_evals_per_state: f64,
    newton_factorizations_per_state: f64,
    /// Ladder states up to the first jump (or window miss) whose networks agree.
    before_jump: usize,
    horizon_states: usize,
    positions_ok: usize,
    positions_compared: usize,
    /// Worst position deviation / tolerance (infinite when a family could
    /// not be followed).
    positions_worst: f64,
    same_changes: bool,
    horizon_changes: usize,
    p_star_inside: bool,
    /// Of those changes, how many have P* below the reference bracket's
    /// pressures because P(phi) peaked inside it (the exact lower end has
    /// B < 0, a fold ahead): there the event is checked in phi, which is
    /// monotone, instead of P.
    #[serde(default)]
    p_star_past_peak: usize,
    networks_agree_all: usize,
    states_compared: usize,
    ref_points: usize,
    ref_changes: usize,
    newton_points: usize,
    newton_changes: usize,
    /// Changes per event (see `by_event`), reference and Newton.
    #[serde(default)]
    ref_events: [usize; 5],
    #[serde(default)]
    newton_events: [usize; 5],
    targets: Vec<f64>,
    g_ref: Vec<f64>,
    g_newton: Vec<f64>,
}

impl Row {
    /// Agreement up to the first jump: every state's network, every
    /// position, the change pairs and P* inside the reference bracket.
    fn agrees(&self) -> bool {
        self.before_jump == self.horizon_states
            && self.positions_ok == self.positions_compared
            && self.same_changes
            && self.p_star_inside
    }

    fn print(&self) {
        let worst = if self.positions_worst.is_finite() {
            format!("{:.2}", self.positions_worst)
        } else {
            "not followed".to_string()
        };
        println!(
            "| {} | {} | {} | {} | {:.2} | {:.2} | {:.1}x | {:.0} | {:.0} | {:.1} | {}/{} | {}/{} ({worst}) | {} ({}) | {} | {}/{} | {}/{} | {}/{} |",
            self.dim,
            self.n,
            self.alpha,
            self.seed,
            self.ref_secs,
            self.newton_secs,
            self.ref_secs / self.newton_secs,
            self.ref_evals_per_state,
            self.newton_evals_per_state,
            self.newton_factorizations_per_state,
            self.before_jump,
            self.horizon_states,
            self.positions_ok,
            self.positions_compared,
            if self.same_changes { "yes" } else { "no" },
            self.horizon_changes,
            match (self.p_star_inside, self.p_star_past_peak) {
                (false, _) => "no".to_string(),
                (true, 0) => "yes".to_string(),
                (true, k) => format!("yes ({k} in phi: P peaked)"),
            },
            self.networks_agree_all,
            self.states_compared,
            self.ref_points,
            self.ref_changes,
            self.newton_points,
            self.newton_changes,
        );
    }
}

fn print_header() {
    println!(
        "| d | N | alpha | seed | ref s | newton s | speed-up | ref evals/state | newton evals/state | newton fact/state | networks agree before the first jump | positions agree (worst deviation / tolerance) | same changes (how many) | P* inside | networks agree, all states | ref point/all changes | newton point/all changes |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
}

/// Both protocols on one trajectory, compared.
fn compare(
    dim: usize,
    n: usize,
    alpha: f64,
    seed: u64,
    p_max: f64,
    per_decade: u32,
    reference_dir: Option<&Path>,
) -> Row {
    let mut p = RunParams::new(dim, n, alpha, seed);
    p.protocol.pressure_max = p_max;
    p.protocol.per_decade = per_decade;
    p.no_timings = true;
    let mut r = p.clone();
    r.protocol.mode = ProtocolMode::Reference;
    p.protocol.mode = ProtocolMode::Newton;
    let ((a, cached), b) = if dim == 2 {
        (reference::<2>(&r, reference_dir), run::<2>(&p))
    } else {
        (reference::<3>(&r, reference_dir), run::<3>(&p))
    };
    // Up to the first change of either that is not a point change (a jump
    // or a rattler contact), or the first window miss.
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
    let same_net = |k: usize| a.ladder[k].0 == b.ladder[k].0 && a.ladder[k].1 == b.ladder[k].1;
    let before_jump = (0..=horizon).filter(|&k| same_net(k)).count();
    // Positions of the agreeing states before the first jump.
    let mut positions_ok = 0usize;
    let mut positions_compared = 0usize;
    let mut positions_worst = 0.0f64;
    for k in (0..=horizon).filter(|&k| same_net(k)) {
        let (sa, sb) = (&a.states_msgs[k], &b.states_msgs[k]);
        let cmp = if dim == 2 {
            positions_agree::<2>(sa, sb, alpha)
        } else {
            positions_agree::<3>(sa, sb, alpha)
        };
        positions_compared += 1;
        if let Some((dev, tol, residual, own)) = cmp {
            positions_ok += usize::from(dev <= tol);
            positions_worst = positions_worst.max(dev / tol);
            if dev > tol {
                eprintln!(
                    "positions miss: d {dim} N {n} alpha {alpha} seed {seed} state {k} (P \
                     {:.4e}): deviation {dev:.3e} > tolerance {tol:.3e} (reference residual \
                     {residual:.3e}, the followed Newton state's own {own:.3e}; lowest \
                     eigenvalue {:.3e})",
                    sa.pressure, sa.lambda_min
                );
            }
        } else {
            positions_worst = f64::INFINITY;
        }
    }
    let states_compared = a.states.min(b.states);
    let networks_agree_all = (0..states_compared).filter(|&k| same_net(k)).count();
    let ca = &a.changes[..horizon_changes.min(a.changes.len())];
    let cb = &b.changes[..horizon_changes.min(b.changes.len())];
    let same_changes = ca.len() == cb.len() && ca.iter().zip(cb).all(|(x, y)| pairs(x) == pairs(y));
    // Every exact P* (the Newton lower end) inside the reference bracket
    // [lower, upper], to P's rounding. Near a fold P(phi) peaks and falls
    // (B < 0) before the contact forms: the reference's bisection in P
    // brackets the peak, not the event, and the exact P* lies below its
    // lower end. There the event is checked in phi (monotone along the
    // protocol): phi* inside the reference's phi bracket, with the exact
    // lower end's B < 0 showing the peak.
    let mut p_star_past_peak = 0usize;
    let p_star_inside = ca.iter().zip(cb).all(|(x, y)| {
        let (lo, hi) = (x.lower.as_ref(), x.upper.as_ref());
        let at = |s: Option<&msg::PackingState>, f: fn(&msg::PackingState) -> f64| s.map_or(0.0, f);
        let (p_lo, p_hi) = (at(lo, |s| s.pressure), at(hi, |s| s.pressure));
        let star = y.pressure_star;
        if star >= p_lo * (1.0 - 1e-9) && star <= p_hi * (1.0 + 1e-9) {
            return true;
        }
        let (phi_lo, phi_hi) = (at(lo, |s| s.phi), at(hi, |s| s.phi));
        let phi_star = at(y.lower.as_ref(), |s| s.phi);
        let past_peak = y.lower_moduli.as_ref().is_some_and(|m| m.bulk < 0.0);
        let in_phi = phi_star >= phi_lo * (1.0 - 1e-14) && phi_star <= phi_hi * (1.0 + 1e-14);
        p_star_past_peak += usize::from(past_peak && in_phi);
        past_peak && in_phi
    });
    let points = |o: &Outcome| o.changes.iter().filter(|c| is_point(c)).count();
    let per = |o: &Outcome, v: u64| v as f64 / o.states.max(1) as f64;
    Row {
        dim,
        n,
        alpha,
        seed,
        ref_secs: a.secs,
        newton_secs: b.secs,
        ref_cached: cached,
        ref_evals_per_state: per(&a, a.end.force_evaluations.max(a.end.fire_iterations)),
        newton_evals_per_state: per(&b, b.end.force_evaluations),
        newton_factorizations_per_state: per(&b, b.end.factorizations),
        before_jump,
        horizon_states: horizon + 1,
        positions_ok,
        positions_compared,
        positions_worst,
        same_changes,
        horizon_changes,
        p_star_inside,
        p_star_past_peak,
        networks_agree_all,
        states_compared,
        ref_points: points(&a),
        ref_changes: a.changes.len(),
        newton_points: points(&b),
        newton_changes: b.changes.len(),
        ref_events: by_event(&a.changes),
        newton_events: by_event(&b.changes),
        targets: p.protocol.targets(),
        g_ref: a.g,
        g_newton: b.g,
    }
}

/// Mean and standard error of the mean.
fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, (var / n).sqrt())
}

/// The ensemble summary of the rows: wall time, agreement, the changes per
/// trajectory and mean G per target (every fifth), per (d, N, alpha) group.
fn summarize(rows: &[Row]) {
    let mut groups: Vec<(usize, usize, f64)> = Vec::new();
    for r in rows {
        if !groups.contains(&(r.dim, r.n, r.alpha)) {
            groups.push((r.dim, r.n, r.alpha));
        }
    }
    println!(
        "\n| d | N | alpha | trajectories | agree before the first jump | worst position / tolerance | networks agree, all states | reference s | Newton s | speed-up (total) | speed-up per trajectory | reference point changes | reference other | Newton point | Newton other |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut g_lines = Vec::new();
    let mut event_lines = Vec::new();
    for &(d, n, alpha) in &groups {
        let g: Vec<&Row> = rows
            .iter()
            .filter(|r| (r.dim, r.n, r.alpha) == (d, n, alpha))
            .collect();
        let (ref_s, new_s) = (
            g.iter().map(|r| r.ref_secs).sum::<f64>(),
            g.iter().map(|r| r.newton_secs).sum::<f64>(),
        );
        let speed: Vec<f64> = g.iter().map(|r| r.ref_secs / r.newton_secs).collect();
        let stat = |f: &dyn Fn(&Row) -> f64| mean_se(&g.iter().map(|r| f(r)).collect::<Vec<_>>());
        let (rp, rps) = stat(&|r| r.ref_points as f64);
        let (ro, ros) = stat(&|r| (r.ref_changes - r.ref_points) as f64);
        let (np, nps) = stat(&|r| r.newton_points as f64);
        let (no, nos) = stat(&|r| (r.newton_changes - r.newton_points) as f64);
        let disagree: Vec<u64> = g.iter().filter(|r| !r.agrees()).map(|r| r.seed).collect();
        println!(
            "| {d} | {n} | {alpha} | {} | {}/{}{} | {:.2} | {}/{} | {ref_s:.1} | {new_s:.1} | {:.1}x | {:.1}x to {:.1}x | {rp:.1} +- {rps:.1} | {ro:.1} +- {ros:.1} | {np:.1} +- {nps:.1} | {no:.1} +- {nos:.1} |",
            g.len(),
            g.len() - disagree.len(),
            g.len(),
            if disagree.is_empty() {
                String::new()
            } else {
                format!(" (not: seeds {disagree:?})")
            },
            g.iter().map(|r| r.positions_worst).fold(0.0, f64::max),
            g.iter().map(|r| r.networks_agree_all).sum::<usize>(),
            g.iter().map(|r| r.states_compared).sum::<usize>(),
            ref_s / new_s,
            speed.iter().copied().fold(f64::INFINITY, f64::min),
            speed.iter().copied().fold(0.0, f64::max),
        );
        // Changes per event and trajectory, both protocols.
        let ev = |f: &dyn Fn(&Row) -> [usize; 5]| -> String {
            (0..5)
                .map(|k| {
                    let (m, e) = stat(&|r| f(r)[k] as f64);
                    format!("{m:.1} +- {e:.1}")
                })
                .collect::<Vec<_>>()
                .join(" | ")
        };
        event_lines.push(format!(
            "| {d} | {n} | {alpha} | reference | {} |\n| {d} | {n} | {alpha} | Newton | {} |",
            ev(&|r| r.ref_events),
            ev(&|r| r.newton_events)
        ));
        // Mean G per target over the trajectories that reached it.
        let targets = &g[0].targets;
        for (k, t) in targets.iter().enumerate().step_by(5) {
            let r: Vec<f64> = g.iter().filter_map(|x| x.g_ref.get(k).copied()).collect();
            let nw: Vec<f64> = g
                .iter()
                .filter_map(|x| x.g_newton.get(k).copied())
                .collect();
            if r.is_empty() || nw.is_empty() {
                continue;
            }
            let ((mr, sr), (mn, sn)) = (mean_se(&r), mean_se(&nw));
            // No standard error from one trajectory (or equal ones): the
            // ratio is then undefined unless the means are equal.
            let se = (sr * sr + sn * sn).sqrt();
            let z = if se > 0.0 {
                format!("{:.2}", (mn - mr) / se)
            } else if mn == mr {
                "0.00".to_string()
            } else {
                "n/a (one trajectory)".to_string()
            };
            g_lines.push(format!(
                "| {d} | {n} | {alpha} | {t:.2e} | {mr:.5e} +- {sr:.1e} | {mn:.5e} +- {sn:.1e} | {z} |"
            ));
        }
    }
    let (ref_s, new_s) = (
        rows.iter().map(|r| r.ref_secs).sum::<f64>(),
        rows.iter().map(|r| r.newton_secs).sum::<f64>(),
    );
    println!(
        "\ntotal wall time: reference {ref_s:.1} s, newton {new_s:.1} s, speed-up {:.1}x",
        ref_s / new_s
    );
    println!(
        "\nchanges per trajectory by event:\n\n| d | N | alpha | protocol | unspecified | contact formed | contact opened | instability | rearrangement |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for l in event_lines {
        println!("{l}");
    }
    println!(
        "\n| d | N | alpha | P_t | mean G reference | mean G newton | difference / combined s.e. |"
    );
    println!("|---|---|---|---|---|---|---|");
    for l in g_lines {
        println!("{l}");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    // `--combine a.jsonl,b.jsonl`: the summary of records written earlier
    // (shards of one ensemble run on several cores or machines).
    if let Some(k) = args.iter().position(|a| a == "--combine") {
        let mut rows = Vec::new();
        for path in args.get(k + 1).expect("--combine FILES").split(',') {
            let text = std::fs::read_to_string(path).expect("--combine: readable records");
            for line in text.lines().filter(|l| !l.trim().is_empty()) {
                rows.push(serde_json::from_str::<Row>(line).expect("--combine: a record line"));
            }
        }
        print_header();
        for r in &rows {
            r.print();
        }
        summarize(&rows);
        return;
    }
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
    let first_seed: u64 = arg(&args, "--first-seed", "1")
        .parse()
        .expect("--first-seed");
    let p_max: f64 = arg(&args, "--p-max", "1e-2").parse().expect("--p-max");
    let per_decade: u32 = arg(&args, "--per-decade", "10")
        .parse()
        .expect("--per-decade");
    let reference_dir = args
        .iter()
        .position(|a| a == "--reference-dir")
        .and_then(|k| args.get(k + 1))
        .map(std::path::PathBuf::from);
    let mut records = args
        .iter()
        .position(|a| a == "--records")
        .and_then(|k| args.get(k + 1))
        .map(|path| {
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)
                .expect("--records: a writable file")
        });
    print_header();
    let mut rows = Vec::new();
    for &n in &sizes {
        for &alpha in &alphas {
            for seed in first_seed..first_seed + seeds {
                let row = compare(
                    dim,
                    n,
                    alpha,
                    seed,
                    p_max,
                    per_decade,
                    reference_dir.as_deref(),
                );
                row.print();
                if let Some(f) = records.as_mut() {
                    use std::io::Write;
                    let line = serde_json::to_string(&row).expect("a record serializes");
                    writeln!(f, "{line}").expect("--records: written");
                    f.flush().expect("--records: flushed");
                }
                rows.push(row);
            }
        }
    }
    summarize(&rows);
}
