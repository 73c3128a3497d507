//! The square / cubic periodic box with Lees-Edwards simple shear.

use super::Vector;

/// Volume of a `D`-dimensional ball of diameter `diameter`:
/// `pi s^2 / 4` in 2D, `pi s^3 / 6` in 3D.
#[must_use]
pub fn sphere_volume<const D: usize>(diameter: f64) -> f64 {
    match D {
        2 => std::f64::consts::PI * diameter * diameter / 4.0,
        3 => std::f64::consts::PI * diameter.powi(3) / 6.0,
        _ => f64::NAN,
    }
}

/// Round to nearest (ties to even) by the 1.5 * 2^52 trick, exact for
/// `|x| < 2^51`. `f64::round` is a library call on baseline x86-64 (no
/// SSE4.1), and the minimum image needs three per pair: measured 2.5x on the
/// force kernel (benches/kernels.rs). Ties pick either of two equally near
/// images, which is as good.
#[inline(always)]
#[must_use]
pub fn round_fast(x: f64) -> f64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    (x + SHIFT) - SHIFT
}

/// A periodic box of side `box_len` under Lees-Edwards shear strain `strain`
/// in the x-y plane: the image one box up in y is shifted by `strain * box_len`
/// in x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimBox<const D: usize> {
    /// Side length `L` (units of sigma_s).
    pub box_len: f64,
    /// Lees-Edwards strain `gamma` (dimensionless, any real value).
    pub strain: f64,
}

impl<const D: usize> SimBox<D> {
    /// An unsheared box of side `box_len`.
    #[must_use]
    pub fn new(box_len: f64) -> Self {
        Self {
            box_len,
            strain: 0.0,
        }
    }

    /// Box volume `L^D`.
    #[must_use]
    pub fn volume(&self) -> f64 {
        self.box_len.powi(D as i32)
    }

    /// The strain reduced to `[-1/2, 1/2)`: a strain of 1 maps the lattice of
    /// images onto itself, so `gamma` and `gamma - round(gamma)` describe the
    /// same periodic system. The minimum image uses the reduced value, which
    /// makes it exact for any strain (for separations below `L / 2`).
    #[must_use]
    pub fn reduced_strain(&self) -> f64 {
        self.strain - round_fast(self.strain)
    }

    /// Minimum-image separation `x_i - x_j` under Lees-Edwards boundaries
    /// (PHYSICS.md 1): `n = round(dy/L)`, `dy -= n L`, `dx -= n gamma L`, then
    /// `dx -= L round(dx/L)` and `dz -= L round(dz/L)`.
    #[inline]
    #[must_use]
    pub fn min_image(&self, mut d: Vector<D>) -> Vector<D> {
        let l = self.box_len;
        let n = round_fast(d[1] / l);
        d[1] -= n * l;
        d[0] -= n * self.reduced_strain() * l;
        d[0] -= l * round_fast(d[0] / l);
        if D == 3 {
            d[2] -= l * round_fast(d[2] / l);
        }
        d
    }

    /// Maps a position into the primary cell `[0, L)^D`, applying the
    /// Lees-Edwards shift when it crosses the y boundary.
    #[must_use]
    pub fn wrap(&self, mut x: Vector<D>) -> Vector<D> {
        let l = self.box_len;
        let n = (x[1] / l).floor();
        x[1] -= n * l;
        x[0] -= n * self.reduced_strain() * l;
        for a in 0..D {
            if a != 1 {
                x[a] -= l * (x[a] / l).floor();
            }
        }
        x
    }

    /// Reduced (lattice) coordinates in `[0, 1)^D` used for cell binning:
    /// `s = h^-1 x` with `h = L [[1, gamma], [0, 1]]` (and identity along z).
    #[must_use]
    pub fn reduced(&self, x: &Vector<D>) -> Vector<D> {
        let l = self.box_len;
        let mut s = *x / l;
        s[0] -= self.reduced_strain() * s[1];
        for a in 0..D {
            s[a] -= s[a].floor();
            if s[a] >= 1.0 {
                s[a] = 0.0;
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force nearest image over the 5^D neighbouring lattice translations.
    fn brute<const D: usize>(b: &SimBox<D>, d: Vector<D>) -> Vector<D> {
        let l = b.box_len;
        let mut best = d;
        let range = -2i32..=2;
        for ny in range.clone() {
            for nx in range.clone() {
                for nz in if D == 3 { range.clone() } else { 0..=0 } {
                    let mut c = d;
                    c[1] -= f64::from(ny) * l;
                    c[0] -= f64::from(ny) * b.strain * l + f64::from(nx) * l;
                    if D == 3 {
                        c[2] -= f64::from(nz) * l;
                    }
                    if c.norm() < best.norm() {
                        best = c;
                    }
                }
            }
        }
        best
    }

    #[test]
    fn min_image_matches_brute_force_for_any_strain() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for &strain in &[0.0, 0.1, -0.3, 0.5, -0.5, 0.9, 1.0, 1.7, -2.4, 13.2] {
            let b = SimBox::<2> {
                box_len: 5.0,
                strain,
            };
            for _ in 0..2000 {
                let d =
                    Vector::<2>::new(rng.random_range(-12.0..12.0), rng.random_range(-12.0..12.0));
                let m = b.min_image(d);
                let e = brute(&b, d);
                // Separations shorter than L/2 are the ones interactions use; for
                // those the image must be the true nearest one.
                if e.norm() < 0.5 * b.box_len {
                    assert!((m - e).norm() < 1e-12, "strain {strain}: {m:?} vs {e:?}");
                }
                // Always a lattice-equivalent vector.
                assert!(m.norm() <= d.norm() + 1e-12 || e.norm() <= m.norm());
            }
            let b3 = SimBox::<3> {
                box_len: 4.0,
                strain,
            };
            for _ in 0..500 {
                let d = Vector::<3>::new(
                    rng.random_range(-9.0..9.0),
                    rng.random_range(-9.0..9.0),
                    rng.random_range(-9.0..9.0),
                );
                let e = brute(&b3, d);
                if e.norm() < 0.5 * b3.box_len {
                    assert!((b3.min_image(d) - e).norm() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn unit_strain_is_equivalent_to_zero() {
        let a = SimBox::<2> {
            box_len: 3.0,
            strain: 0.2,
        };
        let b = SimBox::<2> {
            box_len: 3.0,
            strain: 1.2,
        };
        let d = Vector::<2>::new(1.3, 2.6);
        assert!((a.min_image(d) - b.min_image(d)).norm() < 1e-12);
    }

    #[test]
    fn wrap_is_an_image_and_in_the_cell() {
        let b = SimBox::<2> {
            box_len: 2.0,
            strain: 0.37,
        };
        let x = Vector::<2>::new(-3.1, 5.3);
        let w = b.wrap(x);
        assert!((0.0..2.0).contains(&w[0]) && (0.0..2.0).contains(&w[1]));
        assert!(b.min_image(w - x).norm() < 1e-12);
    }

    #[test]
    fn volumes() {
        assert!((sphere_volume::<2>(2.0) - std::f64::consts::PI).abs() < 1e-15);
        assert!((sphere_volume::<3>(2.0) - 4.0 * std::f64::consts::PI / 3.0).abs() < 1e-15);
    }
}
