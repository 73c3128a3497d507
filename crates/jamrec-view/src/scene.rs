//! What the spatial view draws of one accepted state, built from its
//! `PackingState` alone: the particles wrapped into the cell, their periodic
//! images where they cross an edge, and the backbone contacts with their
//! translates where they cross one (`periodic` holds the geometry).

use jamrec_msg::msg;

use crate::periodic::{Cell, Point, add, sub};

/// An opaque colour (a `const` [`rerun::Color::from_rgb`]).
#[must_use]
pub const fn rgb(r: u8, g: u8, b: u8) -> rerun::Color {
    rerun::Color(rerun::datatypes::Rgba32::from_rgb(r, g, b))
}

/// Small disks.
pub const BLUE: rerun::Color = rgb(66, 133, 244);
/// Large disks.
pub const ORANGE: rerun::Color = rgb(244, 160, 0);
/// Rattlers.
pub const GREY: rerun::Color = rgb(160, 160, 160);
/// Contacts.
pub const RED: rerun::Color = rgb(200, 30, 30);
/// The cell's outline.
pub const FRAME: rerun::Color = rgb(40, 40, 40);

/// Contact widths (line radius, units of the small diameter): the weakest
/// contact `WIDTH_MIN`, the strongest `WIDTH_MIN + WIDTH_SPAN`.
const WIDTH_MIN: f64 = 0.02;
const WIDTH_SPAN: f64 = 0.13;

/// The spatial picture of one state.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The cell the picture is periodic in.
    pub cell: Cell,
    /// Particle centres wrapped into the cell, one per particle.
    pub centres: Vec<Point>,
    /// Radii `sigma_i / 2`.
    pub radii: Vec<f32>,
    /// Small (blue), large (orange) or rattler (grey).
    pub colors: Vec<rerun::Color>,
    /// Centres of the periodic images that reach into the cell, and the
    /// particle each is an image of.
    pub image_centres: Vec<Point>,
    /// The particle of each image.
    pub image_of: Vec<usize>,
    /// One segment per backbone contact: from `i` to the nearest image of
    /// `j`.
    pub segments: Vec<[Point; 2]>,
    /// Line radius of each contact, by its force.
    pub widths: Vec<f32>,
    /// Translates of the segments that reach into the cell (for a contact
    /// across an edge: from the image of `i` near `j` to `j`).
    pub segment_images: Vec<[Point; 2]>,
    /// The contact (index into `segments`) of each translate.
    pub segment_image_of: Vec<usize>,
}

impl Scene {
    /// The picture of state `s` of a run in `dim` dimensions with pair
    /// exponent `alpha` (contact force `|U'| ~ delta^(alpha-1) / sigma`).
    #[must_use]
    pub fn new(s: &msg::PackingState, dim: usize, alpha: f64) -> Self {
        let cell = Cell::new(dim, s.box_len, s.strain);
        let n = s.diameters.len();
        let mut rattler = vec![false; n];
        for &r in &s.rattlers {
            if let Some(x) = rattler.get_mut(r as usize) {
                *x = true;
            }
        }
        let small = s.diameters.iter().copied().fold(f64::INFINITY, f64::min);
        let colors: Vec<rerun::Color> = (0..n)
            .map(|i| {
                if rattler[i] {
                    GREY
                } else if s.diameters[i] <= small * 1.0001 {
                    BLUE
                } else {
                    ORANGE
                }
            })
            .collect();
        let centres: Vec<Point> = s
            .positions
            .chunks_exact(dim)
            .take(n)
            .map(|x| cell.wrap(x))
            .collect();
        let radii: Vec<f32> = s.diameters.iter().map(|&x| (0.5 * x) as f32).collect();
        let mut image_centres = Vec::new();
        let mut image_of = Vec::new();
        for (i, &c) in centres.iter().enumerate() {
            for q in cell.disk_images(c, 0.5 * s.diameters[i]) {
                image_centres.push(q);
                image_of.push(i);
            }
        }

        let mut segments = Vec::with_capacity(s.contact_i.len());
        let mut forces = Vec::with_capacity(s.contact_i.len());
        for (&i, &j) in s.contact_i.iter().zip(&s.contact_j) {
            let (i, j) = (i as usize, j as usize);
            if i >= centres.len() || j >= centres.len() {
                continue;
            }
            let sep = cell.min_image(sub(centres[i], centres[j]));
            let r = sep.iter().map(|c| c * c).sum::<f64>().sqrt();
            let sigma = 0.5 * (s.diameters[i] + s.diameters[j]);
            let overlap = (1.0 - r / sigma).max(0.0);
            forces.push(overlap.powf(alpha - 1.0) / sigma);
            segments.push([centres[i], sub(centres[i], sep)]);
        }
        let fmax = forces
            .iter()
            .copied()
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        let widths: Vec<f64> = forces
            .iter()
            .map(|f| WIDTH_MIN + WIDTH_SPAN * f / fmax)
            .collect();
        let mut segment_images = Vec::new();
        let mut segment_image_of = Vec::new();
        for (k, &[a, b]) in segments.iter().enumerate() {
            for t in cell.segment_images(a, b, widths[k]) {
                segment_images.push(t);
                segment_image_of.push(k);
            }
        }
        Self {
            cell,
            centres,
            radii,
            colors,
            image_centres,
            image_of,
            segments,
            widths: widths.iter().map(|&w| w as f32).collect(),
            segment_images,
            segment_image_of,
        }
    }

    /// The translation from particle `image_of[k]`'s centre to image `k`.
    #[must_use]
    pub fn image_shift(&self, k: usize) -> Point {
        sub(self.image_centres[k], self.centres[self.image_of[k]])
    }

    /// Arrows of a per-particle field `u` (`dim` components per particle,
    /// already scaled) at every particle and at every image: origins and
    /// vectors.
    #[must_use]
    pub fn arrows(&self, u: &[f64]) -> (Vec<Point>, Vec<Point>) {
        let dim = self.cell.dim;
        let vec_of = |i: usize| self.cell.point(&u[dim * i..dim * (i + 1)]);
        let mut origins = self.centres.clone();
        let mut vectors: Vec<Point> = (0..self.centres.len()).map(vec_of).collect();
        for (k, &i) in self.image_of.iter().enumerate() {
            origins.push(add(self.centres[i], self.image_shift(k)));
            vectors.push(vec_of(i));
        }
        (origins, vectors)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four disks in a box of 4: one in the middle, one across the left edge,
    /// one at the bottom-left corner, one across the top edge; contacts
    /// across the left edge and inside.
    fn state(strain: f64) -> msg::PackingState {
        msg::PackingState {
            box_len: 4.0,
            strain,
            dim: 2,
            // Unwrapped as simulated: the second disk sits at x = -0.2 + 4.
            positions: vec![2.0, 2.0, 3.8, 1.0, 0.1, 0.1, 2.0, 3.7],
            diameters: vec![1.0, 1.0, 1.4, 1.0],
            contact_i: vec![0, 1],
            contact_j: vec![3, 2],
            rattlers: vec![],
            ..Default::default()
        }
    }

    #[test]
    fn images_where_disks_cross_edges_and_segments_where_contacts_do() {
        let s = Scene::new(&state(0.0), 2, 2.0);
        assert_eq!(s.centres.len(), 4);
        assert!((s.centres[1][0] - 3.8).abs() < 1e-12);
        // Disk 1 crosses the right edge (one image), the corner disk 2 three
        // edges' worth (three images), disk 3 the top edge (one image).
        let count = |i: usize| s.image_of.iter().filter(|&&k| k == i).count();
        assert_eq!([count(0), count(1), count(2), count(3)], [0, 1, 3, 1]);
        // The contact 1-2 goes from x = 3.8 to the image of 2 at x = 4.1;
        // its translate runs from the image of 1 at x = -0.2 to 2.
        let k = s.segments.len() - 1;
        let [a, b] = s.segments[k];
        assert!((a[0] - 3.8).abs() < 1e-12 && (b[0] - 4.1).abs() < 1e-12);
        let mirrored: Vec<[Point; 2]> = s
            .segment_images
            .iter()
            .zip(&s.segment_image_of)
            .filter(|&(_, &c)| c == k)
            .map(|(t, _)| *t)
            .collect();
        assert!(
            mirrored
                .iter()
                .any(|[p, q]| (p[0] + 0.2).abs() < 1e-12 && (q[0] - 0.1).abs() < 1e-12)
        );
        // The contact 0-3 lies inside: no translate.
        assert!(!s.segment_image_of.contains(&0));
        // Arrows: one per particle and per image.
        let (o, v) = s.arrows(&[0.0; 8]);
        assert_eq!((o.len(), v.len()), (9, 9));
    }

    #[test]
    fn a_sheared_cell_shifts_the_image_across_the_top_edge() {
        let s = Scene::new(&state(0.25), 2, 2.0);
        // Disk 3 at (2, 3.7) reaches over y = 4: its image is one box down,
        // moved by -gamma L = -1 in x.
        let k = s.image_of.iter().position(|&i| i == 3).expect("an image");
        let q = s.image_centres[k];
        assert!(
            (q[0] - 1.0).abs() < 1e-12 && (q[1] + 0.3).abs() < 1e-12,
            "{q:?}"
        );
    }
}
