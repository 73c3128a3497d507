//! The packing file of `jamrec moduli PACKING.json`: one packing as JSON,
//! the layout of the entries of the reference packings:
//!
//! ```json
//! {"dim": 2, "alpha": 2.0, "box_length": 9.3, "strain": 0.0,
//!  "diameters": [1.0, 1.4], "positions": [[0.1, 2.0], [3.5, 4.2]]}
//! ```
//!
//! Units of PHYSICS.md 1 (lengths in `sigma_s`). `strain` is the Lees-Edwards
//! strain `gamma` and may be omitted (0). Positions need not be wrapped into
//! the box: the minimum image is applied to every separation. Keys other than
//! these (such as the `reference` object of the reference packings) are
//! ignored.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

mod foreign;

use crate::space::{Packing, SimBox, Vector};

/// One packing as stored in a packing file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PackingFile {
    /// Dimension `d`: 2 (disks) or 3 (spheres).
    pub dim: usize,
    /// Exponent `alpha >= 2` of the pair potential `U = (1/alpha) delta^alpha`.
    pub alpha: f64,
    /// Side `L` of the square / cubic periodic box (units of sigma_s).
    pub box_length: f64,
    /// Lees-Edwards shear strain `gamma` (default 0).
    #[serde(default)]
    pub strain: f64,
    /// Diameters `sigma_i` (units of sigma_s), one per particle.
    pub diameters: Vec<f64>,
    /// Positions `x_i`, each with `dim` components (units of sigma_s).
    pub positions: Vec<Vec<f64>>,
}

/// Why a packing file could not be used. Each message is one lower-case line
/// naming the file and the problem.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PackingFileError {
    /// The file could not be read.
    #[error("cannot read packing file {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not JSON of the expected shape (syntax, missing key, type).
    #[error("packing file {} is not a valid packing", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The underlying error (carries line and column).
        source: serde_json::Error,
    },
    /// An extended XYZ or LAMMPS data file that is not a packing jamrec can
    /// read ([`load_any`]).
    #[error("{format} file {} cannot be read as a packing: {reason}", path.display())]
    Foreign {
        /// The file.
        path: PathBuf,
        /// `extxyz` or `lammps`.
        format: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The file parses but describes no valid packing ([`PackingFile::validate`]).
    #[error("packing file {} is invalid: {reason}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: InvalidPacking,
    },
}

/// What makes a parsed packing file describe no valid packing (see
/// [`PackingFile::validate`]). Each message is one lower-case line.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InvalidPacking {
    /// The dimension is neither 2 nor 3.
    #[error("dim must be 2 or 3, got {dim}")]
    Dim {
        /// The dimension given.
        dim: usize,
    },
    /// The exponent is not a finite number >= 2.
    #[error("alpha must be a finite number >= 2, got {alpha}")]
    Alpha {
        /// The exponent given.
        alpha: f64,
    },
    /// The strain is not finite.
    #[error("strain must be finite, got {strain}")]
    Strain {
        /// The strain given.
        strain: f64,
    },
    /// Not one diameter per position.
    #[error("{diameters} diameters but {positions} positions: need one diameter per particle")]
    DiameterCount {
        /// Number of diameters.
        diameters: usize,
        /// Number of positions.
        positions: usize,
    },
    /// Fewer than 2 particles.
    #[error("need at least 2 particles, got {particles}")]
    TooFewParticles {
        /// Number of particles.
        particles: usize,
    },
    /// A diameter is not positive and finite.
    #[error("diameter {index} must be positive and finite, got {value}")]
    Diameter {
        /// The particle.
        index: usize,
        /// Its diameter.
        value: f64,
    },
    /// A position has another number of components than `dim`.
    #[error("position {index} has {components} components, expected {dim}")]
    Components {
        /// The particle.
        index: usize,
        /// Components found.
        components: usize,
        /// The file's dimension.
        dim: usize,
    },
    /// A position has a non-finite component.
    #[error("position {index} has a non-finite component {value}")]
    NonFinitePosition {
        /// The particle.
        index: usize,
        /// The component.
        value: f64,
    },
    /// The box is not finite or not larger than twice the largest diameter.
    #[error(
        "box_length must be finite and larger than twice the largest diameter ({largest}), got {box_length}"
    )]
    BoxLength {
        /// The box side given.
        box_length: f64,
        /// The largest diameter.
        largest: f64,
    },
}

/// Reads, parses and validates a packing file of any format `jamrec
/// moduli` reads, told by the extension: `.xyz` / `.extxyz` extended XYZ,
/// `.data` / `.lmp` / `.lammps` a LAMMPS data file (`atom_style sphere`),
/// anything else the JSON packing file ([`foreign`]). `alpha`, when given,
/// replaces the file's.
///
/// # Errors
/// As [`load`], and [`PackingFileError::Foreign`] for an extended XYZ or
/// LAMMPS file that cannot be read as a packing.
pub fn load_any(path: &Path, alpha: Option<f64>) -> Result<PackingFile, PackingFileError> {
    let Some(kind) = foreign::kind_of(path) else {
        let mut file = load(path)?;
        if let Some(a) = alpha {
            file.alpha = a;
            return validated(file, path);
        }
        return Ok(file);
    };
    let text = std::fs::read_to_string(path).map_err(|source| PackingFileError::Io {
        path: path.into(),
        source,
    })?;
    let read = match kind {
        "extxyz" => foreign::extxyz(&text, alpha),
        _ => foreign::lammps(&text, alpha),
    };
    let file = read.map_err(|reason| PackingFileError::Foreign {
        path: path.into(),
        format: kind,
        reason,
    })?;
    validated(file, path)
}

/// `file` if it validates ([`PackingFile::validate`]), named by `path`.
fn validated(file: PackingFile, path: &Path) -> Result<PackingFile, PackingFileError> {
    file.validate()
        .map_err(|reason| PackingFileError::Invalid {
            path: path.into(),
            reason,
        })?;
    Ok(file)
}

/// Reads, parses and validates a packing file.
pub fn load(path: &Path) -> Result<PackingFile, PackingFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| PackingFileError::Io {
        path: path.into(),
        source,
    })?;
    parse(&text, path)
}

/// Parses and validates the text of a packing file; `path` only names it in
/// errors.
pub fn parse(text: &str, path: &Path) -> Result<PackingFile, PackingFileError> {
    let file: PackingFile =
        serde_json::from_str(text).map_err(|source| PackingFileError::Json {
            path: path.into(),
            source,
        })?;
    validated(file, path)
}

impl PackingFile {
    /// The file form of a packing with exponent `alpha` (positions as stored,
    /// unwrapped).
    #[must_use]
    pub fn from_packing<const D: usize>(packing: &Packing<D>, alpha: f64) -> Self {
        Self {
            dim: D,
            alpha,
            box_length: packing.sim_box.box_len,
            strain: packing.sim_box.strain,
            diameters: packing.diameters.clone(),
            positions: packing
                .positions
                .iter()
                .map(|x| x.iter().copied().collect())
                .collect(),
        }
    }

    /// Checks the packing: `dim` is 2 or 3; at least 2 particles, as many
    /// diameters as positions; every position has `dim` finite components;
    /// diameters positive and finite; `box_length` finite and larger than
    /// twice the largest diameter (so every interacting pair has a unique
    /// minimum image); `alpha` finite and `>= 2`; `strain` finite. Returns
    /// the first problem found, in lower case.
    pub fn validate(&self) -> Result<(), InvalidPacking> {
        if self.dim != 2 && self.dim != 3 {
            return Err(InvalidPacking::Dim { dim: self.dim });
        }
        if !(self.alpha.is_finite() && self.alpha >= 2.0) {
            return Err(InvalidPacking::Alpha { alpha: self.alpha });
        }
        if !self.strain.is_finite() {
            return Err(InvalidPacking::Strain {
                strain: self.strain,
            });
        }
        if self.diameters.len() != self.positions.len() {
            return Err(InvalidPacking::DiameterCount {
                diameters: self.diameters.len(),
                positions: self.positions.len(),
            });
        }
        if self.positions.len() < 2 {
            return Err(InvalidPacking::TooFewParticles {
                particles: self.positions.len(),
            });
        }
        if let Some((index, &value)) = self
            .diameters
            .iter()
            .enumerate()
            .find(|(_, s)| !(s.is_finite() && **s > 0.0))
        {
            return Err(InvalidPacking::Diameter { index, value });
        }
        for (index, x) in self.positions.iter().enumerate() {
            if x.len() != self.dim {
                return Err(InvalidPacking::Components {
                    index,
                    components: x.len(),
                    dim: self.dim,
                });
            }
            if let Some(&value) = x.iter().find(|v| !v.is_finite()) {
                return Err(InvalidPacking::NonFinitePosition { index, value });
            }
        }
        let largest = self.diameters.iter().copied().fold(0.0, f64::max);
        if !(self.box_length.is_finite() && self.box_length > 2.0 * largest) {
            return Err(InvalidPacking::BoxLength {
                box_length: self.box_length,
                largest,
            });
        }
        Ok(())
    }

    /// The packing in dimension `D`.
    ///
    /// # Panics
    /// If `D != self.dim` or a position has fewer than `D` components (both
    /// excluded by [`validate`](Self::validate), which [`load`] runs).
    #[must_use]
    pub fn to_packing<const D: usize>(&self) -> Packing<D> {
        assert_eq!(
            self.dim, D,
            "packing file has dim {}, requested {D}",
            self.dim
        );
        Packing {
            positions: self
                .positions
                .iter()
                .map(|x| Vector::<D>::from_fn(|a, _| x[a]))
                .collect(),
            diameters: self.diameters.clone(),
            sim_box: SimBox {
                box_len: self.box_length,
                strain: self.strain,
            },
        }
    }
}

#[cfg(test)]
mod tests;
