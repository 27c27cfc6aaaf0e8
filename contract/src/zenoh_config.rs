//! The `[zenoh]` section the bridge's and the server's configuration files share, and the
//! `zenoh::Config` it describes (docs/configuration.md).
//!
//! The two processes differ only in their defaults: the server is the router other machines
//! and the bridge connect to ([`ZenohSection::server_default`]), the bridge a peer of it
//! ([`ZenohSection::bridge_default`]). A file's table overrides the defaults key by key.

use std::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Deserializer, Serialize};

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
        }
    }

    /// The bridge's: a peer connecting to the server's router on `tcp/127.0.0.1:7447`.
    pub fn bridge_default() -> Self {
        Self {
            mode: ZenohMode::Peer,
            listen: Vec::new(),
            connect: vec!["tcp/127.0.0.1:7447".into()],
            multicast_scouting: false,
            config_file: None,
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

    /// The Zenoh configuration these settings describe.
    #[cfg(feature = "zenoh")]
    pub fn config(&self) -> Result<zenoh::Config, ZenohConfigError> {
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
            // `state` is 1 kHz telemetry published with congestion control Drop. Zenoh's
            // default data queue holds two batches (~0.2 s of `state`); sixteen, its maximum,
            // let a subscriber or router pause for about 1.5 s (a GC pause, a stalled VM)
            // before samples are dropped, for about 1 MB per link.
            ("mode", "transport/link/tx/queue/size/data", json(&16)),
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
}
