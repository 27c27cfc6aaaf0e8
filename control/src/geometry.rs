//! Small geometric helpers shared by the robot models and the robot links.

use nalgebra::{Matrix3, Vector3};

/// Orientation error as a rotation vector: the axis-angle of `r r_d^T`, in the base frame.
///
/// Computed from the skew part, `angle = atan2(|v|, (tr e - 1) / 2)` with
/// `v = vee(e - e^T) / 2`, which stays finite for matrices that are orthonormal only up to
/// rounding (`acos` of the trace alone does not). Allocation-free.
pub fn rotation_error(r: &Matrix3<f64>, r_d: &Matrix3<f64>) -> Vector3<f64> {
    let e = r * r_d.transpose();
    let v = Vector3::new(
        e[(2, 1)] - e[(1, 2)],
        e[(0, 2)] - e[(2, 0)],
        e[(1, 0)] - e[(0, 1)],
    ) * 0.5;
    let s = v.norm();
    if s < 1e-12 {
        // Small angle: log(e) ~ v.
        return v;
    }
    v * (s.atan2((e.trace() - 1.0) * 0.5) / s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn rotation_error_is_the_axis_angle_and_finite_near_identity() {
        let r_d = Rotation3::from_euler_angles(0.3, -0.2, 0.1).into_inner();
        let delta = Rotation3::from_scaled_axis(Vector3::new(0.2, -0.1, 0.05)).into_inner();
        let e = rotation_error(&(delta * r_d), &r_d);
        assert!((e - Vector3::new(0.2, -0.1, 0.05)).norm() < 1e-12);
        // Slightly non-orthonormal input, as rounding produces.
        let noisy = r_d * (1.0 + 1e-15);
        assert!(rotation_error(&noisy, &r_d).iter().all(|c| c.is_finite()));
        assert!(rotation_error(&noisy, &r_d).norm() < 1e-12);
    }
}
