//! What crosses a process boundary in phri, defined once: the Zenoh keys ([`key`]), the
//! state sample and mode ([`state`]), events and faults ([`event`]), health ([`health`]),
//! recordings ([`recording`]), command payloads ([`command`]), the trace columns
//! ([`trace`]), the dashboard's stream ([`stream`]) and the `[zenoh]` configuration section
//! ([`zenoh_config`]).
//!
//! The bridge, the server, the simulator's trace and the MCAP schema use these types; the
//! JSON Schema (`contract/schema/phri.schema.json`) and the dashboard's TypeScript types
//! (`dashboard/src/contract.ts`) are generated from them by [`schema`], and
//! `contract/tests/generated.rs` fails when the committed files are stale.

pub mod command;
pub mod event;
pub mod health;
pub mod key;
pub mod recording;
pub mod ros2;
pub mod schema;
pub mod state;
pub mod stream;
pub mod trace;
pub mod zenoh_config;

/// A name that is none of a closed set's (a mode, a recording kind, a Zenoh mode).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} `{value}`: expected {expected}")]
pub struct UnknownName {
    /// What was named.
    pub what: &'static str,
    /// The name given.
    pub value: String,
    /// The names there are.
    pub expected: &'static str,
}

pub use command::{
    Ack, AcknowledgeRequest, CycleAction, CycleRequest, ErrorReply, TELEOP_FORCE_MAX, TeachAction,
    TeachRequest, TeleopSample, VirtualForceRequest,
};
pub use event::{Event, Fault, Text};
pub use health::{HealthReport, Percentiles};
pub use key::{Command, CycleRef, Key, KeyError, RobotId, Topic};
pub use recording::{ModelFingerprint, Recording, RecordingEntry, RecordingIndex, RecordingKind};
pub use state::{Mode, Sample};
pub use stream::{StreamKind, StreamMessage};
pub use trace::{TRACE_COLUMNS, TRACE_WIDTH, TracePoint};
pub use zenoh_config::{ZenohConfigError, ZenohMode, ZenohSection, ZenohTable};
