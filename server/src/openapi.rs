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
        crate::auth::login,
        crate::auth::logout,
        crate::tokens_api::create,
        crate::tokens_api::list,
        crate::tokens_api::revoke,
        crate::auth::lift_login_pause,
        crate::users::me,
        crate::users::create,
        crate::users::list,
        crate::courses::create,
        crate::courses::list,
        crate::courses::get,
        crate::courses::add_member,
        crate::courses::import_roster,
        crate::rigs::list,
        crate::rigs::patch,
        crate::rigs::slots::create,
        crate::rigs::slots::list,
        crate::rigs::slots::book,
        crate::rigs::slots::unbook,
        crate::rigs::slots::delete,
        crate::rigs::slots::move_slot,
        crate::jobs::submit,
        crate::jobs::list,
        crate::jobs::get,
        crate::jobs::cancel,
        crate::jobs::recording_csv,
        crate::jobs::recording_json,
        crate::diagnosis::api::diagnose_job,
        crate::grading::api::create,
        crate::grading::api::list,
        crate::grading::api::get_one,
        crate::grading::api::update,
        crate::grading::api::set_policy,
        crate::grading::api::regrade,
        crate::grading::api::submit,
        crate::grading::api::list_attempts,
        crate::grading::api::gradebook_json,
        crate::grading::api::gradebook_csv,
        crate::grading::api::student_grades,
        crate::grading::api::student_grades_csv,
    )
)]
pub struct ApiDoc;

/// `GET /api/openapi.json`
pub async fn document() -> Json<utoipa::openapi::OpenApi> {
    Json(ApiDoc::openapi())
}
