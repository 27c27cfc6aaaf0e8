//! The server's configuration (config/server.toml). Every key has a documented default; an
//! invalid file gives one message naming the key.

use std::net::SocketAddr;
use std::path::PathBuf;

pub use contract::{ZenohMode, ZenohSection};
use serde::Deserialize;

/// What is wrong with a configuration: one line naming the key and the allowed values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ConfigError(String);

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// HTTP side.
    pub http: HttpSection,
    /// Where the data lives.
    pub storage: StorageSection,
    /// The Zenoh session: by default a router on `tcp/127.0.0.1:7447`
    /// ([`ZenohSection::server_default`]), so one machine needs no zenohd.
    #[serde(deserialize_with = "contract::zenoh_config::server_section")]
    pub zenoh: ZenohSection,
    /// The robots' side.
    pub robots: RobotsSection,
    /// The workspace demonstrations must stay in.
    pub workspace: WorkspaceSection,
    /// What one request or client may cost.
    pub limits: LimitsSection,
    /// The live Foxglove server.
    pub foxglove: FoxgloveSection,
    /// The robots as ROS 2 topics, over rmw_zenoh's wire format.
    pub ros2: Ros2Section,
}

/// `[ros2]`: every live robot as ROS 2 topics on the server's Zenoh session, in rmw_zenoh's
/// key expressions, liveliness tokens and CDR (docs/ros2.md), for `ros2 topic echo`, RViz
/// and rosbag2 with `RMW_IMPLEMENTATION=rmw_zenoh_cpp`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Section {
    /// Publish the topics. Default true.
    pub enabled: bool,
    /// The ROS domain (`ROS_DOMAIN_ID`), 0-232. Default 0.
    pub domain_id: u32,
    /// Rate of every topic but `robot_description`, Hz (1-1000). Default 100.
    pub rate_hz: u32,
    /// Take commands from ROS 2: the services `start_cycle` and `stop` (`std_srvs/Trigger`)
    /// and the operator's force on `operator_force` (`geometry_msgs/WrenchStamped`, as
    /// teleop: deadman, cap, tank). Default false: the face only publishes.
    pub commands: bool,
}

impl Default for Ros2Section {
    fn default() -> Self {
        Self {
            enabled: true,
            domain_id: contract::ros2::DEFAULT_DOMAIN_ID,
            rate_hz: 100,
            commands: false,
        }
    }
}

/// `[foxglove]`: the Foxglove WebSocket server (docs/server.md), for the Foxglove app's live
/// view of every robot: the state in plots, the arm in 3-D.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FoxgloveSection {
    /// Address to listen on; `""` turns it off. Default `127.0.0.1:8765`, Foxglove's own.
    pub listen: String,
    /// Rate of every topic, Hz (1-1000). Default 250.
    pub rate_hz: u32,
    /// Listen off loopback: then only over TLS (`tls_certificate`, `tls_private_key`) and
    /// with a single-use ticket per connection (`POST /api/tickets {"path": "/foxglove"}`,
    /// `wss://HOST:PORT/?ticket=...`). Default false: an address off loopback is refused.
    pub public: bool,
    /// The origins a browser page may connect from; a connection with another `Origin` is
    /// refused 403 (a client without one, the desktop app or a script, is not a page).
    /// Default `["https://app.foxglove.dev"]`.
    pub allowed_origins: Vec<String>,
    /// The PEM certificate chain the server presents (TLS, required off loopback).
    pub tls_certificate: Option<std::path::PathBuf>,
    /// Its PEM private key.
    pub tls_private_key: Option<std::path::PathBuf>,
}

impl Default for FoxgloveSection {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:8765".into(),
            rate_hz: 250,
            public: false,
            allowed_origins: vec!["https://app.foxglove.dev".into()],
            tls_certificate: None,
            tls_private_key: None,
        }
    }
}

impl FoxgloveSection {
    /// The address to listen on, `None` when off; refused off loopback unless `public`.
    pub fn address(&self) -> Result<Option<SocketAddr>, ConfigError> {
        if self.listen.is_empty() {
            return Ok(None);
        }
        let a: SocketAddr = self.listen.parse().map_err(|e| {
            ConfigError(format!(
                "foxglove.listen = {:?}: {e} (an address and port, or \"\" for off)",
                self.listen
            ))
        })?;
        if !a.ip().is_loopback() && !self.public {
            return Err(ConfigError(format!(
                "foxglove.listen = {a} is off loopback, where anyone reaching it would see every \
                 robot's state; set foxglove.public = true, with foxglove.tls_certificate and \
                 foxglove.tls_private_key, to serve it over TLS with a ticket per connection"
            )));
        }
        if self.tls_certificate.is_some() != self.tls_private_key.is_some() {
            return Err(ConfigError(
                "foxglove.tls_certificate and foxglove.tls_private_key go together".into(),
            ));
        }
        if !a.ip().is_loopback() && self.tls_certificate.is_none() {
            return Err(ConfigError(format!(
                "foxglove.listen = {a} is off loopback without TLS: set foxglove.tls_certificate \
                 and foxglove.tls_private_key (a PEM certificate chain and its key)"
            )));
        }
        for o in &self.allowed_origins {
            if !(o.starts_with("http://") || o.starts_with("https://")) || o.ends_with('/') {
                return Err(ConfigError(format!(
                    "foxglove.allowed_origins: {o:?} is not an origin (scheme://host[:port], no path)"
                )));
            }
        }
        Ok(Some(a))
    }
}

/// `[limits]`: what one request or client may cost; each refusal is a problem naming its key
/// in `limit`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitsSection {
    /// WebSocket stream clients at once. Default 32; the next gets 503.
    pub stream_clients: usize,
    /// Highest `hz` a stream client may ask for. Default 250 (the dashboard asks 100).
    pub stream_hz: u32,
    /// How long one message to a stream client may take to send, ms; a slower client is
    /// disconnected. Default 2000.
    pub stream_send_timeout_ms: u64,
    /// Longest demonstration, s. Default 600 (10 min).
    pub demonstration_duration_s: f64,
    /// Most samples in a demonstration. Default 600000 (10 min at 1 kHz).
    pub demonstration_samples: usize,
    /// Most kernels of a model. Default 1000.
    pub kernels: usize,
    /// Longest training, s: then the worker is cancelled and the request answered 503.
    /// Default 60.
    pub training_s: f64,
    /// Trainings at once (uploads' and retrainings', automatic ones included). Default 2;
    /// the next is answered 429 with `Retry-After`, and the server stays responsive: each
    /// training holds one of the blocking pool's threads, never the request threads.
    pub trainings: usize,
}

impl Default for LimitsSection {
    fn default() -> Self {
        Self {
            stream_clients: 32,
            stream_hz: 250,
            stream_send_timeout_ms: 2000,
            demonstration_duration_s: 600.0,
            demonstration_samples: 600_000,
            kernels: 1000,
            training_s: 60.0,
            trainings: 2,
        }
    }
}

/// `[http]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HttpSection {
    /// Address to listen on. Default 127.0.0.1:8080.
    pub listen: SocketAddr,
    /// The bearer token for mutating requests. Default none: the PHRI_TOKEN environment
    /// variable, else the token stored in the data directory, else a new one generated at
    /// the first start, stored there and printed once.
    pub token: Option<String>,
    /// Read-only requests from loopback need no token. Default true; from other addresses
    /// they always need it.
    pub open_reads_on_loopback: bool,
    /// Largest request body, bytes. Default 8 MiB (a 13.7 s demonstration at 1 kHz is about
    /// 0.6 MB of CSV).
    pub body_limit: usize,
    /// Rate of the dashboard's state stream, Hz (1-1000). Default 100.
    pub stream_hz: u32,
    /// Host names (with the port, as a browser sends `Host`) the server answers to besides
    /// IP addresses and `localhost`: a request naming another host is refused, so a DNS name
    /// rebound to this machine reaches nothing. Default none.
    pub allowed_hosts: Vec<String>,
    /// Origins (`http://host:port`) besides the server's own that may open the stream and
    /// send mutating requests (a dashboard served elsewhere). Default none.
    pub allowed_origins: Vec<String>,
    /// Serve the dashboard from this directory (a built `dashboard/dist`) instead of the
    /// copy embedded in the binary at build time: for working on the dashboard without
    /// rebuilding the server. Default unset (the embedded copy).
    pub dashboard_dir: Option<PathBuf>,
    /// The PEM certificate chain of HTTPS: with it (and `tls_private_key`) the REST API and
    /// the dashboard are served over TLS only, with HSTS. Required off loopback unless
    /// `insecure`. `phri zenoh init` issues one (`http.pem`).
    pub tls_certificate: Option<PathBuf>,
    /// Its PEM private key (`http-key.pem`).
    pub tls_private_key: Option<PathBuf>,
    /// Serve plain HTTP off loopback (`--insecure-http`): the token and everything else then
    /// cross the network readable. Default false: the server refuses to start so.
    pub insecure: bool,
    /// How long a browser session lasts, s (1-604800): the dashboard's cookie
    /// (`POST /api/session`), after which the page asks for the token again. Default 28800
    /// (8 hours).
    pub session_s: u64,
}

/// `[storage]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StorageSection {
    /// The data directory: `phri.sqlite3`, `runs/*.mcap`, `token`. Default `data`.
    pub data_dir: PathBuf,
}

/// `[robots]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotsSection {
    /// How long a robot may take to answer a command, ms. Default 3000; then 504. At least
    /// 1500: a bridge drops a command it could not apply within 1 s and answers within 1.2 s,
    /// so a command the server reported as timed out never runs later.
    pub timeout_ms: u64,
    /// After a cycle in which the user intervened, train the next model from it and load it
    /// for the next cycle. Default false.
    pub auto_retrain: bool,
}

/// `[workspace]`: demonstrations outside this box are refused (m, robot base frame).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorkspaceSection {
    /// Lower corner. Default (-0.95, -0.95, 0.05), the bridge's own box.
    pub min: [f64; 3],
    /// Upper corner. Default (0.95, 0.95, 1.25).
    pub max: [f64; 3],
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            http: HttpSection::default(),
            storage: StorageSection::default(),
            zenoh: ZenohSection::server_default(),
            robots: RobotsSection::default(),
            workspace: WorkspaceSection::default(),
            limits: LimitsSection::default(),
            foxglove: FoxgloveSection::default(),
            ros2: Ros2Section::default(),
        }
    }
}

impl Default for HttpSection {
    fn default() -> Self {
        Self {
            listen: SocketAddr::from(([127, 0, 0, 1], 8080)),
            token: None,
            open_reads_on_loopback: true,
            body_limit: 8 << 20,
            stream_hz: 100,
            allowed_hosts: Vec::new(),
            allowed_origins: Vec::new(),
            dashboard_dir: None,
            tls_certificate: None,
            tls_private_key: None,
            insecure: false,
            session_s: 28_800,
        }
    }
}

impl Default for StorageSection {
    fn default() -> Self {
        Self {
            data_dir: PathBuf::from("data"),
        }
    }
}

impl Default for RobotsSection {
    fn default() -> Self {
        Self {
            timeout_ms: 3000,
            auto_retrain: false,
        }
    }
}

impl Default for WorkspaceSection {
    fn default() -> Self {
        let l = bridge_limits_box();
        Self { min: l.0, max: l.1 }
    }
}

fn bridge_limits_box() -> ([f64; 3], [f64; 3]) {
    ([-0.95, -0.95, 0.05], [0.95, 0.95, 1.25])
}

impl ServerConfig {
    /// Parses and checks a TOML text.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let c: ServerConfig = toml::from_str(text).map_err(|e| {
            let e = e.to_string();
            ConfigError(e.lines().collect::<Vec<_>>().join(" "))
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Checks values toml cannot.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.foxglove.address()?;
        if !(1..=1000).contains(&self.foxglove.rate_hz) {
            return Err(ConfigError(format!(
                "foxglove.rate_hz = {} is outside [1, 1000]",
                self.foxglove.rate_hz
            )));
        }
        if !(1..=1000).contains(&self.ros2.rate_hz) {
            return Err(ConfigError(format!(
                "ros2.rate_hz = {} is outside [1, 1000]",
                self.ros2.rate_hz
            )));
        }
        if self.ros2.domain_id > 232 {
            return Err(ConfigError(format!(
                "ros2.domain_id = {} is outside [0, 232]",
                self.ros2.domain_id
            )));
        }
        if !(1..=1000).contains(&self.http.stream_hz) {
            return Err(ConfigError(format!(
                "http.stream_hz = {} is outside [1, 1000]",
                self.http.stream_hz
            )));
        }
        if self.http.body_limit < 1024 {
            return Err(ConfigError(format!(
                "http.body_limit = {} is below 1024 bytes",
                self.http.body_limit
            )));
        }
        if let Some(t) = &self.http.token
            && t.len() < 16
        {
            return Err(ConfigError(
                "http.token must be at least 16 characters".into(),
            ));
        }
        if !(1500..=60_000).contains(&self.robots.timeout_ms) {
            return Err(ConfigError(format!(
                "robots.timeout_ms = {} is outside [1500, 60000] (a bridge answers every command within 1.2 s: applied, refused or expired)",
                self.robots.timeout_ms
            )));
        }
        let l = &self.limits;
        let checks: [(&str, f64, f64, f64); 8] = [
            (
                "limits.stream_clients",
                l.stream_clients as f64,
                1.0,
                10_000.0,
            ),
            ("limits.stream_hz", f64::from(l.stream_hz), 1.0, 1000.0),
            (
                "limits.stream_send_timeout_ms",
                l.stream_send_timeout_ms as f64,
                10.0,
                60_000.0,
            ),
            (
                "limits.demonstration_duration_s",
                l.demonstration_duration_s,
                0.1,
                86_400.0,
            ),
            (
                "limits.demonstration_samples",
                l.demonstration_samples as f64,
                10.0,
                1e8,
            ),
            ("limits.kernels", l.kernels as f64, 2.0, 5000.0),
            ("limits.training_s", l.training_s, 0.1, 3600.0),
            ("limits.trainings", l.trainings as f64, 1.0, 64.0),
        ];
        for (key, v, lo, hi) in checks {
            if !(v.is_finite() && lo <= v && v <= hi) {
                return Err(ConfigError(format!("{key} = {v} is outside [{lo}, {hi}]")));
            }
        }
        let h = &self.http;
        if !(1..=604_800).contains(&h.session_s) {
            return Err(ConfigError(format!(
                "http.session_s = {} is outside [1, 604800]",
                h.session_s
            )));
        }
        if h.tls_certificate.is_some() != h.tls_private_key.is_some() {
            return Err(ConfigError(
                "http.tls_certificate and http.tls_private_key go together".into(),
            ));
        }
        if !h.listen.ip().is_loopback() && h.tls_certificate.is_none() && !h.insecure {
            return Err(ConfigError(format!(
                "http.listen = {} is off loopback over plain HTTP, where the token and every \
                 answer cross the network readable: set http.tls_certificate and \
                 http.tls_private_key (`phri zenoh init` issues http.pem and http-key.pem), or \
                 --insecure-http (http.insecure = true) for a network that is the robot's alone",
                h.listen
            )));
        }
        if self.http.stream_hz > l.stream_hz {
            return Err(ConfigError(format!(
                "http.stream_hz = {} is above limits.stream_hz = {}",
                self.http.stream_hz, l.stream_hz
            )));
        }
        for o in &self.http.allowed_origins {
            if !(o.starts_with("http://") || o.starts_with("https://")) || o.ends_with('/') {
                return Err(ConfigError(format!(
                    "http.allowed_origins: {o:?} is not an origin (scheme://host[:port], no path)"
                )));
            }
        }
        for i in 0..3 {
            let (lo, hi) = (self.workspace.min[i], self.workspace.max[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(ConfigError(format!(
                    "workspace.min[{i}] = {lo} must be finite and below workspace.max[{i}] = {hi}"
                )));
            }
        }
        Ok(())
    }

    /// The Zenoh configuration this file describes.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, contract::ZenohConfigError> {
        self.zenoh.config()
    }
}
