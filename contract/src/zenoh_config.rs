//! The `[zenoh]` section the bridge's and the server's configuration files share, and the
//! `zenoh::Config` it describes (docs/configuration.md).
//!
//! The two processes differ only in their defaults: the server is the router other machines
//! and the bridge connect to ([`ZenohSection::server_default`]), the bridge a client of it
//! ([`ZenohSection::bridge_default`]). A file's table overrides the defaults key by key.

use std::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Deserializer, Serialize};

/// How many batches a Zenoh link's data queue holds, in every configuration phri writes or
/// builds: Zenoh's maximum (its default is 2).
///
/// `state` is 1 kHz telemetry published with congestion control Drop: when a link's queue is
/// full a sample is dropped. Two batches are about 0.2 s of `state`; sixteen let a subscriber
/// or a router pause for about 1.5 s (a GC pause, a stalled virtual machine) before a sample
/// is lost, for about 1 MB per link. The router's queue towards a subscriber is the one a
/// slow subscriber fills, so the router's configuration needs it as much as the bridge's.
pub const DATA_TX_QUEUE_BATCHES: u32 = 16;

/// A Zenoh session's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZenohMode {
    /// Routes for others; what the server is by default, so one machine needs no zenohd.
    Router,
    /// Talks to peers and routers directly.
    Peer,
    /// Talks through one router only.
    Client,
}

impl ZenohMode {
    /// The name in Zenoh's configuration.
    pub fn as_str(self) -> &'static str {
        match self {
            ZenohMode::Router => "router",
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
        }
    }
}

impl fmt::Display for ZenohMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for ZenohMode {
    type Err = crate::UnknownName;
    fn from_str(s: &str) -> Result<Self, crate::UnknownName> {
        match s {
            "router" => Ok(ZenohMode::Router),
            "peer" => Ok(ZenohMode::Peer),
            "client" => Ok(ZenohMode::Client),
            other => Err(crate::UnknownName {
                what: "zenoh.mode",
                value: other.to_string(),
                expected: "router, peer or client",
            }),
        }
    }
}

/// `[zenoh]`, resolved against a process's defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ZenohSection {
    /// The session's mode.
    pub mode: ZenohMode,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Multicast scouting (off by default: unrelated processes on the network would find
    /// each other).
    pub multicast_scouting: bool,
    /// A full Zenoh configuration file (JSON5) used instead of the keys above: TLS,
    /// user/password, access control (docs/deployment.md).
    pub config_file: Option<PathBuf>,
    /// Open endpoints off loopback without the secured profile (`--insecure-zenoh`). Off by
    /// default: access to Zenoh is control of the robot.
    pub insecure: bool,
}

/// `[zenoh]` as a file writes it: every key optional.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohTable {
    /// `mode`: "router", "peer" or "client".
    pub mode: Option<String>,
    /// `listen`.
    pub listen: Option<Vec<String>>,
    /// `connect`.
    pub connect: Option<Vec<String>>,
    /// `multicast_scouting`.
    pub multicast_scouting: Option<bool>,
    /// `config_file`.
    pub config_file: Option<PathBuf>,
    /// `insecure`.
    pub insecure: Option<bool>,
}

/// Why the `[zenoh]` section does not make a Zenoh configuration.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ZenohConfigError {
    /// A key has a value Zenoh refuses.
    #[error("zenoh.{key}: {message}")]
    Value {
        /// The key, as in the file.
        key: &'static str,
        /// What Zenoh said.
        message: String,
    },
    /// The `config_file` could not be loaded.
    #[error("zenoh.config_file {path}: {message}")]
    File {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// An endpoint off loopback without the secured profile's protection.
    #[error(
        "zenoh: {endpoint} is reachable off loopback without {missing}, and access to Zenoh is \
         control of the robot: use a secured profile (`phri zenoh init DIR`, docs/deployment.md) \
         or, knowingly, --insecure-zenoh (zenoh.insecure = true)"
    )]
    Exposed {
        /// The endpoint (or "multicast scouting").
        endpoint: String,
        /// What it lacks: "TLS", "access control", ...
        missing: &'static str,
    },
}

impl ZenohSection {
    /// The server's: a router listening on `tcp/127.0.0.1:7447`, connecting nowhere.
    pub fn server_default() -> Self {
        Self {
            mode: ZenohMode::Router,
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            multicast_scouting: false,
            config_file: None,
            insecure: false,
        }
    }

    /// The bridge's: a client of the server's router on `tcp/127.0.0.1:7447`.
    ///
    /// A client, not a peer: a router forwards a client's publications and queryables to
    /// every session connected to it, peers included, while between two peers it brokers only
    /// when gossip tells it they cannot reach each other (docs/topics.md). As a client the
    /// bridge is seen by a stock session in any mode, talks through its router only, and
    /// never opens a link to another session that announces itself.
    pub fn bridge_default() -> Self {
        Self {
            mode: ZenohMode::Client,
            listen: Vec::new(),
            connect: vec!["tcp/127.0.0.1:7447".into()],
            multicast_scouting: false,
            config_file: None,
            insecure: false,
        }
    }

    /// These settings with the keys `table` sets replaced.
    pub fn with(mut self, table: ZenohTable) -> Result<Self, crate::UnknownName> {
        if let Some(m) = table.mode {
            self.mode = m.parse()?;
        }
        if let Some(l) = table.listen {
            self.listen = l;
        }
        if let Some(c) = table.connect {
            self.connect = c;
        }
        if let Some(m) = table.multicast_scouting {
            self.multicast_scouting = m;
        }
        if table.config_file.is_some() {
            self.config_file = table.config_file;
        }
        if let Some(i) = table.insecure {
            self.insecure = i;
        }
        Ok(self)
    }

    /// One line for logs and `--check`: the mode and endpoints, or the file.
    pub fn describe(&self) -> String {
        match &self.config_file {
            Some(f) => format!("zenoh from {}", f.display()),
            None => format!(
                "zenoh {} listen {:?} connect {:?}",
                self.mode, self.listen, self.connect
            ),
        }
    }

    /// The Zenoh configuration these settings describe, refused when it is reachable off
    /// loopback without TLS, user/password authentication and access control (see
    /// [`exposure`]) unless [`Self::insecure`] is set.
    ///
    /// A client waits for its router for as long as it takes: Zenoh's own default for a
    /// client (`connect.timeout_ms` 0) gives up at once when the router is not there yet, which
    /// a robot PC that boots first, or a container started with its router, would hit. The
    /// value is replaced by -1 (retry forever), whatever the file says.
    #[cfg(feature = "zenoh")]
    pub fn config(&self) -> Result<zenoh::Config, ZenohConfigError> {
        let mut c = self.unchecked_config()?;
        if !self.insecure
            && let Some((endpoint, missing)) = exposure(&c)
        {
            return Err(ZenohConfigError::Exposed { endpoint, missing });
        }
        if c.get_json("mode").ok().as_deref() == Some("\"client\"") {
            c.insert_json5("connect/timeout_ms", "-1")
                .map_err(|e| ZenohConfigError::Value {
                    key: "mode",
                    message: format!("connect.timeout_ms: {e}"),
                })?;
        }
        Ok(c)
    }

    #[cfg(feature = "zenoh")]
    fn unchecked_config(&self) -> Result<zenoh::Config, ZenohConfigError> {
        if let Some(path) = &self.config_file {
            return zenoh::Config::from_file(path).map_err(|e| ZenohConfigError::File {
                path: path.display().to_string(),
                message: e.to_string(),
            });
        }
        let mut c = zenoh::Config::default();
        for (key, zenoh_key, value) in [
            ("mode", "mode", json(self.mode.as_str())),
            ("listen", "listen/endpoints", json(&self.listen)),
            ("connect", "connect/endpoints", json(&self.connect)),
            (
                "multicast_scouting",
                "scouting/multicast/enabled",
                json(&self.multicast_scouting),
            ),
            (
                "multicast_scouting",
                "scouting/gossip/enabled",
                json(&false),
            ),
            (
                "mode",
                "transport/link/tx/queue/size/data",
                json(&DATA_TX_QUEUE_BATCHES),
            ),
        ] {
            c.insert_json5(zenoh_key, &value)
                .map_err(|e| ZenohConfigError::Value {
                    key,
                    message: e.to_string(),
                })?;
        }
        Ok(c)
    }
}

/// The first way `c` lets someone off this host in unprotected: an endpoint and what it
/// lacks, or `None` when everything it listens on or connects to is loopback, or protected.
///
/// - A listening endpoint off loopback needs TLS (or QUIC, which is TLS), a user/password
///   dictionary and access control that denies by default: whoever connects is someone the
///   rules name, over an encrypted link.
/// - A connecting endpoint off loopback needs TLS and a user and password of its own: the
///   session proves who it is to a router that checks.
/// - Multicast scouting announces the session to the whole network; it is refused outright.
///
/// Loopback means `localhost`, `127.0.0.0/8` and `::1`; a host name is not loopback (it may
/// resolve anywhere), and neither are the wildcards `0.0.0.0` and `[::]`.
#[cfg(feature = "zenoh")]
pub fn exposure(c: &zenoh::Config) -> Option<(String, &'static str)> {
    let get = |key: &str| -> serde_json::Value {
        c.get_json(key)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(serde_json::Value::Null)
    };
    let set = |key: &str| !get(key).is_null();
    let mode = get("mode").as_str().unwrap_or("peer").to_string();
    // Zenoh's endpoints are a list or one list per mode.
    let endpoints = |key: &str| -> Vec<String> {
        let v = get(key);
        let list = match &v {
            serde_json::Value::Object(m) => m.get(&mode).cloned().unwrap_or_default(),
            other => other.clone(),
        };
        serde_json::from_value(list).unwrap_or_default()
    };
    if get("scouting/multicast/enabled").as_bool().unwrap_or(true) {
        return Some(("multicast scouting".into(), "a network to itself"));
    }
    for e in endpoints("listen/endpoints") {
        if is_loopback(&e) {
            continue;
        }
        if !is_tls(&e) {
            return Some((e, "TLS"));
        }
        if !set("transport/auth/usrpwd/dictionary_file") {
            return Some((
                e,
                "user/password authentication (transport.auth.usrpwd.dictionary_file)",
            ));
        }
        if !(get("access_control/enabled").as_bool() == Some(true)
            && get("access_control/default_permission").as_str() == Some("deny"))
        {
            return Some((e, "access control denying by default (access_control)"));
        }
    }
    for e in endpoints("connect/endpoints") {
        if is_loopback(&e) {
            continue;
        }
        if !is_tls(&e) {
            return Some((e, "TLS"));
        }
        if !(set("transport/auth/usrpwd/user") && set("transport/auth/usrpwd/password")) {
            return Some((e, "a user and password (transport.auth.usrpwd)"));
        }
    }
    None
}

/// `tls/...` or `quic/...`.
#[cfg(feature = "zenoh")]
fn is_tls(endpoint: &str) -> bool {
    matches!(endpoint.split('/').next(), Some("tls" | "quic"))
}

/// Whether an endpoint (`proto/host:port[?meta][#config]`) only reaches this host.
pub fn is_loopback(endpoint: &str) -> bool {
    let Some((proto, rest)) = endpoint.split_once('/') else {
        return false;
    };
    if proto.starts_with("unixsock") {
        return true;
    }
    let address = rest.split(['?', '#']).next().unwrap_or("");
    let host = match address.rsplit_once(':') {
        Some((h, port)) if !port.contains(']') => h,
        _ => address,
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.eq_ignore_ascii_case("localhost") {
        return true;
    }
    host.parse::<std::net::IpAddr>()
        .map(|ip| ip.is_loopback())
        .unwrap_or(false)
}

/// A value as JSON text, escaped by serde_json (an endpoint may hold any character).
#[cfg(feature = "zenoh")]
fn json<T: Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "null".into())
}

fn section<'de, D: Deserializer<'de>>(
    d: D,
    defaults: ZenohSection,
) -> Result<ZenohSection, D::Error> {
    let table = ZenohTable::deserialize(d)?;
    defaults.with(table).map_err(serde::de::Error::custom)
}

/// `#[serde(deserialize_with = "contract::zenoh_config::server_section", default =
/// "contract::ZenohSection::server_default")]` for a server's `[zenoh]`.
pub fn server_section<'de, D: Deserializer<'de>>(d: D) -> Result<ZenohSection, D::Error> {
    section(d, ZenohSection::server_default())
}

/// As [`server_section`], with the bridge's defaults.
pub fn bridge_section<'de, D: Deserializer<'de>>(d: D) -> Result<ZenohSection, D::Error> {
    section(d, ZenohSection::bridge_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_overrides_key_by_key() {
        let t = ZenohTable {
            connect: Some(vec!["tcp/zenohd:7447".into()]),
            ..ZenohTable::default()
        };
        let s = ZenohSection::server_default().with(t).unwrap();
        assert_eq!(s.mode, ZenohMode::Router);
        assert_eq!(s.listen, vec!["tcp/127.0.0.1:7447".to_string()]);
        assert_eq!(s.connect, vec!["tcp/zenohd:7447".to_string()]);
        let bad = ZenohTable {
            mode: Some("hub".into()),
            ..ZenohTable::default()
        };
        let e = ZenohSection::bridge_default()
            .with(bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("zenoh.mode") && e.contains("hub"), "{e}");
    }

    #[cfg(feature = "zenoh")]
    #[test]
    fn endpoints_are_escaped_not_pasted() {
        // A quote in an endpoint must reach Zenoh as part of the endpoint, not end the JSON
        // string and make a second one.
        let mut s = ZenohSection::bridge_default();
        s.connect = vec!["tcp/127.0.0.1:7447\",\"x".into()];
        let c = s.config().unwrap();
        let endpoints: Vec<String> =
            serde_json::from_str(&c.get_json("connect/endpoints").unwrap()).unwrap();
        assert_eq!(endpoints, s.connect, "one endpoint, quotes and all");
        assert!(ZenohSection::server_default().config().is_ok());
    }

    #[test]
    fn loopback_is_the_loopback_addresses_only() {
        for e in [
            "tcp/127.0.0.1:7447",
            "tcp/127.3.2.1:7447",
            "tcp/localhost:7447",
            "tcp/[::1]:7447",
            "tls/localhost:7447?iface=lo",
            "unixsock-stream//tmp/z.sock",
        ] {
            assert!(is_loopback(e), "{e}");
        }
        for e in [
            "tcp/0.0.0.0:7447",
            "tcp/[::]:7447",
            "tcp/192.168.0.10:7447",
            "tcp/zenohd:7447",
            "tcp/127.0.0.1.example.com:7447",
            "garbage",
        ] {
            assert!(!is_loopback(e), "{e}");
        }
    }

    #[cfg(feature = "zenoh")]
    #[test]
    fn off_loopback_without_the_secured_profile_is_refused() {
        let mut s = ZenohSection::server_default();
        s.listen = vec!["tcp/0.0.0.0:7447".into()];
        let e = s.config().unwrap_err().to_string();
        assert!(
            e.contains("tcp/0.0.0.0:7447") && e.contains("TLS") && e.contains("--insecure-zenoh"),
            "{e}"
        );
        assert!(!e.contains('\n'), "one line: {e}");
        s.insecure = true;
        assert!(s.config().is_ok(), "the explicit insecure mode opens it");

        let mut b = ZenohSection::bridge_default();
        b.connect = vec!["tcp/zenohd:7447".into()];
        assert!(
            b.config()
                .unwrap_err()
                .to_string()
                .contains("tcp/zenohd:7447")
        );
        let mut b = ZenohSection::bridge_default();
        b.multicast_scouting = true;
        assert!(b.config().unwrap_err().to_string().contains("multicast"));
    }

    #[cfg(feature = "zenoh")]
    #[test]
    fn a_file_needs_tls_passwords_and_access_control_to_listen_off_loopback() {
        let dir = std::env::temp_dir().join(format!("phri-zexp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, text: &str| {
            let p = dir.join(name);
            std::fs::write(&p, text).unwrap();
            ZenohSection {
                config_file: Some(p),
                ..ZenohSection::server_default()
            }
        };
        let no_scouting = "scouting: { multicast: { enabled: false } }";
        let cases = [
            // Zenoh's own defaults: multicast on, a router on every interface.
            ("{}", Some("multicast")),
            (
                &*format!("{{ mode: 'router', {no_scouting} }}"),
                Some("tcp/[::]:7447"),
            ),
            (
                &*format!(
                    "{{ mode: 'router', listen: {{ endpoints: ['tls/0.0.0.0:1'] }}, {no_scouting} }}"
                ),
                Some("dictionary_file"),
            ),
            (
                &*format!(
                    "{{ mode: 'router', listen: {{ endpoints: ['tls/0.0.0.0:1'] }}, {no_scouting},
                       transport: {{ auth: {{ usrpwd: {{ dictionary_file: 'u.txt' }} }} }} }}"
                ),
                Some("access control"),
            ),
            (
                &*format!(
                    "{{ mode: 'router', listen: {{ endpoints: ['tls/0.0.0.0:1'] }}, {no_scouting},
                       transport: {{ auth: {{ usrpwd: {{ dictionary_file: 'u.txt' }} }} }},
                       access_control: {{ enabled: true, default_permission: 'deny' }} }}"
                ),
                None,
            ),
            (
                &*format!(
                    "{{ mode: 'peer', listen: {{ endpoints: [] }}, connect: {{ endpoints: ['tls/robot-pc:1'] }}, {no_scouting} }}"
                ),
                Some("a user and password"),
            ),
            (
                &*format!(
                    "{{ mode: 'peer', listen: {{ endpoints: ['tcp/127.0.0.1:0'] }}, connect: {{ endpoints: ['tcp/localhost:1'] }}, {no_scouting} }}"
                ),
                None,
            ),
        ];
        for (i, (text, expected)) in cases.iter().enumerate() {
            let got = write(&format!("{i}.json5"), text)
                .config()
                .err()
                .map(|e| e.to_string());
            match (expected, &got) {
                (None, None) => {}
                (Some(want), Some(e)) if e.contains(want) => {}
                _ => panic!("case {i} {text}: expected {expected:?}, got {got:?}"),
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
