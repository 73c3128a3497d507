//! The push past a fold (PHYSICS.md 9, crossing).
//!
//! At a fold (saddle-node) the lowest non-trivial eigenvalue of the backbone
//! Hessian vanishes like `sqrt(phi* - phi)`: the minimum and a saddle merge
//! along the soft mode `v`, and the family's non-affine tangent `u`
//! (`M u = -Xi_B`) diverges along `v`, since `Xi_B . v != 0`. Past `phi*`
//! nothing holds the packing, and it leaves along `v` in the direction the
//! minimum was moving. A relaxation started from the affine compression of
//! the last stable state starts where the force along `v` is of the order
//! of the compression step (a few ulps): FIRE crawls off on rounding-level
//! forces, and where it goes then depends on its own adaptive time step.
//! This pushes it onto the way out: the state's soft mode, signed along the
//! family's motion (`dx / d ln phi = -(x + u) / d`, so the non-affine part
//! of the motion is `-u`), scaled so that the largest particle displacement
//! is [`PUSH_OVERLAP_FRACTION`] of the mean backbone overlap (far below the
//! overlaps that decide where the packing goes, far above the rounding
//! level of the positions). Measured (`crates/jamrec-sim/tests/sim/newton.rs`, 2D N = 32 seed 1):
//! pushes from 1e-4 to 100 times this amplitude, and a small one backwards,
//! reach one network at each fold, the unpushed start another; the pushed
//! relaxations take 2 to 3 times more FIRE iterations (1,600 to 3,200
//! against 600 to 700): the push fixes the destination, it does not save
//! time.

use super::Backbone;
use super::hessian::PinnedFactor;
use super::tangent::{family_tangent, lowest_eigenvalue};
use crate::energy::Observables;
use crate::space::{Packing, Vector};

/// Largest particle displacement of the push, relative to the mean overlap
/// of the backbone contacts.
pub const PUSH_OVERLAP_FRACTION: f64 = 1e-2;

/// Least `|v . u| / |u|` (soft mode `v`, unit norm; non-affine tangent `u`)
/// at which a state is taken to sit just below a fold: the tangent there is
/// dominated by the soft mode. Below it the instability ahead is not a fold
/// of this state's family (a contact that opens and takes the backbone's
/// stability with it, say), and there is no soft mode to push along.
pub const FOLD_ALIGNMENT_MIN: f64 = 0.5;

/// The push past a fold of a stable state.
#[derive(Clone, Debug)]
pub struct FoldPush<const D: usize> {
    /// The lowest non-trivial eigenvalue of the backbone Hessian.
    pub lambda_min: f64,
    /// `|v . u| / |u|`, the alignment of the soft mode with the tangent.
    pub alignment: f64,
    /// The displacement of every particle (zero on rattlers), in the
    /// state's box units.
    pub displacement: Vec<Vector<D>>,
}

/// The push past the fold ahead of `packing` (observables `obs`, a stable
/// force-balanced state): `None` when its pinned Hessian cannot be factored,
/// it has no contacts, or the soft mode is not the tangent's direction
/// ([`FOLD_ALIGNMENT_MIN`]). One factorization.
#[must_use]
pub fn fold_push<const D: usize>(
    packing: &Packing<D>,
    obs: &Observables<D>,
) -> Option<FoldPush<D>> {
    let bb = Backbone::new(obs, packing.sim_box.volume());
    let factor = PinnedFactor::new(&bb).ok()?;
    let (lambda_min, mode, _) = lowest_eigenvalue(&bb, &factor, 300, 1e-12);
    let u = family_tangent(packing, &bb, &factor).nonaffine;
    let vu: f64 = mode.iter().zip(&u).map(|(v, u)| v.dot(u)).sum();
    let u_norm = u.iter().map(|u| u.norm_squared()).sum::<f64>().sqrt();
    let alignment = (vu / u_norm).abs();
    let (overlap_sum, count) = obs.backbone.iter().fold((0.0, 0usize), |(s, n), &k| {
        let c = &obs.contacts[k];
        (s + (c.sigma - c.r), n + 1)
    });
    let largest = mode.iter().map(|v| v.norm()).fold(0.0, f64::max);
    if !(alignment >= FOLD_ALIGNMENT_MIN && lambda_min.is_finite()) || count == 0 || largest == 0.0
    {
        return None;
    }
    // The motion's non-affine part is -u: push along -sign(v . u) v.
    let scale = -vu.signum() * PUSH_OVERLAP_FRACTION * (overlap_sum / count as f64) / largest;
    Some(FoldPush {
        lambda_min,
        alignment,
        displacement: mode.iter().map(|v| *v * scale).collect(),
    })
}

impl<const D: usize> FoldPush<D> {
    /// `from` (the state the push was computed at) compressed affinely to
    /// `phi` and pushed.
    #[must_use]
    pub fn apply(&self, from: &Packing<D>, phi: f64) -> Packing<D> {
        let mut q = from.clone();
        q.scale_to_phi(phi);
        let ratio = q.sim_box.box_len / from.sim_box.box_len;
        for (x, dx) in q.positions.iter_mut().zip(&self.displacement) {
            *x += *dx * ratio;
        }
        q
    }
}

/// Most inverse iterations for [`saddle_push`].
pub const SADDLE_ITERATIONS: u32 = 300;

/// The push off a saddle (PHYSICS.md 9, crossing): `packing` (observables
/// `obs`) is force-balanced on a network whose pinned Hessian is not
/// positive definite, the state a relaxation stopped on just past an event
/// whose new network cannot hold the packing (an opening at alpha = 2).
/// Its negative mode, by inverse iteration with a sparse LU of the pinned
/// Hessian (which converges to the eigenvalue nearest zero: just past the
/// event the negative one is small), signed along `motion` (the non-affine
/// motion of the family that reached the event) and scaled as
/// [`fold_push`]'s. `None` when the LU fails, the backbone is empty, or the
/// mode found is not negative. One factorization (a sparse LU).
#[must_use]
pub fn saddle_push<const D: usize>(
    packing: &Packing<D>,
    obs: &Observables<D>,
    motion: &[Vector<D>],
) -> Option<FoldPush<D>> {
    let bb = Backbone::new(obs, packing.sim_box.volume());
    let lu = super::hessian::PinnedLu::new(&bb)?;
    let (lambda, mode, _) =
        super::tangent::inverse_iteration(&bb, &|v| lu.solve(v), SADDLE_ITERATIONS, 1e-10);
    let norm = mode.iter().map(|x| x.norm_squared()).sum::<f64>().sqrt();
    let (overlap_sum, count) = obs.backbone.iter().fold((0.0, 0usize), |(s, n), &k| {
        let c = &obs.contacts[k];
        (s + (c.sigma - c.r), n + 1)
    });
    if !(lambda < 0.0 && norm > 0.0) || count == 0 {
        return None;
    }
    let largest = mode.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let along: f64 = mode.iter().zip(motion).map(|(v, m)| v.dot(m)).sum();
    let sign = if along < 0.0 { -1.0 } else { 1.0 };
    let scale = sign * PUSH_OVERLAP_FRACTION * (overlap_sum / count as f64) / largest;
    let vu: f64 = mode.iter().zip(motion).map(|(v, u)| v.dot(u)).sum();
    let m_norm = motion.iter().map(|u| u.norm_squared()).sum::<f64>().sqrt();
    Some(FoldPush {
        lambda_min: lambda,
        alignment: if m_norm > 0.0 {
            (vu / m_norm).abs()
        } else {
            0.0
        },
        displacement: mode.iter().map(|v| *v * scale).collect(),
    })
}
