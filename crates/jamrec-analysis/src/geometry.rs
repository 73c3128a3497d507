//! The Lees-Edwards minimum image of PHYSICS.md 1, the one copy the
//! analyses use (the simulator's is `SimBox::min_image`, which this crate
//! cannot import).

/// Minimum image of a separation `v` (components beyond `d` untouched) in a
/// box of side `l` at strain `strain`: first `n = round(dy/L)`, `dy -= n L`,
/// `dx -= n gamma L`, then `dx -= L round(dx/L)` (and `dz` in 3D).
pub(crate) fn min_image(mut v: [f64; 3], d: usize, l: f64, strain: f64) -> [f64; 3] {
    let n = (v[1] / l).round();
    v[1] -= n * l;
    v[0] -= n * strain * l;
    v[0] -= l * (v[0] / l).round();
    if d == 3 {
        v[2] -= l * (v[2] / l).round();
    }
    v
}
