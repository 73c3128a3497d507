//! Tables and JSON for each command.

use std::fmt::Write;

use anyhow::Context as _;
use jamrec::analysis::bootstrap::{BootstrapSettings, Interval};
use jamrec::analysis::claims::{ClaimsTable, RowKind, claims};
use jamrec::analysis::{
    ChangeKind, ClassifiedChange, Decomposed, EnsembleAnalysis, Family, FittedFamily, RunAnalysis,
    Trajectory, analyze_ensemble,
};
use serde_json::{Value, json};

use crate::load::{Inputs, Loaded, Skipped};

/// Which table command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableKind {
    Families,
    Changes,
    Decompose,
    Fit,
    Ensemble,
    Claims,
}

/// A result over all runs at once (the ensemble, the claims).
#[derive(Clone, Copy)]
enum Whole<'a> {
    Ensemble(&'a EnsembleAnalysis),
    Claims(&'a ClaimsTable),
}

/// What every command's JSON says of a run, beside the command's own fields.
#[derive(serde::Serialize)]
struct RunView<'a, T: serde::Serialize> {
    run_id: &'a str,
    path: String,
    complete: bool,
    damaged: bool,
    damage: Option<&'a str>,
    #[serde(flatten)]
    body: T,
}

impl<'a, T: serde::Serialize> RunView<'a, T> {
    fn of(r: &'a Loaded, body: T) -> Self {
        Self {
            run_id: &r.analysis.trajectory.header.run_id,
            path: r.path.display().to_string(),
            complete: r.complete,
            damaged: r.damaged,
            damage: r.damage.as_deref(),
            body,
        }
    }
}

/// A family in `families` (without its fits): its members are its ladder
/// states (`states` of them, at ladder indices `ladder_states`),
/// `change_ends` change ends (the upper end of change `opened_by`, the
/// lower end of change `closed_by`) and `samples` states sampled inside it
/// (`jamrec run --family-samples`).
#[derive(serde::Serialize)]
struct FamilyView {
    number: usize,
    members: usize,
    states: usize,
    change_ends: usize,
    samples: usize,
    ladder_states: Vec<u64>,
    first_state: u64,
    opened_by: Option<u64>,
    closed_by: Option<u64>,
    pressure_min: f64,
    pressure_max: f64,
    phi_min: f64,
    phi_max: f64,
    n_contacts: u32,
    excess_contacts: i32,
    isostatic: bool,
}

impl FamilyView {
    fn of(t: &Trajectory, f: &FittedFamily, fam: &Family) -> Self {
        Self {
            number: f.number,
            members: f.states + f.change_ends + f.samples,
            states: f.states,
            change_ends: f.change_ends,
            samples: f.samples,
            ladder_states: fam
                .states
                .iter()
                .filter_map(|&k| t.states.get(k))
                .map(|s| s.index)
                .collect(),
            first_state: f.first_state,
            opened_by: f.opened_by,
            closed_by: f.closed_by,
            pressure_min: f.pressure_min,
            pressure_max: f.pressure_max,
            phi_min: f.phi_min,
            phi_max: f.phi_max,
            n_contacts: f.n_contacts,
            excess_contacts: f.excess_contacts,
            isostatic: f.is_isostatic(),
        }
    }
}

/// A run's families, with how many hold no ladder state and how many of
/// their members are ladder states and change ends.
#[derive(serde::Serialize)]
struct Families {
    n_families: usize,
    n_without_ladder_states: usize,
    n_ladder_state_members: usize,
    n_change_end_members: usize,
    n_sample_members: usize,
    families: Vec<FamilyView>,
}

impl Families {
    fn of(a: &RunAnalysis) -> Self {
        let families: Vec<FamilyView> = a
            .fits
            .iter()
            .zip(&a.families)
            .map(|(f, fam)| FamilyView::of(&a.trajectory, f, fam))
            .collect();
        Self {
            n_families: families.len(),
            n_without_ladder_states: families.iter().filter(|f| f.states == 0).count(),
            n_ladder_state_members: families.iter().map(|f| f.states).sum(),
            n_change_end_members: families.iter().map(|f| f.change_ends).sum(),
            n_sample_members: families.iter().map(|f| f.samples).sum(),
            families,
        }
    }
}

#[derive(serde::Serialize)]
struct Changes<'a> {
    n_point: usize,
    n_jump: usize,
    n_degenerate: usize,
    n_unresolved: usize,
    changes: &'a [ClassifiedChange],
}

#[derive(serde::Serialize)]
struct Decomposition<'a> {
    states: &'a [Decomposed],
}

#[derive(serde::Serialize)]
struct Fits<'a> {
    alpha: f64,
    exponent: f64,
    families: &'a [FittedFamily],
}

fn run_label(r: &Loaded) -> String {
    let flag = if r.damaged {
        " (damaged)"
    } else if r.complete {
        ""
    } else {
        " (partial)"
    };
    format!(
        "{} {}{flag}",
        r.analysis.trajectory.header.run_id,
        r.path.display()
    )
}

/// The output of a command. Skipped files are listed after the runs: in
/// JSON as entries `{"path", "run_id": null, "skipped": reason}` of the
/// runs array (`ensemble`: a `skipped` array beside `groups`), in tables as
/// a `skipped` line each after a `damaged` line for each damaged run used.
pub fn render(which: TableKind, inputs: &Inputs, as_json: bool) -> anyhow::Result<String> {
    let ensemble =
        matches!(which, TableKind::Ensemble | TableKind::Claims).then(|| ensemble_of(inputs));
    let claims = (which == TableKind::Claims)
        .then(|| ensemble.as_ref().map(|e| claims_of(inputs, e)))
        .flatten();
    let whole = match (&claims, &ensemble) {
        (Some(c), _) => Some(Whole::Claims(c)),
        (_, Some(e)) => Some(Whole::Ensemble(e)),
        _ => None,
    };
    render_with(which, inputs, whole, as_json)
}

/// The claims table of the runs read, with their ensemble analysis.
fn claims_of(inputs: &Inputs, ensemble: &EnsembleAnalysis) -> ClaimsTable {
    claims(
        inputs.runs.iter().map(|r| &r.analysis),
        ensemble,
        &BootstrapSettings::default(),
    )
}

/// Run ids that more than one recording carries (the same seed, N and
/// alpha read twice: copies, or runs of two code versions), with their
/// counts.
fn duplicate_run_ids(inputs: &Inputs) -> Vec<(String, usize)> {
    let mut ids: std::collections::BTreeMap<&str, usize> = std::collections::BTreeMap::new();
    for r in &inputs.runs {
        *ids.entry(r.analysis.trajectory.header.run_id.as_str())
            .or_default() += 1;
    }
    ids.into_iter()
        .filter(|(_, n)| *n > 1)
        .map(|(id, n)| (id.to_string(), n))
        .collect()
}

/// The ensemble analysis of the runs read.
fn ensemble_of(inputs: &Inputs) -> EnsembleAnalysis {
    analyze_ensemble(inputs.runs.iter().map(|r| &r.analysis))
}

/// [`render`] with the ensemble analysis or the claims (`Some` for
/// [`TableKind::Ensemble`] and [`TableKind::Claims`]).
fn render_with(
    which: TableKind,
    inputs: &Inputs,
    whole: Option<Whole<'_>>,
    as_json: bool,
) -> anyhow::Result<String> {
    let runs = &inputs.runs;
    if as_json {
        let mut value = match whole {
            Some(Whole::Ensemble(e)) => to_value(e)?,
            Some(Whole::Claims(c)) => {
                let mut v = to_value(c)?;
                if let Value::Object(o) = &mut v {
                    o.insert(
                        "duplicate_run_ids".into(),
                        duplicate_run_ids(inputs)
                            .into_iter()
                            .map(|(id, n)| json!({"run_id": id, "recordings": n}))
                            .collect(),
                    );
                }
                v
            }
            None => Value::Array(
                runs.iter()
                    .map(|r| run_json(which, r))
                    .collect::<anyhow::Result<_>>()?,
            ),
        };
        list_skipped(&mut value, &inputs.skipped);
        return Ok(pretty_json(&value)? + "\n");
    }
    let mut text = match whole {
        Some(Whole::Ensemble(e)) => ensemble_table(e),
        Some(Whole::Claims(c)) => claims_table(c, &duplicate_run_ids(inputs)),
        None => table(which, runs),
    };
    for r in runs.iter().filter(|r| r.damaged) {
        let d = r.damage.as_deref().unwrap_or("");
        let _ = writeln!(text, "damaged {}: {d}", r.path.display());
    }
    for s in &inputs.skipped {
        let _ = writeln!(text, "skipped {}: {}", s.path.display(), s.reason);
    }
    Ok(text)
}

/// The JSON of one run for a per-run command.
fn run_json(which: TableKind, r: &Loaded) -> anyhow::Result<Value> {
    let a = &r.analysis;
    match which {
        TableKind::Families => to_value(&RunView::of(r, Families::of(a))),
        TableKind::Changes => {
            let (n_point, n_jump, n_degenerate, n_unresolved) = count_kinds(&a.changes);
            to_value(&RunView::of(
                r,
                Changes {
                    n_point,
                    n_jump,
                    n_degenerate,
                    n_unresolved,
                    changes: &a.changes,
                },
            ))
        }
        TableKind::Decompose => to_value(&RunView::of(
            r,
            Decomposition {
                states: &a.decomposed,
            },
        )),
        TableKind::Fit => {
            let alpha = a.trajectory.alpha();
            to_value(&RunView::of(
                r,
                Fits {
                    alpha,
                    exponent: (alpha - 2.0) / (alpha - 1.0),
                    families: &a.fits,
                },
            ))
        }
        TableKind::Ensemble | TableKind::Claims => {
            unreachable!("the ensemble and the claims are one value, not one per run")
        }
    }
}

/// Numbers of point, jump, degenerate and unresolved changes.
fn count_kinds(c: &[ClassifiedChange]) -> (usize, usize, usize, usize) {
    let n = |k: ChangeKind| c.iter().filter(|x| x.kind == k).count();
    (
        n(ChangeKind::Point),
        n(ChangeKind::Jump),
        n(ChangeKind::Degenerate),
        n(ChangeKind::Unresolved),
    )
}

/// A result as a JSON value (keys sorted; NaN and infinities as null).
fn to_value(v: &impl serde::Serialize) -> anyhow::Result<Value> {
    serde_json::to_value(v).context("cannot write the output as JSON")
}

/// `value` as pretty JSON; a failure is an error, not a `null` output.
fn pretty_json(value: &Value) -> anyhow::Result<String> {
    serde_json::to_string_pretty(value).context("cannot write the output as JSON")
}

/// Adds the skipped files to a command's JSON.
fn list_skipped(value: &mut Value, skipped: &[Skipped]) {
    let entry = |s: &Skipped| {
        json!({"path": s.path.display().to_string(), "run_id": null, "complete": false,
               "damaged": true, "skipped": s.reason})
    };
    match value {
        Value::Array(runs) => runs.extend(skipped.iter().map(entry)),
        Value::Object(o) => {
            o.insert(
                "skipped".into(),
                skipped
                    .iter()
                    .map(|s| json!({"path": s.path.display().to_string(), "reason": s.reason}))
                    .collect(),
            );
        }
        _ => {}
    }
}

/// A number in the tables: `1.2345e-4`, `-` when not finite.
fn fmt(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.4e}")
    } else {
        "-".into()
    }
}

/// A number with two significant digits (`1.2e5`), `-` when not finite.
fn short(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.1e}")
    } else {
        "-".into()
    }
}

/// [`fmt`] of an optional number.
fn fmt_opt(x: Option<f64>) -> String {
    x.map_or_else(|| "-".into(), fmt)
}

/// A number with `digits` decimals, `-` when not finite.
fn fixed(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".into()
    }
}

fn table(which: TableKind, runs: &[Loaded]) -> String {
    let mut o = String::new();
    match which {
        TableKind::Families => {
            for r in runs {
                let fs = Families::of(&r.analysis);
                let _ = writeln!(o, "{}", run_label(r));
                let _ = writeln!(
                    o,
                    "{} families ({} without a ladder state); members: {} ladder states, {} change ends, {} samples",
                    fs.n_families,
                    fs.n_without_ladder_states,
                    fs.n_ladder_state_members,
                    fs.n_change_end_members,
                    fs.n_sample_members
                );
                let _ = writeln!(
                    o,
                    "{:>6} {:>6} {:>4} {:>6} {:>6} {:>12} {:>12} {:>10} {:>10} {:>6} {:>7}",
                    "family",
                    "ladder",
                    "ends",
                    "opened",
                    "closed",
                    "P_min",
                    "P_max",
                    "phi_min",
                    "phi_max",
                    "N_c",
                    "Nc-Nc0"
                );
                let change = |c: Option<u64>| c.map_or_else(|| "-".into(), |c| c.to_string());
                for f in &fs.families {
                    let _ = writeln!(
                        o,
                        "{:>6} {:>6} {:>4} {:>6} {:>6} {:>12} {:>12} {:>10} {:>10} {:>6} {:>7}",
                        f.number,
                        f.states,
                        f.change_ends,
                        change(f.opened_by),
                        change(f.closed_by),
                        fmt(f.pressure_min),
                        fmt(f.pressure_max),
                        fixed(f.phi_min, 6),
                        fixed(f.phi_max, 6),
                        f.n_contacts,
                        f.excess_contacts
                    );
                }
            }
        }
        TableKind::Changes => {
            for r in runs {
                let (n_point, n_jump, n_degenerate, n_unresolved) =
                    count_kinds(&r.analysis.changes);
                let _ = writeln!(
                    o,
                    "{}: {n_point} point, {n_jump} jump, {n_degenerate} degenerate, {n_unresolved} unresolved",
                    run_label(r)
                );
                let _ = writeln!(
                    o,
                    "{:>4} {:>10} {:>12} {:>4} {:>4} {:>10} {:>9} {:>9} {:>7} {:>12} {:>7} {:>13} {:>18}",
                    "#",
                    "kind",
                    "P*",
                    "+",
                    "-",
                    "max disp",
                    "c_P",
                    "c_x",
                    "slope",
                    "DeltaG",
                    "Nc-Nc0",
                    "protocol",
                    "cause"
                );
                for c in &r.analysis.changes {
                    let kind = c.kind.name();
                    let _ = writeln!(
                        o,
                        "{:>4} {:>10} {:>12} {:>4} {:>4} {:>10} {:>9} {:>9} {:>7} {:>12} {:>7} {:>13} {:>18}",
                        c.change_index,
                        kind,
                        fmt(c.pressure_lower),
                        c.added,
                        c.removed,
                        fmt(c.max_displacement),
                        short(c.continuity_pressure),
                        short(c.continuity_positions),
                        fixed(c.slope, 2),
                        fmt(c.delta_g),
                        c.excess_after,
                        c.protocol_label.name(),
                        c.cause
                    );
                }
            }
        }
        TableKind::Decompose => {
            for r in runs {
                let _ = writeln!(o, "{}", run_label(r));
                let _ = writeln!(
                    o,
                    "{:>4} {:>12} {:>12} {:>12} {:>12} {:>7}",
                    "k", "P", "G", "G_f", "G_r", "Nc-Nc0"
                );
                for s in &r.analysis.decomposed {
                    let _ = writeln!(
                        o,
                        "{:>4} {:>12} {:>12} {:>12} {:>12} {:>7}",
                        s.index,
                        fmt(s.pressure),
                        fmt(s.g),
                        fmt(s.g_f),
                        fmt(s.g_r),
                        s.excess_contacts
                    );
                }
            }
        }
        TableKind::Fit => {
            for r in runs {
                let alpha = r.analysis.trajectory.alpha();
                let _ = writeln!(
                    o,
                    "{} (e = {:.4})",
                    run_label(r),
                    (alpha - 2.0) / (alpha - 1.0)
                );
                let _ = writeln!(
                    o,
                    "{:>6} {:>6} {:>4} {:>6} {:>4} {:>7} {:>12} {:>12} {:>12} {:>12} {:>10} {:>12} {:>12}",
                    "family",
                    "ladder",
                    "ends",
                    "fitted",
                    "fold",
                    "Nc-Nc0",
                    "A",
                    "sigma_A",
                    "B",
                    "sigma_B",
                    "R^2",
                    "P_0",
                    "G_0"
                );
                for f in &r.analysis.fits {
                    let g = f.g.as_ref();
                    let _ = writeln!(
                        o,
                        "{:>6} {:>6} {:>4} {:>6} {:>4} {:>7} {:>12} {:>12} {:>12} {:>12} {:>10} {:>12} {:>12}",
                        f.number,
                        f.states,
                        f.change_ends,
                        f.fitted,
                        f.fold.left_out,
                        f.excess_contacts,
                        fmt_opt(g.map(|g| g.a)),
                        fmt_opt(g.map(|g| g.sigma_a)),
                        fmt_opt(g.map(|g| g.b)),
                        fmt_opt(g.map(|g| g.sigma_b)),
                        g.map_or_else(|| "-".into(), |g| fixed(g.r_squared, 6)),
                        fmt_opt(f.p0),
                        fmt_opt(f.g0)
                    );
                }
            }
        }
        TableKind::Ensemble | TableKind::Claims => {
            unreachable!("formatted by ensemble_table and claims_table")
        }
    }
    o
}

/// The `ensemble` table.
fn ensemble_table(e: &EnsembleAnalysis) -> String {
    let mut o = String::new();
    if e.mixed_groups {
        let _ = writeln!(
            o,
            "note: the recordings belong to several (d, N, alpha) groups; each is analysed on its own"
        );
    }
    for g in &e.groups {
        let _ = writeln!(
            o,
            "d = {}, N = {}, alpha = {}: {} trajectories",
            g.dim,
            g.n,
            Value::from(g.alpha),
            g.trajectories
        );
        let _ = writeln!(
            o,
            "{:>12} {:>4} {:>12} {:>10} {:>12} {:>12} {:>8} {:>6}",
            "P_target", "n", "<G>", "se", "<G_f>", "<G_r>", "<Nc-Nc0>", "F(G<0)"
        );
        for p in &g.grid {
            let _ = writeln!(
                o,
                "{:>12} {:>4} {:>12} {:>10} {:>12} {:>12} {:>8} {:>6}",
                fmt(p.target),
                p.g.n,
                fmt(p.g.mean),
                fmt(p.g.se),
                fmt(p.g_f.mean),
                fmt(p.g_r.mean),
                fixed(p.excess.mean, 2),
                fixed(p.frac_negative, 2)
            );
        }
        let _ = writeln!(
            o,
            "P_- of the onset family: {} values, <log10 P_-> = {}",
            g.p_minus.len(),
            fmt(g.p_minus_log10.mean)
        );
        let _ = writeln!(
            o,
            "isostatic family: <A> = {} +- {}, <B> = {} +- {}",
            fmt(g.isostatic_a.mean),
            fmt(g.isostatic_a.se),
            fmt(g.isostatic_b.mean),
            fmt(g.isostatic_b.se)
        );
        match &g.pnorm {
            Some(p) => {
                let _ = writeln!(
                    o,
                    "p-norm fit of <G>: G_c = {}, P_c = {}, a = {}, b = {}, p = {}",
                    fmt(p.g_c),
                    fmt(p.p_c),
                    fmt(p.a),
                    fmt(p.b),
                    fmt(p.p)
                );
            }
            None => {
                let _ = writeln!(o, "p-norm fit of <G>: not enough positive points");
            }
        }
        for c in &g.classes {
            let _ = writeln!(
                o,
                "{} families: {} isostatic, {} fitted, {} over less than {} decade(s) of P (left out)",
                c.class.name(),
                c.families,
                c.fitted,
                c.narrow,
                jamrec::analysis::MIN_FIT_DECADES
            );
            for (name, v) in [("A", &c.a), ("B", &c.b), ("P_0", &c.p0), ("G_0", &c.g0)] {
                if v.n == 0 {
                    continue;
                }
                let _ = writeln!(
                    o,
                    "  {name:<3} ({} families): mean {}, median {}, geometric mean {}",
                    v.n,
                    with_interval(v.mean.as_ref()),
                    with_interval(v.median.as_ref()),
                    with_interval(v.geometric_mean.as_ref())
                );
            }
        }
        let _ = writeln!(
            o,
            "master curve: rms of ln(G/G_0) about the law over {} onset-family states with P <= P_0/2: {}",
            g.collapse_states,
            with_interval(g.collapse_rms.as_ref())
        );
    }
    for s in &e.scaling_with_n {
        let _ = writeln!(
            o,
            "scaling with N, d = {}, alpha = {} (exponent [95 % interval, trajectories resampled within each N]):",
            s.dim,
            Value::from(s.alpha)
        );
        let iv = &s.intervals;
        for (name, x) in [
            ("<A> (mean, onset class)", &iv.a),
            ("<B> (mean, onset class)", &iv.b),
            ("P_0 (geometric mean)", &iv.p0),
            ("G_0 (geometric mean)", &iv.g0),
            ("P_c (p-norm)", &iv.p_c),
            ("G_c (p-norm)", &iv.g_c),
            ("P_- (geometric mean)", &iv.p_minus),
        ] {
            let _ = writeln!(o, "  {name:<24} {}", with_interval(x.as_ref()));
        }
    }
    o
}

/// `x [lo, hi]`, or `-`.
fn with_interval(iv: Option<&Interval>) -> String {
    iv.map_or_else(
        || "-".into(),
        |iv| format!("{} [{}, {}]", sig(iv.estimate), sig(iv.lo), sig(iv.hi)),
    )
}

/// A number with three significant digits, plain between 1e-3 and 1e4.
fn sig(x: f64) -> String {
    if !x.is_finite() {
        return if x.is_nan() {
            "-".into()
        } else if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-3..1e4).contains(&a) {
        let digits = (2 - a.log10().floor() as i32).clamp(0, 5) as usize;
        format!("{x:.digits$}")
    } else {
        format!("{x:.2e}")
    }
}

/// The `claims` table: one line per row, then each row's statement and
/// the reason for its verdict.
fn claims_table(t: &ClaimsTable, duplicates: &[(String, usize)]) -> String {
    let mut o = String::new();
    let b = &t.bootstrap;
    let _ = writeln!(
        o,
        "The paper's claims (CLAIMS.md) against {} trajectories; {:.0} % percentile bootstrap intervals, trajectories resampled within each N ({} resamples, seed {}).",
        t.trajectories,
        100.0 * b.level,
        b.resamples,
        b.seed
    );
    for (id, n) in duplicates {
        let _ = writeln!(
            o,
            "note: run id {id} is read from {n} recordings; each counts as a trajectory"
        );
    }
    let _ = writeln!(
        o,
        "{:<31} {:>5} {:<28} {:>12} {:<22} {:<26} verdict",
        "row", "claim", "paper", "measured", "95 % interval", "N:trajectories"
    );
    for r in &t.rows {
        let unit = if r.unit == "%" { " %" } else { "" };
        let measured = match (r.kind, r.counterexamples) {
            (RowKind::Universal, Some(k)) => format!("{k} of {}", r.cases),
            (RowKind::NotMeasurable, _) => "-".into(),
            _ => format!("{}{unit}", sig(r.measured)),
        };
        let interval = r.interval.as_ref().map_or_else(
            || "-".into(),
            |iv| format!("[{}, {}]", sig(iv.lo), sig(iv.hi)),
        );
        let sizes = r
            .groups
            .iter()
            .map(|g| format!("{}:{}", g.n, g.trajectories))
            .collect::<Vec<_>>()
            .join(" ");
        let _ = writeln!(
            o,
            "{:<31} {:>5} {:<28} {:>12} {:<22} {:<26} {}",
            r.id,
            r.claim,
            r.paper,
            measured,
            interval,
            if sizes.is_empty() { "-".into() } else { sizes },
            r.verdict.name()
        );
    }
    let [c, i, n, m] = t.verdicts;
    let _ = writeln!(
        o,
        "{} rows: {c} consistent, {i} inconsistent, {n} not enough data, {m} not measurable.",
        t.rows.len()
    );
    let _ = writeln!(
        o,
        "{} interval rows judged: about {:.1} of them are expected to miss the paper's value by chance ({:.0} % each) if the paper is right; universal rows admit no exception.",
        t.judged_intervals,
        t.expected_by_chance,
        100.0 * (1.0 - b.level)
    );
    let _ = writeln!(o, "\nStatements and reasons:");
    for r in &t.rows {
        let _ = writeln!(
            o,
            "- {} (claim {}): {}. Paper: {}{}. {}: {}.",
            r.id,
            r.claim,
            r.statement,
            r.paper,
            if r.precision.is_finite() {
                format!(", precision +-{}", sig(r.precision))
            } else {
                String::new()
            },
            r.verdict.name(),
            r.reason
                .strip_prefix(r.verdict.name())
                .map_or(r.reason.as_str(), |rest| rest
                    .trim_start_matches(':')
                    .trim_start())
        );
        if !r.note.is_empty() {
            let _ = writeln!(o, "  {}.", r.note);
        }
    }
    o
}

/// `jamreplay report`: every figure the runs support, the tables as JSON and
/// text, and `report.md` indexing them with the fitted numbers.
pub fn write_report(inputs: &Inputs, out: &std::path::Path) -> anyhow::Result<String> {
    let runs = &inputs.runs;
    let tables = out.join("tables");
    std::fs::create_dir_all(&tables)?;
    let mut md = String::from("# jamrec report\n\n");
    let _ = writeln!(
        md,
        "{} recordings ({} complete).\n",
        runs.len(),
        runs.iter().filter(|r| r.complete).count()
    );
    if inputs.damaged() > 0 {
        let _ = writeln!(
            md,
            "{} damaged recordings used up to their damage, {} skipped (listed under each table).\n",
            runs.iter().filter(|r| r.damaged).count(),
            inputs.skipped.len()
        );
    }
    let ensemble = ensemble_of(inputs);
    let claims = claims_of(inputs, &ensemble);
    let kinds = [
        ("families", TableKind::Families),
        ("changes", TableKind::Changes),
        ("decompose", TableKind::Decompose),
        ("fit", TableKind::Fit),
        ("ensemble", TableKind::Ensemble),
        ("claims", TableKind::Claims),
    ];
    let render = |which: TableKind, as_json: bool| {
        let whole = match which {
            TableKind::Ensemble => Some(Whole::Ensemble(&ensemble)),
            TableKind::Claims => Some(Whole::Claims(&claims)),
            _ => None,
        };
        render_with(which, inputs, whole, as_json)
    };
    for (name, which) in kinds {
        std::fs::write(tables.join(format!("{name}.json")), render(which, true)?)?;
        std::fs::write(tables.join(format!("{name}.txt")), render(which, false)?)?;
    }
    let figures = crate::render::write_figures(runs, &ensemble, &out.join("figures"))?;
    md.push_str("## Claims\n\nThe paper's quantitative claims (CLAIMS.md) against these recordings (`jamreplay claims`; verdict rule in its `--help`).\n\n```\n");
    md.push_str(&render(TableKind::Claims, false)?);
    md.push_str("```\n\n## Ensemble\n\n```\n");
    md.push_str(&render(TableKind::Ensemble, false)?);
    md.push_str("```\n\n## Families and fits\n\n```\n");
    md.push_str(&render(TableKind::Fit, false)?);
    md.push_str("```\n\n## Contact changes\n\n```\n");
    md.push_str(&render(TableKind::Changes, false)?);
    md.push_str("```\n\n## Figures\n\n");
    for f in &figures {
        let rel = |p: &std::path::Path| p.strip_prefix(out).unwrap_or(p).display().to_string();
        let _ = writeln!(
            md,
            "### {}\n\n![{}]({})\n\n{} ([SVG]({}))\n",
            f.title,
            f.title,
            rel(&f.png),
            f.caption,
            rel(&f.svg)
        );
    }
    md.push_str("Tables: `tables/*.json` (machine readable) and `tables/*.txt`.\n");
    std::fs::write(out.join("report.md"), &md)?;
    Ok(format!(
        "{} figures and 6 tables in {}; index: {}\n",
        figures.len(),
        out.display(),
        out.join("report.md").display()
    ))
}
