//! KUKA's Fast Research Interface 1.0 (LWR4+, KRC 2 lr) as a sans-IO protocol, after
//! shared/specs/fri.md.
//!
//! What it is: the codec of both datagrams ([`Measurement`], [`Command`]), the one place
//! where KUKA's orderings become conventional vectors ([`convert`]), the remote-side
//! session ([`RemoteSession`]) and the controller-side session a simulated KRC uses
//! ([`KrcSession`]). What it is not: it opens no socket, reads no clock and spawns no
//! thread; bytes and time go in, bytes, commands and events come out. Nothing from the
//! network can panic it.

pub mod convert;
mod datagram;
pub mod drive;
mod events;
mod krc;
mod remote;
mod wire;

pub use datagram::{
    CmdFlags, Command, ControlScheme, DecodeError, FriState, Header, Krl, Measurement, Quality,
    Statistics,
};
pub use krc::{
    Applied, KrcConfig, KrcEvent, KrcSession, PROTECTIVE_HOLD, PROTECTIVE_HOLD_STATUS,
    QualityThresholds, RobotData,
};
pub use remote::{
    Counters, DriveMode, Event, NonFinite, RemoteConfig, RemoteSession, SessionError, Setpoint,
    Time,
};
pub use wire::{CMD_ID, CMD_SIZE, JOINTS, KRL_SIZE, MSR_ID, MSR_SIZE};
