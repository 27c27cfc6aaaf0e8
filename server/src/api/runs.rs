//! `/api/runs`: the stored runs, their traces and MCAP files, retraining from them.

use super::prelude::*;

pub(super) fn load_run(state: &AppState, id: i64) -> ApiResult<(RunInfo, Recording)> {
    let (run, file) = state
        .db
        .run(id)?
        .ok_or_else(|| ApiError::not_found("run", id).at("run_id"))?;
    let samples = record::read_states(&state.runs_dir.join(&file))
        .map_err(|e| ApiError::internal(format!("run {id}'s recording {file}: {e}")))?;
    let rec = Recording {
        bridge: run.bridge.clone(),
        cycle: run.cycle,
        kind: run.kind,
        complete: run.summary.complete,
        dropped: run.summary.dropped,
        model: None,
        samples,
    };
    Ok((run, rec))
}

/// Every run, oldest first, with its summary figures.
#[utoipa::path(get, path = "/api/runs", tag = "runs", responses((status = 200, body = Vec<RunInfo>)))]
pub(super) async fn list_runs(State(state): State<AppState>) -> ApiResult<Json<Vec<RunInfo>>> {
    blocking(move || Ok(Json(state.db.runs()?))).await
}

/// One run.
#[utoipa::path(get, path = "/api/runs/{id}", tag = "runs",
    params(("id" = i64, Path, description = "run id")),
    responses((status = 200, body = RunInfo), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub(super) async fn get_run(State(state): State<AppState>, Id(id): Id) -> ApiResult<Json<RunInfo>> {
    blocking(move || {
        Ok(Json(
            state
                .db
                .run(id)?
                .ok_or_else(|| ApiError::not_found("run", id))?
                .0,
        ))
    })
    .await
}

/// Query of the trace.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub(super) struct TraceQuery {
    /// `csv` (default: the simulator's trace columns plus seq and mode) or `json`.
    pub format: Option<String>,
    /// A ticket of `POST /api/tickets` for this path, for a browser's download link.
    // Declared for the OpenAPI document; the authentication layer reads it.
    #[expect(dead_code, reason = "read by the authentication layer, not here")]
    pub ticket: Option<String>,
}

/// A run's full-rate trace.
#[utoipa::path(get, path = "/api/runs/{id}/trace", tag = "runs",
    params(("id" = i64, Path, description = "run id"), TraceQuery),
    responses((status = 200, description = "the trace", content(
            (String = "text/csv"),
            (Vec<Object> = "application/json"))),
        (status = "4XX", body = Problem, content_type = "application/problem+json")))]
pub(super) async fn run_trace(
    State(state): State<AppState>,
    Id(id): Id,
    q: Result<Query<TraceQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let q = query(q)?;
    let format = q.format.unwrap_or_else(|| "csv".into());
    if format != "csv" && format != "json" {
        return Err(
            ApiError::invalid(format!("format `{format}`: expected csv or json")).at("format"),
        );
    }
    blocking(move || {
        let (_, rec) = load_run(&state, id)?;
        Ok(if format == "csv" {
            (
                [(header::CONTENT_TYPE, "text/csv")],
                record::trace_csv(&rec.samples),
            )
                .into_response()
        } else {
            Json(rec.samples).into_response()
        })
    })
    .await
}

/// Query of a run's MCAP file.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub(super) struct McapQuery {
    /// `json` (default: the file as recorded, JSON messages with JSON Schemas, Foxglove's
    /// topics) or `ros2` (`ros2msg` schemas and `cdr` messages of the ROS 2 topics,
    /// docs/ros2.md).
    pub encoding: Option<String>,
    /// A ticket of `POST /api/tickets` for this path, for a browser's download link.
    // Declared for the OpenAPI document; the authentication layer reads it.
    #[expect(dead_code, reason = "read by the authentication layer, not here")]
    pub ticket: Option<String>,
}

/// A run's MCAP file (Foxglove, the `mcap` Python package), as recorded or in ROS 2's
/// encoding (`encoding=ros2`: rosbag2, PlotJuggler).
#[utoipa::path(get, path = "/api/runs/{id}/mcap", tag = "runs",
    params(("id" = i64, Path, description = "run id"), McapQuery),
    responses((status = 200, content_type = "application/octet-stream", body = Vec<u8>),
        (status = "4XX", body = Problem, content_type = "application/problem+json")))]
pub(super) async fn run_mcap(
    State(state): State<AppState>,
    Id(id): Id,
    q: Result<Query<McapQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let q = query(q)?;
    let encoding = q.encoding.unwrap_or_else(|| "json".into());
    if encoding != "json" && encoding != "ros2" {
        return Err(
            ApiError::invalid(format!("encoding `{encoding}`: expected json or ros2"))
                .at("encoding"),
        );
    }
    blocking(move || {
        let (run, file) = state
            .db
            .run(id)?
            .ok_or_else(|| ApiError::not_found("run", id))?;
        let path = state.runs_dir.join(&file);
        let (name, bytes) = if encoding == "ros2" {
            let samples = record::read_states(&path)
                .map_err(|e| ApiError::internal(format!("run {id}'s recording {file}: {e}")))?;
            let robot = RobotId::new(&run.robot)
                .map_err(|e| ApiError::internal(format!("run {id}'s robot: {e}")))?;
            let bytes = record::ros2_mcap(&robot, &samples)
                .map_err(|e| ApiError::internal(format!("run {id} in ROS 2's encoding: {e}")))?;
            let stem = file.strip_suffix(".mcap").unwrap_or(&file);
            (format!("{stem}.ros2.mcap"), bytes)
        } else {
            let bytes = std::fs::read(&path).map_err(|e| {
                ApiError::internal(format!("run {}'s recording {file}: {e}", run.id))
            })?;
            (file, bytes)
        };
        Ok((
            [
                (header::CONTENT_TYPE, "application/octet-stream".to_string()),
                (
                    header::CONTENT_DISPOSITION,
                    format!("attachment; filename=\"{name}\""),
                ),
            ],
            bytes,
        )
            .into_response())
    })
    .await
}

/// Learns a new model from a run's executed trajectory, whose duration becomes tau_s: the
/// paper's new DMP for the next cycle. Its version follows the run's model's.
#[utoipa::path(post, path = "/api/runs/{id}/retrain", tag = "runs",
    params(("id" = i64, Path, description = "run id")),
    request_body(content = TrainRequest, description = "optional; an empty body takes the defaults"),
    responses((status = 201, body = ModelInfo), (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn retrain(
    State(state): State<AppState>,
    Id(id): Id,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let b = body(b, state.config.http.body_limit)?;
    let req: TrainRequest = if b.iter().all(u8::is_ascii_whitespace) {
        TrainRequest::default()
    } else {
        require_json(&headers)?;
        parse_json(&b)?
    };
    let cancel = CancelOnDrop::default();
    let flag = cancel.flag();
    let info = blocking(move || retrain_run(&state, id, &req, &flag)).await?;
    drop(cancel);
    Ok(created(info))
}

/// Retrains from run `id` and stores the model.
/// Training stops when `cancel` is set or after `limits.training_s`.
pub fn retrain_run(
    state: &AppState,
    id: i64,
    req: &TrainRequest,
    cancel: &AtomicBool,
) -> ApiResult<ModelInfo> {
    let (run, rec) = load_run(state, id)?;
    let demo = rec.demonstration().map_err(|e| {
        ApiError::invalid(format!(
            "run {id} has no executed trajectory to learn from: {e}"
        ))
        .at("id")
    })?;
    let model = train_model(state, &demo, req, cancel)?;
    Ok(state.db.insert_model(&NewModel {
        parent_id: run.model_id,
        demonstration_id: None,
        run_id: Some(run.id),
        options: serde_json::to_value(req).unwrap_or_default(),
        model: &model,
    })?)
}
