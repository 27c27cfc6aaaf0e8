//! The bridge's configuration: what serde reads from TOML, then a checked form (the two
//! stages of STYLE.md 8). Every error names the key.

use std::fmt;
use std::net::SocketAddr;
use std::time::Duration;

pub use contract::{RobotId, ZenohMode, ZenohSection};
use control::{ControllerParams, TeleopParams, ValidParams};
use fri::DriveMode;
use serde::Deserialize;

use crate::link::{FriLinkConfig, InjectedFault};
use crate::runtime::RealTime;
use crate::supervisor::Limits;

/// Which robot link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The in-process LWR4+ simulator, paced by the bridge's clock.
    Sim,
    /// FRI 1.0 over UDP: a real KRC or `phri krc-sim`, paced by its datagrams.
    Fri,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default = "default_robot")]
    robot: String,
    #[serde(default = "default_backend")]
    backend: Backend,
    #[serde(default)]
    fri: FriSection,
    #[serde(default)]
    sim: SimSection,
    #[serde(default)]
    realtime: RealtimeSection,
    #[serde(default)]
    recordings: RecordingsSection,
    #[serde(default)]
    controller: ControllerParams,
    #[serde(default)]
    limits: Limits,
    #[serde(default)]
    teleop: TeleopParams,
    #[serde(
        default = "ZenohSection::bridge_default",
        deserialize_with = "contract::zenoh_config::bridge_section"
    )]
    zenoh: ZenohSection,
}

fn default_robot() -> String {
    "lwr".into()
}
fn default_backend() -> Backend {
    Backend::Sim
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct FriSection {
    #[serde(alias = "listen")]
    bind: String,
    krc_address: String,
    mode: String,
    rot_stiffness: f64,
    rot_damping: f64,
    null_damping: f64,
    velocity_cutoff_hz: f64,
}

impl Default for FriSection {
    fn default() -> Self {
        let d = FriLinkConfig::default();
        Self {
            bind: d.bind.to_string(),
            krc_address: d.krc_address.map_or("any".into(), |a| a.to_string()),
            mode: "torque".into(),
            rot_stiffness: d.rot_stiffness,
            rot_damping: d.rot_damping,
            null_damping: d.null_damping,
            velocity_cutoff_hz: d.velocity_cutoff_hz,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct SimSection {
    friction: f64,
    force_noise: f64,
    seed: u64,
    period_ms: u64,
    inject_fault: String,
    inject_after_ms: u64,
}

impl Default for SimSection {
    fn default() -> Self {
        Self {
            friction: 0.05,
            force_noise: 1.5,
            seed: 1,
            period_ms: 1,
            inject_fault: "none".into(),
            inject_after_ms: 0,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RecordingsSection {
    dir: String,
    keep: usize,
    max_mb: u64,
    inject_write_delay_ms: u64,
}

impl Default for RecordingsSection {
    fn default() -> Self {
        Self {
            dir: "recordings".into(),
            keep: 64,
            max_mb: 2048,
            inject_write_delay_ms: 0,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RealtimeSection {
    priority: i32,
    cpu: i64,
    lock_memory: bool,
}

impl Default for RealtimeSection {
    fn default() -> Self {
        Self {
            priority: 80,
            cpu: -1,
            lock_memory: true,
        }
    }
}

/// Simulator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Residual friction fraction, [0, 1].
    pub friction: f64,
    /// Force-sensor noise, N.
    pub force_noise: f64,
    /// Noise seed.
    pub seed: u64,
    /// Control period.
    pub period: Duration,
    /// A fault injected on purpose (tests of the loop's death), and after how many periods.
    pub inject: (InjectedFault, u64),
}

/// The checked configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeConfig {
    /// Robot id; Zenoh keys live under `phri/<robot>/`.
    pub robot: RobotId,
    /// The robot link.
    pub backend: Backend,
    /// FRI link settings.
    pub fri: FriLinkConfig,
    /// Simulator settings.
    pub sim: SimConfig,
    /// Real-time scheduling.
    pub realtime: RealTime,
    /// Where finished recordings wait for the server (`<recordings.dir>/<robot>`).
    pub recordings: crate::recordings::StoreConfig,
    /// Controller parameters.
    pub controller: ValidParams,
    /// Supervisor limits.
    pub limits: Limits,
    /// The remote operator's port (`teleop`).
    pub teleop: TeleopParams,
    /// Zenoh settings.
    pub zenoh: ZenohSection,
}

/// A configuration that could not be used; the message names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Not TOML, or not this file's shape (an unknown key, a value of the wrong type): the
    /// TOML parser's message, on one line.
    #[error("{0}")]
    Syntax(String),
    /// A key whose value is outside what it allows.
    #[error("{key} = {value} is invalid: {allowed}")]
    Invalid {
        /// The key, dotted (`fri.mode`).
        key: String,
        /// The value given.
        value: String,
        /// What it allows.
        allowed: String,
    },
    /// A controller parameter out of its range (`[controller]`).
    #[error("controller.{0}")]
    Controller(control::ParamError),
    /// A supervisor limit out of its range or above its ceiling (`[limits]`).
    #[error("limits.{0}")]
    Limits(crate::supervisor::InvalidLimit),
    /// A teleoperation parameter out of its range (`[teleop]`).
    #[error("{0}")]
    Teleop(control::ParamError),
}

fn invalid(key: &str, value: impl fmt::Display, allowed: &str) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

impl BridgeConfig {
    /// Parses and checks TOML text.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let f: File = toml::from_str(text)
            .map_err(|e| ConfigError::Syntax(e.to_string().trim().replace('\n', " ")))?;
        let robot = RobotId::new(&f.robot).map_err(|_| {
            invalid(
                "robot",
                &f.robot,
                "1-64 letters, digits, '_' and '-' (it is a Zenoh key segment)",
            )
        })?;
        let controller = ValidParams::new(f.controller).map_err(ConfigError::Controller)?;
        f.limits.validate().map_err(ConfigError::Limits)?;
        f.teleop.validate().map_err(ConfigError::Teleop)?;
        if f.teleop.max_force > f.limits.max_external_force {
            return Err(invalid(
                "teleop.max_force",
                f.teleop.max_force,
                &format!(
                    "at most limits.max_external_force = {} N",
                    f.limits.max_external_force
                ),
            ));
        }
        let bind: SocketAddr = f.fri.bind.parse().map_err(|_| {
            invalid(
                "fri.bind",
                &f.fri.bind,
                "the address of the network card facing the KRC, like 192.168.0.100:49938",
            )
        })?;
        let krc_address = match f.fri.krc_address.as_str() {
            "any" => None,
            a => Some(a.parse::<std::net::IpAddr>().map_err(|_| {
                invalid(
                    "fri.krc_address",
                    a,
                    "the KRC's IP address, like 192.168.0.10 (or \"any\": trust the first sender)",
                )
            })?),
        };
        let inject = match f.sim.inject_fault.as_str() {
            "none" => InjectedFault::None,
            "panic" => InjectedFault::Panic,
            "send_error" => InjectedFault::SendError,
            "hang" => InjectedFault::Hang,
            other => {
                return Err(invalid(
                    "sim.inject_fault",
                    other,
                    "\"none\", \"panic\", \"send_error\" or \"hang\"",
                ));
            }
        };
        let mode = match f.fri.mode.as_str() {
            "torque" => DriveMode::JointTorque,
            "cartesian" => DriveMode::CartesianImpedance,
            other => return Err(invalid("fri.mode", other, "\"torque\" or \"cartesian\"")),
        };
        for (key, v, lo, hi) in [
            ("fri.rot_stiffness", f.fri.rot_stiffness, 0.0, 1000.0),
            ("fri.rot_damping", f.fri.rot_damping, 0.0, 100.0),
            ("fri.null_damping", f.fri.null_damping, 0.0, 100.0),
            (
                "fri.velocity_cutoff_hz",
                f.fri.velocity_cutoff_hz,
                1.0,
                500.0,
            ),
            ("sim.friction", f.sim.friction, 0.0, 1.0),
            ("sim.force_noise", f.sim.force_noise, 0.0, 50.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(invalid(key, v, &format!("in [{lo}, {hi}]")));
            }
        }
        if !(1..=100).contains(&f.sim.period_ms) {
            return Err(invalid("sim.period_ms", f.sim.period_ms, "in [1, 100]"));
        }
        if !(0..=99).contains(&f.realtime.priority) {
            return Err(invalid(
                "realtime.priority",
                f.realtime.priority,
                "0 (normal scheduler) to 99",
            ));
        }
        if f.realtime.cpu < -1 {
            return Err(invalid(
                "realtime.cpu",
                f.realtime.cpu,
                "a CPU index, or -1 for no pinning",
            ));
        }
        if !(1..=10_000).contains(&f.recordings.keep) {
            return Err(invalid(
                "recordings.keep",
                f.recordings.keep,
                "in [1, 10000]",
            ));
        }
        if !(1..=1_000_000).contains(&f.recordings.max_mb) {
            return Err(invalid(
                "recordings.max_mb",
                f.recordings.max_mb,
                "in [1, 1000000]",
            ));
        }
        if f.recordings.inject_write_delay_ms > 60_000 {
            return Err(invalid(
                "recordings.inject_write_delay_ms",
                f.recordings.inject_write_delay_ms,
                "in [0, 60000]",
            ));
        }
        let recordings = crate::recordings::StoreConfig {
            dir: match f.recordings.dir.as_str() {
                "" => None,
                d => Some(std::path::Path::new(d).join(robot.as_str())),
            },
            keep: f.recordings.keep,
            max_bytes: f.recordings.max_mb << 20,
            write_delay: std::time::Duration::from_millis(f.recordings.inject_write_delay_ms),
        };
        if f.zenoh.mode == ZenohMode::Router {
            return Err(invalid(
                "zenoh.mode",
                f.zenoh.mode,
                "\"peer\" or \"client\" (the server or zenohd is the router)",
            ));
        }
        Ok(Self {
            robot,
            backend: f.backend,
            fri: FriLinkConfig {
                bind,
                krc_address,
                torque_limits: f.limits.joint_torque,
                mode,
                rot_stiffness: f.fri.rot_stiffness,
                rot_damping: f.fri.rot_damping,
                null_damping: f.fri.null_damping,
                velocity_cutoff_hz: f.fri.velocity_cutoff_hz,
            },
            sim: SimConfig {
                friction: f.sim.friction,
                force_noise: f.sim.force_noise,
                seed: f.sim.seed,
                period: Duration::from_millis(f.sim.period_ms),
                inject: (inject, f.sim.inject_after_ms / f.sim.period_ms.max(1)),
            },
            realtime: RealTime {
                priority: (f.realtime.priority > 0).then_some(f.realtime.priority),
                cpu: usize::try_from(f.realtime.cpu).ok(),
                lock_memory: f.realtime.lock_memory,
            },
            recordings,
            controller,
            limits: f.limits,
            teleop: f.teleop,
            zenoh: f.zenoh,
        })
    }
}
