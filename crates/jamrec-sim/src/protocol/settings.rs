//! The settings `jamrec run` and `jamrec study` share, and the one mapping
//! from them to a trajectory's [`RunParams`] ([`Settings::params`]): the
//! command line, a run's config file and a study entry all go through it,
//! so a study trajectory and the `jamrec run` with the same settings get the
//! same parameters.

use super::{InvalidParams, ProtocolMode, RunParams};

/// Settings of a trajectory as a user gives them. `None` (or `false` for a
/// switch) is "not given": the documented default of the parameter applies
/// ([`ProtocolParams::for_alpha`](super::ProtocolParams::for_alpha),
/// [`RunParams::new`]). `jamrec run` fills every field from its flags and
/// config file (the names are its flags'); a study fills those it has keys
/// for. The dimension, particle number, exponent and seed are the
/// arguments of [`params`](Self::params).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Settings {
    /// `p-min`: lowest target pressure.
    pub p_min: Option<f64>,
    /// `p-max`: highest target pressure.
    pub p_max: Option<f64>,
    /// `per-decade`: log-spaced targets per decade.
    pub per_decade: Option<u32>,
    /// `zeta`: acceptance window `P_t < P < (1 + zeta) P_t`.
    pub zeta: Option<f64>,
    /// `numeric-g`: the numerical G at every state too.
    pub numeric_g: bool,
    /// `numeric-dgamma`: strain step of the numerical G.
    pub numeric_dgamma: Option<f64>,
    /// `seed-pressure`: pressure of the alpha = 2 seed for alpha > 2.
    pub seed_pressure: Option<f64>,
    /// `bracket-width`: relative width in P at which a bracket stops.
    pub bracket_width: Option<f64>,
    /// `no-brackets`: do not bracket contact changes.
    pub no_brackets: bool,
    /// `secant`: regula falsi steps after the first overshoot, a variant of
    /// the reference protocol ([`mode`](Self::mode)).
    pub secant: bool,
    /// `protocol`: how trial states are minimized.
    pub protocol: Option<ProtocolMode>,
    /// `newton-handoff`: FIRE's hand-off to Newton.
    pub newton_handoff: Option<f64>,
    /// `dphi-initial`: first compression step from the dilute start.
    pub dphi_initial: Option<f64>,
    /// `max-fire-iterations`: iteration cap of one FIRE minimization.
    pub max_fire_iterations: Option<u64>,
    /// `size-ratio`: large-to-small diameter ratio.
    pub size_ratio: Option<f64>,
    /// `family-samples`: states sampled inside every family.
    pub family_samples: Option<u32>,
    /// `family-min-decades`: least range in P of a sampled family.
    pub family_min_decades: Option<f64>,
}

impl Settings {
    /// The protocol these settings select: `protocol` if given, else the
    /// default ([`ProtocolMode::Newton`]); `secant` alone selects the
    /// reference protocol, of which it is a variant (it kept that meaning
    /// when the Newton protocol became the default).
    ///
    /// # Errors
    /// [`InvalidParams::SecantWithNewton`] for `secant` with protocol
    /// `newton` (the Newton protocol steps by B; there is no hybrid).
    pub fn mode(&self) -> Result<ProtocolMode, InvalidParams> {
        match (self.protocol, self.secant) {
            (Some(ProtocolMode::Newton), true) => Err(InvalidParams::SecantWithNewton),
            (None, true) => Ok(ProtocolMode::Reference),
            (Some(mode), _) => Ok(mode),
            (None, false) => Ok(ProtocolMode::default()),
        }
    }

    /// The parameters of trajectory `(dim, n, alpha, seed)` with these
    /// settings over the defaults, checked
    /// ([`RunParams::validate`]); the command line and `no_timings` are
    /// left to the caller.
    ///
    /// # Errors
    /// The first setting that is unusable, named by its flag or key.
    pub fn params(
        &self,
        dim: usize,
        n: usize,
        alpha: f64,
        seed: u64,
    ) -> Result<RunParams, InvalidParams> {
        let mode = self.mode()?;
        let mut params = RunParams::new(dim, n, alpha, seed);
        let p = &mut params.protocol;
        let set = |field: &mut f64, value: Option<f64>| {
            if let Some(v) = value {
                *field = v;
            }
        };
        set(&mut p.pressure_min, self.p_min);
        set(&mut p.pressure_max, self.p_max);
        set(&mut p.zeta, self.zeta);
        set(&mut p.seed_pressure, self.seed_pressure);
        set(&mut p.bracket_rel_width, self.bracket_width);
        set(&mut p.dphi_initial, self.dphi_initial);
        set(&mut p.numeric_dgamma, self.numeric_dgamma);
        set(&mut p.newton_handoff, self.newton_handoff);
        set(&mut p.family_min_decades, self.family_min_decades);
        if let Some(v) = self.family_samples {
            p.family_samples = v;
        }
        if let Some(v) = self.per_decade {
            p.per_decade = v;
        }
        p.numeric_g = self.numeric_g;
        p.bracket_changes = !self.no_brackets;
        p.secant_steps = self.secant;
        p.mode = mode;
        if let Some(v) = self.max_fire_iterations {
            params.fire.max_iterations = v;
        }
        set(&mut params.size_ratio, self.size_ratio);
        params.check()?;
        Ok(params)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::ProtocolParams;

    #[test]
    fn no_settings_give_the_defaults() {
        for alpha in [2.0, 2.5] {
            let p = Settings::default().params(2, 32, alpha, 1).expect("valid");
            assert_eq!(p, RunParams::new(2, 32, alpha, 1));
            assert_eq!(p.protocol, ProtocolParams::for_alpha(alpha));
            assert_eq!(p.protocol.mode, ProtocolMode::Newton);
        }
    }

    #[test]
    fn every_setting_reaches_its_parameter() {
        let s = Settings {
            p_min: Some(1e-9),
            p_max: Some(1e-3),
            per_decade: Some(4),
            zeta: Some(1e-6),
            numeric_g: true,
            numeric_dgamma: Some(1e-5),
            seed_pressure: Some(1e-6),
            bracket_width: Some(1e-3),
            no_brackets: true,
            secant: true,
            protocol: Some(ProtocolMode::Reference),
            newton_handoff: Some(0.5),
            dphi_initial: Some(0.02),
            max_fire_iterations: Some(1000),
            size_ratio: Some(1.2),
            // Samples need the Newton protocol (tested below).
            family_samples: None,
            family_min_decades: Some(0.2),
        };
        let got = s.params(3, 64, 2.5, 7).expect("valid");
        let mut want = RunParams::new(3, 64, 2.5, 7);
        want.protocol = ProtocolParams {
            pressure_min: 1e-9,
            pressure_max: 1e-3,
            per_decade: 4,
            zeta: 1e-6,
            numeric_g: true,
            numeric_dgamma: 1e-5,
            seed_pressure: 1e-6,
            bracket_rel_width: 1e-3,
            bracket_changes: false,
            secant_steps: true,
            mode: ProtocolMode::Reference,
            newton_handoff: 0.5,
            dphi_initial: 0.02,
            family_min_decades: 0.2,
            ..ProtocolParams::for_alpha(2.5)
        };
        want.fire.max_iterations = 1000;
        want.size_ratio = 1.2;
        assert_eq!(got, want);
    }

    #[test]
    fn secant_selects_the_reference_protocol_and_is_refused_with_newton() {
        let secant = Settings {
            secant: true,
            ..Settings::default()
        };
        assert_eq!(secant.mode(), Ok(ProtocolMode::Reference));
        let p = secant.params(2, 32, 2.0, 1).expect("valid");
        assert!(p.protocol.secant_steps);
        assert_eq!(p.protocol.mode, ProtocolMode::Reference);
        let explicit = Settings {
            protocol: Some(ProtocolMode::Reference),
            ..secant.clone()
        };
        assert_eq!(explicit.params(2, 32, 2.0, 1), Ok(p));
        let hybrid = Settings {
            protocol: Some(ProtocolMode::Newton),
            ..secant
        };
        assert_eq!(hybrid.mode(), Err(InvalidParams::SecantWithNewton));
        assert_eq!(
            hybrid.params(2, 32, 2.0, 1),
            Err(InvalidParams::SecantWithNewton)
        );
        // Without secant, protocol picks the mode.
        for mode in [ProtocolMode::Newton, ProtocolMode::Reference] {
            let s = Settings {
                protocol: Some(mode),
                ..Settings::default()
            };
            assert_eq!(s.params(2, 32, 2.0, 1).expect("valid").protocol.mode, mode);
        }
    }

    #[test]
    fn family_samples_reach_the_newton_protocol_and_are_refused_elsewhere() {
        let s = Settings {
            family_samples: Some(3),
            ..Settings::default()
        };
        assert_eq!(
            s.params(2, 32, 2.0, 1)
                .expect("valid")
                .protocol
                .family_samples,
            3
        );
        for refused in [
            Settings {
                protocol: Some(ProtocolMode::Reference),
                ..s.clone()
            },
            Settings {
                no_brackets: true,
                ..s.clone()
            },
        ] {
            assert_eq!(
                refused.params(2, 32, 2.0, 1),
                Err(InvalidParams::FamilySamplesNeedWalk)
            );
        }
    }

    #[test]
    fn an_unusable_setting_is_named() {
        let s = Settings {
            per_decade: Some(0),
            ..Settings::default()
        };
        let e = s.params(2, 32, 2.0, 1).expect_err("refused");
        assert_eq!(e.to_string(), "per-decade must be in 1..=1000, got 0");
    }
}
