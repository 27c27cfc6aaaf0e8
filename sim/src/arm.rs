//! The simulated LWR4+ as the paper's controller sees it: the rigid-body arm, what the KUKA
//! controller does around it, residual friction, and a noisy external-force estimate.

use control::rotation_error;
use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3};

use crate::chain::{Chain, JointVector, LinkPoses, MassMatrix, N};
use crate::lwr4::JointLimits;
use crate::rng::Rng;

/// Jubien et al.'s identified Coulomb friction per joint (spec 2.5), Nm.
const COULOMB: [f64; N] = [11.9, 11.5, 8.98, 8.35, 8.31, 4.72, 6.04];
/// Jubien et al.'s identified viscous friction per joint (spec 2.5), Nm s/rad.
const VISCOUS: [f64; N] = [14.4, 15.3, 6.55, 11.0, 4.29, 2.26, 1.6];

/// Settings of the simulated arm and of the KUKA controller around it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmParams {
    /// Rotational stiffness holding the end-effector orientation. Unit: Nm/rad. Default 50.
    pub rot_stiffness: f64,
    /// Rotational damping. Unit: Nm s/rad. Default 0.12, about critical for the smallest
    /// inertia it acts on (link 7 about the flange axis, 7e-5 kg m^2): a larger value makes
    /// that mode faster than the integrator can follow.
    pub rot_damping: f64,
    /// Joint damping applied in the null space of the Jacobian (the redundant joint).
    /// Unit: Nm s/rad. Default 1.
    pub null_damping: f64,
    /// Residual joint friction as a fraction of Jubien's identified values (spec 2.5):
    /// what KUKA's torque control leaves uncompensated. Range [0, 1]. Default 0.05.
    pub friction_fraction: f64,
    /// Velocity at which Coulomb friction reaches 76 % of its value (tanh smoothing).
    /// Unit: rad/s. Default 0.02.
    pub friction_smoothing: f64,
    /// Standard deviation of the white noise on the external force estimate, per axis.
    /// Unit: N. Default 1.5 (spec 3.4).
    pub force_noise: f64,
    /// Constant bias of the external force estimate. Unit: N, base frame. Default (1, -1.5, 0.8).
    pub force_bias: [f64; 3],
    /// Below this smallest singular value of the translational Jacobian (m) the estimate is
    /// flagged unreliable and reported as zero, as libfranka does near singularities.
    /// Default 0.05.
    pub singular_threshold: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Integration sub-steps per period. Default 4 (0.25 ms at 1 kHz): the wrist's
    /// rotational mode (about 850 rad/s, damped at 1700/s with the defaults) needs it.
    pub substeps: usize,
}

impl Default for ArmParams {
    fn default() -> Self {
        Self {
            rot_stiffness: 50.0,
            rot_damping: 0.12,
            null_damping: 1.0,
            friction_fraction: 0.05,
            friction_smoothing: 0.02,
            force_noise: 1.5,
            force_bias: [1.0, -1.5, 0.8],
            singular_threshold: 0.05,
            seed: 1,
            substeps: 4,
        }
    }
}

/// What the robot reports each period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMeasurement {
    /// Joint positions, rad.
    pub q: JointVector,
    /// Joint velocities, rad/s.
    pub qd: JointVector,
    /// Flange position. Unit: m, base frame.
    pub p: Vector3<f64>,
    /// Flange velocity. Unit: m/s, base frame.
    pub v: Vector3<f64>,
    /// Estimated external force at the flange, with bias and noise. Unit: N, base frame.
    /// Zero when not reliable.
    pub f_ext_hat: Vector3<f64>,
    /// Whether the estimate is reliable (away from singularities).
    pub f_ext_reliable: bool,
    /// A joint is beyond its position limit.
    pub position_limit: bool,
    /// A joint is beyond its velocity limit.
    pub velocity_limit: bool,
    /// A commanded joint torque was saturated at its limit during the last period.
    pub torque_saturated: bool,
    /// Task-space inertia of the flange position, `(J_v M^-1 J_v^T)^-1`. Unit: kg.
    pub lambda: Matrix3<f64>,
}

/// The LWR4+ in the paper's set-up: gravity compensated; the commanded Cartesian force
/// of eq. (10) applied through `J_v^T`; the orientation held by a rotational
/// spring-damper; joint damping in the null space for the redundant joint. The KUKA terms
/// are evaluated at every integration sub-step (KUKA's inner loop runs faster than 1 kHz);
/// the commanded and the human force are held over the period.
#[derive(Debug, Clone)]
pub struct SimulatedArm {
    chain: Chain,
    limits: JointLimits,
    params: ArmParams,
    q: JointVector,
    qd: JointVector,
    orientation: Matrix3<f64>,
    rng: Rng,
    saturated: bool,
    substeps: usize,
    last_mass: Option<nalgebra::Cholesky<f64, nalgebra::Const<N>>>,
    /// Link poses and Jacobian at `q` as it is now: a period's measurement, its frozen
    /// quantities and its first sub-step all need them at the same joint angles.
    kinematics: Option<Kinematics>,
}

/// Forward kinematics and the geometric Jacobian at one joint vector.
#[derive(Debug, Clone)]
struct Kinematics {
    q: JointVector,
    poses: LinkPoses,
    jacobian: SMatrix<f64, 6, N>,
}

/// The quantities held over a period's sub-steps.
struct Frozen {
    mass: Option<nalgebra::Cholesky<f64, nalgebra::Const<N>>>,
    null_projector: MassMatrix,
    mass_diagonal: JointVector,
    lambda: Matrix3<f64>,
}

/// Nominal inertia for KUKA's rotational Cartesian damping, kg m^2 (the wrist about the
/// flange; the true value depends on the axis).
const WRIST_INERTIA: f64 = 7e-5;

/// What KUKA's controller is asked to do over a period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmCommand {
    /// The paper's set-up: a Cartesian force (N) through `J_v^T`, orientation held by the
    /// rotational spring-damper of [`ArmParams`], null-space damping.
    Cartesian(Vector3<f64>),
    /// Joint impedance (FRI strategy 30): `tau = k (q_d - q) - D qd + tau_add` with
    /// `D = 2 xi sqrt(k M_ii)`; zero stiffness and damping make it torque control.
    JointImpedance {
        /// Set-point, rad.
        q_d: [f64; N],
        /// Stiffness, Nm/rad.
        stiffness: [f64; N],
        /// Normalised damping xi.
        damping: [f64; N],
        /// Additional torque, Nm.
        torque: [f64; N],
    },
    /// Cartesian impedance (FRI strategy 20): spring-damper to a pose, damping from a ratio
    /// and the Cartesian inertia, plus an additional wrench; null-space damping.
    CartesianImpedance {
        /// Set-point orientation.
        rotation: Matrix3<f64>,
        /// Set-point position, m.
        translation: [f64; 3],
        /// Stiffness: x, y, z (N/m), about x, y, z (Nm/rad).
        stiffness: [f64; 6],
        /// Normalised damping, same order.
        damping: [f64; 6],
        /// Additional force, N.
        force: [f64; 3],
        /// Additional moment, Nm.
        moment: [f64; 3],
    },
}

/// Smallest eigenvalue of a symmetric 3 x 3 matrix (closed form, Smith 1961).
fn smallest_eigenvalue(a: &Matrix3<f64>) -> f64 {
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let q = a.trace() / 3.0;
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p == 0.0 {
        return q;
    }
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
}

impl SimulatedArm {
    /// An arm at rest at `q0`, holding the flange orientation it has there.
    pub fn new(chain: Chain, limits: JointLimits, params: ArmParams, q0: JointVector) -> Self {
        let orientation = chain.flange(&q0).rotation;
        Self {
            chain,
            limits,
            rng: Rng::new(params.seed),
            params,
            q: q0,
            qd: JointVector::zeros(),
            orientation,
            saturated: false,
            substeps: params.substeps.max(1),
            last_mass: None,
            kinematics: None,
        }
    }

    /// The rigid-body model.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Joint positions, rad.
    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// Joint velocities, rad/s.
    pub fn qd(&self) -> &JointVector {
        &self.qd
    }

    /// True flange position, m.
    pub fn position(&self) -> Vector3<f64> {
        self.chain.flange(&self.q).translation
    }

    /// True flange velocity, m/s.
    pub fn velocity(&self) -> Vector3<f64> {
        let j = self.chain.jacobian(&self.q);
        j.fixed_rows::<3>(0) * self.qd
    }

    /// The measurement of this period, given the true external force `f_h` (N) acting
    /// at the flange.
    pub fn measure(&mut self, f_h: &Vector3<f64>) -> ArmMeasurement {
        let Kinematics {
            poses, jacobian: j, ..
        } = self.kinematics_at(&self.q.clone());
        let jv: SMatrix<f64, 3, N> = j.fixed_rows::<3>(0).into_owned();
        let sigma_min = smallest_eigenvalue(&(jv * jv.transpose())).max(0.0).sqrt();
        let reliable = sigma_min >= self.params.singular_threshold;
        let noise = Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal())
            * self.params.force_noise;
        let f_ext_hat = if reliable {
            f_h + Vector3::from(self.params.force_bias) + noise
        } else {
            Vector3::zeros()
        };
        // Lambda = (J_v M^-1 J_v^T)^-1, with the mass matrix of the last sub-step (at most
        // half a period old) when there is one.
        let mass = match self.last_mass.take() {
            Some(m) => Some(m),
            None => self.chain.mass_matrix_at(&poses).cholesky(),
        };
        let lambda = mass
            .as_ref()
            .and_then(|m| (jv * m.solve(&jv.transpose())).try_inverse())
            .unwrap_or_else(Matrix3::identity);
        self.last_mass = mass;
        ArmMeasurement {
            q: self.q,
            qd: self.qd,
            p: poses[N - 1].translation,
            v: jv * self.qd,
            f_ext_hat,
            f_ext_reliable: reliable,
            position_limit: (0..N).any(|i| self.q[i].abs() > self.limits.position[i]),
            velocity_limit: (0..N).any(|i| self.qd[i].abs() > self.limits.velocity[i]),
            torque_saturated: self.saturated,
            lambda,
        }
    }

    /// Joint acceleration at state (q, qd): the KUKA controller's torques (Cartesian force
    /// through `J_v^T`, orientation spring-damper through `J_w^T`, null-space damping,
    /// saturated at the torque limits), residual friction and the human force. Gravity is
    /// compensated exactly, so only the Coriolis/centrifugal bias remains. The mass matrix
    /// and the null-space projector are those of the period's start (`frozen`): over
    /// 1 ms the joints move by about 1e-4 rad and both change by far less than the
    /// integration error, at a fraction of the cost.
    fn acceleration(
        &self,
        q: &JointVector,
        qd: &JointVector,
        command: &ArmCommand,
        f_h: &Vector3<f64>,
        frozen: &Frozen,
    ) -> (JointVector, bool) {
        let (poses, j) = match &self.kinematics {
            // Bit-identical joint angles: the same poses and Jacobian.
            Some(k) if k.q == *q => (k.poses, k.jacobian),
            _ => {
                let poses = self.chain.link_poses(q);
                let j = self.chain.jacobian_at(&poses);
                (poses, j)
            }
        };
        let jv = j.fixed_rows::<3>(0);
        let jw = j.fixed_rows::<3>(3);
        let omega = jw * qd;
        let null = frozen.null_projector * (-qd * self.params.null_damping);
        let mut tau = match command {
            ArmCommand::Cartesian(f_c) => {
                let moment = -rotation_error(&poses[N - 1].rotation, &self.orientation)
                    * self.params.rot_stiffness
                    - omega * self.params.rot_damping;
                jv.transpose() * f_c + jw.transpose() * moment + null
            }
            ArmCommand::JointImpedance {
                q_d,
                stiffness,
                damping,
                torque,
            } => {
                let mut tau = JointVector::from(*torque);
                for i in 0..N {
                    let d =
                        2.0 * damping[i] * (stiffness[i] * frozen.mass_diagonal[i]).max(0.0).sqrt();
                    tau[i] += stiffness[i] * (q_d[i] - q[i]) - d * qd[i];
                }
                tau
            }
            ArmCommand::CartesianImpedance {
                rotation,
                translation,
                stiffness,
                damping,
                force,
                moment,
            } => {
                let p = poses[N - 1].translation;
                let mut f = Vector3::from(*force);
                let mut m = Vector3::from(*moment);
                let v = jv * qd;
                let err_r = rotation_error(&poses[N - 1].rotation, rotation);
                for i in 0..3 {
                    let d_lin =
                        2.0 * damping[i] * (stiffness[i] * frozen.lambda[(i, i)]).max(0.0).sqrt();
                    f[i] += stiffness[i] * (translation[i] - p[i]) - d_lin * v[i];
                    // Rotational damping from the same ratio and a nominal wrist inertia.
                    let d_rot = 2.0 * damping[3 + i] * (stiffness[3 + i] * WRIST_INERTIA).sqrt();
                    m[i] += -stiffness[3 + i] * err_r[i] - d_rot * omega[i];
                }
                jv.transpose() * f + jw.transpose() * m + null
            }
        };
        let mut saturated = false;
        let c = self.params.friction_fraction;
        for i in 0..N {
            let limit = self.limits.torque[i];
            if tau[i].abs() > limit {
                tau[i] = tau[i].clamp(-limit, limit);
                saturated = true;
            }
            tau[i] -= c
                * (COULOMB[i] * (qd[i] / self.params.friction_smoothing).tanh()
                    + VISCOUS[i] * qd[i]);
        }
        let tau = tau + jv.transpose() * f_h - self.chain.coriolis_torques_at(&poses, qd);
        let qdd = frozen
            .mass
            .as_ref()
            .map(|m| m.solve(&tau))
            .unwrap_or_else(JointVector::zeros);
        (qdd, saturated)
    }

    /// Poses and Jacobian at `q`, from the cache when `q` is the one cached.
    fn kinematics_at(&mut self, q: &JointVector) -> Kinematics {
        match &self.kinematics {
            Some(k) if k.q == *q => k.clone(),
            _ => {
                let poses = self.chain.link_poses(q);
                let k = Kinematics {
                    q: *q,
                    jacobian: self.chain.jacobian_at(&poses),
                    poses,
                };
                self.kinematics = Some(k.clone());
                k
            }
        }
    }

    fn freeze(&mut self, need_lambda: bool) -> Frozen {
        let Kinematics {
            poses, jacobian: j, ..
        } = self.kinematics_at(&self.q.clone());
        // Null-space projector for torques: I - J^T (J J^T + l^2 I)^-1 J.
        let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * 1e-6;
        let null_projector = match jjt.try_inverse() {
            Some(inv) => MassMatrix::identity() - j.transpose() * inv * j,
            None => MassMatrix::zeros(),
        };
        let m = self.chain.mass_matrix_at(&poses);
        let mass = m.cholesky();
        let jv: SMatrix<f64, 3, N> = j.fixed_rows::<3>(0).into_owned();
        let lambda = if need_lambda {
            mass.as_ref()
                .and_then(|c| (jv * c.solve(&jv.transpose())).try_inverse())
                .unwrap_or_else(Matrix3::identity)
        } else {
            Matrix3::identity()
        };
        Frozen {
            mass,
            null_projector,
            mass_diagonal: m.diagonal(),
            lambda,
        }
    }

    /// Advances by `dt` (s) under the commanded force `f_c` and the human force `f_h`
    /// (N, base frame, at the flange), both held over the period. Semi-implicit
    /// (symplectic) Euler in `substeps` pieces: stable for the wrist's stiff, damped
    /// rotational mode where explicit schemes of the same cost are not, and free of the
    /// energy drift of explicit Euler.
    pub fn step(&mut self, f_c: &Vector3<f64>, f_h: &Vector3<f64>, dt: f64) {
        self.step_command(&ArmCommand::Cartesian(*f_c), f_h, dt);
    }

    /// Advances by `dt` under a joint-level or Cartesian-impedance command as KUKA's
    /// controller executes it (evaluated at every sub-step, gravity compensated), and the
    /// human force `f_h`.
    pub fn step_command(&mut self, command: &ArmCommand, f_h: &Vector3<f64>, dt: f64) {
        let h = dt / self.substeps as f64;
        let frozen = self.freeze(matches!(command, ArmCommand::CartesianImpedance { .. }));
        let mut saturated = false;
        for _ in 0..self.substeps {
            let (a, sat) = self.acceleration(&self.q, &self.qd, command, f_h, &frozen);
            self.qd += a * h;
            self.q += self.qd * h;
            saturated |= sat;
        }
        self.last_mass = frozen.mass;
        self.saturated = saturated;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_eigenvalue_matches_the_iterative_one() {
        let m = Matrix3::new(2.0, 0.3, -0.1, 0.3, 1.5, 0.2, -0.1, 0.2, 0.4);
        let expected = m.symmetric_eigenvalues().min();
        assert!((smallest_eigenvalue(&m) - expected).abs() < 1e-12);
        assert_eq!(smallest_eigenvalue(&Matrix3::identity()), 1.0);
    }
}
