//! The Cartesian impedance law, eq. (10).

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::dmp::Reference;
use crate::error::{Range, check};
use crate::{ParamError, Vec3};

/// Parameters of the impedance law. Defaults: TABLE I.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImpedanceParams {
    /// `k_c`, the constant stiffness `K_c = k_c I`. Unit: N/m. Range (0, 1e5]. Default 10.
    pub k_c: f64,
    /// Diagonal of the damping `D_d`. Unit: N s/m. Each in (0, 1e4]. Default 25 each.
    pub d_d: [f64; 3],
    /// Feed the desired motion forward through the Cartesian model,
    /// `Lambda p_d_ddot + C p_d_dot`, when the caller supplies one. The paper's experiment
    /// leaves this off. Default false. The controller feeds forward the DMP's acceleration
    /// at the current tau, without the `tau_dot` term (see docs/control.md).
    pub feedforward: bool,
    /// Bandwidth of the disturbance observer ([`crate::DisturbanceObserver`]): with a model,
    /// the force that moves the arm besides the commanded and the measured external ones
    /// (residual friction, model errors) is estimated and cancelled, so that the arm tracks
    /// its reference in free motion. Unit: Hz. Range [0, 20]; 0 turns it off. Default 0
    /// (docs/control.md measures it against the timing laws).
    pub observer_hz: f64,
    /// The largest force the observer commands. Unit: N. Range (0, 40]. Default 10.
    pub observer_cap: f64,
}

impl Default for ImpedanceParams {
    fn default() -> Self {
        Self {
            k_c: 10.0,
            d_d: [25.0; 3],
            feedforward: false,
            observer_hz: 0.0,
            observer_cap: 10.0,
        }
    }
}

impl ImpedanceParams {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("impedance.k_c", self.k_c, Range::open_closed(0.0, 1e5))?;
        const NAMES: [&str; 3] = ["impedance.d_d[0]", "impedance.d_d[1]", "impedance.d_d[2]"];
        for (name, d) in NAMES.iter().zip(self.d_d) {
            check(name, d, Range::open_closed(0.0, 1e4))?;
        }
        check(
            "impedance.observer_hz",
            self.observer_hz,
            Range::closed(0.0, 20.0),
        )?;
        check(
            "impedance.observer_cap",
            self.observer_cap,
            Range::open_closed(0.0, 40.0),
        )
    }

    /// `D_d` as a vector of its diagonal.
    pub fn damping(&self) -> Vec3 {
        Vec3::from(self.d_d)
    }
}

/// The robot's Cartesian model of eq. (7) at the current configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianModel {
    /// `Lambda_p(q)`, task-space inertia (8). Unit: kg.
    pub lambda: Matrix3<f64>,
    /// `C_p(q, q_dot)`, task-space Coriolis/centrifugal matrix (9). Unit: kg/s.
    pub coriolis: Matrix3<f64>,
}

/// Eq. (10):
///
/// ```text
/// F_c = Lambda_p p_d_ddot - D_d p~_dot - K_c p~ + C_p p_d_dot + u_c,   p~ = p - p_d
/// ```
///
/// with `u_c = -beta(p_t) K_v p~` from the energy tank (16). The model terms are used only
/// with [`ImpedanceParams::feedforward`] and a supplied [`CartesianModel`].
#[derive(Debug, Clone)]
pub struct CartesianImpedance {
    params: ImpedanceParams,
}

impl CartesianImpedance {
    /// A law with validated parameters.
    pub fn new(params: ImpedanceParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &ImpedanceParams {
        &self.params
    }

    /// The commanded force `F_c`, N, for error `e` (m), error velocity `e_dot` (m/s), extra
    /// input `u_c` (N), the reference and optionally the Cartesian model.
    pub fn force(
        &self,
        e: &Vec3,
        e_dot: &Vec3,
        u_c: &Vec3,
        reference: &Reference,
        model: Option<&CartesianModel>,
    ) -> Vec3 {
        let mut f = -self.params.damping().component_mul(e_dot) - e * self.params.k_c + u_c;
        if self.params.feedforward
            && let Some(m) = model
        {
            f += m.lambda * reference.y_ddot + m.coriolis * reference.y_dot;
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spring_damper_and_feedforward() {
        let r = Reference {
            y: Vec3::zeros(),
            y_dot: Vec3::new(1.0, 0.0, 0.0),
            y_ddot: Vec3::new(0.0, 2.0, 0.0),
        };
        let e = Vec3::new(0.01, 0.0, 0.0);
        let e_dot = Vec3::new(0.0, 0.0, 0.1);
        let u_c = Vec3::new(0.0, 0.0, 1.0);
        let law = CartesianImpedance::new(ImpedanceParams::default()).unwrap();
        let model = CartesianModel {
            lambda: Matrix3::identity() * 3.0,
            coriolis: Matrix3::identity() * 0.5,
        };
        // Feedforward off: the model is ignored.
        let f = law.force(&e, &e_dot, &u_c, &r, Some(&model));
        assert!((f - Vec3::new(-0.1, 0.0, -2.5 + 1.0)).norm() < 1e-12);
        let law = CartesianImpedance::new(ImpedanceParams {
            feedforward: true,
            ..ImpedanceParams::default()
        })
        .unwrap();
        let f = law.force(&e, &e_dot, &u_c, &r, Some(&model));
        assert!((f - Vec3::new(-0.1 + 0.5, 6.0, -1.5)).norm() < 1e-12);
    }

    #[test]
    fn damping_must_be_positive() {
        let p = ImpedanceParams {
            d_d: [25.0, 0.0, 25.0],
            ..ImpedanceParams::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "impedance.d_d[1]");
    }
}
