//! Parameters of a trajectory, with documented defaults.

use super::{InvalidParams, ProtocolError};
use crate::elastic::{ModuliParams, NewtonParams};
use crate::minimize::FireParams;
use crate::space::NeighborParams;

/// How every trial state is minimized.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ProtocolMode {
    /// PHYSICS.md 5 and 6: FIRE to its rounding floor at every trial, and
    /// changes bracketed by bisection in target pressure.
    Reference,
    /// The default. The same ladder, every state finished by Newton's method
    /// at fixed network (PHYSICS.md 9): a compressed state is first tried by
    /// Newton alone, otherwise FIRE runs and Newton finishes; the step to a
    /// target comes from B; changes are located in phi to a few ulps by
    /// Newton trials along the family from the state below them.
    #[default]
    Newton,
}

impl ProtocolMode {
    /// The CLI / header name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Newton => "newton",
        }
    }

    /// The mode of a CLI / config name ([`name`](Self::name)'s inverse).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::Reference, Self::Newton]
            .into_iter()
            .find(|m| m.name() == name)
    }
}

/// Settings of the compression protocol (PHYSICS.md 5 and 6).
#[derive(Clone, Debug, PartialEq)]
pub struct ProtocolParams {
    /// Lowest target pressure. Default 1e-7 for alpha = 2, 1e-10 for alpha > 2.
    pub pressure_min: f64,
    /// Highest target pressure. Default 1e-2.
    pub pressure_max: f64,
    /// Log-spaced targets per decade. Default 10 (PHYSICS.md 5.5 leaves the
    /// density of the ladder open; 10 per decade resolves the families).
    pub per_decade: u32,
    /// Acceptance window `P_t < P < (1 + zeta) P_t`. Default 1e-7.
    pub zeta: f64,
    /// Initial packing fraction of the random placement. Default 0.005.
    pub phi_initial: f64,
    /// First compression step in packing fraction from the dilute start.
    /// Default 0.01: the dilute stage (phi 0.005 -> ~0.84) then takes about 85
    /// cheap minimizations before the first overshoot starts the bisection.
    pub dphi_initial: f64,
    /// Relative width `(P_hi - P_lo)/P_lo` at which the bracket of a contact
    /// change stops (PHYSICS.md 6). Default 1e-4.
    pub bracket_rel_width: f64,
    /// Whether to bracket contact changes at all. Default true.
    pub bracket_changes: bool,
    /// Most changes bracketed between two consecutive ladder states before
    /// the bracketing gives up on that interval (reported). Default 64.
    pub max_changes_per_interval: u32,
    /// Cap on compression steps per target. Default 20,000.
    pub max_steps_per_target: u64,
    /// For alpha > 2: the alpha = 2 seed is compressed to this pressure, the
    /// alpha = 2 ladder's lowest one (default 1e-7), then the potential is switched.
    pub seed_pressure: f64,
    /// Strain step of the numerical shear modulus. Default 1e-6 (PHYSICS.md 3
    /// suggests 1e-9; see `elastic::numeric` for the measurement behind 1e-6).
    pub numeric_dgamma: f64,
    /// Compute the numerical G at every accepted state. Default false.
    pub numeric_g: bool,
    /// The secant variant of the reference protocol: after the first
    /// overshoot, regula falsi steps inside the bracket instead of halving
    /// `dphi` (same acceptance rule). Default false. Only with
    /// [`ProtocolMode::Reference`]: the Newton protocol steps by B, and
    /// validation refuses the combination
    /// ([`InvalidParams::SecantWithNewton`]).
    pub secant_steps: bool,
    /// How trial states are minimized. Default [`ProtocolMode::Newton`].
    pub mode: ProtocolMode,
    /// Newton mode: when FIRE has to run (a cold start, or Newton alone
    /// failed on a compressed state), it hands off to Newton once its largest
    /// force is below this fraction of the mean contact force; 0 (the
    /// default) lets FIRE run to its own stop, so that FIRE alone decides the
    /// basin, as in the reference protocol, and Newton only finishes the
    /// state. Measured: a hand-off at 1e-3 stops FIRE in shallower minima
    /// (2D N = 32 seed 2 jams at phi 0.8222 instead of 0.8320).
    pub newton_handoff: f64,
    /// States sampled inside every family long enough
    /// ([`Self::family_min_decades`]), evenly spaced in ln phi between its
    /// two ends, by Newton continuation on its network, and recorded in
    /// phase FAMILY (PackingState + Moduli): the replay then fits every
    /// family from its own states whatever the ladder's spacing (issue 20).
    /// A family that ends at a fold is sampled up to its pressure maximum,
    /// with one state more between the maximum and the fold. Default 0
    /// (none). Only with the Newton protocol and brackets
    /// ([`InvalidParams::FamilySamplesNeedWalk`]).
    pub family_samples: u32,
    /// Least range of a sampled family, in decades of P (from its lower end
    /// to its upper end, or to its pressure maximum). Default 0.1 (a factor
    /// 1.26: a shorter family constrains neither A nor B of the family law).
    pub family_min_decades: f64,
}

impl ProtocolParams {
    /// Defaults for exponent `alpha` (the pressure range depends on it).
    #[must_use]
    pub fn for_alpha(alpha: f64) -> Self {
        Self {
            pressure_min: if alpha > 2.0 { 1e-10 } else { 1e-7 },
            pressure_max: 1e-2,
            per_decade: 10,
            zeta: 1e-7,
            phi_initial: 0.005,
            dphi_initial: 0.01,
            bracket_rel_width: 1e-4,
            bracket_changes: true,
            max_changes_per_interval: 64,
            max_steps_per_target: 20_000,
            seed_pressure: 1e-7,
            numeric_dgamma: 1e-6,
            numeric_g: false,
            secant_steps: false,
            mode: ProtocolMode::Newton,
            newton_handoff: 0.0,
            family_samples: 0,
            family_min_decades: 0.1,
        }
    }

    /// The log-spaced ladder `P_min 10^(k/per_decade)` up to and including
    /// `P_max` (the last target is `P_max` itself).
    #[must_use]
    pub fn targets(&self) -> Vec<f64> {
        let decades = (self.pressure_max / self.pressure_min).log10();
        let steps = (decades * f64::from(self.per_decade) - 1e-9)
            .ceil()
            .max(0.0) as u32;
        let mut t: Vec<f64> = (0..steps)
            .map(|k| self.pressure_min * 10f64.powf(f64::from(k) / f64::from(self.per_decade)))
            .collect();
        t.push(self.pressure_max);
        t
    }
}

/// Everything that defines one trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct RunParams {
    /// Dimension (2 or 3); the caller dispatches on it.
    pub dim: usize,
    /// Number of particles (even: half small, half large).
    pub n: usize,
    /// Exponent of the potential, `alpha >= 2`.
    pub alpha: f64,
    /// RNG seed of the initial placement.
    pub seed: u64,
    /// Large-to-small diameter ratio. Default 1.4.
    pub size_ratio: f64,
    /// Explicit per-particle diameters (overrides `size_ratio` when set).
    pub diameters: Option<Vec<f64>>,
    /// The protocol.
    pub protocol: ProtocolParams,
    /// The minimizer.
    pub fire: FireParams,
    /// Newton's method (used by [`ProtocolMode::Newton`]).
    pub newton: NewtonParams,
    /// The neighbour list of every force field of the run.
    pub neighbors: NeighborParams,
    /// The solver of the analytic moduli (and of the bulk modulus the
    /// Newton protocol steps by).
    pub moduli: ModuliParams,
    /// Write zeros into wall-clock fields (byte-identical recordings).
    pub no_timings: bool,
    /// The command line, for the header.
    pub command_line: String,
}

impl RunParams {
    /// Defaults: 2D, N = 32, alpha = 2, seed 1.
    #[must_use]
    pub fn new(dim: usize, n: usize, alpha: f64, seed: u64) -> Self {
        Self {
            dim,
            n,
            alpha,
            seed,
            size_ratio: 1.4,
            diameters: None,
            protocol: ProtocolParams::for_alpha(alpha),
            fire: FireParams::default(),
            newton: NewtonParams::default(),
            neighbors: NeighborParams::default(),
            moduli: ModuliParams::default(),
            no_timings: false,
            command_line: String::new(),
        }
    }

    /// A deterministic identifier: `d2-n32-a2000-s1` (alpha in thousandths).
    #[must_use]
    pub fn run_id(&self) -> String {
        format!(
            "d{}-n{}-a{}-s{}",
            self.dim,
            self.n,
            (self.alpha * 1000.0).round() as i64,
            self.seed
        )
    }

    /// The per-particle diameters.
    #[must_use]
    pub fn diameters(&self) -> Vec<f64> {
        self.diameters
            .clone()
            .unwrap_or_else(|| crate::space::bidisperse_diameters(self.n, self.size_ratio))
    }

    /// Checks every parameter; the error names the offender
    /// ([`ProtocolError::InvalidParams`]).
    pub fn validate(&self) -> Result<(), ProtocolError> {
        self.check().map_err(ProtocolError::from)
    }

    /// [`validate`](Self::validate)'s checks, with the bare reason.
    pub(crate) fn check(&self) -> Result<(), InvalidParams> {
        use InvalidParams::{NotPositive, OutOfRange};
        let p = &self.protocol;
        if self.dim != 2 && self.dim != 3 {
            return Err(InvalidParams::Dim { dim: self.dim });
        }
        if self.n < 16 || !self.n.is_multiple_of(2) {
            return Err(InvalidParams::ParticleCount { n: self.n });
        }
        // The box at the densest state the ladder reaches (phi <= 0.9 in 2D,
        // 0.74 in 3D) must hold the minimum image of the interaction range.
        let phi_max = if self.dim == 2 { 0.9 } else { 0.74 };
        let unit = if self.dim == 2 {
            std::f64::consts::PI / 4.0
        } else {
            std::f64::consts::PI / 6.0
        };
        let diam = self.diameters();
        let vol: f64 = diam.iter().map(|s| unit * s.powi(self.dim as i32)).sum();
        let side = (vol / phi_max).powf(1.0 / self.dim as f64);
        let range = diam.iter().copied().fold(0.0, f64::max) + self.neighbors.skin;
        if diam.len() == self.n && side < 2.0 * range {
            return Err(InvalidParams::TooFewParticles {
                n: self.n,
                dim: self.dim,
                side,
                range,
            });
        }
        if !(self.alpha.is_finite() && self.alpha >= 2.0) {
            return Err(InvalidParams::Alpha { alpha: self.alpha });
        }
        if !(self.size_ratio.is_finite() && self.size_ratio >= 1.0 && self.size_ratio <= 10.0) {
            return Err(OutOfRange {
                name: "size ratio",
                value: self.size_ratio,
                allowed: "in [1, 10]",
            });
        }
        if let Some(d) = &self.diameters
            && (d.len() != self.n || d.iter().any(|s| !(s.is_finite() && *s > 0.0)))
        {
            return Err(InvalidParams::Diameters);
        }
        for (name, value) in [
            ("p-min", p.pressure_min),
            ("p-max", p.pressure_max),
            ("zeta", p.zeta),
            ("phi-initial", p.phi_initial),
            ("dphi-initial", p.dphi_initial),
            ("bracket-width", p.bracket_rel_width),
            ("seed-pressure", p.seed_pressure),
            ("numeric-dgamma", p.numeric_dgamma),
            ("newton.accept_floor_units", self.newton.accept_floor_units),
            (
                "newton.converged_floor_units",
                self.newton.converged_floor_units,
            ),
            ("neighbors.skin", self.neighbors.skin),
            ("moduli.eigen_cutoff", self.moduli.eigen_cutoff),
            ("moduli.lu_residual_max", self.moduli.lu_residual_max),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(NotPositive { name, value });
            }
        }
        if p.pressure_min >= p.pressure_max {
            return Err(InvalidParams::PressureOrder {
                min: p.pressure_min,
                max: p.pressure_max,
            });
        }
        if p.pressure_max > 1.0 {
            return Err(OutOfRange {
                name: "p-max",
                value: p.pressure_max,
                allowed: "at most 1 (overlaps beyond the potential's range)",
            });
        }
        if p.zeta >= 0.1 {
            return Err(OutOfRange {
                name: "zeta",
                value: p.zeta,
                allowed: "below 0.1",
            });
        }
        if p.per_decade == 0 || p.per_decade > 1000 {
            return Err(OutOfRange {
                name: "per-decade",
                value: f64::from(p.per_decade),
                allowed: "in 1..=1000",
            });
        }
        if p.dphi_initial > 0.1 {
            return Err(OutOfRange {
                name: "dphi-initial",
                value: p.dphi_initial,
                allowed: "at most 0.1",
            });
        }
        if p.phi_initial >= 0.01 {
            return Err(OutOfRange {
                name: "phi-initial",
                value: p.phi_initial,
                allowed: "below 0.01 (PHYSICS.md 5.1)",
            });
        }
        if p.bracket_rel_width >= 1.0 || p.bracket_rel_width < 1e3 * p.zeta {
            return Err(InvalidParams::BracketWidth {
                width: p.bracket_rel_width,
                zeta: p.zeta,
            });
        }
        if self.alpha > 2.0 && p.seed_pressure > 1e-2 {
            return Err(OutOfRange {
                name: "seed-pressure",
                value: p.seed_pressure,
                allowed: "at most 1e-2",
            });
        }
        if !(p.newton_handoff.is_finite() && (0.0..1.0).contains(&p.newton_handoff)) {
            return Err(OutOfRange {
                name: "newton-handoff",
                value: p.newton_handoff,
                allowed: "below 1",
            });
        }
        if self.newton.max_steps == 0 {
            return Err(InvalidParams::NoNewtonSteps);
        }
        if p.secant_steps && p.mode == ProtocolMode::Newton {
            return Err(InvalidParams::SecantWithNewton);
        }
        if p.family_samples > 64 {
            return Err(OutOfRange {
                name: "family-samples",
                value: f64::from(p.family_samples),
                allowed: "at most 64",
            });
        }
        if !(p.family_min_decades.is_finite() && p.family_min_decades >= 0.0) {
            return Err(OutOfRange {
                name: "family-min-decades",
                value: p.family_min_decades,
                allowed: "finite and >= 0",
            });
        }
        if p.family_samples > 0 && !(p.mode == ProtocolMode::Newton && p.bracket_changes) {
            return Err(InvalidParams::FamilySamplesNeedWalk);
        }
        Ok(self.fire.validate()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::minimize::FireParamsError;

    #[test]
    fn ladder_is_log_spaced_and_ends_at_p_max() {
        let p = ProtocolParams::for_alpha(2.0);
        let t = p.targets();
        assert_eq!(t.len(), 51);
        assert_eq!(t[0], 1e-7);
        assert_eq!(*t.last().expect("non-empty"), 1e-2);
        assert!((t[10] / 1e-6 - 1.0).abs() < 1e-12);
        let q = ProtocolParams::for_alpha(2.5);
        assert_eq!(q.targets().len(), 81);
    }

    #[test]
    fn validation_names_the_parameter() {
        let mut r = RunParams::new(2, 32, 2.0, 1);
        assert!(r.validate().is_ok());
        r.n = 31;
        assert!(r.validate().unwrap_err().to_string().contains("even"));
        assert_eq!(r.check(), Err(InvalidParams::ParticleCount { n: 31 }));
        let mut r = RunParams::new(4, 32, 2.0, 1);
        assert!(r.validate().unwrap_err().to_string().contains("dim"));
        r = RunParams::new(2, 32, 1.5, 1);
        assert!(r.validate().unwrap_err().to_string().contains("alpha"));
        r = RunParams::new(2, 32, 2.0, 1);
        r.protocol.pressure_min = 1e-1;
        assert!(
            r.validate()
                .unwrap_err()
                .to_string()
                .contains("below p-max")
        );
        r = RunParams::new(2, 32, 2.0, 1);
        r.protocol.zeta = f64::NAN;
        assert!(r.validate().unwrap_err().to_string().contains("zeta"));
        r = RunParams::new(2, 32, 2.0, 1);
        r.protocol.per_decade = 0;
        assert_eq!(
            r.validate().unwrap_err().to_string(),
            "invalid parameter: per-decade must be in 1..=1000, got 0"
        );
        r = RunParams::new(2, 32, 2.0, 1);
        r.fire.max_iterations = 0;
        assert_eq!(
            r.check(),
            Err(InvalidParams::Fire(FireParamsError::NoIterations))
        );
        assert_eq!(
            r.validate().unwrap_err().to_string(),
            "invalid parameter: fire.max_iterations must be at least 1"
        );
        assert_eq!(RunParams::new(3, 64, 2.5, 7).run_id(), "d3-n64-a2500-s7");
    }

    #[test]
    fn secant_steps_are_refused_with_the_newton_protocol() {
        let mut r = RunParams::new(2, 32, 2.0, 1);
        r.protocol.secant_steps = true;
        assert_eq!(r.protocol.mode, ProtocolMode::Newton);
        assert_eq!(r.check(), Err(InvalidParams::SecantWithNewton));
        let m = r.validate().unwrap_err().to_string();
        assert!(m.contains("secant") && m.contains("protocol newton"), "{m}");
        r.protocol.mode = ProtocolMode::Reference;
        assert_eq!(r.check(), Ok(()));
    }

    #[test]
    fn a_mode_is_read_back_from_its_name() {
        for m in [ProtocolMode::Reference, ProtocolMode::Newton] {
            assert_eq!(ProtocolMode::from_name(m.name()), Some(m));
        }
        assert_eq!(ProtocolMode::from_name("fast"), None);
    }
}
