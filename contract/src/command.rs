//! The payloads of the `cmd/*` queryables and their answers. `cmd/gains` carries a
//! `control::ControllerParams` and `cmd/model` a `control::DmpModel`, both defined and
//! validated by `control`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// How long a virtual force holds unless renewed, ms.
pub const VIRTUAL_FORCE_HOLD_MS: u64 = 200;

/// The largest virtual force component, N.
pub const VIRTUAL_FORCE_MAX: f64 = 200.0;

/// The first component of `force` that is not finite or above `max` in magnitude, with its
/// index: what every force a command carries is checked with.
pub fn invalid_force_component(force: &[f64; 3], max: f64) -> Option<(usize, f64)> {
    force
        .iter()
        .copied()
        .enumerate()
        .find(|(_, c)| !(c.is_finite() && c.abs() <= max))
}

/// `cmd/cycle`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CycleAction {
    /// Start a cycle with the loaded model (a move to its start first if needed).
    Start,
    /// Stop whatever runs: a controlled stop, holding the current pose.
    Stop,
    /// Leave the fault state.
    Reset,
}

/// `cmd/teach`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TeachAction {
    /// Start a kinesthetic demonstration.
    Start,
    /// End it; the recording becomes a run of kind `teach`.
    Stop,
}

/// The payload of `cmd/cycle`: `{"action": "start" | "stop" | "reset"}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CycleRequest {
    /// What to do.
    pub action: CycleAction,
}

/// The payload of `cmd/teach`: `{"action": "start" | "stop"}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TeachRequest {
    /// What to do.
    pub action: TeachAction,
}

/// The payload of `cmd/virtual_force`: a force on the simulated end-effector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VirtualForceRequest {
    /// N, base frame; each component finite and within [`VIRTUAL_FORCE_MAX`].
    pub force: [f64; 3],
}

impl VirtualForceRequest {
    /// The first component that is not finite or above [`VIRTUAL_FORCE_MAX`] in magnitude,
    /// with its index.
    pub fn invalid_component(&self) -> Option<(usize, f64)> {
        invalid_force_component(&self.force, VIRTUAL_FORCE_MAX)
    }
}

/// The largest operator force component a `teleop` sample may carry, N: above it the sample
/// is malformed and dropped (the bridge's cap, `teleop.max_force`, scales what it applies).
pub const TELEOP_FORCE_MAX: f64 = 1000.0;

/// One sample of a remote operator on `teleop`: `{"seq": n, "stamp_ns": t, "force": [x, y, z]}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TeleopSample {
    /// Counts up by one per sample from each operator session; an older or repeated one is
    /// dropped (reordered by the network) unless the last one taken is older than
    /// `teleop.max_age` (a new session may count from 1 again).
    pub seq: u64,
    /// When the operator sent it, ns since the Unix epoch on the operator's clock (keep it
    /// synchronised, NTP or PTP): a sample older than `teleop.max_age` when it arrives is
    /// stale and dropped.
    pub stamp_ns: u64,
    /// The force the operator asks for, N, base frame; each component finite and within
    /// [`TELEOP_FORCE_MAX`].
    pub force: [f64; 3],
}

impl TeleopSample {
    /// The first force component that is not finite or above [`TELEOP_FORCE_MAX`], with
    /// its index.
    pub fn invalid_component(&self) -> Option<(usize, f64)> {
        invalid_force_component(&self.force, TELEOP_FORCE_MAX)
    }
}

/// The payload of `cmd/acknowledge`: which recording the server has stored, as
/// [`crate::RecordingEntry`] names it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AcknowledgeRequest {
    /// The bridge process that recorded it.
    pub bridge: String,
    /// Its number.
    pub cycle: u64,
}

/// The answer to an accepted command (`cmd/model`, `cmd/cycle`, `cmd/teach`,
/// `cmd/virtual_force`; `cmd/gains` answers the gains in effect).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Ack {
    /// Always true.
    pub ok: bool,
    /// For a virtual force: how long it holds unless renewed, ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expires_ms: Option<u64>,
}

impl Ack {
    /// `{"ok": true}`.
    pub const OK: Ack = Ack {
        ok: true,
        expires_ms: None,
    };
}

/// The body of an error reply of any queryable: nothing was applied.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct ErrorReply {
    /// What was wrong, and where.
    pub error: String,
}
