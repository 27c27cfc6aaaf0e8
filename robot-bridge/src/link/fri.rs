//! The FRI 1.0 link to a KUKA KRC (or `phri krc-sim`): one UDP socket on the card facing the
//! controller, a sans-IO [`RemoteSession`], and the drive that turns the loop's Cartesian
//! force into joint torques or a Cartesian impedance set-point.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use control::{CartesianModel, PoseInput};
use fri::drive::{OrientationHold, TaskModel, hold_moment, rotational_damping, wrench_setpoint};
use fri::{CMD_SIZE, DriveMode, Event, FriState, RemoteConfig, RemoteSession};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

use super::clock::wall_clock_ns;
use super::{LinkError, LinkStatus, Period, RobotLink, limit_torques};
use crate::core::{RobotState, RotationBound, StepOutput};
use crate::supervisor::JointObservation;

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

impl FriLinkConfig {
    /// What this link bounds the controller's rotational gains to
    /// ([`crate::CoreConfig::rotation_bound`]): in torque mode the bridge computes the moment
    /// once a period, which link 7 bounds (`rot_stiffness`, `rot_damping`,
    /// docs/real-robot.md); in Cartesian impedance mode the KRC evaluates the rotational
    /// impedance itself, and nothing is bounded here.
    pub fn rotation_bound(&self) -> Option<RotationBound> {
        (self.mode == DriveMode::JointTorque).then_some(RotationBound {
            stiffness: self.rot_stiffness,
            damping: self.rot_damping,
        })
    }
}

/// KUKA's normalised damping of the link's orientation hold in Cartesian impedance mode, the
/// value public LWR programs use (specs/fri.md 8).
const HOLD_DAMPING_RATIO: f64 = 0.7;

/// Periods in monitor mode with the drives on, after a reset's renewed request, before the
/// request is renewed again: a renewal made while the KRC still falls back (a drive error
/// lasting past the reset) is lost, as its program disarms at every period of the error.
const RENEW_AFTER: u32 = 500;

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
    /// After a reset, periods left before the request is renewed again if the KRC is still
    /// in monitor mode with its drives on (0: not waiting for command mode).
    awaiting: u32,
    torque_limited: u64,
    rejected: u64,
    /// The protective stop handed the arm to the KRC's hold; until the next reset.
    handed_over: bool,
    /// The task model of the measurement with this sequence number: one mass-matrix
    /// factorisation a period serves the state's inertia and the set-point's.
    task: Option<(u16, TaskModel)>,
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
            awaiting: 0,
            torque_limited: 0,
            rejected: 0,
            handed_over: false,
            task: None,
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

    /// The task model of measurement `m`: the one `next` made for it, or a new one.
    fn task_model(&mut self, m: &fri::Measurement) -> TaskModel {
        let seq = m.header.send_seq;
        match self.task {
            Some((s, task)) if s == seq => task,
            _ => {
                let task = TaskModel::new(m);
                self.task = Some((seq, task));
                task
            }
        }
    }

    /// A set-point the session refused as non-finite: the mirror goes out instead, and the
    /// next period's state reports the fault, so the core's protective stop follows.
    fn refuse_non_finite(&mut self, sent: Result<(), fri::NonFinite>) {
        if sent.is_err() {
            self.fault = Some("a non-finite command was computed and not sent");
        }
    }

    /// Renews the request for command mode (after a fall-back the KRL program needs the
    /// request to leave 1 first): call on a fault reset.
    pub fn renew_request(&mut self) {
        self.session.set_krl_int(0, 0);
        self.renew_in = 20;
        self.awaiting = RENEW_AFTER;
        self.fault = None;
        self.handed_over = false;
    }

    /// Waits up to two periods for the next valid measurement from the KRC: a foreign, stale
    /// or malformed datagram neither feeds the watchdog nor starts a period. `Some` is the
    /// period to run without one.
    fn await_measurement(&mut self, period: Duration) -> Option<Period> {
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
            state.link_interrupted = None;
            // Nothing is measured, so nothing may be wound up meanwhile.
            state.commandable = false;
            state.t = self.start.elapsed().as_secs_f64();
            state.stamp_ns = wall_clock_ns();
            return Some(Period {
                state,
                deadline: Instant::now() + period,
                wakeup_us: 0.0,
            });
        }
        None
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
            // the loop refuses commands at once meanwhile. The first valid measurement starts
            // the first period: a missing one reported before any was measured would hand
            // the supervisor a state never measured (the origin, a workspace fault).
            let first = match self.wait(Duration::from_millis(10)) {
                Some((n, from)) => {
                    let valid =
                        self.session
                            .handle_datagram(self.start.elapsed(), from, &self.buf[..n]);
                    self.rejected += u64::from(!valid);
                    valid
                }
                None => false,
            };
            if !first || self.session.measurement().is_none() {
                return Err(LinkError::NotConnected);
            }
        } else if let Some(missing) = self.await_measurement(period) {
            return Ok(missing);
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
        let mut interrupted = None;
        while let Some(e) = self.session.poll_event() {
            match e {
                Event::FellBackToMonitor => interrupted = Some("FRI fell back to monitor mode"),
                Event::PowerChanged { on: false } if was_commanding => {
                    self.fault = Some("drives powered off")
                }
                _ => {}
            }
        }
        let Some(m) = self.session.measurement().copied() else {
            let mut state = self.last_state;
            state.missed = self.missed;
            state.link_interrupted = interrupted;
            return Ok(Period {
                state,
                deadline: arrived + period,
                wakeup_us: 0.0,
            });
        };
        self.missed = 0;
        if self.awaiting > 0 && self.renew_in == 0 {
            if m.state == FriState::Command && m.power != 0 {
                self.awaiting = 0;
            } else if m.state == FriState::Monitor && m.power != 0 {
                self.awaiting -= 1;
                if self.awaiting == 0 {
                    self.renew_request();
                }
            }
        }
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
        let (force, moment) = fri::convert::six_from_kuka(&m.est_ext_tcp_ft);
        // The controller commands the orientation during a cycle: in Cartesian impedance mode
        // the KRC holds its q_d at k_c + beta k_r; in torque mode the bridge sends its moment,
        // with the gains scaled into the bound of `rotation_bound` (the core does that).
        let pose = Some(PoseInput {
            q: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                frame.rotation,
            )),
            w: j.fixed_rows::<3>(3) * self.qd,
            m_ext: moment,
        });
        // The measured joint torques include gravity; the supervisor checks the torque the
        // arm must produce, which is what the KRC measures.
        let tau = fri::convert::joints_from_kuka(&m.msr_jnt_trq);
        // Made afresh for every measurement; `send` reuses it for the same one.
        let task = TaskModel::new(&m);
        self.task = Some((m.header.send_seq, task));
        let state = RobotState {
            t: now.as_secs_f64(),
            stamp_ns: wall_clock_ns(),
            dt,
            p: frame.translation,
            v,
            f_ext: force,
            model: Some(CartesianModel {
                lambda: task.translational_inertia(),
                coriolis: Matrix3::zeros(),
            }),
            pose,
            joints: Some(JointObservation {
                q: q.into(),
                qd: self.qd.into(),
                tau: tau.into(),
            }),
            missed: 0,
            link_fault: self.fault,
            link_interrupted: interrupted,
            commandable: self.session.commanding(),
            operator: None,
            operator_delay_ms: None,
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
            let task = self.task_model(&m);
            // The protective stop at rest: the KRL program takes the arm into the KRC's own
            // position hold (`$FRI_FRM_INT[1] = 3`); meanwhile, and while the arm is still
            // braked, the stop's force goes out as any other period's.
            if out.hand_over && !self.handed_over {
                self.session.set_krl_int(0, fri::PROTECTIVE_HOLD);
                self.renew_in = 0;
                self.awaiting = 0;
                self.handed_over = true;
            }
            if !self.session.commanding() {
                // The KRC does not listen: the mirror, and the orientation hold re-seated
                // where the flange is, so command mode begins from the measured pose.
                self.session.clear_setpoint();
                if let Some(h) = self.hold.as_mut() {
                    h.rotation = fri::convert::frame_from_kuka(&m.msr_cart_pos).rotation;
                }
            } else if self.config.mode == DriveMode::JointTorque {
                // During a cycle the controller's moment m_c; otherwise the link's hold, which
                // follows the flange while the controller commands it, so a cycle's end holds
                // where it left it.
                // The operator's force, if any, as a hand's: with the moment that keeps it
                // from turning the flange (`hand_moment`).
                let hand = task.hand_moment(&out.f_op);
                let moment = match &out.pose {
                    Some(pose) => {
                        if let Some(h) = self.hold.as_mut() {
                            h.rotation = fri::convert::frame_from_kuka(&m.msr_cart_pos).rotation;
                        }
                        pose.m_c
                    }
                    None => hold_moment(&m, &self.qd, &hold),
                };
                let mut setpoint = wrench_setpoint(
                    &m,
                    &out.f_c,
                    &(moment + hand),
                    &self.qd,
                    self.config.null_damping,
                );
                if let fri::Setpoint::JointTorque { torque } = &mut setpoint
                    && limit_torques(torque, &self.config.torque_limits).is_some()
                {
                    self.torque_limited += 1;
                }
                let sent = self.session.set_setpoint(setpoint);
                self.refuse_non_finite(sent);
            } else {
                // Cartesian impedance mode: the force is sent as the additional TCP force at
                // zero added stiffness, the pose being the measured one (the paper's spring
                // is inside F_c). During a cycle the orientation is the controller's: its q_d
                // at k_c + beta k_r, and its damping d as KUKA's normalised ratio per axis
                // (`rotational_damping`), with the damping of omega_d (which KUKA's damper,
                // acting on the measured velocity, leaves out) and what the ratio's clamp
                // cannot express as an additional moment. Otherwise the link's hold, which
                // follows the flange while the controller commands it, so a cycle's end holds
                // where it left it.
                let measured = fri::convert::frame_from_kuka(&m.msr_cart_pos);
                let (rotation, k_r, xi, moment) = match &out.pose {
                    Some(pose) => {
                        if let Some(h) = self.hold.as_mut() {
                            h.rotation = measured.rotation;
                        }
                        let w = fri::convert::jacobian_from_kuka(&m.jacobian).fixed_rows::<3>(3)
                            * self.qd;
                        let (xi, rest) =
                            rotational_damping(&task, pose.stiffness, pose.damping, &w);
                        (
                            pose.q_d.to_rotation_matrix().into_inner(),
                            pose.stiffness,
                            xi,
                            (pose.w_d * pose.damping + rest).into(),
                        )
                    }
                    None => (
                        hold.rotation,
                        hold.stiffness,
                        [HOLD_DAMPING_RATIO; 3],
                        [0.0; 3],
                    ),
                };
                let sent = self.session.set_setpoint(fri::Setpoint::Cartesian {
                    frame: fri::convert::Frame {
                        rotation,
                        translation: measured.translation,
                    },
                    stiffness: [0.0, 0.0, 0.0, k_r, k_r, k_r],
                    damping: [0.1, 0.1, 0.1, xi[0], xi[1], xi[2]],
                    // The operator's force as a hand's, as in torque mode.
                    wrench: (
                        out.f_c.into(),
                        (nalgebra::Vector3::from(moment) + task.hand_moment(&out.f_op)).into(),
                    ),
                });
                self.refuse_non_finite(sent);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A KRC that sends one measurement of the flange at (0.4, 0.1, 0.6) m, then nothing.
    #[test]
    fn the_first_measurement_is_a_period_and_a_silence_after_it_reports_it_not_the_origin() {
        let mut link = FriLink::bind(FriLinkConfig {
            bind: "127.0.0.1:0".parse().unwrap(),
            krc_address: Some("127.0.0.1".parse().unwrap()),
            ..FriLinkConfig::default()
        })
        .unwrap();
        let to = link.local_addr().unwrap();
        assert!(matches!(link.next(), Err(LinkError::NotConnected)));

        let mut robot = fri::RobotData::default();
        let frame = [1.0, 0.0, 0.0, 0.4, 0.0, 1.0, 0.0, 0.1, 0.0, 0.0, 1.0, 0.6];
        robot.measurement.msr_cart_pos = frame;
        let mut krc = fri::KrcSession::open(fri::KrcConfig::default(), [0.0; 7], frame);
        let mut out = [0u8; fri::MSR_SIZE];
        krc.measurement(Duration::ZERO, &robot).encode(&mut out);
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket.send_to(&out, to).unwrap();

        let measured = link.next().expect("the first measurement's period");
        assert_eq!(measured.state.missed, 0);
        assert!((measured.state.p - nalgebra::Vector3::new(0.4, 0.1, 0.6)).norm() < 1e-6);
        // No more measurements: the next period is a missing one, of the last state.
        let missing = link.next().expect("a period without a measurement");
        assert_eq!(missing.state.missed, 1);
        assert_eq!(missing.state.p, measured.state.p);
    }

    /// A measurement whose model makes the torques NaN (a Jacobian with a NaN in it): the
    /// NaN set-point is never sent, the mirror goes out instead, and the next period reports
    /// the fault, so the core's protective stop follows.
    #[test]
    fn a_non_finite_command_is_not_sent_and_is_a_fault() {
        let mut link = FriLink::bind(FriLinkConfig {
            bind: "127.0.0.1:0".parse().unwrap(),
            krc_address: Some("127.0.0.1".parse().unwrap()),
            ..FriLinkConfig::default()
        })
        .unwrap();
        let to = link.local_addr().unwrap();
        let krc = UdpSocket::bind("127.0.0.1:0").unwrap();
        krc.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        let mut m = fri::Measurement {
            state: FriState::Command,
            quality: fri::Quality::Perfect,
            power: 0x7F,
            ..fri::Measurement::default()
        };
        m.msr_cart_pos = [1.0, 0.0, 0.0, 0.4, 0.0, 1.0, 0.0, 0.1, 0.0, 0.0, 1.0, 0.6];
        m.cmd_cart_pos = m.msr_cart_pos;
        m.desired_msr_sample_time = 0.001;
        m.desired_cmd_sample_time = 0.001;
        for i in 0..7 {
            m.mass_matrix[i * 7 + i] = 1.0;
        }
        for r in 0..6 {
            m.jacobian[r * 7 + r] = 1.0;
        }
        m.jacobian[3] = f32::NAN;
        let mut out = [0u8; fri::MSR_SIZE];
        let mut answer = [0u8; 2048];
        for seq in 1..=2u16 {
            m.header.send_seq = seq;
            m.encode(&mut out);
            krc.send_to(&out, to).unwrap();
            let period = loop {
                match link.next() {
                    Ok(p) => break p,
                    Err(LinkError::NotConnected) => continue,
                    Err(e) => panic!("{e}"),
                }
            };
            if seq == 2 {
                assert_eq!(
                    period.state.link_fault,
                    Some("a non-finite command was computed and not sent")
                );
            } else {
                assert_eq!(period.state.link_fault, None);
            }
            let output = StepOutput {
                f_c: nalgebra::Vector3::new(5.0, 0.0, 0.0),
                pose: None,
                f_op: nalgebra::Vector3::zeros(),
                stopping: false,
                hand_over: false,
                sample: crate::Sample::default(),
                mode: crate::Mode::Idle,
                renew_link: false,
            };
            link.send(&output).unwrap();
            let (n, _) = krc.recv_from(&mut answer).unwrap();
            let c = fri::Command::decode(&answer[..n]).unwrap();
            assert!(
                c.add_jnt_trq
                    .iter()
                    .chain(&c.jnt_pos)
                    .chain(&c.cart_pos)
                    .chain(&c.add_tcp_ft)
                    .all(|v| v.is_finite()),
                "{c:?}"
            );
        }
    }
}
