//! The pinned backbone Hessian and its sparse Cholesky factor.
//!
//! Rattler rows and columns are dropped and one non-rattler is pinned
//! (its `d` rows and columns deleted): the remaining null space of the
//! backbone Hessian is the `d` translations, so for a stable packing the
//! pinned matrix is positive definite. Used by the analytic moduli
//! ([`super::analytic_moduli`]), Newton's method ([`super::newton`]) and the
//! tangent of a family ([`super::tangent`]).
//!
//! The symbolic analysis of a Cholesky factorization (the fill-reducing
//! ordering and the elimination tree) depends on the matrix's sparsity
//! pattern only, and along a family, in its trials and refinements, the
//! pattern stays the same: the last analysis is kept per thread
//! ([`cached_symbolic`]) and reused when the pattern is equal, which gives
//! the same factor, bit for bit (issue 19 item 3).

use faer::linalg::cholesky::llt::factor::LltError as DenseLltError;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::LltError;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{CreationError, FaerError, SparseColMat, Triplet};
use faer::{Mat, Side};

use super::Backbone;
use crate::space::Vector;

/// Triplets of a sparse matrix.
pub(crate) type Triplets = Vec<Triplet<usize, usize, f64>>;

/// The numbering of the unknowns: non-rattlers except the pinned one.
#[derive(Clone, Debug)]
pub struct PinnedIndex {
    /// The pinned particle (the first non-rattler).
    pub pin: usize,
    /// Unknown-block index of each particle (`usize::MAX` for rattlers and
    /// the pin).
    pub index: Vec<usize>,
    /// Number of unknown particles.
    pub m: usize,
}

impl PinnedIndex {
    /// The numbering for a backbone; `None` without any non-rattler.
    #[must_use]
    pub fn new(rattler: &[bool]) -> Option<Self> {
        let pin = rattler.iter().position(|&r| !r)?;
        let mut index = vec![usize::MAX; rattler.len()];
        let mut m = 0usize;
        for (p, &r) in rattler.iter().enumerate() {
            if !r && p != pin {
                index[p] = m;
                m += 1;
            }
        }
        Some(Self { pin, index, m })
    }
}

/// Triplets of the pinned backbone Hessian: lower triangle and full matrix.
pub(crate) fn triplets<const D: usize>(bb: &Backbone<D>, index: &[usize]) -> (Triplets, Triplets) {
    let mut lower = Vec::with_capacity(bb.contacts.len() * 3 * D * D);
    let mut full = Vec::with_capacity(bb.contacts.len() * 4 * D * D);
    let mut push = |r: usize, c: usize, v: f64| {
        full.push(Triplet::new(r, c, v));
        if r >= c {
            lower.push(Triplet::new(r, c, v));
        }
    };
    for (c, k) in bb.contacts.iter().zip(&bb.stiffness) {
        let (pi, pj) = (index[c.i], index[c.j]);
        for a in 0..D {
            for b in 0..D {
                let v = k[(a, b)];
                if pi != usize::MAX {
                    push(D * pi + a, D * pi + b, v);
                }
                if pj != usize::MAX {
                    push(D * pj + a, D * pj + b, v);
                }
                if pi != usize::MAX && pj != usize::MAX {
                    push(D * pi + a, D * pj + b, -v);
                    push(D * pj + a, D * pi + b, -v);
                }
            }
        }
    }
    (lower, full)
}

/// Why the pinned Hessian could not be factored.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum HessianError {
    /// Every particle is a rattler.
    #[error("no backbone: every particle is a rattler")]
    NoBackbone,
    /// Assembly failed (cannot happen for valid indices; reported, not hidden).
    #[error("sparse assembly failed: {0}")]
    Assembly(CreationError),
    /// Cholesky met a non-positive pivot: a saddle or an extra zero mode.
    #[error(
        "the pinned backbone Hessian is not positive definite (pivot {pivot} of its factorization is not positive)"
    )]
    NotPositiveDefinite {
        /// Index of the unknown (in the factorization's ordering) whose
        /// pivot was not positive.
        pivot: usize,
    },
    /// The sparse Cholesky factorization could not run (index overflow or
    /// out of memory).
    #[error("the sparse cholesky factorization failed: {0}")]
    Factorization(FaerError),
}

impl From<LltError> for HessianError {
    fn from(e: LltError) -> Self {
        match e {
            LltError::Numeric(DenseLltError::NonPositivePivot { index }) => {
                Self::NotPositiveDefinite { pivot: index }
            }
            LltError::Generic(e) => Self::Factorization(e),
        }
    }
}

/// The Cholesky factor of a pinned backbone Hessian.
pub struct PinnedFactor<const D: usize> {
    /// The numbering of the unknowns.
    pub index: PinnedIndex,
    llt: Llt<usize, f64>,
}

impl<const D: usize> std::fmt::Debug for PinnedFactor<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PinnedFactor")
            .field("dim", &self.dim())
            .finish_non_exhaustive()
    }
}

impl<const D: usize> PinnedFactor<D> {
    /// Assembles and factors the pinned Hessian of `bb`.
    pub fn new(bb: &Backbone<D>) -> Result<Self, HessianError> {
        let index = PinnedIndex::new(&bb.rattler).ok_or(HessianError::NoBackbone)?;
        let dim = D * index.m;
        let (lower, _) = triplets(bb, &index.index);
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &lower)
            .map_err(HessianError::Assembly)?;
        let symbolic = cached_symbolic(&a)?;
        let llt = Llt::try_new_with_symbolic(symbolic, a.as_ref(), Side::Lower)?;
        Ok(Self { index, llt })
    }

    /// Dimension of the pinned system.
    #[must_use]
    pub fn dim(&self) -> usize {
        D * self.index.m
    }

    /// Gathers per-particle vectors into the columns of a right-hand side.
    #[must_use]
    pub fn gather(&self, columns: &[&[Vector<D>]]) -> Mat<f64> {
        let mut rhs = Mat::<f64>::zeros(self.dim(), columns.len());
        for (col, v) in columns.iter().enumerate() {
            for (p, &k) in self.index.index.iter().enumerate() {
                if k != usize::MAX {
                    for a in 0..D {
                        rhs[(D * k + a, col)] = v[p][a];
                    }
                }
            }
        }
        rhs
    }

    /// Solves `M_pinned u = rhs` column by column.
    #[must_use]
    pub fn solve_mat(&self, rhs: &Mat<f64>) -> Mat<f64> {
        self.llt.solve(rhs)
    }

    /// Solves `M u = b` for one per-particle vector: the pinned particle and
    /// the rattlers get zero.
    #[must_use]
    pub fn solve(&self, b: &[Vector<D>]) -> Vec<Vector<D>> {
        scatter(&self.index, &self.solve_mat(&self.gather(&[b])), b.len())
    }
}

/// A symbolic analysis with the pattern (column pointers, row indices) it
/// was made for.
type CachedSymbolic = (Vec<usize>, Vec<usize>, SymbolicLlt<usize>);

thread_local! {
    /// The last symbolic Cholesky analysis of this thread.
    static SYMBOLIC: std::cell::RefCell<Option<CachedSymbolic>> =
        const { std::cell::RefCell::new(None) };
}

/// The symbolic analysis of `a`'s lower triangle: this thread's last one
/// when its pattern is `a`'s, else a new one (then kept). A pure function
/// of the pattern, so a run's messages do not depend on what was cached.
fn cached_symbolic(a: &SparseColMat<usize, f64>) -> Result<SymbolicLlt<usize>, HessianError> {
    let pattern = a.symbolic();
    let (cols, rows) = (pattern.col_ptr(), pattern.row_idx());
    SYMBOLIC.with(|cell| {
        let mut cache = cell.borrow_mut();
        if let Some((c, r, s)) = cache.as_ref()
            && c.as_slice() == cols
            && r.as_slice() == rows
        {
            return Ok(s.clone());
        }
        let s = SymbolicLlt::try_new(pattern, Side::Lower).map_err(LltError::Generic)?;
        *cache = Some((cols.to_vec(), rows.to_vec(), s.clone()));
        Ok(s)
    })
}

/// Removes the mean over non-rattlers from `u` (the translations), leaving
/// rattlers at zero: the pseudo-inverse solution `P M_pinned^-1 P b` of the
/// unpinned system for a `b` orthogonal to translations.
pub fn project_out_translations<const D: usize>(u: &mut [Vector<D>], rattler: &[bool]) {
    let n = rattler.iter().filter(|&&r| !r).count();
    if n == 0 {
        return;
    }
    let mean: Vector<D> = u
        .iter()
        .zip(rattler)
        .filter(|(_, r)| !**r)
        .map(|(v, _)| *v)
        .sum::<Vector<D>>()
        / n as f64;
    for (v, &r) in u.iter_mut().zip(rattler) {
        if !r {
            *v -= mean;
        }
    }
}

/// A sparse LU factorization of the pinned backbone Hessian, for a state
/// where it is not positive definite (the negative mode of a saddle).
pub struct PinnedLu<const D: usize> {
    index: PinnedIndex,
    lu: faer::sparse::linalg::solvers::Lu<usize, f64>,
}

impl<const D: usize> PinnedLu<D> {
    /// Assembles and factors the pinned Hessian of `bb`; `None` without a
    /// backbone or when the factorization fails.
    #[must_use]
    pub fn new(bb: &Backbone<D>) -> Option<Self> {
        let index = PinnedIndex::new(&bb.rattler)?;
        let dim = D * index.m;
        let (_, full) = triplets(bb, &index.index);
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &full).ok()?;
        let lu = a.sp_lu().ok()?;
        Some(Self { index, lu })
    }

    /// Solves `M u = b` for one per-particle vector: the pinned particle and
    /// the rattlers get zero.
    #[must_use]
    pub fn solve(&self, b: &[Vector<D>]) -> Vec<Vector<D>> {
        let m = self.index.m;
        let mut rhs = Mat::<f64>::zeros(D * m, 1);
        for (p, &k) in self.index.index.iter().enumerate() {
            if k != usize::MAX {
                for a in 0..D {
                    rhs[(D * k + a, 0)] = b[p][a];
                }
            }
        }
        scatter(&self.index, &self.lu.solve(&rhs), b.len())
    }
}

/// The per-particle vectors of column 0 of `u` (unknowns numbered by
/// `index`; zero on the pinned particle and the rattlers).
fn scatter<const D: usize>(index: &PinnedIndex, u: &Mat<f64>, n: usize) -> Vec<Vector<D>> {
    let mut out = vec![Vector::<D>::zeros(); n];
    for (p, &k) in index.index.iter().enumerate() {
        if k != usize::MAX {
            for a in 0..D {
                out[p][a] = u[(D * k + a, 0)];
            }
        }
    }
    out
}
