//! Test-only sample messages: every field set to a non-default value, with
//! awkward doubles where a lossy encoding would show.

use crate::msg::{
    CompressionStep, ContactChange, DisplacementField, FireSettings, MinimizerStatus, Moduli,
    PackingState, Phase, Protocol, RunEnd, RunHeader, RunStatus, Solver, StepOutcome,
    format_version,
};

use super::Message;

/// Doubles whose decimal forms are easy to get wrong.
pub(crate) const AWKWARD: [f64; 9] = [
    0.1 + 0.2,
    1e-300,
    5e-324,
    -0.0,
    1.000_000_000_000_000_2,
    f64::MAX,
    -f64::MIN_POSITIVE,
    std::f64::consts::PI,
    1.0 / 3.0,
];

/// A bracket-end state; `k` shifts every value so two states differ.
pub(crate) fn state(k: u32) -> PackingState {
    let kf = f64::from(k);
    PackingState {
        state_index: 3 + u64::from(k),
        step: 1_234 + u64::from(k),
        phase: Phase::Ladder as i32,
        target_index: 2 + k,
        pressure_target: 1e-4 + kf,
        pressure: 1.000_3e-4 + kf,
        phi: 0.841_234_567_890_123_4 + kf,
        box_len: 12.345_678_901_234_567 + kf,
        strain: 1e-300 + kf,
        dim: 2,
        positions: AWKWARD.to_vec(),
        diameters: vec![1.0, 1.4, 1.0 / 3.0, 0.1 + 0.2],
        energy: 2.5e-9 + kf,
        stress: vec![1e-4, -2e-7, -2e-7, 1.1e-4],
        shear_stress: 2e-7 + kf,
        n_nonrattlers: 15 + k,
        n_contacts: 30 + k,
        n_contacts_isostatic: 29 + k,
        excess_contacts: -1 - i32::try_from(k).unwrap_or(0),
        contact_i: vec![0, 0, 1, k],
        contact_j: vec![1, 5, 2, 9],
        rattlers: vec![4, 11],
        mean_force_sq: 5e-324 + kf,
        minimizer_status: MinimizerStatus::Converged as i32,
        window_missed: true,
        targets_skipped: 2 + k,
        ..Default::default()
    }
}

/// Moduli of a state; `k` shifts every value.
pub(crate) fn moduli(k: u32) -> Moduli {
    let kf = f64::from(k);
    Moduli {
        state_index: 3 + u64::from(k),
        phase: Phase::Bracket as i32,
        pressure: 1.000_3e-4 + kf,
        g: 0.012_5 + kf,
        g_affine: 0.3 + kf,
        g_nonaffine: 0.287_5 + kf,
        g_numeric: Some(0.1 + 0.2 + kf),
        bulk: 0.45 + kf,
        bulk_affine: 0.5 + kf,
        bulk_nonaffine: 0.05 + kf,
        solver: Solver::SparseLu as i32,
        solver_note: format!("cholesky failed at pivot {k}: not positive definite"),
        stress: vec![1e-4, 2e-7, 2e-7, 1e-4 + kf],
        shear_stress: -2e-7 - kf,
        numeric_dgamma: 1e-7,
        n_contacts: 30 + k,
        excess_contacts: 1 + i32::try_from(k).unwrap_or(0),
        ..Default::default()
    }
}

/// One message of every type, in the order a run emits them.
pub(crate) fn all() -> Vec<Message> {
    let header = RunHeader {
        format: Some(format_version()),
        crate_version: "0.1.0".into(),
        run_id: "d2-n16-a2.5-s42".into(),
        dim: 2,
        n: 16,
        alpha: 2.5,
        seed: u64::MAX - 7,
        pressure_min: 1e-6,
        pressure_max: 1e-2,
        per_decade: 4,
        zeta: 0.01,
        numeric_g: true,
        size_ratio: 1.4,
        phi_initial: 0.7,
        dphi_initial: 1e-3,
        fire: Some(FireSettings {
            dt_start: 0.01,
            dt_max: 0.1,
            n_min: 5,
            f_inc: 1.1,
            f_dec: 0.5,
            alpha_start: 0.1,
            f_alpha: 0.99,
            force_tol_sq: 1e-28,
            unjammed_energy_per_particle: 1e-20,
            max_iterations: 10_000_000,
            neighbor_skin_permille: 300,
            stall_window: 500,
            floor_factor: 16.0,
            dt_min: 0.001,
        }),
        bracket_rel_width: 1e-3,
        numeric_dgamma: 1e-7,
        pressure_targets: vec![1e-6, 1.778_279_410_038_923e-6, 3.162_277_660_168_379_5e-6],
        diameters: vec![1.0, 1.4, 1.0, 1.4],
        command_line: "jamrec run --dim 2 -n 16 --alpha 2.5 --seed 42 \"quoted\" ünï".into(),
        wall_start_unix_ms: 1_700_000_000_123,
        seed_alpha: 2.0,
        seed_pressure: 1e-7,
        bracket_changes: true,
        max_changes_per_interval: 64,
        max_steps_per_target: 20_000,
        secant_steps: true,
        // Secant steps are a variant of the reference protocol (a NEWTON
        // header with them is refused on resume).
        protocol: Protocol::Reference as i32,
        neighbor_skin: 0.25,
        moduli: Some(crate::msg::ModuliSettings {
            dense_fallback_max: 1234,
            eigen_cutoff: 1e-11,
            lu_residual_max: 1e-9,
        }),
        newton_backtracks: 5,
        newton_converged_floor_units: 2.0,
        ..Default::default()
    };
    let step = CompressionStep {
        step: 17,
        phase: Phase::Seed as i32,
        target_index: 1,
        pressure_target: 1e-6,
        phi: 0.1 + 0.2,
        dphi: -1e-300,
        pressure: f64::from_bits(1e-6f64.to_bits() - 1),
        energy: 5e-324,
        outcome: StepOutcome::Overshoot as i32,
        minimizer_status: MinimizerStatus::IterationCap as i32,
        fire_iterations: 123_456_789,
        mean_force_sq: 1.000_000_000_000_000_2,
        n_contacts_all: 31,
        box_len: 4.123_456_789_012_345,
        ..Default::default()
    };
    let displacement = DisplacementField {
        state_index: 4,
        from_state_index: 3,
        dim: 2,
        displacement: AWKWARD.to_vec(),
        max_displacement: 0.1 + 0.2,
        rms_displacement: 1e-300,
        nonaffine_displacement: AWKWARD.iter().map(|x| -x).collect(),
        max_nonaffine_displacement: 5e-324,
    };
    let change = ContactChange {
        change_index: 2,
        from_state_index: 3,
        to_state_index: 4,
        lower: Some(state(0)),
        upper: Some(state(1)),
        lower_moduli: Some(moduli(0)),
        upper_moduli: Some(moduli(1)),
        added_i: vec![3],
        added_j: vec![7],
        removed_i: vec![1, 2],
        removed_j: vec![5, 8],
        rattlers_entered: vec![9],
        rattlers_left: vec![4],
        relative_width: 9.5e-4,
        bisection_steps: 11,
        displacement: AWKWARD.to_vec(),
        max_displacement: 1e-3,
        max_nonaffine_displacement: 9e-4,
        history_rel_width: vec![0.5, 0.25, 0.125],
        history_max_displacement: vec![0.1, 0.01, 1e-3],
        history_phi_jump: vec![0.1 + 0.2, 5e-324, -0.0],
        ..Default::default()
    };
    let end = RunEnd {
        status: RunStatus::CompletedWithWarnings as i32,
        message: "1 minimization hit the iteration cap".into(),
        n_steps: 1_000,
        n_states: 17,
        n_changes: 3,
        n_minimizations: 1_050,
        fire_iterations: 9_876_543_210,
        n_iteration_caps: 1,
        n_solver_fallbacks: 2,
        wall_secs: 12.5,
        wall_secs_minimize: 10.25,
        wall_secs_moduli: 1.125,
        wall_secs_brackets: 0.1 + 0.2,
        ..Default::default()
    };
    vec![
        header.into(),
        step.into(),
        state(0).into(),
        displacement.into(),
        moduli(0).into(),
        change.into(),
        end.into(),
    ]
}

/// `true` when `a` and `b` are the same messages down to every bit of every
/// double: equal values and identical shortest-round-trip JSON text (which
/// tells `-0.0` from `0.0`).
pub(crate) fn bit_identical(a: &[Message], b: &[Message]) -> bool {
    let text = |m: &[Message]| serde_json::to_string(m).unwrap_or_default();
    a == b && text(a) == text(b) && !text(a).is_empty()
}
