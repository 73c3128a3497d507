//! Properties of `space`, each checked against brute force on random cases
//! drawn by proptest: the Lees-Edwards minimum image (2D and 3D, any strain)
//! and the neighbour list (cells or the all-pairs fallback) against an
//! all-pairs loop, for bidisperse packings at several densities, sheared,
//! unwrapped, and after moves within the skin.
//!
//! proptest runs without its `std` feature (`Cargo.toml`): its `std` asks for
//! `regex-syntax`'s default feature, which the tree otherwise builds without,
//! and `cargo test` would then compile regex, arrow and rerun (and the
//! packages on them) a second time. Without `std` its runner is deterministic
//! (the same cases every run), does not persist failures and does not catch
//! panics, so the checks below fail by `prop_assert!` (and shrink).

use std::cell::Cell;
use std::collections::BTreeSet;

use jamrec_sim::space::{
    NeighborList, NeighborParams, Packing, SimBox, Vector, bidisperse_diameters,
};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The lattice translation `k_x a_x + k_y a_y (+ k_z a_z)` of a box of side
/// `l` and Lees-Edwards strain `strain`: one box up in y is `strain * l`
/// over in x.
fn translation<const D: usize>(l: f64, strain: f64, k: [i64; D]) -> Vector<D> {
    let mut t = Vector::<D>::zeros();
    t[0] = (k[0] as f64 + strain * k[1] as f64) * l;
    for a in 1..D {
        t[a] = k[a] as f64 * l;
    }
    t
}

/// Every `k` in `{-r, ..., r}^D`.
fn cube<const D: usize>(r: i64) -> Vec<[i64; D]> {
    let side = (2 * r + 1) as usize;
    (0..side.pow(D as u32))
        .map(|mut m| {
            std::array::from_fn(|_| {
                let k = (m % side) as i64 - r;
                m /= side;
                k
            })
        })
        .collect()
}

/// The strain reduced to `[-1/2, 1/2]` by the standard library's rounding
/// (not the box's own): the same lattice of images, on a reduced basis.
fn reduce(strain: f64) -> f64 {
    strain - strain.round()
}

/// `SimBox::min_image` of `d` in a box of side `l` and strain `strain`:
///
/// 1. `d - m` is a lattice translation (integer `k`, raw strain);
/// 2. every component of `m` is in `[-L/2, L/2]`;
/// 3. no lattice translate of `m` is shorter, whenever the nearest image is
///    shorter than `L/2`, the range interactions use (the protocol keeps the
///    box side above twice the interaction range). At `L/2` itself images
///    tie: with strain 1/2 the corner `(-L/2, L/2)` has the image
///    `(0, -L/2)` one box down. For `m` in the box every translate with
///    some `|k_a| > 2` on the reduced basis is longer than `m`, so
///    `{-2..2}^D` is the whole search.
fn check_min_image<const D: usize>(l: f64, strain: f64, d: Vector<D>) -> Result<(), TestCaseError> {
    let m = SimBox::<D> { box_len: l, strain }.min_image(d);
    let eps = f64::EPSILON;
    prop_assert!(m.iter().all(|c| c.is_finite()), "m = {m:?}");

    // 1. k_y (and k_z) from y (and z), then k_x from x with the raw strain.
    let q = (d - m) / l;
    let ky = q[1].round();
    let tol = 8.0 * eps * (d.amax() / l + 1.0);
    prop_assert!((q[1] - ky).abs() <= tol, "y: d - m = {q:?} L");
    if D == 3 {
        prop_assert!((q[2] - q[2].round()).abs() <= tol, "z: d - m = {q:?} L");
    }
    let kx = q[0] - ky * strain;
    let tol_x = tol + 8.0 * eps * ky.abs() * (1.0 + strain.abs());
    prop_assert!(
        (kx - kx.round()).abs() <= tol_x,
        "x: d - m = {q:?} L, k_y = {ky}"
    );

    // 2. In the box.
    let half = 0.5 * l * (1.0 + 4.0 * eps);
    prop_assert!(
        m.iter().all(|c| c.abs() <= half),
        "m = {m:?} outside the box"
    );

    // 3. Nearest among the neighbouring images.
    let g = reduce(strain);
    let nearest = cube::<D>(2)
        .into_iter()
        .map(|k| (m + translation(l, g, k)).norm())
        .fold(f64::INFINITY, f64::min);
    if nearest < 0.5 * l * (1.0 - 1e-12) {
        prop_assert!(
            m.norm() <= nearest + 8.0 * eps * l,
            "|m| = {:e} but an image is at {nearest:e} (m = {m:?})",
            m.norm()
        );
    }
    Ok(())
}

/// Box sides from 0.3 to 300.
fn box_len() -> impl Strategy<Value = f64> {
    (-0.5f64..2.5).prop_map(|e| 10f64.powf(e))
}

/// Strains: any in [-20, 20], integers (the unsheared lattice), half
/// integers (the most sheared one, where rounding ties), and near zero.
fn strain() -> BoxedStrategy<f64> {
    prop_oneof![
        6 => -20.0f64..20.0,
        1 => (-5i32..=5).prop_map(f64::from),
        1 => (-5i32..=5).prop_map(|k| f64::from(k) + 0.5),
        1 => -1e-12f64..1e-12,
    ]
    .boxed()
}

/// Separations in units of the box side: within one image, within a few,
/// far (50 boxes), on the half-box planes where the rounding ties, and next
/// to a lattice vector.
fn separation<const D: usize>() -> BoxedStrategy<[f64; D]> {
    let ties = prop::sample::select(vec![-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]);
    prop_oneof![
        3 => prop::array::uniform::<_, D>(-0.6f64..0.6),
        3 => prop::array::uniform::<_, D>(-3.0f64..3.0),
        2 => prop::array::uniform::<_, D>(-50.0f64..50.0),
        1 => prop::array::uniform::<_, D>(ties),
        1 => prop::array::uniform::<_, D>(
            (-4i32..=4, -1e-9f64..1e-9).prop_map(|(k, e)| f64::from(k) + e)
        ),
    ]
    .boxed()
}

proptest! {
    #![proptest_config(Config::with_cases(20_000))]

    #[test]
    fn min_image_is_a_lattice_image_in_the_box_and_the_nearest_2d(
        l in box_len(), strain in strain(), u in separation::<2>(),
    ) {
        check_min_image::<2>(l, strain, Vector::<2>::from(u) * l)?;
    }

    #[test]
    fn min_image_is_a_lattice_image_in_the_box_and_the_nearest_3d(
        l in box_len(), strain in strain(), u in separation::<3>(),
    ) {
        check_min_image::<3>(l, strain, Vector::<3>::from(u) * l)?;
    }
}

/// The nearest-image distance of `d` by brute force, independent of
/// `SimBox::min_image`: reduced coordinates rounded to the nearest integers
/// (`|s_a| <= 1/2`), then the `3^D` translates `ks` around them. Complete
/// for every pair nearer than `L/2`: its nearest image has `|s_y| < 1/2`
/// (so `k_y = 0`) and then `|s_x + g s_y| < 1` (so `|k_x| <= 1`).
fn brute_distance<const D: usize>(l: f64, g: f64, ks: &[[i64; D]], d: Vector<D>) -> f64 {
    let mut s = d / l;
    s[0] -= g * s[1];
    for sa in s.iter_mut() {
        *sa -= sa.round();
    }
    let mut r = s * l;
    r[0] += g * s[1] * l;
    ks.iter()
        .map(|&k| (r + translation(l, g, k)).norm())
        .fold(f64::INFINITY, f64::min)
}

/// Pairs `i < j` nearer than `range(i, j)` by an all-pairs loop: those surely
/// nearer, and those at the threshold itself (within 1e-12 relative, where
/// the last bits of rounding decide), which either answer may include.
fn all_pairs<const D: usize>(
    x: &[Vector<D>],
    l: f64,
    strain: f64,
    range: impl Fn(usize, usize) -> f64,
) -> (Vec<[u32; 2]>, Vec<[u32; 2]>) {
    let g = reduce(strain);
    let ks = cube::<D>(1);
    let (mut sure, mut edge) = (Vec::new(), Vec::new());
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let r = brute_distance(l, g, &ks, x[i] - x[j]);
            let rc = range(i, j);
            if r < rc * (1.0 - 1e-12) {
                sure.push([i as u32, j as u32]);
            } else if r < rc * (1.0 + 1e-12) {
                edge.push([i as u32, j as u32]);
            }
        }
    }
    (sure, edge)
}

/// `got` lists every pair of `sure` once, `i < j`, and nothing outside
/// `sure` and `edge`.
fn same_pairs(
    got: &[[u32; 2]],
    sure: &[[u32; 2]],
    edge: &[[u32; 2]],
    what: &str,
) -> Result<(), TestCaseError> {
    let set: BTreeSet<[u32; 2]> = got.iter().copied().collect();
    prop_assert_eq!(set.len(), got.len(), "{}: a pair listed twice", what);
    prop_assert!(
        got.iter().all(|p| p[0] < p[1]),
        "{}: a pair not i < j",
        what
    );
    let missing: Vec<_> = sure.iter().filter(|p| !set.contains(*p)).collect();
    prop_assert!(
        missing.is_empty(),
        "{}: {} pairs missing: {:?}",
        what,
        missing.len(),
        missing
    );
    let extra: Vec<_> = got
        .iter()
        .filter(|p| sure.binary_search(p).is_err() && edge.binary_search(p).is_err())
        .collect();
    prop_assert!(
        extra.is_empty(),
        "{}: {} pairs out of range: {:?}",
        what,
        extra.len(),
        extra
    );
    Ok(())
}

/// A random direction, of length `len`.
fn displacement<const D: usize>(rng: &mut ChaCha8Rng, len: f64) -> Vector<D> {
    loop {
        let v = Vector::<D>::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v * (len / n);
        }
    }
}

/// Whether the list takes its cell path (3 or more cells along every axis,
/// the x cells widened by the shear) rather than the all-pairs fallback.
fn uses_cells<const D: usize>(l: f64, strain: f64, range: f64) -> bool {
    (0..D).all(|a| {
        let w = if a == 0 {
            (1.0 + reduce(strain).abs()) * range
        } else {
            range
        };
        (l / w).floor() >= 3.0
    })
}

/// One case of the neighbour-list property.
#[derive(Clone, Debug)]
struct ListCase {
    /// Particles (even: half small, half 1.4 times larger).
    n: usize,
    /// Packing fraction.
    phi: f64,
    /// Lees-Edwards strain.
    strain: f64,
    /// The list's skin.
    skin: f64,
    /// Seeds positions, unwrapping and moves.
    seed: u64,
}

/// Cases with `n` log-uniform in `[n_lo, n_hi]` (so both the cell path and
/// the all-pairs fallback come up) and `phi` from `phis`.
fn list_cases(n_lo: f64, n_hi: f64, phis: &'static [f64]) -> impl Strategy<Value = ListCase> {
    (
        (n_lo.ln()..n_hi.ln()).prop_map(|e| 2 * (0.5 * e.exp()).round() as usize),
        prop::sample::select(phis),
        prop_oneof![4 => -3.0f64..3.0, 1 => Just(0.0), 1 => Just(0.5), 1 => Just(-0.5)],
        prop::sample::select(vec![0.05, 0.3, 0.6]),
        any::<u64>(),
    )
        .prop_map(|(n, phi, strain, skin, seed)| ListCase {
            n,
            phi,
            strain,
            skin,
            seed,
        })
}

/// The neighbour list of a random bidisperse packing, its positions
/// unwrapped by random lattice translations, against all pairs:
///
/// 1. built: exactly the pairs within `r_c + skin`;
/// 2. after every particle moved by less than `skin / 2` (a tenth of them
///    by just less): no rebuild, the same list, every pair within `r_c` in
///    it, and the contacts it yields (`r < sigma_ij`) exactly the all-pairs
///    contacts;
/// 3. after an affine shear step (a new box), then after one particle moved
///    by more than `skin / 2`: a rebuild, and again exactly the pairs within
///    `r_c + skin`.
///
/// Returns whether the box took the cell path; rejects boxes below twice
/// the interaction range (as the protocol does).
fn check_neighbor_list<const D: usize>(c: &ListCase) -> Result<bool, TestCaseError> {
    let mut rng = ChaCha8Rng::seed_from_u64(c.seed);
    let mut p = Packing::<D>::random(bidisperse_diameters(c.n, 1.4), c.phi, &mut rng);
    p.sim_box.strain = c.strain;
    let cutoff = p.max_diameter();
    let range = cutoff + c.skin;
    let l = p.sim_box.box_len;
    if l < 2.0 * range {
        return Err(TestCaseError::reject("box below twice the range"));
    }
    for x in &mut p.positions {
        if rng.random_bool(0.5) {
            let k: [i64; D] = std::array::from_fn(|_| rng.random_range(-3..=3));
            *x += translation(l, c.strain, k);
        }
    }
    let sigma = |i: usize, j: usize| 0.5 * (p.diameters[i] + p.diameters[j]);
    let mut list = NeighborList::<D>::new(cutoff, NeighborParams { skin: c.skin });

    // 1. Built.
    prop_assert!(list.update(&p.positions, &p.sim_box), "no first build");
    let (sure, edge) = all_pairs(&p.positions, l, c.strain, |_, _| range);
    same_pairs(list.pairs(), &sure, &edge, "built")?;

    // 2. Moves within half the skin.
    let built = list.pairs().to_vec();
    let moved: Vec<Vector<D>> = p
        .positions
        .iter()
        .map(|x| {
            let u = if rng.random_bool(0.1) {
                1.0
            } else {
                rng.random::<f64>()
            };
            x + displacement::<D>(&mut rng, 0.5 * c.skin * (1.0 - 1e-9) * u)
        })
        .collect();
    prop_assert!(
        !list.update(&moved, &p.sim_box),
        "rebuilt after moves within the skin"
    );
    prop_assert_eq!(
        list.pairs(),
        &built[..],
        "the list changed without a rebuild"
    );
    let listed: BTreeSet<[u32; 2]> = built.iter().copied().collect();
    let (within, _) = all_pairs(&moved, l, c.strain, |_, _| cutoff);
    let lost: Vec<_> = within.iter().filter(|q| !listed.contains(*q)).collect();
    prop_assert!(
        lost.is_empty(),
        "pairs within r_c lost after the moves: {:?}",
        lost
    );
    let contacts: Vec<[u32; 2]> = built
        .iter()
        .copied()
        .filter(|&[i, j]| {
            let (i, j) = (i as usize, j as usize);
            p.sim_box.min_image(moved[i] - moved[j]).norm() < sigma(i, j)
        })
        .collect();
    let (sure, edge) = all_pairs(&moved, l, c.strain, sigma);
    same_pairs(&contacts, &sure, &edge, "contacts after the moves")?;

    // 3. A shear step, then one particle beyond half the skin.
    let dgamma = rng.random_range(-0.05..0.05);
    let mut sheared = moved;
    for x in &mut sheared {
        x[0] += dgamma * x[1];
    }
    let strain = c.strain + dgamma;
    let sheared_box = SimBox::<D> { box_len: l, strain };
    prop_assert!(
        list.update(&sheared, &sheared_box),
        "no rebuild after a shear step"
    );
    let (sure, edge) = all_pairs(&sheared, l, strain, |_, _| range);
    same_pairs(list.pairs(), &sure, &edge, "after a shear step")?;
    let i = rng.random_range(0..c.n);
    sheared[i] += displacement::<D>(&mut rng, 0.5 * c.skin * 1.001);
    prop_assert!(
        list.update(&sheared, &sheared_box),
        "no rebuild after a move beyond the skin"
    );
    let (sure, edge) = all_pairs(&sheared, l, strain, |_, _| range);
    same_pairs(list.pairs(), &sure, &edge, "after a move beyond the skin")?;
    Ok(uses_cells::<D>(l, strain, range))
}

/// Runs `cases` neighbour-list cases and asserts that at least an eighth
/// of them took each path (cells, all-pairs fallback).
fn neighbor_list_cases<const D: usize>(cases: u32, strategy: impl Strategy<Value = ListCase>) {
    let paths = Cell::new([0u32; 2]);
    let mut runner = TestRunner::new(Config::with_cases(cases));
    runner
        .run(&strategy, |c| {
            let cells = check_neighbor_list::<D>(&c)?;
            let mut k = paths.get();
            k[usize::from(cells)] += 1;
            paths.set(k);
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{D}D neighbour list: {e}"));
    let [fallback, cells] = paths.get();
    assert!(
        fallback >= cases / 8 && cells >= cases / 8,
        "{D}D: {fallback} cases took the all-pairs fallback and {cells} the cells"
    );
}

#[test]
fn neighbor_list_is_all_pairs_within_range_2d() {
    neighbor_list_cases::<2>(96, list_cases(10.0, 400.0, &[0.05, 0.4, 0.84, 0.9, 1.1]));
}

#[test]
fn neighbor_list_is_all_pairs_within_range_3d() {
    neighbor_list_cases::<3>(64, list_cases(30.0, 1200.0, &[0.05, 0.3, 0.64, 0.74, 0.9]));
}
