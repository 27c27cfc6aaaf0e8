//! Simulation models for phri, starting with the KUKA LWR4+ rigid-body model.
//!
//! What it is: a virtual human hand, a flat wall to press on, the Cartesian point-mass model of eq. (7) for fast tests, and the arm's
//! kinematics and dynamics (forward kinematics, geometric Jacobian,
//! recursive Newton-Euler, composite-rigid-body mass matrix, forward dynamics) for a serial
//! chain of seven revolute joints, with the parameter set of shared/specs/lwr4.md.
//! What it is not: it reads no clock, opens nothing and logs nothing; every function is a
//! pure computation on fixed-size nalgebra types and allocates nothing.

mod arm;
mod chain;
mod human;
mod lwr4;
mod plant;
mod point_mass;
mod rng;
pub mod scenario;
pub mod study;
mod wall;

pub use arm::{ArmCommand, ArmMeasurement, ArmParams, SimulatedArm};
pub use chain::{Chain, Inertial, Joint, JointVector, LinkFrames, LinkPoses, MassMatrix, Pose};
pub use human::{HandParams, Intention, VirtualHuman, VirtualWrist, WristParams};
pub use lwr4::{JOINT_NAMES, JointLimits, URDF, centro_epiaggio_kinematics, isir, limits_set_a};
pub use plant::{
    Plant, PlantKind, Sensed, SensedPointMass, home, home_position, make_plant, quaternion,
};
pub use point_mass::PointMass;
pub use rng::Rng;
pub use wall::{Wall, WallError, WallProblem};
