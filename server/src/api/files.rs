//! The dashboard's files, embedded in the binary or served from `http.dashboard_dir`.

use super::prelude::*;

/// The dashboard's files: `/` is index.html. They are embedded in the binary
/// ([`crate::dashboard`]) unless `http.dashboard_dir` names a directory to serve instead;
/// no path leaves it.
pub(super) async fn dashboard_file(
    State(state): State<AppState>,
    uri: axum::http::Uri,
) -> ApiResult<Response> {
    let rel = uri.path().trim_start_matches('/');
    let rel = if rel.is_empty() { "index.html" } else { rel };
    let safe = std::path::Path::new(rel)
        .components()
        .all(|c| matches!(c, std::path::Component::Normal(_)));
    if !safe {
        return Err(ApiError::new(StatusCode::NOT_FOUND, "no such file"));
    }
    let ct = [(header::CONTENT_TYPE, dashboard::content_type(rel))];
    let Some(dir) = &state.config.http.dashboard_dir else {
        if let Some(bytes) = dashboard::file(rel) {
            return Ok((ct, bytes).into_response());
        }
        return match dashboard::MISSING {
            Some(why) if rel == "index.html" => Ok((
                StatusCode::SERVICE_UNAVAILABLE,
                Html(dashboard::missing_page(why)),
            )
                .into_response()),
            Some(why) => Err(ApiError::new(
                StatusCode::NOT_FOUND,
                format!("this phri was built without its dashboard: {why}"),
            )),
            None => Err(ApiError::new(StatusCode::NOT_FOUND, "no such file")),
        };
    };
    match tokio::fs::read(dir.join(rel)).await {
        Ok(bytes) => Ok((ct, bytes).into_response()),
        Err(_) if !dir.join("index.html").exists() => Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!(
                "http.dashboard_dir = {} holds no built dashboard (no index.html): run `npm ci && npm run build` in dashboard/",
                dir.display()
            ),
        )),
        Err(_) => Err(ApiError::new(StatusCode::NOT_FOUND, "no such file")),
    }
}
