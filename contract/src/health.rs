//! The loop's health, on `health` once a second.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Percentiles of a latency histogram, microseconds.
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Percentiles {
    /// Samples.
    pub count: u64,
    /// Median, us (bucket upper bound).
    pub p50_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
    /// 99.9th percentile, us.
    pub p999_us: f64,
    /// Largest value, us (exact).
    pub max_us: f64,
    /// Mean, us.
    pub mean_us: f64,
}

/// The loop's health over the last reporting interval.
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct HealthReport {
    /// Period counter at the end of the interval.
    pub seq: u64,
    /// Time since start, s.
    pub t: f64,
    /// Wake-up latency (actual minus deadline), sim backend.
    pub wakeup: Percentiles,
    /// Compute time of one period (measurement to command).
    pub compute: Percentiles,
    /// Periods whose deadline passed before the command was sent.
    pub missed_deadlines: u64,
    /// State samples dropped because the publishing side was behind (total).
    pub queue_drops: u64,
    /// Consecutive missing measurements right now (FRI).
    pub missed_measurements: u32,
    /// FRI quality (0 unacceptable .. 3 perfect), or 3 for the simulator.
    pub fri_quality: u8,
    /// FRI state: 0 off, 1 monitor, 2 command; 2 for the simulator.
    pub fri_state: u8,
    /// Periods in which F_c was scaled down to `limits.max_command_force`, or M_c to
    /// `limits.max_command_moment` (total).
    pub force_limited: u64,
    /// Periods in which the joint torques were scaled down to `limits.joint_torque` (total).
    pub torque_limited: u64,
    /// Commands dropped because they waited past their deadline (total).
    pub commands_expired: u64,
    /// Datagrams that did not count as a measurement: foreign, stale or malformed (FRI, total).
    pub rejected_datagrams: u64,
    /// `teleop` samples taken (total).
    #[serde(default)]
    pub teleop_received: u64,
    /// `teleop` samples dropped as stale: older than `teleop.max_age` when they arrived, or
    /// stamped that far in the future (total).
    #[serde(default)]
    pub teleop_stale: u64,
    /// `teleop` samples dropped as malformed (not the payload, a force component not finite
    /// or above 1000 N) or out of order (a `seq` not above the last one) (total).
    #[serde(default)]
    pub teleop_rejected: u64,
    /// `teleop` samples refused because the robot did not execute commands when they arrived
    /// (FRI monitor mode, drives off, no measurement): a jog then would wind the set-point up
    /// (total).
    #[serde(default)]
    pub teleop_refused: u64,
}
