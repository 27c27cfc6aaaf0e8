//! The robot as the loop sees it: one narrow trait, implemented by the in-process simulator
//! and by the FRI link to a real KRC (or `phri krc-sim`).

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use control::{CartesianModel, Vec3};
use fri::drive::{OrientationHold, cartesian_inertia, torque_setpoint};
use fri::{CMD_SIZE, DriveMode, Event, FriState, RemoteConfig, RemoteSession};
use nalgebra::Matrix3;
use sim::{ArmParams, SimulatedArm, home, isir, limits_set_a};

use crate::core::{RobotState, StepOutput};
use crate::supervisor::JointObservation;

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

/// A force a browser applies to the simulated end-effector; it expires unless refreshed.
/// Written by one thread, read by the loop, without locks (a sequence lock).
#[derive(Debug, Default)]
pub struct VirtualForce {
    version: AtomicU64,
    x: AtomicU64,
    y: AtomicU64,
    z: AtomicU64,
    expires_ns: AtomicU64,
    now_ns: AtomicU64,
}

impl VirtualForce {
    /// Sets the force (N) until `expires` (ns since the link started).
    pub fn set(&self, f: [f64; 3], expires_ns: u64) {
        self.version.fetch_add(1, Ordering::AcqRel);
        self.x.store(f[0].to_bits(), Ordering::Relaxed);
        self.y.store(f[1].to_bits(), Ordering::Relaxed);
        self.z.store(f[2].to_bits(), Ordering::Relaxed);
        self.expires_ns.store(expires_ns, Ordering::Relaxed);
        self.version.fetch_add(1, Ordering::AcqRel);
    }

    /// Sets the force (N) for `ttl` from the link's current time.
    pub fn set_for(&self, f: [f64; 3], ttl: Duration) {
        let now = self.now_ns.load(Ordering::Acquire);
        self.set(f, now + ttl.as_nanos() as u64);
    }

    /// The link's clock, ns (written by the link each period).
    pub fn tick(&self, now_ns: u64) {
        self.now_ns.store(now_ns, Ordering::Release);
    }

    /// The force in effect at `now_ns`, zero when expired.
    pub fn get(&self, now_ns: u64) -> Vec3 {
        for _ in 0..8 {
            let v0 = self.version.load(Ordering::Acquire);
            if v0 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let f = Vec3::new(
                f64::from_bits(self.x.load(Ordering::Relaxed)),
                f64::from_bits(self.y.load(Ordering::Relaxed)),
                f64::from_bits(self.z.load(Ordering::Relaxed)),
            );
            let expires = self.expires_ns.load(Ordering::Relaxed);
            if self.version.load(Ordering::Acquire) == v0 {
                return if now_ns < expires && f.iter().all(|c| c.is_finite()) {
                    f
                } else {
                    Vec3::zeros()
                };
            }
        }
        Vec3::zeros()
    }
}

/// How the simulator is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// Absolute deadlines on the monotonic clock, one per period.
    RealTime,
    /// As fast as possible with a virtual clock (tests).
    Virtual,
}

/// The in-process LWR4+ simulator.
pub struct SimLink {
    arm: SimulatedArm,
    period: Duration,
    pacing: Pacing,
    start: Instant,
    deadline: Instant,
    periods: u64,
    push: Arc<VirtualForce>,
    f_h: Vec3,
    last_tau: [f64; 7],
    torque_limits: [f64; 7],
    torque_limited: u64,
    inject: (InjectedFault, u64),
}

impl SimLink {
    /// The simulator at home with `params`, paced as `pacing`.
    pub fn new(params: ArmParams, period: Duration, pacing: Pacing) -> Self {
        let now = Instant::now();
        Self {
            arm: SimulatedArm::new(isir(), limits_set_a(), params, home()),
            period,
            pacing,
            start: now,
            deadline: now,
            periods: 0,
            push: Arc::new(VirtualForce::default()),
            f_h: Vec3::zeros(),
            last_tau: [0.0; 7],
            torque_limits: limits_set_a().torque,
            torque_limited: 0,
            inject: (InjectedFault::None, 0),
        }
    }

    /// The joint torques the link sends at most (Nm; default the simulated arm's own).
    pub fn with_torque_limits(mut self, limits: [f64; 7]) -> Self {
        self.torque_limits = limits;
        self
    }

    /// Injects `fault` once `after` periods have run (tests of the loop's death).
    pub fn with_injected_fault(mut self, fault: InjectedFault, after: u64) -> Self {
        self.inject = (fault, after);
        self
    }

    /// The virtual force applied to the end-effector (for `cmd/virtual_force`).
    pub fn virtual_force(&self) -> Arc<VirtualForce> {
        self.push.clone()
    }

    /// Nanoseconds of simulated time since start (what `VirtualForce` expiry counts in).
    pub fn now_ns(&self) -> u64 {
        self.periods * self.period.as_nanos() as u64
    }
}

/// CLOCK_REALTIME in ns since the Unix epoch (a vDSO read: no system call, no allocation).
pub fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

fn sleep_until(deadline: Instant) {
    // Absolute deadline on CLOCK_MONOTONIC, as std's Instant uses: no drift.
    let now = Instant::now();
    if deadline <= now {
        return;
    }
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    let wait = deadline - now;
    let mut target_ns =
        ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128 + wait.as_nanos() as i128;
    let target = libc::timespec {
        tv_sec: (target_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: {
            target_ns %= 1_000_000_000;
            target_ns as libc::c_long
        },
    };
    loop {
        // SAFETY: the timespec is valid; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &target,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
    }
}

impl RobotLink for SimLink {
    fn next(&mut self) -> Result<Period, LinkError> {
        let mut wakeup_us = 0.0;
        if self.pacing == Pacing::RealTime {
            if self.periods == 0 {
                self.start = Instant::now();
                self.deadline = self.start;
            }
            self.deadline += self.period;
            sleep_until(self.deadline);
            wakeup_us = Instant::now()
                .saturating_duration_since(self.deadline)
                .as_secs_f64()
                * 1e6;
        }
        self.push.tick(self.now_ns());
        self.f_h = self.push.get(self.now_ns());
        let m = self.arm.measure(&self.f_h);
        self.periods += 1;
        let state = RobotState {
            t: self.periods as f64 * self.period.as_secs_f64(),
            stamp_ns: if self.pacing == Pacing::RealTime {
                wall_clock_ns()
            } else {
                0
            },
            dt: self.period.as_secs_f64(),
            p: m.p,
            v: m.v,
            f_ext: m.f_ext_hat,
            model: Some(CartesianModel {
                lambda: m.lambda,
                coriolis: Matrix3::zeros(),
            }),
            joints: Some(JointObservation {
                q: m.q.into(),
                qd: m.qd.into(),
                tau: self.last_tau,
            }),
            missed: 0,
            link_fault: m.torque_saturated.then_some("a joint torque saturated"),
            commandable: true,
        };
        let deadline = if self.pacing == Pacing::RealTime {
            self.deadline + self.period
        } else {
            Instant::now() + self.period
        };
        Ok(Period {
            state,
            deadline,
            wakeup_us,
        })
    }

    fn send(&mut self, out: &StepOutput) -> Result<(), LinkError> {
        match self.inject {
            (InjectedFault::Panic, after) if self.periods > after => {
                panic!("injected fault (sim.inject_fault = \"panic\") after {after} periods")
            }
            (InjectedFault::SendError, after) if self.periods > after => {
                return Err(LinkError::Io(std::io::Error::other(
                    "injected fault (sim.inject_fault = \"send_error\")",
                )));
            }
            _ => {}
        }
        let j = isir().jacobian(self.arm.q());
        let tau = j.fixed_rows::<3>(0).transpose() * out.f_c;
        let mut torque = [0.0; 7];
        for (o, t) in torque.iter_mut().zip(tau.iter()) {
            *o = *t;
        }
        // The joint torques F_c asks for stay inside the limit set: F_c is scaled, its
        // direction kept.
        let mut f_c = out.f_c;
        if let Some(scale) = limit_torques(&mut torque, &self.torque_limits) {
            self.torque_limited += 1;
            f_c *= scale;
        }
        self.last_tau = torque;
        self.arm.step(&f_c, &self.f_h, self.period.as_secs_f64());
        Ok(())
    }

    fn status(&self) -> LinkStatus {
        LinkStatus {
            quality: 3,
            state: 2,
            torque_limited: self.torque_limited,
            rejected: 0,
        }
    }

    fn is_simulated(&self) -> bool {
        true
    }
}

/// The robot PC's address on the network card dedicated to the KRC (docs/real-robot.md).
pub const DEFAULT_FRI_BIND: &str = "192.168.0.100:49938";
/// The KRC's real-time network address (`e=` in its vxwin.ini; docs/real-robot.md).
pub const DEFAULT_KRC_ADDRESS: &str = "192.168.0.10";

/// Settings of the FRI link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FriLinkConfig {
    /// Local address the socket binds: one network card, the one facing the KRC. Default
    /// [`DEFAULT_FRI_BIND`].
    pub bind: SocketAddr,
    /// The only source accepted; `None` trusts the first valid sender. Default
    /// [`DEFAULT_KRC_ADDRESS`].
    pub krc_address: Option<std::net::IpAddr>,
    /// The largest joint torques sent, Nm (scaled down, direction kept). Default the
    /// supervisor's `limits.joint_torque`.
    pub torque_limits: [f64; 7],
    /// How the arm is driven.
    pub mode: DriveMode,
    /// Orientation stiffness, Nm/rad (torque mode: computed at 1 kHz, keep it low). Default 10.
    pub rot_stiffness: f64,
    /// Orientation damping, Nm s/rad. Default 0.05.
    pub rot_damping: f64,
    /// Null-space joint damping, Nm s/rad. Default 0.5.
    pub null_damping: f64,
    /// Cut-off of the low-pass on the differentiated joint velocity, Hz. Default 50.
    pub velocity_cutoff_hz: f64,
}

impl Default for FriLinkConfig {
    fn default() -> Self {
        Self {
            bind: DEFAULT_FRI_BIND.parse().expect("a valid literal address"),
            krc_address: Some(
                DEFAULT_KRC_ADDRESS
                    .parse()
                    .expect("a valid literal address"),
            ),
            torque_limits: crate::supervisor::Limits::default().joint_torque,
            mode: DriveMode::JointTorque,
            rot_stiffness: 10.0,
            rot_damping: 0.05,
            null_damping: 0.5,
            velocity_cutoff_hz: 50.0,
        }
    }
}

/// The FRI link: a UDP socket and a [`RemoteSession`], paced by the controller's datagrams.
pub struct FriLink {
    socket: UdpSocket,
    session: RemoteSession,
    config: FriLinkConfig,
    start: Instant,
    hold: Option<OrientationHold>,
    /// The last measured joints and the measurement's sequence number.
    last_q: Option<(fri::convert::Joints, u16)>,
    /// Measurements read and handled in a batch with a newer one (never answered), total.
    coalesced: u64,
    qd: fri::convert::Joints,
    missed: u32,
    fault: Option<&'static str>,
    last_state: RobotState,
    renew_in: u32,
    torque_limited: u64,
    rejected: u64,
    buf: [u8; 2048],
}

impl FriLink {
    /// Binds the socket and requests command mode through the KRL hand-shake.
    pub fn bind(config: FriLinkConfig) -> Result<Self, LinkError> {
        let socket = UdpSocket::bind(config.bind).map_err(LinkError::Io)?;
        socket.set_nonblocking(true).map_err(LinkError::Io)?;
        let mut session = RemoteSession::new(RemoteConfig {
            mode: config.mode,
            controller: config.krc_address,
            ..RemoteConfig::default()
        });
        session.set_krl_int(0, 1);
        session.set_krl_int(1, config.mode.strategy());
        Ok(Self {
            socket,
            session,
            config,
            start: Instant::now(),
            hold: None,
            last_q: None,
            coalesced: 0,
            qd: fri::convert::Joints::zeros(),
            missed: 0,
            fault: None,
            last_state: RobotState::default(),
            renew_in: 0,
            torque_limited: 0,
            rejected: 0,
            buf: [0; 2048],
        })
    }

    /// Measurements that were superseded by a newer one in the socket before they were
    /// answered, since the link started.
    pub fn coalesced(&self) -> u64 {
        self.coalesced
    }

    /// The local address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Renews the request for command mode (after a fall-back the KRL program needs the
    /// request to leave 1 first): call on a fault reset.
    pub fn renew_request(&mut self) {
        self.session.set_krl_int(0, 0);
        self.renew_in = 20;
        self.fault = None;
    }

    fn wait(&mut self, timeout: Duration) -> Option<(usize, SocketAddr)> {
        let end = Instant::now() + timeout;
        loop {
            match self.socket.recv_from(&mut self.buf) {
                Ok(x) => return Some(x),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    let mut pfd = libc::pollfd {
                        fd: std::os::fd::AsRawFd::as_raw_fd(&self.socket),
                        events: libc::POLLIN,
                        revents: 0,
                    };
                    let left = end.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        return None;
                    }
                    // poll's timeout is in ms but it sleeps on high-resolution timers; round up.
                    let ms = left.as_micros().div_ceil(1000) as libc::c_int;
                    // SAFETY: one valid pollfd.
                    unsafe { libc::poll(&mut pfd, 1, ms) };
                }
                Err(_) => {
                    if Instant::now() >= end {
                        return None;
                    }
                }
            }
        }
    }
}

impl RobotLink for FriLink {
    fn next(&mut self) -> Result<Period, LinkError> {
        let period = self.session.period();
        if self.session.measurement().is_none() {
            // Not connected yet: nothing to control, nothing missing. Short waits, so that
            // the loop refuses commands at once meanwhile.
            if let Some((n, from)) = self.wait(Duration::from_millis(10))
                && !self
                    .session
                    .handle_datagram(self.start.elapsed(), from, &self.buf[..n])
            {
                self.rejected += 1;
            }
            return Err(LinkError::NotConnected);
        }
        // Only a new, valid measurement from the KRC ends the wait: a foreign, stale or
        // malformed datagram neither feeds the watchdog nor starts a period.
        let end = Instant::now() + period * 2;
        let mut valid = false;
        while !valid {
            let left = end.saturating_duration_since(Instant::now());
            let Some((n, from)) = (if left.is_zero() {
                None
            } else {
                self.wait(left)
            }) else {
                break;
            };
            valid = self
                .session
                .handle_datagram(self.start.elapsed(), from, &self.buf[..n]);
            if !valid {
                self.rejected += 1;
            }
        }
        if !valid {
            // A missing measurement: the loop still runs a period so the supervisor sees it.
            self.missed += 1;
            self.session.handle_timeout(self.start.elapsed());
            let mut state = self.last_state;
            state.missed = self.missed;
            state.t = self.start.elapsed().as_secs_f64();
            state.stamp_ns = wall_clock_ns();
            return Ok(Period {
                state,
                deadline: Instant::now() + period,
                wakeup_us: 0.0,
            });
        }
        let arrived = Instant::now();
        let now = arrived - self.start;
        if self.renew_in > 0 {
            self.renew_in -= 1;
            if self.renew_in == 0 {
                self.session.set_krl_int(0, 1);
            }
        }
        // Measurements that queued up while this thread was held off (a virtual machine's
        // CPU descheduled, say) are all handed to the session, which answers only the newest:
        // answering stale ones late would only delay the answer that still counts.
        while let Ok((n, from)) = self.socket.recv_from(&mut self.buf) {
            if self
                .session
                .handle_datagram(arrived - self.start, from, &self.buf[..n])
            {
                self.coalesced += 1;
            } else {
                self.rejected += 1;
            }
        }
        let was_commanding = self.session.commanding();
        while let Some(e) = self.session.poll_event() {
            match e {
                Event::FellBackToMonitor => self.fault = Some("FRI fell back to monitor mode"),
                Event::PowerChanged { on: false } if was_commanding => {
                    self.fault = Some("drives powered off")
                }
                _ => {}
            }
        }
        let Some(m) = self.session.measurement().copied() else {
            let mut state = self.last_state;
            state.missed = self.missed;
            return Ok(Period {
                state,
                deadline: arrived + period,
                wakeup_us: 0.0,
            });
        };
        self.missed = 0;
        let q = fri::drive::measured_joints(&m);
        let dt = period.as_secs_f64();
        let seq = m.header.send_seq;
        if let Some((q_prev, seq_prev)) = self.last_q {
            // Over the measurements actually between the two (lost or coalesced ones too).
            let steps = seq.wrapping_sub(seq_prev).clamp(1, 1000);
            let raw = (q - q_prev) / (dt * f64::from(steps));
            let alpha =
                1.0 - (-2.0 * std::f64::consts::PI * self.config.velocity_cutoff_hz * dt).exp();
            self.qd += (raw - self.qd) * alpha;
        }
        self.last_q = Some((q, seq));
        let frame = fri::convert::frame_from_kuka(&m.msr_cart_pos);
        if self.hold.is_none() {
            self.hold = Some(OrientationHold {
                rotation: frame.rotation,
                stiffness: self.config.rot_stiffness,
                damping: self.config.rot_damping,
            });
        }
        let j = fri::convert::jacobian_from_kuka(&m.jacobian);
        let v = j.fixed_rows::<3>(0) * self.qd;
        let (force, _) = fri::convert::six_from_kuka(&m.est_ext_tcp_ft);
        // The measured joint torques include gravity; the supervisor checks the torque the
        // arm must produce, which is what the KRC measures.
        let tau = fri::convert::joints_from_kuka(&m.msr_jnt_trq);
        let state = RobotState {
            t: now.as_secs_f64(),
            stamp_ns: wall_clock_ns(),
            dt,
            p: frame.translation,
            v,
            f_ext: force,
            model: Some(CartesianModel {
                lambda: cartesian_inertia(&m),
                coriolis: Matrix3::zeros(),
            }),
            joints: Some(JointObservation {
                q: q.into(),
                qd: self.qd.into(),
                tau: tau.into(),
            }),
            missed: 0,
            link_fault: self.fault,
            commandable: self.session.commanding(),
        };
        self.last_state = state;
        Ok(Period {
            state,
            deadline: arrived + period,
            wakeup_us: 0.0,
        })
    }

    fn send(&mut self, out: &StepOutput) -> Result<(), LinkError> {
        if let (Some(m), Some(hold)) = (self.session.measurement().copied(), self.hold) {
            if out.release || !self.session.commanding() {
                self.session.clear_setpoint();
            } else if self.config.mode == DriveMode::JointTorque {
                let mut setpoint =
                    torque_setpoint(&m, &out.f_c, &self.qd, &hold, self.config.null_damping);
                if let fri::Setpoint::JointTorque { torque } = &mut setpoint
                    && limit_torques(torque, &self.config.torque_limits).is_some()
                {
                    self.torque_limited += 1;
                }
                self.session.set_setpoint(setpoint);
            } else {
                // Cartesian impedance mode: the force is sent as the additional TCP force at
                // zero added stiffness, the pose being the measured one (the paper's spring
                // is inside F_c).
                self.session.set_setpoint(fri::Setpoint::Cartesian {
                    frame: fri::convert::Frame {
                        rotation: hold.rotation,
                        translation: fri::convert::frame_from_kuka(&m.msr_cart_pos).translation,
                    },
                    stiffness: [
                        0.0,
                        0.0,
                        0.0,
                        hold.stiffness,
                        hold.stiffness,
                        hold.stiffness,
                    ],
                    damping: [0.1, 0.1, 0.1, 0.7, 0.7, 0.7],
                    wrench: (out.f_c.into(), [0.0; 3]),
                });
            }
        }
        let mut buf = [0u8; CMD_SIZE];
        while let Some((to, len)) = self.session.poll_transmit(self.start.elapsed(), &mut buf) {
            self.socket
                .send_to(&buf[..len], to)
                .map_err(LinkError::Io)?;
        }
        Ok(())
    }

    fn status(&self) -> LinkStatus {
        self.session.measurement().map_or(
            LinkStatus {
                rejected: self.rejected,
                ..LinkStatus::default()
            },
            |m| LinkStatus {
                quality: m.quality.to_wire() as u8,
                state: match m.state {
                    FriState::Off => 0,
                    FriState::Monitor => 1,
                    FriState::Command => 2,
                },
                torque_limited: self.torque_limited,
                rejected: self.rejected,
            },
        )
    }

    fn is_simulated(&self) -> bool {
        false
    }

    fn reset(&mut self) {
        self.renew_request();
    }
}
