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
        crate::auth::login,
        crate::auth::logout,
        crate::auth::create_token,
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

/// Handlers in different modules share names (`list`, `create`, `submit`, `get`), and
/// the OpenAPI specification requires each operationId to be unique (validators
/// refuse the document, client generators merge the operations): a repeated one
/// becomes `{module}_{name}`, the module taken from the operation's tag
/// (`crate::grading::api` gives `grading_submit`).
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
