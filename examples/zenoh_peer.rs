//! A stock Rust zenoh session in peer mode, Zenoh's default, subscribing to a robot's state
//! and reading its gains: what docs/topics.md shows a user, and what
//! tests/python/test_interop.py runs against the server's router and against zenohd.
//!
//! ```text
//! cargo run --release --example zenoh_peer -- --config data/zenoh/server.json5 --peer lwr 3
//! cargo run --release --example zenoh_peer -- --config zenoh/server.json5 --peer lwr 3
//! cargo run --release --example zenoh_peer -- tcp/127.0.0.1:7447 lwr 3   # an open router
//! ```
//!
//! It prints one JSON line: how many `state` samples arrived over that many seconds of the
//! robot's periods (its `seq`, 1 kHz, not this process's clock), the first
//! and last `seq`, how many periods are missing between them, and the gains answer (or the
//! error).

use std::time::{Duration, Instant};

use zenoh::Wait;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (config, rest) = match args.first().map(String::as_str) {
        // A profile file (the secured one of `phri zenoh init`), with `--peer` to run it as a
        // peer whatever mode it names.
        Some("--config") => {
            let file = args.get(1).ok_or(anyhow::anyhow!("--config FILE"))?;
            let mut c =
                zenoh::Config::from_file(file).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
            let mut rest = &args[2..];
            if rest.first().map(String::as_str) == Some("--peer") {
                c.insert_json5("mode", "\"peer\"")
                    .map_err(|e| anyhow::anyhow!(e))?;
                rest = &rest[1..];
            }
            (c, rest)
        }
        // Zenoh's default configuration (a peer) plus the router's endpoint, nothing else.
        Some(endpoint) => {
            let mut c = zenoh::Config::default();
            c.insert_json5(
                "connect/endpoints",
                &serde_json::json!([endpoint]).to_string(),
            )
            .map_err(|e| anyhow::anyhow!(e))?;
            (c, &args[1..])
        }
        None => anyhow::bail!("usage: zenoh_peer ENDPOINT|--config FILE [--peer] ROBOT SECONDS"),
    };
    let robot = rest.first().map_or("lwr", String::as_str);
    let seconds: f64 = rest.get(1).map_or(Ok(3.0), |s| s.parse())?;
    // Only for the printout: which mode the session runs in (unset is Zenoh's default, a
    // peer).
    let mode = match config
        .get_json("mode")
        .unwrap_or_default()
        .trim_matches('"')
    {
        "" | "null" => "peer".to_string(),
        m => m.to_string(),
    };

    let session = zenoh::open(config).wait().map_err(|e| anyhow::anyhow!(e))?;
    let subscriber = session
        .declare_subscriber(format!("phri/{robot}/state"))
        .wait()
        .map_err(|e| anyhow::anyhow!(e))?;
    // SECONDS of the robot's own time: from the first sample to one SECONDS x 1000 periods
    // later (1 kHz), however long this machine takes to deliver them. The first sample may
    // take the time discovery takes (20 s at most); 120 s more bound a robot that stops.
    let periods = (seconds * 1000.0).round() as u64;
    let mut seqs: Vec<u64> = Vec::new();
    let mut limit = Instant::now() + Duration::from_secs(20);
    loop {
        let now = Instant::now();
        if now >= limit {
            break;
        }
        match subscriber.recv_timeout(limit - now) {
            Ok(Some(sample)) => {
                let v: serde_json::Value = serde_json::from_slice(&sample.payload().to_bytes())?;
                let seq = v["seq"].as_u64().unwrap_or(0);
                if seqs.is_empty() {
                    limit = Instant::now() + Duration::from_secs(120);
                }
                seqs.push(seq);
                if seq >= seqs[0] + periods {
                    break;
                }
            }
            Ok(None) => {}
            Err(_) => break,
        }
    }
    let gains = match session
        .get(format!("phri/{robot}/cmd/gains"))
        .timeout(Duration::from_secs(10))
        .wait()
        .map_err(|e| anyhow::anyhow!(e))?
        .recv()
    {
        Ok(reply) => match reply.result() {
            Ok(s) => serde_json::from_slice(&s.payload().to_bytes())?,
            Err(e) => serde_json::json!({ "error": e.payload().try_to_string()?.to_string() }),
        },
        Err(_) => serde_json::json!({ "error": "no reply" }),
    };
    let (first, last) = (seqs.first().copied(), seqs.last().copied());
    let span = match (first, last) {
        (Some(f), Some(l)) if l >= f => l - f + 1,
        _ => 0,
    };
    println!(
        "{}",
        serde_json::json!({
            "mode": mode,
            "received": seqs.len(),
            "first_seq": first,
            "last_seq": last,
            "missing": span.saturating_sub(seqs.len() as u64),
            "in_order": seqs.windows(2).all(|w| w[1] > w[0]),
            "gains": gains,
        })
    );
    let _ = session.close().wait();
    Ok(())
}
