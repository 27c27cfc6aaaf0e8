//! The REST API under `/api`, one module per resource, and the dashboard's files.
//!
//! [`app`] is the router. Requests pass `auth` (the bearer token), then a handler that reads
//! its input through `extract` (bodies within the limit, JSON naming the bad field, ids) and
//! answers JSON or problem details ([`crate::error`]). Robot routes are queries to the robot's
//! bridge over Zenoh ([`crate::robots`]); the ingest of runs is [`crate::ingest`].

mod auth;
mod demonstrations;
mod extract;
mod files;
mod log;
mod models;
mod openapi;
mod robots;
mod runs;
mod settings;
mod stream;

pub use auth::{SESSION_COOKIE, SessionState, Sessions, TOKEN_POLL, Tickets, Token};
pub use models::TrainRequest;
pub use openapi::ApiDoc;
pub use runs::retrain_run;

use prelude::*;

/// What every module of the API imports.
mod prelude {
    pub(super) use crate::config::ServerConfig;
    pub(super) use crate::dashboard;
    pub(super) use crate::db::{Db, DemonstrationInfo, ModelInfo, NewModel, RunInfo, RunSummary};
    pub(super) use crate::error::{ApiError, ApiResult, Problem};
    pub(super) use crate::record::RecordingExt;
    pub(super) use crate::record::{self, Recording};
    pub(super) use crate::robots::{CommandError, Ingest, RobotSummary, Robots, mode_of};
    pub(super) use axum::body::Bytes;
    pub(super) use axum::extract::rejection::{BytesRejection, QueryRejection};
    pub(super) use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
    pub(super) use axum::extract::{
        ConnectInfo, FromRequest, FromRequestParts, Path, Query, Request, State,
    };
    pub(super) use axum::http::request::Parts;
    pub(super) use axum::http::{HeaderMap, Method, StatusCode, header};
    pub(super) use axum::middleware::Next;
    pub(super) use axum::response::{Html, IntoResponse, Response};
    pub(super) use axum::routing::{get, post};
    pub(super) use axum::{Json, Router};
    pub(super) use contract::{
        Command, CycleAction, CycleRequest, Mode, RecordingKind, RobotId, TeachAction,
        TeachRequest, Topic, VirtualForceRequest,
    };
    pub(super) use control::{ControllerParams, Demonstration, DmpModel, DmpParams, TrainOptions};
    pub(super) use serde::de::DeserializeOwned;
    pub(super) use serde::{Deserialize, Serialize};
    pub(super) use std::net::SocketAddr;
    pub(super) use std::path::PathBuf;
    pub(super) use std::sync::Arc;
    pub(super) use std::sync::atomic::{AtomicBool, Ordering};
    pub(super) use std::time::Duration;
    pub(super) use tokio::sync::mpsc;
    pub(super) use utoipa::{IntoParams, OpenApi, ToSchema};

    pub(super) use super::AppState;
    pub(super) use super::{
        auth::*, demonstrations::*, extract::*, files::*, models::*, openapi::*, robots::*,
        runs::*, settings::*, stream::*,
    };
}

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
    pub token: Token,
    /// Where the MCAP files are.
    pub runs_dir: PathBuf,
    /// Retrain automatically after a cycle in which the user intervened.
    pub auto_retrain: AtomicBool,
    /// To the ingest task.
    pub ingest: mpsc::Sender<Ingest>,
    /// Single-use tickets for URLs a browser opens (the stream, downloads).
    pub tickets: Arc<Tickets>,
    /// Browser sessions (`POST /api/session`).
    pub sessions: Sessions,
    /// Stream clients connected now (at most `limits.stream_clients`).
    pub stream_clients: std::sync::atomic::AtomicUsize,
    /// Trainings running now (at most `limits.trainings`).
    pub trainings: std::sync::atomic::AtomicUsize,
    /// The path of the model each robot was last given, for the live Foxglove view.
    pub demonstrated: Arc<crate::foxglove::DemonstratedPaths>,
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
        .route("/docs.js", get(docs_script))
        .route("/docs.css", get(docs_style))
        .route("/tickets", post(create_ticket))
        .route(
            "/session",
            post(create_session).get(get_session).delete(delete_session),
        )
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
        .route("/robots/{id}/teleop", post(teleop))
        .route("/robots/{id}/stream", get(stream))
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "no such endpoint") });
    Router::new()
        .nest("/api", api)
        .fallback(get(dashboard_file))
        .layer(axum::middleware::from_fn_with_state(state.clone(), auth))
        .layer(axum::middleware::from_fn_with_state(state.clone(), guard))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            security_headers,
        ))
        .layer(axum::middleware::from_fn(log::request))
        .layer(axum::extract::DefaultBodyLimit::max(
            state.config.http.body_limit,
        ))
        .with_state(state)
}
