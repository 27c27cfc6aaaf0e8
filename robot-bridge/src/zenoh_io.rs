//! The bridge's Zenoh side, outside the real-time loop: a publisher thread (state at every
//! period, health once a second, events), a command thread (the `cmd/*` queryables: requests
//! into loop commands, answered with the result or an error) and a recordings thread
//! (serializes finished recordings once and answers `cycles/*` with the ready bytes), so a
//! stop never waits behind bulk data. Keys under `phri/<robot>/`; docs/topics.md documents
//! them.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use control::{ControllerParams, DmpModel};
use serde::Deserialize;
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use crate::config::ZenohSection;
use crate::core::{BridgeCommand, Recording, RecordingKind};
use crate::link::VirtualForce;
use crate::runtime::{BridgeHandle, COMMAND_DEADLINE, LoopControl, Request};

/// How many finished recordings the bridge keeps for `cycles/<n>`.
pub const KEPT_RECORDINGS: usize = 8;

/// Builds the Zenoh configuration from the `[zenoh]` section.
pub fn zenoh_config(z: &ZenohSection) -> Result<zenoh::Config, String> {
    if let Some(path) = &z.config_file {
        return zenoh::Config::from_file(path)
            .map_err(|e| format!("zenoh.config_file {path}: {e}"));
    }
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| format!("zenoh {key}: {e}"))
    };
    set(&mut c, "mode", format!("\"{}\"", z.mode))?;
    let list = |v: &[String]| {
        format!(
            "[{}]",
            v.iter()
                .map(|e| format!("\"{e}\""))
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    set(&mut c, "connect/endpoints", list(&z.connect))?;
    set(&mut c, "listen/endpoints", list(&z.listen))?;
    set(
        &mut c,
        "scouting/multicast/enabled",
        z.multicast_scouting.to_string(),
    )?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    // `state` is 1 kHz telemetry published with congestion control Drop. Zenoh's default
    // data queue holds two batches (~0.2 s of `state`); sixteen, its maximum, let a
    // subscriber or router pause for about 1.5 s (a GC pause, a stalled VM) before samples
    // are dropped, for about 1 MB per link.
    set(&mut c, "transport/link/tx/queue/size/data", "16".into())?;
    Ok(c)
}

/// The threads of the Zenoh side.
pub struct ZenohSide {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    session: zenoh::Session,
    prefix: String,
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
        let event = serde_json::json!({
            "event": "faulted",
            "fault": {"kind": "loop_stopped", "reason": reason},
        });
        let _ = self
            .session
            .put(format!("{}/events", self.prefix), event.to_string())
            .congestion_control(CongestionControl::Block)
            .wait();
        let _ = self.session.close().wait();
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Action {
    action: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ForceRequest {
    force: [f64; 3],
}

fn recording_json(r: &Recording, bridge: &str) -> String {
    #[derive(serde::Serialize)]
    struct Out<'a> {
        bridge: &'a str,
        cycle: u64,
        kind: RecordingKind,
        complete: bool,
        dropped: u64,
        samples: &'a [crate::core::Sample],
    }
    serde_json::to_string(&Out {
        bridge,
        cycle: r.cycle,
        kind: r.kind,
        complete: r.complete,
        dropped: r.dropped,
        samples: &r.samples,
    })
    .unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

/// A finished recording, serialized once, ready to send as often as asked.
struct Ready {
    cycle: u64,
    kind: RecordingKind,
    complete: bool,
    samples: usize,
    json: zenoh::bytes::ZBytes,
}

fn error_reply(msg: &str) -> String {
    format!(
        "{{\"error\":{}}}",
        serde_json::to_string(msg).unwrap_or_default()
    )
}

/// Starts the Zenoh side for the loop behind `handle`; returns it and the loop's control.
pub fn start(
    robot: &str,
    zenoh: &ZenohSection,
    handle: BridgeHandle,
    params: ControllerParams,
    virtual_force: Option<Arc<VirtualForce>>,
) -> Result<(ZenohSide, LoopControl), String> {
    let session = zenoh::open(zenoh_config(zenoh)?)
        .wait()
        .map_err(|e| format!("zenoh session: {e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let prefix = format!("phri/{robot}");
    let store: Arc<Mutex<VecDeque<Ready>>> = Arc::new(Mutex::new(VecDeque::new()));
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
        ..
    } = handle;
    let (finished_tx, finished_rx) = std::sync::mpsc::channel::<Recording>();

    // Publisher thread.
    let publisher = {
        let session = session.clone();
        let stop = stop.clone();
        let prefix = prefix.clone();
        std::thread::Builder::new()
            .name("phri-publish".into())
            .spawn(move || {
                // State is live telemetry: under congestion it drops rather than stalls (the
                // lossless record is the cycle recording). Not `express`: an express message
                // takes a whole batch of the two-batch TX queue, so a subscriber pausing for a
                // millisecond would already lose samples; batched, the queue holds ~250 ms.
                let state = session
                    .declare_publisher(format!("{prefix}/state"))
                    .congestion_control(CongestionControl::Drop)
                    .wait();
                let health_pub = session.declare_publisher(format!("{prefix}/health")).wait();
                let event_pub = session
                    .declare_publisher(format!("{prefix}/events"))
                    .congestion_control(CongestionControl::Block)
                    .wait();
                let (Ok(state), Ok(health_pub), Ok(event_pub)) = (state, health_pub, event_pub)
                else {
                    return;
                };
                let drain =
                    |samples: &mut rtrb::Consumer<crate::core::Sample>,
                     events: &mut rtrb::Consumer<crate::core::BridgeEvent>| {
                        let mut idle = true;
                        while let Ok(s) = samples.pop() {
                            idle = false;
                            if let Ok(json) = serde_json::to_string(&s) {
                                let _ = state.put(json).wait();
                            }
                        }
                        while let Ok(e) = events.pop() {
                            idle = false;
                            if let Ok(json) = serde_json::to_string(&e) {
                                let _ = event_pub.put(json).wait();
                            }
                        }
                        idle
                    };
                while !stop.load(Ordering::Acquire) {
                    let mut idle = drain(&mut samples, &mut events);
                    while let Ok(h) = health.pop() {
                        if let Ok(json) = serde_json::to_string(&h) {
                            let _ = health_pub.put(json).wait();
                        }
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
            .map_err(|e| e.to_string())?
    };

    // Recordings thread: serializes each finished recording once, then announces it; answers
    // `cycles/*` with the ready bytes.
    let queryable = session
        .declare_queryable(format!("{prefix}/cycles/*"))
        .wait()
        .map_err(|e| format!("zenoh queryable {prefix}/cycles/*: {e}"))?;
    let recorder = {
        let session = session.clone();
        let stop = stop.clone();
        let prefix = prefix.clone();
        let store = store.clone();
        std::thread::Builder::new()
            .name("phri-recordings".into())
            .spawn(move || {
                let zid = session.zid().to_string();
                while !stop.load(Ordering::Acquire) {
                    let mut idle = true;
                    while let Ok(r) = finished_rx.try_recv() {
                        idle = false;
                        let ready = Ready {
                            cycle: r.cycle,
                            kind: r.kind,
                            complete: r.complete,
                            samples: r.samples.len(),
                            json: recording_json(&r, &zid).into(),
                        };
                        drop(r);
                        let event = serde_json::json!({
                            "event": "recording_ready", "bridge": zid, "cycle": ready.cycle,
                            "kind": ready.kind, "samples": ready.samples,
                        });
                        {
                            let mut store = store.lock().unwrap_or_else(|e| e.into_inner());
                            store.push_back(ready);
                            while store.len() > KEPT_RECORDINGS {
                                store.pop_front();
                            }
                        }
                        let _ = session.put(format!("{prefix}/events"), event.to_string()).congestion_control(CongestionControl::Block).wait();
                    }
                    while let Ok(Some(query)) = queryable.try_recv() {
                        idle = false;
                        let key = query.key_expr().as_str().to_string();
                        let which = key.rsplit('/').next().unwrap_or_default();
                        let store = store.lock().unwrap_or_else(|e| e.into_inner());
                        let reply: Result<zenoh::bytes::ZBytes, String> = if which == "index" {
                            let cycles: Vec<_> = store
                                .iter()
                                .map(|r| serde_json::json!({"cycle": r.cycle, "kind": r.kind, "complete": r.complete, "samples": r.samples}))
                                .collect();
                            Ok(serde_json::json!({"bridge": zid, "cycles": cycles}).to_string().into())
                        } else {
                            let found = if which == "latest" {
                                store.back()
                            } else {
                                which.parse::<u64>().ok().and_then(|n| store.iter().find(|r| r.cycle == n))
                            };
                            found.map(|r| r.json.clone()).ok_or_else(|| format!("no recording of cycle {which} (the last {KEPT_RECORDINGS} are kept)"))
                        };
                        drop(store);
                        let _ = match reply {
                            Ok(bytes) => query.reply(key.as_str(), bytes).wait(),
                            Err(msg) => query.reply_err(error_reply(&msg)).wait(),
                        };
                    }
                    if idle {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            })
            .map_err(|e| e.to_string())?
    };

    // Command thread: nothing here waits on bulk data.
    let commander = {
        let session = session.clone();
        let stop = stop.clone();
        let prefix = prefix.clone();
        let gains = gains.clone();
        let mut requests = requests;
        std::thread::Builder::new()
            .name("phri-commands".into())
            .spawn(move || {
                let keys = ["cmd/gains", "cmd/model", "cmd/cycle", "cmd/teach", "cmd/virtual_force"];
                let queryables: Vec<_> = keys.iter().filter_map(|k| session.declare_queryable(format!("{prefix}/{k}")).wait().ok()).collect();
                // Alive only once it can answer: whoever sees the token may ask at once.
                let _token = session.liveliness().declare_token(format!("{prefix}/alive")).wait();
                let mut next_id = 1u64;
                let mut send = |command: BridgeCommand| -> Result<(), String> {
                    let id = next_id;
                    next_id += 1;
                    let request = Request::new(id, command);
                    // The loop answers every request it pops, applied or expired, within a
                    // period; past the deadline and a margin the loop itself is stuck, and
                    // the request, if it is ever popped, expires there unapplied.
                    let end = request.deadline + Duration::from_millis(200);
                    requests.push(request).map_err(|_| "the control loop is not taking commands".to_string())?;
                    while Instant::now() < end {
                        if let Ok(r) = replies.pop()
                            && r.id == id
                        {
                            return r.result.map_err(|e| e.to_string());
                        }
                        std::thread::sleep(Duration::from_micros(200));
                    }
                    Err(format!("the control loop did not answer within {} ms: nothing was applied", (COMMAND_DEADLINE + Duration::from_millis(200)).as_millis()))
                };
                while !stop.load(Ordering::Acquire) {
                    let mut idle = true;
                    for q in &queryables {
                        while let Ok(Some(query)) = q.try_recv() {
                            idle = false;
                            let key = query.key_expr().as_str().to_string();
                            let suffix = key.strip_prefix(&format!("{prefix}/")).unwrap_or(&key).to_string();
                            let payload = query.payload().map(|p| p.to_bytes().to_vec()).unwrap_or_default();
                            let text = String::from_utf8_lossy(&payload).to_string();
                            let result: Result<String, String> = match suffix.as_str() {
                                "cmd/gains" if text.trim().is_empty() => {
                                    serde_json::to_string(&*gains.lock().unwrap_or_else(|e| e.into_inner())).map_err(|e| e.to_string())
                                }
                                "cmd/gains" => match serde_json::from_str::<ControllerParams>(&text) {
                                    Err(e) => Err(format!("gains: {e}")),
                                    Ok(p) => match p.validate() {
                                        Err(e) => Err(format!("gains: {e}")),
                                        Ok(()) => send(BridgeCommand::SetGains(Box::new(p))).map(|()| {
                                            *gains.lock().unwrap_or_else(|e| e.into_inner()) = p;
                                            serde_json::to_string(&p).unwrap_or_default()
                                        }),
                                    },
                                },
                                "cmd/model" => match DmpModel::from_json(&text) {
                                    Err(e) => Err(e.to_string()),
                                    Ok(m) => send(BridgeCommand::LoadModel(Box::new(m))).map(|()| "{\"ok\":true}".into()),
                                },
                                "cmd/cycle" | "cmd/teach" => match serde_json::from_str::<Action>(&text) {
                                    Err(e) => Err(format!("{suffix}: {e}; expected {{\"action\": \"start\" | \"stop\" | \"reset\"}}")),
                                    Ok(a) => {
                                        let command = match (suffix.as_str(), a.action.as_str()) {
                                            ("cmd/cycle", "start") => Some(BridgeCommand::StartCycle),
                                            ("cmd/cycle", "stop") => Some(BridgeCommand::Stop),
                                            ("cmd/cycle", "reset") => Some(BridgeCommand::ResetFault),
                                            ("cmd/teach", "start") => Some(BridgeCommand::StartTeach),
                                            ("cmd/teach", "stop") => Some(BridgeCommand::StopTeach),
                                            _ => None,
                                        };
                                        match command {
                                            Some(c) => send(c).map(|()| "{\"ok\":true}".into()),
                                            None => Err(format!("{suffix}: unknown action `{}`", a.action)),
                                        }
                                    }
                                },
                                "cmd/virtual_force" => match (&virtual_force, serde_json::from_str::<ForceRequest>(&text)) {
                                    (None, _) => Err("virtual forces exist only with the simulator backend".into()),
                                    (_, Err(e)) => Err(format!("virtual_force: {e}; expected {{\"force\": [x, y, z]}}")),
                                    (Some(vf), Ok(f)) => {
                                        if f.force.iter().all(|c| c.is_finite() && c.abs() <= 200.0) {
                                            vf.set_for(f.force, Duration::from_millis(200));
                                            Ok("{\"ok\":true,\"expires_ms\":200}".into())
                                        } else {
                                            Err("virtual_force: each component finite and within 200 N".into())
                                        }
                                    }
                                },
                                _ => Err(format!("unknown key {key}")),
                            };
                            let _ = match result {
                                Ok(body) => query.reply(key.as_str(), body).wait(),
                                Err(msg) => query.reply_err(error_reply(&msg)).wait(),
                            };
                        }
                    }
                    if idle {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            })
            .map_err(|e| e.to_string())?
    };
    Ok((
        ZenohSide {
            stop,
            threads: vec![publisher, recorder, commander],
            session,
            prefix,
        },
        control,
    ))
}
