//! `/api/robots/{id}/stream`: a WebSocket of the robot's state, health and events.

use super::prelude::*;

/// Query of the stream.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct StreamQuery {
    /// Rate of state messages, Hz (1-1000). Default `http.stream_hz` (100).
    pub hz: Option<u32>,
    /// The bearer token, for browsers (a WebSocket cannot set a header).
    // Declared for the OpenAPI document; the authentication layer reads it.
    #[expect(dead_code, reason = "read by the authentication layer, not here")]
    pub access_token: Option<String>,
}

/// A WebSocket of the robot's state, decimated to `hz` with the latest values
/// (`{"type":"state","data":{...}}`), its health (`"type":"health"`) and its events and the
/// server's (`"type":"event"`) as they happen.
#[utoipa::path(get, path = "/api/robots/{id}/stream", tag = "robots",
    params(("id" = String, Path, description = "robot id"), StreamQuery),
    responses((status = 101, description = "switching to the WebSocket protocol"),
        (status = "4XX", body = Problem, content_type = "application/problem+json")))]
pub(super) async fn stream(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
    q: Result<Query<StreamQuery>, QueryRejection>,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> ApiResult<Response> {
    let q = query(q)?;
    let hz = q.hz.unwrap_or(state.config.http.stream_hz);
    if !(1..=1000).contains(&hz) {
        return Err(ApiError::invalid(format!("hz = {hz} is outside [1, 1000]")).at("hz"));
    }
    let ws = ws.map_err(|e| ApiError::bad_request(format!("not a WebSocket upgrade: {e}")))?;
    Ok(ws.on_upgrade(move |socket| stream_to(socket, state, id, hz)))
}

pub(super) async fn stream_to(mut socket: WebSocket, state: AppState, robot: RobotId, hz: u32) {
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / f64::from(hz)));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut events = state.robots.subscribe_events();
    let (mut last_state, mut last_health): (Option<Arc<str>>, Option<Arc<str>>) = (None, None);
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let (st, h) = state.robots.latest(&robot).unwrap_or((None, None));
                for (kind, now, last) in [("state", st, &mut last_state), ("health", h, &mut last_health)] {
                    if let Some(now) = now
                        && last.as_ref().is_none_or(|l| !Arc::ptr_eq(l, &now))
                    {
                        let msg = format!("{{\"type\":\"{kind}\",\"data\":{now}}}");
                        *last = Some(now);
                        if socket.send(Message::Text(msg.into())).await.is_err() {
                            return;
                        }
                    }
                }
            }
            e = events.recv() => match e {
                Ok(e) if e.robot == robot => {
                    let msg = format!("{{\"type\":\"event\",\"data\":{}}}", e.json);
                    if socket.send(Message::Text(msg.into())).await.is_err() {
                        return;
                    }
                }
                Ok(_) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                Err(_) => return,
            },
            m = socket.recv() => match m {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                _ => {}
            },
        }
    }
}
