//! Conversions from simulation states to the typed messages of `schemas/`.

use super::RelaxedState;
use crate::elastic::{ModuliResult, NewtonStatus, SoftSpots, SolverKind};
use crate::minimize::MinimizerStatus;
use crate::msg;
use crate::space::{Packing, Vector};

/// Protobuf value of a minimizer status.
pub fn status_code(s: MinimizerStatus) -> i32 {
    match s {
        MinimizerStatus::Converged => msg::MinimizerStatus::Converged as i32,
        MinimizerStatus::Unjammed => msg::MinimizerStatus::Unjammed as i32,
        MinimizerStatus::IterationCap => msg::MinimizerStatus::IterationCap as i32,
        MinimizerStatus::PrecisionFloor => msg::MinimizerStatus::PrecisionFloor as i32,
        MinimizerStatus::Newton => msg::MinimizerStatus::Newton as i32,
        MinimizerStatus::Handoff => msg::MinimizerStatus::Handoff as i32,
        MinimizerStatus::NewtonFailed => msg::MinimizerStatus::NewtonFailed as i32,
    }
}

/// Protobuf value of how a Newton solve ended (`None`: not tried).
pub fn newton_code(s: Option<NewtonStatus>) -> i32 {
    (match s {
        None => msg::NewtonOutcome::NotTried,
        Some(NewtonStatus::Converged) => msg::NewtonOutcome::Converged,
        Some(NewtonStatus::Stalled) => msg::NewtonOutcome::Stalled,
        Some(NewtonStatus::NotPositiveDefinite) => msg::NewtonOutcome::NotPositiveDefinite,
        Some(NewtonStatus::NetworkChanged) => msg::NewtonOutcome::NetworkChanged,
        Some(NewtonStatus::NoBackbone) => msg::NewtonOutcome::NoBackbone,
        Some(NewtonStatus::StepCap) => msg::NewtonOutcome::StepCap,
        Some(NewtonStatus::RattlerPressing) => msg::NewtonOutcome::RattlerPressing,
    }) as i32
}

/// Force balance, in units of its rounding floor, within which a recorded
/// state counts as converged (issue 18: "Newton-converged within 4
/// floors"), whichever minimizer reached it.
pub const CONVERGED_FLOOR_UNITS: f64 = 4.0;

/// Whether a recorded state is force balanced on the physical scale: the
/// largest net force on a non-rattler within [`CONVERGED_FLOOR_UNITS`] of its
/// rounding floor (measured on the state itself, not taken from the
/// minimizer's status), or unjammed. A state without a backbone has no net
/// force to balance and counts as converged. An iteration-capped FIRE state
/// never does, nor a state in which a rattler presses on a neighbour
/// ([`crate::energy::Observables::rattler_pressing`]: the rattler rule
/// dropped forces it still carries).
#[must_use]
pub fn is_converged<const D: usize>(t: &RelaxedState<D>) -> bool {
    match t.report.status {
        MinimizerStatus::Unjammed => true,
        MinimizerStatus::IterationCap => false,
        _ if t.obs.rattler_pressing() => false,
        // NaN ratios (no backbone) are not above the floor.
        _ => {
            t.balance
                .max_force_ratio
                .partial_cmp(&(CONVERGED_FLOOR_UNITS * t.balance.floor_ratio))
                != Some(std::cmp::Ordering::Greater)
        }
    }
}

/// Where a compression step belongs and what it aimed at.
#[derive(Clone, Copy, Debug)]
pub struct StepLabel {
    /// Step clock value.
    pub step: u64,
    /// Phase.
    pub phase: msg::Phase,
    /// Target (or change) index.
    pub target_index: u32,
    /// Target pressure.
    pub pressure_target: f64,
    /// Step in phi from the state it started from.
    pub dphi: f64,
    /// How it compares with the target.
    pub outcome: msg::StepOutcome,
}

/// The `CompressionStep` message of one relaxed trial.
#[must_use]
pub fn step_message<const D: usize>(t: &RelaxedState<D>, l: StepLabel) -> msg::CompressionStep {
    msg::CompressionStep {
        step: l.step,
        phase: l.phase as i32,
        target_index: l.target_index,
        pressure_target: l.pressure_target,
        phi: t.phi(),
        dphi: l.dphi,
        pressure: t.pressure(),
        energy: t.obs.energy,
        outcome: l.outcome as i32,
        minimizer_status: status_code(t.report.status),
        fire_iterations: t.report.iterations,
        mean_force_sq: t.report.mean_force_sq,
        n_contacts_all: t.obs.contacts.len() as u32,
        box_len: t.packing.sim_box.box_len,
        newton_steps: t.newton_steps,
        factorizations: t.factorizations,
        max_force_ratio: t.balance.max_force_ratio,
        force_evaluations: t.force_evaluations,
        newton_outcome: newton_code(t.newton),
        fire_iteration_cap: t.fire_capped,
    }
}

/// The packing a `PackingState` records (the inverse of [`packing_state`]'s
/// positions, diameters and box). The caller checks `s.dim == D`.
#[must_use]
pub fn packing_from_state<const D: usize>(s: &msg::PackingState) -> Packing<D> {
    Packing {
        positions: s
            .positions
            .chunks(D)
            .map(Vector::<D>::from_column_slice)
            .collect(),
        diameters: s.diameters.clone(),
        sim_box: crate::space::SimBox {
            box_len: s.box_len,
            strain: s.strain,
        },
    }
}

/// `x`, or 0 when it is not finite: the soft-spot fields record "not
/// computed" (no factorizable Hessian) and "none" (no gap, no predicted
/// event) as 0, since JSON has no NaN or infinity and the JSON Lines copy
/// must equal the MCAP messages.
fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

/// Flattened row-major `d x d` tensor.
fn flat_tensor<const D: usize>(m: &nalgebra::SMatrix<f64, D, D>) -> Vec<f64> {
    (0..D * D).map(|k| m[(k / D, k % D)]).collect()
}

/// Flattened per-particle vectors.
pub fn flat<const D: usize>(v: &[Vector<D>]) -> Vec<f64> {
    v.iter()
        .flat_map(|x| x.iter().copied().collect::<Vec<_>>())
        .collect()
}

/// Labels of a state inside the run.
#[derive(Clone, Copy, Debug)]
pub struct StateLabel {
    /// Accepted-state counter (for bracket ends: the ladder state below).
    pub state_index: u64,
    /// Step clock at acceptance.
    pub step: u64,
    /// Protocol phase.
    pub phase: msg::Phase,
    /// Target index.
    pub target_index: u32,
    /// Target pressure.
    pub pressure_target: f64,
}

/// The `PackingState` message of an accepted state. Positions are stored as
/// simulated (not wrapped), so a state read back restarts the trajectory
/// exactly; wrap them with the Lees-Edwards rule for display.
pub fn packing_state<const D: usize>(
    t: &RelaxedState<D>,
    label: StateLabel,
    soft: &SoftSpots,
) -> msg::PackingState {
    let net = t.network();
    msg::PackingState {
        state_index: label.state_index,
        step: label.step,
        phase: label.phase as i32,
        target_index: label.target_index,
        pressure_target: label.pressure_target,
        pressure: t.pressure(),
        phi: t.phi(),
        box_len: t.packing.sim_box.box_len,
        strain: t.packing.sim_box.strain,
        dim: D as u32,
        positions: flat(&t.packing.positions),
        diameters: t.packing.diameters.clone(),
        energy: t.obs.energy,
        stress: flat_tensor(&t.obs.stress),
        shear_stress: t.obs.shear_stress,
        n_nonrattlers: t.obs.n_nonrattlers as u32,
        n_contacts: t.obs.n_contacts as u32,
        n_contacts_isostatic: t.obs.n_isostatic as u32,
        excess_contacts: t.obs.excess_contacts() as i32,
        contact_i: net.iter().map(|p| p.0).collect(),
        contact_j: net.iter().map(|p| p.1).collect(),
        rattlers: t.obs.rattler_indices(),
        mean_force_sq: t.report.mean_force_sq,
        minimizer_status: status_code(t.report.status),
        window_missed: false,
        targets_skipped: 0,
        max_force_ratio: t.balance.max_force_ratio,
        force_floor_ratio: t.balance.floor_ratio,
        mean_contact_force: t.balance.mean_contact_force,
        lambda_min: finite_or_zero(soft.lambda_min),
        lambda_max: finite_or_zero(soft.lambda_max),
        smallest_gap: finite_or_zero(soft.smallest_gap.0),
        gap_i: soft.smallest_gap.1,
        gap_j: soft.smallest_gap.2,
        smallest_contact_force: finite_or_zero(soft.weakest_contact.0),
        weakest_i: soft.weakest_contact.1,
        weakest_j: soft.weakest_contact.2,
        next_event_dlnphi: finite_or_zero(soft.next_event.0),
        next_event_i: soft.next_event.1,
        next_event_j: soft.next_event.2,
        next_event_pressure: finite_or_zero(soft.next_event.3),
        newton_outcome: newton_code(t.newton),
        converged: is_converged(t),
        rattler_overlap: t.obs.rattler_overlap_ulps(),
    }
}

/// The `Moduli` message.
pub fn moduli<const D: usize>(
    t: &RelaxedState<D>,
    m: &ModuliResult,
    g_numeric: Option<(f64, bool)>,
    label: StateLabel,
    dgamma: f64,
) -> msg::Moduli {
    let solver = match m.solver {
        SolverKind::Cholesky => msg::Solver::SparseCholesky,
        SolverKind::Lu => msg::Solver::SparseLu,
        SolverKind::DenseEigen => msg::Solver::DenseEigen,
        SolverKind::None => msg::Solver::None,
    };
    msg::Moduli {
        state_index: label.state_index,
        phase: label.phase as i32,
        pressure: t.pressure(),
        g: m.g,
        g_affine: m.g_affine,
        g_nonaffine: m.g_nonaffine,
        g_numeric: g_numeric.map(|g| g.0),
        g_numeric_reliable: g_numeric.is_some_and(|g| g.1),
        bulk: m.bulk,
        bulk_affine: m.bulk_affine,
        bulk_nonaffine: m.bulk_nonaffine,
        solver: solver as i32,
        solver_note: m.solver_note.clone(),
        stress: flat_tensor(&t.obs.stress),
        shear_stress: t.obs.shear_stress,
        numeric_dgamma: if g_numeric.is_some() { dgamma } else { 0.0 },
        n_contacts: t.obs.n_contacts as u32,
        excess_contacts: t.obs.excess_contacts() as i32,
        // Set by the caller, which knows what was shared.
        factorizations: 0,
    }
}

/// Displacements `b - a` (minimum image in `b`'s box) and the same with the
/// affine compression from `a`'s box to `b`'s removed.
pub fn displacements<const D: usize>(
    a: &Packing<D>,
    b: &Packing<D>,
) -> (Vec<Vector<D>>, Vec<Vector<D>>) {
    let scale = b.sim_box.box_len / a.sim_box.box_len;
    let total: Vec<Vector<D>> = a
        .positions
        .iter()
        .zip(&b.positions)
        .map(|(xa, xb)| b.sim_box.min_image(xb - xa))
        .collect();
    let nonaffine = a
        .positions
        .iter()
        .zip(&b.positions)
        .map(|(xa, xb)| b.sim_box.min_image(xb - xa * scale))
        .collect();
    (total, nonaffine)
}

/// Largest norm.
pub fn max_norm<const D: usize>(v: &[Vector<D>]) -> f64 {
    v.iter().map(|x| x.norm()).fold(0.0, f64::max)
}

/// Largest norm over the particles that are rattlers in neither mask (a
/// rattler's displacement says nothing about the backbone's continuity).
pub fn max_norm_backbone<const D: usize>(v: &[Vector<D>], a: &[bool], b: &[bool]) -> f64 {
    v.iter()
        .zip(a.iter().zip(b))
        .filter(|(_, (ra, rb))| !**ra && !**rb)
        .map(|(x, _)| x.norm())
        .fold(0.0, f64::max)
}

/// The `DisplacementField` message from state `a` to state `b`.
pub fn displacement_field<const D: usize>(
    a: &Packing<D>,
    b: &Packing<D>,
    from: u64,
    to: u64,
) -> msg::DisplacementField {
    let (total, nonaffine) = displacements(a, b);
    let rms =
        (total.iter().map(|x| x.norm_squared()).sum::<f64>() / total.len().max(1) as f64).sqrt();
    msg::DisplacementField {
        state_index: to,
        from_state_index: from,
        dim: D as u32,
        max_displacement: max_norm(&total),
        rms_displacement: rms,
        max_nonaffine_displacement: max_norm(&nonaffine),
        displacement: flat(&total),
        nonaffine_displacement: flat(&nonaffine),
    }
}
