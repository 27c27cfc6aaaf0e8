//! Every live robot as ROS 2 topics, on the server's own Zenoh session, in rmw_zenoh's wire
//! format ([`contract::ros2`], docs/ros2.md): a ROS 2 node with
//! `RMW_IMPLEMENTATION=rmw_zenoh_cpp` that reaches this session (by default the server is the
//! router on `tcp/127.0.0.1:7447`, where rmw_zenoh looks for one) sees a node `phri` in the
//! robot's namespace and its topics, at `ros2.rate_hz`, from the latest state the server
//! holds:
//!
//! - `joint_states` (`sensor_msgs/JointState`, the URDF's joint names), where the backend
//!   reports joint angles;
//! - `tf` (`tf2_msgs/TFMessage`), the arm's link frames, `<robot>/lwr_link_0` to
//!   `<robot>/flange`, as Foxglove gets them;
//! - `robot_description` (`std_msgs/String`, the URDF), latched: sent once, and kept in its
//!   publisher's cache for subscribers that come later (zenoh-ext's advanced publisher, as
//!   rmw_zenoh makes a transient local one);
//! - `pose`, `pose_desired` (`geometry_msgs/PoseStamped`), `p` and `p_d` in the base frame;
//! - `wrench` (`geometry_msgs/WrenchStamped`), the external force and moment estimate;
//! - `signals/k`, `signals/tau`, `signals/xi`, `signals/tank`, `signals/beta`
//!   (`std_msgs/Float64`), the paper's signals.
//!
//! With `ros2.commands` (off by default) the node also offers `start_cycle` and `stop`
//! (`std_srvs/Trigger`: a cycle of the model the robot has, a controlled stop) and takes the
//! operator's force on `operator_force` (`geometry_msgs/WrenchStamped`, forwarded as teleop
//! samples); otherwise nothing a ROS node sends reaches a robot. Its puts are dropped, not
//! queued, when the network is congested; the robots' loops are in other processes and never
//! wait for it.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use contract::ros2::{self, EntityKind, MessageType, NodeId, Qos};
use contract::{Command, CycleAction, CycleRequest, RobotId, Sample, Topic};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};

use crate::config::Ros2Section;
use crate::robots::Robots;
use crate::scene;

/// The sample-miss heartbeat of a latched topic's publisher, rmw_zenoh's
/// (`SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD`).
const HEARTBEAT: Duration = Duration::from_millis(500);

/// A topic's Zenoh publisher: a plain one (volatile), or for a transient local topic
/// zenoh-ext's advanced publisher with a cache of its depth, detectable by late subscribers
/// and with sample-miss heartbeats, as rmw_zenoh declares one
/// (`rmw_zenoh_cpp/src/detail/rmw_publisher_data.cpp`).
enum Outlet {
    Volatile(Publisher<'static>),
    Latched(AdvancedPublisher<'static>),
}

/// One ROS 2 publisher: its Zenoh publisher, its liveliness token, its gid and the sequence
/// number of its next sample.
struct Ros2Publisher {
    outlet: Outlet,
    _token: LivelinessToken,
    gid: [u8; 16],
    sequence: i64,
}

impl Ros2Publisher {
    async fn put(&mut self, payload: Vec<u8>) {
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i64);
        let attachment = ros2::attachment(self.sequence, now, &self.gid).to_vec();
        self.sequence += 1;
        let result = match &self.outlet {
            Outlet::Volatile(p) => p.put(payload).attachment(attachment).await,
            Outlet::Latched(p) => p.put(payload).attachment(attachment).await,
        };
        if let Err(e) = result {
            tracing::debug!("ros2 put: {e}");
        }
    }
}

/// One robot's node: its token and its publishers by topic (relative to the namespace), and
/// with `ros2.commands` the tasks that serve its services and take its operator's force (with
/// their tokens), ended with it.
struct Node {
    _token: LivelinessToken,
    publishers: BTreeMap<String, Ros2Publisher>,
    last_seq: Option<u64>,
    described: bool,
    commands: Vec<(tokio::task::JoinHandle<()>, LivelinessToken)>,
}

impl Drop for Node {
    fn drop(&mut self) {
        for (task, _) in &self.commands {
            task.abort();
        }
    }
}

/// A `std_srvs/Trigger` service of `robot`: each request's attachment read (a request
/// without rmw_zenoh's is answered with an error naming it, and does nothing), the command
/// sent to the bridge, and the bridge's answer as the response (`success`, `message`),
/// with the request's sequence number and the client's gid.
async fn serve_trigger(
    queryable: zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    robots: Arc<Robots>,
    robot: RobotId,
    action: CycleAction,
) {
    while let Ok(query) = queryable.recv_async().await {
        let request = query
            .attachment()
            .map(|a| a.to_bytes().to_vec())
            .ok_or_else(|| "the request has no attachment: expected rmw_zenoh's (sequence number, timestamp, gid)".to_string())
            .and_then(|a| ros2::parse_attachment(&a).map_err(|e| e.to_string()));
        let (sequence, _, gid) = match request {
            Ok(r) => r,
            Err(why) => {
                if let Err(e) = query
                    .reply_err(format!("{}: {why}", query.key_expr()))
                    .await
                {
                    tracing::debug!("ros2 reply on {}: {e}", query.key_expr());
                }
                continue;
            }
        };
        let body = serde_json::to_string(&CycleRequest { action }).unwrap_or_default();
        let (success, message) = match robots
            .query(&robot, Topic::Command(Command::Cycle), Some(body))
            .await
        {
            Ok(_) => (true, format!("{action:?}").to_lowercase()),
            Err(e) => (false, e.to_string()),
        };
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i64);
        let reply = query
            .reply(
                query.key_expr().clone(),
                ros2::trigger_response(success, &message),
            )
            .attachment(ros2::attachment(sequence, now, &gid).to_vec())
            .await;
        if let Err(e) = reply {
            tracing::debug!("ros2 reply on {}: {e}", query.key_expr());
        }
    }
}

/// The operator's force of `robot` from ROS 2 (`geometry_msgs/WrenchStamped`): each sample's
/// force forwarded as a teleop sample (the bridge's deadman, cap and tank apply: a stream that
/// stops ends the force); its torque is not taken (the jog is a translation). A sample that
/// does not read, or whose force is not finite or above the teleop cap, is dropped and said
/// (the first, then every 1000th).
async fn take_operator_force(
    subscriber: zenoh::pubsub::Subscriber<
        zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>,
    >,
    robots: Arc<Robots>,
    robot: RobotId,
) {
    let mut refused = 0u64;
    while let Ok(sample) = subscriber.recv_async().await {
        let force = ros2::parse_wrench_stamped(&sample.payload().to_bytes())
            .map_err(|e| e.to_string())
            .and_then(|(force, _)| {
                let s = contract::TeleopSample {
                    seq: 0,
                    stamp_ns: 0,
                    force,
                };
                match s.invalid_component() {
                    None => Ok(force),
                    Some((i, v)) => Err(format!(
                        "force[{i}] = {v}: not finite or above {} N",
                        contract::TELEOP_FORCE_MAX
                    )),
                }
            });
        match force {
            Ok(f) => {
                if let Err(e) = robots.teleop(&robot, f).await {
                    tracing::debug!("ros2 operator force of {robot}: {e}");
                }
            }
            Err(why) => {
                if refused.is_multiple_of(1000) {
                    tracing::warn!(
                        "ros2 operator force of {robot} refused ({} so far): {why}",
                        refused + 1
                    );
                }
                refused += 1;
            }
        }
    }
}

/// Entity ids of this session, as rmw_zenoh numbers a context's nodes and publishers.
#[derive(Default)]
struct Ids(u32);

impl Ids {
    fn next(&mut self) -> u32 {
        let id = self.0;
        self.0 += 1;
        id
    }
}

async fn declare_node(
    robots: &Arc<Robots>,
    domain: u32,
    robot: &RobotId,
    ids: &mut Ids,
    commands: bool,
) -> zenoh::Result<Node> {
    let session = robots.session();
    let zid = session.zid().to_string();
    let ns = ros2::namespace(robot);
    let node = NodeId {
        domain,
        zid: &zid,
        id: ids.next(),
        namespace: &ns,
        name: ros2::NODE_NAME,
    };
    let token = session.liveliness().declare_token(node.token()).await?;
    // An entity's token, declared: what `ros2 node info` lists of the node.
    let declare_entity = |token: String| session.liveliness().declare_token(token);
    let mut publishers = BTreeMap::new();
    for (topic, (t, qos)) in ros2::topics() {
        let full = format!("{ns}/{topic}");
        let p = declare_publisher(session, &node, ids.next(), &full, &t, qos).await?;
        publishers.insert(topic, p);
    }
    let mut tasks = Vec::new();
    if commands {
        for (service, action) in ros2::SERVICES
            .iter()
            .zip([CycleAction::Start, CycleAction::Stop])
        {
            let name = format!("{ns}/{service}");
            let token = declare_entity(node.entity_token(
                EntityKind::Service,
                ids.next(),
                &name,
                &ros2::TRIGGER,
                Qos::DEFAULT,
            ))
            .await?;
            let queryable = session
                .declare_queryable(ros2::topic_keyexpr(domain, &name, &ros2::TRIGGER))
                .await?;
            let task = tokio::spawn(serve_trigger(
                queryable,
                robots.clone(),
                robot.clone(),
                action,
            ));
            tasks.push((task, token));
        }
        let topic = format!("{ns}/{}", ros2::OPERATOR_FORCE);
        let token = declare_entity(node.entity_token(
            EntityKind::Subscription,
            ids.next(),
            &topic,
            &ros2::WRENCH_STAMPED,
            Qos::DEFAULT,
        ))
        .await?;
        let subscriber = session
            .declare_subscriber(ros2::topic_keyexpr(domain, &topic, &ros2::WRENCH_STAMPED))
            .await?;
        let task = tokio::spawn(take_operator_force(
            subscriber,
            robots.clone(),
            robot.clone(),
        ));
        tasks.push((task, token));
    }
    Ok(Node {
        _token: token,
        publishers,
        last_seq: None,
        described: false,
        commands: tasks,
    })
}

async fn declare_publisher(
    session: &zenoh::Session,
    node: &NodeId<'_>,
    id: u32,
    topic: &str,
    t: &MessageType,
    qos: Qos,
) -> zenoh::Result<Ros2Publisher> {
    let token_key = node.entity_token(EntityKind::Publisher, id, topic, t, qos);
    let builder = session
        .declare_publisher(ros2::topic_keyexpr(node.domain, topic, t))
        .congestion_control(CongestionControl::Drop);
    let outlet = if qos.transient_local {
        Outlet::Latched(
            builder
                .cache(CacheConfig::default().max_samples(qos.depth as usize))
                .publisher_detection()
                .sample_miss_detection(MissDetectionConfig::default().sporadic_heartbeat(HEARTBEAT))
                .await?,
        )
    } else {
        Outlet::Volatile(builder.await?)
    };
    let token = session
        .liveliness()
        .declare_token(token_key.clone())
        .await?;
    Ok(Ros2Publisher {
        outlet,
        _token: token,
        gid: ros2::gid(&token_key),
        sequence: 1,
    })
}

/// The URDF's revolute joints' names, in the chain's order: `sensor_msgs/JointState`'s names.
pub fn joint_names() -> Vec<String> {
    sim::URDF
        .split("<joint ")
        .skip(1)
        .filter(|j| j.contains("type=\"revolute\""))
        .filter_map(|j| {
            let rest = j.split_once("name=\"")?.1;
            Some(rest.split_once('"')?.0.to_string())
        })
        .collect()
}

/// The robot's messages of one sample, by topic.
pub(crate) fn messages(robot: &str, s: &Sample, joints: &[&str]) -> Vec<(&'static str, Vec<u8>)> {
    let time = crate::record::log_time(s);
    let base = scene::base_frame(robot);
    // The contract's `[w, x, y, z]` as ROS's `[x, y, z, w]`; none: no rotation.
    let xyzw = |q: Option<[f64; 4]>| {
        let [w, x, y, z] = q.unwrap_or([1.0, 0.0, 0.0, 0.0]);
        [x, y, z, w]
    };
    let mut m = vec![
        (
            "pose",
            ros2::pose_stamped(time, &base, s.p, xyzw(s.orientation)),
        ),
        (
            "pose_desired",
            ros2::pose_stamped(time, &base, s.p_d, xyzw(s.orientation_d.or(s.orientation))),
        ),
        (
            "wrench",
            ros2::wrench_stamped(time, &base, s.f_ext, s.m_ext),
        ),
        ("signals/k", ros2::float64(s.k)),
        ("signals/tau", ros2::float64(s.tau)),
        ("signals/xi", ros2::float64(s.xi)),
        ("signals/tank", ros2::float64(s.tank)),
        ("signals/beta", ros2::float64(s.beta)),
    ];
    if let Some(q) = &s.q {
        m.push(("joint_states", ros2::joint_state(time, "", joints, q)));
        let frames = scene::link_transforms(robot, q);
        let transforms: Vec<ros2::Transform<'_>> = frames
            .iter()
            .map(|(parent, child, t, r)| ros2::Transform {
                parent,
                child,
                translation: *t,
                rotation: *r,
            })
            .collect();
        m.push(("tf", ros2::tf_message(time, &transforms)));
    }
    m
}

/// The ROS 2 face: a task that publishes every live robot's topics until stopped.
pub struct Ros2Face {
    task: tokio::task::JoinHandle<()>,
}

impl Ros2Face {
    /// Publishes every live robot of `robots` on its session, as `config` says.
    pub fn start(config: &Ros2Section, robots: Arc<Robots>) -> Self {
        let (domain, rate_hz, commands) = (config.domain_id, config.rate_hz, config.commands);
        let task = tokio::spawn(async move {
            let names = joint_names();
            let joints: Vec<&str> = names.iter().map(String::as_str).collect();
            let description = ros2::string(sim::URDF);
            let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / f64::from(rate_hz)));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            let mut nodes: HashMap<RobotId, Node> = HashMap::new();
            let mut ids = Ids::default();
            loop {
                tick.tick().await;
                let alive = robots.alive_ids();
                // A robot gone leaves the graph: its tokens are undeclared with its node.
                nodes.retain(|id, _| alive.contains(id));
                for robot in alive {
                    let Some((Some(text), _)) = robots.latest(&robot) else {
                        continue;
                    };
                    let Ok(s) = serde_json::from_str::<Sample>(&text) else {
                        continue;
                    };
                    if !nodes.contains_key(&robot) {
                        match declare_node(&robots, domain, &robot, &mut ids, commands).await {
                            Ok(n) => {
                                nodes.insert(robot.clone(), n);
                            }
                            Err(e) => {
                                tracing::warn!("ros2 node of {robot}: {e}");
                                continue;
                            }
                        }
                    }
                    let Some(node) = nodes.get_mut(&robot) else {
                        continue;
                    };
                    // Once: the publisher's cache keeps it for late subscribers.
                    if !node.described {
                        node.described = true;
                        if let Some(p) = node.publishers.get_mut("robot_description") {
                            p.put(description.clone()).await;
                        }
                    }
                    if node.last_seq == Some(s.seq) {
                        continue;
                    }
                    node.last_seq = Some(s.seq);
                    for (topic, payload) in messages(robot.as_str(), &s, &joints) {
                        if let Some(p) = node.publishers.get_mut(topic) {
                            p.put(payload).await;
                        }
                    }
                }
            }
        });
        Self { task }
    }

    /// Stops publishing; the robots' nodes leave the graph.
    pub fn stop(self) {
        self.task.abort();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_joint_names_are_the_urdfs_seven_in_order() {
        let n = joint_names();
        assert_eq!(n.len(), 7, "{n:?}");
        assert_eq!(n[0], "lwr_a1_joint");
        assert_eq!(n[6], "lwr_a6_joint");
    }
}
