//! The power-law repulsion `U(r) = (eps/alpha) (1 - r/sigma)^alpha` (PHYSICS.md 1).

/// How `delta^(alpha-1)` is evaluated: exact fast paths for the studied
/// exponents, `powf` otherwise.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Exponent {
    /// alpha = 2: linear springs.
    Two,
    /// alpha = 5/2: Hertzian.
    FiveHalves,
    /// alpha = 3.
    Three,
    /// Any other alpha >= 2.
    General,
}

/// One pair's potential and its first two radial derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairTerms {
    /// `U(r)`.
    pub energy: f64,
    /// `U'(r) = -(eps/sigma) delta^(alpha-1)` (negative: repulsive).
    pub du: f64,
    /// `U''(r) = (alpha-1) (eps/sigma^2) delta^(alpha-2)`.
    pub d2u: f64,
}

/// Power-law repulsion with exponent `alpha >= 2` and `eps = 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLaw {
    alpha: f64,
    kind: Exponent,
}

impl PowerLaw {
    /// The potential with exponent `alpha`; `None` unless `alpha >= 2` and finite.
    #[must_use]
    pub fn new(alpha: f64) -> Option<Self> {
        if !(alpha.is_finite() && alpha >= 2.0) {
            return None;
        }
        let kind = if alpha == 2.0 {
            Exponent::Two
        } else if alpha == 2.5 {
            Exponent::FiveHalves
        } else if alpha == 3.0 {
            Exponent::Three
        } else {
            Exponent::General
        };
        Some(Self { alpha, kind })
    }

    /// The exponent alpha.
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// `delta^(alpha-1)` for `delta >= 0` (0 at `delta = 0`: alpha > 1).
    #[inline]
    #[must_use]
    pub fn pow_am1(&self, delta: f64) -> f64 {
        match self.kind {
            Exponent::Two => delta,
            Exponent::FiveHalves => delta * delta.sqrt(),
            Exponent::Three => delta * delta,
            Exponent::General => delta.powf(self.alpha - 1.0),
        }
    }

    /// `U'(r)` only (the force kernel), for `r < sigma`; zero otherwise.
    #[inline]
    #[must_use]
    pub fn du(&self, r: f64, sigma: f64) -> f64 {
        let delta = 1.0 - r / sigma;
        if delta <= 0.0 {
            return 0.0;
        }
        -self.pow_am1(delta) / sigma
    }

    /// Energy and derivatives of one pair at distance `r` with contact
    /// distance `sigma`; all zero when `r >= sigma`.
    #[inline]
    #[must_use]
    pub fn pair(&self, r: f64, sigma: f64) -> PairTerms {
        let delta = 1.0 - r / sigma;
        if delta <= 0.0 {
            return PairTerms {
                energy: 0.0,
                du: 0.0,
                d2u: 0.0,
            };
        }
        let p1 = self.pow_am1(delta);
        let p2 = if self.kind == Exponent::Two {
            1.0
        } else {
            p1 / delta
        };
        PairTerms {
            energy: delta * p1 / self.alpha,
            du: -p1 / sigma,
            d2u: (self.alpha - 1.0) * p2 / (sigma * sigma),
        }
    }
}

impl PowerLaw {
    /// The pair terms of a *network* contact continued through zero overlap
    /// (issue 18 item 3): the even energy
    /// `U_c(delta) = (eps/alpha) |delta|^alpha`, `delta = 1 - r/sigma`, so
    /// that `U_c'(r) = -(eps/sigma) sgn(delta) |delta|^(alpha-1)` (the odd
    /// extension of the force: a stretched contact pulls its two particles
    /// together) and `U_c''(r) = (alpha-1) (eps/sigma^2) |delta|^(alpha-2) >= 0`.
    /// Equal to [`Self::pair`] for `delta > 0`. For alpha = 2 it is the
    /// harmonic `delta^2/2` on both sides; for alpha > 2 the radial
    /// stiffness vanishes at `delta = 0`. Used at fixed network only
    /// (`crate::elastic::newton_fixed`), where the family is continued past a
    /// contact's opening so that the overlap, as an event function, can be
    /// bracketed with balanced states on both sides of its root.
    #[inline]
    #[must_use]
    pub fn continued(&self, r: f64, sigma: f64) -> PairTerms {
        let delta = 1.0 - r / sigma;
        let a = delta.abs();
        let p1 = self.pow_am1(a);
        let p2 = if self.kind == Exponent::Two {
            1.0
        } else if a > 0.0 {
            p1 / a
        } else {
            0.0
        };
        PairTerms {
            energy: a * p1 / self.alpha,
            du: -delta.signum() * p1 / sigma,
            d2u: (self.alpha - 1.0) * p2 / (sigma * sigma),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        for alpha in [2.0, 2.5, 3.0, 2.2, 4.0] {
            let u = PowerLaw::new(alpha).expect("valid alpha");
            let sigma = 1.2;
            for r in [0.9, 1.0, 1.1, 1.19] {
                let h = 1e-6;
                let t = u.pair(r, sigma);
                let fd1 = (u.pair(r + h, sigma).energy - u.pair(r - h, sigma).energy) / (2.0 * h);
                let fd2 = (u.pair(r + h, sigma).du - u.pair(r - h, sigma).du) / (2.0 * h);
                assert!(
                    (t.du - fd1).abs() < 1e-8 * (1.0 + t.du.abs()),
                    "alpha {alpha} r {r}"
                );
                assert!(
                    (t.d2u - fd2).abs() < 1e-6 * (1.0 + t.d2u.abs()),
                    "alpha {alpha} r {r}"
                );
                assert_eq!(t.du, u.du(r, sigma));
            }
            assert_eq!(
                u.pair(1.2, sigma),
                PairTerms {
                    energy: 0.0,
                    du: 0.0,
                    d2u: 0.0
                }
            );
        }
    }

    #[test]
    fn continued_terms_are_even_and_match_finite_differences_across_contact() {
        for alpha in [2.0, 2.5, 3.0, 2.2] {
            let u = PowerLaw::new(alpha).expect("valid alpha");
            let sigma = 1.2;
            // Both sides of r = sigma, and the overlapping side equal to pair().
            for r in [1.1, 1.19, 1.199, 1.201, 1.21, 1.3] {
                let h = 1e-7;
                let t = u.continued(r, sigma);
                let fd1 = (u.continued(r + h, sigma).energy - u.continued(r - h, sigma).energy)
                    / (2.0 * h);
                let fd2 = (u.continued(r + h, sigma).du - u.continued(r - h, sigma).du) / (2.0 * h);
                assert!(
                    (t.du - fd1).abs() < 1e-7 * (1e-3 + t.du.abs()),
                    "alpha {alpha} r {r}: {} {fd1}",
                    t.du
                );
                assert!(
                    (t.d2u - fd2).abs() < 1e-5 * (1e-2 + t.d2u.abs()),
                    "alpha {alpha} r {r}: {} {fd2}",
                    t.d2u
                );
                assert!(t.d2u >= 0.0);
                if r < sigma {
                    assert_eq!(t, u.pair(r, sigma));
                }
                // Even in delta: the mirror distance has the same energy and
                // stiffness, and the opposite force (to the rounding of
                // delta = 1 - r/sigma, eps/|delta| relative).
                let m = u.continued(2.0 * sigma - r, sigma);
                let tol = 8.0 * f64::EPSILON / (1.0 - r / sigma).abs();
                assert!(
                    (m.energy - t.energy).abs() <= alpha * tol * t.energy,
                    "alpha {alpha} r {r}"
                );
                assert!(
                    (m.du + t.du).abs() <= alpha * tol * t.du.abs(),
                    "alpha {alpha} r {r}"
                );
                assert!(
                    (m.d2u - t.d2u).abs() <= alpha * tol * t.d2u.abs(),
                    "alpha {alpha} r {r}"
                );
            }
            // At zero overlap: no force; the harmonic keeps its stiffness.
            let z = u.continued(sigma, sigma);
            assert_eq!(z.du, 0.0);
            assert_eq!(
                z.d2u,
                if alpha == 2.0 {
                    1.0 / (sigma * sigma)
                } else {
                    0.0
                }
            );
        }
    }

    #[test]
    fn closed_forms() {
        let u = PowerLaw::new(2.0).expect("valid");
        let t = u.pair(0.9, 1.0);
        assert!((t.energy - 0.005).abs() < 1e-15);
        assert!((t.du + 0.1).abs() < 1e-15);
        assert_eq!(t.d2u, 1.0);
        assert!(PowerLaw::new(1.9).is_none());
        assert!(PowerLaw::new(f64::NAN).is_none());
    }
}
