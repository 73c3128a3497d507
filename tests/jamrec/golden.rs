//! The golden recordings: `tests/data/golden-1.<minor>/` holds a recording of
//! format 1.<minor>, frozen from main before the format changed again (a 2D
//! N = 16 run with its contact changes, `--no-timings`), and the JSON Lines
//! copy the same run wrote beside it. Every later reader must read each MCAP
//! file to exactly the messages of its JSON copy, forever: fields added by
//! later minors read as their defaults, nothing is lost or reinterpreted.
//!
//! Both were made with (main at the commit that froze each):
//! `jamrec run --n 16 --seed 3 --p-min 1e-6 --p-max 1e-3 --per-decade 2 --no-timings
//!  --out tests/data/golden-1.<minor> --jsonl tests/data/golden-1.<minor>/d2-n16-a2000-s3.jsonl`
//! Format 1.0: main at commit a4d7230 (the reference protocol, the only one
//! then). Format 1.1: main at commit 3e82dfe (the Newton protocol, the
//! default since 1.1), frozen before 1.2 recorded the neighbour and moduli
//! settings. Format 1.2: main at commit 7b76657, frozen before 1.3 recorded
//! Newton's outcome, the NEWTON_FAILED status and whether each state is
//! converged. Format 1.3: main at commit 8643400, frozen before 1.4 recorded
//! the family samples (phase FAMILY, `family_samples` in the header).

use std::path::PathBuf;

use jamrec::msg;
use jamrec::protocol::{ProtocolMode, RunParams, params_from_header};
use jamrec::record::{Message, read_jsonl, read_recording};

use crate::common;

fn dir(minor: u32) -> PathBuf {
    common::data(&format!("golden-1.{minor}"))
}

/// Reads golden recording 1.`minor`, checks it against its JSON copy and
/// returns its header.
fn golden(minor: u32) -> msg::RunHeader {
    let d = dir(minor);
    let rec = read_recording(&d.join("d2-n16-a2000-s3.mcap")).expect("golden recording reads");
    assert!(rec.is_complete(), "damage: {:?}", rec.damage);
    assert_eq!(rec.newer_minor, None);
    let json = read_jsonl(d.join("d2-n16-a2000-s3.jsonl")).expect("golden JSON copy reads");
    assert_eq!(rec.messages.len(), json.len());
    for (k, (a, b)) in rec.messages.iter().zip(&json).enumerate() {
        assert_eq!(a, b, "message {k} differs");
    }
    let count = |f: fn(&Message) -> bool| rec.messages.iter().filter(|m| f(m)).count();
    assert!(count(|m| matches!(m, Message::State(_))) >= 5);
    assert!(count(|m| matches!(m, Message::Change(_))) >= 1);
    assert_eq!(count(|m| matches!(m, Message::End(_))), 1);
    let header = rec.header().expect("header").clone();
    let format = header.format.as_ref().expect("format version");
    assert_eq!((format.major, format.minor), (1, minor));
    header
}

#[test]
fn golden_recording_1_0_reads_to_the_frozen_messages() {
    let header = golden(0);
    // Format 1.0 has no protocol field: it reads as unspecified (= reference).
    assert_eq!(header.protocol, msg::Protocol::Unspecified as i32);
    let p = params_from_header(&header).expect("parameters");
    assert_eq!(p.protocol.mode, ProtocolMode::Reference);
}

#[test]
fn golden_recording_1_1_reads_to_the_frozen_messages_and_its_settings_as_then() {
    let header = golden(1);
    assert_eq!(header.protocol, msg::Protocol::Newton as i32);
    // 1.1 lacks the 1.2 settings: they read as the defaults 1.1 ran with.
    assert_eq!(header.neighbor_skin, 0.0);
    assert!(header.moduli.is_none());
    let p = params_from_header(&header).expect("parameters");
    let d = RunParams::new(2, 16, 2.0, 3);
    assert_eq!(p.protocol.mode, ProtocolMode::Newton);
    assert_eq!(
        (p.neighbors, p.moduli, p.newton),
        (d.neighbors, d.moduli, d.newton)
    );
}

#[test]
fn golden_recording_1_2_reads_to_the_frozen_messages_without_the_1_3_fields() {
    let header = golden(2);
    assert_eq!(header.protocol, msg::Protocol::Newton as i32);
    // 1.2 recorded its settings.
    assert!(header.neighbor_skin > 0.0 && header.moduli.is_some());
    let p = params_from_header(&header).expect("parameters");
    assert_eq!(p.protocol.mode, ProtocolMode::Newton);
    // The 1.3 fields read as their defaults: Newton's outcome "not tried",
    // converged false (older files cannot say), no counts at the end.
    let rec = read_recording(&dir(2).join("d2-n16-a2000-s3.mcap")).expect("reads");
    for m in &rec.messages {
        match m {
            Message::State(s) => {
                assert_eq!(s.newton_outcome, msg::NewtonOutcome::NotTried as i32);
                assert!(!s.converged);
            }
            Message::Step(s) => {
                assert_eq!(s.newton_outcome, msg::NewtonOutcome::NotTried as i32);
                assert_ne!(
                    s.minimizer_status,
                    msg::MinimizerStatus::NewtonFailed as i32
                );
            }
            Message::End(e) => assert_eq!((e.n_newton_failed, e.n_unconverged_states), (0, 0)),
            _ => {}
        }
    }
}

#[test]
fn golden_recording_1_3_reads_to_the_frozen_messages_without_family_samples() {
    let header = golden(3);
    assert_eq!(header.protocol, msg::Protocol::Newton as i32);
    // 1.3 has no family samples: none read, the header's count and range
    // read as the defaults 1.3 ran with.
    let p = params_from_header(&header).expect("parameters");
    let d = RunParams::new(2, 16, 2.0, 3);
    assert_eq!(
        (p.protocol.family_samples, p.protocol.family_min_decades),
        (0, d.protocol.family_min_decades)
    );
    let rec = read_recording(&dir(3).join("d2-n16-a2000-s3.mcap")).expect("reads");
    assert!(rec.messages.iter().all(|m| !matches!(m,
        Message::State(s) if s.phase == msg::Phase::Family as i32)));
}

/// Format 1.3 on a fresh run of the golden parameters: every recorded state
/// says whether it is converged and how its Newton solve ended, and the run
/// end's counts equal the counts over the messages, made here.
#[test]
fn format_1_3_records_newton_outcomes_and_counts_them_at_the_end() {
    let mut p = RunParams::new(2, 16, 2.0, 3);
    p.protocol.pressure_min = 1e-6;
    p.protocol.pressure_max = 1e-3;
    p.protocol.per_decade = 2;
    let mut memory = jamrec::record::MemorySink::new();
    jamrec::protocol::run_trajectory::<2>(&p, &mut memory).expect("run");
    let m = memory.messages();
    let (mut states, mut unconverged, mut failed) = (0u64, 0u64, 0u64);
    let mut check = |s: &msg::PackingState| {
        states += 1;
        let newton = s.minimizer_status == msg::MinimizerStatus::Newton as i32;
        let unjammed = s.minimizer_status == msg::MinimizerStatus::Unjammed as i32;
        // The recorded force ratio, recomputed here from the recorded
        // positions: the net forces of the run's potential on the
        // non-rattlers from the backbone's contacts, over the recorded mean
        // contact force. A balanced state's net forces are rounding noise,
        // which depends on the order of summation (here pairs in index
        // order, there the neighbour list's): they agree within one floor.
        if s.mean_contact_force > 0.0 {
            let ratio = backbone_force_ratio(s, 2.0);
            assert!(
                (ratio - s.max_force_ratio).abs() <= 1e-6 * s.max_force_ratio + s.force_floor_ratio,
                "state {}: recomputed {ratio} vs recorded {}",
                s.state_index,
                s.max_force_ratio
            );
        }
        // Rattlers carry no force: every overlap of a recorded rattler with
        // any particle, found here by brute force over all pairs, is at
        // most 4 eps_mach L (the rounding of a coordinate), and the
        // recorded largest overlap says the same.
        let overlap = rattler_overlap(s);
        assert!(
            overlap <= 4.0,
            "state {}: a rattler overlaps by {overlap} eps L",
            s.state_index
        );
        assert!(
            (overlap - s.rattler_overlap).abs() <= 0.5,
            "state {}: recomputed {overlap} vs recorded {}",
            s.state_index,
            s.rattler_overlap
        );
        // Converged exactly when the backbone's force balance is within 4
        // floors (from those ratios) or it is unjammed; Newton's outcome
        // agrees with its status.
        let balanced = s.max_force_ratio <= 4.0 * s.force_floor_ratio
            || s.max_force_ratio.is_nan()
            || s.force_floor_ratio.is_nan();
        let capped = s.minimizer_status == msg::MinimizerStatus::IterationCap as i32;
        assert_eq!(
            s.converged,
            unjammed || (balanced && !capped),
            "state {}",
            s.state_index
        );
        if newton {
            assert!(
                s.converged,
                "a Newton state is converged: {}",
                s.state_index
            );
            assert_eq!(s.newton_outcome, msg::NewtonOutcome::Converged as i32);
        }
        if s.minimizer_status == msg::MinimizerStatus::NewtonFailed as i32 {
            assert!(
                ![0, 1].contains(&s.newton_outcome),
                "state {}",
                s.state_index
            );
        }
        if !s.converged {
            unconverged += 1;
        }
    };
    for msg in m {
        match msg {
            Message::State(s) => check(s),
            Message::Change(c) => {
                for s in [&c.lower, &c.upper].into_iter().flatten() {
                    check(s);
                }
            }
            Message::Step(s) if s.minimizer_status == msg::MinimizerStatus::NewtonFailed as i32 => {
                assert_ne!(s.newton_outcome, msg::NewtonOutcome::Converged as i32);
                assert_ne!(s.newton_outcome, msg::NewtonOutcome::NotTried as i32);
                failed += 1;
            }
            _ => {}
        }
    }
    let end = m
        .iter()
        .find_map(|x| match x {
            Message::End(e) => Some(e),
            _ => None,
        })
        .expect("run end");
    assert!(states >= 5);
    assert_eq!(
        (end.n_unconverged_states, end.n_newton_failed),
        (unconverged, failed)
    );
    let warnings = end.status == msg::RunStatus::CompletedWithWarnings as i32;
    assert_eq!(warnings, !end.message.is_empty(), "{}", end.message);
    if unconverged > 0 {
        assert!(end.message.contains("not converged"), "{}", end.message);
    }
    let header = m
        .iter()
        .find_map(|x| match x {
            Message::Header(h) => Some(h),
            _ => None,
        })
        .expect("header");
    // Written with the current format (1.4 added the family samples).
    let f = header.format.as_ref().expect("format");
    assert_eq!((f.major, f.minor), (1, 4));
}

/// The Lees-Edwards minimum image `x_i - x_j` of a recorded 2D state (the
/// recordings' strain is 0 here, but keep it general).
fn separation(s: &msg::PackingState, i: usize, j: usize) -> (f64, f64) {
    let l = s.box_len;
    let mut dy = s.positions[2 * i + 1] - s.positions[2 * j + 1];
    let ny = (dy / l).round();
    dy -= ny * l;
    let mut dx = s.positions[2 * i] - s.positions[2 * j] - ny * s.strain * l;
    dx -= (dx / l).round() * l;
    (dx, dy)
}

/// The largest overlap `sigma_ij - r` of a recorded rattler with any other
/// particle of a 2D state, in units of `eps_mach L`, by brute force over all
/// pairs with the minimum image (0 without rattler contacts).
fn rattler_overlap(s: &msg::PackingState) -> f64 {
    let (l, n) = (s.box_len, s.diameters.len());
    let mut worst = 0.0f64;
    for &k in &s.rattlers {
        let k = k as usize;
        for j in (0..n).filter(|&j| j != k) {
            let (dx, dy) = separation(s, k, j);
            let sigma = 0.5 * (s.diameters[k] + s.diameters[j]);
            let r = dx.hypot(dy);
            if r < sigma {
                worst = worst.max((sigma - r) / (f64::EPSILON * l));
            }
        }
    }
    worst
}

/// `max_i |F_i| / <|f_ij|>` over the non-rattlers of a recorded 2D state,
/// the net forces from the backbone's own contacts (pairs of non-rattlers of
/// the recorded rattler set), found here by brute force over all pairs with
/// the potential `U = (1/alpha)(1 - r/sigma)^alpha`, over the recorded mean
/// contact force.
fn backbone_force_ratio(s: &msg::PackingState, alpha: f64) -> f64 {
    let n = s.diameters.len();
    let rattler = |k: usize| s.rattlers.binary_search(&(k as u32)).is_ok();
    let mut f = vec![[0.0f64; 2]; n];
    for i in 0..n {
        for j in i + 1..n {
            if rattler(i) || rattler(j) {
                continue;
            }
            let (dx, dy) = separation(s, i, j);
            let sigma = 0.5 * (s.diameters[i] + s.diameters[j]);
            let r = dx.hypot(dy);
            if r < sigma {
                // |U'| = (1 - r/sigma)^(alpha-1) / sigma, along r_ij on i.
                let mag = (1.0 - r / sigma).powf(alpha - 1.0) / sigma;
                let (fx, fy) = (mag * dx / r, mag * dy / r);
                f[i][0] += fx;
                f[i][1] += fy;
                f[j][0] -= fx;
                f[j][1] -= fy;
            }
        }
    }
    (0..n)
        .filter(|&i| !rattler(i))
        .map(|i| f[i][0].hypot(f[i][1]))
        .fold(0.0, f64::max)
        / s.mean_contact_force
}

/// The golden parameters on the default ladder (`jamrec run --n 16 --seed
/// 3`): the run end's factorizations are the sum of those its messages
/// carry (ladder and refinement steps, moduli and soft spots, the change
/// ends' moduli and the pressure searches), counted here, and fewer than
/// the 250 of issue 18's target (128 here with the reference's onset
/// search, 166 before it, 333 before chord Newton, 773 before the events
/// issue).
#[test]
fn the_golden_run_counts_every_factorization_and_takes_fewer_than_250() {
    let p = RunParams::new(2, 16, 2.0, 3);
    let mut memory = jamrec::record::MemorySink::new();
    jamrec::protocol::run_trajectory::<2>(&p, &mut memory).expect("run");
    let mut counted = 0u64;
    let mut end = None;
    for m in memory.messages() {
        match m {
            Message::Step(s) => counted += u64::from(s.factorizations),
            Message::Moduli(md) => counted += u64::from(md.factorizations),
            Message::Change(c) => {
                counted += u64::from(c.pressure_max_factorizations)
                    + u64::from(c.landing_factorizations)
                    + [&c.lower_moduli, &c.upper_moduli]
                        .into_iter()
                        .flatten()
                        .map(|m| u64::from(m.factorizations))
                        .sum::<u64>();
            }
            Message::End(e) => end = Some(e.clone()),
            _ => {}
        }
    }
    let end = end.expect("run end");
    assert_eq!(end.factorizations, counted);
    assert!(
        end.factorizations < 250,
        "{} factorizations",
        end.factorizations
    );
}
