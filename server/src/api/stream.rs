//! `/api/robots/{id}/stream`: a WebSocket of the robot's state, health and events.

use super::prelude::*;
use contract::{StreamKind, StreamMessage};

/// Query of the stream.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct StreamQuery {
    /// Rate of state messages, Hz (1 to `limits.stream_hz`, 250). Default `http.stream_hz`
    /// (100).
    pub hz: Option<u32>,
    /// A ticket of `POST /api/tickets` for this path, for browsers (a WebSocket cannot set a
    /// header, and the token never goes into a URL).
    // Declared for the OpenAPI document; the authentication layer reads it.
    #[expect(dead_code, reason = "read by the authentication layer, not here")]
    pub ticket: Option<String>,
}

/// One stream client counted in `stream_clients` while it lives.
struct Client(AppState);

impl Client {
    fn admit(state: &AppState) -> ApiResult<Self> {
        let max = state.config.limits.stream_clients;
        let admitted = state
            .stream_clients
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < max).then_some(n + 1)
            })
            .is_ok();
        if admitted {
            Ok(Client(state.clone()))
        } else {
            Err(ApiError::limited(
                StatusCode::SERVICE_UNAVAILABLE,
                "limits.stream_clients",
                format!(
                    "{max} stream clients are connected, the most limits.stream_clients allows"
                ),
            ))
        }
    }
}

impl Drop for Client {
    fn drop(&mut self) {
        self.0.stream_clients.fetch_sub(1, Ordering::AcqRel);
    }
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
    let max = state.config.limits.stream_hz;
    if hz == 0 {
        return Err(ApiError::invalid("hz = 0: expected at least 1").at("hz"));
    }
    if hz > max {
        return Err(ApiError::limited(
            StatusCode::UNPROCESSABLE_ENTITY,
            "limits.stream_hz",
            format!("hz = {hz} is above limits.stream_hz = {max}"),
        )
        .at("hz"));
    }
    let ws = ws.map_err(|e| ApiError::bad_request(format!("not a WebSocket upgrade: {e}")))?;
    let client = Client::admit(&state)?;
    Ok(ws.on_upgrade(move |socket| async move {
        stream_to(socket, state, id, hz).await;
        drop(client);
    }))
}

/// Sends one message within `limits.stream_send_timeout_ms`; false when the client is gone
/// or too slow (it is then disconnected: a stalled reader holds no queue here).
async fn send(socket: &mut WebSocket, msg: String, timeout: Duration) -> bool {
    matches!(
        tokio::time::timeout(timeout, socket.send(Message::Text(msg.into()))).await,
        Ok(Ok(()))
    )
}

pub(super) async fn stream_to(mut socket: WebSocket, state: AppState, robot: RobotId, hz: u32) {
    let timeout = Duration::from_millis(state.config.limits.stream_send_timeout_ms);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / f64::from(hz)));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut events = state.robots.subscribe_events();
    let (mut last_state, mut last_health): (Option<Arc<str>>, Option<Arc<str>>) = (None, None);
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let (st, h) = state.robots.latest(&robot).unwrap_or((None, None));
                for (kind, now, last) in [
                    (StreamKind::State, st, &mut last_state),
                    (StreamKind::Health, h, &mut last_health),
                ] {
                    if let Some(now) = now
                        && last.as_ref().is_none_or(|l| !Arc::ptr_eq(l, &now))
                    {
                        let msg = StreamMessage::wrap(kind, &now);
                        *last = Some(now);
                        if !send(&mut socket, msg, timeout).await {
                            return;
                        }
                    }
                }
            }
            e = events.recv() => match e {
                Ok(e) if e.robot == robot => {
                    let msg = StreamMessage::wrap(StreamKind::Event, &e.json);
                    if !send(&mut socket, msg, timeout).await {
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
