//! The messages of the server's WebSocket stream (`/api/robots/{id}/stream`), which the
//! dashboard reads.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::event::Event;
use crate::health::HealthReport;
use crate::state::Sample;

/// One message: `{"type": "state" | "health" | "event", "data": ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", content = "data", rename_all = "snake_case")]
pub enum StreamMessage {
    /// The latest state, decimated to the stream's rate.
    State(Box<Sample>),
    /// The latest health report.
    Health(HealthReport),
    /// An event of the robot's bridge or of the server, as it happens.
    Event(Event),
}
