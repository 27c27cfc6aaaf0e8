//! The real `phri-bridge` process with the simulator, driven over a real Zenoh session:
//! liveliness, the state stream, every command queryable, recorded cycles, the virtual
//! force, and a controlled stop on SIGTERM. And the router gone for 5 s: the loop goes on at
//! its period and the bridge publishes again once the router is back.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use control::{TrainOptions, train};
use serde_json::Value;
use sim::scenario::reference_demonstration;
use zenoh::Wait;

struct Bridge {
    child: Child,
    robot: String,
    port: u16,
    _dir: tempfile::TempDir,
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn start_bridge() -> Bridge {
    let port = free_port();
    let robot = format!("t{}", std::process::id());
    start_bridge_with(
        &robot,
        port,
        &format!("connect = []\nlisten = [\"tcp/127.0.0.1:{port}\"]"),
    )
}

fn start_bridge_with(robot: &str, port: u16, endpoints: &str) -> Bridge {
    let dir = tempfile::tempdir().unwrap();
    let robot = robot.to_string();
    // Listening for the test's sessions, a peer; connecting to a router, the default mode
    // (a client).
    let mode = if endpoints.contains("connect = []") {
        "mode = \"peer\"\n"
    } else {
        ""
    };
    let config = format!(
        "robot = \"{robot}\"\nbackend = \"sim\"\n[sim]\nfriction = 0.0\n[realtime]\npriority = 0\nlock_memory = false\n[zenoh]\n{mode}{endpoints}\n"
    );
    let path = dir.path().join("bridge.toml");
    std::fs::write(&path, config).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_phri-bridge"))
        .args(["--config", path.to_str().unwrap()])
        // Its recordings directory (recordings/<robot>) in the test's own.
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    Bridge {
        child,
        robot,
        port,
        _dir: dir,
    }
}

fn client(port: u16) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        match zenoh::open(c.clone()).wait() {
            Ok(s) => return s,
            Err(e) if Instant::now() > end => panic!("cannot reach the bridge: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

/// One query; Ok(body) or Err(error body).
fn query(s: &zenoh::Session, key: &str, payload: &str) -> Result<Value, String> {
    let mut get = s.get(key).timeout(Duration::from_secs(5));
    if !payload.is_empty() {
        get = get.payload(payload.to_string());
    }
    let replies = get.wait().unwrap();
    let Some(reply) = replies.recv_timeout(Duration::from_secs(6)).ok().flatten() else {
        return Err(format!("no reply to {key}"));
    };
    match reply.result() {
        Ok(sample) => Ok(serde_json::from_slice(&sample.payload().to_bytes()).unwrap()),
        Err(err) => Err(String::from_utf8_lossy(&err.payload().to_bytes()).to_string()),
    }
}

#[test]
fn the_bridge_over_zenoh() {
    let bridge = start_bridge();
    let s = client(bridge.port);
    let prefix = format!("phri/{}", bridge.robot);

    // Liveliness.
    let end = Instant::now() + Duration::from_secs(10);
    let alive = loop {
        let replies = s
            .liveliness()
            .get(format!("{prefix}/alive"))
            .timeout(Duration::from_secs(1))
            .wait()
            .unwrap();
        if replies
            .recv_timeout(Duration::from_secs(2))
            .ok()
            .flatten()
            .is_some()
        {
            break true;
        }
        if Instant::now() > end {
            break false;
        }
    };
    assert!(alive, "liveliness token");

    // The state stream: consecutive seq, every period. A ring, not the default FIFO: a full
    // FIFO blocks the session's receive path, and with it every query's reply, while this
    // test waits on a query instead of draining the stream.
    let state = s
        .declare_subscriber(format!("{prefix}/state"))
        .with(zenoh::handlers::RingChannel::new(4096))
        .wait()
        .unwrap();
    let events = s
        .declare_subscriber(format!("{prefix}/events"))
        .wait()
        .unwrap();
    // A second's worth of state, each with every field, in order (30 s allowed: a figure of
    // the rate would be this host's, not the bridge's).
    let mut seqs = Vec::new();
    let end = Instant::now() + Duration::from_secs(30);
    while seqs.len() <= 1000 && Instant::now() < end {
        if let Ok(Some(sample)) = state.recv_timeout(Duration::from_millis(100)) {
            let v: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
            seqs.push(v["seq"].as_u64().unwrap());
            for field in [
                "t", "mode", "cycle", "x", "tau", "xi", "k", "beta", "tank", "p", "p_d", "v_d",
                "v", "f_ext", "err",
            ] {
                assert!(v.get(field).is_some(), "state lacks {field}: {v}");
            }
        }
    }
    assert!(seqs.len() > 1000, "{} samples in 30 s", seqs.len());
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "in order");

    // Gains: read, set, refuse.
    let gains = query(&s, &format!("{prefix}/cmd/gains"), "").unwrap();
    assert_eq!(gains["stiffness"]["k_max"], 2000.0);
    let mut changed = gains.clone();
    changed["stiffness"]["k_max"] = 1800.0.into();
    let effective = query(&s, &format!("{prefix}/cmd/gains"), &changed.to_string()).unwrap();
    assert_eq!(effective["stiffness"]["k_max"], 1800.0);
    let mut bad = gains.clone();
    bad["stiffness"]["k_max"] = (-1.0).into();
    let err = query(&s, &format!("{prefix}/cmd/gains"), &bad.to_string()).unwrap_err();
    assert!(err.contains("stiffness.k_max"), "{err}");
    let err = query(
        &s,
        &format!("{prefix}/cmd/gains"),
        "{\"stiffness\": {\"k_maxx\": 1}}",
    )
    .unwrap_err();
    assert!(err.contains("k_maxx"), "{err}");
    query(&s, &format!("{prefix}/cmd/gains"), &gains.to_string()).unwrap();

    // A cycle needs a model; bad models and actions are refused.
    let err = query(&s, &format!("{prefix}/cmd/cycle"), "{\"action\":\"start\"}").unwrap_err();
    assert!(err.contains("no model"), "{err}");
    let err = query(
        &s,
        &format!("{prefix}/cmd/model"),
        "{\"schema_version\": 1}",
    )
    .unwrap_err();
    assert!(err.contains("missing field"), "{err}");
    let err = query(&s, &format!("{prefix}/cmd/cycle"), "{\"action\":\"dance\"}").unwrap_err();
    assert!(err.contains("unknown action"), "{err}");
    let model = train(&reference_demonstration(5.0), &TrainOptions::default()).unwrap();
    query(&s, &format!("{prefix}/cmd/model"), &model.to_json()).unwrap();
    query(&s, &format!("{prefix}/cmd/cycle"), "{\"action\":\"start\"}").unwrap();

    // The cycle finishes; its trajectory is offered.
    let end = Instant::now() + Duration::from_secs(30);
    let mut finished = false;
    while Instant::now() < end && !finished {
        // Keep the state subscriber drained: a full FIFO would stall the session.
        while state.try_recv().ok().flatten().is_some() {}
        if let Ok(Some(e)) = events.recv_timeout(Duration::from_millis(200)) {
            let v: Value = serde_json::from_slice(&e.payload().to_bytes()).unwrap();
            finished |= v["event"] == "recording_ready" && v["kind"] == "cycle";
        }
    }
    assert!(finished, "the cycle finished and its recording is ready");
    let rec = query(&s, &format!("{prefix}/cycles/1"), "").unwrap();
    assert_eq!(rec["complete"], true);
    assert!(rec["samples"].as_array().unwrap().len() > 4900);
    assert!(query(&s, &format!("{prefix}/cycles/99"), "").is_err());

    // A second cycle (after the move back to the start), pushed by the virtual force: the
    // stiffness falls.
    query(&s, &format!("{prefix}/cmd/cycle"), "{\"action\":\"start\"}").unwrap();
    let end = Instant::now() + Duration::from_secs(20);
    'wait: while Instant::now() < end {
        while let Ok(Some(sample)) = state.try_recv() {
            let v: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
            if v["mode"] == "running" {
                break 'wait;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // Pushed until the stiffness has fallen, however long the host takes; the verdict is
    // what the states show: the cycle running at full stiffness, then yielding.
    let mut k_min: f64 = f64::INFINITY;
    let mut k_running: f64 = 0.0;
    let mut modes = std::collections::BTreeSet::new();
    let end = Instant::now() + Duration::from_secs(30);
    let mut last_push = Instant::now() - Duration::from_secs(1);
    let mut left_running = false;
    while Instant::now() < end && k_min >= 400.0 && !left_running {
        if last_push.elapsed() > Duration::from_millis(50) {
            query(
                &s,
                &format!("{prefix}/cmd/virtual_force"),
                // A gentle push against the lift (leading the path would speed the DMP up past
                // the 0.25 m/s reference limit); the terminal speed F / D_d stays under 0.5 m/s.
                "{\"force\": [0.0, 0.0, -10.0]}",
            )
            .unwrap();
            last_push = Instant::now();
        }
        while let Ok(Some(sample)) = state.recv_timeout(Duration::from_millis(10)) {
            let v: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
            let mode = v["mode"].as_str().unwrap().to_string();
            if mode == "running" {
                let k = v["k"].as_f64().unwrap();
                k_running = k_running.max(k);
                k_min = k_min.min(k);
            } else if modes.contains("running") {
                left_running = true;
            }
            modes.insert(mode);
            if last_push.elapsed() > Duration::from_millis(50) {
                break;
            }
        }
    }
    assert!(
        k_running >= 1000.0 && k_min < 400.0,
        "k from {k_running} down to {k_min}; modes {modes:?}"
    );
    let err = query(
        &s,
        &format!("{prefix}/cmd/virtual_force"),
        "{\"force\": [0.0, 1e9, 0.0]}",
    )
    .unwrap_err();
    assert!(err.contains("200 N"), "{err}");
    query(&s, &format!("{prefix}/cmd/cycle"), "{\"action\":\"stop\"}").unwrap();

    // SIGTERM: a controlled stop and a clean exit.
    let mut bridge = bridge;
    // SAFETY: kill with a valid pid.
    unsafe { libc::kill(bridge.child.id() as i32, libc::SIGTERM) };
    let end = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(st) = bridge.child.try_wait().unwrap() {
            break st;
        }
        assert!(Instant::now() < end, "the bridge did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    let first_bridge = rec["bridge"].as_str().unwrap().to_string();
    let recorded = rec["samples"].as_array().unwrap().len();
    drop(state);
    drop(events);
    let _ = s.close().wait();

    // Nobody acknowledged the two cycles: a new process offers them, from disk, and numbers
    // on after them.
    let bridge = restart(bridge);
    let s = client(bridge.port);
    let index = wait_for_value(|| query(&s, &format!("{prefix}/cycles/index"), "").ok());
    let kept: Vec<(String, u64, bool)> = index["cycles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["bridge"].as_str().unwrap().to_string(),
                e["cycle"].as_u64().unwrap(),
                e["acknowledged"].as_bool().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        kept.iter().map(|k| k.1).collect::<Vec<_>>(),
        [1, 2],
        "both cycles survived the restart: {index}"
    );
    assert!(kept.iter().all(|k| k.0 == first_bridge && !k.2), "{kept:?}");
    assert_ne!(
        index["bridge"].as_str().unwrap(),
        first_bridge,
        "a new process"
    );
    let again = query(&s, &format!("{prefix}/cycles/1"), "").unwrap();
    assert_eq!(
        again["samples"].as_array().unwrap().len(),
        recorded,
        "read back whole"
    );
    let dir = bridge._dir.path().join("recordings").join(&bridge.robot);
    assert!(dir.join("1.json").exists());
    let ack = format!("{{\"bridge\": \"{first_bridge}\", \"cycle\": 1}}");
    query(&s, &format!("{prefix}/cmd/acknowledge"), &ack).unwrap();
    assert!(!dir.join("1.json").exists(), "acknowledged: deleted");
    assert!(dir.join("2.json").exists(), "not acknowledged: kept");
    let err = query(
        &s,
        &format!("{prefix}/cmd/acknowledge"),
        "{\"bridge\": \"nobody\", \"cycle\": 1}",
    )
    .unwrap_err();
    assert!(
        err.contains("no recording of cycle 1 by bridge nobody"),
        "{err}"
    );
    let err = query(
        &s,
        &format!("{prefix}/cmd/acknowledge"),
        "{\"cycle\": \"one\"}",
    )
    .unwrap_err();
    assert!(err.contains("cmd/acknowledge"), "{err}");
    assert!(
        dir.join("2.json").exists(),
        "a bad acknowledgement deletes nothing"
    );
    // The next recording is number 3, not 1 again.
    let events = s
        .declare_subscriber(format!("{prefix}/events"))
        .wait()
        .unwrap();
    wait_for_value(|| query(&s, &format!("{prefix}/cmd/teach"), "{\"action\":\"start\"}").ok());
    std::thread::sleep(Duration::from_millis(200));
    query(&s, &format!("{prefix}/cmd/teach"), "{\"action\":\"stop\"}").unwrap();
    let end = Instant::now() + Duration::from_secs(10);
    let mut numbered = None;
    while Instant::now() < end && numbered.is_none() {
        if let Ok(Some(e)) = events.recv_timeout(Duration::from_millis(200)) {
            let v: Value = serde_json::from_slice(&e.payload().to_bytes()).unwrap();
            if v["event"] == "recording_ready" {
                numbered = v["cycle"].as_u64();
            }
        }
    }
    assert_eq!(
        numbered,
        Some(3),
        "numbering continues after what the disk held"
    );
    drop(events);
    let _ = s.close().wait();
}

/// The bridge started again on the same configuration and directory.
fn restart(mut old: Bridge) -> Bridge {
    let _ = old.child.kill();
    let _ = old.child.wait();
    let dir = std::mem::replace(&mut old._dir, tempfile::tempdir().unwrap());
    let child = Command::new(env!("CARGO_BIN_EXE_phri-bridge"))
        .args(["--config", dir.path().join("bridge.toml").to_str().unwrap()])
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    Bridge {
        child,
        robot: old.robot.clone(),
        port: old.port,
        _dir: dir,
    }
}

/// `f()`'s first `Some` within 20 s (a process that just started is still declaring).
fn wait_for_value<T>(mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < end, "timed out");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A Zenoh router in this process, as the server or zenohd would run it.
fn router(port: u16) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"router\"").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("scouting/gossip/enabled", "false").unwrap();
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        match zenoh::open(c.clone()).wait() {
            Ok(s) => return s,
            // The port may still be held by the previous router's closing socket.
            Err(e) if Instant::now() > end => panic!("router on {port}: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

type Latest<T> = std::sync::Arc<std::sync::Mutex<Option<T>>>;

/// The newest `seq` of `state` and the newest health report seen through `router`.
fn watch(
    router: &zenoh::Session,
    robot: &str,
) -> (Latest<(u64, Instant)>, Latest<Value>, impl Sized) {
    let state = std::sync::Arc::new(std::sync::Mutex::new(None));
    let health = std::sync::Arc::new(std::sync::Mutex::new(None));
    let (s, h) = (state.clone(), health.clone());
    let sub_state = router
        .declare_subscriber(format!("phri/{robot}/state"))
        .callback(move |sample| {
            if let Ok(v) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) {
                *s.lock().unwrap() = Some((v["seq"].as_u64().unwrap(), Instant::now()));
            }
        })
        .wait()
        .unwrap();
    let sub_health = router
        .declare_subscriber(format!("phri/{robot}/health"))
        .callback(move |sample| {
            if let Ok(v) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) {
                *h.lock().unwrap() = Some(v);
            }
        })
        .wait()
        .unwrap();
    (state, health, (sub_state, sub_health))
}

fn wait_until(limit: Duration, mut done: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        if done() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn the_router_gone_for_5_s_costs_no_period_and_publishing_resumes() {
    // Behaviour, not timing: a cycle started just before the router dies runs on
    // while nobody listens, its recording is complete (every period, consecutive), the
    // period counter goes on, and publishing resumes by itself. How many deadlines the
    // machine missed meanwhile is a figure (printed here, measured by the loop_latency
    // benchmark), not a pass mark: a shared VM misses some whatever the network does.
    let port = free_port();
    let robot = format!("r{}", std::process::id());
    let first = router(port);
    let _bridge = start_bridge_with(
        &robot,
        port,
        &format!("connect = [\"tcp/127.0.0.1:{port}\"]\nlisten = []"),
    );
    let (state, health, subs) = watch(&first, &robot);
    assert!(
        wait_until(Duration::from_secs(30), || health.lock().unwrap().is_some()
            && state.lock().unwrap().is_some()),
        "the bridge publishes through the router"
    );
    let prefix = format!("phri/{robot}");
    // A 4 s movement (peak 0.15 m/s, well inside the reference speed limit) from the pose
    // the bridge holds.
    let model = train(&reference_demonstration(4.0), &TrainOptions::default()).unwrap();
    query(&first, &format!("{prefix}/cmd/model"), &model.to_json()).unwrap();
    query(
        &first,
        &format!("{prefix}/cmd/cycle"),
        "{\"action\":\"start\"}",
    )
    .unwrap();
    let (seq_before, _) = state.lock().unwrap().unwrap();
    let missed_before = health.lock().unwrap().as_ref().unwrap()["missed_deadlines"]
        .as_u64()
        .unwrap();
    drop(subs);
    first.close().wait().unwrap();
    // The outage itself: 5 s with no router (the scenario, not a wait for something).
    std::thread::sleep(Duration::from_secs(5));

    let second = router(port);
    let (state, health, _subs) = watch(&second, &robot);
    // The bridge reconnects by itself (zenoh retries a configured endpoint every 1-4 s).
    assert!(
        wait_until(Duration::from_secs(30), || health.lock().unwrap().is_some()
            && state.lock().unwrap().is_some()),
        "publishing resumes after the router is back"
    );
    let (seq_after, _) = state.lock().unwrap().unwrap();
    assert!(
        seq_after > seq_before,
        "the period counter went on: {seq_before} -> {seq_after}"
    );
    // The cycle ran to its end during the outage (wait for it, in case the machine was
    // slow), and nothing of it was lost.
    let mut index = Value::Null;
    assert!(
        wait_until(Duration::from_secs(30), || {
            index = query(&second, &format!("{prefix}/cycles/index"), "").unwrap_or(Value::Null);
            index["cycles"].as_array().is_some_and(|a| !a.is_empty())
        }),
        "the cycle's recording is offered after the outage: {index}"
    );
    let rec = query(&second, &format!("{prefix}/cycles/1"), "").unwrap();
    assert_eq!(rec["complete"], true, "{}", rec["complete"]);
    let seqs: Vec<u64> = rec["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["seq"].as_u64().unwrap())
        .collect();
    assert!(
        seqs.len() > 1900,
        "{} samples for a 2 s movement",
        seqs.len()
    );
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "every period of the cycle is in its recording"
    );
    assert!(
        seqs[0] >= seq_before.saturating_sub(1000),
        "the recording is the cycle started before the outage"
    );
    let report = health.lock().unwrap().clone().unwrap();
    let missed = report["missed_deadlines"].as_u64().unwrap();
    eprintln!(
        "deadlines missed across the outage (a figure, not asserted): {}",
        missed - missed_before
    );
    second.close().wait().unwrap();
}

/// The bridge's stderr lines, read on a thread, until one contains `what` (within 30 s).
fn stderr_until(bridge: &mut Bridge, what: &str) -> Vec<String> {
    use std::io::BufRead;
    let stderr = bridge.child.stderr.take().expect("stderr piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let end = Instant::now() + Duration::from_secs(30);
    let mut lines = Vec::new();
    while Instant::now() < end {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(100)) {
            let found = line.contains(what);
            lines.push(line);
            if found {
                return lines;
            }
        }
    }
    panic!("the bridge never said {what:?}: {lines:?}");
}

#[test]
fn a_bridge_started_before_its_router_waits_for_it_then_publishes() {
    // The robot PC often boots before the router's machine: the bridge, a client by
    // default, must not exit (Zenoh's client gives up at once), it waits and says so.
    let port = free_port();
    let robot = format!("w{}", std::process::id());
    let mut bridge = start_bridge_with(
        &robot,
        port,
        &format!("connect = [\"tcp/127.0.0.1:{port}\"]\nlisten = []"),
    );
    stderr_until(&mut bridge, "waiting for the Zenoh router");
    assert!(
        bridge.child.try_wait().unwrap().is_none(),
        "the bridge is still running"
    );
    let r = router(port);
    let (state, health, _subs) = watch(&r, &robot);
    assert!(
        wait_until(Duration::from_secs(30), || health.lock().unwrap().is_some()
            && state.lock().unwrap().is_some()),
        "the bridge publishes once its router is there"
    );
    // And it is a client: its router forwards it to a peer that only connects to the
    // router (Zenoh's default mode, gossip off), which a peer bridge would not reach.
    let mut c = zenoh::Config::default();
    c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("scouting/gossip/enabled", "false").unwrap();
    let peer = zenoh::open(c).wait().unwrap();
    let (peer_state, _, _peer_subs) = watch(&peer, &robot);
    assert!(
        wait_until(Duration::from_secs(30), || peer_state
            .lock()
            .unwrap()
            .is_some()),
        "a peer of the router receives the bridge's state"
    );
    let gains = wait_for_value(|| query(&peer, &format!("phri/{robot}/cmd/gains"), "").ok());
    assert!(gains["stiffness"].is_object(), "{gains}");
    let _ = peer.close().wait();
    let _ = r.close().wait();
}

#[test]
fn a_bridge_waiting_for_its_router_stops_on_sigterm() {
    let port = free_port();
    let mut bridge = start_bridge_with(
        &format!("s{}", std::process::id()),
        port,
        &format!("connect = [\"tcp/127.0.0.1:{port}\"]\nlisten = []"),
    );
    stderr_until(&mut bridge, "waiting for the Zenoh router");
    // SAFETY: signalling our own child.
    unsafe { libc::kill(bridge.child.id() as i32, libc::SIGTERM) };
    let end = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = bridge.child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < end, "the bridge did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "a controlled stop exits 0: {status}");
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

/// A remote operator on `teleop`, the stock way: a plain publisher. 20 N along +x at up to
/// 1 kHz for 1 s while idle jogs the arm along +x; after the last sample the deadman
/// (100 ms, then a 50 ms ramp) stops it. Over-cap, stale and malformed samples after.
#[test]
fn an_operator_over_zenoh_jogs_the_idle_arm_and_the_deadman_stops_it() {
    let bridge = start_bridge();
    let s = client(bridge.port);
    let prefix = format!("phri/{}", bridge.robot);
    let state = s
        .declare_subscriber(format!("{prefix}/state"))
        .with(zenoh::handlers::RingChannel::new(16384))
        .wait()
        .unwrap();
    let health = s
        .declare_subscriber(format!("{prefix}/health"))
        .with(zenoh::handlers::RingChannel::new(64))
        .wait()
        .unwrap();
    let next = |timeout: Duration| -> Option<Value> {
        let sample = state.recv_timeout(timeout).ok().flatten()?;
        Some(serde_json::from_slice(&sample.payload().to_bytes()).unwrap())
    };
    let first = wait_for_value(|| next(Duration::from_millis(200)));
    assert_eq!(first["mode"], "idle");
    let teleop = s
        .declare_publisher(format!("{prefix}/teleop"))
        .wait()
        .unwrap();
    // Wait until the bridge's subscriber sees ours: a first sample arrives (counted).
    let mut seq = 0u64;
    let mut send = |force: [f64; 3], stamp_ns: u64| {
        seq += 1;
        let body = format!(
            "{{\"seq\":{seq},\"stamp_ns\":{stamp_ns},\"force\":[{},{},{}]}}",
            force[0], force[1], force[2]
        );
        teleop.put(body).wait().unwrap();
    };
    let received = |h: &Value| h["teleop_received"].as_u64().unwrap_or(0);
    wait_for_value(|| {
        send([0.0; 3], now_ns());
        let sample = health
            .recv_timeout(Duration::from_millis(1100))
            .ok()
            .flatten()?;
        let h: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
        (received(&h) > 0).then_some(())
    });
    while state.try_recv().ok().flatten().is_some() {}

    let start = Instant::now();
    let mut last_sent = 0;
    while start.elapsed() < Duration::from_secs(1) {
        last_sent = now_ns();
        send([20.0, 0.0, 0.0], last_sent);
        std::thread::sleep(Duration::from_millis(1));
    }
    // The state until the jog has ended and 200 more periods have passed, however long this
    // host takes to deliver them.
    let mut samples = Vec::new();
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        while let Ok(Some(sample)) = state.try_recv() {
            samples.push(serde_json::from_slice::<Value>(&sample.payload().to_bytes()).unwrap());
        }
        let last_push = samples.iter().rposition(|v| vec3(&v["f_op"])[0] > 0.0);
        if last_push.is_some_and(|i| samples.len() - i > 200) {
            break;
        }
        assert!(
            Instant::now() < end,
            "no end of the jog in 30 s ({} states, the last pushed at {last_push:?})",
            samples.len()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let pushing: Vec<&Value> = samples
        .iter()
        .filter(|v| vec3(&v["f_op"])[0] > 0.0)
        .collect();
    let before = samples.iter().map(|v| vec3(&v["p"])[0]).next().unwrap();
    let after = vec3(&samples.last().unwrap()["p"]);
    let moved = after[0] - vec3(&first["p"])[0];
    // Along +x (how far depends on how steadily this host let the test send for its second:
    // a stalled sender meets the deadman sooner).
    assert!(
        moved > 0.01,
        "the arm moved {moved} m along +x (from {before})"
    );
    assert!(after[1].abs() < 1.0 && samples.iter().all(|v| v["mode"] == "idle"));
    // The deadman: the last period with the operator's force in force is at most 150 ms
    // (plus a period) after the last sample arrived (sent + its measured delay), or, if this
    // host stalled the bridge meanwhile, within the periods it caught up after the stall (the
    // longest gap between two states' stamps; the force then fades over at most 50 periods).
    let last = pushing.last().unwrap();
    let delay_ms = last["op_delay_ms"]
        .as_f64()
        .expect("the delay is published");
    assert!(
        delay_ms >= 0.0,
        "a sample arrived {delay_ms} ms before it was stamped"
    );
    let arrived = last_sent as f64 + delay_ms * 1e6;
    let ended = last["stamp_ns"].as_u64().unwrap() as f64;
    let stamps: Vec<f64> = samples
        .iter()
        .filter(|v| v["seq"].as_u64() <= last["seq"].as_u64())
        .map(|v| v["stamp_ns"].as_u64().unwrap() as f64)
        .filter(|&t| t >= arrived)
        .collect();
    let stalled = stamps
        .windows(2)
        .map(|w| w[1] - w[0] - 1e6)
        .fold(0.0, f64::max);
    assert!(
        ended - arrived <= 151e6 + stalled,
        "the operator's force lasted {} ms after the last sample ({} ms stalled)",
        (ended - arrived) / 1e6,
        stalled / 1e6
    );
    // From then on the set-point stands still.
    let stopped: Vec<&Value> = samples
        .iter()
        .filter(|v| v["seq"].as_u64() > last["seq"].as_u64())
        .collect();
    assert!(stopped.len() > 100, "{}", stopped.len());
    assert!(
        stopped
            .iter()
            .all(|v| v["p_d"] == stopped[0]["p_d"] && v["op_delay_ms"].is_null())
    );

    // Above the cap, 100 N: scaled to 40 N (reached after the 50 ms rise the bridge's rate
    // limit allows, and never passed). Stale (a second old) and malformed samples: dropped
    // and counted, the arm not moved by them.
    for _ in 0..50 {
        send([0.0, 0.0, 100.0], now_ns());
        std::thread::sleep(Duration::from_millis(1));
    }
    let capped = wait_for_value(|| {
        let v = next(Duration::from_millis(200))?;
        (vec3(&v["f_op"])[2] > 40.0 - 1e-9).then_some(v)
    });
    assert!(
        (vec3(&capped["f_op"])[2] - 40.0).abs() < 1e-9,
        "{}",
        capped["f_op"]
    );
    // The capped push ends with its deadman and fade: the state says when.
    wait_for_value(|| {
        let v = next(Duration::from_millis(200))?;
        (vec3(&v["f_op"]) == [0.0; 3]).then_some(())
    });
    for _ in 0..20 {
        send([30.0, 0.0, 0.0], now_ns() - 1_000_000_000);
        teleop
            .put("{\"seq\": 1, \"force\": [30, 0, 0]}")
            .wait()
            .unwrap();
        send([f64::MAX, 0.0, 0.0], now_ns());
    }
    let h = wait_for_value(|| {
        let sample = health
            .recv_timeout(Duration::from_millis(1100))
            .ok()
            .flatten()?;
        let h: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
        (h["teleop_stale"].as_u64() >= Some(20) && h["teleop_rejected"].as_u64() >= Some(40))
            .then_some(h)
    });
    // Each of the 20 stale samples counted (a fresh one that a stalled host delivered late
    // is stale too, so more may be: the count is at least, not exactly, 20); the refused
    // ones never reached the arm: no state since they were sent has an operator's force.
    println!(
        "teleop: {} stale, {} rejected",
        h["teleop_stale"], h["teleop_rejected"]
    );
    let mut since = 0;
    while let Ok(Some(sample)) = state.try_recv() {
        let v: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
        assert_eq!(
            vec3(&v["f_op"]),
            [0.0; 3],
            "nothing refused reached the arm"
        );
        since += 1;
    }
    let v = wait_for_value(|| next(Duration::from_millis(200)));
    assert_eq!(
        vec3(&v["f_op"]),
        [0.0; 3],
        "nothing refused reached the arm ({since} states checked before this one)"
    );
}

/// The smallest stiffness `k` among recorded samples.
fn k_min<'a>(samples: impl IntoIterator<Item = &'a Value>) -> f64 {
    samples
        .into_iter()
        .map(|v| v["k"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min)
}

/// Loads a model of the 5 s reference demonstration and starts a cycle over `s`; returns the
/// subscriber to the robot's events once the cycle has started.
fn start_a_5_s_cycle(
    s: &zenoh::Session,
    prefix: &str,
) -> zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>> {
    start_a_cycle(s, prefix, 5.0)
}

/// Loads a model of a reference demonstration of `seconds` and starts a cycle over `s`;
/// returns the subscriber to the robot's events once the cycle has started.
fn start_a_cycle(
    s: &zenoh::Session,
    prefix: &str,
    seconds: f64,
) -> zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>> {
    let events = s
        .declare_subscriber(format!("{prefix}/events"))
        .wait()
        .unwrap();
    let model = train(&reference_demonstration(seconds), &TrainOptions::default()).unwrap();
    wait_for_value(|| query(s, &format!("{prefix}/cmd/model"), &model.to_json()).ok());
    query(s, &format!("{prefix}/cmd/cycle"), "{\"action\":\"start\"}").unwrap();
    let mut started = false;
    let end = Instant::now() + Duration::from_secs(20);
    while !started && Instant::now() < end {
        if let Ok(Some(e)) = events.recv_timeout(Duration::from_millis(100)) {
            let v: Value = serde_json::from_slice(&e.payload().to_bytes()).unwrap();
            started = v["event"] == "cycle_started";
        }
    }
    assert!(started, "the cycle started");
    events
}

/// Waits for the cycle's recording to be announced on `events`; returns its samples.
fn the_cycles_recording(
    s: &zenoh::Session,
    prefix: &str,
    events: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
) -> Vec<Value> {
    let mut ready = false;
    let end = Instant::now() + Duration::from_secs(60);
    while !ready && Instant::now() < end {
        if let Ok(Some(e)) = events.recv_timeout(Duration::from_millis(200)) {
            let v: Value = serde_json::from_slice(&e.payload().to_bytes()).unwrap();
            ready = v["event"] == "recording_ready" && v["kind"] == "cycle";
        }
    }
    assert!(ready, "the cycle's recording");
    let rec = query(s, &format!("{prefix}/cycles/latest"), "").unwrap();
    rec["samples"].as_array().unwrap().clone()
}

/// During a cycle an operator 100 ms late (with up to 20 ms of jitter) pushes as a second
/// human: k falls, the operator tank stays in [0, budget], and its books balance. The books
/// are recomputed from the cycle's lossless recording alone: between two samples the tank
/// gains `eta e_dot^T D_d e_dot dt` and pays `f_op^T (e(k+1) - e(k))` (docs/control.md).
#[test]
fn a_late_operator_during_a_cycle_keeps_the_books_of_its_tank() {
    let bridge = start_bridge();
    let s = client(bridge.port);
    let prefix = format!("phri/{}", bridge.robot);
    let events = start_a_5_s_cycle(&s, &prefix);
    // 2 s of a push along +z, as sent 100-120 ms earlier.
    let teleop = s
        .declare_publisher(format!("{prefix}/teleop"))
        .wait()
        .unwrap();
    let start = Instant::now();
    let mut seq = 0u64;
    while start.elapsed() < Duration::from_secs(2) {
        seq += 1;
        let late = 0.1 + 0.02 * (0.5 + 0.5 * (37.0 * start.elapsed().as_secs_f64()).sin());
        let t = start.elapsed().as_secs_f64() - late;
        let f = if t > 0.0 {
            15.0 * (std::f64::consts::PI * t / 2.0).sin().powi(2)
        } else {
            0.0
        };
        let stamp = now_ns() - (late * 1e9) as u64;
        teleop
            .put(format!(
                "{{\"seq\":{seq},\"stamp_ns\":{stamp},\"force\":[0,0,{f}]}}"
            ))
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let rec = the_cycles_recording(&s, &prefix, &events);
    let samples: Vec<&Value> = rec.iter().filter(|v| v["mode"] == "running").collect();
    let get = |v: &Value, k: &str| control::Vec3::from(vec3(&v[k]));
    let pushed: Vec<&&Value> = samples.iter().filter(|v| get(v, "f_op").z > 1.0).collect();
    assert!(pushed.len() > 500, "{} periods pushed", pushed.len());
    // Every period a force acts names the delay of its sample: never less than the 100 ms it
    // was stamped before being sent; a stall of this host adds to some, not to the median.
    let mut delays: Vec<f64> = pushed
        .iter()
        .map(|v| {
            v["op_delay_ms"]
                .as_f64()
                .expect("a pushed period names its delay")
        })
        .collect();
    delays.sort_by(f64::total_cmp);
    // Behaviour, not latency: every delay is at least what the sample was stamped before it
    // was sent. How much the transport and this host added is a figure.
    assert!(delays[0] >= 99.9, "a delay of {} ms measured", delays[0]);
    println!(
        "operator delays: min {:.1} ms, median {:.1} ms, max {:.1} ms",
        delays[0],
        delays[delays.len() / 2],
        delays[delays.len() - 1]
    );
    let k_before = samples.first().unwrap()["k"].as_f64().unwrap();
    let k_min = k_min(samples.iter().copied());
    assert!(
        k_min < 0.5 * k_before,
        "k {k_min} from {k_before}: the robot yields to the operator"
    );
    // The books: gap-free (a recording is lossless), away from the tank's bounds.
    let params = control::ControllerParams::default();
    let d_d = params.impedance.d_d;
    let eta = control::refill_share(&d_d, params.impedance.k_c + params.stiffness.k_max, 1e-3);
    let budget = control::TeleopParams::default().budget;
    let (mut booked, mut moved, mut spent) = (0.0, 0.0, 0.0);
    for w in samples.windows(3) {
        let (a, b, c) = (w[0], w[1], w[2]);
        assert_eq!(b["seq"].as_u64().unwrap(), a["seq"].as_u64().unwrap() + 1);
        let tank = b["op_tank"].as_f64().unwrap();
        assert!((0.0..=budget).contains(&tank), "{tank}");
        if tank >= budget - 1e-9 || c["op_tank"].as_f64().unwrap() >= budget - 1e-9 || tank <= 0.0 {
            continue;
        }
        // From b to c: the refill of c's period, the work of the force held over b's.
        let e = |v: &Value| get(v, "p") - get(v, "p_d");
        let e_dot = get(c, "v") - get(b, "v_d");
        let dt = c["t"].as_f64().unwrap() - b["t"].as_f64().unwrap();
        let refill: f64 = (0..3).map(|i| d_d[i] * e_dot[i] * e_dot[i]).sum::<f64>() * eta * dt;
        let work = get(b, "f_op").dot(&(e(c) - e(b)));
        booked += c["op_tank"].as_f64().unwrap() - tank;
        moved += refill - work;
        spent += work.abs();
    }
    assert!(spent > 0.05, "the operator did {spent} J of work");
    assert!(
        (booked - moved).abs() < 1e-3 + 0.02 * spent,
        "the tank moved {booked} J, its books say {moved} J ({spent} J of work)"
    );
}

/// Shared control, with both partners at once: during a cycle the person at the simulated
/// robot pushes along -z (`cmd/virtual_force`, a force on the simulated arm, sensed as a
/// person's is) while a remote operator pushes along +y (`teleop`). Both enter the force the
/// stiffness and duration laws see, the robot yields (k falls), and the executed path leaves
/// the reference in both directions: the next cycle's demonstration carries both.
#[test]
fn a_person_and_a_remote_operator_share_a_cycle() {
    let bridge = start_bridge();
    let s = client(bridge.port);
    let prefix = format!("phri/{}", bridge.robot);
    let state = s
        .declare_subscriber(format!("{prefix}/state"))
        .with(zenoh::handlers::RingChannel::new(16384))
        .wait()
        .unwrap();
    // A 10 s movement: room for the pushes however the host schedules this thread.
    let events = start_a_cycle(&s, &prefix, 10.0);
    let teleop = s
        .declare_publisher(format!("{prefix}/teleop"))
        .wait()
        .unwrap();
    // Gentle pushes: a yielded arm has only D_d = 25 N s/m left resisting, and the speed limit
    // is 0.5 m/s (the operator's force fades from 0.15 m/s on, the person's does not).
    let (person, operator) = ([0.0, 0.0, -8.0], [0.0, 10.0, 0.0]);
    let mut last_push: Option<Instant> = None;
    let mut seq = 0u64;
    // Both push until the bridge's state shows 1200 periods with both forces in the cycle
    // (the robot's periods, counted as they arrive; the recording is the lossless record).
    let both_in_state = |v: &Value| {
        v["mode"] == "running" && vec3(&v["f_op"])[1] > 1.0 && vec3(&v["f_ext"])[2] < -4.0
    };
    let (mut counted, mut left_running) = (0usize, false);
    let end = Instant::now() + Duration::from_secs(60);
    while counted < 1200 && !left_running {
        assert!(
            Instant::now() < end,
            "{counted} periods with both pushing in 60 s"
        );
        while let Ok(Some(sample)) = state.try_recv() {
            let v: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
            counted += usize::from(both_in_state(&v));
            left_running |= counted > 0 && v["mode"] != "running";
        }
        if last_push.is_none_or(|t| t.elapsed() > Duration::from_millis(50)) {
            let body = format!("{{\"force\": {person:?}}}");
            query(&s, &format!("{prefix}/cmd/virtual_force"), &body).unwrap();
            last_push = Some(Instant::now());
        }
        seq += 1;
        let stamp = now_ns();
        let body = format!("{{\"seq\":{seq},\"stamp_ns\":{stamp},\"force\":{operator:?}}}");
        teleop.put(body).wait().unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    query(
        &s,
        &format!("{prefix}/cmd/virtual_force"),
        "{\"force\": [0, 0, 0]}",
    )
    .unwrap();
    let rec = the_cycles_recording(&s, &prefix, &events);
    let samples: Vec<&Value> = rec.iter().filter(|v| v["mode"] == "running").collect();
    let get = |v: &Value, k: &str| control::Vec3::from(vec3(&v[k]));
    // Where both push, after the laws' 5 Hz conditioning has settled (0.2 s of each).
    let both: Vec<&&Value> = samples
        .iter()
        .filter(|v| get(v, "f_op").y > 1.0 && get(v, "f_ext").z < -4.0)
        .collect();
    assert!(both.len() > 800, "{} periods with both pushing", both.len());
    let settled = &both[200..both.len() - 50];
    let mean =
        |k: &str| settled.iter().map(|v| get(v, k)).sum::<control::Vec3>() / settled.len() as f64;
    let (sensed, applied, seen) = (mean("f_ext"), mean("f_op"), mean("f"));
    // The person: the simulator's sensed force is what was pushed plus the estimate's bias
    // (its noise averages out).
    let bias = control::Vec3::from(sim::ArmParams::default().force_bias);
    assert!(
        (sensed - bias - control::Vec3::from(person)).norm() < 1.0,
        "the person's push sensed as {sensed:?} (bias {bias:?})"
    );
    // The operator: along +y, at most what was sent (the bridge fades it with the arm's
    // speed and meters it with its tank).
    assert!(
        applied.y > 3.0
            && applied.y <= 10.0 + 1e-9
            && applied.x.abs() < 1e-9
            && applied.z.abs() < 1e-9,
        "the operator's force applied as {applied:?}"
    );
    // The laws see both: the conditioned force points along their sum, with a share of each.
    let sum = sensed + applied;
    let cos = seen.dot(&sum) / (seen.norm() * sum.norm());
    assert!(
        cos > 0.95 && seen.y > 2.0 && seen.z < -2.0,
        "the laws saw {seen:?} for a person's {sensed:?} and an operator's {applied:?}"
    );
    let k_before = samples.first().unwrap()["k"].as_f64().unwrap();
    let k_min = k_min(settled.iter().map(|v| **v));
    assert!(
        k_min < 0.5 * k_before,
        "k {k_min} from {k_before}: the robot yields to both"
    );
    // The path leaves the reference towards each partner's push.
    let off = |i: usize| {
        settled
            .iter()
            .map(move |v| (get(v, "p") - get(v, "p_d"))[i])
    };
    let (y_max, z_min) = (
        off(1).fold(f64::MIN, f64::max),
        off(2).fold(f64::MAX, f64::min),
    );
    assert!(
        y_max > 0.005 && z_min < -0.005,
        "the path left its reference by {y_max} m along +y and {z_min} m along z"
    );
}

/// A stop never waits for storage (issue 30): with every write of a recording to disk made
/// 5 s slow (`recordings.inject_write_delay_ms`, as a saturated disk), a teach session's
/// recording is being written when an acknowledgement arrives, then a cycle is started and
/// stopped. The acknowledgement waits for the write on the recordings thread; the start and
/// the stop do not: the cycle's `cycle_aborted` comes before the teach session's
/// `recording_ready`. Before, the acknowledgement took the store's lock on the command thread
/// and every command behind it waited for the write.
#[test]
fn a_stop_is_applied_while_a_recording_is_written_and_an_acknowledgement_waits() {
    let port = free_port();
    let robot = format!("s{}", std::process::id());
    let bridge = start_bridge_with(
        &robot,
        port,
        &format!(
            "connect = []\nlisten = [\"tcp/127.0.0.1:{port}\"]\n[recordings]\ninject_write_delay_ms = 5000"
        ),
    );
    let s = client(bridge.port);
    let prefix = format!("phri/{robot}");
    let events = s
        .declare_subscriber(format!("{prefix}/events"))
        .wait()
        .unwrap();
    let model = train(&reference_demonstration(4.0), &TrainOptions::default()).unwrap();
    wait_for_value(|| query(&s, &format!("{prefix}/cmd/model"), &model.to_json()).ok());
    query(&s, &format!("{prefix}/cmd/teach"), "{\"action\":\"start\"}").unwrap();
    let mut seen = Vec::new();
    let next_event = |seen: &mut Vec<String>, limit: Duration| {
        if let Ok(Some(e)) = events.recv_timeout(limit) {
            let v: Value = serde_json::from_slice(&e.payload().to_bytes()).unwrap();
            seen.push(v["event"].as_str().unwrap_or("?").to_string());
        }
    };
    let end = Instant::now() + Duration::from_secs(30);
    while !seen.iter().any(|e| e == "teach_started") && Instant::now() < end {
        next_event(&mut seen, Duration::from_millis(100));
    }
    query(&s, &format!("{prefix}/cmd/teach"), "{\"action\":\"stop\"}").unwrap();
    // The teach session's recording is on its way to the slow disk. An acknowledgement (of
    // nothing the bridge keeps: it is answered all the same, after the write), sent before
    // the start on the same session and link, so it reaches the bridge first.
    let ack = s
        .get(format!("{prefix}/cmd/acknowledge"))
        .payload("{\"bridge\":\"nobody\",\"cycle\":1}")
        .timeout(Duration::from_secs(30))
        .wait()
        .unwrap();
    query(&s, &format!("{prefix}/cmd/cycle"), "{\"action\":\"start\"}").unwrap();
    query(&s, &format!("{prefix}/cmd/cycle"), "{\"action\":\"stop\"}").unwrap();
    let end = Instant::now() + Duration::from_secs(60);
    while !seen.iter().any(|e| e == "recording_ready") && Instant::now() < end {
        next_event(&mut seen, Duration::from_millis(100));
    }
    let at = |name: &str| seen.iter().position(|e| e == name);
    assert!(
        ack.recv_timeout(Duration::from_secs(31))
            .ok()
            .flatten()
            .is_some(),
        "the acknowledgement was answered"
    );
    let (aborted, ready) = (at("cycle_aborted"), at("recording_ready"));
    assert!(
        aborted.is_some() && ready.is_some() && aborted < ready,
        "the stop waited for the write: {seen:?}"
    );
}
