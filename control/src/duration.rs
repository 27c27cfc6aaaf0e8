//! Duration adaptation, eqs. (5)-(6): the DMP's tau synchronizes with the user.

use serde::{Deserialize, Serialize};

use crate::error::{Range, check, check_less};
use nalgebra::SVector;

use crate::ParamError;

/// What one period of the duration law gives the rest of the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Advance {
    /// tau at the period's end, s.
    pub tau: f64,
    /// The constant tau that advances the DMP as far as tau's path over the period did:
    /// `dt / integral(1 / tau)` (trapezoid over the sub-steps), s.
    pub tau_effective: f64,
    /// The coupling `c` at the period's start (for xi of (6)), s.
    pub coupling: f64,
}

/// Implicit steps per control period of the literal law (see [`DurationAdapter::advance`]).
pub const TAU_SUBSTEPS: usize = 8;

/// Which timing law drives the DMP's evolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TimingLaw {
    /// The default. Eqs. (5)-(6) with two changes (docs/control.md): the along-path error
    /// enters only beyond a band that residual friction and tracking lag explain
    /// (`timing.lag_band`), a band that is closed for a lag while a person's force is felt
    /// (`timing.touch_hold`), and xi measures it against the DMP's speed at the demonstrated
    /// timing, `z / tau_s`, instead of its current speed `z / tau`. Without a person tau
    /// stays at tau_s on an arm that lags its reference; a person who leads drives
    /// `tau_s / tau = xi`; a person who holds the arm stops the phase (xi <= 0).
    #[default]
    Robust,
    /// The paper's duration adaptation, eqs. (5)-(6), literally: every along-path error,
    /// whoever caused it, changes tau.
    Synchronized,
    /// The classic baseline of section III.A: constant `tau = tau_s` and the phase-stopping
    /// canonical system `tau x_dot = -a_x x / (1 + n_x |p - y|)`.
    PhaseStopping,
    /// Plain DMP: constant `tau = tau_s`, eq. (4) unmodified.
    Fixed,
}

impl TimingLaw {
    /// Every law, in documentation order.
    pub const ALL: [TimingLaw; 4] = [
        TimingLaw::Robust,
        TimingLaw::Synchronized,
        TimingLaw::PhaseStopping,
        TimingLaw::Fixed,
    ];

    /// The name used in configuration files and on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            TimingLaw::Robust => "robust",
            TimingLaw::Synchronized => "synchronized",
            TimingLaw::PhaseStopping => "phase_stopping",
            TimingLaw::Fixed => "fixed",
        }
    }

    /// Whether this law adapts tau (eq. (5)).
    pub fn adapts_tau(self) -> bool {
        matches!(self, TimingLaw::Robust | TimingLaw::Synchronized)
    }
}

/// Parameters of the timing law. Defaults: TABLE I, plus the guards the paper leaves
/// implicit and the band of the robust law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimingParams {
    /// Which law. Default `robust`.
    pub law: TimingLaw,
    /// `a_tau` of eq. (5). Unit: 1/s. Range (0, 1e5]. Default 800.
    pub a_tau: f64,
    /// `n_y` of eq. (6). Unit: s/m^2. Range [0, 1e9]. Default 1e5.
    pub n_y: f64,
    /// `epsilon` of eq. (5). Unit: 1. Range (0, 1e-3]. Default 1e-6.
    pub eps: f64,
    /// Half-width of the along-path band the `robust` law ignores: the lead or lag of the
    /// arm along its reference that nobody's intent explains (residual joint friction,
    /// unmodelled inertia). Unit: m. Range [0, 0.05]. Default 0.003: the largest lag the
    /// simulated LWR4+ shows at full stiffness with 10 % of the identified joint friction
    /// (specs/lwr4.md 2.5), 2.3 mm, with margin (docs/control.md).
    pub lag_band: f64,
    /// How long the `robust` law's band stays closed after the conditioned human force was
    /// last non-zero. The force filter's output is zero unless someone pushes beyond its
    /// dead band, so while it is not the along-path error is the person's doing and counts
    /// in full, as in the paper's law: a person holding the arm stops the phase before the
    /// lag grows past the band. The hold bridges the moments a light grip dips back into the
    /// dead band (the arm stops pulling once the phase stops). Unit: s. Range [0, 10].
    /// Default 1 (docs/control.md: 0.3 and 0.5 s let the phase creep 3-4 % in the
    /// simulated repair's light hold).
    pub touch_hold: f64,
    /// A touch lighter than the force conditioning's dead band: the `robust` law also counts
    /// as a touch a change of the force estimate of more than this from its untouched level
    /// (a 2 Hz low-pass against a 0.05 Hz baseline tared at the cycle's start, which holds
    /// still while a touch is felt; [`crate::TouchDetector`]). A light grip of 3-5 N, which
    /// the 5 N dead band hides from the stiffness law, then stops the phase as soon as it
    /// is felt. Unit: N. Range [0, 100]; 0 turns the detector off (only the conditioned
    /// force counts). Default 2: the LWR4+'s estimate is noisy by 1.5 N per sample, 0.12 N
    /// after the 2 Hz filter, and its constant bias is tared (docs/control.md). With an
    /// orientation, a second detector feels the moment estimate at this taken to a moment at
    /// lambda_2's ratio (`rotation.lambda_2 / stiffness.lambda_2`: 0.2 Nm by default, under
    /// the 0.5 Nm rotational dead band), so a light twist stops the phase as a light grip does.
    pub touch_force: f64,
    /// Guard: tau never falls below `tau_min_ratio * tau_s` (the DMP runs at most
    /// `1 / tau_min_ratio` times faster than demonstrated). Unit: 1. Range (0, 1). Default 0.1.
    pub tau_min_ratio: f64,
    /// Guard: tau never exceeds `tau_max_ratio * tau_s`. Unit: 1. Range (1, 1e9]. Default 1e4
    /// (the phase then advances 10^4 times slower: stopped for any practical purpose). A
    /// guard against runaway values only: no figure relies on it (the discrete law is
    /// stable without it).
    pub tau_max_ratio: f64,
    /// `n_x` of the phase-stopping canonical system (used only by `phase_stopping`).
    /// Unit: 1/m. Range [0, 1e6]. Default 100 (1 cm of error halves the phase speed).
    pub n_x: f64,
}

impl Default for TimingParams {
    fn default() -> Self {
        Self {
            law: TimingLaw::Robust,
            a_tau: 800.0,
            n_y: 1e5,
            eps: 1e-6,
            lag_band: 3e-3,
            touch_hold: 1.0,
            touch_force: 2.0,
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
        check("timing.lag_band", self.lag_band, Range::closed(0.0, 0.05))?;
        check(
            "timing.touch_hold",
            self.touch_hold,
            Range::closed(0.0, 10.0),
        )?;
        check(
            "timing.touch_force",
            self.touch_force,
            Range::closed(0.0, 100.0),
        )?;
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
/// xi      = 1 + n_y (p - y)^T y_dot,   y_dot = z / tau           (6)
/// tau_dot = a_tau (tau_s / (xi + eps) - tau)   if xi > 0         (5)
///           a_tau (tau_s / eps        - tau)   otherwise
/// tau(0)  = tau_s
/// ```
///
/// Write `c = n_y (p - y)^T z` (s): then `xi = 1 + c / tau` depends on tau itself. The
/// `robust` law replaces `(p - y)^T z` by its part beyond the band,
/// `sign(e^T z) max(|e^T z| - lag_band |z|, 0)` (the along-path error less `lag_band`) while
/// nobody touches the arm, and by the whole `e^T z` of a lag (`e^T z < 0`) while the
/// conditioned human force is not zero or was not zero within the last `touch_hold` seconds,
/// and uses `xi = 1 + c / tau_s`, which does not depend on tau: its exponential step
/// `tau' = T + (tau - T) exp(-a_tau dt)` is exact.
///
/// Discretization of the literal law (docs/control.md derives it): over one period `e`
/// and `z` are held and tau solves the implicit exponential step
/// `tau' = E tau + (1 - E) T(tau')` with `E = exp(-a_tau dt)` and `T` the target of (5)
/// evaluated at the *new* tau. With `xi(tau') = 1 + c / tau'` this is a quadratic in tau'
/// whose larger root is the answer, in closed form. Its linearisation about the
/// equilibrium multiplies deviations by `E / (1 + (1 - E) |c| / tau_s) in (0, 1)`: it is
/// stable and never alternates in sign, for any `n_y`, error and `a_tau dt` (the old
/// zero-order hold of the target diverged once `|c| > 2.6 tau_s` at TABLE I's gains).
///
/// Guards: the target is clamped to `[tau_min, tau_max]` (see [`TimingParams`]), so tau
/// stays there and finite; a NaN input holds tau.
#[derive(Debug, Clone)]
pub struct DurationAdapter {
    params: TimingParams,
    tau_s: f64,
    tau: f64,
    /// `(dt, exp(-a_tau dt))` of the last step: the exponential is computed once per
    /// period length, not every period.
    decay: (f64, f64),
    /// Seconds the band stays closed: `touch_hold` from the last period with a non-zero
    /// conditioned force, counting down.
    touch: f64,
    /// A lower bound of tau besides `tau_min` (s), set each period by the controller's speed
    /// governor; 0 without one.
    floor: f64,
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
            decay: (0.0, 1.0),
            touch: 0.0,
            floor: 0.0,
        })
    }

    /// Back to `tau = tau_s`.
    pub fn reset(&mut self) {
        self.tau = self.tau_s;
        self.touch = 0.0;
        self.floor = 0.0;
    }

    /// A lower bound of tau (s), besides `tau_min` and below `tau_max`, for the controller's
    /// speed governor ([`crate::Controller::set_speed_limit`]): a law that adapts tau is
    /// raised to it at once, and its steps that follow stay above it. A NaN or a negative
    /// floor is none.
    pub fn set_floor(&mut self, floor: f64) {
        self.floor = if floor > 0.0 { floor } else { 0.0 };
        if self.params.law.adapts_tau() {
            let (lo, hi) = self.bounds();
            self.tau = self.tau.clamp(lo, hi);
        }
    }

    /// Whether the robust law counts the whole along-path error: a person's force was felt
    /// within the last `touch_hold` seconds.
    pub fn touched(&self) -> bool {
        self.touch > 0.0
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

    /// Lower and upper bound of tau, s: `[tau_min, tau_max]`, the lower one raised to the
    /// floor if one is set ([`DurationAdapter::set_floor`]).
    pub fn bounds(&self) -> (f64, f64) {
        let hi = self.params.tau_max_ratio * self.tau_s;
        let lo = (self.params.tau_min_ratio * self.tau_s).max(self.floor);
        (lo.min(hi), hi)
    }

    /// `c = n_y e_eff^T z` (s) for tracking error `e = p - y` (m) and the DMP's velocity
    /// state `z = tau y_dot` (m): the literal `e^T z` for `synchronized`, its part beyond
    /// the band for `robust`, 0 for the laws that do not adapt tau.
    ///
    /// `beta` is the tank's `beta(p_t)` of this period: the robust law counts a lag only as
    /// far as the added stiffness can act (`beta` of it), so that a robot the controller
    /// cannot pull (tank empty, only `k_c` left) is not waited for by a stopped DMP.
    /// `touched` (see [`DurationAdapter::touched`]) closes the band for a lag.
    ///
    /// Generic over the dimension: the controller passes 3-vectors for position alone, and
    /// the pose vectors `[p~; w_r e_r]` and `[z; w_r z_r]` when it holds an orientation too.
    pub fn coupling<const D: usize>(
        &self,
        e: &SVector<f64, D>,
        z: &SVector<f64, D>,
        beta: f64,
        touched: bool,
    ) -> f64 {
        let ez = e.dot(z);
        let effective = match self.params.law {
            TimingLaw::Synchronized => ez,
            TimingLaw::Robust => {
                // A touch closes the band for a lag only: a person holding the arm stops the
                // phase at once, while a lead still has to exceed the band. Otherwise the
                // arm's own overshoot of a phase just stopped (its momentum) would count as
                // the person leading and race the DMP.
                let band = if touched && ez < 0.0 {
                    0.0
                } else {
                    self.params.lag_band * z.norm()
                };
                let beyond = ez.signum() * (ez.abs() - band).max(0.0);
                if beyond < 0.0 { beyond * beta } else { beyond }
            }
            TimingLaw::PhaseStopping | TimingLaw::Fixed => 0.0,
        };
        self.params.n_y * effective
    }

    /// `xi` of eq. (6) for a coupling `c` (see [`DurationAdapter::coupling`]):
    /// `1 + c / tau` (the paper's `y_dot = z / tau`) for `synchronized`, `1 + c / tau_s`
    /// (the speed at the demonstrated timing) for `robust`.
    pub fn xi(&self, c: f64) -> f64 {
        self.xi_at(c, self.tau)
    }

    /// `xi` for a coupling `c` at duration `tau` (s).
    pub fn xi_at(&self, c: f64, tau: f64) -> f64 {
        if self.params.law == TimingLaw::Robust {
            1.0 + c / self.tau_s
        } else {
            1.0 + c / tau
        }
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

    /// `tau_dot` of the continuous law (5) at the current tau for coupling `c`, s/s.
    pub fn rate(&self, c: f64) -> f64 {
        if !self.params.law.adapts_tau() {
            return 0.0;
        }
        self.params.a_tau * (self.target(self.xi(c)) - self.tau)
    }

    /// Advances tau by `dt` (s) for this period's coupling `c` (held over the period);
    /// returns the new tau. Laws that do not adapt tau keep it at `tau_s`.
    pub fn step(&mut self, c: f64, dt: f64) -> f64 {
        if !self.params.law.adapts_tau() || c.is_nan() {
            return self.tau;
        }
        if self.decay.0 != dt {
            self.decay = (dt, (-self.params.a_tau * dt).exp());
        }
        if self.params.law == TimingLaw::Robust {
            // xi does not depend on tau: the target is constant over the period and the
            // exponential step is the exact solution of (5).
            // A floor raised above tau since the last step lifts it there at once.
            let target = self.target(self.xi(c));
            let (lo, hi) = self.bounds();
            self.tau = (target + (self.tau - target) * self.decay.1).clamp(lo, hi);
            return self.tau;
        }
        self.tau = implicit_step(
            self.tau,
            c,
            self.tau_s,
            self.params.eps,
            self.decay.1,
            self.bounds(),
        );
        self.tau
    }

    /// One control period of (5)-(6) for the robot's error `e = p - y` (m) and velocity
    /// `v` (m/s) measured at the period's start, the DMP's velocity state `z` (m), the
    /// tank's `beta` and the conditioned human force's norm `force` (N; any value above zero
    /// is a touch, see [`TimingParams::touch_hold`]).
    ///
    /// Over the period the robot moves on at `v` and the reference at `z / tau`:
    /// `e(s) = e + (v - z / tau) s`. The literal law, whose xi reacts to that within a
    /// period, takes [`TAU_SUBSTEPS`] implicit steps with the error at each one's midpoint;
    /// the robust law takes its exact step with the error at the period's midpoint.
    ///
    /// Like [`DurationAdapter::coupling`], generic over the dimension: position alone, or the
    /// pose with the velocity `[v; w_r omega]`.
    pub fn advance<const D: usize>(
        &mut self,
        e: &SVector<f64, D>,
        v: &SVector<f64, D>,
        z: &SVector<f64, D>,
        (beta, force): (f64, f64),
        dt: f64,
    ) -> Advance {
        let tau0 = self.tau;
        if force > 0.0 {
            self.touch = self.params.touch_hold.max(dt);
        } else if !force.is_nan() {
            self.touch = (self.touch - dt).max(0.0);
        }
        let touched = self.touched();
        let c0 = self.coupling(e, z, beta, touched);
        let mut inverse_integral = 0.0;
        match self.params.law {
            TimingLaw::Synchronized => {
                let h = dt / TAU_SUBSTEPS as f64;
                for j in 0..TAU_SUBSTEPS {
                    let before = self.tau;
                    let e_j = e + (v - z / before) * ((j as f64 + 0.5) * h);
                    let c = self.coupling(&e_j, z, beta, touched);
                    let after = self.step(c, h);
                    inverse_integral += 0.5 * h * (1.0 / before + 1.0 / after);
                }
            }
            TimingLaw::Robust => {
                let e_mid = e + (v - z / tau0) * (0.5 * dt);
                let c = self.coupling(&e_mid, z, beta, touched);
                let after = self.step(c, dt);
                inverse_integral = 0.5 * dt * (1.0 / tau0 + 1.0 / after);
            }
            TimingLaw::PhaseStopping | TimingLaw::Fixed => inverse_integral = dt / tau0,
        }
        Advance {
            tau: self.tau,
            tau_effective: dt / inverse_integral,
            coupling: c0,
        }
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

/// One implicit exponential step of (5) with `xi = 1 + c / tau'`:
/// `tau' = E tau + (1 - E) clamp(T(tau'), lo, hi)`, `T(t) = tau_s t / ((1 + eps) t + c)`.
///
/// Multiplying by `(1 + eps) tau' + c` gives `b tau'^2 + B tau' - E tau c = 0` with
/// `b = 1 + eps`, `B = c - E b tau - (1 - E) tau_s`. Its larger root is the one on the
/// `xi > 0` branch (for `c < 0` the quadratic is negative at `tau' = -c / b`, where
/// `xi = 0`); it is computed without cancellation. When that root's target falls outside
/// `[lo, hi]`, the clamped target is the fixed point instead.
fn implicit_step(tau: f64, c: f64, tau_s: f64, eps: f64, e: f64, (lo, hi): (f64, f64)) -> f64 {
    let towards = |target: f64| (e * tau + (1.0 - e) * target).clamp(lo, hi);
    if c == f64::INFINITY {
        return towards(lo);
    }
    if c == f64::NEG_INFINITY {
        return towards(hi);
    }
    let b = 1.0 + eps;
    let big_b = c - e * b * tau - (1.0 - e) * tau_s;
    let disc = (big_b * big_b + 4.0 * b * e * tau * c).max(0.0);
    let root = disc.sqrt();
    let t = if big_b <= 0.0 {
        (root - big_b) / (2.0 * b)
    } else {
        2.0 * e * tau * c / (big_b + root)
    };
    let target = tau_s * t / (b * t + c);
    if !t.is_finite() || !target.is_finite() || target > hi || b * t + c <= 0.0 {
        towards(hi)
    } else if target < lo {
        towards(lo)
    } else {
        t.clamp(lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec3;

    fn law_of(law: TimingLaw) -> DurationAdapter {
        DurationAdapter::new(
            TimingParams {
                law,
                ..TimingParams::default()
            },
            13.7,
        )
        .unwrap()
    }

    fn law() -> DurationAdapter {
        law_of(TimingLaw::Synchronized)
    }

    #[test]
    fn no_error_keeps_tau_at_tau_s() {
        for l in [TimingLaw::Synchronized, TimingLaw::Robust] {
            let mut d = law_of(l);
            for _ in 0..20_000 {
                d.step(0.0, 1e-3);
            }
            assert!((d.tau() - 13.7).abs() < 13.7 * 2e-6, "{l:?}: {}", d.tau());
        }
    }

    #[test]
    fn leading_shortens_lagging_lengthens_to_the_fixed_points() {
        // With xi = 1 + c / tau the fixed point of (5) is tau = (tau_s - c) / (1 + eps).
        let mut lead = law();
        let mut lag = law();
        for _ in 0..100 {
            lead.step(4.0, 1e-3);
            lag.step(-40.0, 1e-3);
        }
        assert!(
            (lead.tau() - 9.7 / (1.0 + 1e-6)).abs() < 1e-6,
            "{}",
            lead.tau()
        );
        assert!(
            (lag.tau() - 53.7 / (1.0 + 1e-6)).abs() < 1e-6,
            "{}",
            lag.tau()
        );
    }

    #[test]
    fn a_held_input_converges_without_alternating() {
        // The case that made the zero-order hold oscillate: |c| far above 2.6 tau_s.
        for c in [-1e2, -1e4, -1e6, 5.0, 13.0, 1e3] {
            let mut d = law();
            let mut last = d.tau();
            let mut last_delta = 0.0f64;
            for i in 0..3000 {
                let tau = d.step(c, 1e-3);
                let delta = tau - last;
                // Converged to rounding: a last-bit wobble is not an oscillation.
                let delta = if delta.abs() < 1e-12 * tau {
                    0.0
                } else {
                    delta
                };
                assert!(
                    delta * last_delta >= 0.0,
                    "c = {c}: delta-tau changed sign at period {i}"
                );
                if delta != 0.0 {
                    last_delta = delta;
                }
                last = tau;
            }
            let (lo, hi) = d.bounds();
            let fixed = ((13.7 - c) / (1.0 + 1e-6)).clamp(lo, hi);
            assert!(
                (d.tau() - fixed).abs() < 1e-6 * fixed,
                "c = {c}: {}",
                d.tau()
            );
        }
    }

    #[test]
    fn extreme_couplings_stay_finite_and_bounded() {
        let mut d = law();
        let (lo, hi) = d.bounds();
        for c in [-1e300, f64::NEG_INFINITY, 1e300, f64::INFINITY, f64::MAX] {
            d.reset();
            for _ in 0..1000 {
                d.step(c, 1e-3);
            }
            assert!(d.tau().is_finite() && d.tau() >= lo && d.tau() <= hi, "{c}");
        }
        d.reset();
        d.step(f64::NAN, 1e-3);
        assert_eq!(d.tau(), 13.7);
    }

    #[test]
    fn a_huge_step_lands_on_the_fixed_point() {
        let mut d = law();
        d.step(-13.7, 10.0);
        assert!((d.tau() - 27.4 / (1.0 + 1e-6)).abs() < 1e-9, "{}", d.tau());
    }

    #[test]
    fn the_robust_law_ignores_the_band_and_passes_the_rest() {
        let d = law_of(TimingLaw::Robust);
        let z = Vec3::new(0.5, 0.0, 0.0);
        // A 2.5 mm lag, inside the 3 mm band: no coupling.
        assert_eq!(
            d.coupling(&Vec3::new(-2.5e-3, 0.0, 0.0), &z, 1.0, false),
            0.0
        );
        // Normal errors never couple.
        assert_eq!(d.coupling(&Vec3::new(0.0, 0.01, 0.0), &z, 1.0, false), 0.0);
        // 5 mm of lead or lag: 2 mm beyond the band, as the paper's law would see 2 mm.
        let c = d.coupling(&Vec3::new(5e-3, 0.0, 0.0), &z, 1.0, false);
        assert!((c - 1e5 * 2e-3 * 0.5).abs() < 1e-9, "{c}");
        let c = d.coupling(&Vec3::new(-5e-3, 0.0, 0.0), &z, 1.0, false);
        assert!((c + 1e5 * 2e-3 * 0.5).abs() < 1e-9, "{c}");
        // xi against the demonstrated timing: tau_s / tau settles at xi, and a lag of more
        // than tau_s / n_y beyond the band stops the phase (tau at its guard).
        let mut lead = law_of(TimingLaw::Robust);
        let mut hold = law_of(TimingLaw::Robust);
        for _ in 0..100 {
            lead.step(0.5 * 13.7, 1e-3);
            hold.step(-2.0 * 13.7, 1e-3);
        }
        assert!((13.7 / lead.tau() - 1.5).abs() < 1e-5, "{}", lead.tau());
        assert!(hold.tau() > 0.99 * hold.bounds().1, "{}", hold.tau());
        // A person's touch closes the band: the whole 2.5 mm lag counts, as in the paper's law.
        let c = d.coupling(&Vec3::new(-2.5e-3, 0.0, 0.0), &z, 1.0, true);
        assert!((c + 1e5 * 2.5e-3 * 0.5).abs() < 1e-9, "{c}");
        let literal = law().coupling(&Vec3::new(-1.5e-3, 0.0, 0.0), &z, 1.0, false);
        assert!((literal + 1e5 * 1.5e-3 * 0.5).abs() < 1e-9);
    }

    #[test]
    fn a_touch_closes_the_band_for_touch_hold_after_the_force_is_gone() {
        let mut d = law_of(TimingLaw::Robust);
        let (e, v, z) = (
            Vec3::new(-2.5e-3, 0.0, 0.0),
            Vec3::zeros(),
            Vec3::new(0.5, 0.0, 0.0),
        );
        // Untouched, a 2.5 mm lag is inside the band: tau stays.
        for _ in 0..100 {
            d.advance(&e, &v, &z, (1.0, 0.0), 1e-3);
        }
        assert!(!d.touched() && (d.tau() - 13.7).abs() < 1e-4);
        // One period with 0.2 N past the dead band: the lag counts (c = -125 s, xi < 0) and
        // keeps counting for touch_hold = 1 s (1000 periods) without force, then the band is
        // back.
        let a = d.advance(&e, &v, &z, (1.0, 0.2), 1e-3);
        assert!((a.coupling + 125.0).abs() < 1e-9, "{}", a.coupling);
        for i in 0..999 {
            d.advance(&e, &v, &z, (1.0, 0.0), 1e-3);
            assert!(d.touched(), "period {i}");
        }
        assert!(d.tau() > 0.99 * d.bounds().1, "stopped: {}", d.tau());
        let a = d.advance(&e, &v, &z, (1.0, 0.0), 1e-3);
        assert!(!d.touched() && a.coupling == 0.0);
        d.advance(&e, &v, &z, (1.0, 0.3), 1e-3);
        d.reset();
        assert!(!d.touched());
        // The paper's law has no band, touched or not.
        let mut literal = law();
        let a = literal.advance(&e, &v, &z, (1.0, 0.0), 1e-3);
        assert!((a.coupling + 125.0).abs() < 1e-9);
    }

    #[test]
    fn a_touch_leaves_the_band_in_place_for_a_lead() {
        let mut d = law_of(TimingLaw::Robust);
        let z = Vec3::new(0.5, 0.0, 0.0);
        // Touched, a 2.5 mm lead (the arm's momentum past a phase the grip just stopped) is
        // inside the band: no coupling, tau stays.
        let lead = Vec3::new(2.5e-3, 0.0, 0.0);
        for _ in 0..100 {
            let a = d.advance(&lead, &Vec3::zeros(), &z, (1.0, 0.5), 1e-3);
            assert_eq!(a.coupling, 0.0);
        }
        assert!(d.touched() && (d.tau() - 13.7).abs() < 1e-4, "{}", d.tau());
        // A lead beyond the band counts, touched or not: 4 mm is 1 mm past the 3 mm band.
        let a = d.advance(
            &Vec3::new(4e-3, 0.0, 0.0),
            &Vec3::zeros(),
            &z,
            (1.0, 0.5),
            1e-3,
        );
        let expected = 1e5 * (4e-3 - 3e-3) * 0.5;
        assert!((a.coupling - expected).abs() < 1e-6, "{}", a.coupling);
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
        assert_eq!(
            d.coupling(
                &Vec3::new(1.0, 0.0, 0.0),
                &Vec3::new(1.0, 0.0, 0.0),
                1.0,
                true
            ),
            0.0
        );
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
        let p = TimingParams {
            lag_band: 0.1,
            ..TimingParams::default()
        };
        assert_eq!(
            DurationAdapter::new(p, 1.0).unwrap_err().field,
            "timing.lag_band"
        );
        assert_eq!(
            DurationAdapter::new(TimingParams::default(), 0.0)
                .unwrap_err()
                .field,
            "tau_s"
        );
    }
}
