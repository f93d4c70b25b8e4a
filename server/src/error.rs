//! API errors: every failure answers a JSON body `{"error", "field", "reason"}` with
//! the right status (docs/api.md, "Errors"), never a panic or a bare text page.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;

/// An error the API answers. Build it with the constructors; `IntoResponse` renders it.
#[derive(Debug, Clone)]
pub struct ApiError {
    pub status: StatusCode,
    /// Stable machine code: `validation_failed`, `not_found`, ...
    pub code: &'static str,
    /// The request field to blame (dotted path), when one is.
    pub field: Option<String>,
    /// Why, in words.
    pub reason: String,
    /// Extra keys merged into the body (e.g. the precheck's simulated run).
    pub extra: Option<serde_json::Map<String, serde_json::Value>>,
    /// Sent as `Retry-After` (s) when set.
    pub retry_after_s: Option<u64>,
}

/// What handlers return.
pub type ApiResult<T> = Result<T, ApiError>;

#[derive(Serialize)]
struct Body<'a> {
    error: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    field: Option<&'a str>,
    reason: &'a str,
}

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, reason: impl Into<String>) -> Self {
        Self {
            status,
            code,
            field: None,
            reason: reason.into(),
            extra: None,
            retry_after_s: None,
        }
    }

    /// Attach the field to blame.
    pub fn with_field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }

    /// 422: a field has a bad value.
    pub fn validation(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "validation_failed",
            reason,
        )
        .with_field(field)
    }

    /// 400: the body is not JSON or not the expected shape.
    pub fn bad_request(field: Option<String>, reason: impl Into<String>) -> Self {
        let mut e = Self::new(StatusCode::BAD_REQUEST, "bad_request", reason);
        e.field = field;
        e
    }

    pub fn unauthorized(reason: impl Into<String>) -> Self {
        Self::new(StatusCode::UNAUTHORIZED, "unauthorized", reason)
    }

    pub fn forbidden(reason: impl Into<String>) -> Self {
        Self::new(StatusCode::FORBIDDEN, "forbidden", reason)
    }

    /// 404; also what a caller gets for something that exists but is not theirs.
    pub fn not_found(what: impl Into<String>) -> Self {
        Self::new(
            StatusCode::NOT_FOUND,
            "not_found",
            format!("no such {}", what.into()),
        )
    }

    pub fn conflict(reason: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, "conflict", reason)
    }

    pub fn queue_full(reason: impl Into<String>) -> Self {
        Self::new(StatusCode::TOO_MANY_REQUESTS, "queue_full", reason).with_field("target")
    }

    /// 500: logged with its cause; the client sees a generic reason.
    pub fn internal(cause: impl std::fmt::Display) -> Self {
        tracing::error!("internal error: {cause}");
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "internal server error",
        )
    }
}

impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        Self::internal(format!("database: {e}"))
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.field {
            Some(field) => write!(f, "{} ({field}): {}", self.code, self.reason),
            None => write!(f, "{}: {}", self.code, self.reason),
        }
    }
}

impl std::error::Error for ApiError {}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = Body {
            error: self.code,
            field: self.field.as_deref(),
            reason: &self.reason,
        };
        let mut value = serde_json::to_value(&body).unwrap_or_default();
        if let (Some(extra), Some(obj)) = (self.extra, value.as_object_mut()) {
            obj.extend(extra);
        }
        let mut resp = (self.status, Json(value)).into_response();
        if let Some(s) = self.retry_after_s {
            resp.headers_mut()
                .insert(axum::http::header::RETRY_AFTER, s.into());
        }
        resp
    }
}

impl From<crate::passwords::PasswordError> for ApiError {
    fn from(e: crate::passwords::PasswordError) -> Self {
        match e {
            crate::passwords::PasswordError::Busy(b) => {
                let mut e = Self::new(StatusCode::SERVICE_UNAVAILABLE, "busy", e.to_string());
                e.retry_after_s = Some(b.retry_after_s);
                e
            }
            crate::passwords::PasswordError::Internal(why) => Self::internal(why),
        }
    }
}

/// Parse a JSON body into `T`, naming the field at fault (`controller.lqr.r`).
pub fn parse_json<T: serde::de::DeserializeOwned>(body: &[u8]) -> ApiResult<T> {
    let de = &mut serde_json::Deserializer::from_slice(body);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let field = (path != "." && !path.is_empty()).then_some(path);
        ApiError::bad_request(field, e.inner().to_string())
    })
}
