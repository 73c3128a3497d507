//! The periodic cell as the view draws it: positions wrapped into the
//! Lees-Edwards cell `[0, L)^d`, and the periodic images of disks and contact
//! segments that reach into it, so that inside the drawn frame the picture is
//! that of the infinite periodic packing.
//!
//! The convention is the simulator's (`jamrec-sim`'s `space::SimBox`, read
//! from the messages only): the image one box up in `y` is shifted by
//! `gamma L` in `x`, with `gamma` the strain reduced to `[-1/2, 1/2)`, so the
//! lattice of images is spanned by `L e_x`, `L e_y + gamma L e_x` (and
//! `L e_z` in 3D).

/// A point or vector of the view (the third component is 0 in 2D).
pub type Point = [f64; 3];

/// The Lees-Edwards cell of one recorded state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Dimension, 2 or 3.
    pub dim: usize,
    /// Side length `L`.
    pub box_len: f64,
    /// The strain reduced to `[-1/2, 1/2)`.
    pub reduced_strain: f64,
}

impl Cell {
    /// The cell of a state of side `box_len` at strain `strain` (any real
    /// value; a unit strain maps the lattice of images onto itself).
    #[must_use]
    pub fn new(dim: usize, box_len: f64, strain: f64) -> Self {
        Self {
            dim,
            box_len,
            reduced_strain: strain - strain.round(),
        }
    }

    /// A position (`dim` components) as a [`Point`].
    #[must_use]
    pub fn point(&self, x: &[f64]) -> Point {
        [x[0], x[1], if self.dim == 3 { x[2] } else { 0.0 }]
    }

    /// The lattice translation `n_x L e_x + n_y (L e_y + gamma L e_x) + n_z L e_z`.
    #[must_use]
    pub fn translation(&self, n: [i32; 3]) -> Point {
        let l = self.box_len;
        let [nx, ny, nz] = n.map(f64::from);
        [
            (nx + ny * self.reduced_strain) * l,
            ny * l,
            if self.dim == 3 { nz * l } else { 0.0 },
        ]
    }

    /// The translations to the neighbouring cells, `n` in `{-1, 0, 1}^d`
    /// less 0: 8 in 2D, 26 in 3D. With `|gamma| <= 1/2` they hold every
    /// image of a point of the cell that lies within `L / 2` of it.
    #[must_use]
    pub fn neighbour_shifts(&self) -> Vec<Point> {
        let zs: &[i32] = if self.dim == 3 { &[-1, 0, 1] } else { &[0] };
        let mut out = Vec::with_capacity(26);
        for &nz in zs {
            for ny in -1..=1 {
                for nx in -1..=1 {
                    if (nx, ny, nz) != (0, 0, 0) {
                        out.push(self.translation([nx, ny, nz]));
                    }
                }
            }
        }
        out
    }

    /// Maps a position into the cell `[0, L)^d`, shifting `x` by `gamma L`
    /// per crossing of the `y` boundary.
    #[must_use]
    pub fn wrap(&self, x: &[f64]) -> Point {
        let l = self.box_len;
        let mut p = self.point(x);
        let ny = (p[1] / l).floor();
        p[1] -= ny * l;
        p[0] -= ny * self.reduced_strain * l;
        p[0] -= l * (p[0] / l).floor();
        p[2] -= l * (p[2] / l).floor();
        // Rounding can leave a coordinate of -0.0 + L = L exactly.
        p.map(|c| if c >= l { 0.0 } else { c })
    }

    /// The minimum-image separation of `d = x_i - x_j` (exact for
    /// separations below `L / 2`).
    #[must_use]
    pub fn min_image(&self, mut d: Point) -> Point {
        let l = self.box_len;
        let n = (d[1] / l).round();
        d[1] -= n * l;
        d[0] -= n * self.reduced_strain * l;
        d[0] -= l * (d[0] / l).round();
        d[2] -= l * (d[2] / l).round();
        d
    }

    /// The squared distance from `p` to the closed cell `[0, L]^d`.
    #[must_use]
    pub fn distance_sq(&self, p: Point) -> f64 {
        let l = self.box_len;
        p.iter()
            .take(self.dim)
            .map(|&c| {
                let e = c - c.clamp(0.0, l);
                e * e
            })
            .sum()
    }

    /// The images, other than itself, of a disk (ball) of radius `radius`
    /// centred at `centre` in the cell that reach into the cell: the copies
    /// drawn where a disk crosses an edge (several at a corner).
    pub fn disk_images(&self, centre: Point, radius: f64) -> impl Iterator<Item = Point> + '_ {
        let shifts = self.neighbour_shifts();
        shifts
            .into_iter()
            .map(move |t| add(centre, t))
            .filter(move |&q| self.distance_sq(q) < radius * radius)
    }

    /// The translates, other than itself, of the segment `[a, b]` (`a` in the
    /// cell, `|b - a| < L / 2`) whose bounding box (grown by `pad`, the
    /// half-width drawn) meets the cell: where a contact crosses an edge, the
    /// segment from the image of `i` near `j` to `j`.
    pub fn segment_images(
        &self,
        a: Point,
        b: Point,
        pad: f64,
    ) -> impl Iterator<Item = [Point; 2]> + '_ {
        let l = self.box_len;
        let dim = self.dim;
        self.neighbour_shifts()
            .into_iter()
            .map(move |t| [add(a, t), add(b, t)])
            .filter(move |[p, q]| {
                (0..dim).all(|k| p[k].min(q[k]) - pad < l && p[k].max(q[k]) + pad > 0.0)
            })
    }
}

/// `a + b`.
#[must_use]
pub fn add(a: Point, b: Point) -> Point {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
#[must_use]
pub fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (the crate has no dependencies to
    /// draw on): xorshift64*, uniform in `[0, 1)`.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn norm_sq(d: Point) -> f64 {
        d.iter().map(|c| c * c).sum()
    }

    /// Every lattice translation with `|n_a| <= 2`.
    fn far_shifts(cell: &Cell) -> Vec<Point> {
        let r: Vec<i32> = (-2..=2).collect();
        let zs: &[i32] = if cell.dim == 3 { &r } else { &[0] };
        let mut out = Vec::new();
        for &nz in zs {
            for &ny in &r {
                for &nx in &r {
                    out.push(cell.translation([nx, ny, nz]));
                }
            }
        }
        out
    }

    fn cells() -> Vec<Cell> {
        let mut out = Vec::new();
        for dim in [2, 3] {
            for strain in [0.0, 0.13, -0.37, 0.5, 1.81, -2.46] {
                out.push(Cell::new(dim, 4.0, strain));
            }
        }
        out
    }

    #[test]
    fn wrap_lands_in_the_cell_on_an_image() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for cell in cells() {
            for _ in 0..500 {
                let x: Vec<f64> = (0..cell.dim).map(|_| 40.0 * rng.next() - 20.0).collect();
                let p = cell.wrap(&x);
                assert!(
                    p.iter()
                        .take(cell.dim)
                        .all(|&c| (0.0..cell.box_len).contains(&c))
                );
                // p - x is a lattice translation: its minimum image is 0.
                let d = cell.min_image(sub(p, cell.point(&x)));
                assert!(norm_sq(d) < 1e-20, "{cell:?}: {x:?} -> {p:?}");
            }
        }
    }

    /// Inside the cell the drawn disks (each particle and its images) cover a
    /// point exactly when a disk of the infinite periodic packing does, for
    /// every particle: the picture in the frame is periodic.
    #[test]
    fn disks_and_their_images_cover_the_cell_as_the_periodic_packing_does() {
        let mut rng = Rng(7);
        for cell in cells() {
            let l = cell.box_len;
            let centres: Vec<(Point, f64)> = (0..40)
                .map(|_| {
                    let x: Vec<f64> = (0..cell.dim).map(|_| 3.0 * l * rng.next() - l).collect();
                    (cell.wrap(&x), 0.3 + 0.5 * rng.next())
                })
                .collect();
            let far = far_shifts(&cell);
            for _ in 0..400 {
                // Points of the closed cell, boundary included.
                let q: Vec<f64> = (0..cell.dim)
                    .map(|_| (1.1 * rng.next() - 0.05).clamp(0.0, 1.0) * l)
                    .collect();
                let q = cell.point(&q);
                for &(c, r) in &centres {
                    let covers = |p: Point| norm_sq(sub(q, p)) < r * r;
                    let drawn = covers(c) || cell.disk_images(c, r).any(covers);
                    let periodic = far.iter().any(|&t| covers(add(c, t)));
                    assert_eq!(
                        drawn, periodic,
                        "{cell:?}: disk at {c:?}, r {r}, point {q:?}"
                    );
                }
            }
        }
    }

    /// The distance from `q` to the segment `[a, b]`, squared.
    fn segment_distance_sq(q: Point, [a, b]: [Point; 2]) -> f64 {
        let ab = sub(b, a);
        let t = (0..3).map(|k| (q[k] - a[k]) * ab[k]).sum::<f64>() / norm_sq(ab);
        let t = t.clamp(0.0, 1.0);
        norm_sq(sub(
            q,
            [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]],
        ))
    }

    /// The same for contact segments: a segment from `i` to the nearest image
    /// of `j` and its translates reaching into the cell draw, inside the
    /// cell, what the periodic network draws (to the drawn half-width).
    #[test]
    fn contact_segments_and_their_images_draw_the_periodic_network_in_the_cell() {
        let mut rng = Rng(11);
        let width = 0.05;
        for cell in cells() {
            let l = cell.box_len;
            let far = far_shifts(&cell);
            for _ in 0..60 {
                let xi: Vec<f64> = (0..cell.dim).map(|_| l * rng.next()).collect();
                let a = cell.wrap(&xi);
                let sep: Point = [0, 1, 2].map(|k| {
                    if k < cell.dim {
                        1.6 * rng.next() - 0.8
                    } else {
                        0.0
                    }
                });
                let b = add(a, sep);
                let images: Vec<[Point; 2]> = cell.segment_images(a, b, width).collect();
                for _ in 0..200 {
                    let q: Vec<f64> = (0..cell.dim).map(|_| l * rng.next()).collect();
                    let q = cell.point(&q);
                    let near = |s: [Point; 2]| segment_distance_sq(q, s) < width * width;
                    let drawn = near([a, b]) || images.iter().any(|&s| near(s));
                    let periodic = far.iter().any(|&t| near([add(a, t), add(b, t)]));
                    assert_eq!(
                        drawn, periodic,
                        "{cell:?}: segment {a:?} {b:?}, point {q:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_disk_inside_has_no_image_and_one_at_a_corner_has_three() {
        let cell = Cell::new(2, 5.0, 0.0);
        assert_eq!(cell.disk_images([2.5, 2.5, 0.0], 0.5).count(), 0);
        let mut corner: Vec<Point> = cell.disk_images([0.2, 4.9, 0.0], 0.5).collect();
        corner.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        let want = [[0.2, -0.1, 0.0], [5.2, -0.1, 0.0], [5.2, 4.9, 0.0]];
        assert_eq!(corner.len(), want.len());
        for (got, want) in corner.iter().zip(want) {
            assert!(norm_sq(sub(*got, want)) < 1e-24, "{got:?} vs {want:?}");
        }
        // Sheared: the image across the top edge moves by -gamma L in x.
        let sheared = Cell::new(2, 5.0, 0.2);
        let img: Vec<Point> = sheared.disk_images([2.5, 4.8, 0.0], 0.5).collect();
        assert_eq!(img.len(), 1);
        assert!((img[0][0] - 1.5).abs() < 1e-12 && (img[0][1] + 0.2).abs() < 1e-12);
    }
}
