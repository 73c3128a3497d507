//! How a family's states leave the law `A P^e - B P` as its fold is
//! approached (issue 20 item 3): a dump of every member of every family,
//! with what the fold rule of the fit needs, for an external look.
//!
//! ```text
//! cargo run --release --example fold_probe -- RUNS... > members.csv
//! ```
//!
//! One CSV line per member (ladder state, change end, family sample, and the
//! closing change's recorded pressure maximum and the opening change's
//! landing, which the fit adds): the run, the family's number, whether it is
//! the isostatic onset family, the closing change's cause and kind, the
//! member's kind, `P`, `phi`, `G`, the bulk modulus `B` (NaN where the
//! moduli are not usable), `lambda_min`, whether it is fittable without the
//! fold rule (`fitted`: finite moduli, `B >= 0`) and whether the fit with
//! the rule keeps it (`kept`). `scripts/fold-deviation.py` reads it.
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use jamrec::analysis::{FamilyColumns, Member, analyze, onset_family};
use jamrec::msg;
use jamrec::record::{Message, read_recording};

fn mcaps(p: &Path, out: &mut Vec<PathBuf>) {
    if p.is_dir() {
        let mut v: Vec<_> = std::fs::read_dir(p)
            .expect("a readable directory")
            .filter_map(Result::ok)
            .map(|e| e.path())
            .collect();
        v.sort();
        for q in v {
            mcaps(&q, out);
        }
    } else if p.extension().is_some_and(|e| e == "mcap") {
        out.push(p.to_path_buf());
    }
}

fn main() {
    let mut files = Vec::new();
    for a in std::env::args().skip(1) {
        mcaps(Path::new(&a), &mut files);
    }
    println!(
        "run,family,onset,n_fitted,closing_cause,closing_kind,past_max,member,p,phi,g,bulk,lambda_min,fitted,kept"
    );
    for path in files {
        let rec = read_recording(&path).expect("a recording");
        // lambda_min of every recorded state, keyed by (P, phi).
        let mut lambda: HashMap<(u64, u64), f64> = HashMap::new();
        let mut note = |s: &msg::PackingState| {
            lambda.insert((s.pressure.to_bits(), s.phi.to_bits()), s.lambda_min);
        };
        for m in &rec.messages {
            match m {
                Message::State(s) => note(s),
                Message::Change(c) => {
                    for s in [&c.lower, &c.upper, &c.lower_pressure_max, &c.upper_landing]
                        .into_iter()
                        .flatten()
                    {
                        note(s);
                    }
                }
                _ => {}
            }
        }
        let run = analyze(&rec.messages, true).expect("a trajectory");
        let t = &run.trajectory;
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("?");
        let onset = onset_family(&run.fits).map(|f| f.number);
        for (f, fit) in run.families.iter().zip(&run.fits) {
            let closing = f.closed_by.and_then(|k| run.changes.get(k));
            let (cause, closing_kind, past) = closing
                .map_or(("none", "none".to_string(), false), |c| {
                    (c.cause, format!("{:?}", c.kind), c.lower_past_pressure_max)
                });
            let set = |c: &FamilyColumns| -> HashSet<(u64, u64)> {
                c.pressure
                    .iter()
                    .zip(&c.g)
                    .map(|(p, g)| (p.to_bits(), g.to_bits()))
                    .collect()
            };
            // Fittable without the fold rule, and kept by it.
            let fitted = set(&FamilyColumns::of_with(t, f, None));
            let kept = set(&fit.columns);
            let mut rows: Vec<(&str, jamrec::analysis::StatePoint)> = f
                .members
                .iter()
                .filter_map(|&m| {
                    let kind = match m {
                        Member::State(_) => "state",
                        Member::Lower(_) => "lower",
                        Member::Upper(_) => "upper",
                        Member::Sample(_) => "sample",
                    };
                    jamrec::analysis::member_point(t, m).map(|p| (kind, p))
                })
                .collect();
            if let Some(c) = f.closed_by.and_then(|k| t.changes.get(k))
                && let (Some(s), Some(m)) = (&c.lower_pressure_max, &c.lower_pressure_max_moduli)
            {
                rows.push(("pmax", jamrec::analysis::StatePoint::of(s, Some(m))));
            }
            if let Some(c) = f.opened_by.and_then(|k| t.changes.get(k))
                && let (Some(s), Some(m)) = (&c.upper_landing, &c.upper_landing_moduli)
            {
                rows.push(("landing", jamrec::analysis::StatePoint::of(s, Some(m))));
            }
            rows.sort_by(|a, b| a.1.phi.total_cmp(&b.1.phi));
            for (kind, p) in rows {
                let lam = lambda
                    .get(&(p.pressure.to_bits(), p.phi.to_bits()))
                    .copied()
                    .unwrap_or(f64::NAN);
                let bits = (p.pressure.to_bits(), p.g.to_bits());
                let (used, rule) = (fitted.contains(&bits), kept.contains(&bits));
                println!(
                    "{name},{},{},{},{cause},{closing_kind},{past},{kind},{:e},{:.17},{:e},{:e},{:e},{},{}",
                    f.number,
                    u8::from(onset == Some(f.number)),
                    fit.fitted,
                    p.pressure,
                    p.phi,
                    p.g,
                    p.bulk,
                    lam,
                    u8::from(used),
                    u8::from(rule),
                );
            }
        }
    }
}
