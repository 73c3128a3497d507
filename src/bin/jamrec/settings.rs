//! The settings of `jamrec run`, defined once: every field is a flag
//! (`--per-decade`) and a key of `--config FILE.toml` (`per-decade = 3`),
//! with the same name and the same help; only `--config` itself is no key. Flags given on the command line
//! override the file ([`RunSettings::over`]). They become a trajectory's
//! parameters through the library's one mapping, which `jamrec study`
//! uses too ([`RunSettings::params`], `jamrec::protocol::Settings`).

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use jamrec::protocol::{InvalidParams, ProtocolMode, RunParams, Settings};
use serde::Deserialize;

/// `--protocol`. (The variants have no doc comments: clap would show them
/// as a list in `--help`, and the flag's own help says what they are.)
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum ProtocolChoice {
    // Newton's method at fixed network.
    Newton,
    // FIRE to its floor, bisection in P.
    Reference,
}

impl From<ProtocolChoice> for ProtocolMode {
    fn from(c: ProtocolChoice) -> Self {
        match c {
            ProtocolChoice::Newton => Self::Newton,
            ProtocolChoice::Reference => Self::Reference,
        }
    }
}

/// Settings of a run: flags of `jamrec run` and keys of its config file.
/// `None` (or `false` for a switch) is "not given": the default applies.
#[derive(Debug, Default, Args, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub(crate) struct RunSettings {
    /// Dimension: 2 (disks) or 3 (spheres) [default: 2]
    #[arg(long)]
    pub dim: Option<usize>,
    /// Number of particles, even, at least 16 (half small, half large) [default: 32]
    #[arg(long)]
    pub n: Option<usize>,
    /// Exponent of the pair potential U = (1/alpha)(1 - r/sigma)^alpha, >= 2 [default: 2]
    #[arg(long)]
    pub alpha: Option<f64>,
    /// RNG seed of the initial placement [default: 1]
    #[arg(long)]
    pub seed: Option<u64>,
    /// Lowest target pressure [default: 1e-7 for alpha = 2, 1e-10 for alpha > 2]
    #[arg(long)]
    pub p_min: Option<f64>,
    /// Highest target pressure [default: 1e-2]
    #[arg(long)]
    pub p_max: Option<f64>,
    /// Log-spaced targets per decade [default: 10]
    #[arg(long)]
    pub per_decade: Option<u32>,
    /// Acceptance window P_t < P < (1 + zeta) P_t [default: 1e-7]
    #[arg(long)]
    pub zeta: Option<f64>,
    /// Also compute the numerical G (strain steps with re-minimization) at every state
    #[arg(long)]
    #[serde(default)]
    pub numeric_g: bool,
    /// Strain step of the numerical G [default: 1e-6]
    #[arg(long)]
    pub numeric_dgamma: Option<f64>,
    /// Write the messages as JSON Lines to FILE (in addition to the run's recording in --out)
    #[arg(long, value_name = "FILE")]
    pub jsonl: Option<PathBuf>,
    /// Directory of the run's recording, <run-id>.mcap [default: runs]
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Read settings from a TOML file (keys = flag names)
    #[arg(long, value_name = "FILE.toml")]
    #[serde(skip)]
    pub config: Option<PathBuf>,
    /// Overwrite existing outputs
    #[arg(long)]
    #[serde(default)]
    pub force: bool,
    /// Write zeros in wall-clock fields, so equal runs give byte-identical files
    #[arg(long)]
    #[serde(default)]
    pub no_timings: bool,
    /// For alpha > 2: pressure of the alpha = 2 seed packing [default: 1e-7]
    #[arg(long)]
    pub seed_pressure: Option<f64>,
    /// Relative width in P at which the bracket of a contact change stops [default: 1e-4]
    #[arg(long)]
    pub bracket_width: Option<f64>,
    /// Do not bracket contact changes
    #[arg(long)]
    #[serde(default)]
    pub no_brackets: bool,
    /// The reference protocol with regula falsi steps after the first
    /// overshoot instead of halving dphi (same acceptance rule; implies
    /// `--protocol reference`; see the README)
    #[arg(long)]
    #[serde(default)]
    pub secant: bool,
    /// How trial states are minimized: `reference` (FIRE to its floor,
    /// PHYSICS.md 5) or `newton` (Newton's method at fixed network: force
    /// balance at the rounding floor, changes located to a few ulps of phi;
    /// see the README) [default: newton]
    #[arg(long, value_name = "MODE", value_enum)]
    pub protocol: Option<ProtocolChoice>,
    /// Newton mode: FIRE hands off to Newton once its largest force is below
    /// this fraction of the mean contact force; 0: FIRE runs to its own stop
    /// and decides the basin, as in the reference protocol [default: 0]
    #[arg(long)]
    pub newton_handoff: Option<f64>,
    /// First compression step in packing fraction from the dilute start [default: 0.01]
    #[arg(long)]
    pub dphi_initial: Option<f64>,
    /// Iteration cap of one FIRE minimization [default: 2000000]
    #[arg(long)]
    pub max_fire_iterations: Option<u64>,
    /// Large-to-small diameter ratio [default: 1.4]
    #[arg(long)]
    pub size_ratio: Option<f64>,
    /// States sampled inside every family (between the two contact changes
    /// that bound it), evenly spaced in ln phi, by Newton continuation on
    /// its network, recorded in phase FAMILY with their moduli; a family
    /// that ends at a fold is sampled up to its pressure maximum, plus one
    /// state between the maximum and the fold. The replay fits every family
    /// from its own states whatever the ladder [default: 0, none]
    #[arg(long, value_name = "K")]
    pub family_samples: Option<u32>,
    /// Least range in P, in decades, of a family that is sampled [default: 0.1]
    #[arg(long, value_name = "DECADES")]
    pub family_min_decades: Option<f64>,
    /// No progress bar and no table
    #[arg(long, short)]
    #[serde(default)]
    pub quiet: bool,
    /// The summary as JSON on stdout instead of the table (no progress bar)
    #[arg(long)]
    #[serde(default)]
    pub json: bool,
}

/// `over`'s rule for one field: the command line's value if given, else
/// the file's.
macro_rules! over {
    ($flags:ident, $file:ident; options: $($o:ident),*; switches: $($s:ident),*) => {
        RunSettings {
            $($o: $flags.$o.or($file.$o),)*
            $($s: $flags.$s || $file.$s,)*
        }
    };
}

impl RunSettings {
    /// These settings (the command line's) over `file`'s: a flag given
    /// here wins, a switch is on when either turns it on.
    #[must_use]
    pub fn over(self, file: Self) -> Self {
        let flags = self;
        over!(flags, file;
            options: dim, n, alpha, seed, p_min, p_max, per_decade, zeta, numeric_dgamma,
                jsonl, out, config, seed_pressure, bracket_width, protocol, newton_handoff,
                dphi_initial, max_fire_iterations, size_ratio, family_samples,
                family_min_decades;
            switches: numeric_g, force, no_timings, no_brackets, secant, quiet, json)
    }

    /// The settings of the trajectory, for the library's mapping.
    #[must_use]
    pub fn trajectory(&self) -> Settings {
        Settings {
            p_min: self.p_min,
            p_max: self.p_max,
            per_decade: self.per_decade,
            zeta: self.zeta,
            numeric_g: self.numeric_g,
            numeric_dgamma: self.numeric_dgamma,
            seed_pressure: self.seed_pressure,
            bracket_width: self.bracket_width,
            no_brackets: self.no_brackets,
            secant: self.secant,
            protocol: self.protocol.map(ProtocolMode::from),
            newton_handoff: self.newton_handoff,
            dphi_initial: self.dphi_initial,
            max_fire_iterations: self.max_fire_iterations,
            size_ratio: self.size_ratio,
            family_samples: self.family_samples,
            family_min_decades: self.family_min_decades,
        }
    }

    /// The parameters of a new run with these settings (dimension 2, 32
    /// particles, alpha 2 and seed 1 when not given), checked; the command
    /// line and `no_timings` are the caller's.
    pub fn params(&self) -> Result<RunParams, InvalidParams> {
        self.trajectory().params(
            self.dim.unwrap_or(2),
            self.n.unwrap_or(32),
            self.alpha.unwrap_or(2.0),
            self.seed.unwrap_or(1),
        )
    }

    /// The flags given that set the physics of the run (everything but the
    /// outputs), as on the command line: `--resume-from` refuses them.
    #[must_use]
    pub fn physics_flags(&self) -> Vec<&'static str> {
        let checks: [(&'static str, bool); 21] = [
            ("--dim", self.dim.is_some()),
            ("--n", self.n.is_some()),
            ("--alpha", self.alpha.is_some()),
            ("--seed", self.seed.is_some()),
            ("--p-min", self.p_min.is_some()),
            ("--p-max", self.p_max.is_some()),
            ("--per-decade", self.per_decade.is_some()),
            ("--zeta", self.zeta.is_some()),
            ("--numeric-g", self.numeric_g),
            ("--numeric-dgamma", self.numeric_dgamma.is_some()),
            ("--seed-pressure", self.seed_pressure.is_some()),
            ("--bracket-width", self.bracket_width.is_some()),
            ("--no-brackets", self.no_brackets),
            ("--secant", self.secant),
            ("--protocol", self.protocol.is_some()),
            ("--newton-handoff", self.newton_handoff.is_some()),
            ("--dphi-initial", self.dphi_initial.is_some()),
            ("--max-fire-iterations", self.max_fire_iterations.is_some()),
            ("--size-ratio", self.size_ratio.is_some()),
            ("--family-samples", self.family_samples.is_some()),
            ("--family-min-decades", self.family_min_decades.is_some()),
        ];
        checks
            .into_iter()
            .filter_map(|(name, set)| set.then_some(name))
            .collect()
    }

    /// Reads and parses a config file; the error names the file and the
    /// problem. Unknown keys are an error.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read config file {}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| {
            let msg = e.message().to_string();
            anyhow::anyhow!("malformed config file {}: {}", path.display(), msg.trim())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every key of a config file that sets every field, parsed.
    const EVERY_KEY: &str = r#"
        dim = 3
        n = 64
        alpha = 2.5
        seed = 7
        p-min = 1e-9
        p-max = 1e-3
        per-decade = 4
        zeta = 1e-6
        numeric-g = true
        numeric-dgamma = 1e-5
        jsonl = "copy.jsonl"
        out = "elsewhere"
        force = true
        no-timings = true
        seed-pressure = 1e-6
        bracket-width = 1e-3
        no-brackets = true
        secant = true
        protocol = "reference"
        newton-handoff = 0.5
        dphi-initial = 0.02
        max-fire-iterations = 1000
        size-ratio = 1.2
        family-samples = 3
        family-min-decades = 0.2
        quiet = true
        json = true
    "#;

    #[test]
    fn every_flag_is_a_key_and_a_file_setting_every_key_gives_every_field() {
        let s: RunSettings = toml::from_str(EVERY_KEY).expect("parse");
        assert_eq!(s.dim, Some(3));
        assert_eq!(s.n, Some(64));
        assert_eq!(s.alpha, Some(2.5));
        assert_eq!(s.seed, Some(7));
        assert_eq!(s.p_min, Some(1e-9));
        assert_eq!(s.p_max, Some(1e-3));
        assert_eq!(s.per_decade, Some(4));
        assert_eq!(s.zeta, Some(1e-6));
        assert!(s.numeric_g && s.force && s.no_timings && s.no_brackets && s.secant && s.quiet);
        assert!(s.json);
        assert_eq!(s.numeric_dgamma, Some(1e-5));
        assert_eq!(s.jsonl, Some(PathBuf::from("copy.jsonl")));
        assert_eq!(s.out, Some(PathBuf::from("elsewhere")));
        assert_eq!(s.seed_pressure, Some(1e-6));
        assert_eq!(s.bracket_width, Some(1e-3));
        assert_eq!(s.protocol, Some(ProtocolChoice::Reference));
        assert_eq!(s.newton_handoff, Some(0.5));
        assert_eq!(s.dphi_initial, Some(0.02));
        assert_eq!(s.max_fire_iterations, Some(1000));
        assert_eq!(s.size_ratio, Some(1.2));
        assert_eq!(s.family_samples, Some(3));
        assert_eq!(s.family_min_decades, Some(0.2));
        // Each key is a flag of the same name: the command line's args.
        let cmd = <RunSettings as clap::Args>::augment_args(clap::Command::new("run"));
        let flags: Vec<String> = cmd
            .get_arguments()
            .filter_map(|a| a.get_long().map(str::to_owned))
            .filter(|f| f != "config")
            .collect();
        let keys: Vec<String> = EVERY_KEY
            .lines()
            .filter_map(|l| l.split_once('=').map(|(k, _)| k.trim().to_owned()))
            .collect();
        assert_eq!(flags, keys);
        // And the physics flags are every flag but the outputs'.
        let outputs = ["jsonl", "out", "force", "no-timings", "quiet", "json"];
        let physics: Vec<String> = s
            .physics_flags()
            .iter()
            .map(|f| f[2..].to_owned())
            .collect();
        let expected: Vec<String> = keys
            .iter()
            .filter(|k| !outputs.contains(&k.as_str()))
            .cloned()
            .collect();
        assert_eq!(physics, expected);
    }

    #[test]
    fn the_command_line_overrides_the_file_and_switches_add_up() {
        let file: RunSettings = toml::from_str("n = 64\nseed = 3\nquiet = true").expect("parse");
        let flags = RunSettings {
            n: Some(128),
            numeric_g: true,
            ..RunSettings::default()
        };
        let s = flags.over(file);
        assert_eq!((s.n, s.seed), (Some(128), Some(3)));
        assert!(s.numeric_g && s.quiet && !s.force);
        assert_eq!(s.dim, None);
    }

    /// A `jamrec run` config and a study entry with the same settings give
    /// the same parameters (the command line aside): one mapping.
    #[test]
    fn a_run_and_a_study_trajectory_with_the_same_settings_get_the_same_params() {
        use jamrec::study::StudySpec;
        for (run_keys, study_keys) in [
            ("", ""),
            ("protocol = \"newton\"", "protocol = \"newton\""),
            ("protocol = \"reference\"", "protocol = \"reference\""),
            ("secant = true", "secant = true"),
            (
                "secant = true\nprotocol = \"reference\"",
                "secant = true\nprotocol = \"reference\"",
            ),
        ] {
            for alpha in [2.0, 2.5] {
                let p_min = if alpha > 2.0 { 1e-9 } else { 1e-6 };
                let study: StudySpec = toml::from_str(&format!(
                    "name = 't'\nout = 'o'\np_min = 1e-6\np_min_above_2 = 1e-9\np_max = 1e-3\n\
                     per_decade = 2\nnumeric_g = true\n{study_keys}\n\
                     [[group]]\ndim = 2\nsizes = [16]\nalphas = [{alpha:?}]\ntrajectories = 1\n"
                ))
                .expect("study");
                let jobs = study.jobs(Path::new("o")).expect("jobs");
                let job = &jobs[0].params;
                let run: RunSettings = toml::from_str(&format!(
                    "dim = 2\nn = 16\nalpha = {alpha:?}\nseed = {}\np-min = {p_min:e}\n\
                     p-max = 1e-3\nper-decade = 2\nnumeric-g = true\n{run_keys}\n",
                    job.seed
                ))
                .expect("run config");
                let mut params = run.params().expect("valid");
                params.command_line.clone_from(&job.command_line);
                assert_eq!(&params, job, "{run_keys:?}, alpha {alpha}");
            }
        }
        // Both refuse secant with the Newton protocol, with the same error.
        let run: RunSettings =
            toml::from_str("secant = true\nprotocol = \"newton\"").expect("run config");
        assert_eq!(run.params(), Err(InvalidParams::SecantWithNewton));
        let study: StudySpec = toml::from_str(
            "name = 't'\nout = 'o'\nsecant = true\nprotocol = \"newton\"\n\
             [[group]]\ndim = 2\nsizes = [16]\nalphas = [2.0]\ntrajectories = 1\n",
        )
        .expect("study");
        assert_eq!(
            study.jobs(Path::new("o")),
            Err(jamrec::study::InvalidStudy::Settings {
                reason: InvalidParams::SecantWithNewton
            })
        );
    }

    #[test]
    fn an_unknown_protocol_in_a_file_is_refused_with_the_choices() {
        let e = toml::from_str::<RunSettings>("protocol = \"fast\"").expect_err("refused");
        let m = e.message();
        assert!(m.contains("newton") && m.contains("reference"), "{m}");
    }
}
