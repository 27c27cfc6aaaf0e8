//! `/api/demonstrations`: upload (CSV or JSON), from a run, list, get, delete.

use super::prelude::*;

/// A demonstration as JSON: times, positions and optionally orientations.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct DemonstrationUpload {
    /// A name for people. Default "demonstration".
    #[serde(default)]
    pub name: Option<String>,
    /// Times, s, strictly increasing.
    pub t: Vec<f64>,
    /// Positions, m, robot base frame, one `[x, y, z]` per time.
    pub p: Vec<[f64; 3]>,
    /// Orientations, unit quaternions `[w, x, y, z]` in the base frame, one per time
    /// (optional): the model then learns the orientation too (docs/control.md).
    #[serde(default)]
    pub q: Option<Vec<[f64; 4]>>,
}

/// A demonstration with its samples.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct DemonstrationFull {
    /// What the list shows.
    #[serde(flatten)]
    pub info: DemonstrationInfo,
    /// Times, s.
    pub t: Vec<f64>,
    /// Positions, m.
    pub p: Vec<[f64; 3]>,
    /// Orientations, unit quaternions `[w, x, y, z]`, when the demonstration has them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q: Option<Vec<[f64; 4]>>,
}

/// Query of `POST /api/demonstrations` with a CSV body.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub(super) struct NameQuery {
    /// A name for people (CSV uploads).
    pub name: Option<String>,
}

pub(super) fn check_name(name: Option<String>) -> ApiResult<String> {
    let name = name.unwrap_or_else(|| "demonstration".into());
    if name.trim().is_empty() || name.len() > 200 || name.chars().any(char::is_control) {
        return Err(ApiError::invalid("name must be 1-200 printable characters").at("name"));
    }
    Ok(name)
}

pub(super) fn check_workspace(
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

pub(super) fn demo_error(e: control::DemoError) -> ApiError {
    use control::DemoError as E;
    let field = match &e {
        E::MissingColumn { name } => Some(format!("line 1, {name}")),
        E::UnexpectedColumn { column, .. } => Some(format!("line 1, column {column}")),
        E::FieldCount { at, .. } | E::TimeNotIncreasing { at, .. } => Some(at.to_string()),
        E::NotANumber { at, column, .. } | E::NonFinite { at, column } => {
            Some(format!("{at}, {column}"))
        }
        E::QuaternionNorm { at, .. } => Some(format!("{at}, qw,qx,qy,qz")),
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
pub(super) async fn create_demonstration(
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
            let demo = Demonstration::from_csv(text).map_err(demo_error)?;
            (check_name(q.name)?, demo, true)
        }
        "application/json" => {
            let up: DemonstrationUpload = parse_json(&b)?;
            let name = check_name(up.name.or(q.name))?;
            let demo = match up.q {
                Some(q) => Demonstration::with_orientation(up.t, up.p, q),
                None => Demonstration::new(up.t, up.p),
            };
            (name, demo.map_err(demo_error)?, false)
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
    check_demonstration(&demo, &state.config.limits)?;
    check_workspace(&demo, csv, &state.config.workspace)?;
    let s = state.clone();
    let info =
        blocking(move || Ok(s.db.insert_demonstration(&name, "upload", None, &demo)?)).await?;
    Ok(created(info))
}

/// A demonstration from a recorded run.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct FromRun {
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
pub(super) async fn demonstration_from_run(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<FromRun>,
) -> ApiResult<Response> {
    let name = check_name(Some(
        req.name.unwrap_or_else(|| format!("run {}", req.run_id)),
    ))?;
    let s = state.clone();
    let info = blocking(move || {
        let (run, rec) = load_run(&s, req.run_id)?;
        let demo = rec.demonstration().map_err(|e| {
            ApiError::invalid(format!("run {} has no usable trajectory: {e}", run.id)).at("run_id")
        })?;
        check_demonstration(&demo, &s.config.limits)?;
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
pub(super) async fn list_demonstrations(
    State(state): State<AppState>,
) -> ApiResult<Json<Vec<DemonstrationInfo>>> {
    blocking(move || Ok(Json(state.db.demonstrations()?))).await
}

/// One demonstration with its samples.
#[utoipa::path(get, path = "/api/demonstrations/{id}", tag = "demonstrations",
    params(("id" = i64, Path, description = "demonstration id")),
    responses((status = 200, body = DemonstrationFull),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub(super) async fn get_demonstration(
    State(state): State<AppState>,
    Id(id): Id,
) -> ApiResult<Json<DemonstrationFull>> {
    blocking(move || {
        let (info, demo) = state
            .db
            .demonstration(id)?
            .ok_or_else(|| ApiError::not_found("demonstration", id))?;
        Ok(Json(DemonstrationFull {
            info,
            t: demo.times().to_vec(),
            p: demo.positions().iter().map(|p| [p.x, p.y, p.z]).collect(),
            q: crate::db::quaternions(&demo),
        }))
    })
    .await
}

/// Deletes a demonstration that no model was trained from.
#[utoipa::path(delete, path = "/api/demonstrations/{id}", tag = "demonstrations",
    params(("id" = i64, Path, description = "demonstration id")),
    responses((status = 204), (status = "4XX", body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
pub(super) async fn delete_demonstration(
    State(state): State<AppState>,
    Id(id): Id,
) -> ApiResult<StatusCode> {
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
