//! Authentication: the bearer token on mutating requests, and on reads off loopback.

use super::prelude::*;

pub(super) fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Mutating requests need the bearer token; reads need it too unless they come from
/// loopback and `http.open_reads_on_loopback` is on. A browser's WebSocket cannot set a
/// header, so `?access_token=` is accepted as well.
pub(super) async fn auth(
    State(state): State<AppState>,
    peer: Result<ConnectInfo<SocketAddr>, axum::extract::rejection::ExtensionRejection>,
    req: Request,
    next: Next,
) -> Response {
    let read = matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    let loopback = peer.is_ok_and(|c| c.0.ip().is_loopback());
    let path = req.uri().path();
    // The dashboard's own files hold no data; the page asks for the token itself.
    let public = path == "/api/health"
        || path == "/api/openapi.json"
        || path == "/api/docs"
        || !path.starts_with("/api");
    if public || (read && loopback && state.config.http.open_reads_on_loopback) {
        return next.run(req).await;
    }
    let header_token = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::to_string);
    let query_token = req.uri().query().and_then(|q| {
        q.split('&')
            .find_map(|kv| kv.strip_prefix("access_token=").map(str::to_string))
    });
    match header_token.or(query_token) {
        Some(t) if constant_time_eq(t.as_bytes(), state.token.as_bytes()) => next.run(req).await,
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
