//! The energy tank, eqs. (16)-(19): variable stiffness without loss of passivity.

use serde::{Deserialize, Serialize};

use crate::ParamError;
use crate::error::{Range, check};

/// The switching functions `mu(p_t)` and `beta(p_t)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum TankSwitching {
    /// The hard switches of eqs. (18)-(19). The default.
    #[default]
    Hard,
    /// Remark 1's smooth variant: `mu` and `beta` move between 0 and 1 with C1 smoothsteps.
    ///
    /// ```text
    /// s_lo = smooth(p_t / band_low)                 0 at an empty tank, 1 above band_low
    /// s_hi = smooth((p_max - p_t) / band_high)      0 at a full tank, 1 below p_max - band_high
    /// s_p  = smooth((P + band_power) / (2 band_power))  0 for P <= -band_power, 1 for P >= band_power
    /// mu   = s_hi
    /// beta = (1 - s_p) s_lo + s_p s_hi
    /// ```
    /// with `P = p~^T K_v p~_dot` and `smooth(u) = 3u^2 - 2u^3` on [0, 1].
    Smooth {
        /// Unit: J. Range (0, p_max). Default 0.01.
        #[serde(default = "default_band_low")]
        band_low: f64,
        /// Unit: J. Range (0, p_max). Default 0.5.
        #[serde(default = "default_band_high")]
        band_high: f64,
        /// Unit: W. Range (0, 1e3]. Default 0.001.
        #[serde(default = "default_band_power")]
        band_power: f64,
    },
}

fn default_band_low() -> f64 {
    0.01
}
fn default_band_high() -> f64 {
    0.5
}
fn default_band_power() -> f64 {
    1e-3
}

/// Parameters of the tank. Defaults: section V of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TankParams {
    /// `p_t(0)`. Unit: J. Range [0, max]. Default 0.04.
    pub initial: f64,
    /// Upper limit `p_t_max` (the paper's p_t with an overbar). Unit: J. Range (0, 1e4]. Default 10.
    pub max: f64,
    /// Hard or smooth switching. Default hard.
    pub switching: TankSwitching,
}

impl Default for TankParams {
    fn default() -> Self {
        Self {
            initial: 0.04,
            max: 10.0,
            switching: TankSwitching::Hard,
        }
    }
}

impl TankParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("tank.max", self.max, Range::open_closed(0.0, 1e4))?;
        check("tank.initial", self.initial, Range::closed(0.0, self.max))?;
        if let TankSwitching::Smooth {
            band_low,
            band_high,
            band_power,
        } = self.switching
        {
            check(
                "tank.switching.band_low",
                band_low,
                Range::open(0.0, self.max),
            )?;
            check(
                "tank.switching.band_high",
                band_high,
                Range::open(0.0, self.max),
            )?;
            check(
                "tank.switching.band_power",
                band_power,
                Range::open_closed(0.0, 1e3),
            )?;
        }
        Ok(())
    }
}

/// What the tank decided for one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TankFlow {
    /// `mu(p_t)` of (18), in [0, 1].
    pub mu: f64,
    /// Effective `beta(p_t)` of (19) applied in `u_c = -beta K_v p~`, in [0, 1].
    pub beta: f64,
    /// Power stored from damping, `mu/2 p~_dot^T D_d p~_dot`. Unit: W.
    pub power_damping: f64,
    /// Power exchanged with the variable stiffness, `beta p~^T K_v p~_dot`. Unit: W.
    pub power_stiffness: f64,
    /// Energy after the period, `p_t`. Unit: J, in `[0, max]`.
    pub energy: f64,
}

/// The tank state `p_t` of eq. (17):
///
/// ```text
/// p_t_dot = mu(p_t)/2 p~_dot^T D_d p~_dot + beta(p_t) p~^T K_v p~_dot       (17)
/// mu   = 1 if p_t <= p_max, else 0                                           (18)
/// beta = 0 if (p_t >= p_max and p~^T K_v p~_dot > 0)
///          or (p_t = 0 and p~^T K_v p~_dot < 0), else 1                      (19)
/// ```
///
/// Discrete guarantee: over one period the variable-stiffness term may take at most the
/// energy the tank holds plus what damping adds in that period. When the requested
/// extraction `-beta P dt` exceeds it, beta is scaled down (to the last representable
/// value that still fits) and the tank ends exactly empty; what would overflow `p_max` is
/// dissipated. So `p_t` never leaves `[0, p_max]`, not even by a rounding error.
#[derive(Debug, Clone)]
pub struct EnergyTank {
    params: TankParams,
    energy: f64,
}

fn smooth(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

impl EnergyTank {
    /// A tank with validated parameters, holding `initial`.
    pub fn new(params: TankParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            params,
            energy: params.initial,
        })
    }

    /// Back to `p_t = initial`.
    pub fn reset(&mut self) {
        self.energy = self.params.initial;
    }

    /// Sets the energy (J), clamped to `[0, max]`. For parameter changes between periods.
    pub(crate) fn set_energy(&mut self, energy: f64) {
        self.energy = energy.clamp(0.0, self.params.max);
    }

    /// The parameters.
    pub fn params(&self) -> &TankParams {
        &self.params
    }

    /// Stored energy `p_t`, J.
    pub fn energy(&self) -> f64 {
        self.energy
    }

    /// `(mu, beta)` from the switching functions, before the discrete guard.
    pub fn switches(&self, stiffness_power: f64) -> (f64, f64) {
        let (e, max) = (self.energy, self.params.max);
        match self.params.switching {
            TankSwitching::Hard => {
                let mu = if e <= max { 1.0 } else { 0.0 };
                let off =
                    (e >= max && stiffness_power > 0.0) || (e <= 0.0 && stiffness_power < 0.0);
                (mu, if off { 0.0 } else { 1.0 })
            }
            TankSwitching::Smooth {
                band_low,
                band_high,
                band_power,
            } => {
                let s_lo = smooth(e / band_low);
                let s_hi = smooth((max - e) / band_high);
                let s_p = smooth((stiffness_power + band_power) / (2.0 * band_power));
                (s_hi, (1.0 - s_p) * s_lo + s_p * s_hi)
            }
        }
    }

    /// One period of length `dt` (s). `damping_power` is `p~_dot^T D_d p~_dot` (W, the
    /// tank stores half of it), `stiffness_power` is `p~^T K_v p~_dot` (W) as it would be
    /// with `beta = 1`. Non-finite or negative damping power adds nothing; non-finite
    /// stiffness power switches the variable stiffness off for the period.
    pub fn step(&mut self, damping_power: f64, stiffness_power: f64, dt: f64) -> TankFlow {
        let stiffness_power = if stiffness_power.is_finite() {
            stiffness_power
        } else {
            0.0
        };
        let damping_power = if damping_power.is_finite() && damping_power > 0.0 {
            damping_power
        } else {
            0.0
        };
        let (mu, mut beta) = self.switches(stiffness_power);
        let stored = 0.5 * mu * damping_power * dt;
        let available = self.energy + stored;
        let exchange = beta * stiffness_power * dt;
        let energy = if available + exchange < 0.0 {
            // Extraction larger than the content: take exactly what there is.
            let need = -stiffness_power * dt;
            beta = (available / need).clamp(0.0, beta);
            while beta > 0.0 && beta * need > available {
                beta = beta.next_down();
            }
            0.0
        } else {
            (available + exchange).min(self.params.max)
        };
        self.energy = energy.clamp(0.0, self.params.max);
        TankFlow {
            mu,
            beta,
            power_damping: 0.5 * mu * damping_power,
            power_stiffness: beta * stiffness_power,
            energy: self.energy,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stores_while_the_error_grows_and_releases_as_it_shrinks() {
        let mut t = EnergyTank::new(TankParams::default()).unwrap();
        let f = t.step(0.0, 5.0, 1e-3);
        assert_eq!(f.beta, 1.0);
        assert!((t.energy() - 0.045).abs() < 1e-15);
        t.step(0.0, -5.0, 1e-3);
        assert!((t.energy() - 0.04).abs() < 1e-15);
        t.step(2.0, 0.0, 1e-3);
        assert!((t.energy() - 0.041).abs() < 1e-15);
    }

    #[test]
    fn extraction_is_limited_to_the_content() {
        let mut t = EnergyTank::new(TankParams::default()).unwrap();
        let f = t.step(0.0, -1000.0, 1e-3);
        assert_eq!(t.energy(), 0.0);
        assert!((f.beta - 0.04).abs() < 1e-12);
        assert!(f.beta * 1000.0 * 1e-3 <= 0.04);
        // Empty tank: (19) switches the stiffness off for extraction, not for storing.
        assert_eq!(t.step(0.0, -1.0, 1e-3).beta, 0.0);
        assert_eq!(t.step(0.0, 1.0, 1e-3).beta, 1.0);
    }

    #[test]
    fn full_tank_dissipates_the_excess() {
        let mut t = EnergyTank::new(TankParams {
            initial: 10.0,
            ..TankParams::default()
        })
        .unwrap();
        let f = t.step(100.0, 50.0, 1e-3);
        assert_eq!(f.beta, 0.0);
        assert_eq!(t.energy(), 10.0);
        assert_eq!(t.step(0.0, -50.0, 1e-3).beta, 1.0);
        assert!(t.energy() < 10.0);
    }

    #[test]
    fn smooth_switching_is_continuous_and_bounded() {
        let mut t = EnergyTank::new(TankParams {
            switching: TankSwitching::Smooth {
                band_low: 0.01,
                band_high: 0.5,
                band_power: 1e-3,
            },
            ..TankParams::default()
        })
        .unwrap();
        let (_, b_neg) = t.switches(-2e-3);
        let (_, b_pos) = t.switches(2e-3);
        assert_eq!((b_neg, b_pos), (1.0, 1.0));
        for _ in 0..100 {
            t.step(0.0, -10.0, 1e-3);
            assert!(t.energy() >= 0.0);
        }
        assert_eq!(t.switches(-1.0).1, 0.0);
        let (_, b_mid) = t.switches(0.0);
        assert!((b_mid - 0.5).abs() < 1e-12);
    }
}
