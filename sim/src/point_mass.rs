//! The Cartesian point-mass model of eq. (7) for fast tests: constant `Lambda_p`, no
//! Coriolis term, gravity compensated.

use nalgebra::{Matrix3, Vector3};

/// `Lambda_p p_ddot = F_p + F_c` (7) with constant task-space inertia.
///
/// Integration: the total force is held over the step and the motion integrated exactly for
/// it, `p += v dt + a dt^2 / 2`, `v += a dt`, so for the constant-force pieces a controller
/// produces, the only error is that of the zero-order hold.
#[derive(Debug, Clone, PartialEq)]
pub struct PointMass {
    lambda_inv: Matrix3<f64>,
    lambda: Matrix3<f64>,
    /// Position. Unit: m, base frame.
    pub p: Vector3<f64>,
    /// Velocity. Unit: m/s, base frame.
    pub v: Vector3<f64>,
}

impl PointMass {
    /// A point mass with inertia `lambda` (kg, symmetric positive definite) at rest at `p`.
    /// `None` if `lambda` is not symmetric positive definite.
    pub fn new(lambda: Matrix3<f64>, p: Vector3<f64>) -> Option<Self> {
        if (lambda - lambda.transpose()).abs().max() > 1e-12 * lambda.abs().max() {
            return None;
        }
        let lambda_inv = lambda.cholesky()?.inverse();
        Some(Self {
            lambda_inv,
            lambda,
            p,
            v: Vector3::zeros(),
        })
    }

    /// The task-space inertia `Lambda_p`, kg.
    pub fn lambda(&self) -> &Matrix3<f64> {
        &self.lambda
    }

    /// Advances by `dt` (s) under the total force `force = F_p + F_c` (N).
    pub fn step(&mut self, force: &Vector3<f64>, dt: f64) {
        let a = self.lambda_inv * force;
        self.p += self.v * dt + a * (0.5 * dt * dt);
        self.v += a * dt;
    }

    /// Kinetic energy `v^T Lambda v / 2`, J.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.v.dot(&(self.lambda * self.v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_force_is_integrated_exactly() {
        let mut m = PointMass::new(
            Matrix3::from_diagonal(&Vector3::new(2.0, 4.0, 8.0)),
            Vector3::zeros(),
        )
        .unwrap();
        for _ in 0..1000 {
            m.step(&Vector3::new(2.0, 4.0, 8.0), 1e-3);
        }
        // a = 1 m/s^2 on every axis for 1 s.
        assert!((m.p - Vector3::repeat(0.5)).norm() < 1e-12);
        assert!((m.v - Vector3::repeat(1.0)).norm() < 1e-12);
        assert!((m.kinetic_energy() - 7.0).abs() < 1e-9);
    }

    #[test]
    fn work_equals_kinetic_energy_gained() {
        let lambda = Matrix3::new(7.4, 0.3, 0.1, 0.3, 2.9, 0.2, 0.1, 0.2, 2.9);
        let mut m = PointMass::new(lambda, Vector3::zeros()).unwrap();
        let mut work = 0.0;
        for i in 0..2000 {
            let f = Vector3::new((i as f64 * 0.01).sin() * 10.0, 3.0, -2.0);
            let p0 = m.p;
            m.step(&f, 1e-3);
            work += f.dot(&(m.p - p0));
        }
        assert!((work - m.kinetic_energy()).abs() < 1e-9 * (1.0 + work.abs()));
    }

    #[test]
    fn rejects_non_physical_inertia() {
        assert!(
            PointMass::new(
                Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0)),
                Vector3::zeros()
            )
            .is_none()
        );
        assert!(
            PointMass::new(
                Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
                Vector3::zeros()
            )
            .is_none()
        );
    }
}
