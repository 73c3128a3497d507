//! Numbers and ranges for labels and captions (and the renderer's ranges).

/// `n` log-spaced values from `lo` to `hi` (empty unless `0 < lo <= hi`).
#[must_use]
pub fn logspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo > 0.0 && hi >= lo && hi.is_finite()) || n < 2 {
        return Vec::new();
    }
    let (a, b) = (lo.ln(), hi.ln());
    (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp())
        .collect()
}

/// Finite values only.
#[must_use]
pub fn finite(v: impl IntoIterator<Item = f64>) -> Vec<f64> {
    v.into_iter().filter(|x| x.is_finite()).collect()
}

/// Short scientific notation for captions.
#[must_use]
pub fn sci(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3e}")
    } else {
        "-".into()
    }
}

/// Smallest and largest finite value (`(NaN, NaN)` if none).
#[must_use]
pub fn minmax(v: &[f64]) -> (f64, f64) {
    v.iter()
        .filter(|x| x.is_finite())
        .fold((f64::NAN, f64::NAN), |(lo, hi), &x| (lo.min(x), hi.max(x)))
}

/// A short decimal: `0.333`, `0.5`, `1`.
#[must_use]
pub fn short(x: f64) -> String {
    let s = format!("{x:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_owned()
    }
}

/// A simple fraction when `x` is one (`1/3`, `2/3`, `1/2`), else [`short`].
#[must_use]
pub fn frac(x: f64) -> String {
    for den in 1..=12u32 {
        let num = x * f64::from(den);
        if (num - num.round()).abs() < 1e-9 {
            let num = num.round() as i64;
            return if den == 1 {
                num.to_string()
            } else {
                format!("{num}/{den}")
            };
        }
    }
    short(x)
}

/// A short scientific number for labels: `1.2e-4`.
#[must_use]
pub fn short_sci(x: f64) -> String {
    if !x.is_finite() {
        return "-".into();
    }
    let s = format!("{x:.2e}");
    match s.split_once('e') {
        Some((m, e)) => format!("{}e{e}", short(m.parse::<f64>().unwrap_or(f64::NAN))),
        None => s,
    }
}
