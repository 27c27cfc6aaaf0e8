//! A disturbance observer in the impedance layer: what moves the arm besides the commanded
//! force and the person's measured force (residual joint friction, model errors), estimated
//! from the model of eq. (7) and cancelled, so that in free motion the arm tracks its
//! reference and the tracking error eq. (6) sees is the person's.
//!
//! ```text
//! r   = Lambda_p a + C_p v - F_c - (F_ext_hat - b)      a = (v - v_prev) / T
//! d^  <- d^ + (r - d^) (1 - exp(-2 pi f_o T))          first-order low-pass at f_o
//! F_o = -sat(d^, F_o_max)
//! ```
//!
//! `F_c` is the force commanded in the previous period (the one `a` is the response to), `b`
//! the external-force estimate's reading with nobody touching ([`DisturbanceObserver::set_bias`]).
//! The person's force is in `F_ext_hat` (the LWR4+'s joint torque sensors sit after the gears,
//! so the motor friction is not), so it cancels out of `r`: the observer leaves the person's
//! push to the impedance and to eq. (6).
//!
//! Its limit is the estimate's noise: whatever `F_ext_hat` carries that is not force, the
//! observer passes to the arm within its bandwidth. docs/control.md measures what that does
//! to eq. (6).

use crate::error::{Range, check};
use crate::impedance::CartesianModel;
use crate::{ParamError, Vec3};

/// Samples averaged for the bias when none was given: the first [`FALLBACK_TARE`] periods of
/// the cycle (0.1 s at 1 kHz).
pub const FALLBACK_TARE: u32 = 100;

/// The disturbance observer's state.
#[derive(Debug, Clone)]
pub struct DisturbanceObserver {
    cutoff_hz: f64,
    cap: f64,
    /// The external-force estimate's untouched reading, if known.
    bias: Option<Vec3>,
    /// The fallback tare: periods and sum of the residual without the bias.
    tare: (u32, Vec3),
    /// The last period's velocity and commanded force.
    last: Option<(Vec3, Vec3)>,
    estimate: Vec3,
    /// `(dt, 1 - exp(-2 pi f_o dt))` of the last step.
    gain: (f64, f64),
}

impl DisturbanceObserver {
    /// An observer at `cutoff_hz` (0: off) whose force is at most `cap` N.
    pub fn new(cutoff_hz: f64, cap: f64) -> Result<Self, ParamError> {
        check("impedance.observer_hz", cutoff_hz, Range::closed(0.0, 20.0))?;
        check("impedance.observer_cap", cap, Range::open_closed(0.0, 40.0))?;
        Ok(Self {
            cutoff_hz,
            cap,
            bias: None,
            tare: (0, Vec3::zeros()),
            last: None,
            estimate: Vec3::zeros(),
            gain: (f64::NAN, 0.0),
        })
    }

    /// Whether it runs.
    pub fn enabled(&self) -> bool {
        self.cutoff_hz > 0.0
    }

    /// The external-force estimate's reading with nobody touching (N): the bridge's mean over
    /// the idle rest before a cycle. Without it the observer tares itself on the cycle's
    /// first [`FALLBACK_TARE`] periods, with that many samples' noise left in its estimate.
    /// Kept across [`DisturbanceObserver::reset`]. A non-finite bias is none.
    pub fn set_bias(&mut self, bias: Vec3) {
        self.bias = bias.iter().all(|c| c.is_finite()).then_some(bias);
    }

    /// The bias in use, if one was given.
    pub fn bias(&self) -> Option<Vec3> {
        self.bias
    }

    /// Replaces the last period's commanded force with what the arm was actually sent (a
    /// force cap, an operator's push added by the caller).
    pub fn sent(&mut self, f: &Vec3) {
        if let Some((_, last)) = &mut self.last {
            *last = *f;
        }
    }

    /// Forgets the estimate and the last period (a new cycle); the bias is kept.
    pub fn reset(&mut self) {
        self.tare = (0, Vec3::zeros());
        self.last = None;
        self.estimate = Vec3::zeros();
    }

    /// The current estimate of the disturbance `d^`, N.
    pub fn estimate(&self) -> Vec3 {
        self.estimate
    }

    /// One period: the measured velocity `v` (m/s), the external-force estimate `f_ext` (N)
    /// and the model; returns the force that cancels the estimated disturbance, `F_o` (N).
    /// Zero while off, without a model, or before a previous period is known.
    pub fn step(
        &mut self,
        v: &Vec3,
        f_ext: &Vec3,
        model: Option<&CartesianModel>,
        dt: f64,
    ) -> Vec3 {
        let Some(model) = model.filter(|_| self.enabled()) else {
            self.last = None;
            return Vec3::zeros();
        };
        if let Some((v_prev, f_prev)) = self.last {
            let a = (v - v_prev) / dt;
            let residual = model.lambda * a + model.coriolis * v - f_prev - f_ext;
            match self.bias {
                Some(b) => self.filter(residual + b, dt),
                None if self.tare.0 < FALLBACK_TARE => {
                    self.tare.0 += 1;
                    self.tare.1 += residual;
                }
                None => {
                    let b = -self.tare.1 / f64::from(self.tare.0);
                    self.filter(residual + b, dt);
                }
            }
        }
        let n = self.estimate.norm();
        if n > self.cap {
            -self.estimate * (self.cap / n)
        } else {
            -self.estimate
        }
    }

    /// The force commanded this period, the observer's own included: the next period's
    /// acceleration is the response to it.
    pub fn commanded(&mut self, v: &Vec3, f_c: &Vec3) {
        if self.enabled() {
            self.last = Some((*v, *f_c));
        }
    }

    fn filter(&mut self, residual: Vec3, dt: f64) {
        if self.gain.0 != dt {
            self.gain = (
                dt,
                1.0 - (-2.0 * std::f64::consts::PI * self.cutoff_hz * dt).exp(),
            );
        }
        if residual.iter().all(|c| c.is_finite()) {
            self.estimate += (residual - self.estimate) * self.gain.1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn model() -> CartesianModel {
        CartesianModel {
            lambda: Matrix3::from_diagonal(&Vec3::new(7.4, 2.9, 3.0)),
            coriolis: Matrix3::zeros(),
        }
    }

    /// A point mass under a spring-damper towards a moving reference and a constant
    /// disturbance `d`: with the observer its tracking error goes to zero, without it the
    /// error is `d / k` (the analytic steady state); the estimate converges to `d`.
    fn track(cutoff: f64, d: Vec3, bias: Vec3) -> (Vec3, Vec3) {
        let m = model();
        let (k, c, dt) = (1000.0, 150.0, 1e-3);
        let mut o = DisturbanceObserver::new(cutoff, 40.0).unwrap();
        o.set_bias(bias);
        let (mut p, mut v) = (Vec3::zeros(), Vec3::new(0.05, 0.0, 0.0));
        let mut e = Vec3::zeros();
        for i in 0..20_000 {
            let y = Vec3::new(0.05 * i as f64 * dt, 0.0, 0.0);
            let y_dot = Vec3::new(0.05, 0.0, 0.0);
            e = p - y;
            // The sensor reads the bias (nobody touches): the observer must not take it for
            // a force on the arm.
            let f_o = o.step(&v, &bias, Some(&m), dt);
            let f = -e * k - (v - y_dot) * c + f_o;
            o.commanded(&v, &f);
            let a = m.lambda.try_inverse().unwrap() * (f + d);
            v += a * dt;
            p += v * dt;
        }
        (e, o.estimate())
    }

    #[test]
    fn a_constant_disturbance_is_estimated_and_cancelled() {
        let d = Vec3::new(-3.0, 1.0, 0.5);
        let bias = Vec3::new(1.0, -1.5, 0.8);
        let (off, _) = track(0.0, d, bias);
        assert!((off - d / 1000.0).norm() < 1e-6, "{off}");
        let (on, estimate) = track(1.0, d, bias);
        assert!(on.norm() < 1e-6, "{on}");
        assert!((estimate - d).norm() < 1e-6, "{estimate}");
    }

    #[test]
    fn without_a_bias_it_tares_itself_on_the_first_periods() {
        let d = Vec3::new(-3.0, 0.0, 0.0);
        let m = model();
        let mut o = DisturbanceObserver::new(1.0, 40.0).unwrap();
        let bias = Vec3::new(2.0, 0.0, 0.0);
        // At rest, nothing applied: the residual is the bias alone (its sign reversed); a
        // disturbance that appears after the tare is estimated in full.
        for i in 0..10_000 {
            let f_ext = bias;
            o.step(&Vec3::zeros(), &f_ext, Some(&m), 1e-3);
            // The arm is held: the commanded force balances the disturbance from 0.2 s on.
            let f = if i >= 200 { -d } else { Vec3::zeros() };
            o.commanded(&Vec3::zeros(), &f);
        }
        assert!((o.estimate() - d).norm() < 1e-6, "{}", o.estimate());
    }

    #[test]
    fn its_force_is_capped_and_off_means_nothing() {
        let m = model();
        let mut o = DisturbanceObserver::new(20.0, 5.0).unwrap();
        o.set_bias(Vec3::zeros());
        let mut f = Vec3::zeros();
        for _ in 0..1000 {
            f = o.step(&Vec3::zeros(), &Vec3::zeros(), Some(&m), 1e-3);
            o.commanded(&Vec3::zeros(), &Vec3::new(-30.0, 0.0, 0.0));
        }
        assert!((f.norm() - 5.0).abs() < 1e-9, "{f}");
        let mut off = DisturbanceObserver::new(0.0, 5.0).unwrap();
        for _ in 0..10 {
            assert_eq!(
                off.step(&Vec3::new(1.0, 0.0, 0.0), &Vec3::zeros(), Some(&m), 1e-3),
                Vec3::zeros()
            );
            off.commanded(&Vec3::zeros(), &Vec3::new(1.0, 0.0, 0.0));
        }
        assert_eq!(
            o.step(&Vec3::zeros(), &Vec3::zeros(), None, 1e-3),
            Vec3::zeros()
        );
    }

    #[test]
    fn bounds_are_checked_by_name() {
        assert_eq!(
            DisturbanceObserver::new(-1.0, 5.0).unwrap_err().field,
            "impedance.observer_hz"
        );
        assert_eq!(
            DisturbanceObserver::new(1.0, 0.0).unwrap_err().field,
            "impedance.observer_cap"
        );
    }
}
