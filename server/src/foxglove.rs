//! The live Foxglove server: the Foxglove WebSocket protocol, served by the official SDK
//! (crate `foxglove`), on `foxglove.listen` (default `127.0.0.1:8765`). Every live robot gets
//! the topics of [`crate::scene`] under `/phri/<robot>/`, at `foxglove.rate_hz`, from the
//! latest state the server holds:
//!
//! - `state`: the contract's sample as the bridge sent it (JSON, `phri.State`);
//! - `pose/actual`, `pose/desired`: `foxglove.PoseInFrame`;
//! - `tf`: the arm's link frames, `foxglove.FrameTransforms`;
//! - `scene`: the arm's links (at once to a client that subscribes, and every second) and the
//!   human force arrow,
//!   `foxglove.SceneUpdate`;
//! - `path/actual`, `path/desired`: the current cycle's executed and desired paths so far,
//!   and `path/demonstrated`: the movement of the model the server last gave the robot
//!   (its rollout at 100 Hz), `foxglove.PosesInFrame`, twice a second.
//!
//! The URDF is an asset, `package://phri/urdf/lwr4plus.urdf`, for Foxglove's URDF layer. A
//! run's MCAP file carries the same topics (`record.rs`), so a recorded run replays as it
//! looked live. The server only publishes: no client message reaches a robot.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use contract::{Mode, RobotId, Sample};
use control::DmpModel;
use foxglove::websocket::ChannelView;
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};

use crate::robots::Robots;
use crate::scene::{self, FoxgloveSchema};

/// The URDF's asset URI.
pub const URDF_URI: &str = "package://phri/urdf/lwr4plus.urdf";

/// How often the arm's links are sent again, besides at once to a client that subscribes to
/// `scene` ([`SceneSubscriptions`]).
const ARM_EVERY: Duration = Duration::from_secs(1);

/// How often the paths are sent.
const PATHS_EVERY: Duration = Duration::from_millis(500);

/// One point of the live paths per this many samples logged (50 Hz at the default 250).
const PATH_DECIMATION: u64 = 5;

/// Most points of a live path (10 min at 50 Hz); beyond, the path stops growing.
const PATH_POINTS: usize = 30_000;

/// The movement of the model each robot was last given (`start_with_model`), as points at
/// 100 Hz, for `path/demonstrated`.
#[derive(Debug, Default)]
pub struct DemonstratedPaths(Mutex<HashMap<RobotId, Arc<Vec<[f64; 3]>>>>);

impl DemonstratedPaths {
    /// Records `model`'s movement as `robot`'s (nothing for one longer than the MCAP files
    /// draw, [`crate::record::MAX_DRAWN_ROLLOUT_S`]).
    pub fn set(&self, robot: &RobotId, model: &DmpModel) {
        if model.tau_s() > crate::record::MAX_DRAWN_ROLLOUT_S {
            return;
        }
        // As a run's MCAP file draws it: the rollout at the control period, every 10th point.
        let points: Vec<[f64; 3]> = model
            .rollout(0.001, model.tau_s())
            .iter()
            .step_by(10)
            .map(|(_, p)| [p.x, p.y, p.z])
            .collect();
        let mut m = self.0.lock().unwrap_or_else(|e| e.into_inner());
        m.insert(robot.clone(), Arc::new(points));
    }

    fn get(&self, robot: &RobotId) -> Option<Arc<Vec<[f64; 3]>>> {
        let m = self.0.lock().unwrap_or_else(|e| e.into_inner());
        m.get(robot).cloned()
    }
}

/// Counts the subscriptions to any robot's `scene`, so that a client that subscribes gets the
/// arm's links with the next state rather than up to [`ARM_EVERY`] later (a `SceneUpdate`
/// entity replaces the one of its id, so the clients subscribed before see no change).
#[derive(Debug, Default)]
struct SceneSubscriptions(AtomicU64);

impl foxglove::websocket::ServerListener for SceneSubscriptions {
    fn on_subscribe(&self, _client: foxglove::websocket::Client, channel: ChannelView) {
        if channel.topic().ends_with("/scene") {
            self.0.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// A running Foxglove server.
pub struct FoxgloveServer {
    /// The address it listens on.
    pub address: SocketAddr,
    handle: foxglove::WebSocketServerHandle,
    task: tokio::task::JoinHandle<()>,
    /// The front door on `address` (Origin, ticket, TLS).
    gate: crate::gate::Gate,
}

/// Why the Foxglove server did not start.
#[derive(Debug, thiserror::Error)]
#[error("foxglove.listen {address}: {message}")]
pub struct FoxgloveError {
    address: SocketAddr,
    message: String,
}

/// One robot's channels.
struct Channels {
    state: Arc<RawChannel>,
    actual: Arc<RawChannel>,
    desired: Arc<RawChannel>,
    tf: Arc<RawChannel>,
    scene: Arc<RawChannel>,
    path_actual: Arc<RawChannel>,
    path_desired: Arc<RawChannel>,
    path_demonstrated: Arc<RawChannel>,
    last_seq: Option<u64>,
    /// When the arm was last sent, and the count of `scene` subscriptions then.
    arm_sent: Option<(Instant, u64)>,
    /// The cycle the paths are of, their points, and when they were last sent.
    cycle: u64,
    points_actual: Vec<[f64; 3]>,
    points_desired: Vec<[f64; 3]>,
    logged: u64,
    paths_sent: Option<Instant>,
}

fn channel(
    ctx: &Arc<Context>,
    robot: &RobotId,
    what: &str,
    schema: FoxgloveSchema,
) -> Result<Arc<RawChannel>, foxglove::FoxgloveError> {
    ChannelBuilder::new(contract::recording::mcap_topic(robot.as_str(), what))
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(
            schema.name,
            "jsonschema",
            schema.json.into_bytes(),
        ))
        .build_raw()
}

impl Channels {
    fn new(ctx: &Arc<Context>, robot: &RobotId) -> Result<Self, foxglove::FoxgloveError> {
        let state_schema = FoxgloveSchema {
            name: "phri.State",
            json: crate::record::state_schema().to_string(),
        };
        Ok(Self {
            state: channel(ctx, robot, "state", state_schema)?,
            actual: channel(ctx, robot, "pose/actual", scene::pose_in_frame_schema())?,
            desired: channel(ctx, robot, "pose/desired", scene::pose_in_frame_schema())?,
            tf: channel(ctx, robot, "tf", scene::frame_transforms_schema())?,
            scene: channel(ctx, robot, "scene", scene::scene_update_schema())?,
            path_actual: channel(ctx, robot, "path/actual", scene::poses_in_frame_schema())?,
            path_desired: channel(ctx, robot, "path/desired", scene::poses_in_frame_schema())?,
            path_demonstrated: channel(
                ctx,
                robot,
                "path/demonstrated",
                scene::poses_in_frame_schema(),
            )?,
            last_seq: None,
            arm_sent: None,
            cycle: 0,
            points_actual: Vec::new(),
            points_desired: Vec::new(),
            logged: 0,
            paths_sent: None,
        })
    }

    /// Logs `state` (its JSON as the bridge sent it) and what is drawn from it.
    /// `subscriptions` is the count of `scene` subscriptions so far.
    fn log(
        &mut self,
        robot: &str,
        text: &str,
        s: &Sample,
        demonstrated: Option<&[[f64; 3]]>,
        subscriptions: u64,
    ) {
        let time = crate::record::log_time(s);
        let at = PartialMetadata::with_log_time(time);
        let put =
            |c: &RawChannel, v: serde_json::Value| c.log_with_meta(v.to_string().as_bytes(), at);
        self.state.log_with_meta(text.as_bytes(), at);
        put(
            &self.actual,
            scene::pose_in_frame(robot, time, s.p, s.orientation),
        );
        // The desired orientation while the controller commands it, else the measured one
        // (the robot holds it).
        let q_d = s.orientation_d.or(s.orientation);
        put(&self.desired, scene::pose_in_frame(robot, time, s.p_d, q_d));
        if let Some(q) = &s.q {
            put(&self.tf, scene::frame_transforms(robot, time, q));
        }
        if self
            .arm_sent
            .is_none_or(|(t, n)| t.elapsed() >= ARM_EVERY || n != subscriptions)
        {
            put(&self.scene, scene::arm(robot, time));
            self.arm_sent = Some((Instant::now(), subscriptions));
        }
        put(&self.scene, scene::force(robot, time, s));
        // The current cycle's paths: a new cycle starts them again.
        if s.cycle != self.cycle {
            self.cycle = s.cycle;
            self.points_actual.clear();
            self.points_desired.clear();
        }
        self.logged += 1;
        if s.mode == Mode::Running
            && self.logged.is_multiple_of(PATH_DECIMATION)
            && self.points_actual.len() < PATH_POINTS
        {
            self.points_actual.push(s.p);
            self.points_desired.push(s.p_d);
        }
        if self.paths_sent.is_none_or(|t| t.elapsed() >= PATHS_EVERY) {
            self.paths_sent = Some(Instant::now());
            let path =
                |points: &[[f64; 3]]| scene::poses_in_frame(robot, time, points.iter().copied());
            put(&self.path_actual, path(&self.points_actual));
            put(&self.path_desired, path(&self.points_desired));
            if let Some(d) = demonstrated {
                put(&self.path_demonstrated, path(d));
            }
        }
    }
}

impl FoxgloveServer {
    /// Listens on `address` and publishes every live robot of `robots` at `rate_hz`.
    pub async fn start(
        address: SocketAddr,
        rate_hz: u32,
        robots: Arc<Robots>,
        demonstrated: Arc<DemonstratedPaths>,
        policy: crate::gate::Policy,
        tls: Option<tokio_rustls::TlsAcceptor>,
    ) -> Result<Self, FoxgloveError> {
        let ctx = Context::new();
        let subscriptions = Arc::new(SceneSubscriptions::default());
        // The SDK's server on an ephemeral loopback port, behind the gate (gate.rs): it
        // advertises no capability, so a client can neither publish nor call anything.
        let handle = WebSocketServer::new()
            .name("phri")
            .bind("127.0.0.1", 0)
            .context(&ctx)
            .listener(subscriptions.clone())
            .fetch_asset_handler_blocking_fn(|_client, uri: String| {
                if uri == URDF_URI {
                    Ok(sim::URDF.as_bytes())
                } else {
                    Err(format!("no asset {uri}; the URDF is {URDF_URI}"))
                }
            })
            .start()
            .await
            .map_err(|e| FoxgloveError {
                address,
                message: e.to_string(),
            })?;
        let upstream = SocketAddr::from(([127, 0, 0, 1], handle.port()));
        let gate = crate::gate::Gate::start(address, upstream, policy, tls)
            .await
            .map_err(|e| FoxgloveError {
                address,
                message: e.to_string(),
            })?;
        let address = gate.address;
        let task = tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / f64::from(rate_hz)));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            let mut channels: HashMap<RobotId, Channels> = HashMap::new();
            loop {
                tick.tick().await;
                for robot in robots.alive_ids() {
                    let Some((Some(text), _)) = robots.latest(&robot) else {
                        continue;
                    };
                    // Only the server's own view of the contract: a sample it cannot read is
                    // not drawn (the dashboard's stream shows the same).
                    let Ok(s) = serde_json::from_str::<Sample>(&text) else {
                        continue;
                    };
                    let c = match channels.entry(robot.clone()) {
                        std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                        std::collections::hash_map::Entry::Vacant(e) => {
                            match Channels::new(&ctx, &robot) {
                                Ok(c) => e.insert(c),
                                Err(err) => {
                                    tracing::warn!("foxglove channels of {robot}: {err}");
                                    continue;
                                }
                            }
                        }
                    };
                    if c.last_seq == Some(s.seq) {
                        continue;
                    }
                    c.last_seq = Some(s.seq);
                    let d = demonstrated.get(&robot);
                    let n = subscriptions.0.load(Ordering::Relaxed);
                    c.log(
                        robot.as_str(),
                        &text,
                        &s,
                        d.as_deref().map(Vec::as_slice),
                        n,
                    );
                }
            }
        });
        Ok(Self {
            address,
            handle,
            task,
            gate,
        })
    }

    /// Stops publishing and closes every client's connection.
    pub async fn stop(self) {
        self.gate.stop();
        self.task.abort();
        self.handle.stop().wait().await;
    }
}
