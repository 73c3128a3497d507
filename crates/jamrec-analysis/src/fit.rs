//! The least-squares fits of PHYSICS.md §7, on plain slices of numbers.
//!
//! - [`fit_family`]: `G(P) = A P^e - B P`, `e = (alpha-2)/(alpha-1)`, linear in
//!   `(A, B)`, over one geometrical family (also used for `G_a` and `G_n`).
//!   Residuals are weighted by `1/P^e` so that every decade of pressure counts
//!   (see there why); [`fit_family_weighted`] takes other scales.
//! - [`scales`] and [`collapsed`]: the derived scales `P_0`, `G_0` and the
//!   collapsed coordinates.
//! - [`fit_power_law`]: `y = c x^k` by linear least squares in log-log space
//!   (system-size scaling).
//! - [`fit_pnorm`]: the p-norm crossover of the ensemble mean `<G>(P)`, a
//!   five-parameter nonlinear least-squares fit in log space by
//!   Levenberg-Marquardt with an analytic Jacobian ([`fit_pnorm_with`] and
//!   [`PNormParams`] for the settings).
//!
//! Every fit validates its input and returns `None` instead of panicking when
//! the input is degenerate (too few points, non-finite numbers, a singular
//! design). Uncertainties are the usual least-squares ones: the residual
//! variance of the (weighted) residuals times `(X^T W X)^-1`, or
//! `(J^T J)^-1` at the optimum for the nonlinear fit. With
//! no degree of freedom left (as many points as parameters) they are
//! `f64::NAN`.
//!
//! Dependencies: std and nalgebra only. There is no least-squares crate in the
//! dependency tree; the released `levenberg-marquardt` 0.15.0 depends on
//! `nalgebra ^0.34`, so it would pull a second nalgebra next to our 0.35, for a
//! five-parameter problem that a 100-line Levenberg-Marquardt loop with an
//! analytic Jacobian solves (tested below).

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// Relative singular-value threshold of the column-normalised design matrix
/// below which a linear fit is declared singular (rank deficient).
const RANK_TOL: f64 = 1e-12;

/// Iteration cap of nalgebra's SVD (it never gets close on these tiny
/// matrices; the cap only turns a pathological input into `None`).
const SVD_MAX_ITER: usize = 10_000;

// ---------------------------------------------------------------------------
// Weighted linear least squares (private helper).
// ---------------------------------------------------------------------------

/// Solution of `min |y - X beta|^2` (rows of `X` and `y` already weighted).
struct LinearSolution {
    /// `beta`.
    coef: DVector<f64>,
    /// `(X^T X)^-1`, to be multiplied by the residual variance.
    cov_unscaled: DMatrix<f64>,
    /// `|y - X beta|^2`.
    ssr: f64,
}

/// Linear least squares by SVD of the column-normalised design matrix (the
/// columns `P^e` and `P` of a family fit differ by orders of magnitude, so the
/// normal equations would square an avoidable condition number). `None` if a
/// column is zero or non-finite, or the normalised matrix has a relative
/// singular value below [`RANK_TOL`].
fn linear_lstsq(x: &DMatrix<f64>, y: &DVector<f64>) -> Option<LinearSolution> {
    let (n, k) = x.shape();
    if n < k || k == 0 || y.len() != n {
        return None;
    }
    let norms: Vec<f64> = (0..k).map(|j| x.column(j).norm()).collect();
    if norms.iter().any(|c| !(c.is_finite() && *c > 0.0)) {
        return None;
    }
    let mut xs = x.clone();
    for (j, c) in norms.iter().enumerate() {
        xs.column_mut(j).scale_mut(1.0 / c);
    }
    let svd = xs.try_svd(true, true, f64::EPSILON, SVD_MAX_ITER)?;
    let s = &svd.singular_values;
    let s_max = s.max();
    if !(s_max.is_finite() && s_max > 0.0)
        || s.iter().any(|&sk| sk.is_nan() || sk <= RANK_TOL * s_max)
    {
        return None;
    }
    let u = svd.u.as_ref()?;
    let v = svd.v_t.as_ref()?.transpose();
    let mut uty = u.transpose() * y;
    for (m, sk) in s.iter().enumerate() {
        uty[m] /= sk;
    }
    let beta_s = &v * uty;
    let coef = DVector::from_fn(k, |j, _| beta_s[j] / norms[j]);
    let cov_unscaled = DMatrix::from_fn(k, k, |i, j| {
        let mut acc = 0.0;
        for (m, sk) in s.iter().enumerate() {
            acc += v[(i, m)] * v[(j, m)] / (sk * sk);
        }
        acc / (norms[i] * norms[j])
    });
    let ssr = (y - x * &coef).norm_squared();
    if !coef.iter().all(|c| c.is_finite()) || !ssr.is_finite() {
        return None;
    }
    Some(LinearSolution {
        coef,
        cov_unscaled,
        ssr,
    })
}

// ---------------------------------------------------------------------------
// Per-family fit G(P) = A P^e - B P.
// ---------------------------------------------------------------------------

/// Linear least-squares fit of `G(P) = A P^e - B P` with
/// `e = (alpha-2)/(alpha-1)` over one family's states (PHYSICS.md §7).
///
/// `e = 0` for `alpha = 2` (`G = A - B P`), `1/3` for `alpha = 5/2`, `1/2` for
/// `alpha = 3`. The same fit applied to `G_a` and `G_n` gives `A_a, B_a` and
/// `A_n, B_n`; with [`fit_family`]'s data-independent weights the estimator is
/// linear in the values, so `A = A_a - A_n` and `B = B_a - B_n` hold exactly
/// (to rounding) when all three are fitted over the same pressures.
///
/// Uncertainties: with weighted design rows `x_i = (P_i^e, -P_i) / s_i` and
/// weighted residuals `r_i = (G_i - A P_i^e + B P_i) / s_i`,
/// `Cov(A, B) = s^2 (X^T X)^-1`, `s^2 = sum r_i^2 / (n - 2)`. With `n = 2` the
/// fit interpolates and `sigma_a`, `sigma_b`, `cov_ab` are `f64::NAN`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FamilyFit {
    /// `A`, the coefficient of `P^e` (units of `G / P^e`).
    pub a: f64,
    /// `B`, the coefficient of `-P` (units of `G / P`).
    pub b: f64,
    /// Standard error of `A`, `sqrt(Cov_AA)`; `NAN` when `n_points == 2`.
    pub sigma_a: f64,
    /// Standard error of `B`, `sqrt(Cov_BB)`; `NAN` when `n_points == 2`.
    pub sigma_b: f64,
    /// `Cov(A, B)`; `NAN` when `n_points == 2`.
    pub cov_ab: f64,
    /// The exponent used, `e = (alpha-2)/(alpha-1)`.
    pub exponent: f64,
    /// Number of states fitted.
    pub n_points: usize,
    /// Unweighted root-mean-square residual `sqrt((1/n) sum (G_i - G_fit(P_i))^2)`,
    /// in the units of `G`.
    pub rms_residual: f64,
    /// Unweighted coefficient of determination
    /// `R^2 = 1 - sum (G_i - G_fit)^2 / sum (G_i - mean G)^2`; `NAN` when all
    /// `G_i` are equal (to rounding). (For `alpha = 2` families where `G` hardly varies this
    /// is small even for a good fit: read it with `rms_residual`.)
    pub r_squared: f64,
}

impl FamilyFit {
    /// The fitted `G(P) = A P^e - B P`.
    #[must_use]
    pub fn eval(&self, pressure: f64) -> f64 {
        self.a * pressure.powf(self.exponent) - self.b * pressure
    }
}

/// `e = (alpha-2)/(alpha-1)`, or `None` unless `alpha` is finite and `> 1`.
fn family_exponent(alpha: f64) -> Option<f64> {
    (alpha.is_finite() && alpha > 1.0).then(|| (alpha - 2.0) / (alpha - 1.0))
}

/// Fits `G(P) = A P^e - B P`, `e = (alpha-2)/(alpha-1)`, to one family's
/// states `(pressures[i], values[i])` by weighted linear least squares.
///
/// Weighting: each residual is divided by `P_i^e`, i.e. the fit minimises
/// `sum_i [(G_i - A P_i^e + B P_i) / P_i^e]^2 = sum_i [G_i/P_i^e - A + B P_i^(1-e)]^2`.
/// `A P^e` is the leading term of a family's `G` below `P_0` (where families
/// live: the isostatic family ends near `P_-`, where `G` turns negative), so
/// this is a relative residual: every decade of a log-spaced ladder counts
/// alike, instead of ordinary least squares on `G`, which for `alpha > 2` is
/// dominated by the few highest-pressure states (`G ~ P^e` grows by 2.5
/// decades over `1e-7..1e-2` for `alpha = 3`). Unlike weighting by `1/|G_i|`
/// it stays finite where `G` crosses zero, and it does not depend on the data,
/// so the estimate is linear in `values` (`A = A_a - A_n` exactly). For
/// `alpha = 2` (`e = 0`) it is ordinary least squares, which is already
/// relative since `G ~ A` there. Use [`fit_family_weighted`] for other scales.
///
/// Returns `None` if the slices differ in length, there are fewer than 2
/// points, `alpha` is not finite and `> 1`, any pressure is non-finite or
/// `<= 0`, any value is non-finite, or the design is singular (e.g. all
/// pressures equal).
#[must_use]
pub fn fit_family(pressures: &[f64], values: &[f64], alpha: f64) -> Option<FamilyFit> {
    let e = family_exponent(alpha)?;
    if pressures.iter().any(|p| !(p.is_finite() && *p > 0.0)) {
        return None;
    }
    let scale: Vec<f64> = pressures.iter().map(|p| p.powf(e)).collect();
    fit_family_weighted(pressures, values, alpha, &scale)
}

/// [`fit_family`] with explicit per-point residual scales `scale[i] > 0`: it
/// minimises `sum_i [(G_i - A P_i^e + B P_i) / scale_i]^2`.
///
/// Only the ratios of the scales matter: the covariance is rescaled by the
/// residual variance (reduced chi-square), as in [`fit_family`]. Pass the
/// standard errors of the `G_i` if they are known, or, for an iteratively
/// reweighted fit that is relative also above `P_0`,
/// `scale_i = |A| P_i^e + |B| P_i` from a first [`fit_family`] (then
/// `A = A_a - A_n` holds exactly only if `G_a` and `G_n` use the same scales).
///
/// `None` in the cases of [`fit_family`] and if `scale` has a different length
/// or an entry that is non-finite or `<= 0`.
#[must_use]
pub fn fit_family_weighted(
    pressures: &[f64],
    values: &[f64],
    alpha: f64,
    scale: &[f64],
) -> Option<FamilyFit> {
    let e = family_exponent(alpha)?;
    let n = pressures.len();
    if n < 2 || values.len() != n || scale.len() != n {
        return None;
    }
    if pressures.iter().any(|p| !(p.is_finite() && *p > 0.0))
        || values.iter().any(|g| !g.is_finite())
        || scale.iter().any(|s| !(s.is_finite() && *s > 0.0))
    {
        return None;
    }
    let x = DMatrix::from_fn(n, 2, |i, j| {
        let p = pressures[i];
        if j == 0 {
            p.powf(e) / scale[i]
        } else {
            -p / scale[i]
        }
    });
    let y = DVector::from_fn(n, |i, _| values[i] / scale[i]);
    let sol = linear_lstsq(&x, &y)?;
    let (a, b) = (sol.coef[0], sol.coef[1]);

    let var = if n > 2 {
        sol.ssr / (n - 2) as f64
    } else {
        f64::NAN
    };
    let sigma_a = (var * sol.cov_unscaled[(0, 0)]).sqrt();
    let sigma_b = (var * sol.cov_unscaled[(1, 1)]).sqrt();
    let cov_ab = var * sol.cov_unscaled[(0, 1)];

    let fitted = |p: f64| a * p.powf(e) - b * p;
    let ss_res: f64 = pressures
        .iter()
        .zip(values)
        .map(|(&p, &g)| (g - fitted(p)).powi(2))
        .sum();
    let mean = values.iter().sum::<f64>() / n as f64;
    let ss_tot: f64 = values.iter().map(|g| (g - mean).powi(2)).sum();
    // "All G_i equal" up to the rounding of the mean.
    let g_max = values.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    let r_squared = if ss_tot > n as f64 * (8.0 * f64::EPSILON * g_max).powi(2) {
        1.0 - ss_res / ss_tot
    } else {
        f64::NAN
    };
    Some(FamilyFit {
        a,
        b,
        sigma_a,
        sigma_b,
        cov_ab,
        exponent: e,
        n_points: n,
        rms_residual: (ss_res / n as f64).sqrt(),
        r_squared,
    })
}

// ---------------------------------------------------------------------------
// Derived scales and the collapse.
// ---------------------------------------------------------------------------

/// The scales of a family, `P_0 = (A/B)^(alpha-1)` and
/// `G_0 = A^(alpha-1) B^(2-alpha)`, so that with `x = P/P_0`
/// `G/G_0 = x^e - x` (`e = (alpha-2)/(alpha-1)`): `P_0` is where the fitted
/// `G` crosses zero and `G_0 = B P_0 = A P_0^e`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Scales {
    /// `P_0 = (A/B)^(alpha-1)`.
    pub p0: f64,
    /// `G_0 = A^(alpha-1) B^(2-alpha)`.
    pub g0: f64,
}

/// `P_0 = (A/B)^(alpha-1)`, `G_0 = A^(alpha-1) B^(2-alpha)`.
///
/// `None` unless `A > 0`, `B > 0`, both finite, `alpha` finite and `> 1`, and
/// both scales come out finite and positive (no overflow). Computed in logs:
/// `ln P_0 = (alpha-1)(ln A - ln B)`, `ln G_0 = (alpha-1) ln A + (2-alpha) ln B`.
#[must_use]
pub fn scales(a: f64, b: f64, alpha: f64) -> Option<Scales> {
    family_exponent(alpha)?;
    if !(a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0) {
        return None;
    }
    let (la, lb) = (a.ln(), b.ln());
    let p0 = ((alpha - 1.0) * (la - lb)).exp();
    let g0 = ((alpha - 1.0) * la + (2.0 - alpha) * lb).exp();
    (p0.is_finite() && g0.is_finite() && p0 > 0.0 && g0 > 0.0).then_some(Scales { p0, g0 })
}

/// Collapsed coordinates of a state `(P, G)`: `x = P/P_0` and
/// `y = (G/G_0) x^(-(alpha-3/2)/(alpha-1))`.
///
/// For a state on its family's fit, `G/G_0 = x^e - x`, so
/// `y = x^(e - c) - x^(1 - c)` with `c = (alpha-3/2)/(alpha-1)`, i.e.
/// `y = x^(-1/(2(alpha-1))) - x^(1/(2(alpha-1)))`: the same curve for every family
/// of a given `alpha`, symmetric in `ln x`. Non-positive `P` gives a `NAN` `y`
/// (a fractional power); no validation beyond IEEE arithmetic.
#[must_use]
pub fn collapsed(g: f64, p: f64, s: &Scales, alpha: f64) -> (f64, f64) {
    let x = p / s.p0;
    let c = (alpha - 1.5) / (alpha - 1.0);
    (x, (g / s.g0) * x.powf(-c))
}

// ---------------------------------------------------------------------------
// Power law y = c x^k.
// ---------------------------------------------------------------------------

/// A log-log power law `y = c x^k`, fitted as `ln y = ln c + k ln x` by
/// ordinary least squares in log space (relative errors of `y` equally weighted).
///
/// Uncertainties: `Cov(ln c, k) = s^2 (X^T X)^-1`, `s^2 = sum r_i^2/(n-2)` with
/// `r_i` the log residuals; `sigma_prefactor = c sigma_(ln c)` (first order).
/// `NAN` when `n_points == 2`. Note `ln c` and `k` are correlated unless the
/// `ln x_i` are centred on zero: choose the unit of `x` near the data's
/// geometric mean if `sigma_prefactor` is to mean much.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PowerLawFit {
    /// `c`.
    pub prefactor: f64,
    /// `k`.
    pub exponent: f64,
    /// Standard error of `c`, `c * sigma(ln c)`; `NAN` when `n_points == 2`.
    pub sigma_prefactor: f64,
    /// Standard error of `k`; `NAN` when `n_points == 2`.
    pub sigma_exponent: f64,
    /// Number of points used (those with `x > 0` and `y > 0`).
    pub n_points: usize,
}

impl PowerLawFit {
    /// `c x^k`.
    #[must_use]
    pub fn eval(&self, x: f64) -> f64 {
        self.prefactor * x.powf(self.exponent)
    }
}

/// Fits `y = c x^k` by least squares on `(ln x, ln y)`.
///
/// Points with `x <= 0` or `y <= 0` have no logarithm and are skipped
/// (`n_points` counts the rest). `None` if the slices differ in length, any
/// number is non-finite (a NaN is an upstream bug, not a point to drop), fewer
/// than 2 points are usable, or all usable `x` are equal.
#[must_use]
pub fn fit_power_law(x: &[f64], y: &[f64]) -> Option<PowerLawFit> {
    if x.len() != y.len() || x.iter().chain(y).any(|v| !v.is_finite()) {
        return None;
    }
    let (lx, ly): (Vec<f64>, Vec<f64>) = x
        .iter()
        .zip(y)
        .filter(|&(&xi, &yi)| xi > 0.0 && yi > 0.0)
        .map(|(xi, yi)| (xi.ln(), yi.ln()))
        .unzip();
    let n = lx.len();
    if n < 2 {
        return None;
    }
    let design = DMatrix::from_fn(n, 2, |i, j| if j == 0 { 1.0 } else { lx[i] });
    let sol = linear_lstsq(&design, &DVector::from_vec(ly))?;
    let var = if n > 2 {
        sol.ssr / (n - 2) as f64
    } else {
        f64::NAN
    };
    let prefactor = sol.coef[0].exp();
    Some(PowerLawFit {
        prefactor,
        exponent: sol.coef[1],
        sigma_prefactor: prefactor * (var * sol.cov_unscaled[(0, 0)]).sqrt(),
        sigma_exponent: (var * sol.cov_unscaled[(1, 1)]).sqrt(),
        n_points: n,
    })
}

// ---------------------------------------------------------------------------
// p-norm crossover of <G>(P).
// ---------------------------------------------------------------------------

/// The p-norm crossover fitted to the ensemble mean `<G>(P)`:
/// `(G/G_c)(P/P_c)^(-(a+b)/2) = [ (P/P_c)^(p(a-b)/2) + (P/P_c)^(-p(a-b)/2) ]^(1/p)`,
/// i.e. `G = G_c x^((a+b)/2) [x^(p(a-b)/2) + x^(-p(a-b)/2)]^(1/p)`, `x = P/P_c`.
///
/// For `p > 0` it goes from `G_c x^b` (`x << 1`) to `G_c x^a` (`x >> 1`)
/// when `a > b`; the two asymptotes meet at `(P_c, G_c)`, where the model is
/// `2^(1/p) G_c`; `p` sets the sharpness of the corner (`p -> inf`: the larger
/// of the two powers). The model is exactly symmetric under `a <-> b`; the fit
/// reports `a >= b`, so `a` is the high-pressure and `b` the low-pressure
/// exponent. (With `p > 0` the log-log slope can only increase with `P`; data
/// whose slope decreases are not described by this model.)
///
/// Uncertainties: `Cov = s^2 (J^T J)^-1` at the optimum in the internal
/// parameters `theta = (ln G_c, ln P_c, a, b, ln p)`, with `J` the Jacobian of
/// the log residuals and `s^2 = sum r_i^2/(n-5)`; then
/// `sigma(G_c) = G_c sigma(ln G_c)`, `sigma(P_c) = P_c sigma(ln P_c)`,
/// `sigma(p) = p sigma(ln p)` (first order). `NAN` when `n_points == 5`;
/// `INFINITY` for a parameter the data do not determine (it has a component
/// `>= 1e-3` along a direction of `J` with relative singular value `< 1e-10`,
/// e.g. `P_c` and `p` when `a = b`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PNormFit {
    /// `G_c`, the value of both asymptotes at `P_c`.
    pub g_c: f64,
    /// `P_c`, the crossover pressure.
    pub p_c: f64,
    /// `a`, the high-pressure exponent (`a >= b`).
    pub a: f64,
    /// `b`, the low-pressure exponent.
    pub b: f64,
    /// `p`, the sharpness of the crossover (`> 0`).
    pub p: f64,
    /// Standard errors of `[g_c, p_c, a, b, p]`, in that order.
    pub sigma: [f64; 5],
    /// `sqrt((1/n) sum (ln G_model(P_i) - ln G_i)^2)`.
    pub rms_log_residual: f64,
    /// Number of points used (those with `P > 0` and `G > 0`).
    pub n_points: usize,
    /// Levenberg-Marquardt iterations (trial steps, accepted or not) of the
    /// start that gave the result.
    pub iterations: usize,
    /// Whether that start met a convergence test (see [`PNormParams`]) before
    /// the iteration cap or the damping blew up.
    pub converged: bool,
}

impl PNormFit {
    /// The fitted `<G>(P)`.
    #[must_use]
    pub fn eval(&self, pressure: f64) -> f64 {
        pnorm_model(pressure / self.p_c, self.g_c, self.a, self.b, self.p)
    }
}

/// Settings of [`fit_pnorm_with`]; [`Default`] gives the values [`fit_pnorm`]
/// uses. Levenberg-Marquardt as in Nielsen's damping update (H. B. Nielsen,
/// "Damping parameter in Marquardt's method", IMM-REP-1999-05) with
/// Marquardt's diagonal scaling (running maximum of `diag(J^T J)`, as in
/// MINPACK), and MINPACK-style tests (Moré 1978).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PNormParams {
    /// Starting values of `p`; one Levenberg-Marquardt run per entry, the
    /// lowest cost wins. Default `[1, 2, 4]`.
    pub p_starts: [f64; 3],
    /// Trial steps per start. Default 500.
    pub max_iterations: usize,
    /// Initial damping `lambda` relative to the scaling diagonal. Default `1e-3`.
    pub lambda_init: f64,
    /// Stop when both the actual and the predicted relative reduction of the
    /// cost in a trial step are below this. Default `1e-12`.
    pub ftol: f64,
    /// Stop when an accepted step has every `|delta theta_j| <= xtol (|theta_j| + xtol)`.
    /// Default `1e-10`.
    pub xtol: f64,
    /// Stop when the largest cosine between the residual vector and a column of
    /// `J` is below this. Default `1e-10`.
    pub gtol: f64,
}

impl Default for PNormParams {
    fn default() -> Self {
        Self {
            p_starts: [1.0, 2.0, 4.0],
            max_iterations: 500,
            lambda_init: 1e-3,
            ftol: 1e-12,
            xtol: 1e-10,
            gtol: 1e-10,
        }
    }
}

/// `ln(2 cosh t) = ln(e^t + e^-t) = |t| + ln(1 + e^(-2|t|))`, without overflow.
fn ln_two_cosh(t: f64) -> f64 {
    let at = t.abs();
    at + (-2.0 * at).exp().ln_1p()
}

/// The p-norm model `G(P)` given `x = P/P_c`:
/// `G = G_c x^((a+b)/2) [x^(p(a-b)/2) + x^(-p(a-b)/2)]^(1/p)`.
///
/// Evaluated in logs, `ln G = ln G_c + ((a+b)/2) u + ln(2 cosh t)/p` with
/// `u = ln x`, `t = p (a-b) u / 2`, so that it neither overflows nor loses
/// precision far from the crossover. Valid for any `p != 0` (`p < 0` gives the
/// smaller of the two powers). `NAN` for `x <= 0` or non-finite input.
#[must_use]
pub fn pnorm_model(p_over: f64, g_c: f64, a: f64, b: f64, p: f64) -> f64 {
    if ![p_over, g_c, a, b, p].iter().all(|v| v.is_finite()) || p_over <= 0.0 {
        return f64::NAN;
    }
    let u = p_over.ln();
    let t = p * 0.5 * (a - b) * u;
    g_c * (0.5 * (a + b) * u + ln_two_cosh(t) / p).exp()
}

/// Internal parameters `theta = (ln G_c, ln P_c, a, b, ln p)`.
type Theta = SVector<f64, 5>;

/// `ln G_model(P)` at `ln P` and its gradient in `theta`:
/// with `u = ln P - ln P_c`, `s = (a+b)/2`, `d = (a-b)/2`, `t = p d u`,
/// `f = ln G_c + s u + ln(2 cosh t)/p` and
/// `df/d ln G_c = 1`, `df/d ln P_c = -(s + d tanh t)`,
/// `df/da = (u/2)(1 + tanh t)`, `df/db = (u/2)(1 - tanh t)`,
/// `df/d ln p = (t tanh t - ln(2 cosh t))/p`.
fn pnorm_log_and_grad(ln_p: f64, th: &Theta) -> (f64, Theta) {
    let p = th[4].exp();
    let u = ln_p - th[1];
    let s = 0.5 * (th[2] + th[3]);
    let d = 0.5 * (th[2] - th[3]);
    let t = p * d * u;
    let lc = ln_two_cosh(t);
    let tanh = t.tanh();
    let f = th[0] + s * u + lc / p;
    let grad = Theta::new(
        1.0,
        -(s + d * tanh),
        0.5 * u * (1.0 + tanh),
        0.5 * u * (1.0 - tanh),
        (t * tanh - lc) / p,
    );
    (f, grad)
}

/// Half the sum of squared log residuals, `C = (1/2) sum (f_i - ln G_i)^2`.
fn pnorm_cost(lx: &[f64], ly: &[f64], th: &Theta) -> f64 {
    0.5 * lx
        .iter()
        .zip(ly)
        .map(|(&x, &y)| (pnorm_log_and_grad(x, th).0 - y).powi(2))
        .sum::<f64>()
}

/// Outcome of one Levenberg-Marquardt run.
struct LmRun {
    theta: Theta,
    cost: f64,
    iterations: usize,
    converged: bool,
}

/// Levenberg-Marquardt on the log residuals from `theta`.
fn levenberg_marquardt(
    lx: &[f64],
    ly: &[f64],
    mut theta: Theta,
    prm: &PNormParams,
) -> Option<LmRun> {
    let n = lx.len();
    let normal = |th: &Theta| {
        let mut h = SMatrix::<f64, 5, 5>::zeros();
        let mut g = Theta::zeros();
        let mut cost = 0.0;
        for (&x, &y) in lx.iter().zip(ly) {
            let (f, j) = pnorm_log_and_grad(x, th);
            let r = f - y;
            cost += 0.5 * r * r;
            g += j * r;
            h += j * j.transpose();
        }
        (h, g, cost)
    };
    let (mut h, mut g, mut cost) = normal(&theta);
    if !cost.is_finite() {
        return None;
    }
    let mut diag = Theta::from_fn(|j, _| h[(j, j)]);
    let mut lambda = prm.lambda_init;
    let mut nu = 2.0;
    let mut converged = false;
    let mut iterations = 0;
    let tiny_cost = 1e-30 * n as f64;
    let grad_small = |h: &SMatrix<f64, 5, 5>, g: &Theta, cost: f64| {
        let rnorm = (2.0 * cost).sqrt();
        (0..5).all(|j| {
            let cn = h[(j, j)].sqrt();
            cn == 0.0 || g[j].abs() <= prm.gtol * cn * rnorm
        })
    };
    if cost <= tiny_cost || grad_small(&h, &g, cost) {
        return Some(LmRun {
            theta,
            cost,
            iterations,
            converged: true,
        });
    }
    while iterations < prm.max_iterations {
        iterations += 1;
        let d_max = diag.max().max(f64::MIN_POSITIVE);
        let scaling = Theta::from_fn(|j, _| diag[j].max(1e-12 * d_max));
        let mut a = h;
        for j in 0..5 {
            a[(j, j)] += lambda * scaling[j];
        }
        let Some(chol) = a.cholesky() else {
            lambda *= nu;
            nu *= 2.0;
            if lambda > 1e20 {
                break;
            }
            continue;
        };
        let delta = chol.solve(&(-g));
        let trial = theta + delta;
        let new_cost = pnorm_cost(lx, ly, &trial);
        // Predicted reduction of the quadratic model: (1/2) delta^T (lambda D delta - g).
        let predicted = 0.5 * delta.dot(&(scaling.component_mul(&delta) * lambda - g));
        let actual = cost - new_cost;
        let rho = if new_cost.is_finite() && predicted > 0.0 {
            actual / predicted
        } else {
            -1.0
        };
        // The reduction test (MINPACK's) applies to rejected steps too: at the
        // minimum the actual reduction is rounding noise and steps get
        // rejected. The step test only to accepted ones, since a rejection
        // shrinks the next step whether or not the minimum is near.
        let small_reduction = new_cost.is_finite()
            && actual.abs() <= prm.ftol * cost
            && predicted <= prm.ftol * cost
            && rho <= 2.0;
        let small_step =
            rho > 0.0 && (0..5).all(|j| delta[j].abs() <= prm.xtol * (theta[j].abs() + prm.xtol));
        if rho > 0.0 {
            theta = trial;
            (h, g, cost) = normal(&theta);
            diag = diag.sup(&Theta::from_fn(|j, _| h[(j, j)]));
            lambda *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
            nu = 2.0;
        } else {
            lambda *= nu;
            nu *= 2.0;
        }
        if small_step || small_reduction || cost <= tiny_cost || grad_small(&h, &g, cost) {
            converged = true;
            break;
        }
        if lambda > 1e20 {
            break;
        }
    }
    theta.iter().all(|v| v.is_finite()).then_some(LmRun {
        theta,
        cost,
        iterations,
        converged,
    })
}

/// Slope and intercept of `ly` vs `lx` by ordinary least squares.
fn log_slope(lx: &[f64], ly: &[f64]) -> Option<(f64, f64)> {
    let n = lx.len();
    let design = DMatrix::from_fn(n, 2, |i, j| if j == 0 { 1.0 } else { lx[i] });
    let sol = linear_lstsq(&design, &DVector::from_column_slice(ly))?;
    Some((sol.coef[1], sol.coef[0]))
}

/// Standard errors `sigma_j = sqrt(s^2 [(J^T J)^-1]_jj)` in `theta` (see
/// [`PNormFit`] for the `NAN` / `INFINITY` conventions).
fn pnorm_sigma_theta(lx: &[f64], th: &Theta, cost: f64) -> [f64; 5] {
    let n = lx.len();
    let var = if n > 5 {
        2.0 * cost / (n - 5) as f64
    } else {
        f64::NAN
    };
    let mut jac = DMatrix::<f64>::zeros(n, 5);
    for (i, &x) in lx.iter().enumerate() {
        let (_, grad) = pnorm_log_and_grad(x, th);
        for j in 0..5 {
            jac[(i, j)] = grad[j];
        }
    }
    let norms: Vec<f64> = (0..5).map(|j| jac.column(j).norm()).collect();
    let mut sigma = [0.0; 5];
    let mut undetermined = [false; 5];
    for j in 0..5 {
        if norms[j] > 0.0 && norms[j].is_finite() {
            jac.column_mut(j).scale_mut(1.0 / norms[j]);
        } else {
            undetermined[j] = true;
            jac.column_mut(j).fill(0.0);
        }
    }
    let Some(svd) = jac.try_svd(false, true, f64::EPSILON, SVD_MAX_ITER) else {
        return [f64::INFINITY; 5];
    };
    let Some(v_t) = svd.v_t.as_ref() else {
        return [f64::INFINITY; 5];
    };
    let s = &svd.singular_values;
    let s_max = s.max();
    for (m, &sm) in s.iter().enumerate() {
        let null = sm.is_nan() || sm <= 1e-10 * s_max;
        for j in 0..5 {
            let vjm = v_t[(m, j)];
            if null {
                if vjm.abs() >= 1e-3 {
                    undetermined[j] = true;
                }
            } else {
                sigma[j] += vjm * vjm / (sm * sm);
            }
        }
    }
    std::array::from_fn(|j| {
        if undetermined[j] {
            f64::INFINITY
        } else {
            (var * sigma[j]).sqrt() / norms[j]
        }
    })
}

/// Fits the p-norm crossover (see [`PNormFit`]) to `<G>(P)` with the default
/// [`PNormParams`].
///
/// Nonlinear least squares in log space: minimises
/// `sum_i (ln G_model(P_i) - ln G_i)^2` over the points with `P > 0` and `G > 0`
/// (others cannot enter a log fit and are skipped), by Levenberg-Marquardt
/// with the analytic Jacobian in `theta = (ln G_c, ln P_c, a, b, ln p)`
/// (positivity of `G_c`, `P_c`, `p` by construction).
///
/// Initial guess: `b` and `a` from straight-line fits of `ln G` vs `ln P` over
/// the lowest and the highest quarter of the points (at least 3 each),
/// `ln P_c` where those two lines cross (clamped to the data range; the middle
/// of the range if the slopes are equal), `ln G_c = ln G(P_c) - ln 2 / p`
/// with `ln G(P_c)` interpolated in the data, and one run for each `p` in
/// [`PNormParams::p_starts`]; the run with the lowest cost is returned.
///
/// `None` if the slices differ in length, any number is non-finite, fewer
/// than 5 usable points remain, the usable pressures are all equal, or no run
/// ends at finite parameters.
#[must_use]
pub fn fit_pnorm(pressures: &[f64], g: &[f64]) -> Option<PNormFit> {
    fit_pnorm_with(pressures, g, &PNormParams::default())
}

/// [`fit_pnorm`] with explicit settings.
#[must_use]
pub fn fit_pnorm_with(pressures: &[f64], g: &[f64], params: &PNormParams) -> Option<PNormFit> {
    if pressures.len() != g.len() || pressures.iter().chain(g).any(|v| !v.is_finite()) {
        return None;
    }
    let mut pts: Vec<(f64, f64)> = pressures
        .iter()
        .zip(g)
        .filter(|&(&p, &gi)| p > 0.0 && gi > 0.0)
        .map(|(p, gi)| (p.ln(), gi.ln()))
        .collect();
    let n = pts.len();
    if n < 5 {
        return None;
    }
    pts.sort_by(|l, r| l.0.total_cmp(&r.0));
    let (lx, ly): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
    let (x_min, x_max) = (lx[0], lx[n - 1]);
    if x_max <= x_min {
        return None;
    }

    // Initial guess from the two ends.
    let k = (n / 4).max(3).min(n);
    let overall = log_slope(&lx, &ly)?;
    let (slope_lo, c_lo) = log_slope(&lx[..k], &ly[..k]).unwrap_or(overall);
    let (slope_hi, c_hi) = log_slope(&lx[n - k..], &ly[n - k..]).unwrap_or(overall);
    let mid = 0.5 * (x_min + x_max);
    let cross = (c_lo - c_hi) / (slope_hi - slope_lo);
    let x_c = if (slope_hi - slope_lo).abs() > 1e-6 && cross.is_finite() {
        cross.clamp(x_min, x_max)
    } else {
        mid
    };
    let (a0, b0) = (slope_hi.max(slope_lo), slope_hi.min(slope_lo));
    let y_c = {
        let i = lx.partition_point(|&x| x < x_c).clamp(1, n - 1);
        let (x0, x1, y0, y1) = (lx[i - 1], lx[i], ly[i - 1], ly[i]);
        if x1 > x0 {
            y0 + (y1 - y0) * (x_c - x0) / (x1 - x0)
        } else {
            0.5 * (y0 + y1)
        }
    };

    let mut best: Option<LmRun> = None;
    for &p0 in &params.p_starts {
        if !(p0.is_finite() && p0 > 0.0) {
            continue;
        }
        let theta0 = Theta::new(y_c - std::f64::consts::LN_2 / p0, x_c, a0, b0, p0.ln());
        if let Some(run) = levenberg_marquardt(&lx, &ly, theta0, params)
            && best.as_ref().is_none_or(|b| run.cost < b.cost)
        {
            best = Some(run);
        }
    }
    let run = best?;
    let th = run.theta;
    let st = pnorm_sigma_theta(&lx, &th, run.cost);
    let (g_c, p_c, p) = (th[0].exp(), th[1].exp(), th[4].exp());
    let mut a = th[2];
    let mut b = th[3];
    let mut sigma = [g_c * st[0], p_c * st[1], st[2], st[3], p * st[4]];
    if a < b {
        std::mem::swap(&mut a, &mut b);
        sigma.swap(2, 3);
    }
    if ![g_c, p_c, a, b, p].iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(PNormFit {
        g_c,
        p_c,
        a,
        b,
        p,
        sigma,
        rms_log_residual: (2.0 * run.cost / n as f64).sqrt(),
        n_points: n,
        iterations: run.iterations,
        converged: run.converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `n` log-spaced values from `lo` to `hi` inclusive.
    fn logspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
        let (l0, l1) = (lo.ln(), hi.ln());
        (0..n)
            .map(|i| (l0 + (l1 - l0) * i as f64 / (n - 1) as f64).exp())
            .collect()
    }

    /// A standard normal deviate (Box-Muller).
    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
        let u2: f64 = rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn rel(x: f64, truth: f64) -> f64 {
        ((x - truth) / truth).abs()
    }

    /// (alpha, A, B) with P_0 = (A/B)^(alpha-1) just above the 1e-2 end.
    const FAMILIES: [(f64, f64, f64); 3] = [(2.0, 0.08, 4.0), (2.5, 0.5, 10.0), (3.0, 1.0, 8.0)];

    fn family_data(alpha: f64, a: f64, b: f64, noise: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let e = (alpha - 2.0) / (alpha - 1.0);
        let ps = logspace(1e-7, 1e-2, 30);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let gs = ps
            .iter()
            .map(|&p| (a * p.powf(e) - b * p) * (1.0 + noise * normal(&mut rng)))
            .collect();
        (ps, gs)
    }

    #[test]
    fn family_exact_data_is_reproduced() {
        for &(alpha, a, b) in &FAMILIES {
            let (ps, gs) = family_data(alpha, a, b, 0.0, 0);
            let f = fit_family(&ps, &gs, alpha).unwrap();
            assert!(
                rel(f.a, a) < 1e-10 && rel(f.b, b) < 1e-9,
                "alpha {alpha}: {f:?}"
            );
            assert!(f.r_squared > 0.999_999, "{f:?}");
            assert!(f.sigma_a < 1e-9 * a && f.sigma_b < 1e-9 * b, "{f:?}");
            assert!(f.rms_residual < 1e-12 * a, "{f:?}");
            assert_eq!(f.n_points, 30);
            assert_eq!(f.exponent, (alpha - 2.0) / (alpha - 1.0));
            assert!((f.eval(1e-3) - (a * 1e-3f64.powf(f.exponent) - b * 1e-3)).abs() < 1e-12);
        }
    }

    #[test]
    fn family_recovers_parameters_from_noisy_data() {
        for &(alpha, a, b) in &FAMILIES {
            for seed in 0..10 {
                let (ps, gs) = family_data(alpha, a, b, 0.01, 100 + seed);
                let f = fit_family(&ps, &gs, alpha).unwrap();
                let ctx = format!("alpha {alpha} seed {seed}: {f:?}");
                assert!(
                    (f.a - a).abs() < 3.0 * f.sigma_a,
                    "A outside 3 sigma, {ctx}"
                );
                assert!(
                    (f.b - b).abs() < 3.0 * f.sigma_b,
                    "B outside 3 sigma, {ctx}"
                );
                assert!(rel(f.a, a) < 0.01, "A off by > 1%, {ctx}");
                assert!(rel(f.b, b) < 0.05, "B off by > 5%, {ctx}");
                // Fit quality: residuals at the 1% noise level of G.
                let rms_g = (gs.iter().map(|g| g * g).sum::<f64>() / gs.len() as f64).sqrt();
                assert!(f.rms_residual < 0.02 * rms_g, "{ctx}");
                assert!(
                    f.sigma_a.is_finite() && f.sigma_a > 0.0 && f.cov_ab.is_finite(),
                    "{ctx}"
                );
                if alpha > 2.0 {
                    assert!(f.r_squared > 0.999, "{ctx}");
                }
            }
        }
    }

    /// Root-mean-square pulls `(estimate - truth)/sigma` of `A` and `B` over
    /// `m` realisations, with noise `G_i -> G_i + 0.01 noise_scale(P_i, G_i) xi`.
    fn family_pulls(
        alpha: f64,
        a: f64,
        b: f64,
        m: u64,
        noise_scale: impl Fn(f64, f64) -> f64,
    ) -> (f64, f64) {
        let e = (alpha - 2.0) / (alpha - 1.0);
        let ps = logspace(1e-7, 1e-2, 30);
        let (mut pull_a, mut pull_b) = (0.0, 0.0);
        for seed in 0..m {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
            let gs: Vec<f64> = ps
                .iter()
                .map(|&p| {
                    let g = a * p.powf(e) - b * p;
                    g + 0.01 * noise_scale(p, g) * normal(&mut rng)
                })
                .collect();
            let f = fit_family(&ps, &gs, alpha).unwrap();
            pull_a += ((f.a - a) / f.sigma_a).powi(2);
            pull_b += ((f.b - b) / f.sigma_b).powi(2);
        }
        ((pull_a / m as f64).sqrt(), (pull_b / m as f64).sqrt())
    }

    #[test]
    fn family_uncertainties_are_calibrated() {
        for &(alpha, a, b) in &FAMILIES {
            let e = (alpha - 2.0) / (alpha - 1.0);
            // Noise of the size the weights assume (A P^e): rms pulls ~ 1
            // (sampling error of an rms over 300 draws ~ 4%).
            let (ra, rb) = family_pulls(alpha, a, b, 300, |p, _| a * p.powf(e));
            assert!(
                (0.85..1.15).contains(&ra) && (0.85..1.15).contains(&rb),
                "alpha {alpha}: rms pulls {ra} {rb}"
            );
            // 1% of G itself: the weighted noise shrinks towards P_0 where G
            // -> 0, i.e. where B is measured, while s^2 pools all points; so
            // sigma_B is conservative and sigma_A ~10% optimistic (measured over
            // 2000 draws: pulls A 1.09-1.13, B 0.58-0.72).
            let (ra, rb) = family_pulls(alpha, a, b, 300, |_, g| g.abs());
            assert!(
                (0.9..1.3).contains(&ra) && (0.45..1.1).contains(&rb),
                "alpha {alpha}: rms pulls {ra} {rb}"
            );
        }
    }

    #[test]
    fn family_weighting_beats_ordinary_least_squares_for_alpha_above_2() {
        // OLS on G is dominated by the highest pressures; 1/P^e weighting uses
        // every decade, so A comes out markedly better.
        for &(alpha, a, b) in &FAMILIES[1..] {
            let (mut err_w, mut err_ols) = (0.0, 0.0);
            for seed in 0..100 {
                let (ps, gs) = family_data(alpha, a, b, 0.01, 5000 + seed);
                let fw = fit_family(&ps, &gs, alpha).unwrap();
                let fo = fit_family_weighted(&ps, &gs, alpha, &[1.0; 30]).unwrap();
                err_w += (fw.a - a).powi(2);
                err_ols += (fo.a - a).powi(2);
            }
            assert!(
                err_w < 0.5 * err_ols,
                "alpha {alpha}: weighted {err_w} vs OLS {err_ols}"
            );
        }
    }

    #[test]
    fn family_fit_through_zero_crossing() {
        // P_0 = 1e-3 inside the range: G changes sign, the fit is unaffected.
        let (alpha, a, b): (f64, f64, f64) = (2.5, 0.5, 50.0);
        let p0 = (a / b).powf(alpha - 1.0);
        assert!(p0 > 1e-7 && p0 < 1e-2);
        let (ps, gs) = family_data(alpha, a, b, 0.01, 7);
        let f = fit_family(&ps, &gs, alpha).unwrap();
        assert!(rel(f.a, a) < 0.01 && rel(f.b, b) < 0.02, "{f:?}");
        assert!(
            (f.a - a).abs() < 3.0 * f.sigma_a && (f.b - b).abs() < 3.0 * f.sigma_b,
            "{f:?}"
        );
    }

    #[test]
    fn family_fit_is_linear_in_the_values() {
        // A = A_a - A_n, B = B_a - B_n over the same pressures.
        let alpha = 3.0;
        let (ps, ga) = family_data(alpha, 3.0, -2.0, 0.01, 11);
        let (_, gn) = family_data(alpha, 2.0, 6.0, 0.01, 12);
        let g: Vec<f64> = ga.iter().zip(&gn).map(|(x, y)| x - y).collect();
        let (f, fa, fn_) = (
            fit_family(&ps, &g, alpha).unwrap(),
            fit_family(&ps, &ga, alpha).unwrap(),
            fit_family(&ps, &gn, alpha).unwrap(),
        );
        assert!(
            (f.a - (fa.a - fn_.a)).abs() < 1e-12 * fa.a.abs(),
            "{f:?} {fa:?} {fn_:?}"
        );
        assert!(
            (f.b - (fa.b - fn_.b)).abs() < 1e-10 * fn_.b.abs(),
            "{f:?} {fa:?} {fn_:?}"
        );
    }

    #[test]
    fn family_two_points_interpolate_with_nan_sigmas() {
        let alpha = 2.5;
        let e = 1.0 / 3.0;
        let ps = [1e-5, 1e-3];
        let gs: Vec<f64> = ps.iter().map(|p: &f64| 0.4 * p.powf(e) - 3.0 * p).collect();
        let f = fit_family(&ps, &gs, alpha).unwrap();
        assert!(rel(f.a, 0.4) < 1e-12 && rel(f.b, 3.0) < 1e-10, "{f:?}");
        assert!(f.sigma_a.is_nan() && f.sigma_b.is_nan() && f.cov_ab.is_nan());
        assert_eq!(f.n_points, 2);
    }

    #[test]
    fn family_degenerate_inputs_give_none() {
        let ps = [1e-5, 1e-4, 1e-3];
        let gs = [0.1, 0.09, 0.05];
        assert!(fit_family(&[], &[], 2.0).is_none());
        assert!(fit_family(&[1e-4], &[0.1], 2.0).is_none());
        assert!(fit_family(&ps, &gs[..2], 2.0).is_none());
        assert!(fit_family(&ps, &[0.1, f64::NAN, 0.05], 2.0).is_none());
        assert!(fit_family(&ps, &[0.1, f64::INFINITY, 0.05], 2.5).is_none());
        assert!(fit_family(&[1e-5, f64::NAN, 1e-3], &gs, 3.0).is_none());
        assert!(fit_family(&[1e-5, 0.0, 1e-3], &gs, 3.0).is_none());
        assert!(fit_family(&[1e-5, -1e-4, 1e-3], &gs, 2.0).is_none());
        assert!(
            fit_family(&[1e-4; 3], &gs, 2.5).is_none(),
            "equal pressures are singular"
        );
        assert!(fit_family(&ps, &gs, f64::NAN).is_none());
        assert!(fit_family(&ps, &gs, 1.0).is_none());
        assert!(fit_family_weighted(&ps, &gs, 2.0, &[1.0, 0.0, 1.0]).is_none());
        assert!(fit_family_weighted(&ps, &gs, 2.0, &[1.0, 1.0]).is_none());
        // Constant G (B = 0) is fine, r_squared undefined.
        let f = fit_family(&ps, &[0.1; 3], 2.0).unwrap();
        assert!(
            rel(f.a, 0.1) < 1e-12 && f.b.abs() < 1e-9 && f.r_squared.is_nan(),
            "{f:?}"
        );
    }

    #[test]
    fn scales_and_collapse_identities() {
        for &(alpha, a, b) in &FAMILIES {
            let s = scales(a, b, alpha).unwrap();
            let e = (alpha - 2.0) / (alpha - 1.0);
            assert!(rel(s.p0, (a / b).powf(alpha - 1.0)) < 1e-12);
            assert!(rel(s.g0, a.powf(alpha - 1.0) * b.powf(2.0 - alpha)) < 1e-12);
            assert!(rel(s.g0, b * s.p0) < 1e-12 && rel(s.g0, a * s.p0.powf(e)) < 1e-12);
            let c = (alpha - 1.5) / (alpha - 1.0);
            for p in logspace(1e-9, 1.0, 25) {
                let g = a * p.powf(e) - b * p;
                let x = p / s.p0;
                assert!(
                    (g / s.g0 - (x.powf(e) - x)).abs() < 1e-12 * (x.powf(e) + x),
                    "alpha {alpha} P {p}"
                );
                let (cx, cy) = collapsed(g, p, &s, alpha);
                assert!(rel(cx, x) < 1e-15);
                let expect = (x.powf(e) - x) * x.powf(-c);
                assert!(
                    (cy - expect).abs() < 1e-12 * (x.powf(e) + x) * x.powf(-c),
                    "alpha {alpha} P {p}"
                );
                // The collapsed curve is x^(-h) - x^h, h = 1/(2(alpha-1)).
                let h = 0.5 / (alpha - 1.0);
                assert!((cy - (x.powf(-h) - x.powf(h))).abs() < 1e-10 * (x.powf(-h) + x.powf(h)));
            }
            // G(P_0) = 0.
            assert!((a * s.p0.powf(e) - b * s.p0).abs() < 1e-14 * s.g0);
        }
        assert!(scales(0.0, 1.0, 2.0).is_none());
        assert!(scales(1.0, 0.0, 2.0).is_none());
        assert!(scales(-1.0, 1.0, 2.5).is_none());
        assert!(scales(1.0, -1.0, 3.0).is_none());
        assert!(scales(f64::NAN, 1.0, 2.0).is_none());
        assert!(scales(1.0, 1.0, f64::NAN).is_none());
        assert!(scales(1e300, 1e-300, 3.0).is_none(), "overflowing P_0");
    }

    #[test]
    fn scales_from_a_fit_collapse_noisy_data() {
        let (alpha, a, b) = FAMILIES[2];
        let (ps, gs) = family_data(alpha, a, b, 0.01, 3);
        let f = fit_family(&ps, &gs, alpha).unwrap();
        let s = scales(f.a, f.b, alpha).unwrap();
        let h = 0.5 / (alpha - 1.0);
        for (&p, &g) in ps.iter().zip(&gs) {
            let (x, y) = collapsed(g, p, &s, alpha);
            let curve = x.powf(-h) - x.powf(h);
            assert!(
                (y - curve).abs() < 0.05 * (x.powf(-h) + x.powf(h)),
                "P {p}: {y} vs {curve}"
            );
        }
    }

    #[test]
    fn power_law_recovers_prefactor_and_exponent() {
        let (c, k) = (2.5, -0.7);
        let xs = logspace(1.0, 1000.0, 20);
        let exact: Vec<f64> = xs.iter().map(|x| c * x.powf(k)).collect();
        let f = fit_power_law(&xs, &exact).unwrap();
        assert!(
            rel(f.prefactor, c) < 1e-12 && rel(f.exponent, k) < 1e-12,
            "{f:?}"
        );
        assert!(
            f.sigma_exponent < 1e-12 && f.sigma_prefactor < 1e-11,
            "{f:?}"
        );
        for seed in 0..10 {
            let mut rng = ChaCha8Rng::seed_from_u64(200 + seed);
            let ys: Vec<f64> = exact
                .iter()
                .map(|y| y * (0.05 * normal(&mut rng)).exp())
                .collect();
            let f = fit_power_law(&xs, &ys).unwrap();
            assert_eq!(f.n_points, 20);
            assert!(
                (f.exponent - k).abs() < 3.0 * f.sigma_exponent,
                "seed {seed}: {f:?}"
            );
            assert!(
                (f.prefactor - c).abs() < 3.0 * f.sigma_prefactor,
                "seed {seed}: {f:?}"
            );
            assert!(
                rel(f.exponent, k) < 0.05 && rel(f.prefactor, c) < 0.08,
                "seed {seed}: {f:?}"
            );
            assert!(rel(f.eval(10.0), c * 10f64.powf(k)) < 0.05);
        }
    }

    #[test]
    fn power_law_edge_cases() {
        assert!(fit_power_law(&[], &[]).is_none());
        assert!(fit_power_law(&[1.0], &[2.0]).is_none());
        assert!(fit_power_law(&[1.0, 2.0], &[2.0]).is_none());
        assert!(fit_power_law(&[1.0, 2.0, 3.0], &[2.0, f64::NAN, 1.0]).is_none());
        assert!(
            fit_power_law(&[2.0, 2.0, 2.0], &[1.0, 2.0, 3.0]).is_none(),
            "equal x"
        );
        assert!(
            fit_power_law(&[1.0, 2.0, 3.0], &[2.0, -1.0, 0.0]).is_none(),
            "one usable point"
        );
        // Two usable points: exact, NaN sigmas; the non-positive ones are skipped.
        let f = fit_power_law(&[1.0, 2.0, 4.0, 0.0], &[3.0, -1.0, 0.75, 5.0]).unwrap();
        assert_eq!(f.n_points, 2);
        assert!(
            rel(f.prefactor, 3.0) < 1e-12 && rel(f.exponent, -1.0) < 1e-12,
            "{f:?}"
        );
        assert!(f.sigma_exponent.is_nan() && f.sigma_prefactor.is_nan());
    }

    const PNORM_TRUE: [(f64, f64, f64, f64, f64); 2] =
        [(0.05, 1e-4, 0.5, 0.0, 2.0), (0.05, 1e-4, 0.5, 0.1, 2.0)];

    fn pnorm_data(t: (f64, f64, f64, f64, f64), noise: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let (g_c, p_c, a, b, p) = t;
        let ps = logspace(1e-7, 1e-2, 40);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let gs = ps
            .iter()
            .map(|&x| pnorm_model(x / p_c, g_c, a, b, p) * (noise * normal(&mut rng)).exp())
            .collect();
        (ps, gs)
    }

    #[test]
    fn pnorm_model_limits_and_symmetry() {
        let (g_c, a, b, p) = (0.05, 0.5, 0.1, 2.0);
        assert!(rel(pnorm_model(1.0, g_c, a, b, p), g_c * 2f64.powf(0.5)) < 1e-14);
        // Asymptotes, corrections ~ x^(-p(a-b))/p = 1e-32 here.
        assert!(rel(pnorm_model(1e40, g_c, a, b, p), g_c * 1e40f64.powf(a)) < 1e-12);
        assert!(rel(pnorm_model(1e-40, g_c, a, b, p), g_c * 1e-40f64.powf(b)) < 1e-12);
        for x in logspace(1e-6, 1e6, 13) {
            let direct = g_c
                * x.powf((a + b) / 2.0)
                * (x.powf(p * (a - b) / 2.0) + x.powf(-p * (a - b) / 2.0)).powf(1.0 / p);
            assert!(rel(pnorm_model(x, g_c, a, b, p), direct) < 1e-12, "x {x}");
            assert!(rel(pnorm_model(x, g_c, b, a, p), pnorm_model(x, g_c, a, b, p)) < 1e-14);
        }
        // No overflow far out.
        assert!(pnorm_model(1e300, 1.0, 0.5, 0.0, 50.0).is_finite());
        assert!(pnorm_model(0.0, g_c, a, b, p).is_nan());
        assert!(pnorm_model(-1.0, g_c, a, b, p).is_nan());
        assert!(pnorm_model(1.0, f64::NAN, a, b, p).is_nan());
    }

    #[test]
    fn pnorm_analytic_jacobian_matches_finite_differences() {
        let th = Theta::new(0.05f64.ln(), 1e-4f64.ln(), 0.5, 0.1, 2f64.ln());
        for lp in [-16.0, -11.0, -9.2, -8.0, -5.0] {
            let (_, grad) = pnorm_log_and_grad(lp, &th);
            for j in 0..5 {
                let h = 1e-6;
                let (mut tp, mut tm) = (th, th);
                tp[j] += h;
                tm[j] -= h;
                let fd =
                    (pnorm_log_and_grad(lp, &tp).0 - pnorm_log_and_grad(lp, &tm).0) / (2.0 * h);
                assert!(
                    (fd - grad[j]).abs() < 1e-7 * (1.0 + grad[j].abs()),
                    "ln P {lp}, j {j}: {fd} vs {}",
                    grad[j]
                );
            }
        }
    }

    #[test]
    fn pnorm_exact_data_is_recovered() {
        for t in PNORM_TRUE {
            let (ps, gs) = pnorm_data(t, 0.0, 0);
            let f = fit_pnorm(&ps, &gs).unwrap();
            let (g_c, p_c, a, b, p) = t;
            assert!(f.converged, "{f:?}");
            assert!(f.rms_log_residual < 1e-8, "{f:?}");
            assert!(
                rel(f.g_c, g_c) < 1e-6 && rel(f.p_c, p_c) < 1e-6 && rel(f.p, p) < 1e-6,
                "{f:?}"
            );
            assert!((f.a - a).abs() < 1e-7 && (f.b - b).abs() < 1e-7, "{f:?}");
            assert_eq!(f.n_points, 40);
        }
    }

    /// Relative errors (absolute for a zero truth) and pulls of one fit.
    fn pnorm_errors(f: &PNormFit, t: (f64, f64, f64, f64, f64)) -> ([f64; 5], [f64; 5]) {
        let truth = [t.0, t.1, t.2, t.3, t.4];
        let est = [f.g_c, f.p_c, f.a, f.b, f.p];
        let err = std::array::from_fn(|j| {
            if truth[j] == 0.0 {
                est[j]
            } else {
                (est[j] - truth[j]) / truth[j]
            }
        });
        let pull = std::array::from_fn(|j| (est[j] - truth[j]) / f.sigma[j]);
        (err, pull)
    }

    #[test]
    fn pnorm_recovers_parameters_from_noisy_data() {
        // The study's case: a = 0.5, b = 0, P_c = 1e-4, G_c = 0.05, p = 2, 40
        // points over 1e-7..1e-2, 2% log-normal noise. Per realisation, what
        // held in every one of 2000 trial draws: convergence, a within 10%
        // (largest error 8%), |b| < 0.03 (0.02), G_c within 15% (11%); and
        // every parameter within 4 sigma, the residual at the noise level.
        let t = PNORM_TRUE[0];
        for seed in 0..20 {
            let (ps, gs) = pnorm_data(t, 0.02, 300 + seed);
            let f = fit_pnorm(&ps, &gs).unwrap();
            let ctx = format!("seed {seed}: {f:?}");
            let (err, pull) = pnorm_errors(&f, t);
            assert!(f.converged && f.iterations < 100, "{ctx}");
            assert!(err[2].abs() < 0.10, "a, {ctx}");
            assert!(err[3].abs() < 0.03, "b, {ctx}");
            assert!(err[0].abs() < 0.15, "G_c, {ctx}");
            assert!(pull.iter().all(|z| z.abs() < 4.0), "pulls {pull:?}, {ctx}");
            assert!(f.sigma.iter().all(|s| s.is_finite() && *s > 0.0), "{ctx}");
            // sqrt(35/40) 0.02 = 0.0187 expected, spread ~0.0022.
            assert!(
                f.rms_log_residual > 0.010 && f.rms_log_residual < 0.030,
                "{ctx}"
            );
        }
    }

    #[test]
    fn pnorm_noisy_ensemble_accuracy_and_calibration() {
        // P_c and p are the least determined parameters: at 2% noise
        // sigma(P_c)/P_c ~ 7.7% (b = 0) and 14% (b = 0.1), sigma(p)/p ~ 11% and
        // 16%, and the estimator attains these bounds (rms pulls ~ 1), so
        // "P_c within 10%" holds in ~82% of realisations for b = 0, not all.
        // Asserted over an ensemble of 200: rms errors, the fraction within the
        // tolerances, and the calibration of the sigmas.
        // (rms rel. error limits [G_c, P_c, a, b (absolute), p], min fraction
        // with P_c within 10%, min fraction with p within 30%)
        let cases = [
            ([0.05, 0.10, 0.05, 0.01, 0.15], 0.75, 0.97),
            ([0.06, 0.18, 0.05, 0.10, 0.22], 0.45, 0.88),
        ];
        for (t, (limits, frac_pc, frac_p)) in PNORM_TRUE.into_iter().zip(cases) {
            let m = 200;
            let (mut se, mut sp) = ([0.0; 5], [0.0; 5]);
            let (mut pc_ok, mut p_ok) = (0, 0);
            for seed in 0..m {
                let (ps, gs) = pnorm_data(t, 0.02, 10_000 + seed);
                let f = fit_pnorm(&ps, &gs).unwrap();
                assert!(f.converged, "{t:?} seed {seed}: {f:?}");
                let (err, pull) = pnorm_errors(&f, t);
                for j in 0..5 {
                    se[j] += err[j] * err[j];
                    sp[j] += pull[j] * pull[j];
                }
                pc_ok += usize::from(err[1].abs() < 0.10);
                p_ok += usize::from(err[4].abs() < 0.30);
            }
            let rms = |s: f64| (s / m as f64).sqrt();
            for j in 0..5 {
                assert!(
                    rms(se[j]) < limits[j],
                    "{t:?}: param {j} rms error {}",
                    rms(se[j])
                );
                assert!(
                    (0.85..1.2).contains(&rms(sp[j])),
                    "{t:?}: param {j} rms pull {}",
                    rms(sp[j])
                );
            }
            let (fpc, fp) = (pc_ok as f64 / m as f64, p_ok as f64 / m as f64);
            assert!(
                fpc > frac_pc && fp > frac_p,
                "{t:?}: P_c within 10% in {fpc}, p within 30% in {fp}"
            );
        }
    }

    #[test]
    fn pnorm_low_noise_meets_tolerances_in_every_realisation() {
        // At 0.5% noise (sigma(P_c)/P_c ~ 1.9%) a, P_c, G_c within 10% and p
        // within 30% in every realisation (largest errors over 2000 trial
        // draws: 1.8%, 6.9%, 2.4%, 10%).
        let t = PNORM_TRUE[0];
        for seed in 0..50 {
            let (ps, gs) = pnorm_data(t, 0.005, 700 + seed);
            let f = fit_pnorm(&ps, &gs).unwrap();
            let (err, _) = pnorm_errors(&f, t);
            let ctx = format!("seed {seed}: {f:?}");
            assert!(f.converged, "{ctx}");
            assert!(
                err[2].abs() < 0.10 && err[1].abs() < 0.10 && err[0].abs() < 0.10,
                "{ctx}"
            );
            assert!(err[4].abs() < 0.30 && err[3].abs() < 0.01, "{ctx}");
        }
    }

    #[test]
    fn pnorm_skips_nonpositive_g_and_reports_order_a_ge_b() {
        let t = PNORM_TRUE[1];
        let (ps, mut gs) = pnorm_data(t, 0.0, 0);
        gs[0] = -1e-3;
        gs[5] = 0.0;
        let f = fit_pnorm(&ps, &gs).unwrap();
        assert_eq!(f.n_points, 38);
        assert!(
            f.a >= f.b && (f.a - 0.5).abs() < 1e-6 && (f.b - 0.1).abs() < 1e-6,
            "{f:?}"
        );
        // Decreasing G(P) with a convex log-log shape: a = -0.1 > b = -0.5.
        let gd: Vec<f64> = ps
            .iter()
            .map(|&x| pnorm_model(x / 1e-4, 0.05, -0.1, -0.5, 2.0))
            .collect();
        let f = fit_pnorm(&ps, &gd).unwrap();
        assert!(
            (f.a + 0.1).abs() < 1e-6 && (f.b + 0.5).abs() < 1e-6,
            "{f:?}"
        );
        assert!(rel(f.eval(3e-5), pnorm_model(0.3, 0.05, -0.1, -0.5, 2.0)) < 1e-8);
    }

    #[test]
    fn pnorm_degenerate_inputs_give_none_or_finite_results() {
        assert!(fit_pnorm(&[], &[]).is_none());
        assert!(fit_pnorm(&[1e-4], &[0.1]).is_none());
        assert!(
            fit_pnorm(&[1e-5, 1e-4, 1e-3, 1e-2], &[0.1, 0.1, 0.2, 0.3]).is_none(),
            "4 points"
        );
        let ps = logspace(1e-7, 1e-2, 10);
        let mut gs = vec![0.1; 10];
        assert!(fit_pnorm(&ps, &gs[..9]).is_none());
        gs[3] = f64::NAN;
        assert!(fit_pnorm(&ps, &gs).is_none());
        gs[3] = 0.1;
        assert!(fit_pnorm(&[1e-4; 10], &gs).is_none(), "equal pressures");
        assert!(fit_pnorm(&ps, &[-0.1; 10]).is_none(), "no positive G");
        // A pure power law has no crossover: must not panic, fits the data,
        // and P_c / p come out undetermined.
        let pl: Vec<f64> = ps.iter().map(|p| 2.0 * p.powf(0.3)).collect();
        let f = fit_pnorm(&ps, &pl).unwrap();
        assert!(f.rms_log_residual < 1e-6, "{f:?}");
        for x in [1e-6, 1e-3] {
            assert!(rel(f.eval(x), 2.0 * x.powf(0.3)) < 1e-5, "{f:?}");
        }
        // Constant G likewise.
        let f = fit_pnorm(&ps, &[0.1; 10]).unwrap();
        assert!(rel(f.eval(1e-5), 0.1) < 1e-6, "{f:?}");
    }
}
