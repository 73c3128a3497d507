//! Rattlers placed at the centre of their cage (PHYSICS.md 2; issue 18,
//! phase B).
//!
//! A rattler carries no force: in a balanced state every overlap it has is
//! at the rounding level ([`crate::energy::ROUNDING_OVERLAP_ULPS`]). Where it
//! sits inside its cage is then arbitrary, and a minimizer leaves it wherever
//! its history put it (parked an ulp from a neighbour), so that the phi at
//! which its cage closes, and every state recorded near it, would depend on
//! that history. [`place_rattlers`] puts each rattler at the position that
//! maximises its smallest surface gap `r_kj - sigma_kj` to every other
//! particle, the backbone frozen: the centre of the largest (additively
//! weighted) empty ball of the cage, a function of the cage alone.
//!
//! The maximiser of `t(x) = min_j g_j(x)`, `g_j(x) = |x - x_j| - sigma_kj`,
//! is found in two phases:
//! 1. **Ascent.** With the near-active set `A` (gaps within
//!    [`ACTIVE_TOLERANCE`] of the smallest), the direction of steepest ascent
//!    of the min is the min-norm point `w` of the convex hull of the unit
//!    vectors `n_j = (x - x_j)/|x - x_j|`, `j` in `A`; every `g_j` is convex,
//!    so along `w` each gap grows at least as fast as its linearization, and
//!    the step to the first inactive gap the linear model says will become
//!    smallest raises `t` by at least `|w|` times the step (monotone ascent).
//!    It stops when `|w|` vanishes (0 lies in the hull: a stationary point).
//! 2. **Polish.** At the maximum `d + 1` gaps are equal (two cannot be: with
//!    `n_1 = -n_2` a sideways move increases both). Newton's method on
//!    `g_j(x) = t` for those `d + 1` gaps gives `(x, t)` to rounding, accepted
//!    when its Lagrange multipliers (`sum l_j n_j = 0`, `sum l_j = 1`) are
//!    non-negative and every other gap is at least `t`: a strict local
//!    maximum, reached from any start inside the same cage.
//!
//! Rattlers in contact with each other (a dimer) are placed in turn, each in
//! the cage made by the backbone and the other rattlers, sweeping in index
//! order until no rattler moves ([`CAGE_SWEEPS`] at most): the fixed point is
//! the configuration in which every rattler is centred in its own cage.
//! - A rattler none of whose cage's rattlers moved since its last placement
//!   is not placed again (its placement is a function of its cage).
//! - Rattlers whose active sets hold each other converge only linearly under
//!   the sweeps (on 2D N = 256, 7 % of placements ran into the 30-sweep cap
//!   with moves of 1e-11 to 1e-10 left). Once the sweeps' moves are small, the
//!   equal-gap conditions of all coupled rattlers are solved together by
//!   Newton's method (`joint_polish`), and the next sweep checks that each
//!   rattler is then at the strict maximum of its own cage.
//!
//! A rattler whose largest smallest gap is negative has no force-free
//! position: its cage has closed. Placed there it overlaps `d + 1` particles
//! equally, so the rattler rule no longer removes it (it joins the
//! backbone) once that overlap is above the rounding level.

use crate::space::{Packing, Vector};

/// Gaps within this fraction of the cage scale (the largest contact
/// distance) of the smallest count as active in the ascent: near the maximum
/// the ascent's active set holds the `d + 1` gaps the polish equates.
pub const ACTIVE_TOLERANCE: f64 = 1e-7;

/// Gaps within this fraction of the cage scale of the smallest are the
/// candidates of the polish (the `d + 1` it equates are chosen among them).
pub const POLISH_TOLERANCE: f64 = 1e-5;

/// Most sweeps over the rattlers.
pub const CAGE_SWEEPS: u32 = 30;

/// Most ascent steps per placement.
pub const ASCENT_STEPS: u32 = 400;

/// A particle farther than this many largest diameters (surface to surface)
/// from a rattler is not part of its cage.
pub const CAGE_RANGE: f64 = 2.0;

/// What a placement did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CageReport {
    /// Rattlers placed.
    pub rattlers: usize,
    /// Sweeps run.
    pub sweeps: u32,
    /// Largest move of a rattler in the first sweep.
    pub max_move: f64,
    /// Rattlers whose placement was only the ascent's (the polish found no
    /// strict maximum: a degenerate cage).
    pub unpolished: usize,
    /// The smallest gap of the rattler with the smallest one, after placement
    /// (`+inf` without rattlers); negative when a cage has closed.
    pub min_gap: f64,
}

/// Places every rattler (`rattler[k]`) at the centre of its cage, the other
/// particles fixed (see the module docs). Positions are changed in place.
pub fn place_rattlers<const D: usize>(packing: &mut Packing<D>, rattler: &[bool]) -> CageReport {
    let mut report = CageReport {
        min_gap: f64::INFINITY,
        ..CageReport::default()
    };
    let movers: Vec<usize> = (0..packing.len()).filter(|&k| rattler[k]).collect();
    report.rattlers = movers.len();
    if movers.is_empty() {
        return report;
    }
    let scale = packing.max_diameter();
    let mut cages = Cages::new(packing, &movers, rattler, scale);
    // Per mover: its active set at its last placement (particle indices),
    // the placement count at its last placement and at its last move.
    let mut sets: Vec<Option<Vec<usize>>> = vec![None; movers.len()];
    let mut placed_at = vec![0u64; movers.len()];
    let mut moved_at = vec![0u64; packing.len()];
    let mut count = 0u64;
    let mut joint_tries = 0;
    for sweep in 0..CAGE_SWEEPS {
        report.sweeps = sweep + 1;
        let mut largest = 0.0f64;
        for (m, &k) in movers.iter().enumerate() {
            // A placement is a function of the cage alone: a polished
            // rattler none of whose cage's rattlers moved since is where
            // placing it again would put it.
            if sweep > 0
                && sets[m].is_some()
                && cages.rattlers_near[m]
                    .iter()
                    .all(|&j| moved_at[j] <= placed_at[m])
            {
                continue;
            }
            count += 1;
            placed_at[m] = count;
            let cage = cages.cage(packing, m);
            if cage.rel.is_empty() {
                sets[m] = Some(Vec::new());
                continue;
            }
            let (y, _, set) = place_one_with_set(&cage.rel, &cage.sigma, scale);
            sets[m] = set.map(|set| set.into_iter().map(|i| cage.ids[i]).collect());
            if y != Vector::<D>::zeros() {
                packing.positions[k] += y;
                moved_at[k] = count;
                cages.moved(m, y.norm());
            }
            largest = largest.max(y.norm());
        }
        if sweep == 0 {
            report.max_move = largest;
        }
        if largest <= 16.0 * f64::EPSILON * scale {
            break;
        }
        // Rattlers that cage each other converge only linearly under the
        // sweeps (each move of one shifts the other's centre by a fixed
        // fraction of it). Once every active set is known, solve all their
        // equal-gap conditions at once by Newton's method; the next sweep
        // checks the result (a strict maximum for each rattler given the
        // others) and goes on sweeping if it is not.
        if sweep > 0 && joint_tries < JOINT_TRIES && largest <= JOINT_START * scale {
            let all: Option<Vec<&Vec<usize>>> = sets.iter().map(Option::as_ref).collect();
            if let Some(all) = all
                && let Some(moves) = joint_polish(packing, &movers, rattler, &all, scale)
            {
                joint_tries += 1;
                for (m, y) in moves.iter().enumerate() {
                    if *y != Vector::<D>::zeros() {
                        count += 1;
                        packing.positions[movers[m]] += y;
                        moved_at[movers[m]] = count;
                        cages.moved(m, y.norm());
                    }
                }
            }
        }
    }
    report.unpolished = sets.iter().filter(|s| s.is_none()).count();
    for m in 0..movers.len() {
        let cage = cages.cage(packing, m);
        let t = cage
            .rel
            .iter()
            .zip(&cage.sigma)
            .fold(f64::INFINITY, |t, (r, s)| t.min(r.norm() - s));
        report.min_gap = report.min_gap.min(t);
    }
    report
}

/// Joint Newton iterations are tried after a sweep whose largest move is
/// below this fraction of the cage scale (the active sets are settled).
const JOINT_START: f64 = 1e-4;

/// Most joint Newton solves per placement.
const JOINT_TRIES: u32 = 3;

/// Candidates of the cages are gathered once, this many largest diameters
/// beyond [`CAGE_RANGE`], and gathered again when rattlers have moved half
/// of it.
const CAGE_MARGIN: f64 = 1.0;

/// The cages of the rattlers of one placement.
struct Cages {
    /// Per mover, the particles within `CAGE_RANGE + CAGE_MARGIN` (surface
    /// to surface) when gathered, in index order.
    candidates: Vec<Vec<usize>>,
    /// Per mover, the rattlers among its candidates.
    rattlers_near: Vec<Vec<usize>>,
    movers: Vec<usize>,
    rattler: Vec<bool>,
    scale: f64,
    /// Largest distance a mover has moved since the candidates were
    /// gathered.
    drift: Vec<f64>,
}

/// One cage: minimum-image separations `x_k - x_j`, contact distances and
/// particle indices of the particles within [`CAGE_RANGE`].
struct Cage<const D: usize> {
    rel: Vec<Vector<D>>,
    sigma: Vec<f64>,
    ids: Vec<usize>,
}

impl Cages {
    fn new<const D: usize>(
        packing: &Packing<D>,
        movers: &[usize],
        rattler: &[bool],
        scale: f64,
    ) -> Self {
        let mut cages = Self {
            candidates: Vec::new(),
            rattlers_near: Vec::new(),
            movers: movers.to_vec(),
            rattler: rattler.to_vec(),
            scale,
            drift: vec![0.0; movers.len()],
        };
        cages.gather(packing);
        cages
    }

    fn gather<const D: usize>(&mut self, packing: &Packing<D>) {
        let range = (CAGE_RANGE + CAGE_MARGIN) * self.scale;
        self.candidates = self
            .movers
            .iter()
            .map(|&k| {
                let xk = packing.positions[k];
                (0..packing.len())
                    .filter(|&j| {
                        j != k && {
                            let r = packing.sim_box.min_image(xk - packing.positions[j]);
                            let s = 0.5 * (packing.diameters[k] + packing.diameters[j]);
                            r.norm() - s < range
                        }
                    })
                    .collect()
            })
            .collect();
        self.rattlers_near = self
            .candidates
            .iter()
            .map(|c| c.iter().copied().filter(|&j| self.rattler[j]).collect())
            .collect();
        self.drift.fill(0.0);
    }

    /// Records that mover `m` moved by `step`; gathers the candidates again
    /// before two movers could have closed the margin between them.
    fn moved(&mut self, m: usize, step: f64) {
        self.drift[m] += step;
        if self.drift[m] > 0.25 * CAGE_MARGIN * self.scale {
            self.drift.fill(f64::INFINITY);
        }
    }

    /// The cage of mover `m` (every particle within [`CAGE_RANGE`] largest
    /// diameters of it, surface to surface).
    fn cage<const D: usize>(&mut self, packing: &Packing<D>, m: usize) -> Cage<D> {
        if self.drift.iter().any(|d| d.is_infinite()) {
            self.gather(packing);
        }
        let k = self.movers[m];
        let xk = packing.positions[k];
        let mut cage = Cage {
            rel: Vec::new(),
            sigma: Vec::new(),
            ids: Vec::new(),
        };
        for &j in &self.candidates[m] {
            let r = packing.sim_box.min_image(xk - packing.positions[j]);
            let s = 0.5 * (packing.diameters[k] + packing.diameters[j]);
            if r.norm() - s < CAGE_RANGE * self.scale {
                cage.rel.push(r);
                cage.sigma.push(s);
                cage.ids.push(j);
            }
        }
        cage
    }
}

/// Newton's method on the equal-gap conditions of every rattler at once:
/// unknowns `(x_k, t_k)` per rattler, equations `|x_k - x_j| - sigma_kj =
/// t_k` for `j` in its active set, where `x_j` is itself unknown when `j` is
/// a rattler. Returns the moves, or `None` when it does not converge to
/// rounding within a small move (the sweeps then go on alone).
fn joint_polish<const D: usize>(
    packing: &Packing<D>,
    movers: &[usize],
    rattler: &[bool],
    sets: &[&Vec<usize>],
    scale: f64,
) -> Option<Vec<Vector<D>>> {
    if sets.iter().any(|set| set.len() != D + 1) {
        return None;
    }
    // The rattlers whose sets hold a rattler, and those rattlers: the
    // others are already where the sweeps put them.
    let mut coupled = vec![false; packing.len()];
    for (m, set) in sets.iter().enumerate() {
        for &j in set.iter().filter(|&&j| rattler[j]) {
            coupled[j] = true;
            coupled[movers[m]] = true;
        }
    }
    let all_movers = movers;
    let chosen: Vec<usize> = (0..movers.len()).filter(|&m| coupled[movers[m]]).collect();
    if chosen.is_empty() {
        return None;
    }
    let movers: Vec<usize> = chosen.iter().map(|&m| all_movers[m]).collect();
    let sets: Vec<&Vec<usize>> = chosen.iter().map(|&m| sets[m]).collect();
    let rattler: Vec<bool> = (0..packing.len()).map(|j| coupled[j]).collect();
    let mut local = vec![usize::MAX; packing.len()];
    for (m, &k) in movers.iter().enumerate() {
        local[k] = m;
    }
    let n = movers.len() * (D + 1);
    let mut x: Vec<Vector<D>> = movers.iter().map(|&k| packing.positions[k]).collect();
    let gap = |x: &[Vector<D>], m: usize, j: usize| {
        let xj = if rattler[j] {
            x[local[j]]
        } else {
            packing.positions[j]
        };
        let r = packing.sim_box.min_image(x[m] - xj);
        (
            r,
            0.5 * (packing.diameters[movers[m]] + packing.diameters[j]),
        )
    };
    // The start: each rattler's smallest gap of its set.
    let mut t: Vec<f64> = (0..movers.len())
        .map(|m| {
            sets[m].iter().fold(f64::INFINITY, |t, &j| {
                let (r, s) = gap(&x, m, j);
                t.min(r.norm() - s)
            })
        })
        .collect();
    let start = x.clone();
    for _ in 0..40 {
        let mut jac = nalgebra::DMatrix::<f64>::zeros(n, n);
        let mut res = nalgebra::DVector::<f64>::zeros(n);
        for m in 0..movers.len() {
            for (e, &j) in sets[m].iter().enumerate() {
                let row = m * (D + 1) + e;
                let (r, s) = gap(&x, m, j);
                let nr = r.norm();
                for a in 0..D {
                    jac[(row, m * (D + 1) + a)] += r[a] / nr;
                    if rattler[j] {
                        jac[(row, local[j] * (D + 1) + a)] -= r[a] / nr;
                    }
                }
                jac[(row, m * (D + 1) + D)] = -1.0;
                res[row] = nr - s - t[m];
            }
        }
        let dx = jac.lu().solve(&(-res))?;
        for m in 0..movers.len() {
            for a in 0..D {
                x[m][a] += dx[m * (D + 1) + a];
            }
            t[m] += dx[m * (D + 1) + D];
        }
        if !dx.iter().all(|v| v.is_finite()) {
            return None;
        }
        // Positions are absolute here: their rounding is `eps |x|`.
        let size = x.iter().fold(scale, |s, xm| s.max(xm.amax()));
        if dx.amax() <= 4.0 * f64::EPSILON * size {
            let mut moves = vec![Vector::<D>::zeros(); all_movers.len()];
            for (i, &m) in chosen.iter().enumerate() {
                moves[m] = x[i] - start[i];
            }
            return moves
                .iter()
                .all(|y| y.norm() <= 1e-3 * scale)
                .then_some(moves);
        }
    }
    None
}

/// Gaps and unit vectors at displacement `y`.
fn gaps<const D: usize>(
    rel: &[Vector<D>],
    sigma: &[f64],
    y: &Vector<D>,
) -> (Vec<f64>, Vec<Vector<D>>) {
    rel.iter()
        .zip(sigma)
        .map(|(r0, s)| {
            let r = r0 + y;
            let n = r.norm();
            (n - s, r / n)
        })
        .unzip()
}

/// The displacement that puts one particle at the maximum of its smallest
/// gap, that maximum, and whether the polish confirmed it (see the module
/// docs). `rel[j] = x_k - x_j` at the start.
#[must_use]
pub fn place_one<const D: usize>(
    rel: &[Vector<D>],
    sigma: &[f64],
    scale: f64,
) -> (Vector<D>, f64, bool) {
    let (y, t, set) = place_one_with_set(rel, sigma, scale);
    (y, t, set.is_some())
}

/// [`place_one`], with the `d + 1` gaps (indices into `rel`) the polish
/// equated instead of whether it did.
fn place_one_with_set<const D: usize>(
    rel: &[Vector<D>],
    sigma: &[f64],
    scale: f64,
) -> (Vector<D>, f64, Option<Vec<usize>>) {
    let mut y = Vector::<D>::zeros();
    // 1. Ascent.
    for _ in 0..ASCENT_STEPS {
        let (g, n) = gaps(rel, sigma, &y);
        let m = g.iter().copied().fold(f64::INFINITY, f64::min);
        let active: Vec<usize> = (0..g.len())
            .filter(|&j| g[j] <= m + ACTIVE_TOLERANCE * scale)
            .collect();
        let hull: Vec<Vector<D>> = active.iter().map(|&j| n[j]).collect();
        let w = min_norm_point(&hull);
        let rate = w.norm();
        if rate <= 1e-9 {
            // Stationary to first order. With fewer than d independent
            // active normals (a particle squeezed on the line between two
            // neighbours, or the plane of three) it is a saddle of the
            // smallest gap, not its maximum: every active gap grows to
            // second order across it.
            match sideways(rel, sigma, &y, &hull, m, scale) {
                Some(next) => {
                    y = next;
                    continue;
                }
                None => break,
            }
        }
        let d = w / rate;
        let mut step = 0.5 * scale;
        for j in 0..g.len() {
            // Active gaps grow at least at `rate` along `d` (`n_j . w >=
            // |w|^2` for every point of the hull): only the others limit
            // the step.
            if g[j] <= m + ACTIVE_TOLERANCE * scale {
                continue;
            }
            let slope = n[j].dot(&d);
            if slope < rate {
                step = step.min((g[j] - m) / (rate - slope));
            }
        }
        // NaN (a degenerate gap) stops too.
        if (step * rate).partial_cmp(&(f64::EPSILON * scale)) != Some(std::cmp::Ordering::Greater) {
            break;
        }
        y += d * step;
    }
    // 2. Polish on d + 1 equal gaps.
    let (g, _) = gaps(rel, sigma, &y);
    let m = g.iter().copied().fold(f64::INFINITY, f64::min);
    let mut order: Vec<usize> = (0..g.len()).collect();
    order.sort_by(|&a, &b| g[a].total_cmp(&g[b]).then(a.cmp(&b)));
    let near: Vec<usize> = order
        .iter()
        .copied()
        .take_while(|&j| g[j] <= m + POLISH_TOLERANCE * scale)
        .take(8)
        .collect();
    let mut best: Option<(Vector<D>, f64, Vec<usize>)> = None;
    if near.len() > D {
        for subset in subsets(near.len(), D + 1) {
            let set: Vec<usize> = subset.iter().map(|&i| near[i]).collect();
            if let Some((yp, t)) = polish(rel, sigma, &set, y, m, scale)
                && best.as_ref().is_none_or(|(_, tb, _)| t > *tb)
            {
                best = Some((yp, t, set));
            }
        }
    }
    match best {
        Some((yp, t, set)) => (yp, t, Some(set)),
        None => (y, m, None),
    }
}

/// A step off a first-order stationary point whose active normals span
/// fewer than `d` dimensions: along the first direction orthogonal to all
/// of them (right singular vector of a vanishing singular value), the sign
/// and length (halved from `scale / 8`) that raise the smallest gap most.
/// `None` when the normals span every direction (a true maximum) or no such
/// step raises it.
fn sideways<const D: usize>(
    rel: &[Vector<D>],
    sigma: &[f64],
    y: &Vector<D>,
    hull: &[Vector<D>],
    m: f64,
    scale: f64,
) -> Option<Vector<D>> {
    let mut a = nalgebra::DMatrix::<f64>::zeros(hull.len().max(D), D);
    for (row, v) in hull.iter().enumerate() {
        for c in 0..D {
            a[(row, c)] = v[c];
        }
    }
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    let k = (0..D).find(|&k| svd.singular_values[k] <= 1e-8)?;
    let dir = Vector::<D>::from_iterator((0..D).map(|c| vt[(k, c)]));
    let smallest = |p: &Vector<D>| {
        let (g, _) = gaps(rel, sigma, p);
        g.into_iter().fold(f64::INFINITY, f64::min)
    };
    let mut h = scale / 8.0;
    for _ in 0..40 {
        let (up, down) = (y + dir * h, y - dir * h);
        let (gu, gd) = (smallest(&up), smallest(&down));
        if gu.max(gd) > m {
            return Some(if gu >= gd { up } else { down });
        }
        h *= 0.5;
    }
    None
}

/// Newton's method on `g_j(y) = t`, `j` in `set` (`d + 1` gaps), from `(y,
/// m)`; `Some` when it converges to a strict local maximum of the smallest
/// gap near `y` (non-negative multipliers, no other gap below `t`).
fn polish<const D: usize>(
    rel: &[Vector<D>],
    sigma: &[f64],
    set: &[usize],
    y0: Vector<D>,
    t0: f64,
    scale: f64,
) -> Option<(Vector<D>, f64)> {
    let k = D + 1;
    let (mut y, mut t) = (y0, t0);
    let mut done = false;
    for _ in 0..40 {
        let mut jac = nalgebra::DMatrix::<f64>::zeros(k, k);
        let mut res = nalgebra::DVector::<f64>::zeros(k);
        for (row, &j) in set.iter().enumerate() {
            let r = rel[j] + y;
            let nr = r.norm();
            for a in 0..D {
                jac[(row, a)] = r[a] / nr;
            }
            jac[(row, D)] = -1.0;
            res[row] = nr - sigma[j] - t;
        }
        let dx = jac.lu().solve(&(-res))?;
        for a in 0..D {
            y[a] += dx[a];
        }
        t += dx[D];
        if dx.amax() <= 4.0 * f64::EPSILON * scale {
            done = true;
            break;
        }
    }
    if !done || (y - y0).norm() > 1e-3 * scale || !t.is_finite() {
        return None;
    }
    // Multipliers: sum l_j n_j = 0, sum l_j = 1.
    let mut a = nalgebra::DMatrix::<f64>::zeros(k, k);
    for (col, &j) in set.iter().enumerate() {
        let r = rel[j] + y;
        let n = r / r.norm();
        for row in 0..D {
            a[(row, col)] = n[row];
        }
        a[(D, col)] = 1.0;
    }
    let mut rhs = nalgebra::DVector::<f64>::zeros(k);
    rhs[D] = 1.0;
    let l = a.lu().solve(&rhs)?;
    // A NaN multiplier is not a non-negative one.
    if l.iter().any(|&v| v.is_nan() || v < -1e-9) {
        return None;
    }
    let (g, _) = gaps(rel, sigma, &y);
    if g.iter().any(|&gj| gj < t - 64.0 * f64::EPSILON * scale) {
        return None;
    }
    Some((y, t))
}

/// The point of smallest norm in the convex hull of `v` (zero when the hull
/// holds the origin), by enumeration of the faces: for every subset of at
/// most `D + 1` points, the projection of the origin onto its affine hull,
/// kept when its barycentric weights are non-negative. The hulls here hold
/// a few unit vectors.
#[must_use]
pub fn min_norm_point<const D: usize>(v: &[Vector<D>]) -> Vector<D> {
    let mut best: Option<Vector<D>> = None;
    let count = v.len().min(12);
    for size in 1..=(D + 1).min(count) {
        for subset in subsets(count, size) {
            let Some(p) = affine_projection(v, &subset) else {
                continue;
            };
            if best.is_none_or(|b| p.norm_squared() < b.norm_squared()) {
                best = Some(p);
            }
        }
    }
    best.unwrap_or_else(Vector::<D>::zeros)
}

/// Projection of the origin onto the affine hull of `v[subset]`, if its
/// barycentric weights are all non-negative (the point is in the face).
fn affine_projection<const D: usize>(v: &[Vector<D>], subset: &[usize]) -> Option<Vector<D>> {
    let m = subset.len();
    if m == 1 {
        return Some(v[subset[0]]);
    }
    // p = v0 + sum_i c_i (v_i - v0); Gram system for c.
    let v0 = v[subset[0]];
    let e: Vec<Vector<D>> = subset[1..].iter().map(|&i| v[i] - v0).collect();
    let mut gram = nalgebra::DMatrix::<f64>::zeros(m - 1, m - 1);
    let mut rhs = nalgebra::DVector::<f64>::zeros(m - 1);
    for a in 0..m - 1 {
        for b in 0..m - 1 {
            gram[(a, b)] = e[a].dot(&e[b]);
        }
        rhs[a] = -v0.dot(&e[a]);
    }
    let c = gram.clone().cholesky()?.solve(&rhs);
    let w0 = 1.0 - c.sum();
    if w0 < -1e-12 || c.iter().any(|&x| x < -1e-12) {
        return None;
    }
    let mut p = v0;
    for (ci, ei) in c.iter().zip(&e) {
        p += ei * *ci;
    }
    Some(p)
}

/// Every `size`-subset of `0..n`, in lexicographic order.
fn subsets(n: usize, size: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut idx: Vec<usize> = (0..size).collect();
    if size > n {
        return out;
    }
    loop {
        out.push(idx.clone());
        let mut i = size;
        while i > 0 && idx[i - 1] == n - size + i - 1 {
            i -= 1;
        }
        if i == 0 {
            return out;
        }
        idx[i - 1] += 1;
        for k in i..size {
            idx[k] = idx[k - 1] + 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::space::SimBox;

    /// A disk of diameter 1 among three disks of diameter `big` at the
    /// vertices of an equilateral triangle of side `a`, centred at `c`: the
    /// centre of the cage is the triangle's centre, with gap
    /// `a / sqrt(3) - (1 + big) / 2` (closed form).
    fn triangle_cage(start: Vector<2>) -> Packing<2> {
        let (a, big) = (2.6, 1.4);
        let c = Vector::<2>::new(5.0, 5.0);
        let rho = a / 3f64.sqrt();
        let mut positions: Vec<Vector<2>> = (0..3)
            .map(|k| {
                let th =
                    std::f64::consts::FRAC_PI_2 + f64::from(k) * 2.0 * std::f64::consts::PI / 3.0;
                c + Vector::<2>::new(th.cos(), th.sin()) * rho
            })
            .collect();
        positions.push(c + start);
        Packing {
            positions,
            diameters: vec![big, big, big, 1.0],
            sim_box: SimBox::new(20.0),
        }
    }

    #[test]
    fn a_disk_in_a_triangular_cage_goes_to_its_centre_from_any_start() {
        let rattler = [false, false, false, true];
        let gap = 2.6 / 3f64.sqrt() - 1.2;
        let mut ends = Vec::new();
        for start in [
            Vector::<2>::new(0.0, 0.0),
            Vector::<2>::new(0.2, -0.05),
            Vector::<2>::new(-0.1, 0.25),
            Vector::<2>::new(0.0, -0.2),
        ] {
            let mut p = triangle_cage(start);
            let r = place_rattlers(&mut p, &rattler);
            assert_eq!(r.unpolished, 0);
            assert!((r.min_gap - gap).abs() < 1e-14, "{} vs {gap}", r.min_gap);
            let x = p.positions[3];
            assert!((x - Vector::<2>::new(5.0, 5.0)).norm() < 1e-14, "{x:?}");
            ends.push(x);
        }
        // History independence: every start ends within a few ulps.
        for e in &ends {
            assert!((e - ends[0]).norm() < 8.0 * f64::EPSILON * 5.0);
        }
    }

    #[test]
    fn a_squeezed_disk_leaves_the_line_between_two_neighbours() {
        // Two collinear neighbours pressing on it (overlap 0.05 each) and a
        // cage of four more farther out: the placement moves it off the
        // line to a force-free position.
        let c = Vector::<2>::new(5.0, 5.0);
        let mut positions = vec![
            c + Vector::<2>::new(-1.15, 0.0),
            c + Vector::<2>::new(1.15, 0.0),
            c + Vector::<2>::new(0.0, 1.6),
            c + Vector::<2>::new(0.0, -1.7),
        ];
        positions.push(c);
        let mut p = Packing {
            positions,
            diameters: vec![1.4; 4].into_iter().chain([1.0]).collect(),
            sim_box: SimBox::new(20.0),
        };
        let r = place_rattlers(&mut p, &[false, false, false, false, true]);
        assert!(r.min_gap > 0.0, "{r:?}");
        // The gaps to the two side neighbours and the nearer of the top and
        // bottom ones are equal at the maximum.
        let g = |j: usize| (p.positions[4] - p.positions[j]).norm() - 1.2;
        assert!((g(0) - g(1)).abs() < 1e-14 && (g(0) - g(2)).abs() < 1e-14);
        assert!(g(3) > g(0));
    }

    /// Two small disks in an oval ring of eight large ones, each caging
    /// the other.
    fn dimer_cage(left: Vector<2>, right: Vector<2>) -> Packing<2> {
        let c = Vector::<2>::new(6.0, 6.0);
        let mut positions: Vec<Vector<2>> = (0..8)
            .map(|k| {
                let th = f64::from(k) * std::f64::consts::PI / 4.0 + 0.1;
                c + Vector::<2>::new(2.55 * th.cos(), 1.95 * th.sin())
            })
            .collect();
        positions.push(c + Vector::<2>::new(-0.6, 0.0) + left);
        positions.push(c + Vector::<2>::new(0.6, 0.0) + right);
        Packing {
            positions,
            diameters: vec![1.4; 8].into_iter().chain([1.0, 1.0]).collect(),
            sim_box: SimBox::new(20.0),
        }
    }

    #[test]
    fn two_rattlers_that_cage_each_other_reach_their_joint_centre_from_any_start() {
        let rattler: Vec<bool> = (0..10).map(|k| k >= 8).collect();
        let smallest = |p: &Packing<2>, k: usize, x: Vector<2>| {
            (0..10)
                .filter(|&j| j != k)
                .map(|j| (x - p.positions[j]).norm() - 0.5 * (p.diameters[k] + p.diameters[j]))
                .fold(f64::INFINITY, f64::min)
        };
        let mut ends = Vec::new();
        for (l, r) in [
            (Vector::<2>::zeros(), Vector::<2>::zeros()),
            (Vector::<2>::new(0.1, 0.2), Vector::<2>::new(-0.05, -0.1)),
            (Vector::<2>::new(-0.2, -0.1), Vector::<2>::new(0.15, 0.25)),
        ] {
            let mut p = dimer_cage(l, r);
            let report = place_rattlers(&mut p, &rattler);
            assert_eq!(report.unpolished, 0);
            assert!(report.sweeps < 12, "{report:?}");
            // Each rattler caps the other: the gap between them is each
            // one's smallest gap.
            let between = (p.positions[8] - p.positions[9]).norm() - 1.0;
            for k in [8, 9] {
                let t = smallest(&p, k, p.positions[k]);
                assert!((between - t).abs() < 1e-13, "{between} vs {t}");
                // Brute force: no point near it has a larger smallest gap,
                // the other rattler held where it is.
                for i in -20..=20 {
                    for j in -20..=20 {
                        let x =
                            p.positions[k] + Vector::<2>::new(f64::from(i), f64::from(j)) * 2e-3;
                        assert!(smallest(&p, k, x) <= t + 1e-12, "{k}: {i} {j}");
                    }
                }
            }
            // A fixed point: placing again moves nothing.
            let again = place_rattlers(&mut p.clone(), &rattler);
            assert!(again.max_move <= 16.0 * f64::EPSILON * 1.4, "{again:?}");
            ends.push((p.positions[8], p.positions[9]));
        }
        // History independence to a few ulps of the positions.
        for (a, b) in &ends {
            assert!((a - ends[0].0).norm() < 1e-13 && (b - ends[0].1).norm() < 1e-13);
        }
    }

    #[test]
    fn min_norm_points_of_small_hulls() {
        let v = [Vector::<2>::new(1.0, 1.0), Vector::<2>::new(1.0, -1.0)];
        assert!((min_norm_point(&v) - Vector::<2>::new(1.0, 0.0)).norm() < 1e-15);
        let tri = [
            Vector::<2>::new(1.0, 0.0),
            Vector::<2>::new(-0.5, 0.8),
            Vector::<2>::new(-0.5, -0.8),
        ];
        assert!(min_norm_point(&tri).norm() < 1e-15);
        assert_eq!(subsets(4, 2).len(), 6);
        assert_eq!(subsets(5, 3).len(), 10);
    }
}
