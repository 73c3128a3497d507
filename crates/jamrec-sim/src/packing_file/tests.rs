//! Tests of the packing file: parsing, defaults, and each error.

use super::*;

const GOOD: &str = r#"{"dim": 2, "alpha": 2.5, "box_length": 5.0, "reference": {"contacts": 1},
    "diameters": [1.0, 1.4], "positions": [[0.5, 0.5], [1.6, 0.5]]}"#;

fn path() -> &'static Path {
    Path::new("p.json")
}

fn invalid(text: &str) -> String {
    match parse(text, path()) {
        Err(e @ PackingFileError::Invalid { .. }) => {
            let msg = e.to_string();
            assert!(msg.starts_with("packing file p.json is invalid: "), "{msg}");
            assert!(!msg.contains('\n') && msg == msg.to_lowercase(), "{msg}");
            msg
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
}

fn good() -> PackingFile {
    parse(GOOD, path()).expect("valid")
}

/// The message of the Invalid error for `good()` modified by `f` (JSON
/// cannot carry infinities, so this validates in memory).
fn with(f: impl FnOnce(&mut PackingFile)) -> String {
    let mut p = good();
    f(&mut p);
    let reason = p.validate().expect_err("invalid");
    let msg = PackingFileError::Invalid {
        path: path().into(),
        reason,
    }
    .to_string();
    assert!(
        msg.starts_with("packing file p.json is invalid: ") && !msg.contains('\n'),
        "{msg}"
    );
    msg
}

#[test]
fn parses_with_default_strain_and_extra_keys_and_converts() {
    let f = good();
    assert_eq!((f.dim, f.alpha, f.box_length, f.strain), (2, 2.5, 5.0, 0.0));
    let p = f.to_packing::<2>();
    assert_eq!(p.positions[1], Vector::<2>::new(1.6, 0.5));
    assert_eq!(
        p.sim_box,
        SimBox {
            box_len: 5.0,
            strain: 0.0
        }
    );
    assert_eq!(PackingFile::from_packing(&p, 2.5), f);
    let sheared = parse(
        &GOOD.replace("\"dim\"", "\"strain\": -0.25, \"dim\""),
        path(),
    )
    .expect("valid");
    assert_eq!(sheared.to_packing::<2>().sim_box.strain, -0.25);
}

#[test]
fn missing_file_is_an_io_error() {
    let dir = crate::scratch::tempdir().expect("tempdir");
    let p = dir.path().join("absent.json");
    let e = load(&p).expect_err("absent");
    assert!(matches!(e, PackingFileError::Io { .. }));
    let msg = e.to_string();
    assert!(
        msg.starts_with("cannot read packing file ") && msg.contains("absent.json"),
        "{msg}"
    );
    assert!(!msg.contains('\n'));
}

#[test]
fn load_reads_a_file() {
    let dir = crate::scratch::tempdir().expect("tempdir");
    let p = dir.path().join("ok.json");
    std::fs::write(&p, GOOD).expect("write");
    assert_eq!(load(&p).expect("valid"), good());
}

#[test]
fn bad_json_and_missing_keys_and_wrong_types_are_json_errors() {
    for text in [
        "{\"dim\": 2,",
        &GOOD.replace("\"box_length\": 5.0,", ""),
        &GOOD.replace("\"dim\": 2", "\"dim\": \"two\""),
        &GOOD.replace("\"dim\": 2", "\"dim\": -2"),
    ] {
        let e = parse(text, path()).expect_err("bad");
        assert!(matches!(e, PackingFileError::Json { .. }), "{e:?}");
        let msg = e.to_string();
        // The cause is the error's source (the CLI prints the chain once).
        assert_eq!(msg, "packing file p.json is not a valid packing");
        assert!(std::error::Error::source(&e).is_some_and(|c| !c.to_string().contains('\n')));
    }
}

#[test]
fn each_invalid_field_is_named() {
    assert!(
        invalid(&GOOD.replace("\"dim\": 2", "\"dim\": 4")).contains("dim must be 2 or 3, got 4")
    );
    assert!(
        invalid(&GOOD.replace("[1.6, 0.5]", "[1.6]"))
            .contains("position 1 has 1 components, expected 2")
    );
    assert!(with(|p| p.dim = 4).contains("dim must be 2 or 3, got 4"));
    assert!(with(|p| p.dim = 3).contains("position 0 has 2 components, expected 3"));
    assert!(with(|p| p.positions[1].push(0.0)).contains("position 1 has 3 components"));
    assert!(
        with(|p| p.positions[1][0] = f64::INFINITY)
            .contains("position 1 has a non-finite component")
    );
    assert!(with(|p| p.diameters.push(1.0)).contains("3 diameters but 2 positions"));
    assert!(with(|p| p.diameters[1] = 0.0).contains("diameter 1 must be positive"));
    assert!(with(|p| p.diameters[0] = -1.0).contains("diameter 0 must be positive"));
    assert!(
        with(|p| p.diameters[0] = f64::INFINITY).contains("diameter 0 must be positive and finite")
    );
    assert!(
        with(|p| {
            p.diameters.truncate(1);
            p.positions.truncate(1);
        })
        .contains("need at least 2 particles, got 1")
    );
    assert!(
        with(|p| p.box_length = 2.8).contains("box_length must be finite and larger than twice")
    );
    assert!(with(|p| p.box_length = -5.0).contains("box_length"));
    assert!(with(|p| p.box_length = f64::INFINITY).contains("box_length"));
    assert!(with(|p| p.alpha = 1.5).contains("alpha must be a finite number >= 2, got 1.5"));
    assert!(with(|p| p.alpha = f64::INFINITY).contains("alpha must be a finite number"));
    assert!(with(|p| p.strain = f64::INFINITY).contains("strain must be finite"));
    // NaN cannot be written in JSON; validate catches it in memory.
    let mut p = good();
    p.strain = f64::NAN;
    let e = p.validate().expect_err("NaN strain");
    assert!(matches!(e, InvalidPacking::Strain { strain } if strain.is_nan()));
    assert_eq!(e.to_string(), "strain must be finite, got NaN");
}
