//! The human summary of a run on stdout.

use jamrec::protocol::RunSummary;

/// One row per accepted state, as text.
pub fn render(summary: &RunSummary, numeric: bool) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(o, "run {}", summary.run_id);
    let _ = write!(
        o,
        "{:>4} {:>11} {:>14} {:>10} {:>8} {:>5} {:>13}",
        "k", "P_target", "P", "phi", "Nc-Nc0", "ratt", "G"
    );
    if numeric {
        let _ = write!(o, " {:>13} {:>9}", "G_numeric", "rel.diff");
    }
    let _ = writeln!(o, " {:>13} {:>4}", "B", "chg");
    for r in &summary.rows {
        let _ = write!(
            o,
            "{:>4} {:>11.4e} {:>14.8e}{} {:>10.7} {:>8} {:>5} {:>13.6e}",
            r.index,
            r.target,
            r.pressure,
            if r.window_missed { "*" } else { " " },
            r.phi,
            r.excess_contacts,
            r.n_rattlers,
            r.g
        );
        if numeric {
            match r.g_numeric {
                Some(gn) => {
                    let _ = write!(o, " {:>13.6e} {:>9.1e}", gn, ((gn - r.g) / r.g).abs());
                }
                None => {
                    let _ = write!(o, " {:>13} {:>9}", "-", "-");
                }
            }
        }
        let _ = writeln!(o, " {:>13.6e} {:>4}", r.bulk, r.changes_below);
    }
    if summary.rows.iter().any(|r| r.window_missed) {
        let _ = writeln!(
            o,
            "* P jumped over the acceptance window (instability): first state above it"
        );
    }
    let c = &summary.counters;
    let _ = writeln!(
        o,
        "{} states, {} contact changes, {} compression steps, {} minimizations, {} FIRE iterations, {} iteration caps, {:.2} s",
        summary.rows.len(),
        summary.n_changes,
        c.steps,
        c.minimizations,
        c.fire_iterations,
        c.iteration_caps,
        summary.wall_secs
    );
    o
}
