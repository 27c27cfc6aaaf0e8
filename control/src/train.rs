//! Learning a DMP from a demonstration: robust differentiation, then locally weighted
//! regression of the forcing term (the learning step the paper takes from [1]).

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::demonstration::Demonstration;
use crate::dmp::{Dmp, DmpModel, DmpParams, TrainingInfo};
use crate::error::{Range, check};
use crate::kernels::KernelBasis;
use crate::{ParamError, Vec3};

/// Options for [`train`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainOptions {
    /// DMP gains and kernel count (TABLE I defaults).
    #[serde(flatten)]
    pub dmp: DmpParams,
    /// Full width of the local-regression window used to differentiate the demonstration.
    /// Unit: s. Range [0, 2]. Default 0.04 (41 samples at 1 kHz). The window always holds
    /// at least two neighbours on each side, so 0 means "the minimal window".
    pub smoothing_window: f64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            dmp: DmpParams::default(),
            smoothing_window: 0.04,
        }
    }
}

impl TrainOptions {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.dmp.validate()?;
        check("smoothing_window", self.smoothing_window, Range::closed(0.0, 2.0))
    }
}

/// Position, velocity and acceleration of a demonstration, smoothed.
struct Derivatives {
    y: Vec<Vec3>,
    v: Vec<Vec3>,
    a: Vec<Vec3>,
}

/// Differentiates by local quadratic regression (a Savitzky-Golay filter generalised to
/// non-uniform sampling): around each sample, a least-squares parabola through the
/// samples within `±window/2` gives the smoothed position, velocity and acceleration.
/// Unlike finite differences it does not amplify sensor noise: the acceleration is a
/// weighted average over the whole window. At the ends the window is one-sided.
fn differentiate(t: &[f64], p: &[Vec3], window: f64) -> Derivatives {
    let n = t.len();
    let half = 0.5 * window;
    const MIN_SIDE: usize = 2;
    let mut out = Derivatives {
        y: Vec::with_capacity(n),
        v: Vec::with_capacity(n),
        a: Vec::with_capacity(n),
    };
    let (mut lo, mut hi) = (0usize, 0usize);
    for k in 0..n {
        while t[k] - t[lo] > half && lo + MIN_SIDE < k {
            lo += 1;
        }
        hi = hi.max(k);
        while hi + 1 < n && (t[hi + 1] - t[k] <= half || hi < k + MIN_SIDE) {
            hi += 1;
        }
        // At least five points in all: extend a one-sided window at the ends.
        let (mut a, mut b) = (lo, hi);
        while b - a < 2 * MIN_SIDE {
            if a > 0 {
                a -= 1;
            } else if b + 1 < n {
                b += 1;
            } else {
                break;
            }
        }
        let scale = (t[k] - t[a]).max(t[b] - t[k]);
        let mut s = [0.0f64; 5];
        let mut r = [Vec3::zeros(); 3];
        for j in a..=b {
            let u = (t[j] - t[k]) / scale;
            let u2 = u * u;
            s[0] += 1.0;
            s[1] += u;
            s[2] += u2;
            s[3] += u2 * u;
            s[4] += u2 * u2;
            r[0] += p[j];
            r[1] += p[j] * u;
            r[2] += p[j] * u2;
        }
        let m = Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]);
        // Five or more distinct abscissae make the normal matrix positive definite.
        let inv = m.try_inverse().unwrap_or_else(Matrix3::zeros);
        let coef = |row: usize| r[0] * inv[(row, 0)] + r[1] * inv[(row, 1)] + r[2] * inv[(row, 2)];
        out.y.push(coef(0));
        out.v.push(coef(1) / scale);
        out.a.push(coef(2) * (2.0 / (scale * scale)));
    }
    out
}

/// Learns a DMP from `demo`: `tau_s` is the demonstration's duration, `y0` and `g` its
/// smoothed first and last positions.
///
/// For each sample, the forcing the DMP must produce follows from eq. (1) with
/// `tau = tau_s`: `f = tau_s^2 y_ddot - a_z (b_z (g - y) - tau_s y_dot)`, at the phase
/// `x = exp(-a_x t / tau_s)` (the canonical system (4) at constant tau). Each kernel's
/// weight is the locally weighted regression
/// `W^i_j = sum_k psi_i(x_k) xi_k f_kj / sum_k psi_i(x_k) xi_k^2` with `xi_k = x_k s_j`,
/// summed over the samples the kernel reaches. A kernel no sample reaches (sparse data)
/// takes the value of the sample nearest its centre.
pub fn train(demo: &Demonstration, opts: &TrainOptions) -> Result<DmpModel, ParamError> {
    opts.validate()?;
    let p = &opts.dmp;
    let t0 = demo.times()[0];
    let t: Vec<f64> = demo.times().iter().map(|t| t - t0).collect();
    let tau_s = demo.duration();
    let d = differentiate(&t, demo.positions(), opts.smoothing_window);
    let n = t.len();
    let y0 = d.y[0];
    let goal = d.y[n - 1];

    let mut scale = Vec3::zeros();
    for j in 0..3 {
        let (lo, hi) = demo
            .positions()
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| {
                (lo.min(q[j]), hi.max(q[j]))
            });
        let delta = goal[j] - y0[j];
        scale[j] = if delta.abs() >= 1e-3 && delta.abs() >= 0.1 * (hi - lo) {
            delta
        } else {
            1.0
        };
    }

    let x: Vec<f64> = t.iter().map(|t| (-p.a_x * t / tau_s).exp()).collect();
    let f: Vec<Vec3> = (0..n)
        .map(|k| {
            d.a[k] * (tau_s * tau_s) - ((goal - d.y[k]) * p.b_z - d.v[k] * tau_s) * p.a_z
        })
        .collect();

    let basis = KernelBasis::new(p.kernels, p.a_x);
    let mut weights = Vec::with_capacity(basis.len());
    for i in 0..basis.len() {
        let c = basis.centres()[i];
        let reach = basis.reach(i);
        // x decreases with k: samples within reach form one contiguous run.
        let first = x.partition_point(|&xk| xk > c + reach);
        let last = x.partition_point(|&xk| xk >= c - reach);
        let mut num = Vec3::zeros();
        let mut den = 0.0;
        for k in first..last {
            let psi = basis.psi(i, x[k]);
            num += f[k] * (psi * x[k]);
            den += psi * x[k] * x[k];
        }
        let w = if den > 1e-200 {
            num / den
        } else {
            let k = nearest(&x, c);
            f[k] / x[k]
        };
        weights.push(w.component_div(&scale));
    }

    Ok(DmpModel {
        params: *p,
        tau_s,
        y0,
        goal,
        scale,
        basis,
        weights,
        training: TrainingInfo {
            samples: n,
            smoothing_window: opts.smoothing_window,
            rms_error: 0.0,
        },
    })
}

/// Trains, then measures the rollout against the demonstration and records it in
/// [`TrainingInfo::rms_error`].
pub fn train_and_evaluate(
    demo: &Demonstration,
    opts: &TrainOptions,
) -> Result<DmpModel, ParamError> {
    let mut model = train(demo, opts)?;
    model.training.rms_error = rms_error(&model, demo);
    Ok(model)
}

fn nearest(x: &[f64], c: f64) -> usize {
    let j = x.partition_point(|&xk| xk > c);
    if j == 0 {
        0
    } else if j >= x.len() || (x[j - 1] - c).abs() < (x[j] - c).abs() {
        j - 1
    } else {
        j
    }
}

/// RMS distance, m, between the demonstration and the model's autonomous rollout at the
/// demonstration's sample times (integrated in sub-steps of at most 1 ms).
pub fn rms_error(model: &DmpModel, demo: &Demonstration) -> f64 {
    let mut dmp = Dmp::new(model.clone());
    let t = demo.times();
    let mut sum = (demo.positions()[0] - dmp.position()).norm_squared();
    for k in 1..t.len() {
        let span = t[k] - t[k - 1];
        let sub = (span / 1e-3).ceil().max(1.0);
        for _ in 0..sub as usize {
            dmp.advance(model.tau_s, 1.0, span / sub);
        }
        sum += (demo.positions()[k] - dmp.position()).norm_squared();
    }
    (sum / t.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differentiation_is_exact_for_parabolas_on_non_uniform_grids() {
        let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.01 + 0.003 * (i as f64).sin()).collect();
        let p: Vec<Vec3> = t
            .iter()
            .map(|&t| Vec3::new(1.0 + 2.0 * t - 3.0 * t * t, 0.5 * t * t, -t))
            .collect();
        let d = differentiate(&t, &p, 0.1);
        for k in 0..t.len() {
            let tk = t[k];
            assert!((d.y[k] - p[k]).norm() < 1e-9);
            assert!((d.v[k] - Vec3::new(2.0 - 6.0 * tk, tk, -1.0)).norm() < 1e-8);
            assert!((d.a[k] - Vec3::new(-6.0, 1.0, 0.0)).norm() < 1e-6);
        }
    }

    #[test]
    fn differentiation_attenuates_noise() {
        // White noise of 0.1 mm: second differences would give accelerations of
        // ~ 2 * 1e-4 / 1e-6 = 200 m/s^2; the 41-sample fit must stay far below that.
        let mut state = 12345u64;
        let mut noise = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state as f64 / u64::MAX as f64 - 0.5) * 2e-4 * 3f64.sqrt()
        };
        let t: Vec<f64> = (0..2000).map(|i| i as f64 * 1e-3).collect();
        let p: Vec<Vec3> = t.iter().map(|_| Vec3::new(noise(), noise(), noise())).collect();
        let d = differentiate(&t, &p, 0.04);
        let a_rms = (d.a[100..1900].iter().map(|a| a.norm_squared()).sum::<f64>() / 1800.0).sqrt();
        assert!(a_rms < 5.0, "acceleration noise {a_rms} m/s^2");
    }
}
