//! Contacts, the contact network and iterative rattler removal (PHYSICS.md 2).

use super::{ForceField, PairTerms};
use crate::space::{Packing, Vector};

/// One overlapping pair (`r < sigma_ij`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact<const D: usize> {
    /// First particle (`i < j`).
    pub i: usize,
    /// Second particle.
    pub j: usize,
    /// Minimum-image separation `r_ij = x_i - x_j`.
    pub rij: Vector<D>,
    /// `|r_ij|`.
    pub r: f64,
    /// Contact distance `sigma_ij = (sigma_i + sigma_j)/2`.
    pub sigma: f64,
    /// `U`, `U'`, `U''` of the pair.
    pub terms: PairTerms,
}

/// A contact network: sorted pairs `(i, j)`, `i < j`.
pub type ContactNetwork = Vec<(u32, u32)>;

/// All overlapping pairs of a packing, sorted by `(i, j)`.
#[must_use]
pub fn find_contacts<const D: usize>(
    packing: &Packing<D>,
    field: &mut ForceField<D>,
) -> Vec<Contact<D>> {
    field.refresh(packing);
    let b = &packing.sim_box;
    let mut out = Vec::new();
    for &[i, j] in field.pairs() {
        let (i, j) = (i as usize, j as usize);
        let rij = b.min_image(packing.positions[i] - packing.positions[j]);
        let sigma = 0.5 * (packing.diameters[i] + packing.diameters[j]);
        let r2 = rij.norm_squared();
        if r2 < sigma * sigma {
            let r = r2.sqrt();
            let terms = field.potential().pair(r, sigma);
            if terms.du != 0.0 {
                out.push(Contact {
                    i,
                    j,
                    rij,
                    r,
                    sigma,
                    terms,
                });
            }
        }
    }
    out.sort_unstable_by_key(|c| (c.i, c.j));
    out
}

/// Overlap at or below which a rattler's contact is at the rounding level,
/// in units of `eps_mach L` (`L` the box length): 4. A rattler carries no
/// force, so in a balanced state every overlap it has is at most this (issue
/// 18). The unit is the rounding of a coordinate, not of `sigma`: a
/// separation is a difference of coordinates as large as `L`, so an overlap
/// below about `eps_mach L` cannot be told from contact (at N = 32, `L` is
/// about 6 and one ulp of a coordinate is `4 eps_mach`).
pub const ROUNDING_OVERLAP_ULPS: f64 = 4.0;

impl<const D: usize> Contact<D> {
    /// The overlap `sigma_ij - r` in units of `eps_mach * length`.
    #[must_use]
    pub fn overlap_in(&self, length: f64) -> f64 {
        (self.sigma - self.r) / (f64::EPSILON * length)
    }
}

/// Rattler mask by iterative removal: repeatedly drop particles with fewer than
/// `D + 1` contacts among the remaining ones (removing their contacts too)
/// until none is left to drop. Every overlapping pair counts, also one at
/// the rounding level: the lower end of a contact opening holds the opening
/// contact a few ulps deep, and leaving it out would make a backbone particle
/// whose other `D` contacts are compressed a "rattler" of that state (its
/// forces dropped from P). Rattlers are kept force-free instead, placed at
/// the centre of their cages (`crate::minimize::place_rattlers`), and one
/// that still presses shows in [`super::Observables::rattler_pressing`].
#[must_use]
pub fn rattlers<const D: usize>(n: usize, contacts: &[Contact<D>]) -> Vec<bool> {
    let mut rattler = vec![false; n];
    let mut count = vec![0usize; n];
    for c in contacts {
        count[c.i] += 1;
        count[c.j] += 1;
    }
    // Work list of candidates; each removal lowers its neighbours' counts.
    let mut neighbors: Vec<Vec<usize>> = vec![Vec::new(); n];
    for c in contacts {
        neighbors[c.i].push(c.j);
        neighbors[c.j].push(c.i);
    }
    let mut stack: Vec<usize> = (0..n).filter(|&k| count[k] < D + 1).collect();
    while let Some(k) = stack.pop() {
        if rattler[k] {
            continue;
        }
        rattler[k] = true;
        for &m in &neighbors[k] {
            if !rattler[m] {
                count[m] -= 1;
                if count[m] == D {
                    stack.push(m);
                }
            }
        }
    }
    rattler
}

/// Isostatic contact count `N_c^0 = d N' - d + 1` for `N'` non-rattlers (0 when
/// there is no backbone).
#[must_use]
pub fn isostatic_count(dim: usize, n_nonrattlers: usize) -> usize {
    if n_nonrattlers == 0 {
        0
    } else {
        dim * n_nonrattlers - dim + 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::PowerLaw;

    fn c<const D: usize>(i: usize, j: usize) -> Contact<D> {
        Contact {
            i,
            j,
            rij: Vector::<D>::zeros(),
            r: 1.0,
            sigma: 1.0,
            terms: PairTerms {
                energy: 0.0,
                du: -1.0,
                d2u: 1.0,
            },
        }
    }

    #[test]
    fn rattler_cascade() {
        // A 2D core where every particle of {0,1,2,3} touches the three others
        // (3 contacts each = d + 1); particle 4 hangs on 0 and 1 (2 contacts);
        // particle 5 touches 4 and 2 and 3: once 4 goes, 5 has 2 and goes too.
        let pairs = [
            (0, 1),
            (0, 2),
            (0, 3),
            (1, 2),
            (1, 3),
            (2, 3),
            (0, 4),
            (1, 4),
            (4, 5),
            (2, 5),
            (3, 5),
        ];
        let contacts: Vec<Contact<2>> = pairs.iter().map(|&(i, j)| c(i, j)).collect();
        let contacts3: Vec<Contact<3>> = pairs.iter().map(|&(i, j)| c(i, j)).collect();
        let r = rattlers::<2>(7, &contacts);
        // 4 has 3 contacts (0,1,5) and 5 has 3 (4,2,3): all stay; 6 has none.
        assert_eq!(r, vec![false, false, false, false, false, false, true]);
        // Remove the 0-4 contact: 4 drops to 2, goes; 5 drops to 2, goes.
        let mut fewer = contacts.clone();
        fewer.remove(6);
        let r = rattlers::<2>(7, &fewer);
        assert_eq!(r, vec![false, false, false, false, true, true, true]);
        // In 3D (need 4 contacts) everything cascades away.
        let r3 = rattlers::<3>(7, &contacts3);
        assert!(r3.iter().all(|&x| x));
        assert_eq!(isostatic_count(2, 6), 11);
        assert_eq!(isostatic_count(3, 0), 0);
    }

    #[test]
    fn contacts_of_two_overlapping_disks() {
        use crate::space::{NeighborParams, SimBox};
        let p = Packing::<2> {
            positions: vec![Vector::<2>::new(0.1, 0.5), Vector::<2>::new(4.95, 0.5)],
            diameters: vec![1.0, 1.4],
            sim_box: SimBox::new(5.0),
        };
        let mut f = ForceField::new(
            PowerLaw::new(2.0).expect("valid"),
            1.4,
            NeighborParams::default(),
        );
        let cs = find_contacts(&p, &mut f);
        assert_eq!(cs.len(), 1);
        assert!((cs[0].r - 0.15).abs() < 1e-12);
        assert!((cs[0].rij[0] - 0.15).abs() < 1e-12);
    }
}
