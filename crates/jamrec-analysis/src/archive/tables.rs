//! The seven tables of the archive, built from the recordings of one
//! partition `(dim, n, alpha_milli)`: `runs` (one row per recording),
//! `changes` (classified), `families` (with their fits) and `fits` (the
//! p-norm fit of the ensemble mean of G, one row or none), from the runs'
//! analyses; `steps`, `states` and `moduli` (one row per message; states
//! and moduli of the ladder only), from the rows of a few recordings at a
//! time ([`Streamed`]), so no partition is ever held in memory whole.

use super::ArchiveError;
use super::table::Table;
use super::{ArchiveInput, RecordingRows};
use crate::msg;
use crate::{FittedFamily, GroupKey, KindRule, analyze_group};

/// Every table's name, in the order its files are listed.
pub(super) const TABLES: [&str; 7] = [
    "runs", "steps", "moduli", "changes", "families", "fits", "states",
];

/// The tables of the partition `key` built from the analyses, named.
pub(super) fn analysis_tables(
    members: &[&ArchiveInput<'_>],
    key: GroupKey,
) -> Vec<(&'static str, Table)> {
    vec![
        ("runs", runs_table(members)),
        ("changes", changes_table(members)),
        ("families", families_table(members)),
        ("fits", fits_table(members, key)),
    ]
}

/// The tables built from recordings' rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Streamed {
    /// `steps`.
    Steps,
    /// `moduli`.
    Moduli,
    /// `states`.
    States,
}

impl Streamed {
    /// All of them.
    pub(super) const ALL: [Self; 3] = [Self::Steps, Self::Moduli, Self::States];

    /// The table's name.
    pub(super) fn name(self) -> &'static str {
        match self {
            Self::Steps => "steps",
            Self::Moduli => "moduli",
            Self::States => "states",
        }
    }

    /// Its number of rows in one recording.
    pub(super) fn rows(self, r: &RecordingRows) -> usize {
        match self {
            Self::Steps => r.steps.len(),
            Self::Moduli => r.moduli.len(),
            Self::States => r.states.len(),
        }
    }

    /// The table of `runs` (run id, rows) in dimension `d`.
    pub(super) fn table(
        self,
        runs: &[(&str, RecordingRows)],
        d: i32,
    ) -> Result<Table, ArchiveError> {
        Ok(match self {
            Self::Steps => steps_table(runs),
            Self::Moduli => moduli_table(runs),
            Self::States => states_table(runs, d)?,
        })
    }
}

/// The run id of every row and the rows, from `(run id, rows)` parts.
fn run_ids<'a, T: 'a>(
    parts: impl IntoIterator<Item = (&'a str, &'a [T])>,
) -> (Vec<String>, Vec<&'a T>) {
    let mut ids = Vec::new();
    let mut rows = Vec::new();
    for (id, v) in parts {
        ids.extend(std::iter::repeat_n(id.to_string(), v.len()));
        rows.extend(v);
    }
    (ids, rows)
}

fn runs_table(members: &[&ArchiveInput<'_>]) -> Table {
    let mut t = Table::default();
    let h: Vec<&msg::RunHeader> = members
        .iter()
        .map(|m| &m.analysis.trajectory.header)
        .collect();
    t.str("run_id", h.iter().map(|h| h.run_id.clone()).collect());
    t.str(
        "path",
        members
            .iter()
            .map(|m| m.path.display().to_string())
            .collect(),
    );
    t.bool("complete", members.iter().map(|m| m.complete).collect());
    t.f64("alpha", h.iter().map(|h| h.alpha).collect());
    t.u64("seed", h.iter().map(|h| h.seed).collect());
    t.f64("pressure_min", h.iter().map(|h| h.pressure_min).collect());
    t.f64("pressure_max", h.iter().map(|h| h.pressure_max).collect());
    t.u32("per_decade", h.iter().map(|h| h.per_decade).collect());
    t.f64("zeta", h.iter().map(|h| h.zeta).collect());
    t.str(
        "crate_version",
        h.iter().map(|h| h.crate_version.clone()).collect(),
    );
    t.u64(
        "n_states",
        members
            .iter()
            .map(|m| m.analysis.trajectory.states.len() as u64)
            .collect(),
    );
    t.u64(
        "n_changes",
        members
            .iter()
            .map(|m| m.analysis.changes.len() as u64)
            .collect(),
    );
    t.u64(
        "n_families",
        members
            .iter()
            .map(|m| m.analysis.families.len() as u64)
            .collect(),
    );
    t.opt_f64(
        "p_minus",
        members.iter().map(|m| m.analysis.p_minus).collect(),
    );
    t
}

fn steps_table(runs: &[(&str, RecordingRows)]) -> Table {
    let (ids, steps) = run_ids(runs.iter().map(|(id, r)| (*id, r.steps.as_slice())));
    let mut t = Table::default();
    t.str("run_id", ids);
    t.u64("step", steps.iter().map(|s| s.step).collect());
    t.i32("phase", steps.iter().map(|s| s.phase).collect());
    t.u32(
        "target_index",
        steps.iter().map(|s| s.target_index).collect(),
    );
    t.f64(
        "pressure_target",
        steps.iter().map(|s| s.pressure_target).collect(),
    );
    t.f64("phi", steps.iter().map(|s| s.phi).collect());
    t.f64("dphi", steps.iter().map(|s| s.dphi).collect());
    t.f64("pressure", steps.iter().map(|s| s.pressure).collect());
    t.f64("energy", steps.iter().map(|s| s.energy).collect());
    t.i32("outcome", steps.iter().map(|s| s.outcome).collect());
    t.i32(
        "minimizer_status",
        steps.iter().map(|s| s.minimizer_status).collect(),
    );
    t.u64(
        "fire_iterations",
        steps.iter().map(|s| s.fire_iterations).collect(),
    );
    t.f64(
        "mean_force_sq",
        steps.iter().map(|s| s.mean_force_sq).collect(),
    );
    t
}

fn states_table(runs: &[(&str, RecordingRows)], d: i32) -> Result<Table, ArchiveError> {
    let (ids, states) = run_ids(runs.iter().map(|(id, r)| (*id, r.states.as_slice())));
    let mut t = Table::default();
    t.str("run_id", ids);
    t.u64(
        "state_index",
        states.iter().map(|s| s.state_index).collect(),
    );
    t.f64(
        "pressure_target",
        states.iter().map(|s| s.pressure_target).collect(),
    );
    t.f64("pressure", states.iter().map(|s| s.pressure).collect());
    t.f64("phi", states.iter().map(|s| s.phi).collect());
    t.f64("box_len", states.iter().map(|s| s.box_len).collect());
    t.f64("energy", states.iter().map(|s| s.energy).collect());
    t.u32("n_contacts", states.iter().map(|s| s.n_contacts).collect());
    t.i32(
        "excess_contacts",
        states.iter().map(|s| s.excess_contacts).collect(),
    );
    t.u32(
        "n_rattlers",
        states.iter().map(|s| s.rattlers.len() as u32).collect(),
    );
    t.bool(
        "window_missed",
        states.iter().map(|s| s.window_missed).collect(),
    );
    t.fixed(
        "states",
        "stress",
        states.iter().flat_map(|s| s.stress.clone()).collect(),
        d * d,
    )?;
    t.vectors(
        "states",
        "positions",
        states.iter().map(|s| s.positions.clone()).collect(),
        d,
    )?;
    Ok(t)
}

fn moduli_table(runs: &[(&str, RecordingRows)]) -> Table {
    let (ids, rows) = run_ids(runs.iter().map(|(id, r)| (*id, r.moduli.as_slice())));
    let mut t = Table::default();
    t.str("run_id", ids);
    t.u64("state_index", rows.iter().map(|s| s.state_index).collect());
    t.f64("pressure", rows.iter().map(|s| s.pressure).collect());
    t.f64("g", rows.iter().map(|s| s.g).collect());
    t.f64("g_affine", rows.iter().map(|s| s.g_affine).collect());
    t.f64("g_nonaffine", rows.iter().map(|s| s.g_nonaffine).collect());
    t.opt_f64("g_numeric", rows.iter().map(|s| s.g_numeric).collect());
    t.f64("bulk", rows.iter().map(|s| s.bulk).collect());
    t.i32("solver", rows.iter().map(|s| s.solver).collect());
    t.i32(
        "excess_contacts",
        rows.iter().map(|s| s.excess_contacts).collect(),
    );
    t
}

fn changes_table(members: &[&ArchiveInput<'_>]) -> Table {
    let (ids, rows) = run_ids(members.iter().map(|m| {
        (
            m.analysis.trajectory.header.run_id.as_str(),
            m.analysis.changes.as_slice(),
        )
    }));
    let mut t = Table::default();
    t.str("run_id", ids);
    t.u64(
        "change_index",
        rows.iter().map(|c| c.change_index).collect(),
    );
    t.u64("from_state", rows.iter().map(|c| c.from_state).collect());
    t.u64("to_state", rows.iter().map(|c| c.to_state).collect());
    t.str(
        "kind",
        rows.iter().map(|c| c.kind.name().to_string()).collect(),
    );
    t.str(
        "rule",
        rows.iter()
            .map(|c| {
                match c.rule {
                    KindRule::Rounding => "rounding",
                    KindRule::Width => "width",
                    KindRule::Unresolved => "unresolved",
                    KindRule::Slope => "slope",
                    KindRule::Unjammed => "unjammed",
                }
                .to_string()
            })
            .collect(),
    );
    t.str(
        "protocol_label",
        rows.iter()
            .map(|c| c.protocol_label.name().to_string())
            .collect(),
    );
    t.f64(
        "pressure_lower",
        rows.iter().map(|c| c.pressure_lower).collect(),
    );
    t.f64(
        "pressure_upper",
        rows.iter().map(|c| c.pressure_upper).collect(),
    );
    t.f64(
        "relative_width",
        rows.iter().map(|c| c.relative_width).collect(),
    );
    t.u32("added", rows.iter().map(|c| c.added as u32).collect());
    t.u32("removed", rows.iter().map(|c| c.removed as u32).collect());
    t.f64(
        "max_displacement",
        rows.iter().map(|c| c.max_displacement).collect(),
    );
    t.f64("slope", rows.iter().map(|c| c.slope).collect());
    t.f64("phi_width", rows.iter().map(|c| c.phi_width).collect());
    t.f64(
        "continuity_pressure",
        rows.iter().map(|c| c.continuity_pressure).collect(),
    );
    t.f64(
        "continuity_positions",
        rows.iter().map(|c| c.continuity_positions).collect(),
    );
    t.f64(
        "continuity_velocity",
        rows.iter().map(|c| c.continuity_velocity).collect(),
    );
    t.bool(
        "interval_truncated",
        rows.iter().map(|c| c.interval_truncated).collect(),
    );
    t.f64("delta_g", rows.iter().map(|c| c.delta_g).collect());
    t.f64(
        "delta_g_lower_end",
        rows.iter().map(|c| c.delta_g_lower_end).collect(),
    );
    t.f64("g_before", rows.iter().map(|c| c.g_before).collect());
    t.f64("g_after", rows.iter().map(|c| c.g_after).collect());
    t.bool(
        "delta_g_at_pressure_max",
        rows.iter().map(|c| c.delta_g_at_pressure_max).collect(),
    );
    t.bool(
        "delta_g_at_landing",
        rows.iter().map(|c| c.delta_g_at_landing).collect(),
    );
    t.bool(
        "unvisited_above",
        rows.iter().map(|c| c.unvisited_above).collect(),
    );
    t.bool(
        "delta_g_carried",
        rows.iter().map(|c| c.delta_g_carried).collect(),
    );
    t.u64(
        "delta_g_from",
        rows.iter().map(|c| c.delta_g_from).collect(),
    );
    t.bool(
        "lower_past_pressure_max",
        rows.iter().map(|c| c.lower_past_pressure_max).collect(),
    );
    t.f64(
        "fold_distance",
        rows.iter().map(|c| c.fold_distance).collect(),
    );
    t.bool(
        "lower_marginal",
        rows.iter().map(|c| c.lower_marginal).collect(),
    );
    t.str("cause", rows.iter().map(|c| c.cause.to_string()).collect());
    t.i32(
        "excess_before",
        rows.iter().map(|c| c.excess_before).collect(),
    );
    t.i32(
        "excess_after",
        rows.iter().map(|c| c.excess_after).collect(),
    );
    t
}

/// One optional number of a fitted family.
type FamilyValue = fn(&FittedFamily) -> Option<f64>;

fn families_table(members: &[&ArchiveInput<'_>]) -> Table {
    let fits: Vec<(&str, &FittedFamily)> = members
        .iter()
        .flat_map(|m| {
            let id = m.analysis.trajectory.header.run_id.as_str();
            m.analysis.fits.iter().map(move |f| (id, f))
        })
        .collect();
    let fin = |x: f64| x.is_finite().then_some(x);
    let col = |get: FamilyValue| -> Vec<Option<f64>> {
        fits.iter().map(|(_, f)| get(f).and_then(fin)).collect()
    };
    let mut t = Table::default();
    t.str(
        "run_id",
        fits.iter().map(|(id, _)| (*id).to_owned()).collect(),
    );
    t.u32(
        "family",
        fits.iter().map(|(_, f)| f.number as u32).collect(),
    );
    // Members: `states` ladder states, `change_ends` change ends (the
    // upper end of change `opened_by`, the lower end of `closed_by`) and
    // `samples` states sampled inside; `fitted` of them have finite P > 0
    // and moduli, and are fitted (`fold_left_out` more are left out near
    // the family's fold).
    t.u32(
        "states",
        fits.iter().map(|(_, f)| f.states as u32).collect(),
    );
    t.u32(
        "change_ends",
        fits.iter().map(|(_, f)| f.change_ends as u32).collect(),
    );
    t.u32(
        "samples",
        fits.iter().map(|(_, f)| f.samples as u32).collect(),
    );
    t.u32(
        "fitted",
        fits.iter().map(|(_, f)| f.fitted as u32).collect(),
    );
    // States the fold rule left out of the fit (crate::FOLD_LAMBDA_FRACTION).
    t.u32(
        "fold_left_out",
        fits.iter().map(|(_, f)| f.fold.left_out as u32).collect(),
    );
    t.opt_u64("opened_by", fits.iter().map(|(_, f)| f.opened_by).collect());
    t.opt_u64("closed_by", fits.iter().map(|(_, f)| f.closed_by).collect());
    t.u32(
        "n_contacts",
        fits.iter().map(|(_, f)| f.n_contacts).collect(),
    );
    t.i32(
        "excess_contacts",
        fits.iter().map(|(_, f)| f.excess_contacts).collect(),
    );
    // In name order, as the columns of this table always were.
    let columns: [(&str, FamilyValue); 14] = [
        ("a", |f| f.g.map(|x| x.a)),
        ("a_affine", |f| f.g_affine.map(|x| x.a)),
        ("a_nonaffine", |f| f.g_nonaffine.map(|x| x.a)),
        ("b", |f| f.g.map(|x| x.b)),
        ("b_affine", |f| f.g_affine.map(|x| x.b)),
        ("b_nonaffine", |f| f.g_nonaffine.map(|x| x.b)),
        ("g0", |f| f.g0),
        ("p0", |f| f.p0),
        ("phi_max", |f| Some(f.phi_max)),
        ("phi_min", |f| Some(f.phi_min)),
        ("pressure_max", |f| Some(f.pressure_max)),
        ("pressure_min", |f| Some(f.pressure_min)),
        ("sigma_a", |f| f.g.map(|x| x.sigma_a)),
        ("sigma_b", |f| f.g.map(|x| x.sigma_b)),
    ];
    for (name, get) in columns {
        t.opt_f64(name, col(get));
    }
    t
}

fn fits_table(members: &[&ArchiveInput<'_>], key: GroupKey) -> Table {
    let analyses: Vec<_> = members.iter().map(|m| m.analysis).collect();
    let group = analyze_group(key, &analyses);
    let mut t = Table::default();
    if let Some(f) = group.pnorm {
        t.str("fit", vec!["pnorm_mean_g".into()]);
        t.f64("g_c", vec![f.g_c]);
        t.f64("p_c", vec![f.p_c]);
        t.f64("a", vec![f.a]);
        t.f64("b", vec![f.b]);
        t.f64("p", vec![f.p]);
        t.f64("sigma_g_c", vec![f.sigma[0]]);
        t.f64("sigma_p_c", vec![f.sigma[1]]);
        t.f64("sigma_a", vec![f.sigma[2]]);
        t.f64("sigma_b", vec![f.sigma[3]]);
        t.f64("sigma_p", vec![f.sigma[4]]);
        t.f64("rms_log_residual", vec![f.rms_log_residual]);
        t.u64("trajectories", vec![members.len() as u64]);
    }
    t
}
