//! The grading API (docs/grading.md, "API"): assignments per course (versioned),
//! attempts (a student's job submitted to an assignment, refused when late or over
//! the limit), grades (computed as soon as the job ends, re-grading keeps the
//! history) and the gradebook per assignment and per student, with CSV export.

use crate::http::error::parse_json;
use crate::http::page::Page;
use crate::http::state::AppState;
use crate::lab::accounts::{users, CurrentUser, Role};
use crate::lab::courses::{self, CourseAccess as Access};
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::events;
use crate::lab::grading::gradebook::{self, Policy};
use crate::lab::grading::store::{self as gdb, AttemptRow, NewGrade, Reserve};
use crate::lab::jobs::{self, JobStatus};
use axum::extract::{Path, Query, State};
use axum::http::header::CONTENT_TYPE;
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use grading::assignment::{Assignment, RunsOn};
use grading::metrics::StopInfo;
use serde::Deserialize;
use serde_json::{json, Value};
use std::time::Duration;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Longest a grader waits for its attempt's job (a rig queue can be long).
const GRADER_WAIT: Duration = Duration::from_secs(24 * 3600);

/// The grading routes, merged into the server's router and its document by
/// `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(create, list))
            .routes(routes!(get_one, update, set_policy))
            .routes(routes!(regrade))
            .routes(routes!(submit, list_attempts))
            .routes(routes!(gradebook_json))
            .routes(routes!(gradebook_csv))
            .routes(routes!(student_grades))
            .routes(routes!(student_grades_csv)),
    )
}

/// 404 unless the caller may see the course (member, instructor, admin).
async fn access(st: &AppState, user: &CurrentUser, course_id: i64) -> ApiResult<Access> {
    courses::access(&st.db, user, course_id).await
}

async fn manage(st: &AppState, user: &CurrentUser, course_id: i64) -> ApiResult<()> {
    match access(st, user, course_id).await? {
        Access::Manage => Ok(()),
        Access::Member => Err(ApiError::forbidden(
            "only the course's instructor or an admin manages its assignments",
        )),
    }
}

/// The assignment, if visible to the caller (else 404), and the caller's access.
async fn visible(
    st: &AppState,
    user: &CurrentUser,
    id: i64,
) -> ApiResult<(gdb::AssignmentRow, Access)> {
    let a = gdb::get(&st.db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("assignment"))?;
    // Someone who may not see the course may not learn the assignment exists; any
    // other failure (the database) stays what it is.
    let acc = match access(st, user, a.course_id).await {
        Err(e) if e.status == StatusCode::NOT_FOUND => Err(ApiError::not_found("assignment")),
        r => r,
    }?;
    Ok((a, acc))
}

/// An assignment spec from a body: TOML when the content type says so, else JSON.
fn parse_spec(headers: &HeaderMap, body: &[u8]) -> ApiResult<Assignment> {
    let ct = headers
        .get(CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let text = std::str::from_utf8(body)
        .map_err(|_| ApiError::bad_request(None, "the body is not UTF-8 text"))?;
    let r = if ct.contains("toml") {
        Assignment::from_toml(text)
    } else {
        Assignment::from_json(text)
    };
    r.map_err(|e| ApiError::validation(e.field, e.reason))
}

#[derive(Deserialize)]
struct PolicyQuery {
    gradebook: Option<String>,
    policy: Option<String>,
}

fn policy_of(q: &PolicyQuery, default: Policy) -> ApiResult<Policy> {
    match q.gradebook.as_deref().or(q.policy.as_deref()) {
        None => Ok(default),
        Some(s) => s.parse().map_err(|e: gradebook::UnknownPolicy| {
            ApiError::validation("gradebook", e.to_string())
        }),
    }
}

async fn assignment_view(st: &AppState, a: &gdb::AssignmentRow) -> ApiResult<Value> {
    let versions = gdb::versions(&st.db, a.id).await?;
    Ok(json!({
        "id": a.id, "course_id": a.course_id, "version": a.version,
        "gradebook": a.policy.as_str(), "created_at": a.created_at,
        "spec": a.spec, "versions": versions,
        "links": {
            "attempts": format!("/api/assignments/{}/attempts", a.id),
            "gradebook": format!("/api/assignments/{}/gradebook", a.id),
            "gradebook_csv": format!("/api/assignments/{}/gradebook.csv", a.id),
        },
    }))
}

/// `POST /api/courses/{id}/assignments` — the course's instructor, admin. Body: the
/// assignment as JSON, or as TOML with `Content-Type: application/toml`;
/// `?gradebook=best|last`.
#[utoipa::path(post, path = "/api/courses/{id}/assignments", request_body(content = Object, description = "the assignment (JSON, or TOML with Content-Type: application/toml); see docs/grading.md"), params(("gradebook" = Option<String>, Query, description = "best | last")), responses((status = 201, description = "the assignment"), (status = 403), (status = 404), (status = 422)))]
async fn create(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(course_id): Path<i64>,
    Query(q): Query<PolicyQuery>,
    headers: HeaderMap,
    body: axum::body::Bytes,
) -> ApiResult<Response> {
    user.require(Role::Instructor)?;
    manage(&st, &user, course_id).await?;
    let spec = parse_spec(&headers, &body)?;
    let policy = policy_of(&q, Policy::Best)?;
    let id = gdb::insert(&st.db, course_id, user.id, &spec, policy).await?;
    let a = gdb::get(&st.db, id)
        .await?
        .ok_or_else(|| ApiError::internal("assignment vanished"))?;
    Ok((StatusCode::CREATED, Json(assignment_view(&st, &a).await?)).into_response())
}

/// `GET /api/courses/{id}/assignments` — members, the instructor, admin.
#[utoipa::path(get, path = "/api/courses/{id}/assignments", responses((status = 200, description = "the course's assignments"), (status = 404)))]
async fn list(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(course_id): Path<i64>,
) -> ApiResult<Json<Vec<Value>>> {
    access(&st, &user, course_id).await?;
    let mut out = Vec::new();
    for a in gdb::list_for_course(&st.db, course_id).await? {
        out.push(assignment_view(&st, &a).await?);
    }
    Ok(Json(out))
}

/// `GET /api/assignments/{id}`
#[utoipa::path(get, path = "/api/assignments/{id}", responses((status = 200, description = "the assignment with its versions"), (status = 404)))]
async fn get_one(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<Value>> {
    let (a, _) = visible(&st, &user, id).await?;
    Ok(Json(assignment_view(&st, &a).await?))
}

/// `PUT /api/assignments/{id}` — a new version (JSON or TOML body). Existing
/// grades keep their version; `POST .../regrade` grades again with this one.
#[utoipa::path(put, path = "/api/assignments/{id}", request_body(content = Object, description = "the new version (JSON or TOML)"), responses((status = 200, description = "the new version"), (status = 403), (status = 404), (status = 422)))]
async fn update(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    headers: HeaderMap,
    body: axum::body::Bytes,
) -> ApiResult<Json<Value>> {
    let (a, acc) = visible(&st, &user, id).await?;
    if acc != Access::Manage {
        return Err(ApiError::forbidden(
            "only the course's instructor or an admin edits it",
        ));
    }
    let spec = parse_spec(&headers, &body)?;
    gdb::add_version(&st.db, id, user.id, &spec).await?;
    let a = gdb::get(&st.db, a.id)
        .await?
        .ok_or_else(|| ApiError::internal("assignment vanished"))?;
    Ok(Json(assignment_view(&st, &a).await?))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyBody {
    gradebook: Policy,
}

/// `PATCH /api/assignments/{id}` with `{"gradebook": "best" | "last"}`.
#[utoipa::path(patch, path = "/api/assignments/{id}", request_body(content = Object, description = "{\"gradebook\": \"best\" | \"last\"}"), responses((status = 200), (status = 403), (status = 404), (status = 422)))]
async fn set_policy(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    body: axum::body::Bytes,
) -> ApiResult<Json<Value>> {
    let (a, acc) = visible(&st, &user, id).await?;
    if acc != Access::Manage {
        return Err(ApiError::forbidden(
            "only the course's instructor or an admin edits it",
        ));
    }
    let b: PolicyBody = parse_json(&body)?;
    gdb::set_policy(&st.db, a.id, b.gradebook).await?;
    // Another attempt may count now: the LMS gets the scores that changed.
    if crate::lab::lti::ags::queue_assignment(&st.db, a.id).await? > 0 {
        st.lti.passback.notify_one();
    }
    let a = gdb::get(&st.db, a.id)
        .await?
        .ok_or_else(|| ApiError::internal("assignment vanished"))?;
    Ok(Json(assignment_view(&st, &a).await?))
}

/// `POST /api/assignments/{id}/regrade` — grade every finished attempt again with
/// the current version; earlier grades stay in each attempt's history.
#[utoipa::path(post, path = "/api/assignments/{id}/regrade", responses((status = 200, description = "the attempts graded again"), (status = 403), (status = 404)))]
async fn regrade(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<Value>> {
    let (a, acc) = visible(&st, &user, id).await?;
    if acc != Access::Manage {
        return Err(ApiError::forbidden(
            "only the course's instructor or an admin re-grades",
        ));
    }
    let ids = gdb::finished(&st.db, a.id).await?;
    for &t in &ids {
        grade_attempt(&st, t, false).await?;
    }
    Ok(Json(
        json!({"assignment_id": a.id, "version": a.version, "regraded": ids.len()}),
    ))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AttemptBody {
    /// As in `POST /api/jobs`: `{"gains": ...}`, `{"poles": ...}` or `{"lqr": ...}`.
    controller: Value,
    /// The rig, for assignments that run on one (default: the first rig).
    #[serde(default)]
    target: Option<String>,
}

/// `POST /api/assignments/{id}/attempts` — a student of the course submits a
/// controller; the job runs the assignment's experiment. Refused (409, with the
/// field and the reason) after the deadline or when the attempts are used up.
#[utoipa::path(post, path = "/api/assignments/{id}/attempts", request_body(content = Object, description = "{controller} (the assignment sets the experiment)"), responses((status = 201, description = "the attempt and its job"), (status = 404), (status = 409, description = "late or out of attempts"), (status = 422)))]
async fn submit(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    body: axum::body::Bytes,
) -> ApiResult<Response> {
    let (a, acc) = visible(&st, &user, id).await?;
    if acc != Access::Member || user.role != Role::Student {
        return Err(ApiError::forbidden(
            "only the course's students submit attempts",
        ));
    }
    let b: AttemptBody = parse_json(&body)?;
    let spec = &a.spec;
    let now = time::OffsetDateTime::now_utc();
    if spec.is_late(now) {
        let d = spec.deadline.map(crate::db::fmt_time).unwrap_or_default();
        return Err(
            ApiError::conflict(format!("late: the deadline {d} has passed")).with_field("deadline"),
        );
    }
    let (attempt_id, number) =
        match gdb::reserve_attempt(&st.db, a.id, user.id, spec.max_attempts).await? {
            Reserve::Reserved { attempt_id, number } => (attempt_id, number),
            Reserve::OverLimit { used } => {
                return Err(ApiError::conflict(format!(
                    "over the limit: {used} of {} attempts used",
                    spec.max_attempts.unwrap_or(0)
                ))
                .with_field("max_attempts"))
            }
        };
    let job = match create_job(&st, &user, spec, b).await {
        Ok(job) => job,
        Err(e) => {
            gdb::drop_attempt(&st.db, attempt_id).await?;
            return Err(e);
        }
    };
    let job_id = job["id"]
        .as_i64()
        .ok_or_else(|| ApiError::internal("the job has no id"))?;
    gdb::link_job(&st.db, attempt_id, job_id).await?;
    spawn_grader(st.clone(), attempt_id, job_id);
    let att = gdb::attempt(&st.db, attempt_id)
        .await?
        .ok_or_else(|| ApiError::internal("attempt vanished"))?;
    let mut v = attempt_view(&st, &att).await?;
    v["number"] = json!(number);
    v["job"] = job;
    Ok((StatusCode::CREATED, Json(v)).into_response())
}

/// Submit the assignment's experiment with the student's controller through the
/// job API (same validation, design, rig precheck and queue as `POST /api/jobs`).
async fn create_job(
    st: &AppState,
    user: &CurrentUser,
    spec: &Assignment,
    b: AttemptBody,
) -> ApiResult<Value> {
    let target = match spec.runs_on {
        RunsOn::Virtual => "virtual".to_string(),
        // The rig job is simulated on the rig's model before it runs (the job
        // API's mandatory precheck): that is the "virtual first" step.
        RunsOn::Rig | RunsOn::VirtualThenRig => match b.target {
            Some(t) => t,
            None => st
                .rigs
                .names()
                .into_iter()
                .next()
                .ok_or_else(|| ApiError::validation("target", "this server has no rig"))?,
        },
    };
    let mut body = json!({
        "target": target,
        "configuration": spec.configuration.name(),
        "controller": b.controller,
        "reference": spec.reference,
        "duration_s": spec.duration_s,
    });
    // The simulator applies the assignment's disturbance; the rigs cannot (the
    // grade then notes it).
    if let (Some(d), "virtual") = (&spec.disturbance, target.as_str()) {
        body["disturbances"] = json!([d]);
    }
    let resp = crate::http::jobs::submit(
        State(st.clone()),
        user.clone(),
        HeaderMap::new(),
        axum::body::Bytes::from(body.to_string()),
    )
    .await?;
    let bytes = axum::body::to_bytes(resp.into_body(), 16 << 20)
        .await
        .map_err(ApiError::internal)?;
    serde_json::from_slice(&bytes).map_err(ApiError::internal)
}

/// Grade the attempt as soon as its job ends (on the lab's job-end event). Reads
/// never grade: a restart loses these tasks, and `resume_grading` starts them again.
fn spawn_grader(st: AppState, attempt_id: i64, job_id: i64) {
    // Subscribed before the job's row is read: its end cannot fall between.
    let mut ends = st.events.subscribe_job_ends();
    tokio::spawn(async move {
        let deadline = tokio::time::Instant::now() + GRADER_WAIT;
        loop {
            match jobs::store::get(&st.db, job_id).await {
                Ok(Some(j)) if j.is_terminal() => break,
                Ok(Some(_)) => {}
                Ok(None) => return,
                Err(e) => {
                    tracing::error!("grading attempt {attempt_id}: {e}");
                    return;
                }
            }
            // `None`: lagged behind the events, so read the row again.
            match events::wait_job_end(&mut ends, job_id, deadline).await {
                Some(true) => break,
                Some(false) => return,
                None => {}
            }
        }
        if let Err(e) = grade_attempt(&st, attempt_id, true).await {
            tracing::error!("grading attempt {attempt_id}: {e}");
        }
    });
}

/// At start-up: every attempt without a grade gets its grader again (those whose
/// job ended while the server was down are graded at once).
pub async fn resume_grading(st: &AppState) -> ApiResult<usize> {
    let pending = gdb::pending(&st.db).await?;
    let n = pending.len();
    for (attempt_id, job_id) in pending {
        spawn_grader(st.clone(), attempt_id, job_id);
    }
    Ok(n)
}

/// Grade one attempt with its assignment's current version. `first` grades only an
/// attempt without a grade (the automatic path); a re-grade adds a row.
async fn grade_attempt(st: &AppState, attempt_id: i64, first: bool) -> ApiResult<()> {
    let att = gdb::attempt(&st.db, attempt_id)
        .await?
        .ok_or_else(|| ApiError::not_found("attempt"))?;
    let Some(job_id) = att.job_id else {
        return Ok(());
    };
    let job = jobs::store::get(&st.db, job_id)
        .await?
        .ok_or_else(|| ApiError::internal("the attempt's job vanished"))?;
    if !job.is_terminal() {
        return Ok(());
    }
    let a = gdb::get(&st.db, att.assignment_id)
        .await?
        .ok_or_else(|| ApiError::internal("assignment vanished"))?;
    let mut g = NewGrade {
        version: a.version,
        report: None,
        error: None,
        note: None,
    };
    let rec = if job.status == JobStatus::Done {
        jobs::store::recording(&st.db, job_id).await?
    } else {
        None
    };
    match rec {
        None => {
            g.error = Some(match job.status {
                JobStatus::Done => "the job has no recording".to_string(),
                s => format!(
                    "the job ended {s}{}",
                    job.error
                        .as_deref()
                        .map(|e| format!(": {e}"))
                        .unwrap_or_default()
                ),
            });
        }
        Some(rec) => {
            let stop = job
                .stopped_json
                .as_deref()
                .and_then(|s| serde_json::from_str::<Value>(s).ok())
                .map(|v| StopInfo {
                    t: v["t"].as_f64(),
                    reason: v["reason"].as_str().unwrap_or("unknown").to_string(),
                });
            let params = match st.rigs.get(&job.target) {
                Some(rig) => rig.params(),
                None => jobs::runner::virtual_params(),
            };
            if a.spec.disturbance.is_some() && !rec.meta.extra.contains_key("disturbances") {
                g.note = Some(
                    "the job runner did not apply the assignment's disturbance; recovery is measured from its start time"
                        .into(),
                );
            }
            let spec = a.spec.clone();
            let r = tokio::task::spawn_blocking(move || {
                crate::lab::grading::grade_run(&rec, Some(&spec), &params, stop)
            })
            .await
            .map_err(ApiError::internal)?;
            match r {
                Ok(report) => g.report = Some(report),
                Err(e) => g.error = Some(e.to_string()),
            }
        }
    }
    if gdb::insert_grade(&st.db, attempt_id, g, first).await? {
        st.events
            .attempt_graded(events::AttemptGraded { attempt_id });
    }
    Ok(())
}

/// An attempt as the API shows it: its current grade in full, and its grading
/// history as summaries (version, total, error, time: one row per grading).
fn attempt_json(t: &AttemptRow, grade: Option<&gdb::GradeRow>, history: &[Value]) -> Value {
    let links = t.job_id.map(|j| {
        json!({"job": format!("/api/jobs/{j}"), "recording_csv": format!("/api/jobs/{j}/recording.csv"),
               "recording_json": format!("/api/jobs/{j}/recording.json")})
    });
    json!({
        "id": t.id, "assignment_id": t.assignment_id,
        "student": {"id": t.student_id, "name": t.student},
        "number": t.number, "job_id": t.job_id, "job_status": t.job_status,
        "submitted_at": t.submitted_at, "links": links,
        "grade": grade, "history": history,
    })
}

/// Attempts as the API shows them: three queries for the whole page.
async fn attempt_views(st: &AppState, rows: &[AttemptRow]) -> ApiResult<Vec<Value>> {
    let ids: Vec<i64> = rows.iter().map(|t| t.id).collect();
    let grades = gdb::current_grades(&st.db, &ids).await?;
    let mut history = gdb::grade_history(&st.db, &ids).await?;
    Ok(rows
        .iter()
        .map(|t| {
            attempt_json(
                t,
                grades.get(&t.id),
                &history.remove(&t.id).unwrap_or_default(),
            )
        })
        .collect())
}

async fn attempt_view(st: &AppState, t: &AttemptRow) -> ApiResult<Value> {
    let mut v = attempt_views(st, std::slice::from_ref(t)).await?;
    v.pop().ok_or_else(|| ApiError::internal("attempt view"))
}

#[derive(Deserialize)]
struct AttemptsQuery {
    after: Option<String>,
    limit: Option<String>,
    /// Only the attempt that ran this job.
    job_id: Option<String>,
}

/// `GET /api/assignments/{id}/attempts?after=ID&limit=N&job_id=J` — a student sees
/// their own, the instructor all; in submission order, a page at a time.
#[utoipa::path(get, path = "/api/assignments/{id}/attempts", params(("after" = Option<i64>, Query, description = "the last attempt id of the previous page"), ("limit" = Option<i64>, Query, description = "1 to 200, default 50"), ("job_id" = Option<i64>, Query, description = "only the attempt that ran this job")), responses((status = 200, description = "attempts with their grades; Link / X-Next-After name the next page"), (status = 404)))]
async fn list_attempts(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    Query(q): Query<AttemptsQuery>,
) -> ApiResult<Response> {
    let page = Page::parse(q.after.as_deref(), q.limit.as_deref(), 50, 200)?;
    let job = q
        .job_id
        .as_deref()
        .map(|s| {
            s.parse::<i64>()
                .map_err(|_| ApiError::validation("job_id", "must be a job id"))
        })
        .transpose()?;
    let (a, acc) = visible(&st, &user, id).await?;
    let who = (acc != Access::Manage).then_some(user.id);
    let mut rows = match job {
        Some(j) => gdb::attempt_of_job(&st.db, a.id, j, who).await?,
        None => gdb::attempts(&st.db, a.id, who, page.after.unwrap_or(0), page.fetch()).await?,
    };
    let next = page.cut(&mut rows, |t| t.id);
    let out = attempt_views(&st, &rows).await?;
    Ok(page.respond(out, next, &format!("/api/assignments/{id}/attempts"), ""))
}

async fn gradebook_rows(
    st: &AppState,
    user: &CurrentUser,
    id: i64,
    q: &PolicyQuery,
) -> ApiResult<(gdb::AssignmentRow, Policy, Vec<gradebook::Row>)> {
    let (a, acc) = visible(st, user, id).await?;
    if acc != Access::Manage {
        return Err(ApiError::forbidden(
            "the gradebook is for the course's instructor",
        ));
    }
    let policy = policy_of(q, a.policy)?;
    let students = gdb::students(&st.db, a.course_id).await?;
    let tallies = gdb::gradebook_tallies(&st.db, a.id, None, policy).await?;
    let rows = gradebook::build(&students, &tallies);
    Ok((a, policy, rows))
}

/// `GET /api/assignments/{id}/gradebook?gradebook=best|last`
#[utoipa::path(get, path = "/api/assignments/{id}/gradebook", params(("gradebook" = Option<String>, Query, description = "best | last")), responses((status = 200, description = "ranked rows per student"), (status = 403), (status = 404)))]
async fn gradebook_json(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    Query(q): Query<PolicyQuery>,
) -> ApiResult<Json<Value>> {
    let (a, policy, rows) = gradebook_rows(&st, &user, id, &q).await?;
    // Each row with its LMS passback state, where the assignment is linked to one.
    let passback = crate::lab::lti::ags::states(&st.db, a.id).await?;
    let rows: Vec<Value> = rows
        .into_iter()
        .map(|r| {
            let p = passback.get(&r.student_id).cloned();
            let mut v = json!(r);
            v["passback"] = json!(p);
            v
        })
        .collect();
    Ok(Json(json!({
        "assignment_id": a.id, "title": a.spec.title, "version": a.version,
        "gradebook": policy.as_str(), "rows": rows,
    })))
}

/// `GET /api/assignments/{id}/gradebook.csv` — the same rows, for an LMS.
#[utoipa::path(get, path = "/api/assignments/{id}/gradebook.csv", params(("gradebook" = Option<String>, Query, description = "best | last")), responses((status = 200, content_type = "text/csv"), (status = 403), (status = 404)))]
async fn gradebook_csv(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    Query(q): Query<PolicyQuery>,
) -> ApiResult<Response> {
    let (_, _, rows) = gradebook_rows(&st, &user, id, &q).await?;
    let csv = gradebook::to_csv(&rows).map_err(ApiError::internal)?;
    Ok(([(CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}

/// The counting grade of a student in every assignment the caller may see.
/// By assignment id; with a page, the assignments after its cursor (the rows
/// then hold one more than the page, for `Page::cut`).
async fn student_rows(
    st: &AppState,
    user: &CurrentUser,
    name: &str,
    page: Option<Page>,
) -> ApiResult<Vec<Value>> {
    let (sid, _) = users::user_id_by_name(&st.db, name)
        .await?
        .ok_or_else(|| ApiError::not_found("student"))?;
    let mut out = Vec::new();
    let mut any_visible = sid == user.id || user.is_admin();
    for (course_id, instructor) in gdb::courses_of(&st.db, sid).await? {
        if !(sid == user.id || user.is_admin() || instructor == user.id) {
            continue;
        }
        any_visible = true;
        for a in gdb::list_for_course(&st.db, course_id).await? {
            if let Some(p) = page {
                if a.id <= p.after.unwrap_or(0) {
                    continue;
                }
            }
            let tally = gdb::gradebook_tallies(&st.db, a.id, Some(sid), a.policy).await?;
            let c = tally.first();
            out.push(json!({
                "course_id": course_id, "assignment_id": a.id, "title": a.spec.title,
                "gradebook": a.policy.as_str(), "attempts": c.map_or(0, |c| c.attempts),
                "total": c.and_then(|c| c.total),
                "attempt": c.and_then(|c| c.number),
                "job_id": c.and_then(|c| c.job_id),
                "version": c.and_then(|c| c.version),
                "graded_at": c.and_then(|c| c.graded_at.clone()),
            }));
        }
    }
    if !any_visible {
        return Err(ApiError::not_found("student"));
    }
    out.sort_by_key(|r| r["assignment_id"].as_i64());
    if let Some(p) = page {
        out.truncate(usize::try_from(p.fetch()).unwrap_or(usize::MAX));
    }
    Ok(out)
}

/// `GET /api/students/{name}/grades` — the student, their instructor, admin.
#[utoipa::path(get, path = "/api/students/{name}/grades", responses((status = 200, description = "the student's grades"), (status = 404)))]
async fn student_grades(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(name): Path<String>,
    Query(q): Query<PageQuery>,
) -> ApiResult<Response> {
    let page = Page::parse(q.after.as_deref(), q.limit.as_deref(), 100, 500)?;
    let mut rows = student_rows(&st, &user, &name, Some(page)).await?;
    let next = page.cut(&mut rows, |r| r["assignment_id"].as_i64().unwrap_or(0));
    Ok(page.respond(
        json!({"student": name, "rows": rows, "next_after": next}),
        next,
        &format!("/api/students/{name}/grades"),
        "",
    ))
}

#[derive(Deserialize)]
struct PageQuery {
    after: Option<String>,
    limit: Option<String>,
}

/// `GET /api/students/{name}/grades.csv`
#[utoipa::path(get, path = "/api/students/{name}/grades.csv", responses((status = 200, content_type = "text/csv"), (status = 404)))]
async fn student_grades_csv(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let rows = student_rows(&st, &user, &name, None).await?;
    let mut w = csv::Writer::from_writer(Vec::new());
    let cols = [
        "course_id",
        "assignment_id",
        "title",
        "gradebook",
        "total",
        "attempt",
        "attempts",
        "job_id",
        "version",
        "graded_at",
    ];
    w.write_record(cols).map_err(ApiError::internal)?;
    for r in &rows {
        let cell = |k: &str| match &r[k] {
            Value::Null => String::new(),
            Value::String(s) => s.clone(),
            Value::Number(n) if k == "total" => {
                n.as_f64().map_or(String::new(), |t| format!("{t:.2}"))
            }
            v => v.to_string(),
        };
        w.write_record(cols.iter().map(|k| cell(k)))
            .map_err(ApiError::internal)?;
    }
    let bytes = w.into_inner().map_err(ApiError::internal)?;
    let csv = String::from_utf8(bytes).map_err(ApiError::internal)?;
    Ok(([(CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}
