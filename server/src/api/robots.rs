//! `/api/robots`: the robots seen on Zenoh, their gains, cycles, teach sessions, stops,
//! resets and virtual forces, each a query to the robot's bridge.

use super::prelude::*;

pub(super) fn live_robot(state: &AppState, id: RobotId) -> ApiResult<RobotId> {
    if !state.robots.alive(&id) {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("robot `{id}` is not connected"),
        )
        .at("id"));
    }
    Ok(id)
}

pub(super) fn command_error(e: CommandError) -> ApiError {
    match e {
        CommandError::Timeout(t) => ApiError::new(
            StatusCode::GATEWAY_TIMEOUT,
            format!(
                "the robot did not answer within {} ms: the command may have been applied; \
                 its state says whether it was",
                t.as_millis()
            ),
        ),
        CommandError::Unreachable(t) => ApiError::new(
            StatusCode::GATEWAY_TIMEOUT,
            format!(
                "the robot's bridge could not be reached for {} ms (asked every {} ms): no \
                 bridge took the command",
                t.as_millis(),
                crate::robots::QUERY_RETRY.as_millis()
            ),
        ),
        CommandError::Refused(m) => ApiError::conflict(format!("the robot refused: {m}")),
        CommandError::Transport(m) => ApiError::new(StatusCode::BAD_GATEWAY, format!("zenoh: {m}")),
    }
}

/// A robot: its latest state and health.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct RobotDetail {
    /// What the list shows.
    #[serde(flatten)]
    pub summary: RobotSummary,
    /// The latest `state` sample (docs/topics.md), as the bridge sent it.
    #[schema(value_type = Option<contract::Sample>)]
    pub state: Option<serde_json::Value>,
    /// The latest `health` report, as the bridge sent it.
    #[schema(value_type = Option<contract::HealthReport>)]
    pub health: Option<serde_json::Value>,
    /// The model the server last loaded onto it.
    pub model_id: Option<i64>,
}

/// Every robot seen since the server started.
#[utoipa::path(get, path = "/api/robots", tag = "robots", responses((status = 200, body = Vec<RobotSummary>)))]
pub(super) async fn list_robots(State(state): State<AppState>) -> Json<Vec<RobotSummary>> {
    Json(state.robots.list())
}

/// One robot's latest state and health.
#[utoipa::path(get, path = "/api/robots/{id}", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    responses((status = 200, body = RobotDetail), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub(super) async fn get_robot(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
) -> ApiResult<Json<RobotDetail>> {
    let summary = state
        .robots
        .list()
        .into_iter()
        .find(|r| r.id == id.as_str())
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                format!("robot `{id}` has not been seen"),
            )
            .at("id")
        })?;
    let (st, h) = state.robots.latest(&id).unwrap_or((None, None));
    let parse = |s: Option<Arc<str>>| s.and_then(|s| serde_json::from_str(&s).ok());
    let s = state.clone();
    let rid = id.clone();
    let model_id = blocking(move || Ok(s.db.robot_model(rid.as_str())?)).await?;
    Ok(Json(RobotDetail {
        summary,
        state: parse(st),
        health: parse(h),
        model_id,
    }))
}

/// The controller's gains (ControllerParams, TABLE I defaults) as the bridge applies them.
#[utoipa::path(get, path = "/api/robots/{id}/gains", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    responses((status = 200, content_type = "application/json", body = Object),
        (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 504, body = Problem, content_type = "application/problem+json")))]
pub(super) async fn get_gains(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
) -> ApiResult<Response> {
    let id = live_robot(&state, id)?;
    let text = state
        .robots
        .query(&id, Topic::Command(Command::Gains), None)
        .await
        .map_err(command_error)?;
    Ok(([(header::CONTENT_TYPE, "application/json")], text).into_response())
}

/// Sets every gain (fields left out take TABLE I defaults), validated here and by the bridge;
/// answers the values in effect. Applied between two control periods.
#[utoipa::path(put, path = "/api/robots/{id}/gains", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    request_body(content = Object, description = "ControllerParams: timing, stiffness, force_filter, tank, impedance, finish"),
    responses((status = 200, content_type = "application/json", body = Object),
        (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 504, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn put_gains(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
    JsonBody(params): JsonBody<ControllerParams>,
) -> ApiResult<Response> {
    params
        .validate()
        .map_err(|e| ApiError::invalid(e.to_string()).at(e.field))?;
    let id = live_robot(&state, id)?;
    let body = serde_json::to_string(&params).map_err(|e| ApiError::internal(e.to_string()))?;
    let text = state
        .robots
        .query(&id, Topic::Command(Command::Gains), Some(body))
        .await
        .map_err(command_error)?;
    Ok(([(header::CONTENT_TYPE, "application/json")], text).into_response())
}

/// `POST /api/robots/{id}/cycles`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct StartCycle {
    /// The model to execute.
    pub model_id: i64,
}

/// The answer to a command.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct Accepted {
    /// The robot.
    pub robot: String,
    /// What it does now.
    pub status: String,
    /// The model, for a cycle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_id: Option<i64>,
}

pub(super) fn robot_mode(state: &AppState, id: &RobotId) -> Option<Mode> {
    state
        .robots
        .latest(id)
        .and_then(|(s, _)| s)
        .and_then(|s| mode_of(&s))
}

/// Loads `model_id` onto the robot and starts a cycle: a move to the DMP's start if needed,
/// then the execution. The run appears under /api/runs when the cycle ends.
#[utoipa::path(post, path = "/api/robots/{id}/cycles", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    request_body = StartCycle,
    responses((status = 202, body = Accepted),
        (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 504, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn start_cycle(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
    JsonBody(req): JsonBody<StartCycle>,
) -> ApiResult<Response> {
    let s = state.clone();
    let model_id = req.model_id;
    let (_, json) = blocking(move || {
        s.db.model(model_id)?
            .ok_or_else(|| ApiError::not_found("model", model_id).at("model_id"))
    })
    .await?;
    let id = live_robot(&state, id)?;
    // Refuse before touching the robot's model: the bridge swaps models only between cycles.
    if let Some(mode) = robot_mode(&state, &id)
        && mode != Mode::Idle
    {
        return Err(ApiError::conflict(format!(
            "robot `{id}` is in mode {mode}: a cycle starts only from idle"
        )));
    }
    start_with_model(&state, &id, model_id, json).await?;
    Ok((
        StatusCode::ACCEPTED,
        Json(Accepted {
            robot: id.to_string(),
            status: "cycle started".into(),
            model_id: Some(model_id),
        }),
    )
        .into_response())
}

/// Loads a model and starts a cycle.
pub(super) async fn start_with_model(
    state: &AppState,
    id: &RobotId,
    model_id: i64,
    json: String,
) -> ApiResult<()> {
    state
        .robots
        .query(id, Topic::Command(Command::Model), Some(json.clone()))
        .await
        .map_err(command_error)?;
    let s = state.clone();
    let rid = id.clone();
    blocking(move || {
        s.db.set_robot_model(rid.as_str(), model_id)?;
        // The live Foxglove view draws the movement the robot was given.
        if let Ok(m) = control::DmpModel::from_json(&json) {
            s.demonstrated.set(&rid, &m);
        }
        Ok(())
    })
    .await?;
    cycle_command(state, id, CycleAction::Start).await
}

pub(super) async fn cycle_command(
    state: &AppState,
    id: &RobotId,
    action: CycleAction,
) -> ApiResult<()> {
    let body = serde_json::to_string(&CycleRequest { action })
        .map_err(|e| ApiError::internal(e.to_string()))?;
    state
        .robots
        .query(id, Topic::Command(Command::Cycle), Some(body))
        .await
        .map_err(command_error)?;
    Ok(())
}

pub(super) async fn cycle_action(
    state: &AppState,
    id: RobotId,
    action: CycleAction,
    status: &str,
) -> ApiResult<Json<Accepted>> {
    let id = live_robot(state, id)?;
    cycle_command(state, &id, action).await?;
    Ok(Json(Accepted {
        robot: id.to_string(),
        status: status.into(),
        model_id: None,
    }))
}

/// Stops the cycle or teach session: a controlled stop, holding the current pose.
#[utoipa::path(post, path = "/api/robots/{id}/stop", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    responses((status = 200, body = Accepted), (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 504, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn stop_robot(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
) -> ApiResult<Json<Accepted>> {
    cycle_action(&state, id, CycleAction::Stop, "stopped").await
}

/// Resets a fault; the robot then holds its pose, idle.
#[utoipa::path(post, path = "/api/robots/{id}/reset", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    responses((status = 200, body = Accepted), (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 504, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn reset_robot(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
) -> ApiResult<Json<Accepted>> {
    cycle_action(&state, id, CycleAction::Reset, "fault reset").await
}

/// `POST /api/robots/{id}/teach`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = TeachAction)]
pub(super) struct TeachBody {
    /// `start` or `stop`.
    pub action: String,
}

/// Starts or stops a teach session (gravity compensation, recording); the session becomes a
/// run of kind `teach`.
#[utoipa::path(post, path = "/api/robots/{id}/teach", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    request_body = TeachBody,
    responses((status = 200, body = Accepted), (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 504, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn teach(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
    JsonBody(req): JsonBody<TeachBody>,
) -> ApiResult<Json<Accepted>> {
    let (action, status) = match req.action.as_str() {
        "start" => (TeachAction::Start, "teaching"),
        "stop" => (TeachAction::Stop, "teach stopped"),
        other => {
            return Err(
                ApiError::invalid(format!("action `{other}`: expected start or stop")).at("action"),
            );
        }
    };
    let id = live_robot(&state, id)?;
    let body = serde_json::to_string(&TeachRequest { action })
        .map_err(|e| ApiError::internal(e.to_string()))?;
    state
        .robots
        .query(&id, Topic::Command(Command::Teach), Some(body))
        .await
        .map_err(command_error)?;
    Ok(Json(Accepted {
        robot: id.to_string(),
        status: status.into(),
        model_id: None,
    }))
}

/// A 422 naming the first component of `force` that is not finite or above `max` N.
fn check_force(force: &[f64; 3], max: f64) -> ApiResult<()> {
    match contract::command::invalid_force_component(force, max) {
        Some((i, c)) => Err(ApiError::invalid(format!(
            "force[{i}] = {c}: each component finite and within {max} N"
        ))
        .at(format!("force[{i}]"))),
        None => Ok(()),
    }
}

/// `POST /api/robots/{id}/teleop`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct TeleopBody {
    /// The remote operator's force, N, base frame; each component finite and within 1000 N
    /// (the bridge caps its norm at `teleop.max_force`, 40 N by default).
    pub force: [f64; 3],
}

/// A remote operator's force, on every backend (docs/teleop.md): published as one sample on
/// the robot's `teleop`. Idle it jogs the arm, during a cycle it pushes as a second human. The
/// bridge obeys it for 100 ms, then ramps it out over 50 ms: send it at 20 Hz or more while
/// the force is wanted, and zero to end it.
#[utoipa::path(post, path = "/api/robots/{id}/teleop", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    request_body = TeleopBody,
    responses((status = 200, body = Accepted), (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 502, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn teleop(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
    JsonBody(req): JsonBody<TeleopBody>,
) -> ApiResult<Json<Accepted>> {
    check_force(&req.force, contract::TELEOP_FORCE_MAX)?;
    let id = live_robot(&state, id)?;
    state
        .robots
        .teleop(&id, req.force)
        .await
        .map_err(command_error)?;
    Ok(Json(Accepted {
        robot: id.to_string(),
        status: "operator force sent".into(),
        model_id: None,
    }))
}

/// `POST /api/robots/{id}/virtual-force`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct VirtualForce {
    /// Force on the simulated end-effector, N, base frame; each component within 200 N.
    pub force: [f64; 3],
}

/// Pushes the simulated robot (simulator backend only): the force holds for 200 ms unless
/// renewed.
#[utoipa::path(post, path = "/api/robots/{id}/virtual-force", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    request_body = VirtualForce,
    responses((status = 200, body = Accepted), (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 504, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn virtual_force(
    State(state): State<AppState>,
    RobotPath(id): RobotPath,
    JsonBody(req): JsonBody<VirtualForce>,
) -> ApiResult<Json<Accepted>> {
    check_force(&req.force, contract::command::VIRTUAL_FORCE_MAX)?;
    let request = VirtualForceRequest { force: req.force };
    let id = live_robot(&state, id)?;
    let body = serde_json::to_string(&request).map_err(|e| ApiError::internal(e.to_string()))?;
    state
        .robots
        .query(&id, Topic::Command(Command::VirtualForce), Some(body))
        .await
        .map_err(|e| match e {
            CommandError::Refused(m) => ApiError::invalid(format!("the robot refused: {m}")),
            other => command_error(other),
        })?;
    Ok(Json(Accepted {
        robot: id.to_string(),
        status: format!(
            "force applied for {} ms",
            contract::command::VIRTUAL_FORCE_HOLD_MS
        ),
        model_id: None,
    }))
}
