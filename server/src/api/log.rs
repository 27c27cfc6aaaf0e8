//! Request logging through `tracing` (target `server::api::log`): mutations at `info`,
//! reads at `debug`, refusals at `warn`, server errors at `error`; the method, the path
//! (never the query string, which may hold a token), the status and the time taken.
//! `RUST_LOG` selects what is shown; the default is `server=info`.

use std::time::Instant;

use axum::extract::Request;
use axum::http::Method;
use axum::middleware::Next;
use axum::response::Response;

pub(super) async fn request(req: Request, next: Next) -> Response {
    let method = req.method().clone();
    let path = req.uri().path().to_string();
    let start = Instant::now();
    let response = next.run(req).await;
    let status = response.status().as_u16();
    let ms = start.elapsed().as_secs_f64() * 1e3;
    if response.status().is_server_error() {
        tracing::error!(%method, path, status, ms, "request");
    } else if response.status().is_client_error() {
        tracing::warn!(%method, path, status, ms, "request");
    } else if matches!(method, Method::GET | Method::HEAD | Method::OPTIONS) {
        tracing::debug!(%method, path, status, ms, "request");
    } else {
        tracing::info!(%method, path, status, ms, "request");
    }
    response
}
