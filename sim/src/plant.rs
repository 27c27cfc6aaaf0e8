//! The robot as the scenarios drive it: the 7-joint LWR4+ or the point mass, behind one
//! narrow interface.

use control::{CartesianModel, Vec3};
use nalgebra::Matrix3;

use crate::arm::{ArmParams, SimulatedArm};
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
}

/// A simulated robot: senses itself under a true external force and moves under a
/// commanded and an external force.
pub trait Plant {
    /// True position (m) and velocity (m/s) of the end-effector.
    fn state(&self) -> (Vec3, Vec3);
    /// The controller's measurement with the true external force `f_h` acting (N).
    fn sense(&mut self, f_h: &Vec3) -> Sensed;
    /// Advances by `dt` under the commanded force `f_c` and the external force `f_h`.
    fn advance(&mut self, f_c: &Vec3, f_h: &Vec3, dt: f64);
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
    fn sense(&mut self, f_h: &Vec3) -> Sensed {
        let m = self.measure(f_h);
        Sensed {
            p: m.p,
            v: m.v,
            f_ext_hat: m.f_ext_hat,
            model: CartesianModel {
                lambda: m.lambda,
                coriolis: Matrix3::zeros(),
            },
        }
    }
    fn advance(&mut self, f_c: &Vec3, f_h: &Vec3, dt: f64) {
        self.step(f_c, f_h, dt);
    }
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
    fn sense(&mut self, f_h: &Vec3) -> Sensed {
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
        }
    }
    fn advance(&mut self, f_c: &Vec3, f_h: &Vec3, dt: f64) {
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
