//! `phri krc-sim` against a remote session over real UDP on loopback: 10,000 cycles at
//! 1 kHz with every measurement answered, command mode entered through the KRL hand-shake,
//! and the simulator's fault injection seen from the remote side. The simulator runs in
//! lockstep (its default; it waits for each answer on simulated time): on this shared
//! machine a real-time KRC's quality, and so command mode, depends on the host's scheduling.

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fri::{CMD_SIZE, Counters, Event, RemoteConfig, RemoteSession, Setpoint};

struct Run {
    counters: Counters,
    report: serde_json::Value,
    saw_command_mode: bool,
    events: Vec<Event>,
}

/// Runs the simulator for `cycles` periods with `extra` flags against a remote session that
/// requests command mode and commands zero torque.
fn run(cycles: u32, extra: &[&str]) -> Run {
    run_answering_after(cycles, extra, Duration::ZERO)
}

/// [`run`], with each answer sent `delay` after its measurement was read.
fn run_answering_after(cycles: u32, extra: &[&str], delay: Duration) -> Run {
    // One simulator at a time: they are real-time processes on a small machine.
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = socket.local_addr().unwrap().port();
    socket
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let remote = format!("127.0.0.1:{port}");
    let cycles = cycles.to_string();
    let mut args = vec!["krc-sim", "--remote", &remote, "--cycles", &cycles];
    args.extend_from_slice(extra);
    let mut child = Command::new(env!("CARGO_BIN_EXE_phri"))
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start phri krc-sim");

    let mut session = RemoteSession::new(RemoteConfig::default());
    session.set_krl_int(0, 1); // request command mode
    session.set_krl_int(1, 30); // joint impedance: torque mode
    let start = Instant::now();
    let mut buf = [0u8; 2048];
    let mut out = [0u8; CMD_SIZE];
    let mut saw_command_mode = false;
    let mut events = Vec::new();
    // Until the simulator has finished: its process has exited (a silence is a wait, not
    // the end, however long this host holds either process off).
    loop {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(got) => got,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if child.try_wait().unwrap().is_some() {
                    break;
                }
                assert!(
                    start.elapsed() < Duration::from_secs(300),
                    "the simulated KRC ran for 300 s"
                );
                continue;
            }
            Err(e) => panic!("receiving from the simulated KRC: {e}"),
        };
        let now = start.elapsed();
        session.handle_timeout(now);
        session.handle_datagram(now, from, &buf[..n]);
        if session.commanding() {
            saw_command_mode = true;
            session
                .set_setpoint(Setpoint::JointTorque { torque: [0.0; 7] })
                .unwrap();
        }
        if !delay.is_zero() {
            std::thread::sleep(delay);
        }
        while let Some((to, len)) = session.poll_transmit(now, &mut out) {
            socket.send_to(&out[..len], to).unwrap();
        }
        while let Some(e) = session.poll_event() {
            events.push(e);
        }
    }
    let output = child.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    let report =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).expect("a JSON report");
    Run {
        counters: session.counters(),
        report,
        saw_command_mode,
        events,
    }
}

#[test]
fn ten_thousand_cycles_over_loopback_all_answered() {
    let r = run(10_000, &[]);
    let c = r.counters;
    assert_eq!(r.report["sent"], 10_000, "{}", r.report);
    assert_eq!(c.received, 10_000, "every measurement arrived: {c:?}");
    assert_eq!(c.answered, c.received, "every measurement answered: {c:?}");
    assert_eq!(c.lost + c.stale + c.malformed + c.foreign, 0, "{c:?}");
    assert!(
        r.saw_command_mode,
        "the hand-shake reached command mode: {}",
        r.report
    );
    // In lockstep every answer the remote sent counts as in time; the simulator's report
    // says how many it saw.
    assert_eq!(r.report["miss_counter"], 0, "{}", r.report);
    eprintln!("simulated KRC: {}", r.report);
}

#[test]
fn a_remote_five_periods_late_reaches_command_mode_in_lockstep_and_never_in_real_time() {
    // Every answer leaves 5 ms (five periods) after its measurement arrived. The default
    // simulated KRC waits for it and counts it in time; with `--realtime` the KRC's clock
    // goes on, each answer comes after its period has ended, and the quality never reaches
    // PERFECT. However the host schedules either process, an answer cannot come sooner.
    let late = Duration::from_millis(5);
    let lockstep = run_answering_after(300, &[], late);
    assert!(lockstep.saw_command_mode, "{}", lockstep.report);
    assert_eq!(lockstep.report["miss_counter"], 0, "{}", lockstep.report);
    assert_eq!(lockstep.report["quality"], "Perfect", "{}", lockstep.report);
    let realtime = run_answering_after(300, &["--realtime"], late);
    assert!(!realtime.saw_command_mode, "{}", realtime.report);
    assert_ne!(realtime.report["quality"], "Perfect", "{}", realtime.report);
}

#[test]
fn injected_loss_duplicates_and_reordering_reach_the_remote() {
    let r = run(
        2000,
        &[
            "--drop-rate",
            "0.05",
            "--duplicate-rate",
            "0.02",
            "--reorder-rate",
            "0.02",
            "--seed",
            "7",
        ],
    );
    let c = r.counters;
    assert!(c.lost > 0, "{c:?}");
    assert!(
        c.stale > 0,
        "duplicates and reordered datagrams are ignored: {c:?}"
    );
    assert_eq!(c.answered, c.received);
    assert!(
        r.events
            .iter()
            .any(|e| matches!(e, Event::SequenceGap { .. }))
    );
    // 5 % loss each way keeps the quality below PERFECT: no command mode.
    assert!(!r.saw_command_mode, "{}", r.report);
    assert_ne!(r.report["quality"], "Perfect", "{}", r.report);
}

#[test]
fn a_drive_error_falls_back_to_monitor_mode() {
    // Neither missing answers nor the answer rate can make the KRC fall back here (a stall of
    // this shared machine would otherwise do it first): the drive error is the one reason.
    let r = run(
        5000,
        &[
            "--drive-error-at-s",
            "4.0",
            "--max-missed",
            "1000000",
            "--ok-rate",
            "0",
            "--perfect-rate",
            "0.9",
        ],
    );
    assert!(r.saw_command_mode, "{}", r.report);
    assert_eq!(r.report["state"], "monitor", "{}", r.report);
    assert_eq!(r.report["last_fall_back"], "drive error", "{}", r.report);
    assert!(
        r.events
            .iter()
            .any(|e| matches!(e, Event::PowerChanged { on: false }))
    );
}

#[test]
fn an_outage_is_counted_lost_and_the_controller_falls_back_for_missed_answers() {
    // Command mode from a 90 % answer rate: this shared machine drops a few % of answers
    // for seconds at a time, and the test is about the fall-back, not the quality. The
    // answer rate cannot make the KRC fall back (`--ok-rate 0`): only a run of missing
    // answers can, and each 50 ms outage is one.
    let r = run(
        3000,
        &[
            "--outage-every-s",
            "1.5",
            "--outage-ms",
            "50",
            "--perfect-rate",
            "0.9",
            "--ok-rate",
            "0",
        ],
    );
    // Every outage is 50 measurements never sent: the remote counts them lost, whatever the
    // timing of either process.
    assert!(r.counters.lost >= 40, "{:?}", r.counters);
    assert_eq!(r.report["last_fall_back"], "missed answers", "{}", r.report);
}

#[test]
fn bad_flags_are_refused_by_name_before_anything_is_sent() {
    for (flag, value) in [
        ("--lockstep-timeout-ms", "0"),
        ("--period-ms", "101"),
        ("--drop-rate", "1.5"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_phri"))
            .args([
                "krc-sim",
                "--remote",
                "127.0.0.1:9",
                "--cycles",
                "10",
                flag,
                value,
            ])
            .output()
            .expect("run phri krc-sim");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {stderr}");
        assert!(
            stderr.contains(&format!("{flag} = {value}")) && stderr.contains("allowed range"),
            "{flag} {value}: {stderr}"
        );
        assert!(out.stdout.is_empty(), "{flag} {value}: nothing reported");
    }
}
