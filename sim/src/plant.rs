//! The robot as the scenarios drive it: the 7-joint LWR4+ or the point mass, behind one
//! narrow interface.

use control::{CartesianModel, PoseInput, PoseOutput, Vec3};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

use crate::arm::{ArmCommand, ArmParams, SimulatedArm};
use crate::chain::JointVector;
use crate::lwr4::{isir, limits_set_a};
use crate::point_mass::PointMass;
use crate::rng::Rng;

/// What the controller receives from a plant each period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensed {
    /// Measured position, m.
    pub p: Vec3,
    /// Measured velocity, m/s.
    pub v: Vec3,
    /// Estimated external force (bias and noise included), N.
    pub f_ext_hat: Vec3,
    /// The Cartesian model at this state, for the optional feedforward.
    pub model: CartesianModel,
    /// The measured orientation, angular velocity and estimated external moment, when the
    /// plant has an orientation (the LWR4+; the point mass has none).
    pub pose: Option<PoseInput>,
}

/// A simulated robot: senses itself under a true external wrench and moves under a
/// commanded and an external wrench.
pub trait Plant {
    /// True position (m) and velocity (m/s) of the end-effector.
    fn state(&self) -> (Vec3, Vec3);
    /// True orientation and angular velocity (rad/s) of the end-effector, if it has one.
    fn orientation(&self) -> Option<(UnitQuaternion<f64>, Vec3)>;
    /// The controller's measurement with the true external force `f_h` (N) and moment `m_h`
    /// (Nm) acting.
    fn sense(&mut self, f_h: &Vec3, m_h: &Vec3) -> Sensed;
    /// Advances by `dt` under the commanded force `f_c`, the controller's orientation
    /// command `pose` (without it the robot holds its orientation itself, as in the paper)
    /// and the external force `f_h` and moment `m_h`.
    fn advance(&mut self, f_c: &Vec3, pose: Option<&PoseOutput>, f_h: &Vec3, m_h: &Vec3, dt: f64);
}

/// Which plant a scenario runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlantKind {
    /// The 7-joint LWR4+ with the KUKA layer ([`SimulatedArm`]).
    Lwr4,
    /// The Cartesian point mass of eq. (7) ([`PointMass`]), with the same sensor model.
    PointMass,
}

/// The joint configuration the scenarios start from: elbow bent, flange in front of the
/// robot, well away from singularities.
pub fn home() -> JointVector {
    JointVector::from([0.0, 0.6, 0.0, -1.4, 0.0, 0.7, 0.0])
}

/// Start position of the scenarios' movement: the flange at [`home`].
pub fn home_position() -> Vec3 {
    // Computed once: the scenarios' paths and people ask for it at every sample.
    static HOME: std::sync::OnceLock<Vec3> = std::sync::OnceLock::new();
    *HOME.get_or_init(|| isir().flange(&home()).translation)
}

impl Plant for SimulatedArm {
    fn state(&self) -> (Vec3, Vec3) {
        (self.position(), self.velocity())
    }
    fn orientation(&self) -> Option<(UnitQuaternion<f64>, Vec3)> {
        Some((quaternion(&self.flange_rotation()), self.angular_velocity()))
    }
    fn sense(&mut self, f_h: &Vec3, m_h: &Vec3) -> Sensed {
        let m = self.measure_wrench(f_h, m_h);
        Sensed {
            p: m.p,
            v: m.v,
            f_ext_hat: m.f_ext_hat,
            model: CartesianModel {
                lambda: m.lambda,
                coriolis: Matrix3::zeros(),
            },
            pose: Some(PoseInput {
                q: quaternion(&m.rotation),
                w: m.w,
                m_ext: m.m_ext_hat,
            }),
        }
    }
    fn advance(&mut self, f_c: &Vec3, pose: Option<&PoseOutput>, f_h: &Vec3, m_h: &Vec3, dt: f64) {
        let command = match pose {
            Some(pose) => ArmCommand::Pose {
                force: *f_c,
                rotation: pose.q_d.to_rotation_matrix().into_inner(),
                w_d: pose.w_d,
                stiffness: pose.stiffness,
                damping: pose.damping,
            },
            None => ArmCommand::Cartesian(*f_c),
        };
        self.step_wrench(&command, f_h, m_h, dt);
    }
}

/// The unit quaternion of a rotation matrix that is orthonormal up to rounding.
pub fn quaternion(r: &Matrix3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r))
}

/// The point mass with the LWR4+'s sensor model (bias and white noise on the force).
#[derive(Debug, Clone)]
pub struct SensedPointMass {
    mass: PointMass,
    params: ArmParams,
    rng: Rng,
}

impl SensedPointMass {
    /// A point mass with the translational inertia the LWR4+ shows at its home pose.
    pub fn at_home(params: ArmParams) -> Self {
        let mut arm = SimulatedArm::new(isir(), limits_set_a(), params, home());
        let lambda = arm.measure(&Vec3::zeros()).lambda;
        let lambda = (lambda + lambda.transpose()) * 0.5;
        // The LWR4+'s inertia at home is symmetric positive definite.
        let mass = PointMass::new(lambda, home_position()).expect("physical inertia");
        Self {
            mass,
            rng: Rng::new(params.seed),
            params,
        }
    }
}

impl Plant for SensedPointMass {
    fn state(&self) -> (Vec3, Vec3) {
        (self.mass.p, self.mass.v)
    }
    fn orientation(&self) -> Option<(UnitQuaternion<f64>, Vec3)> {
        None
    }
    fn sense(&mut self, f_h: &Vec3, _m_h: &Vec3) -> Sensed {
        let noise = Vec3::new(self.rng.normal(), self.rng.normal(), self.rng.normal())
            * self.params.force_noise;
        Sensed {
            p: self.mass.p,
            v: self.mass.v,
            f_ext_hat: f_h + Vec3::from(self.params.force_bias) + noise,
            model: CartesianModel {
                lambda: *self.mass.lambda(),
                coriolis: Matrix3::zeros(),
            },
            pose: None,
        }
    }
    fn advance(&mut self, f_c: &Vec3, _: Option<&PoseOutput>, f_h: &Vec3, _: &Vec3, dt: f64) {
        self.mass.step(&(f_c + f_h), dt);
    }
}

/// A plant of the given kind at home.
pub fn make_plant(kind: PlantKind, params: ArmParams) -> Box<dyn Plant> {
    match kind {
        PlantKind::Lwr4 => Box::new(SimulatedArm::new(isir(), limits_set_a(), params, home())),
        PlantKind::PointMass => Box::new(SensedPointMass::at_home(params)),
    }
}
