//! Reply latency of the remote session over real UDP on loopback: from a measurement's
//! arrival (recv returns) to our command leaving (send returns). A simulated controller
//! thread sends 10,000 measurements at 1 kHz.
//!
//! Run: `cargo run --release -p phri-fri --example loopback_latency`

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use fri::{CMD_SIZE, KrcConfig, KrcSession, MSR_SIZE, RemoteConfig, RemoteSession, RobotData};

fn main() {
    const N: usize = 10_000;
    let remote = UdpSocket::bind("127.0.0.1:0").unwrap();
    let remote_addr = remote.local_addr().unwrap();
    let krc_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let controller = std::thread::spawn(move || {
        let robot = RobotData::default();
        let mut krc = KrcSession::open(KrcConfig::default(), [0.0; 7], [0.0; 12]);
        krc_socket.set_nonblocking(true).unwrap();
        let start = Instant::now();
        let mut buf = [0u8; 2048];
        for i in 0..N {
            let deadline = start + Duration::from_millis(i as u64 + 1);
            let mut out = [0u8; MSR_SIZE];
            krc.measurement(start.elapsed(), &robot).encode(&mut out);
            krc_socket.send_to(&out, remote_addr).unwrap();
            while Instant::now() < deadline {
                if let Ok((n, _)) = krc_socket.recv_from(&mut buf) {
                    krc.handle_datagram(start.elapsed(), &buf[..n], &robot.measurement);
                } else {
                    std::thread::sleep(Duration::from_micros(20));
                }
            }
        }
        krc.statistics()
    });

    let mut session = RemoteSession::new(RemoteConfig::default());
    let mut latencies = Vec::with_capacity(N);
    let mut buf = [0u8; 2048];
    let mut out = [0u8; CMD_SIZE];
    remote
        .set_read_timeout(Some(Duration::from_secs(1)))
        .unwrap();
    let origin = Instant::now();
    while let Ok((n, from)) = remote.recv_from(&mut buf) {
        let arrived = Instant::now();
        session.handle_datagram(arrived - origin, from, &buf[..n]);
        while let Some((to, len)) = session.poll_transmit(arrived - origin, &mut out) {
            remote.send_to(&out[..len], to).unwrap();
        }
        latencies.push(arrived.elapsed());
        while session.poll_event().is_some() {}
        if latencies.len() == N {
            break;
        }
    }
    let stats = controller.join().unwrap();
    latencies.sort();
    let pick = |q: f64| latencies[((latencies.len() - 1) as f64 * q) as usize];
    println!(
        "{} replies: p50 {:.1} us, p99 {:.1} us, max {:.1} us; controller: answer rate {}, mean round trip {:.1} us",
        latencies.len(),
        pick(0.5).as_secs_f64() * 1e6,
        pick(0.99).as_secs_f64() * 1e6,
        latencies.last().unwrap().as_secs_f64() * 1e6,
        stats.answer_rate,
        stats.latency * 1e6,
    );
}
