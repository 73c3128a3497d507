//! The tangent of a geometrical family and the lowest non-trivial eigenvalue
//! of the backbone Hessian (PHYSICS.md 9).
//!
//! Tangent: under the isotropic strain `r -> (1 + eps) r` the forces change
//! by `-Xi_B` per unit `eps` at fixed reduced coordinates, so force balance
//! along the family needs the non-affine response `u`, `M u = -Xi_B`, and
//! with `d ln phi = -d eps`, `dx/d ln phi = -(x + u) / d` (on the backbone,
//! translations projected out; rattlers follow the box affinely). Along it
//! `dP/d ln phi = B`.
//!
//! Lowest eigenvalue: inverse iteration with `M^+ = P M_pinned^-1 P`, `P` the
//! projector removing the `d` translations of the non-rattlers, so the pin
//! does not shift the spectrum; the Rayleigh quotient with the unpinned
//! backbone Hessian is the estimate.

use super::Backbone;
use super::hessian::{PinnedFactor, project_out_translations};
use crate::space::{Packing, Vector};

/// The tangent of a family at a force-balanced state.
#[derive(Clone, Debug)]
pub struct Tangent<const D: usize> {
    /// `dx/d ln phi` of every particle (affine for rattlers).
    pub dx_dlnphi: Vec<Vector<D>>,
    /// The non-affine response `u` per unit isotropic strain (zero on
    /// rattlers, translations removed).
    pub nonaffine: Vec<Vector<D>>,
}

/// The family tangent of `packing` whose backbone is `bb` and pinned
/// Hessian factor `factor`.
#[must_use]
pub fn family_tangent<const D: usize>(
    packing: &Packing<D>,
    bb: &Backbone<D>,
    factor: &PinnedFactor<D>,
) -> Tangent<D> {
    let (_, xib) = bb.mixed_derivatives();
    let minus: Vec<Vector<D>> = xib.iter().map(|v| -*v).collect();
    let mut u = factor.solve(&minus);
    project_out_translations(&mut u, &bb.rattler);
    let d = D as f64;
    let dx_dlnphi = packing
        .positions
        .iter()
        .zip(&u)
        .map(|(x, u)| -(*x + *u) / d)
        .collect();
    Tangent {
        dx_dlnphi,
        nonaffine: u,
    }
}

/// `M v` with the unpinned backbone Hessian.
fn hessian_times<const D: usize>(bb: &Backbone<D>, v: &[Vector<D>]) -> Vec<Vector<D>> {
    let mut out = vec![Vector::<D>::zeros(); v.len()];
    for (c, k) in bb.contacts.iter().zip(&bb.stiffness) {
        let f = k * (v[c.i] - v[c.j]);
        out[c.i] += f;
        out[c.j] -= f;
    }
    out
}

fn dot<const D: usize>(a: &[Vector<D>], b: &[Vector<D>]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a.dot(b)).sum()
}

/// A deterministic start for the eigensolvers, with components on every
/// backbone degree of freedom (zero on rattlers), translations projected out.
fn start_vector<const D: usize>(bb: &Backbone<D>) -> Vec<Vector<D>> {
    let mut v: Vec<Vector<D>> = (0..bb.n_particles())
        .map(|p| {
            if bb.rattler[p] {
                Vector::<D>::zeros()
            } else {
                Vector::<D>::from_fn(|a, _| ((p * D + a) as f64 * 0.618_033_988_75).fract() - 0.5)
            }
        })
        .collect();
    project_out_translations(&mut v, &bb.rattler);
    v
}

/// The lowest non-trivial eigenvalue of the backbone Hessian and its mode,
/// by inverse iteration (at most `max_iterations`, stopping when the
/// Rayleigh quotient changes by less than `rel_tol` relative). Returns
/// `(lambda_min, mode, iterations)`; the mode has unit norm.
#[must_use]
pub fn lowest_eigenvalue<const D: usize>(
    bb: &Backbone<D>,
    factor: &PinnedFactor<D>,
    max_iterations: u32,
    rel_tol: f64,
) -> (f64, Vec<Vector<D>>, u32) {
    inverse_iteration(bb, &|v| factor.solve(v), max_iterations, rel_tol)
}

/// Inverse iteration on the backbone Hessian with `solve` (`M_pinned^-1`,
/// by whichever factorization), translations projected out, from the
/// deterministic start: the eigenpair whose eigenvalue is nearest zero.
/// Returns `(lambda, mode, iterations)` as [`lowest_eigenvalue`].
pub(super) fn inverse_iteration<const D: usize>(
    bb: &Backbone<D>,
    solve: &dyn Fn(&[Vector<D>]) -> Vec<Vector<D>>,
    max_iterations: u32,
    rel_tol: f64,
) -> (f64, Vec<Vector<D>>, u32) {
    let mut v = start_vector(bb);
    let mut lambda = f64::NAN;
    let mut it = 0;
    while it < max_iterations {
        it += 1;
        let norm = dot(&v, &v).sqrt();
        if norm == 0.0 || !norm.is_finite() {
            return (f64::NAN, v, it);
        }
        for x in &mut v {
            *x /= norm;
        }
        let mv = hessian_times(bb, &v);
        let rq = dot(&v, &mv);
        let done = lambda.is_finite() && (rq - lambda).abs() <= rel_tol * rq.abs();
        lambda = rq;
        if done {
            break;
        }
        let mut w = solve(&v);
        project_out_translations(&mut w, &bb.rattler);
        v = w;
    }
    let norm = dot(&v, &v).sqrt();
    for x in &mut v {
        *x /= norm;
    }
    (lambda, v, it)
}

/// The largest eigenvalue of the backbone Hessian by power iteration (no
/// factorization: one sparse product per iteration), from the same
/// deterministic start as [`lowest_eigenvalue`], until the Rayleigh
/// quotient changes by at most `rel_tol` relative (or `max_iterations`).
/// NaN without a backbone.
#[must_use]
pub fn largest_eigenvalue<const D: usize>(
    bb: &Backbone<D>,
    max_iterations: u32,
    rel_tol: f64,
) -> f64 {
    let mut v = start_vector(bb);
    let mut lambda = f64::NAN;
    for _ in 0..max_iterations {
        let norm = dot(&v, &v).sqrt();
        if norm == 0.0 || !norm.is_finite() {
            return f64::NAN;
        }
        for x in &mut v {
            *x /= norm;
        }
        let mv = hessian_times(bb, &v);
        let rq = dot(&v, &mv);
        let done = lambda.is_finite() && (rq - lambda).abs() <= rel_tol * rq.abs();
        lambda = rq;
        if done {
            break;
        }
        v = mv;
    }
    lambda
}
