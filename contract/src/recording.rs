//! Recordings: the full trajectory of one cycle or teach session at the control rate, as
//! the bridge offers it on `cycles/<n>` and the server stores it.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::state::{Mode, Sample};

/// The topic of one of a robot's channels in a run's MCAP file and on the live Foxglove
/// server, the same in both: `/phri/<robot>/<what>` (`state`, `tf`, `scene`,
/// `pose/actual`, ...).
pub fn mcap_topic(robot: &str, what: &str) -> String {
    format!("/{}/{robot}/{what}", crate::key::ROOT)
}

/// Whether an MCAP channel's topic is a robot's state: `/phri/<robot>/state`, or
/// `/phri/state` in files written before the robot was in the topic.
pub fn is_state_topic(topic: &str) -> bool {
    let Some(rest) = topic
        .strip_prefix('/')
        .and_then(|t| t.strip_prefix(crate::key::ROOT))
        .and_then(|t| t.strip_prefix('/'))
    else {
        return false;
    };
    rest == "state"
        || rest
            .strip_suffix("/state")
            .is_some_and(|robot| !robot.is_empty() && !robot.contains('/'))
}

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
    /// The model the cycle ran, as the bridge had it at the cycle's start (none for a teach
    /// session).
    #[serde(default)]
    pub model: Option<ModelFingerprint>,
    /// Every period.
    pub samples: Vec<Sample>,
}

/// A model's identity: FNV-1a (64 bit) of its JSON in the model file format, as
/// `control::DmpModel::to_json` writes it, in 16 hex digits. The bridge reports the model
/// it ran, of the model as it parsed and re-wrote what it was sent; the server finds it
/// among the models it stored by the same rewrite of each (parsing normalises an
/// orientation's goal quaternion, so the stored text itself can differ in a last digit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ModelFingerprint(pub u64);

impl ModelFingerprint {
    /// The fingerprint of a model's JSON text.
    pub fn of_json(text: &str) -> Self {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in text.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        Self(h)
    }
}

impl std::fmt::Display for ModelFingerprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}

impl Serialize for ModelFingerprint {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for ModelFingerprint {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        if text.len() != 16 {
            return Err(serde::de::Error::custom(format!(
                "model fingerprint {text:?}: expected 16 hex digits"
            )));
        }
        u64::from_str_radix(&text, 16)
            .map(Self)
            .map_err(|_| serde::de::Error::custom(format!("model fingerprint {text:?}: not hex")))
    }
}

impl JsonSchema for ModelFingerprint {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "ModelFingerprint".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "type": "string",
            "pattern": "^[0-9a-f]{16}$",
            "description": "FNV-1a (64 bit) of the model's JSON, 16 hex digits"
        })
    }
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
    /// The bridge process that recorded it (an earlier process of this bridge, for a
    /// recording kept on disk across a restart).
    pub bridge: String,
    /// Its number (unique for the robot across the bridge's restarts).
    pub cycle: u64,
    /// Cycle or teach.
    pub kind: RecordingKind,
    /// Finished on its own.
    pub complete: bool,
    /// Samples it holds.
    pub samples: usize,
    /// The server acknowledged it: the bridge's copy on disk is gone (it stays readable
    /// while it is among the last ones kept in memory).
    pub acknowledged: bool,
}

/// What `cycles/index` answers: the recordings the bridge keeps (in memory, or on disk until
/// the server acknowledges them), oldest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RecordingIndex {
    /// The bridge process (its Zenoh id).
    pub bridge: String,
    /// The recordings.
    pub cycles: Vec<RecordingEntry>,
}

#[cfg(test)]
mod tests {
    #[test]
    fn mcap_topics_are_the_documented_names() {
        assert_eq!(
            super::mcap_topic("lwr", "pose/actual"),
            "/phri/lwr/pose/actual"
        );
        assert!(super::is_state_topic("/phri/lwr/state"));
        assert!(super::is_state_topic("/phri/state"));
        for other in [
            "/phri/lwr/tf",
            "/phri/lwr/pose/state",
            "/phri//state",
            "phri/lwr/state",
            "/other/lwr/state",
        ] {
            assert!(!super::is_state_topic(other), "{other}");
        }
    }
}
