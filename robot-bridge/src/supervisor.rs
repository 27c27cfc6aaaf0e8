//! The safety supervisor: checked every period, a plain type with its own tests.
//!
//! Limits and defaults follow shared/specs/lwr4.md section 5: the reference speed of hand
//! guiding (0.25 m/s), the ISO/TS 15066 quasi-static hand limit for the external force and the
//! transient contact force of the hand as the budget of the whole commanded force F_c
//! (280 N), the stricter of the two LWR4+ joint-limit sets, and the
//! FRI link's quality and missed measurements. Any violation is a fault: the bridge performs a
//! controlled stop and waits for an explicit reset.

pub use contract::Fault;
use control::Vec3;
use serde::{Deserialize, Serialize};

/// Joints of the LWR4+.
pub const JOINTS: usize = 7;

/// The supervisor's limits. Every field documents its unit and default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Lower corner of the allowed workspace box for the measured and desired positions.
    /// Unit: m, base frame. Default (-0.95, -0.95, 0.05): the LWR4+'s reach, above its base plate.
    pub workspace_min: [f64; 3],
    /// Upper corner. Unit: m. Default (0.95, 0.95, 1.25).
    pub workspace_max: [f64; 3],
    /// Largest speed of the reference p_d_dot. Unit: m/s. Default 0.25 (hand guiding).
    pub max_reference_speed: f64,
    /// Largest measured end-effector speed. Unit: m/s. Default 0.5.
    pub max_speed: f64,
    /// Largest external force estimate. Unit: N. Default 140 (ISO/TS 15066 hand, quasi-static).
    pub max_external_force: f64,
    /// Largest commanded Cartesian force `|F_c|`, all of eq. (10) (spring, damping, tank
    /// input, feed-forward) and the hold, move and stop forces: the supervisor faults above
    /// it and the bridge scales F_c down to it before sending. Unit: N. Default 280, the
    /// ISO/TS 15066 transient contact limit of the hand (the arm's are 300-320 N).
    pub max_command_force: f64,
    /// Largest commanded moment `|M_c|`, the controller's orientation command of a cycle or
    /// of the move to its start, capped and checked as the force is: the supervisor faults
    /// above it and the bridge scales M_c down to it before sending. Unit: Nm. Default 30:
    /// the torque limit of the wrist's joints 6 and 7 (specs/lwr4.md 1.5) and the KRL
    /// program's `$stiffness.maxforce` about a, b and c.
    pub max_command_moment: f64,
    /// Largest rise of the added stiffness k in one period. Unit: N/m. Default 5 (the law of
    /// (13) rises by at most k_f (sqrt(k_max) + w_min) T = 0.6 N/m per ms with TABLE I).
    pub max_stiffness_rise: f64,
    /// Largest jump of the reference between two periods. Unit: m. Default 0.002.
    pub max_reference_step: f64,
    /// Margin inside the joint position limits. Unit: rad. Default 0.05.
    pub joint_position_margin: f64,
    /// Joint position limits (symmetric). Unit: rad. Default 170/120 degrees alternating.
    pub joint_position: [f64; JOINTS],
    /// Joint velocity limits. Unit: rad/s. Default the stricter set of specs/lwr4.md 1.5.
    pub joint_velocity: [f64; JOINTS],
    /// Joint torque limits. Unit: Nm. Default the stricter set of specs/lwr4.md 1.5.
    pub joint_torque: [f64; JOINTS],
    /// Most consecutive missing measurements tolerated. Default 10 (10 ms at 1 kHz).
    pub max_missed_measurements: u32,
}

impl Default for Limits {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            workspace_min: [-0.95, -0.95, 0.05],
            workspace_max: [0.95, 0.95, 1.25],
            max_reference_speed: 0.25,
            max_speed: 0.5,
            max_external_force: 140.0,
            max_command_force: 280.0,
            max_command_moment: 30.0,
            max_stiffness_rise: 5.0,
            max_reference_step: 0.002,
            joint_position_margin: 0.05,
            joint_position: [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0].map(|d| d * deg),
            joint_velocity: [110.0, 110.0, 112.5, 112.5, 180.0, 112.5, 112.5].map(|d| d * deg),
            joint_torque: [176.0, 176.0, 100.0, 100.0, 100.0, 30.0, 30.0],
            max_missed_measurements: 10,
        }
    }
}

/// The safe ceilings of the limits: a configuration may tighten a limit, never loosen it
/// past these. Each names its source in shared/specs/lwr4.md.
pub mod ceiling {
    /// Reference speed, m/s: ISO 10218-1 reduced speed and the usual hand-guiding figure (5.2).
    pub const REFERENCE_SPEED: f64 = 0.25;
    /// Measured end-effector speed, m/s: ISO/TS 15066 transient contact of the hand with the
    /// LWR4+'s moving mass and a 1 kg tool (5.1, 1.37 m/s).
    pub const SPEED: f64 = 1.37;
    /// External force, N: ISO/TS 15066 transient contact of the hand (5.1).
    pub const EXTERNAL_FORCE: f64 = 280.0;
    /// Commanded force |F_c|, N: the same transient hand limit (5.1).
    pub const COMMAND_FORCE: f64 = 280.0;
    /// Commanded moment |M_c|, Nm: the torque limit of the wrist's joints 6 and 7 (1.5).
    pub const COMMAND_MOMENT: f64 = 30.0;
    /// Stiffness rise per period, N/m: the Sunrise example's ramp of at most 100 N/m per
    /// control cycle (3.2).
    pub const STIFFNESS_RISE: f64 = 100.0;
    /// Reference step per period, m: 10 mm (10 m/s at 1 kHz, far above any reference speed
    /// allowed; the step guards against jumps, the speed limit against drift).
    pub const REFERENCE_STEP: f64 = 0.01;
    /// Consecutive missed measurements: libfranka stops after 20 (5.3).
    pub const MISSED_MEASUREMENTS: u32 = 20;
}

/// A limit outside what the arm allows; the message names the key and the allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct InvalidLimit(String);

impl InvalidLimit {
    fn new(message: String) -> Self {
        Self(message)
    }
}

impl Limits {
    /// Checks every limit: positive and finite, inside its ceiling ([`ceiling`]; the joint
    /// limits at most the stricter LWR4+ set of specs/lwr4.md 1.5), and a non-empty
    /// workspace box inside the arm's reach. The error names the key and the allowed range.
    pub fn validate(&self) -> Result<(), InvalidLimit> {
        let bounded: [(&str, f64, f64); 8] = [
            (
                "max_reference_speed",
                self.max_reference_speed,
                ceiling::REFERENCE_SPEED,
            ),
            ("max_speed", self.max_speed, ceiling::SPEED),
            (
                "max_external_force",
                self.max_external_force,
                ceiling::EXTERNAL_FORCE,
            ),
            (
                "max_command_force",
                self.max_command_force,
                ceiling::COMMAND_FORCE,
            ),
            (
                "max_command_moment",
                self.max_command_moment,
                ceiling::COMMAND_MOMENT,
            ),
            (
                "max_stiffness_rise",
                self.max_stiffness_rise,
                ceiling::STIFFNESS_RISE,
            ),
            (
                "max_reference_step",
                self.max_reference_step,
                ceiling::REFERENCE_STEP,
            ),
            (
                "max_missed_measurements",
                f64::from(self.max_missed_measurements),
                f64::from(ceiling::MISSED_MEASUREMENTS),
            ),
        ];
        for (name, v, hi) in bounded {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(InvalidLimit::new(format!(
                    "{name} = {v} is outside the allowed range (0, {hi}]"
                )));
            }
        }
        let reach = Limits::default();
        for axis in 0..3 {
            let (lo, hi) = (self.workspace_min[axis], self.workspace_max[axis]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(InvalidLimit::new(format!(
                    "workspace_min[{axis}] = {lo} is invalid: finite and below workspace_max[{axis}] = {hi}"
                )));
            }
            if lo < reach.workspace_min[axis] || hi > reach.workspace_max[axis] {
                return Err(InvalidLimit::new(format!(
                    "workspace[{axis}] = [{lo}, {hi}] is outside the LWR4+'s reach [{}, {}]",
                    reach.workspace_min[axis], reach.workspace_max[axis]
                )));
            }
        }
        for (name, values, ceilings) in [
            ("joint_position", self.joint_position, reach.joint_position),
            ("joint_velocity", self.joint_velocity, reach.joint_velocity),
            ("joint_torque", self.joint_torque, reach.joint_torque),
        ] {
            for i in 0..JOINTS {
                let (v, hi) = (values[i], ceilings[i]);
                if !(v.is_finite() && v > 0.0 && v <= hi + 1e-9) {
                    return Err(InvalidLimit::new(format!(
                        "{name}[{i}] = {v} is outside the allowed range (0, {hi}] (the stricter LWR4+ limit set)"
                    )));
                }
            }
        }
        if !(self.joint_position_margin.is_finite() && self.joint_position_margin >= 0.0) {
            return Err(InvalidLimit::new(format!(
                "joint_position_margin = {} is invalid: non-negative",
                self.joint_position_margin
            )));
        }
        Ok(())
    }
}

/// What the supervisor looks at in one period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// Measured position, m.
    pub p: Vec3,
    /// Measured velocity, m/s.
    pub v: Vec3,
    /// External force estimate, N.
    pub f_ext: Vec3,
    /// Desired position, m (equal to p when no reference is active).
    pub p_d: Vec3,
    /// Desired velocity, m/s.
    pub v_d: Vec3,
    /// The controller's spring force `k_c e`, N.
    pub spring: Vec3,
    /// The variable-stiffness input u_c, N.
    pub u_c: Vec3,
    /// The whole commanded force F_c, N.
    pub f_c: Vec3,
    /// The controller's commanded moment M_c, Nm (zero when the link holds the orientation).
    pub m_c: Vec3,
    /// Added stiffness k, N/m.
    pub k: f64,
    /// Joint positions, velocities and torques, when the link reports them.
    pub joints: Option<JointObservation>,
    /// Consecutive missing measurements.
    pub missed: u32,
    /// A fault reported by the link itself.
    pub link_fault: Option<&'static str>,
    /// The reference p_d follows, if one is active (a move, a cycle, a jog of the idle
    /// hold), by a number that changes whenever a new one begins: speeds of p_d are checked
    /// while one is active, jumps only between two periods of the same one. A new reference
    /// starts where the arm is, not where the last one ended (an idle hold anchored at a
    /// person who pushed the arm 3 cm off the path is no jump).
    pub reference: Option<u64>,
}

/// Joint-level measurements.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointObservation {
    /// Positions, rad.
    pub q: [f64; JOINTS],
    /// Velocities, rad/s.
    pub qd: [f64; JOINTS],
    /// Torques, Nm.
    pub tau: [f64; JOINTS],
}

/// Checks each period against [`Limits`]; remembers the previous period for jumps.
#[derive(Debug, Clone)]
pub struct Supervisor {
    limits: Limits,
    /// The last period's reference, its p_d and its k.
    previous: Option<(u64, Vec3, f64)>,
}

fn finite(v: &Vec3) -> bool {
    v.iter().all(|c| c.is_finite())
}

impl Supervisor {
    /// A supervisor with `limits`.
    pub fn new(limits: Limits) -> Self {
        Self {
            limits,
            previous: None,
        }
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Forgets the previous period (after a reset, or when a new reference starts).
    pub fn restart(&mut self) {
        self.previous = None;
    }

    /// Checks one period; the first violation found, in order of severity.
    pub fn check(&mut self, o: &Observation) -> Option<Fault> {
        let l = &self.limits;
        for (signal, v) in [
            ("measured position", &o.p),
            ("measured velocity", &o.v),
            ("external force", &o.f_ext),
            ("desired position", &o.p_d),
            ("desired velocity", &o.v_d),
            ("control input", &o.u_c),
            ("spring force", &o.spring),
            ("commanded force", &o.f_c),
        ] {
            if !finite(v) {
                return Some(Fault::NonFinite {
                    signal: signal.into(),
                });
            }
        }
        if !o.k.is_finite() {
            return Some(Fault::NonFinite {
                signal: "stiffness".into(),
            });
        }
        if let Some(reason) = o.link_fault {
            return Some(Fault::Link {
                reason: reason.into(),
            });
        }
        if o.missed > l.max_missed_measurements {
            return Some(Fault::MissedMeasurements { count: o.missed });
        }
        for (signal, p) in [("measured", &o.p), ("desired", &o.p_d)] {
            for axis in 0..3 {
                if p[axis] < l.workspace_min[axis] || p[axis] > l.workspace_max[axis] {
                    return Some(Fault::Workspace {
                        signal: signal.into(),
                        axis,
                        value: p[axis],
                    });
                }
            }
        }
        if let Some(j) = &o.joints {
            for i in 0..JOINTS {
                if !(j.q[i].is_finite() && j.qd[i].is_finite() && j.tau[i].is_finite()) {
                    return Some(Fault::NonFinite {
                        signal: "joint state".into(),
                    });
                }
                if j.q[i].abs() > l.joint_position[i] - l.joint_position_margin {
                    return Some(Fault::JointPosition {
                        joint: i,
                        value: j.q[i],
                    });
                }
                if j.qd[i].abs() > l.joint_velocity[i] {
                    return Some(Fault::JointVelocity {
                        joint: i,
                        value: j.qd[i],
                    });
                }
                if j.tau[i].abs() > l.joint_torque[i] {
                    return Some(Fault::JointTorque {
                        joint: i,
                        value: j.tau[i],
                    });
                }
            }
        }
        let force = o.f_ext.norm();
        if force > l.max_external_force {
            return Some(Fault::ExternalForce { force });
        }
        let command = o.f_c.norm();
        if command > l.max_command_force {
            return Some(Fault::CommandForce { force: command });
        }
        let moment = o.m_c.norm();
        if moment > l.max_command_moment {
            return Some(Fault::CommandMoment { moment });
        }
        let speed = o.v.norm();
        if speed > l.max_speed {
            return Some(Fault::Speed { speed });
        }
        if let Some(reference) = o.reference {
            let speed = o.v_d.norm();
            if speed > l.max_reference_speed {
                return Some(Fault::ReferenceSpeed { speed });
            }
            if let Some((_, p_d, k)) = self.previous.filter(|p| p.0 == reference) {
                let distance = (o.p_d - p_d).norm();
                if distance > l.max_reference_step {
                    return Some(Fault::ReferenceJump { distance });
                }
                if o.k - k > l.max_stiffness_rise {
                    return Some(Fault::StiffnessJump { from: k, to: o.k });
                }
            }
            self.previous = Some((reference, o.p_d, o.k));
        } else {
            self.previous = None;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nominal() -> Observation {
        Observation {
            p: Vec3::new(-0.6, 0.0, 0.4),
            p_d: Vec3::new(-0.6, 0.0, 0.4),
            v_d: Vec3::new(0.05, 0.0, 0.0),
            k: 1000.0,
            reference: Some(1),
            ..Observation::default()
        }
    }

    #[test]
    fn nominal_motion_passes() {
        let mut s = Supervisor::new(Limits::default());
        let mut o = nominal();
        for _ in 0..1000 {
            o.p_d.x += 0.05e-3;
            o.k += 0.6;
            assert_eq!(s.check(&o), None);
        }
    }

    #[test]
    fn each_limit_has_its_fault() {
        type Tamper = fn(&mut Observation);
        let cases: [(Tamper, &str); 13] = [
            (|o| o.v.x = f64::NAN, "measured velocity is not finite"),
            (|o| o.k = f64::INFINITY, "stiffness is not finite"),
            (
                |o| o.p.y = 1.0,
                "measured position y = 1.000 m is outside the workspace",
            ),
            (
                |o| o.p_d.z = 0.0,
                "desired position z = 0.000 m is outside the workspace",
            ),
            (
                |o| o.v_d.x = 0.3,
                "reference speed 0.300 m/s above the limit",
            ),
            (
                |o| o.v.y = 0.6,
                "end-effector speed 0.600 m/s above the limit",
            ),
            (
                |o| o.f_ext.z = -150.0,
                "external force 150.0 N above the limit",
            ),
            (
                |o| o.f_c = Vec3::new(200.0, 0.0, 200.0),
                "commanded force 282.8 N above the budget",
            ),
            (
                |o| o.m_c = Vec3::new(0.0, 24.0, 24.0),
                "commanded moment 33.9 Nm above the budget",
            ),
            (|o| o.missed = 11, "11 measurements missing in a row"),
            (
                |o| o.link_fault = Some("fell back to monitor mode"),
                "robot link: fell back to monitor mode",
            ),
            (
                |o| {
                    o.joints = Some(JointObservation {
                        q: [0.0, 0.0, 0.0, 2.05, 0.0, 0.0, 0.0],
                        ..Default::default()
                    })
                },
                "joint 4 at 2.050 rad is at its limit",
            ),
            (
                |o| {
                    o.joints = Some(JointObservation {
                        qd: [2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                        ..Default::default()
                    })
                },
                "joint 1 at 2.000 rad/s above its limit",
            ),
        ];
        for (tamper, message) in cases {
            let mut s = Supervisor::new(Limits::default());
            let mut o = nominal();
            tamper(&mut o);
            let fault = s
                .check(&o)
                .unwrap_or_else(|| panic!("no fault for {message}"));
            assert_eq!(fault.to_string(), message);
        }
    }

    #[test]
    fn jumps_are_faults_only_within_one_reference() {
        let mut s = Supervisor::new(Limits::default());
        let mut o = nominal();
        assert_eq!(s.check(&o), None);
        o.p_d.x += 0.01;
        assert!(matches!(s.check(&o), Some(Fault::ReferenceJump { .. })));
        let mut s = Supervisor::new(Limits::default());
        let mut o = nominal();
        s.check(&o);
        o.k += 50.0;
        assert!(matches!(s.check(&o), Some(Fault::StiffnessJump { .. })));
        // Falling stiffness is always allowed.
        let mut s = Supervisor::new(Limits::default());
        let mut o = nominal();
        s.check(&o);
        o.k = 0.0;
        assert_eq!(s.check(&o), None);
        // Without an active reference (idle), a new hold position is no jump.
        let mut s = Supervisor::new(Limits::default());
        let mut o = nominal();
        o.reference = None;
        s.check(&o);
        o.p_d.x += 0.05;
        assert_eq!(s.check(&o), None);
        // A new reference starts anywhere, at any stiffness; its second period is checked.
        let mut s = Supervisor::new(Limits::default());
        let mut o = nominal();
        s.check(&o);
        o.reference = Some(2);
        o.p_d.x += 0.05;
        o.k += 500.0;
        assert_eq!(s.check(&o), None);
        o.p_d.x += 0.01;
        assert!(matches!(s.check(&o), Some(Fault::ReferenceJump { .. })));
    }
}
