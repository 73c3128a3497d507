//! Kernel benchmarks of jamrec with a small `std::time` harness (no criterion).
//!
//! Run (reuses the release artifacts: the `bench` profile inherits `release`
//! and cargo keeps both in `target/release`):
//!
//! ```text
//! export CARGO_TARGET_DIR=/root/.cache/jamrec-target
//! cargo bench --bench kernels -- [force] [proto] [gmod] [trajectory] [trajectory-stats] [all] [gmem N]
//! ```
//!
//! Groups (no filter = `force gmod`; `all` adds `proto` and `trajectory`):
//! - `force`: `ForceField::energy_forces` and one FIRE iteration, ns per
//!   particle (2D alpha = 2 phi = 0.86, 3D phi = 0.66), plus the neighbour
//!   list build and its validity check;
//! - `proto`: bench-local replicas of the force kernel with the fixes
//!   suggested for it (fast minimum image, spatially sorted particles), to
//!   quantify them;
//! - `gmod`: `analytic_moduli` on relaxed jammed 2D packings, with a stage
//!   breakdown, the peak-RSS increase, a fitted exponent and a child process
//!   (`gmem 65536`) for the peak memory of the largest case;
//! - `trajectory`: one default-like `run_trajectory::<2>` (N = 128) into a
//!   `NullSink`;
//! - `trajectory-stats`: the same trajectory twice with a tallying sink
//!   (default `stall_window` and `$JAMREC_BENCH_STALL`, default 100):
//!   minimizations and FIRE iterations by minimizer status;
//! - `gmem N`: (child mode) peak RSS of one `analytic_moduli` at 2D N.
//!
//! Environment: `JAMREC_BENCH_GMOD_NMAX` (largest N of `gmod`),
//! `JAMREC_BENCH_FAER_SEQ` (faer without rayon), `JAMREC_BENCH_RELAX_CAP`
//! (FIRE cap of the `gmod` inputs), `JAMREC_BENCH_STALL`, `JAMREC_BENCH_CACHE`.
//!
//! Timing: one warm-up of at least 0.1 s, then 5 samples of at least 0.1 s
//! each (3 to 5 single calls when one call exceeds 0.1 s); the median sample
//! is reported. Inputs are seeded (ChaCha8) and relaxed packings are cached
//! under `$JAMREC_BENCH_CACHE` (default `$TMPDIR/jamrec-bench-cache`), keyed by
//! every setting that defines them.

use std::hint::black_box;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::time::Instant;

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::cholesky::{SymbolicCholeskyRaw, factorize_symbolic_cholesky};
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};
use jamrec::elastic::{Backbone, ModuliParams, SolverKind, analytic_moduli};
use jamrec::energy::{ForceField, Observables, PowerLaw};
use jamrec::minimize::{FireParams, FireReport, MinimizerStatus, minimize};
use jamrec::protocol::{RunParams, run_trajectory};
use jamrec::record::NullSink;
use jamrec::space::{NeighborList, NeighborParams, Packing, SimBox, Vector, bidisperse_diameters};
use rand::SeedableRng;

/// FIRE iterations per timed `minimize` call of the `force` group.
const FIRE_K: u64 = 200;
/// Relaxation of the `force` group inputs: FIRE iterations from random.
const FORCE_PREP_ITERS: u64 = 2000;
/// Packing fractions: 2D and 3D.
const PHI_2D: f64 = 0.86;
const PHI_3D: f64 = 0.66;
const SEED: u64 = 1;

// ---------------------------------------------------------------- harness

/// Median, min and max time per call (seconds) over the samples.
#[derive(Clone, Copy, Debug)]
struct Timing {
    median: f64,
    min: f64,
    max: f64,
    samples: usize,
    calls_per_sample: u64,
}

/// Warm-up (>= 0.1 s), then 5 samples of >= 0.1 s each, or 3 to 5 single
/// calls (>= 0.5 s in all) when one call takes longer than 0.1 s.
fn time_it(mut f: impl FnMut()) -> Timing {
    time_inner(|| {
        let t = Instant::now();
        f();
        t.elapsed().as_secs_f64()
    })
}

/// [`time_it`] for a closure that times its own measured part (returns
/// seconds), so that per-call setup stays out of the numbers.
fn time_inner(mut f: impl FnMut() -> f64) -> Timing {
    const WARM: f64 = 0.1;
    const SAMPLE: f64 = 0.1;
    const TOTAL: f64 = 0.5;
    let (mut warm, mut warm_calls) = (0.0, 0u64);
    while warm_calls == 0 || warm < WARM {
        warm += f();
        warm_calls += 1;
    }
    let est = warm / warm_calls as f64;
    let (k, n_samples) = if est >= SAMPLE {
        (1, ((TOTAL / est).ceil() as usize).clamp(3, 5))
    } else {
        (((SAMPLE / est).ceil() as u64).max(1), 5)
    };
    let mut per_call: Vec<f64> = (0..n_samples)
        .map(|_| (0..k).map(|_| f()).sum::<f64>() / k as f64)
        .collect();
    per_call.sort_by(f64::total_cmp);
    Timing {
        median: per_call[n_samples / 2],
        min: per_call[0],
        max: per_call[n_samples - 1],
        samples: n_samples,
        calls_per_sample: k,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

/// A `kB` field of `/proc/self/status` (VmHWM, VmRSS).
fn status_kb(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with(key))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Resets VmHWM to the current RSS (Linux `clear_refs` 5); false if refused.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

fn header(group: &str, cmd: &str) {
    println!();
    println!("## {group}");
    println!();
    println!("command: `{cmd}`  ");
    println!("load average at start: {}  ", loadavg());
}

// ---------------------------------------------------------------- inputs

fn status_code(s: MinimizerStatus) -> u64 {
    match s {
        MinimizerStatus::Converged => 0,
        MinimizerStatus::Unjammed => 1,
        MinimizerStatus::PrecisionFloor => 2,
        MinimizerStatus::IterationCap => 3,
        MinimizerStatus::Newton => 4,
        MinimizerStatus::Handoff => 5,
        MinimizerStatus::NewtonFailed => 6,
    }
}

fn status_of(c: u64) -> MinimizerStatus {
    match c {
        0 => MinimizerStatus::Converged,
        1 => MinimizerStatus::Unjammed,
        2 => MinimizerStatus::PrecisionFloor,
        4 => MinimizerStatus::Newton,
        5 => MinimizerStatus::Handoff,
        6 => MinimizerStatus::NewtonFailed,
        _ => MinimizerStatus::IterationCap,
    }
}

fn status_name(s: MinimizerStatus) -> &'static str {
    match s {
        MinimizerStatus::Converged => "converged",
        MinimizerStatus::Unjammed => "unjammed",
        MinimizerStatus::PrecisionFloor => "floor",
        MinimizerStatus::IterationCap => "cap",
        MinimizerStatus::Newton => "newton",
        MinimizerStatus::Handoff => "handoff",
        MinimizerStatus::NewtonFailed => "newton-failed",
    }
}

fn cache_dir() -> PathBuf {
    std::env::var_os("JAMREC_BENCH_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("jamrec-bench-cache"))
}

fn write_cache<const D: usize>(path: &PathBuf, p: &Packing<D>, r: &FireReport, secs: f64) {
    let mut w: Vec<u8> = b"JRB1".to_vec();
    let mut u = |x: u64| w.extend_from_slice(&x.to_le_bytes());
    u(D as u64);
    u(p.len() as u64);
    u(r.iterations);
    u(status_code(r.status));
    for x in [
        p.sim_box.box_len,
        p.sim_box.strain,
        r.energy,
        r.mean_force_sq,
        secs,
    ]
    .into_iter()
    .chain(p.positions.iter().flat_map(|v| v.iter().copied()))
    .chain(p.diameters.iter().copied())
    {
        w.extend_from_slice(&x.to_le_bytes());
    }
    let _ = std::fs::create_dir_all(cache_dir());
    let tmp = path.with_extension("tmp");
    if std::fs::write(&tmp, &w).is_ok() {
        let _ = std::fs::rename(&tmp, path);
    }
}

fn read_cache<const D: usize>(path: &PathBuf) -> Option<(Packing<D>, FireReport, f64)> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .ok()?
        .read_to_end(&mut bytes)
        .ok()?;
    if bytes.len() < 4 || &bytes[..4] != b"JRB1" {
        return None;
    }
    let words: Vec<u64> = bytes[4..]
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    let (d, n) = (*words.first()? as usize, *words.get(1)? as usize);
    if d != D || words.len() != 9 + n * D + n {
        return None;
    }
    let f = |k: usize| f64::from_bits(words[k]);
    let report = FireReport {
        status: status_of(words[3]),
        iterations: words[2],
        energy: f(6),
        mean_force_sq: f(7),
    };
    let positions = (0..n)
        .map(|i| Vector::<D>::from_fn(|a, _| f(9 + D * i + a)))
        .collect();
    let diameters = (0..n).map(|i| f(9 + D * n + i)).collect();
    let p = Packing {
        positions,
        diameters,
        sim_box: SimBox {
            box_len: f(4),
            strain: f(5),
        },
    };
    Some((p, report, f(8)))
}

/// A bidisperse (1 : 1.4) packing of `n` particles placed at random at `phi`
/// (seeded) and FIRE-relaxed (alpha = 2) with `fire`; cached. Returns the
/// packing, the FIRE report and the relaxation wall time (s, when computed).
fn prepared<const D: usize>(
    n: usize,
    phi: f64,
    seed: u64,
    fire: &FireParams,
) -> (Packing<D>, FireReport, f64) {
    let key = format!(
        "d{D}-n{n}-phi{phi}-s{seed}-cap{}-tol{:e}-stall{}.bin",
        fire.max_iterations, fire.force_tol_sq, fire.stall_window
    );
    let path = cache_dir().join(key);
    if let Some(hit) = read_cache::<D>(&path) {
        return hit;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut p = Packing::<D>::random(bidisperse_diameters(n, 1.4), phi, &mut rng);
    let mut ff = field(&p);
    let t = Instant::now();
    let r = minimize(&mut p, &mut ff, fire);
    let secs = t.elapsed().as_secs_f64();
    write_cache(&path, &p, &r, secs);
    (p, r, secs)
}

fn field<const D: usize>(p: &Packing<D>) -> ForceField<D> {
    ForceField::new(
        PowerLaw::new(2.0).expect("valid alpha"),
        p.max_diameter(),
        NeighborParams::default(),
    )
}

// ---------------------------------------------------------------- force / FIRE

struct ForceRow {
    d: usize,
    n: usize,
    pairs_per_particle: f64,
    z: f64,
    force: Timing,
    fire: Timing,
    nlist_build: Timing,
    nlist_check: Timing,
    rebuilds_per_1000: f64,
}

fn force_case<const D: usize>(n: usize, phi: f64) -> ForceRow {
    let prep = FireParams {
        max_iterations: FORCE_PREP_ITERS,
        ..FireParams::default()
    };
    let (p, _, _) = prepared::<D>(n, phi, SEED, &prep);
    let mut ff = field(&p);
    let mut f = vec![Vector::<D>::zeros(); n];
    ff.energy_forces(&p, &mut f);
    let pairs = ff.pairs().len();
    let obs = Observables::measure(&p, &mut ff);
    let force = time_it(|| {
        black_box(ff.energy_forces(black_box(&p), &mut f));
    });
    // Neighbour list: a full rebuild, and the validity check alone.
    let mut nl = NeighborList::<D>::new(p.max_diameter(), NeighborParams::default());
    let nlist_build = time_it(|| {
        nl.invalidate();
        black_box(nl.update(black_box(&p.positions), &p.sim_box));
    });
    let nlist_check = time_it(|| {
        black_box(nl.update(black_box(&p.positions), &p.sim_box));
    });
    // FIRE: FIRE_K iterations from rest (plus one clone and one force call).
    let capped = FireParams {
        max_iterations: FIRE_K,
        ..FireParams::default()
    };
    let mut ff2 = field(&p);
    let check = minimize(&mut p.clone(), &mut ff2, &capped);
    assert_eq!(
        (check.status, check.iterations),
        (MinimizerStatus::IterationCap, FIRE_K),
        "the FIRE input must not converge within {FIRE_K} iterations"
    );
    let (mut rebuilds, mut calls) = (0u64, 0u64);
    let fire = time_inner(|| {
        // Setup outside the clock: a fresh copy and a list valid for it.
        let mut q = p.clone();
        ff2.refresh(&q);
        let rb0 = ff2.rebuilds();
        let t = Instant::now();
        black_box(minimize(&mut q, &mut ff2, &capped));
        let secs = t.elapsed().as_secs_f64();
        rebuilds += ff2.rebuilds() - rb0;
        calls += 1;
        secs
    });
    let rebuilds_per_1000 = 1000.0 * rebuilds as f64 / (calls * FIRE_K) as f64;
    ForceRow {
        d: D,
        n,
        pairs_per_particle: pairs as f64 / n as f64,
        z: 2.0 * obs.contacts.len() as f64 / n as f64,
        force,
        fire,
        nlist_build,
        nlist_check,
        rebuilds_per_1000,
    }
}

fn group_force(cmd: &str) {
    header("force: energy_forces and one FIRE iteration", cmd);
    println!(
        "inputs: bidisperse 1:1.4, alpha = 2, random placement at phi (2D {PHI_2D}, 3D {PHI_3D}), \
         then {FORCE_PREP_ITERS} FIRE iterations; FIRE timed as `minimize` with max_iterations = {FIRE_K} \
         from rest (its initial force call included; the packing copy and the list rebuild for it \
         excluded), divided by {FIRE_K}; rebuilds are those inside `minimize`.  "
    );
    println!();
    println!(
        "| D | N | pairs/N | z | force ns/particle, median (min) | FIRE ns/particle-iter, median (min) | \
         FIRE - force | nlist build ns/particle | list check ns/particle | rebuilds/1000 iter | \
         force time/call, samples x calls |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut rows = Vec::new();
    for &n in &[512usize, 2048, 8192, 32768, 65536] {
        rows.push(force_case::<2>(n, PHI_2D));
        print_force_row(rows.last().expect("pushed"));
    }
    for &n in &[512usize, 2048, 8192, 32768] {
        rows.push(force_case::<3>(n, PHI_3D));
        print_force_row(rows.last().expect("pushed"));
    }
    println!();
    println!("load average at end: {}", loadavg());
}

fn print_force_row(r: &ForceRow) {
    let n = r.n as f64;
    let per = |t: &Timing, div: f64| (1e9 * t.median / div, 1e9 * t.min / div);
    let (force, force_min) = per(&r.force, n);
    let (fire, fire_min) = per(&r.fire, n * FIRE_K as f64);
    println!(
        "| {} | {} | {:.2} | {:.2} | {:.1} ({:.1}) | {:.1} ({:.1}) | {:.1} | {:.1} | {:.1} | {:.2} | {:.1} us, {}x{} |",
        r.d,
        r.n,
        r.pairs_per_particle,
        r.z,
        force,
        force_min,
        fire,
        fire_min,
        fire - force,
        per(&r.nlist_build, n).0,
        per(&r.nlist_check, n).0,
        r.rebuilds_per_1000,
        1e6 * r.force.median,
        r.force.samples,
        r.force.calls_per_sample,
    );
    let _ = std::io::stdout().flush();
}

// ---------------------------------------------------------------- prototypes

/// Round to nearest (ties to even) without a libm call: exact for
/// `|x| < 2^51`, which holds for `d / L` of any packing.
#[inline(always)]
fn rint(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52
    (x + MAGIC) - MAGIC
}

/// `energy_forces` of the crate with the same pair loop and the same
/// potential call, but the minimum image computed with `1/L` and the
/// reduced strain hoisted out of the loop and `rint` instead of
/// `f64::round` (a software call on baseline x86-64).
fn proto_energy_forces<const D: usize>(
    pairs: &[[u32; 2]],
    pot: &PowerLaw,
    p: &Packing<D>,
    forces: &mut [Vector<D>],
) -> f64 {
    forces.fill(Vector::<D>::zeros());
    let l = p.sim_box.box_len;
    let inv_l = 1.0 / l;
    let gl = p.sim_box.reduced_strain() * l;
    let (x, s) = (&p.positions, &p.diameters);
    let mut u = 0.0;
    for &[i, j] in pairs {
        let (i, j) = (i as usize, j as usize);
        let mut d = x[i] - x[j];
        let ny = rint(d[1] * inv_l);
        d[1] -= ny * l;
        d[0] -= ny * gl;
        d[0] -= l * rint(d[0] * inv_l);
        if D == 3 {
            d[2] -= l * rint(d[2] * inv_l);
        }
        let sigma = 0.5 * (s[i] + s[j]);
        let r2 = d.norm_squared();
        if r2 < sigma * sigma {
            let r = r2.sqrt();
            let t = pot.pair(r, sigma);
            u += t.energy;
            let fij = d * (-t.du / r);
            forces[i] += fij;
            forces[j] -= fij;
        }
    }
    u
}

/// [`proto_energy_forces`] for alpha = 2 without the contact branch:
/// `delta = max(0, 1 - r/sigma)` makes non-overlapping pairs contribute zero.
fn proto_branchless_a2<const D: usize>(
    pairs: &[[u32; 2]],
    p: &Packing<D>,
    forces: &mut [Vector<D>],
) -> f64 {
    forces.fill(Vector::<D>::zeros());
    let l = p.sim_box.box_len;
    let inv_l = 1.0 / l;
    let gl = p.sim_box.reduced_strain() * l;
    let (x, s) = (&p.positions, &p.diameters);
    let mut u = 0.0;
    for &[i, j] in pairs {
        let (i, j) = (i as usize, j as usize);
        let mut d = x[i] - x[j];
        let ny = rint(d[1] * inv_l);
        d[1] -= ny * l;
        d[0] -= ny * gl;
        d[0] -= l * rint(d[0] * inv_l);
        if D == 3 {
            d[2] -= l * rint(d[2] * inv_l);
        }
        let sigma = 0.5 * (s[i] + s[j]);
        let r = d.norm_squared().sqrt();
        let delta = (1.0 - r / sigma).max(0.0);
        u += 0.5 * delta * delta;
        // -U'(r)/r = delta / (sigma r); r > 0 for any two distinct particles.
        let fij = d * (delta / (sigma * r));
        forces[i] += fij;
        forces[j] -= fij;
    }
    u
}

/// The packing with particles renumbered in row-major cell order (cells of
/// side ~2 in reduced coordinates): neighbours become close in memory.
fn spatially_sorted<const D: usize>(p: &Packing<D>) -> Packing<D> {
    let nc = ((p.sim_box.box_len / 2.0).floor() as usize).max(1);
    let key = |x: &Vector<D>| {
        let s = p.sim_box.reduced(x);
        let mut k = 0usize;
        for a in (0..D).rev() {
            k = k * nc + ((s[a] * nc as f64) as usize).min(nc - 1);
        }
        k
    };
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by_key(|&i| key(&p.positions[i]));
    Packing {
        positions: order.iter().map(|&i| p.positions[i]).collect(),
        diameters: order.iter().map(|&i| p.diameters[i]).collect(),
        sim_box: p.sim_box,
    }
}

fn proto_case<const D: usize>(n: usize, phi: f64) {
    let prep = FireParams {
        max_iterations: FORCE_PREP_ITERS,
        ..FireParams::default()
    };
    let (p, _, _) = prepared::<D>(n, phi, SEED, &prep);
    let ns = |t: Timing| 1e9 * t.median / n as f64;
    let mut ff = field(&p);
    let pot = *ff.potential();
    let mut f = vec![Vector::<D>::zeros(); n];
    let mut g = vec![Vector::<D>::zeros(); n];
    let u0 = ff.energy_forces(&p, &mut f);
    let pairs = ff.pairs().to_vec();
    let u1 = proto_energy_forces(&pairs, &pot, &p, &mut g);
    let dmax = f
        .iter()
        .zip(&g)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0f64, f64::max);
    let f_ref = f.clone();
    let crate_t = ns(time_it(|| {
        black_box(ff.energy_forces(black_box(&p), &mut f));
    }));
    let proto_t = ns(time_it(|| {
        black_box(proto_energy_forces(&pairs, &pot, black_box(&p), &mut g));
    }));
    let q = spatially_sorted(&p);
    let mut fq = field(&q);
    fq.energy_forces(&q, &mut f);
    let qpairs = fq.pairs().to_vec();
    let crate_sorted = ns(time_it(|| {
        black_box(fq.energy_forces(black_box(&q), &mut f));
    }));
    let proto_sorted = ns(time_it(|| {
        black_box(proto_energy_forces(&qpairs, &pot, black_box(&q), &mut g));
    }));
    let branchless_sorted = ns(time_it(|| {
        black_box(proto_branchless_a2(&qpairs, black_box(&q), &mut g));
    }));
    let mut h = vec![Vector::<D>::zeros(); n];
    proto_branchless_a2(&pairs, &p, &mut h);
    let dmax_bl = f_ref
        .iter()
        .zip(&h)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0f64, f64::max);
    // The validity check with the raw displacement (positions are unwrapped,
    // so no minimum image is needed) instead of `min_image`.
    let x0 = p.positions.clone();
    let limit_sq = 0.25 * NeighborParams::default().skin.powi(2);
    let check_raw = ns(time_it(|| {
        black_box(
            black_box(&p.positions)
                .iter()
                .zip(&x0)
                .all(|(x, y)| (x - y).norm_squared() < limit_sq),
        );
    }));
    println!(
        "| {D} | {n} | {crate_t:.1} | {proto_t:.1} | {crate_sorted:.1} | {proto_sorted:.1} | {branchless_sorted:.1} | {check_raw:.2} | {:.1e} | {:.1e} | {:.1e} |",
        dmax,
        dmax_bl,
        (u0 - u1).abs() / u0,
    );
    let _ = std::io::stdout().flush();
}

fn group_proto(cmd: &str) {
    header(
        "proto: what the suggested kernel fixes would give (bench-local replicas)",
        cmd,
    );
    println!(
        "same inputs as `force`. crate = `ForceField::energy_forces`; fast min-image = the same loop \
         with 1/L and the reduced strain hoisted and rint (magic-number rounding) instead of \
         f64::round; sorted = particles renumbered in cell order; branchless = alpha = 2 with \
         delta = max(0, 1 - r/sigma) instead of the overlap branch; raw check = the list validity test \
         with x - x0 instead of min_image. All ns per particle.  "
    );
    println!();
    println!(
        "| D | N | crate | fast min-image | crate, sorted | fast min-image, sorted | + branchless (alpha 2), sorted | raw check | max abs df (fast) | max abs df (branchless) | rel dU (fast) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &n in &[512usize, 2048, 8192, 32768, 65536] {
        proto_case::<2>(n, PHI_2D);
    }
    for &n in &[512usize, 2048, 8192, 32768] {
        proto_case::<3>(n, PHI_3D);
    }
    println!();
    println!("load average at end: {}", loadavg());
}

// ---------------------------------------------------------------- analytic G

/// FIRE settings of the `gmod` inputs: the default criterion with a cap that
/// keeps the relaxation of the largest systems to a few minutes.
fn gmod_fire(n: usize) -> FireParams {
    let cap = std::env::var("JAMREC_BENCH_RELAX_CAP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if n <= 4096 { 1_000_000 } else { 200_000 });
    FireParams {
        max_iterations: cap,
        ..FireParams::default()
    }
}

/// Stage times (s) of the analytic-moduli pipeline, replicated from
/// `crates/jamrec-sim/src/elastic/analytic.rs`: [backbone + Xi + rhs + triplets (lower and
/// full, as the crate does), CSC from triplets, symbolic Cholesky (AMD),
/// numeric Cholesky, solve], with nnz(L), and whether it is supernodal.
fn stages<const D: usize>(obs: &Observables<D>, volume: f64) -> ([f64; 5], usize, bool) {
    let t = Instant::now();
    let bb = Backbone::new(obs, volume);
    let pin = bb.rattler.iter().position(|&r| !r).expect("a backbone");
    let n = bb.n_particles();
    let mut index = vec![usize::MAX; n];
    let mut m = 0usize;
    for p in 0..n {
        if !bb.rattler[p] && p != pin {
            index[p] = m;
            m += 1;
        }
    }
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
    black_box(&full);
    let t_prep = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let a = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &lower).expect("csc");
    let t_csc = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let sym = SymbolicLlt::try_new(a.symbolic(), Side::Lower).expect("symbolic");
    let t_sym = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let llt = Llt::try_new_with_symbolic(sym, a.as_ref(), Side::Lower).expect("numeric Cholesky");
    let t_num = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let u = llt.solve(&rhs);
    let t_solve = t.elapsed().as_secs_f64();
    black_box(u);
    let info = factorize_symbolic_cholesky(
        a.symbolic(),
        Side::Lower,
        Default::default(),
        Default::default(),
    )
    .expect("symbolic");
    let supernodal = matches!(info.raw(), SymbolicCholeskyRaw::Supernodal(_));
    drop(full);
    (
        [t_prep, t_csc, t_sym, t_num, t_solve],
        info.len_val(),
        supernodal,
    )
}

struct GRow {
    n: usize,
    t: Timing,
}

fn group_gmod(cmd: &str) {
    header("gmod: analytic_moduli (2D, alpha = 2)", cmd);
    println!(
        "inputs: random placement at phi = {PHI_2D}, FIRE with the default criterion \
         ((1/N) sum|f|)^2 < 1e-32 / precision floor, capped (1e6 iterations for N <= 4096, 2e5 above); \
         residual = final ((1/N) sum|f|)^2. Timed: `analytic_moduli(&obs, volume, &default)` \
         (backbone, Xi, triplets, CSC, AMD + sparse Cholesky, solve). Stages replicated from \
         crates/jamrec-sim/src/elastic/analytic.rs, single runs (median of 3). dHWM = VmHWM increase over the RSS \
         before the first call (clear_refs reset; a lower bound in this process, where the allocator \
         reuses memory of the smaller cases: the gmem child below is the clean number).  "
    );
    if std::env::var_os("JAMREC_BENCH_FAER_SEQ").is_some() {
        faer::set_global_parallelism(faer::Par::Seq);
    }
    println!(
        "faer global parallelism: {:?} (set JAMREC_BENCH_FAER_SEQ=1 for Seq)  ",
        faer::get_global_parallelism()
    );
    println!();
    println!(
        "| N | N' | backbone contacts | relax | FIRE iters | relax s | residual | solver | G | \
         moduli ms (min-max) | prep ms | CSC ms | symbolic ms | numeric ms | solve ms | nnz(L)/dim | supernodal | dHWM MiB |"
    );
    println!(
        "|---:|---:|---:|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|"
    );
    let nmax: usize = std::env::var("JAMREC_BENCH_GMOD_NMAX")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(usize::MAX);
    let ns: Vec<usize> = [128usize, 256, 512, 1024, 4096, 16384, 65536]
        .into_iter()
        .filter(|&n| n <= nmax)
        .collect();
    let mut rows = Vec::new();
    for &n in &ns {
        let (p, rep, relax_secs) = prepared::<2>(n, PHI_2D, SEED, &gmod_fire(n));
        let mut ff = field(&p);
        let obs = Observables::measure(&p, &mut ff);
        let vol = p.sim_box.volume();
        let params = ModuliParams::default();
        // Peak RSS of the first (cold) call.
        let reset = reset_peak_rss();
        let rss0 = status_kb("VmRSS:").unwrap_or(0);
        let m = analytic_moduli(&obs, vol, &params);
        let hwm = status_kb("VmHWM:").unwrap_or(0);
        let dhwm = if reset {
            format!("{:.1}", hwm.saturating_sub(rss0) as f64 / 1024.0)
        } else {
            "n/a".into()
        };
        let t = time_it(|| {
            black_box(analytic_moduli(black_box(&obs), vol, &params));
        });
        let solver = match m.solver {
            SolverKind::Cholesky => "Cholesky".to_string(),
            other => format!("{other:?} ({})", m.solver_note),
        };
        let (st, nnz, supernodal) = if m.solver == SolverKind::Cholesky {
            let runs: Vec<_> = (0..3).map(|_| stages(&obs, vol)).collect();
            let st: [f64; 5] =
                std::array::from_fn(|k| median(runs.iter().map(|r| r.0[k]).collect()));
            (st, runs[0].1, runs[0].2)
        } else {
            ([f64::NAN; 5], 0, false)
        };
        let dim = 2 * (obs.n_nonrattlers - 1);
        println!(
            "| {} | {} | {} | {} | {} | {} | {:.1e} | {} | {:.5} | {:.3} ({:.3}-{:.3}) | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1} | {} | {} |",
            n,
            obs.n_nonrattlers,
            obs.n_contacts,
            status_name(rep.status),
            rep.iterations,
            if relax_secs > 0.0 {
                format!("{relax_secs:.1}")
            } else {
                "-".into()
            },
            rep.mean_force_sq,
            solver,
            m.g,
            1e3 * t.median,
            1e3 * t.min,
            1e3 * t.max,
            1e3 * st[0],
            1e3 * st[1],
            1e3 * st[2],
            1e3 * st[3],
            1e3 * st[4],
            nnz as f64 / dim as f64,
            supernodal,
            dhwm,
        );
        let _ = std::io::stdout().flush();
        rows.push(GRow { n, t });
    }
    let fit = |rows: &[&GRow]| {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| ((r.n as f64).ln(), r.t.median.ln()))
            .collect();
        let k = pts.len() as f64;
        let (mx, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / k,
            pts.iter().map(|p| p.1).sum::<f64>() / k,
        );
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        sxy / sxx
    };
    let all: Vec<&GRow> = rows.iter().collect();
    let large: Vec<&GRow> = rows.iter().filter(|r| r.n >= 1024).collect();
    println!();
    println!(
        "fitted exponent t ~ N^b (least squares of ln t vs ln N): b = {:.3} over N = {}..{}, b = {:.3} over N >= 1024",
        fit(&all),
        rows.first().map_or(0, |r| r.n),
        rows.last().map_or(0, |r| r.n),
        if large.len() >= 2 {
            fit(&large)
        } else {
            f64::NAN
        }
    );
    for w in rows.windows(2) {
        print!(
            "{}->{}: {:.2}  ",
            w[0].n,
            w[1].n,
            (w[1].t.median / w[0].t.median).ln() / (w[1].n as f64 / w[0].n as f64).ln()
        );
    }
    println!("(local exponents)");
    println!("load average at end: {}", loadavg());
    // Peak memory of the largest case in a fresh process.
    if let Some(&nmax) = ns.last() {
        match std::env::current_exe().and_then(|exe| {
            std::process::Command::new(exe)
                .args(["gmem", &nmax.to_string()])
                .output()
        }) {
            Ok(out) => {
                println!();
                print!("{}", String::from_utf8_lossy(&out.stdout));
                if !out.status.success() {
                    println!(
                        "gmem child failed: {}",
                        String::from_utf8_lossy(&out.stderr)
                    );
                }
            }
            Err(e) => println!("could not run the gmem child: {e}"),
        }
    }
}

/// Child mode: peak RSS of one `analytic_moduli` at 2D `n` (inputs from the
/// cache when present).
fn gmem(n: usize) {
    if std::env::var_os("JAMREC_BENCH_FAER_SEQ").is_some() {
        faer::set_global_parallelism(faer::Par::Seq);
    }
    let (p, rep, _) = prepared::<2>(n, PHI_2D, SEED, &gmod_fire(n));
    let hwm_prep = status_kb("VmHWM:").unwrap_or(0);
    let mut ff = field(&p);
    let obs = Observables::measure(&p, &mut ff);
    let vol = p.sim_box.volume();
    let reset = reset_peak_rss();
    let rss0 = status_kb("VmRSS:").unwrap_or(0);
    let t = Instant::now();
    let m = analytic_moduli(&obs, vol, &ModuliParams::default());
    let secs = t.elapsed().as_secs_f64();
    let hwm = status_kb("VmHWM:").unwrap_or(0);
    let mib = |kb: u64| kb as f64 / 1024.0;
    println!(
        "gmem child (`kernels gmem {n}`, fresh process): N = {n}, residual {:.1e} ({}), solver {:?}, G = {:.6}, \
         one call {:.3} s; VmHWM before reset (inputs) {:.1} MiB; RSS before the call {:.1} MiB; \
         VmHWM after the call {:.1} MiB{}; increase {:.1} MiB",
        rep.mean_force_sq,
        status_name(rep.status),
        m.solver,
        m.g,
        secs,
        mib(hwm_prep),
        mib(rss0),
        mib(hwm),
        if reset {
            ""
        } else {
            " (clear_refs refused: process peak)"
        },
        mib(hwm.saturating_sub(rss0)),
    );
}

// ---------------------------------------------------------------- trajectory

fn group_trajectory(cmd: &str) {
    header(
        "trajectory: run_trajectory::<2>, N = 128, alpha = 2, seed 1",
        cmd,
    );
    let params = RunParams::new(2, 128, 2.0, 1);
    let p = &params.protocol;
    println!(
        "`RunParams::new(2, 128, 2.0, 1)`: P {:e}..{:e}, {} per decade ({} targets), brackets {}, into NullSink  ",
        p.pressure_min,
        p.pressure_max,
        p.per_decade,
        p.targets().len(),
        p.bracket_changes
    );
    let mut sink = NullSink;
    let t = Instant::now();
    let s = run_trajectory::<2>(&params, &mut sink).expect("trajectory");
    let wall = t.elapsed().as_secs_f64();
    let c = &s.counters;
    let states = s.rows.len() as f64;
    let (tm, tmod, tb) = (
        c.minimize_time.as_secs_f64(),
        c.moduli_time.as_secs_f64(),
        c.bracket_time.as_secs_f64(),
    );
    println!();
    println!("| quantity | value |");
    println!("|---|---:|");
    println!("| wall time | {wall:.2} s |");
    println!("| accepted states | {} |", s.rows.len());
    println!("| contact changes bracketed | {} |", s.n_changes);
    println!("| compression steps | {} |", c.steps);
    println!("| minimizations | {} |", c.minimizations);
    println!("| FIRE iterations | {} |", c.fire_iterations);
    println!(
        "| minimizations / state | {:.1} |",
        c.minimizations as f64 / states
    );
    println!(
        "| FIRE iterations / state | {:.0} |",
        c.fire_iterations as f64 / states
    );
    println!(
        "| FIRE iterations / minimization | {:.0} |",
        c.fire_iterations as f64 / c.minimizations as f64
    );
    println!(
        "| iteration caps / solver fallbacks | {} / {} |",
        c.iteration_caps, c.solver_fallbacks
    );
    println!("| minimize time | {tm:.2} s ({:.1} %) |", 100.0 * tm / wall);
    println!(
        "| moduli time | {tmod:.3} s ({:.2} %) |",
        100.0 * tmod / wall
    );
    println!(
        "| bracket time (inclusive: its minimizations and moduli are in the two rows above) | {tb:.2} s ({:.1} %) |",
        100.0 * tb / wall
    );
    println!(
        "| other (wall - minimize - moduli: measure, clones, messages) | {:.2} s ({:.1} %) |",
        wall - tm - tmod,
        100.0 * (wall - tm - tmod) / wall
    );
    println!(
        "| minimize ns / particle-iteration | {:.1} |",
        1e9 * tm / (c.fire_iterations as f64 * 128.0)
    );
    println!(
        "| wall per minimization | {:.2} ms |",
        1e3 * wall / c.minimizations as f64
    );
    println!();
    println!("load average at end: {}", loadavg());
}

/// Drops every message like [`NullSink`], tallying the minimizations of the
/// compression steps by minimizer status: (count, FIRE iterations).
#[derive(Default)]
struct StatusTally {
    by_status: std::collections::BTreeMap<i32, (u64, u64)>,
}

impl jamrec::record::Sink for StatusTally {
    fn emit(&mut self, msg: &jamrec::record::Message) -> Result<(), jamrec::record::RecordError> {
        if let jamrec::record::Message::Step(s) = msg {
            let e = self.by_status.entry(s.minimizer_status).or_default();
            e.0 += 1;
            e.1 += s.fire_iterations;
        }
        Ok(())
    }
}

/// The trajectory of `trajectory` with a tallying sink, for the default
/// `stall_window` and for a shorter one: where the FIRE iterations go, and
/// what a shorter precision-floor window would change.
fn group_trajectory_stats(cmd: &str) {
    header(
        "trajectory-stats: minimizer outcomes, default vs shorter stall_window",
        cmd,
    );
    let short: u64 = std::env::var("JAMREC_BENCH_STALL")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let mut runs = Vec::new();
    for stall in [FireParams::default().stall_window, short] {
        let mut params = RunParams::new(2, 128, 2.0, 1);
        params.fire.stall_window = stall;
        let mut sink = StatusTally::default();
        let t = Instant::now();
        let s = run_trajectory::<2>(&params, &mut sink).expect("trajectory");
        let wall = t.elapsed().as_secs_f64();
        println!();
        println!(
            "stall_window = {stall}: wall {wall:.1} s, {} states, {} changes, {} minimizations, {} FIRE iterations ({:.0} per minimization), load {}",
            s.rows.len(),
            s.n_changes,
            s.counters.minimizations,
            s.counters.fire_iterations,
            s.counters.fire_iterations as f64 / s.counters.minimizations as f64,
            loadavg()
        );
        println!();
        println!(
            "| minimizer status (msg code) | minimizations | FIRE iterations | per minimization |"
        );
        println!("|---|---:|---:|---:|");
        for (code, (k, it)) in &sink.by_status {
            let name = match *code {
                1 => "converged",
                2 => "unjammed",
                3 => "iteration cap",
                4 => "precision floor",
                _ => "other",
            };
            println!(
                "| {name} ({code}) | {k} | {it} | {:.0} |",
                *it as f64 / *k as f64
            );
        }
        let _ = std::io::stdout().flush();
        runs.push(s);
    }
    let (a, b) = (&runs[0], &runs[1]);
    let worst = a
        .rows
        .iter()
        .zip(&b.rows)
        .map(|(x, y)| ((x.g - y.g) / x.g).abs())
        .fold(0.0f64, f64::max);
    let same_z = a
        .rows
        .iter()
        .zip(&b.rows)
        .filter(|(x, y)| x.excess_contacts == y.excess_contacts)
        .count();
    println!();
    println!(
        "accepted states compared row by row: max |dG|/G = {worst:.2e}; same N_c - N_c^0 in {same_z} of {} rows; wall ratio {:.2}",
        a.rows.len().min(b.rows.len()),
        b.wall_secs / a.wall_secs
    );
}

// ---------------------------------------------------------------- main

fn main() {
    // cargo passes `--bench`; drop every flag.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if args.first().map(String::as_str) == Some("gmem") {
        let n = args
            .get(1)
            .and_then(|s| s.parse().ok())
            .expect("usage: kernels gmem N");
        gmem(n);
        return;
    }
    let cmd = format!(
        "CARGO_TARGET_DIR=/root/.cache/jamrec-target cargo bench --bench kernels --{}{}",
        if args.is_empty() { "" } else { " " },
        args.join(" ")
    );
    // `all`: every group but the long `trajectory-stats`.
    let all = args.iter().any(|a| a == "all");
    let want = |g: &str| {
        all || args.iter().any(|a| a == g) || (args.is_empty() && (g == "force" || g == "gmod"))
    };
    let known = [
        "force",
        "proto",
        "gmod",
        "trajectory",
        "trajectory-stats",
        "all",
    ];
    if let Some(bad) = args.iter().find(|a| !known.contains(&a.as_str())) {
        eprintln!(
            "unknown filter {bad:?}; filters: force proto gmod trajectory trajectory-stats all, or `gmem N`"
        );
        std::process::exit(2);
    }
    println!("# jamrec kernel benchmarks");
    println!();
    println!(
        "argv: {:?}; cores: {}; cache: {}",
        std::env::args().collect::<Vec<_>>(),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        cache_dir().display()
    );
    if want("force") {
        group_force(&cmd);
    }
    if want("proto") {
        group_proto(&cmd);
    }
    if want("gmod") {
        group_gmod(&cmd);
    }
    if want("trajectory") {
        group_trajectory(&cmd);
    }
    if want("trajectory-stats") {
        group_trajectory_stats(&cmd);
    }
}
