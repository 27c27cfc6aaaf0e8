//! The Zenoh key space, typed: every key is `phri/<robot>/<topic>` and is built and parsed
//! only here (docs/topics.md).

use std::fmt;
use std::str::FromStr;

/// The first segment of every key.
pub const ROOT: &str = "phri";

/// Why a robot id or a key was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// A robot id that is empty, longer than 64 characters or not `[A-Za-z0-9_-]`.
    #[error("robot id `{0}`: expected 1-64 characters of A-Z, a-z, 0-9, `_` and `-`")]
    RobotId(String),
    /// A key outside `phri/<robot>/...`.
    #[error("key `{0}` is not under `phri/<robot>/`")]
    Root(String),
    /// A key under a robot that names no topic of the contract.
    #[error("key `{key}`: unknown topic `{topic}`")]
    Topic {
        /// The whole key.
        key: String,
        /// What followed the robot id.
        topic: String,
    },
}

/// A robot id: 1-64 of `[A-Za-z0-9_-]`, so it is one key segment and a safe file name.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RobotId(String);

impl RobotId {
    /// Checks `id`.
    pub fn new(id: &str) -> Result<Self, KeyError> {
        let valid = !id.is_empty()
            && id.len() <= 64
            && id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if valid {
            Ok(Self(id.to_string()))
        } else {
            Err(KeyError::RobotId(id.to_string()))
        }
    }

    /// The id.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The key of `topic` under this robot.
    pub fn key(&self, topic: Topic) -> Key {
        Key {
            robot: self.clone(),
            topic,
        }
    }
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl FromStr for RobotId {
    type Err = KeyError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl PartialEq<str> for RobotId {
    fn eq(&self, other: &str) -> bool {
        self.0 == other
    }
}

impl PartialEq<&str> for RobotId {
    fn eq(&self, other: &&str) -> bool {
        self.0 == *other
    }
}

impl AsRef<str> for RobotId {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

/// The bridge's command queryables, `cmd/<name>`; their payloads are in [`crate::command`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// `cmd/gains`: an empty query reads the controller parameters, a
    /// `control::ControllerParams` sets them.
    Gains,
    /// `cmd/model`: a `control::DmpModel` for the next cycle.
    Model,
    /// `cmd/cycle`: a [`crate::command::CycleRequest`].
    Cycle,
    /// `cmd/teach`: a [`crate::command::TeachRequest`].
    Teach,
    /// `cmd/virtual_force`: a [`crate::command::VirtualForceRequest`] (simulator only).
    VirtualForce,
    /// `cmd/acknowledge`: a [`crate::command::AcknowledgeRequest`]: the server stored a
    /// recording, so the bridge may delete its copy on disk.
    Acknowledge,
}

impl Command {
    /// Every command, in the order the bridge declares them.
    pub const ALL: [Command; 6] = [
        Command::Gains,
        Command::Model,
        Command::Cycle,
        Command::Teach,
        Command::VirtualForce,
        Command::Acknowledge,
    ];

    /// The last key segment.
    pub fn name(self) -> &'static str {
        match self {
            Command::Gains => "gains",
            Command::Model => "model",
            Command::Cycle => "cycle",
            Command::Teach => "teach",
            Command::VirtualForce => "virtual_force",
            Command::Acknowledge => "acknowledge",
        }
    }
}

/// Which recording `cycles/<which>` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CycleRef {
    /// `cycles/index`: what the bridge keeps ([`crate::recording::RecordingIndex`]).
    Index,
    /// `cycles/latest`: the newest recording.
    Latest,
    /// `cycles/<n>`: recording `n`.
    Number(u64),
}

impl fmt::Display for CycleRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CycleRef::Index => f.write_str("index"),
            CycleRef::Latest => f.write_str("latest"),
            CycleRef::Number(n) => write!(f, "{n}"),
        }
    }
}

impl FromStr for CycleRef {
    type Err = ();
    fn from_str(s: &str) -> Result<Self, ()> {
        match s {
            "index" => Ok(CycleRef::Index),
            "latest" => Ok(CycleRef::Latest),
            n if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => {
                n.parse().map(CycleRef::Number).map_err(|_| ())
            }
            _ => Err(()),
        }
    }
}

/// What a key under `phri/<robot>/` carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `state`: a [`crate::Sample`] every period, JSON.
    State,
    /// `health`: a [`crate::HealthReport`] once a second.
    Health,
    /// `events`: [`crate::Event`]s as they happen.
    Events,
    /// `alive`: the bridge's liveliness token.
    Alive,
    /// `teleop`: a remote operator's [`crate::TeleopSample`]s, up to 1 kHz, to the bridge.
    Teleop,
    /// `cmd/<name>`: a command queryable.
    Command(Command),
    /// `cycles/<which>`: the recordings queryable.
    Cycles(CycleRef),
}

impl Topic {
    /// The part after `phri/<robot>/`.
    pub fn suffix(&self) -> String {
        match self {
            Topic::State => "state".into(),
            Topic::Health => "health".into(),
            Topic::Events => "events".into(),
            Topic::Alive => "alive".into(),
            Topic::Teleop => "teleop".into(),
            Topic::Command(c) => format!("cmd/{}", c.name()),
            Topic::Cycles(r) => format!("cycles/{r}"),
        }
    }

    fn parse(suffix: &str) -> Option<Topic> {
        Some(match suffix {
            "state" => Topic::State,
            "health" => Topic::Health,
            "events" => Topic::Events,
            "alive" => Topic::Alive,
            "teleop" => Topic::Teleop,
            s => {
                if let Some(name) = s.strip_prefix("cmd/") {
                    Topic::Command(*Command::ALL.iter().find(|c| c.name() == name)?)
                } else {
                    Topic::Cycles(s.strip_prefix("cycles/")?.parse().ok()?)
                }
            }
        })
    }
}

/// One key: a robot and a topic.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Key {
    /// The robot.
    pub robot: RobotId,
    /// What the key carries.
    pub topic: Topic,
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{ROOT}/{}/{}", self.robot, self.topic.suffix())
    }
}

impl FromStr for Key {
    type Err = KeyError;
    fn from_str(key: &str) -> Result<Self, KeyError> {
        let rest = key
            .strip_prefix(ROOT)
            .and_then(|r| r.strip_prefix('/'))
            .ok_or_else(|| KeyError::Root(key.to_string()))?;
        let (robot, suffix) = rest
            .split_once('/')
            .ok_or_else(|| KeyError::Root(key.to_string()))?;
        let robot = RobotId::new(robot)?;
        let topic = Topic::parse(suffix).ok_or_else(|| KeyError::Topic {
            key: key.to_string(),
            topic: suffix.to_string(),
        })?;
        Ok(Key { robot, topic })
    }
}

/// Key expressions that match many keys, for subscribers and queryables.
pub mod select {
    use super::{ROOT, RobotId, Topic};

    /// `phri/*/state`, `phri/*/health`, ...: one topic of every robot.
    pub fn every_robot(topic: Topic) -> String {
        format!("{ROOT}/*/{}", topic.suffix())
    }

    /// `phri/<robot>/cycles/*`: the recordings queryable.
    pub fn cycles(robot: &RobotId) -> String {
        format!("{ROOT}/{robot}/cycles/*")
    }

    /// Every command of one robot: `phri/<robot>/cmd/*`.
    pub fn commands(robot: &RobotId) -> String {
        format!("{ROOT}/{robot}/cmd/*")
    }

    /// `phri/<robot>/**`: everything of one robot.
    pub fn robot(robot: &RobotId) -> String {
        format!("{ROOT}/{robot}/**")
    }

    /// `phri/**`: everything of every robot (access control rules).
    pub fn all() -> String {
        format!("{ROOT}/**")
    }

    /// `phri/*/cycles/**`: every robot's recordings (access control rules).
    pub fn every_robots_cycles() -> String {
        format!("{ROOT}/*/cycles/**")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_the_documented_strings() {
        let lwr = RobotId::new("lwr").unwrap();
        let cases = [
            (Topic::State, "phri/lwr/state"),
            (Topic::Health, "phri/lwr/health"),
            (Topic::Events, "phri/lwr/events"),
            (Topic::Alive, "phri/lwr/alive"),
            (Topic::Teleop, "phri/lwr/teleop"),
            (Topic::Command(Command::Gains), "phri/lwr/cmd/gains"),
            (Topic::Command(Command::Model), "phri/lwr/cmd/model"),
            (Topic::Command(Command::Cycle), "phri/lwr/cmd/cycle"),
            (Topic::Command(Command::Teach), "phri/lwr/cmd/teach"),
            (
                Topic::Command(Command::VirtualForce),
                "phri/lwr/cmd/virtual_force",
            ),
            (Topic::Cycles(CycleRef::Index), "phri/lwr/cycles/index"),
            (Topic::Cycles(CycleRef::Latest), "phri/lwr/cycles/latest"),
            (Topic::Cycles(CycleRef::Number(12)), "phri/lwr/cycles/12"),
        ];
        for (topic, text) in cases {
            let key = lwr.key(topic);
            assert_eq!(key.to_string(), text);
            assert_eq!(text.parse::<Key>().unwrap(), key);
        }
    }

    #[test]
    fn selectors_are_the_documented_expressions() {
        let lwr = RobotId::new("lwr").unwrap();
        assert_eq!(select::all(), "phri/**");
        assert_eq!(select::robot(&lwr), "phri/lwr/**");
        assert_eq!(select::cycles(&lwr), "phri/lwr/cycles/*");
        assert_eq!(select::every_robots_cycles(), "phri/*/cycles/**");
        assert_eq!(select::every_robot(Topic::Teleop), "phri/*/teleop");
        assert_eq!(select::every_robot(Topic::Alive), "phri/*/alive");
        assert_eq!(
            select::every_robot(Topic::Command(Command::Gains)),
            "phri/*/cmd/gains"
        );
    }

    #[test]
    fn malformed_keys_name_what_is_wrong() {
        for (key, want) in [
            ("phri/lwr/cmd/fly", "unknown topic `cmd/fly`"),
            ("phri/lwr/cycles/-1", "unknown topic `cycles/-1`"),
            ("phri/lwr/cycles/", "unknown topic `cycles/`"),
            ("phri/lwr", "not under"),
            ("other/lwr/state", "not under"),
            ("phri/l w r/state", "robot id `l w r`"),
            ("phri//state", "robot id ``"),
        ] {
            let e = key.parse::<Key>().unwrap_err().to_string();
            assert!(e.contains(want), "{key}: {e}");
        }
    }

    #[test]
    fn robot_ids() {
        assert!(RobotId::new(&"a".repeat(64)).is_ok());
        for bad in ["", "a/b", "*", "é", &"a".repeat(65)] {
            assert!(RobotId::new(bad).is_err(), "{bad}");
        }
    }
}
