//! The REST API and the dashboard over TLS (`http.tls_certificate`): a client that checks
//! the certificate against its CA gets the API with HSTS; plain HTTP on the same port gets
//! no HTTP answer; and off loopback the server does not start without TLS unless told.

mod common;

use common::{certificates, connector};
use server::config::ServerConfig;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

const TOKEN: &str = "https-test-token-0123456789";

fn config(dir: &std::path::Path) -> ServerConfig {
    let mut c = ServerConfig::default();
    c.storage.data_dir = dir.join("data");
    c.http.listen = "127.0.0.1:0".parse().unwrap();
    c.http.token = Some(TOKEN.into());
    c.zenoh.mode = server::config::ZenohMode::Peer;
    c.zenoh.listen = vec![];
    c.foxglove.listen = String::new();
    c.ros2.enabled = false;
    c
}

/// One HTTP/1.1 GET over `stream`: the answer's head.
async fn get<S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin>(
    mut s: S,
    path: &str,
) -> String {
    s.write_all(
        format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await
    .unwrap();
    let mut answer = Vec::new();
    let _ = s.read_to_end(&mut answer).await;
    let text = String::from_utf8_lossy(&answer).into_owned();
    text.split("\r\n\r\n").next().unwrap_or("").to_string()
}

#[tokio::test(flavor = "multi_thread")]
async fn over_tls_the_api_answers_with_hsts_and_plain_http_gets_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let ca = certificates(dir.path());
    let mut c = config(dir.path());
    c.http.tls_certificate = Some(dir.path().join("http.pem"));
    c.http.tls_private_key = Some(dir.path().join("http-key.pem"));
    let s = server::Server::start(c).await.unwrap();

    let connector = connector(ca);
    let tcp = TcpStream::connect(s.http).await.unwrap();
    let tls = connector
        .connect("localhost".try_into().unwrap(), tcp)
        .await
        .unwrap();
    let head = get(tls, "/api/health").await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(
        head.to_ascii_lowercase()
            .contains("strict-transport-security: max-age=31536000"),
        "{head}"
    );

    let plain = get(TcpStream::connect(s.http).await.unwrap(), "/api/health").await;
    assert!(
        !plain.starts_with("HTTP/1.1"),
        "plain HTTP answered: {plain}"
    );
    s.stop().await.unwrap();

    // Without TLS: no HSTS (it would pin a browser to a scheme the server does not speak).
    let s = server::Server::start(config(dir.path())).await.unwrap();
    let head = get(TcpStream::connect(s.http).await.unwrap(), "/api/health").await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(
        !head
            .to_ascii_lowercase()
            .contains("strict-transport-security"),
        "{head}"
    );
    s.stop().await.unwrap();
}

#[test]
fn off_loopback_plain_http_is_refused_unless_told() {
    let mut c = ServerConfig::default();
    c.http.listen = "0.0.0.0:8080".parse().unwrap();
    let e = c.validate().unwrap_err().to_string();
    assert!(
        e.contains("http.tls_certificate") && e.contains("--insecure-http"),
        "{e}"
    );
    c.http.insecure = true;
    c.validate().unwrap();
    c.http.insecure = false;
    c.http.tls_certificate = Some("http.pem".into());
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("go together"), "{e}");
    c.http.tls_private_key = Some("http-key.pem".into());
    c.validate().unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_rotated_token_is_taken_and_the_old_one_refused_without_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let s = server::Server::start(config(dir.path())).await.unwrap();
    let call = |token: String| async move {
        let mut tcp = TcpStream::connect(s.http).await.unwrap();
        let body = r#"{"auto_retrain": false}"#;
        tcp.write_all(
            format!(
                "PUT /api/settings HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer {token}\r\n\
                 Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            )
            .as_bytes(),
        )
        .await
        .unwrap();
        let mut a = Vec::new();
        let _ = tcp.read_to_end(&mut a).await;
        String::from_utf8_lossy(&a)
            .lines()
            .next()
            .unwrap_or("")
            .to_string()
    };
    assert!(
        call(TOKEN.into()).await.contains(" 200 "),
        "the first token works"
    );
    // Each new content of the token file is decided on: wait for that, not for a time.
    let mut decided = s.state().token.decisions();
    let new = server::rotate_token(&dir.path().join("data")).unwrap();
    assert_ne!(new, TOKEN);
    decided.changed().await.unwrap();
    assert!(
        call(new.clone()).await.contains(" 200 "),
        "the new token is taken"
    );
    assert!(
        call(TOKEN.into()).await.contains(" 401 "),
        "the old token is refused"
    );
    // A file that is not a token (too short) is decided on, and not taken.
    std::fs::write(dir.path().join("data/token"), "short").unwrap();
    decided.changed().await.unwrap();
    assert!(call(new.clone()).await.contains(" 200 "));
    assert!(server::rotate_token(&dir.path().join("nowhere")).is_err());
    s.stop().await.unwrap();
}
