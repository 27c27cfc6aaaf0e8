//! Reading requests: bodies within the limit, JSON with the path of a bad field, query
//! strings, ids; running blocking work off the async threads.

use super::prelude::*;

pub(super) fn body(b: Result<Bytes, BytesRejection>, limit: usize) -> ApiResult<Bytes> {
    match b {
        Ok(b) => Ok(b),
        Err(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => Err(ApiError::limited(
            StatusCode::PAYLOAD_TOO_LARGE,
            "http.body_limit",
            format!("the request body is larger than {limit} bytes (http.body_limit)"),
        )
        .at("body")),
        Err(e) => {
            Err(ApiError::bad_request(format!("the request body cannot be read: {e}")).at("body"))
        }
    }
}

/// The query string, or a problem naming what is wrong in it.
pub(super) fn query<T>(q: Result<Query<T>, QueryRejection>) -> ApiResult<T> {
    q.map(|Query(q)| q)
        .map_err(|e| ApiError::invalid(format!("query string: {}", e.body_text())).at("query"))
}

pub(super) fn content_type(headers: &HeaderMap) -> String {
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

pub(super) fn require_json(headers: &HeaderMap) -> ApiResult<()> {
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
pub(super) fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> ApiResult<T> {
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

pub(super) fn json_body<T: DeserializeOwned>(
    headers: &HeaderMap,
    b: Result<Bytes, BytesRejection>,
    limit: usize,
) -> ApiResult<T> {
    let b = body(b, limit)?;
    require_json(headers)?;
    parse_json(&b)
}

pub(super) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::internal(format!("worker: {e}")))?
}

/// Set when dropped: a handler holds it while a worker runs, so the worker learns that the
/// request went away (the client disconnected) and stops.
#[derive(Default)]
pub(super) struct CancelOnDrop(Arc<AtomicBool>);

impl CancelOnDrop {
    /// The flag the worker reads.
    pub(super) fn flag(&self) -> Arc<AtomicBool> {
        self.0.clone()
    }
}

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

pub(super) fn created<T: Serialize>(value: T) -> Response {
    (StatusCode::CREATED, Json(value)).into_response()
}

/// A JSON body: `Content-Type: application/json`, within `http.body_limit`, an object,
/// parsed with the path of a bad field in the problem's `field`.
pub(super) struct JsonBody<T>(pub(super) T);

impl<T: DeserializeOwned> FromRequest<AppState> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let headers = req.headers().clone();
        let b = Bytes::from_request(req, state).await;
        json_body(&headers, b, state.config.http.body_limit).map(JsonBody)
    }
}

/// A stored object's id from the path: a positive integer, or 404 naming it.
pub(super) struct Id(pub(super) i64);

impl FromRequestParts<AppState> for Id {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let text = path_id(parts, state).await?;
        parse_id(&text).map(Id)
    }
}

/// A robot id from the path: 1-64 of `[A-Za-z0-9_-]`, or 404 naming it.
pub(super) struct RobotPath(pub(super) RobotId);

impl FromRequestParts<AppState> for RobotPath {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let text = path_id(parts, state).await?;
        robot_id(&text).map(RobotPath)
    }
}

/// The `{id}` segment of the path, as text.
async fn path_id(parts: &mut Parts, state: &AppState) -> ApiResult<String> {
    let Path(text) = Path::<String>::from_request_parts(parts, state)
        .await
        .map_err(|e| ApiError::new(StatusCode::NOT_FOUND, e.body_text()).at("id"))?;
    Ok(text)
}

/// A stored object's id: a positive integer.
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

/// A robot id.
fn robot_id(id: &str) -> ApiResult<RobotId> {
    RobotId::new(id).map_err(|_| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            format!("`{id}` is not a robot id (1-64 of A-Z a-z 0-9 _ -)"),
        )
        .at("id")
    })
}
