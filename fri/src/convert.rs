//! The one place where KUKA's orderings become conventional nalgebra values and back
//! (fri.md section 6): 3x4 frames row by row; wrenches Fx, Fy, Fz, Tz, Ty, Tx; stiffness
//! and damping x, y, z, A (about Z), B (about Y), C (about X); Jacobian rows X, Y, Z, Rz,
//! Ry, Rx. Conventional here means (x, y, z) for both halves and Jacobian rows
//! (vx, vy, vz, wx, wy, wz).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::wire::JOINTS;

/// Seven joint values as f64.
pub type Joints = SVector<f64, JOINTS>;

/// A frame: rotation (to the base frame) and translation (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Rotation matrix.
    pub rotation: Matrix3<f64>,
    /// Translation, m.
    pub translation: Vector3<f64>,
}

/// A 3x4 row-major KUKA frame as rotation and translation.
pub fn frame_from_kuka(f: &[f32; 12]) -> Frame {
    let e = |i: usize| f64::from(f[i]);
    Frame {
        rotation: Matrix3::new(e(0), e(1), e(2), e(4), e(5), e(6), e(8), e(9), e(10)),
        translation: Vector3::new(e(3), e(7), e(11)),
    }
}

/// A frame as KUKA's 3x4 row-major array.
pub fn frame_to_kuka(frame: &Frame) -> [f32; 12] {
    let mut out = [0f32; 12];
    for r in 0..3 {
        for c in 0..3 {
            out[4 * r + c] = frame.rotation[(r, c)] as f32;
        }
        out[4 * r + 3] = frame.translation[r] as f32;
    }
    out
}

/// A KUKA six-vector (linear x, y, z, then rotational about Z, Y, X) as (linear, rotational
/// about x, y, z). Used for wrenches, Cartesian stiffness and damping alike.
pub fn six_from_kuka(v: &[f32; 6]) -> (Vector3<f64>, Vector3<f64>) {
    let e = |i: usize| f64::from(v[i]);
    (
        Vector3::new(e(0), e(1), e(2)),
        Vector3::new(e(5), e(4), e(3)),
    )
}

/// (linear, rotational about x, y, z) as a KUKA six-vector (x, y, z, about Z, Y, X).
pub fn six_to_kuka(linear: &Vector3<f64>, rotational: &Vector3<f64>) -> [f32; 6] {
    [
        linear.x as f32,
        linear.y as f32,
        linear.z as f32,
        rotational.z as f32,
        rotational.y as f32,
        rotational.x as f32,
    ]
}

/// The 6x7 KUKA Jacobian (row-major, rows X, Y, Z, Rz, Ry, Rx) with conventional rows
/// (vx, vy, vz, wx, wy, wz).
pub fn jacobian_from_kuka(j: &[f32; 42]) -> SMatrix<f64, 6, JOINTS> {
    const ROW: [usize; 6] = [0, 1, 2, 5, 4, 3];
    SMatrix::from_fn(|r, c| f64::from(j[ROW[r] * JOINTS + c]))
}

/// A conventional Jacobian as KUKA's array.
pub fn jacobian_to_kuka(j: &SMatrix<f64, 6, JOINTS>) -> [f32; 42] {
    const ROW: [usize; 6] = [0, 1, 2, 5, 4, 3];
    let mut out = [0f32; 42];
    for r in 0..6 {
        for c in 0..JOINTS {
            out[ROW[r] * JOINTS + c] = j[(r, c)] as f32;
        }
    }
    out
}

/// The 7x7 row-major mass matrix.
pub fn mass_matrix_from_kuka(m: &[f32; 49]) -> SMatrix<f64, JOINTS, JOINTS> {
    SMatrix::from_fn(|r, c| f64::from(m[r * JOINTS + c]))
}

/// A mass matrix as KUKA's row-major array.
pub fn mass_matrix_to_kuka(m: &SMatrix<f64, JOINTS, JOINTS>) -> [f32; 49] {
    let mut out = [0f32; 49];
    for r in 0..JOINTS {
        for c in 0..JOINTS {
            out[r * JOINTS + c] = m[(r, c)] as f32;
        }
    }
    out
}

/// Seven joint values as f64.
pub fn joints_from_kuka(v: &[f32; JOINTS]) -> Joints {
    Joints::from_fn(|i, _| f64::from(v[i]))
}

/// Seven joint values as f32.
pub fn joints_to_kuka(v: &Joints) -> [f32; JOINTS] {
    let mut out = [0f32; JOINTS];
    for (o, x) in out.iter_mut().zip(v.iter()) {
        *o = *x as f32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_row_major_with_translation_in_column_3() {
        let f = [1.0, 2.0, 3.0, 0.1, 4.0, 5.0, 6.0, 0.2, 7.0, 8.0, 9.0, 0.3];
        let frame = frame_from_kuka(&f);
        assert_eq!(frame.rotation[(0, 1)], 2.0);
        assert_eq!(frame.rotation[(1, 0)], 4.0);
        assert_eq!(frame.rotation[(2, 2)], 9.0);
        assert!((frame.translation - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-7);
        assert_eq!(frame_to_kuka(&frame), f);
    }

    #[test]
    fn six_vectors_swap_the_rotational_half() {
        // Fx, Fy, Fz, Tz, Ty, Tx
        let (f, t) = six_from_kuka(&[1.0, 2.0, 3.0, 30.0, 20.0, 10.0]);
        assert_eq!(f, Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(t, Vector3::new(10.0, 20.0, 30.0));
        assert_eq!(six_to_kuka(&f, &t), [1.0, 2.0, 3.0, 30.0, 20.0, 10.0]);
    }

    #[test]
    fn jacobian_rows_rz_ry_rx_become_wx_wy_wz() {
        let mut k = [0f32; 42];
        for c in 0..7 {
            k[3 * 7 + c] = 3.0; // Rz
            k[4 * 7 + c] = 2.0; // Ry
            k[5 * 7 + c] = 1.0; // Rx
            k[c] = 10.0; // X
        }
        let j = jacobian_from_kuka(&k);
        for c in 0..7 {
            assert_eq!(
                (j[(0, c)], j[(3, c)], j[(4, c)], j[(5, c)]),
                (10.0, 1.0, 2.0, 3.0)
            );
        }
        assert_eq!(jacobian_to_kuka(&j), k);
    }
}
