//! API tokens: `POST /api/tokens` makes one (it expires), `GET /api/tokens` lists the
//! caller's, `DELETE /api/tokens/{id}` revokes one (its owner, or an admin any).

use crate::http::error::parse_json;
use crate::http::state::AppState;
use crate::lab::accounts::tokens::{self, Kind, TokenInfo};
use crate::lab::accounts::CurrentUser;
use crate::lab::error::{ApiError, ApiResult};
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of API tokens, merged into the server's router and its document by
/// `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(create, list))
            .routes(routes!(revoke)),
    )
}

#[derive(Deserialize, Default, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TokenRequest {
    #[serde(default)]
    pub label: Option<String>,
    /// Lifetime in days (1 to the server's maximum, 365 unless `--token-max-days`);
    /// the server's default (90 unless `--token-days`) when absent.
    #[serde(default)]
    pub expires_in_days: Option<i64>,
}

/// `POST /api/tokens`
#[utoipa::path(post, path = "/api/tokens", operation_id = "create_token", request_body = TokenRequest,
    responses((status = 201, description = "the token (shown once), its id and expiry"), (status = 422)))]
pub async fn create(
    State(st): State<AppState>,
    user: CurrentUser,
    body: axum::body::Bytes,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    let req: TokenRequest = if body.is_empty() {
        TokenRequest::default()
    } else {
        parse_json(&body)?
    };
    if let Some(l) = &req.label {
        if l.len() > 100 {
            return Err(ApiError::validation("label", "at most 100 characters"));
        }
    }
    let policy = st.config.tokens;
    let days = req.expires_in_days.unwrap_or(policy.default_days);
    if !(1..=policy.max_days).contains(&days) {
        return Err(ApiError::validation(
            "expires_in_days",
            format!("must be 1 to {} days", policy.max_days),
        ));
    }
    if tokens::count_live(&st.db, user.id).await? >= tokens::MAX_TOKENS_PER_USER {
        return Err(ApiError::conflict(format!(
            "at most {} live tokens per user: revoke one first",
            tokens::MAX_TOKENS_PER_USER
        )));
    }
    let (id, token) = tokens::issue(
        &st.db,
        user.id,
        Kind::Token,
        req.label.as_deref(),
        time::Duration::days(days),
    )
    .await?;
    let info = tokens::list(&st.db, user.id)
        .await?
        .into_iter()
        .find(|t| t.id == id);
    Ok((
        StatusCode::CREATED,
        Json(
            serde_json::json!({"id": id, "token": token, "label": req.label,
            "expires_at": info.and_then(|t| t.expires_at)}),
        ),
    ))
}

/// `GET /api/tokens`: the caller's live tokens (never their secrets).
#[utoipa::path(get, path = "/api/tokens", operation_id = "list_tokens", responses((status = 200, body = [TokenInfo])))]
pub async fn list(
    State(st): State<AppState>,
    user: CurrentUser,
) -> ApiResult<Json<Vec<TokenInfo>>> {
    Ok(Json(tokens::list(&st.db, user.id).await?))
}

/// `DELETE /api/tokens/{id}`: the owner, or an admin for anyone's.
#[utoipa::path(delete, path = "/api/tokens/{id}", operation_id = "revoke_token", responses((status = 204), (status = 404)))]
pub async fn revoke(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<StatusCode> {
    let owner = (!user.is_admin()).then_some(user.id);
    if tokens::revoke(&st.db, id, owner).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::not_found("token"))
    }
}
