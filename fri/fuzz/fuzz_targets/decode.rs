//! Fuzz target: the decoders and the remote session must never panic on any bytes.
#![no_main]

use std::time::Duration;

use fri::{CMD_SIZE, Command, Measurement, RemoteConfig, RemoteSession};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = Measurement::decode(data);
    let _ = Command::decode(data);
    let mut session = RemoteSession::new(RemoteConfig::default());
    let from = "127.0.0.1:49938".parse().unwrap();
    // Split the input into datagrams of 916 bytes (and a remainder) so valid headers occur.
    for (i, chunk) in data.chunks(916).enumerate() {
        session.handle_datagram(Duration::from_millis(i as u64), from, chunk);
        let mut out = [0u8; CMD_SIZE];
        let _ = session.poll_transmit(Duration::from_millis(i as u64), &mut out);
        session.handle_timeout(Duration::from_millis(i as u64 + 20));
        while session.poll_event().is_some() {}
    }
});
