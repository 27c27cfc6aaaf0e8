//! The controller side of FRI, as a simulated KRC plays it: a sans-IO session that emits a
//! measurement every period, collects the answers, keeps the statistics of the last 100
//! datagrams, derives the quality, runs the MON/CMD state machine with the KRL hand-shake
//! of config/krl/phri_fri.src, and says what the arm must do.
//!
//! KUKA does not publish its quality thresholds or how many misses it tolerates
//! (fri.md 7.5, 7.8); [`QualityThresholds`] and [`KrcConfig::max_consecutive_misses`] are
//! ours, documented and configurable.
//!
//! KRL hand-shake (`$FRI_FRM_INT[i]` is `Command::krl.int[i - 1]`):
//! - `$FRI_FRM_INT[1]`: 1 = request command mode (friStart), 2 = request monitor mode
//!   (friStop), 0 = no request. A request for command mode counts only after the remote
//!   has not requested it for at least one period since the last command phase (a
//!   fall-back is never undone by a request still standing).
//! - `$FRI_FRM_INT[2]`: wanted `$stiffness.strategy` (20 Cartesian impedance, 30 joint
//!   impedance), applied in monitor mode only.
//! - `$FRI_TO_INT[1]`: 10 = monitor mode, waiting; 20 = command mode; 30 = back in monitor
//!   mode after a stop or a fall-back. `$FRI_TO_INT[2]`: the active strategy.

use std::time::Duration;

use crate::convert::{Frame, frame_from_kuka, six_from_kuka};
use crate::datagram::{
    CmdFlags, Command, ControlScheme, DecodeError, FriState, Header, Krl, Measurement, Quality,
    Statistics,
};
use crate::events::EventQueue;
use crate::remote::Time;
use crate::wire::JOINTS;

/// Statistics window, datagrams (fri.md 7.5).
const WINDOW: usize = 100;

/// Answer-rate and latency thresholds of each quality level (ours; KUKA's are not public).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QualityThresholds {
    /// PERFECT: at least this answer rate over a full window ... Default 0.99.
    pub perfect_rate: f32,
    /// ... and a mean latency below this fraction of the period. Default 0.5.
    pub perfect_latency: f32,
    /// OK: at least this answer rate. Default 0.95.
    pub ok_rate: f32,
    /// BAD: at least this answer rate; below it, UNACCEPTABLE. Default 0.8.
    pub bad_rate: f32,
}

impl Default for QualityThresholds {
    fn default() -> Self {
        Self {
            perfect_rate: 0.99,
            perfect_latency: 0.5,
            ok_rate: 0.95,
            bad_rate: 0.8,
        }
    }
}

/// Settings of the simulated controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KrcConfig {
    /// Period of measurement datagrams (friOpen). Range 1-100 ms. Default 1 ms.
    pub period: Duration,
    /// Control scheme at start. Default joint impedance.
    pub scheme: ControlScheme,
    /// In command mode, more consecutive missing answers than this fall back to monitor
    /// mode; fewer are bridged by holding the last command. Default 3.
    pub max_consecutive_misses: u32,
    /// Quality levels.
    pub thresholds: QualityThresholds,
    /// Largest change of a joint set-point between two periods in command mode, rad; more
    /// falls back to monitor mode. Default 0.02.
    pub max_joint_step: f32,
    /// Largest change of the Cartesian set-point between two periods, m. Default 0.01.
    pub max_cart_step: f32,
}

impl Default for KrcConfig {
    fn default() -> Self {
        Self {
            period: Duration::from_millis(1),
            scheme: ControlScheme::JntImp,
            max_consecutive_misses: 3,
            thresholds: QualityThresholds::default(),
            max_joint_step: 0.02,
            max_cart_step: 0.01,
        }
    }
}

/// `$FRI_FRM_INT[1]` asking for the protective hold: leave command mode and hold the arm
/// where it is in position control (config/krl/phri_fri.src).
pub const PROTECTIVE_HOLD: i32 = 3;
/// `$FRI_TO_INT[1]` while the protective hold holds the arm.
pub const PROTECTIVE_HOLD_STATUS: i32 = 40;

/// What the robot measures this period; the session adds the interface fields.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotData {
    /// Everything of [`Measurement`] that describes the robot (positions, torques, model);
    /// the session overwrites header, KRL, interface, state and commanded fields.
    pub measurement: Measurement,
    /// A joint limit (position, velocity or torque) is violated.
    pub limit_violation: bool,
}

/// What the arm must do over the coming period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Applied {
    /// Hold the controller's own commanded joint position (monitor mode, drives off, or
    /// after a fall-back).
    Hold {
        /// Held position, rad.
        q: [f64; JOINTS],
    },
    /// Joint impedance (strategy 30): `tau = k (q_d - q) + D(d) + tau_add` plus dynamics.
    JointImpedance {
        /// Set-point, rad.
        q_d: [f64; JOINTS],
        /// Joint stiffness, Nm/rad.
        stiffness: [f64; JOINTS],
        /// Normalised joint damping.
        damping: [f64; JOINTS],
        /// Additional torque, Nm.
        torque: [f64; JOINTS],
    },
    /// Cartesian impedance (strategy 20).
    CartesianImpedance {
        /// Set-point pose.
        frame: Frame,
        /// Stiffness, conventional order.
        stiffness: [f64; 6],
        /// Normalised damping, conventional order.
        damping: [f64; 6],
        /// Additional force (N) and torque about x, y, z (Nm).
        wrench: ([f64; 3], [f64; 3]),
    },
}

/// What the controller noticed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KrcEvent {
    /// State changed.
    StateChanged {
        /// From.
        from: FriState,
        /// To.
        to: FriState,
    },
    /// Fell back from command to monitor mode.
    FellBack {
        /// Why: "missed answers", "quality", "limit", "drive error", "set-point jump",
        /// "interpolation error", "non-finite command".
        reason: &'static str,
    },
    /// Control scheme changed (in monitor mode).
    SchemeChanged(ControlScheme),
    /// A datagram that is not a command was dropped.
    Malformed(DecodeError),
    /// An answer arrived after the next measurement had been sent; it counts as missing.
    Late {
        /// The measurement it answered.
        refl_seq: u16,
    },
    /// A measurement got no answer within its period.
    Missed {
        /// Its counter.
        seq: u16,
    },
}

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    seq: u16,
    sent: Time,
    latency: Option<Duration>,
}

/// The simulated KRC's protocol state. See the module documentation.
#[derive(Debug, Clone)]
pub struct KrcSession {
    config: KrcConfig,
    state: FriState,
    quality: Quality,
    forced_quality: Option<Quality>,
    scheme: ControlScheme,
    send_seq: u16,
    window: [Slot; WINDOW],
    filled: usize,
    head: usize,
    current: Option<Slot>,
    miss_counter: u32,
    consecutive_misses: u32,
    stats: Statistics,
    command: Option<Command>,
    previous_setpoint: Option<Command>,
    fresh_command: bool,
    armed: bool,
    program_status: i32,
    held_q: [f32; JOINTS],
    held_frame: [f32; 12],
    entering_command: bool,
    power: u16,
    events: EventQueue<KrcEvent>,
}

impl KrcSession {
    /// friOpen: monitor mode, holding `q` (rad) and `frame` (the arm's current pose).
    pub fn open(config: KrcConfig, q: [f32; JOINTS], frame: [f32; 12]) -> Self {
        Self {
            config,
            state: FriState::Monitor,
            quality: Quality::Unacceptable,
            forced_quality: None,
            scheme: config.scheme,
            send_seq: 0,
            window: [Slot::default(); WINDOW],
            filled: 0,
            head: 0,
            current: None,
            miss_counter: 0,
            consecutive_misses: 0,
            stats: Statistics::default(),
            command: None,
            previous_setpoint: None,
            fresh_command: false,
            armed: true,
            program_status: 10,
            held_q: q,
            held_frame: frame,
            entering_command: false,
            power: 0x7F,
            events: EventQueue::new(256),
        }
    }

    /// The FRI state.
    pub fn state(&self) -> FriState {
        self.state
    }

    /// The quality.
    pub fn quality(&self) -> Quality {
        self.quality
    }

    /// Whether the remote answered the current period's measurement (in time, not a
    /// duplicate). When it did not, [`Self::applied`] is the previous period's command, held.
    pub fn answered(&self) -> bool {
        self.current.as_ref().is_some_and(|s| s.latency.is_some())
    }

    /// The statistics over the last 100 datagrams.
    pub fn statistics(&self) -> Statistics {
        self.stats
    }

    /// The control scheme.
    pub fn scheme(&self) -> ControlScheme {
        self.scheme
    }

    /// Fault injection: report this quality regardless of the statistics (`None` ends it).
    pub fn force_quality(&mut self, quality: Option<Quality>) {
        self.forced_quality = quality;
    }

    /// The next event.
    pub fn poll_event(&mut self) -> Option<KrcEvent> {
        self.events.pop()
    }

    fn set_state(&mut self, to: FriState) {
        if self.state != to {
            self.events.push(KrcEvent::StateChanged {
                from: self.state,
                to,
            });
            self.state = to;
        }
    }

    fn fall_back(&mut self, reason: &'static str, robot: &Measurement) {
        if self.state == FriState::Command {
            self.events.push(KrcEvent::FellBack { reason });
            self.set_state(FriState::Monitor);
        }
        // Stop the arm where it is.
        self.held_q = robot.msr_jnt_pos;
        self.held_frame = robot.msr_cart_pos;
        self.command = None;
        self.previous_setpoint = None;
        self.program_status = 30;
        self.armed = false;
    }

    fn close_slot(&mut self) {
        if let Some(slot) = self.current.take() {
            if slot.latency.is_some() {
                self.consecutive_misses = 0;
            } else {
                self.miss_counter += 1;
                self.consecutive_misses += 1;
                self.events.push(KrcEvent::Missed { seq: slot.seq });
            }
            self.window[self.head] = slot;
            self.head = (self.head + 1) % WINDOW;
            self.filled = (self.filled + 1).min(WINDOW);
        }
    }

    fn update_statistics(&mut self) {
        // Over the filled part of the window; allocation-free.
        let window = &self.window[..self.filled];
        let latencies = || {
            window
                .iter()
                .filter_map(|s| s.latency.map(|l| l.as_secs_f32()))
        };
        let answered = latencies().count();
        let rate = answered as f32 / self.filled.max(1) as f32;
        let (latency, jitter) = if answered == 0 {
            (0.0, 0.0)
        } else {
            let mean = latencies().sum::<f32>() / answered as f32;
            (
                mean,
                latencies().map(|l| (l - mean).abs()).sum::<f32>() / answered as f32,
            )
        };
        self.stats = Statistics {
            answer_rate: rate,
            latency,
            jitter,
            miss_rate: 1.0 - rate,
            miss_counter: self.miss_counter,
        };
        let t = self.config.thresholds;
        let period = self.config.period.as_secs_f32();
        let computed = if self.filled == WINDOW
            && rate >= t.perfect_rate
            && latency <= t.perfect_latency * period
        {
            Quality::Perfect
        } else if rate >= t.ok_rate {
            Quality::Ok
        } else if rate >= t.bad_rate {
            Quality::Bad
        } else {
            Quality::Unacceptable
        };
        self.quality = self.forced_quality.unwrap_or(computed);
    }

    fn run_program(&mut self, robot: &Measurement) {
        // Only a received answer says anything about the remote's wishes.
        let Some((request, strategy)) = self.command.as_ref().map(|c| (c.krl.int[0], c.krl.int[1]))
        else {
            return;
        };
        match self.state {
            FriState::Monitor => {
                // The protective hold keeps position control while it is asked for; the
                // wanted strategy applies again once the request leaves 3 (a reset).
                let wanted = match strategy {
                    _ if request == PROTECTIVE_HOLD => Some(ControlScheme::Position),
                    20 => Some(ControlScheme::CartImp),
                    30 => Some(ControlScheme::JntImp),
                    10 => Some(ControlScheme::Position),
                    _ => None,
                };
                if let Some(s) = wanted
                    && s != self.scheme
                {
                    self.scheme = s;
                    self.events.push(KrcEvent::SchemeChanged(s));
                }
                if request == PROTECTIVE_HOLD {
                    self.program_status = PROTECTIVE_HOLD_STATUS;
                }
                if request != 1 {
                    self.armed = true;
                }
                if request == 1 && self.armed && self.quality == Quality::Perfect && self.power != 0
                {
                    self.armed = false;
                    self.entering_command = true;
                    self.program_status = 20;
                    self.set_state(FriState::Command);
                }
            }
            FriState::Command => {
                if request == 2 || request == PROTECTIVE_HOLD {
                    self.set_state(FriState::Monitor);
                    self.held_q = robot.msr_jnt_pos;
                    self.held_frame = robot.msr_cart_pos;
                    self.previous_setpoint = None;
                    if request == PROTECTIVE_HOLD {
                        // friStop, then position control where the arm is.
                        self.program_status = PROTECTIVE_HOLD_STATUS;
                        self.scheme = ControlScheme::Position;
                        self.events
                            .push(KrcEvent::SchemeChanged(ControlScheme::Position));
                    } else {
                        self.program_status = 30;
                    }
                }
            }
            FriState::Off => {}
        }
    }

    /// The measurement datagram for this period: the robot's data plus the interface
    /// fields. Call once per period, then send it; answers arriving before the next call
    /// count.
    pub fn measurement(&mut self, now: Time, robot: &RobotData) -> Measurement {
        self.close_slot();
        self.update_statistics();
        let r = &robot.measurement;
        if r.error != 0 {
            self.power = 0;
            self.fall_back("drive error", r);
        } else if self.power == 0 && self.state != FriState::Command {
            // The error is gone: the drives are enabled again (on the real controller, once
            // the operator has acknowledged it), in monitor mode.
            self.power = 0x7F;
        }
        if self.state == FriState::Command {
            if self.consecutive_misses > self.config.max_consecutive_misses {
                self.fall_back("missed answers", r);
            } else if self.quality < Quality::Ok {
                self.fall_back("quality", r);
            } else if robot.limit_violation {
                self.fall_back("limit", r);
            }
        }
        self.run_program(r);

        self.send_seq = self.send_seq.wrapping_add(1);
        self.current = Some(Slot {
            seq: self.send_seq,
            sent: now,
            latency: None,
        });
        self.fresh_command = false;
        let mut m = *r;
        m.header = Header {
            send_seq: self.send_seq,
            refl_seq: self.command.map_or(0, |c| c.header.send_seq),
            ..Header::default()
        };
        m.krl = Krl::default();
        m.krl.int[0] = self.program_status;
        m.krl.int[1] = self.scheme.strategy();
        m.timestamp = now.as_secs_f32();
        m.state = self.state;
        m.quality = self.quality;
        m.desired_msr_sample_time = self.config.period.as_secs_f32();
        m.desired_cmd_sample_time = self.config.period.as_secs_f32();
        m.safety_limits = 1.0;
        m.stats = self.stats;
        m.power = if r.error != 0 { 0 } else { self.power };
        m.control = self.scheme;
        m.cmd_jnt_pos = self.held_q;
        m.cmd_jnt_pos_fri_offset = [0.0; JOINTS];
        m.cmd_cart_pos = self.held_frame;
        m.cmd_cart_pos_fri_offset = self.held_frame;
        if self.state == FriState::Command
            && let Some(c) = &self.previous_setpoint
        {
            for i in 0..JOINTS {
                m.cmd_jnt_pos_fri_offset[i] = c.jnt_pos[i] - self.held_q[i];
            }
            if c.flags.contains(CmdFlags::CARTPOS) {
                m.cmd_cart_pos_fri_offset = c.cart_pos;
            }
        }
        m
    }

    /// One received datagram at `now`. Answers to the current measurement count; late,
    /// duplicated and malformed ones do not.
    pub fn handle_datagram(&mut self, now: Time, bytes: &[u8], robot: &Measurement) {
        let c = match Command::decode(bytes) {
            Ok(c) => c,
            Err(e) => {
                self.events.push(KrcEvent::Malformed(e));
                return;
            }
        };
        let Some(slot) = self.current.as_mut() else {
            return;
        };
        if c.header.refl_seq != slot.seq {
            self.events.push(KrcEvent::Late {
                refl_seq: c.header.refl_seq,
            });
            return;
        }
        if slot.latency.is_some() {
            return; // a duplicate answer
        }
        slot.latency = Some(now.saturating_sub(slot.sent));
        self.fresh_command = true;
        if self.state == FriState::Command {
            self.check_setpoint(&c, robot);
        }
        if self.state == FriState::Command {
            self.previous_setpoint = Some(c);
        }
        self.command = Some(c);
        // The KRL program reacts to the hand-shake values within the period.
        self.run_program(robot);
    }

    fn check_setpoint(&mut self, c: &Command, robot: &Measurement) {
        let finite = c
            .jnt_pos
            .iter()
            .chain(&c.cart_pos)
            .chain(&c.add_jnt_trq)
            .chain(&c.add_tcp_ft)
            .chain(&c.jnt_stiffness)
            .chain(&c.jnt_damping)
            .chain(&c.cart_stiffness)
            .chain(&c.cart_damping)
            .all(|v| v.is_finite());
        if !finite {
            self.fall_back("non-finite command", robot);
            return;
        }
        let reference = if self.entering_command {
            None
        } else {
            self.previous_setpoint
        };
        // How far the set-point moved since the last one (or, entering command mode, from
        // what the controller itself commands), and how far it may.
        let (step, max_step) = match self.scheme {
            ControlScheme::JntImp | ControlScheme::Position => {
                let base = reference.map_or(self.held_q, |p| p.jnt_pos);
                let step = c
                    .jnt_pos
                    .iter()
                    .zip(base)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f32, f32::max);
                (step, self.config.max_joint_step)
            }
            ControlScheme::CartImp => {
                let base = reference.map_or(self.held_frame, |p| p.cart_pos);
                let step = [3usize, 7, 11]
                    .iter()
                    .map(|&i| (c.cart_pos[i] - base[i]).powi(2))
                    .sum::<f32>()
                    .sqrt();
                (step, self.config.max_cart_step)
            }
            ControlScheme::Other => (0.0, f32::INFINITY),
        };
        let (limit, reason) = if self.entering_command {
            (1e-4, "interpolation error")
        } else {
            (max_step, "set-point jump")
        };
        if step > limit {
            self.fall_back(reason, robot);
            return;
        }
        self.entering_command = false;
    }

    /// What the arm must do over the coming period. In command mode with the drives on,
    /// the last valid command (held over a few missing answers); otherwise hold.
    pub fn applied(&self) -> Applied {
        let hold = Applied::Hold {
            q: self.held_q.map(f64::from),
        };
        if self.state != FriState::Command || self.power == 0 {
            return hold;
        }
        let Some(c) = self.previous_setpoint else {
            return hold;
        };
        let f = |v: &[f32; JOINTS]| v.map(f64::from);
        match self.scheme {
            ControlScheme::JntImp | ControlScheme::Position => {
                let position = self.scheme == ControlScheme::Position;
                Applied::JointImpedance {
                    q_d: f(&c.jnt_pos),
                    stiffness: if position {
                        [3000.0; JOINTS]
                    } else if c.flags.contains(CmdFlags::JNTSTIFF) {
                        f(&c.jnt_stiffness)
                    } else {
                        [1000.0; JOINTS]
                    },
                    damping: if position {
                        [0.7; JOINTS]
                    } else if c.flags.contains(CmdFlags::JNTDAMP) {
                        f(&c.jnt_damping)
                    } else {
                        [0.7; JOINTS]
                    },
                    torque: if !position && c.flags.contains(CmdFlags::JNTTRQ) {
                        f(&c.add_jnt_trq)
                    } else {
                        [0.0; JOINTS]
                    },
                }
            }
            ControlScheme::CartImp => {
                let (kl, kr) = six_from_kuka(&c.cart_stiffness);
                let (dl, dr) = six_from_kuka(&c.cart_damping);
                let (fl, fr) = if c.flags.contains(CmdFlags::TCPFT) {
                    six_from_kuka(&c.add_tcp_ft)
                } else {
                    Default::default()
                };
                Applied::CartesianImpedance {
                    frame: frame_from_kuka(&c.cart_pos),
                    stiffness: [kl.x, kl.y, kl.z, kr.x, kr.y, kr.z],
                    damping: [dl.x, dl.y, dl.z, dr.x, dr.y, dr.z],
                    wrench: ([fl.x, fl.y, fl.z], [fr.x, fr.y, fr.z]),
                }
            }
            ControlScheme::Other => hold,
        }
    }
}
