//! The server process's command line (`phri-server`, and `phri server` of the root tool).

use std::path::PathBuf;

use crate::{Server, ServerConfig};
use clap::Parser;

/// The phri server.
#[derive(Debug, Parser)]
#[command(name = "phri-server", version, about)]
pub struct ServerArgs {
    /// Configuration file (TOML; config/server.toml documents every key).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Overrides http.listen.
    #[arg(long)]
    http: Option<std::net::SocketAddr>,
    /// Overrides storage.data_dir.
    #[arg(long)]
    data_dir: Option<PathBuf>,
    /// Overrides zenoh.listen (one endpoint, e.g. tcp/0.0.0.0:7447).
    #[arg(long)]
    zenoh_listen: Option<String>,
    /// Let the Zenoh side listen or connect off loopback without the secured profile (TLS,
    /// passwords, access control): anyone who reaches it can then command the robots
    /// (`zenoh.insecure`; `phri zenoh init` makes the secured profile instead).
    #[arg(long)]
    insecure_zenoh: bool,
    /// Serve plain HTTP off loopback (`http.insecure`): the token and every answer then cross
    /// the network readable; `http.tls_certificate` serves HTTPS instead.
    #[arg(long)]
    insecure_http: bool,
    /// Overrides foxglove.listen (an address, or "" for off).
    #[arg(long)]
    foxglove: Option<String>,
    /// Check the configuration and the overrides, print what would run, and exit without
    /// opening the database or a socket.
    #[arg(long)]
    check: bool,
    #[command(subcommand)]
    command: Option<ServerCommand>,
}

/// What the server's command line does besides serving.
#[derive(Debug, clap::Subcommand)]
pub enum ServerCommand {
    /// Prints the OpenAPI document (no server is started, nothing is read).
    Openapi {
        /// `json` (the document served at /api/openapi.json) or `markdown` (docs/rest.md).
        #[arg(long, value_enum, default_value = "json")]
        format: OpenapiFormat,
    },
}

/// How `openapi` prints the document.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum OpenapiFormat {
    /// The OpenAPI 3.1 JSON document, pretty-printed.
    Json,
    /// The REST reference in Markdown.
    Markdown,
    /// The document's schemas as TypeScript declarations (the dashboard's REST types).
    Typescript,
}

/// The OpenAPI document in `format`, as `openapi` prints it.
pub fn openapi_text(format: OpenapiFormat) -> String {
    use utoipa::OpenApi;
    let doc = crate::api::ApiDoc::openapi();
    match format {
        OpenapiFormat::Json => doc.to_pretty_json().unwrap_or_default() + "\n",
        OpenapiFormat::Markdown => {
            let value = serde_json::to_value(&doc).unwrap_or_default();
            crate::reference::markdown(&value)
        }
        OpenapiFormat::Typescript => {
            let value = serde_json::to_value(&doc).unwrap_or_default();
            let schemas = value["components"]["schemas"]
                .as_object()
                .cloned()
                .unwrap_or_default();
            contract::schema::typescript_of(
                &schemas,
                "// The REST API's types, generated from the server's OpenAPI document: do not edit.\n\
                 // `cargo run -- server openapi --format typescript > dashboard/src/rest.ts`\n",
            )
        }
    }
}

/// Runs the server until SIGINT or SIGTERM, on a runtime of its own.
pub fn run(args: ServerArgs) -> anyhow::Result<()> {
    if let Some(ServerCommand::Openapi { format }) = args.command {
        print!("{}", openapi_text(format));
        return Ok(());
    }
    init_logging();
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(serve(args))
}

/// Logs to stderr through `tracing`: `RUST_LOG` if set, else the server's own records at
/// `info` (requests that change something, refusals, ingest failures) and nothing of zenoh's.
fn init_logging() {
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("server=info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

async fn serve(args: ServerArgs) -> anyhow::Result<()> {
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            ServerConfig::from_toml(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => ServerConfig::default(),
    };
    if let Some(h) = args.http {
        config.http.listen = h;
    }
    if let Some(d) = args.data_dir {
        config.storage.data_dir = d;
    }
    if let Some(z) = args.zenoh_listen {
        config.zenoh.listen = vec![z];
    }
    if args.insecure_zenoh {
        config.zenoh.insecure = true;
    }
    if args.insecure_http {
        config.http.insecure = true;
    }
    if let Some(f) = args.foxglove {
        config.foxglove.listen = f;
    }
    // The file was checked as it was read; the overrides are checked with it.
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("--http / --zenoh-listen / --foxglove: {e}"))?;
    if args.check {
        config.zenoh_config().map_err(anyhow::Error::msg)?;
        for (key, tls) in [
            (
                "http",
                (&config.http.tls_certificate, &config.http.tls_private_key),
            ),
            (
                "foxglove",
                (
                    &config.foxglove.tls_certificate,
                    &config.foxglove.tls_private_key,
                ),
            ),
        ] {
            if let (Some(c), Some(k)) = tls {
                crate::tls::acceptor(c, k)
                    .map_err(|e| anyhow::anyhow!("{key}.tls_certificate: {e}"))?;
            }
        }
        println!(
            "configuration valid: http on {}, data in {}, Zenoh {} listening on {:?}",
            config.http.listen,
            config.storage.data_dir.display(),
            config.zenoh.mode,
            config.zenoh.listen
        );
        return Ok(());
    }
    let server = Server::start(config).await?;
    if server.new_token {
        eprintln!(
            "phri-server: generated an API token (stored in the data directory; shown once):\n  {}",
            server.token
        );
    }
    eprintln!(
        "phri-server: http://{}/api (docs at /api/docs)",
        server.http
    );
    if let Some(f) = server.foxglove {
        eprintln!("phri-server: Foxglove ws://{f} (layout docs/foxglove-layout.json)");
    }
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
    eprintln!("phri-server: stopping");
    server.stop().await
}
