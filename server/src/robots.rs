//! The robots as the server sees them over Zenoh: which are alive (liveliness tokens
//! `phri/<robot>/alive`), their latest state and health, their events, and commands to their
//! bridges' queryables. Nothing here blocks on a robot: every query has a timeout.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::Serialize;
use tokio::sync::{broadcast, mpsc};
use utoipa::ToSchema;
use zenoh::sample::SampleKind;

/// What the ingest task is asked to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ingest {
    /// A recording is ready on the bridge.
    Recording {
        /// The robot.
        robot: String,
        /// Its cycle number.
        cycle: u64,
    },
    /// A robot appeared: fetch what it kept that is not stored yet.
    CatchUp {
        /// The robot.
        robot: String,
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
    /// The bridge's mode in its latest state, if any arrived.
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
    pub robot: String,
    /// The event's JSON.
    pub json: Arc<str>,
}

/// Why a command did not go through.
#[derive(Debug, Clone, PartialEq)]
pub enum CommandError {
    /// No answer within the timeout.
    Timeout(Duration),
    /// The bridge answered with an error.
    Refused(String),
    /// Zenoh itself failed.
    Transport(String),
}

/// The Zenoh side of the server.
pub struct Robots {
    session: zenoh::Session,
    timeout: Duration,
    entries: Arc<Mutex<HashMap<String, Entry>>>,
    events: broadcast::Sender<RobotEvent>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn robot_of(key: &str) -> Option<&str> {
    let rest = key.strip_prefix("phri/")?;
    rest.split('/').next().filter(|r| !r.is_empty())
}

/// Whether `id` is a valid robot id: 1-64 of `[A-Za-z0-9_-]`.
pub fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 64
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

impl Robots {
    /// Subscribes to every robot; recordings and appearances go to `ingest`.
    pub async fn start(
        session: zenoh::Session,
        timeout: Duration,
        ingest: mpsc::UnboundedSender<Ingest>,
    ) -> Result<Arc<Self>, String> {
        let entries: Arc<Mutex<HashMap<String, Entry>>> = Arc::default();
        let (events, _) = broadcast::channel(1024);
        let lock = |e: &Arc<Mutex<HashMap<String, Entry>>>| {
            let e = e.clone();
            move |f: &mut dyn FnMut(&mut HashMap<String, Entry>)| {
                let mut m = e.lock().unwrap_or_else(|p| p.into_inner());
                f(&mut m);
            }
        };
        let mut subscribers = Vec::new();

        let with = lock(&entries);
        let tx = ingest.clone();
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber("phri/*/alive")
                .history(true)
                .callback(move |sample| {
                    let Some(robot) = robot_of(sample.key_expr().as_str()) else {
                        return;
                    };
                    let alive = sample.kind() == SampleKind::Put;
                    with(&mut |m| m.entry(robot.to_string()).or_default().alive = alive);
                    if alive {
                        let _ = tx.send(Ingest::CatchUp {
                            robot: robot.to_string(),
                        });
                    }
                })
                .await
                .map_err(|e| format!("liveliness subscriber: {e}"))?,
        );

        let with = lock(&entries);
        subscribers.push(
            session
                .declare_subscriber("phri/*/state")
                .callback(move |sample| {
                    let Some(robot) = robot_of(sample.key_expr().as_str()) else {
                        return;
                    };
                    let Ok(text) = sample.payload().try_to_string() else {
                        return;
                    };
                    let text: Arc<str> = Arc::from(text.as_ref());
                    with(&mut |m| {
                        let e = m.entry(robot.to_string()).or_default();
                        e.state = Some(text.clone());
                        e.state_at = Some(Instant::now());
                    });
                })
                .await
                .map_err(|e| format!("state subscriber: {e}"))?,
        );

        let with = lock(&entries);
        subscribers.push(
            session
                .declare_subscriber("phri/*/health")
                .callback(move |sample| {
                    let Some(robot) = robot_of(sample.key_expr().as_str()) else {
                        return;
                    };
                    let Ok(text) = sample.payload().try_to_string() else {
                        return;
                    };
                    let text: Arc<str> = Arc::from(text.as_ref());
                    with(&mut |m| {
                        m.entry(robot.to_string()).or_default().health = Some(text.clone())
                    });
                })
                .await
                .map_err(|e| format!("health subscriber: {e}"))?,
        );

        let events_tx = events.clone();
        subscribers.push(
            session
                .declare_subscriber("phri/*/events")
                .callback(move |sample| {
                    let Some(robot) = robot_of(sample.key_expr().as_str()) else {
                        return;
                    };
                    let Ok(text) = sample.payload().try_to_string() else {
                        return;
                    };
                    if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
                        && v["event"] == "recording_ready"
                        && let Some(cycle) = v["cycle"].as_u64()
                    {
                        let _ = ingest.send(Ingest::Recording {
                            robot: robot.to_string(),
                            cycle,
                        });
                    }
                    let _ = events_tx.send(RobotEvent {
                        robot: robot.to_string(),
                        json: Arc::from(text.as_ref()),
                    });
                })
                .await
                .map_err(|e| format!("events subscriber: {e}"))?,
        );

        Ok(Arc::new(Self {
            session,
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

    /// Every robot seen, by id.
    pub fn list(&self) -> Vec<RobotSummary> {
        let m = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        let mut out: Vec<RobotSummary> = m
            .iter()
            .map(|(id, e)| RobotSummary {
                id: id.clone(),
                alive: e.alive,
                mode: e.state.as_ref().and_then(|s| {
                    serde_json::from_str::<serde_json::Value>(s)
                        .ok()
                        .and_then(|v| v["mode"].as_str().map(str::to_string))
                }),
                state_age_s: e.state_at.map(|t| t.elapsed().as_secs_f64()),
            })
            .collect();
        out.sort_by(|a, b| a.id.cmp(&b.id));
        out
    }

    /// Whether the robot's liveliness token is present.
    pub fn alive(&self, robot: &str) -> bool {
        self.entries
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(robot)
            .is_some_and(|e| e.alive)
    }

    /// The latest state and health JSON texts.
    pub fn latest(&self, robot: &str) -> Option<Latest> {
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
    pub fn announce(&self, robot: &str, json: String) {
        let _ = self.events.send(RobotEvent {
            robot: robot.to_string(),
            json: Arc::from(json.as_str()),
        });
    }

    /// Asks `phri/<robot>/<key>` with `payload`; the first reply's body.
    pub async fn query(
        &self,
        robot: &str,
        key: &str,
        payload: Option<String>,
    ) -> Result<String, CommandError> {
        self.query_with(robot, key, payload, self.timeout).await
    }

    /// As [`Robots::query`] with its own timeout.
    pub async fn query_with(
        &self,
        robot: &str,
        key: &str,
        payload: Option<String>,
        timeout: Duration,
    ) -> Result<String, CommandError> {
        let mut get = self
            .session
            .get(format!("phri/{robot}/{key}"))
            // Zenoh's own timeout answers with an error reply; ours below decides first.
            .timeout(timeout + Duration::from_secs(1));
        if let Some(p) = payload {
            get = get.payload(p);
        }
        let replies = get
            .await
            .map_err(|e| CommandError::Transport(e.to_string()))?;
        match tokio::time::timeout(timeout, replies.recv_async()).await {
            Err(_) | Ok(Err(_)) => Err(CommandError::Timeout(timeout)),
            Ok(Ok(reply)) => match reply.result() {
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
                    // The bridge answers {"error": "..."}.
                    let message = serde_json::from_str::<serde_json::Value>(&text)
                        .ok()
                        .and_then(|v| v["error"].as_str().map(str::to_string))
                        .unwrap_or(text);
                    Err(CommandError::Refused(message))
                }
            },
        }
    }
}
