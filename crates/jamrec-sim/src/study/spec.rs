//! The study file and its expansion into trajectories.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::protocol::{InvalidParams, ProtocolMode, RunParams, Settings};

/// Why a study file is unusable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StudyError {
    /// The file cannot be read.
    #[error("cannot read study file {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The TOML is malformed or has unknown keys.
    #[error("malformed study file {}: {}", path.display(), one_line(error))]
    Toml {
        /// The file.
        path: PathBuf,
        /// The parser's error; the message shows its text on one line (its
        /// `Display` adds the source snippet over several).
        error: toml::de::Error,
    },
    /// A value is out of range.
    #[error("invalid study {}: {reason}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: InvalidStudy,
    },
}

fn one_line(e: &toml::de::Error) -> String {
    e.message().trim().replace('\n', " ")
}

/// What makes a parsed study describe no usable set of trajectories.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InvalidStudy {
    /// The study has no group.
    #[error("no [[group]]")]
    NoGroups,
    /// The study's settings do not go together (`secant` with protocol
    /// `newton`), whatever the trajectory.
    #[error("invalid parameter: {reason}")]
    Settings {
        /// What is wrong with them.
        reason: InvalidParams,
    },
    /// A group with no sizes, no alphas or no trajectories.
    #[error("group dim = {dim}: sizes, alphas and trajectories must be non-empty")]
    EmptyGroup {
        /// The group's dimension.
        dim: usize,
    },
    /// One trajectory's parameters do not validate.
    #[error("dim {dim} N {n} alpha {alpha}: invalid parameter: {reason}")]
    Trajectory {
        /// Its dimension.
        dim: usize,
        /// Its particle number.
        n: usize,
        /// Its exponent.
        alpha: f64,
        /// What is wrong with its parameters.
        reason: InvalidParams,
    },
    /// Two trajectories would write the same recording.
    #[error("two trajectories map to the same recording (repeated sizes or alphas?)")]
    DuplicateRecording,
}

/// Why a shard `K/N` does not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ShardError {
    /// No `/` in the text.
    #[error("shard {text:?} is not of the form K/N")]
    Form {
        /// The text given.
        text: String,
    },
    /// `K` is not a number.
    #[error("shard index {text:?} is not a number")]
    Index {
        /// The text before the `/`.
        text: String,
    },
    /// `N` is not a number.
    #[error("shard count {text:?} is not a number")]
    Count {
        /// The text after the `/`.
        text: String,
    },
    /// Not `0 <= K < N`.
    #[error("shard {index}/{count}: need 0 <= K < N")]
    OutOfRange {
        /// `K`.
        index: usize,
        /// `N`.
        count: usize,
    },
}

/// One group of trajectories: a dimension, sizes, exponents and a count.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GroupSpec {
    /// 2 or 3.
    pub dim: usize,
    /// Particle numbers.
    pub sizes: Vec<usize>,
    /// Exponents alpha.
    pub alphas: Vec<f64>,
    /// Initial conditions per `(N, alpha)`.
    pub trajectories: usize,
}

/// A study file. Its keys (snake case) and their defaults; the settings
/// keys mean what the `jamrec run` flags of the same name mean, and map to
/// a trajectory's parameters through the same [`Settings::params`]:
///
/// | key | default | meaning |
/// |---|---|---|
/// | `name` | required | used in messages and the headers' command line |
/// | `out` | required | output directory, relative to the study file's unless absolute |
/// | `seed` | 1 | study seed ([`derive_seed`]) |
/// | `p_min` | 1e-7 | lowest target pressure of the alpha = 2 trajectories |
/// | `p_min_above_2` | 1e-10 | lowest target pressure of the alpha > 2 trajectories |
/// | `p_max` | 1e-2 | highest target pressure |
/// | `per_decade` | 10 | log-spaced targets per decade |
/// | `numeric_g` | false | the numerical G at every state too |
/// | `protocol` | `"newton"` | `"newton"` or `"reference"`, as `jamrec run --protocol` |
/// | `secant` | false | regula falsi steps, a variant of the reference protocol: alone it selects `protocol = "reference"`; with `protocol = "newton"` the study is refused |
/// | `family_samples` | 0 | states sampled inside every family, as `jamrec run --family-samples` |
/// | `family_min_decades` | 0.1 | least range in P (decades) of a sampled family |
/// | `[[group]]` | at least one | `dim`, `sizes`, `alphas`, `trajectories` ([`GroupSpec`]) |
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Name (used in messages).
    pub name: String,
    /// Output directory, relative to the study file's directory unless absolute.
    pub out: PathBuf,
    /// Study seed.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Lowest target pressure for alpha = 2 (default 1e-7).
    pub p_min: Option<f64>,
    /// Lowest target pressure for alpha > 2 (default 1e-10).
    pub p_min_above_2: Option<f64>,
    /// Highest target pressure (default 1e-2).
    pub p_max: Option<f64>,
    /// Targets per decade (default 10).
    pub per_decade: Option<u32>,
    /// Numerical G at every state (default false).
    #[serde(default)]
    pub numeric_g: bool,
    /// How trial states are minimized, `"newton"` or `"reference"`
    /// (default: as `jamrec run`, [`Settings::mode`]).
    #[serde(default, deserialize_with = "protocol_key")]
    pub protocol: Option<ProtocolMode>,
    /// The secant variant of the reference protocol (regula falsi steps;
    /// default false; refused with `protocol = "newton"`).
    #[serde(default)]
    pub secant: bool,
    /// States sampled inside every family (default 0).
    pub family_samples: Option<u32>,
    /// Least range in P of a sampled family, in decades (default 0.1).
    pub family_min_decades: Option<f64>,
    /// The groups.
    pub group: Vec<GroupSpec>,
}

fn default_seed() -> u64 {
    1
}

/// `protocol = "newton" | "reference"`; another value or type is refused
/// with a message that names the key and the choices.
fn protocol_key<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<ProtocolMode>, D::Error> {
    struct Key;
    impl serde::de::Visitor<'_> for Key {
        type Value = ProtocolMode;
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("protocol = \"newton\" or \"reference\"")
        }
        fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<ProtocolMode, E> {
            ProtocolMode::from_name(v)
                .ok_or_else(|| E::invalid_value(serde::de::Unexpected::Str(v), &self))
        }
    }
    d.deserialize_str(Key).map(Some)
}

/// One trajectory of a study.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// Position in the study's deterministic order (biggest first).
    pub order: usize,
    /// Index of the initial condition within its `(d, N)`.
    pub index: usize,
    /// Its parameters.
    pub params: RunParams,
    /// Where its recording goes.
    pub path: PathBuf,
}

/// A shard `K/N` of a job array: jobs with `order % N == K`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 0-based shard index.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Parses `K/N` (0 <= K < N).
    pub fn parse(s: &str) -> Result<Self, ShardError> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| ShardError::Form { text: s.into() })?;
        let index: usize = k
            .trim()
            .parse()
            .map_err(|_| ShardError::Index { text: k.into() })?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| ShardError::Count { text: n.into() })?;
        if count == 0 || index >= count {
            return Err(ShardError::OutOfRange { index, count });
        }
        Ok(Self { index, count })
    }

    /// Whether job number `order` belongs to this shard.
    #[must_use]
    pub fn contains(&self, order: usize) -> bool {
        order % self.count == self.index
    }
}

/// The seed of initial condition `index` of `(dim, n)` in a study: SplitMix64
/// mixing of the tuple, so seeds are well spread and independent of alpha.
#[must_use]
pub fn derive_seed(study_seed: u64, dim: usize, n: usize, index: usize) -> u64 {
    let mix = |mut z: u64| {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let mut h = mix(study_seed);
    for v in [dim as u64, n as u64, index as u64] {
        h = mix(h ^ v);
    }
    // Keep seeds below 2^53 so they print and parse exactly everywhere.
    h >> 11
}

impl StudySpec {
    /// Reads and validates a study file.
    pub fn load(path: &Path) -> Result<(Self, PathBuf), StudyError> {
        let text = std::fs::read_to_string(path).map_err(|source| StudyError::Io {
            path: path.to_owned(),
            source,
        })?;
        let spec: Self = toml::from_str(&text).map_err(|error| StudyError::Toml {
            path: path.to_owned(),
            error,
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let out = if spec.out.is_absolute() {
            spec.out.clone()
        } else {
            base.join(&spec.out)
        };
        spec.jobs(&out).map_err(|reason| StudyError::Invalid {
            path: path.to_owned(),
            reason,
        })?;
        Ok((spec, out))
    }

    /// The settings of a trajectory of exponent `alpha`: the study's keys
    /// (`p_min` or `p_min_above_2` by alpha), the rest not given.
    #[must_use]
    pub fn settings(&self, alpha: f64) -> Settings {
        Settings {
            p_min: if alpha > 2.0 {
                self.p_min_above_2
            } else {
                self.p_min
            },
            p_max: self.p_max,
            per_decade: self.per_decade,
            numeric_g: self.numeric_g,
            secant: self.secant,
            protocol: self.protocol,
            family_samples: self.family_samples,
            family_min_decades: self.family_min_decades,
            ..Settings::default()
        }
    }

    /// Expands the study into its trajectories, biggest first (N descending,
    /// then dimension, alpha, index), each validated.
    pub fn jobs(&self, out: &Path) -> Result<Vec<Job>, InvalidStudy> {
        if self.group.is_empty() {
            return Err(InvalidStudy::NoGroups);
        }
        // Settings that do not go together are the study's fault, not a
        // trajectory's.
        self.settings(2.0)
            .mode()
            .map_err(|reason| InvalidStudy::Settings { reason })?;
        let mut jobs = Vec::new();
        for g in &self.group {
            if g.sizes.is_empty() || g.alphas.is_empty() || g.trajectories == 0 {
                return Err(InvalidStudy::EmptyGroup { dim: g.dim });
            }
            for &n in &g.sizes {
                for &alpha in &g.alphas {
                    for index in 0..g.trajectories {
                        let seed = derive_seed(self.seed, g.dim, n, index);
                        let mut params = self
                            .settings(alpha)
                            .params(g.dim, n, alpha, seed)
                            .map_err(|reason| InvalidStudy::Trajectory {
                                dim: g.dim,
                                n,
                                alpha,
                                reason,
                            })?;
                        params.command_line = format!("jamrec study ({} #{index})", self.name);
                        let path = out.join(format!("{}.mcap", params.run_id()));
                        jobs.push(Job {
                            order: 0,
                            index,
                            params,
                            path,
                        });
                    }
                }
            }
        }
        jobs.sort_by_key(|j| {
            (
                std::cmp::Reverse(j.params.n),
                j.params.dim,
                (j.params.alpha * 1000.0) as i64,
                j.index,
            )
        });
        for (k, j) in jobs.iter_mut().enumerate() {
            j.order = k;
        }
        let mut ids: Vec<&str> = jobs.iter().map(|j| j.path.to_str().unwrap_or("")).collect();
        ids.sort_unstable();
        if ids.windows(2).any(|w| w[0] == w[1]) {
            return Err(InvalidStudy::DuplicateRecording);
        }
        Ok(jobs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A study of one trajectory, 2D N = 16 alpha `alpha`, with `keys`.
    fn one(keys: &str, alpha: f64) -> Result<StudySpec, toml::de::Error> {
        toml::from_str(&format!(
            "name = 't'\nout = 'o'\n{keys}\n[[group]]\ndim = 2\nsizes = [16]\nalphas = [{alpha:?}]\ntrajectories = 1\n"
        ))
    }

    #[test]
    fn a_study_trajectory_gets_the_params_of_the_same_settings() {
        let keys =
            "p_min = 1e-6\np_min_above_2 = 1e-9\np_max = 1e-3\nper_decade = 2\nnumeric_g = true";
        for alpha in [2.0, 2.5] {
            for (protocol, secant, mode) in [
                ("", "", ProtocolMode::Newton),
                ("protocol = 'newton'", "", ProtocolMode::Newton),
                ("protocol = 'reference'", "", ProtocolMode::Reference),
                (
                    "protocol = 'reference'",
                    "secant = true",
                    ProtocolMode::Reference,
                ),
                ("", "secant = true", ProtocolMode::Reference),
            ] {
                let spec = one(&format!("{keys}\n{protocol}\n{secant}"), alpha).expect("toml");
                let jobs = spec.jobs(Path::new("o")).expect("jobs");
                let job = &jobs[0];
                let settings = Settings {
                    p_min: Some(if alpha > 2.0 { 1e-9 } else { 1e-6 }),
                    p_max: Some(1e-3),
                    per_decade: Some(2),
                    numeric_g: true,
                    secant: !secant.is_empty(),
                    protocol: ProtocolMode::from_name(
                        protocol
                            .trim_start_matches("protocol = '")
                            .trim_end_matches('\''),
                    ),
                    ..Settings::default()
                };
                let mut want = settings
                    .params(2, 16, alpha, job.params.seed)
                    .expect("valid");
                want.command_line = "jamrec study (t #0)".into();
                assert_eq!(job.params, want, "{protocol} {secant} alpha {alpha}");
                assert_eq!(job.params.protocol.mode, mode);
                assert_eq!(job.params.protocol.secant_steps, !secant.is_empty());
            }
        }
    }

    #[test]
    fn secant_with_the_newton_protocol_is_refused() {
        let spec = one("protocol = 'newton'\nsecant = true", 2.0).expect("toml");
        assert_eq!(
            spec.jobs(Path::new("o")),
            Err(InvalidStudy::Settings {
                reason: InvalidParams::SecantWithNewton
            })
        );
        let dir = crate::scratch::tempdir().expect("tempdir");
        let path = dir.path().join("s.toml");
        std::fs::write(&path, "name = 't'\nout = 'o'\nprotocol = 'newton'\nsecant = true\n[[group]]\ndim = 2\nsizes = [16]\nalphas = [2.0]\ntrajectories = 1\n").expect("write");
        let e = StudySpec::load(&path).expect_err("refused");
        let m = e.to_string();
        assert!(
            m.starts_with("invalid study ")
                && m.contains("invalid parameter: secant is a variant of the reference protocol")
                && m.contains("protocol newton")
                && !m.contains('\n'),
            "{m}"
        );
    }

    #[test]
    fn the_protocol_key_takes_newton_or_reference_and_names_itself_otherwise() {
        assert_eq!(one("", 2.0).expect("toml").protocol, None);
        assert_eq!(
            one("protocol = 'reference'", 2.0).expect("toml").protocol,
            Some(ProtocolMode::Reference)
        );
        for bad in ["protocol = 'fast'", "protocol = 3", "protocol = 'Newton'"] {
            let m = one(bad, 2.0).expect_err(bad).message().to_string();
            assert!(
                m.contains("protocol = \"newton\" or \"reference\""),
                "{bad}: {m}"
            );
        }
    }

    #[test]
    fn seeds_are_deterministic_spread_and_independent_of_alpha() {
        let a = derive_seed(1, 2, 32, 0);
        assert_eq!(a, derive_seed(1, 2, 32, 0));
        assert_ne!(a, derive_seed(1, 2, 32, 1));
        assert_ne!(a, derive_seed(2, 2, 32, 0));
        assert_ne!(a, derive_seed(1, 3, 32, 0));
        assert!(a < 1 << 53);
        let spec: StudySpec = toml::from_str(
            "name = 't'\nout = 'o'\n[[group]]\ndim = 2\nsizes = [16, 32]\nalphas = [2.0, 2.5]\ntrajectories = 2\n",
        )
        .expect("toml");
        let jobs = spec.jobs(Path::new("o")).expect("jobs");
        assert_eq!(jobs.len(), 8);
        assert_eq!(jobs[0].params.n, 32, "biggest first");
        let s2: Vec<u64> = jobs
            .iter()
            .filter(|j| j.params.alpha == 2.0)
            .map(|j| j.params.seed)
            .collect();
        let s25: Vec<u64> = jobs
            .iter()
            .filter(|j| j.params.alpha == 2.5)
            .map(|j| j.params.seed)
            .collect();
        assert_eq!(
            s2, s25,
            "alpha > 2 shares the initial conditions of alpha = 2"
        );
        let shard = Shard::parse("1/3").expect("shard");
        assert_eq!(jobs.iter().filter(|j| shard.contains(j.order)).count(), 3);
        assert_eq!(
            Shard::parse("3/3"),
            Err(ShardError::OutOfRange { index: 3, count: 3 })
        );
        assert_eq!(
            Shard::parse("x"),
            Err(ShardError::Form { text: "x".into() })
        );
    }
}
