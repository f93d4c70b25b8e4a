//! The one JSON error shape: every failure answers `{"error", "field", "reason"}`
//! with the right status (docs/api.md, "Errors"), never a panic or a bare text page.

use crate::lab::error::{ApiError, ApiResult};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;

#[derive(Serialize)]
struct Body<'a> {
    error: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    field: Option<&'a str>,
    reason: &'a str,
}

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

/// Parse a JSON body into `T`, naming the field at fault (`controller.lqr.r`).
pub fn parse_json<T: serde::de::DeserializeOwned>(body: &[u8]) -> ApiResult<T> {
    let de = &mut serde_json::Deserializer::from_slice(body);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let field = (path != "." && !path.is_empty()).then_some(path);
        ApiError::bad_request(field, e.inner().to_string())
    })
}
