//! The replay analyses on constructed message streams with known families and
//! changes (a point change, a jump change, a rattler joining), the exact
//! decomposition identity, ensemble statistics, and live == replay on a real
//! recording.

use jamrec::analysis::{ChangeKind, analyze, classify, families, grid, mean_se};
use jamrec::msg;
use jamrec::protocol::{RunParams, run_trajectory};
use jamrec::record::{FanOut, McapOptions, McapSink, MemorySink, Message, Sink, read_recording};

use crate::common::Tee;

fn header() -> msg::RunHeader {
    msg::RunHeader {
        run_id: "test".into(),
        dim: 2,
        n: 4,
        alpha: 2.0,
        format: Some(msg::format_version()),
        ..Default::default()
    }
}

/// A ladder state with a given network and moduli.
fn state(k: u64, p: f64, net: &[(u32, u32)], g: f64, excess: i32) -> [Message; 2] {
    [
        Message::State(msg::PackingState {
            state_index: k,
            phase: msg::Phase::Ladder as i32,
            target_index: k as u32,
            pressure_target: p,
            pressure: p * (1.0 + 1e-8),
            contact_i: net.iter().map(|x| x.0).collect(),
            contact_j: net.iter().map(|x| x.1).collect(),
            n_contacts: net.len() as u32,
            excess_contacts: excess,
            ..Default::default()
        }),
        Message::Moduli(msg::Moduli {
            state_index: k,
            phase: msg::Phase::Ladder as i32,
            g,
            g_affine: g + 1.0,
            g_nonaffine: 1.0,
            ..Default::default()
        }),
    ]
}

/// A bracketed change whose displacement history follows `disp(width)`.
#[allow(
    clippy::too_many_arguments,
    reason = "a test fixture: each call reads as one row of the change's numbers"
)]
fn change(
    index: u64,
    from: u64,
    p: f64,
    disp: impl Fn(f64) -> f64,
    g_lo: f64,
    g_hi: f64,
    added: usize,
    removed: usize,
    rattlers_left: usize,
) -> Message {
    let widths: Vec<f64> = (0..10).map(|k| 0.2 / 2f64.powi(k)).collect();
    let d: Vec<f64> = widths.iter().map(|&w| disp(w)).collect();
    // One event: N_c - N_c^0 goes up by one across every constructed change.
    let end = |pressure: f64, target: f64, excess: i32| msg::PackingState {
        pressure,
        pressure_target: target,
        excess_contacts: excess,
        ..Default::default()
    };
    let g = |g: f64| msg::Moduli {
        g,
        ..Default::default()
    };
    Message::Change(msg::ContactChange {
        change_index: index,
        from_state_index: from,
        to_state_index: from + 1,
        lower: Some(end(p, p, 0)),
        upper: Some(end(p * (1.0 + widths[9]), p * 1.0002, 1)),
        lower_moduli: Some(g(g_lo)),
        upper_moduli: Some(g(g_hi)),
        added_i: vec![0; added],
        // A rattler (particle 3) joins with its own contacts.
        added_j: vec![if rattlers_left > 0 { 3 } else { 1 }; added],
        removed_i: vec![0; removed],
        removed_j: vec![2; removed],
        rattlers_left: vec![3; rattlers_left],
        relative_width: widths[9],
        bisection_steps: 10,
        max_nonaffine_displacement: d[9],
        max_displacement: d[9],
        history_rel_width: widths,
        history_max_displacement: d,
        ..Default::default()
    })
}

#[test]
fn point_jump_and_rattler_changes_are_classified_by_continuity() {
    // A single contact closing: displacement ~ 0.3 * width.
    let point = classify(
        match &change(0, 0, 1e-6, |w| 0.3 * w, 0.1, 0.2, 1, 0, 0) {
            Message::Change(c) => c,
            _ => unreachable!(),
        },
        &header(),
    );
    assert_eq!(point.kind, ChangeKind::Point);
    assert!((point.slope - 1.0).abs() < 1e-9, "slope {}", point.slope);
    assert!((point.delta_g - 0.1).abs() < 1e-15);
    // An instability: a finite rearrangement whatever the width; one contact
    // added and one removed, so the count alone would not tell.
    let jump = classify(
        match &change(1, 1, 1e-5, |_| 0.08, 0.2, 0.05, 1, 1, 0) {
            Message::Change(c) => c,
            _ => unreachable!(),
        },
        &header(),
    );
    assert_eq!(jump.kind, ChangeKind::Jump);
    assert!(jump.slope.abs() < 1e-9);
    // A rattler joining the backbone: three contacts added at once, and the
    // positions still continuous (displacement ~ width^0.9).
    let rattler = classify(
        match &change(2, 2, 1e-4, |w| 0.05 * w.powf(0.9), 0.05, 0.06, 3, 0, 1) {
            Message::Change(c) => c,
            _ => unreachable!(),
        },
        &header(),
    );
    assert_eq!(rattler.kind, ChangeKind::Point);
    assert_eq!((rattler.added, rattler.rattlers_left), (3, 1));
    // A slow drift below the slope threshold is a jump.
    let slow = classify(
        match &change(3, 3, 1e-3, |w| 1e-3 * w.powf(0.2), 0.0, 0.0, 1, 0, 0) {
            Message::Change(c) => c,
            _ => unreachable!(),
        },
        &header(),
    );
    assert_eq!(slow.kind, ChangeKind::Jump);
}

/// `c` with the networks `lo` and `up` on its lower and upper ends.
fn with_networks(mut c: Message, lo: &[(u32, u32)], up: &[(u32, u32)]) -> Message {
    if let Message::Change(c) = &mut c {
        for (end, net) in [(&mut c.lower, lo), (&mut c.upper, up)] {
            let s = end.as_mut().expect("an end");
            s.contact_i = net.iter().map(|x| x.0).collect();
            s.contact_j = net.iter().map(|x| x.1).collect();
            s.n_contacts = net.len() as u32;
        }
    }
    c
}

fn stream() -> Vec<Message> {
    let a = [(0, 1), (0, 2), (1, 2)];
    let b = [(0, 1), (0, 2), (1, 2), (2, 3)];
    let c = [(0, 1), (1, 2), (1, 3), (2, 3)];
    let mut v = vec![Message::Header(header())];
    v.extend(state(0, 1e-6, &a, 0.10, 0));
    v.extend(state(1, 2e-6, &a, 0.08, 0));
    v.extend(state(2, 4e-6, &b, 0.30, 1));
    v.push(with_networks(
        change(0, 1, 3e-6, |w| 0.3 * w, 0.07, 0.31, 1, 0, 0),
        &a,
        &b,
    ));
    v.extend(state(3, 8e-6, &b, 0.28, 1));
    v.extend(state(4, 1.6e-5, &c, 0.20, 1));
    v.push(with_networks(
        change(1, 3, 1.2e-5, |_| 0.05, 0.27, 0.21, 1, 1, 0),
        &b,
        &c,
    ));
    v.push(Message::End(msg::RunEnd::default()));
    v
}

#[test]
fn families_changes_and_the_exact_decomposition_of_a_constructed_stream() {
    let a = analyze(&stream(), true).expect("analysis");
    let f = families(&a.trajectory);
    // Ladder states 2, 2, 1; each change's lower end closes a family, its
    // upper end opens the next.
    assert_eq!(
        f.iter().map(|f| f.states.len()).collect::<Vec<_>>(),
        vec![2, 2, 1]
    );
    assert_eq!(f.iter().map(|f| f.len()).collect::<Vec<_>>(), vec![3, 4, 2]);
    assert_eq!(
        f.iter()
            .map(|f| (f.opened_by, f.closed_by))
            .collect::<Vec<_>>(),
        vec![(None, Some(0)), (Some(0), Some(1)), (Some(1), None)]
    );
    assert_eq!(
        f.iter().map(|f| f.number).collect::<Vec<_>>(),
        vec![1, 2, 3]
    );
    assert!(f[0].is_isostatic() && !f[1].is_isostatic());
    assert_eq!(
        a.changes.iter().map(|c| c.kind).collect::<Vec<_>>(),
        vec![ChangeKind::Point, ChangeKind::Jump]
    );
    // G_r: sum of DeltaG below each state; G = G_f + G_r exactly.
    let g_r: Vec<f64> = a.decomposed.iter().map(|d| d.g_r).collect();
    let dg0 = 0.31 - 0.07;
    let dg1 = 0.21 - 0.27;
    assert_eq!(g_r, vec![0.0, 0.0, dg0, dg0, dg0 + dg1]);
    for d in &a.decomposed {
        // G_f = G - G_r, so the sum is G to rounding.
        assert!(
            (d.g_f + d.g_r - d.g).abs() <= 2.0 * f64::EPSILON * d.g.abs().max(d.g_r.abs()),
            "state {}",
            d.index
        );
    }
    // Excluding point changes leaves only the jump in G_r.
    let b = analyze(&stream(), false).expect("analysis");
    assert_eq!(b.decomposed[4].g_r, dg1);
    // The onset family stays positive: no P_-.
    assert_eq!(a.p_minus, None);
}

#[test]
fn p_minus_is_interpolated_in_log_pressure_and_ensembles_average_on_the_grid() {
    let net = [(0, 1), (0, 2), (1, 2)];
    let mut v = vec![Message::Header(header())];
    v.extend(state(0, 1e-6, &net, 0.02, 0));
    v.extend(state(1, 1e-5, &net, -0.02, 0));
    let a = analyze(&v, true).expect("analysis");
    let pm = a.p_minus.expect("turns negative");
    assert!(
        (pm / (1e-6f64 * 1e-5f64).sqrt() - 1.0).abs() < 1e-6,
        "P_- = {pm}"
    );
    let b = analyze(&stream(), true).expect("analysis");
    let g = grid(&[a.decomposed.clone(), b.decomposed.clone()]);
    let at = |t: f64| g.iter().find(|x| x.target == t).expect("target");
    assert_eq!(at(1e-6).g.n, 2);
    assert!((at(1e-6).g.mean - 0.06).abs() < 1e-15);
    assert!((at(1e-6).g.se - mean_se(&[0.02, 0.10]).se).abs() < 1e-15);
    assert_eq!(at(1e-6).frac_negative, 0.0);
    assert_eq!(at(1e-5).frac_negative, 1.0);
    assert_eq!(at(1.6e-5).g.n, 1);
}

#[test]
fn the_live_analysis_equals_the_replayed_one() {
    let dir = jamrec::scratch::tempdir().expect("tempdir");
    let mut p = RunParams::new(2, 16, 2.0, 2);
    p.protocol.pressure_min = 1e-6;
    p.protocol.pressure_max = 1e-2;
    p.protocol.per_decade = 3;
    let path = dir.path().join("run.mcap");
    let mut fan =
        FanOut::new().with(McapSink::create(&path, false, McapOptions::default()).expect("mcap"));
    let mut memory = MemorySink::new();
    run_trajectory::<2>(&p, &mut Tee(&mut fan, &mut memory)).expect("run");
    fan.finish().expect("finish");
    let live = analyze(memory.messages(), true).expect("live");
    let replay = analyze(&read_recording(&path).expect("read").messages, true).expect("replay");
    let j = |a: &jamrec::analysis::RunAnalysis| {
        serde_json::to_string(&(&a.families, &a.changes, &a.decomposed, a.p_minus)).expect("json")
    };
    assert_eq!(j(&live), j(&replay));
    assert!(
        !live.changes.is_empty(),
        "the run has contact changes to compare"
    );
    for d in &live.decomposed {
        assert!((d.g_f + d.g_r - d.g).abs() <= 2.0 * f64::EPSILON * d.g.abs().max(d.g_r.abs()));
    }
}

/// Regression (issue 18): in the Newton protocol every change after the
/// first of an interval starts from the previous change's upper end, which
/// carries the interval's upper target; the replay used to call all of them
/// jumps. On the default run (2D N = 32, alpha 2, seed 1), whose ladder
/// interval 48 -> 49 holds five changes, every change that the protocol's
/// own numbers show continuous (its recorded non-affine displacement below
/// 1e-9 sigma_s, its relative width in P below 1e-9, one contact formed or
/// opened by its label) must come out a point change, and every change the
/// protocol flagged as an instability with a finite displacement a jump.
#[test]
fn changes_after_the_first_of_an_interval_keep_their_kind() {
    let p = RunParams::new(2, 32, 2.0, 1);
    let mut memory = MemorySink::new();
    run_trajectory::<2>(&p, &mut memory).expect("run");
    let a = analyze(memory.messages(), true).expect("analysis");
    let raw = &a.trajectory.changes;
    let mut per_interval = std::collections::BTreeMap::<(u64, u64), usize>::new();
    for c in raw {
        *per_interval
            .entry((c.from_state_index, c.to_state_index))
            .or_default() += 1;
    }
    let busiest = per_interval.values().copied().max().unwrap_or(0);
    assert!(
        busiest >= 3,
        "an interval with at least three changes: {per_interval:?}"
    );
    let (mut continuous, mut later_in_interval, mut jumps) = (0, 0, 0);
    let mut seen = std::collections::BTreeSet::new();
    for (c, k) in raw.iter().zip(&a.changes) {
        let first = seen.insert((c.from_state_index, c.to_state_index));
        let one_contact = c.added_i.len() + c.removed_i.len() == 1
            && c.rattlers_left.is_empty()
            && c.rattlers_entered.is_empty();
        let label = msg::ChangeEvent::try_from(c.event).ok();
        if one_contact
            && matches!(
                label,
                Some(msg::ChangeEvent::ContactFormed | msg::ChangeEvent::ContactOpened)
            )
            && c.max_nonaffine_displacement < 1e-9
            && c.relative_width.abs() < 1e-9
        {
            assert_eq!(
                k.kind,
                ChangeKind::Point,
                "change {}: {k:?}",
                c.change_index
            );
            continuous += 1;
            if !first {
                later_in_interval += 1;
            }
        }
        if label == Some(msg::ChangeEvent::Instability) && c.max_nonaffine_displacement > 1e-6 {
            assert_eq!(k.kind, ChangeKind::Jump, "change {}: {k:?}", c.change_index);
            jumps += 1;
        }
    }
    assert!(
        continuous >= 10 && later_in_interval >= 5 && jumps >= 1,
        "{continuous} {later_in_interval} {jumps}"
    );
}

/// The protocol's mechanical cause of each change (format 1.3) against the
/// replay's own judgements, on real trajectories (2D N = 32 alpha 2 seeds 1
/// and 2, alpha 5/2 seed 4; default protocol): a collapse is exactly a change
/// whose upper end is unjammed and a re-jamming one whose lower end is; a
/// continuation is never a jump by the replay's continuity rule; a fold has
/// its lower end past its family's pressure maximum (B < 0); every change of
/// a Newton run has a cause.
#[test]
fn recorded_mechanical_causes_agree_with_the_replays_evidence() {
    let mut jumps = 0;
    for (alpha, seed) in [(2.0, 1u64), (2.0, 2), (2.5, 4)] {
        let params = RunParams::new(2, 32, alpha, seed);
        let mut sink = MemorySink::new();
        run_trajectory::<2>(&params, &mut sink).expect("run");
        let msgs = sink.into_messages();
        let header = msgs
            .iter()
            .find_map(|m| match m {
                Message::Header(h) => Some(h.clone()),
                _ => None,
            })
            .expect("header");
        for c in msgs.iter().filter_map(|m| match m {
            Message::Change(c) => Some(c),
            _ => None,
        }) {
            let k = classify(c, &header);
            let unjammed = |s: &Option<msg::PackingState>| {
                s.as_ref()
                    .is_none_or(|s| s.pressure == 0.0 || s.contact_i.is_empty())
            };
            let what = format!("alpha {alpha} seed {seed} change {}", c.change_index);
            assert_ne!(k.cause, "unspecified", "{what}");
            assert_eq!(
                k.cause == "rejamming",
                unjammed(&c.lower),
                "{what}: {}",
                k.cause
            );
            assert_eq!(
                k.cause == "collapse",
                !unjammed(&c.lower) && unjammed(&c.upper),
                "{what}: {}",
                k.cause
            );
            if k.cause == "continuous" {
                assert_ne!(k.kind, ChangeKind::Jump, "{what}");
            }
            if k.cause == "fold" {
                let b = c.lower_moduli.as_ref().expect("moduli").bulk;
                assert!(b < 0.0, "{what}: B = {b}");
            }
            jumps += usize::from(k.kind == ChangeKind::Jump);
        }
    }
    assert!(jumps >= 5, "{jumps} jumps: the test needs some");
}
