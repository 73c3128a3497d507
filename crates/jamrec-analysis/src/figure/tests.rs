//! What each panel plots, from trajectories built by hand: every series is
//! checked against values computed here independently (the family's law
//! `A P^e - B P`, the master curve, means over the runs), not against the
//! code's own intermediate results.

use std::path::Path;

use super::*;
use crate::{
    ChangeKind, ClassifiedChange, KindRule, ProtocolLabel, StatePoint, Trajectory,
    analyze_ensemble, decompose, families, fit_families, msg, p_minus,
};

const ALPHA: f64 = 2.5;
const B: f64 = 3.0;

/// `e = (alpha-2)/(alpha-1)`.
fn e() -> f64 {
    (ALPHA - 2.0) / (ALPHA - 1.0)
}

/// The targets, half a decade apart from 1e-6.
fn targets(n: usize) -> Vec<f64> {
    (0..n).map(|k| 1e-6 * 10f64.powf(0.5 * k as f64)).collect()
}

/// A run whose first `n_iso` states are an isostatic family exactly on
/// `G = a P^e - B P` (with `G_a = 2 G`, so `G_n = G`), followed by
/// `n_extra` states of a family with one excess contact, the change between
/// them a point change with `DeltaG = 0.01`.
fn run(a: f64, n_iso: usize, n_extra: usize) -> RunAnalysis {
    let ps = targets(n_iso + n_extra);
    let states = ps
        .iter()
        .enumerate()
        .map(|(k, &p)| {
            let extra = k >= n_iso;
            let g = a * p.powf(e()) - B * p + if extra { 0.01 } else { 0.0 };
            StatePoint {
                index: k as u64,
                target: p,
                pressure: p,
                phi: 0.84,
                n_contacts: 30 + u32::from(extra),
                excess_contacts: i32::from(extra),
                n_rattlers: 0,
                network: if extra {
                    vec![(0, 1), (1, 2)]
                } else {
                    vec![(0, 1)]
                },
                g,
                g_affine: 2.0 * g,
                g_nonaffine: g,
                bulk: 1.0,
                lambda_min: f64::NAN,
                window_missed: false,
            }
        })
        .collect();
    let trajectory = Trajectory {
        header: msg::RunHeader {
            run_id: format!("a{a}"),
            alpha: ALPHA,
            dim: 2,
            n: 16,
            ..Default::default()
        },
        states,
        changes: Vec::new(),
        samples: Vec::new(),
        complete: true,
    };
    let changes: Vec<ClassifiedChange> = if n_extra > 0 {
        vec![ClassifiedChange {
            change_index: 0,
            from_state: n_iso as u64 - 1,
            to_state: n_iso as u64,
            kind: ChangeKind::Point,
            rule: KindRule::Slope,
            protocol_label: ProtocolLabel::None,
            pressure_lower: ps[n_iso - 1] * 1.5,
            pressure_upper: ps[n_iso - 1] * 1.5001,
            relative_width: 1e-4,
            phi_width: 2e-5,
            added: 1,
            removed: 0,
            rattlers_left: 0,
            rattlers_entered: 0,
            max_displacement: 1e-6,
            slope: 1.0,
            continuity_pressure: f64::NAN,
            continuity_positions: f64::NAN,
            continuity_velocity: f64::NAN,
            delta_g: 0.01,
            delta_g_lower_end: 0.01,
            g_before: 0.0,
            g_after: 0.01,
            delta_g_at_pressure_max: false,
            delta_g_at_landing: false,
            unvisited_above: false,
            delta_g_carried: false,
            delta_g_from: 0,
            delta_g_fit: 0.01,
            delta_g_fit_sides: 0,
            pressure_before: ps[n_iso - 1] * 1.5,
            lower_past_pressure_max: false,
            upper_before_pressure_min: false,
            cause: "continuous",
            fold_distance: f64::NAN,
            lower_marginal: false,
            excess_before: 0,
            interval_truncated: false,
            bracket_step_cap: false,
            excess_after: 1,
        }]
    } else {
        Vec::new()
    };
    let fams = families(&trajectory);
    RunAnalysis {
        fits: fit_families(&trajectory, &fams),
        decomposed: decompose(&trajectory, &changes, true),
        p_minus: p_minus(&trajectory, &fams),
        families: fams,
        changes,
        trajectory,
    }
}

/// The figures of `runs`.
fn specs(runs: &[RunAnalysis]) -> Vec<Spec> {
    let inputs: Vec<FigureRun<'_>> = runs
        .iter()
        .map(|analysis| FigureRun {
            analysis,
            path: Path::new("x.mcap"),
            snapshot: None,
        })
        .collect();
    figures(&inputs, &analyze_ensemble(runs))
}

fn named<'a>(specs: &'a [Spec], name: &str) -> &'a Spec {
    specs
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no figure {name}"))
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-300)
}

#[test]
fn no_runs_give_no_figures() {
    assert!(specs(&[]).is_empty());
}

/// Figure 1 plots each onset family's states and, dashed, its fit, which
/// for states exactly on the law is the law itself.
#[test]
fn g_of_p_shows_the_states_and_the_law_they_follow() {
    let runs = [run(0.8, 6, 2), run(0.9, 6, 2)];
    let s = specs(&runs);
    let fig = named(&s, "g_vs_p_isostatic");
    assert_eq!(fig.panels.len(), 1);
    let series = &fig.panels[0].series;
    assert_eq!(series.len(), 4, "data and fit of each run");
    for (k, a) in [0.8, 0.9].into_iter().enumerate() {
        let data = &series[2 * k];
        let ps = targets(6);
        assert_eq!(data.pts.len(), 6);
        for (&(p, g), &q) in data.pts.iter().zip(&ps) {
            assert_eq!(p, q);
            assert!(close(g, a * p.powf(e()) - B * p, 1e-12));
        }
        let fit = &series[2 * k + 1];
        assert_eq!(fit.style, Style::Dashed { width: 2 });
        assert_eq!(fit.pts.len(), 60);
        assert!(close(fit.pts[0].0, ps[0], 1e-12) && close(fit.pts[59].0, ps[5], 1e-12));
        for &(p, g) in &fit.pts {
            assert!(close(g, a * p.powf(e()) - B * p, 1e-7), "{p} {g}");
        }
    }
    assert!(fig.caption.contains("of 2 trajectories") && fig.caption.contains("(2 fits"));
}

/// A 2-state onset family is drawn but not fitted, in the figure as in the
/// tables (one rule: `MIN_FIT_STATES`).
#[test]
fn a_two_state_family_is_drawn_without_a_fit() {
    let runs = [run(0.8, 2, 3)];
    assert!(runs[0].fits[0].g.is_none());
    assert!(runs[0].fits[1].g.is_some());
    let s = specs(&runs);
    let fig = named(&s, "g_vs_p_isostatic");
    let series = &fig.panels[0].series;
    assert_eq!(series.len(), 1);
    assert_eq!(series[0].pts.len(), 2);
    assert!(fig.caption.contains("(0 fits"));
    assert!(s.iter().all(|f| f.name != "a_b_distributions"));
}

/// Figure 2 histograms one `A` and one `B` per run: bar heights add up to
/// the runs, and each value lies in a bar of its run's colour.
#[test]
fn coefficient_histograms_count_each_run_once() {
    let a = [0.8, 0.85, 0.9, 1.0];
    let runs: Vec<_> = a.iter().map(|&a| run(a, 5, 0)).collect();
    let s = specs(&runs);
    let fig = named(&s, "a_b_distributions");
    assert_eq!(fig.panels.len(), 2);
    let (pa, pb) = (&fig.panels[0], &fig.panels[1]);
    assert!(pa.title.starts_with("A,") && pb.title.starts_with("B,"));
    for (panel, values) in [(pa, a.to_vec()), (pb, vec![B; 4])] {
        assert_eq!(panel.hists.len(), 1, "one group");
        let bars = &panel.hists[0].bars;
        assert_eq!(bars.iter().map(|b| b.2).sum::<f64>(), 4.0);
        for v in values {
            assert!(
                bars.iter()
                    .any(|&(lo, hi, _)| lo - 1e-9 <= v && v <= hi + 1e-9),
                "{v} in {bars:?}"
            );
        }
    }
}

/// Figure 3: a family exactly on its law collapses onto the master curve
/// `x^(-h) - x^h`, `h = 1/(2(alpha-1))`.
#[test]
fn exact_families_lie_on_the_master_curve() {
    let runs = [run(0.8, 6, 0), run(1.2, 6, 0)];
    let s = specs(&runs);
    let fig = named(&s, "collapse");
    let series = &fig.panels[0].series;
    let h = 0.5 / (ALPHA - 1.0);
    let data: Vec<_> = series
        .iter()
        .filter(|s| s.style != Style::Dashed { width: 3 })
        .collect();
    assert_eq!(data.len(), 2);
    for s in data {
        assert_eq!(s.pts.len(), 6);
        for &(x, y) in &s.pts {
            assert!(close(y, x.powf(-h) - x.powf(h), 1e-6), "{x} {y}");
        }
    }
    let master = series.last().expect("master curve");
    for &(x, y) in &master.pts {
        assert!(close(y, x.powf(-h) - x.powf(h), 1e-12));
    }
}

/// Figure 3b: onset families exactly on their law lie on the paper's law
/// `x^e - x` (filled markers); a family bent away from its law (its last
/// two states at half their `G`) is drawn open and counted off, and each
/// group's legend gives the rms of `ln(G/G_0)` of the ensemble analysis.
#[test]
fn the_master_curve_shows_the_onset_families_on_the_papers_law() {
    let mut bent = run(1.0, 8, 0);
    for s in bent.trajectory.states.iter_mut().skip(6) {
        s.g *= 0.5;
    }
    bent.fits = fit_families(&bent.trajectory, &bent.families);
    let runs = [run(0.8, 6, 0), run(1.2, 6, 0), bent];
    let s = specs(&runs);
    let fig = named(&s, "master_curve");
    assert_eq!(fig.panels.len(), 1);
    let series = &fig.panels[0].series;
    assert_eq!(series.len(), 3, "on the law, off it, the law");
    let filled = |s: &Series| matches!(s.style, Style::Points { filled: true, .. });
    let (on, off, law) = (&series[0], &series[1], &series[2]);
    assert!(filled(on) && !filled(off));
    assert_eq!((on.pts.len(), off.pts.len()), (12, 8));
    for &(x, y) in &on.pts {
        assert!(close(y, x.powf(e()) - x, 1e-6), "{x} {y}");
    }
    assert_eq!(law.style, Style::Dashed { width: 3 });
    for &(x, y) in &law.pts {
        assert!(close(y, x.powf(e()) - x, 1e-12));
    }
    let ensemble = analyze_ensemble(&runs);
    let rms = ensemble.groups[0].collapse_rms.expect("rms").estimate;
    assert!(rms > 0.1, "{rms}");
    let label = on.label.as_deref().expect("label");
    assert!(label.contains("1 of 3 off"), "{label}");
    assert!(
        label.contains(&format!("rms {}", text::short(rms))),
        "{label}"
    );
    assert!(
        fig.caption.contains("3 families, 20 states"),
        "{}",
        fig.caption
    );
}

/// Figure 4 places each change at `(P*, DeltaG)`; figure 5 shows `G`,
/// `G_f` and `G_r` with `G_r` the sum of the jumps below `P`.
#[test]
fn changes_are_placed_at_their_pressure_and_jump() {
    let runs = [run(0.8, 4, 3)];
    let s = specs(&runs);
    let fig = named(&s, "delta_g_changes");
    let pts = &fig.panels[0].series[0].pts;
    let c = &runs[0].changes[0];
    assert_eq!(pts, &vec![(c.pressure_lower, 0.01)]);
    let fig = named(&s, "decomposition");
    let series = &fig.panels[0].series;
    let g_r = &series[1].pts;
    let ps = targets(7);
    for (k, &(p, v)) in g_r.iter().enumerate() {
        assert_eq!(p, ps[k]);
        assert_eq!(v, if k >= 4 { 0.01 } else { 0.0 }, "state {k}");
    }
    assert_eq!(fig.panels[0].shapes.len(), 1, "one change line");
}

/// Figures 6 and 7 plot the group means over the runs at each target, with
/// the standard error computed here.
#[test]
fn ensemble_means_and_errors_are_the_runs_means() {
    let a = [0.8, 0.9, 1.3];
    let runs: Vec<_> = a.iter().map(|&a| run(a, 6, 0)).collect();
    let s = specs(&runs);
    let fig = named(&s, "ensemble_g");
    let g = fig.panels[0]
        .series
        .iter()
        .find(|s| s.label.as_deref() == Some("⟨G⟩"))
        .expect("<G>");
    let err = g.err.as_ref().expect("error bars");
    for ((&(p, m), &(lo, hi)), &q) in g.pts.iter().zip(err).zip(&targets(6)) {
        let v: Vec<f64> = a.iter().map(|&a| a * q.powf(e()) - B * q).collect();
        let mean = v.iter().sum::<f64>() / 3.0;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 2.0;
        let se = (var / 3.0).sqrt();
        assert_eq!(p, q);
        assert!(close(m, mean, 1e-12));
        assert!(close(hi - m, se, 1e-9) && close(m - lo, se, 1e-9));
    }
    let fig = named(&s, "ensemble_pnorm");
    let pts = &fig.panels[0].series[0].pts;
    assert_eq!(pts.len(), 6);
    assert_eq!(pts, &g.pts);
}
