//! The REST API under `/api` and the dashboard's WebSocket stream.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Path, Query, Request, State};
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use control::{ControllerParams, Demonstration, DmpModel, DmpParams, TrainOptions};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;
use utoipa::{IntoParams, OpenApi, ToSchema};

use crate::config::ServerConfig;
use crate::dashboard;
use crate::db::{Db, DemonstrationInfo, ModelInfo, NewModel, RunInfo, RunSummary};
use crate::error::{ApiError, ApiResult, Problem};
use crate::record::RecordingExt;
use crate::record::{self, Recording};
use crate::robots::{CommandError, Ingest, RobotSummary, Robots, mode_of};
use contract::{
    Command, CycleAction, CycleRequest, Mode, RecordingKind, RobotId, TeachAction, TeachRequest,
    Topic, VirtualForceRequest,
};

/// Everything a handler needs.
#[derive(Clone)]
pub struct AppState(Arc<Inner>);

/// The state's parts.
pub struct Inner {
    /// Storage.
    pub db: Db,
    /// The robots over Zenoh.
    pub robots: Arc<Robots>,
    /// The configuration.
    pub config: ServerConfig,
    /// The bearer token.
    pub token: String,
    /// Where the MCAP files are.
    pub runs_dir: PathBuf,
    /// Retrain automatically after a cycle in which the user intervened.
    pub auto_retrain: AtomicBool,
    /// To the ingest task.
    pub ingest: mpsc::UnboundedSender<Ingest>,
}

impl AppState {
    /// Bundles the parts.
    pub fn new(inner: Inner) -> Self {
        Self(Arc::new(inner))
    }
}

impl std::ops::Deref for AppState {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.0
    }
}

/// The router with every route, the authentication and the body limit.
pub fn app(state: AppState) -> Router {
    let api = Router::new()
        .route("/health", get(health))
        .route("/openapi.json", get(openapi_json))
        .route("/docs", get(docs_page))
        .route("/settings", get(get_settings).put(put_settings))
        .route(
            "/demonstrations",
            get(list_demonstrations).post(create_demonstration),
        )
        .route("/demonstrations/from-run", post(demonstration_from_run))
        .route(
            "/demonstrations/{id}",
            get(get_demonstration).delete(delete_demonstration),
        )
        .route("/models", get(list_models).post(create_model))
        .route("/models/{id}", get(get_model))
        .route("/runs", get(list_runs))
        .route("/runs/{id}", get(get_run))
        .route("/runs/{id}/trace", get(run_trace))
        .route("/runs/{id}/mcap", get(run_mcap))
        .route("/runs/{id}/retrain", post(retrain))
        .route("/robots", get(list_robots))
        .route("/robots/{id}", get(get_robot))
        .route("/robots/{id}/gains", get(get_gains).put(put_gains))
        .route("/robots/{id}/cycles", post(start_cycle))
        .route("/robots/{id}/stop", post(stop_robot))
        .route("/robots/{id}/reset", post(reset_robot))
        .route("/robots/{id}/teach", post(teach))
        .route("/robots/{id}/virtual-force", post(virtual_force))
        .route("/robots/{id}/stream", get(stream))
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "no such endpoint") });
    Router::new()
        .nest("/api", api)
        .fallback(get(dashboard_file))
        .layer(axum::middleware::from_fn_with_state(state.clone(), auth))
        .layer(axum::extract::DefaultBodyLimit::max(
            state.config.http.body_limit,
        ))
        .with_state(state)
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Mutating requests need the bearer token; reads need it too unless they come from
/// loopback and `http.open_reads_on_loopback` is on. A browser's WebSocket cannot set a
/// header, so `?access_token=` is accepted as well.
async fn auth(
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

// ---------------------------------------------------------------- body helpers

fn body(b: Result<Bytes, BytesRejection>, limit: usize) -> ApiResult<Bytes> {
    match b {
        Ok(b) => Ok(b),
        Err(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => Err(ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("the request body is larger than {limit} bytes (http.body_limit)"),
        )
        .at("body")),
        Err(e) => {
            Err(ApiError::bad_request(format!("the request body cannot be read: {e}")).at("body"))
        }
    }
}

/// The query string, or a problem naming what is wrong in it.
fn query<T>(q: Result<Query<T>, QueryRejection>) -> ApiResult<T> {
    q.map(|Query(q)| q)
        .map_err(|e| ApiError::invalid(format!("query string: {}", e.body_text())).at("query"))
}

fn content_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .map(|v| {
            v.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase()
        })
        .unwrap_or_default()
}

fn require_json(headers: &HeaderMap) -> ApiResult<()> {
    let ct = content_type(headers);
    if ct == "application/json" {
        Ok(())
    } else {
        Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            format!(
                "expected Content-Type application/json, got {}",
                if ct.is_empty() { "none".into() } else { ct }
            ),
        )
        .at("Content-Type"))
    }
}

/// Parses JSON; the error names the path of the offending field.
fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> ApiResult<T> {
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(ApiError::bad_request("the request body is empty; expected JSON").at("body"));
    }
    // The detail of a syntax error has the line and column.
    let value: serde_json::Value = serde_json::from_slice(bytes)
        .map_err(|e| ApiError::bad_request(format!("JSON: {e}")).at("body"))?;
    // Every body is an object (serde would also read a struct from an array).
    if !value.is_object() {
        return Err(ApiError::invalid("JSON: expected an object").at("body"));
    }
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        ApiError::invalid(format!("JSON: {inner}")).at(if path == "." {
            "body".into()
        } else {
            path
        })
    })
}

fn json_body<T: DeserializeOwned>(
    headers: &HeaderMap,
    b: Result<Bytes, BytesRejection>,
    limit: usize,
) -> ApiResult<T> {
    let b = body(b, limit)?;
    require_json(headers)?;
    parse_json(&b)
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::internal(format!("worker: {e}")))?
}

fn created<T: Serialize>(value: T) -> Response {
    (StatusCode::CREATED, Json(value)).into_response()
}

// ---------------------------------------------------------------- health, settings

/// `GET /api/health`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// "ok".
    pub status: &'static str,
    /// The server's version.
    pub version: &'static str,
    /// Robots whose liveliness token is present.
    pub robots_alive: usize,
}

/// The server answers; the number of live robots.
#[utoipa::path(get, path = "/api/health", tag = "server", responses((status = 200, body = Health)))]
async fn health(State(state): State<AppState>) -> Json<Health> {
    Json(Health {
        status: "ok",
        version: env!("CARGO_PKG_VERSION"),
        robots_alive: state.robots.list().iter().filter(|r| r.alive).count(),
    })
}

/// Server-wide settings that can change while it runs.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// After a cycle in which the user intervened, train the next model from its executed
    /// trajectory and load it onto the robot for the next cycle.
    pub auto_retrain: bool,
}

/// The settings.
#[utoipa::path(get, path = "/api/settings", tag = "server", responses((status = 200, body = Settings)))]
async fn get_settings(State(state): State<AppState>) -> Json<Settings> {
    Json(Settings {
        auto_retrain: state.auto_retrain.load(Ordering::Relaxed),
    })
}

/// Changes the settings.
#[utoipa::path(put, path = "/api/settings", tag = "server", request_body = Settings,
    responses((status = 200, body = Settings), (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn put_settings(
    State(state): State<AppState>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Json<Settings>> {
    let s: Settings = json_body(&headers, b, state.config.http.body_limit)?;
    state.auto_retrain.store(s.auto_retrain, Ordering::Relaxed);
    Ok(Json(s))
}

// ---------------------------------------------------------------- demonstrations

/// A demonstration as JSON: times and positions.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DemonstrationUpload {
    /// A name for people. Default "demonstration".
    #[serde(default)]
    pub name: Option<String>,
    /// Times, s, strictly increasing.
    pub t: Vec<f64>,
    /// Positions, m, robot base frame, one `[x, y, z]` per time.
    pub p: Vec<[f64; 3]>,
}

/// A demonstration with its samples.
#[derive(Debug, Serialize, ToSchema)]
pub struct DemonstrationFull {
    /// What the list shows.
    #[serde(flatten)]
    pub info: DemonstrationInfo,
    /// Times, s.
    pub t: Vec<f64>,
    /// Positions, m.
    pub p: Vec<[f64; 3]>,
}

/// Query of `POST /api/demonstrations` with a CSV body.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct NameQuery {
    /// A name for people (CSV uploads).
    pub name: Option<String>,
}

fn check_name(name: Option<String>) -> ApiResult<String> {
    let name = name.unwrap_or_else(|| "demonstration".into());
    if name.trim().is_empty() || name.len() > 200 || name.chars().any(char::is_control) {
        return Err(ApiError::invalid("name must be 1-200 printable characters").at("name"));
    }
    Ok(name)
}

fn check_workspace(
    demo: &Demonstration,
    csv: bool,
    ws: &crate::config::WorkspaceSection,
) -> ApiResult<()> {
    for (i, p) in demo.positions().iter().enumerate() {
        for (axis, name) in ["x", "y", "z"].iter().enumerate() {
            let v = p[axis];
            if v < ws.min[axis] || v > ws.max[axis] {
                let at = if csv {
                    format!("line {}", i + 2)
                } else {
                    format!("p[{i}]")
                };
                return Err(ApiError::invalid(format!(
                    "{at}, column {name}: {v} m is outside the workspace [{}, {}] m",
                    ws.min[axis], ws.max[axis]
                ))
                .at(format!("{at}, {name}")));
            }
        }
    }
    Ok(())
}

fn demo_error(e: control::DemoError) -> ApiError {
    use control::DemoError as E;
    let field = match &e {
        E::MissingColumn { name } => Some(format!("line 1, {name}")),
        E::UnexpectedColumn { column, .. } => Some(format!("line 1, column {column}")),
        E::FieldCount { at, .. } | E::TimeNotIncreasing { at, .. } => Some(at.to_string()),
        E::NotANumber { at, column, .. } | E::NonFinite { at, column } => {
            Some(format!("{at}, {column}"))
        }
        _ => None,
    };
    let mut err = ApiError::invalid(e.to_string());
    err.field = field;
    err
}

/// Stores a demonstration: CSV (`text/csv`, header `t,x,y,z`, seconds and metres) or JSON.
#[utoipa::path(post, path = "/api/demonstrations", tag = "demonstrations", params(NameQuery),
    request_body(content(
        (DemonstrationUpload = "application/json"),
        (String = "text/csv", example = "t,x,y,z\n0,0.5,0,0.4\n")
    )),
    responses((status = 201, body = DemonstrationInfo),
        (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn create_demonstration(
    State(state): State<AppState>,
    q: Result<Query<NameQuery>, QueryRejection>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let q = query(q)?;
    let b = body(b, state.config.http.body_limit)?;
    let ct = content_type(&headers);
    let (name, demo, csv) = match ct.as_str() {
        "text/csv" => {
            let text = std::str::from_utf8(&b).map_err(|e| {
                ApiError::bad_request(format!("the CSV is not UTF-8: {e}")).at("body")
            })?;
            if text.trim().is_empty() {
                return Err(ApiError::bad_request(
                    "the request body is empty; expected CSV with header t,x,y,z",
                )
                .at("body"));
            }
            (
                check_name(q.name)?,
                Demonstration::from_csv(text).map_err(demo_error)?,
                true,
            )
        }
        "application/json" => {
            let up: DemonstrationUpload = parse_json(&b)?;
            let name = check_name(up.name.or(q.name))?;
            (
                name,
                Demonstration::new(up.t, up.p).map_err(demo_error)?,
                false,
            )
        }
        other => {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                format!(
                    "expected Content-Type text/csv or application/json, got {}",
                    if other.is_empty() { "none" } else { other }
                ),
            )
            .at("Content-Type"));
        }
    };
    check_workspace(&demo, csv, &state.config.workspace)?;
    let s = state.clone();
    let info =
        blocking(move || Ok(s.db.insert_demonstration(&name, "upload", None, &demo)?)).await?;
    Ok(created(info))
}

/// A demonstration from a recorded run.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FromRun {
    /// The run (a cycle or a teach session).
    pub run_id: i64,
    /// A name for people. Default "run N" (N the run id).
    #[serde(default)]
    pub name: Option<String>,
}

/// Makes a demonstration of a run's executed trajectory (a cycle's `running` samples or a
/// teach session's `teach` samples).
#[utoipa::path(post, path = "/api/demonstrations/from-run", tag = "demonstrations", request_body = FromRun,
    responses((status = 201, body = DemonstrationInfo),
        (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn demonstration_from_run(
    State(state): State<AppState>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let req: FromRun = json_body(&headers, b, state.config.http.body_limit)?;
    let name = check_name(Some(
        req.name.unwrap_or_else(|| format!("run {}", req.run_id)),
    ))?;
    let s = state.clone();
    let info = blocking(move || {
        let (run, rec) = load_run(&s, req.run_id)?;
        let demo = rec.demonstration().map_err(|e| {
            ApiError::invalid(format!("run {} has no usable trajectory: {e}", run.id)).at("run_id")
        })?;
        let source = match run.kind {
            RecordingKind::Teach => "teach",
            RecordingKind::Cycle => "run",
        };
        Ok(s.db.insert_demonstration(&name, source, Some(run.id), &demo)?)
    })
    .await?;
    Ok(created(info))
}

/// Every demonstration, oldest first.
#[utoipa::path(get, path = "/api/demonstrations", tag = "demonstrations",
    responses((status = 200, body = Vec<DemonstrationInfo>)))]
async fn list_demonstrations(
    State(state): State<AppState>,
) -> ApiResult<Json<Vec<DemonstrationInfo>>> {
    blocking(move || Ok(Json(state.db.demonstrations()?))).await
}

/// One demonstration with its samples.
#[utoipa::path(get, path = "/api/demonstrations/{id}", tag = "demonstrations",
    params(("id" = i64, Path, description = "demonstration id")),
    responses((status = 200, body = DemonstrationFull),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
async fn get_demonstration(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<DemonstrationFull>> {
    let id = parse_id(&id)?;
    blocking(move || {
        let (info, demo) = state
            .db
            .demonstration(id)?
            .ok_or_else(|| ApiError::not_found("demonstration", id))?;
        Ok(Json(DemonstrationFull {
            info,
            t: demo.times().to_vec(),
            p: demo.positions().iter().map(|p| [p.x, p.y, p.z]).collect(),
        }))
    })
    .await
}

/// Deletes a demonstration that no model was trained from.
#[utoipa::path(delete, path = "/api/demonstrations/{id}", tag = "demonstrations",
    params(("id" = i64, Path, description = "demonstration id")),
    responses((status = 204), (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn delete_demonstration(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    let id = parse_id(&id)?;
    blocking(move || match state.db.delete_demonstration(id)? {
        Ok(true) => Ok(StatusCode::NO_CONTENT),
        Ok(false) => Err(ApiError::not_found("demonstration", id)),
        Err(models) => Err(ApiError::conflict(format!(
            "demonstration {id} is what models {models:?} were trained from; it is kept"
        ))
        .at("id")),
    })
    .await
}

fn parse_id(text: &str) -> ApiResult<i64> {
    text.parse::<i64>()
        .ok()
        .filter(|&id| id > 0)
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                format!("`{text}` is not an id (a positive integer)"),
            )
            .at("id")
        })
}

// ---------------------------------------------------------------- models

/// Training options; every field but the source is optional (TABLE I defaults).
#[derive(Debug, Clone, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrainRequest {
    /// Number of kernels N. Default 110.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernels: Option<usize>,
    /// a_z of eq. (1). Default 20.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_z: Option<f64>,
    /// b_z of eq. (1). Default 5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_z: Option<f64>,
    /// a_x of eq. (4). Default 3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_x: Option<f64>,
    /// Width of the differentiation window, s. Default 0.1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothing_window: Option<f64>,
}

impl TrainRequest {
    fn options(&self) -> TrainOptions {
        let d = TrainOptions::default();
        TrainOptions {
            dmp: DmpParams {
                a_z: self.a_z.unwrap_or(d.dmp.a_z),
                b_z: self.b_z.unwrap_or(d.dmp.b_z),
                a_x: self.a_x.unwrap_or(d.dmp.a_x),
                kernels: self.kernels.unwrap_or(d.dmp.kernels),
            },
            smoothing_window: self.smoothing_window.unwrap_or(d.smoothing_window),
        }
    }
}

/// `POST /api/models`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateModel {
    /// The demonstration to learn.
    pub demonstration_id: i64,
    /// Number of kernels N. Default 110.
    #[serde(default)]
    pub kernels: Option<usize>,
    /// a_z of eq. (1). Default 20.
    #[serde(default)]
    pub a_z: Option<f64>,
    /// b_z of eq. (1). Default 5.
    #[serde(default)]
    pub b_z: Option<f64>,
    /// a_x of eq. (4). Default 3.
    #[serde(default)]
    pub a_x: Option<f64>,
    /// Width of the differentiation window, s. Default 0.1.
    #[serde(default)]
    pub smoothing_window: Option<f64>,
}

impl CreateModel {
    fn options(&self) -> TrainRequest {
        TrainRequest {
            kernels: self.kernels,
            a_z: self.a_z,
            b_z: self.b_z,
            a_x: self.a_x,
            smoothing_window: self.smoothing_window,
        }
    }
}

/// A model with its DMP.
#[derive(Debug, Serialize, ToSchema)]
pub struct ModelFull {
    /// What the list shows.
    #[serde(flatten)]
    pub info: ModelInfo,
    /// The DMP in the model file format (docs/control.md), as `phri dmp` and the bridge read it.
    #[schema(value_type = Object)]
    pub dmp: serde_json::Value,
}

fn train_model(demo: &Demonstration, req: &TrainRequest) -> ApiResult<DmpModel> {
    let opts = req.options();
    control::train_and_evaluate(demo, &opts).map_err(|e| {
        // TrainOptions' fields are `dmp.kernels`, `smoothing_window`, ...: ours are flat.
        let field = e.field.strip_prefix("dmp.").unwrap_or(e.field).to_string();
        ApiError::invalid(e.to_string()).at(field)
    })
}

/// Trains a DMP from a demonstration.
#[utoipa::path(post, path = "/api/models", tag = "models", request_body = CreateModel,
    responses((status = 201, body = ModelInfo),
        (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn create_model(
    State(state): State<AppState>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let req: CreateModel = json_body(&headers, b, state.config.http.body_limit)?;
    let info = blocking(move || {
        let (_, demo) = state
            .db
            .demonstration(req.demonstration_id)?
            .ok_or_else(|| {
                ApiError::not_found("demonstration", req.demonstration_id).at("demonstration_id")
            })?;
        let options = req.options();
        let model = train_model(&demo, &options)?;
        Ok(state.db.insert_model(&NewModel {
            parent_id: None,
            demonstration_id: Some(req.demonstration_id),
            run_id: None,
            options: serde_json::to_value(&options).unwrap_or_default(),
            model: &model,
        })?)
    })
    .await?;
    Ok(created(info))
}

/// Every model, oldest first.
#[utoipa::path(get, path = "/api/models", tag = "models", responses((status = 200, body = Vec<ModelInfo>)))]
async fn list_models(State(state): State<AppState>) -> ApiResult<Json<Vec<ModelInfo>>> {
    blocking(move || Ok(Json(state.db.models()?))).await
}

/// One model with its DMP.
#[utoipa::path(get, path = "/api/models/{id}", tag = "models",
    params(("id" = i64, Path, description = "model id")),
    responses((status = 200, body = ModelFull), (status = 404, body = Problem, content_type = "application/problem+json")))]
async fn get_model(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<ModelFull>> {
    let id = parse_id(&id)?;
    blocking(move || {
        let (info, json) = state
            .db
            .model(id)?
            .ok_or_else(|| ApiError::not_found("model", id))?;
        Ok(Json(ModelFull {
            info,
            dmp: serde_json::from_str(&json).unwrap_or_default(),
        }))
    })
    .await
}

// ---------------------------------------------------------------- runs

fn load_run(state: &AppState, id: i64) -> ApiResult<(RunInfo, Recording)> {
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
        samples,
    };
    Ok((run, rec))
}

/// Every run, oldest first, with its summary figures.
#[utoipa::path(get, path = "/api/runs", tag = "runs", responses((status = 200, body = Vec<RunInfo>)))]
async fn list_runs(State(state): State<AppState>) -> ApiResult<Json<Vec<RunInfo>>> {
    blocking(move || Ok(Json(state.db.runs()?))).await
}

/// One run.
#[utoipa::path(get, path = "/api/runs/{id}", tag = "runs",
    params(("id" = i64, Path, description = "run id")),
    responses((status = 200, body = RunInfo), (status = 404, body = Problem, content_type = "application/problem+json")))]
async fn get_run(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<RunInfo>> {
    let id = parse_id(&id)?;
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
#[serde(deny_unknown_fields)]
pub struct TraceQuery {
    /// `csv` (default: the simulator's trace columns plus seq and mode) or `json`.
    pub format: Option<String>,
}

/// A run's full-rate trace.
#[utoipa::path(get, path = "/api/runs/{id}/trace", tag = "runs",
    params(("id" = i64, Path, description = "run id"), TraceQuery),
    responses((status = 200, description = "the trace", content(
            (String = "text/csv"),
            (Vec<Object> = "application/json"))),
        (status = "4XX", body = Problem, content_type = "application/problem+json")))]
async fn run_trace(
    State(state): State<AppState>,
    Path(id): Path<String>,
    q: Result<Query<TraceQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let q = query(q)?;
    let id = parse_id(&id)?;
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

/// A run's MCAP file (Foxglove, the `mcap` Python package).
#[utoipa::path(get, path = "/api/runs/{id}/mcap", tag = "runs",
    params(("id" = i64, Path, description = "run id")),
    responses((status = 200, content_type = "application/octet-stream", body = Vec<u8>),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
async fn run_mcap(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let id = parse_id(&id)?;
    blocking(move || {
        let (run, file) = state
            .db
            .run(id)?
            .ok_or_else(|| ApiError::not_found("run", id))?;
        let bytes = std::fs::read(state.runs_dir.join(&file))
            .map_err(|e| ApiError::internal(format!("run {}'s recording {file}: {e}", run.id)))?;
        Ok((
            [
                (header::CONTENT_TYPE, "application/octet-stream".to_string()),
                (
                    header::CONTENT_DISPOSITION,
                    format!("attachment; filename=\"{file}\""),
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
async fn retrain(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let id = parse_id(&id)?;
    let b = body(b, state.config.http.body_limit)?;
    let req: TrainRequest = if b.iter().all(u8::is_ascii_whitespace) {
        TrainRequest::default()
    } else {
        require_json(&headers)?;
        parse_json(&b)?
    };
    let info = blocking(move || retrain_run(&state, id, &req)).await?;
    Ok(created(info))
}

/// Retrains from run `id` and stores the model.
pub fn retrain_run(state: &AppState, id: i64, req: &TrainRequest) -> ApiResult<ModelInfo> {
    let (run, rec) = load_run(state, id)?;
    let demo = rec.demonstration().map_err(|e| {
        ApiError::invalid(format!(
            "run {id} has no executed trajectory to learn from: {e}"
        ))
        .at("id")
    })?;
    let model = train_model(&demo, req)?;
    Ok(state.db.insert_model(&NewModel {
        parent_id: run.model_id,
        demonstration_id: None,
        run_id: Some(run.id),
        options: serde_json::to_value(req).unwrap_or_default(),
        model: &model,
    })?)
}

// ---------------------------------------------------------------- robots

fn robot_id(id: &str) -> ApiResult<RobotId> {
    RobotId::new(id).map_err(|_| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            format!("`{id}` is not a robot id (1-64 of A-Z a-z 0-9 _ -)"),
        )
        .at("id")
    })
}

fn live_robot(state: &AppState, id: &str) -> ApiResult<RobotId> {
    let id = robot_id(id)?;
    if !state.robots.alive(&id) {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("robot `{id}` is not connected"),
        )
        .at("id"));
    }
    Ok(id)
}

fn command_error(e: CommandError) -> ApiError {
    match e {
        CommandError::Timeout(t) => ApiError::new(
            StatusCode::GATEWAY_TIMEOUT,
            format!("the robot did not answer within {} ms", t.as_millis()),
        ),
        CommandError::Refused(m) => ApiError::conflict(format!("the robot refused: {m}")),
        CommandError::Transport(m) => ApiError::new(StatusCode::BAD_GATEWAY, format!("zenoh: {m}")),
    }
}

/// A robot: its latest state and health.
#[derive(Debug, Serialize, ToSchema)]
pub struct RobotDetail {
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
async fn list_robots(State(state): State<AppState>) -> Json<Vec<RobotSummary>> {
    Json(state.robots.list())
}

/// One robot's latest state and health.
#[utoipa::path(get, path = "/api/robots/{id}", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    responses((status = 200, body = RobotDetail), (status = 404, body = Problem, content_type = "application/problem+json")))]
async fn get_robot(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<RobotDetail>> {
    let id = robot_id(&id)?;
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
async fn get_gains(State(state): State<AppState>, Path(id): Path<String>) -> ApiResult<Response> {
    let id = live_robot(&state, &id)?;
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
async fn put_gains(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let params: ControllerParams = json_body(&headers, b, state.config.http.body_limit)?;
    params
        .validate()
        .map_err(|e| ApiError::invalid(e.to_string()).at(e.field))?;
    let id = live_robot(&state, &id)?;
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
pub struct StartCycle {
    /// The model to execute.
    pub model_id: i64,
}

/// The answer to a command.
#[derive(Debug, Serialize, ToSchema)]
pub struct Accepted {
    /// The robot.
    pub robot: String,
    /// What it does now.
    pub status: String,
    /// The model, for a cycle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_id: Option<i64>,
}

fn robot_mode(state: &AppState, id: &RobotId) -> Option<Mode> {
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
async fn start_cycle(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let req: StartCycle = json_body(&headers, b, state.config.http.body_limit)?;
    let s = state.clone();
    let model_id = req.model_id;
    let (_, json) = blocking(move || {
        s.db.model(model_id)?
            .ok_or_else(|| ApiError::not_found("model", model_id).at("model_id"))
    })
    .await?;
    let id = live_robot(&state, &id)?;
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
pub async fn start_with_model(
    state: &AppState,
    id: &RobotId,
    model_id: i64,
    json: String,
) -> ApiResult<()> {
    state
        .robots
        .query(id, Topic::Command(Command::Model), Some(json))
        .await
        .map_err(command_error)?;
    let s = state.clone();
    let rid = id.clone();
    blocking(move || Ok(s.db.set_robot_model(rid.as_str(), model_id)?)).await?;
    cycle_command(state, id, CycleAction::Start).await
}

async fn cycle_command(state: &AppState, id: &RobotId, action: CycleAction) -> ApiResult<()> {
    let body = serde_json::to_string(&CycleRequest { action })
        .map_err(|e| ApiError::internal(e.to_string()))?;
    state
        .robots
        .query(id, Topic::Command(Command::Cycle), Some(body))
        .await
        .map_err(command_error)?;
    Ok(())
}

async fn cycle_action(
    state: &AppState,
    id: &str,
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
async fn stop_robot(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<Accepted>> {
    cycle_action(&state, &id, CycleAction::Stop, "stopped").await
}

/// Resets a fault; the robot then holds its pose, idle.
#[utoipa::path(post, path = "/api/robots/{id}/reset", tag = "robots",
    params(("id" = String, Path, description = "robot id")),
    responses((status = 200, body = Accepted), (status = "4XX", body = Problem, content_type = "application/problem+json"),
        (status = 504, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn reset_robot(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Json<Accepted>> {
    cycle_action(&state, &id, CycleAction::Reset, "fault reset").await
}

/// `POST /api/robots/{id}/teach`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = TeachAction)]
pub struct TeachBody {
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
async fn teach(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Json<Accepted>> {
    let req: TeachBody = json_body(&headers, b, state.config.http.body_limit)?;
    let (action, status) = match req.action.as_str() {
        "start" => (TeachAction::Start, "teaching"),
        "stop" => (TeachAction::Stop, "teach stopped"),
        other => {
            return Err(
                ApiError::invalid(format!("action `{other}`: expected start or stop")).at("action"),
            );
        }
    };
    let id = live_robot(&state, &id)?;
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

/// `POST /api/robots/{id}/virtual-force`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VirtualForce {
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
async fn virtual_force(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> ApiResult<Json<Accepted>> {
    let req: VirtualForce = json_body(&headers, b, state.config.http.body_limit)?;
    let request = VirtualForceRequest { force: req.force };
    if let Some((i, c)) = request.invalid_component() {
        return Err(ApiError::invalid(format!(
            "force[{i}] = {c}: each component finite and within {} N",
            contract::command::VIRTUAL_FORCE_MAX
        ))
        .at(format!("force[{i}]")));
    }
    let id = live_robot(&state, &id)?;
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

/// Query of the stream.
#[derive(Debug, Deserialize, IntoParams)]
pub struct StreamQuery {
    /// Rate of state messages, Hz (1-1000). Default `http.stream_hz` (100).
    pub hz: Option<u32>,
    /// The bearer token, for browsers (a WebSocket cannot set a header).
    pub access_token: Option<String>,
}

/// A WebSocket of the robot's state, decimated to `hz` with the latest values
/// (`{"type":"state","data":{...}}`), its health (`"type":"health"`) and its events and the
/// server's (`"type":"event"`) as they happen.
#[utoipa::path(get, path = "/api/robots/{id}/stream", tag = "robots",
    params(("id" = String, Path, description = "robot id"), StreamQuery),
    responses((status = 101, description = "switching to the WebSocket protocol"),
        (status = "4XX", body = Problem, content_type = "application/problem+json")))]
async fn stream(
    State(state): State<AppState>,
    Path(id): Path<String>,
    q: Result<Query<StreamQuery>, QueryRejection>,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> ApiResult<Response> {
    let q = query(q)?;
    let id = robot_id(&id)?;
    let hz = q.hz.unwrap_or(state.config.http.stream_hz);
    if !(1..=1000).contains(&hz) {
        return Err(ApiError::invalid(format!("hz = {hz} is outside [1, 1000]")).at("hz"));
    }
    let ws = ws.map_err(|e| ApiError::bad_request(format!("not a WebSocket upgrade: {e}")))?;
    Ok(ws.on_upgrade(move |socket| stream_to(socket, state, id, hz)))
}

async fn stream_to(mut socket: WebSocket, state: AppState, robot: RobotId, hz: u32) {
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

// ---------------------------------------------------------------- OpenAPI

struct Security;

impl utoipa::Modify for Security {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The OpenAPI document, generated from the handlers' annotations.
#[derive(OpenApi)]
#[openapi(
    info(title = "phri server", description = "Demonstrations, DMP training and retraining, cycles, gains, runs and live state of the phri shared-control system. Mutating requests need `Authorization: Bearer <token>`."),
    paths(health, get_settings, put_settings, create_demonstration, demonstration_from_run, list_demonstrations,
        get_demonstration, delete_demonstration, create_model, list_models, get_model, list_runs, get_run,
        run_trace, run_mcap, retrain, list_robots, get_robot, get_gains, put_gains, start_cycle, stop_robot,
        reset_robot, teach, virtual_force, stream),
    components(schemas(Problem, Health, Settings, DemonstrationInfo, DemonstrationFull, DemonstrationUpload, FromRun,
        ModelInfo, ModelFull, CreateModel, TrainRequest, RunInfo, RunSummary, RobotSummary, RobotDetail,
        StartCycle, Accepted, TeachBody, VirtualForce, contract::Sample, contract::Mode, contract::HealthReport,
        contract::Percentiles, contract::RecordingKind)),
    modifiers(&Security),
    tags((name = "server"), (name = "demonstrations"), (name = "models"), (name = "runs"), (name = "robots"))
)]
pub struct ApiDoc;

async fn openapi_json() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        ApiDoc::openapi().to_json().unwrap_or_default(),
    )
        .into_response()
}

/// The dashboard's files: `/` is index.html. They are embedded in the binary
/// ([`crate::dashboard`]) unless `http.dashboard_dir` names a directory to serve instead;
/// no path leaves it.
async fn dashboard_file(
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

async fn docs_page() -> Html<&'static str> {
    Html(include_str!("docs.html"))
}
