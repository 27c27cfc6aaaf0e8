//! `/api/health` and `/api/settings`.

use super::prelude::*;

/// `GET /api/health`.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct Health {
    /// "ok".
    pub status: &'static str,
    /// The server's version.
    pub version: &'static str,
    /// Robots whose liveliness token is present.
    pub robots_alive: usize,
}

/// The server answers; the number of live robots.
#[utoipa::path(get, path = "/api/health", tag = "server", responses((status = 200, body = Health)))]
pub(super) async fn health(State(state): State<AppState>) -> Json<Health> {
    Json(Health {
        status: "ok",
        version: env!("CARGO_PKG_VERSION"),
        robots_alive: state.robots.list().iter().filter(|r| r.alive).count(),
    })
}

/// Server-wide settings that can change while it runs.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct Settings {
    /// After a cycle in which the user intervened, train the next model from its executed
    /// trajectory and load it onto the robot for the next cycle.
    pub auto_retrain: bool,
}

/// The settings.
#[utoipa::path(get, path = "/api/settings", tag = "server", responses((status = 200, body = Settings)))]
pub(super) async fn get_settings(State(state): State<AppState>) -> Json<Settings> {
    Json(Settings {
        auto_retrain: state.auto_retrain.load(Ordering::Relaxed),
    })
}

/// Changes the settings.
#[utoipa::path(put, path = "/api/settings", tag = "server", request_body = Settings,
    responses((status = 200, body = Settings), (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn put_settings(
    State(state): State<AppState>,
    JsonBody(s): JsonBody<Settings>,
) -> ApiResult<Json<Settings>> {
    state.auto_retrain.store(s.auto_retrain, Ordering::Relaxed);
    Ok(Json(s))
}
