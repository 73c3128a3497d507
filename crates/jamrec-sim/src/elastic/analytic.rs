//! Analytic moduli: `G = G_a - G_n`, `G_n = L^-d Xi^T M^+ Xi`, and
//! `B = (1/(d^2 L^d)) [sum (r^2 U'' + r U') - Xi_B^T M^+ Xi_B] + P`.
//!
//! Rattler rows and columns are dropped; the remaining null space of the
//! backbone Hessian is the `d` translations, to which `Xi` and `Xi_B` are
//! orthogonal, so pinning one non-rattler (deleting its `d` rows and columns)
//! gives the same quadratic form with a positive-definite matrix for a stable
//! packing. That matrix is factored by faer's sparse Cholesky (AMD ordering).
//! If Cholesky fails (the matrix is not positive definite: a saddle, or an
//! extra zero mode), sparse LU is tried and its residual checked; if that
//! fails too and the system is small enough, a dense eigen-decomposition of
//! the unpinned backbone Hessian gives the pseudo-inverse on the modes with
//! `|lambda| > eigen_cutoff * max|lambda|`. The solver used is reported.

use faer::linalg::solvers::Solve;
use faer::sparse::SparseColMat;
use faer::{Mat, Side};

use super::Backbone;
use super::factored::Factored;
use super::hessian::{PinnedIndex, triplets};
use crate::energy::Observables;

/// Settings of the analytic moduli.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModuliParams {
    /// Largest number of unknowns for the dense eigen fallback (default 6000:
    /// a dense `6000^2` matrix is 288 MB and decomposes in about a minute).
    pub dense_fallback_max: usize,
    /// Relative eigenvalue cutoff of the pseudo-inverse (default 1e-10).
    pub eigen_cutoff: f64,
    /// Largest relative residual `|M u - Xi| / |Xi|` accepted from LU (1e-8).
    pub lu_residual_max: f64,
}

impl Default for ModuliParams {
    fn default() -> Self {
        Self {
            dense_fallback_max: 6000,
            eigen_cutoff: 1e-10,
            lu_residual_max: 1e-8,
        }
    }
}

/// Which linear solver produced the non-affine terms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverKind {
    /// Sparse Cholesky of the pinned Hessian.
    Cholesky,
    /// Sparse LU of the pinned Hessian (Cholesky failed).
    Lu,
    /// Dense eigen-decomposition, pseudo-inverse.
    DenseEigen,
    /// No backbone: nothing to solve, all moduli zero.
    None,
}

/// Analytic moduli of a packing.
#[derive(Clone, Debug, PartialEq)]
pub struct ModuliResult {
    /// `G = G_a - G_n`.
    pub g: f64,
    /// Affine part `G_a`.
    pub g_affine: f64,
    /// Non-affine part `G_n`.
    pub g_nonaffine: f64,
    /// `B = B_a - B_n` (the affine part includes the `+P` term).
    pub bulk: f64,
    /// Affine part of B.
    pub bulk_affine: f64,
    /// Non-affine part of B.
    pub bulk_nonaffine: f64,
    /// Solver used.
    pub solver: SolverKind,
    /// Why a fallback was needed (empty for Cholesky).
    pub solver_note: String,
}

/// Computes `G`, `G_a`, `G_n`, `B` from the backbone of a measured packing.
#[must_use]
pub fn analytic_moduli<const D: usize>(
    obs: &Observables<D>,
    volume: f64,
    params: &ModuliParams,
) -> ModuliResult {
    analytic_moduli_factored(obs, volume, params, &Factored::new(obs, volume)).0
}

/// [`analytic_moduli`] with the state's backbone and pinned factorization
/// already at hand (shared with its soft spots and tangent); also returns
/// the further factorizations the fallbacks took (sparse LU, dense eigen).
#[must_use]
pub fn analytic_moduli_factored<const D: usize>(
    obs: &Observables<D>,
    volume: f64,
    params: &ModuliParams,
    factored: &Factored<D>,
) -> (ModuliResult, u32) {
    let bb = &factored.bb;
    let d2v = (D * D) as f64 * volume;
    let g_affine = bb.shear_affine_sum() / volume;
    let bulk_affine = bb.bulk_affine_sum() / d2v + obs.pressure;
    let Some(PinnedIndex { index, m, .. }) = PinnedIndex::new(&bb.rattler) else {
        return (
            ModuliResult {
                g: 0.0,
                g_affine: 0.0,
                g_nonaffine: 0.0,
                bulk: 0.0,
                bulk_affine: 0.0,
                bulk_nonaffine: 0.0,
                solver: SolverKind::None,
                solver_note: "no backbone: every particle is a rattler".into(),
            },
            0,
        );
    };
    let n = bb.n_particles();
    let dim = D * m;
    let (xi, xib) = bb.mixed_derivatives();
    let mut rhs = Mat::<f64>::zeros(dim, 2);
    for p in 0..n {
        if index[p] != usize::MAX {
            for a in 0..D {
                rhs[(D * index[p] + a, 0)] = xi[p][a];
                rhs[(D * index[p] + a, 1)] = xib[p][a];
            }
        }
    }
    let mut note = String::new();
    let mut solution: Option<(Mat<f64>, SolverKind)> = None;
    let mut further = 0u32;
    match &factored.factor {
        Ok(f) => solution = Some((f.solve_mat(&rhs), SolverKind::Cholesky)),
        Err(e) => note = format!("sparse Cholesky failed ({e:?}); "),
    }
    if solution.is_none()
        && let Ok(a) =
            SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &triplets(bb, &index).1)
    {
        further += 1;
        match a.sp_lu() {
            Ok(lu) => {
                let u = lu.solve(&rhs);
                let res = relative_residual(&a, &u, &rhs);
                if res.is_finite() && res < params.lu_residual_max {
                    note.push_str(&format!("used sparse LU (relative residual {res:.1e})"));
                    solution = Some((u, SolverKind::Lu));
                } else {
                    note.push_str(&format!("sparse LU residual {res:.1e} too large; "));
                }
            }
            Err(e) => note.push_str(&format!("sparse LU failed ({e:?}); ")),
        }
    }
    let (quad_g, quad_b, solver) = match solution {
        Some((u, kind)) => {
            let qg: f64 = (0..dim).map(|k| rhs[(k, 0)] * u[(k, 0)]).sum();
            let qb: f64 = (0..dim).map(|k| rhs[(k, 1)] * u[(k, 1)]).sum();
            (qg, qb, kind)
        }
        None if D * (m + 1) <= params.dense_fallback_max => {
            further += 1;
            let (qg, qb, msg) = dense_pseudo_inverse(bb, &xi, &xib, params.eigen_cutoff);
            note.push_str(&msg);
            (qg, qb, SolverKind::DenseEigen)
        }
        None => {
            note.push_str("system too large for the dense fallback: non-affine terms unavailable");
            (f64::NAN, f64::NAN, SolverKind::None)
        }
    };
    let g_nonaffine = quad_g / volume;
    let bulk_nonaffine = quad_b / d2v;
    (
        ModuliResult {
            g: g_affine - g_nonaffine,
            g_affine,
            g_nonaffine,
            bulk: bulk_affine - bulk_nonaffine,
            bulk_affine,
            bulk_nonaffine,
            solver,
            solver_note: note,
        },
        further,
    )
}

/// `max_col |A u - b| / |b|`.
fn relative_residual(a: &SparseColMat<usize, f64>, u: &Mat<f64>, b: &Mat<f64>) -> f64 {
    let mut worst: f64 = 0.0;
    for col in 0..b.ncols() {
        let mut y = vec![0.0; a.nrows()];
        for j in 0..a.ncols() {
            for (i, v) in a.row_idx_of_col(j).zip(a.val_of_col(j)) {
                y[i] += v * u[(j, col)];
            }
        }
        let num: f64 = y
            .iter()
            .enumerate()
            .map(|(i, y)| (y - b[(i, col)]).powi(2))
            .sum::<f64>()
            .sqrt();
        let den: f64 = (0..b.nrows())
            .map(|i| b[(i, col)].powi(2))
            .sum::<f64>()
            .sqrt();
        worst = worst.max(if den > 0.0 { num / den } else { num });
    }
    worst
}

/// Quadratic forms with the eigen pseudo-inverse of the dense backbone Hessian
/// restricted to non-rattlers.
fn dense_pseudo_inverse<const D: usize>(
    bb: &Backbone<D>,
    xi: &[crate::space::Vector<D>],
    xib: &[crate::space::Vector<D>],
    cutoff: f64,
) -> (f64, f64, String) {
    let keep: Vec<usize> = (0..bb.n_particles()).filter(|&p| !bb.rattler[p]).collect();
    let full = bb.dense_hessian();
    let dim = D * keep.len();
    let sub = Mat::<f64>::from_fn(dim, dim, |r, c| {
        full[(D * keep[r / D] + r % D, D * keep[c / D] + c % D)]
    });
    let vg: Vec<f64> = (0..dim).map(|r| xi[keep[r / D]][r % D]).collect();
    let vb: Vec<f64> = (0..dim).map(|r| xib[keep[r / D]][r % D]).collect();
    match sub.self_adjoint_eigen(Side::Lower) {
        Ok(evd) => {
            let s: Vec<f64> = evd.S().column_vector().iter().copied().collect();
            let u = evd.U();
            let scale = s.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let (mut qg, mut qb, mut dropped, mut negative) = (0.0, 0.0, 0usize, 0usize);
            for (k, &lam) in s.iter().enumerate() {
                if lam.abs() <= cutoff * scale {
                    dropped += 1;
                    continue;
                }
                if lam < 0.0 {
                    negative += 1;
                }
                let pg: f64 = (0..dim).map(|r| u[(r, k)] * vg[r]).sum();
                let pb: f64 = (0..dim).map(|r| u[(r, k)] * vb[r]).sum();
                qg += pg * pg / lam;
                qb += pb * pb / lam;
            }
            let msg = format!(
                "used dense eigen pseudo-inverse ({dropped} modes below cutoff, {} expected; {negative} negative modes)",
                D
            );
            (qg, qb, msg)
        }
        Err(e) => (
            f64::NAN,
            f64::NAN,
            format!("dense eigen-decomposition failed ({e:?})"),
        ),
    }
}
