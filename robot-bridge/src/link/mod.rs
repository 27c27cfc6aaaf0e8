//! The robot as the loop sees it: one narrow trait ([`RobotLink`]), implemented by the
//! in-process simulator ([`SimLink`], `link/sim.rs`) and by the FRI link to a real KRC or
//! `phri krc-sim` ([`FriLink`], `link/fri.rs`); `link/clock.rs` holds the OS timing both
//! need.

mod clock;
mod fri;
mod sim;

pub use clock::wall_clock_ns;
pub use fri::{DEFAULT_FRI_BIND, DEFAULT_KRC_ADDRESS, FriLink, FriLinkConfig};
pub use sim::{Pacing, SimLink, VirtualForce};

use std::time::Instant;

use crate::core::{RobotState, StepOutput};

/// Why the link could not deliver a period.
#[derive(Debug)]
pub enum LinkError {
    /// The socket failed.
    Io(std::io::Error),
    /// No measurement has ever arrived (the controller is not sending yet); the loop waits.
    NotConnected,
}

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkError::Io(e) => write!(f, "robot link: {e}"),
            LinkError::NotConnected => f.write_str("robot link: no measurement yet"),
        }
    }
}

impl std::error::Error for LinkError {}

/// One period's measurement and its timing.
#[derive(Debug, Clone, Copy)]
pub struct Period {
    /// What the robot reports.
    pub state: RobotState,
    /// When the period's command is due (sim: the deadline; FRI: arrival + period).
    pub deadline: Instant,
    /// Wake-up latency, us (sim: actual wake-up minus the deadline; FRI: 0).
    pub wakeup_us: f64,
}

/// The link's view of the robot's interface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStatus {
    /// 0 unacceptable .. 3 perfect (FRI quality); 3 for the simulator.
    pub quality: u8,
    /// 0 off, 1 monitor, 2 command; 2 for the simulator.
    pub state: u8,
    /// Periods whose joint torques were scaled down to the limits, total.
    pub torque_limited: u64,
    /// Datagrams that were not a new measurement from the KRC (foreign sender, stale,
    /// malformed), total; 0 for the simulator.
    pub rejected: u64,
}

/// Scales `tau` down, direction kept, so that no joint exceeds its limit; the factor applied
/// (below 1) when it had to.
pub fn limit_torques(tau: &mut [f64; 7], limits: &[f64; 7]) -> Option<f64> {
    let ratio = tau
        .iter()
        .zip(limits)
        .map(|(t, l)| t.abs() / l)
        .fold(0.0f64, f64::max);
    (ratio > 1.0).then(|| {
        for t in tau.iter_mut() {
            *t /= ratio;
        }
        1.0 / ratio
    })
}

/// A fault the simulator injects on purpose, to test that a dying loop says so
/// (`sim.inject_fault`; never on the FRI backend).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InjectedFault {
    /// None (the default).
    #[default]
    None,
    /// The loop panics.
    Panic,
    /// Sending the command fails as a socket would.
    SendError,
    /// The loop hangs: the link's `send` never returns (the watchdog's test).
    Hang,
}

/// The robot, one period at a time. `next` blocks until the period's measurement; `send`
/// must follow at once with the period's command.
pub trait RobotLink: Send {
    /// The next period's measurement.
    fn next(&mut self) -> Result<Period, LinkError>;
    /// This period's command.
    fn send(&mut self, out: &StepOutput) -> Result<(), LinkError>;
    /// Interface status for health reports.
    fn status(&self) -> LinkStatus;
    /// Whether this is the simulator (virtual forces are accepted only there).
    fn is_simulated(&self) -> bool;
    /// Called after a fault was reset: FRI renews its request for command mode.
    fn reset(&mut self) {}
}
