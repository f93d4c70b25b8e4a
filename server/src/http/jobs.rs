//! Jobs over HTTP: submission, reading, cancelling and the recordings (docs/api.md,
//! "Jobs").

use crate::http::state::AppState;
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::jobs::{
    self, access, design, precheck, runner, store, submission, view, JobStatus,
};
use axum::extract::{Path, Query, State};
use axum::http::header::{CONTENT_TYPE, LOCATION};
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;
use submission::Target;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of jobs and their recordings, merged into the server's router and its document by
/// `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(submit, list))
            .routes(routes!(get))
            .routes(routes!(cancel))
            .routes(routes!(recording_csv))
            .routes(routes!(recording_json)),
    )
}

/// Longest accepted `Idempotency-Key`.
const MAX_KEY_LEN: usize = 128;

fn idempotency_key(headers: &HeaderMap) -> ApiResult<Option<String>> {
    let Some(v) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let s = v
        .to_str()
        .ok()
        .filter(|s| {
            !s.is_empty() && s.len() <= MAX_KEY_LEN && s.bytes().all(|b| b.is_ascii_graphic())
        })
        .ok_or_else(|| {
            ApiError::validation(
                "Idempotency-Key",
                format!("must be 1 to {MAX_KEY_LEN} printable characters"),
            )
        })?;
    Ok(Some(s.to_string()))
}

/// `POST /api/jobs`
#[utoipa::path(post, path = "/api/jobs", request_body(content = Object, description = "see docs/api.md"),
    responses((status = 201, description = "queued"), (status = 200, description = "idempotent repeat"),
              (status = 400), (status = 401), (status = 422), (status = 429)))]
pub async fn submit(
    State(st): State<AppState>,
    user: CurrentUser,
    headers: HeaderMap,
    body: axum::body::Bytes,
) -> ApiResult<Response> {
    let key = idempotency_key(&headers)?;
    let sub = submission::parse(&body, &st.rigs.names())?;
    let (params, limit) = match &sub.target {
        Target::Virtual => (runner::virtual_params(), st.config.queued_limit_virtual),
        Target::Rig(name) => {
            let rig = st
                .rigs
                .get(name)
                .ok_or_else(|| ApiError::validation("target", "unknown rig"))?;
            (rig.params(), st.config.queued_limit_rig)
        }
    };
    let (configuration, controller, p2) =
        (sub.configuration, sub.controller.clone(), params.clone());
    let designed =
        tokio::task::spawn_blocking(move || design::resolve(&p2, configuration, &controller))
            .await
            .map_err(ApiError::internal)??;
    if let Target::Rig(name) = &sub.target {
        precheck::check(name, &params, &sub, &designed).await?;
    }
    let (id, status) =
        match store::insert(&st.db, user.id, &sub, &designed, key.as_deref(), limit).await? {
            store::Inserted::New(id) => (id, StatusCode::CREATED),
            store::Inserted::Existing(id) => (id, StatusCode::OK),
        };
    // The answer shows the job as committed (`queued`): read it before the runner
    // can pick it up, so the status a client sees first never depends on a race.
    let job = view::job_value(&st, id)
        .await?
        .ok_or_else(|| ApiError::internal("job vanished"))?;
    if status == StatusCode::CREATED {
        match &sub.target {
            Target::Virtual => runner::spawn_virtual(st.lab.clone(), id),
            Target::Rig(name) => st.rigs.wake(name),
        }
    }
    let mut resp = (status, Json(job)).into_response();
    if let Ok(v) = HeaderValue::from_str(&format!("/api/jobs/{id}")) {
        resp.headers_mut().insert(LOCATION, v);
    }
    Ok(resp)
}

#[derive(Deserialize)]
pub struct ListQuery {
    pub status: Option<String>,
    pub after: Option<String>,
    pub limit: Option<String>,
}

/// `GET /api/jobs?status=S&after=ID&limit=N`: newest first, a page at a time (the
/// next page's cursor in `Link` and `X-Next-After`, docs/api.md "Pages").
#[utoipa::path(get, path = "/api/jobs", responses((status = 200)))]
pub async fn list(
    State(st): State<AppState>,
    user: CurrentUser,
    Query(q): Query<ListQuery>,
) -> ApiResult<Response> {
    let status = q
        .status
        .as_deref()
        .map(str::parse::<JobStatus>)
        .transpose()
        .map_err(|e| ApiError::validation("status", e.to_string()))?;
    let page = crate::http::page::Page::parse(q.after.as_deref(), q.limit.as_deref(), 100, 1000)?;
    let who = match user.role {
        Role::Admin => store::Visible::All,
        Role::Instructor => store::Visible::Teaching(user.id),
        Role::Student => store::Visible::Own(user.id),
    };
    let mut rows = store::list(&st.db, who, status, page.after, page.fetch()).await?;
    let next = page.cut(&mut rows, |r| r.id);
    let mut out = Vec::with_capacity(rows.len());
    for r in &rows {
        out.push(view::job_json(&st, r).await?);
    }
    let query = crate::http::page::query_string([("status", q.status.as_deref())]);
    Ok(page.respond(out, next, "/api/jobs", &query))
}

/// `GET /api/jobs/{id}`
#[utoipa::path(get, path = "/api/jobs/{id}", responses((status = 200), (status = 404)))]
pub async fn get(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<serde_json::Value>> {
    let job = access::visible_job(&st.db, &user, id).await?;
    Ok(Json(view::job_json(&st, &job).await?))
}

/// `POST /api/jobs/{id}/cancel`
#[utoipa::path(post, path = "/api/jobs/{id}/cancel", responses((status = 200), (status = 404), (status = 409)))]
pub async fn cancel(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<serde_json::Value>> {
    let job = access::visible_job(&st.db, &user, id).await?;
    jobs::cancel(&st, &user, &job).await?;
    let job = access::visible_job(&st.db, &user, id).await?;
    Ok(Json(view::job_json(&st, &job).await?))
}

/// `GET /api/jobs/{id}/recording.csv`
#[utoipa::path(get, path = "/api/jobs/{id}/recording.csv", responses((status = 200, content_type = "text/csv"), (status = 404)))]
pub async fn recording_csv(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Response> {
    access::visible_job(&st.db, &user, id).await?;
    let (_, csv) = store::recording_texts(&st.db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("recording (yet)"))?;
    Ok(([(CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}

/// `GET /api/jobs/{id}/recording.json`
#[utoipa::path(get, path = "/api/jobs/{id}/recording.json", responses((status = 200, content_type = "application/json"), (status = 404)))]
pub async fn recording_json(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Response> {
    access::visible_job(&st.db, &user, id).await?;
    let side = store::recording_sidecar(&st.db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("recording (yet)"))?;
    Ok(([(CONTENT_TYPE, "application/json")], side).into_response())
}
