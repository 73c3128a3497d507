//! Overhead of the recording sinks on a default trajectory (2D, N = 32,
//! alpha = 2, P 1e-7 .. 1e-2, 10 per decade): no sink, MCAP, MCAP + Rerun
//! file; and the bytes per accepted state. Run with
//! `cargo bench --bench recording` (release profile settings).

use std::time::Instant;

use jamrec::protocol::{RunParams, run_trajectory};
use jamrec::record::{FanOut, McapOptions, McapSink, NullSink, RerunSink, RerunTargets, Sink};

fn params() -> RunParams {
    let mut p = RunParams::new(2, 32, 2.0, 1);
    p.no_timings = true;
    p
}

fn time(
    label: &str,
    make: &dyn Fn(&std::path::Path) -> FanOut,
    dir: &std::path::Path,
    reps: usize,
) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let _ = std::fs::remove_dir_all(dir);
        std::fs::create_dir_all(dir).expect("dir");
        let mut sinks = make(dir);
        let t0 = Instant::now();
        let summary = run_trajectory::<2>(&params(), &mut sinks).expect("run");
        sinks.finish().expect("finish");
        let t = t0.elapsed().as_secs_f64();
        best = best.min(t);
        assert_eq!(summary.rows.len(), 51);
    }
    let bytes: u64 = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").metadata().expect("meta").len())
        .sum();
    println!(
        "| {label} | {best:.3} | {bytes} | {:.0} |",
        bytes as f64 / 51.0
    );
    best
}

fn main() {
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if !filter.is_empty() && !filter.iter().any(|f| "recording".contains(f.as_str())) {
        return;
    }
    let reps = 3;
    let base = std::env::temp_dir().join(format!("jamrec-bench-{}", std::process::id()));
    println!("command: cargo bench --bench recording   (best of {reps} runs, one core)");
    println!("| sinks | seconds | bytes | bytes per accepted state |");
    println!("|---|---|---|---|");
    let none = time(
        "none (NullSink)",
        &|_| FanOut::new().with(NullSink),
        &base.join("none"),
        reps,
    );
    let mcap = time(
        "MCAP (zstd 3)",
        &|d| {
            FanOut::new().with(
                McapSink::create(&d.join("run.mcap"), true, McapOptions::default()).expect("mcap"),
            )
        },
        &base.join("mcap"),
        reps,
    );
    let both = time(
        "MCAP + Rerun .rrd",
        &|d| {
            let targets = RerunTargets {
                save: Some(d.join("run.rrd")),
                ..RerunTargets::default()
            };
            FanOut::new()
                .with(
                    McapSink::create(&d.join("run.mcap"), true, McapOptions::default())
                        .expect("mcap"),
                )
                .with(RerunSink::new(&targets, 2, "jamrec-bench").expect("rerun"))
        },
        &base.join("both"),
        reps,
    );
    for level in [1u32, 9, 19] {
        time(
            &format!("MCAP (zstd {level})"),
            &|d| {
                let o = McapOptions {
                    zstd_level: level,
                    ..McapOptions::default()
                };
                FanOut::new().with(McapSink::create(&d.join("run.mcap"), true, o).expect("mcap"))
            },
            &base.join(format!("mcap{level}")),
            1,
        );
    }
    println!(
        "overhead: MCAP {:+.1}%, MCAP + Rerun {:+.1}%",
        100.0 * (mcap / none - 1.0),
        100.0 * (both / none - 1.0)
    );
    let _ = std::fs::remove_dir_all(&base);
}
