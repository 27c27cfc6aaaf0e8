//! Small geometric helpers shared by the robot models and the robot links.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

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

/// The logarithm of a unit quaternion as a rotation vector (axis times angle, rad), the
/// short way round: `q` and `-q` are the same rotation and give the same vector, of norm at
/// most pi. `2 atan2(|v|, |w|)` keeps full precision for small angles, where `acos(w)`
/// loses half the digits. Allocation-free.
pub fn quat_log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (w, v) = (q.scalar(), q.vector().into_owned());
    let (w, v) = if w < 0.0 { (-w, -v) } else { (w, v) };
    let s = v.norm();
    if s < 1e-300 {
        return Vector3::zeros();
    }
    v * (2.0 * s.atan2(w) / s)
}

/// The inverse of [`quat_log`]: the unit quaternion of a rotation vector (rad).
/// Allocation-free.
pub fn quat_exp(e: &Vector3<f64>) -> UnitQuaternion<f64> {
    let angle = e.norm();
    let (sin, cos) = (0.5 * angle).sin_cos();
    // sin(half) / angle, with its limit 1/2 for small angles.
    let k = if angle < 1e-8 {
        0.5 - angle * angle / 48.0
    } else {
        sin / angle
    };
    UnitQuaternion::new_unchecked(Quaternion::new(cos, e.x * k, e.y * k, e.z * k))
}

/// `(exp(e) q_g, J_l(e) v)` with one evaluation of the half angle's sine and cosine:
/// [`quat_exp`] and [`left_jacobian_times`] together, as the orientation DMP's reference
/// needs them every period (`1 - cos t = 2 sin^2(t/2)`, `sin t = 2 sin(t/2) cos(t/2)`).
/// Allocation-free.
pub fn exp_and_left_jacobian_times(
    e: &Vector3<f64>,
    q_g: &UnitQuaternion<f64>,
    v: &Vector3<f64>,
) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let t2 = e.norm_squared();
    let t = t2.sqrt();
    if t < 1e-4 {
        return (quat_exp(e) * q_g, left_jacobian_times(e, v));
    }
    let (sin, cos) = (0.5 * t).sin_cos();
    let k = sin / t;
    let q = UnitQuaternion::new_unchecked(Quaternion::new(cos, e.x * k, e.y * k, e.z * k));
    let (a, b) = (2.0 * sin * sin / t2, (t - 2.0 * sin * cos) / (t2 * t));
    let ev = e.cross(v);
    (q * q_g, v + ev * a + e.cross(&ev) * b)
}

/// The orientation error of `q` relative to `q_g` in the tangent space at `q_g`:
/// `log(q * conj(q_g))`, a rotation vector in the base frame (rad). It is zero at the goal
/// and the same for `q` and `-q`, so a demonstration's sign flips do not reach it.
pub fn quat_error(q: &UnitQuaternion<f64>, q_g: &UnitQuaternion<f64>) -> Vector3<f64> {
    quat_log(&(q * q_g.inverse()))
}

/// The left Jacobian of SO(3) at the rotation vector `e`: if `q = exp(e) q_g` with `q_g`
/// fixed, the angular velocity in the base frame is `omega = J_l(e) e_dot`.
/// `J_l = I + (1 - cos t) / t^2 [e]x + (t - sin t) / t^3 [e]x^2` with `t = |e|`, and its
/// series below 1e-4 rad. Allocation-free.
pub fn left_jacobian(e: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = e.norm_squared();
    let t = t2.sqrt();
    let (a, b) = if t < 1e-4 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let k = e.cross_matrix();
    Matrix3::identity() + k * a + k * k * b
}

/// `J_l(e) v` (see [`left_jacobian`]) without forming the matrix:
/// `v + a (e x v) + b e x (e x v)`. Allocation-free.
pub fn left_jacobian_times(e: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let t2 = e.norm_squared();
    let t = t2.sqrt();
    let (a, b) = if t < 1e-4 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let (sin, cos) = t.sin_cos();
        ((1.0 - cos) / t2, (t - sin) / (t2 * t))
    };
    let ev = e.cross(v);
    v + ev * a + e.cross(&ev) * b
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

    #[test]
    fn quaternion_log_and_exp_invert_each_other_and_ignore_the_sign() {
        for v in [
            Vector3::new(0.2, -0.1, 0.05),
            Vector3::new(1e-9, 0.0, -2e-9),
            Vector3::new(0.0, 3.0, 0.0),
            Vector3::zeros(),
        ] {
            let q = quat_exp(&v);
            assert!((q.norm() - 1.0).abs() < 1e-15);
            // nalgebra's own exponential, an independent construction.
            let reference = UnitQuaternion::from_scaled_axis(v);
            assert!(q.angle_to(&reference) < 1e-12, "{v}");
            assert!((quat_log(&q) - v).norm() < 1e-12 * (1.0 + v.norm()), "{v}");
            let flipped = UnitQuaternion::new_unchecked(-q.into_inner());
            assert!(
                (quat_log(&flipped) - v).norm() < 1e-12 * (1.0 + v.norm()),
                "{v}"
            );
        }
        // The error agrees with the rotation-matrix one.
        let (a, b) = (
            UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1),
            UnitQuaternion::from_euler_angles(-0.1, 0.4, 0.2),
        );
        let m = rotation_error(
            &a.to_rotation_matrix().into_inner(),
            &b.to_rotation_matrix().into_inner(),
        );
        assert!((quat_error(&a, &b) - m).norm() < 1e-12);
    }

    #[test]
    fn the_left_jacobian_maps_the_error_rate_to_the_angular_velocity() {
        let g = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1);
        let path = |t: f64| Vector3::new(0.4 * t, -0.2 * t * t, 0.9 * t.sin());
        let h = 1e-6;
        for t in [0.0, 0.3, 1.0, 2.5, 1e-5] {
            let e = path(t);
            let e_dot = (path(t + h) - path(t - h)) / (2.0 * h);
            // omega from the orientations themselves: log(q(t + h) q(t - h)^-1) / 2h.
            let (before, after) = (quat_exp(&path(t - h)) * g, quat_exp(&path(t + h)) * g);
            let omega = quat_log(&(after * before.inverse())) / (2.0 * h);
            let mapped = left_jacobian(&e) * e_dot;
            assert!(
                (mapped - omega).norm() < 1e-6 * (1.0 + omega.norm()),
                "t = {t}: {mapped} vs {omega}"
            );
        }
        assert_eq!(left_jacobian(&Vector3::zeros()), Matrix3::identity());
        // The matrix-free product is the same map.
        let v = Vector3::new(0.3, -1.2, 0.7);
        for e in [path(0.7), path(1e-5), Vector3::new(0.0, 0.0, 3.0)] {
            let direct = left_jacobian_times(&e, &v);
            assert!((direct - left_jacobian(&e) * v).norm() < 1e-14, "{e}");
            let g = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1);
            let (q, w) = exp_and_left_jacobian_times(&e, &g, &v);
            assert!(q.angle_to(&(quat_exp(&e) * g)) < 1e-14, "{e}");
            assert!((w - direct).norm() < 1e-14, "{e}");
        }
    }
}
