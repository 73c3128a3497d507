//! Tables and JSON for each command.

use std::collections::BTreeMap;
use std::fmt::Write;

use anyhow::Context as _;
use jamrec::analysis::fit::{fit_family, fit_pnorm, fit_power_law, scales};
use jamrec::analysis::{ChangeKind, GroupKey, grid, mean_se};
use serde_json::{Value, json};

use crate::load::{Inputs, Loaded, Skipped};

/// Which table command.
#[derive(Clone, Copy, Debug)]
pub enum TableKind {
    Families,
    Changes,
    Decompose,
    Fit,
    Ensemble,
}

/// NaN and infinities as JSON null.
fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn run_label(r: &Loaded) -> String {
    let flag = if r.damaged {
        " (damaged)"
    } else if r.complete {
        ""
    } else {
        " (partial)"
    };
    format!(
        "{} {}{flag}",
        r.analysis.trajectory.header.run_id,
        r.path.display()
    )
}

/// The output of a command. Skipped files are listed after the runs: in
/// JSON as entries `{"path", "run_id": null, "skipped": reason}` of the
/// runs array (`ensemble`: a `skipped` array beside `groups`), in tables as
/// a `skipped` line each after a `damaged` line for each damaged run used.
pub fn render(which: TableKind, inputs: &Inputs, as_json: bool) -> anyhow::Result<String> {
    let runs = &inputs.runs;
    let mut value = match which {
        TableKind::Families => families(runs),
        TableKind::Changes => changes(runs),
        TableKind::Decompose => decompose(runs),
        TableKind::Fit => fits(runs),
        TableKind::Ensemble => ensemble(runs),
    };
    list_skipped(&mut value, &inputs.skipped);
    if as_json {
        return Ok(pretty_json(&value)? + "\n");
    }
    let mut text = table(which, runs, &value);
    for r in runs.iter().filter(|r| r.damaged) {
        let d = r.damage.as_deref().unwrap_or("");
        let _ = writeln!(text, "damaged {}: {d}", r.path.display());
    }
    for s in &inputs.skipped {
        let _ = writeln!(text, "skipped {}: {}", s.path.display(), s.reason);
    }
    Ok(text)
}

/// `value` as pretty JSON; a failure is an error, not a `null` output.
fn pretty_json(value: &Value) -> anyhow::Result<String> {
    serde_json::to_string_pretty(value).context("cannot write the output as JSON")
}

/// Adds the skipped files to a command's JSON.
fn list_skipped(value: &mut Value, skipped: &[Skipped]) {
    let entry = |s: &Skipped| {
        json!({"path": s.path.display().to_string(), "run_id": null, "complete": false,
               "damaged": true, "skipped": s.reason})
    };
    match value {
        Value::Array(runs) => runs.extend(skipped.iter().map(entry)),
        Value::Object(o) => {
            o.insert(
                "skipped".into(),
                skipped
                    .iter()
                    .map(|s| json!({"path": s.path.display().to_string(), "reason": s.reason}))
                    .collect(),
            );
        }
        _ => {}
    }
}

fn families(runs: &[Loaded]) -> Value {
    Value::Array(
        runs.iter()
            .map(|r| {
                let a = &r.analysis;
                json!({
                    "run_id": a.trajectory.header.run_id,
                    "path": r.path.display().to_string(),
                    "complete": r.complete,
                    "damaged": r.damaged,
                    "damage": r.damage,
                    "families": a.families.iter().map(|f| json!({
                        "number": f.number, "states": f.len(), "first_state": a.trajectory.states[f.states[0]].index,
                        "pressure_min": f.pressure_min, "pressure_max": f.pressure_max,
                        "n_contacts": f.n_contacts, "excess_contacts": f.excess_contacts,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect(),
    )
}

fn changes(runs: &[Loaded]) -> Value {
    Value::Array(
        runs.iter()
            .map(|r| {
                let c = &r.analysis.changes;
                let points = c.iter().filter(|x| x.kind == ChangeKind::Point).count();
                json!({
                    "run_id": r.analysis.trajectory.header.run_id,
                    "complete": r.complete,
                    "damaged": r.damaged,
                    "damage": r.damage,
                    "n_point": points,
                    "n_jump": c.len() - points,
                    "changes": c,
                })
            })
            .collect(),
    )
}

fn decompose(runs: &[Loaded]) -> Value {
    Value::Array(
        runs.iter()
            .map(|r| {
                json!({
                    "run_id": r.analysis.trajectory.header.run_id,
                    "damaged": r.damaged,
                    "states": r.analysis.decomposed.iter().map(|d| json!({
                        "index": d.index, "target": d.target, "pressure": d.pressure,
                        "g": num(d.g), "g_f": num(d.g_f), "g_r": num(d.g_r), "excess_contacts": d.excess_contacts,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect(),
    )
}

fn fit_json(p: &[f64], v: &[f64], alpha: f64) -> Value {
    match fit_family(p, v, alpha) {
        Some(f) => {
            json!({"a": num(f.a), "b": num(f.b), "sigma_a": num(f.sigma_a), "sigma_b": num(f.sigma_b),
                          "r_squared": num(f.r_squared), "rms_residual": num(f.rms_residual), "n_points": f.n_points})
        }
        None => Value::Null,
    }
}

fn fits(runs: &[Loaded]) -> Value {
    Value::Array(
        runs.iter()
            .map(|r| {
                let t = &r.analysis.trajectory;
                let alpha = t.alpha();
                let fams: Vec<Value> = r
                    .analysis
                    .families
                    .iter()
                    .map(|f| {
                        let p: Vec<f64> = f.states.iter().map(|&k| t.states[k].pressure).collect();
                        let col = |g: fn(&jamrec::analysis::StatePoint) -> f64| -> Vec<f64> { f.states.iter().map(|&k| g(&t.states[k])).collect() };
                        let g = fit_family(&p, &col(|s| s.g), alpha);
                        let sc = g.as_ref().and_then(|f| scales(f.a, f.b, alpha));
                        json!({
                            "family": f.number, "states": f.len(), "excess_contacts": f.excess_contacts,
                            "pressure_min": f.pressure_min, "pressure_max": f.pressure_max,
                            "g": fit_json(&p, &col(|s| s.g), alpha),
                            "g_affine": fit_json(&p, &col(|s| s.g_affine), alpha),
                            "g_nonaffine": fit_json(&p, &col(|s| s.g_nonaffine), alpha),
                            "p0": sc.as_ref().map_or(Value::Null, |s| num(s.p0)),
                            "g0": sc.as_ref().map_or(Value::Null, |s| num(s.g0)),
                        })
                    })
                    .collect();
                json!({"run_id": t.header.run_id, "damaged": r.damaged, "alpha": alpha, "exponent": (alpha - 2.0) / (alpha - 1.0), "families": fams})
            })
            .collect(),
    )
}

fn ensemble(runs: &[Loaded]) -> Value {
    let mut groups: BTreeMap<GroupKey, Vec<&Loaded>> = BTreeMap::new();
    for r in runs {
        groups
            .entry(GroupKey::of(&r.analysis.trajectory))
            .or_default()
            .push(r);
    }
    let mut out = Vec::new();
    for (key, members) in &groups {
        let decomposed: Vec<_> = members
            .iter()
            .map(|r| r.analysis.decomposed.clone())
            .collect();
        let points = grid(&decomposed);
        let p_minus: Vec<f64> = members.iter().filter_map(|r| r.analysis.p_minus).collect();
        let (pp, gg): (Vec<f64>, Vec<f64>) = points
            .iter()
            .filter(|g| g.g.mean > 0.0 && g.g.n == members.len())
            .map(|g| (g.target, g.g.mean))
            .unzip();
        let pnorm = fit_pnorm(&pp, &gg);
        // Isostatic-family coefficients of every trajectory (A, B of the onset family).
        let mut a_iso = Vec::new();
        let mut b_iso = Vec::new();
        let mut p0_iso = Vec::new();
        let mut g0_iso = Vec::new();
        for r in members {
            let t = &r.analysis.trajectory;
            if let Some(f) = r
                .analysis
                .families
                .first()
                .filter(|f| f.is_isostatic() && f.len() >= 3)
            {
                let p: Vec<f64> = f.states.iter().map(|&k| t.states[k].pressure).collect();
                let g: Vec<f64> = f.states.iter().map(|&k| t.states[k].g).collect();
                if let Some(fit) = fit_family(&p, &g, key.alpha()) {
                    a_iso.push(fit.a);
                    if let Some(sc) = scales(fit.a, fit.b, key.alpha()) {
                        p0_iso.push(sc.p0);
                        g0_iso.push(sc.g0);
                    }
                    b_iso.push(fit.b);
                }
            }
        }
        let ms = |v: &[f64]| {
            let m = mean_se(v);
            json!({"mean": num(m.mean), "se": num(m.se), "n": m.n})
        };
        out.push(json!({
            "dim": key.dim, "n": key.n, "alpha": key.alpha(), "trajectories": members.len(),
            "grid": points.iter().map(|g| json!({
                "target": g.target, "trajectories": g.g.n,
                "g": num(g.g.mean), "g_se": num(g.g.se), "g_f": num(g.g_f.mean), "g_f_se": num(g.g_f.se),
                "g_r": num(g.g_r.mean), "g_r_se": num(g.g_r.se), "excess": num(g.excess.mean), "excess_se": num(g.excess.se),
                "frac_negative": num(g.frac_negative),
            })).collect::<Vec<_>>(),
            "p_minus": p_minus.iter().map(|&x| num(x)).collect::<Vec<_>>(),
            "p_minus_log10": ms(&p_minus.iter().map(|x| x.log10()).collect::<Vec<_>>()),
            "isostatic_a": ms(&a_iso),
            "isostatic_b": ms(&b_iso),
            "isostatic_p0": ms(&p0_iso),
            "isostatic_g0": ms(&g0_iso),
            "pnorm": pnorm.as_ref().map_or(Value::Null, |f| json!({
                "g_c": num(f.g_c), "p_c": num(f.p_c), "a": num(f.a), "b": num(f.b), "p": num(f.p),
                "sigma": f.sigma.iter().map(|&s| num(s)).collect::<Vec<_>>(), "rms_log_residual": num(f.rms_log_residual),
                "converged": f.converged, "n_points": f.n_points,
            })),
        }));
    }
    // System-size scaling of the isostatic A, B and P_c, G_c across N at fixed (d, alpha).
    let mut scaling = Vec::new();
    let mut by_da: BTreeMap<(u32, i64), Vec<&Value>> = BTreeMap::new();
    for g in &out {
        by_da
            .entry((
                g["dim"].as_u64().unwrap_or(0) as u32,
                (g["alpha"].as_f64().unwrap_or(0.0) * 1000.0).round() as i64,
            ))
            .or_default()
            .push(g);
    }
    for ((dim, am), gs) in by_da {
        if gs.len() < 2 {
            continue;
        }
        let n: Vec<f64> = gs
            .iter()
            .map(|g| g["n"].as_f64().unwrap_or(f64::NAN))
            .collect();
        let law = |field: &str, sub: &str| {
            let y: Vec<f64> = gs
                .iter()
                .map(|g| g[field][sub].as_f64().unwrap_or(f64::NAN))
                .collect();
            fit_power_law(&n, &y).map_or(Value::Null, |f| {
                json!({"prefactor": num(f.prefactor), "exponent": num(f.exponent),
                "sigma_exponent": num(f.sigma_exponent), "n_points": f.n_points})
            })
        };
        scaling.push(json!({"dim": dim, "alpha": am as f64 / 1000.0,
            "a_vs_n": law("isostatic_a", "mean"), "b_vs_n": law("isostatic_b", "mean"), "p0_vs_n": law("isostatic_p0", "mean"), "g0_vs_n": law("isostatic_g0", "mean"),
            "p_c_vs_n": law("pnorm", "p_c"), "g_c_vs_n": law("pnorm", "g_c")}));
    }
    let mixed = groups.len() > 1;
    json!({"groups": out, "mixed_groups": mixed, "scaling_with_n": scaling})
}

fn fmt(v: &Value) -> String {
    match v.as_f64() {
        Some(x) => format!("{x:.4e}"),
        None => "-".into(),
    }
}

/// A JSON scalar as plain text (numbers, strings without quotes).
fn txt(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Null => "-".into(),
        other => other.to_string(),
    }
}

fn table(which: TableKind, runs: &[Loaded], v: &Value) -> String {
    let mut o = String::new();
    match which {
        TableKind::Families => {
            for (r, run) in runs.iter().zip(v.as_array().into_iter().flatten()) {
                let _ = writeln!(o, "{}", run_label(r));
                let _ = writeln!(
                    o,
                    "{:>6} {:>6} {:>12} {:>12} {:>6} {:>7}",
                    "family", "states", "P_min", "P_max", "N_c", "Nc-Nc0"
                );
                for f in run["families"].as_array().into_iter().flatten() {
                    let _ = writeln!(
                        o,
                        "{:>6} {:>6} {:>12} {:>12} {:>6} {:>7}",
                        txt(&f["number"]),
                        txt(&f["states"]),
                        fmt(&f["pressure_min"]),
                        fmt(&f["pressure_max"]),
                        txt(&f["n_contacts"]),
                        txt(&f["excess_contacts"])
                    );
                }
            }
        }
        TableKind::Changes => {
            for (r, run) in runs.iter().zip(v.as_array().into_iter().flatten()) {
                let _ = writeln!(
                    o,
                    "{}: {} point, {} jump",
                    run_label(r),
                    txt(&run["n_point"]),
                    txt(&run["n_jump"])
                );
                let _ = writeln!(
                    o,
                    "{:>4} {:>6} {:>12} {:>4} {:>4} {:>10} {:>7} {:>12} {:>7}",
                    "#", "kind", "P*", "+", "-", "max disp", "slope", "DeltaG", "Nc-Nc0"
                );
                for c in run["changes"].as_array().into_iter().flatten() {
                    let _ = writeln!(
                        o,
                        "{:>4} {:>6} {:>12} {:>4} {:>4} {:>10} {:>7} {:>12} {:>7}",
                        txt(&c["change_index"]),
                        c["kind"].as_str().unwrap_or(""),
                        fmt(&c["pressure_lower"]),
                        txt(&c["added"]),
                        txt(&c["removed"]),
                        fmt(&c["max_displacement"]),
                        c["slope"]
                            .as_f64()
                            .map_or("-".into(), |s| format!("{s:.2}")),
                        fmt(&c["delta_g"]),
                        txt(&c["excess_after"])
                    );
                }
            }
        }
        TableKind::Decompose => {
            for (r, run) in runs.iter().zip(v.as_array().into_iter().flatten()) {
                let _ = writeln!(o, "{}", run_label(r));
                let _ = writeln!(
                    o,
                    "{:>4} {:>12} {:>12} {:>12} {:>12} {:>7}",
                    "k", "P", "G", "G_f", "G_r", "Nc-Nc0"
                );
                for s in run["states"].as_array().into_iter().flatten() {
                    let _ = writeln!(
                        o,
                        "{:>4} {:>12} {:>12} {:>12} {:>12} {:>7}",
                        txt(&s["index"]),
                        fmt(&s["pressure"]),
                        fmt(&s["g"]),
                        fmt(&s["g_f"]),
                        fmt(&s["g_r"]),
                        txt(&s["excess_contacts"])
                    );
                }
            }
        }
        TableKind::Fit => {
            for (r, run) in runs.iter().zip(v.as_array().into_iter().flatten()) {
                let _ = writeln!(
                    o,
                    "{} (e = {:.4})",
                    run_label(r),
                    run["exponent"].as_f64().unwrap_or(f64::NAN)
                );
                let _ = writeln!(
                    o,
                    "{:>6} {:>6} {:>7} {:>12} {:>12} {:>12} {:>12} {:>10} {:>12} {:>12}",
                    "family",
                    "states",
                    "Nc-Nc0",
                    "A",
                    "sigma_A",
                    "B",
                    "sigma_B",
                    "R^2",
                    "P_0",
                    "G_0"
                );
                for f in run["families"].as_array().into_iter().flatten() {
                    let g = &f["g"];
                    let _ = writeln!(
                        o,
                        "{:>6} {:>6} {:>7} {:>12} {:>12} {:>12} {:>12} {:>10} {:>12} {:>12}",
                        txt(&f["family"]),
                        txt(&f["states"]),
                        txt(&f["excess_contacts"]),
                        fmt(&g["a"]),
                        fmt(&g["sigma_a"]),
                        fmt(&g["b"]),
                        fmt(&g["sigma_b"]),
                        g["r_squared"]
                            .as_f64()
                            .map_or("-".into(), |x| format!("{x:.6}")),
                        fmt(&f["p0"]),
                        fmt(&f["g0"])
                    );
                }
            }
        }
        TableKind::Ensemble => {
            if v["mixed_groups"].as_bool() == Some(true) {
                let _ = writeln!(
                    o,
                    "note: the recordings belong to several (d, N, alpha) groups; each is analysed on its own"
                );
            }
            for g in v["groups"].as_array().into_iter().flatten() {
                let _ = writeln!(
                    o,
                    "d = {}, N = {}, alpha = {}: {} trajectories",
                    txt(&g["dim"]),
                    txt(&g["n"]),
                    txt(&g["alpha"]),
                    txt(&g["trajectories"])
                );
                let _ = writeln!(
                    o,
                    "{:>12} {:>4} {:>12} {:>10} {:>12} {:>12} {:>8} {:>6}",
                    "P_target", "n", "<G>", "se", "<G_f>", "<G_r>", "<Nc-Nc0>", "F(G<0)"
                );
                for p in g["grid"].as_array().into_iter().flatten() {
                    let _ = writeln!(
                        o,
                        "{:>12} {:>4} {:>12} {:>10} {:>12} {:>12} {:>8} {:>6}",
                        fmt(&p["target"]),
                        txt(&p["trajectories"]),
                        fmt(&p["g"]),
                        fmt(&p["g_se"]),
                        fmt(&p["g_f"]),
                        fmt(&p["g_r"]),
                        p["excess"]
                            .as_f64()
                            .map_or("-".into(), |x| format!("{x:.2}")),
                        p["frac_negative"]
                            .as_f64()
                            .map_or("-".into(), |x| format!("{x:.2}"))
                    );
                }
                let _ = writeln!(
                    o,
                    "P_- of the onset family: {} values, <log10 P_-> = {}",
                    g["p_minus"].as_array().map_or(0, Vec::len),
                    fmt(&g["p_minus_log10"]["mean"])
                );
                let _ = writeln!(
                    o,
                    "isostatic family: <A> = {} +- {}, <B> = {} +- {}",
                    fmt(&g["isostatic_a"]["mean"]),
                    fmt(&g["isostatic_a"]["se"]),
                    fmt(&g["isostatic_b"]["mean"]),
                    fmt(&g["isostatic_b"]["se"])
                );
                match g["pnorm"].as_object() {
                    Some(p) => {
                        let _ = writeln!(
                            o,
                            "p-norm fit of <G>: G_c = {}, P_c = {}, a = {}, b = {}, p = {}",
                            fmt(&p["g_c"]),
                            fmt(&p["p_c"]),
                            fmt(&p["a"]),
                            fmt(&p["b"]),
                            fmt(&p["p"])
                        );
                    }
                    None => {
                        let _ = writeln!(o, "p-norm fit of <G>: not enough positive points");
                    }
                }
            }
        }
    }
    o
}

/// `jamreplay report`: every figure the runs support, the tables as JSON and
/// text, and `report.md` indexing them with the fitted numbers.
pub fn write_report(inputs: &Inputs, out: &std::path::Path) -> anyhow::Result<String> {
    let runs = &inputs.runs;
    let tables = out.join("tables");
    std::fs::create_dir_all(&tables)?;
    let mut md = String::from("# jamrec report\n\n");
    let _ = writeln!(
        md,
        "{} recordings ({} complete).\n",
        runs.len(),
        runs.iter().filter(|r| r.complete).count()
    );
    if inputs.damaged() > 0 {
        let _ = writeln!(
            md,
            "{} damaged recordings used up to their damage, {} skipped (listed under each table).\n",
            runs.iter().filter(|r| r.damaged).count(),
            inputs.skipped.len()
        );
    }
    for (name, which) in [
        ("families", TableKind::Families),
        ("changes", TableKind::Changes),
        ("decompose", TableKind::Decompose),
        ("fit", TableKind::Fit),
        ("ensemble", TableKind::Ensemble),
    ] {
        std::fs::write(
            tables.join(format!("{name}.json")),
            render(which, inputs, true)?,
        )?;
        std::fs::write(
            tables.join(format!("{name}.txt")),
            render(which, inputs, false)?,
        )?;
    }
    let figures = crate::figures::write_figures(runs, &out.join("figures"))?;
    md.push_str("## Ensemble\n\n```\n");
    md.push_str(&render(TableKind::Ensemble, inputs, false)?);
    md.push_str("```\n\n## Families and fits\n\n```\n");
    md.push_str(&render(TableKind::Fit, inputs, false)?);
    md.push_str("```\n\n## Contact changes\n\n```\n");
    md.push_str(&render(TableKind::Changes, inputs, false)?);
    md.push_str("```\n\n## Figures\n\n");
    for f in &figures {
        let rel = |p: &std::path::Path| p.strip_prefix(out).unwrap_or(p).display().to_string();
        let _ = writeln!(
            md,
            "### {}\n\n![{}]({})\n\n{} ([SVG]({}))\n",
            f.title,
            f.title,
            rel(&f.png),
            f.caption,
            rel(&f.svg)
        );
    }
    md.push_str("Tables: `tables/*.json` (machine readable) and `tables/*.txt`.\n");
    std::fs::write(out.join("report.md"), &md)?;
    Ok(format!(
        "{} figures and 5 tables in {}; index: {}\n",
        figures.len(),
        out.display(),
        out.join("report.md").display()
    ))
}
