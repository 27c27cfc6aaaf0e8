//! The state sample the bridge publishes on `state` every period and records for
//! retraining, and the bridge's mode.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The bridge's mode.
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Holding the current pose, stiff.
    #[default]
    Idle,
    /// A smooth, speed-limited move to the DMP's start.
    MovingToStart,
    /// A DMP execution cycle with synchronization, variable stiffness and the tank.
    Running,
    /// Kinesthetic demonstration: gravity compensation, no added stiffness, recording.
    Teach,
    /// Controlled stop after a fault; needs an explicit reset.
    Fault,
}

impl Mode {
    /// Every mode.
    pub const ALL: [Mode; 5] = [
        Mode::Idle,
        Mode::MovingToStart,
        Mode::Running,
        Mode::Teach,
        Mode::Fault,
    ];

    /// The name used on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Idle => "idle",
            Mode::MovingToStart => "moving_to_start",
            Mode::Running => "running",
            Mode::Teach => "teach",
            Mode::Fault => "fault",
        }
    }
}

impl std::str::FromStr for Mode {
    type Err = crate::UnknownName;
    fn from_str(s: &str) -> Result<Self, crate::UnknownName> {
        Mode::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| crate::UnknownName {
                what: "mode",
                value: s.to_string(),
                expected: "idle, moving_to_start, running, teach or fault",
            })
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One control period of the robot bridge, as published on `state` and recorded for
/// retraining: metres, m/s and newtons in the robot's base frame.
/// Fields a newer bridge adds are ignored by an older reader; a missing field is an error.
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Sample {
    /// Period counter, +1 per period.
    pub seq: u64,
    /// The bridge's mode.
    pub mode: Mode,
    /// Time since the bridge started, s.
    pub t: f64,
    /// Wall-clock time of the period's measurement, ns since the Unix epoch (0 in virtual
    /// time). Lets a subscriber on another machine line samples up with its own clock.
    pub stamp_ns: u64,
    /// Cycle number (0 before the first).
    pub cycle: u64,
    /// Phase x.
    pub x: f64,
    /// Duration tau, s.
    pub tau: f64,
    /// xi of eq. (6).
    pub xi: f64,
    /// Added stiffness k, N/m.
    pub k: f64,
    /// Tank beta.
    pub beta: f64,
    /// Tank energy, J.
    pub tank: f64,
    /// Measured position, m.
    pub p: [f64; 3],
    /// Desired position, m.
    pub p_d: [f64; 3],
    /// Desired velocity, m/s.
    pub v_d: [f64; 3],
    /// Measured velocity, m/s.
    pub v: [f64; 3],
    /// External force estimate, N.
    pub f_ext: [f64; 3],
    /// The conditioned force entering eq. (14), N.
    pub f: [f64; 3],
    /// |p - p_d|, m.
    pub err: f64,
    /// |u_c|, N.
    pub uc_norm: f64,
    /// The commanded Cartesian force F_c of eq. (10) as sent, after the force cap, N.
    pub f_c: [f64; 3],
    /// Measured joint angles q1..q7 (A1, A2, E1, A3, A4, A5, A6), rad, when the link reports
    /// them (the simulator and FRI do): what the arm in 3-D is drawn from. Absent in
    /// recordings made before it existed.
    #[serde(default)]
    pub q: Option<[f64; 7]>,
    /// The remote operator's force as applied (`teleop`): during a cycle added to F_c and to
    /// the force the laws see, idle the force that drives the jog; after the deadman, the cap,
    /// the speed fade and the operator tank. N. Zero without an operator.
    #[serde(default)]
    pub f_op: [f64; 3],
    /// The operator tank p_o, J (docs/control.md, "The remote operator").
    #[serde(default)]
    pub op_tank: f64,
    /// The delay of the operator's sample in use: its arrival on the bridge's wall clock minus
    /// its `stamp_ns`, ms. Absent while no operator sample is in force (none inside its
    /// deadman and ramp, and no force of one still fading).
    #[serde(default)]
    pub op_delay_ms: Option<f64>,
    /// Measured end-effector orientation, unit quaternion `[w, x, y, z]` in the base frame,
    /// when the link reports it (the simulator does). Absent in older recordings.
    #[serde(default)]
    pub orientation: Option<[f64; 4]>,
    /// Desired orientation `q_d` while the controller commands the orientation (a cycle with
    /// a link that reports it): the orientation DMP's, or the orientation held since the
    /// cycle's start. Absent otherwise.
    #[serde(default)]
    pub orientation_d: Option<[f64; 4]>,
    /// Orientation error `|log(q conj(q_d))|`, rad (0 while not commanded).
    #[serde(default)]
    pub err_r: f64,
    /// Added rotational stiffness `k_r`, Nm/rad (0 while not commanded).
    #[serde(default)]
    pub k_r: f64,
    /// The commanded moment `m_c`, Nm (zero while the link holds the orientation itself).
    #[serde(default)]
    pub m_c: [f64; 3],
    /// External moment estimate, Nm, when the link reports it.
    #[serde(default)]
    pub m_ext: [f64; 3],
}
