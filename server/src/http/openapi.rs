//! The OpenAPI document, generated from the handlers' annotations (utoipa).

use axum::Json;
use utoipa::OpenApi;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "cart-pendulum remote lab",
        description = "Accounts, courses, rigs, rig time, jobs, recordings and live streams, assignments and grades, the mismatch diagnosis. Prose: docs/api.md, docs/grading.md."
    ),
    paths(
        crate::http::auth::login,
        crate::http::auth::logout,
        crate::http::auth::create_token,
        crate::http::users::me,
        crate::http::users::create,
        crate::http::users::list,
        crate::http::courses::create,
        crate::http::courses::list,
        crate::http::courses::get,
        crate::http::courses::add_member,
        crate::http::courses::members,
        crate::http::courses::import_roster,
        crate::http::rigs::list,
        crate::http::rigs::patch,
        crate::http::slots::create,
        crate::http::slots::list,
        crate::http::slots::book,
        crate::http::slots::unbook,
        crate::http::slots::delete,
        crate::http::slots::move_slot,
        crate::http::jobs::submit,
        crate::http::jobs::list,
        crate::http::jobs::get,
        crate::http::jobs::cancel,
        crate::http::jobs::recording_csv,
        crate::http::jobs::recording_json,
        crate::diagnosis::api::diagnose_job,
        crate::http::grading::create,
        crate::http::grading::list,
        crate::http::grading::get_one,
        crate::http::grading::update,
        crate::http::grading::set_policy,
        crate::http::grading::regrade,
        crate::http::grading::submit,
        crate::http::grading::list_attempts,
        crate::http::grading::gradebook_json,
        crate::http::grading::gradebook_csv,
        crate::http::grading::student_grades,
        crate::http::grading::student_grades_csv,
    )
)]
pub struct ApiDoc;

/// `GET /api/openapi.json`
pub async fn document() -> Json<utoipa::openapi::OpenApi> {
    Json(ApiDoc::openapi())
}
