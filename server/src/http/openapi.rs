//! The OpenAPI document, generated from the handlers' annotations (utoipa): each
//! module's routes are an `OpenApiRouter` of `routes!(...)`, so the router and the
//! document are built from one list (`http::router` splits the two).

use crate::http::state::AppState;
use utoipa::openapi::path::Operation;
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;

/// The document's head; its paths and schemas are the routes' own, collected by
/// `http::router` from each module's `routes()` (utoipa-axum's `routes!`).
#[derive(OpenApi)]
#[openapi(info(
    title = "cart-pendulum remote lab",
    description = "Accounts, courses, rigs, rig time, jobs, recordings and live streams, assignments and grades, the mismatch diagnosis. Prose: docs/api.md, docs/grading.md."
))]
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
        let mut ops: Vec<&mut Operation> =
            doc.paths.paths.values_mut().flat_map(operations).collect();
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

/// The whole document: the head, every module's operations (`api`), the repeated
/// operationIds made unique.
pub fn document(api: utoipa::openapi::OpenApi) -> utoipa::openapi::OpenApi {
    let mut doc = ApiDoc::openapi();
    doc.merge(api);
    UniqueOperationIds.modify(&mut doc);
    doc
}

/// A module's routes, each operation tagged with the module's path as the handlers
/// were named when the document listed them by hand (`crate::http::jobs`): the tag
/// groups the operations and makes a repeated operationId unique (above).
pub fn module(module_path: &str, mut routes: OpenApiRouter<AppState>) -> OpenApiRouter<AppState> {
    let tag = match module_path.split_once("::") {
        Some((_, rest)) => format!("crate::{rest}"),
        None => module_path.to_string(),
    };
    for item in routes.get_openapi_mut().paths.paths.values_mut() {
        for op in operations(item) {
            op.tags.get_or_insert_with(Vec::new).push(tag.clone());
        }
    }
    routes
}

fn operations(p: &mut utoipa::openapi::PathItem) -> impl Iterator<Item = &mut Operation> {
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
    .into_iter()
    .filter_map(Option::as_mut)
}
