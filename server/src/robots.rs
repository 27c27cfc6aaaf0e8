//! The robots as the server sees them over Zenoh: which are alive (liveliness tokens
//! `phri/<robot>/alive`), their latest state and health, their events, and commands to their
//! bridges' queryables. Nothing here blocks on a robot: every query has a timeout.

use std::collections::HashMap;
use std::sync::atomic::AtomicU64;
use std::sync::atomic::Ordering::{AcqRel, Acquire};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use contract::key::select;
use contract::{ErrorReply, Event, Key, Mode, RobotId, Topic};
use serde::{Deserialize, Serialize};
use tokio::sync::{broadcast, mpsc};
use utoipa::ToSchema;
use zenoh::qos::Priority;
use zenoh::sample::SampleKind;

/// What the ingest task is asked to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ingest {
    /// A recording is ready on the bridge.
    Recording {
        /// The robot.
        robot: RobotId,
        /// The bridge process that recorded it.
        bridge: String,
        /// Its cycle number.
        cycle: u64,
    },
    /// A robot appeared: fetch what it kept that is not stored yet.
    CatchUp {
        /// The robot.
        robot: RobotId,
    },
}

/// One robot.
#[derive(Debug, Clone, Default)]
struct Entry {
    alive: bool,
    state: Option<Arc<str>>,
    state_at: Option<Instant>,
    health: Option<Arc<str>>,
}

/// A robot in the list.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct RobotSummary {
    /// Its id (the key segment of `phri/<robot>/`).
    pub id: String,
    /// Its liveliness token is present.
    pub alive: bool,
    /// The bridge's mode in its latest state, if any arrived: idle, moving_to_start,
    /// running, teach or fault.
    pub mode: Option<String>,
    /// Seconds since the latest state arrived.
    pub state_age_s: Option<f64>,
}

/// The latest state and health JSON texts of a robot.
pub type Latest = (Option<Arc<str>>, Option<Arc<str>>);

/// A robot's event, for the stream.
#[derive(Debug, Clone)]
pub struct RobotEvent {
    /// The robot.
    pub robot: RobotId,
    /// The event's JSON.
    pub json: Arc<str>,
}

/// How long [`Robots::query_with`] waits before it asks again a query that reached no
/// queryable.
pub const QUERY_RETRY: Duration = Duration::from_millis(50);

/// Why a command did not go through.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// The query reached the robot's bridge, or may have, and no answer came within the
    /// timeout: the command may have been applied.
    #[error("no answer within {} ms", .0.as_millis())]
    Timeout(Duration),
    /// The query reached no queryable of the robot, asked again for the whole timeout: no
    /// bridge took the command.
    #[error("unreachable for {} ms", .0.as_millis())]
    Unreachable(Duration),
    /// The bridge answered with an error.
    #[error("the bridge refused: {0}")]
    Refused(String),
    /// Zenoh itself failed.
    #[error("zenoh: {0}")]
    Transport(String),
}

/// A subscriber of the server's Zenoh side could not be declared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("zenoh {what} subscriber: {message}")]
pub struct SubscribeError {
    /// Which: the key expression, and `liveliness` for the robots' tokens.
    pub what: String,
    /// What zenoh said.
    pub message: String,
}

/// The Zenoh side of the server.
pub struct Robots {
    session: zenoh::Session,
    /// The last `seq` of the operator samples this server published.
    teleop_seq: AtomicU64,
    timeout: Duration,
    entries: Arc<Mutex<HashMap<RobotId, Entry>>>,
    events: broadcast::Sender<RobotEvent>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// The robot a key of `topic` belongs to; `None` for a key outside the contract (an id
/// that is not a valid robot id among them).
fn robot_of(key: &str) -> Option<RobotId> {
    key.parse::<Key>().ok().map(|k| k.robot)
}

/// Most robots one server keeps track of: ids beyond are ignored, so a publisher inventing
/// ids cannot grow the table without bound.
pub const MAX_ROBOTS: usize = 256;

/// The entry of `robot`, unless the table is full and it is new.
fn entry<'m>(m: &'m mut HashMap<RobotId, Entry>, robot: &RobotId) -> Option<&'m mut Entry> {
    if !m.contains_key(robot) && m.len() >= MAX_ROBOTS {
        return None;
    }
    Some(m.entry(robot.clone()).or_default())
}

/// The mode of a state sample's JSON, without parsing the rest.
pub fn mode_of(state: &str) -> Option<Mode> {
    #[derive(Deserialize)]
    struct ModeOnly {
        mode: Mode,
    }
    serde_json::from_str::<ModeOnly>(state).ok().map(|m| m.mode)
}

/// Subscribes to every robot's `what` and gives each sample's text to `set`, with the entry
/// of its robot (a sample that is not UTF-8, or of a robot beyond [`MAX_ROBOTS`], is dropped).
async fn keep_latest(
    session: &zenoh::Session,
    entries: &Arc<Mutex<HashMap<RobotId, Entry>>>,
    topic: Topic,
    set: fn(&mut Entry, Arc<str>),
) -> Result<zenoh::pubsub::Subscriber<()>, SubscribeError> {
    let entries = entries.clone();
    let what = select::every_robot(topic);
    session
        .declare_subscriber(&what)
        .callback(move |sample| {
            let Some(robot) = robot_of(sample.key_expr().as_str()) else {
                return;
            };
            let Ok(text) = sample.payload().try_to_string() else {
                return;
            };
            let text: Arc<str> = Arc::from(text.as_ref());
            let mut m = entries.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(e) = entry(&mut m, &robot) {
                set(e, text);
            }
        })
        .await
        .map_err(|e| SubscribeError {
            what,
            message: e.to_string(),
        })
}

impl Robots {
    /// Subscribes to every robot; recordings and appearances go to `ingest`.
    pub async fn start(
        session: zenoh::Session,
        timeout: Duration,
        ingest: mpsc::Sender<Ingest>,
    ) -> Result<Arc<Self>, SubscribeError> {
        let entries: Arc<Mutex<HashMap<RobotId, Entry>>> = Arc::default();
        let (events, _) = broadcast::channel(1024);
        let mut subscribers = Vec::new();

        let alive_entries = entries.clone();
        let tx = ingest.clone();
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber(select::every_robot(Topic::Alive))
                .history(true)
                .callback(move |sample| {
                    let Some(robot) = robot_of(sample.key_expr().as_str()) else {
                        return;
                    };
                    let alive = sample.kind() == SampleKind::Put;
                    let known = {
                        let mut m = alive_entries.lock().unwrap_or_else(|p| p.into_inner());
                        entry(&mut m, &robot).map(|e| e.alive = alive).is_some()
                    };
                    if !known {
                        return;
                    }
                    if alive {
                        // A full queue drops the job: the periodic catch-up finds it later
                        // (the bridge keeps its recordings until acknowledged).
                        let _ = tx.try_send(Ingest::CatchUp { robot });
                    }
                })
                .await
                .map_err(|e| SubscribeError {
                    what: format!("liveliness {}", select::every_robot(Topic::Alive)),
                    message: e.to_string(),
                })?,
        );

        subscribers.push(
            keep_latest(&session, &entries, Topic::State, |e, text| {
                e.state = Some(text);
                e.state_at = Some(Instant::now());
            })
            .await?,
        );
        subscribers.push(
            keep_latest(&session, &entries, Topic::Health, |e, text| {
                e.health = Some(text)
            })
            .await?,
        );

        let events_tx = events.clone();
        subscribers.push(
            session
                .declare_subscriber(select::every_robot(Topic::Events))
                .callback(move |sample| {
                    let Some(robot) = robot_of(sample.key_expr().as_str()) else {
                        return;
                    };
                    let Ok(text) = sample.payload().try_to_string() else {
                        return;
                    };
                    if let Ok(Event::RecordingReady { bridge, cycle, .. }) =
                        serde_json::from_str(&text)
                    {
                        let _ = ingest.try_send(Ingest::Recording {
                            robot: robot.clone(),
                            bridge,
                            cycle,
                        });
                    }
                    let _ = events_tx.send(RobotEvent {
                        robot,
                        json: Arc::from(text.as_ref()),
                    });
                })
                .await
                .map_err(|e| SubscribeError {
                    what: select::every_robot(Topic::Events),
                    message: e.to_string(),
                })?,
        );

        Ok(Arc::new(Self {
            session,
            teleop_seq: AtomicU64::new(0),
            timeout,
            entries,
            events,
            _subscribers: subscribers,
        }))
    }

    /// The Zenoh session.
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Publishes a remote operator's force on `robot`'s `teleop` (docs/teleop.md), stamped
    /// now and numbered from the wall clock's microseconds, so that a restarted server still
    /// counts up.
    pub async fn teleop(&self, robot: &RobotId, force: [f64; 3]) -> Result<(), CommandError> {
        let stamp_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let next = |last: u64| last.max(stamp_ns / 1000) + 1;
        let seq = next(
            self.teleop_seq
                .fetch_update(AcqRel, Acquire, |last| Some(next(last)))
                .unwrap_or_default(),
        );
        let body = serde_json::to_string(&contract::TeleopSample {
            seq,
            stamp_ns,
            force,
        })
        .map_err(|e| CommandError::Transport(e.to_string()))?;
        self.session
            .put(robot.key(Topic::Teleop).to_string(), body)
            .await
            .map_err(|e| CommandError::Transport(e.to_string()))
    }

    /// Every robot seen, by id.
    pub fn list(&self) -> Vec<RobotSummary> {
        let m = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        let mut out: Vec<RobotSummary> = m
            .iter()
            .map(|(id, e)| RobotSummary {
                id: id.to_string(),
                alive: e.alive,
                mode: e
                    .state
                    .as_deref()
                    .and_then(mode_of)
                    .map(|m| m.as_str().to_string()),
                state_age_s: e.state_at.map(|t| t.elapsed().as_secs_f64()),
            })
            .collect();
        out.sort_by(|a, b| a.id.cmp(&b.id));
        out
    }

    /// The robots whose liveliness token is present.
    pub fn alive_ids(&self) -> Vec<RobotId> {
        let m = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        m.iter()
            .filter(|(_, e)| e.alive)
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// Whether the robot's liveliness token is present.
    pub fn alive(&self, robot: &RobotId) -> bool {
        self.entries
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(robot)
            .is_some_and(|e| e.alive)
    }

    /// The latest state and health JSON texts.
    pub fn latest(&self, robot: &RobotId) -> Option<Latest> {
        self.entries
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(robot)
            .map(|e| (e.state.clone(), e.health.clone()))
    }

    /// The events of every robot.
    pub fn subscribe_events(&self) -> broadcast::Receiver<RobotEvent> {
        self.events.subscribe()
    }

    /// Publishes a server-side event (run stored, model retrained) to the stream.
    pub fn announce(&self, robot: &RobotId, event: &Event) {
        let Ok(json) = serde_json::to_string(event) else {
            return;
        };
        let _ = self.events.send(RobotEvent {
            robot: robot.clone(),
            json: Arc::from(json.as_str()),
        });
    }

    /// Asks `topic` of `robot` with `payload`; the first reply's body.
    pub async fn query(
        &self,
        robot: &RobotId,
        topic: Topic,
        payload: Option<String>,
    ) -> Result<String, CommandError> {
        self.query_with(robot, topic, payload, self.timeout).await
    }

    /// As [`Robots::query`] with its own timeout.
    ///
    /// A query that ends with no reply before the timeout reached no queryable: the robot's
    /// bridge is not (yet, or no longer) known on the route, or the client session's table of
    /// queryables is stale for a moment (zenoh 1.10, eclipse-zenoh/zenoh#2767: such a query
    /// never leaves the session). A bridge answers every query it takes, so no bridge took
    /// this one: it is asked again every [`QUERY_RETRY`] until the timeout, and fails as
    /// [`CommandError::Unreachable`] if it never arrives.
    pub async fn query_with(
        &self,
        robot: &RobotId,
        topic: Topic,
        payload: Option<String>,
        timeout: Duration,
    ) -> Result<String, CommandError> {
        let key = robot.key(topic).to_string();
        let deadline = tokio::time::Instant::now() + timeout;
        // A reply travels at its query's priority. Commands (a stop among them) go ahead of
        // everything else on every link, and recordings, megabytes each, behind it all, so
        // that no command waits behind a fetch's bytes in a queue of the bridge, the router
        // or this session.
        let priority = match topic {
            Topic::Command(_) => Priority::InteractiveHigh,
            Topic::Cycles(_) => Priority::DataLow,
            _ => Priority::DEFAULT,
        };
        loop {
            let mut get = self
                .session
                .get(key.as_str())
                .priority(priority)
                // Zenoh's own timeout answers with an error reply; ours below decides first.
                .timeout(timeout + Duration::from_secs(1));
            if let Some(p) = &payload {
                get = get.payload(p.as_str());
            }
            let replies = get
                .await
                .map_err(|e| CommandError::Transport(e.to_string()))?;
            let reply = match tokio::time::timeout_at(deadline, replies.recv_async()).await {
                Err(_) => return Err(CommandError::Timeout(timeout)),
                Ok(Ok(reply)) => reply,
                Ok(Err(_)) => {
                    let now = tokio::time::Instant::now();
                    // Ended without a reply only at the deadline: something may have held it.
                    if now >= deadline {
                        return Err(CommandError::Timeout(timeout));
                    }
                    if now + QUERY_RETRY >= deadline {
                        return Err(CommandError::Unreachable(timeout));
                    }
                    tokio::time::sleep(QUERY_RETRY).await;
                    continue;
                }
            };
            return match reply.result() {
                Ok(sample) => Ok(sample
                    .payload()
                    .try_to_string()
                    .map(|s| s.to_string())
                    .unwrap_or_default()),
                Err(err) => {
                    let text = err
                        .payload()
                        .try_to_string()
                        .map(|s| s.to_string())
                        .unwrap_or_default();
                    let message = serde_json::from_str::<ErrorReply>(&text)
                        .map(|e| e.error)
                        .unwrap_or(text);
                    Err(CommandError::Refused(message))
                }
            };
        }
    }
}
