//! ROS 2's view of a robot, defined once: the messages (their `.msg` definitions, from which
//! come the REP 2011 type hashes and the MCAP `ros2msg` schemas), their CDR encoding, and the
//! key expressions, liveliness tokens, QoS strings and attachments of rmw_zenoh
//! (ros2/rmw_zenoh `docs/design.md`, "Graph Cache", "Publishers", "Quality of Service"), so
//! that a ROS 2 node with `RMW_IMPLEMENTATION=rmw_zenoh_cpp` sees the robot as ROS topics
//! (docs/ros2.md). Nothing here opens a session: the server publishes (`server/src/ros2.rs`).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt::Write as _;
use std::sync::OnceLock;

use sha2::{Digest, Sha256};

use crate::RobotId;

/// The ROS domain the topics are in unless configured (`ros2.domain_id`), ROS 2's default.
pub const DEFAULT_DOMAIN_ID: u32 = 0;

/// A message type: its name (`package/msg/Name`) and its `.msg` definition, as the package
/// ships it (comments left out). Everything else about the type derives from this.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageType {
    /// `package/msg/Name`.
    pub name: &'static str,
    /// The `.msg` text: one field per line, `type name [default]`.
    pub definition: &'static str,
}

/// `builtin_interfaces/msg/Time`.
pub const TIME: MessageType = MessageType {
    name: "builtin_interfaces/msg/Time",
    definition: "int32 sec\nuint32 nanosec\n",
};
/// `std_msgs/msg/Header`.
pub const HEADER: MessageType = MessageType {
    name: "std_msgs/msg/Header",
    definition: "builtin_interfaces/Time stamp\nstring frame_id\n",
};
/// `std_msgs/msg/String`.
pub const STRING: MessageType = MessageType {
    name: "std_msgs/msg/String",
    definition: "string data\n",
};
/// `std_msgs/msg/Float64`.
pub const FLOAT64: MessageType = MessageType {
    name: "std_msgs/msg/Float64",
    definition: "float64 data\n",
};
/// `sensor_msgs/msg/JointState`.
pub const JOINT_STATE: MessageType = MessageType {
    name: "sensor_msgs/msg/JointState",
    definition: "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
};
/// `geometry_msgs/msg/Vector3`.
pub const VECTOR3: MessageType = MessageType {
    name: "geometry_msgs/msg/Vector3",
    definition: "float64 x\nfloat64 y\nfloat64 z\n",
};
/// `geometry_msgs/msg/Point`.
pub const POINT: MessageType = MessageType {
    name: "geometry_msgs/msg/Point",
    definition: "float64 x\nfloat64 y\nfloat64 z\n",
};
/// `geometry_msgs/msg/Quaternion`.
pub const QUATERNION: MessageType = MessageType {
    name: "geometry_msgs/msg/Quaternion",
    definition: "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
};
/// `geometry_msgs/msg/Pose`.
pub const POSE: MessageType = MessageType {
    name: "geometry_msgs/msg/Pose",
    definition: "Point position\nQuaternion orientation\n",
};
/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED: MessageType = MessageType {
    name: "geometry_msgs/msg/PoseStamped",
    definition: "std_msgs/Header header\nPose pose\n",
};
/// `geometry_msgs/msg/Transform`.
pub const TRANSFORM: MessageType = MessageType {
    name: "geometry_msgs/msg/Transform",
    definition: "Vector3 translation\nQuaternion rotation\n",
};
/// `geometry_msgs/msg/TransformStamped`.
pub const TRANSFORM_STAMPED: MessageType = MessageType {
    name: "geometry_msgs/msg/TransformStamped",
    definition: "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
};
/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: MessageType = MessageType {
    name: "tf2_msgs/msg/TFMessage",
    definition: "geometry_msgs/TransformStamped[] transforms\n",
};
/// `geometry_msgs/msg/Wrench`.
pub const WRENCH: MessageType = MessageType {
    name: "geometry_msgs/msg/Wrench",
    definition: "Vector3 force\nVector3 torque\n",
};
/// `geometry_msgs/msg/WrenchStamped`.
pub const WRENCH_STAMPED: MessageType = MessageType {
    name: "geometry_msgs/msg/WrenchStamped",
    definition: "std_msgs/Header header\nWrench wrench\n",
};

/// `service_msgs/msg/ServiceEventInfo` (its constants left out: they are not fields).
pub const SERVICE_EVENT_INFO: MessageType = MessageType {
    name: "service_msgs/msg/ServiceEventInfo",
    definition: "uint8 event_type\nbuiltin_interfaces/Time stamp\nchar[16] client_gid\nint64 sequence_number\n",
};
/// `std_srvs/srv/Trigger`'s request: it has no fields of its own, so rosidl gives it one, `structure_needs_at_least_one_member`.
pub const TRIGGER_REQUEST: MessageType = MessageType {
    name: "std_srvs/srv/Trigger_Request",
    definition: "uint8 structure_needs_at_least_one_member\n",
};
/// `std_srvs/srv/Trigger`'s response.
pub const TRIGGER_RESPONSE: MessageType = MessageType {
    name: "std_srvs/srv/Trigger_Response",
    definition: "bool success\nstring message\n",
};
/// `std_srvs/srv/Trigger`'s event (a service's introspection message).
pub const TRIGGER_EVENT: MessageType = MessageType {
    name: "std_srvs/srv/Trigger_Event",
    definition: "service_msgs/ServiceEventInfo info\nTrigger_Request[<=1] request\nTrigger_Response[<=1] response\n",
};
/// `std_srvs/srv/Trigger`, the service as REP 2011 describes one: its request, response and
/// event messages as fields.
pub const TRIGGER: MessageType = MessageType {
    name: "std_srvs/srv/Trigger",
    definition: "Trigger_Request request_message\nTrigger_Response response_message\nTrigger_Event event_message\n",
};

/// Every message type phri speaks.
pub const TYPES: &[MessageType] = &[
    SERVICE_EVENT_INFO,
    TRIGGER_REQUEST,
    TRIGGER_RESPONSE,
    TRIGGER_EVENT,
    TRIGGER,
    TIME,
    HEADER,
    STRING,
    FLOAT64,
    JOINT_STATE,
    VECTOR3,
    POINT,
    QUATERNION,
    POSE,
    POSE_STAMPED,
    TRANSFORM,
    TRANSFORM_STAMPED,
    TF_MESSAGE,
    WRENCH,
    WRENCH_STAMPED,
];

/// One field of a definition, as REP 2011's type description has it
/// (`type_description_interfaces/msg/FieldType`).
#[derive(Debug, Clone, PartialEq, Eq)]
struct Field {
    name: String,
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

/// `FieldType`'s ids of the primitive types (a nested type is 1).
fn primitive_type_id(t: &str) -> Option<u8> {
    Some(match t {
        "int8" => 2,
        // A `.msg` `char` is IDL's `uint8` (rosidl_adapter), so a uint8 in the description.
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

/// The fields of `t`'s definition; a nested type without a package is of `t`'s package and
/// kind (`msg`, or `srv` for a service's parts), one with a package is a message.
fn fields(t: &MessageType) -> Vec<Field> {
    let mut parts = t.name.split('/');
    let package = parts.next().unwrap_or_default();
    let kind = parts.next().unwrap_or("msg");
    t.definition
        .lines()
        .map(|l| l.split('#').next().unwrap_or_default().trim())
        // A constant, `type NAME=value`, is not a field (a bound, `type[<=N]`, is in the type).
        .filter(|l| {
            !l.is_empty()
                && !l
                    .split_once(char::is_whitespace)
                    .is_some_and(|(_, rest)| rest.contains('='))
        })
        .map(|line| {
            let mut words = line.split_whitespace();
            let (ty, name) = (words.next().unwrap_or_default(), words.next());
            let name = name.unwrap_or_else(|| panic!("{}: `{line}` names no field", t.name));
            // `type[]` an unbounded sequence (+144), `type[<=N]` a bounded one (+96), `type[N]`
            // an array (+48).
            let (base, offset, capacity) = match ty.split_once('[') {
                None => (ty, 0, 0),
                Some((base, rest)) => {
                    let n = rest.trim_end_matches(']');
                    if n.is_empty() {
                        (base, 144, 0)
                    } else if let Some(n) = n.strip_prefix("<=") {
                        (base, 96, n.parse().expect("a sequence bound"))
                    } else {
                        (base, 48, n.parse().expect("an array size"))
                    }
                }
            };
            let (type_id, nested_type_name) = match primitive_type_id(base) {
                Some(id) => (id, String::new()),
                None => match base.split_once('/') {
                    Some((pkg, msg)) => (1, format!("{pkg}/msg/{msg}")),
                    None => (1, format!("{package}/{kind}/{base}")),
                },
            };
            Field {
                name: name.to_string(),
                type_id: type_id + offset,
                capacity,
                string_capacity: 0,
                nested_type_name,
            }
        })
        .collect()
}

fn find(name: &str) -> Option<&'static MessageType> {
    TYPES.iter().find(|t| t.name == name)
}

/// The types `t` refers to, directly or through others, sorted by name.
fn referenced(t: &MessageType) -> Vec<&'static MessageType> {
    let mut seen = BTreeSet::new();
    let mut queue: Vec<String> = fields(t).into_iter().map(|f| f.nested_type_name).collect();
    while let Some(n) = queue.pop() {
        if n.is_empty() || !seen.insert(n.clone()) {
            continue;
        }
        let r = find(&n).unwrap_or_else(|| panic!("{}: refers to {n}, not in TYPES", t.name));
        queue.extend(fields(r).into_iter().map(|f| f.nested_type_name));
    }
    seen.iter().filter_map(|n| find(n)).collect()
}

/// One individual type description as REP 2011 hashes it: Python's `json.dumps` with the
/// separators `, ` and `: `, fields in order, default values left out.
fn describe(out: &mut String, t: &MessageType) {
    let _ = write!(out, "{{\"type_name\": \"{}\", \"fields\": [", t.name);
    for (i, f) in fields(t).iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let _ = write!(
            out,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": \"{}\"}}}}",
            f.name, f.type_id, f.capacity, f.string_capacity, f.nested_type_name
        );
    }
    out.push_str("]}");
}

/// The text REP 2011's RIHS01 hash is the SHA-256 of: the type's description and those of
/// every type it refers to, sorted by name.
fn hashed_text(t: &MessageType) -> String {
    let mut s = String::from("{\"type_description\": ");
    describe(&mut s, t);
    s.push_str(", \"referenced_type_descriptions\": [");
    for (i, r) in referenced(t).iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        describe(&mut s, r);
    }
    s.push_str("]}");
    s
}

/// `t`'s type hash, `RIHS01_<64 hex digits>` (REP 2011), computed from its definition.
pub fn type_hash(t: &MessageType) -> &'static str {
    static HASHES: OnceLock<HashMap<&'static str, String>> = OnceLock::new();
    let hashes = HASHES.get_or_init(|| {
        TYPES
            .iter()
            .map(|t| {
                let digest = Sha256::digest(hashed_text(t).as_bytes());
                let mut hex = String::from("RIHS01_");
                for b in digest {
                    let _ = write!(hex, "{b:02x}");
                }
                (t.name, hex)
            })
            .collect()
    });
    hashes
        .get(t.name)
        .map(String::as_str)
        .unwrap_or_else(|| panic!("{} is not in TYPES", t.name))
}

/// `t`'s name as rmw_zenoh writes it in keys: `package::msg::dds_::Name_`.
pub fn dds_type_name(t: &MessageType) -> String {
    let mut parts = t.name.split('/');
    let (pkg, kind, name) = (
        parts.next().unwrap_or_default(),
        parts.next().unwrap_or_default(),
        parts.next().unwrap_or_default(),
    );
    format!("{pkg}::{kind}::dds_::{name}_")
}

/// `t`'s MCAP schema in the `ros2msg` encoding: its definition, then each type it refers to
/// after a line of 80 `=` and `MSG: package/Name`.
pub fn ros2msg_schema(t: &MessageType) -> String {
    let mut s = t.definition.to_string();
    for r in referenced(t) {
        let short = r.name.replacen("/msg/", "/", 1);
        let _ = write!(s, "{}\nMSG: {short}\n{}", "=".repeat(80), r.definition);
    }
    s
}

/// The ROS namespace of `robot`: `/` and its id, with `-` (which ROS names refuse) as `_`,
/// and `r` before an id that starts with a digit.
pub fn namespace(robot: &RobotId) -> String {
    let id = robot.as_str().replace('-', "_");
    if id.starts_with(|c: char| c.is_ascii_digit()) {
        format!("/r{id}")
    } else {
        format!("/{id}")
    }
}

/// The ROS node the server is to ROS 2 for each robot: `phri`, in the robot's namespace.
pub const NODE_NAME: &str = "phri";

/// The data key expression of `topic` (a full ROS name, `/lwr/joint_states`) of type `t` in
/// `domain`: `<domain>/<topic without its slashes at the ends>/<dds type>/<type hash>`.
pub fn topic_keyexpr(domain: u32, topic: &str, t: &MessageType) -> String {
    format!(
        "{domain}/{}/{}/{}",
        topic.trim_matches('/'),
        dds_type_name(t),
        type_hash(t)
    )
}

/// A name in a liveliness token: `/` as `%`.
fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// What a liveliness token says of a topic's QoS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (else best effort).
    pub reliable: bool,
    /// Transient local (else volatile).
    pub transient_local: bool,
    /// Keep-last depth.
    pub depth: u32,
}

impl Qos {
    /// Reliable, volatile, the last 10: rclcpp's default for a publisher.
    pub const DEFAULT: Qos = Qos {
        reliable: true,
        transient_local: false,
        depth: 10,
    };
    /// Reliable, transient local, the last one: a latched topic (`robot_description`).
    pub const LATCHED: Qos = Qos {
        reliable: true,
        transient_local: true,
        depth: 1,
    };

    /// The token's QoS part. Each field that equals rmw_zenoh's default (reliable,
    /// transient local, keep last 42, infinite deadline, lifespan and lease, automatic
    /// liveliness: `rmw_zenoh_cpp/src/detail/qos.cpp`) is empty; the others are rmw's enum
    /// values (`RMW_QOS_POLICY_*`: best effort 2, volatile 2).
    pub fn keyexpr(&self) -> String {
        let reliability = if self.reliable { "" } else { "2" };
        let durability = if self.transient_local { "" } else { "2" };
        let depth = if self.depth == 42 {
            String::new()
        } else {
            self.depth.to_string()
        };
        // reliability:durability:history,depth:deadline s,ns:lifespan s,ns:liveliness,lease s,ns
        format!("{reliability}:{durability}:,{depth}:,:,:,,")
    }
}

/// A node of a Zenoh session, as its liveliness tokens name it: the ROS domain, the session's
/// Zenoh id, the node's entity id in the session, its namespace and its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeId<'a> {
    /// The ROS domain.
    pub domain: u32,
    /// The session's Zenoh id.
    pub zid: &'a str,
    /// The node's entity id in the session.
    pub id: u32,
    /// Its namespace (`/lwr`).
    pub namespace: &'a str,
    /// Its name.
    pub name: &'a str,
}

impl NodeId<'_> {
    /// The node's own liveliness token (`NN`): `@ros2_lv/<domain>/<zid>/<node id>/<node id>/
    /// NN/<enclave>/<namespace>/<name>`, the enclave the root (`%`).
    pub fn token(&self) -> String {
        format!(
            "@ros2_lv/{}/{}/{}/{}/NN/%/{}/{}",
            self.domain,
            self.zid,
            self.id,
            self.id,
            mangle(self.namespace),
            mangle(self.name)
        )
    }

    /// The liveliness token of an entity of `kind` (a publisher, a subscription, a service)
    /// of this node, number `entity_id` of the session, on `topic` (a service's name) of type
    /// `t`: the node's parts, then the topic, its DDS type name, its type hash and its QoS.
    pub fn entity_token(
        &self,
        kind: EntityKind,
        entity_id: u32,
        topic: &str,
        t: &MessageType,
        qos: Qos,
    ) -> String {
        format!(
            "@ros2_lv/{}/{}/{}/{entity_id}/{}/%/{}/{}/{}/{}/{}/{}",
            self.domain,
            self.zid,
            self.id,
            kind.code(),
            mangle(self.namespace),
            mangle(self.name),
            mangle(topic),
            dds_type_name(t),
            type_hash(t),
            qos.keyexpr()
        )
    }
}

/// What an entity of a node is, in its liveliness token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A publisher, `MP`.
    Publisher,
    /// A subscription, `MS`.
    Subscription,
    /// A service server, `SS`.
    Service,
}

impl EntityKind {
    fn code(self) -> &'static str {
        match self {
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
            EntityKind::Service => "SS",
        }
    }
}

/// A publisher's gid as rmw_zenoh computes it: the XXH3 128-bit hash of its liveliness
/// token, the low 64 bits then the high, each little-endian.
pub fn gid(token: &str) -> [u8; 16] {
    let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
    let mut g = [0u8; 16];
    g[..8].copy_from_slice(&(h as u64).to_le_bytes());
    g[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    g
}

/// The attachment of every sample rmw_zenoh publishes, in zenoh's serialization
/// (`zenoh::ext::Serializer`): the sequence number and the source timestamp (ns since the
/// Unix epoch), each an `int64` little-endian, then the gid as a sequence: its length (16,
/// one LEB128 byte) and its bytes.
pub fn attachment(sequence: i64, timestamp_ns: i64, gid: &[u8; 16]) -> [u8; 33] {
    let mut a = [0u8; 33];
    a[..8].copy_from_slice(&sequence.to_le_bytes());
    a[8..16].copy_from_slice(&timestamp_ns.to_le_bytes());
    a[16] = 16;
    a[17..].copy_from_slice(gid);
    a
}

/// Why a ROS 2 payload or attachment was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: {why}")]
pub struct Ros2Error {
    /// What was read.
    pub what: &'static str,
    /// What is wrong with it.
    pub why: String,
}

fn refuse(what: &'static str, why: impl Into<String>) -> Ros2Error {
    Ros2Error {
        what,
        why: why.into(),
    }
}

/// An rmw_zenoh attachment ([`attachment`]) read back: the sequence number, the source
/// timestamp and the gid.
pub fn parse_attachment(a: &[u8]) -> Result<(i64, i64, [u8; 16]), Ros2Error> {
    if a.len() != 33 || a[16] != 16 {
        return Err(refuse(
            "the attachment",
            format!(
                "{} bytes, expected 33: an int64 sequence number, an int64 timestamp and a 16-byte gid with its length",
                a.len()
            ),
        ));
    }
    let int = |b: &[u8]| i64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
    let mut gid = [0u8; 16];
    gid.copy_from_slice(&a[17..]);
    Ok((int(&a[..8]), int(&a[8..16]), gid))
}

/// A CDR message being read: after its encapsulation header, which says the byte order.
struct CdrReader<'a> {
    data: &'a [u8],
    at: usize,
    little: bool,
    what: &'static str,
}

impl<'a> CdrReader<'a> {
    fn new(data: &'a [u8], what: &'static str) -> Result<Self, Ros2Error> {
        let little = match data.get(..2) {
            Some([0, 1]) => true,
            Some([0, 0]) => false,
            _ => {
                return Err(refuse(
                    what,
                    "no CDR encapsulation header (00 00 big-endian or 00 01 little-endian)",
                ));
            }
        };
        if data.len() < 4 {
            return Err(refuse(what, "shorter than its CDR header"));
        }
        Ok(Self {
            data,
            at: 4,
            little,
            what,
        })
    }

    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8], Ros2Error> {
        let off = (self.at - 4) % align;
        if off != 0 {
            self.at += align - off;
        }
        let end = self.at + n;
        let b = self.data.get(self.at..end).ok_or_else(|| {
            refuse(
                self.what,
                format!("ends at byte {} of {end} needed", self.data.len()),
            )
        })?;
        self.at = end;
        Ok(b)
    }

    fn u32(&mut self) -> Result<u32, Ros2Error> {
        let b: [u8; 4] = self.take(4, 4)?.try_into().unwrap_or([0; 4]);
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn f64(&mut self) -> Result<f64, Ros2Error> {
        let b: [u8; 8] = self.take(8, 8)?.try_into().unwrap_or([0; 8]);
        Ok(if self.little {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }

    fn string(&mut self) -> Result<&'a str, Ros2Error> {
        let n = self.u32()? as usize;
        if n == 0 {
            return Err(refuse(self.what, "a string without its terminating NUL"));
        }
        let b = self.take(n, 1)?;
        std::str::from_utf8(&b[..n - 1]).map_err(|e| refuse(self.what, format!("a string: {e}")))
    }
}

/// A `geometry_msgs/WrenchStamped`'s force and torque, read from its CDR (either byte order).
pub fn parse_wrench_stamped(data: &[u8]) -> Result<([f64; 3], [f64; 3]), Ros2Error> {
    let mut r = CdrReader::new(data, "a geometry_msgs/WrenchStamped")?;
    r.u32()?; // stamp.sec
    r.u32()?; // stamp.nanosec
    r.string()?; // frame_id
    let mut v = [0.0; 6];
    for x in &mut v {
        *x = r.f64()?;
    }
    Ok(([v[0], v[1], v[2]], [v[3], v[4], v[5]]))
}

/// A `std_srvs/Trigger` response.
pub fn trigger_response(success: bool, message: &str) -> Vec<u8> {
    Cdr::new().bool(success).string(message).finish()
}

/// The services a robot's node offers when `ros2.commands` is on (`std_srvs/Trigger`), and
/// the topic it takes the operator's force on (`geometry_msgs/WrenchStamped`), relative to
/// its namespace.
pub const SERVICES: &[&str] = &["start_cycle", "stop"];
/// The operator's force topic (`geometry_msgs/WrenchStamped`), relative to the namespace.
pub const OPERATOR_FORCE: &str = "operator_force";

/// A CDR (XCDR1) little-endian message being written: its 4-byte encapsulation header
/// (`00 01 00 00`), then each value aligned to its size from the end of the header.
#[derive(Debug, Clone)]
pub struct Cdr(Vec<u8>);

impl Default for Cdr {
    fn default() -> Self {
        Self::new()
    }
}

impl Cdr {
    /// An empty message.
    pub fn new() -> Self {
        Self(vec![0x00, 0x01, 0x00, 0x00])
    }

    fn align(&mut self, n: usize) {
        let off = (self.0.len() - 4) % n;
        if off != 0 {
            self.0.resize(self.0.len() + n - off, 0);
        }
    }

    /// A `bool` (one byte).
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.0.push(u8::from(v));
        self
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `string`: its length with the terminating NUL, its bytes, the NUL.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
        self
    }

    /// A sequence's length.
    pub fn seq_len(&mut self, n: usize) -> &mut Self {
        self.u32(n as u32)
    }

    /// A `float64[]`.
    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        self.seq_len(v.len());
        for x in v {
            self.f64(*x);
        }
        self
    }

    /// A `string[]`.
    pub fn strings(&mut self, v: &[&str]) -> &mut Self {
        self.seq_len(v.len());
        for s in v {
            self.string(s);
        }
        self
    }

    /// A `builtin_interfaces/Time` of `ns` since the Unix epoch.
    pub fn time(&mut self, ns: u64) -> &mut Self {
        self.i32((ns / 1_000_000_000) as i32)
            .u32((ns % 1_000_000_000) as u32)
    }

    /// A `std_msgs/Header`.
    pub fn header(&mut self, ns: u64, frame_id: &str) -> &mut Self {
        self.time(ns).string(frame_id)
    }

    /// Three `float64`s (a `Vector3` or a `Point`).
    pub fn xyz(&mut self, v: [f64; 3]) -> &mut Self {
        self.f64(v[0]).f64(v[1]).f64(v[2])
    }

    /// A `Quaternion` of `[x, y, z, w]`.
    pub fn xyzw(&mut self, q: [f64; 4]) -> &mut Self {
        self.f64(q[0]).f64(q[1]).f64(q[2]).f64(q[3])
    }

    /// The message.
    pub fn finish(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.0)
    }
}

/// A parent-to-child transform: the parent frame, the child, the translation and the rotation
/// (`[x, y, z, w]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Transform<'a> {
    /// The parent frame.
    pub parent: &'a str,
    /// The child frame.
    pub child: &'a str,
    /// Translation, m.
    pub translation: [f64; 3],
    /// Rotation `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

/// `sensor_msgs/JointState` at `ns` of joints `names` at positions `q` (no velocities or
/// efforts: empty, as the message allows).
pub fn joint_state(ns: u64, frame_id: &str, names: &[&str], q: &[f64]) -> Vec<u8> {
    Cdr::new()
        .header(ns, frame_id)
        .strings(names)
        .f64s(q)
        .f64s(&[])
        .f64s(&[])
        .finish()
}

/// `tf2_msgs/TFMessage` of `transforms`, each stamped `ns`.
pub fn tf_message(ns: u64, transforms: &[Transform<'_>]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.seq_len(transforms.len());
    for t in transforms {
        c.header(ns, t.parent)
            .string(t.child)
            .xyz(t.translation)
            .xyzw(t.rotation);
    }
    c.finish()
}

/// `geometry_msgs/PoseStamped` at `p` with the orientation `q` (`[x, y, z, w]`).
pub fn pose_stamped(ns: u64, frame_id: &str, p: [f64; 3], q: [f64; 4]) -> Vec<u8> {
    Cdr::new().header(ns, frame_id).xyz(p).xyzw(q).finish()
}

/// `geometry_msgs/WrenchStamped` of the force `f` and the torque `m`.
pub fn wrench_stamped(ns: u64, frame_id: &str, f: [f64; 3], m: [f64; 3]) -> Vec<u8> {
    Cdr::new().header(ns, frame_id).xyz(f).xyz(m).finish()
}

/// `std_msgs/String`.
pub fn string(s: &str) -> Vec<u8> {
    Cdr::new().string(s).finish()
}

/// `std_msgs/Float64`.
pub fn float64(v: f64) -> Vec<u8> {
    Cdr::new().f64(v).finish()
}

/// The paper's signals, each a `std_msgs/Float64` topic `<namespace>/signals/<name>`: the
/// name, its unit and what it is.
pub const SIGNALS: &[(&str, &str, &str)] = &[
    ("k", "N/m", "the added stiffness k of eq. (14)"),
    ("tau", "s", "the DMP's duration tau"),
    ("xi", "", "xi of eq. (6)"),
    ("tank", "J", "the energy tank's energy"),
    ("beta", "", "the tank's beta"),
];

/// Each topic a robot has in ROS 2, relative to its namespace, with its type and QoS.
pub fn topics() -> BTreeMap<String, (MessageType, Qos)> {
    let mut t = BTreeMap::new();
    t.insert("joint_states".to_string(), (JOINT_STATE, Qos::DEFAULT));
    t.insert("tf".to_string(), (TF_MESSAGE, Qos::DEFAULT));
    t.insert("robot_description".to_string(), (STRING, Qos::LATCHED));
    t.insert("pose".to_string(), (POSE_STAMPED, Qos::DEFAULT));
    t.insert("pose_desired".to_string(), (POSE_STAMPED, Qos::DEFAULT));
    t.insert("wrench".to_string(), (WRENCH_STAMPED, Qos::DEFAULT));
    for (name, _, _) in SIGNALS {
        t.insert(format!("signals/{name}"), (FLOAT64, Qos::DEFAULT));
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_string_message_is_its_length_with_the_nul_its_bytes_and_the_nul() {
        // By hand from the CDR rules: header, u32 3, 'h' 'i' NUL.
        assert_eq!(string("hi"), [0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0]);
    }

    #[test]
    fn a_float64_after_the_header_needs_no_padding_and_after_a_string_it_does() {
        assert_eq!(float64(1.0).len(), 4 + 8);
        // Header (8) + "ab" (4 + 3 = 7, at 15): the f64 starts at 16 from the header's end.
        let m = pose_stamped(0, "ab", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(m.len(), 4 + 16 + 7 * 8);
        assert_eq!(&m[4 + 16..4 + 24], &1.0f64.to_le_bytes());
    }

    #[test]
    fn the_hashed_text_is_reps_json() {
        assert_eq!(
            hashed_text(&STRING),
            "{\"type_description\": {\"type_name\": \"std_msgs/msg/String\", \"fields\": [{\"name\": \"data\", \"type\": {\"type_id\": 17, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}]}, \"referenced_type_descriptions\": []}"
        );
        let text = hashed_text(&JOINT_STATE);
        // Header then Time, sorted by name, each once.
        let b = text
            .find("\"type_name\": \"builtin_interfaces/msg/Time\"")
            .unwrap();
        let h = text.find("\"type_name\": \"std_msgs/msg/Header\"").unwrap();
        assert!(b < h, "{text}");
        assert!(text.contains("\"name\": \"position\", \"type\": {\"type_id\": 155"));
    }

    #[test]
    fn every_type_resolves_and_the_schema_lists_its_dependencies() {
        for t in TYPES {
            assert!(type_hash(t).starts_with("RIHS01_") && type_hash(t).len() == 7 + 64);
        }
        let s = ros2msg_schema(&TF_MESSAGE);
        for dep in [
            "MSG: geometry_msgs/TransformStamped",
            "MSG: std_msgs/Header",
            "MSG: builtin_interfaces/Time",
            "MSG: geometry_msgs/Quaternion",
        ] {
            assert!(s.contains(dep), "{s}");
        }
    }

    #[test]
    fn keys_and_tokens_have_the_design_documents_parts() {
        let topic = "/lwr/joint_states";
        assert_eq!(
            topic_keyexpr(0, topic, &JOINT_STATE),
            format!(
                "0/lwr/joint_states/sensor_msgs::msg::dds_::JointState_/{}",
                type_hash(&JOINT_STATE)
            )
        );
        let node = NodeId {
            domain: 0,
            zid: "abc",
            id: 0,
            namespace: "/lwr",
            name: NODE_NAME,
        };
        assert_eq!(node.token(), "@ros2_lv/0/abc/0/0/NN/%/%lwr/phri");
        let t = node.entity_token(EntityKind::Publisher, 3, topic, &JOINT_STATE, Qos::DEFAULT);
        assert!(t.starts_with("@ros2_lv/0/abc/0/3/MP/%/%lwr/phri/%lwr%joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_"));
        assert!(t.ends_with("/:2:,10:,:,:,,"), "{t}");
        assert_eq!(Qos::LATCHED.keyexpr(), "::,1:,:,:,,");
        assert_eq!(namespace(&RobotId::new("dash-1").unwrap()), "/dash_1");
        assert_eq!(namespace(&RobotId::new("7x").unwrap()), "/r7x");
    }

    #[test]
    fn a_wrench_reads_back_in_either_byte_order_and_a_short_one_is_refused() {
        let m = wrench_stamped(5, "base", [1.0, -2.0, 3.0], [0.5, 0.0, 0.0]);
        assert_eq!(
            parse_wrench_stamped(&m),
            Ok(([1.0, -2.0, 3.0], [0.5, 0.0, 0.0]))
        );
        // The same by hand, big-endian: header 00 00, sec, nanosec, "" (length 1, NUL), pad.
        let mut be = vec![0u8, 0, 0, 0];
        be.extend_from_slice(&5u32.to_be_bytes());
        be.extend_from_slice(&0u32.to_be_bytes());
        be.extend_from_slice(&1u32.to_be_bytes());
        be.extend_from_slice(&[0, 0, 0, 0]);
        for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0] {
            be.extend_from_slice(&v.to_be_bytes());
        }
        assert_eq!(parse_wrench_stamped(&be), Ok(([1.0, 2.0, 3.0], [0.0; 3])));
        let e = parse_wrench_stamped(&m[..m.len() - 1]).unwrap_err();
        assert!(e.to_string().contains("ends at byte"), "{e}");
        assert!(parse_wrench_stamped(b"nope").is_err());
    }

    #[test]
    fn a_services_parts_are_its_own_kind_and_a_response_is_a_byte_and_a_string() {
        let text = hashed_text(&TRIGGER);
        assert!(
            text.contains("\"nested_type_name\": \"std_srvs/srv/Trigger_Request\""),
            "{text}"
        );
        assert!(text.contains("\"type_name\": \"service_msgs/msg/ServiceEventInfo\""));
        // char[16]: an array (48) of uint8 (3), capacity 16.
        assert!(
            text.contains("\"name\": \"client_gid\", \"type\": {\"type_id\": 51, \"capacity\": 16")
        );
        assert_eq!(dds_type_name(&TRIGGER), "std_srvs::srv::dds_::Trigger_");
        assert_eq!(
            trigger_response(true, "ok"),
            [0, 1, 0, 0, 1, 0, 0, 0, 3, 0, 0, 0, b'o', b'k', 0]
        );
        assert!(parse_attachment(&attachment(3, 4, &[9; 16])) == Ok((3, 4, [9; 16])));
        assert!(parse_attachment(&[0; 20]).is_err());
    }

    #[test]
    fn the_hashes_are_the_published_ones() {
        // std_msgs/msg/String.json of ROS 2's packages (`type_hashes`), and the key of a
        // public rmw_zenoh client's std_srvs/srv/Trigger service (tests/python/test_ros2.py
        // checks every type against rosbags' implementation).
        assert_eq!(
            type_hash(&STRING),
            "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert_eq!(
            type_hash(&TRIGGER),
            "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f"
        );
    }

    #[test]
    fn the_attachment_is_two_int64s_and_a_sized_gid() {
        let g = [7u8; 16];
        let a = attachment(5, -1, &g);
        assert_eq!(&a[..8], &[5, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&a[8..16], &[0xff; 8]);
        assert_eq!(a[16], 16);
        assert_eq!(&a[17..], &g);
    }
}
