//! Variable stiffness, eqs. (12)-(15), and the conditioning of the force that enters (14).

use serde::{Deserialize, Serialize};

use crate::error::{Range, check};
use crate::{ParamError, Vec3};

/// Parameters of the stiffness law. Defaults: TABLE I and `k(0) = 1000` of section V.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StiffnessParams {
    /// `k_max`, the largest added stiffness. Unit: N/m. Range (0, 1e5]. Default 2000.
    pub k_max: f64,
    /// `k_f`, gain of the stiffness rate (14). Unit: sqrt(N/m)/s. Range [0, 1e4]. Default 12.
    pub k_f: f64,
    /// `w_min` of (15), sets the rise rate at k = 0. Unit: sqrt(N/m). Range [0, 1e4]. Default 5.
    pub w_min: f64,
    /// `lambda_1`, tracking-error threshold of (14). Unit: m. Range (0, 10]. Default 0.1.
    pub lambda_1: f64,
    /// `lambda_2`, external-force threshold of (14). Unit: N. Range (0, 1e4]. Default 70.
    pub lambda_2: f64,
    /// `k(0)`, the added stiffness at the start of a cycle. Unit: N/m. Range [0, k_max].
    /// Default 1000.
    pub k_init: f64,
}

impl Default for StiffnessParams {
    fn default() -> Self {
        Self {
            k_max: 2000.0,
            k_f: 12.0,
            w_min: 5.0,
            lambda_1: 0.1,
            lambda_2: 70.0,
            k_init: 1000.0,
        }
    }
}

impl StiffnessParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("stiffness.k_max", self.k_max, Range::open_closed(0.0, 1e5))?;
        check("stiffness.k_f", self.k_f, Range::closed(0.0, 1e4))?;
        check("stiffness.w_min", self.w_min, Range::closed(0.0, 1e4))?;
        check(
            "stiffness.lambda_1",
            self.lambda_1,
            Range::open_closed(0.0, 10.0),
        )?;
        check(
            "stiffness.lambda_2",
            self.lambda_2,
            Range::open_closed(0.0, 1e4),
        )?;
        check(
            "stiffness.k_init",
            self.k_init,
            Range::closed(0.0, self.k_max),
        )
    }
}

/// The variable stiffness `K_v = k I` of eqs. (12)-(15):
///
/// ```text
/// k_dot = max(w, 0)  if k = 0;   w  if 0 < k < k_max;   min(w, 0)  if k = k_max   (13)
/// w     = k_f f(k) (1 - (k / k_c) |F_p| / lambda_2 - |p~| / lambda_1)              (14)
/// f(k)  = sqrt(k) + w_min                                                         (15)
/// ```
///
/// Discretization: forward Euler followed by clamping to `[0, k_max]`, which realizes the
/// three cases of (13) exactly at the bounds. `k_c` is the constant stiffness of the
/// impedance law (10).
#[derive(Debug, Clone)]
pub struct VariableStiffness {
    params: StiffnessParams,
    k_c: f64,
    k: f64,
}

impl VariableStiffness {
    /// A law with constant stiffness `k_c` (N/m, positive); `k` starts at `k_init`.
    pub fn new(params: StiffnessParams, k_c: f64) -> Result<Self, ParamError> {
        params.validate()?;
        check("impedance.k_c", k_c, Range::POSITIVE)?;
        Ok(Self {
            params,
            k_c,
            k: params.k_init,
        })
    }

    /// Back to `k = k_init`.
    pub fn reset(&mut self) {
        self.k = self.params.k_init;
    }

    /// Sets k (N/m), clamped to `[0, k_max]`. For parameter changes between periods.
    pub(crate) fn set_k(&mut self, k: f64) {
        self.k = k.clamp(0.0, self.params.k_max);
    }

    /// The parameters.
    pub fn params(&self) -> &StiffnessParams {
        &self.params
    }

    /// Current added stiffness k, N/m, in `[0, k_max]`.
    pub fn k(&self) -> f64 {
        self.k
    }

    /// `w` of eq. (14) for force norm `f_norm` (N) and error norm `e_norm` (m).
    pub fn w(&self, f_norm: f64, e_norm: f64) -> f64 {
        let p = &self.params;
        p.k_f
            * (self.k.sqrt() + p.w_min)
            * (1.0 - self.k / self.k_c * f_norm / p.lambda_2 - e_norm / p.lambda_1)
    }

    /// Advances k by `dt` (s); returns the new k. Non-finite inputs hold k.
    pub fn step(&mut self, f_norm: f64, e_norm: f64, dt: f64) -> f64 {
        let w = self.w(f_norm, e_norm);
        if w.is_finite() {
            self.k = (self.k + w * dt).clamp(0.0, self.params.k_max);
        }
        self.k
    }
}

/// How the measured external force is conditioned before it enters eq. (14).
///
/// Why: at `k = k_max` the force term of (14) is `(k_max / k_c) |F| / lambda_2 = |F| / 0.35 N`,
/// so a raw force estimate with the LWR4+'s typical bias and noise (2-3 N, see
/// specs/lwr4.md section 3.4) would hold the stiffness near zero in free motion.
/// Defaults: a first-order low-pass at 5 Hz (voluntary human motion lies below it; white
/// noise of 1.5 N at 1 kHz leaves about 0.2 N per axis) and a radial dead band of 5 N
/// (above the bias plus several standard deviations of the filtered noise), so that k
/// reaches k_max in free motion while a deliberate push of more than about 5.4 N starts
/// lowering it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceFilterParams {
    /// Low-pass cut-off. Unit: Hz. Range [0, 1000]; 0 disables the filter. Default 5.
    pub cutoff_hz: f64,
    /// Radial dead band: the force's norm is reduced by this much, and forces below it
    /// count as zero; the direction is kept. Unit: N. Range [0, 100]. Default 5.
    pub dead_band: f64,
}

impl Default for ForceFilterParams {
    fn default() -> Self {
        Self {
            cutoff_hz: 5.0,
            dead_band: 5.0,
        }
    }
}

impl ForceFilterParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check(
            "force_filter.cutoff_hz",
            self.cutoff_hz,
            Range::closed(0.0, 1000.0),
        )?;
        check(
            "force_filter.dead_band",
            self.dead_band,
            Range::closed(0.0, 100.0),
        )
    }
}

/// Low-pass filter and dead band for the force estimate (see [`ForceFilterParams`]).
///
/// The filter is the exact discretization of a first-order lag,
/// `f_lp <- f_lp + (1 - exp(-2 pi f_c dt)) (f - f_lp)`, starting from zero force. It is
/// not primed with the first sample: one raw sample carries the estimate's full noise
/// (1.5 N per axis on the LWR4+) and passed the dead band often enough to mark an
/// untouched cycle as pushed.
#[derive(Debug, Clone)]
pub struct ForceConditioner {
    params: ForceFilterParams,
    state: Vec3,
    /// The filter's gain for the last `dt`: `(dt, 1 - exp(-2 pi f_c dt))`.
    gain: (f64, f64),
}

impl ForceConditioner {
    /// A conditioner with validated parameters.
    pub fn new(params: ForceFilterParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            params,
            state: Vec3::zeros(),
            gain: (f64::NAN, 0.0),
        })
    }

    /// Forgets the filter state.
    pub fn reset(&mut self) {
        self.state = Vec3::zeros();
    }

    /// The parameters.
    pub fn params(&self) -> &ForceFilterParams {
        &self.params
    }

    /// Filters `f` (N) over `dt` (s) and applies the dead band; returns the conditioned
    /// force (N, same frame). Non-finite samples are skipped (the filter holds).
    pub fn step(&mut self, f: &Vec3, dt: f64) -> Vec3 {
        if f.iter().all(|c| c.is_finite()) {
            if self.params.cutoff_hz == 0.0 {
                self.state = *f;
            } else {
                if self.gain.0 != dt {
                    let decay = (-2.0 * std::f64::consts::PI * self.params.cutoff_hz * dt).exp();
                    self.gain = (dt, 1.0 - decay);
                }
                self.state += (f - self.state) * self.gain.1;
            }
        }
        let n = self.state.norm();
        if n <= self.params.dead_band {
            Vec3::zeros()
        } else {
            self.state * ((n - self.params.dead_band) / n)
        }
    }
}

/// Seconds of force samples averaged to tare the [`TouchDetector`] at a cycle's start.
pub const TOUCH_TARE_S: f64 = 0.1;
/// The [`TouchDetector`]'s signal filter, Hz.
pub const TOUCH_SIGNAL_HZ: f64 = 2.0;
/// The [`TouchDetector`]'s baseline filter, Hz, while no touch is felt.
pub const TOUCH_BASELINE_HZ: f64 = 0.05;
/// The baseline's filter while a touch is felt, Hz: a hold of a few seconds stays felt.
pub const TOUCH_BASELINE_FELT_HZ: f64 = 0.005;
/// Seconds of continuous feel after which the baseline follows at [`TOUCH_BASELINE_HZ`]
/// again, unless the force conditioning passes a push: what only the detector feels that long
/// is more likely an offset of the estimate than a hand (a model error that changed with the
/// pose, or a light force that was on the arm during the tare), and it is forgotten a few
/// seconds later instead of holding the band closed for good.
pub const TOUCH_FREEZE_S: f64 = 3.0;

/// Feels a touch lighter than the force conditioning's dead band (`timing.touch_force`).
///
/// The raw force estimate goes through a 2 Hz first-order low-pass (the signal) and a
/// 0.05 Hz one (the baseline); a touch is felt while the signal departs from the baseline by
/// more than `threshold`. Both start from the mean of the first [`TOUCH_TARE_S`] of
/// samples nobody pushed in (the force conditioning passing nothing), which tares the
/// estimate's constant bias (nothing is felt until then). The baseline holds still while
/// the conditioning passes a push, however long (a person guiding the arm for seconds), and
/// all but holds still while only this detector feels a touch, so a steady light grip stays
/// felt, for [`TOUCH_FREEZE_S`] at most: such an offset is forgotten after that, whatever
/// its cause. The signal's noise is the estimate's times `sqrt(a / (2 - a))`,
/// `a = 1 - exp(-2 pi 2 Hz dt)`: 1.5 N per sample is 0.12 N per axis at 1 kHz.
#[derive(Debug, Clone)]
pub struct TouchDetector {
    threshold: f64,
    signal: Vec3,
    baseline: Vec3,
    /// Seconds and sum of the tare's samples; the tare is over once `tared`.
    tare: (f64, Vec3, u32),
    tared: bool,
    /// Seconds the touch has been felt without a break.
    felt_for: f64,
    /// The filters' gains for the last `dt`: signal, baseline, baseline while felt.
    gains: (f64, [f64; 3]),
}

impl TouchDetector {
    /// A detector that feels a departure of more than `threshold` N (0: never).
    pub fn new(threshold: f64) -> Self {
        Self {
            threshold,
            signal: Vec3::zeros(),
            baseline: Vec3::zeros(),
            tare: (0.0, Vec3::zeros(), 0),
            tared: false,
            felt_for: 0.0,
            gains: (f64::NAN, [0.0; 3]),
        }
    }

    /// Forgets everything: the next samples tare it again.
    pub fn reset(&mut self) {
        *self = Self::new(self.threshold);
    }

    /// One period's raw force estimate `f` (N) over `dt` (s); returns how far beyond the
    /// threshold the departure is (N), 0 while nothing is felt. `pushed` says the force
    /// conditioning passes a push this period (beyond its dead band): the tare waits until
    /// nobody pushes, so that a person guiding the arm from the cycle's start is not taken
    /// for its untouched level. Non-finite samples are skipped.
    pub fn step(&mut self, f: &Vec3, dt: f64, pushed: bool) -> f64 {
        if self.threshold <= 0.0 || !(dt.is_finite() && dt > 0.0) {
            return 0.0;
        }
        if !f.iter().all(|c| c.is_finite()) {
            return self.excess();
        }
        if !self.tared {
            if pushed {
                self.tare = (0.0, Vec3::zeros(), 0);
                return 0.0;
            }
            let (t, sum, n) = &mut self.tare;
            *t += dt;
            *sum += f;
            *n += 1;
            if *t >= TOUCH_TARE_S {
                self.signal = *sum / f64::from(*n);
                self.baseline = self.signal;
                self.tared = true;
            }
            return 0.0;
        }
        if self.gains.0 != dt {
            let gain = |hz: f64| 1.0 - (-2.0 * std::f64::consts::PI * hz * dt).exp();
            self.gains = (
                dt,
                [
                    gain(TOUCH_SIGNAL_HZ),
                    gain(TOUCH_BASELINE_HZ),
                    gain(TOUCH_BASELINE_FELT_HZ),
                ],
            );
        }
        let [signal_gain, base_gain, felt_gain] = self.gains.1;
        self.signal += (f - self.signal) * signal_gain;
        // A push the conditioning passes is a person, never an offset: the baseline holds
        // still for as long as it lasts. What only this detector feels holds it for
        // TOUCH_FREEZE_S at most.
        if !pushed {
            let gain = if self.felt_for > 0.0 && self.felt_for < TOUCH_FREEZE_S {
                felt_gain
            } else {
                base_gain
            };
            self.baseline += (f - self.baseline) * gain;
        }
        let excess = self.excess();
        self.felt_for = if excess > 0.0 && !pushed {
            self.felt_for + dt
        } else {
            0.0
        };
        excess
    }

    fn excess(&self) -> f64 {
        if !self.tared {
            return 0.0;
        }
        ((self.signal - self.baseline).norm() - self.threshold).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rises_from_1000_to_2000_in_1_928_s() {
        // Closed form of dk/dt = k_f (sqrt k + w_min): t = (2 / k_f) [u - w_min ln(u + w_min)].
        let expected = 2.0
            * ((2000f64.sqrt() - 1000f64.sqrt())
                - 5.0 * ((2000f64.sqrt() + 5.0) / (1000f64.sqrt() + 5.0)).ln())
            / 12.0;
        assert!((expected - 1.928).abs() < 5e-4);
        let mut s = VariableStiffness::new(StiffnessParams::default(), 10.0).unwrap();
        let dt = 1e-3;
        let mut steps = 0;
        while s.k() < 2000.0 {
            s.step(0.0, 0.0, dt);
            steps += 1;
            assert!(steps < 10_000);
        }
        let t = steps as f64 * dt;
        assert!(
            (t - expected).abs() <= dt,
            "reached k_max at {t} s, expected {expected} s"
        );
    }

    #[test]
    fn force_and_error_lower_k_and_the_bounds_hold() {
        let mut s = VariableStiffness::new(StiffnessParams::default(), 10.0).unwrap();
        s.step(20.0, 0.0, 1e-3);
        assert!(s.k() < 1000.0);
        for _ in 0..1000 {
            s.step(50.0, 0.2, 1e-3);
        }
        assert_eq!(s.k(), 0.0);
        // At k = 0 only the error term can act, and it cannot push below zero.
        s.step(0.0, 0.5, 1e-3);
        assert_eq!(s.k(), 0.0);
        s.step(0.0, 0.0, 1e-3);
        assert!((s.k() - 12.0 * 5.0 * 1e-3).abs() < 1e-12);
    }

    #[test]
    fn conditioner_keeps_noise_inside_the_dead_band() {
        let mut c = ForceConditioner::new(ForceFilterParams::default()).unwrap();
        let mut state = 7u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0
        };
        let bias = Vec3::new(1.5, -1.0, 2.0);
        for _ in 0..10_000 {
            // Uniform noise with a standard deviation of 1.5 N per axis.
            let noise = Vec3::new(uniform(), uniform(), uniform()) * (1.5 * 3f64.sqrt());
            assert_eq!(c.step(&(bias + noise), 1e-3), Vec3::zeros());
        }
    }

    #[test]
    fn a_fresh_conditioners_first_sample_is_filtered_like_any_other() {
        // A 12 N outlier (bias plus 4 sigma of noise) as the very first sample: the lag
        // starts from zero, so after it the state is (1 - exp(-2 pi 5 1e-3)) 12 N = 0.37 N.
        let mut c = ForceConditioner::new(ForceFilterParams::default()).unwrap();
        assert_eq!(c.step(&Vec3::new(7.0, -7.0, 6.8), 1e-3), Vec3::zeros());
        c.reset();
        assert_eq!(c.step(&Vec3::new(7.0, -7.0, 6.8), 1e-3), Vec3::zeros());
        // A constant 30 N push is through the dead band within 60 ms (t = -ln(1 - 5/30) / (2 pi 5)
        // = 5.8 ms to reach 5 N).
        let mut out = Vec3::zeros();
        for _ in 0..60 {
            out = c.step(&Vec3::new(0.0, 30.0, 0.0), 1e-3);
        }
        assert!(out.y > 15.0, "{out:?}");
    }

    #[test]
    fn conditioner_passes_a_deliberate_push_minus_the_dead_band() {
        let mut c = ForceConditioner::new(ForceFilterParams::default()).unwrap();
        let mut out = Vec3::zeros();
        for _ in 0..2000 {
            out = c.step(&Vec3::new(0.0, 30.0, 0.0), 1e-3);
        }
        assert!((out - Vec3::new(0.0, 25.0, 0.0)).norm() < 1e-6);
    }

    /// Gaussian noise for the tests: a 64-bit LCG and Box-Muller.
    struct Noise(u64);
    impl Noise {
        fn uniform(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (a, b) = (self.uniform(), self.uniform());
            (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
        }
        fn vec(&mut self, sigma: f64) -> Vec3 {
            Vec3::new(self.normal(), self.normal(), self.normal()) * sigma
        }
    }

    const BIAS: [f64; 3] = [1.0, -1.5, 0.8];

    #[test]
    fn the_touch_detector_feels_nothing_in_a_minute_of_the_lwr4s_noise_and_bias() {
        let mut d = TouchDetector::new(2.0);
        let mut noise = Noise(7);
        let mut largest: f64 = 0.0;
        for _ in 0..60_000 {
            let f = Vec3::from(BIAS) + noise.vec(1.5);
            assert_eq!(d.step(&f, 1e-3, false), 0.0);
            largest = largest.max((d.signal - d.baseline).norm());
        }
        // The signal's noise: 1.5 N sqrt(a / (2 - a)) = 0.12 N per axis; nothing near 2 N.
        assert!(largest < 1.0, "{largest}");
        // A large constant bias from the start is tared away too.
        let mut d = TouchDetector::new(2.0);
        for _ in 0..10_000 {
            assert_eq!(d.step(&Vec3::new(10.0, 0.0, 0.0), 1e-3, false), 0.0);
        }
    }

    #[test]
    fn a_3_n_grip_is_felt_when_the_filters_say_held_while_it_lasts_and_gone_after() {
        let mut d = TouchDetector::new(2.0);
        let bias = Vec3::from(BIAS);
        for _ in 0..1000 {
            assert_eq!(d.step(&bias, 1e-3, false), 0.0);
        }
        // The step response of the two first-order filters, in closed form: the departure
        // is 3 N (exp(-w_b t) - exp(-w_s t)), which first exceeds 2 N after about 0.1 s.
        let w = |hz: f64| 2.0 * std::f64::consts::PI * hz;
        let (ws, wb) = (w(TOUCH_SIGNAL_HZ), w(TOUCH_BASELINE_HZ));
        let departure = |t: f64| 3.0 * ((-wb * t).exp() - (-ws * t).exp());
        let expected = (1..1000)
            .find(|i| departure(*i as f64 * 1e-3) > 2.0)
            .unwrap();
        let grip = bias + Vec3::new(0.0, 0.0, -3.0);
        let first = (1..=3000)
            .find(|_| d.step(&grip, 1e-3, false) > 0.0)
            .unwrap();
        assert!(
            (first as i64 - expected as i64).abs() <= 2,
            "felt after {first} ms, {expected} expected"
        );
        // Held for 3 s: felt all along (the baseline holds still while it is).
        for i in 0..3000 {
            assert!(
                d.step(&grip, 1e-3, false) > 0.0,
                "lost after {i} ms of the grip"
            );
        }
        // Let go: gone within 0.2 s, and not felt again.
        let gone = (1..=200).find(|_| d.step(&bias, 1e-3, false) == 0.0);
        assert!(gone.is_some());
        for _ in 0..5000 {
            assert_eq!(d.step(&bias, 1e-3, false), 0.0);
        }
    }

    #[test]
    fn an_offset_that_stays_is_forgotten_within_seconds() {
        // The estimate's bias turned with the wrist: a 4 N offset from then on. It is felt
        // like a grip, for the freeze and the baseline's catching up, then no longer.
        let mut d = TouchDetector::new(2.0);
        let bias = Vec3::from(BIAS);
        for _ in 0..1000 {
            d.step(&bias, 1e-3, false);
        }
        let turned = bias + Vec3::new(-4.0, 0.0, 0.0);
        let felt = (0..20_000)
            .filter(|_| d.step(&turned, 1e-3, false) > 0.0)
            .count();
        // The freeze (3 s), then the 0.05 Hz baseline: 4 exp(-w t) < 2 N after ln 2 / w.
        let catch_up = 2f64.ln() / (2.0 * std::f64::consts::PI * TOUCH_BASELINE_HZ);
        let most = ((TOUCH_FREEZE_S + catch_up + 0.2) * 1000.0) as usize;
        assert!(
            felt > 3000 && felt < most,
            "felt for {felt} ms, at most {most}"
        );
        assert_eq!(d.step(&turned, 1e-3, false), 0.0);
    }

    #[test]
    fn the_touch_detector_tares_first_skips_bad_samples_and_can_be_turned_off() {
        let mut d = TouchDetector::new(2.0);
        // The first 0.1 s are the tare: nothing is felt, whatever the force.
        for _ in 0..99 {
            assert_eq!(d.step(&Vec3::new(50.0, 0.0, 0.0), 1e-3, false), 0.0);
        }
        d.reset();
        for _ in 0..200 {
            d.step(&Vec3::zeros(), 1e-3, false);
        }
        for _ in 0..500 {
            d.step(&Vec3::new(f64::NAN, 0.0, 0.0), 1e-3, false);
        }
        assert_eq!(d.step(&Vec3::zeros(), 1e-3, false), 0.0);
        assert!(d.signal.iter().all(|c| c.is_finite()));
        // A push during the tare (a person guiding from the cycle's start) restarts it: the
        // untouched level is taken once nobody pushes, and the release is no touch.
        let mut d = TouchDetector::new(2.0);
        let bias = Vec3::from(BIAS);
        for _ in 0..2000 {
            assert_eq!(d.step(&(bias + Vec3::new(0.0, 20.0, 0.0)), 1e-3, true), 0.0);
        }
        for _ in 0..5000 {
            assert_eq!(d.step(&bias, 1e-3, false), 0.0);
        }
        assert!(d.step(&(bias + Vec3::new(0.0, 0.0, 4.0)), 1e-3, false) == 0.0);
        assert!((0..500).any(|_| d.step(&(bias + Vec3::new(0.0, 0.0, 4.0)), 1e-3, false) > 0.0));
        // A person guiding for 10 s (pushed all along), then letting go: nothing felt after.
        for _ in 0..10_000 {
            d.step(&(bias + Vec3::new(12.0, 0.0, 0.0)), 1e-3, true);
        }
        assert!((0..300).any(|_| d.step(&bias, 1e-3, false) == 0.0));
        assert!((0..5000).all(|_| d.step(&bias, 1e-3, false) == 0.0));
        let mut off = TouchDetector::new(0.0);
        for _ in 0..1000 {
            assert_eq!(off.step(&Vec3::new(0.0, 0.0, -50.0), 1e-3, false), 0.0);
        }
    }
}
