//! The bridge's loop on the simulator backend for a while, with the other cores loaded, and a
//! Zenoh subscriber on the same machine: wake-up latency, compute time and missed deadlines
//! of the loop over the whole run, and the end-to-end latency from a period's measurement to
//! the subscriber's callback, with the `seq` gaps it saw.
//!
//! ```sh
//! cargo run --release -p phri-bridge --example loop_latency -- --seconds 60 --load
//! ```
//!
//! The loop runs SCHED_FIFO 80 with locked memory where permitted (root or CAP_SYS_NICE),
//! pinned to `--cpu` (default: the last CPU); `--load` keeps every other CPU busy with a
//! normal-priority thread that streams through 64 MiB. Cycles of the paper's controller run
//! back to back the whole time. Prints one JSON line.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use bridge::config::{RobotId, ZenohMode, ZenohSection};
use bridge::health::{Histogram, Percentiles};
use bridge::link::{Pacing, SimLink, wall_clock_ns};
use bridge::runtime::{LoopConfig, RealTime, spawn};
use bridge::{BridgeCore, CoreConfig};
use clap::Parser;
use contract::Topic;
use control::{TrainOptions, ValidParams, train};
use serde_json::Value;
use sim::ArmParams;
use sim::scenario::reference_demonstration;
use zenoh::Wait;

#[derive(Parser)]
struct Args {
    /// Length of the run, s.
    #[arg(long, default_value_t = 60)]
    seconds: u64,
    /// Load every other CPU with a memory-streaming thread.
    #[arg(long)]
    load: bool,
    /// CPU to pin the loop to (default: the last one).
    #[arg(long)]
    cpu: Option<usize>,
    /// TCP port of the bridge's Zenoh listener on loopback.
    #[arg(long, default_value_t = 47_571)]
    port: u16,
    /// The platform's floor instead: a bare thread with the loop's scheduling that only
    /// sleeps to absolute 1 ms deadlines (what cyclictest measures), no controller, no Zenoh.
    #[arg(long)]
    bare: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cpu = args.cpu.unwrap_or(cpus - 1);
    let stop = Arc::new(AtomicBool::new(false));
    let mut loaders = Vec::new();
    if args.load {
        for other in (0..cpus).filter(|&c| c != cpu) {
            let stop = stop.clone();
            loaders.push(std::thread::spawn(move || {
                pin(other);
                let mut block = vec![1u8; 64 << 20];
                let mut x = 0u8;
                while !stop.load(Ordering::Relaxed) {
                    for chunk in block.chunks_mut(4096) {
                        x = x.wrapping_add(chunk[0]);
                        chunk[1] = x;
                    }
                }
                std::hint::black_box(x);
            }));
        }
    }

    if args.bare {
        let seconds = args.seconds;
        let (wakeup, late) = std::thread::spawn(move || bare(cpu, seconds))
            .join()
            .map_err(|_| anyhow::anyhow!("the bare thread panicked"))?;
        stop.store(true, Ordering::Relaxed);
        for l in loaders {
            let _ = l.join();
        }
        println!(
            "{}",
            serde_json::json!({
                "seconds": args.seconds,
                "load": args.load,
                "cpu": cpu,
                "bare": true,
                "wakeup_us": wakeup,
                "periods_woken_after_the_next_deadline": late,
            })
        );
        return Ok(());
    }

    let core = BridgeCore::new(CoreConfig::default(), ValidParams::default())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let link = SimLink::new(
        ArmParams {
            friction_fraction: 0.0,
            ..ArmParams::default()
        },
        Duration::from_millis(1),
        Pacing::RealTime,
    );
    let handle = spawn(
        core,
        Box::new(link),
        LoopConfig {
            realtime: Some(RealTime {
                priority: Some(80),
                cpu: Some(cpu),
                lock_memory: true,
            }),
            // One report over the whole run (percentiles over every period).
            report_every: Duration::from_secs(args.seconds),
            ..LoopConfig::default()
        },
    );
    let warnings = handle.warnings.clone();
    let robot = RobotId::new("bench")?;
    let zenoh = ZenohSection {
        mode: ZenohMode::Peer,
        connect: vec![],
        listen: vec![format!("tcp/127.0.0.1:{}", args.port)],
        ..ZenohSection::bridge_default()
    };
    let session = bridge::zenoh_io::open_session(&zenoh, || true, || {})
        .map_err(|e| anyhow::anyhow!(e))?
        .expect("a peer opens without waiting");
    let (side, control) = bridge::zenoh_io::start(
        &robot,
        session,
        handle,
        ValidParams::default(),
        None,
        bridge::recordings::RecordingStore::open(bridge::recordings::StoreConfig {
            dir: None,
            keep: 1,
            max_bytes: 1,
            write_delay: std::time::Duration::ZERO,
        })?
        .0,
        control::TeleopParams::default().max_age,
    )
    .map_err(|e| anyhow::anyhow!(e))?;

    let client = ZenohSection {
        mode: ZenohMode::Client,
        connect: vec![format!("tcp/127.0.0.1:{}", args.port)],
        ..ZenohSection::bridge_default()
    };
    let client = zenoh::open(client.config()?)
        .wait()
        .map_err(anyhow::Error::msg)?;

    // The subscriber: end-to-end latency and seq gaps, from the first sample on.
    let latency = Arc::new(Mutex::new(Histogram::default()));
    let received = Arc::new(AtomicU64::new(0));
    let lost = Arc::new(AtomicU64::new(0));
    let last_seq = Arc::new(AtomicU64::new(0));
    let measuring = Arc::new(AtomicBool::new(false));
    let _state = {
        let (latency, received, lost, last_seq, measuring) = (
            latency.clone(),
            received.clone(),
            lost.clone(),
            last_seq.clone(),
            measuring.clone(),
        );
        client
            .declare_subscriber(robot.key(Topic::State).to_string())
            .callback(move |sample| {
                let now = wall_clock_ns();
                let Ok(v) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) else {
                    return;
                };
                let (Some(seq), Some(stamp)) = (v["seq"].as_u64(), v["stamp_ns"].as_u64()) else {
                    return;
                };
                let previous = last_seq.swap(seq, Ordering::Relaxed);
                if !measuring.load(Ordering::Relaxed) {
                    return;
                }
                received.fetch_add(1, Ordering::Relaxed);
                if previous != 0 && seq > previous + 1 {
                    lost.fetch_add(seq - previous - 1, Ordering::Relaxed);
                }
                let us = now.saturating_sub(stamp) as f64 / 1e3;
                latency.lock().unwrap_or_else(|e| e.into_inner()).record(us);
            })
            .wait()
            .map_err(anyhow::Error::msg)?
    };
    let health: Arc<Mutex<Option<Value>>> = Arc::new(Mutex::new(None));
    let _health = {
        let health = health.clone();
        client
            .declare_subscriber(format!("phri/{robot}/health"))
            .callback(move |sample| {
                if let Ok(v) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) {
                    *health.lock().unwrap_or_else(|e| e.into_inner()) = Some(v);
                }
            })
            .wait()
            .map_err(anyhow::Error::msg)?
    };
    let events = client
        .declare_subscriber(format!("phri/{robot}/events"))
        .wait()
        .map_err(anyhow::Error::msg)?;

    // Cycles back to back.
    let ask = |key: &str, payload: String| -> anyhow::Result<()> {
        let replies = client
            .get(format!("phri/{robot}/{key}"))
            .payload(payload)
            .timeout(Duration::from_secs(5))
            .wait()
            .map_err(anyhow::Error::msg)?;
        match replies.recv_timeout(Duration::from_secs(6)) {
            Ok(Some(r)) => r.result().map(|_| ()).map_err(|e| {
                anyhow::anyhow!(
                    "{key}: {}",
                    String::from_utf8_lossy(&e.payload().to_bytes())
                )
            }),
            _ => anyhow::bail!("{key}: no reply"),
        }
    };
    let model = train(&reference_demonstration(4.0), &TrainOptions::default())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    ask("cmd/model", model.to_json())?;
    // Let the session settle before measuring.
    std::thread::sleep(Duration::from_secs(1));
    measuring.store(true, Ordering::Relaxed);
    ask("cmd/cycle", "{\"action\":\"start\"}".into())?;
    let begin = Instant::now();
    let mut cycles = 0u32;
    let run = Duration::from_secs(args.seconds);
    while begin.elapsed() < run + Duration::from_secs(2)
        && health
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .is_none_or(|h| h["wakeup"]["count"].as_u64().unwrap_or(0) < 1000)
    {
        while let Ok(Some(e)) = events.try_recv() {
            let text = String::from_utf8_lossy(&e.payload().to_bytes()).to_string();
            if text.contains("cycle_finished") && begin.elapsed() < run {
                cycles += 1;
                ask("cmd/cycle", "{\"action\":\"start\"}".into())?;
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    measuring.store(false, Ordering::Relaxed);
    stop.store(true, Ordering::Relaxed);
    for l in loaders {
        let _ = l.join();
    }
    let e2e: Percentiles = latency
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .percentiles();
    let health = health
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone()
        .unwrap_or(Value::Null);
    println!(
        "{}",
        serde_json::json!({
            "seconds": args.seconds,
            "load": args.load,
            "cpu": cpu,
            "warnings": warnings,
            "cycles_finished": cycles,
            "loop": {
                "wakeup_us": health["wakeup"],
                "compute_us": health["compute"],
                "missed_deadlines": health["missed_deadlines"],
                "queue_drops": health["queue_drops"],
            },
            "subscriber": {
                "received": received.load(Ordering::Relaxed),
                "lost": lost.load(Ordering::Relaxed),
                "latency_us": e2e,
            },
        })
    );
    drop(client);
    let _ = control.stop();
    side.close();
    Ok(())
}

fn pin(cpu: usize) {
    // SAFETY: a zeroed cpu_set_t is valid; CPU_SET writes inside it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// Sleeps to absolute 1 ms deadlines for `seconds` at SCHED_FIFO 80 on `cpu`.
fn bare(cpu: usize, seconds: u64) -> (Percentiles, u64) {
    pin(cpu);
    let param = libc::sched_param { sched_priority: 80 };
    // SAFETY: plain system calls on the calling thread with valid arguments.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
        libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE);
    }
    let mut h = Histogram::default();
    let mut late = 0u64;
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    let mut deadline = ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128;
    for _ in 0..seconds * 1000 {
        deadline += 1_000_000;
        let target = libc::timespec {
            tv_sec: (deadline / 1_000_000_000) as libc::time_t,
            tv_nsec: (deadline % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: valid timespecs.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &target,
                std::ptr::null_mut(),
            );
            libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
        }
        let now = ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128;
        let us = (now - deadline) as f64 / 1e3;
        if us > 1000.0 {
            late += 1;
        }
        h.record(us);
    }
    (h.percentiles(), late)
}
