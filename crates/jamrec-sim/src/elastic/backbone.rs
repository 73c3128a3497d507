//! The backbone (contacts between non-rattlers) and the second-order
//! quantities built on it: pair stiffness blocks, the Hessian, the mixed
//! strain derivatives `Xi` and `Xi_B`, and the affine sums.

use nalgebra::{DMatrix, SMatrix};

use crate::energy::{Contact, Observables};
use crate::space::Vector;

/// Pair stiffness `k_ij = U'' n n^T + (U'/r)(I - n n^T)`, the `d x d` block
/// `d^2 U / dr_ij dr_ij`.
#[must_use]
pub fn pair_stiffness<const D: usize>(c: &Contact<D>) -> SMatrix<f64, D, D> {
    let n = c.rij / c.r;
    let nn = n * n.transpose();
    nn * c.terms.d2u + (SMatrix::<f64, D, D>::identity() - nn) * (c.terms.du / c.r)
}

/// Backbone contacts of a packing with their stiffness blocks, and the
/// index map of non-rattlers.
#[derive(Clone, Debug)]
pub struct Backbone<const D: usize> {
    /// Backbone contacts.
    pub contacts: Vec<Contact<D>>,
    /// Stiffness block of each contact.
    pub stiffness: Vec<SMatrix<f64, D, D>>,
    /// Rattler mask.
    pub rattler: Vec<bool>,
    /// Box volume `L^d`.
    pub volume: f64,
}

impl<const D: usize> Backbone<D> {
    /// The backbone of a measured packing.
    #[must_use]
    pub fn new(obs: &Observables<D>, volume: f64) -> Self {
        let contacts: Vec<Contact<D>> = obs.backbone.iter().map(|&k| obs.contacts[k]).collect();
        let stiffness = contacts.iter().map(pair_stiffness).collect();
        Self {
            contacts,
            stiffness,
            rattler: obs.rattler.clone(),
            volume,
        }
    }

    /// A backbone of given contacts (a fixed network with its continued pair
    /// terms: `crate::energy::network_contacts`) and rattler set.
    #[must_use]
    pub fn from_contacts(contacts: Vec<Contact<D>>, rattler: Vec<bool>, volume: f64) -> Self {
        let stiffness = contacts.iter().map(pair_stiffness).collect();
        Self {
            contacts,
            stiffness,
            rattler,
            volume,
        }
    }

    /// Number of particles (rattlers included).
    #[must_use]
    pub fn n_particles(&self) -> usize {
        self.rattler.len()
    }

    /// Affine shear term `L^d G_a = sum [U'' (r_x r_y/r)^2 + U' r_y^2 (r^2 - r_x^2)/r^3]`
    /// (this is `d^2U/dgamma^2` at fixed reduced coordinates).
    #[must_use]
    pub fn shear_affine_sum(&self) -> f64 {
        self.contacts
            .iter()
            .map(|c| {
                let (rx, ry, r) = (c.rij[0], c.rij[1], c.r);
                let drg = rx * ry / r;
                c.terms.d2u * drg * drg + c.terms.du * ry * ry * (r * r - rx * rx) / (r * r * r)
            })
            .sum()
    }

    /// Affine bulk sum `sum (r^2 U'' + r U')`.
    #[must_use]
    pub fn bulk_affine_sum(&self) -> f64 {
        self.contacts
            .iter()
            .map(|c| c.r * c.r * c.terms.d2u + c.r * c.terms.du)
            .sum()
    }

    /// Mixed derivatives for simple shear, `Xi_i = sum_j k_ij (r_y e_x)`, and
    /// for dilation, `Xi_B,i = sum_j k_ij r_ij` (particle j gets the opposite
    /// sign). Both equal minus the affine strain derivative of the forces.
    #[must_use]
    pub fn mixed_derivatives(&self) -> (Vec<Vector<D>>, Vec<Vector<D>>) {
        let n = self.n_particles();
        let mut xi = vec![Vector::<D>::zeros(); n];
        let mut xib = vec![Vector::<D>::zeros(); n];
        for (c, k) in self.contacts.iter().zip(&self.stiffness) {
            let mut shear = Vector::<D>::zeros();
            shear[0] = c.rij[1];
            let s = k * shear;
            let b = k * c.rij;
            xi[c.i] += s;
            xi[c.j] -= s;
            xib[c.i] += b;
            xib[c.j] -= b;
        }
        (xi, xib)
    }

    /// The full `dN x dN` backbone Hessian, dense (for tests and the dense
    /// fallback): `M_ij = -k_ij`, `M_ii = sum_j k_ij`.
    #[must_use]
    pub fn dense_hessian(&self) -> DMatrix<f64> {
        let n = self.n_particles();
        let mut m = DMatrix::<f64>::zeros(D * n, D * n);
        for (c, k) in self.contacts.iter().zip(&self.stiffness) {
            for a in 0..D {
                for b in 0..D {
                    let v = k[(a, b)];
                    m[(D * c.i + a, D * c.i + b)] += v;
                    m[(D * c.j + a, D * c.j + b)] += v;
                    m[(D * c.i + a, D * c.j + b)] -= v;
                    m[(D * c.j + a, D * c.i + b)] -= v;
                }
            }
        }
        m
    }
}
