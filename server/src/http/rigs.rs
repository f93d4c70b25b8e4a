//! Rigs over HTTP: listing them and opening their queue or bringing one back
//! online (docs/api.md, "Rigs").

use crate::http::error::parse_json;
use crate::http::state::AppState;
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::rigs::{self, RigView};
use axum::extract::{Path, State};
use axum::Json;
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of rigs, merged into the server's router and its document by
/// `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(list))
            .routes(routes!(patch)),
    )
}

/// `GET /api/rigs`
#[utoipa::path(get, path = "/api/rigs", responses((status = 200, body = [RigView])))]
pub async fn list(State(st): State<AppState>, _user: CurrentUser) -> ApiResult<Json<Vec<RigView>>> {
    let mut out = Vec::new();
    for rig in st.rigs.all() {
        out.push(rigs::view(&st.db, &rig).await?);
    }
    Ok(Json(out))
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RigPatch {
    pub open_queue: Option<bool>,
    /// `true` brings an offline rig back (after someone looked at it).
    pub online: Option<bool>,
}

/// `PATCH /api/rigs/{name}`
#[utoipa::path(patch, path = "/api/rigs/{name}", request_body = RigPatch, responses((status = 200, body = RigView)))]
pub async fn patch(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(name): Path<String>,
    body: axum::body::Bytes,
) -> ApiResult<Json<RigView>> {
    user.require(Role::Instructor)?;
    let rig = st
        .rigs
        .get(&name)
        .ok_or_else(|| ApiError::not_found("rig"))?;
    let req: RigPatch = parse_json(&body)?;
    if let Some(open) = req.open_queue {
        rigs::set_open_queue(&st.db, &name, open).await?;
    }
    if req.online == Some(true) {
        rigs::bring_online(&st.db, &rig).await?;
    }
    st.rigs.wake(&name);
    Ok(Json(rigs::view(&st.db, &rig).await?))
}
