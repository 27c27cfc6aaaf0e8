//! The robot bridge of phri: what runs next to the robot.
//!
//! This crate holds the parts of the bridge that decide: [`BridgeCore`], the paper's
//! workflow as a state machine stepped once per control period (idle, moving to the DMP's
//! start, running a cycle, teaching, fault), and [`Supervisor`], the safety checks made every
//! period. Neither does IO, reads a clock or allocates in its step. The real-time loop, the
//! robot links (simulator, FRI) and Zenoh build on them.

pub mod cli;
pub mod config;
mod core;
pub mod health;
pub mod link;
pub mod recordings;
pub mod runtime;
pub mod seqlock;
pub mod supervisor;
pub mod teleop;
pub mod zenoh_io;

pub use crate::core::{
    BridgeCommand, BridgeCore, BridgeEvent, CommandError, CoreConfig, GOVERNED_SPEED_SHARE, Mode,
    Recording, RecordingKind, RobotState, RotationBound, Sample, StepOutput,
};
pub use supervisor::{Fault, JointObservation, Limits, Observation, Supervisor};
