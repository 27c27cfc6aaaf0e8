//! The phri server: what people and scripts talk to. It stores demonstrations, trains DMPs,
//! drives the bridges' cycles, records every run and streams live state to browsers. It
//! talks to bridges only over Zenoh (docs/topics.md), so one server serves several robots and
//! a bridge keeps running when the server does not.
//!
//! - [`api`], the REST API under `/api` (docs/server.md), the WebSocket stream, the ingest
//!   of runs;
//! - [`db`], SQLite storage;
//! - [`record`], runs as MCAP files, their summaries and traces;
//! - [`robots`], the Zenoh side;
//! - [`config`], the file config/server.toml;
//! - [`dashboard`], the dashboard's files, embedded at build time.

pub mod api;
pub mod cli;
pub mod config;
pub mod dashboard;
pub mod db;
pub mod error;
pub mod foxglove;
pub mod gate;
pub mod ingest;
pub mod record;
pub mod reference;
pub mod robots;
pub mod ros2;
pub mod scene;
pub mod tls;

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

pub use api::{AppState, Inner, app};
pub use config::ServerConfig;

/// The token: the configuration's, else PHRI_TOKEN, else the one stored in `data_dir/token`,
/// else a new one, stored there (mode 0600). The flag says whether it is new.
pub fn resolve_token(config: &ServerConfig, data_dir: &Path) -> anyhow::Result<(String, bool)> {
    if let Some(t) = &config.http.token {
        return Ok((t.clone(), false));
    }
    if let Ok(t) = std::env::var("PHRI_TOKEN")
        && !t.is_empty()
    {
        anyhow::ensure!(t.len() >= 16, "PHRI_TOKEN must be at least 16 characters");
        return Ok((t, false));
    }
    let path = data_dir.join("token");
    if let Ok(t) = std::fs::read_to_string(&path) {
        let t = t.trim().to_string();
        anyhow::ensure!(
            t.len() >= 16,
            "{}: the stored token is too short",
            path.display()
        );
        return Ok((t, false));
    }
    let token = new_token()?;
    store_token(&path, &token)?;
    Ok((token, true))
}

/// 24 random bytes, in hex.
fn new_token() -> anyhow::Result<String> {
    let mut bytes = [0u8; 24];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut bytes))
        .map_err(|e| anyhow::anyhow!("/dev/urandom: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Writes `token` to `path` (mode 0600) through a temporary file renamed into place.
fn store_token(path: &Path, token: &str) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    {
        use std::io::Write;
        let mut options = std::fs::OpenOptions::new();
        options.write(true).create(true).truncate(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
        let mut f = options.open(&tmp)?;
        f.write_all(token.as_bytes())?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}

/// Serves `router` on `listener` until `stop` fires, each request knowing its peer's address.
async fn serve<L>(
    listener: L,
    router: axum::Router,
    stop: tokio::sync::oneshot::Receiver<()>,
) -> std::io::Result<()>
where
    L: axum::serve::Listener,
    L::Addr: std::fmt::Debug,
    for<'a> SocketAddr: axum::extract::connect_info::Connected<axum::serve::IncomingStream<'a, L>>,
{
    axum::serve(
        listener,
        router.into_make_service_with_connect_info::<SocketAddr>(),
    )
    .with_graceful_shutdown(async {
        let _ = stop.await;
    })
    .await
}

/// `phri token rotate`: a new token in `data_dir/token`, which a server running on that
/// directory takes within [`api::TOKEN_POLL`], refusing the old one from then on.
pub fn rotate_token(data_dir: &Path) -> anyhow::Result<String> {
    anyhow::ensure!(
        data_dir.is_dir(),
        "{}: no such data directory",
        data_dir.display()
    );
    let token = new_token()?;
    store_token(&data_dir.join("token"), &token)?;
    Ok(token)
}

/// Follows `data_dir/token`: when its content changes to a valid token (16 characters or
/// more), that is the token from then on, wherever the one at the start came from.
fn follow_token(state: AppState, data_dir: PathBuf) -> tokio::task::JoinHandle<()> {
    let path = data_dir.join("token");
    let read = move || {
        std::fs::read_to_string(&path)
            .ok()
            .map(|t| t.trim().to_string())
    };
    let mut seen = read();
    tokio::spawn(async move {
        loop {
            tokio::time::sleep(api::TOKEN_POLL).await;
            let now = read();
            if now != seen {
                seen = now.clone();
                if let Some(t) = now {
                    if state.token.offer(&t) {
                        tracing::info!("API token rotated: {}/token changed", data_dir.display());
                    } else {
                        tracing::warn!(
                            "{}/token: a token of under 16 characters is not taken",
                            data_dir.display()
                        );
                    }
                }
            }
        }
    })
}

/// Takes the data directory for this process: an exclusive lock on `server.lock` (released
/// by the kernel when the process ends, however it ends), so two servers never write one
/// database and one runs directory.
fn lock_data_dir(data_dir: &Path) -> anyhow::Result<std::fs::File> {
    use std::io::{Read, Seek, Write};
    use std::os::fd::AsRawFd;
    let path = data_dir.join("server.lock");
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    // SAFETY: flock on a descriptor this function owns; no memory is involved.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let mut holder = String::new();
        let _ = f.read_to_string(&mut holder);
        anyhow::bail!(
            "storage.data_dir {} is in use by another server (pid {}): one data directory, one server",
            data_dir.display(),
            holder.trim()
        );
    }
    f.set_len(0)?;
    f.rewind()?;
    write!(f, "{}", std::process::id())?;
    Ok(f)
}

/// A running server.
pub struct Server {
    /// The HTTP address it listens on.
    pub http: SocketAddr,
    /// The token.
    pub token: String,
    /// Whether the token was generated at this start.
    pub new_token: bool,
    /// The Foxglove server's address, when it runs.
    pub foxglove: Option<SocketAddr>,
    foxglove_server: Option<foxglove::FoxgloveServer>,
    ros2: Option<ros2::Ros2Face>,
    state: AppState,
    /// Held while the server runs: a second server on the same data directory is refused.
    _lock: std::fs::File,
    shutdown: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
    /// Follows the data directory's `token` file (`phri token rotate`).
    token_follower: tokio::task::JoinHandle<()>,
}

impl Server {
    /// Opens the data directory, the database, the Zenoh session and the HTTP listener.
    pub async fn start(config: ServerConfig) -> anyhow::Result<Self> {
        // First, before anything is created: a Zenoh side open to the network unprotected
        // is refused, whatever else is right.
        let zenoh_config = config.zenoh_config().map_err(anyhow::Error::msg)?;
        let data_dir = config.storage.data_dir.clone();
        std::fs::create_dir_all(&data_dir)
            .map_err(|e| anyhow::anyhow!("storage.data_dir {}: {e}", data_dir.display()))?;
        let lock = lock_data_dir(&data_dir)?;
        let runs_dir = record::runs_dir(&data_dir);
        std::fs::create_dir_all(&runs_dir)?;
        // Leftovers of a crash while a recording was written: never pointed at by a row.
        for entry in std::fs::read_dir(&runs_dir)?.flatten() {
            if entry.path().extension().is_some_and(|e| e == "tmp") {
                let _ = std::fs::remove_file(entry.path());
            }
        }
        let (token, new_token) = resolve_token(&config, &data_dir)?;
        let db = db::Db::open(&data_dir.join("phri.sqlite3")).map_err(|e| {
            anyhow::anyhow!("database {}: {e}", data_dir.join("phri.sqlite3").display())
        })?;
        // A client waits for its router (the server behind zenohd may start first).
        let opening = zenoh::open(zenoh_config).into_future();
        tokio::pin!(opening);
        let session = tokio::select! {
            s = &mut opening => s,
            () = tokio::time::sleep(std::time::Duration::from_secs(1)) => {
                tracing::warn!("waiting for the Zenoh router ({})", config.zenoh.describe());
                opening.await
            }
        }
        .map_err(|e| anyhow::anyhow!("zenoh session: {e}"))?;
        let (ingest_tx, ingest_rx) = tokio::sync::mpsc::channel(ingest::QUEUE);
        let robots = robots::Robots::start(
            session,
            std::time::Duration::from_millis(config.robots.timeout_ms),
            ingest_tx.clone(),
        )
        .await
        .map_err(anyhow::Error::msg)?;
        // The Foxglove server is a viewer beside the product: when its port is taken, the
        // server runs without it and says so.
        let demonstrated = Arc::new(foxglove::DemonstratedPaths::default());
        let tickets = Arc::new(api::Tickets::default());
        let foxglove_server = match config.foxglove.address().map_err(anyhow::Error::msg)? {
            None => None,
            Some(a) => {
                let f = &config.foxglove;
                // A TLS file that cannot be read is the operator's error: no start.
                let tls = match (&f.tls_certificate, &f.tls_private_key) {
                    (Some(c), Some(k)) => Some(
                        tls::acceptor(c, k)
                            .map_err(|e| anyhow::anyhow!("foxglove.tls_certificate: {e}"))?,
                    ),
                    _ => None,
                };
                let policy = gate::Policy {
                    allowed_origins: f.allowed_origins.clone(),
                    require_ticket: !a.ip().is_loopback(),
                    tickets: tickets.clone(),
                };
                match foxglove::FoxgloveServer::start(
                    a,
                    f.rate_hz,
                    robots.clone(),
                    demonstrated.clone(),
                    policy,
                    tls,
                )
                .await
                {
                    Ok(f) => Some(f),
                    Err(e) => {
                        tracing::warn!("{e}; the Foxglove server is off (set foxglove.listen)");
                        None
                    }
                }
            }
        };
        let ros2 = config
            .ros2
            .enabled
            .then(|| ros2::Ros2Face::start(&config.ros2, robots.clone()));
        // A TLS file that cannot be read is the operator's error: no start.
        let tls = match (&config.http.tls_certificate, &config.http.tls_private_key) {
            (Some(c), Some(k)) => Some(
                tls::acceptor(c, k).map_err(|e| anyhow::anyhow!("http.tls_certificate: {e}"))?,
            ),
            _ => None,
        };
        let listener = tokio::net::TcpListener::bind(config.http.listen)
            .await
            .map_err(|e| anyhow::anyhow!("http.listen {}: {e}", config.http.listen))?;
        let http = listener.local_addr()?;
        let state = AppState::new(Inner {
            db,
            robots,
            auto_retrain: AtomicBool::new(config.robots.auto_retrain),
            config,
            token: api::Token::new(token.clone()),
            runs_dir,
            ingest: ingest_tx,
            tickets,
            stream_clients: Default::default(),
            trainings: Default::default(),
            sessions: Default::default(),
            demonstrated,
        });
        // Files a crash left without their rows become runs before anything else is served.
        let s = state.clone();
        for r in tokio::task::spawn_blocking(move || ingest::reconcile(&s)).await?? {
            tracing::warn!("runs directory reconciled: {r:?}");
        }
        tokio::spawn(ingest::run_ingest(state.clone(), ingest_rx));
        let token_follower = follow_token(state.clone(), state.config.storage.data_dir.clone());
        let (shutdown, rx) = tokio::sync::oneshot::channel::<()>();
        let router = app(state.clone());
        let task = match tls {
            None => tokio::spawn(serve(listener, router, rx)),
            Some(acceptor) => {
                use axum::serve::ListenerExt;
                // `tap_io` gives the listener axum's connect info (the peer's address).
                let listener = tls::TlsListener::new(listener, acceptor)?.tap_io(|_| {});
                tokio::spawn(serve(listener, router, rx))
            }
        };
        Ok(Self {
            http,
            token,
            new_token,
            foxglove: foxglove_server.as_ref().map(|f| f.address),
            foxglove_server,
            ros2,
            state,
            _lock: lock,
            shutdown,
            task,
            token_follower,
        })
    }

    /// The shared state.
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Stops accepting requests, finishes those under way and closes the Zenoh session.
    pub async fn stop(self) -> anyhow::Result<()> {
        self.token_follower.abort();
        let _ = self.shutdown.send(());
        self.task.await??;
        if let Some(f) = self.foxglove_server {
            f.stop().await;
        }
        if let Some(r) = self.ros2 {
            r.stop();
        }
        self.state
            .robots
            .session()
            .close()
            .await
            .map_err(|e| anyhow::anyhow!("zenoh close: {e}"))?;
        Ok(())
    }
}
