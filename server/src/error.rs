//! Errors as RFC 9457 problem details (`application/problem+json`): a status, a title, what
//! is wrong in `detail`, and where in `field` (a JSON path, a CSV line, a parameter name).

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

/// The body of every error answer.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Problem {
    /// Always `about:blank`: the status says the class, `title` and `detail` the rest.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The HTTP status's reason, e.g. "Unprocessable Content".
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What is wrong, in one sentence.
    pub detail: String,
    /// Where: a field path (`stiffness.k_max`), a CSV line (`line 7`), a path segment.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// The configuration key of the limit that refused the request (`limits.stream_clients`,
    /// `http.body_limit`, ...), when a limit did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<String>,
}

/// An error answer of the API.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    /// Its status.
    pub status: StatusCode,
    /// What is wrong.
    pub detail: String,
    /// Where.
    pub field: Option<String>,
    /// The limit's configuration key, when a limit refused.
    pub limit: Option<String>,
    /// When to try again, s: sent as `Retry-After` (a 429 or a 503 that will pass).
    pub retry_after_s: Option<u32>,
}

impl ApiError {
    /// An error with `status` and `detail`.
    pub fn new(status: StatusCode, detail: impl Into<String>) -> Self {
        Self {
            status,
            detail: detail.into(),
            field: None,
            limit: None,
            retry_after_s: None,
        }
    }

    /// 429: the limit `key` is reached for now; try again after `retry_after_s` seconds.
    pub fn too_many(key: &'static str, detail: impl Into<String>, retry_after_s: u32) -> Self {
        Self {
            retry_after_s: Some(retry_after_s),
            ..Self::limited(StatusCode::TOO_MANY_REQUESTS, key, detail)
        }
    }

    /// Refused by the configured limit `key` (its value and what was asked in `detail`).
    pub fn limited(status: StatusCode, key: &'static str, detail: impl Into<String>) -> Self {
        Self {
            limit: Some(key.to_string()),
            ..Self::new(status, detail)
        }
    }

    /// Names where the problem is.
    pub fn at(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }

    /// 400: the request cannot be read (syntax, encoding, missing body).
    pub fn bad_request(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, detail)
    }

    /// 422: the request is well formed but its content is not acceptable.
    pub fn invalid(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, detail)
    }

    /// 404 for the resource `what` with `id`.
    pub fn not_found(what: &str, id: impl std::fmt::Display) -> Self {
        Self::new(StatusCode::NOT_FOUND, format!("no {what} with id {id}")).at("id")
    }

    /// 409: the request conflicts with the current state (a cycle runs, say).
    pub fn conflict(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, detail)
    }

    /// 500 for a failure of ours (storage); the detail says which operation failed.
    pub fn internal(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, detail)
    }

    /// The problem body.
    pub fn problem(&self) -> Problem {
        Problem {
            kind: "about:blank",
            title: self
                .status
                .canonical_reason()
                .unwrap_or("Error")
                .to_string(),
            status: self.status.as_u16(),
            detail: self.detail.clone(),
            field: self.field.clone(),
            limit: self.limit.clone(),
        }
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.field {
            Some(field) => write!(f, "{} ({field}): {}", self.status, self.detail),
            None => write!(f, "{}: {}", self.status, self.detail),
        }
    }
}

impl std::error::Error for ApiError {}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::to_vec(&self.problem()).unwrap_or_default();
        let mut response = (self.status, body).into_response();
        response.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        if let Some(s) = self.retry_after_s {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        response
    }
}

impl From<rusqlite::Error> for ApiError {
    fn from(e: rusqlite::Error) -> Self {
        ApiError::internal(format!("storage: {e}"))
    }
}

/// The API's result type.
pub type ApiResult<T> = Result<T, ApiError>;
