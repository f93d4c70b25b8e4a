//! The OpenAPI document, generated from the handlers' annotations (utoipa).

use axum::Json;
use utoipa::openapi::path::Operation;
use utoipa::{Modify, OpenApi};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "cart-pendulum remote lab",
        description = "Accounts, courses, rigs, rig time, jobs, recordings and live streams, assignments and grades, the mismatch diagnosis. Prose: docs/api.md, docs/grading.md."
    ),
    modifiers(&UniqueOperationIds),
    paths(
        crate::http::auth::login,
        crate::http::auth::logout,
        crate::http::auth::lift_login_pause,
        crate::http::tokens::create,
        crate::http::tokens::list,
        crate::http::tokens::revoke,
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
        crate::http::agent::connect,
        crate::http::agent::list_tokens,
        crate::http::agent::create_token,
        crate::http::agent::revoke_token,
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
        crate::http::diagnosis::diagnose_job,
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
        crate::http::lti::session,
        crate::http::lti::add_platform,
        crate::http::lti::list_platforms,
        crate::http::lti::roster_sync,
    )
)]
pub struct ApiDoc;

/// Handlers in different modules share names (`list`, `create`, `submit`, `get`), and
/// the OpenAPI specification requires each operationId to be unique (validators
/// refuse the document, client generators merge the operations): a repeated one
/// becomes `{module}_{name}`, the module taken from the operation's tag
/// (`crate::http::grading` gives `grading_submit`, `crate::diagnosis::api` gives
/// `diagnosis_...`).
struct UniqueOperationIds;

impl Modify for UniqueOperationIds {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        let mut ops: Vec<&mut Operation> = doc
            .paths
            .paths
            .values_mut()
            .flat_map(|p| {
                [
                    &mut p.get,
                    &mut p.put,
                    &mut p.post,
                    &mut p.delete,
                    &mut p.options,
                    &mut p.head,
                    &mut p.patch,
                    &mut p.trace,
                ]
            })
            .filter_map(Option::as_mut)
            .collect();
        let mut seen = std::collections::BTreeMap::<String, usize>::new();
        for op in ops.iter() {
            if let Some(id) = &op.operation_id {
                *seen.entry(id.clone()).or_default() += 1;
            }
        }
        for op in ops.iter_mut() {
            let (Some(id), Some(tag)) =
                (&op.operation_id, op.tags.as_ref().and_then(|t| t.first()))
            else {
                continue;
            };
            if seen.get(id).copied().unwrap_or(0) > 1 {
                let module = tag
                    .trim_start_matches("crate::")
                    .trim_start_matches("http::")
                    .trim_end_matches("::api")
                    .replace("::", "_");
                op.operation_id = Some(format!("{module}_{id}"));
            }
        }
    }
}

/// `GET /api/openapi.json`
pub async fn document() -> Json<utoipa::openapi::OpenApi> {
    Json(ApiDoc::openapi())
}
