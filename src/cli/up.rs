//! `phri up` (and `phri` with no subcommand): the whole system on one machine. The server
//! (with its Zenoh router on loopback and the dashboard) and a bridge (the simulated LWR4+,
//! or `--backend fri`) run as two child processes of this one; a data directory is created
//! if missing and, when it holds no demonstration yet, seeded with the paper's movement and a
//! model trained from it, so the first thing to do is press "start cycle".
//!
//! Ctrl-C reaches the children too (one process group): the bridge performs its controlled
//! stop, the server finishes its requests and closes its files; this process waits for both.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;

use super::CliError;

/// Flags of `phri up`.
#[derive(Debug, Args, Default)]
pub(super) struct UpArgs {
    /// HTTP address of the REST API and the dashboard.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub http: Option<SocketAddr>,
    /// Zenoh endpoint the server's router listens on and the bridge connects to.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub zenoh: Option<String>,
    /// Data directory (created if missing): database, runs, token, generated configuration.
    #[arg(long, default_value = "data")]
    pub data_dir: Option<PathBuf>,
    /// The Foxglove WebSocket server's address (loopback), or "" for none.
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub foxglove: Option<String>,
    /// `sim` (the simulated LWR4+) or `fri` (the real robot through FRI on UDP 49938).
    #[arg(long, default_value = "sim")]
    pub backend: Option<String>,
    /// Do not seed an empty data directory with the example demonstration and model.
    #[arg(long)]
    pub no_example: bool,
    /// With `--backend fri`: the address the bridge binds, on the network card facing the
    /// KRC (`fri.bind`; default 192.168.0.100:49938, docs/real-robot.md).
    #[arg(long)]
    pub fri_bind: Option<SocketAddr>,
    /// With `--backend fri`: the KRC's address, the only sender accepted
    /// (`fri.krc_address`; default 192.168.0.10; "any" trusts the first sender).
    #[arg(long)]
    pub krc_address: Option<String>,
}

/// The robot id of the bridge `phri up` starts.
const UP_ROBOT: &str = "lwr";

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Release);
}

fn quote(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_default()
}

/// Seeds an empty database with the paper's movement (13.7 s from the simulator's home
/// pose) and a model trained from it with TABLE I's parameters.
fn seed(data_dir: &Path) -> anyhow::Result<Option<(i64, i64)>> {
    let db = server::db::Db::open(&data_dir.join("phri.sqlite3"))
        .map_err(|e| anyhow::anyhow!("database in {}: {e}", data_dir.display()))?;
    if !db.demonstrations()?.is_empty() {
        return Ok(None);
    }
    let demo = sim::scenario::reference_demonstration(13.7);
    let info = db.insert_demonstration("example: the paper's movement", "upload", None, &demo)?;
    let options = control::TrainOptions::default();
    let model = control::train_and_evaluate(&demo, &options).map_err(|e| anyhow::anyhow!("{e}"))?;
    let m = db.insert_model(&server::db::NewModel {
        parent_id: None,
        demonstration_id: Some(info.id),
        run_id: None,
        options: serde_json::json!({}),
        model: &model,
    })?;
    Ok(Some((info.id, m.id)))
}

/// Runs `phri up`.
pub(super) fn run(args: UpArgs) -> Result<(), CliError> {
    let http = args
        .http
        .unwrap_or_else(|| SocketAddr::from(([127, 0, 0, 1], 8080)));
    let zenoh = args.zenoh.unwrap_or_else(|| "tcp/127.0.0.1:7447".into());
    let data_dir = args.data_dir.unwrap_or_else(|| PathBuf::from("data"));
    // The Foxglove server is a viewer beside the product: a taken port turns it off, said in
    // the announcement, and stops nothing else.
    let asked = args.foxglove.unwrap_or_else(|| "127.0.0.1:8765".into());
    let (foxglove, foxglove_line) = if asked.is_empty() {
        (String::new(), "off".to_string())
    } else {
        match port_free(&asked) {
            Ok(()) => (
                asked.clone(),
                format!("ws://{asked}  (layout docs/foxglove-layout.json)"),
            ),
            Err(e) => (String::new(), format!("off: {asked} {e}")),
        }
    };
    let backend = args.backend.unwrap_or_else(|| "sim".into());
    if backend != "sim" && backend != "fri" {
        return Err(CliError::Input(format!(
            "--backend {backend}: expected sim or fri"
        )));
    }
    // A taken port is one line, before anything starts or is announced.
    port_free(&http.to_string()).map_err(|e| CliError::Input(format!("--http {http}: {e}")))?;
    if !contract::zenoh_config::is_loopback(&zenoh) {
        return Err(CliError::Input(format!(
            "--zenoh {zenoh}: phri up keeps Zenoh on loopback (access to Zenoh is control of the \
             robot); off this machine, run `phri server` with a secured profile (`phri zenoh init`, \
             docs/deployment.md)"
        )));
    }
    if let Some(addr) = zenoh.strip_prefix("tcp/") {
        port_free(addr).map_err(|e| CliError::Input(format!("--zenoh {zenoh}: {e}")))?;
    }
    std::fs::create_dir_all(&data_dir)
        .with_context(|| format!("--data-dir {}", data_dir.display()))?;
    let data_dir = data_dir
        .canonicalize()
        .with_context(|| format!("--data-dir {}", data_dir.display()))?;
    let conf = data_dir.join("up");
    std::fs::create_dir_all(&conf).with_context(|| conf.display().to_string())?;
    let server_toml = conf.join("server.toml");
    let bridge_toml = conf.join("bridge.toml");
    // Zenoh on loopback takes identities too: without one no local process, another user's
    // included, sees or commands the robot (docs/topics.md).
    let robot: contract::RobotId = UP_ROBOT.parse().expect("a valid robot id");
    let profile =
        super::zenoh::local_profile(&data_dir.join(super::zenoh::LOCAL_DIR), &zenoh, &robot)?;
    let server_text = format!(
        "# Written by `phri up`; config/server.toml documents every key.\n[http]\nlisten = {}\n[storage]\ndata_dir = {}\n[zenoh]\nconfig_file = {}\n[foxglove]\nlisten = {}\n",
        quote(&http.to_string()),
        quote(&data_dir.to_string_lossy()),
        quote(&profile.router.to_string_lossy()),
        quote(&foxglove),
    );
    let mut fri = String::new();
    if let Some(bind) = args.fri_bind {
        fri.push_str(&format!("bind = {}\n", quote(&bind.to_string())));
    }
    if let Some(krc) = &args.krc_address {
        fri.push_str(&format!("krc_address = {}\n", quote(krc)));
    }
    let bridge_text = format!(
        "# Written by `phri up`; config/bridge.toml documents every key.\nrobot = \"{UP_ROBOT}\"\nbackend = {}\n[fri]\n{fri}[recordings]\ndir = {}\n[zenoh]\nconfig_file = {}\n",
        quote(&backend),
        quote(&data_dir.join("recordings").to_string_lossy()),
        quote(&profile.bridge.to_string_lossy()),
    );
    // Checked by the same code the children use, before anything starts.
    server::ServerConfig::from_toml(&server_text)
        .map_err(|e| CliError::Input(format!("--http / --zenoh / --data-dir: {e}")))?;
    bridge::config::BridgeConfig::from_toml(&bridge_text).map_err(|e| {
        CliError::Input(format!(
            "--zenoh / --backend / --fri-bind / --krc-address: {e}"
        ))
    })?;
    super::write_atomically(&server_toml, server_text.as_bytes())?;
    super::write_atomically(&bridge_toml, bridge_text.as_bytes())?;

    let (token, new_token) = server::resolve_token(&server::ServerConfig::default(), &data_dir)?;
    if !args.no_example
        && let Some((demo, model)) = seed(&data_dir)?
    {
        eprintln!("phri: seeded the data directory: demonstration {demo} and model {model}");
    }

    // SAFETY: the handler only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    let exe = std::env::current_exe().context("the phri executable")?;
    let spawn = |what: &str, config: &Path| -> anyhow::Result<Child> {
        Command::new(&exe)
            .arg(what)
            .arg("--config")
            .arg(config)
            .env("PHRI_TOKEN", &token)
            .spawn()
            .with_context(|| format!("starting the {what}"))
    };
    let mut server = spawn("server", &server_toml)?;
    let mut bridge = match spawn("bridge", &bridge_toml) {
        Ok(b) => b,
        Err(e) => {
            stop(&mut [&mut server]);
            return Err(e.into());
        }
    };
    // Announced only once the server answers and the bridge is alive on it.
    let ready = Instant::now() + Duration::from_secs(60);
    loop {
        if STOP.load(Ordering::Acquire) {
            stop(&mut [&mut bridge, &mut server]);
            return Ok(());
        }
        let exited = [("server", &mut server), ("bridge", &mut bridge)]
            .into_iter()
            .find_map(|(what, c)| c.try_wait().ok().flatten().map(|s| (what, s)));
        if let Some((what, status)) = exited {
            stop(&mut [&mut bridge, &mut server]);
            return Err(CliError::Other(anyhow::anyhow!(
                "the {what} stopped before phri was up: {status}"
            )));
        }
        if robot_alive(&http) {
            break;
        }
        if Instant::now() > ready {
            stop(&mut [&mut bridge, &mut server]);
            return Err(CliError::Other(anyhow::anyhow!(
                "the server did not answer on http://{http}/api/health with a live robot within 60 s"
            )));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!(
        "phri is up ({backend} backend){}:\n  dashboard  http://{http}/#token={token}\n  REST       http://{http}/api  (docs at /api/docs)\n  Zenoh      {zenoh}  (keys {}; identities {}: viewer.json5 subscribes, operator-{UP_ROBOT}.json5 jogs and commands)\n  Foxglove   {foxglove_line}\n  data       {}\nCtrl-C stops everything.",
        if new_token {
            ", with a new API token"
        } else {
            ""
        },
        contract::key::select::robot(&robot),
        profile.dir.display(),
        data_dir.display()
    );
    let result = loop {
        if STOP.load(Ordering::Acquire) {
            break Ok(());
        }
        if let Some(status) = server.try_wait().context("the server")? {
            break Err(anyhow::anyhow!("the server stopped: {status}"));
        }
        if let Some(status) = bridge.try_wait().context("the bridge")? {
            break Err(anyhow::anyhow!("the bridge stopped: {status}"));
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    eprintln!("phri: stopping (the bridge first, with a controlled stop)");
    stop(&mut [&mut bridge, &mut server]);
    result.map_err(CliError::Other)
}

/// Whether `addr` (host:port) can be bound now.
fn port_free(addr: &str) -> Result<(), String> {
    std::net::TcpListener::bind(addr)
        .map(drop)
        .map_err(|e| format!("cannot listen there ({e}); is another phri running?"))
}

/// GET `path` from the server at `http` over plain HTTP/1.0: the body of a 200, else None.
fn http_get(http: &SocketAddr, path: &str) -> Option<String> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect_timeout(http, Duration::from_millis(500)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(2))).ok()?;
    write!(s, "GET {path} HTTP/1.0\r\nHost: {http}\r\n\r\n").ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    head.starts_with("HTTP/1.1 200")
        .then(|| body.to_string())
        .or_else(|| head.starts_with("HTTP/1.0 200").then(|| body.to_string()))
}

/// The server answers `/api/health` and lists a live robot.
fn robot_alive(http: &SocketAddr) -> bool {
    http_get(http, "/api/health").is_some()
        && http_get(http, "/api/robots")
            .and_then(|b| serde_json::from_str::<serde_json::Value>(&b).ok())
            .and_then(|v| {
                v.as_array().map(|a| {
                    a.iter()
                        .any(|r| r["alive"] == serde_json::Value::Bool(true))
                })
            })
            .unwrap_or(false)
}

/// SIGTERM to each child in turn (a no-op for one already gone), then waits up to 30 s
/// each before killing it.
fn stop(children: &mut [&mut Child]) {
    for child in children.iter_mut() {
        if child.try_wait().ok().flatten().is_none() {
            // SAFETY: a plain kill(2) of our own child.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        }
        let end = Instant::now() + Duration::from_secs(30);
        while child.try_wait().ok().flatten().is_none() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(50));
        }
        if child.try_wait().ok().flatten().is_none() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
