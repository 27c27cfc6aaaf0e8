//! Synthetic demonstrations shared by the integration tests and the benchmarks.
#![allow(dead_code)]

use control::{Demonstration, Vec3};

/// Minimum-jerk profile from 0 to 1 on s in [0, 1].
pub(crate) fn min_jerk(s: f64) -> f64 {
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// A bump from 0 up to 1 at s = 0.5 and back, with zero velocity and acceleration at the ends.
pub(crate) fn bump(s: f64) -> f64 {
    64.0 * (s * (1.0 - s)).powi(3)
}

/// The reference movement: a 3-D point-to-point motion of `duration` seconds whose z axis
/// lifts by 12 cm and returns to its start (g == y0 on z).
pub(crate) fn path(t: f64, duration: f64) -> Vec3 {
    let s = (t / duration).clamp(0.0, 1.0);
    Vec3::new(
        0.45 + 0.30 * min_jerk(s),
        -0.20 + 0.25 * min_jerk(s) + 0.05 * bump(s),
        0.30 + 0.12 * bump(s),
    )
}

/// `path` sampled at `rate` Hz from 0 to `duration`, with uniform noise of standard
/// deviation `noise` metres per axis from a fixed seed.
pub(crate) fn demonstration(duration: f64, rate: f64, noise: f64) -> Demonstration {
    let n = (duration * rate).round() as usize + 1;
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * 3f64.sqrt()
    };
    let t: Vec<f64> = (0..n)
        .map(|i| i as f64 * duration / (n - 1) as f64)
        .collect();
    let p = t
        .iter()
        .map(|&t| {
            let q = path(t, duration) + Vec3::new(uniform(), uniform(), uniform()) * noise;
            [q.x, q.y, q.z]
        })
        .collect();
    Demonstration::new(t, p).expect("synthetic demonstration is valid")
}
