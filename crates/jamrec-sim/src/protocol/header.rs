//! The run header: every run parameter, written once at the start of a
//! recording ([`RunParams::header`]) and read back to resume or fork it
//! ([`params_from_header`]). The two are inverses over every field of
//! [`RunParams`] (the tests below cover each); what older formats lack reads
//! as the default it had then.

use super::{ProtocolError, ProtocolMode, ProtocolParams, ResumeError, RunParams};
use crate::elastic::ModuliParams;
use crate::minimize::FireParams;
use crate::msg;
use crate::space::NeighborParams;

impl RunParams {
    /// The header of a run with these parameters, started at
    /// `wall_start_unix_ms` (0 with `no_timings`).
    #[must_use]
    pub fn header(&self, wall_start_unix_ms: u64) -> msg::RunHeader {
        let p = &self.protocol;
        let fire = &self.fire;
        let seeded = self.alpha > 2.0;
        msg::RunHeader {
            format: Some(msg::format_version()),
            crate_version: env!("CARGO_PKG_VERSION").into(),
            run_id: self.run_id(),
            dim: self.dim as u32,
            n: self.n as u32,
            alpha: self.alpha,
            seed: self.seed,
            pressure_min: p.pressure_min,
            pressure_max: p.pressure_max,
            per_decade: p.per_decade,
            zeta: p.zeta,
            numeric_g: p.numeric_g,
            size_ratio: self.size_ratio,
            phi_initial: p.phi_initial,
            dphi_initial: p.dphi_initial,
            fire: Some(msg::FireSettings {
                dt_start: fire.dt_start,
                dt_max: fire.dt_max,
                n_min: fire.n_min,
                f_inc: fire.f_inc,
                f_dec: fire.f_dec,
                alpha_start: fire.alpha_start,
                f_alpha: fire.f_alpha,
                force_tol_sq: fire.force_tol_sq,
                unjammed_energy_per_particle: fire.unjammed_energy_per_particle,
                max_iterations: fire.max_iterations,
                neighbor_skin_permille: (self.neighbors.skin * 1000.0).round() as u32,
                stall_window: fire.stall_window,
                floor_factor: fire.floor_factor,
                dt_min: fire.dt_min,
            }),
            bracket_rel_width: p.bracket_rel_width,
            numeric_dgamma: p.numeric_dgamma,
            pressure_targets: p.targets(),
            diameters: self.diameters(),
            command_line: self.command_line.clone(),
            wall_start_unix_ms,
            seed_alpha: if seeded { 2.0 } else { self.alpha },
            seed_pressure: if seeded { p.seed_pressure } else { 0.0 },
            bracket_changes: p.bracket_changes,
            max_changes_per_interval: p.max_changes_per_interval,
            max_steps_per_target: p.max_steps_per_target,
            secant_steps: p.secant_steps,
            protocol: match p.mode {
                ProtocolMode::Reference => msg::Protocol::Reference,
                ProtocolMode::Newton => msg::Protocol::Newton,
            } as i32,
            newton_handoff: p.newton_handoff,
            newton_max_steps: self.newton.max_steps,
            newton_accept_floor_units: self.newton.accept_floor_units,
            neighbor_skin: self.neighbors.skin,
            moduli: Some(msg::ModuliSettings {
                dense_fallback_max: self.moduli.dense_fallback_max as u64,
                eigen_cutoff: self.moduli.eigen_cutoff,
                lu_residual_max: self.moduli.lu_residual_max,
            }),
            newton_backtracks: self.newton.backtracks,
            newton_converged_floor_units: self.newton.converged_floor_units,
            family_samples: p.family_samples,
            family_min_decades: p.family_min_decades,
        }
    }
}

/// The run parameters a header records. A header whose parameters do not
/// validate ([`ProtocolError::InvalidParams`]), or that lacks the FIRE
/// settings, names an unknown protocol or has a target ladder that does not
/// follow from its parameters ([`ProtocolError::Resume`]), is refused.
pub fn params_from_header(h: &msg::RunHeader) -> Result<RunParams, ProtocolError> {
    let f = h.fire.as_ref().ok_or(ResumeError::NoFireSettings)?;
    let mut p = RunParams::new(h.dim as usize, h.n as usize, h.alpha, h.seed);
    p.size_ratio = h.size_ratio;
    p.diameters = Some(h.diameters.clone());
    p.protocol = ProtocolParams {
        pressure_min: h.pressure_min,
        pressure_max: h.pressure_max,
        per_decade: h.per_decade,
        zeta: h.zeta,
        phi_initial: h.phi_initial,
        dphi_initial: h.dphi_initial,
        bracket_rel_width: h.bracket_rel_width,
        bracket_changes: h.bracket_changes,
        max_changes_per_interval: h.max_changes_per_interval,
        max_steps_per_target: h.max_steps_per_target,
        seed_pressure: if h.alpha > 2.0 {
            h.seed_pressure
        } else {
            ProtocolParams::for_alpha(h.alpha).seed_pressure
        },
        numeric_dgamma: h.numeric_dgamma,
        numeric_g: h.numeric_g,
        secant_steps: h.secant_steps,
        // Format 1.0 files have no protocol field: they were all reference runs.
        mode: match msg::Protocol::try_from(h.protocol) {
            Ok(msg::Protocol::Newton) => ProtocolMode::Newton,
            Ok(msg::Protocol::Reference | msg::Protocol::Unspecified) => ProtocolMode::Reference,
            Err(_) => {
                return Err(ResumeError::UnknownProtocol { code: h.protocol }.into());
            }
        },
        newton_handoff: if h.newton_handoff > 0.0 {
            h.newton_handoff
        } else {
            ProtocolParams::for_alpha(h.alpha).newton_handoff
        },
        // Format 1.4: older runs sampled no family, and their range reads
        // as the default (unused without samples).
        family_samples: h.family_samples,
        family_min_decades: if h.format.as_ref().is_some_and(|f| f.minor >= 4) {
            h.family_min_decades
        } else {
            ProtocolParams::for_alpha(h.alpha).family_min_decades
        },
    };
    // `jamrec study` ran `secant = true` as a Newton + secant hybrid before
    // it had a protocol key; validation refuses it below too, but a header
    // says so in its own words.
    if p.protocol.mode == ProtocolMode::Newton && p.protocol.secant_steps {
        return Err(ResumeError::SecantWithNewton.into());
    }
    // Format 1.1 added Newton's step cap and acceptance, 1.2 the rest.
    if h.newton_max_steps > 0 {
        p.newton.max_steps = h.newton_max_steps;
        p.newton.accept_floor_units = h.newton_accept_floor_units;
    }
    if h.newton_backtracks > 0 {
        p.newton.backtracks = h.newton_backtracks;
        p.newton.converged_floor_units = h.newton_converged_floor_units;
    }
    // The skin: format 1.2 records it, older formats in permille (0 in the
    // earliest files: the default, the only skin those builds used).
    p.neighbors = if h.neighbor_skin > 0.0 {
        NeighborParams {
            skin: h.neighbor_skin,
        }
    } else if f.neighbor_skin_permille > 0 {
        NeighborParams {
            skin: f64::from(f.neighbor_skin_permille) / 1000.0,
        }
    } else {
        NeighborParams::default()
    };
    if let Some(m) = &h.moduli {
        p.moduli = ModuliParams {
            dense_fallback_max: usize::try_from(m.dense_fallback_max).map_err(|_| {
                ResumeError::DenseFallbackTooLarge {
                    value: m.dense_fallback_max,
                }
            })?,
            eigen_cutoff: m.eigen_cutoff,
            lu_residual_max: m.lu_residual_max,
        };
    }
    p.fire = FireParams {
        dt_start: f.dt_start,
        dt_max: f.dt_max,
        dt_min: f.dt_min,
        n_min: f.n_min,
        f_inc: f.f_inc,
        f_dec: f.f_dec,
        alpha_start: f.alpha_start,
        f_alpha: f.f_alpha,
        force_tol_sq: f.force_tol_sq,
        unjammed_energy_per_particle: f.unjammed_energy_per_particle,
        max_iterations: f.max_iterations,
        stall_window: f.stall_window,
        floor_factor: f.floor_factor,
    };
    p.command_line = h.command_line.clone();
    // A recording made with --no-timings continues without timings.
    p.no_timings = h.wall_start_unix_ms == 0;
    p.validate()?;
    if p.protocol.targets() != h.pressure_targets {
        return Err(ResumeError::LadderMismatch.into());
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::elastic::NewtonParams;

    /// Parameters with every field away from its default, written out in
    /// full (a field added to any of these structs breaks this until it is
    /// set here, so the round trip below keeps covering every field).
    fn every_field_set() -> RunParams {
        RunParams {
            dim: 3,
            n: 64,
            alpha: 2.5,
            seed: 11,
            size_ratio: 1.3,
            diameters: Some(crate::space::bidisperse_diameters(64, 1.3)),
            protocol: ProtocolParams {
                pressure_min: 1e-9,
                pressure_max: 1e-3,
                per_decade: 4,
                zeta: 1e-6,
                phi_initial: 0.004,
                dphi_initial: 0.02,
                bracket_rel_width: 1e-3,
                bracket_changes: false,
                max_changes_per_interval: 17,
                max_steps_per_target: 1234,
                seed_pressure: 3e-7,
                numeric_dgamma: 2e-6,
                numeric_g: true,
                // Secant steps need the reference protocol (validation
                // refuses them with Newton's).
                secant_steps: true,
                mode: ProtocolMode::Reference,
                newton_handoff: 0.25,
                // Samples need the Newton protocol: the round trip of a
                // count is in `family_samples_survive_the_header`.
                family_samples: 0,
                family_min_decades: 0.3,
            },
            fire: FireParams {
                dt_start: 0.04,
                dt_max: 0.4,
                dt_min: 1e-4,
                n_min: 7,
                f_inc: 1.2,
                f_dec: 0.4,
                alpha_start: 0.2,
                f_alpha: 0.98,
                force_tol_sq: 1e-30,
                unjammed_energy_per_particle: 1e-21,
                max_iterations: 99_999,
                stall_window: 321,
                floor_factor: 8.0,
            },
            newton: NewtonParams {
                max_steps: 9,
                backtracks: 4,
                converged_floor_units: 2.0,
                accept_floor_units: 3.0,
            },
            neighbors: NeighborParams { skin: 0.25 },
            moduli: ModuliParams {
                dense_fallback_max: 500,
                eigen_cutoff: 1e-11,
                lu_residual_max: 1e-9,
            },
            no_timings: false,
            command_line: "jamrec run --dim 3 --n 64".into(),
        }
    }

    #[test]
    fn every_parameter_survives_the_header() {
        let p = every_field_set();
        p.validate().expect("valid");
        // Nothing equals its default, or the round trip would prove little.
        let d = RunParams::new(3, 64, 2.5, 11);
        assert_ne!(p.protocol, d.protocol);
        assert_ne!(p.fire, d.fire);
        assert_ne!(p.newton, d.newton);
        assert_ne!(p.neighbors, d.neighbors);
        assert_ne!(p.moduli, d.moduli);
        let back = params_from_header(&p.header(1_700_000_000_000)).expect("read back");
        assert_eq!(back, p);
        // Without timings, the header says so and the round trip keeps it.
        let quiet = RunParams {
            no_timings: true,
            ..p.clone()
        };
        assert_eq!(params_from_header(&quiet.header(0)).expect("read"), quiet);
        // The defaults of a plain run survive too (alpha 2: no seed pressure).
        let mut plain = RunParams::new(2, 32, 2.0, 1);
        plain.diameters = Some(plain.diameters());
        assert_eq!(params_from_header(&plain.header(5)).expect("read"), plain);
    }

    #[test]
    fn family_samples_survive_the_header_and_older_formats_read_none() {
        let mut p = RunParams::new(2, 32, 2.5, 3);
        p.diameters = Some(p.diameters());
        p.protocol.family_samples = 5;
        p.protocol.family_min_decades = 0.25;
        p.validate().expect("valid");
        let h = p.header(5);
        assert_eq!(params_from_header(&h).expect("read"), p);
        let mut old = h.clone();
        old.format = Some(msg::FormatVersion { major: 1, minor: 3 });
        (old.family_samples, old.family_min_decades) = (0, 0.0);
        let back = params_from_header(&old).expect("read");
        let d = ProtocolParams::for_alpha(2.5);
        assert_eq!(
            (
                back.protocol.family_samples,
                back.protocol.family_min_decades
            ),
            (0, d.family_min_decades)
        );
    }

    #[test]
    fn a_header_of_format_1_1_reads_the_settings_it_lacks_as_their_defaults() {
        let p = RunParams::new(2, 32, 2.0, 1);
        let mut h = p.header(5);
        h.format = Some(msg::FormatVersion { major: 1, minor: 1 });
        h.neighbor_skin = 0.0;
        h.moduli = None;
        h.newton_backtracks = 0;
        h.newton_converged_floor_units = 0.0;
        let back = params_from_header(&h).expect("read");
        assert_eq!(back.neighbors, NeighborParams::default());
        assert_eq!(back.moduli, ModuliParams::default());
        assert_eq!(back.newton, NewtonParams::default());
        // A 1.1 header with another skin (in permille) keeps it.
        h.fire.as_mut().expect("fire").neighbor_skin_permille = 400;
        assert_eq!(params_from_header(&h).expect("read").neighbors.skin, 0.4);
    }

    #[test]
    fn a_newton_header_with_secant_steps_is_refused() {
        // What `jamrec study` wrote for `secant = true` before the protocol key.
        let mut h = RunParams::new(2, 32, 2.0, 1).header(5);
        assert_eq!(h.protocol, msg::Protocol::Newton as i32);
        h.secant_steps = true;
        let e = params_from_header(&h).expect_err("refused");
        assert!(
            matches!(e, ProtocolError::Resume(ResumeError::SecantWithNewton)),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .starts_with("cannot resume: the header records protocol NEWTON with secant_steps")
        );
        // A reference header with secant steps is the secant protocol: read.
        h.protocol = msg::Protocol::Reference as i32;
        let p = params_from_header(&h).expect("read");
        assert!(p.protocol.secant_steps && p.protocol.mode == ProtocolMode::Reference);
        // And so is a format 1.0 header, which has no protocol field.
        h.protocol = msg::Protocol::Unspecified as i32;
        assert_eq!(params_from_header(&h).expect("read"), p);
    }

    #[test]
    fn an_unknown_protocol_is_refused() {
        let mut h = RunParams::new(2, 32, 2.0, 1).header(5);
        h.protocol = 99;
        let e = params_from_header(&h).expect_err("refused");
        assert!(
            matches!(
                e,
                ProtocolError::Resume(ResumeError::UnknownProtocol { code: 99 })
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "cannot resume: unknown protocol 99 in the header"
        );
    }
}
