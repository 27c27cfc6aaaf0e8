//! The KUKA LWR4+ parameter sets of shared/specs/lwr4.md.
//!
//! Sources (as credited there): joint layout and axes from CentroEPiaggio/kuka-lwr
//! `lwr_description/model/kuka_lwr.urdf.xacro`; link masses, centres of mass and inertias
//! from the ISIR SolidWorks export, kuka-isir/rtt_lwr `lwr_description/urdf/lwr.urdf.xacro`
//! at commit da09857 (licence CeCILL-C), rounded to five digits as in the spec's table 2.2.
//! The same model ships as a URDF, `sim/urdf/lwr4plus.urdf`; `sim/tests/urdf.rs` parses it
//! with urdf-rs and checks these constants against it.

#![allow(clippy::needless_range_loop)] // per-joint arrays built in step

use nalgebra::{Matrix3, Vector3};

use crate::chain::{Chain, Inertial, Joint, N};

/// KUKA's names of the seven axes, in the physical (FRI) order.
pub const JOINT_NAMES: [&str; N] = ["A1", "A2", "E1", "A3", "A4", "A5", "A6"];

/// The LWR4+ as a URDF (links `lwr_link_0` .. `lwr_link_7` with their inertias, joints with
/// their limits), the model [`isir`] is typed from; `sim/tests/urdf.rs` checks the two agree.
pub const URDF: &str = include_str!("../urdf/lwr4plus.urdf");

const Z: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);
const NEG_Y: Vector3<f64> = Vector3::new(0.0, -1.0, 0.0);
const POS_Y: Vector3<f64> = Vector3::new(0.0, 1.0, 0.0);
const AXES: [Vector3<f64>; N] = [Z, NEG_Y, Z, POS_Y, Z, NEG_Y, Z];

fn joints(offsets: [f64; N]) -> [Joint; N] {
    let mut out = [Joint {
        origin: Vector3::zeros(),
        axis: Z,
    }; N];
    for i in 0..N {
        out[i] = Joint {
            origin: Vector3::new(0.0, 0.0, offsets[i]),
            axis: AXES[i],
        };
    }
    out
}

fn inertial(mass: f64, com: [f64; 3], i: [f64; 6]) -> Inertial {
    let [ixx, iyy, izz, ixy, ixz, iyz] = i;
    Inertial {
        mass,
        com: Vector3::from(com),
        inertia: Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz),
    }
}

/// The primary model: ISIR joint origins and SolidWorks link parameters (spec 1.2, 2.2),
/// gravity 9.81 m/s^2 along -z, flange = link 7 origin. Moving mass 12.42 kg.
pub fn isir() -> Chain {
    Chain {
        joints: joints([0.102, 0.2085, 0.1915, 0.2085, 0.1915, 0.1985, 0.078]),
        links: [
            inertial(
                2.3034,
                [0.0, 0.02333, 0.11815],
                [0.015608, 0.015347, 0.004407, 6.0e-8, -1.6e-7, 0.003192],
            ),
            inertial(
                2.3034,
                [0.0, -0.03275, 0.07366],
                [0.014235, 0.014132, 0.004248, -3.7e-8, 1.7e-7, 0.002281],
            ),
            inertial(
                2.3034,
                [0.0, -0.02333, 0.11815],
                [0.015610, 0.015348, 0.004407, 4.8e-8, 1.2e-7, -0.003192],
            ),
            inertial(
                2.3034,
                [0.0, 0.03274, 0.07366],
                [0.014234, 0.014132, 0.004248, -5.9e-8, -1.6e-7, -0.002281],
            ),
            inertial(
                1.6006,
                [0.0, 0.02078, 0.08621],
                [0.008808, 0.008135, 0.003597, 1.2e-7, -5.7e-8, 0.002614],
            ),
            inertial(
                1.4930,
                [0.0, -0.00452, -0.00295],
                [0.002985, 0.002998, 0.003236, -4.0e-9, -1.7e-9, -2.54e-5],
            ),
            inertial(
                0.10869,
                [0.0, 0.0, -0.01581],
                [4.18e-5, 4.18e-5, 7.01e-5, 0.0, 0.0, 0.0],
            ),
        ],
        gravity: Vector3::new(0.0, 0.0, -9.81),
    }
}

/// The CentroEPiaggio joint layout (spec 1.2) with the ISIR link parameters: the frame set
/// of the forward-kinematics test vectors of spec 1.4 (flange at z = 1.1785 m in the
/// candle pose).
pub fn centro_epiaggio_kinematics() -> Chain {
    Chain {
        joints: joints([0.11, 0.2005, 0.20, 0.20, 0.20, 0.19, 0.078]),
        ..isir()
    }
}

/// Joint position, velocity and torque limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Symmetric position limit: `|q_i| <= position[i]`. Unit: rad.
    pub position: [f64; N],
    /// Velocity limit. Unit: rad/s.
    pub velocity: [f64; N],
    /// Torque limit. Unit: Nm.
    pub torque: [f64; N],
}

/// Limit set A of spec 1.5 (the LBR 4+ data sheet values), the simulator's limits.
pub fn limits_set_a() -> JointLimits {
    let deg = std::f64::consts::PI / 180.0;
    JointLimits {
        position: [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0].map(|d| d * deg),
        velocity: [110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0].map(|d| d * deg),
        torque: [176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0],
    }
}
