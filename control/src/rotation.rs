//! The orientation half of the controller (beyond the paper): eqs. (10) and (12)-(15) for
//! rotation, with their own parameters, and the weighting that lets the duration law (5)-(6)
//! see an orientation error.

use serde::{Deserialize, Serialize};

use crate::ParamError;
use crate::error::{Range, check};
use crate::stiffness::StiffnessParams;

/// The stiffest rotational impedance the LWR4+ holds, Nm/rad: `k_c + k_max` of
/// [`RotationParams`] may not exceed it (specs/lwr4.md 3.2, KUKA's documented 0-300 Nm/rad).
pub const MAX_TOTAL_ROTATIONAL_STIFFNESS: f64 = 300.0;

/// The lightest rotational inertia a moment of the controller acts on, kg m^2: link 7 about
/// the flange axis (specs/lwr4.md 2.3: 5e-5 kg m^2 for the link, 7e-5 with its share of the
/// wrist, the simulator's nominal figure).
pub const LIGHTEST_WRIST_INERTIA: f64 = 7e-5;

/// The largest rotational damping allowed, Nm s/rad: `d T / I_min < 2` for a 1 kHz loop
/// (`T` = 1 ms) on [`LIGHTEST_WRIST_INERTIA`], the bound beyond which a damper sampled once a
/// period makes the flange's roll oscillate instead of slowing it. The simulator's KUKA
/// layer evaluates the rotational impedance at its sub-steps, which is looser; a real arm
/// commanded in torque mode over FRI is not.
pub const MAX_ROTATIONAL_DAMPING: f64 = 0.14;

/// The rotational stiffness is TABLE I's translational one times this, m^2/rad (see
/// [`RotationParams`]).
pub const ROTATION_SCALE: f64 = 0.025;

/// `2 / T` for the 1 kHz loop, 1/s: a rotational spring `K` sampled once a period stays
/// passive with the damping `d` only while `K < 2 d / T` (Colgate and Schenkel, 1997), so
/// `k_c + k_max` of [`RotationParams`] may not exceed this times `d`.
pub const SAMPLED_SPRING_RATE: f64 = 2000.0;

/// Parameters of the orientation's impedance, variable stiffness and weighting. The
/// translational laws of TABLE I carry over with their own figures (docs/control.md
/// "Orientation through the whole controller"):
///
/// - the stiffnesses are TABLE I's times 0.025 m^2/rad ([`ROTATION_SCALE`]): `k_max`
///   50 Nm/rad, the stiffness the simulator held the orientation with before the controller
///   commanded it, inside the 30-200 Nm/rad of public LWR code (specs/lwr4.md 3.2), `k_c`
///   0.25 and `k(0)` 25 Nm/rad. Stiffer is worse here, not better: with `k_max` = 100 the
///   slower user's synchronization at 10 % residual joint friction read 0.630 against the
///   person's 0.6 (0.608 at 50), the wrist's friction pulling through the stiffer spring.
///   A spring sampled at 1 kHz stays passive only while the damping exceeds `K T / 2`
///   (Colgate and Schenkel): 50.25 Nm/rad keeps nearly five times that margin. KUKA's range,
///   0-300 Nm/rad, is the hard limit;
/// - `k_f` and `w_min` are TABLE I's times `sqrt(0.025)`, so `k` rises and falls with the
///   same time course as the translational one (at most 0.01 Nm/rad per period, far under
///   the 30 Nm/rad per cycle the iiwa ramps by);
/// - the thresholds are TABLE I's seen at a 10 cm lever, a hand on a tool's handle:
///   `lambda_2` 7 Nm for 70 N, the dead band 0.5 Nm for 5 N; `lambda_1` is 0.5 rad (29
///   degrees), the twist a person makes on purpose, where TABLE I's 0.1 m is the push's;
/// - the damping is the simulator's fixed orientation spring's, 0.12 Nm s/rad: a damping
///   ratio of 1.0 on link 7 at 50.25 Nm/rad, under [`MAX_ROTATIONAL_DAMPING`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RotationParams {
    /// `k_c` of the orientation, the constant rotational stiffness. Unit: Nm/rad. Range
    /// (0, 300]. Default 0.25.
    pub k_c: f64,
    /// Rotational damping `D_r = d I`. Unit: Nm s/rad. Range (0, 0.14]
    /// ([`MAX_ROTATIONAL_DAMPING`]). Default 0.12.
    pub d: f64,
    /// `k_max` of the added rotational stiffness. Unit: Nm/rad. Range (0, 300), and
    /// `k_c + k_max` at most [`SAMPLED_SPRING_RATE`] times `d` (the sampled-data bound).
    /// Default 50.
    pub k_max: f64,
    /// `k_f` of (14) for rotation. Unit: sqrt(Nm/rad)/s. Range [0, 1e4]. Default 1.9.
    pub k_f: f64,
    /// `w_min` of (15) for rotation. Unit: sqrt(Nm/rad). Range [0, 1e4]. Default 0.79.
    pub w_min: f64,
    /// `lambda_1` of (14), the orientation-error threshold. Unit: rad. Range (0, 3.2].
    /// Default 0.5.
    pub lambda_1: f64,
    /// `lambda_2` of (14), the external-moment threshold. Unit: Nm. Range (0, 1e3].
    /// Default 7.
    pub lambda_2: f64,
    /// `k(0)` of the rotation. Unit: Nm/rad. Range [0, k_max]. Default 25.
    pub k_init: f64,
    /// Radial dead band of the moment entering (14), after the force filter's low-pass
    /// (`force_filter.cutoff_hz`). Unit: Nm. Range [0, 100]. Default 0.5.
    pub dead_band: f64,
    /// How much an orientation error counts in the duration law, `w_r`: its pose vectors are
    /// `[p~; w_r e_r]` and `[z; w_r z_r]`, so a lag of 1 rad along the orientation's path
    /// counts as `w_r` metres along the position's. Unit: m/rad. Range [0, 10]; 0 leaves the
    /// duration law to the position, as in the paper. Default 0.1 (the same 10 cm lever).
    pub weight: f64,
}

impl Default for RotationParams {
    fn default() -> Self {
        let root = ROTATION_SCALE.sqrt();
        Self {
            k_c: 0.25,
            d: 0.12,
            k_max: 50.0,
            k_f: (12.0 * root * 100.0).round() / 100.0,
            w_min: (5.0 * root * 100.0).round() / 100.0,
            lambda_1: 0.5,
            lambda_2: 7.0,
            k_init: 25.0,
            dead_band: 0.5,
            weight: 0.1,
        }
    }
}

impl RotationParams {
    /// Checks every field against its documented range and the LWR4+'s rotational envelope.
    pub fn validate(&self) -> Result<(), ParamError> {
        check(
            "rotation.k_c",
            self.k_c,
            Range::open_closed(0.0, MAX_TOTAL_ROTATIONAL_STIFFNESS),
        )?;
        check(
            "rotation.k_max",
            self.k_max,
            Range::open(0.0, MAX_TOTAL_ROTATIONAL_STIFFNESS),
        )?;
        let room = MAX_TOTAL_ROTATIONAL_STIFFNESS - self.k_max;
        if self.k_c > room {
            return Err(ParamError {
                field: "rotation.k_c",
                value: self.k_c,
                allowed: format!(
                    "(0, {room}]: rotation.k_c + rotation.k_max ({}) is at most {MAX_TOTAL_ROTATIONAL_STIFFNESS} Nm/rad, the stiffest rotational impedance of the LWR4+",
                    self.k_max
                ),
            });
        }
        check(
            "rotation.d",
            self.d,
            Range::open_closed(0.0, MAX_ROTATIONAL_DAMPING),
        )?;
        let k_sampled = SAMPLED_SPRING_RATE * self.d;
        if self.k_c + self.k_max > k_sampled {
            return Err(ParamError {
                field: "rotation.k_max",
                value: self.k_max,
                allowed: format!(
                    "(0, {}]: rotation.k_c + rotation.k_max is at most {k_sampled} Nm/rad with rotation.d = {} Nm s/rad, the stiffest spring a 1 kHz loop keeps passive (D > K T / 2)",
                    k_sampled - self.k_c,
                    self.d
                ),
            });
        }
        check("rotation.k_f", self.k_f, Range::closed(0.0, 1e4))?;
        check("rotation.w_min", self.w_min, Range::closed(0.0, 1e4))?;
        check(
            "rotation.lambda_1",
            self.lambda_1,
            Range::open_closed(0.0, 3.2),
        )?;
        check(
            "rotation.lambda_2",
            self.lambda_2,
            Range::open_closed(0.0, 1e3),
        )?;
        check(
            "rotation.k_init",
            self.k_init,
            Range::closed(0.0, self.k_max),
        )?;
        check(
            "rotation.dead_band",
            self.dead_band,
            Range::closed(0.0, 100.0),
        )?;
        check("rotation.weight", self.weight, Range::closed(0.0, 10.0))
    }

    /// The same law on a wrist that takes less: the stiffnesses `k_c`, `k_max` and `k_init`
    /// times `s`, and the damping `d` and the rates `k_f` and `w_min` times `sqrt(s)`, so the
    /// damping ratio (`d / (2 sqrt(K I))`) and the time course of `k_r` (`k_dot / k`) are the
    /// same; the thresholds and the weight, which are geometric or the person's, stay. A valid
    /// set stays valid for `s` in (0, 1]: every bound scales by at least as much
    /// (`K <= 2000 d` becomes `sqrt(s) K <= 2000 d`). `s` is clamped to (0, 1].
    pub fn scaled(&self, s: f64) -> Self {
        let s = s.clamp(f64::MIN_POSITIVE, 1.0);
        let root = s.sqrt();
        Self {
            k_c: self.k_c * s,
            k_max: self.k_max * s,
            k_init: self.k_init * s,
            d: self.d * root,
            k_f: self.k_f * root,
            w_min: self.w_min * root,
            ..*self
        }
    }

    /// The largest scale `s` in (0, 1] of [`RotationParams::scaled`] whose stiffness
    /// `k_c + k_max` is at most `stiffness` (Nm/rad) and whose damping `d` at most `damping`
    /// (Nm s/rad): the bound of a link that samples the rotational impedance itself (FRI's
    /// torque mode, docs/real-robot.md). 1 when the parameters already fit.
    pub fn scale_within(&self, stiffness: f64, damping: f64) -> f64 {
        let by_stiffness = stiffness / (self.k_c + self.k_max);
        let by_damping = (damping / self.d).powi(2);
        by_stiffness.min(by_damping).clamp(f64::MIN_POSITIVE, 1.0)
    }

    /// The variable-stiffness law's figures for rotation, in the shape of the translational
    /// one (the units are Nm/rad, rad and Nm instead of N/m, m and N).
    pub(crate) fn stiffness(&self) -> StiffnessParams {
        StiffnessParams {
            k_max: self.k_max,
            k_f: self.k_f,
            w_min: self.w_min,
            lambda_1: self.lambda_1,
            lambda_2: self.lambda_2,
            k_init: self.k_init,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ImpedanceParams;

    #[test]
    fn the_defaults_are_valid_and_scale_table_one() {
        let p = RotationParams::default();
        p.validate().unwrap();
        let t = StiffnessParams::default();
        // A fortieth of the stiffness, the same time course: k_f sqrt(k) scales by 0.025.
        assert!((p.k_max / t.k_max - ROTATION_SCALE).abs() < 1e-12);
        assert!((p.k_c / ImpedanceParams::default().k_c - ROTATION_SCALE).abs() < 1e-12);
        let rate = p.k_f * p.k_max.sqrt() / (t.k_f * t.k_max.sqrt());
        assert!((rate - ROTATION_SCALE).abs() < 2e-3, "{rate}");
        assert!((p.w_min / t.w_min - ROTATION_SCALE.sqrt()).abs() < 2e-3);
        assert!(p.k_c + p.k_max <= MAX_TOTAL_ROTATIONAL_STIFFNESS);
        assert!(p.d <= MAX_ROTATIONAL_DAMPING);
        // Twice the sampled-data margin.
        assert!(2.0 * (p.k_c + p.k_max) <= SAMPLED_SPRING_RATE * p.d);
    }

    #[test]
    fn scaled_into_a_bound_the_law_keeps_its_damping_ratio_and_time_course() {
        let p = RotationParams::default();
        assert_eq!(p.scale_within(300.0, 0.14), 1.0);
        assert_eq!(p.scaled(1.0), p);
        // FRI torque mode's default bound (docs/real-robot.md): 10 Nm/rad, 0.05 Nm s/rad.
        let s = p.scale_within(10.0, 0.05);
        let q = p.scaled(s);
        q.validate().unwrap();
        assert!(q.k_c + q.k_max <= 10.0 + 1e-12, "{q:?}");
        assert!(q.d <= 0.05 + 1e-12, "{q:?}");
        // Damping binds here: (0.05 / 0.12)^2 = 0.174 < 10 / 50.25 = 0.199.
        assert!((q.d - 0.05).abs() < 1e-12, "{q:?}");
        // The ratio d / sqrt(K I) and the relative rate k_f sqrt(k) / k at k_max, as before.
        let ratio = |r: &RotationParams| r.d / (r.k_c + r.k_max).sqrt();
        assert!((ratio(&q) / ratio(&p) - 1.0).abs() < 1e-12);
        let rate = |r: &RotationParams| r.k_f * r.k_max.sqrt() / r.k_max;
        assert!((rate(&q) / rate(&p) - 1.0).abs() < 1e-12);
        assert_eq!(
            (q.lambda_1, q.lambda_2, q.dead_band, q.weight),
            (p.lambda_1, p.lambda_2, p.dead_band, p.weight)
        );
        // A stiffness bound that binds first.
        let s = p.scale_within(5.0, 0.1);
        assert!((p.scaled(s).k_c + p.scaled(s).k_max - 5.0).abs() < 1e-12);
    }

    #[test]
    fn the_envelope_names_the_field() {
        let stiff = RotationParams {
            k_max: 290.0,
            k_c: 20.0,
            ..RotationParams::default()
        };
        let e = stiff.validate().unwrap_err();
        assert_eq!(e.field, "rotation.k_c");
        assert!(e.allowed.contains("300"), "{}", e.allowed);
        let damped = RotationParams {
            d: 0.15,
            ..RotationParams::default()
        };
        assert_eq!(damped.validate().unwrap_err().field, "rotation.d");
        let sampled = RotationParams {
            d: 0.0025,
            ..RotationParams::default()
        };
        let e = sampled.validate().unwrap_err();
        assert_eq!(e.field, "rotation.k_max");
        assert!(e.allowed.contains("(0, 4.75]"), "{}", e.allowed);
        let nan = RotationParams {
            weight: f64::NAN,
            ..RotationParams::default()
        };
        assert_eq!(nan.validate().unwrap_err().field, "rotation.weight");
    }
}
