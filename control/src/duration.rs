//! Duration adaptation, eqs. (5)-(6): the DMP's tau synchronizes with the user.

use serde::{Deserialize, Serialize};

use crate::error::{Range, check, check_less};
use crate::{ParamError, Vec3};

/// Which timing law drives the DMP's evolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TimingLaw {
    /// The paper's duration adaptation, eqs. (5)-(6). The default.
    #[default]
    Synchronized,
    /// The classic baseline of section III.A: constant `tau = tau_s` and the phase-stopping
    /// canonical system `tau x_dot = -a_x x / (1 + n_x |p - y|)`.
    PhaseStopping,
    /// Plain DMP: constant `tau = tau_s`, eq. (4) unmodified.
    Fixed,
}

/// Parameters of the timing law. Defaults: TABLE I, plus the guards the paper leaves
/// implicit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimingParams {
    /// Which law. Default `synchronized`.
    pub law: TimingLaw,
    /// `a_tau` of eq. (5). Unit: 1/s. Range (0, 1e5]. Default 800.
    pub a_tau: f64,
    /// `n_y` of eq. (6). Unit: s/m^2. Range [0, 1e9]. Default 1e5.
    pub n_y: f64,
    /// `epsilon` of eq. (5). Unit: 1. Range (0, 1e-3]. Default 1e-6.
    pub eps: f64,
    /// Guard: tau never falls below `tau_min_ratio * tau_s` (the DMP runs at most
    /// `1 / tau_min_ratio` times faster than demonstrated). Unit: 1. Range (0, 1). Default 0.1.
    pub tau_min_ratio: f64,
    /// Guard: tau never exceeds `tau_max_ratio * tau_s`. Unit: 1. Range (1, 1e9]. Default 1e4
    /// (the phase then advances 10^4 times slower: stopped for any practical purpose).
    pub tau_max_ratio: f64,
    /// `n_x` of the phase-stopping canonical system (used only by `phase_stopping`).
    /// Unit: 1/m. Range [0, 1e6]. Default 100 (1 cm of error halves the phase speed).
    pub n_x: f64,
}

impl Default for TimingParams {
    fn default() -> Self {
        Self {
            law: TimingLaw::Synchronized,
            a_tau: 800.0,
            n_y: 1e5,
            eps: 1e-6,
            tau_min_ratio: 0.1,
            tau_max_ratio: 1e4,
            n_x: 100.0,
        }
    }
}

impl TimingParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("timing.a_tau", self.a_tau, Range::open_closed(0.0, 1e5))?;
        check("timing.n_y", self.n_y, Range::closed(0.0, 1e9))?;
        check("timing.eps", self.eps, Range::open_closed(0.0, 1e-3))?;
        check(
            "timing.tau_min_ratio",
            self.tau_min_ratio,
            Range::open(0.0, 1.0),
        )?;
        check(
            "timing.tau_max_ratio",
            self.tau_max_ratio,
            Range::open_closed(1.0, 1e9),
        )?;
        check_less(
            "timing.tau_min_ratio",
            self.tau_min_ratio,
            "timing.tau_max_ratio",
            self.tau_max_ratio,
        )?;
        check("timing.n_x", self.n_x, Range::closed(0.0, 1e6))
    }
}

/// The duration adaptation law of eqs. (5)-(6):
///
/// ```text
/// xi      = 1 + n_y (p - y)^T y_dot                          (6)
/// tau_dot = a_tau (tau_s / (xi + eps) - tau)   if xi > 0     (5)
///           a_tau (tau_s / eps        - tau)   otherwise
/// tau(0)  = tau_s
/// ```
///
/// Discretization: over one period the target `tau*` of (5) is held, and tau moves
/// towards it exactly, `tau <- tau* + (tau - tau*) exp(-a_tau dt)`. Unlike forward Euler
/// (unstable for `a_tau dt > 2`, and at TABLE I's `a_tau = 800` already 0.8 at 1 kHz) this
/// never overshoots.
///
/// Guards: the target is clamped to `[tau_min, tau_max]` (see [`TimingParams`]), so tau
/// stays there and finite; `tau_s / eps` is a finite constant, so the second branch cannot
/// overflow; a NaN `xi` (only possible from non-finite inputs) holds tau.
#[derive(Debug, Clone)]
pub struct DurationAdapter {
    params: TimingParams,
    tau_s: f64,
    tau: f64,
}

impl DurationAdapter {
    /// A law for a movement of demonstrated duration `tau_s` (s); `tau(0) = tau_s`.
    pub fn new(params: TimingParams, tau_s: f64) -> Result<Self, ParamError> {
        params.validate()?;
        check("tau_s", tau_s, Range::POSITIVE)?;
        Ok(Self {
            params,
            tau_s,
            tau: tau_s,
        })
    }

    /// Back to `tau = tau_s`.
    pub fn reset(&mut self) {
        self.tau = self.tau_s;
    }

    /// Sets tau (s), clamped to its bounds. For parameter changes between periods.
    pub(crate) fn set_tau(&mut self, tau: f64) {
        let (lo, hi) = self.bounds();
        self.tau = tau.clamp(lo, hi);
    }

    /// The parameters.
    pub fn params(&self) -> &TimingParams {
        &self.params
    }

    /// Current duration tau, s.
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// Lower and upper bound of tau, s.
    pub fn bounds(&self) -> (f64, f64) {
        (
            self.params.tau_min_ratio * self.tau_s,
            self.params.tau_max_ratio * self.tau_s,
        )
    }

    /// `xi` of eq. (6) for tracking error `e = p - y` (m) and DMP velocity `y_dot` (m/s).
    pub fn xi(&self, e: &Vec3, y_dot: &Vec3) -> f64 {
        1.0 + self.params.n_y * e.dot(y_dot)
    }

    /// The target of eq. (5) for a given `xi`, with the guards applied.
    pub fn target(&self, xi: f64) -> f64 {
        if xi.is_nan() {
            return self.tau;
        }
        let raw = if xi > 0.0 {
            self.tau_s / (xi + self.params.eps)
        } else {
            self.tau_s / self.params.eps
        };
        let (lo, hi) = self.bounds();
        raw.clamp(lo, hi)
    }

    /// `tau_dot` of eq. (5) at the current tau, s/s.
    pub fn rate(&self, xi: f64) -> f64 {
        if self.params.law != TimingLaw::Synchronized {
            return 0.0;
        }
        self.params.a_tau * (self.target(xi) - self.tau)
    }

    /// Advances tau by `dt` (s) for this period's `xi`; returns the new tau. With a law
    /// other than `synchronized`, tau stays at `tau_s`.
    pub fn step(&mut self, xi: f64, dt: f64) -> f64 {
        if self.params.law == TimingLaw::Synchronized {
            let target = self.target(xi);
            self.tau = target + (self.tau - target) * (-self.params.a_tau * dt).exp();
        }
        self.tau
    }

    /// Multiplier of the phase speed: `1 / (1 + n_x |e|)` with phase stopping, else 1.
    pub fn phase_rate(&self, e_norm: f64) -> f64 {
        if self.params.law == TimingLaw::PhaseStopping {
            1.0 / (1.0 + self.params.n_x * e_norm)
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> DurationAdapter {
        DurationAdapter::new(TimingParams::default(), 13.7).unwrap()
    }

    #[test]
    fn no_error_keeps_tau_at_tau_s() {
        let mut d = law();
        for _ in 0..20_000 {
            d.step(1.0, 1e-3);
        }
        assert!((d.tau() - 13.7).abs() < 13.7 * 2e-6);
    }

    #[test]
    fn leading_shortens_lagging_lengthens() {
        let y_dot = Vec3::new(0.05, 0.0, 0.0);
        let mut lead = law();
        let mut lag = law();
        for _ in 0..100 {
            let xi = lead.xi(&Vec3::new(1e-4, 0.0, 0.0), &y_dot);
            lead.step(xi, 1e-3);
            let xi = lag.xi(&Vec3::new(-1e-4, 0.0, 0.0), &y_dot);
            lag.step(xi, 1e-3);
        }
        // xi = 1 +- 0.5: tau -> tau_s / 1.5 and tau_s / 0.5.
        assert!((lead.tau() - 13.7 / 1.5).abs() < 1e-3, "{}", lead.tau());
        assert!((lag.tau() - 13.7 / 0.5).abs() < 1e-3, "{}", lag.tau());
    }

    #[test]
    fn second_branch_is_finite_and_bounded() {
        let mut d = law();
        for xi in [0.0, -1.0, -1e300, f64::NEG_INFINITY] {
            d.reset();
            for _ in 0..1000 {
                d.step(xi, 1e-3);
            }
            let (_, hi) = d.bounds();
            assert!(d.tau().is_finite() && d.tau() <= hi && d.tau() > 13.7);
        }
        d.reset();
        d.step(f64::INFINITY, 1e-3);
        assert!(d.tau() >= d.bounds().0);
        d.reset();
        d.step(f64::NAN, 1e-3);
        assert_eq!(d.tau(), 13.7);
    }

    #[test]
    fn exact_step_never_overshoots_even_for_huge_steps() {
        let mut d = law();
        d.step(2.0, 10.0);
        assert!((d.tau() - 13.7 / (2.0 + 1e-6)).abs() < 1e-9);
    }

    #[test]
    fn other_laws_hold_tau() {
        let mut d = DurationAdapter::new(
            TimingParams {
                law: TimingLaw::PhaseStopping,
                ..TimingParams::default()
            },
            2.0,
        )
        .unwrap();
        d.step(-5.0, 1e-3);
        assert_eq!(d.tau(), 2.0);
        assert_eq!(d.rate(-5.0), 0.0);
        assert!((d.phase_rate(0.01) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn validation_names_the_field() {
        let p = TimingParams {
            tau_min_ratio: 2.0,
            ..TimingParams::default()
        };
        assert_eq!(
            DurationAdapter::new(p, 1.0).unwrap_err().field,
            "timing.tau_min_ratio"
        );
        assert_eq!(
            DurationAdapter::new(TimingParams::default(), 0.0)
                .unwrap_err()
                .field,
            "tau_s"
        );
    }
}
