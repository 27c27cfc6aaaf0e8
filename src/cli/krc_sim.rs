//! `phri krc-sim`: a simulated KUKA KRC that owns the LWR4+ simulator and plays the
//! controller's side of FRI 1.0 on a real UDP socket, with fault injection.
//!
//! Each period: build the measurement from the arm, send it to the remote, collect answers
//! until the period ends, then move the arm as the KRC would (hold in monitor mode, the
//! commanded scheme in command mode). By default the period waits for the answer (lockstep,
//! on simulated time); `--realtime` keeps the wall clock as a real KRC does.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::Args;
use fri::convert::{
    frame_to_kuka, jacobian_to_kuka, joints_to_kuka, mass_matrix_to_kuka, six_to_kuka,
};
use fri::{Applied, FriState, KrcConfig, KrcEvent, KrcSession, MSR_SIZE, Quality, RobotData};
use nalgebra::Vector3;
use sim::{ArmCommand, ArmParams, Rng, SimulatedArm, home, isir, limits_set_a};

use super::CliError;

#[derive(Debug, Args)]
pub(super) struct KrcSimArgs {
    /// The remote (the bridge) to send measurements to.
    #[arg(long, default_value = "127.0.0.1:49938")]
    remote: SocketAddr,
    /// Local address to send from.
    #[arg(long, default_value = "127.0.0.1:0")]
    bind: SocketAddr,
    /// Period of measurement datagrams, ms (1-100).
    #[arg(long, default_value_t = 1)]
    period_ms: u64,
    /// Stop after this many periods (default: run until interrupted).
    #[arg(long)]
    cycles: Option<u64>,
    /// Fault: probability of dropping each datagram, both directions.
    #[arg(long, default_value_t = 0.0)]
    drop_rate: f64,
    /// Fault: random loss (`--drop-rate`) only from this time on, s (default: from the start).
    #[arg(long)]
    drop_from_s: Option<f64>,
    /// Fault: random loss (`--drop-rate`) only before this time, s (default: always).
    #[arg(long)]
    drop_until_s: Option<f64>,
    /// Fault: an outage of `--outage-ms` every `--outage-every-s` seconds.
    #[arg(long)]
    outage_every_s: Option<f64>,
    /// Fault: length of each outage, ms.
    #[arg(long, default_value_t = 50)]
    outage_ms: u64,
    /// Fault: probability of sending a measurement twice.
    #[arg(long, default_value_t = 0.0)]
    duplicate_rate: f64,
    /// Fault: probability of swapping a measurement with the next one.
    #[arg(long, default_value_t = 0.0)]
    reorder_rate: f64,
    /// Fault: probability of sending a measurement late, after `--late-ms`.
    #[arg(long, default_value_t = 0.0)]
    late_rate: f64,
    /// Fault: how late, ms.
    #[arg(long, default_value_t = 3)]
    late_ms: u64,
    /// Fault: report quality BAD from this time on, s, for `--quality-drop-s`.
    #[arg(long)]
    quality_drop_at_s: Option<f64>,
    /// Fault: how long the quality drop lasts, s.
    #[arg(long, default_value_t = 1.0)]
    quality_drop_s: f64,
    /// Fault: a drive error at this time, s.
    #[arg(long)]
    drive_error_at_s: Option<f64>,
    /// Fault: how long the drive error lasts, s (default: until the simulator stops).
    #[arg(long)]
    drive_error_s: Option<f64>,
    /// In command mode, more consecutive missing answers than this fall back to monitor
    /// mode (KUKA does not publish its own figure).
    #[arg(long, default_value_t = KrcConfig::default().max_consecutive_misses)]
    max_missed: u32,
    /// Answer rate over the last 100 datagrams below which the quality is worse than OK
    /// (command mode then falls back).
    #[arg(long, default_value_t = fri::QualityThresholds::default().ok_rate)]
    ok_rate: f32,
    /// Answer rate over the last 100 datagrams from which the quality is PERFECT (the KRL
    /// program enters command mode only then).
    #[arg(long, default_value_t = fri::QualityThresholds::default().perfect_rate)]
    perfect_rate: f32,
    /// Seed of the noise and of the fault injection.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Real time: the controller's clock is the wall clock and an answer that comes after its
    /// period is missing, as on a real KRC. Without it (the default, lockstep) the simulated
    /// KRC waits for the answer to each measurement (up to `--lockstep-timeout-ms`) and runs
    /// its clock, and the times of its injected faults, on simulated time, so only injected
    /// faults cost answers, whatever the host's scheduling does. Rehearse in real time on the
    /// host the bridge will run on, to see it keep the KRC's timing.
    #[arg(long)]
    realtime: bool,
    /// Lockstep: how long to wait for an answer before counting it missing, ms (1-10000).
    /// Long enough that only a remote that stopped answering exhausts it, never a host that
    /// held the remote off for a moment.
    #[arg(long, default_value_t = 2000)]
    lockstep_timeout_ms: u64,
    /// An obstacle: a flat wall the flange presses on, e.g. `+x=0.55` (a face at x = 0.55 m,
    /// base frame, stopping motion towards +x past it; `-z=0.3` stops it going below 0.3 m).
    /// Its contact (20 000 N/m, 200 N s/m) acts on the arm and is in the KRC's estimate of
    /// the external force, as a real obstacle's is.
    #[arg(long, value_parser = sim::Wall::parse)]
    wall: Option<sim::Wall>,
    /// Print one JSON line of statistics per second.
    #[arg(long)]
    verbose: bool,
    /// Write what the robot is commanded to this CSV file, one line per period in command
    /// mode: the wall-clock time (UNIX ns), the period, the measured joint angles (rad), the
    /// commanded joint torques (Nm), the force they amount to at the flange (N, the base
    /// frame, from this simulator's own Jacobian) and the wall's contact force on the flange
    /// (N, zero without `--wall`). Written as it goes.
    #[arg(long)]
    record: Option<std::path::PathBuf>,
}

/// `--record`: what the simulated robot was commanded.
struct Recorder {
    out: std::io::BufWriter<std::fs::File>,
    path: std::path::PathBuf,
}

impl Recorder {
    fn create(path: &std::path::Path) -> Result<Self, CliError> {
        let file = std::fs::File::create(path)
            .map_err(|e| CliError::Input(format!("--record {}: {e}", path.display())))?;
        let mut r = Recorder {
            out: std::io::BufWriter::new(file),
            path: path.to_path_buf(),
        };
        let joints = |name: &str| (1..=7).map(|i| format!("{name}{i}")).collect::<Vec<_>>();
        let header = ["wall_ns", "period", "answered"]
            .map(String::from)
            .into_iter()
            .chain(joints("q"))
            .chain(joints("tau"))
            .chain(["fx", "fy", "fz", "contact_x", "contact_y", "contact_z"].map(String::from))
            .collect::<Vec<_>>()
            .join(",");
        r.line(&header)?;
        Ok(r)
    }

    fn line(&mut self, text: &str) -> Result<(), CliError> {
        use std::io::Write;
        writeln!(self.out, "{text}")
            .and_then(|()| self.out.flush())
            .map_err(|e| CliError::Other(anyhow::anyhow!("--record {}: {e}", self.path.display())))
    }

    /// One period in command mode: the joint angles measured, whether the remote answered
    /// this period (0: the previous command was held) and the command applied to them.
    fn period(
        &mut self,
        period: u64,
        answered: bool,
        q: &[f32; 7],
        applied: &Applied,
        contact: &Vector3<f64>,
    ) -> Result<(), CliError> {
        let q = fri::convert::joints_from_kuka(q);
        let (torque, force) = match applied {
            Applied::Hold { .. } => return Ok(()),
            Applied::JointImpedance { torque, .. } => {
                // The flange's wrench whose J^T is the torque, by least squares: (J J^T)^-1 J tau.
                // Torques in J's null space (the bridge's null-space damping) do not count.
                let j = isir().jacobian(&q);
                let tau = nalgebra::SVector::<f64, 7>::from(*torque);
                let wrench = (j * j.transpose())
                    .try_inverse()
                    .map_or(nalgebra::Vector6::repeat(f64::NAN), |inv| inv * (j * tau));
                (*torque, [wrench[0], wrench[1], wrench[2]])
            }
            Applied::CartesianImpedance { wrench, .. } => ([0.0; 7], wrench.0),
        };
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let numbers = q
            .iter()
            .chain(torque.iter())
            .chain(force.iter())
            .chain(contact.iter())
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(",");
        self.line(&format!("{wall},{period},{},{numbers}", u8::from(answered)))
    }
}

fn robot_data(arm: &mut SimulatedArm, error: u16, contact: &Vector3<f64>) -> RobotData {
    let chain = isir();
    let m = arm.measure(contact);
    let mut d = RobotData::default();
    let r = &mut d.measurement;
    let pose = chain.flange(&m.q);
    r.msr_jnt_pos = joints_to_kuka(&m.q);
    r.msr_cart_pos = frame_to_kuka(&fri::convert::Frame {
        rotation: pose.rotation,
        translation: pose.translation,
    });
    let g = chain.gravity_torques(&m.q);
    r.gravity = joints_to_kuka(&g);
    r.msr_jnt_trq = joints_to_kuka(&g);
    let j = chain.jacobian(&m.q);
    r.jacobian = jacobian_to_kuka(&j);
    r.mass_matrix = mass_matrix_to_kuka(&chain.mass_matrix(&m.q));
    let tau_ext = j.fixed_rows::<3>(0).transpose() * m.f_ext_hat;
    r.est_ext_jnt_trq = joints_to_kuka(&tau_ext);
    r.est_ext_tcp_ft = six_to_kuka(&m.f_ext_hat, &Vector3::zeros());
    r.temperature = [35.0; 7];
    r.power = if error == 0 { 0x7F } else { 0 };
    r.error = error;
    d.limit_violation = m.position_limit || m.velocity_limit;
    d
}

fn arm_command(applied: &Applied) -> ArmCommand {
    const HOLD_STIFFNESS: [f64; 7] = [2000.0, 2000.0, 1000.0, 1000.0, 300.0, 100.0, 50.0];
    match *applied {
        Applied::Hold { q } => ArmCommand::JointImpedance {
            q_d: q,
            stiffness: HOLD_STIFFNESS,
            damping: [0.7; 7],
            torque: [0.0; 7],
        },
        Applied::JointImpedance {
            q_d,
            stiffness,
            damping,
            torque,
        } => ArmCommand::JointImpedance {
            q_d,
            stiffness,
            damping,
            torque,
        },
        Applied::CartesianImpedance {
            frame,
            stiffness,
            damping,
            wrench,
        } => ArmCommand::CartesianImpedance {
            rotation: frame.rotation,
            translation: frame.translation.into(),
            stiffness,
            damping,
            force: wrench.0,
            moment: wrench.1,
        },
    }
}

pub(super) fn run_cli(args: KrcSimArgs) -> Result<(), CliError> {
    if !(1..=100).contains(&args.period_ms) {
        return Err(CliError::Input(format!(
            "--period-ms = {} is outside the allowed range [1, 100]",
            args.period_ms
        )));
    }
    if !(1..=10_000).contains(&args.lockstep_timeout_ms) {
        return Err(CliError::Input(format!(
            "--lockstep-timeout-ms = {} is outside the allowed range [1, 10000]",
            args.lockstep_timeout_ms
        )));
    }
    for (name, p) in [
        ("--drop-rate", args.drop_rate),
        ("--duplicate-rate", args.duplicate_rate),
        ("--reorder-rate", args.reorder_rate),
        ("--late-rate", args.late_rate),
    ] {
        if !(0.0..=1.0).contains(&p) {
            return Err(CliError::Input(format!(
                "{name} = {p} is outside the allowed range [0, 1]"
            )));
        }
    }
    let socket = UdpSocket::bind(args.bind)
        .map_err(|e| CliError::Input(format!("--bind {}: {e}", args.bind)))?;
    socket
        .set_nonblocking(true)
        .map_err(|e| CliError::Other(anyhow::anyhow!("non-blocking socket: {e}")))?;
    let period = Duration::from_millis(args.period_ms);
    // The controller's clock: simulated, waiting for each answer (lockstep), unless asked
    // for the wall clock.
    let lockstep = !args.realtime;
    // The simulated controller keeps its period like the real one: SCHED_FIFO where
    // permitted (root or CAP_SYS_NICE), the normal scheduler otherwise.
    let param = libc::sched_param { sched_priority: 60 };
    // SAFETY: 0 is the calling thread; param is valid.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 && args.verbose {
        eprintln!("krc-sim: SCHED_FIFO refused, running with the normal scheduler");
    }
    let mut arm = SimulatedArm::new(
        isir(),
        limits_set_a(),
        ArmParams {
            seed: args.seed,
            ..ArmParams::default()
        },
        home(),
    );
    let first = robot_data(&mut arm, 0, &Vector3::zeros());
    let mut krc = KrcSession::open(
        KrcConfig {
            period,
            max_consecutive_misses: args.max_missed,
            thresholds: fri::QualityThresholds {
                perfect_rate: args.perfect_rate.max(args.ok_rate),
                ok_rate: args.ok_rate,
                bad_rate: args.ok_rate.min(fri::QualityThresholds::default().bad_rate),
                ..fri::QualityThresholds::default()
            },
            ..KrcConfig::default()
        },
        first.measurement.msr_jnt_pos,
        first.measurement.msr_cart_pos,
    );
    let mut record = args.record.as_deref().map(Recorder::create).transpose()?;
    let mut rng = Rng::new(args.seed ^ 0xF417);
    let start = Instant::now();
    let mut next = start;
    let mut held: Option<[u8; MSR_SIZE]> = None;
    let mut late: Vec<(Instant, [u8; MSR_SIZE])> = Vec::new();
    let mut sent: u64 = 0;
    let mut last_report = start;
    let mut buf = [0u8; 2048];
    let mut cycle: u64 = 0;
    let mut last_fall_back: Option<&'static str> = None;
    let mut held_off = HeldOff::default();
    // Ctrl-C (or SIGTERM) ends the run after the current period, with the final report.
    // SAFETY: the handler only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    loop {
        if STOP.load(Ordering::Acquire) || args.cycles.is_some_and(|n| cycle >= n) {
            break;
        }
        // The controller's clock: the wall clock, or in lockstep the simulated one.
        let virtual_now = period * u32::try_from(cycle).unwrap_or(u32::MAX);
        let now = if lockstep {
            virtual_now
        } else {
            next.duration_since(start)
        };
        let t = now.as_secs_f64();
        if let Some(at) = args.quality_drop_at_s {
            krc.force_quality((t >= at && t < at + args.quality_drop_s).then_some(Quality::Bad));
        }
        let error = match args.drive_error_at_s {
            Some(at) if t >= at && args.drive_error_s.is_none_or(|d| t < at + d) => 0x0001,
            _ => 0,
        };
        let drop_rate = if args.drop_from_s.is_none_or(|from| t >= from)
            && args.drop_until_s.is_none_or(|until| t < until)
        {
            args.drop_rate
        } else {
            0.0
        };
        // The wall's push on the flange this period: on the arm, and in the measurement.
        let contact = args.wall.map_or_else(Vector3::zeros, |w| {
            let (p, v) = sim::Plant::state(&arm);
            w.force(&p, &v)
        });
        let robot = robot_data(&mut arm, error, &contact);
        // The datagram's time is when it leaves, not when the period began.
        let sent_at = Instant::now();
        let sent_time = if lockstep {
            virtual_now
        } else {
            sent_at.duration_since(start)
        };
        let m = krc.measurement(sent_time, &robot);
        let mut out = [0u8; MSR_SIZE];
        m.encode(&mut out);
        let in_outage = args.outage_every_s.is_some_and(|every| {
            let phase = t % every;
            t >= every && phase < args.outage_ms as f64 / 1000.0
        });
        let mut send = |bytes: &[u8]| {
            if socket.send_to(bytes, args.remote).is_ok() {
                sent += 1;
            }
        };
        // Whether this period's measurement left now (lockstep waits for its answer).
        let mut on_time = false;
        if !in_outage && rng.uniform() >= drop_rate {
            if rng.uniform() < args.late_rate {
                late.push((Instant::now() + Duration::from_millis(args.late_ms), out));
            } else if rng.uniform() < args.reorder_rate && held.is_none() {
                held = Some(out);
            } else {
                send(&out);
                on_time = true;
                if let Some(h) = held.take() {
                    send(&h);
                }
                if rng.uniform() < args.duplicate_rate {
                    send(&out);
                }
            }
        }
        late.retain(|(due, bytes)| {
            if Instant::now() >= *due {
                let _ = socket.send_to(bytes, args.remote);
                false
            } else {
                true
            }
        });
        // Collect answers until the period ends: the socket is non-blocking, and between two
        // reads the thread sleeps until a datagram comes or the time is up (`wait_readable`).
        // The answer window: the period, but never less than most of a period after the
        // measurement actually left (a real KRC never falls behind its own clock; a
        // simulated one on a busy machine can, and must not blame the remote for it).
        let deadline = (next + period).max(sent_at + period * 9 / 10);
        // Lockstep waits past the period for an answer that can still come: to a measurement
        // that left, none of whose answers was dropped. On simulated time each answer arrives
        // within a quarter of the period.
        let give_up = sent_at + Duration::from_millis(args.lockstep_timeout_ms);
        let mut waiting = lockstep && on_time;
        loop {
            match socket.recv_from(&mut buf) {
                Ok((n, from)) if from == args.remote => {
                    held_off.note(queued_for(&socket), args.verbose);
                    if in_outage || rng.uniform() < drop_rate {
                        waiting = false;
                        continue;
                    }
                    let at = if lockstep {
                        virtual_now + sent_at.elapsed().min(period / 4)
                    } else {
                        Instant::now().duration_since(start)
                    };
                    krc.handle_datagram(at, &buf[..n], &robot.measurement);
                    waiting &= !krc.answered();
                }
                Ok(_) => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    // Never less than the period, whatever the timeout.
                    let until = if waiting {
                        give_up.max(deadline)
                    } else {
                        deadline
                    };
                    let left = until.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        break;
                    }
                    wait_readable(&socket, left);
                    held_off.note(
                        Instant::now().saturating_duration_since(until),
                        args.verbose,
                    );
                }
                Err(_) => {
                    // ICMP errors (remote not listening yet) are reported here; keep going,
                    // without waiting for an answer from nobody.
                    waiting = false;
                    if Instant::now() >= deadline {
                        break;
                    }
                }
            }
        }
        let applied = krc.applied();
        if let Some(r) = record.as_mut()
            && krc.state() == FriState::Command
        {
            r.period(
                cycle,
                krc.answered(),
                &robot.measurement.msr_jnt_pos,
                &applied,
                &contact,
            )?;
        }
        let command = arm_command(&applied);
        arm.step_command(&command, &contact, period.as_secs_f64());
        while let Some(e) = krc.poll_event() {
            if let KrcEvent::FellBack { reason } = e {
                last_fall_back = Some(reason);
            }
            if args.verbose {
                eprintln!("krc-sim: {}", describe(&e));
            }
        }
        if args.verbose && last_report.elapsed() >= Duration::from_secs(1) {
            last_report = Instant::now();
            println!("{}", report(&krc, sent, last_fall_back, &held_off));
        }
        next = deadline;
        cycle += 1;
        // If we fell behind (the machine stalled), start the next period now rather than
        // catching up with a burst of short periods.
        let now = Instant::now();
        if now > next + period / 2 {
            next = now;
        }
    }
    println!("{}", report(&krc, sent, last_fall_back, &held_off));
    Ok(())
}

/// Times the host held this process off: a wake-up later than asked, or an answer that sat in
/// the socket's queue. A real KRC is never held off; a simulated one on a virtual machine is,
/// and meanwhile the remote sees no measurement, which its watchdog counts. Every hold-off of
/// [`HeldOff::NOTED`] or more is counted and, with `--verbose`, printed as it ends (what
/// `PHRI_TEST_VERBOSE=1` shows of a tests/bridge_fri.rs run, docs/fri.md).
#[derive(Debug, Default)]
struct HeldOff {
    count: u64,
    longest: Duration,
}

impl HeldOff {
    const NOTED: Duration = Duration::from_millis(10);

    fn note(&mut self, late: Duration, verbose: bool) {
        if late < Self::NOTED {
            return;
        }
        self.count += 1;
        self.longest = self.longest.max(late);
        if verbose {
            eprintln!(
                "krc-sim: held off {:.1} ms by the host (no measurement left meanwhile)",
                late.as_secs_f64() * 1e3
            );
        }
    }
}

/// How long the datagram just read from `socket` sat in its queue: now against the kernel's
/// time of its arrival (SIOCGSTAMPNS). Zero when the kernel has no time for it.
fn queued_for(socket: &UdpSocket) -> Duration {
    // linux/sockios.h; the same number on every 64-bit architecture.
    const SIOCGSTAMPNS: libc::c_ulong = 0x8907;
    let mut arrived = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: the request writes one timespec, which `arrived` is.
    let r = unsafe {
        libc::ioctl(
            std::os::fd::AsRawFd::as_raw_fd(socket),
            SIOCGSTAMPNS,
            &mut arrived,
        )
    };
    let (Ok(secs), Ok(nanos)) = (
        u64::try_from(arrived.tv_sec),
        u32::try_from(arrived.tv_nsec),
    ) else {
        return Duration::ZERO;
    };
    if r != 0 {
        return Duration::ZERO;
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    now.saturating_sub(Duration::new(secs, nanos))
}

/// Sleeps until `socket` has a datagram or `left` has passed, on a high-resolution timer
/// (`ppoll`; SO_RCVTIMEO is rounded up to kernel ticks, several ms): one wake-up per datagram
/// or deadline. Polling in short sleeps instead woke the CPU twenty times a period, and a
/// virtual machine's host makes every wake-up late: on this project's 2-core VM the host
/// then held the vCPUs off for half of the time (steal time in /proc/stat).
fn wait_readable(socket: &UdpSocket, left: Duration) {
    let mut pfd = libc::pollfd {
        fd: std::os::fd::AsRawFd::as_raw_fd(socket),
        events: libc::POLLIN,
        revents: 0,
    };
    let timeout = libc::timespec {
        tv_sec: libc::time_t::try_from(left.as_secs()).unwrap_or(libc::time_t::MAX),
        tv_nsec: libc::c_long::from(left.subsec_nanos() as i32),
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    unsafe { libc::ppoll(&mut pfd, 1, &timeout, std::ptr::null()) };
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Release);
}

fn describe(e: &KrcEvent) -> String {
    match e {
        KrcEvent::StateChanged { from, to } => format!("state {from:?} -> {to:?}"),
        KrcEvent::FellBack { reason } => format!("fell back to monitor mode: {reason}"),
        KrcEvent::SchemeChanged(s) => format!("control scheme {s:?}"),
        KrcEvent::Malformed(err) => format!("dropped a malformed datagram: {err}"),
        KrcEvent::Late { refl_seq } => format!("late answer to {refl_seq}"),
        KrcEvent::Missed { seq } => format!("no answer to {seq}"),
    }
}

fn report(krc: &KrcSession, sent: u64, fall_back: Option<&str>, held_off: &HeldOff) -> String {
    let s = krc.statistics();
    let state = match krc.state() {
        FriState::Off => "off",
        FriState::Monitor => "monitor",
        FriState::Command => "command",
    };
    format!(
        "{{\"sent\":{sent},\"state\":\"{state}\",\"quality\":\"{:?}\",\"answer_rate\":{},\"latency_s\":{},\"jitter_s\":{},\"miss_counter\":{},\"last_fall_back\":{},\"held_off\":{},\"held_off_max_ms\":{:.1}}}",
        krc.quality(),
        s.answer_rate,
        s.latency,
        s.jitter,
        s.miss_counter,
        fall_back.map_or("null".to_string(), |r| format!("\"{r}\"")),
        held_off.count,
        held_off.longest.as_secs_f64() * 1e3,
    )
}
