//! The bridge's Zenoh side, outside the real-time loop: a publisher thread (state at every
//! period, health once a second, events), a command thread (the `cmd/*` queryables: requests
//! into loop commands, answered with the result or an error) and a recordings thread
//! (serializes finished recordings once, keeps them in the [`RecordingStore`], memory and
//! disk, and answers `cycles/*`), so a stop never waits behind bulk data. Keys under `phri/<robot>/`; docs/topics.md documents
//! them.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use contract::command::{VIRTUAL_FORCE_HOLD_MS, VIRTUAL_FORCE_MAX};
use contract::{
    Ack, AcknowledgeRequest, Command, CycleAction, CycleRef, CycleRequest, ErrorReply, Event,
    Fault, Key, ModelFingerprint, RecordingIndex, RobotId, TeachAction, TeachRequest, Topic,
    VirtualForceRequest, ZenohSection, key,
};
use control::{ControllerParams, DmpModel, ValidParams};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use crate::core::{BridgeCommand, CommandError, Recording, Sample};
use crate::link::{VirtualForce, wall_clock_ns};
use crate::recordings::RecordingStore;
use crate::runtime::{BridgeHandle, COMMAND_DEADLINE, LoopControl, Request};
use crate::teleop::TeleopReceiver;

/// Why the Zenoh side did not start.
#[derive(Debug, thiserror::Error)]
pub enum ZenohSideError {
    /// The `[zenoh]` section does not make a Zenoh configuration.
    #[error(transparent)]
    Config(#[from] contract::ZenohConfigError),
    /// The session did not open.
    #[error("zenoh session: {0}")]
    Session(String),
    /// A queryable could not be declared.
    #[error("zenoh queryable {key}: {message}")]
    Declare {
        /// Its key expression.
        key: String,
        /// What zenoh said.
        message: String,
    },
    /// Another bridge process already serves this robot id on the network.
    #[error(
        "robot `{robot}` already has a bridge on this Zenoh network ({other}; its token {key} is alive): two bridges of one robot would both obey every command. Stop that one, or give this one another `robot` id"
    )]
    Duplicate {
        /// The robot id.
        robot: String,
        /// The liveliness key that answered.
        key: String,
        /// The other bridge, as far as it answered: its Zenoh id.
        other: String,
    },
    /// A thread could not be started.
    #[error("thread {name}: {source}")]
    Thread {
        /// Which.
        name: &'static str,
        /// Why.
        source: std::io::Error,
    },
}

/// How many finished recordings the bridge keeps in memory for `cycles/<n>` (more wait on
/// disk for the server's acknowledgement).
pub const KEPT_RECORDINGS: usize = crate::recordings::IN_MEMORY;

/// The threads of the Zenoh side.
pub struct ZenohSide {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    session: zenoh::Session,
    robot: RobotId,
    /// The remote operator's samples (`teleop`), checked in the callback and handed to the
    /// loop.
    _teleop: zenoh::pubsub::Subscriber<()>,
}

impl ZenohSide {
    /// Stops the threads and closes the session (the liveliness token goes with it).
    pub fn close(self) {
        self.stop.store(true, Ordering::Release);
        for t in self.threads {
            let _ = t.join();
        }
        let _ = self.session.close().wait();
    }

    /// Announces that the loop ended on its own, `{"event": "faulted", "fault": {"kind":
    /// "loop_stopped", "reason": ...}}` on `events`, after what the loop had queued, then
    /// closes (the token goes: the server shows the robot as gone).
    pub fn close_after_loop_stopped(self, reason: &str) {
        self.stop.store(true, Ordering::Release);
        for t in self.threads {
            let _ = t.join();
        }
        let event = Event::Faulted {
            fault: Fault::LoopStopped {
                reason: reason.to_string().into(),
            },
        };
        let _ = self
            .session
            .put(self.robot.key(Topic::Events).to_string(), to_json(&event))
            .congestion_control(CongestionControl::Block)
            .wait();
        let _ = self.session.close().wait();
    }
}

/// Why a command's query was answered with an error: its text is the reply's `error`
/// ([`contract::ErrorReply`]), which the server passes on.
#[derive(Debug, thiserror::Error)]
pub enum AnswerError {
    /// The payload is not the command's request.
    #[error("{}: {detail}; expected {expected}", Topic::Command(*.command).suffix())]
    Request {
        /// The command.
        command: Command,
        /// What the JSON parser said.
        detail: String,
        /// The request's shape.
        expected: &'static str,
    },
    /// A request whose action is not one of the command's, or that is malformed.
    #[error(
        "{}: unknown action or malformed request ({detail}); expected {expected}",
        Topic::Command(*.command).suffix()
    )]
    Action {
        /// The command.
        command: Command,
        /// What the JSON parser said.
        detail: String,
        /// The request's shape.
        expected: &'static str,
    },
    /// The gains are not [`ControllerParams`] JSON.
    #[error("gains: {0}")]
    GainsJson(serde_json::Error),
    /// A gain out of its range.
    #[error("gains: {0}")]
    Gains(control::ParamError),
    /// The model is not a DMP model file.
    #[error(transparent)]
    Model(#[from] control::ModelError),
    /// `cmd/acknowledge` reached the command thread; the recordings thread answers it.
    #[error("{} is answered by the recordings thread", Topic::Command(Command::Acknowledge).suffix())]
    Misrouted,
    /// A virtual force with a backend other than the simulator.
    #[error("virtual forces exist only with the simulator backend")]
    NoVirtualForce,
    /// A virtual force's component that is not finite or beyond [`VIRTUAL_FORCE_MAX`].
    #[error(
        "{}: force[{index}] = {value}: each component finite and within {VIRTUAL_FORCE_MAX} N",
        Topic::Command(Command::VirtualForce).suffix()
    )]
    VirtualForce {
        /// The component.
        index: usize,
        /// Its value, N.
        value: f64,
    },
    /// The loop refused the command (its verdict).
    #[error(transparent)]
    Refused(#[from] CommandError),
    /// The loop's queue is full or gone.
    #[error("the control loop is not taking commands")]
    NotTaking,
    /// The loop did not answer in time; the request expires there unapplied.
    #[error("the control loop did not answer within {0} ms: nothing was applied")]
    NoAnswer(u128),
    /// The recording store's answer.
    #[error(transparent)]
    Store(#[from] crate::recordings::RecordingError),
    /// A query on the recordings queryable for a key that is not `cycles/<which>`.
    #[error("{0} is not a recordings key")]
    NotRecordings(String),
    /// A key that is not one of the contract's.
    #[error(transparent)]
    Key(#[from] contract::KeyError),
}

/// `text` as a command's request; `malformed` makes the error for a text that is not one,
/// from what the JSON parser said.
fn request<T: serde::de::DeserializeOwned>(
    text: &str,
    malformed: impl FnOnce(String) -> AnswerError,
) -> Result<T, AnswerError> {
    serde_json::from_str(text).map_err(|e| malformed(e.to_string()))
}

/// The answer to `cmd/acknowledge`: the recording's file goes, its copy in memory stays while
/// among the last ones. Storage IO: the recordings thread runs it, between its writes, so no
/// command waits behind a write (docs/safety.md).
fn acknowledge(store: &Mutex<RecordingStore>, text: &str) -> Result<String, AnswerError> {
    let r: AcknowledgeRequest = request(text, |detail| AnswerError::Request {
        command: Command::Acknowledge,
        detail,
        expected: "{\"bridge\": \"...\", \"cycle\": n}",
    })?;
    let mut store = store.lock().unwrap_or_else(|e| e.into_inner());
    store.acknowledge(&r.bridge, r.cycle)?;
    Ok(to_json(&Ack::OK))
}

fn to_json<T: serde::Serialize>(value: &T) -> String {
    // The contract's types serialize infallibly (no maps with non-string keys, no
    // non-finite floats rejected by serde_json: they become null).
    serde_json::to_string(value).unwrap_or_else(|e| error_reply(&e.to_string()))
}

fn error_reply(msg: &str) -> String {
    serde_json::to_string(&ErrorReply {
        error: msg.to_string(),
    })
    .unwrap_or_default()
}

/// What the command thread needs besides the loop's queues.
struct Commands {
    gains: Arc<Mutex<ValidParams>>,
    virtual_force: Option<Arc<VirtualForce>>,
}

impl Commands {
    /// The answer to one `cmd/*` query: the reply body, or the error's text. `send` hands a
    /// command to the loop and waits for its verdict.
    fn answer(
        &self,
        command: Command,
        text: &str,
        send: &mut dyn FnMut(BridgeCommand) -> Result<(), AnswerError>,
    ) -> Result<String, AnswerError> {
        let ok = || to_json(&Ack::OK);
        match command {
            Command::Gains if text.trim().is_empty() => Ok(to_json(&*self.gains())),
            Command::Gains => {
                // Validated here, where the gains enter the process; nothing behind re-checks.
                let p: ControllerParams =
                    serde_json::from_str(text).map_err(AnswerError::GainsJson)?;
                let p = ValidParams::new(p).map_err(AnswerError::Gains)?;
                send(BridgeCommand::SetGains(Box::new(p)))?;
                *self.gains() = p;
                Ok(to_json(&p))
            }
            Command::Model => {
                let m = DmpModel::from_json(text)?;
                // Of the model as the file format writes it, whatever spacing the sender used:
                // what the server computes of the JSON it stored.
                let fingerprint = ModelFingerprint::of_json(&m.to_json());
                send(BridgeCommand::LoadModel(Box::new(m), Some(fingerprint))).map(|()| ok())
            }
            // The command thread hands it to the recordings thread (`acknowledge`).
            Command::Acknowledge => Err(AnswerError::Misrouted),
            Command::Cycle => {
                let r: CycleRequest = request(text, |detail| AnswerError::Action {
                    command,
                    detail,
                    expected: "{\"action\": \"start\" | \"stop\" | \"reset\"}",
                })?;
                send(match r.action {
                    CycleAction::Start => BridgeCommand::StartCycle,
                    CycleAction::Stop => BridgeCommand::Stop,
                    CycleAction::Reset => BridgeCommand::ResetFault,
                })
                .map(|()| ok())
            }
            Command::Teach => {
                let r: TeachRequest = request(text, |detail| AnswerError::Action {
                    command,
                    detail,
                    expected: "{\"action\": \"start\" | \"stop\"}",
                })?;
                send(match r.action {
                    TeachAction::Start => BridgeCommand::StartTeach,
                    TeachAction::Stop => BridgeCommand::StopTeach,
                })
                .map(|()| ok())
            }
            Command::VirtualForce => {
                let vf = self
                    .virtual_force
                    .as_ref()
                    .ok_or(AnswerError::NoVirtualForce)?;
                let r: VirtualForceRequest = request(text, |detail| AnswerError::Request {
                    command,
                    detail,
                    expected: "{\"force\": [x, y, z]}",
                })?;
                if let Some((index, value)) = r.invalid_component() {
                    return Err(AnswerError::VirtualForce { index, value });
                }
                vf.set_for(r.force, Duration::from_millis(VIRTUAL_FORCE_HOLD_MS));
                Ok(to_json(&Ack {
                    ok: true,
                    expires_ms: Some(VIRTUAL_FORCE_HOLD_MS),
                }))
            }
        }
    }

    fn gains(&self) -> std::sync::MutexGuard<'_, ValidParams> {
        self.gains.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Opens the bridge's session.
///
/// A client (the bridge's default mode) waits for its router for as long as it takes
/// ([`ZenohSection::config`]): the robot PC may well boot before the router's machine, and
/// the loop already holds the arm meanwhile. `waiting` is called once, after a second
/// without a router. Returns `None` as soon as `keep_waiting` says no (a signal, or the loop
/// ended on its own).
pub fn open_session(
    zenoh: &ZenohSection,
    keep_waiting: impl Fn() -> bool,
    waiting: impl FnOnce(),
) -> Result<Option<zenoh::Session>, ZenohSideError> {
    let config = zenoh.config()?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("phri-zenoh-open".into())
        .spawn(move || {
            let _ = tx.send(zenoh::open(config).wait());
        })
        .map_err(|source| ZenohSideError::Thread {
            name: "phri-zenoh-open",
            source,
        })?;
    let started = Instant::now();
    let mut waiting = Some(waiting);
    loop {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(r) => {
                return r
                    .map(Some)
                    .map_err(|e| ZenohSideError::Session(e.to_string()));
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(ZenohSideError::Session("the opening thread ended".into()));
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        if !keep_waiting() {
            // The opening thread goes on in the background until the process exits.
            return Ok(None);
        }
        if started.elapsed() > Duration::from_secs(1)
            && let Some(w) = waiting.take()
        {
            w();
        }
    }
}

/// How long a starting bridge waits for another bridge's liveliness token of its robot id.
/// A token a router holds answers at once; in peer mode the peers answer as they are found.
pub const DUPLICATE_CHECK: Duration = Duration::from_secs(2);

/// Refuses to serve `robot` when another bridge's liveliness token for it is alive: asks
/// the token (for [`DUPLICATE_CHECK`]) and, if one answers, the other bridge's
/// `cycles/index` for its Zenoh id, to name it. Two bridges starting within the check's time
/// of each other are not caught (the second token then meets the first's: the server's
/// `phri/*/alive` view shows one robot). Refusing, it closes the session.
pub fn refuse_duplicate(robot: &RobotId, session: &zenoh::Session) -> Result<(), ZenohSideError> {
    let key = robot.key(Topic::Alive).to_string();
    let replies = session
        .liveliness()
        .get(&key)
        .timeout(DUPLICATE_CHECK)
        .wait()
        .map_err(|e| ZenohSideError::Session(format!("liveliness query {key}: {e}")))?;
    let alive = std::iter::from_fn(|| replies.recv().ok()).any(|r| r.result().is_ok());
    if !alive {
        return Ok(());
    }
    let index = robot
        .key(Topic::Cycles(contract::CycleRef::Index))
        .to_string();
    let other = session
        .get(&index)
        .timeout(DUPLICATE_CHECK)
        .wait()
        .ok()
        .and_then(|replies| {
            std::iter::from_fn(|| replies.recv().ok()).find_map(|r| {
                let bytes = r.result().ok()?.payload().to_bytes().to_vec();
                serde_json::from_slice::<contract::RecordingIndex>(&bytes).ok()
            })
        })
        .map_or_else(
            || "it did not say its Zenoh id".to_string(),
            |i| format!("Zenoh id {}", i.bridge),
        );
    let _ = session.close().wait();
    Err(ZenohSideError::Duplicate {
        robot: robot.to_string(),
        key,
        other,
    })
}

/// Starts the Zenoh side for the loop behind `handle` on `session` ([`open_session`]);
/// returns it and the loop's control.
pub fn start(
    robot: &RobotId,
    session: zenoh::Session,
    handle: BridgeHandle,
    params: ValidParams,
    virtual_force: Option<Arc<VirtualForce>>,
    store: RecordingStore,
    teleop_max_age: f64,
) -> Result<(ZenohSide, LoopControl), ZenohSideError> {
    let stop = Arc::new(AtomicBool::new(false));
    let store = Arc::new(Mutex::new(store));
    let gains = Arc::new(Mutex::new(params));

    let BridgeHandle {
        requests,
        mut replies,
        mut samples,
        mut events,
        mut health,
        recordings: mut rec_rx,
        mut buffers,
        control,
        teleop,
        ..
    } = handle;
    let (finished_tx, finished_rx) = std::sync::mpsc::channel::<Recording>();
    // `cmd/acknowledge` queries, handed from the command thread to the recordings thread.
    let (ack_tx, ack_rx) = std::sync::mpsc::channel::<zenoh::query::Query>();

    // Publisher thread.
    let publisher = {
        let session = session.clone();
        let stop = stop.clone();
        let robot = robot.clone();
        std::thread::Builder::new()
            .name("phri-publish".into())
            .spawn(move || {
                // State is live telemetry: under congestion it drops rather than stalls (the
                // lossless record is the cycle recording). Not `express`: an express message
                // takes a whole batch of the two-batch TX queue, so a subscriber pausing for a
                // millisecond would already lose samples; batched, the queue holds ~250 ms.
                let state = session
                    .declare_publisher(robot.key(Topic::State).to_string())
                    .congestion_control(CongestionControl::Drop)
                    .wait();
                let health_pub = session
                    .declare_publisher(robot.key(Topic::Health).to_string())
                    .wait();
                let event_pub = session
                    .declare_publisher(robot.key(Topic::Events).to_string())
                    .congestion_control(CongestionControl::Block)
                    .wait();
                let (Ok(state), Ok(health_pub), Ok(event_pub)) = (state, health_pub, event_pub)
                else {
                    return;
                };
                let drain = |samples: &mut rtrb::Consumer<Sample>,
                             events: &mut rtrb::Consumer<Event>| {
                    let mut idle = true;
                    while let Ok(s) = samples.pop() {
                        idle = false;
                        let _ = state.put(to_json(&s)).wait();
                    }
                    while let Ok(e) = events.pop() {
                        idle = false;
                        let _ = event_pub.put(to_json(&e)).wait();
                    }
                    idle
                };
                while !stop.load(Ordering::Acquire) {
                    let mut idle = drain(&mut samples, &mut events);
                    while let Ok(h) = health.pop() {
                        let _ = health_pub.put(to_json(&h)).wait();
                    }
                    while let Ok(mut r) = rec_rx.pop() {
                        idle = false;
                        // Keep an exact-size copy and hand the loop's preallocated buffer
                        // straight back for its next recording; the recordings thread
                        // serializes the copy.
                        let buffer = std::mem::take(&mut r.samples);
                        r.samples = buffer.clone();
                        let _ = buffers.push(buffer);
                        let _ = finished_tx.send(r);
                    }
                    if idle {
                        // Short: this sleep is most of the end-to-end latency of `state`.
                        std::thread::sleep(Duration::from_micros(100));
                    }
                }
                // What the loop queued before it ended still goes out.
                drain(&mut samples, &mut events);
            })
            .map_err(|source| ZenohSideError::Thread {
                name: "phri-publish",
                source,
            })?
    };

    // Recordings thread: serializes each finished recording once, then announces it; answers
    // `cycles/*` with the ready bytes.
    let cycles = key::select::cycles(robot);
    let queryable =
        session
            .declare_queryable(&cycles)
            .wait()
            .map_err(|e| ZenohSideError::Declare {
                key: cycles.clone(),
                message: e.to_string(),
            })?;
    let recorder = {
        let session = session.clone();
        let stop = stop.clone();
        let events_key = robot.key(Topic::Events).to_string();
        let store = store.clone();
        std::thread::Builder::new()
            .name("phri-recordings".into())
            .spawn(move || {
                let zid = session.zid().to_string();
                while !stop.load(Ordering::Acquire) {
                    let mut idle = true;
                    while let Ok(mut r) = finished_rx.try_recv() {
                        idle = false;
                        r.bridge.clone_from(&zid);
                        let event = Event::RecordingReady {
                            bridge: zid.clone(),
                            cycle: r.cycle,
                            kind: r.kind,
                            samples: r.samples.len(),
                        };
                        let json = to_json(&r).into_bytes();
                        let stored = store
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .add(&r, json);
                        drop(r);
                        if let Err(e) = stored {
                            // Kept in memory all the same; the server still gets it if it
                            // asks before it falls out of the last ones.
                            tracing::warn!("recording not kept on disk: {e}");
                        }
                        let _ = session
                            .put(&events_key, to_json(&event))
                            .congestion_control(CongestionControl::Block)
                            .wait();
                    }
                    while let Ok(Some(query)) = queryable.try_recv() {
                        idle = false;
                        let key = query.key_expr().as_str().to_string();
                        let which = match key.parse::<Key>() {
                            Ok(Key {
                                topic: Topic::Cycles(which),
                                ..
                            }) => Ok(which),
                            Ok(_) => Err(AnswerError::NotRecordings(key.clone())),
                            Err(e) => Err(AnswerError::Key(e)),
                        };
                        let reply: Result<zenoh::bytes::ZBytes, AnswerError> =
                            which.and_then(|which| {
                                let store = store.lock().unwrap_or_else(|e| e.into_inner());
                                match which {
                                    CycleRef::Index => Ok(to_json(&RecordingIndex {
                                        bridge: zid.clone(),
                                        cycles: store.index(),
                                    })
                                    .into()),
                                    which => store
                                        .get(which)
                                        .map(|bytes| bytes.to_vec().into())
                                        .map_err(AnswerError::Store),
                                }
                            });
                        let _ = match reply {
                            Ok(bytes) => query.reply(key.as_str(), bytes).wait(),
                            Err(e) => query.reply_err(error_reply(&e.to_string())).wait(),
                        };
                    }
                    while let Ok(query) = ack_rx.try_recv() {
                        idle = false;
                        let payload = query
                            .payload()
                            .map(|p| p.to_bytes().to_vec())
                            .unwrap_or_default();
                        let _ = match acknowledge(&store, &String::from_utf8_lossy(&payload)) {
                            Ok(body) => query.reply(query.key_expr().clone(), body).wait(),
                            Err(e) => query.reply_err(error_reply(&e.to_string())).wait(),
                        };
                    }
                    if idle {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            })
            .map_err(|source| ZenohSideError::Thread {
                name: "phri-recordings",
                source,
            })?
    };

    // Command thread: nothing here waits on bulk data.
    let commander = {
        let session = session.clone();
        let stop = stop.clone();
        let robot = robot.clone();
        let commands = Commands {
            gains,
            virtual_force,
        };
        let mut requests = requests;
        std::thread::Builder::new()
            .name("phri-commands".into())
            .spawn(move || {
                let queryables: Vec<_> = Command::ALL
                    .iter()
                    .filter_map(|&c| {
                        let key = robot.key(Topic::Command(c)).to_string();
                        session.declare_queryable(key).wait().ok().map(|q| (c, q))
                    })
                    .collect();
                // Alive only once it can answer: whoever sees the token may ask at once.
                let _token = session
                    .liveliness()
                    .declare_token(robot.key(Topic::Alive).to_string())
                    .wait();
                let mut next_id = 1u64;
                let mut send = |command: BridgeCommand| -> Result<(), AnswerError> {
                    let id = next_id;
                    next_id += 1;
                    let request = Request::new(id, command);
                    // The loop answers every request it pops, applied or expired, within a
                    // period; past the deadline and a margin the loop itself is stuck, and
                    // the request, if it is ever popped, expires there unapplied.
                    let end = request.deadline + Duration::from_millis(200);
                    requests.push(request).map_err(|_| AnswerError::NotTaking)?;
                    while Instant::now() < end {
                        if let Ok(r) = replies.pop()
                            && r.id == id
                        {
                            return r.result.map_err(AnswerError::Refused);
                        }
                        std::thread::sleep(Duration::from_micros(200));
                    }
                    Err(AnswerError::NoAnswer(
                        (COMMAND_DEADLINE + Duration::from_millis(200)).as_millis(),
                    ))
                };
                while !stop.load(Ordering::Acquire) {
                    let mut idle = true;
                    for (command, q) in &queryables {
                        while let Ok(Some(query)) = q.try_recv() {
                            idle = false;
                            if *command == Command::Acknowledge {
                                // Storage IO, off the command path: the recordings thread
                                // answers it between its writes.
                                let _ = ack_tx.send(query);
                                continue;
                            }
                            let payload = query
                                .payload()
                                .map(|p| p.to_bytes().to_vec())
                                .unwrap_or_default();
                            let text = String::from_utf8_lossy(&payload);
                            let result = commands.answer(*command, &text, &mut send);
                            let _ = match result {
                                Ok(body) => query.reply(query.key_expr().clone(), body).wait(),
                                Err(e) => query.reply_err(error_reply(&e.to_string())).wait(),
                            };
                        }
                    }
                    if idle {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            })
            .map_err(|source| ZenohSideError::Thread {
                name: "phri-commands",
                source,
            })?
    };
    // The remote operator: each sample is checked where it arrives and the newest handed to
    // the loop; what is refused is counted (health) and never reaches the arm.
    let receiver = Mutex::new(TeleopReceiver::new(teleop_max_age));
    let teleop = session
        .declare_subscriber(robot.key(Topic::Teleop).to_string())
        .callback(move |sample| {
            let payload = sample.payload().to_bytes();
            let mut receiver = receiver.lock().unwrap_or_else(|e| e.into_inner());
            let _ = receiver.take(&teleop, &payload, wall_clock_ns());
        })
        .wait()
        .map_err(|e| ZenohSideError::Session(format!("teleop subscriber: {e}")))?;
    Ok((
        ZenohSide {
            stop,
            threads: vec![publisher, recorder, commander],
            session,
            robot: robot.clone(),
            _teleop: teleop,
        },
        control,
    ))
}
