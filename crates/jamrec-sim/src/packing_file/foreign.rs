//! Packings written by other tools: extended XYZ (ASE, OVITO, `jamrec
//! export`) and LAMMPS data files (`atom_style sphere`), read into a
//! [`PackingFile`] (issue 22 item 3).
//!
//! What both need from the file, and what is refused with one line:
//! - a square (cubic) periodic box, with at most a Lees-Edwards tilt of the
//!   y image along x (`Lattice="L 0 0 gL L 0 0 0 L"`, any `g`; LAMMPS `xy`,
//!   with `xz = yz = 0`), each entry to [`CELL_ROUNDING`] `L` (the rounding
//!   ASE's cell arithmetic leaves); a rotated, general triclinic or
//!   rectangular cell is refused, naming it;
//! - positions and diameters (extxyz: a `pos` property and `diameter`, or
//!   `radius` doubled; LAMMPS: the sphere style's `diameter` column, and
//!   image flags when present, which unwrap the positions);
//! - the dimension: 2 when the extxyz `pbc` is `"T T F"` (the particles in
//!   one plane z = const), 3 when it is `"T T T"`; in a LAMMPS file 2 when
//!   every z is 0 and the z extent differs from the box side (LAMMPS's 2D
//!   convention), 3 otherwise;
//! - alpha: given by the caller, else the file's own (`alpha=` in an extxyz
//!   comment line, `alpha = ` in the first line of a jamrec LAMMPS file).

use std::path::Path;

use super::PackingFile;

/// Why a foreign packing file could not be read: one lower-case line.
pub type Reason = String;

fn parse_f64(s: &str, what: &str) -> Result<f64, Reason> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| format!("{what} is not a number: {s:?}"))
}

/// `key=value` pairs of an extxyz comment line (values may be quoted).
fn key_values(line: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut chars = line.chars().peekable();
    loop {
        while chars.peek().is_some_and(|c| c.is_whitespace()) {
            chars.next();
        }
        let mut key = String::new();
        while let Some(&c) = chars.peek() {
            if c == '=' || c.is_whitespace() {
                break;
            }
            key.push(c);
            chars.next();
        }
        if key.is_empty() {
            return out;
        }
        let mut value = String::new();
        if chars.peek() == Some(&'=') {
            chars.next();
            if chars.peek() == Some(&'"') {
                chars.next();
                for c in chars.by_ref() {
                    if c == '"' {
                        break;
                    }
                    value.push(c);
                }
            } else {
                while let Some(&c) = chars.peek() {
                    if c.is_whitespace() {
                        break;
                    }
                    value.push(c);
                    chars.next();
                }
            }
        }
        out.push((key.to_ascii_lowercase(), value));
    }
}

/// How far, relative to the box side, a cell entry may lie from jamrec's
/// box and still be read as it: rounding, not geometry. ASE's own cell
/// arithmetic (`Cell.fromcellpar`, `standard_form`, a round trip through
/// lengths and angles) leaves entries a few ulps off (1e-16 relative);
/// 1e-13 is some 450 ulps. A larger difference is another box, and reading
/// it as a square one would move the images across the boundary by more
/// than the rounding of the positions.
pub const CELL_ROUNDING: f64 = 1e-13;

/// A vector of a cell, for messages.
fn vec3(v: &[f64; 3]) -> String {
    format!("({}, {}, {})", v[0], v[1], v[2])
}

/// The box side and strain of a cell `a, b, c` (rows), if it is jamrec's
/// box: `a = (L, 0, 0)`, `b = (gamma L, L, 0)`, `c = (0, 0, L)` (in 2D `c`
/// is not a period: only `c_x = c_y = 0` is asked), every entry within
/// [`CELL_ROUNDING`] `L` of that; any tilt `gamma` (a tilt beyond 1/2 is
/// the same lattice). The side is `a_x`, the strain `b_x / a_x`. A cell
/// that is not such a box is refused with one line naming it and what
/// differs: a rotated or general triclinic cell (`a` off the x axis, `b`
/// out of the x-y plane, `c` tilted) or a rectangular one (`b_y` or `c_z`
/// not `a_x`).
fn box_of(cell: &[[f64; 3]; 3], dim: usize) -> Result<(f64, f64), Reason> {
    let [a, b, c] = cell;
    let named = || {
        format!(
            "the cell a = {}, b = {}, c = {} is not a square{} periodic box with at most a Lees-Edwards tilt (a = (L, 0, 0), b = (gamma L, L, 0), c = (0, 0, L))",
            vec3(a),
            vec3(b),
            vec3(c),
            if dim == 3 { " or cubic" } else { "" }
        )
    };
    let l = a[0];
    if !(l.is_finite() && l > 0.0) || cell.iter().flatten().any(|v| !v.is_finite()) {
        return Err(format!(
            "{}: a_x must be positive and every entry finite",
            named()
        ));
    }
    let tol = CELL_ROUNDING * l;
    let zero = |v: f64| v.abs() <= tol;
    let side = |v: f64| (v - l).abs() <= tol;
    let why = if !(zero(a[1]) && zero(a[2])) {
        "a is not along x (a rotated or general triclinic cell)".to_string()
    } else if !zero(b[2]) {
        "b is not in the x-y plane (a general triclinic cell)".to_string()
    } else if !(zero(c[0]) && zero(c[1])) {
        "c is tilted (xz or yz tilt: a general triclinic cell; jamrec shears in x-y only)"
            .to_string()
    } else if !side(b[1]) {
        format!(
            "b_y = {} is not a_x = {l} (a rectangular cell, not square)",
            b[1]
        )
    } else if dim == 3 && !side(c[2]) {
        format!(
            "c_z = {} is not a_x = {l} (a box that is not cubic; a 2D packing needs pbc=\"T T F\")",
            c[2]
        )
    } else {
        return Ok((l, b[0] / l));
    };
    Err(format!("{}: {why}", named()))
}

/// The three flags of an extxyz `pbc` value (`T`/`F`, `True`/`False` or
/// `1`/`0`, any case).
fn periodic(pbc: &str) -> Result<[bool; 3], Reason> {
    let flags: Vec<bool> = pbc
        .split_whitespace()
        .map(|w| match w.to_ascii_uppercase().as_str() {
            "T" | "TRUE" | "1" => Ok(true),
            "F" | "FALSE" | "0" => Ok(false),
            _ => Err(format!("pbc {pbc:?} is not three T/F flags")),
        })
        .collect::<Result<_, _>>()?;
    <[bool; 3]>::try_from(flags).map_err(|_| format!("pbc {pbc:?} is not three T/F flags"))
}

/// Reads the first frame of an extended XYZ file.
pub fn extxyz(text: &str, alpha: Option<f64>) -> Result<PackingFile, Reason> {
    let mut lines = text.lines();
    let n: usize = lines
        .next()
        .and_then(|l| l.trim().parse().ok())
        .ok_or("the first line is not a particle count")?;
    let info = key_values(lines.next().ok_or("no comment line")?);
    let get = |k: &str| {
        info.iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.as_str())
    };
    let lattice = get("lattice").ok_or("no Lattice in the comment line")?;
    let v: Vec<f64> = lattice
        .split_whitespace()
        .map(|x| parse_f64(x, "a Lattice entry"))
        .collect::<Result<_, _>>()?;
    if v.len() != 9 {
        return Err(format!("Lattice has {} numbers, not 9", v.len()));
    }
    let cell = [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]];
    let dim = match periodic(get("pbc").unwrap_or("T T T"))? {
        [true, true, false] => 2,
        [true, true, true] => 3,
        p => {
            return Err(format!(
                "pbc is {p:?}: jamrec's box is periodic in x and y (pbc=\"T T F\" for 2D, \"T T T\" for 3D)"
            ));
        }
    };
    let (box_length, strain) = box_of(&cell, dim)?;
    let alpha = match alpha {
        Some(a) => a,
        None => parse_f64(
            get("alpha").ok_or("the file gives no alpha: pass --alpha")?,
            "alpha",
        )?,
    };
    // Properties=name:type:count:...
    let props = get("properties").unwrap_or("species:S:1:pos:R:3");
    let f: Vec<&str> = props.split(':').collect();
    if !f.len().is_multiple_of(3) {
        return Err(format!(
            "Properties is not name:type:count triples: {props}"
        ));
    }
    let (mut col, mut pos, mut diameter, mut radius) = (0usize, None, None, None);
    for t in f.chunks(3) {
        let count: usize = t[2]
            .parse()
            .map_err(|_| format!("Properties count {:?} is not a number", t[2]))?;
        match t[0].to_ascii_lowercase().as_str() {
            "pos" if count == 3 => pos = Some(col),
            "diameter" if count == 1 => diameter = Some(col),
            "radius" if count == 1 => radius = Some(col),
            _ => {}
        }
        col += count;
    }
    let pos = pos.ok_or("no pos:R:3 property")?;
    let (size, factor) = match (diameter, radius) {
        (Some(c), _) => (c, 1.0),
        (None, Some(c)) => (c, 2.0),
        _ => return Err("no diameter or radius property".into()),
    };
    let (mut positions, mut diameters) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut z_plane = None;
    for k in 0..n {
        let line = lines
            .next()
            .ok_or_else(|| format!("{n} particles announced, {k} found"))?;
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.len() < col {
            return Err(format!("particle {k} has {} columns, not {col}", w.len()));
        }
        let x: Vec<f64> = (0..3)
            .map(|a| parse_f64(w[pos + a], "a position"))
            .collect::<Result<_, _>>()?;
        // A 2D packing lies in one plane z = const (ASE's `center()` puts
        // it at half the cell's height).
        let plane = *z_plane.get_or_insert(x[2]);
        if dim == 2 && x[2] != plane {
            return Err(format!(
                "particle {k} has z = {} but particle 0 z = {plane}: a 2D (pbc T T F) packing lies in one plane",
                x[2]
            ));
        }
        positions.push(x[..dim].to_vec());
        diameters.push(factor * parse_f64(w[size], "a diameter")?);
    }
    Ok(PackingFile {
        dim,
        alpha,
        box_length,
        strain,
        diameters,
        positions,
    })
}

/// Reads a LAMMPS data file with an `Atoms # sphere` section.
pub fn lammps(text: &str, alpha: Option<f64>) -> Result<PackingFile, Reason> {
    let mut lines = text.lines();
    let title = lines.next().unwrap_or("");
    let (mut n, mut x, mut y, mut z, mut tilt) = (None, None, None, None, [0.0f64; 3]);
    let mut atoms: Vec<Vec<f64>> = Vec::new();
    let mut in_atoms = false;
    let mut style_ok = true;
    for line in lines {
        let text = line.split('#').next().unwrap_or("").trim();
        let comment = line.split_once('#').map(|(_, c)| c.trim());
        if line.trim_start().starts_with("Atoms") {
            in_atoms = true;
            style_ok = comment.is_none_or(|c| c == "sphere");
            continue;
        }
        if text.is_empty() {
            continue;
        }
        let w: Vec<&str> = text.split_whitespace().collect();
        if in_atoms {
            if w[0].chars().next().is_some_and(char::is_alphabetic) {
                in_atoms = false; // another section: Velocities and the like
                continue;
            }
            atoms.push(
                w.iter()
                    .map(|s| parse_f64(s, "an Atoms entry"))
                    .collect::<Result<_, _>>()?,
            );
            continue;
        }
        match w.as_slice() {
            [k, "atoms"] => n = Some(parse_f64(k, "the atom count")? as usize),
            [lo, hi, "xlo", "xhi"] => x = Some((parse_f64(lo, "xlo")?, parse_f64(hi, "xhi")?)),
            [lo, hi, "ylo", "yhi"] => y = Some((parse_f64(lo, "ylo")?, parse_f64(hi, "yhi")?)),
            [lo, hi, "zlo", "zhi"] => z = Some((parse_f64(lo, "zlo")?, parse_f64(hi, "zhi")?)),
            [a, b, c, "xy", "xz", "yz"] => {
                tilt = [
                    parse_f64(a, "xy")?,
                    parse_f64(b, "xz")?,
                    parse_f64(c, "yz")?,
                ];
            }
            _ => {}
        }
    }
    if !style_ok {
        return Err("the Atoms section is not atom_style sphere".into());
    }
    let n = n.ok_or("no atom count")?;
    let (x, y, z) = (
        x.ok_or("no xlo xhi")?,
        y.ok_or("no ylo yhi")?,
        z.ok_or("no zlo zhi")?,
    );
    if atoms.len() != n {
        return Err(format!(
            "{n} atoms announced, {} in the Atoms section",
            atoms.len()
        ));
    }
    // LAMMPS's cell: a = (xhi - xlo, 0, 0), b = (xy, yhi - ylo, 0),
    // c = (xz, yz, zhi - zlo).
    let cell = [
        [x.1 - x.0, 0.0, 0.0],
        [tilt[0], y.1 - y.0, 0.0],
        [tilt[1], tilt[2], z.1 - z.0],
    ];
    // id type diameter density x y z [ix iy iz]
    if let Some(a) = atoms.iter().find(|a| a.len() != 7 && a.len() != 10) {
        return Err(format!(
            "an Atoms line has {} columns, not 7 or 10 (id type diameter density x y z [ix iy iz])",
            a.len()
        ));
    }
    // LAMMPS's 2D convention: every z is 0 and the z extent is whatever
    // it is (a 3D file has a cubic box).
    let all_flat = atoms.iter().all(|a| a[6] == 0.0);
    let cubic = (cell[2][2] - cell[0][0]).abs() <= CELL_ROUNDING * cell[0][0].abs();
    let dim = if all_flat && !cubic { 2 } else { 3 };
    let (l, strain) = box_of(&cell, dim)?;
    atoms.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let alpha = match alpha {
        Some(a) => a,
        None => {
            let v = title
                .split("alpha = ")
                .nth(1)
                .ok_or("the file gives no alpha: pass --alpha")?;
            parse_f64(v.split([';', ',', ')']).next().unwrap_or(""), "alpha")?
        }
    };
    let positions = atoms
        .iter()
        .map(|a| {
            let (ix, iy, iz) = if a.len() == 10 {
                (a[7], a[8], a[9])
            } else {
                (0.0, 0.0, 0.0)
            };
            // x = x_w + ix a + iy b + iz c (the file's own cell).
            let p = [
                a[4] - x.0 + ix * cell[0][0] + iy * cell[1][0] + iz * cell[2][0],
                a[5] - y.0 + iy * cell[1][1] + iz * cell[2][1],
                a[6] - z.0 * f64::from(u8::from(dim == 3)) + iz * cell[2][2],
            ];
            p[..dim].to_vec()
        })
        .collect();
    Ok(PackingFile {
        dim,
        alpha,
        box_length: l,
        strain,
        diameters: atoms.iter().map(|a| a[2]).collect(),
        positions,
    })
}

/// Which reader a path's extension names (`None`: JSON).
#[must_use]
pub fn kind_of(path: &Path) -> Option<&'static str> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("xyz" | "extxyz") => Some("extxyz"),
        Some("data" | "lmp" | "lammps") => Some("lammps"),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XYZ: &str = "2\nLattice=\"5 0 0 0.5 5 0 0 0 5\" Properties=species:S:1:pos:R:3:radius:R:1 pbc=\"T T F\" alpha=2.5\nH 1 1 0 0.5\nHe 2 1 0 0.7\n";

    #[test]
    fn extxyz_reads_box_strain_radii_and_alpha() {
        let f = extxyz(XYZ, None).expect("reads");
        assert_eq!((f.dim, f.alpha, f.box_length, f.strain), (2, 2.5, 5.0, 0.1));
        assert_eq!(f.diameters, vec![1.0, 1.4]);
        assert_eq!(f.positions, vec![vec![1.0, 1.0], vec![2.0, 1.0]]);
        assert_eq!(extxyz(XYZ, Some(3.0)).expect("reads").alpha, 3.0);
    }

    #[test]
    fn foreign_files_that_are_no_packing_say_why() {
        let rect = XYZ.replace("0.5 5 0", "0.5 6 0");
        assert!(extxyz(&rect, None).unwrap_err().contains("square"));
        let no_size = XYZ
            .replace(":radius:R:1", "")
            .replace(" 0.5\n", "\n")
            .replace(" 0.7\n", "\n");
        assert!(
            extxyz(&no_size, None)
                .unwrap_err()
                .contains("diameter or radius")
        );
        let lmp = "title\n\n2 atoms\n0 5 xlo xhi\n0 5 ylo yhi\n-0.5 0.5 zlo zhi\n\nAtoms # atomic\n\n1 1 1 1 0\n2 1 2 1 0\n";
        assert!(lammps(lmp, Some(2.0)).unwrap_err().contains("sphere"));
        let sphere = lmp
            .replace("# atomic", "# sphere")
            .replace("1 1 1 1 0", "1 1 1.0 1.27 1 1 0 1 0 0")
            .replace("2 1 2 1 0", "2 2 1.4 0.65 2 1 0 0 0 0");
        let f = lammps(&sphere, Some(2.0)).expect("reads");
        assert_eq!((f.dim, f.box_length), (2, 5.0));
        // Particle 1 is one box over in x (image flag 1).
        assert_eq!(f.positions, vec![vec![6.0, 1.0], vec![2.0, 1.0]]);
        assert!(lammps(&sphere, None).unwrap_err().contains("--alpha"));
        // A rectangular LAMMPS box and an xz tilt, named.
        let rect = sphere.replace("0 5 ylo yhi", "0 5.5 ylo yhi");
        let e = lammps(&rect, Some(2.0)).unwrap_err();
        assert!(
            e.contains("b = (0, 5.5, 0)") && e.contains("rectangular"),
            "{e}"
        );
        let tilted = sphere.replace("-0.5 0.5 zlo zhi", "0 5 zlo zhi\n0.5 0.25 0 xy xz yz");
        let tilted = tilted.replace("1 1 1.0 1.27 1 1 0 1 0 0", "1 1 1.0 1.27 1 1 1 1 0 0");
        let e = lammps(&tilted, Some(2.0)).unwrap_err();
        assert!(
            e.contains("c = (0.25, 0, 5)") && e.contains("general triclinic"),
            "{e}"
        );
    }

    /// The cell of [`XYZ`] replaced by `lattice` (and its pbc by `pbc`).
    fn cell(lattice: &str, pbc: &str) -> Result<PackingFile, Reason> {
        extxyz(
            &XYZ.replace("5 0 0 0.5 5 0 0 0 5", lattice)
                .replace("pbc=\"T T F\"", &format!("pbc=\"{pbc}\"")),
            None,
        )
    }

    #[test]
    fn cells_that_are_the_box_up_to_rounding_or_a_lattice_shift_are_read() {
        // A tilt beyond 1/2 is the same lattice; it is kept as written.
        let f = cell("5 0 0 6.5 5 0 0 0 5", "T T T").expect("reads");
        assert_eq!((f.dim, f.box_length, f.strain), (3, 5.0, 1.3));
        // ASE's cell arithmetic: entries a few ulps off (here as
        // Cell.fromcellpar writes them: 3e-16 where 0 is, L (1 + 2 eps)).
        let f = cell(
            "5 0 0 0.5 5.000000000000002 0 3.061616997868383e-16 -1.2e-15 5.000000000000001",
            "T T T",
        )
        .expect("rounding is read as the box");
        assert_eq!((f.dim, f.box_length, f.strain), (3, 5.0, 0.1));
        // 2D: c is no period (ASE often leaves it zero); the plane may be
        // anywhere in z; pbc as True/False.
        let centred = XYZ
            .replace("0 0 0 5\"", "0 0 0 0\"")
            .replace("H 1 1 0 0.5", "H 1 1 2.5 0.5")
            .replace("He 2 1 0 0.7", "He 2 1 2.5 0.7")
            .replace("T T F", "True True False");
        let f = extxyz(&centred, None).expect("reads");
        assert_eq!((f.dim, f.box_length, f.strain), (2, 5.0, 0.1));
        assert_eq!(f.positions, vec![vec![1.0, 1.0], vec![2.0, 1.0]]);
        let off = centred.replace("He 2 1 2.5", "He 2 1 2.6");
        assert!(extxyz(&off, None).unwrap_err().contains("one plane"));
    }

    #[test]
    fn cells_that_are_not_the_box_are_refused_by_name() {
        for (lattice, pbc, why) in [
            (
                "5 0 0 0 6 0 0 0 5",
                "T T F",
                "b_y = 6 is not a_x = 5 (a rectangular cell",
            ),
            ("5 0 0 0 5 0 0 0 6", "T T T", "c_z = 6 is not a_x = 5"),
            ("4 3 0 -3 4 0 0 0 5", "T T T", "a is not along x"),
            ("5 0 0 1 5 0.5 0 0 5", "T T T", "b is not in the x-y plane"),
            ("5 0 0 0 5 0 1 0 5", "T T T", "c is tilted"),
            ("5 0 0 0 5.00000001 0 0 0 5", "T T F", "rectangular"),
            ("-5 0 0 0 5 0 0 0 5", "T T F", "a_x must be positive"),
        ] {
            let e = cell(lattice, pbc).unwrap_err();
            let named = format!(
                "the cell a = ({}), b = ({}), c = ({})",
                lattice.split(' ').take(3).collect::<Vec<_>>().join(", "),
                lattice
                    .split(' ')
                    .skip(3)
                    .take(3)
                    .collect::<Vec<_>>()
                    .join(", "),
                lattice.split(' ').skip(6).collect::<Vec<_>>().join(", ")
            );
            assert!(
                e.starts_with(&named) && e.contains(why) && !e.contains('\n'),
                "{e}"
            );
        }
        assert!(
            cell("5 0 0 0 5 0 0 0 5", "T F T")
                .unwrap_err()
                .contains("periodic in x and y")
        );
        assert!(
            cell("5 0 0 0 5 0 0 0 5", "T T")
                .unwrap_err()
                .contains("three T/F")
        );
    }
}
