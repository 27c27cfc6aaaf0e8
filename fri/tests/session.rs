//! The remote session and the simulated controller joined in memory with a virtual clock,
//! and a hook that drops, duplicates, reorders, delays, truncates or corrupts datagrams
//! (the manner of quinn's test `Pair` and rustls's `transfer_altered`).

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::time::Duration;

use fri::{
    CMD_SIZE, Command, DriveMode, Event, FriState, KrcConfig, KrcEvent, KrcSession, MSR_SIZE,
    Quality, RemoteConfig, RemoteSession, RobotData, SessionError, Setpoint,
};

const PERIOD: Duration = Duration::from_millis(1);
const LATENCY: Duration = Duration::from_micros(100);

/// What the hook does to one datagram.
#[allow(dead_code)]
enum Fate {
    Deliver,
    Drop,
    Duplicate,
    /// Hold it back and deliver it after the next one.
    Reorder,
    /// Deliver it this many periods late.
    Delay(u32),
    Truncate(usize),
    Corrupt(usize),
}

type Hook = Box<dyn FnMut(u64, &[u8]) -> Fate>;

struct Pair {
    now: Duration,
    period: u64,
    krc: KrcSession,
    remote: RemoteSession,
    robot: RobotData,
    krc_addr: SocketAddr,
    to_remote: Hook,
    to_krc: Hook,
    held_for_reorder: Option<Vec<u8>>,
    delayed: VecDeque<(u64, Vec<u8>)>,
    /// Per period: (measurement seq sent, commands the KRC accepted as answers).
    commands: Vec<Command>,
    remote_events: Vec<Event>,
    krc_events: Vec<KrcEvent>,
    /// What the remote does once commanding (None: the test sets set-points itself).
    torque: Option<[f64; 7]>,
}

impl Pair {
    fn new() -> Self {
        let mut robot = RobotData::default();
        robot.measurement.msr_jnt_pos = [0.1, 0.6, -0.1, -1.4, 0.05, 0.7, 0.0];
        robot.measurement.msr_cart_pos =
            [1.0, 0.0, 0.0, -0.6, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.4];
        let krc = KrcSession::open(
            KrcConfig::default(),
            robot.measurement.msr_jnt_pos,
            robot.measurement.msr_cart_pos,
        );
        let mut remote = RemoteSession::new(RemoteConfig::default());
        remote.set_krl_int(0, 1); // request command mode
        remote.set_krl_int(1, 30); // joint impedance (torque mode)
        Self {
            now: Duration::ZERO,
            period: 0,
            krc,
            remote,
            robot,
            krc_addr: "127.0.0.1:49938".parse().unwrap(),
            to_remote: Box::new(|_, _| Fate::Deliver),
            to_krc: Box::new(|_, _| Fate::Deliver),
            held_for_reorder: None,
            delayed: VecDeque::new(),
            commands: Vec::new(),
            remote_events: Vec::new(),
            krc_events: Vec::new(),
            torque: Some([0.5; 7]),
        }
    }

    fn deliver_to_remote(&mut self, bytes: &[u8]) {
        let at = self.now + LATENCY;
        self.remote.handle_datagram(at, self.krc_addr, bytes);
        if let Some(torque) = self.torque
            && self.remote.commanding()
        {
            self.remote
                .set_setpoint(Setpoint::JointTorque { torque })
                .unwrap();
        }
        let mut out = [0u8; CMD_SIZE];
        while let Some((to, len)) = self.remote.poll_transmit(at, &mut out) {
            assert_eq!(to, self.krc_addr, "answers go only to the learnt address");
            let bytes = out[..len].to_vec();
            let fate = (self.to_krc)(self.period, &bytes);
            let deliver = |b: &[u8], this: &mut Self| {
                if let Ok(c) = Command::decode(b) {
                    this.commands.push(c);
                }
                this.krc
                    .handle_datagram(at + LATENCY, b, &this.robot.measurement);
            };
            match fate {
                Fate::Drop => {}
                Fate::Duplicate => {
                    deliver(&bytes, self);
                    deliver(&bytes, self);
                }
                Fate::Truncate(n) => deliver(&bytes[..n.min(bytes.len())], self),
                Fate::Corrupt(i) => {
                    let mut b = bytes.clone();
                    let n = b.len();
                    b[i % n] ^= 0xFF;
                    deliver(&b, self);
                }
                _ => deliver(&bytes, self),
            }
        }
        while let Some(e) = self.remote.poll_event() {
            self.remote_events.push(e);
        }
    }

    /// One period: the KRC sends its measurement, the remote answers.
    fn step(&mut self) {
        let m = self.krc.measurement(self.now, &self.robot);
        let mut buf = [0u8; MSR_SIZE];
        m.encode(&mut buf);
        let bytes = buf.to_vec();
        // Delayed datagrams due now arrive first.
        while let Some((due, _)) = self.delayed.front() {
            if *due > self.period {
                break;
            }
            let (_, b) = self.delayed.pop_front().unwrap();
            self.deliver_to_remote(&b);
        }
        match (self.to_remote)(self.period, &bytes) {
            Fate::Deliver => {
                self.deliver_to_remote(&bytes);
                if let Some(old) = self.held_for_reorder.take() {
                    self.deliver_to_remote(&old);
                }
            }
            Fate::Drop => {}
            Fate::Duplicate => {
                self.deliver_to_remote(&bytes);
                self.deliver_to_remote(&bytes);
            }
            Fate::Reorder => self.held_for_reorder = Some(bytes),
            Fate::Delay(n) => self.delayed.push_back((self.period + u64::from(n), bytes)),
            Fate::Truncate(n) => self.deliver_to_remote(&bytes[..n]),
            Fate::Corrupt(i) => {
                let mut b = bytes;
                b[i % MSR_SIZE] ^= 0xFF;
                self.deliver_to_remote(&b);
            }
        }
        self.now += PERIOD;
        self.period += 1;
        self.remote.handle_timeout(self.now);
        while let Some(e) = self.remote.poll_event() {
            self.remote_events.push(e);
        }
        while let Some(e) = self.krc.poll_event() {
            self.krc_events.push(e);
        }
    }

    fn run(&mut self, periods: u64) {
        for _ in 0..periods {
            self.step();
        }
    }
}

fn mirrored(m: &fri::Measurement) -> [f32; 7] {
    std::array::from_fn(|i| m.cmd_jnt_pos[i] + m.cmd_jnt_pos_fri_offset[i])
}

#[test]
fn every_measurement_gets_one_answer_with_its_echo() {
    let mut p = Pair::new();
    p.run(2000);
    let c = p.remote.counters();
    assert_eq!(c.received, 2000);
    assert_eq!(c.answered, 2000);
    assert_eq!(p.commands.len(), 2000);
    for (i, cmd) in p.commands.iter().enumerate() {
        assert_eq!(
            cmd.header.refl_seq,
            (i + 1) as u16,
            "echo of measurement {}",
            i + 1
        );
        assert_eq!(cmd.header.send_seq, (i + 1) as u16, "own counter");
    }
    let stats = p.krc.statistics();
    assert_eq!(stats.answer_rate, 1.0);
    assert_eq!(stats.miss_counter, 0);
    assert!(matches!(p.remote_events[0], Event::Connected { .. }));
}

#[test]
fn monitor_mode_mirrors_and_command_mode_starts_without_a_jump() {
    let mut p = Pair::new();
    p.run(99);
    // Monitor mode until the statistics window is full and the quality PERFECT.
    assert_eq!(p.krc.state(), FriState::Monitor);
    let m = p.remote.measurement().unwrap();
    for cmd in &p.commands {
        assert_eq!(cmd.jnt_pos, mirrored(m));
        assert_eq!(cmd.add_jnt_trq, [0.0; 7]);
        assert_eq!(cmd.jnt_stiffness, [0.0; 7]);
    }
    p.run(50);
    assert_eq!(p.krc.state(), FriState::Command);
    assert_eq!(p.krc.quality(), Quality::Perfect);
    assert!(
        !p.krc_events
            .iter()
            .any(|e| matches!(e, KrcEvent::FellBack { .. })),
        "{:?}",
        p.krc_events
    );
    // The joint set-point never moved: torque mode keeps the mirrored position.
    let first = p.commands[0].jnt_pos;
    assert!(p.commands.iter().all(|c| c.jnt_pos == first));
    // Once commanding, the torques arrive.
    assert_eq!(p.commands.last().unwrap().add_jnt_trq, [0.5; 7]);
    assert!(
        matches!(p.krc.applied(), fri::Applied::JointImpedance { torque, stiffness, .. } if torque == [0.5; 7] && stiffness == [0.0; 7])
    );
}

#[test]
fn a_fall_back_to_monitor_is_followed_and_needs_a_new_request() {
    let mut p = Pair::new();
    p.run(200);
    assert_eq!(p.krc.state(), FriState::Command);
    p.krc.force_quality(Some(Quality::Bad));
    p.run(3);
    assert_eq!(p.krc.state(), FriState::Monitor);
    assert!(
        p.krc_events
            .iter()
            .any(|e| matches!(e, KrcEvent::FellBack { reason: "quality" }))
    );
    assert!(
        p.remote_events
            .iter()
            .any(|e| matches!(e, Event::FellBackToMonitor))
    );
    assert!(!p.remote.commanding());
    let n = p.commands.len();
    p.krc.force_quality(None);
    p.run(300);
    // Mirroring again, and the standing request does not restart command mode by itself.
    assert!(p.commands[n..].iter().all(|c| c.add_jnt_trq == [0.0; 7]));
    assert_eq!(p.krc.state(), FriState::Monitor);
    p.remote.set_krl_int(0, 0);
    p.run(2);
    p.remote.set_krl_int(0, 1);
    p.run(2);
    assert_eq!(p.krc.state(), FriState::Command);
}

#[test]
fn missing_measurements_raise_a_fault_and_resume() {
    let mut p = Pair::new();
    p.run(50);
    p.to_remote = Box::new(|period, _| {
        if period < 80 {
            Fate::Drop
        } else {
            Fate::Deliver
        }
    });
    p.run(9);
    assert!(!p.remote.measurements_missing());
    p.run(5);
    assert!(p.remote.measurements_missing());
    assert!(p.remote_events.iter().any(
        |e| matches!(e, Event::MeasurementsMissing { since } if *since >= Duration::from_millis(10))
    ));
    p.run(30);
    assert!(!p.remote.measurements_missing());
    assert!(
        p.remote_events
            .iter()
            .any(|e| matches!(e, Event::MeasurementsResumed))
    );
    assert!(
        p.remote_events
            .iter()
            .any(|e| matches!(e, Event::SequenceGap { .. }))
    );
}

#[test]
fn missing_answers_in_command_mode_fall_back_and_stop_the_arm() {
    let mut p = Pair::new();
    p.run(200);
    assert_eq!(p.krc.state(), FriState::Command);
    p.to_krc = Box::new(|period, _| {
        if (200..210).contains(&period) {
            Fate::Drop
        } else {
            Fate::Deliver
        }
    });
    p.run(3);
    // A few misses are bridged with the last command.
    assert_eq!(p.krc.state(), FriState::Command);
    p.run(5);
    assert_eq!(p.krc.state(), FriState::Monitor);
    assert!(p.krc_events.iter().any(|e| matches!(
        e,
        KrcEvent::FellBack {
            reason: "missed answers"
        }
    )));
    assert!(matches!(p.krc.applied(), fri::Applied::Hold { .. }));
}

#[test]
fn duplicated_and_reordered_measurements_are_not_answered_twice() {
    let mut p = Pair::new();
    p.to_remote = Box::new(|period, _| match period % 10 {
        3 => Fate::Duplicate,
        6 => Fate::Reorder,
        _ => Fate::Deliver,
    });
    p.run(1000);
    let c = p.remote.counters();
    // Every distinct measurement answered once; duplicates and the late half of each
    // reordered pair ignored.
    assert_eq!(c.answered, c.received);
    assert_eq!(c.stale, 200, "{c:?}");
    let mut refl: Vec<u16> = p.commands.iter().map(|c| c.header.refl_seq).collect();
    let n = refl.len();
    refl.dedup();
    assert_eq!(refl.len(), n, "no measurement answered twice");
    assert!(
        p.remote_events
            .iter()
            .any(|e| matches!(e, Event::Stale { .. }))
    );
}

#[test]
fn loss_delay_truncation_and_corruption_never_panic_and_are_counted() {
    for (seed, loss) in [(1u64, 0.01), (2, 0.10)] {
        let mut state = seed;
        let mut p = Pair::new();
        p.to_remote = Box::new(move |_, _| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            if u < loss {
                Fate::Drop
            } else if u < loss + 0.01 {
                Fate::Truncate(((u * 1e6) as usize) % MSR_SIZE)
            } else if u < loss + 0.02 {
                Fate::Corrupt((u * 1e7) as usize)
            } else if u < loss + 0.03 {
                Fate::Delay(2)
            } else {
                Fate::Deliver
            }
        });
        p.run(3000);
        let c = p.remote.counters();
        assert!(c.malformed > 0, "{c:?}");
        assert!(c.lost > 0, "{c:?}");
        assert_eq!(
            c.answered, c.received,
            "exactly one answer per accepted measurement"
        );
    }
}

#[test]
fn garbage_and_foreign_senders_are_dropped() {
    let mut p = Pair::new();
    p.run(10);
    let stranger: SocketAddr = "127.0.0.1:5000".parse().unwrap();
    let mut buf = [0u8; MSR_SIZE];
    p.krc.measurement(p.now, &p.robot).encode(&mut buf);
    p.remote.handle_datagram(p.now, stranger, &buf);
    let mut out = [0u8; CMD_SIZE];
    assert!(
        p.remote.poll_transmit(p.now, &mut out).is_none(),
        "a stranger is never answered"
    );
    for len in [0usize, 1, 8, 915, 917, 2000] {
        p.remote
            .handle_datagram(p.now, p.krc_addr, &vec![0xAB; len]);
        assert!(p.remote.poll_transmit(p.now, &mut out).is_none());
    }
    let c = p.remote.counters();
    assert_eq!(c.foreign, 1);
    assert_eq!(c.malformed, 6);
}

#[test]
fn the_drive_mode_changes_only_in_monitor_mode() {
    let mut p = Pair::new();
    p.run(10);
    assert!(p.remote.set_mode(DriveMode::CartesianImpedance).is_ok());
    assert!(p.remote.set_mode(DriveMode::JointTorque).is_ok());
    p.run(200);
    assert_eq!(p.krc.state(), FriState::Command);
    assert_eq!(
        p.remote.set_mode(DriveMode::CartesianImpedance),
        Err(SessionError::ModeChangeInCommandMode)
    );
}

#[test]
fn sequence_counters_wrap() {
    let mut p = Pair::new();
    p.run(70_000);
    assert_eq!(p.remote.counters().lost, 0);
    assert!(
        !p.remote_events
            .iter()
            .any(|e| matches!(e, Event::SequenceGap { .. } | Event::Stale { .. }))
    );
    assert_eq!(p.krc.state(), FriState::Command);
}

#[test]
fn cartesian_impedance_mode_mirrors_the_pose_and_switches_the_strategy() {
    let mut p = Pair::new();
    p.torque = None;
    p.remote.set_mode(DriveMode::CartesianImpedance).unwrap();
    p.remote.set_krl_int(1, 20);
    p.run(5);
    assert_eq!(p.krc.scheme(), fri::ControlScheme::CartImp);
    assert!(
        p.krc_events
            .iter()
            .any(|e| matches!(e, KrcEvent::SchemeChanged(fri::ControlScheme::CartImp)))
    );
    // Mirroring: the commanded pose of the controller, with the hold stiffness.
    let m = *p.remote.measurement().unwrap();
    let last = p.commands.last().unwrap();
    assert_eq!(last.cart_pos, m.cmd_cart_pos);
    assert_eq!(
        last.cart_stiffness,
        [1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0]
    );
    assert!(
        last.flags
            .contains(fri::CmdFlags::CARTPOS | fri::CmdFlags::CARTSTIFF)
    );
    // A set-point at the current pose once commanding: no jump, and the KRC applies it.
    let frame = fri::convert::frame_from_kuka(&m.cmd_cart_pos);
    p.remote.set_mode(DriveMode::CartesianImpedance).unwrap();
    for _ in 0..300 {
        p.step();
        if p.remote.commanding() {
            p.remote
                .set_setpoint(Setpoint::Cartesian {
                    frame,
                    stiffness: [2010.0, 2010.0, 2010.0, 100.0, 100.0, 100.0],
                    damping: [0.7; 6],
                    wrench: ([1.0, 0.0, 0.0], [0.0; 3]),
                })
                .unwrap();
        }
    }
    assert_eq!(p.krc.state(), FriState::Command, "{:?}", p.krc_events);
    match p.krc.applied() {
        fri::Applied::CartesianImpedance {
            stiffness, wrench, ..
        } => {
            assert_eq!(stiffness[0], 2010.0);
            assert_eq!(wrench.0[0], 1.0);
        }
        other => panic!("expected Cartesian impedance, got {other:?}"),
    }
    // A set-point that jumps by 5 cm is refused: the controller falls back.
    let mut far = frame;
    far.translation.x += 0.05;
    p.remote
        .set_setpoint(Setpoint::Cartesian {
            frame: far,
            stiffness: [2010.0; 6],
            damping: [0.7; 6],
            wrench: ([0.0; 3], [0.0; 3]),
        })
        .unwrap();
    p.step();
    assert!(p.krc_events.iter().any(|e| matches!(
        e,
        KrcEvent::FellBack {
            reason: "set-point jump"
        }
    )));
    assert_eq!(p.krc.state(), FriState::Monitor);
}

#[test]
fn a_drive_error_powers_off_and_command_mode_waits_for_the_drives() {
    let mut p = Pair::new();
    p.run(200);
    assert_eq!(p.krc.state(), FriState::Command);
    p.robot.measurement.error = 0x0001;
    p.run(3);
    assert_eq!(p.krc.state(), FriState::Monitor);
    assert!(p.krc_events.iter().any(|e| matches!(
        e,
        KrcEvent::FellBack {
            reason: "drive error"
        }
    )));
    assert!(
        p.remote_events
            .iter()
            .any(|e| matches!(e, Event::PowerChanged { on: false }))
    );
    // A fresh request while the error stands does not enter command mode.
    p.remote.set_krl_int(0, 0);
    p.run(2);
    p.remote.set_krl_int(0, 1);
    p.run(200);
    assert_eq!(p.krc.state(), FriState::Monitor);
    assert!(matches!(p.krc.applied(), fri::Applied::Hold { .. }));
    // The error cleared (acknowledged), the drives come back in monitor mode.
    p.robot.measurement.error = 0;
    p.run(3);
    assert!(
        p.remote_events
            .iter()
            .any(|e| matches!(e, Event::PowerChanged { on: true }))
    );
    // The drives are back; a request made while they were off does not count, a new one does.
    assert_eq!(p.krc.state(), FriState::Monitor);
    p.remote.set_krl_int(0, 0);
    p.run(2);
    p.remote.set_krl_int(0, 1);
    p.run(2);
    assert_eq!(p.krc.state(), FriState::Command);
}

#[test]
fn only_new_measurements_from_the_configured_controller_count() {
    let krc: SocketAddr = "192.168.0.10:49938".parse().unwrap();
    let mut remote = RemoteSession::new(RemoteConfig {
        controller: Some(krc.ip()),
        ..RemoteConfig::default()
    });
    let mut robot = RobotData::default();
    robot.measurement.msr_cart_pos = [1.0, 0.0, 0.0, -0.6, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.4];
    let mut controller = KrcSession::open(
        KrcConfig::default(),
        robot.measurement.msr_jnt_pos,
        robot.measurement.msr_cart_pos,
    );
    let mut buf = [0u8; MSR_SIZE];
    controller
        .measurement(Duration::ZERO, &robot)
        .encode(&mut buf);
    // A valid measurement from a foreign address is never the controller, even when first.
    let stranger: SocketAddr = "192.168.0.66:49938".parse().unwrap();
    assert!(!remote.handle_datagram(Duration::ZERO, stranger, &buf));
    assert!(remote.peer().is_none() && remote.measurement().is_none());
    assert!(remote.handle_datagram(Duration::ZERO, krc, &buf));
    assert_eq!(remote.peer(), Some(krc));
    // The same measurement again is stale; garbage is malformed: neither counts.
    assert!(!remote.handle_datagram(PERIOD, krc, &buf));
    assert!(!remote.handle_datagram(PERIOD, krc, &[0xAB; 100]));
    controller.measurement(PERIOD, &robot).encode(&mut buf);
    assert!(remote.handle_datagram(PERIOD, krc, &buf));
    let c = remote.counters();
    assert_eq!((c.received, c.foreign, c.stale, c.malformed), (2, 1, 1, 1));
}

#[test]
fn a_non_finite_set_point_is_never_sent_the_session_mirrors_instead() {
    let mut p = Pair::new();
    for _ in 0..300 {
        p.step();
    }
    assert!(p.remote.commanding(), "{:?}", p.krc_events);
    p.torque = None;
    let mut torque = [0.5; 7];
    torque[3] = f64::NAN;
    assert_eq!(
        p.remote.set_setpoint(Setpoint::JointTorque { torque }),
        Err(fri::NonFinite)
    );
    let frame = fri::convert::Frame {
        rotation: nalgebra::Matrix3::identity(),
        translation: nalgebra::Vector3::new(0.5, f64::INFINITY, 0.4),
    };
    assert_eq!(
        p.remote.set_setpoint(Setpoint::Cartesian {
            frame,
            stiffness: [0.0; 6],
            damping: [0.7; 6],
            wrench: ([0.0; 3], [0.0; 3]),
        }),
        Err(fri::NonFinite)
    );
    // What goes out is the mirror: finite, and the KRC stays in command mode.
    let sent = p.commands.len();
    for _ in 0..20 {
        p.step();
    }
    assert!(p.commands.len() >= sent + 20);
    for c in &p.commands[sent..] {
        assert!(
            c.add_jnt_trq
                .iter()
                .chain(&c.jnt_pos)
                .chain(&c.cart_pos)
                .chain(&c.add_tcp_ft)
                .all(|v| v.is_finite())
        );
    }
    assert_eq!(p.krc.state(), FriState::Command, "{:?}", p.krc_events);
    assert!(
        !p.krc_events
            .iter()
            .any(|e| matches!(e, KrcEvent::FellBack { .. })),
        "{:?}",
        p.krc_events
    );
}
