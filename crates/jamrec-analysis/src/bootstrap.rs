//! Bootstrap confidence intervals over trajectories (issue 20 item 3).
//!
//! The unit of resampling is the trajectory (one initial condition): its
//! families, changes and states are not independent of each other, while
//! two trajectories are. A statistic of one `(d, N, alpha)` group resamples
//! that group's trajectories with replacement; a size-scaling exponent
//! resamples the trajectories within each N (a stratified bootstrap: every
//! replicate has each group's own count), so that the spread of the
//! exponent is that of the per-N estimates it is fitted to.
//!
//! # The interval
//!
//! Percentile intervals of the replicates, `[q_(1-L)/2, q_(1+L)/2]` (linear
//! interpolation between order statistics), around the estimate on the data
//! themselves. Measured on synthetic studies of the paper's sizes and counts
//! (N = 32, 64, 128, 256, 512, 100 trajectories each, one onset family per
//! trajectory with log-normal `A = N^-1 e^(sigma z)` and `B = 40 N e^(sigma
//! z')`; `tests::exponent_intervals_cover_the_generating_exponent`, 400
//! studies, 400 resamples each), the nominal 95 % intervals cover the
//! generating exponent (an independent truth, not the estimator's output)
//! in this share of the studies:
//!
//! | sigma | `<A>` ~ N^-1 | `<B>` ~ N | `P_0` ~ N^-3 (geometric mean) | `G_0` ~ N^-2 (geometric mean) |
//! |---|---|---|---|---|
//! | 1 | 94.3 % | 94.3 % | 95.0 % | 93.8 % |
//! | 1.5 | 93.3 % | 92.3 % | 95.0 % | 93.8 % |
//! | 2 | 91.5 % | 91.0 % | 95.0 % | 93.8 % |
//!
//! (binomial error of a share over 400 studies: 1.1 points). Plain
//! percentiles suffice: the slope over log-spaced N weights the per-N
//! log-means antisymmetrically, so the skew of each per-N mean cancels in
//! the slope. What heavy tails do is make the resamples of 100 draws miss
//! the far tail, so the intervals of the *means* narrow below their
//! nominal coverage as sigma grows (91 % at sigma = 2; the onset families
//! of 2D N = 128 alpha 5/2 have a standard deviation of `ln A` of 1.9).
//! Geometric means (means of logs, normal here) keep their coverage at
//! every sigma, which is why the scales `P_0` and `G_0`, whose tails are
//! those of `A/B` to the power `alpha - 1`, are summarised by them
//! ([`crate::classes`]); `<A>` and `<B>` stay means, the paper's statistic.
//!
//! # Determinism
//!
//! Every interval is drawn from a ChaCha8 stream seeded by
//! [`BootstrapSettings::seed`] mixed with a key of the statistic (its name),
//! so a statistic's interval is the same on every run and does not depend
//! on which other statistics were computed before it.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::fit::fit_power_law;

/// How the intervals are drawn.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BootstrapSettings {
    /// Number of resamples.
    pub resamples: usize,
    /// Nominal coverage (0.95).
    pub level: f64,
    /// Seed of the resampling stream (mixed with each statistic's key).
    pub seed: u64,
}

impl Default for BootstrapSettings {
    /// 2000 resamples (the percentiles at 2.5 % and 97.5 % rest on 50
    /// replicates each side), 95 %, seed 20 (the number).
    fn default() -> Self {
        Self {
            resamples: 2000,
            level: 0.95,
            seed: 20,
        }
    }
}

/// A point estimate with its bootstrap confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Interval {
    /// The statistic on the data themselves.
    pub estimate: f64,
    /// Lower end of the percentile interval.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Nominal coverage.
    pub level: f64,
    /// Replicates drawn.
    pub resamples: usize,
    /// Replicates for which the statistic could not be computed (a resample
    /// with no usable value in a group, a power law through a non-positive
    /// mean); they are left out of the percentiles.
    pub failed: usize,
}

impl Interval {
    /// Half the width of the interval.
    #[must_use]
    pub fn half_width(&self) -> f64 {
        0.5 * (self.hi - self.lo)
    }

    /// Whether the interval meets `[lo, hi]`.
    #[must_use]
    pub fn overlaps(&self, lo: f64, hi: f64) -> bool {
        self.lo <= hi && self.hi >= lo
    }

    /// Whether `x` lies inside the interval.
    #[must_use]
    pub fn covers(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
}

/// Largest share of failed replicates an interval may have; beyond it the
/// statistic is too fragile for an interval (`None`).
pub const MAX_FAILED_SHARE: f64 = 0.1;

/// A 64-bit key of a statistic's name (FNV-1a), mixed into the seed.
#[must_use]
pub fn key(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The percentile bootstrap of `stat` over `strata` (one stratum per
/// group; its members are trajectories), resampling each stratum with
/// replacement to its own size. `stat` sees the (re)sampled strata in
/// order. `None` when the statistic cannot be computed on the data, a
/// stratum is empty, or more than [`MAX_FAILED_SHARE`] of the replicates
/// fail.
pub fn interval<T>(
    strata: &[Vec<T>],
    stat: impl Fn(&[Vec<&T>]) -> Option<f64>,
    settings: &BootstrapSettings,
    name: &str,
) -> Option<Interval> {
    intervals(strata, |s| vec![stat(s)], 1, settings, name)
        .pop()
        .flatten()
}

/// [`interval`] of `k` statistics at once, from the same replicates (for
/// statistics that share an expensive step, such as the grid of a group
/// and its p-norm fit): `stat` returns the `k` values of one (re)sample.
/// Each interval is `None` on its own terms.
pub fn intervals<T>(
    strata: &[Vec<T>],
    stat: impl Fn(&[Vec<&T>]) -> Vec<Option<f64>>,
    k: usize,
    settings: &BootstrapSettings,
    name: &str,
) -> Vec<Option<Interval>> {
    if strata.is_empty() || strata.iter().any(Vec::is_empty) {
        return vec![None; k];
    }
    let all: Vec<Vec<&T>> = strata.iter().map(|s| s.iter().collect()).collect();
    let finite = |v: Vec<Option<f64>>| -> Vec<Option<f64>> {
        let mut v: Vec<Option<f64>> = v.into_iter().map(|x| x.filter(|x| x.is_finite())).collect();
        v.resize(k, None);
        v
    };
    let estimates = finite(stat(&all));
    if estimates.iter().all(Option::is_none) {
        return vec![None; k];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed ^ key(name));
    let mut values: Vec<Vec<f64>> = vec![Vec::with_capacity(settings.resamples); k];
    let mut sample: Vec<Vec<&T>> = strata.iter().map(|s| Vec::with_capacity(s.len())).collect();
    for _ in 0..settings.resamples {
        for (out, s) in sample.iter_mut().zip(strata) {
            out.clear();
            out.extend((0..s.len()).map(|_| &s[rng.random_range(0..s.len())]));
        }
        for (vals, v) in values.iter_mut().zip(finite(stat(&sample))) {
            if let Some(v) = v {
                vals.push(v);
            }
        }
    }
    let tail = 0.5 * (1.0 - settings.level);
    estimates
        .into_iter()
        .zip(values)
        .map(|(estimate, mut values)| {
            let estimate = estimate?;
            let failed = settings.resamples - values.len();
            if values.len() < 2 || failed as f64 > MAX_FAILED_SHARE * settings.resamples as f64 {
                return None;
            }
            values.sort_by(f64::total_cmp);
            Some(Interval {
                estimate,
                lo: quantile(&values, tail),
                hi: quantile(&values, 1.0 - tail),
                level: settings.level,
                resamples: settings.resamples,
                failed,
            })
        })
        .collect()
}

/// The settings for statistics that rebuild a group's grid (and refit its
/// p-norm) in every replicate: a fifth of the resamples, at least 400 (the
/// 2.5 % tails then rest on 10 replicates each; the coverage test of this
/// module uses 400).
#[must_use]
pub fn heavy(settings: &BootstrapSettings) -> BootstrapSettings {
    BootstrapSettings {
        resamples: (settings.resamples / 5).max(400).min(settings.resamples),
        ..*settings
    }
}

/// The `q` quantile of sorted values, linear between order statistics
/// (`q = k / (n - 1)` is the k-th value).
#[must_use]
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let x = q.clamp(0.0, 1.0) * (n - 1) as f64;
            let k = (x.floor() as usize).min(n - 2);
            let f = x - k as f64;
            sorted[k] + f * (sorted[k + 1] - sorted[k])
        }
    }
}

/// The mean of the finite values (`None` for none).
#[must_use]
pub fn mean(v: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (s, n) = v
        .into_iter()
        .filter(|x| x.is_finite())
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// The median of the finite values (`None` for none).
#[must_use]
pub fn median(v: impl IntoIterator<Item = f64>) -> Option<f64> {
    let s: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    (!s.is_empty()).then(|| crate::ensemble::median(&s))
}

/// The exponent `k` of `y = c N^k` through one value per group, by
/// [`fit_power_law`]; `None` unless every `y` is finite and positive and
/// at least two N differ (a power law through a non-positive mean is no
/// power law: the replicate fails rather than dropping that N).
#[must_use]
pub fn exponent(n: &[f64], y: &[f64]) -> Option<f64> {
    if y.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return None;
    }
    fit_power_law(n, y)
        .filter(|f| f.n_points == n.len())
        .map(|f| f.exponent)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert!((quantile(&v, 0.125) - 1.5).abs() < 1e-12);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn an_interval_is_deterministic_and_keyed_by_its_name() {
        let strata = vec![(0..50).map(f64::from).collect::<Vec<_>>()];
        let stat = |s: &[Vec<&f64>]| mean(s[0].iter().map(|x| **x));
        let set = BootstrapSettings {
            resamples: 500,
            ..Default::default()
        };
        let a = interval(&strata, stat, &set, "x").expect("interval");
        let b = interval(&strata, stat, &set, "x").expect("interval");
        let c = interval(&strata, stat, &set, "y").expect("interval");
        assert_eq!(a, b);
        assert_ne!(a.lo, c.lo);
        assert_eq!(a.estimate, 24.5);
        // The standard error of the mean of 0..50 is 2.06: the 95 %
        // interval is about +-4.
        assert!((a.half_width() - 4.0).abs() < 0.6, "{a:?}");
        assert!(a.covers(24.5) && a.overlaps(28.0, 40.0) && !a.overlaps(30.0, 40.0));
        // An empty stratum, or a statistic that always fails: no interval.
        assert!(interval(&[Vec::<f64>::new()], stat, &set, "x").is_none());
        assert!(interval(&strata, |_: &[Vec<&f64>]| None, &set, "x").is_none());
    }

    /// One synthetic study: per N, `count` trajectories, each with one
    /// onset family `A = N^-1 e^(sigma z_1)`, `B = 40 N e^(sigma z_2)`.
    fn study(
        sizes: &[f64],
        count: usize,
        sigma: f64,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<(f64, f64)>> {
        sizes
            .iter()
            .map(|&n| {
                (0..count)
                    .map(|_| {
                        let a = n.powi(-1) * (sigma * normal(rng)).exp();
                        let b = 40.0 * n * (sigma * normal(rng)).exp();
                        (a, b)
                    })
                    .collect()
            })
            .collect()
    }

    /// The four exponents of a study (resampled or not): `<A>`, `<B>`
    /// (means) and the geometric means of `P_0 = (A/B)^(alpha-1)`,
    /// `G_0 = A^(alpha-1) B^(2-alpha)`, here at alpha = 5/2.
    fn exponents(sizes: &[f64], s: &[Vec<&(f64, f64)>], which: usize) -> Option<f64> {
        let alpha = 2.5;
        let y: Vec<f64> = s
            .iter()
            .map(|g| {
                let it = g.iter();
                match which {
                    0 => mean(it.map(|x| x.0)).unwrap_or(f64::NAN),
                    1 => mean(it.map(|x| x.1)).unwrap_or(f64::NAN),
                    2 => mean(it.map(|x| (alpha - 1.0) * (x.0 / x.1).ln()))
                        .map_or(f64::NAN, f64::exp),
                    _ => mean(it.map(|x| (alpha - 1.0) * x.0.ln() + (2.0 - alpha) * x.1.ln()))
                        .map_or(f64::NAN, f64::exp),
                }
            })
            .collect();
        exponent(sizes, &y)
    }

    /// Coverage of the nominal 95 % intervals of the four exponents over
    /// `ensembles` synthetic studies.
    fn coverage(sigma: f64, ensembles: usize, resamples: usize) -> [f64; 4] {
        let sizes = [32.0, 64.0, 128.0, 256.0, 512.0];
        let alpha = 2.5;
        let truth = [-1.0, 1.0, -2.0 * (alpha - 1.0), -2.0 * (alpha - 1.5)];
        let mut rng = ChaCha8Rng::seed_from_u64(2020);
        let settings = BootstrapSettings {
            resamples,
            ..Default::default()
        };
        let mut hits = [0usize; 4];
        for e in 0..ensembles {
            let data = study(&sizes, 100, sigma, &mut rng);
            for (w, hit) in hits.iter_mut().enumerate() {
                let iv = interval(
                    &data,
                    |s| exponents(&sizes, s, w),
                    &BootstrapSettings {
                        seed: e as u64,
                        ..settings
                    },
                    "exponent",
                )
                .expect("interval");
                *hit += usize::from(iv.covers(truth[w]));
            }
        }
        hits.map(|h| h as f64 / ensembles as f64)
    }

    /// Issue 20 item 3: over 400 synthetic ensembles at the study's sizes
    /// and counts (N = 32 ... 512, 100 trajectories each) with log-normal
    /// per-family A and B (sigma = 1), the nominal 95 % intervals
    /// (resampling trajectories within each N) cover the generating
    /// exponents (-1, 1, -2(alpha-1), -2(alpha-3/2)) in 92-98 % of cases.
    #[test]
    fn exponent_intervals_cover_the_generating_exponent() {
        let c = coverage(1.0, 400, 400);
        eprintln!("coverage of the 95 % intervals, sigma = 1: {c:?}");
        for (name, x) in ["<A>", "<B>", "P_0", "G_0"].iter().zip(c) {
            assert!((0.92..=0.98).contains(&x), "{name}: coverage {x}");
        }
    }

    /// The same at heavier tails, for the record (module docs); slow.
    #[test]
    #[ignore = "measurement, about 20 s"]
    fn exponent_coverage_at_heavier_tails() {
        for sigma in [1.5, 2.0] {
            eprintln!("sigma = {sigma}: {:?}", coverage(sigma, 400, 400));
        }
    }
}
