//! What happened, on `events`: the bridge's events, the faults that stop the robot, and the
//! server's own events on the dashboard's stream.

use std::borrow::Cow;
use std::fmt;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::recording::RecordingKind;

/// A short text: borrowed when the bridge's loop makes it (no allocation there), owned when
/// it was read off the wire.
pub type Text = Cow<'static, str>;

/// Why the robot was stopped. Every variant names what and how much.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Fault {
    /// A value was NaN or infinite.
    NonFinite {
        /// Which signal.
        signal: Text,
    },
    /// A position left the workspace box.
    Workspace {
        /// Which position ("measured" or "desired").
        signal: Text,
        /// Axis 0, 1, 2.
        axis: usize,
        /// Its value, m.
        value: f64,
    },
    /// The reference moved too fast.
    ReferenceSpeed {
        /// Speed, m/s.
        speed: f64,
    },
    /// The end-effector moved too fast.
    Speed {
        /// Speed, m/s.
        speed: f64,
    },
    /// The external force was too large.
    ExternalForce {
        /// Force, N.
        force: f64,
    },
    /// The commanded force F_c exceeded the budget.
    CommandForce {
        /// Force, N.
        force: f64,
    },
    /// The commanded moment M_c exceeded the budget.
    CommandMoment {
        /// Moment, Nm.
        moment: f64,
    },
    /// The added stiffness rose too fast.
    StiffnessJump {
        /// Before, N/m.
        from: f64,
        /// After, N/m.
        to: f64,
    },
    /// The reference jumped.
    ReferenceJump {
        /// Distance, m.
        distance: f64,
    },
    /// A joint is near or beyond its position limit.
    JointPosition {
        /// Joint index 0..7.
        joint: usize,
        /// Value, rad.
        value: f64,
    },
    /// A joint moved too fast.
    JointVelocity {
        /// Joint index.
        joint: usize,
        /// Value, rad/s.
        value: f64,
    },
    /// A joint torque exceeded its limit.
    JointTorque {
        /// Joint index.
        joint: usize,
        /// Value, Nm.
        value: f64,
    },
    /// Too many measurements missing in a row.
    MissedMeasurements {
        /// How many.
        count: u32,
    },
    /// The robot link reported a fault (FRI fell back to monitor mode while something ran,
    /// the drives powered off while commanding, a simulated joint torque saturated).
    Link {
        /// What the link said.
        reason: Text,
    },
    /// The operator stopped the robot with the stop command while faults were latched.
    Commanded,
    /// The control loop itself ended (a panic, the link failed): the bridge announces it and
    /// goes away.
    LoopStopped {
        /// How it ended.
        reason: Text,
    },
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::NonFinite { signal } => write!(f, "{signal} is not finite"),
            Fault::Workspace {
                signal,
                axis,
                value,
            } => write!(
                f,
                "{signal} position {} = {value:.3} m is outside the workspace",
                ["x", "y", "z"].get(*axis).unwrap_or(&"?")
            ),
            Fault::ReferenceSpeed { speed } => {
                write!(f, "reference speed {speed:.3} m/s above the limit")
            }
            Fault::Speed { speed } => {
                write!(f, "end-effector speed {speed:.3} m/s above the limit")
            }
            Fault::ExternalForce { force } => {
                write!(f, "external force {force:.1} N above the limit")
            }
            Fault::CommandForce { force } => {
                write!(f, "commanded force {force:.1} N above the budget")
            }
            Fault::CommandMoment { moment } => {
                write!(f, "commanded moment {moment:.1} Nm above the budget")
            }
            Fault::StiffnessJump { from, to } => write!(
                f,
                "stiffness rose from {from:.1} to {to:.1} N/m in one period"
            ),
            Fault::ReferenceJump { distance } => {
                write!(f, "reference jumped {:.1} mm in one period", distance * 1e3)
            }
            Fault::JointPosition { joint, value } => {
                write!(f, "joint {} at {value:.3} rad is at its limit", joint + 1)
            }
            Fault::JointVelocity { joint, value } => {
                write!(f, "joint {} at {value:.3} rad/s above its limit", joint + 1)
            }
            Fault::JointTorque { joint, value } => write!(
                f,
                "joint {} torque {value:.1} Nm above its limit",
                joint + 1
            ),
            Fault::MissedMeasurements { count } => {
                write!(f, "{count} measurements missing in a row")
            }
            Fault::Link { reason } => write!(f, "robot link: {reason}"),
            Fault::Commanded => write!(f, "stopped by command"),
            Fault::LoopStopped { reason } => write!(f, "the control loop stopped: {reason}"),
        }
    }
}

/// Something that happened, on `events` (the bridge's) and on the dashboard's stream (the
/// bridge's and the server's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A model was swapped in.
    ModelSwapped,
    /// Gains were applied.
    GainsApplied,
    /// The link computes the controller's moment once a period itself (FRI's torque mode),
    /// which a light wrist bounds (`fri.rot_stiffness`, `fri.rot_damping`,
    /// docs/real-robot.md): the gains of the orientation run scaled into that bound as a
    /// whole, stiffnesses by `scale` and the damping and the rates by `sqrt(scale)`, the same
    /// damping ratio and time course. Emitted with a model or gains whose rotation does not
    /// fit.
    RotationScaled {
        /// The stiffnesses' factor, in (0, 1).
        scale: f64,
        /// `rotation.k_c + rotation.k_max` in force, Nm/rad.
        stiffness: f64,
        /// `rotation.d` in force, Nm s/rad.
        damping: f64,
    },
    /// Moving to the DMP's start.
    MovingToStart {
        /// Cycle number.
        cycle: u64,
    },
    /// A cycle started.
    CycleStarted {
        /// Cycle number.
        cycle: u64,
    },
    /// A cycle finished on its own.
    CycleFinished {
        /// Cycle number.
        cycle: u64,
        /// Duration, s.
        duration: f64,
    },
    /// A cycle was stopped or faulted.
    CycleAborted {
        /// Cycle number.
        cycle: u64,
    },
    /// A teach session started.
    TeachStarted {
        /// Recording number (shares the cycle counter).
        cycle: u64,
    },
    /// A teach session ended.
    TeachFinished {
        /// Recording number.
        cycle: u64,
        /// Samples recorded.
        samples: usize,
    },
    /// The supervisor or the link stopped the robot, or the loop ended.
    Faulted {
        /// Why.
        fault: Fault,
    },
    /// The fault was reset.
    FaultReset,
    /// The robot's controller took the arm back while the bridge only held it (FRI fell back
    /// to monitor mode while idle; the KRC holds the arm itself). Nothing was running, so
    /// this is not a fault: the hold is re-anchored where the arm is and the link asks for
    /// command mode again. The same while a cycle, a teach session or a move runs is a
    /// [`Fault::Link`].
    LinkInterrupted {
        /// What the link said.
        reason: Text,
    },
    /// The commanded force F_c was above the cap and was scaled down to it before it was
    /// sent (once per episode: the first period above the cap).
    ForceLimited {
        /// |F_c| as computed, N.
        force: f64,
        /// The cap, N.
        cap: f64,
    },
    /// A finished recording can be fetched from `cycles/<cycle>`.
    RecordingReady {
        /// The bridge process (its Zenoh id): cycle numbers restart with a new process.
        bridge: String,
        /// Its number.
        cycle: u64,
        /// Cycle or teach.
        kind: RecordingKind,
        /// Samples it holds.
        samples: usize,
    },
    /// The server stored a run (server-side, on the stream only).
    RunStored {
        /// The run's id under /api/runs.
        run_id: i64,
        /// The bridge's cycle number.
        cycle: u64,
        /// Cycle or teach.
        kind: RecordingKind,
    },
    /// The server trained a model from a run and loaded it for the next cycle
    /// (server-side, on the stream only).
    ModelRetrained {
        /// The run it learned from.
        run_id: i64,
        /// The new model.
        model_id: i64,
        /// Its version in the model's lineage.
        version: i64,
    },
}
