//! Ensemble statistics over initial conditions (PHYSICS.md 7), per
//! `(d, N, alpha)` group, on the common grid of target pressures.

use std::collections::BTreeMap;

use super::{Decomposed, Family, Trajectory};

/// The key of an ensemble: dimension, N and alpha in thousandths.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub struct GroupKey {
    /// Dimension.
    pub dim: u32,
    /// Number of particles.
    pub n: u32,
    /// alpha * 1000, rounded.
    pub alpha_milli: i64,
}

impl GroupKey {
    /// The key of a trajectory.
    #[must_use]
    pub fn of(t: &Trajectory) -> Self {
        Self {
            dim: t.header.dim,
            n: t.header.n,
            alpha_milli: (t.header.alpha * 1000.0).round() as i64,
        }
    }

    /// alpha.
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.alpha_milli as f64 / 1000.0
    }
}

/// Mean and standard error of the values present.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct MeanSe {
    /// Mean.
    pub mean: f64,
    /// Standard error of the mean (NaN for one value).
    pub se: f64,
    /// Number of values.
    pub n: usize,
}

/// The median of the values (the mean of the middle two for an even
/// count; NaN for none).
#[must_use]
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// Mean and standard error.
#[must_use]
pub fn mean_se(v: &[f64]) -> MeanSe {
    let n = v.len();
    if n == 0 {
        return MeanSe {
            mean: f64::NAN,
            se: f64::NAN,
            n,
        };
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let se = if n > 1 {
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64 / n as f64).sqrt()
    } else {
        f64::NAN
    };
    MeanSe { mean, se, n }
}

/// The ensemble at one target pressure.
/// Serialized flat: `target`, `trajectories` (those with a finite `G`),
/// `g`, `g_se`, `g_f`, `g_f_se`, `g_r`, `g_r_se`, `g_f_fit`, `g_f_fit_se`,
/// `g_r_fit`, `g_r_fit_se`, `excess`, `excess_se`, `g_median`,
/// `g_f_median`, `g_r_median`,
/// `frac_negative` (non-finite numbers as null).
#[derive(Clone, Debug, PartialEq)]
pub struct GridPoint {
    /// Target pressure.
    pub target: f64,
    /// `<G>`.
    pub g: MeanSe,
    /// `<G_f>`.
    pub g_f: MeanSe,
    /// `<G_r>`.
    pub g_r: MeanSe,
    /// `<G_f>` with the fitted `DeltaG` variant.
    pub g_f_fit: MeanSe,
    /// `<G_r>` with the fitted `DeltaG` variant.
    pub g_r_fit: MeanSe,
    /// Medians of `G`, `G_f` and `G_r` over the trajectories: a companion to
    /// the means that a few near-singular states (`G ~ -1/lambda_min` at
    /// a family's end) do not carry (README, the decomposition).
    pub medians: [f64; 3],
    /// `<N_c - N_c^0>`.
    pub excess: MeanSe,
    /// Fraction of packings with `G < 0`.
    pub frac_negative: f64,
}

/// `P_-`: where the isostatic onset family's G first turns negative,
/// interpolated linearly in `(log P, G)` between the last state with `G >= 0`
/// and the first with `G < 0`; the first state's pressure if it is already
/// negative; `None` if the family never turns negative or is not isostatic.
#[must_use]
pub fn p_minus(t: &Trajectory, families: &[Family]) -> Option<f64> {
    let f = families.first().filter(|f| f.is_isostatic())?;
    let mut prev: Option<(f64, f64)> = None;
    for &k in &f.states {
        let s = &t.states[k];
        if s.g < 0.0 {
            return Some(match prev {
                None => s.pressure,
                Some((p0, g0)) => {
                    let (l0, l1) = (p0.ln(), s.pressure.ln());
                    (l0 + (l1 - l0) * g0 / (g0 - s.g)).exp()
                }
            });
        }
        prev = Some((s.pressure, s.g));
    }
    None
}

/// Ensemble statistics of one group on the targets all its trajectories
/// share, from each trajectory's decomposition (borrowed, not copied).
#[must_use]
pub fn grid<'a, T>(decomposed: impl IntoIterator<Item = &'a T>) -> Vec<GridPoint>
where
    T: AsRef<[Decomposed]> + ?Sized + 'a,
{
    let mut by_target: BTreeMap<u64, Vec<&Decomposed>> = BTreeMap::new();
    for traj in decomposed {
        for d in traj.as_ref() {
            by_target.entry(d.target.to_bits()).or_default().push(d);
        }
    }
    let mut out: Vec<GridPoint> = by_target
        .into_values()
        .map(|ds| {
            let pick = |f: fn(&Decomposed) -> f64| {
                ds.iter()
                    .map(|d| f(d))
                    .filter(|x| x.is_finite())
                    .collect::<Vec<_>>()
            };
            let g = pick(|d| d.g);
            GridPoint {
                target: ds[0].target,
                frac_negative: g.iter().filter(|&&x| x < 0.0).count() as f64
                    / g.len().max(1) as f64,
                g: mean_se(&g),
                g_f: mean_se(&pick(|d| d.g_f)),
                g_r: mean_se(&pick(|d| d.g_r)),
                g_f_fit: mean_se(&pick(|d| d.g_f_fit)),
                g_r_fit: mean_se(&pick(|d| d.g_r_fit)),
                medians: [
                    median(&g),
                    median(&pick(|d| d.g_f)),
                    median(&pick(|d| d.g_r)),
                ],
                excess: mean_se(&pick(|d| f64::from(d.excess_contacts))),
            }
        })
        .collect();
    out.sort_by(|a, b| a.target.total_cmp(&b.target));
    out
}

impl serde::Serialize for GridPoint {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct as _;
        let mut m = s.serialize_struct("GridPoint", 18)?;
        m.serialize_field("target", &self.target)?;
        m.serialize_field("trajectories", &self.g.n)?;
        for (name, se, v) in [
            ("g", "g_se", &self.g),
            ("g_f", "g_f_se", &self.g_f),
            ("g_r", "g_r_se", &self.g_r),
            ("g_f_fit", "g_f_fit_se", &self.g_f_fit),
            ("g_r_fit", "g_r_fit_se", &self.g_r_fit),
            ("excess", "excess_se", &self.excess),
        ] {
            m.serialize_field(name, &v.mean)?;
            m.serialize_field(se, &v.se)?;
        }
        m.serialize_field("g_median", &self.medians[0])?;
        m.serialize_field("g_f_median", &self.medians[1])?;
        m.serialize_field("g_r_median", &self.medians[2])?;
        m.serialize_field("frac_negative", &self.frac_negative)?;
        m.end()
    }
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn the_median_is_the_middle_value_whatever_the_tail() {
        assert_eq!(median(&[3.0, -1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
        // One value at the fold's divergence moves the mean, not the median.
        assert_eq!(median(&[0.03, 0.02, -289.0, 0.04, 0.01]), 0.02);
    }
}
