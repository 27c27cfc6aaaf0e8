//! The two ways the paper's controller drives the arm through FRI, from the commanded force
//! `F_c` of eq. (10) and what the controller measured.
//!
//! - **Torque mode** (JNT_IMP, zero joint stiffness and damping): `tau = J^T [F_c; M] +
//!   (I - J^T (J J^T)^-1 J)(-D_n q_dot)`, with the Jacobian the controller sends and
//!   `M = -K_r log(R R_d^T) - D_r w` holding the orientation. This realizes eq. (10) with the
//!   paper's D_d exactly.
//! - **Cartesian impedance mode** (CART_IMP): pose `p_d` with the held orientation,
//!   translational stiffness `K_c + beta k`, KUKA's normalised damping, and an additional
//!   force. KUKA designs its damping from a damping ratio and the Cartesian inertia
//!   (specs/lwr4.md 3.3): per axis `D_kuka = 2 xi sqrt(K Lambda_ii)`. The paper's D_d maps
//!   to `xi = D_d / (2 sqrt(K Lambda_ii))`, clamped to KUKA's [0.1, 1]; what the clamp cannot
//!   express, and the damping of the reference velocity (KUKA damps the measured velocity,
//!   eq. (10) the error velocity), go into the additional force:
//!   `F_add = D_d p_d_dot - (D_d - D_kuka) p_dot`.

use nalgebra::{Matrix3, Matrix6, Vector3};

use crate::convert::{
    Frame, Joints, frame_from_kuka, jacobian_from_kuka, joints_from_kuka, mass_matrix_from_kuka,
};
use crate::datagram::Measurement;
use crate::remote::Setpoint;
use crate::wire::JOINTS;

/// How the orientation is held while the paper's controller drives the position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationHold {
    /// The orientation to hold.
    pub rotation: Matrix3<f64>,
    /// Rotational stiffness, Nm/rad.
    pub stiffness: f64,
    /// Rotational damping (torque mode, Nm s/rad) or normalised damping (Cartesian mode).
    pub damping: f64,
}

pub use control::rotation_error;

/// Torque mode: the additional joint torques for force `f_c` (N, base frame) given the
/// measurement, the estimated joint velocity `qd` (rad/s, from differentiating msrJntPos)
/// and null-space damping `null_damping` (Nm s/rad).
pub fn torque_setpoint(
    m: &Measurement,
    f_c: &Vector3<f64>,
    qd: &Joints,
    hold: &OrientationHold,
    null_damping: f64,
) -> Setpoint {
    wrench_setpoint(m, f_c, &hold_moment(m, qd, hold), qd, null_damping)
}

/// The moment of the orientation `hold` at the measured pose, `-K_r log(R R_d^T) - D_r w`
/// (Nm, base frame), with the angular velocity from the estimated joint velocity `qd`.
pub fn hold_moment(m: &Measurement, qd: &Joints, hold: &OrientationHold) -> Vector3<f64> {
    let j = jacobian_from_kuka(&m.jacobian);
    let frame = frame_from_kuka(&m.msr_cart_pos);
    let omega = j.fixed_rows::<3>(3) * qd;
    -rotation_error(&frame.rotation, &hold.rotation) * hold.stiffness - omega * hold.damping
}

/// Torque mode with the moment given: `J^T [f_c; moment]` and the null-space damping, as
/// [`torque_setpoint`] (the controller's own moment `m_c` when it commands the orientation).
pub fn wrench_setpoint(
    m: &Measurement,
    f_c: &Vector3<f64>,
    moment: &Vector3<f64>,
    qd: &Joints,
    null_damping: f64,
) -> Setpoint {
    let j = jacobian_from_kuka(&m.jacobian);
    let wrench = nalgebra::Vector6::new(f_c.x, f_c.y, f_c.z, moment.x, moment.y, moment.z);
    let mut tau = j.transpose() * wrench;
    let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * 1e-6;
    if let Some(inv) = jjt.try_inverse() {
        let d = -qd * null_damping;
        tau += d - j.transpose() * (inv * (j * d));
    }
    let mut torque = [0.0; JOINTS];
    for (t, v) in torque.iter_mut().zip(tau.iter()) {
        *t = *v;
    }
    Setpoint::JointTorque { torque }
}

/// The moment a hand adds to its push `force` (N, base frame) at the flange so that the push
/// does not turn the flange (Nm, base frame): with `G = J M^-1 J^T` in blocks of the
/// translation (`v`) and the rotation (`w`), the wrench `[force; m]` accelerates the flange
/// at `G [force; m]`, whose angular part vanishes for `m = -G_ww^-1 G_wv force`. At most
/// [`HAND_LEVER`] times `|force|` (near a wrist singularity `G_ww` loses rank); zero if the
/// mass matrix or `G_ww` is singular.
///
/// A person's hand on the flange holds it as well as pushing it. A bare force through
/// `J^T` at the flange instead moves it through the arm's lightest path, the wrist: over FRI
/// in torque mode, where link 7 bounds the orientation's stiffness (docs/real-robot.md), a
/// remote operator's 40 N across the path swung joint 6 past its velocity limit in 30 ms.
pub fn hand_moment(m: &Measurement, force: &Vector3<f64>) -> Vector3<f64> {
    TaskModel::new(m).hand_moment(force)
}

/// The longest lever [`hand_moment`] gives a push, m: the moment never exceeds this times
/// the force.
pub const HAND_LEVER: f64 = 0.15;

/// Translational Cartesian inertia `(J_v M^-1 J_v^T)^-1` from the measurement, kg; identity
/// if the mass matrix or the product is singular.
pub fn cartesian_inertia(m: &Measurement) -> Matrix3<f64> {
    TaskModel::new(m).translational_inertia()
}

/// Rotational Cartesian inertia `(J_w M^-1 J_w^T)^-1` from the measurement, kg m^2 (base
/// frame); identity if the mass matrix or the product is singular.
pub fn rotational_inertia(m: &Measurement) -> Matrix3<f64> {
    TaskModel::new(m).rotational_inertia()
}

/// The arm in task space as one measurement has it, from one factorisation of its mass
/// matrix: the mobility `G = J M^-1 J^T` (6x6, the flange's acceleration per unit wrench),
/// whose diagonal blocks are the inverse Cartesian inertias and whose blocks together give a
/// hand's moment. The link makes one per measurement and uses it for all three; the free
/// functions [`cartesian_inertia`], [`rotational_inertia`] and [`hand_moment`] make their own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskModel {
    /// `None` when the mass matrix is not positive definite.
    mobility: Option<Matrix6<f64>>,
}

impl TaskModel {
    /// The task model of measurement `m`.
    pub fn new(m: &Measurement) -> Self {
        let j = jacobian_from_kuka(&m.jacobian);
        let mobility = mass_matrix_from_kuka(&m.mass_matrix)
            .cholesky()
            .map(|c| j * c.solve(&j.transpose()));
        Self { mobility }
    }

    /// The 3x3 block of the mobility at (`row`, `col`).
    fn block(&self, row: usize, col: usize) -> Option<Matrix3<f64>> {
        self.mobility
            .map(|g| g.fixed_view::<3, 3>(row, col).into_owned())
    }

    /// Translational Cartesian inertia `(J_v M^-1 J_v^T)^-1`, kg; identity if the mass
    /// matrix or the product is singular.
    pub fn translational_inertia(&self) -> Matrix3<f64> {
        self.block(0, 0)
            .and_then(|g| g.try_inverse())
            .unwrap_or_else(Matrix3::identity)
    }

    /// Rotational Cartesian inertia `(J_w M^-1 J_w^T)^-1`, kg m^2 (base frame); identity if
    /// the mass matrix or the product is singular.
    pub fn rotational_inertia(&self) -> Matrix3<f64> {
        self.block(3, 3)
            .and_then(|g| g.try_inverse())
            .unwrap_or_else(Matrix3::identity)
    }

    /// The moment a hand adds to its push `force` (N, base frame) so that the push does not
    /// turn the flange, Nm: see [`hand_moment`].
    pub fn hand_moment(&self, force: &Vector3<f64>) -> Vector3<f64> {
        let (Some(g_ww), Some(g_wv)) = (self.block(3, 3), self.block(3, 0)) else {
            return Vector3::zeros();
        };
        let Some(moment) = g_ww.cholesky().map(|c| -c.solve(&(g_wv * force))) else {
            return Vector3::zeros();
        };
        let most = HAND_LEVER * force.norm();
        if moment.norm() > most {
            moment * (most / moment.norm())
        } else {
            moment
        }
    }
}

/// Cartesian impedance mode's rotational damping for the controller's `damping` `d`
/// (Nm s/rad) at the rotational stiffness `stiffness` `K` (Nm/rad): KUKA's normalised ratio
/// per axis, `xi_i = d / (2 sqrt(K Lambda_r,ii))` clamped to [0.1, 1] with `Lambda_r` the
/// measurement's rotational inertia ([`TaskModel::rotational_inertia`]), and the moment that makes up what the clamp cannot
/// express, `-(d - D_kuka,i) w_i` (KUKA damps the measured angular velocity `w`, rad/s). The
/// same mapping as the translation's ([`cartesian_setpoint`]).
pub fn rotational_damping(
    task: &TaskModel,
    stiffness: f64,
    damping: f64,
    w: &Vector3<f64>,
) -> ([f64; 3], Vector3<f64>) {
    let lambda = task.rotational_inertia();
    let k = stiffness.max(0.0);
    let mut xi = [0.0; 3];
    let mut rest = Vector3::zeros();
    for i in 0..3 {
        let scale = 2.0 * (k * lambda[(i, i)].max(0.0)).sqrt();
        let ratio = if scale > 0.0 { damping / scale } else { 1.0 };
        xi[i] = ratio.clamp(0.1, 1.0);
        rest[i] = -(damping - xi[i] * scale) * w[i];
    }
    (xi, rest)
}

/// Inputs of the Cartesian impedance mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianInput {
    /// Desired position `p_d`, m.
    pub p_d: Vector3<f64>,
    /// Desired velocity `p_d_dot`, m/s.
    pub v_d: Vector3<f64>,
    /// Measured velocity `p_dot`, m/s.
    pub v: Vector3<f64>,
    /// Translational stiffness `k_c + beta k`, N/m.
    pub stiffness: f64,
    /// The paper's D_d diagonal, N s/m.
    pub d_d: Vector3<f64>,
}

/// Cartesian impedance mode: the set-point for `input` and the orientation `hold`.
pub fn cartesian_setpoint(
    m: &Measurement,
    input: &CartesianInput,
    hold: &OrientationHold,
) -> Setpoint {
    let lambda = cartesian_inertia(m);
    let k = input.stiffness.max(0.0);
    let mut xi = [0.0; 3];
    let mut d_kuka = Vector3::zeros();
    for i in 0..3 {
        let scale = 2.0 * (k * lambda[(i, i)].max(0.0)).sqrt();
        let ratio = if scale > 0.0 {
            input.d_d[i] / scale
        } else {
            1.0
        };
        xi[i] = ratio.clamp(0.1, 1.0);
        d_kuka[i] = xi[i] * scale;
    }
    let force = input.d_d.component_mul(&input.v_d) - (input.d_d - d_kuka).component_mul(&input.v);
    Setpoint::Cartesian {
        frame: Frame {
            rotation: hold.rotation,
            translation: input.p_d,
        },
        stiffness: [k, k, k, hold.stiffness, hold.stiffness, hold.stiffness],
        damping: [
            xi[0],
            xi[1],
            xi[2],
            hold.damping,
            hold.damping,
            hold.damping,
        ],
        wrench: ([force.x, force.y, force.z], [0.0; 3]),
    }
}

/// Joint positions of the measurement as f64, rad.
pub fn measured_joints(m: &Measurement) -> Joints {
    joints_from_kuka(&m.msr_jnt_pos)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::{jacobian_to_kuka, mass_matrix_to_kuka};
    use nalgebra::SMatrix;

    fn measurement() -> Measurement {
        let mut m = Measurement::default();
        // A Jacobian whose first three columns move the tip along x, y, z and whose last
        // three rotate it about x, y, z; joint 7 is redundant with joint 1.
        let mut j = SMatrix::<f64, 6, JOINTS>::zeros();
        for i in 0..6 {
            j[(i, i)] = 1.0;
        }
        j[(0, 6)] = 1.0;
        m.jacobian = jacobian_to_kuka(&j);
        m.mass_matrix = mass_matrix_to_kuka(&(SMatrix::<f64, JOINTS, JOINTS>::identity() * 2.0));
        m.msr_cart_pos = [1.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.3];
        m
    }

    #[test]
    fn torque_mode_maps_the_force_through_j_transpose() {
        let m = measurement();
        let hold = OrientationHold {
            rotation: Matrix3::identity(),
            stiffness: 50.0,
            damping: 0.0,
        };
        let Setpoint::JointTorque { torque } = torque_setpoint(
            &m,
            &Vector3::new(1.0, 2.0, 3.0),
            &Joints::zeros(),
            &hold,
            1.0,
        ) else {
            panic!("torque mode gives joint torques");
        };
        assert!(
            (torque[0] - 1.0).abs() < 1e-9
                && (torque[1] - 2.0).abs() < 1e-9
                && (torque[2] - 3.0).abs() < 1e-9
        );
        assert!(
            (torque[6] - 1.0).abs() < 1e-9,
            "joint 7 shares the x direction"
        );
        assert!(torque[3].abs() < 1e-9, "no orientation error, no moment");
    }

    #[test]
    fn torque_mode_maps_the_controllers_moment_through_j_transpose() {
        let m = measurement();
        let Setpoint::JointTorque { torque } = wrench_setpoint(
            &m,
            &Vector3::zeros(),
            &Vector3::new(1.0, 2.0, 3.0),
            &Joints::zeros(),
            0.5,
        ) else {
            panic!("torque mode gives joint torques");
        };
        // Columns 4-6 turn the flange about x, y, z alone.
        assert_eq!(
            torque.map(|t| (t * 1e9).round() / 1e9),
            [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 0.0]
        );
    }

    #[test]
    fn cartesian_mode_maps_the_rotational_damping_per_axis() {
        let mut m = measurement();
        // Joints 4, 5 and 6 alone turn the flange about x, y and z: Lambda_r is their
        // masses, 1e-4, 4e-4 and 2 kg m^2.
        let masses = [2.0, 2.0, 2.0, 1e-4, 4e-4, 2.0, 2.0];
        m.mass_matrix = mass_matrix_to_kuka(&SMatrix::<f64, JOINTS, JOINTS>::from_diagonal(
            &masses.into(),
        ));
        let lambda = rotational_inertia(&m);
        for (i, want) in [1e-4, 4e-4, 2.0].into_iter().enumerate() {
            assert!((lambda[(i, i)] / want - 1.0).abs() < 1e-5, "{lambda}");
        }
        let w = Vector3::new(0.1, -0.2, 0.3);
        let (xi, rest) = rotational_damping(&TaskModel::new(&m), 50.0, 0.12, &w);
        // 2 sqrt(K Lambda): 0.1414, 0.2828 and 20 Nm s/rad. The first two express 0.12
        // exactly, the third clamps at 0.1 (2 Nm s/rad) and the moment takes back 1.88 of it.
        let expected = [
            0.12 / (2.0 * 5e-3f64.sqrt()),
            0.12 / (2.0 * 0.02f64.sqrt()),
            0.1,
        ];
        for i in 0..3 {
            assert!((xi[i] - expected[i]).abs() < 1e-5, "{xi:?}");
        }
        assert!(rest.x.abs() < 1e-6 && rest.y.abs() < 1e-6, "{rest}");
        assert!((rest.z - 1.88 * 0.3).abs() < 1e-5, "{rest}");
    }

    /// Joints 1-3 move the tip along x, y, z (10 kg each), joints 4-6 turn it about x, y, z
    /// (1e-2 kg m^2 each), and joint 5 also moves it along x with a lever `lever`, as a wrist
    /// does; joint 7 (10 kg) repeats joint 1.
    fn wrist_measurement(lever: f64) -> Measurement {
        let mut m = measurement();
        let mut j = SMatrix::<f64, 6, JOINTS>::zeros();
        for i in 0..6 {
            j[(i, i)] = 1.0;
        }
        j[(0, 4)] = lever;
        j[(0, 6)] = 1.0;
        m.jacobian = jacobian_to_kuka(&j);
        let masses = [10.0, 10.0, 10.0, 1e-2, 1e-2, 1e-2, 10.0];
        m.mass_matrix = mass_matrix_to_kuka(&SMatrix::<f64, JOINTS, JOINTS>::from_diagonal(
            &masses.into(),
        ));
        m
    }

    /// The flange's angular acceleration `J_w M^-1 J^T [f; moment]` for the diagonal masses of
    /// [`wrist_measurement`], divided out joint by joint.
    fn angular_acceleration(
        m: &Measurement,
        f: &Vector3<f64>,
        moment: &Vector3<f64>,
    ) -> Vector3<f64> {
        let j = jacobian_from_kuka(&m.jacobian);
        let masses = mass_matrix_from_kuka(&m.mass_matrix).diagonal();
        let wrench = nalgebra::Vector6::new(f.x, f.y, f.z, moment.x, moment.y, moment.z);
        let qdd = (j.transpose() * wrench).component_div(&masses);
        j.fixed_rows::<3>(3) * qdd
    }

    #[test]
    fn a_hands_push_does_not_turn_the_flange_and_a_bare_force_does() {
        let m = wrist_measurement(0.078);
        let f = Vector3::new(40.0, 0.0, 0.0);
        // Bare, the push turns the wrist about y at 0.078 * 40 / 1e-2 = 312 rad/s^2.
        let bare = angular_acceleration(&m, &f, &Vector3::zeros());
        // (The wire's f32 leaves about 1e-7 of it.)
        assert!((bare.y - 312.0).abs() < 1e-3, "{bare}");
        // The hand's moment is the wrist lever's -0.078 * 40 Nm about y, and the flange does
        // not turn.
        let hand = hand_moment(&m, &f);
        assert!(
            (hand - Vector3::new(0.0, -3.12, 0.0)).norm() < 1e-6,
            "{hand}"
        );
        assert!(angular_acceleration(&m, &f, &hand).norm() < 1e-6);
        // No push, no moment.
        assert_eq!(hand_moment(&m, &Vector3::zeros()), Vector3::zeros());
    }

    #[test]
    fn one_task_model_gives_the_inertias_of_the_explicit_inverses() {
        // Oracle: `(J_r M^-1 J_r^T)^-1` with M^-1 an explicit inverse, for each three rows,
        // on a wrist with a full (non-diagonal) mass matrix.
        let mut m = wrist_measurement(0.3);
        let a = SMatrix::<f64, JOINTS, JOINTS>::from_fn(|r, c| ((r * 7 + c) as f64 * 0.53).cos());
        let mass = a * a.transpose() + SMatrix::<f64, JOINTS, JOINTS>::identity() * 0.5;
        m.mass_matrix = mass_matrix_to_kuka(&mass);
        let j = jacobian_from_kuka(&m.jacobian);
        let m_inv = mass_matrix_from_kuka(&m.mass_matrix).try_inverse().unwrap();
        let explicit = |row: usize| {
            let rows: SMatrix<f64, 3, JOINTS> = j.fixed_rows::<3>(row).into_owned();
            (rows * m_inv * rows.transpose()).try_inverse().unwrap()
        };
        let task = TaskModel::new(&m);
        for (got, want) in [
            (task.translational_inertia(), explicit(0)),
            (task.rotational_inertia(), explicit(3)),
        ] {
            assert!(
                (got - want).norm() < 1e-6 * want.norm(),
                "{got} against {want}"
            );
        }
        assert_eq!(cartesian_inertia(&m), task.translational_inertia());
        assert_eq!(rotational_inertia(&m), task.rotational_inertia());
        let f = Vector3::new(40.0, -10.0, 5.0);
        assert_eq!(hand_moment(&m, &f), task.hand_moment(&f));
        // A mass matrix that is not positive definite: identities and no moment.
        m.mass_matrix = mass_matrix_to_kuka(&(-mass));
        let none = TaskModel::new(&m);
        assert_eq!(none.translational_inertia(), Matrix3::identity());
        assert_eq!(none.hand_moment(&f), Vector3::zeros());
    }

    #[test]
    fn a_hands_moment_is_bounded_by_its_lever() {
        // A 0.5 m lever would need 20 Nm for 40 N: the hand gives 0.15 m's worth, 6 Nm.
        let m = wrist_measurement(0.5);
        let hand = hand_moment(&m, &Vector3::new(40.0, 0.0, 0.0));
        assert!(
            (hand - Vector3::new(0.0, -40.0 * HAND_LEVER, 0.0)).norm() < 1e-6,
            "{hand}"
        );
    }

    #[test]
    fn null_space_damping_does_not_disturb_the_tip() {
        let m = measurement();
        let hold = OrientationHold {
            rotation: Matrix3::identity(),
            stiffness: 0.0,
            damping: 0.0,
        };
        // Motion in the null space: joints 1 and 7 opposite.
        let qd = Joints::from([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]);
        let Setpoint::JointTorque { torque } =
            torque_setpoint(&m, &Vector3::zeros(), &qd, &hold, 2.0)
        else {
            panic!();
        };
        let j = jacobian_from_kuka(&m.jacobian);
        let tip = j * SMatrix::<f64, JOINTS, 1>::from(torque);
        // The damping opposes the null-space motion and satisfies J tau = 0: it does not
        // act on the task.
        assert!(
            (torque[0] + 2.0).abs() < 1e-6 && (torque[6] - 2.0).abs() < 1e-6,
            "{torque:?}"
        );
        assert!(tip.norm() < 1e-6, "{tip}");
    }

    #[test]
    fn cartesian_mode_maps_the_paper_damping_to_kuka_normalised_damping() {
        let m = measurement();
        let lambda = cartesian_inertia(&m);
        let hold = OrientationHold {
            rotation: Matrix3::identity(),
            stiffness: 100.0,
            damping: 0.7,
        };
        let input = CartesianInput {
            p_d: Vector3::new(0.5, 0.0, 0.3),
            v_d: Vector3::new(0.1, 0.0, 0.0),
            v: Vector3::new(0.08, 0.0, 0.0),
            stiffness: 2010.0,
            d_d: Vector3::repeat(25.0),
        };
        let Setpoint::Cartesian {
            stiffness,
            damping,
            wrench,
            frame,
        } = cartesian_setpoint(&m, &input, &hold)
        else {
            panic!();
        };
        assert_eq!(stiffness[0], 2010.0);
        let expected = 25.0 / (2.0 * (2010.0 * lambda[(0, 0)]).sqrt());
        assert!((damping[0] - expected).abs() < 1e-12, "{damping:?}");
        assert_eq!(frame.translation, input.p_d);
        // D_d fully expressed: the force carries only D_d times the reference velocity.
        assert!((wrench.0[0] - 2.5).abs() < 1e-9, "{wrench:?}");
        // At low stiffness the ratio clamps at 1 and the rest becomes a force.
        let soft = CartesianInput {
            stiffness: 10.0,
            ..input
        };
        let Setpoint::Cartesian {
            damping, wrench, ..
        } = cartesian_setpoint(&m, &soft, &hold)
        else {
            panic!()
        };
        assert_eq!(damping[0], 1.0);
        let d_kuka = 2.0 * (10.0 * lambda[(0, 0)]).sqrt();
        assert!((wrench.0[0] - (2.5 - (25.0 - d_kuka) * 0.08)).abs() < 1e-9);
    }
}
