//! The bridge's loop on the FRI link against `phri krc-sim` over real UDP: a cycle over FRI,
//! and the simulator's fault injection (loss, an outage, duplicates and reordering, a drop to
//! monitor mode mid-cycle, a drive error). In every case the bridge never commands a jump (the
//! simulated KRC would fall back with "set-point jump"), stops safely, and recovers after a
//! reset.
//!
//! This machine is a 2-core virtual machine whose CPUs the host deschedules for up to tens of
//! milliseconds now and then (more under load), and whose timers wake late: on an idle day
//! the simulated KRC in real time sent 600 measurements a second and saw 70-80 % of them
//! answered. These tests are about the bridge's reactions, not the link's quality, so the
//! simulated KRC runs in lockstep (its default, without `--realtime`): it waits for each answer, up to 2 s,
//! on simulated time, and only the injected faults cost answers. Beyond that it tolerates 40
//! missing answers in a row and an answer rate down to 60 % (`--ok-rate 0.6`), and enters
//! command mode from 90 % (`--perfect-rate 0.9`), unless a test sets its own, for the
//! injected loss. The bridge keeps the wall clock: a stall of the KRC's process still
//! misses measurements, of which it tolerates 20. PHRI_TEST_VERBOSE=1 shows both sides; the
//! KRC's log is printed when a test fails.

use std::io::Read;
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bridge::link::{FriLink, FriLinkConfig};
use bridge::runtime::{BridgeHandle, LoopConfig, RealTime, Request, spawn};
use bridge::{BridgeCommand, BridgeCore, BridgeEvent, CoreConfig, Fault, Mode};
use control::{TrainOptions, ValidParams, train};
use sim::scenario::reference_demonstration;

/// The bridge's tolerance of missing measurements in these tests (10 by default).
const BRIDGE_MISSED: u32 = 20;

/// The CPU the bridge's loop and the simulated KRC share. This VM's host takes a vCPU away
/// for 10 ms and more several times a second and for 40 ms or more every few seconds, idle
/// or busy (a 1 ms sleep at SCHED_FIFO, and a spinning loop, see the same gaps). With the
/// KRC on one vCPU and the bridge on the other, such a gap of the KRC's alone is a silence
/// the bridge's watchdog counts (20 waits of 2 ms and it faults), though a real KRC is never
/// held off. On one vCPU the host stalls both alike: the bridge's loop, held off too, sees
/// no more than a wait or two without a measurement, as the KRC's own clock, in lockstep,
/// sees no gap at all. What each test injects still reaches the bridge as it would.
fn rig_cpu() -> usize {
    std::thread::available_parallelism().map_or(0, |n| n.get() - 1)
}

struct Rig {
    krc: Option<Child>,
    krc_args: Vec<String>,
    port: u16,
    log: std::path::PathBuf,
    started: Instant,
    handle: Option<BridgeHandle>,
    events: Vec<BridgeEvent>,
    mode: Mode,
    fri_state: u8,
    rejected: u64,
    missed_max: u32,
    /// The newest sample.
    last: bridge::Sample,
    /// The largest operator's force per axis in any sample since it was last cleared.
    f_op_max: [f64; 3],
    /// The first sample in fault since it was last cleared.
    first_fault: Option<bridge::Sample>,
    /// Every sample, and every health report's period and FRI state, while `tracing` (the
    /// monitor-mode and wall tests read them afterwards).
    tracing: bool,
    trace: Vec<bridge::Sample>,
    fri_trace: Vec<(u64, u8)>,
    /// The newest period seen in a state sample, and the period of the health report the
    /// FRI state was last read from.
    sample_seq: u64,
    fri_seq: u64,
    /// `commanding` trusts only FRI states reported after this period (set at a reset: a
    /// report from before it may still be in the queue).
    fresh_after: u64,
    next_id: u64,
    /// State samples seen in a cycle with the controller's desired orientation, and the
    /// largest rotational stiffness among them.
    oriented: (u64, f64),
}

impl Drop for Rig {
    fn drop(&mut self) {
        if let Some(krc) = self.krc.as_mut() {
            let _ = krc.kill();
            let _ = krc.wait();
        }
        if std::thread::panicking() || std::env::var_os("PHRI_TEST_VERBOSE").is_some() {
            eprintln!("--- simulated KRC:\n{}", self.krc_log());
        }
        let _ = std::fs::remove_file(&self.log);
    }
}

impl Rig {
    fn start(extra: &[&str]) -> (Self, std::sync::MutexGuard<'static, ()>) {
        Self::start_tolerating(extra, BRIDGE_MISSED)
    }

    /// [`Rig::start`] with the bridge tolerating `missed` missing measurements in a row.
    fn start_tolerating(extra: &[&str], missed: u32) -> (Self, std::sync::MutexGuard<'static, ()>) {
        let (mut rig, serial) = Self::unconnected_tolerating(extra, missed);
        rig.connect();
        (rig, serial)
    }

    /// [`Rig::start`] with the link driving the arm in `mode`.
    fn start_in(
        extra: &[&str],
        mode: fri::DriveMode,
    ) -> (Self, std::sync::MutexGuard<'static, ()>) {
        let (mut rig, serial) = Self::unconnected_with(extra, BRIDGE_MISSED, mode);
        rig.connect();
        (rig, serial)
    }

    /// The bridge's loop on the FRI link, with no KRC sending yet.
    fn unconnected(extra: &[&str]) -> (Self, std::sync::MutexGuard<'static, ()>) {
        Self::unconnected_tolerating(extra, BRIDGE_MISSED)
    }

    fn unconnected_tolerating(
        extra: &[&str],
        missed: u32,
    ) -> (Self, std::sync::MutexGuard<'static, ()>) {
        Self::unconnected_with(extra, missed, fri::DriveMode::JointTorque)
    }

    fn unconnected_with(
        extra: &[&str],
        missed: u32,
        mode: fri::DriveMode,
    ) -> (Self, std::sync::MutexGuard<'static, ()>) {
        Self::unconnected_configured(extra, missed, mode, |_| {})
    }

    /// [`Rig::start_in`] with the core's settings changed by `configure`.
    fn start_configured(
        extra: &[&str],
        mode: fri::DriveMode,
        configure: impl FnOnce(&mut CoreConfig),
    ) -> (Self, std::sync::MutexGuard<'static, ()>) {
        let (mut rig, serial) = Self::unconnected_configured(extra, BRIDGE_MISSED, mode, configure);
        rig.connect();
        (rig, serial)
    }

    fn unconnected_configured(
        extra: &[&str],
        missed: u32,
        mode: fri::DriveMode,
        configure: impl FnOnce(&mut CoreConfig),
    ) -> (Self, std::sync::MutexGuard<'static, ()>) {
        // One simulated KRC at a time: they are real-time processes on a small machine.
        static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let link_config = FriLinkConfig {
            bind: "127.0.0.1:0".parse::<SocketAddr>().unwrap(),
            krc_address: Some("127.0.0.1".parse().unwrap()),
            mode,
            ..FriLinkConfig::default()
        };
        let link = FriLink::bind(link_config).unwrap();
        let port = link.local_addr().unwrap().port();
        let remote = format!("127.0.0.1:{port}");
        let mut args: Vec<String> = vec![
            "krc-sim".into(),
            "--remote".into(),
            remote,
            "--verbose".into(),
        ];
        for (flag, default) in [
            ("--max-missed", "40"),
            ("--ok-rate", "0.6"),
            ("--perfect-rate", "0.9"),
        ] {
            if !extra.contains(&flag) {
                args.extend([flag.to_string(), default.to_string()]);
            }
        }
        args.extend(extra.iter().map(|a| a.to_string()));
        let log = std::env::temp_dir().join(format!(
            "phri-bridge-fri-{}-{}.log",
            std::process::id(),
            port
        ));

        // The bridge's own tolerance of missing measurements, 10 by default, is 20 here for
        // the same reason; a 50 ms outage (25 missing waits of 2 ms) still exceeds it.
        let mut core_config = CoreConfig {
            limits: bridge::Limits {
                max_missed_measurements: missed,
                ..bridge::Limits::default()
            },
            // As phri-bridge sets it (robot-bridge/src/cli.rs).
            rotation_bound: link_config.rotation_bound(),
            ..CoreConfig::default()
        };
        configure(&mut core_config);
        let core = BridgeCore::new(core_config, ValidParams::default()).unwrap();
        let handle = spawn(
            core,
            Box::new(link),
            LoopConfig {
                // SCHED_FIFO where permitted, as the real bridge runs: on a small shared
                // machine the normal scheduler can delay an answer by milliseconds.
                realtime: Some(RealTime {
                    priority: Some(50),
                    cpu: Some(rig_cpu()),
                    lock_memory: false,
                }),
                report_every: Duration::from_millis(100),
                ..LoopConfig::default()
            },
        );
        (
            Rig {
                krc: None,
                krc_args: args,
                port,
                log,
                started: Instant::now(),
                handle: Some(handle),
                events: Vec::new(),
                mode: Mode::Idle,
                fri_state: 0,
                rejected: 0,
                missed_max: 0,
                last: bridge::Sample::default(),
                f_op_max: [0.0; 3],
                first_fault: None,
                tracing: false,
                trace: Vec::new(),
                fri_trace: Vec::new(),
                sample_seq: 0,
                fri_seq: 0,
                fresh_after: 0,
                next_id: 1,
                oriented: (0, 0.0),
            },
            serial,
        )
    }

    /// Starts the simulated KRC.
    fn connect(&mut self) {
        let file = std::fs::File::create(&self.log).unwrap();
        let cpu = rig_cpu();
        let mut command = Command::new(env!("CARGO_BIN_EXE_phri"));
        // SAFETY: between fork and exec only sched_setaffinity runs (pin_to_cpu's promise).
        unsafe {
            std::os::unix::process::CommandExt::pre_exec(&mut command, move || {
                bridge::runtime::pin_to_cpu(cpu)
            });
        }
        self.krc = Some(
            command
                .args(&self.krc_args)
                .stdout(Stdio::from(file.try_clone().unwrap()))
                .stderr(Stdio::from(file))
                .spawn()
                .unwrap(),
        );
        self.started = Instant::now();
    }

    fn h(&mut self) -> &mut BridgeHandle {
        self.handle.as_mut().unwrap()
    }

    fn pump(&mut self) {
        let mut mode = self.mode;
        let mut fri = self.fri_state;
        let h = self.handle.as_mut().unwrap();
        while let Ok(s) = h.samples.pop() {
            if s.mode == Mode::Running && s.orientation_d.is_some() && s.orientation.is_some() {
                self.oriented = (self.oriented.0 + 1, self.oriented.1.max(s.k_r));
            }
            mode = s.mode;
            if s.mode == Mode::Fault && self.first_fault.is_none() {
                self.first_fault = Some(s);
            }
            if self.tracing {
                self.trace.push(s);
            }
            for (m, f) in self.f_op_max.iter_mut().zip(s.f_op) {
                *m = m.max(f);
            }
            self.last = s;
            self.sample_seq = s.seq;
        }
        while let Ok(e) = h.events.pop() {
            self.events.push(e);
        }
        while let Ok(r) = h.health.pop() {
            fri = r.fri_state;
            if self.tracing {
                self.fri_trace.push((r.seq, r.fri_state));
            }
            self.fri_seq = r.seq;
            self.rejected = r.rejected_datagrams;
            self.missed_max = self.missed_max.max(r.missed_measurements);
            if std::env::var_os("PHRI_TEST_VERBOSE").is_some() {
                eprintln!(
                    "bridge health: missed deadlines {} compute p99 {} max {} missed {}",
                    r.missed_deadlines, r.compute.p99_us, r.compute.max_us, r.missed_measurements
                );
            }
        }
        while let Ok(r) = h.recordings.pop() {
            let _ = h.buffers.push(r.samples);
        }
        self.mode = mode;
        self.fri_state = fri;
    }

    fn until(&mut self, limit: Duration, done: impl Fn(&Rig) -> bool) -> bool {
        let end = Instant::now() + limit;
        while Instant::now() < end {
            self.pump();
            if done(self) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        false
    }

    fn command(&mut self, command: BridgeCommand) -> Result<(), String> {
        let id = self.next_id;
        self.next_id += 1;
        self.h()
            .requests
            .push(Request::new(id, command))
            .map_err(|_| "queue full".to_string())?;
        let end = Instant::now() + Duration::from_secs(30);
        while Instant::now() < end {
            self.pump();
            if let Ok(r) = self.h().replies.pop() {
                return r.result.map_err(|e| e.to_string());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Err("no reply".into())
    }

    /// Waits until the loop has run `n` more periods (the robot's time, not this thread's):
    /// whatever a command sent before would have done, it has had that long to do.
    fn periods(&mut self, n: u64) {
        self.pump();
        let from = self.sample_seq;
        assert!(
            self.until(Duration::from_secs(30), |r| r.sample_seq >= from + n),
            "the loop ran {} of {n} periods in 30 s",
            self.sample_seq - from
        );
    }

    fn run_cycle(&mut self) -> bool {
        self.command(BridgeCommand::StartCycle).unwrap();
        self.until(Duration::from_secs(60), |r| {
            r.events.iter().any(|e| {
                matches!(
                    e,
                    BridgeEvent::CycleFinished { .. } | BridgeEvent::Faulted { .. }
                )
            })
        }) && self
            .events
            .iter()
            .any(|e| matches!(e, BridgeEvent::CycleFinished { .. }))
    }

    /// A cycle that runs to its end, for the tests whose subject comes after (or beside)
    /// it. A host stall of this VM long enough for the KRC to fall back, or for the
    /// bridge's watchdog, ends a cycle with a link or missed-measurement fault: that
    /// attempt is reset and the cycle run again, at most three times in all. Any other
    /// fault, or a third interrupted attempt, fails.
    fn completes_a_cycle(&mut self) -> bool {
        for attempt in 1..=3 {
            if self.run_cycle() {
                return true;
            }
            let fault = self.fault();
            if attempt == 3
                || !matches!(
                    fault,
                    Some(Fault::Link { .. } | Fault::MissedMeasurements { .. })
                )
            {
                return false;
            }
            eprintln!("attempt {attempt}: the cycle ended with {fault:?} (a host stall); again");
            self.reset_and_recover();
            self.events.clear();
        }
        false
    }

    fn krc_log(&self) -> String {
        let mut text = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut text);
        }
        text
    }

    /// The first fault the bridge reported.
    fn fault(&self) -> Option<Fault> {
        self.events.iter().find_map(|e| match e {
            BridgeEvent::Faulted { fault } => Some(fault.clone()),
            _ => None,
        })
    }

    /// Waits for command mode, with the bridge idle and holding, resetting any fault on the
    /// way. In a set-up, a fault is not the test's subject (this 2-core VM stalls both
    /// real-time processes at start now and then, and the bridge then misses more than 20
    /// measurements): it is reset and forgotten, so the test's own scenario starts from a
    /// clean state. After a test's fault, a reset while its cause lasts faults again, and is
    /// repeated until the cause is gone, as an operator would.
    fn commanding(&mut self, limit: Duration) -> bool {
        let end = Instant::now() + limit;
        while Instant::now() < end {
            if self.until(Duration::from_millis(50), |r| {
                r.fri_state == 2 && r.mode == Mode::Idle && r.fri_seq > r.fresh_after
            }) {
                return true;
            }
            if self.mode == Mode::Fault {
                eprintln!(
                    "waiting for command mode: the bridge faulted ({:?}); reset",
                    self.fault()
                );
                let _ = self.command(BridgeCommand::ResetFault);
                self.fresh_after = self.sample_seq;
                self.events.clear();
                self.mode = Mode::Idle;
            }
        }
        false
    }

    /// A reset after a fault, then back in command mode, idle (resetting again while the
    /// fault's cause lasts).
    fn reset_and_recover(&mut self) {
        assert!(self.until(Duration::from_secs(30), |r| r.mode == Mode::Fault));
        // Nothing starts before a reset: the bridge answers, and refuses.
        let refusal = self.command(BridgeCommand::StartCycle).unwrap_err();
        assert!(refusal.contains("fault"), "{refusal}");
        self.command(BridgeCommand::ResetFault).unwrap();
        self.fresh_after = self.sample_seq;
        assert!(
            self.commanding(Duration::from_secs(30)),
            "back in command mode after the reset: {:?}",
            self.events
        );
    }

    /// Stops the loop; asserts the KRC never saw a jump or a non-finite value.
    fn finish(mut self) {
        if let Some(h) = self.handle.take() {
            h.stop().unwrap();
        }
        let log = self.krc_log();
        for bad in [
            "set-point jump",
            "non-finite command",
            "fell back to monitor mode: limit",
        ] {
            assert!(!log.contains(bad), "the KRC saw: {bad}");
        }
    }
}

fn model() -> control::DmpModel {
    train(&reference_demonstration(4.0), &TrainOptions::default()).unwrap()
}

#[test]
fn a_cycle_over_fri() {
    let (mut rig, _serial) = Rig::start(&[]);
    assert!(
        rig.commanding(Duration::from_secs(30)),
        "the KRC entered command mode"
    );
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    // Issue 17: in torque mode the bridge sends the controller's moment, its gains scaled
    // into link 7's bound (`fri.rot_stiffness` 10 Nm/rad, `fri.rot_damping` 0.05 Nm s/rad,
    // docs/real-robot.md) as a whole. The defaults' damping binds: (0.05 / 0.12)^2.
    let find = |events: &[BridgeEvent]| {
        events.iter().find_map(|e| match e {
            BridgeEvent::RotationScaled {
                scale,
                stiffness,
                damping,
            } => Some((*scale, *stiffness, *damping)),
            _ => None,
        })
    };
    assert!(rig.until(Duration::from_secs(30), |r| find(&r.events).is_some()));
    let scaled = find(&rig.events);
    assert!(rig.completes_a_cycle(), "{:?}", rig.events);
    assert_eq!(rig.fault(), None);
    let link = FriLinkConfig::default();
    let (scale, stiffness, damping) = scaled.expect("the rotation scaled into the link's bound");
    assert!(
        stiffness <= link.rot_stiffness && (damping - link.rot_damping).abs() < 1e-12,
        "{stiffness} Nm/rad, {damping} Nm s/rad"
    );
    assert!((scale - (0.05f64 / 0.12).powi(2)).abs() < 1e-12, "{scale}");
    let r = control::ControllerParams::default().rotation.scaled(scale);
    let (samples, k_r) = rig.oriented;
    assert!(
        samples > 100,
        "{samples} samples of the cycle had a desired orientation"
    );
    assert!(
        k_r > r.k_init && k_r <= r.k_max,
        "k_r rose to {k_r}, in force ({}, {}]",
        r.k_init,
        r.k_max
    );
    rig.finish();
}

/// Issue 17: in Cartesian impedance mode the KRC evaluates the rotational spring itself, so
/// the link reports the orientation and the controller commands it during a cycle (its q_d
/// at k_c + beta k_r, its damping as KUKA's ratio per axis); the cycle runs to its end with
/// no set-point jump, and the gains are the controller's own (no scaling). Torque mode:
/// `a_cycle_over_fri`.
#[test]
fn in_cartesian_impedance_mode_a_cycle_commands_the_orientation() {
    let (mut rig, _serial) = Rig::start_in(&[], fri::DriveMode::CartesianImpedance);
    assert!(
        rig.commanding(Duration::from_secs(30)),
        "the KRC entered command mode"
    );
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    assert!(rig.completes_a_cycle(), "{:?}", rig.events);
    assert_eq!(rig.fault(), None);
    let (samples, k_r) = rig.oriented;
    assert!(
        samples > 100,
        "{samples} samples of the cycle had a desired orientation"
    );
    let r = control::ControllerParams::default().rotation;
    assert!(k_r > r.k_init, "k_r rose to {k_r} only");
    assert!(
        !rig.events
            .iter()
            .any(|e| matches!(e, BridgeEvent::RotationScaled { .. })),
        "{:?}",
        rig.events
    );
    assert!(!rig.krc_log().contains("jump"), "{}", rig.krc_log());
    rig.finish();
}

#[test]
fn one_percent_loss_duplicates_and_reordering_are_bridged() {
    let (mut rig, _serial) = Rig::start(&[
        "--drop-rate",
        "0.01",
        "--duplicate-rate",
        "0.02",
        "--reorder-rate",
        "0.01",
        "--seed",
        "3",
    ]);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    assert!(rig.completes_a_cycle(), "{:?}", rig.events);
    rig.finish();
}

#[test]
fn ten_percent_loss_mid_cycle_stops_safely_and_recovers_once_it_ends() {
    // 10 % each way leaves ~81 % of the answers: below the KRC's 90 % "OK" level. (From the
    // start, the KRC would not even enter command mode.) The KRC's fall-back is the one
    // reaction: the bridge tolerates 500 missing measurements here, so a stall of this
    // machine cannot fault it first.
    let (mut rig, _serial) = Rig::start_tolerating(
        &[
            "--drop-rate",
            "0.1",
            "--drop-from-s",
            "3",
            "--drop-until-s",
            "5",
            "--ok-rate",
            "0.9",
            "--seed",
            "5",
        ],
        500,
    );
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    assert!(!rig.run_cycle(), "the loss must interrupt the cycle");
    assert!(
        matches!(rig.fault(), Some(Fault::Link { .. })),
        "{:?}",
        rig.fault()
    );
    // The loss ends 5 s after the KRC started: until then the KRC stays in monitor mode and
    // the reset is repeated (`commanding`). (A full cycle after a recovery is the other
    // tests' business: this one keeps the strict 90 % level, which a busy machine can miss.)
    rig.reset_and_recover();
    rig.finish();
}

#[test]
fn an_outage_is_a_fault_and_the_bridge_recovers() {
    // The bridge's watchdog is the one reaction: the KRC here tolerates any number of
    // missing answers and any answer rate, so it never falls back first, and the outage
    // (200 ms, 100 waits of 2 ms) exceeds the bridge's 20 even if this machine stalls it.
    let (mut rig, _serial) = Rig::start(&[
        "--outage-every-s",
        "3",
        "--outage-ms",
        "200",
        "--max-missed",
        "1000000",
        "--ok-rate",
        "0",
    ]);
    assert!(rig.commanding(Duration::from_secs(30)));
    assert!(
        rig.until(Duration::from_secs(6), |r| r.mode == Mode::Fault),
        "the 200 ms outage is detected"
    );
    assert!(
        matches!(rig.fault(), Some(Fault::MissedMeasurements { .. })),
        "{:?}",
        rig.fault()
    );
    // A reset while the link is still out faults again at once, and is repeated until the
    // link is back.
    rig.reset_and_recover();
    rig.finish();
}

#[test]
fn a_drop_to_monitor_mode_mid_cycle_stops_safely_and_recovers_after_reset() {
    let (mut rig, _serial) = Rig::start(&["--quality-drop-at-s", "3.0", "--quality-drop-s", "0.5"]);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    assert!(
        !rig.run_cycle(),
        "the quality drop must interrupt the cycle"
    );
    assert!(
        matches!(rig.fault(), Some(Fault::Link { .. })),
        "{:?}",
        rig.fault()
    );
    rig.reset_and_recover();
    rig.events.clear();
    assert!(
        rig.completes_a_cycle(),
        "a cycle after recovery: {:?}",
        rig.events
    );
    rig.finish();
}

#[test]
fn a_drop_to_monitor_mode_while_idle_is_no_fault_and_command_mode_comes_back_by_itself() {
    // Nothing runs: the KRC takes the arm back and holds it itself, so the bridge reports the
    // interruption, asks for command mode again, and is back without a reset.
    let (mut rig, _serial) = Rig::start(&["--quality-drop-at-s", "3.0", "--quality-drop-s", "0.5"]);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.events.clear();
    assert!(
        rig.until(Duration::from_secs(10), |r| r
            .events
            .iter()
            .any(|e| matches!(e, BridgeEvent::LinkInterrupted { .. }))),
        "the quality drop was reported: {:?}",
        rig.events
    );
    // Only FRI states reported after the interruption count.
    rig.fresh_after = rig.sample_seq;
    assert!(
        rig.until(Duration::from_secs(10), |r| r.fri_state == 2
            && r.fri_seq > r.fresh_after),
        "back in command mode without a reset"
    );
    assert_eq!(rig.mode, Mode::Idle);
    assert_eq!(rig.fault(), None, "{:?}", rig.events);
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    assert!(
        rig.run_cycle(),
        "a cycle after the interruption: {:?}",
        rig.events
    );
    rig.finish();
}

#[test]
fn a_drive_error_mid_cycle_stops_safely_and_recovers_after_reset() {
    let (mut rig, _serial) = Rig::start(&["--drive-error-at-s", "3.0", "--drive-error-s", "0.5"]);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    assert!(!rig.run_cycle(), "the drive error must interrupt the cycle");
    assert!(
        matches!(rig.fault(), Some(Fault::Link { .. })),
        "{:?}",
        rig.fault()
    );
    // Reset at once, during the drive error (0.5 s): the simulated KRC's program disarms at
    // every period of it, so the reset's renewed request is lost; the link renews it again
    // once the drives are back on and the KRC stays in monitor mode.
    rig.reset_and_recover();
    rig.events.clear();
    assert!(
        rig.completes_a_cycle(),
        "a cycle after recovery: {:?}",
        rig.events
    );
    rig.finish();
}

#[test]
fn before_the_krc_connects_motion_is_refused_at_once_and_nothing_starts_when_it_does() {
    let (mut rig, _serial) = Rig::unconnected(&[]);
    for command in [
        BridgeCommand::LoadModel(Box::new(model()), None),
        BridgeCommand::StartCycle,
        BridgeCommand::StartTeach,
    ] {
        // Refused, not queued: a queued command would be answered "expired" after its
        // deadline, or applied once the KRC connects.
        let err = rig.command(command).unwrap_err();
        assert!(err.contains("no measurement from the robot yet"), "{err}");
    }
    rig.connect();
    assert!(rig.commanding(Duration::from_secs(30)), "{:?}", rig.events);
    // Connected and commanding, idle: nothing queued earlier starts now, in half a second
    // of the loop's periods; and the refusal below says no model was ever loaded.
    rig.periods(500);
    assert_eq!(rig.mode, Mode::Idle);
    assert!(
        !rig.events.iter().any(|e| matches!(
            e,
            BridgeEvent::ModelSwapped
                | BridgeEvent::MovingToStart { .. }
                | BridgeEvent::CycleStarted { .. }
                | BridgeEvent::TeachStarted { .. }
        )),
        "{:?}",
        rig.events
    );
    assert_eq!(
        rig.command(BridgeCommand::StartCycle).unwrap_err(),
        "no model loaded: a cycle needs one"
    );
    rig.finish();
}

#[test]
fn in_monitor_mode_a_cycle_start_is_refused() {
    // The KRC's quality stays BAD: its KRL program never switches to command mode.
    let (mut rig, _serial) = Rig::start(&["--quality-drop-at-s", "0", "--quality-drop-s", "1000"]);
    assert!(rig.until(Duration::from_secs(10), |r| r.fri_state == 1));
    let commands: [fn() -> BridgeCommand; 3] = [
        || BridgeCommand::LoadModel(Box::new(model()), None),
        || BridgeCommand::StartTeach,
        || BridgeCommand::StartCycle,
    ];
    for command in commands {
        let err = rig.refusal_in_monitor_mode(command);
        assert!(
            err.contains("not in command mode"),
            "{err}: {:?}",
            rig.fault()
        );
    }
    rig.finish();
}

impl Rig {
    /// The bridge's answer to a command sent in monitor mode. A host stall of this VM
    /// long enough for the bridge's watchdog faults the bridge even in monitor mode (ci24),
    /// and a faulted bridge refuses everything for that reason instead: such a fault is
    /// reset, the link waited for in monitor mode again, and the command sent again, at
    /// most three times in all.
    fn refusal_in_monitor_mode(&mut self, command: impl Fn() -> BridgeCommand) -> String {
        for attempt in 1..=3 {
            let err = refused(self.command(command()));
            let fault = self.fault();
            let stalled = matches!(
                fault,
                Some(Fault::Link { .. } | Fault::MissedMeasurements { .. })
            );
            if attempt == 3 || !stalled || !err.contains("in fault") {
                return err;
            }
            eprintln!("attempt {attempt}: the bridge faulted with {fault:?} (a host stall); reset");
            self.command(BridgeCommand::ResetFault).unwrap();
            self.events.clear();
            assert!(
                self.until(Duration::from_secs(10), |r| r.mode == Mode::Idle
                    && r.fri_state == 1),
                "back in monitor mode after the reset: {:?}",
                self.events
            );
        }
        unreachable!()
    }
}

fn refused(result: Result<(), String>) -> String {
    match result {
        Ok(()) => panic!("a command in monitor mode was accepted"),
        Err(e) => e,
    }
}

/// Sends valid-looking measurements to `to` at 2 kHz from `from` until `stop`.
fn flood(
    from: &str,
    to: u16,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<u64> {
    let socket = std::net::UdpSocket::bind(from).unwrap();
    std::thread::spawn(move || {
        let mut krc = fri::KrcSession::open(fri::KrcConfig::default(), [0.0; 7], [0.0; 12]);
        let robot = fri::RobotData::default();
        let mut buf = [0u8; fri::MSR_SIZE];
        let start = Instant::now();
        let mut sent = 0u64;
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            krc.measurement(start.elapsed(), &robot).encode(&mut buf);
            if socket.send_to(&buf, ("127.0.0.1", to)).is_ok() {
                sent += 1;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        sent
    })
}

#[test]
fn a_foreign_sender_at_2_khz_neither_takes_over_nor_feeds_the_watchdog() {
    let (mut rig, _serial) = Rig::start(&[]);
    assert!(rig.commanding(Duration::from_secs(30)));
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    // One from another address (127.0.0.2: not fri.krc_address), one from the KRC's own
    // address but another port (not the session's peer).
    let floods = [
        flood("127.0.0.2:0", rig.port, stop.clone()),
        flood("127.0.0.1:0", rig.port, stop.clone()),
    ];
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    assert!(rig.completes_a_cycle(), "{:?}", rig.events);
    assert_eq!(rig.fault(), None);
    assert!(
        rig.until(Duration::from_secs(30), |r| r.rejected > 1000),
        "rejected {}",
        rig.rejected
    );
    // The KRC goes silent while the floods go on: the watchdog must still fire.
    let pid = rig.krc.as_ref().unwrap().id() as libc::pid_t;
    // SAFETY: a plain kill(2) of our own child.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    let fired = rig.until(Duration::from_secs(30), |r| {
        matches!(r.fault(), Some(Fault::MissedMeasurements { .. }))
    });
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent: u64 = floods.into_iter().map(|f| f.join().unwrap()).sum();
    assert!(fired, "no missed-measurement fault: {:?}", rig.events);
    assert!(sent > 2000, "{sent}");
    rig.reset_and_recover();
    rig.finish();
}

/// Sends `force` as a remote operator would, at about 1 kHz for `seconds`, into the loop's
/// teleop slot (the path the Zenoh subscriber takes). Samples the bridge refuses because the
/// robot does not execute commands are counted: the number taken and the number refused.
fn operate(
    slot: std::sync::Arc<bridge::teleop::TeleopSlot>,
    force: [f64; 3],
    seconds: f64,
) -> (u64, u64) {
    let mut receiver = bridge::teleop::TeleopReceiver::new(0.25);
    let start = Instant::now();
    let mut seq = 0;
    let (mut taken, mut refused) = (0, 0);
    while start.elapsed().as_secs_f64() < seconds {
        seq += 1;
        let now = bridge::link::wall_clock_ns();
        let body = format!(
            "{{\"seq\":{seq},\"stamp_ns\":{now},\"force\":[{},{},{}]}}",
            force[0], force[1], force[2]
        );
        match receiver.take(&slot, body.as_bytes(), now) {
            Ok(()) => taken += 1,
            Err(bridge::teleop::Refused::NotCommandable) => refused += 1,
            Err(e) => panic!("{e}"),
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    (taken, refused)
}

#[test]
fn an_operator_jogs_the_arm_over_fri_and_its_force_is_capped() {
    let (mut rig, _serial) = Rig::start(&[]);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.periods(100);
    let before = rig.last.p;
    let slot = rig.handle.as_ref().unwrap().teleop.clone();
    // 100 N asked, along +x: capped to 40 N, which jogs at the jog's limit, 0.15 m/s. Every
    // sample the loop publishes while the operator sends is read (`Rig::f_op_max`).
    rig.f_op_max = [0.0; 3];
    let sender = {
        let slot = slot.clone();
        std::thread::spawn(move || operate(slot, [100.0, 0.0, 0.0], 0.5))
    };
    while !sender.is_finished() {
        rig.pump();
        std::thread::sleep(Duration::from_millis(1));
    }
    sender.join().unwrap();
    // The deadman stops the jog; the arm settles where the set-point stopped.
    // No operator force in force, and the arm at rest.
    let settled = |r: &Rig| {
        r.last.f_op == [0.0; 3] && r.last.v.iter().map(|c| c * c).sum::<f64>() < 0.005 * 0.005
    };
    assert!(rig.until(Duration::from_secs(30), settled));
    let f_op_max = rig.f_op_max[0];
    assert!(
        (f_op_max - 40.0).abs() < 1e-9,
        "the operator's force {f_op_max} N, capped at 40"
    );
    // Along +x; how far depends on how steadily this host let the sender run its half
    // second (a stalled sender meets the deadman sooner).
    let moved = rig.last.p[0] - before[0];
    assert!(moved > 0.01, "the arm moved {moved} m along +x over FRI");
    assert_eq!(rig.mode, Mode::Idle);
    assert_eq!(rig.fault(), None, "{:?}", rig.events);
    // A gentler jog back along -x.
    let before = rig.last.p;
    operate(slot, [-20.0, 0.0, 0.0], 0.5);
    assert!(rig.until(Duration::from_secs(30), settled));
    assert!(
        rig.last.p[0] < before[0] - 0.005,
        "{:?} then {:?}",
        before,
        rig.last.p
    );
    rig.finish();
}

/// One line of `phri krc-sim --record`: the period, when it was recorded, the commanded
/// joint torques and the flange force they amount to (from the simulator's own Jacobian).
struct Commanded {
    wall_ns: u64,
    period: u64,
    /// The bridge answered this period; otherwise the KRC held the previous command.
    answered: bool,
    /// The measured joint angles, rad.
    q: [f64; 7],
    force: [f64; 3],
    /// The wall's contact force on the flange (`--wall`), N.
    contact: [f64; 3],
}

fn read_record(path: &std::path::Path) -> Vec<Commanded> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().expect("the record's header");
    assert!(
        header.starts_with("wall_ns,period,answered,q1,"),
        "{header}"
    );
    lines
        // The line being written when the file was read may be cut short.
        .filter_map(|line| {
            let v: Vec<f64> = line
                .split(',')
                .map(|c| c.parse().ok())
                .collect::<Option<_>>()?;
            (v.len() == 3 + 7 + 7 + 3 + 3).then(|| Commanded {
                wall_ns: v[0] as u64,
                period: v[1] as u64,
                answered: v[2] == 1.0,
                q: std::array::from_fn(|i| v[3 + i]),
                force: [v[17], v[18], v[19]],
                contact: [v[20], v[21], v[22]],
            })
        })
        .collect()
}

#[test]
fn during_a_cycle_over_fri_the_commanded_torques_carry_the_operators_capped_force() {
    // The oracle is the simulated KRC: it records the joint torques it was sent, and the
    // flange force they amount to through its own Jacobian. The operator asks for 100 N
    // for 0.1 s early in a cycle, while the arm is still slow, across the path (which starts along
    // (0.1, 0.3, ...): a push along it would lead the DMP and speed the reference up). The
    // bridge lets an operator's force change by at most `max_force / ramp` (0.8 N per 1 ms
    // period: a 40 N step whipped the wrist past its velocity limit, see `Teleop::shape`).
    // So the commanded force, still in the period before, rises by exactly that in the period
    // the force arrives, in the push's direction, and keeps rising at about that rate (the
    // controller's own force changes by hundredths of a newton a period): the cap, read off
    // the torques, is that step times `ramp / dt`.
    let across = [3.0 / 10f64.sqrt(), -1.0 / 10f64.sqrt(), 0.0];
    let record = std::env::temp_dir().join(format!("phri-krc-record-{}.csv", std::process::id()));
    let path = record.to_str().unwrap().to_string();
    let (mut rig, _serial) = Rig::start(&["--record", &path]);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.command(BridgeCommand::LoadModel(Box::new(model()), None))
        .unwrap();
    let slot = rig.handle.as_ref().unwrap().teleop.clone();
    let along = |d: &[f64; 3]| (0..3).map(|i| d[i] * across[i]).sum::<f64>();
    let teleop = control::TeleopParams::default();
    let rate = teleop.max_force / teleop.ramp * 1e-3;
    let mut steps = None;
    for attempt in 1..=5 {
        rig.events.clear();
        rig.command(BridgeCommand::StartCycle).unwrap();
        assert!(rig.until(Duration::from_secs(30), |r| r.mode == Mode::Running));
        // Past the touch detector's 0.1 s tare (a force at the cycle's start is tared as none).
        rig.periods(300);
        let on = bridge::link::wall_clock_ns();
        let sender = {
            let slot = slot.clone();
            std::thread::spawn(move || operate(slot, across.map(|c| 100.0 * c), 0.1))
        };
        while !sender.is_finished() {
            rig.pump();
            std::thread::sleep(Duration::from_millis(2));
        }
        sender.join().unwrap();
        let done = rig.until(Duration::from_secs(60), |r| {
            r.events.iter().any(|e| {
                matches!(
                    e,
                    BridgeEvent::CycleFinished { .. } | BridgeEvent::Faulted { .. }
                )
            })
        });
        assert!(done, "{:?}", rig.events);
        let rows = read_record(&record);
        // The periods from just before the push on (however late this host let the sender
        // start; the onset is found in the record, not assumed at a time).
        let window: Vec<&Commanded> = rows
            .iter()
            .filter(|c| c.wall_ns + 30_000_000 >= on)
            .collect();
        // Each period's step in the commanded force. A period the bridge's answer missed
        // holds the previous command: its step is zero and the next one doubles (ci19 saw
        // that in the push). So a step counts only between two consecutive periods that
        // both got a fresh command, and the ten periods either side of the push's onset must
        // all be such steps. The VM misses about 2 % of the answers, in bursts (ci24 saw
        // three windows of 130 periods each broken): only the onset's neighbourhood needs
        // to be whole.
        let raw: Vec<[f64; 3]> = window
            .windows(2)
            .map(|w| std::array::from_fn(|i| w[1].force[i] - w[0].force[i]))
            .collect();
        let fresh: Vec<bool> = window
            .windows(2)
            .map(|w| w[1].period == w[0].period + 1 && w[0].answered && w[1].answered)
            .collect();
        let onset = raw.iter().position(|d| along(d) > rate / 2.0);
        // A stall of the simulator's process the bridge's watchdog saw is no verdict on the
        // push either.
        let stalled = matches!(
            rig.fault(),
            Some(Fault::MissedMeasurements { .. } | Fault::Link { .. })
        );
        match onset {
            Some(onset)
                if !stalled
                    && onset > 10
                    && onset + 10 < raw.len()
                    && fresh[onset - 10..=onset + 10].iter().all(|&f| f) =>
            {
                steps = Some((raw, fresh, onset, rows));
                break;
            }
            _ => {}
        }
        // A host stall ended the cycle, broke the link or missed an answer next to the
        // push's onset: again.
        eprintln!(
            "attempt {attempt}: the push's onset {onset:?} of {} steps, not inside ten fresh commands either side: {:?}",
            raw.len(),
            rig.fault()
        );
        if rig.mode == Mode::Fault {
            rig.reset_and_recover();
        } else {
            assert!(rig.commanding(Duration::from_secs(30)));
        }
    }
    let (jumps, fresh, onset, rows) =
        steps.expect("five attempts, each broken next to the push's onset by a host stall");
    let before = jumps[..onset]
        .iter()
        .zip(&fresh)
        .filter(|&(_, &f)| f)
        .map(|(d, _)| norm(d))
        .fold(0.0, f64::max);
    assert!(
        before < 0.1,
        "the commanded force stepped by {before} N before the push"
    );
    let first = jumps[onset];
    let across_part = norm(&std::array::from_fn(|i| {
        first[i] - along(&first) * across[i]
    }));
    let cap = along(&first) * teleop.ramp / 1e-3;
    eprintln!(
        "the commanded force's step as the operator's 100 N arrived: {:.4} N along the push, {across_part:.4} N across; the cap read off the torques: {cap:.2} N",
        along(&first)
    );
    assert!(
        (cap / teleop.max_force - 1.0).abs() < 0.02 && across_part < 0.05,
        "the step {first:?} N: the cap read as {cap} N"
    );
    for (k, d) in jumps[onset..onset + 10].iter().enumerate() {
        let a = along(d);
        assert!(
            a > 0.75 * rate && a < 1.05 * rate,
            "period {k} of the push: {a} N along it"
        );
    }
    // What followed: the cycle completes. Torque mode's orientation is soft (the rotation
    // law scaled into link 7's bound, at most 8.7 Nm/rad, docs/real-robot.md); the bridge
    // applies the operator's force as a hand would, with the moment that keeps it from
    // turning the flange (`fri::drive::hand_moment`). As a bare force through J^T this push
    // swung joint 6 past its velocity limit within 30 ms, a controlled stop in every run.
    let fault = rig.fault();
    eprintln!("the cycle after the push: {:?}", rig.events);
    assert!(fault.is_none(), "{fault:?}: {:?}", rig.events);
    assert!(
        rig.events
            .iter()
            .any(|e| matches!(e, BridgeEvent::CycleFinished { .. })),
        "{:?}",
        rig.events
    );
    // Bounded, over the whole run: the flange force the commanded torques amount to, as the
    // simulated KRC recomputes it through its own Jacobian, stays within the bridge's force
    // cap. (The joint torques themselves are clamped by the link before it sends them, so
    // their own bound is not checked here: it would hold by construction.)
    let limits = bridge::Limits::default();
    for c in &rows {
        assert!(
            norm(&c.force) <= limits.max_command_force + 1e-3,
            "{:?} N",
            c.force
        );
    }
    let _ = std::fs::remove_file(&record);
    rig.finish();
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn speed(s: &bridge::Sample) -> f64 {
    norm(&s.v)
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// The protective stop over FRI in `mode`, against `phri krc-sim`: a 40 N jog drives the
/// set-point at the jog's 0.15 m/s and the supervisor faults once the arm passes 0.12 m/s
/// (a tightened `limits.max_speed`). The core's brake reaches the arm: it stops within
/// 10 mm, as in the simulator (tests/core.rs), where before the mirror command left it
/// unbraked (25 mm). At rest the bridge hands the arm to the KRC's own position hold (the
/// KRL program's `$FRI_FRM_INT[1] = 3`), which keeps it there, and a reset asks for command
/// mode again from that hold.
fn a_fault_at_jog_speed_is_braked_then_handed_to_the_krcs_hold(mode: fri::DriveMode) {
    let (mut rig, _serial) = Rig::start_configured(&[], mode, |c| c.limits.max_speed = 0.12);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.periods(100);
    let slot = rig.handle.as_ref().unwrap().teleop.clone();
    let sender = std::thread::spawn(move || operate(slot, [40.0, 0.0, 0.0], 3.0));
    assert!(
        rig.until(Duration::from_secs(30), |r| r.mode == Mode::Fault),
        "no fault: {:?}",
        rig.events
    );
    assert!(
        matches!(rig.fault(), Some(Fault::Speed { .. })),
        "{:?}",
        rig.events
    );
    let at_fault = rig.first_fault.expect("the fault's sample");
    assert!(speed(&at_fault) > 0.12, "{:?}", at_fault.v);
    // At rest, then handed over: the KRC reports monitor mode in a health report after the
    // fault, and the arm stays where it stopped.
    assert!(
        rig.until(Duration::from_secs(30), |r| r.fri_state == 1
            && r.fri_seq > at_fault.seq
            && speed(&r.last) < 0.002),
        "the KRC never took the arm: FRI state {}, speed {}",
        rig.fri_state,
        speed(&rig.last)
    );
    let rested = rig.last.p;
    let travel = distance(rested, at_fault.p);
    eprintln!(
        "{mode:?}: faulted at {:.3} m/s, travelled {:.1} mm",
        speed(&at_fault),
        travel * 1e3
    );
    assert!(
        travel <= 0.010,
        "the arm travelled {travel} m after the fault"
    );
    let (_, refused) = sender.join().unwrap();
    assert!(
        refused > 0,
        "the operator's samples in the KRC's hold are refused"
    );
    rig.periods(500);
    assert!(
        distance(rig.last.p, rested) < 0.5e-3,
        "the KRC's hold keeps the arm: {:?} then {:?}",
        rested,
        rig.last.p
    );
    let log = rig.krc_log();
    assert!(
        log.contains("control scheme Position"),
        "the KRL program's protective hold (position control): {log}"
    );
    rig.reset_and_recover();
    assert_eq!(rig.mode, Mode::Idle);
    rig.finish();
}

#[test]
fn a_fault_at_jog_speed_in_torque_mode_is_braked_then_handed_to_the_krcs_hold() {
    a_fault_at_jog_speed_is_braked_then_handed_to_the_krcs_hold(fri::DriveMode::JointTorque);
}

#[test]
fn a_fault_at_jog_speed_in_cartesian_mode_is_braked_then_handed_to_the_krcs_hold() {
    a_fault_at_jog_speed_is_braked_then_handed_to_the_krcs_hold(fri::DriveMode::CartesianImpedance);
}

/// A 40 N jog held through a drop to monitor mode (`--quality-drop-at-s 3 --quality-drop-s
/// 2`): while the KRC does not listen nothing is wound up (the hold's set-point is the
/// measured pose, |F_c| under 5 N, the operator's samples refused and counted); when command
/// mode returns, the first command the KRC receives is under 5 N (its own record, through its
/// own Jacobian, is the oracle), the arm moves less than 2 mm in the 20 periods after, and
/// nothing faults. Before, the set-point ran on at 0.15 m/s and the force wound up to the
/// 280 N cap, and the return faulted.
#[test]
fn a_jog_held_through_monitor_mode_winds_nothing_up_and_command_mode_returns_bumpless() {
    let record = std::env::temp_dir().join(format!(
        "phri-bridge-fri-monitor-jog-{}.csv",
        std::process::id()
    ));
    let path = record.to_string_lossy().to_string();
    let (mut rig, _serial) = Rig::start(&[
        "--quality-drop-at-s",
        "3.0",
        "--quality-drop-s",
        "2.0",
        "--record",
        &path,
    ]);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.tracing = true;
    // The jog starts once the KRC no longer listens, and is held past its return.
    assert!(
        rig.until(Duration::from_secs(30), |r| r.fri_state == 1),
        "the quality drop never came"
    );
    let slot = rig.handle.as_ref().unwrap().teleop.clone();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let sender = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut counts = (0, 0);
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let (t, r) = operate(slot.clone(), [40.0, 0.0, 0.0], 0.05);
                counts = (counts.0 + t, counts.1 + r);
            }
            counts
        })
    };
    assert!(
        rig.until(Duration::from_secs(60), |r| r.fri_state == 2),
        "command mode never returned: {:?}",
        rig.events
    );
    rig.periods(300);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (taken, refused) = sender.join().unwrap();
    rig.periods(100);
    assert_eq!(rig.fault(), None, "{:?}", rig.events);
    assert!(refused > 0 && taken > 0, "taken {taken}, refused {refused}");

    // The samples between the first and the last health report in monitor mode.
    let monitor: Vec<u64> = rig
        .fri_trace
        .iter()
        .filter(|(_, state)| *state == 1)
        .map(|(seq, _)| *seq)
        .collect();
    let (from, to) = (monitor[0], *monitor.last().unwrap());
    assert!(to > from + 500, "monitor mode from {from} to {to}");
    let inside: Vec<_> = rig
        .trace
        .iter()
        .filter(|s| (from..=to).contains(&s.seq))
        .collect();
    assert!(
        inside.len() as u64 > (to - from) / 2,
        "{} samples",
        inside.len()
    );
    let worst_force = inside.iter().map(|s| norm(&s.f_c)).fold(0.0, f64::max);
    let worst_lead = inside
        .iter()
        .map(|s| distance(s.p_d, s.p))
        .fold(0.0, f64::max);
    assert!(
        worst_force < 5.0,
        "|F_c| {worst_force} N while the KRC did not listen"
    );
    assert!(
        worst_lead < 1e-9,
        "the set-point led the arm by {worst_lead} m"
    );

    // The KRC's record: lines in command mode only, so the interval is the largest gap in
    // its periods.
    let lines = read_record(&record);
    let _ = std::fs::remove_file(&record);
    let gap = (1..lines.len())
        .max_by_key(|&i| lines[i].period - lines[i - 1].period)
        .expect("a record");
    assert!(
        lines[gap].period - lines[gap - 1].period > 1000,
        "no monitor interval in the record"
    );
    let first = &lines[gap];
    let force = first.force.iter().map(|c| c * c).sum::<f64>().sqrt();
    assert!(force < 5.0, "the first command after the return: {force} N");
    let chain = sim::isir();
    let flange = |q: &[f64; 7]| chain.flange(&nalgebra::SVector::from(*q)).translation;
    let after = lines[gap..]
        .iter()
        .take_while(|l| l.period <= first.period + 20)
        .map(|l| (flange(&l.q) - flange(&first.q)).norm())
        .fold(0.0, f64::max);
    eprintln!(
        "the first command after the return: {force:.2} N; the arm moved {:.2} mm in 20 periods",
        after * 1e3
    );
    assert!(
        after < 0.002,
        "a lunge of {after} m when command mode returned"
    );
    rig.finish();
}

/// A 40 N jog into a wall 3 cm ahead (`phri krc-sim --wall`), held for 2 s: the jog's leash
/// keeps the set-point within `teleop.jog_lead` ahead of the arm along the jog, so once the impact has passed the
/// arm presses with at most the 40 N cap; when the deadman expires the set-point is re-seated
/// where the arm is and within 100 ms the push is under 5 N. The oracle is the simulated
/// KRC's record of the wall's contact force on the flange (`--record`), matched to the
/// bridge's samples by the wall clock. Before, the set-point ran on into the wall until the
/// 140 N external-force fault.
#[test]
fn a_jog_against_a_wall_over_fri_presses_with_at_most_the_cap_and_lets_go_at_the_deadman() {
    jog_against_a_wall(fri::DriveMode::JointTorque, 20.0);
}

#[test]
fn a_full_speed_jog_against_a_wall_in_cartesian_mode_presses_with_at_most_the_cap() {
    jog_against_a_wall(fri::DriveMode::CartesianImpedance, 40.0);
}

fn jog_against_a_wall(mode: fri::DriveMode, force: f64) {
    let record =
        std::env::temp_dir().join(format!("phri-bridge-fri-wall-{}.csv", std::process::id()));
    let path = record.to_string_lossy().to_string();
    let wall = format!("+x={}", sim::home_position().x + 0.03);
    let (mut rig, _serial) = Rig::start_in(&["--wall", &wall, "--record", &path], mode);
    assert!(rig.commanding(Duration::from_secs(30)));
    rig.periods(100);
    rig.tracing = true;
    let slot = rig.handle.as_ref().unwrap().teleop.clone();
    let sender = std::thread::spawn(move || operate(slot, [force, 0.0, 0.0], 2.0));
    while !sender.is_finished() {
        rig.pump();
        std::thread::sleep(Duration::from_millis(1));
    }
    sender.join().unwrap();
    rig.periods(1000);
    assert_eq!(rig.fault(), None, "{:?}", rig.events);
    let trace = std::mem::take(&mut rig.trace);
    let jogging: Vec<_> = trace.iter().filter(|s| s.f_op[0] > 0.0).collect();
    // The leash is along the jog (+x); across it the set-point stays where it was.
    let lead = jogging
        .iter()
        .map(|s| s.p_d[0] - s.p[0])
        .fold(0.0, f64::max);
    // The jog's force ramps down over 50 ms once the deadman has expired: its last period
    // is 50 ms after the expiry.
    let last_jog = jogging.last().expect("jogging samples").stamp_ns;
    let expired = last_jog - 50_000_000;
    let lines = read_record(&record);
    let _ = std::fs::remove_file(&record);
    let touched = lines
        .iter()
        .find(|l| norm(&l.contact) > 0.0)
        .expect("the arm never reached the wall")
        .wall_ns;
    let peak = lines.iter().map(|l| norm(&l.contact)).fold(0.0, f64::max);
    let held = lines
        .iter()
        .filter(|l| l.wall_ns > touched + 300_000_000 && l.wall_ns <= last_jog)
        .map(|l| norm(&l.contact))
        .fold(0.0, f64::max);
    let after: Vec<_> = lines
        .iter()
        .filter(|l| l.wall_ns >= expired + 100_000_000)
        .collect();
    let after_max = after.iter().map(|l| norm(&l.contact)).fold(0.0, f64::max);
    eprintln!(
        "against the wall over FRI: peak {peak:.1} N at the impact, {held:.1} N held, lead {:.1} mm; \
         {after_max:.2} N from 100 ms after the deadman",
        lead * 1e3
    );
    assert!(
        lead <= 0.015 + 1e-6,
        "the set-point led the arm by {lead} m"
    );
    assert!(
        held <= 40.0 && held > 15.0,
        "held against the wall with {held} N"
    );
    assert!(
        after.len() > 500,
        "{} periods after the deadman",
        after.len()
    );
    assert!(
        after_max < 5.0,
        "{after_max} N on the wall 100 ms after the deadman"
    );
    rig.finish();
}
