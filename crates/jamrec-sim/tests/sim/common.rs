//! Test packings and helpers shared by the modules of this binary.
//!
//! "Dense" packings are minimized at phi = 0.95 (2D) or 0.80 (3D) under
//! Lees-Edwards strain 0.13, then every particle is displaced at random by up
//! to 0.03 per axis, so the forces are large and unbalanced; seeds are chosen
//! so that no particle is a rattler. "Relaxed" ones are FIRE-minimized at
//! phi = 0.90 / 0.70 with strain 0.21.

use jamrec_sim::elastic::Backbone;
use jamrec_sim::energy::{ForceField, Observables, PowerLaw};
use jamrec_sim::minimize::{FireParams, minimize};
use jamrec_sim::space::{NeighborParams, Packing, Vector, bidisperse_diameters};
use rand::{RngExt, SeedableRng};

/// FIRE driven to the floating-point floor: the force criterion 1e-36 is
/// never met and the precision-floor stop is disabled (`stall_window` =
/// `u64::MAX`), so every minimization runs the 20,000 steps of its cap. The
/// floor of `((1/N) sum |f|)^2` is about 1e-31 for alpha = 2 at these
/// pressures (above PHYSICS.md 4's 1e-32), 1e-32 for alpha = 5/2 and 3e-34
/// for alpha = 3. FIRE's default precision-floor stop (500 steps without
/// halving, below `(16 eps_mach L)^2 ~ 5e-28`) ends alpha > 2 minimizations
/// from random starts at 4e-28 to 1e-27, four to six decades above that
/// floor, and the numerical moduli then miss the analytic ones by up to 1e-3.
pub fn floor_fire() -> FireParams {
    FireParams {
        force_tol_sq: 1e-36,
        max_iterations: 20_000,
        stall_window: u64::MAX,
        ..FireParams::default()
    }
}

/// The power-law force field of exponent `alpha` for packing `p`.
pub fn field<const D: usize>(p: &Packing<D>, alpha: f64) -> ForceField<D> {
    ForceField::new(
        PowerLaw::new(alpha).expect("valid alpha"),
        p.max_diameter(),
        NeighborParams::default(),
    )
}

/// Forces `f_i = -dU/dx_i` on every particle.
pub fn forces<const D: usize>(p: &Packing<D>, ff: &mut ForceField<D>) -> Vec<Vector<D>> {
    let mut f = vec![Vector::<D>::zeros(); p.len()];
    ff.energy_forces(p, &mut f);
    f
}

/// A random packing of `n` particles at `phi` with strain `strain`;
/// FIRE-minimized (to the floating-point floor) if `relax`.
pub fn packing<const D: usize>(
    n: usize,
    phi: f64,
    strain: f64,
    alpha: f64,
    seed: u64,
    relax: bool,
) -> Packing<D> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut p = Packing::<D>::random(bidisperse_diameters(n, 1.4), phi, &mut rng);
    p.sim_box.strain = strain;
    if relax {
        let mut ff = field(&p, alpha);
        minimize(&mut p, &mut ff, &floor_fire());
    }
    p
}

/// Dense, unbalanced, sheared, rattler-free test packing (see module doc):
/// the first seed from `100 seed` on whose perturbed packing has no rattler.
pub fn dense<const D: usize>(alpha: f64, seed: u64) -> Packing<D> {
    let phi = if D == 2 { 0.95 } else { 0.80 };
    for s in 100 * seed..100 * seed + 20 {
        let mut p = packing::<D>(24, phi, 0.13, alpha, s, true);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s);
        for x in &mut p.positions {
            *x += Vector::<D>::from_fn(|_, _| rng.random_range(-0.03..0.03));
        }
        if measure(&p, alpha).0.rattler.iter().all(|r| !r) {
            return p;
        }
    }
    panic!("no rattler-free packing among 20 seeds");
}

/// Minimized sheared packing.
pub fn relaxed<const D: usize>(n: usize, alpha: f64, seed: u64) -> Packing<D> {
    let phi = if D == 2 { 0.90 } else { 0.70 };
    packing::<D>(n, phi, 0.21, alpha, seed, true)
}

/// Observables and backbone of `p`.
pub fn measure<const D: usize>(p: &Packing<D>, alpha: f64) -> (Observables<D>, Backbone<D>) {
    let obs = Observables::measure(p, &mut field(p, alpha));
    let bb = Backbone::new(&obs, p.sim_box.volume());
    (obs, bb)
}

/// Particles whose every contact is, and stays under the finite-difference
/// steps, a backbone contact: non-rattlers with no rattler within
/// `sigma_ij (1 + 1e-4)`. (FIRE leaves a rattler just touching or just clear
/// of its neighbours, so a step of 1e-6 can open or close that contact.)
/// Their forces are fully described by backbone terms.
pub fn clean<const D: usize>(p: &Packing<D>, obs: &Observables<D>) -> Vec<bool> {
    let mut ok: Vec<bool> = obs.rattler.iter().map(|r| !r).collect();
    for (i, ok_i) in ok.iter_mut().enumerate() {
        for j in (0..p.len()).filter(|&j| obs.rattler[j] && j != i) {
            let r = p.sim_box.min_image(p.positions[i] - p.positions[j]).norm();
            if r < 0.5 * (p.diameters[i] + p.diameters[j]) * (1.0 + 1e-4) {
                *ok_i = false;
            }
        }
    }
    ok
}

/// Isotropic affine dilation by the linear factor `e^s` (box and positions).
pub fn dilate<const D: usize>(p: &mut Packing<D>, s: f64) {
    let lam = s.exp();
    for x in &mut p.positions {
        *x *= lam;
    }
    p.sim_box.box_len *= lam;
}

/// The largest net force on a non-rattler from the backbone's own contacts
/// (contacts between non-rattlers), over the mean backbone contact force,
/// in units of its rounding floor `eps (L k_max + f_max) / <|f|>`; computed
/// here from the contact list, not by the simulator's balance routine.
pub fn backbone_balance_floors<const D: usize>(p: &Packing<D>, obs: &Observables<D>) -> f64 {
    let mut f = vec![Vector::<D>::zeros(); p.len()];
    let (mut kmax, mut fmax) = (0.0f64, 0.0f64);
    for c in &obs.contacts {
        if obs.rattler[c.i] || obs.rattler[c.j] {
            continue;
        }
        let fij = c.rij * (-c.terms.du / c.r);
        f[c.i] += fij;
        f[c.j] -= fij;
        kmax = kmax.max(c.terms.d2u);
        fmax = fmax.max(-c.terms.du);
    }
    // (max|F| / <|f|>) / (eps (L k_max + f_max) / <|f|>): the mean cancels.
    let worst = (0..p.len())
        .filter(|&i| !obs.rattler[i])
        .map(|i| f[i].norm())
        .fold(0.0, f64::max);
    worst / (f64::EPSILON * (p.sim_box.box_len * kmax + fmax))
}
