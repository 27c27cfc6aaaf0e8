//! `phri krc-sim` against a remote session over real UDP on loopback: 10,000 cycles at
//! 1 kHz, every measurement answered, command mode entered through the KRL hand-shake.

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fri::{CMD_SIZE, FriState, RemoteConfig, RemoteSession, Setpoint};

#[test]
fn ten_thousand_cycles_over_loopback_all_answered() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = socket.local_addr().unwrap().port();
    socket
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_phri"))
        .args([
            "krc-sim",
            "--remote",
            &format!("127.0.0.1:{port}"),
            "--cycles",
            "10000",
        ])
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
    // Until the simulator has finished (no datagram for 2 s).
    while let Ok((n, from)) = socket.recv_from(&mut buf) {
        let now = start.elapsed();
        session.handle_datagram(now, from, &buf[..n]);
        if session.commanding() {
            saw_command_mode = true;
            session.set_setpoint(Setpoint::JointTorque { torque: [0.0; 7] });
        }
        while let Some((to, len)) = session.poll_transmit(now, &mut out) {
            socket.send_to(&out[..len], to).unwrap();
        }
        while session.poll_event().is_some() {}
        if start.elapsed() > Duration::from_secs(120) {
            break;
        }
    }
    let output = child.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report = String::from_utf8_lossy(&output.stdout);
    let last = report.lines().last().unwrap_or_default();
    let stats: serde_json::Value = serde_json::from_str(last).expect("a JSON report");

    let c = session.counters();
    assert_eq!(stats["sent"], 10_000, "{stats}");
    assert_eq!(c.received, 10_000, "every measurement arrived: {c:?}");
    assert_eq!(c.answered, c.received, "every measurement answered: {c:?}");
    assert_eq!(c.lost + c.stale + c.malformed + c.foreign, 0, "{c:?}");
    assert!(
        saw_command_mode,
        "the hand-shake reached command mode: {stats}"
    );
    // Whether each answer also arrived within its period depends on this shared machine's
    // scheduling (a stall of a few ms makes the simulated KRC fall back, as the real one
    // would); the simulator reports it, and the quality must have been PERFECT at the end.
    assert_eq!(stats["quality"], "Perfect", "{stats}");
    let _ = FriState::Command;
}
