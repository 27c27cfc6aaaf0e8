//! Who may ask what: the bearer token on mutating requests and on reads off loopback,
//! single-use tickets for what a browser opens by URL (the stream, downloads), the `Host`
//! and `Origin` checks, and the headers that keep the pages out of frames.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Instant;

use super::prelude::*;

pub(super) fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// How long a ticket stays valid.
pub(super) const TICKET_LIFETIME: Duration = Duration::from_secs(30);
/// The API's bearer token, which can change while the server runs: a new one in the data
/// directory's `token` file (`phri token rotate`) is taken within [`TOKEN_POLL`], and from
/// then on the old one is refused.
pub struct Token {
    value: std::sync::RwLock<String>,
    /// How many new contents of the token file were decided on (taken or refused): what a
    /// test waits for instead of a time.
    decisions: tokio::sync::watch::Sender<u64>,
}

/// How often the server looks at the data directory's `token` file.
pub const TOKEN_POLL: std::time::Duration = std::time::Duration::from_millis(500);

impl Token {
    /// The token `t`.
    pub fn new(t: impl Into<String>) -> Self {
        Self {
            value: std::sync::RwLock::new(t.into()),
            decisions: tokio::sync::watch::Sender::new(0),
        }
    }

    /// Whether `candidate` is the token, in constant time.
    pub fn matches(&self, candidate: &str) -> bool {
        let t = self.value.read().unwrap_or_else(|e| e.into_inner());
        constant_time_eq(candidate.as_bytes(), t.as_bytes())
    }

    /// Takes `content` of the token file if it is a token (16 characters or more); either
    /// way the decision is counted ([`Token::decisions`]). Whether it was taken.
    pub fn offer(&self, content: &str) -> bool {
        let taken = content.len() >= 16;
        if taken {
            *self.value.write().unwrap_or_else(|e| e.into_inner()) = content.to_string();
        }
        self.decisions.send_modify(|n| *n += 1);
        taken
    }

    /// Counts the token file's contents decided on so far.
    pub fn decisions(&self) -> tokio::sync::watch::Receiver<u64> {
        self.decisions.subscribe()
    }
}

impl From<&str> for Token {
    fn from(t: &str) -> Self {
        Self::new(t)
    }
}

/// The dashboard's session cookie.
pub const SESSION_COOKIE: &str = "phri_session";

/// Sessions open at once; the oldest goes first.
const MAX_SESSIONS: usize = 1024;

/// The browser sessions (`POST /api/session`): a random id in an HttpOnly, SameSite=Strict
/// cookie (Secure over TLS) that stands for the token until `http.session_s` after its
/// start, so the page keeps no token. Kept in memory: a restart signs every browser out.
#[derive(Default)]
pub struct Sessions(Mutex<HashMap<String, Instant>>);

/// What a session cookie is worth now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionState {
    /// Valid: it stands for the token.
    Valid,
    /// It was one, and has expired.
    Expired,
    /// Never one of ours (or forgotten after a restart).
    Unknown,
}

impl Sessions {
    /// A new session valid for `lifetime`.
    pub fn open(&self, lifetime: Duration) -> std::io::Result<String> {
        let mut bytes = [0u8; 32];
        std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom")?, &mut bytes)?;
        let id: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let now = Instant::now();
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        map.retain(|_, until| *until > now);
        if map.len() >= MAX_SESSIONS
            && let Some(oldest) = map.iter().min_by_key(|(_, u)| **u).map(|(k, _)| k.clone())
        {
            map.remove(&oldest);
        }
        map.insert(id.clone(), now + lifetime);
        Ok(id)
    }

    /// What `id` is worth now; an expired one is forgotten once said.
    pub fn check(&self, id: &str) -> SessionState {
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        match map.get(id) {
            Some(until) if *until > Instant::now() => SessionState::Valid,
            Some(_) => {
                map.remove(id);
                SessionState::Expired
            }
            None => SessionState::Unknown,
        }
    }

    /// Ends `id`.
    pub fn close(&self, id: &str) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).remove(id);
    }
}

/// The value of the session cookie in `headers`, if any.
fn session_cookie(headers: &header::HeaderMap) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|kv| {
            kv.trim()
                .strip_prefix(SESSION_COOKIE)?
                .strip_prefix('=')
                .map(str::to_string)
        })
}

/// A session.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct Session {
    /// Seconds it stays valid (`http.session_s`).
    pub expires_in_s: u64,
}

/// A browser session: answers a cookie (`phri_session`, HttpOnly, SameSite=Strict, Secure
/// over TLS) that stands for the token for `http.session_s`, so the page keeps no token. Needs
/// the token (or a session, which this renews into a new one).
#[utoipa::path(post, path = "/api/session", tag = "server",
    responses((status = 201, body = Session),
        (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn create_session(
    State(state): State<AppState>,
    req: Request,
) -> ApiResult<Response> {
    if let Some(old) = session_cookie(req.headers()) {
        state.sessions.close(&old);
    }
    let lifetime = Duration::from_secs(state.config.http.session_s);
    let id = state
        .sessions
        .open(lifetime)
        .map_err(|e| ApiError::internal(format!("/dev/urandom: {e}")))?;
    let secure = if state.config.http.tls_certificate.is_some() {
        "; Secure"
    } else {
        ""
    };
    let cookie = format!(
        "{SESSION_COOKIE}={id}; Path=/; HttpOnly; SameSite=Strict; Max-Age={}{secure}",
        lifetime.as_secs()
    );
    let mut r = created(Session {
        expires_in_s: lifetime.as_secs(),
    });
    r.headers_mut().insert(
        header::SET_COOKIE,
        header::HeaderValue::from_str(&cookie)
            .map_err(|e| ApiError::internal(format!("the session cookie: {e}")))?,
    );
    Ok(r)
}

/// Whether this request carries a valid session (200) or not (401): what the page asks when it
/// loads, since it cannot read its HttpOnly cookie.
#[utoipa::path(get, path = "/api/session", tag = "server",
    responses((status = 200, body = Session),
        (status = "4XX", body = Problem, content_type = "application/problem+json")))]
pub(super) async fn get_session(
    State(state): State<AppState>,
    req: Request,
) -> ApiResult<Json<Session>> {
    match session_cookie(req.headers()).map(|id| state.sessions.check(&id)) {
        Some(SessionState::Valid) => Ok(Json(Session {
            expires_in_s: state.config.http.session_s,
        })),
        Some(SessionState::Expired) => Err(ApiError::new(
            StatusCode::UNAUTHORIZED,
            "the session expired: sign in again with the token",
        )
        .at("Cookie")),
        _ => Err(ApiError::new(StatusCode::UNAUTHORIZED, "no session").at("Cookie")),
    }
}

/// Ends this request's session and clears its cookie.
#[utoipa::path(delete, path = "/api/session", tag = "server",
    responses((status = 204, description = "signed out")))]
pub(super) async fn delete_session(State(state): State<AppState>, req: Request) -> Response {
    if let Some(id) = session_cookie(req.headers()) {
        state.sessions.close(&id);
    }
    let mut r = StatusCode::NO_CONTENT.into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        header::HeaderValue::from_static(
            "phri_session=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0",
        ),
    );
    r
}

/// Tickets outstanding at once; the oldest goes first.
const MAX_TICKETS: usize = 1024;

/// Single-use tickets, each for one path, valid 30 s: what a browser puts in
/// a URL it cannot add a header to (a WebSocket, a download link) instead of the token.
#[derive(Default)]
pub struct Tickets(Mutex<HashMap<String, (String, Instant)>>);

impl Tickets {
    /// A new ticket for `path`.
    pub fn issue(&self, path: &str) -> std::io::Result<String> {
        let mut bytes = [0u8; 16];
        std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom")?, &mut bytes)?;
        let ticket: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let now = Instant::now();
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        map.retain(|_, (_, at)| now.duration_since(*at) < TICKET_LIFETIME);
        if map.len() >= MAX_TICKETS
            && let Some(oldest) = map
                .iter()
                .min_by_key(|(_, (_, at))| *at)
                .map(|(k, _)| k.clone())
        {
            map.remove(&oldest);
        }
        map.insert(ticket.clone(), (path.to_string(), now));
        Ok(ticket)
    }

    /// Whether `ticket` is valid for `path`; it is used up either way.
    pub fn redeem(&self, ticket: &str, path: &str) -> bool {
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        match map.remove(ticket) {
            Some((p, at)) => p == path && at.elapsed() < TICKET_LIFETIME,
            None => false,
        }
    }
}

/// `POST /api/tickets`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct TicketRequest {
    /// The path the ticket opens, e.g. `/api/robots/lwr/stream` or `/api/runs/3/trace`.
    pub path: String,
}

/// A ticket.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct Ticket {
    /// Put it in the URL as `?ticket=`; it opens `path` once.
    pub ticket: String,
    /// The path it opens.
    pub path: String,
    /// Seconds it stays valid.
    pub expires_in_s: u64,
}

/// A single-use ticket for one GET of `path` within 30 s, for what a browser opens by URL
/// (the stream's WebSocket, a download): the token never goes into a URL.
#[utoipa::path(post, path = "/api/tickets", tag = "server", request_body = TicketRequest,
    responses((status = 201, body = Ticket),
        (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn create_ticket(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<TicketRequest>,
) -> ApiResult<Response> {
    let foxglove = req.path == crate::gate::TICKET_PATH;
    if !(req.path.starts_with("/api/") || foxglove)
        || req.path.contains(['?', '#'])
        || req.path.len() > 512
    {
        return Err(ApiError::invalid(format!(
            "path {:?}: expected a path under /api/, without a query, or {} (the Foxglove server)",
            req.path,
            crate::gate::TICKET_PATH
        ))
        .at("path"));
    }
    let ticket = state
        .tickets
        .issue(&req.path)
        .map_err(|e| ApiError::internal(format!("/dev/urandom: {e}")))?;
    Ok(created(Ticket {
        ticket,
        path: req.path,
        expires_in_s: TICKET_LIFETIME.as_secs(),
    }))
}

/// Mutating requests need the bearer token; reads need it too unless they come from
/// loopback and `http.open_reads_on_loopback` is on, or carry a ticket for their path.
pub(super) async fn auth(
    State(state): State<AppState>,
    peer: Result<ConnectInfo<SocketAddr>, axum::extract::rejection::ExtensionRejection>,
    req: Request,
    next: Next,
) -> Response {
    let read = matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    let loopback = peer.is_ok_and(|c| c.0.ip().is_loopback());
    // Owned before any await: a borrow of the request (its body is not Sync) may not live
    // across one.
    let (access_token, ticket) = {
        let query = req.uri().query().unwrap_or("");
        let param = |name: &str| -> Option<String> {
            query
                .split('&')
                .find_map(|kv| kv.strip_prefix(name)?.strip_prefix('=').map(str::to_string))
        };
        (param("access_token"), param("ticket"))
    };
    if access_token.is_some() {
        return ApiError::bad_request(
            "the token does not go into a URL: send `Authorization: Bearer <token>`, or ask \
             POST /api/tickets for a single-use ticket and pass `?ticket=`",
        )
        .at("access_token")
        .into_response();
    }
    let path = req.uri().path().to_string();
    // The dashboard's own files hold no data; the page asks for the token itself.
    let public = path == "/api/health"
        || path == "/api/openapi.json"
        || path.starts_with("/api/docs")
        || !path.starts_with("/api");
    if public || (read && loopback && state.config.http.open_reads_on_loopback) {
        return next.run(req).await;
    }
    // A ticket stands for the token on reads only; anything else needs the header.
    if read && let Some(ticket) = ticket {
        return if state.tickets.redeem(&ticket, &path) {
            next.run(req).await
        } else {
            ApiError::new(
                StatusCode::UNAUTHORIZED,
                "the ticket is not valid for this request (used, expired, or for another path)",
            )
            .at("ticket")
            .into_response()
        };
    }
    let header_token = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::to_string);
    // A browser's session stands for the token (the page keeps none); signing out and asking
    // about one's own session need no more than the cookie, whatever it is worth.
    if header_token.is_none()
        && let Some(id) = session_cookie(req.headers())
    {
        if path == "/api/session" && *req.method() != Method::POST {
            return next.run(req).await;
        }
        return match state.sessions.check(&id) {
            SessionState::Valid => next.run(req).await,
            SessionState::Expired => ApiError::new(
                StatusCode::UNAUTHORIZED,
                "the session expired: sign in again with the token",
            )
            .at("Cookie")
            .into_response(),
            SessionState::Unknown => ApiError::new(
                StatusCode::UNAUTHORIZED,
                "the session is not valid (the server restarted, or it was ended): sign in again",
            )
            .at("Cookie")
            .into_response(),
        };
    }
    if header_token.is_none() && path == "/api/session" && *req.method() != Method::POST {
        return next.run(req).await;
    }
    match header_token {
        Some(t) if state.token.matches(&t) => next.run(req).await,
        Some(_) => ApiError::new(StatusCode::UNAUTHORIZED, "the bearer token is not valid")
            .at("Authorization")
            .into_response(),
        None => {
            let mut r = ApiError::new(
                StatusCode::UNAUTHORIZED,
                "this request needs `Authorization: Bearer <token>` (the token is in the server's data directory)",
            )
            .at("Authorization")
            .into_response();
            r.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                header::HeaderValue::from_static("Bearer"),
            );
            r
        }
    }
}

/// The host part of a `Host` value (`name:port`, `[v6]:port`, `name`).
fn host_name(host: &str) -> &str {
    if let Some(rest) = host.strip_prefix('[') {
        return rest.split(']').next().unwrap_or("");
    }
    match host.rsplit_once(':') {
        Some((h, port)) if port.bytes().all(|b| b.is_ascii_digit()) => h,
        _ => host,
    }
}

/// Whether a request naming `host` is for this server: an IP address (no DNS name to
/// rebind), `localhost`, or a name of `http.allowed_hosts`.
fn host_allowed(host: &str, allowed: &[String]) -> bool {
    let name = host_name(host);
    name.parse::<std::net::IpAddr>().is_ok()
        || name.eq_ignore_ascii_case("localhost")
        || allowed
            .iter()
            .any(|a| a.eq_ignore_ascii_case(host) || a.eq_ignore_ascii_case(name))
}

/// Refuses a request for another host (DNS rebinding), and a WebSocket or mutating request
/// a page of another origin sends (cross-site requests): `Origin`, when a browser sends
/// one, must be this server's own (`scheme://` + `Host`) or one of `http.allowed_origins`.
pub(super) async fn guard(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .map(str::to_string)
        .or_else(|| req.uri().authority().map(|a| a.to_string()));
    if let Some(h) = &host
        && !host_allowed(h, &state.config.http.allowed_hosts)
    {
        return ApiError::new(
            StatusCode::FORBIDDEN,
            format!(
                "Host {h:?} is not a name this server answers to: add it to http.allowed_hosts \
                 (IP addresses and localhost always work)"
            ),
        )
        .at("Host")
        .into_response();
    }
    let mutating = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    let upgrade = req
        .headers()
        .get(header::UPGRADE)
        .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"websocket"));
    if (mutating || upgrade)
        && let Some(origin) = req.headers().get(header::ORIGIN)
    {
        let origin = origin.to_str().unwrap_or("");
        let own = host.as_deref().is_some_and(|h| {
            origin.eq_ignore_ascii_case(&format!("http://{h}"))
                || origin.eq_ignore_ascii_case(&format!("https://{h}"))
        });
        let listed = state
            .config
            .http
            .allowed_origins
            .iter()
            .any(|o| o.eq_ignore_ascii_case(origin));
        if !(own || listed) {
            return ApiError::new(
                StatusCode::FORBIDDEN,
                format!(
                    "Origin {origin:?} may not {}: a page of another site cannot command the \
                     robot (http.allowed_origins lists other dashboards)",
                    if upgrade {
                        "open the stream"
                    } else {
                        "send this request"
                    }
                ),
            )
            .at("Origin")
            .into_response();
        }
    }
    next.run(req).await
}

/// The Content-Security-Policy of every answer: scripts, styles, images and connections from
/// this server only (no inline script), and no page of it in a frame.
pub(super) const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self' \
    'unsafe-inline'; img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; \
    base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// Adds the security headers to every answer; over TLS, HSTS too (a year: a browser that
/// saw the server once never talks plain HTTP to it again).
pub(super) async fn security_headers(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    let mut r = next.run(req).await;
    let h = r.headers_mut();
    if state.config.http.tls_certificate.is_some() {
        h.insert(
            header::STRICT_TRANSPORT_SECURITY,
            header::HeaderValue::from_static("max-age=31536000"),
        );
    }
    for (name, value) in [
        ("content-security-policy", CSP),
        ("x-frame-options", "DENY"),
        ("x-content-type-options", "nosniff"),
        ("referrer-policy", "no-referrer"),
        ("cross-origin-opener-policy", "same-origin"),
    ] {
        h.insert(name, header::HeaderValue::from_static(value));
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_are_addresses_localhost_or_listed() {
        let listed = vec!["robot-server.lab:8080".to_string()];
        for h in [
            "127.0.0.1:8080",
            "[::1]:8080",
            "192.168.0.5",
            "localhost:8080",
            "LOCALHOST",
            "robot-server.lab:8080",
        ] {
            assert!(host_allowed(h, &listed), "{h}");
        }
        for h in [
            "evil.example:8080",
            "localhost.evil.example",
            "127.0.0.1.nip.io:8080",
            "",
        ] {
            assert!(!host_allowed(h, &listed), "{h}");
        }
    }

    #[test]
    fn a_ticket_opens_its_path_once() {
        let t = Tickets::default();
        let a = t.issue("/api/runs/1/trace").unwrap();
        assert!(!t.redeem(&a, "/api/runs/2/trace"), "another path");
        assert!(
            !t.redeem(&a, "/api/runs/1/trace"),
            "used up by the failed attempt"
        );
        let b = t.issue("/api/runs/1/trace").unwrap();
        assert!(t.redeem(&b, "/api/runs/1/trace"));
        assert!(!t.redeem(&b, "/api/runs/1/trace"), "single use");
        assert_ne!(a, b);
    }
}
