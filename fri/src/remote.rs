//! The remote side of FRI (our side): a sans-IO session, in the manner of quinn-proto's
//! `Connection`.
//!
//! Call order, every time something happens:
//! 1. [`RemoteSession::handle_datagram`] with each received datagram and its source;
//! 2. [`RemoteSession::poll_transmit`] until it returns `None`, sending each datagram to
//!    the address it names; do this at once, before any slow work;
//! 3. [`RemoteSession::poll_event`] until it returns `None`;
//! 4. when no datagram arrives, [`RemoteSession::handle_timeout`] at the deadline given by
//!    [`RemoteSession::poll_timeout`].
//!
//! The session answers every valid measurement exactly once, echoing its `sendSeqCount`.
//! It mirrors the controller's command whenever it is not commanding (fri.md 7.6), so the
//! first command-mode set-point equals what the controller already commands.

use std::net::SocketAddr;
use std::time::Duration;

use nalgebra::Vector3;

use crate::convert::{Frame, frame_to_kuka, six_to_kuka};
use crate::datagram::{
    CmdFlags, Command, DecodeError, FriState, Header, Krl, Measurement, Quality,
};
use crate::events::EventQueue;
use crate::wire::{CMD_SIZE, JOINTS};

/// Time as a duration since an arbitrary origin; the caller's clock, or a virtual one.
pub type Time = Duration;

/// How we drive the arm (fri.md 5.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveMode {
    /// JNT_IMP with zero joint stiffness and damping plus additional joint torques:
    /// torque control, which realizes eq. (10) with the paper's D_d exactly.
    JointTorque,
    /// CART_IMP: commanded pose, Cartesian stiffness and normalised damping, additional
    /// TCP wrench.
    CartesianImpedance,
}

impl DriveMode {
    /// The fixed command flag set of the mode.
    pub fn flags(self) -> CmdFlags {
        match self {
            DriveMode::JointTorque => {
                CmdFlags::JNTPOS | CmdFlags::JNTTRQ | CmdFlags::JNTSTIFF | CmdFlags::JNTDAMP
            }
            DriveMode::CartesianImpedance => {
                CmdFlags::CARTPOS | CmdFlags::TCPFT | CmdFlags::CARTSTIFF | CmdFlags::CARTDAMP
            }
        }
    }

    /// KRL `$stiffness.strategy` of the mode.
    pub fn strategy(self) -> i32 {
        match self {
            DriveMode::JointTorque => 30,
            DriveMode::CartesianImpedance => 20,
        }
    }
}

/// Session settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RemoteConfig {
    /// How we drive the arm.
    pub mode: DriveMode,
    /// A fault is reported after this many periods without a valid measurement. Default 10.
    pub missing_periods: u32,
    /// The period assumed before the controller has told us its own. Default 1 ms.
    pub nominal_period: Duration,
    /// Cartesian stiffness sent while mirroring in CART_IMP, conventional order (x, y, z in
    /// N/m, about x, y, z in Nm/rad). Default 1000 N/m and 100 Nm/rad.
    pub hold_stiffness: [f64; 6],
    /// Normalised damping sent while mirroring in CART_IMP. Default 0.7.
    pub hold_damping: f64,
    /// Accept datagrams only from this address (the KRC's); `None` trusts the first valid
    /// sender. Default `None`.
    pub controller: Option<std::net::IpAddr>,
}

impl Default for RemoteConfig {
    fn default() -> Self {
        Self {
            mode: DriveMode::JointTorque,
            missing_periods: 10,
            nominal_period: Duration::from_millis(1),
            hold_stiffness: [1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0],
            hold_damping: 0.7,
            controller: None,
        }
    }
}

/// What the application wants the arm to do this period; applied only in command mode
/// with the drives on, otherwise the session mirrors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setpoint {
    /// Additional joint torques (torque mode), Nm.
    JointTorque {
        /// Per joint, A1..A6 order of fri.md 6.3.
        torque: [f64; JOINTS],
    },
    /// Cartesian impedance set-point.
    Cartesian {
        /// Commanded pose.
        frame: Frame,
        /// Stiffness, conventional order (x, y, z N/m; about x, y, z Nm/rad).
        stiffness: [f64; 6],
        /// Normalised damping, same order.
        damping: [f64; 6],
        /// Additional force, N, and torque about x, y, z, Nm.
        wrench: ([f64; 3], [f64; 3]),
    },
}

impl Setpoint {
    /// Whether every value is finite.
    pub fn is_finite(&self) -> bool {
        match self {
            Setpoint::JointTorque { torque } => torque.iter().all(|v| v.is_finite()),
            Setpoint::Cartesian {
                frame,
                stiffness,
                damping,
                wrench,
            } => {
                frame.rotation.iter().all(|v| v.is_finite())
                    && frame.translation.iter().all(|v| v.is_finite())
                    && stiffness
                        .iter()
                        .chain(damping)
                        .chain(&wrench.0)
                        .chain(&wrench.1)
                        .all(|v| v.is_finite())
            }
        }
    }
}

/// A set-point with a NaN or an infinity, refused by [`RemoteSession::set_setpoint`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NonFinite;

impl std::fmt::Display for NonFinite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a set-point with a non-finite value was refused (the session mirrors)")
    }
}

impl std::error::Error for NonFinite {}

/// What the session noticed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The first valid measurement arrived; we answer only this address from now on.
    Connected {
        /// The controller's address.
        peer: SocketAddr,
    },
    /// The controller's FRI state changed.
    StateChanged {
        /// Previous state.
        from: FriState,
        /// New state.
        to: FriState,
    },
    /// The controller fell from command to monitor mode on its own while we were
    /// commanding (quality, timing or a limit). The session mirrors again.
    FellBackToMonitor,
    /// Communication quality changed.
    QualityChanged {
        /// Previous quality.
        from: Quality,
        /// New quality.
        to: Quality,
    },
    /// Drive power went on or off.
    PowerChanged {
        /// Whether the drives are on.
        on: bool,
    },
    /// Measurements were lost: the controller's counter jumped.
    SequenceGap {
        /// Counter expected.
        expected: u16,
        /// Counter received.
        received: u16,
    },
    /// A duplicated or reordered (older) measurement was ignored, not answered.
    Stale {
        /// Its counter.
        seq: u16,
    },
    /// Bytes that are not a measurement datagram were dropped.
    Malformed(DecodeError),
    /// A datagram from another address than the controller's was dropped.
    ForeignSender {
        /// Its source.
        from: SocketAddr,
    },
    /// No valid measurement for `missing_periods` periods: a fault.
    MeasurementsMissing {
        /// Time since the last one.
        since: Duration,
    },
    /// Measurements flow again after [`Event::MeasurementsMissing`].
    MeasurementsResumed,
}

/// Counters for health reporting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Valid measurements received.
    pub received: u64,
    /// Commands sent.
    pub answered: u64,
    /// Measurements lost according to the controller's counter.
    pub lost: u64,
    /// Duplicated or reordered measurements ignored.
    pub stale: u64,
    /// Malformed datagrams dropped.
    pub malformed: u64,
    /// Datagrams from foreign addresses dropped.
    pub foreign: u64,
    /// Events dropped because nobody polled them.
    pub events_dropped: u64,
}

/// Why a request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionError {
    /// The command flag set (drive mode) may change only in monitor mode.
    ModeChangeInCommandMode,
}

impl std::fmt::Display for SessionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the drive mode can change only while the controller is in monitor mode")
    }
}

impl std::error::Error for SessionError {}

/// The remote FRI session. No sockets: bytes and time in, bytes and events out.
#[derive(Debug, Clone)]
pub struct RemoteSession {
    config: RemoteConfig,
    peer: Option<SocketAddr>,
    send_seq: u16,
    last: Option<Measurement>,
    last_rx: Option<Time>,
    reply_due: bool,
    setpoint: Option<Setpoint>,
    krl: Krl,
    missing: bool,
    counters: Counters,
    events: EventQueue<Event>,
}

/// A conventional six-vector (linear x, y, z; rotational about x, y, z) in KUKA's order.
fn six(v: &[f64; 6]) -> [f32; 6] {
    six_to_kuka(
        &Vector3::new(v[0], v[1], v[2]),
        &Vector3::new(v[3], v[4], v[5]),
    )
}

fn wrapping_newer(a: u16, b: u16) -> bool {
    // a is newer than b in u16 serial-number arithmetic.
    (a.wrapping_sub(b) as i16) > 0
}

impl RemoteSession {
    /// A session waiting for the controller's first datagram.
    pub fn new(config: RemoteConfig) -> Self {
        Self {
            config,
            peer: None,
            send_seq: 0,
            last: None,
            last_rx: None,
            reply_due: false,
            setpoint: None,
            krl: Krl::default(),
            missing: false,
            counters: Counters::default(),
            events: EventQueue::new(256),
        }
    }

    /// The controller's address, once known.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// The last valid measurement.
    pub fn measurement(&self) -> Option<&Measurement> {
        self.last.as_ref()
    }

    /// Counters.
    pub fn counters(&self) -> Counters {
        Counters {
            events_dropped: self.events.dropped(),
            ..self.counters
        }
    }

    /// The drive mode.
    pub fn mode(&self) -> DriveMode {
        self.config.mode
    }

    /// Whether set-points reach the arm now: command mode with the drives on.
    pub fn commanding(&self) -> bool {
        self.last
            .as_ref()
            .is_some_and(|m| m.state == FriState::Command && m.power != 0)
    }

    /// Whether measurements are missing (a fault until they resume).
    pub fn measurements_missing(&self) -> bool {
        self.missing
    }

    /// Changes the drive mode; refused in command mode (fri.md 5.6: flags change only in
    /// monitor mode).
    pub fn set_mode(&mut self, mode: DriveMode) -> Result<(), SessionError> {
        if self
            .last
            .as_ref()
            .is_some_and(|m| m.state == FriState::Command)
        {
            return Err(SessionError::ModeChangeInCommandMode);
        }
        self.config.mode = mode;
        self.setpoint = None;
        Ok(())
    }

    /// The set-point for the next answers; used only while commanding.
    ///
    /// A set-point with a non-finite value is never sent: it is refused, the session mirrors
    /// (holds) from the next answer on, and the caller should treat it as a fault.
    pub fn set_setpoint(&mut self, setpoint: Setpoint) -> Result<(), NonFinite> {
        if setpoint.is_finite() {
            self.setpoint = Some(setpoint);
            Ok(())
        } else {
            self.setpoint = None;
            Err(NonFinite)
        }
    }

    /// Drops the set-point: the session mirrors (holds) from the next answer on.
    pub fn clear_setpoint(&mut self) {
        self.setpoint = None;
    }

    /// The `$FRI_FRM_INT` values sent to the KRL program (index 0 is KRL index 1).
    pub fn set_krl_int(&mut self, index: usize, value: i32) {
        if let Some(slot) = self.krl.int.get_mut(index) {
            *slot = value;
        }
    }

    /// Feeds one received datagram from `from` at `now`. True when it was a new, valid
    /// measurement from the controller: only those count for the watchdog. A datagram from
    /// another address than [`RemoteConfig::controller`] (or, without one, than the first
    /// valid sender), a malformed one and a stale one are dropped and counted.
    pub fn handle_datagram(&mut self, now: Time, from: SocketAddr, bytes: &[u8]) -> bool {
        let foreign = match (self.peer, self.config.controller) {
            (Some(peer), _) => peer != from,
            (None, Some(ip)) => ip != from.ip(),
            (None, None) => false,
        };
        if foreign {
            self.counters.foreign += 1;
            self.events.push(Event::ForeignSender { from });
            return false;
        }
        let m = match Measurement::decode(bytes) {
            Ok(m) => m,
            Err(e) => {
                self.counters.malformed += 1;
                self.events.push(Event::Malformed(e));
                return false;
            }
        };
        if self.peer.is_none() {
            self.peer = Some(from);
            self.events.push(Event::Connected { peer: from });
        }
        if let Some(prev) = &self.last {
            let seq = m.header.send_seq;
            let last = prev.header.send_seq;
            if !wrapping_newer(seq, last) {
                self.counters.stale += 1;
                self.events.push(Event::Stale { seq });
                return false;
            }
            let expected = last.wrapping_add(1);
            if seq != expected {
                self.counters.lost += u64::from(seq.wrapping_sub(expected));
                self.events.push(Event::SequenceGap {
                    expected,
                    received: seq,
                });
            }
            if prev.state != m.state {
                self.events.push(Event::StateChanged {
                    from: prev.state,
                    to: m.state,
                });
                if prev.state == FriState::Command && self.setpoint.is_some() {
                    self.events.push(Event::FellBackToMonitor);
                }
            }
            if prev.state == FriState::Command && m.state != FriState::Command {
                // Whatever the reason, a new command phase starts from mirroring again.
                self.setpoint = None;
            }
            if prev.quality != m.quality {
                self.events.push(Event::QualityChanged {
                    from: prev.quality,
                    to: m.quality,
                });
            }
            if (prev.power != 0) != (m.power != 0) {
                self.events.push(Event::PowerChanged { on: m.power != 0 });
            }
        } else {
            self.events.push(Event::StateChanged {
                from: FriState::Off,
                to: m.state,
            });
        }
        if self.missing {
            self.missing = false;
            self.events.push(Event::MeasurementsResumed);
        }
        self.counters.received += 1;
        self.last = Some(m);
        self.last_rx = Some(now);
        self.reply_due = true;
        true
    }

    /// The answer to the last measurement, if one is due: encodes into `buf` and returns
    /// the destination and length. Exactly one answer per measurement.
    pub fn poll_transmit(
        &mut self,
        _now: Time,
        buf: &mut [u8; CMD_SIZE],
    ) -> Option<(SocketAddr, usize)> {
        if !self.reply_due {
            return None;
        }
        let (peer, m) = (self.peer?, self.last.as_ref()?);
        self.reply_due = false;
        self.send_seq = self.send_seq.wrapping_add(1);
        let command = self.build(m);
        command.encode(buf);
        self.counters.answered += 1;
        Some((peer, CMD_SIZE))
    }

    /// The command for measurement `m`: the set-point while commanding, the mirrored
    /// command of the controller otherwise.
    fn build(&self, m: &Measurement) -> Command {
        let mut mirror = [0f32; JOINTS];
        for (i, v) in mirror.iter_mut().enumerate() {
            *v = m.cmd_jnt_pos[i] + m.cmd_jnt_pos_fri_offset[i];
        }
        let mut c = Command {
            header: Header {
                send_seq: self.send_seq,
                refl_seq: m.header.send_seq,
                ..Header::default()
            },
            krl: self.krl,
            flags: self.config.mode.flags(),
            jnt_pos: mirror,
            ..Command::default()
        };
        let active = if m.state == FriState::Command && m.power != 0 {
            self.setpoint
        } else {
            None
        };
        match self.config.mode {
            DriveMode::JointTorque => {
                // Zero joint stiffness and damping: the added torque is the whole command.
                if let Some(Setpoint::JointTorque { torque }) = active {
                    for (o, t) in c.add_jnt_trq.iter_mut().zip(torque) {
                        *o = t as f32;
                    }
                }
            }
            DriveMode::CartesianImpedance => match active {
                Some(Setpoint::Cartesian {
                    frame,
                    stiffness,
                    damping,
                    wrench,
                }) => {
                    c.cart_pos = frame_to_kuka(&frame);
                    c.cart_stiffness = six(&stiffness);
                    c.cart_damping = six(&damping);
                    c.add_tcp_ft = six_to_kuka(&Vector3::from(wrench.0), &Vector3::from(wrench.1));
                }
                _ => {
                    // Mirror: the current commanded pose (fri.md 7.6 recommendation).
                    c.cart_pos = m.cmd_cart_pos;
                    c.cart_stiffness = six(&self.config.hold_stiffness);
                    c.cart_damping = [self.config.hold_damping as f32; 6];
                }
            },
        }
        c
    }

    /// When [`RemoteSession::handle_timeout`] should be called if nothing arrives.
    pub fn poll_timeout(&self) -> Option<Time> {
        let last = self.last_rx?;
        Some(last + self.period() * self.config.missing_periods)
    }

    /// The controller's period (its `desiredMsrSampleTime`), or the nominal one.
    pub fn period(&self) -> Duration {
        self.last
            .as_ref()
            .map(|m| m.desired_msr_sample_time)
            .filter(|t| t.is_finite() && *t > 0.0 && *t <= 1.0)
            .map_or(self.config.nominal_period, Duration::from_secs_f32)
    }

    /// Checks for missing measurements at `now`.
    pub fn handle_timeout(&mut self, now: Time) {
        if let (Some(deadline), Some(last)) = (self.poll_timeout(), self.last_rx)
            && now >= deadline
            && !self.missing
        {
            self.missing = true;
            self.setpoint = None;
            self.events
                .push(Event::MeasurementsMissing { since: now - last });
        }
    }

    /// The next event.
    pub fn poll_event(&mut self) -> Option<Event> {
        self.events.pop()
    }
}
