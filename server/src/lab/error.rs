//! The lab's errors: what went wrong, the field to blame and the status class the
//! API answers it with (`http::error` renders it as the one JSON error shape).

use ::http::StatusCode;

/// An error the API answers. Build it with the constructors; `http::error` renders it.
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
    /// When to try again (s), sent as `Retry-After`.
    pub retry_after_s: Option<u64>,
}

/// What handlers return.
pub type ApiResult<T> = Result<T, ApiError>;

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

    /// Tell the client when to try again (`Retry-After`, s).
    pub fn with_retry_after(mut self, seconds: u64) -> Self {
        self.retry_after_s = Some(seconds);
        self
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
