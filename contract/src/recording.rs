//! Recordings: the full trajectory of one cycle or teach session at the control rate, as
//! the bridge offers it on `cycles/<n>` and the server stores it.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::state::{Mode, Sample};

/// What a recording holds.
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RecordingKind {
    /// An execution cycle.
    Cycle,
    /// A teach session.
    Teach,
}

impl RecordingKind {
    /// The name used on the wire and in the database.
    pub fn as_str(self) -> &'static str {
        match self {
            RecordingKind::Cycle => "cycle",
            RecordingKind::Teach => "teach",
        }
    }

    /// The mode of the movement itself: `running` for a cycle, `teach` for a teach session.
    pub fn movement_mode(self) -> Mode {
        match self {
            RecordingKind::Cycle => Mode::Running,
            RecordingKind::Teach => Mode::Teach,
        }
    }
}

impl std::fmt::Display for RecordingKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for RecordingKind {
    type Err = crate::UnknownName;
    fn from_str(s: &str) -> Result<Self, crate::UnknownName> {
        match s {
            "cycle" => Ok(RecordingKind::Cycle),
            "teach" => Ok(RecordingKind::Teach),
            other => Err(crate::UnknownName {
                what: "recording kind",
                value: other.to_string(),
                expected: "cycle or teach",
            }),
        }
    }
}

/// A recording as `cycles/<n>` answers it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Recording {
    /// The bridge process (its Zenoh id): cycle numbers restart with a new process.
    pub bridge: String,
    /// Its number.
    pub cycle: u64,
    /// Cycle or teach.
    pub kind: RecordingKind,
    /// Finished on its own (false: stopped, faulted or the buffer was full).
    pub complete: bool,
    /// Samples that did not fit in the bridge's buffer.
    pub dropped: u64,
    /// Every period.
    pub samples: Vec<Sample>,
}

impl Recording {
    /// The samples of the movement itself (see [`RecordingKind::movement_mode`]).
    pub fn movement(&self) -> impl Iterator<Item = &Sample> {
        let mode = self.kind.movement_mode();
        self.samples.iter().filter(move |s| s.mode == mode)
    }
}

/// One recording in [`RecordingIndex`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RecordingEntry {
    /// Its number.
    pub cycle: u64,
    /// Cycle or teach.
    pub kind: RecordingKind,
    /// Finished on its own.
    pub complete: bool,
    /// Samples it holds.
    pub samples: usize,
}

/// What `cycles/index` answers: the recordings the bridge keeps, oldest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RecordingIndex {
    /// The bridge process (its Zenoh id).
    pub bridge: String,
    /// The recordings.
    pub cycles: Vec<RecordingEntry>,
}
