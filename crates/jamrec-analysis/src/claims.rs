//! The paper's quantitative claims (`CLAIMS.md` of the shared folder,
//! restated in each row), side by side with what an ensemble of recordings
//! measures (issue 20 item 4): one row per claim and `(d, alpha)`, with
//! the paper's value, the measured value, its bootstrap interval, the sizes
//! and trajectory counts it rests on, and a verdict.
//!
//! # Verdicts
//!
//! A row of an *interval* kind has the paper's value as an interval
//! `[paper_lo, paper_hi]` (a point for an exact value such as an exponent;
//! the row's stated tolerance around it where the paper writes "about";
//! one-sided where it writes "at least" or "most") and a *precision*, the
//! largest half-width of a 95 % interval the row can judge with:
//!
//! - **consistent**: the half-width is at most the precision and the
//!   interval meets the paper's;
//! - **inconsistent**: the half-width is at most the precision and the
//!   interval misses the paper's;
//! - **not enough data**: the half-width is larger than the precision, no
//!   interval can be drawn, or the sizes or alphas the row needs are
//!   absent.
//!
//! A *universal* row (a claim about every packing, family or change)
//! counts its cases and counterexamples: consistent with none, inconsistent
//! with any, not enough data without a case. A row the recordings cannot
//! measure says what is missing (**not measurable**). About 5 % of the
//! judged interval rows are expected to miss the paper's value by chance
//! alone when the paper is right; the table says how many that is.
//!
//! # What each row reuses
//!
//! The rows read the per-run analysis (families, fits and their onset
//! class, [`crate::classes`]; classified changes, [`crate::ChangeKind`] and
//! `delta_g`; the decomposition), the group functions (the grid and
//! [`crate::pnorm_of_grid`]) and the ensemble analysis, whose size-scaling
//! exponents and intervals ([`crate::SizeScaling`], from
//! [`crate::scaling_intervals`]) the scaling rows show as they are, so
//! `ensemble` and `claims` print the same numbers; nothing is computed a
//! second way here. Intervals resample trajectories within each
//! N ([`crate::bootstrap`]); a row pooled over the sizes of a `(d, alpha)`
//! (a fraction, a median, a mean over N of a per-N quantity) keeps each N's
//! count in every replicate.

use std::collections::BTreeMap;

use crate::bootstrap::{self, BootstrapSettings, Interval, interval};
use crate::classes::{
    FamilyClass, LOW_P_SLOPE_BIAS, class_families, collapse_deviations, low_p_slope,
    onset_closing_change, part_deviations, second_family_after_jump,
};
use crate::fit::fit_power_law;
use crate::{
    ChangeKind, EnsembleAnalysis, GroupKey, GroupStatistic, RunAnalysis, by_size, grid, group_runs,
    pnorm_of_grid,
};

/// The verdict of a row.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Verdict {
    /// The interval meets the paper's value, within the row's precision (or
    /// no counterexample).
    #[serde(rename = "consistent")]
    Consistent,
    /// The interval, within the row's precision, misses the paper's value
    /// (or a counterexample).
    #[serde(rename = "inconsistent")]
    Inconsistent,
    /// The interval is wider than the row's precision, or the sizes,
    /// alphas or cases the row needs are absent.
    #[serde(rename = "not enough data")]
    NotEnoughData,
    /// The recordings do not hold what the row needs.
    #[serde(rename = "not measurable")]
    NotMeasurable,
}

impl Verdict {
    /// The verdict's name in tables.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Consistent => "consistent",
            Self::Inconsistent => "inconsistent",
            Self::NotEnoughData => "not enough data",
            Self::NotMeasurable => "not measurable",
        }
    }
}

/// How a row is judged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RowKind {
    /// A measured value with its interval against the paper's interval.
    Interval,
    /// Counterexamples among cases.
    Universal,
    /// Not measurable from recordings.
    NotMeasurable,
}

/// What a row rests on in one `(d, N, alpha)` group.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct GroupUse {
    /// Dimension.
    pub dim: u32,
    /// N.
    pub n: u32,
    /// alpha.
    pub alpha: f64,
    /// Trajectories of the group.
    pub trajectories: usize,
    /// Cases the row used from it (families, changes, states or
    /// trajectories, as the row says).
    pub used: usize,
}

/// One row of the claims table.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ClaimRow {
    /// A short identifier, unique in the table (`low-p-exponent/d2/a2.5`).
    pub id: String,
    /// The claim's number in CLAIMS.md.
    pub claim: u32,
    /// The paper's statement.
    pub statement: String,
    /// Dimension (`None` for a row over every dimension).
    pub dim: Option<u32>,
    /// alpha (`None` for a row over several).
    pub alpha: Option<f64>,
    /// How the row is judged.
    pub kind: RowKind,
    /// The paper's value as text, with the row's tolerance.
    pub paper: String,
    /// Lower end of the paper's interval (`-inf` as null).
    pub paper_lo: f64,
    /// Upper end (`inf` as null).
    pub paper_hi: f64,
    /// Largest half-width judged (NaN for universal rows).
    pub precision: f64,
    /// Unit of the measured value and the paper's (`""`, `"%"`,
    /// `"decades"`).
    pub unit: &'static str,
    /// The measured value (universal rows: the number of counterexamples).
    pub measured: f64,
    /// Its bootstrap interval.
    pub interval: Option<Interval>,
    /// Cases (universal rows; families, changes or states for the others).
    pub cases: usize,
    /// Counterexamples (universal rows).
    pub counterexamples: Option<usize>,
    /// What it rests on, per `(d, N, alpha)`.
    pub groups: Vec<GroupUse>,
    /// The verdict.
    pub verdict: Verdict,
    /// Why (one line): what the verdict follows from, or what is missing.
    pub reason: String,
    /// What else the row measured (per-size values, cases set apart).
    pub note: String,
}

/// The table.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ClaimsTable {
    /// The rows, in claim order.
    pub rows: Vec<ClaimRow>,
    /// Trajectories read.
    pub trajectories: usize,
    /// Interval rows judged (consistent or inconsistent).
    pub judged_intervals: usize,
    /// Of those, expected to miss the paper's value by chance alone:
    /// `(1 - level) judged_intervals`.
    pub expected_by_chance: f64,
    /// Rows per verdict: consistent, inconsistent, not enough data, not
    /// measurable.
    pub verdicts: [usize; 4],
    /// The bootstrap's settings.
    pub bootstrap: BootstrapSettings,
}

/// A row's specification: the paper's side.
struct Spec {
    id: &'static str,
    claim: u32,
    statement: String,
    paper: String,
    lo: f64,
    hi: f64,
    precision: f64,
    unit: &'static str,
}

impl Spec {
    fn exact(id: &'static str, claim: u32, statement: String, value: f64, precision: f64) -> Self {
        Self {
            id,
            claim,
            statement,
            paper: num(value),
            lo: value,
            hi: value,
            precision,
            unit: "",
        }
    }
}

/// The verdict of an interval row: see the module docs.
#[must_use]
pub fn judge_interval(
    iv: Option<&Interval>,
    lo: f64,
    hi: f64,
    precision: f64,
) -> (Verdict, String) {
    let Some(iv) = iv else {
        return (Verdict::NotEnoughData, "no interval: too few cases".into());
    };
    let hw = iv.half_width();
    if hw.is_nan() || hw > precision {
        return (
            Verdict::NotEnoughData,
            format!(
                "half-width {} is above the precision {}",
                num(hw),
                num(precision)
            ),
        );
    }
    if iv.overlaps(lo, hi) {
        (
            Verdict::Consistent,
            format!(
                "interval meets the paper's, half-width {} <= {}",
                num(hw),
                num(precision)
            ),
        )
    } else {
        (
            Verdict::Inconsistent,
            format!(
                "interval misses the paper's, half-width {} <= {}",
                num(hw),
                num(precision)
            ),
        )
    }
}

/// The verdict of a universal row.
#[must_use]
pub fn judge_universal(cases: usize, counterexamples: usize) -> (Verdict, String) {
    match (cases, counterexamples) {
        (0, _) => (Verdict::NotEnoughData, "no case".into()),
        (_, 0) => (Verdict::Consistent, format!("no counterexample in {cases}")),
        (_, k) => (
            Verdict::Inconsistent,
            format!("{k} counterexamples in {cases}"),
        ),
    }
}

/// A number in a row's text.
fn num(x: f64) -> String {
    if !x.is_finite() {
        return if x > 0.0 {
            "inf".into()
        } else if x < 0.0 {
            "-inf".into()
        } else {
            "-".into()
        };
    }
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if (1e-3..1e4).contains(&a) {
        let s = format!("{x:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x:.2e}")
    }
}

/// alpha as the paper writes it.
fn alpha_name(alpha: f64) -> String {
    if (alpha - 2.5).abs() < 1e-9 {
        "5/2".into()
    } else {
        num(alpha)
    }
}

/// The sizes of one `(d, alpha)`.
type Sizes<'a> = Vec<(u32, Vec<&'a RunAnalysis>)>;

/// What a builder gets.
struct Ctx<'a> {
    by_kind: BTreeMap<(u32, i64), Sizes<'a>>,
    ensemble: &'a EnsembleAnalysis,
    settings: BootstrapSettings,
    rows: Vec<ClaimRow>,
}

/// Fewest cases (families, changes, trajectories) of a pooled row: with
/// fewer, a percentile bootstrap of a fraction or a median is degenerate
/// (all cases alike give an interval of zero width).
pub const MIN_CASES: usize = 20;

/// Fewest cases at each size of a size-scaling row.
pub const MIN_CASES_PER_SIZE: usize = 5;

/// `(d, alpha * 1000)`.
type Kind = (u32, i64);

fn alpha_of(k: Kind) -> f64 {
    k.1 as f64 / 1000.0
}

fn exponent_e(alpha: f64) -> f64 {
    (alpha - 2.0) / (alpha - 1.0)
}

impl<'a> Ctx<'a> {
    /// The kinds present, and those of `required` absent.
    fn kinds(&self, applies: impl Fn(Kind) -> bool, required: &[Kind]) -> Vec<Kind> {
        let mut k: Vec<Kind> = self
            .by_kind
            .keys()
            .copied()
            .chain(required.iter().copied())
            .filter(|&k| applies(k))
            .collect();
        k.sort_unstable();
        k.dedup();
        k
    }

    fn sizes(&self, k: Kind) -> &[(u32, Vec<&'a RunAnalysis>)] {
        self.by_kind.get(&k).map_or(&[], Vec::as_slice)
    }

    /// Per size, the per-run values of `f`.
    fn values<X>(&self, k: Kind, f: impl Fn(&RunAnalysis) -> X) -> Vec<Vec<X>> {
        self.sizes(k)
            .iter()
            .map(|(_, m)| m.iter().map(|r| f(r)).collect())
            .collect()
    }

    /// Group uses of `k`, `used` counting per run.
    fn uses(&self, k: Kind, used: impl Fn(&RunAnalysis) -> usize) -> Vec<GroupUse> {
        self.sizes(k)
            .iter()
            .map(|(n, m)| GroupUse {
                dim: k.0,
                n: *n,
                alpha: alpha_of(k),
                trajectories: m.len(),
                used: m.iter().map(|r| used(r)).sum(),
            })
            .collect()
    }

    /// A row the recordings cannot judge, with the reason.
    fn not_measurable(
        &mut self,
        (id, claim): (&'static str, u32),
        statement: &str,
        paper: &str,
        reason: &str,
    ) {
        self.push(
            Spec {
                id,
                claim,
                statement: statement.into(),
                paper: paper.into(),
                lo: f64::NAN,
                hi: f64::NAN,
                precision: f64::NAN,
                unit: "",
            },
            None,
            RowKind::NotMeasurable,
            (f64::NAN, None, 0, None),
            Vec::new(),
            (Verdict::NotMeasurable, reason.into()),
        );
    }

    fn push(
        &mut self,
        spec: Spec,
        k: Option<Kind>,
        kind: RowKind,
        measured: (f64, Option<Interval>, usize, Option<usize>),
        groups: Vec<GroupUse>,
        verdict: (Verdict, String),
    ) {
        let id = match k {
            Some(k) => format!("{}/d{}/a{}", spec.id, k.0, num(alpha_of(k))),
            None => spec.id.to_string(),
        };
        self.rows.push(ClaimRow {
            id,
            claim: spec.claim,
            statement: spec.statement,
            dim: k.map(|k| k.0),
            alpha: k.map(alpha_of),
            kind,
            paper: spec.paper,
            paper_lo: spec.lo,
            paper_hi: spec.hi,
            precision: if kind == RowKind::Interval {
                spec.precision
            } else {
                f64::NAN
            },
            unit: spec.unit,
            measured: measured.0,
            interval: measured.1,
            cases: measured.2,
            counterexamples: measured.3,
            groups,
            verdict: verdict.0,
            reason: verdict.1,
            note: String::new(),
        });
    }

    /// Sets the note of the last row.
    fn note(&mut self, text: String) {
        if let Some(r) = self.rows.last_mut() {
            r.note = text;
        }
    }

    /// An interval row.
    fn interval_row(
        &mut self,
        spec: Spec,
        k: Kind,
        iv: Option<Interval>,
        cases: usize,
        groups: Vec<GroupUse>,
        missing: Option<String>,
    ) {
        let verdict = match missing {
            Some(m) => (Verdict::NotEnoughData, m),
            None => judge_interval(iv.as_ref(), spec.lo, spec.hi, spec.precision),
        };
        let measured = iv.map_or(f64::NAN, |iv| iv.estimate);
        self.push(
            spec,
            Some(k),
            RowKind::Interval,
            (measured, iv, cases, None),
            groups,
            verdict,
        );
    }

    /// A universal row: per run, (cases, counterexamples).
    fn universal_row(
        &mut self,
        spec: Spec,
        k: Kind,
        count: impl Fn(&RunAnalysis) -> (usize, usize),
    ) {
        let groups = self.uses(k, |r| count(r).0);
        let (cases, bad) = self
            .sizes(k)
            .iter()
            .flat_map(|(_, m)| m.iter())
            .map(|r| count(r))
            .fold((0, 0), |(a, b), (c, d)| (a + c, b + d));
        let verdict = if self.sizes(k).is_empty() {
            (Verdict::NotEnoughData, absent(k))
        } else {
            judge_universal(cases, bad)
        };
        self.push(
            spec,
            Some(k),
            RowKind::Universal,
            (bad as f64, None, cases, Some(bad)),
            groups,
            verdict,
        );
    }

    /// A row pooled over the sizes of `k`: per run a value `X`, the
    /// statistic of the (resampled) per-size lists.
    fn pooled_row<X>(
        &mut self,
        spec: Spec,
        k: Kind,
        per_run: impl Fn(&RunAnalysis) -> X,
        cases: impl Fn(&X) -> usize,
        stat: impl Fn(&[Vec<&X>]) -> Option<f64>,
    ) {
        let values = self.values(k, per_run);
        let groups: Vec<GroupUse> = self
            .uses(k, |_| 0)
            .into_iter()
            .zip(&values)
            .map(|(mut g, v)| {
                g.used = v.iter().map(&cases).sum();
                g
            })
            .collect();
        let n_cases = groups.iter().map(|g| g.used).sum();
        let missing = if values.is_empty() {
            Some(absent(k))
        } else {
            (n_cases < MIN_CASES)
                .then(|| format!("{n_cases} cases; a pooled row needs at least {MIN_CASES}"))
        };
        let key = format!("claims/{}/d{}/a{}", spec.id, k.0, k.1);
        let iv = if missing.is_none() {
            interval(&values, stat, &self.settings, &key)
        } else {
            None
        };
        self.interval_row(spec, k, iv, n_cases, groups, missing);
    }

    /// A size-scaling exponent row: the exponent and its interval as the
    /// ensemble analysis computed them ([`crate::SizeScaling`]).
    fn scaling_row(&mut self, spec: Spec, k: Kind, stat: GroupStatistic) {
        let sizes = self.sizes(k).to_vec();
        let groups: Vec<GroupUse> = self
            .uses(k, |_| 0)
            .into_iter()
            .zip(&sizes)
            .map(|(mut g, (_, m))| {
                g.used = match stat {
                    GroupStatistic::PMinus => m.iter().filter(|r| r.p_minus.is_some()).count(),
                    GroupStatistic::PC | GroupStatistic::GC => m.len(),
                    _ => m
                        .iter()
                        .map(|r| {
                            class_families(r, FamilyClass::Onset)
                                .iter()
                                .filter(|f| f.well_ranged_fit().is_some())
                                .count()
                        })
                        .sum(),
                };
                g
            })
            .collect();
        let thin: Vec<String> = groups
            .iter()
            .filter(|g| g.used < MIN_CASES_PER_SIZE)
            .map(|g| format!("N = {} has {}", g.n, g.used))
            .collect();
        let missing = if sizes.len() < 2 {
            let have: Vec<String> = sizes.iter().map(|(n, _)| n.to_string()).collect();
            Some(format!(
                "needs at least 2 sizes at d = {}, alpha = {}; have {}",
                k.0,
                alpha_name(alpha_of(k)),
                if have.is_empty() {
                    "none".into()
                } else {
                    format!("N = {}", have.join(", "))
                }
            ))
        } else {
            (!thin.is_empty()).then(|| {
                format!(
                    "{}; an exponent needs {MIN_CASES_PER_SIZE} cases at each size",
                    thin.join(", ")
                )
            })
        };
        let iv = self
            .ensemble
            .scaling_with_n
            .iter()
            .find(|s| s.dim == k.0 && (s.alpha * 1000.0).round() as i64 == k.1)
            .and_then(|s| {
                let i = &s.intervals;
                match stat {
                    GroupStatistic::MeanA => i.a,
                    GroupStatistic::MeanB => i.b,
                    GroupStatistic::GeometricP0 => i.p0,
                    GroupStatistic::GeometricG0 => i.g0,
                    GroupStatistic::PC => i.p_c,
                    GroupStatistic::GC => i.g_c,
                    GroupStatistic::PMinus => i.p_minus,
                }
            });
        let cases = groups.iter().map(|g| g.used).sum();
        self.interval_row(spec, k, iv, cases, groups, missing);
    }
}

fn absent(k: Kind) -> String {
    format!(
        "no recordings at d = {}, alpha = {}",
        k.0,
        alpha_name(alpha_of(k))
    )
}

/// Largest rms of `ln(G / fit)` of a family that collapses onto its law
/// (a stated tolerance: the paper gives none): 10 %.
pub const COLLAPSE_TOLERANCE: f64 = 0.1;

/// The rms of values (`None` for none).
fn rms(v: &[f64]) -> Option<f64> {
    bootstrap::mean(v.iter().map(|x| x * x)).map(f64::sqrt)
}

/// Pooled fraction, in percent, of per-run `(hits, cases)`.
fn percent(s: &[Vec<&(usize, usize)>]) -> Option<f64> {
    let (h, n) = s
        .iter()
        .flatten()
        .fold((0, 0), |(a, b), x| (a + x.0, b + x.1));
    (n > 0).then(|| 100.0 * h as f64 / n as f64)
}

/// Pooled median of per-run value lists.
fn pooled_median(s: &[Vec<&Vec<f64>>]) -> Option<f64> {
    bootstrap::median(s.iter().flatten().flat_map(|v| v.iter().copied()))
}

/// Pooled mean of per-run value lists.
fn pooled_mean(s: &[Vec<&Vec<f64>>]) -> Option<f64> {
    bootstrap::mean(s.iter().flatten().flat_map(|v| v.iter().copied()))
}

/// `log10|DeltaG / G(P*-)|` of a run's changes of kind `which` (both ends
/// jammed, `DeltaG` and `G(P*-)` known and nonzero).
fn relative_jumps(r: &RunAnalysis, which: ChangeKind) -> Vec<f64> {
    r.changes
        .iter()
        .filter(|c| c.kind == which && !c.is_collapse() && !c.is_rejamming())
        .filter(|c| c.delta_g.is_finite() && c.g_before.is_finite() && c.g_before != 0.0)
        .map(|c| (c.delta_g.abs() / c.g_before.abs()).log10())
        .map(|x| x.max(-16.0))
        .collect()
}

/// The claims table of `runs` (trajectories of any groups), with their
/// ensemble analysis (`ensemble`: [`crate::analyze_ensemble_with`] of the
/// same runs and `settings`, whose size-scaling exponents the table
/// shows).
#[must_use]
pub fn claims<'a>(
    runs: impl IntoIterator<Item = &'a RunAnalysis>,
    ensemble: &'a EnsembleAnalysis,
    settings: &BootstrapSettings,
) -> ClaimsTable {
    let grouped: BTreeMap<GroupKey, Vec<&RunAnalysis>> = group_runs(runs, |r| r);
    let trajectories = grouped.values().map(Vec::len).sum();
    let mut ctx = Ctx {
        by_kind: by_size(&grouped),
        ensemble,
        settings: *settings,
        rows: Vec::new(),
    };
    let a2: Kind = (2, 2000);
    let a25: Kind = (2, 2500);
    let a3: Kind = (2, 3000);
    let any = |_| true;
    let two_and_five_halves = |k: Kind| k.1 == 2000 || k.1 == 2500;

    // Claim 1: the onset packing is isostatic.
    for k in ctx.kinds(any, &[a2, a25, a3]) {
        ctx.universal_row(
            Spec {
                id: "onset-isostatic",
                claim: 1,
                statement: "Packings at onset are isostatic: N_c = N_c^0 on the first family"
                    .into(),
                paper: "every trajectory".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| match r.fits.first() {
                Some(f) => (1, usize::from(!f.is_isostatic())),
                None => (0, 0),
            },
        );
    }

    // Claim 2: the low-P exponent of G^(1).
    for k in ctx.kinds(any, &[a2, a25, a3]) {
        let alpha = alpha_of(k);
        let e = exponent_e(alpha);
        // The window's largest bias from the -B P term (below e).
        let bias = (1.0 - e) * LOW_P_SLOPE_BIAS / (1.0 - LOW_P_SLOPE_BIAS);
        ctx.pooled_row(
            Spec {
                id: "low-p-exponent",
                claim: 2,
                statement: format!(
                    "At low P, G^(1) ~ P^e, e = (alpha-2)/(alpha-1) = {} (alpha = {}): mean over onset families of the slope of ln G vs ln P over their states with (P/P_0)^(1-e) <= {LOW_P_SLOPE_BIAS}, where the -B P term lowers the slope by at most {}",
                    num(e),
                    alpha_name(alpha),
                    num(bias)
                ),
                paper: format!("{} ({} to {})", num(e), num(e - bias), num(e)),
                lo: e - bias,
                hi: e,
                // The three exponents are 1/6 apart.
                precision: 0.1,
                unit: "",
            },
            k,
            |r| {
                class_families(r, FamilyClass::Onset)
                    .into_iter()
                    .filter_map(|f| low_p_slope(f, alpha))
                    .collect::<Vec<f64>>()
            },
            Vec::len,
            pooled_mean,
        );
    }

    // Claim 3: A is smaller than A_a and A_n.
    for k in ctx.kinds(any, &[a2, a25]) {
        ctx.universal_row(
            Spec {
                id: "a-below-parts",
                claim: 3,
                statement: "A = A_a - A_n is smaller than either of A_a and A_n (0 < A_n < A_a < 2 A_n) on the onset families fitted over a decade".into(),
                paper: "every onset family".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| {
                class_families(r, FamilyClass::Onset)
                    .into_iter()
                    .filter_map(|f| Some((f.well_ranged_fit()?, f.g_affine?, f.g_nonaffine?)))
                    .fold((0, 0), |(n, bad), (g, ga, gn)| {
                        (n + 1, bad + usize::from(!(g.a < ga.a && g.a < gn.a)))
                    })
            },
        );
    }
    for k in ctx.kinds(any, &[a2, a25]) {
        let alpha = alpha_of(k);
        ctx.universal_row(
            Spec {
                id: "parts-follow-law",
                claim: 3,
                statement: format!(
                    "G_a^(1) and G_n^(1) each follow A P^e - B P: onset families (fitted over a decade) with both parts within {COLLAPSE_TOLERANCE} rms in ln(G_part / fit) below half the part's own P_0"
                ),
                paper: "every onset family".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| {
                class_families(r, FamilyClass::Onset)
                    .into_iter()
                    .filter(|f| f.well_ranged_fit().is_some())
                    .fold((0, 0), |(n, bad), f| {
                        let d = part_deviations(f, alpha);
                        let off = rms(&d).is_some_and(|x| x > COLLAPSE_TOLERANCE);
                        (n + usize::from(!d.is_empty()), bad + usize::from(off))
                    })
            },
        );
    }

    // Claim 4: <A> ~ N^-1, <B> ~ N (alpha = 2 and 5/2).
    for k in ctx.kinds(two_and_five_halves, &[a2, a25]) {
        let alpha = alpha_name(alpha_of(k));
        ctx.scaling_row(
            Spec::exact(
                "a-vs-n",
                4,
                format!("<A^(1)> ~ N^-1 (alpha = {alpha}): exponent of the mean over onset families fitted over a decade"),
                -1.0,
                0.15,
            ),
            k,
            GroupStatistic::MeanA,
        );
        ctx.scaling_row(
            Spec::exact(
                "b-vs-n",
                4,
                format!(
                    "<B^(1)> ~ N (alpha = {alpha}): exponent of the mean over the same families"
                ),
                1.0,
                0.15,
            ),
            k,
            GroupStatistic::MeanB,
        );
    }

    // Claim 5: the master curve, the scales with N, the twins.
    for k in ctx.kinds(any, &[a2, a25, a3]) {
        let alpha = alpha_of(k);
        let per_family = |r: &RunAnalysis| -> Vec<f64> {
            class_families(r, FamilyClass::Onset)
                .into_iter()
                .filter_map(|f| rms(&collapse_deviations(f, alpha)))
                .collect()
        };
        ctx.universal_row(
            Spec {
                id: "master-curve",
                claim: 5,
                statement: format!(
                    "Every first family collapses onto G/G_0 = (P/P_0)^e - P/P_0 (alpha = {}): onset families (fitted over a decade, A, B > 0) whose states with P <= P_0/2 on the B > 0 side lie within {COLLAPSE_TOLERANCE} rms of the law in ln(G/G_0)",
                    alpha_name(alpha)
                ),
                paper: "every onset family".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| {
                let v = per_family(r);
                (
                    v.len(),
                    v.iter().filter(|&&x| x > COLLAPSE_TOLERANCE).count(),
                )
            },
        );
        let all: Vec<f64> = ctx
            .sizes(k)
            .iter()
            .flat_map(|(_, m)| m.iter().flat_map(|r| per_family(r)))
            .collect();
        let per_n: Vec<String> = ctx
            .ensemble
            .groups
            .iter()
            .filter(|g| g.dim == k.0 && g.key.alpha_milli == k.1)
            .map(|g| {
                format!(
                    "N = {}: {}",
                    g.n,
                    g.collapse_rms.map_or_else(
                        || "-".into(),
                        |iv| format!("{} [{}, {}]", num(iv.estimate), num(iv.lo), num(iv.hi))
                    )
                )
            })
            .collect();
        if !all.is_empty() {
            ctx.note(format!(
                "median per-family rms {}; rms over all states, per N (with 95 % intervals): {}",
                num(bootstrap::median(all).unwrap_or(f64::NAN)),
                per_n.join(", ")
            ));
        }
    }
    for k in ctx.kinds(any, &[a2, a25, a3]) {
        let alpha = alpha_of(k);
        ctx.scaling_row(
            Spec::exact(
                "p0-vs-n",
                5,
                format!(
                    "P_0 ~ N^(-2(alpha-1)) = N^{} (alpha = {}): exponent of the geometric mean over onset families",
                    num(-2.0 * (alpha - 1.0)),
                    alpha_name(alpha)
                ),
                -2.0 * (alpha - 1.0),
                0.15,
            ),
            k,
            GroupStatistic::GeometricP0,
        );
        ctx.scaling_row(
            Spec::exact(
                "g0-vs-n",
                5,
                format!(
                    "G_0 ~ N^(-2(alpha-3/2)) = N^{} (alpha = {}): exponent of the geometric mean over onset families",
                    num(-2.0 * (alpha - 1.5)),
                    alpha_name(alpha)
                ),
                -2.0 * (alpha - 1.5),
                0.15,
            ),
            k,
            GroupStatistic::GeometricG0,
        );
    }
    twins_rows(&mut ctx, &grouped);

    // Claim 6: G^(1) rises and then falls.
    for k in ctx.kinds(any, &[a2, a25, a3]) {
        ctx.universal_row(
            Spec {
                id: "rises-then-falls",
                claim: 6,
                statement: "G^(1) rises with P and then falls (A > 0 and B > 0) on the onset families fitted over a decade".into(),
                paper: "every onset family".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| {
                class_families(r, FamilyClass::Onset)
                    .into_iter()
                    .filter_map(|f| f.well_ranged_fit())
                    .fold((0, 0), |(n, bad), g| {
                        (n + 1, bad + usize::from(!(g.a > 0.0 && g.b > 0.0)))
                    })
            },
        );
    }

    // Claim 7: about 75 % of first changes are point changes.
    for k in ctx.kinds(two_and_five_halves, &[a2, a25]) {
        ctx.pooled_row(
            Spec {
                id: "first-change-point",
                claim: 7,
                statement: format!(
                    "About 75 % of the first changes of an isostatic onset family are point changes, 25 % jumps (alpha = {}): points / (points + jumps), degenerate and unresolved left out",
                    alpha_name(alpha_of(k))
                ),
                paper: "about 75 % (70-80)".into(),
                lo: 70.0,
                hi: 80.0,
                precision: 5.0,
                unit: "%",
            },
            k,
            |r| match onset_closing_change(r).map(|c| c.kind) {
                Some(ChangeKind::Point) => (1, 1),
                Some(ChangeKind::Jump) => (0, 1),
                _ => (0, 0),
            },
            |x| x.1,
            percent,
        );
    }

    // Claim 8: after a point change N_c = N_c^0 + 1; DeltaG across point
    // changes.
    for k in ctx.kinds(any, &[a2, a25]) {
        ctx.universal_row(
            Spec {
                id: "point-adds-one",
                claim: 8,
                statement: "After a point change of the isostatic onset family, N_c = N_c^0 + 1"
                    .into(),
                paper: "every such change".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| match onset_closing_change(r) {
                Some(c) if c.kind == ChangeKind::Point => (1, usize::from(c.excess_after != 1)),
                _ => (0, 0),
            },
        );
    }
    for k in ctx.kinds(any, &[a2, a25]) {
        let alpha = alpha_of(k);
        let finite = alpha < 2.0 + 1e-9;
        ctx.pooled_row(
            Spec {
                id: "point-delta-g",
                claim: 8,
                statement: format!(
                    "G {} across a point change (alpha = {}): median over point changes of log10 |DeltaG / G(P*-)|",
                    if finite { "jumps" } else { "is continuous" },
                    alpha_name(alpha)
                ),
                paper: if finite {
                    "finite: >= -2 (1 % of G)".into()
                } else {
                    "vanishes: <= -3 (0.1 % of G)".into()
                },
                lo: if finite { -2.0 } else { f64::NEG_INFINITY },
                hi: if finite { f64::INFINITY } else { -3.0 },
                precision: 0.5,
                unit: "decades",
            },
            k,
            |r| relative_jumps(r, ChangeKind::Point),
            Vec::len,
            pooled_median,
        );
    }
    ctx.not_measurable(
        ("point-delta-g-width", 8),
        "Across a point change |DeltaG| shrinks as dphi^(alpha-2) with the bracket width dphi for alpha > 2 (PHYSICS.md 9)",
        "slope alpha - 2",
        "not measurable from these recordings: a Newton change is recorded at its final bracket only (a few ulps of phi), and the reference protocol's bisection history records widths and displacements, not G",
    );

    // Claim 9: jumps.
    for k in ctx.kinds(any, &[a2, a25]) {
        ctx.pooled_row(
            Spec {
                id: "jump-delta-g",
                claim: 9,
                statement: format!(
                    "G is discontinuous across a jump change (alpha = {}): median over jumps between jammed states of log10 |DeltaG / G(P*-)|",
                    alpha_name(alpha_of(k))
                ),
                paper: "finite: >= -2 (1 % of G)".into(),
                lo: -2.0,
                hi: f64::INFINITY,
                precision: 0.5,
                unit: "decades",
            },
            k,
            |r| relative_jumps(r, ChangeKind::Jump),
            Vec::len,
            pooled_median,
        );
        ctx.universal_row(
            Spec {
                id: "jump-several-contacts",
                claim: 9,
                statement: "A jump change (between jammed states) changes several contacts at once (added + removed >= 2)".into(),
                paper: "every jump".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| {
                r.changes
                    .iter()
                    .filter(|c| c.is_jammed_jump())
                    .fold((0, 0), |(n, bad), c| {
                        (n + 1, bad + usize::from(c.added + c.removed < 2))
                    })
            },
        );
    }

    // Claim 10: second families after a jump.
    for k in ctx.kinds(any, &[a2, a25]) {
        ctx.pooled_row(
            Spec {
                id: "second-isostatic",
                claim: 10,
                statement: format!(
                    "After a jump of the isostatic onset family (not a collapse), about 60 % of second families have N_c^0 contacts (alpha = {})",
                    alpha_name(alpha_of(k))
                ),
                paper: "about 60 % (55-65)".into(),
                lo: 55.0,
                hi: 65.0,
                precision: 5.0,
                unit: "%",
            },
            k,
            |r| match second_family_after_jump(r) {
                Some(f) => (usize::from(f.is_isostatic()), 1),
                None => (0, 0),
            },
            |x| x.1,
            percent,
        );
        ctx.pooled_row(
            Spec {
                id: "second-rest-plus-one",
                claim: 10,
                statement: format!(
                    "Most of the other second families have N_c^0 + 1 contacts (alpha = {})",
                    alpha_name(alpha_of(k))
                ),
                paper: "most: > 50 %".into(),
                lo: 50.0,
                hi: 100.0,
                precision: 10.0,
                unit: "%",
            },
            k,
            |r| match second_family_after_jump(r).filter(|f| !f.is_isostatic()) {
                Some(f) => (usize::from(f.excess_contacts == 1), 1),
                None => (0, 0),
            },
            |x| x.1,
            percent,
        );
    }

    // Claims 11, 12 and 14: <G>(P), its p-norm fit and scales, the
    // decomposition at large P, F(P): the rows that rebuild the grid.
    grid_rows(&mut ctx, a2, a25, a3);
    ctx.not_measurable(
        ("not-two-power-laws", 11),
        "<G> is not a sum of two power laws; a p-norm of the two fits it",
        "p-norm fits better",
        "not measurable by the replay: it fits the p-norm only, no sum of two power laws to compare with (the p-norm's exponents are the rows above)",
    );

    // Claim 13: B > 0 on every ladder state; change ends with B < 0.
    for k in ctx.kinds(any, &[a2, a25]) {
        ctx.universal_row(
            Spec {
                id: "bulk-positive",
                claim: 13,
                statement: "Every packing generated by isotropic compression (every ladder state) has B > 0, including those with G < 0".into(),
                paper: "every ladder state".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| {
                r.trajectory
                    .states
                    .iter()
                    .filter(|s| s.pressure > 0.0 && s.bulk.is_finite())
                    .fold((0, 0), |(n, bad), s| (n + 1, bad + usize::from(s.bulk <= 0.0)))
            },
        );
        ctx.universal_row(
            Spec {
                id: "bulk-negative-ends",
                claim: 13,
                statement: "Change ends with B < 0 (never ladder states) lie between their family's pressure maximum and its fold: of the lower ends past the maximum whose change recorded that maximum, those whose fold test puts phi* at or above them".into(),
                paper: "every such end".into(),
                lo: 0.0,
                hi: 0.0,
                precision: f64::NAN,
                unit: "",
            },
            k,
            |r| {
                r.changes
                    .iter()
                    .filter(|c| c.lower_past_pressure_max && c.delta_g_at_pressure_max)
                    .fold((0, 0), |(n, bad), c| {
                        (n + 1, bad + usize::from(c.fold_distance.is_nan() || c.fold_distance < 0.0))
                    })
            },
        );
        let changes = || {
            ctx.sizes(k)
                .iter()
                .flat_map(|(_, m)| m.iter().flat_map(|r| r.changes.iter()))
        };
        let no_max = changes()
            .filter(|c| c.lower_past_pressure_max && !c.delta_g_at_pressure_max)
            .count();
        let upper = changes().filter(|c| c.upper_before_pressure_min).count();
        let landed = changes()
            .filter(|c| c.upper_before_pressure_min && c.delta_g_at_landing)
            .count();
        ctx.note(format!(
            "set apart: {no_max} lower ends past their maximum with no maximum recorded (older recordings, or a family that folds before its B turns positive); {upper} upper ends with B < 0 (the new family just above a fold of its own), {landed} of them with the state where pressure control meets the family recorded"
        ));
    }

    finish(ctx, trajectories)
}

/// The twins of one N: `(N, pairs (alpha 2, alpha 5/2), seeds matched)`.
type TwinStratum = (u32, Vec<(f64, f64)>, usize);

/// Claim 5's twins: `P_0(5/2)` against `P_0(2)^(3/2)`.
fn twins_rows(ctx: &mut Ctx<'_>, grouped: &BTreeMap<GroupKey, Vec<&RunAnalysis>>) {
    let mut dims: Vec<u32> = grouped.keys().map(|k| k.dim).collect();
    dims.push(2);
    dims.sort_unstable();
    dims.dedup();
    for dim in dims {
        for (id, what, pick) in [
            (
                "twins-p0",
                "P_0",
                (|f: &crate::FittedFamily| f.p0) as fn(&crate::FittedFamily) -> Option<f64>,
            ),
            ("twins-g0", "G_0", |f: &crate::FittedFamily| f.g0),
        ] {
            // Per N, the pairs (alpha 2, alpha 5/2) of one seed.
            let mut strata: Vec<TwinStratum> = Vec::new();
            for (key, members) in grouped
                .iter()
                .filter(|(k, _)| k.dim == dim && k.alpha_milli == 2000)
            {
                let twin = GroupKey {
                    alpha_milli: 2500,
                    ..*key
                };
                let Some(others) = grouped.get(&twin) else {
                    continue;
                };
                let value = |r: &RunAnalysis| {
                    class_families(r, FamilyClass::Onset)
                        .into_iter()
                        .find(|f| f.well_ranged_fit().is_some())
                        .and_then(pick)
                };
                let mut pairs = Vec::new();
                let mut seeds = 0;
                for r in members {
                    let seed = r.trajectory.header.seed;
                    if let Some(o) = others.iter().find(|o| o.trajectory.header.seed == seed) {
                        seeds += 1;
                        if let (Some(x), Some(y)) = (value(r), value(o)) {
                            pairs.push((x, y));
                        }
                    }
                }
                if seeds > 0 {
                    strata.push((key.n, pairs, seeds));
                }
            }
            let spec = Spec::exact(
                id,
                5,
                format!(
                    "{what}(5/2) ~ {what}(2)^(3/2) over the alpha = 2 / 5/2 twins (same seed, shared onset packing): slope of ln {what}(5/2) vs ln {what}(2)"
                ),
                1.5,
                0.15,
            );
            let k: Kind = (dim, 2500);
            let groups: Vec<GroupUse> = strata
                .iter()
                .map(|(n, pairs, seeds)| GroupUse {
                    dim,
                    n: *n,
                    alpha: 2.5,
                    trajectories: *seeds,
                    used: pairs.len(),
                })
                .collect();
            let cases: usize = strata.iter().map(|s| s.1.len()).sum();
            let missing = (strata.is_empty()).then(|| {
                format!(
                    "no alpha = 2 / 5/2 twins (recordings of one seed at both alphas) at d = {dim}"
                )
            });
            let values: Vec<Vec<(f64, f64)>> = strata
                .into_iter()
                .map(|s| s.1)
                .filter(|p| !p.is_empty())
                .collect();
            let iv = if missing.is_none() && cases >= 3 {
                interval(
                    &values,
                    |s| {
                        let (x, y): (Vec<f64>, Vec<f64>) = s.iter().flatten().map(|p| **p).unzip();
                        if x.iter().chain(&y).any(|v| v.is_nan() || *v <= 0.0) {
                            return None;
                        }
                        fit_power_law(&x, &y).map(|f| f.exponent)
                    },
                    &ctx.settings,
                    &format!("claims/{id}/d{dim}"),
                )
            } else {
                None
            };
            if dim == 2 || !groups.is_empty() {
                ctx.interval_row(spec, k, iv, cases, groups, missing);
            }
        }
    }
}

/// What the grid-based rows read of one group's (resampled) grid.
struct GridStats {
    /// The largest `F(P)` over the targets every trajectory reached.
    f_max: f64,
    /// The first target where it is reached.
    f_at: f64,
    /// `<G_f> / (|<G_f>| + |<G_r>|)` at the highest such target.
    g_f_share: f64,
    /// The p-norm fit of `<G>`.
    pnorm: Option<crate::fit::PNormFit>,
}

impl GridStats {
    fn of(members: &[&RunAnalysis]) -> Self {
        let g = grid(members.iter().map(|r| &r.decomposed));
        let common: Vec<&crate::GridPoint> = g.iter().filter(|p| p.g.n == members.len()).collect();
        let (f_max, f_at) = common.iter().fold((f64::NAN, f64::NAN), |best, p| {
            if best.0.is_nan() || p.frac_negative > best.0 {
                (p.frac_negative, p.target)
            } else {
                best
            }
        });
        let g_f_share = common.last().map_or(f64::NAN, |p| {
            p.g_f.mean / (p.g_f.mean.abs() + p.g_r.mean.abs())
        });
        Self {
            f_max,
            f_at,
            g_f_share,
            pnorm: pnorm_of_grid(&g, members.len()),
        }
    }
}

/// Claims 11, 12 and 14: the rows that rebuild each group's grid (and
/// refit its p-norm) in every replicate, from one stream of replicates
/// per `(d, alpha)` ([`bootstrap::heavy`]'s resamples), and the scaling
/// rows of the p-norm's scales and of `P_-`.
fn grid_rows(ctx: &mut Ctx<'_>, a2: Kind, a25: Kind, a3: Kind) {
    let hertz: Kind = (3, 2500);
    for k in ctx.kinds(|_| true, &[a2, a25, a3, hertz]) {
        let alpha = alpha_of(k);
        let an = alpha_name(alpha);
        let low = exponent_e(alpha);
        let high = (alpha - 1.5) / (alpha - 1.0);
        let sizes = ctx.sizes(k).to_vec();
        let n: Vec<f64> = sizes.iter().map(|(n, _)| f64::from(*n)).collect();
        let strata: Vec<Vec<&RunAnalysis>> = sizes.iter().map(|(_, m)| m.clone()).collect();
        let stats = |s: &[Vec<&&RunAnalysis>]| -> Vec<Option<f64>> {
            let per: Vec<GridStats> = s
                .iter()
                .map(|g| GridStats::of(&g.iter().map(|r| **r).collect::<Vec<_>>()))
                .collect();
            let mean = |f: &dyn Fn(&GridStats) -> Option<f64>| -> Option<f64> {
                let v: Option<Vec<f64>> = per.iter().map(f).collect();
                bootstrap::mean(v?)
            };
            let finite = |x: f64| x.is_finite().then_some(x);
            vec![
                mean(&|g| finite(g.f_max)),
                mean(&|g| finite((g.f_at / g.pnorm?.p_c).log10())),
                (per.len() >= 2)
                    .then(|| {
                        bootstrap::exponent(&n, &per.iter().map(|g| g.f_at).collect::<Vec<_>>())
                    })
                    .flatten(),
                mean(&|g| finite(g.g_f_share)),
                mean(&|g| g.pnorm.map(|f| f.b)),
                // The fit reports its exponents with a >= b: `a` is the
                // high-pressure one.
                mean(&|g| g.pnorm.map(|f| f.a)),
            ]
        };
        let ivs = bootstrap::intervals(
            &strata,
            stats,
            6,
            &bootstrap::heavy(&ctx.settings),
            &format!("claims/grid/d{}/a{}", k.0, k.1),
        );
        let groups = ctx.uses(k, |_| 1);
        let cases: usize = groups.iter().map(|g| g.used).sum();
        let missing = if strata.is_empty() {
            Some(absent(k))
        } else {
            (cases < MIN_CASES)
                .then(|| format!("{cases} trajectories; a pooled row needs at least {MIN_CASES}"))
        };
        let few_sizes = if missing.is_some() {
            missing.clone()
        } else {
            (sizes.len() < 2).then(|| {
                format!(
                    "needs at least 2 sizes at d = {}, alpha = {an}; have N = {}",
                    k.0, sizes[0].0
                )
            })
        };
        ctx.interval_row(
            Spec::exact(
                "pnorm-low",
                11,
                format!(
                    "<G> ~ P^a below P_c, a = (alpha-2)/(alpha-1) = {} (d = {}, alpha = {an}): the p-norm fit's low-P exponent, mean over N",
                    num(low),
                    k.0
                ),
                low,
                0.15,
            ),
            k,
            ivs[4],
            cases,
            groups.clone(),
            missing.clone(),
        );
        ctx.interval_row(
            Spec {
                id: "pnorm-high",
                claim: 11,
                statement: format!(
                    "<G> ~ P^b above P_c, b >~ (alpha-3/2)/(alpha-1) = {} (d = {}, alpha = {an}): the p-norm fit's high-P exponent, mean over N",
                    num(high),
                    k.0
                ),
                paper: format!(">~ {} (at least {})", num(high), num(high - 0.05)),
                lo: high - 0.05,
                hi: f64::INFINITY,
                precision: 0.15,
                unit: "",
            },
            k,
            ivs[5],
            cases,
            groups.clone(),
            missing.clone(),
        );
        ctx.scaling_row(
            Spec::exact(
                "pc-vs-n",
                11,
                format!(
                    "P_c ~ N^(-2(alpha-1)) = N^{} (d = {}, alpha = {an}): exponent of the p-norm fit's P_c",
                    num(-2.0 * (alpha - 1.0)),
                    k.0
                ),
                -2.0 * (alpha - 1.0),
                0.15,
            ),
            k,
            GroupStatistic::PC,
        );
        ctx.scaling_row(
            Spec::exact(
                "gc-vs-n",
                11,
                format!(
                    "G_c ~ N^(-2(alpha-3/2)) = N^{} (d = {}, alpha = {an}): exponent of the p-norm fit's G_c",
                    num(-2.0 * (alpha - 1.5)),
                    k.0
                ),
                -2.0 * (alpha - 1.5),
                0.15,
            ),
            k,
            GroupStatistic::GC,
        );
        if k.1 == 2000 || k.1 == 2500 {
            ctx.interval_row(
            Spec {
                id: "g-f-share",
                claim: 12,
                statement: format!(
                    "<G> = <G_f> + <G_r>, and at large P both contribute with <G> < <G_r> (alpha = {an}; the study shows it at N = 128): <G_f> / (|<G_f>| + |<G_r>|) at the highest target every trajectory reached, mean over N"
                ),
                paper: "< 0 (G_f < 0 < G_r)".into(),
                lo: -1.0,
                hi: 0.0,
                precision: 0.1,
                unit: "",
            },
            k,
            ivs[3],
            cases,
            groups.clone(),
            missing.clone(),
        );
        }
        ctx.interval_row(
            Spec {
                id: "f-peak",
                claim: 14,
                statement: format!(
                    "The fraction F(P) of packings with G < 0 peaks at about 0.4 (alpha = {an}): the largest F over the targets every trajectory reached, mean over N"
                ),
                paper: "about 0.4 (0.3-0.5)".into(),
                lo: 0.3,
                hi: 0.5,
                precision: 0.1,
                unit: "",
            },
            k,
            ivs[0],
            cases,
            groups.clone(),
            missing.clone(),
        );
        ctx.interval_row(
            Spec {
                id: "f-peak-at-pc",
                claim: 14,
                statement: format!(
                    "F peaks at P_max ~ P_c (alpha = {an}): log10(P_max / P_c), P_c of the p-norm fit, mean over N"
                ),
                paper: "0 (within half a decade)".into(),
                lo: -0.5,
                hi: 0.5,
                precision: 0.5,
                unit: "decades",
            },
            k,
            ivs[1],
            cases,
            groups.clone(),
            missing.clone(),
        );
        ctx.interval_row(
            Spec::exact(
                "f-peak-vs-n",
                14,
                format!(
                    "P_max, where F peaks, scales as N^(-2(alpha-1)) = N^{} (alpha = {an})",
                    num(-2.0 * (alpha - 1.0))
                ),
                -2.0 * (alpha - 1.0),
                0.15,
            ),
            k,
            ivs[2],
            cases,
            groups,
            few_sizes,
        );
        ctx.scaling_row(
            Spec::exact(
                "p-minus-vs-n",
                14,
                format!(
                    "<P_-> scales as N^(-2(alpha-1)) = N^{} (alpha = {an}): exponent of exp(<ln P_->)",
                    num(-2.0 * (alpha - 1.0))
                ),
                -2.0 * (alpha - 1.0),
                0.15,
            ),
            k,
            GroupStatistic::PMinus,
        );
    }
}

fn finish(ctx: Ctx<'_>, trajectories: usize) -> ClaimsTable {
    let mut rows = ctx.rows;
    rows.sort_by_key(|r| r.claim);
    let count = |v: Verdict| rows.iter().filter(|r| r.verdict == v).count();
    let judged_intervals = rows
        .iter()
        .filter(|r| {
            r.kind == RowKind::Interval
                && matches!(r.verdict, Verdict::Consistent | Verdict::Inconsistent)
        })
        .count();
    ClaimsTable {
        trajectories,
        judged_intervals,
        expected_by_chance: (1.0 - ctx.settings.level) * judged_intervals as f64,
        verdicts: [
            count(Verdict::Consistent),
            count(Verdict::Inconsistent),
            count(Verdict::NotEnoughData),
            count(Verdict::NotMeasurable),
        ],
        bootstrap: ctx.settings,
        rows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn iv(lo: f64, hi: f64) -> Interval {
        Interval {
            estimate: 0.5 * (lo + hi),
            lo,
            hi,
            level: 0.95,
            resamples: 100,
            failed: 0,
        }
    }

    #[test]
    fn verdicts_follow_the_rule() {
        // Narrow enough and overlapping: consistent.
        assert_eq!(
            judge_interval(Some(&iv(-1.1, -0.9)), -1.0, -1.0, 0.15).0,
            Verdict::Consistent
        );
        // Narrow enough and missing: inconsistent.
        assert_eq!(
            judge_interval(Some(&iv(-0.8, -0.6)), -1.0, -1.0, 0.15).0,
            Verdict::Inconsistent
        );
        // Too wide, whatever the overlap.
        assert_eq!(
            judge_interval(Some(&iv(-1.5, -0.6)), -1.0, -1.0, 0.15).0,
            Verdict::NotEnoughData
        );
        assert_eq!(
            judge_interval(None, 0.0, 1.0, 1.0).0,
            Verdict::NotEnoughData
        );
        // A one-sided paper interval.
        assert_eq!(
            judge_interval(Some(&iv(1.2, 1.4)), 1.0, f64::INFINITY, 0.25).0,
            Verdict::Consistent
        );
        assert_eq!(judge_universal(0, 0).0, Verdict::NotEnoughData);
        assert_eq!(judge_universal(10, 0).0, Verdict::Consistent);
        assert_eq!(judge_universal(10, 1).0, Verdict::Inconsistent);
    }

    #[test]
    fn an_empty_ensemble_has_every_required_row_and_no_judged_one() {
        let e = crate::analyze_ensemble(std::iter::empty());
        let t = claims(std::iter::empty(), &e, &BootstrapSettings::default());
        assert_eq!(t.trajectories, 0);
        assert_eq!(t.judged_intervals, 0);
        assert!(t.rows.len() > 20, "{}", t.rows.len());
        assert!(
            t.rows
                .iter()
                .all(|r| matches!(r.verdict, Verdict::NotEnoughData | Verdict::NotMeasurable))
        );
        // Ids are unique.
        let mut ids: Vec<&str> = t.rows.iter().map(|r| r.id.as_str()).collect();
        ids.sort_unstable();
        let n = ids.len();
        ids.dedup();
        assert_eq!(ids.len(), n);
    }
}
