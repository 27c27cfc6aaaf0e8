//! The bridge process's command line (`phri-bridge`, and `phri bridge` of the root tool):
//! reads the configuration, starts the loop on the chosen backend and the Zenoh side, and
//! performs a controlled stop on SIGINT or SIGTERM.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::config::{Backend, BridgeConfig};
use crate::link::{FriLink, Pacing, RobotLink, SimLink};
use crate::runtime::{LoopConfig, spawn};
use crate::{BridgeCore, CoreConfig};
use anyhow::Context;
use clap::Parser;
use sim::ArmParams;

/// The phri robot bridge.
#[derive(Debug, Parser)]
#[command(name = "phri-bridge", version, about)]
pub struct BridgeArgs {
    /// Configuration file (config/bridge.toml documents every key).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override the backend: sim or fri.
    #[arg(long)]
    backend: Option<String>,
    /// Override the robot id.
    #[arg(long)]
    robot: Option<String>,
    /// Override the Zenoh endpoint to connect to.
    #[arg(long)]
    connect: Option<String>,
    /// Override the FRI bind address (`fri.bind`: the network card facing the KRC).
    #[arg(long, alias = "fri-listen")]
    fri_bind: Option<String>,
    /// Override the KRC's address (`fri.krc_address`; "any" trusts the first sender).
    #[arg(long)]
    krc_address: Option<String>,
    /// Let the Zenoh side connect or listen off loopback without the secured profile (TLS,
    /// passwords, access control): anyone who reaches it can then command this robot
    /// (`zenoh.insecure`; `phri zenoh init` makes the secured profile instead).
    #[arg(long)]
    insecure_zenoh: bool,
    /// Run without real-time scheduling (no SCHED_FIFO, no mlockall).
    #[arg(long)]
    no_realtime: bool,
    /// Check the configuration (file, overrides, the controller's ranges, the Zenoh keys),
    /// print what would run, and exit without opening a socket.
    #[arg(long)]
    check: bool,
}

/// Runs the bridge until SIGINT or SIGTERM.
pub fn run(args: BridgeArgs) -> anyhow::Result<()> {
    init_logging();
    let text = match &args.config {
        Some(p) => std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?,
        None => String::new(),
    };
    let mut overrides = String::new();
    let mut config = BridgeConfig::from_toml(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}: {e}",
            args.config
                .as_ref()
                .map_or("defaults".into(), |p| p.display().to_string())
        )
    })?;
    if let Some(b) = &args.backend {
        config.backend = match b.as_str() {
            "sim" => Backend::Sim,
            "fri" => Backend::Fri,
            other => anyhow::bail!("--backend {other}: expected sim or fri"),
        };
    }
    if let Some(r) = args.robot {
        overrides.push_str(&format!("robot = \"{r}\"\n"));
        config.robot = BridgeConfig::from_toml(&overrides)
            .map_err(|e| anyhow::anyhow!("--robot: {e}"))?
            .robot;
    }
    if let Some(c) = args.connect {
        config.zenoh.connect = vec![c];
    }
    if args.insecure_zenoh {
        config.zenoh.insecure = true;
    }
    // Before the loop or a socket: a Zenoh side open to the network unprotected is refused.
    config.zenoh.config().map_err(|e| anyhow::anyhow!(e))?;
    if let Some(l) = args.fri_bind {
        config.fri.bind = l.parse().with_context(|| format!("--fri-bind {l}"))?;
    }
    if let Some(a) = args.krc_address {
        config.fri.krc_address = match a.as_str() {
            "any" => None,
            _ => Some(a.parse().with_context(|| format!("--krc-address {a}"))?),
        };
    }
    let mut core = BridgeCore::new(
        CoreConfig {
            limits: config.limits,
            teleop: config.teleop,
            rotation_bound: match config.backend {
                Backend::Fri => config.fri.rotation_bound(),
                Backend::Sim => None,
            },
            ..CoreConfig::default()
        },
        config.controller,
    )
    .map_err(|e| anyhow::anyhow!("controller.{e}"))?;
    if args.check {
        let link = match config.backend {
            Backend::Sim => format!(
                "the simulated LWR4+ (friction {}, force noise {} N, period {:?})",
                config.sim.friction, config.sim.force_noise, config.sim.period
            ),
            Backend::Fri => format!(
                "FRI on udp/{} from {} in {} mode",
                config.fri.bind,
                config
                    .fri
                    .krc_address
                    .map_or("any KRC (the first sender)".into(), |a| format!(
                        "the KRC at {a}"
                    )),
                match config.fri.mode {
                    fri::DriveMode::JointTorque => "torque",
                    fri::DriveMode::CartesianImpedance => "cartesian",
                }
            ),
        };
        let zenoh = config.zenoh.describe();
        let recordings = match &config.recordings.dir {
            Some(d) => format!(
                "recordings in {} until acknowledged (at most {}, {} MB)",
                d.display(),
                config.recordings.keep,
                config.recordings.max_bytes >> 20
            ),
            None => "recordings in memory only".into(),
        };
        println!(
            "configuration valid: robot `{}` (keys {}), {link}, {zenoh}, {recordings}",
            config.robot,
            contract::key::select::robot(&config.robot)
        );
        return Ok(());
    }
    // The recordings a previous process left unacknowledged, and the numbering after them.
    let (store, warnings) = crate::recordings::RecordingStore::open(config.recordings.clone())?;
    for w in warnings {
        tracing::warn!("{w}");
    }
    core.continue_numbering_after(store.last_cycle());
    let (link, virtual_force): (Box<dyn RobotLink>, _) = match config.backend {
        Backend::Sim => {
            let link = SimLink::new(
                ArmParams {
                    friction_fraction: config.sim.friction,
                    force_noise: config.sim.force_noise,
                    seed: config.sim.seed,
                    ..ArmParams::default()
                },
                config.sim.period,
                Pacing::RealTime,
            )
            .with_torque_limits(config.limits.joint_torque)
            .with_injected_fault(config.sim.inject.0, config.sim.inject.1);
            let vf = link.virtual_force();
            (Box::new(link), Some(vf))
        }
        Backend::Fri => (
            Box::new(
                FriLink::bind(config.fri)
                    .with_context(|| format!("fri.bind {}", config.fri.bind))?,
            ),
            None,
        ),
    };
    let realtime = (!args.no_realtime).then_some(config.realtime);
    let handle = spawn(
        core,
        link,
        LoopConfig {
            realtime,
            ..LoopConfig::default()
        },
    );
    for w in &handle.warnings {
        tracing::warn!("{w}");
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // SIGINT/SIGTERM: a flag the main thread polls.
        STOP.store(Arc::as_ptr(&stop) as usize, Ordering::Release);
        // SAFETY: the handler only stores to an atomic.
        unsafe {
            libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
            libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        }
    }
    let described = config.zenoh.describe();
    let keep_waiting = || !stop.load(Ordering::Acquire) && handle.control.is_running();
    let session = crate::zenoh_io::open_session(&config.zenoh, keep_waiting, || {
        tracing::info!(
            "waiting for the Zenoh router ({described}); the loop holds the arm meanwhile"
        );
    })
    .map_err(|e| anyhow::anyhow!(e))?;
    let Some(session) = session else {
        if stop.load(Ordering::Acquire) {
            tracing::info!("stopping before the router answered (controlled stop)");
        }
        return handle.control.stop().context("the control loop");
    };
    // One robot, one bridge: another bridge's token for this robot id refuses this one
    // (after a controlled stop of the loop, which has only held the arm).
    if let Err(e) = crate::zenoh_io::refuse_duplicate(&config.robot, &session) {
        let _ = handle.control.stop();
        return Err(anyhow::anyhow!(e));
    }
    let (zenoh, control) = crate::zenoh_io::start(
        &config.robot,
        session,
        handle,
        config.controller,
        virtual_force,
        store,
        config.teleop.max_age,
    )
    .map_err(|e| anyhow::anyhow!(e))?;
    tracing::info!(
        "robot `{}` on {:?}, keys {}",
        config.robot,
        config.backend,
        contract::key::select::robot(&config.robot)
    );
    // The loop ends only when asked to; if it ends on its own (a socket error, a panic), the
    // process says so on `events`, drops its liveliness token and exits non-zero, so that a
    // supervisor (systemd, compose) restarts it.
    while !stop.load(Ordering::Acquire) && control.is_running() {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    if !control.is_running() && !stop.load(Ordering::Acquire) {
        let reason = match control.stop() {
            Err(e) => e.to_string(),
            Ok(()) => "the control loop ended".to_string(),
        };
        tracing::error!("the control loop stopped: {reason}");
        zenoh.close_after_loop_stopped(&reason);
        anyhow::bail!("the control loop stopped: {reason}");
    }
    tracing::info!("stopping (controlled stop)");
    let result = control.stop();
    zenoh.close();
    result.context("the control loop")?;
    Ok(())
}

/// Logs to stderr through `tracing`: `RUST_LOG` if set, else the bridge's own records at
/// `info` (its start, the router it waits for, warnings, its stop) and zenoh's at `warn`.
/// Nothing in the control loop logs: the loop reports through its state, events and health.
fn init_logging() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("bridge=info,zenoh=warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

static STOP: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

extern "C" fn on_signal(_: libc::c_int) {
    let p = STOP.load(Ordering::Acquire) as *const AtomicBool;
    if !p.is_null() {
        // SAFETY: the pointer is the Arc kept alive by `run` until after the flag is read.
        unsafe { (*p).store(true, Ordering::Release) };
    }
}
