//! The Foxglove server's front door. The Foxglove SDK's WebSocket server checks neither the
//! page a browser connection comes from nor who connects, so it listens on an ephemeral
//! loopback port, and this gate listens on `foxglove.listen`: it reads each connection's
//! handshake (over TLS when configured), refuses it with an HTTP status and a one-line reason
//! unless its `Origin` (when it has one) is allowed and, when required, its `?ticket=` is a
//! valid single-use ticket for [`TICKET_PATH`], and otherwise hands the connection, handshake
//! included, to the SDK's server byte for byte.
//!
//! A client that sends no `Origin` is not a browser page (the Foxglove desktop app, a script):
//! only web pages are held to the allowed origins, which is what keeps a page the operator
//! happens to open from reading every robot's state.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinHandle;
use tokio_rustls::TlsAcceptor;

use crate::api::Tickets;

/// The path a Foxglove ticket is issued for (`POST /api/tickets {"path": "/foxglove"}`).
pub const TICKET_PATH: &str = "/foxglove";

/// The longest handshake read, bytes: a browser's is under 2 KiB.
const MAX_HEAD: usize = 16 * 1024;

/// How long a connection may take to send its handshake (a TLS one included).
const HEAD_TIMEOUT: Duration = Duration::from_secs(10);

/// Who may connect.
pub struct Policy {
    /// The origins a browser page may connect from (`https://app.foxglove.dev`).
    pub allowed_origins: Vec<String>,
    /// Whether a ticket is required (off loopback).
    pub require_ticket: bool,
    /// Where tickets are redeemed.
    pub tickets: Arc<Tickets>,
}

/// Why a handshake is refused: the status and the reason sent back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// The HTTP status.
    pub status: u16,
    /// One line: what is wrong and what to do.
    pub reason: String,
}

impl Refusal {
    fn new(status: u16, reason: impl Into<String>) -> Self {
        Self {
            status,
            reason: reason.into(),
        }
    }

    fn response(&self) -> Vec<u8> {
        let title = match self.status {
            400 => "Bad Request",
            401 => "Unauthorized",
            403 => "Forbidden",
            _ => "Error",
        };
        format!(
            "HTTP/1.1 {} {title}\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: {}\r\n\
             Connection: close\r\n\r\n{}\n",
            self.status,
            self.reason.len() + 1,
            self.reason
        )
        .into_bytes()
    }
}

impl Policy {
    /// Whether the handshake `head` (the request line and headers, up to the blank line) may
    /// pass. The ticket, when one is given, is used up either way.
    pub fn admit(&self, head: &[u8]) -> Result<(), Refusal> {
        let mut headers = [httparse::EMPTY_HEADER; 64];
        let mut req = httparse::Request::new(&mut headers);
        match req.parse(head) {
            Ok(httparse::Status::Complete(_)) => {}
            _ => return Err(Refusal::new(400, "not an HTTP request")),
        }
        if req.method != Some("GET") {
            return Err(Refusal::new(400, "a WebSocket handshake is a GET"));
        }
        let origin = req
            .headers
            .iter()
            .find(|h| h.name.eq_ignore_ascii_case("origin"))
            .map(|h| String::from_utf8_lossy(h.value).into_owned());
        if let Some(origin) = origin
            && !self.allowed_origins.contains(&origin)
        {
            return Err(Refusal::new(
                403,
                format!(
                    "Origin {origin} is not in foxglove.allowed_origins ({})",
                    self.allowed_origins.join(", ")
                ),
            ));
        }
        if self.require_ticket {
            let target = req.path.unwrap_or("");
            let ticket = target
                .split_once('?')
                .map(|(_, q)| q)
                .unwrap_or("")
                .split('&')
                .find_map(|kv| kv.strip_prefix("ticket="));
            let Some(ticket) = ticket else {
                return Err(Refusal::new(
                    401,
                    format!(
                        "a ticket is required off loopback: POST /api/tickets {{\"path\": \"{TICKET_PATH}\"}} \
                         with the bearer token, then connect to wss://HOST:PORT/?ticket=<ticket>"
                    ),
                ));
            };
            if !self.tickets.redeem(ticket, TICKET_PATH) {
                return Err(Refusal::new(
                    401,
                    "the ticket is unknown, used or expired (each opens one connection within 30 s)",
                ));
            }
        }
        Ok(())
    }
}

/// The gate's task.
pub struct Gate {
    /// The address it listens on.
    pub address: SocketAddr,
    task: JoinHandle<()>,
}

impl Gate {
    /// Listens on `address` and passes what `policy` admits to `upstream`, over TLS when
    /// `tls` is given.
    pub async fn start(
        address: SocketAddr,
        upstream: SocketAddr,
        policy: Policy,
        tls: Option<TlsAcceptor>,
    ) -> std::io::Result<Self> {
        let listener = TcpListener::bind(address).await?;
        let address = listener.local_addr()?;
        let policy = Arc::new(policy);
        let task = tokio::spawn(async move {
            loop {
                let Ok((socket, peer)) = listener.accept().await else {
                    continue;
                };
                let (policy, tls) = (policy.clone(), tls.clone());
                tokio::spawn(async move {
                    let result = match tls {
                        Some(tls) => {
                            match tokio::time::timeout(HEAD_TIMEOUT, tls.accept(socket)).await {
                                Ok(Ok(stream)) => pass(stream, upstream, &policy).await,
                                Ok(Err(e)) => Err(e),
                                Err(_) => Err(std::io::ErrorKind::TimedOut.into()),
                            }
                        }
                        None => pass(socket, upstream, &policy).await,
                    };
                    if let Err(e) = result {
                        tracing::debug!("foxglove connection from {peer}: {e}");
                    }
                });
            }
        });
        Ok(Self { address, task })
    }

    /// Stops accepting (connections already passed run on until they close).
    pub fn stop(&self) {
        self.task.abort();
    }
}

impl Drop for Gate {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Reads the handshake, answers a refusal or splices the connection to `upstream`.
async fn pass<S: AsyncRead + AsyncWrite + Unpin>(
    mut client: S,
    upstream: SocketAddr,
    policy: &Policy,
) -> std::io::Result<()> {
    let mut head = Vec::with_capacity(2048);
    let read = tokio::time::timeout(HEAD_TIMEOUT, async {
        let mut buf = [0u8; 2048];
        loop {
            if head.windows(4).any(|w| w == b"\r\n\r\n") {
                return Ok(());
            }
            if head.len() >= MAX_HEAD {
                return Err(std::io::Error::other("handshake too long"));
            }
            let n = client.read(&mut buf).await?;
            if n == 0 {
                return Err(std::io::ErrorKind::UnexpectedEof.into());
            }
            head.extend_from_slice(&buf[..n]);
        }
    })
    .await;
    match read {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(e),
        Err(_) => return Err(std::io::ErrorKind::TimedOut.into()),
    }
    if let Err(refusal) = policy.admit(&head) {
        client.write_all(&refusal.response()).await?;
        client.shutdown().await?;
        return Ok(());
    }
    let mut server = TcpStream::connect(upstream).await?;
    server.set_nodelay(true)?;
    // The handshake, and whatever the client sent after it, as read.
    server.write_all(&head).await?;
    tokio::io::copy_bidirectional(&mut client, &mut server).await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(require_ticket: bool) -> Policy {
        Policy {
            allowed_origins: vec!["https://app.foxglove.dev".into()],
            require_ticket,
            tickets: Arc::new(Tickets::default()),
        }
    }

    fn head(target: &str, origin: Option<&str>) -> Vec<u8> {
        let mut h = format!(
            "GET {target} HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n"
        );
        if let Some(o) = origin {
            h.push_str(&format!("Origin: {o}\r\n"));
        }
        h.push_str("\r\n");
        h.into_bytes()
    }

    #[test]
    fn a_foreign_page_is_refused_and_the_app_and_non_browsers_pass() {
        let p = policy(false);
        let refused = p
            .admit(&head("/", Some("http://evil.example")))
            .unwrap_err();
        assert_eq!(refused.status, 403);
        assert!(
            refused.reason.contains("http://evil.example"),
            "{}",
            refused.reason
        );
        assert!(refused.reason.contains("foxglove.allowed_origins"));
        assert_eq!(
            p.admit(&head("/", Some("https://app.foxglove.dev"))),
            Ok(())
        );
        assert_eq!(p.admit(&head("/", None)), Ok(()));
        // A near miss is a miss.
        assert!(
            p.admit(&head("/", Some("https://app.foxglove.dev.evil.example")))
                .is_err()
        );
        assert_eq!(p.admit(b"POST / HTTP/1.1\r\n\r\n").unwrap_err().status, 400);
        assert_eq!(
            p.admit(b"\x16\x03\x01 not http\r\n\r\n")
                .unwrap_err()
                .status,
            400
        );
    }

    #[test]
    fn off_loopback_a_ticket_opens_one_connection() {
        let p = policy(true);
        let missing = p.admit(&head("/", None)).unwrap_err();
        assert_eq!(missing.status, 401);
        assert!(
            missing.reason.contains("/api/tickets"),
            "{}",
            missing.reason
        );
        let t = p.tickets.issue(TICKET_PATH).unwrap();
        assert_eq!(p.admit(&head(&format!("/?ticket={t}"), None)), Ok(()));
        assert_eq!(
            p.admit(&head(&format!("/?ticket={t}"), None))
                .unwrap_err()
                .status,
            401,
            "used up"
        );
        // A ticket for another path does not open it.
        let other = p.tickets.issue("/api/runs/1/trace").unwrap();
        assert_eq!(
            p.admit(&head(&format!("/?x=1&ticket={other}"), None))
                .unwrap_err()
                .status,
            401
        );
        // The origin is checked first.
        let t = p.tickets.issue(TICKET_PATH).unwrap();
        assert_eq!(
            p.admit(&head(&format!("/?ticket={t}"), Some("http://evil.example")))
                .unwrap_err()
                .status,
            403
        );
    }
}
