//! The four reference packings of the workspace's
//! `tests/data/reference_packings.json`
//! (copied from `shared/reference/packings.json`; made by pele, observables
//! from an independent dense implementation, cross-checked with jax-md; see
//! that directory's README): each is loaded through `packing_file` and
//! measured by `measure_packing`, and every reference observable is compared.
//!
//! Tolerances, from the README ("about 1e-9 absolute in G and machine
//! precision in the contact counts"): counts exact; stresses and pressure
//! 1e-12 absolute (they are sums of O(1e-3) terms); G, G_a, G_n and B 1e-9
//! absolute. The jax-md constant `C_xyxy` is converted with
//! `G = C_xyxy + (3 s_yy - s_xx)/4` (tensile stress `s = -S`) and compared
//! at 1e-8 as a check of the conversion (measured: 1e-10 to 4.7e-9, the
//! largest for the packing with rattlers, which jax-md tethers).
//!
//! Measured agreement with the reference: counts exact; stresses to the last
//! bit or 1e-19; G, G_a, G_n, B to 4e-16 absolute.

use std::path::Path;

use jamrec_sim::elastic::{PackingReport, measure_packing};
use jamrec_sim::minimize::FireParams;
use jamrec_sim::packing_file::{self, PackingFile};
use serde_json::Value;

/// Kept with the other test data at the workspace root.
const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/data/reference_packings.json"
);
const STRESS_TOL: f64 = 1e-12;
const MODULUS_TOL: f64 = 1e-9;

/// The named entries: (name, packing file, reference object, jax-md C_xyxy).
fn entries() -> Vec<(String, PackingFile, Value, f64)> {
    let path = Path::new(DATA);
    let text = std::fs::read_to_string(path).expect("reference data present");
    let all: serde_json::Map<String, Value> = serde_json::from_str(&text).expect("json object");
    all.into_iter()
        .map(|(name, v)| {
            let file =
                packing_file::parse(&v.to_string(), Path::new(&name)).expect("valid packing");
            let c = v["jaxmd_C_xyxy"].as_f64().expect("jaxmd_C_xyxy");
            (name, file, v["reference"].clone(), c)
        })
        .collect()
}

fn report(file: &PackingFile) -> PackingReport {
    let fire = FireParams::default();
    match file.dim {
        2 => measure_packing(&file.to_packing::<2>(), file.alpha, &fire, None),
        3 => measure_packing(&file.to_packing::<3>(), file.alpha, &fire, None),
        d => panic!("dim {d}"),
    }
}

fn num(r: &Value, key: &str) -> f64 {
    r[key].as_f64().unwrap_or_else(|| panic!("reference.{key}"))
}

fn count(r: &Value, key: &str) -> usize {
    r[key].as_u64().unwrap_or_else(|| panic!("reference.{key}")) as usize
}

#[test]
fn reference_files_load_through_packing_file_with_their_extra_keys() {
    let e = entries();
    assert_eq!(e.len(), 4);
    for (name, f, _, _) in &e {
        assert_eq!(f.positions.len(), f.diameters.len(), "{name}");
        assert_eq!(f.strain, 0.0, "{name}");
        let n = f.diameters.len();
        assert!(
            f.diameters[..n / 2].iter().all(|&s| s == 1.0)
                && f.diameters[n / 2..].iter().all(|&s| s == 1.4)
        );
    }
}

#[test]
fn contact_and_rattler_counts_equal_the_reference_exactly() {
    for (name, f, r, _) in entries() {
        let m = report(&f);
        println!(
            "{name}: contacts {} (all {}) ref {}; rattlers {:?} ref {}; isostatic {} ref {}; mean force {:.1e} ref {:.1e}",
            m.n_contacts,
            m.n_contacts_all,
            count(&r, "contacts"),
            m.rattlers,
            count(&r, "rattlers"),
            m.n_isostatic,
            count(&r, "isostatic_contacts"),
            m.mean_force,
            num(&r, "mean_force"),
        );
        assert_eq!(
            m.n_contacts,
            count(&r, "contacts"),
            "{name}: backbone contacts"
        );
        assert_eq!(m.n_rattlers, count(&r, "rattlers"), "{name}: rattlers");
        assert_eq!(
            m.n_isostatic,
            count(&r, "isostatic_contacts"),
            "{name}: isostatic count"
        );
        assert_eq!(m.solver, "cholesky", "{name}: {}", m.solver_note);
        // The packings are force balanced to the README's ~1e-14.
        assert!(
            m.mean_force < 3.0 * num(&r, "mean_force"),
            "{name}: mean force {}",
            m.mean_force
        );
    }
}

#[test]
fn stress_pressure_and_shear_stress_equal_the_reference_to_1e_12() {
    for (name, f, r, _) in entries() {
        let m = report(&f);
        let d = f.dim;
        let got = [m.stress[0], m.stress[d + 1], m.pressure, m.shear_stress];
        let keys = ["stress_xx", "stress_yy", "pressure", "shear_stress"];
        for (g, k) in got.iter().zip(keys) {
            let diff = g - num(&r, k);
            println!("{name}: {k} {g:.15e} diff {diff:+.1e}");
            assert!(diff.abs() < STRESS_TOL, "{name}: {k} {g} vs {}", num(&r, k));
        }
        let asym = (m.stress[1] - m.stress[d]).abs();
        assert!(asym < 1e-18, "{name}: stress asymmetry {asym:.1e}");
    }
}

#[test]
fn shear_and_bulk_moduli_equal_the_reference_to_1e_9() {
    for (name, f, r, _) in entries() {
        let m = report(&f);
        let got = [m.g, m.g_affine, m.g_nonaffine, m.bulk];
        let keys = [
            "shear_modulus",
            "shear_modulus_affine",
            "shear_modulus_nonaffine",
            "bulk_modulus",
        ];
        for (g, k) in got.iter().zip(keys) {
            let diff = g - num(&r, k);
            println!(
                "{name}: {k} {g:+.15e} diff {diff:+.1e} (relative {:.1e})",
                diff / num(&r, k)
            );
            assert!(
                diff.abs() < MODULUS_TOL,
                "{name}: {k} {g} vs {}",
                num(&r, k)
            );
        }
    }
}

#[test]
fn jaxmd_symmetric_strain_constant_converts_to_the_simple_shear_g() {
    // Simple shear F = I + gamma e_x e_y^T has Green strain E_xy = gamma/2 and
    // E_yy = gamma^2/2, so d^2(U/V)/dgamma^2 = C^L_xyxy + s_yy. jax-md's
    // symmetric strain F = I + eps adds (s_xx + s_yy)/4 to C^L_xyxy, whence
    // G = C_xyxy + (3 s_yy - s_xx)/4 with the tensile s = -S.
    for (name, f, _, c) in entries() {
        let m = report(&f);
        let d = f.dim;
        let (s_xx, s_yy) = (-m.stress[0], -m.stress[d + 1]);
        let g_jax = c + (3.0 * s_yy - s_xx) / 4.0;
        let diff = m.g - g_jax;
        println!(
            "{name}: G {:+.12e} from jax-md {g_jax:+.12e} diff {diff:+.1e}",
            m.g
        );
        assert!(diff.abs() < 1e-8, "{name}: {diff}");
    }
}
