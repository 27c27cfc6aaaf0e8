//! The Foxglove gate (server/src/gate.rs) over real sockets: a foreign page is refused, the
//! app and non-browsers pass to the server behind it, off loopback only a ticket opens a
//! connection, and over TLS the same holds for a client that checks the certificate.

mod common;

use std::net::SocketAddr;
use std::sync::Arc;

use server::api::Tickets;
use server::gate::{Gate, Policy, TICKET_PATH};
use server::tls::acceptor as tls_acceptor;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// A stand-in for the SDK's server: answers every handshake with 101 and the path it got.
async fn upstream() -> SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let a = l.local_addr().unwrap();
    tokio::spawn(async move {
        while let Ok((mut s, _)) = l.accept().await {
            tokio::spawn(async move {
                let mut head = Vec::new();
                let mut b = [0u8; 1024];
                while !head.windows(4).any(|w| w == b"\r\n\r\n") {
                    let n = s.read(&mut b).await.unwrap();
                    if n == 0 {
                        return;
                    }
                    head.extend_from_slice(&b[..n]);
                }
                let line = String::from_utf8_lossy(&head)
                    .lines()
                    .next()
                    .unwrap()
                    .to_string();
                let _ = s
                    .write_all(
                        format!("HTTP/1.1 101 Switching Protocols\r\nX-Got: {line}\r\n\r\n")
                            .as_bytes(),
                    )
                    .await;
            });
        }
    });
    a
}

/// The status line and the rest of the answer to a handshake for `target` from `origin`.
async fn handshake<S: AsyncRead + AsyncWrite + Unpin>(
    mut s: S,
    target: &str,
    origin: Option<&str>,
) -> String {
    let origin = origin
        .map(|o| format!("Origin: {o}\r\n"))
        .unwrap_or_default();
    s.write_all(
        format!(
            "GET {target} HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n{origin}\r\n"
        )
        .as_bytes(),
    )
    .await
    .unwrap();
    let mut answer = Vec::new();
    let mut b = [0u8; 1024];
    while !answer.windows(4).any(|w| w == b"\r\n\r\n") {
        match s.read(&mut b).await {
            Ok(0) | Err(_) => break,
            Ok(n) => answer.extend_from_slice(&b[..n]),
        }
    }
    String::from_utf8_lossy(&answer).into_owned()
}

fn policy(require_ticket: bool, tickets: &Arc<Tickets>) -> Policy {
    Policy {
        allowed_origins: vec!["https://app.foxglove.dev".into()],
        require_ticket,
        tickets: tickets.clone(),
    }
}

#[tokio::test]
async fn the_gate_refuses_foreign_pages_and_passes_the_rest_whole() {
    let tickets = Arc::new(Tickets::default());
    let up = upstream().await;
    let gate = Gate::start(
        "127.0.0.1:0".parse().unwrap(),
        up,
        policy(false, &tickets),
        None,
    )
    .await
    .unwrap();
    let connect = || TcpStream::connect(gate.address);
    let a = handshake(connect().await.unwrap(), "/", Some("http://evil.example")).await;
    assert!(a.starts_with("HTTP/1.1 403"), "{a}");
    assert!(a.contains("foxglove.allowed_origins"), "{a}");
    let a = handshake(
        connect().await.unwrap(),
        "/",
        Some("https://app.foxglove.dev"),
    )
    .await;
    assert!(
        a.starts_with("HTTP/1.1 101") && a.contains("X-Got: GET / HTTP/1.1"),
        "{a}"
    );
    let a = handshake(connect().await.unwrap(), "/x", None).await;
    assert!(a.contains("X-Got: GET /x HTTP/1.1"), "{a}");
}

#[tokio::test]
async fn over_tls_only_a_ticket_opens_a_connection() {
    let dir = tempfile::tempdir().unwrap();
    let ca = common::certificates(dir.path());
    let (cert, key) = (dir.path().join("http.pem"), dir.path().join("http-key.pem"));
    let acceptor = tls_acceptor(&cert, &key).unwrap();
    assert!(tls_acceptor(&key, &key).is_err());

    let tickets = Arc::new(Tickets::default());
    let up = upstream().await;
    let gate = Gate::start(
        "127.0.0.1:0".parse().unwrap(),
        up,
        policy(true, &tickets),
        Some(acceptor),
    )
    .await
    .unwrap();
    let connector = common::connector(ca);
    let tls = || async {
        let tcp = TcpStream::connect(gate.address).await.unwrap();
        connector
            .connect("localhost".try_into().unwrap(), tcp)
            .await
            .unwrap()
    };
    let a = handshake(tls().await, "/", None).await;
    assert!(
        a.starts_with("HTTP/1.1 401") && a.contains("/api/tickets"),
        "{a}"
    );
    let t = tickets_issue(&tickets);
    let a = handshake(tls().await, &format!("/?ticket={t}"), None).await;
    assert!(a.starts_with("HTTP/1.1 101"), "{a}");
    let a = handshake(tls().await, &format!("/?ticket={t}"), None).await;
    assert!(
        a.starts_with("HTTP/1.1 401"),
        "a ticket opens one connection: {a}"
    );
    // Plain TCP to the TLS port: no handshake answer.
    let a = handshake(TcpStream::connect(gate.address).await.unwrap(), "/", None).await;
    assert!(!a.contains("101"), "{a}");
}

fn tickets_issue(t: &Tickets) -> String {
    t.issue(TICKET_PATH).unwrap()
}
