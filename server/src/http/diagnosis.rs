//! `POST /api/jobs/{id}/diagnose`: the mismatch report of a stored job. The job's
//! recording (the rig's run) is replayed on the declared model of its rig (its
//! virtual run) and diagnosed; the answer carries the report of recording-format.md,
//! its summary, and the signals for an interactive before/after plot.

use crate::http::state::AppState;
use crate::lab::accounts::CurrentUser;
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::jobs::{access, store};
use ::diagnosis::{diagnose, Options, Traces};
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::Json;
use serde::Deserialize;
use serde_json::{json, Value};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Points per signal in the answer's plot data.
const PLOT_POINTS: usize = 2000;

/// The routes of the diagnosis.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new().routes(routes!(diagnose_job)),
    )
}

/// Optional request body.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Request {
    train_fraction: Option<f64>,
    max_effects: Option<usize>,
}

/// `POST /api/jobs/{id}/diagnose`
#[utoipa::path(post, path = "/api/jobs/{id}/diagnose",
    request_body(content = Object, description = "optional: {train_fraction, max_effects}"),
    responses((status = 200, description = "the mismatch report"), (status = 404), (status = 422)))]
pub async fn diagnose_job(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    body: Bytes,
) -> ApiResult<Json<Value>> {
    let req: Request = if body.iter().all(|b| b.is_ascii_whitespace()) {
        Request::default()
    } else {
        crate::http::error::parse_json(&body)?
    };
    let mut opts = Options::default();
    if let Some(f) = req.train_fraction {
        if !(0.2..=0.9).contains(&f) {
            return Err(ApiError::validation(
                "train_fraction",
                "must be within 0.2..0.9",
            ));
        }
        opts.train_fraction = f;
    }
    if let Some(m) = req.max_effects {
        if !(1..=5).contains(&m) {
            return Err(ApiError::validation("max_effects", "must be 1 to 5"));
        }
        opts.max_effects = m;
    }
    let job = access::visible_job(&st.db, &user, id).await?;
    let rec = usable_recording(&st, id).await?;
    // The declared model: the rig's own parameter file, the paper's rig for a
    // virtual run.
    let base = st
        .rigs
        .get(&job.target)
        .map(|r| r.params())
        .unwrap_or_default();
    let out = tokio::task::spawn_blocking(move || diagnose(&rec, &base, &opts, &|_, _| {}))
        .await
        .map_err(ApiError::internal)?
        .map_err(|e| ApiError::validation("recording", e.to_string()))?;
    // The floor of the errors the report's `fit` gives, which the page shows beside them.
    let floors: serde_json::Map<String, Value> = out
        .fit_floor
        .iter()
        .map(|(s, f)| (s.name().to_string(), json!(f)))
        .collect();
    Ok(Json(json!({
        "job": id,
        "report": serde_json::to_value(&out.report).map_err(unusable)?,
        "summary": out.report.summary(),
        "method": out.replay,
        "noise_floor": floors,
        "plot": plot_data(&out.traces),
    })))
}

/// 422 on `recording`: the recording cannot be diagnosed (not the server's fault).
fn unusable(why: impl std::fmt::Display) -> ApiError {
    ApiError::validation(
        "recording",
        format!("this recording cannot be diagnosed: {why}"),
    )
}

/// The job's recording, or 422 when it does not parse or holds NaN or infinite
/// values.
async fn usable_recording(st: &AppState, id: i64) -> ApiResult<rt_loop::recording::Recording> {
    let (side, csv) = store::recording_texts(&st.db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("recording (yet)"))?;
    let rec =
        rt_loop::recording::Recording::from_reader(&side, csv.as_bytes(), &format!("job {id}"))
            .map_err(unusable)?;
    if let Some(t) = grading::bounds::first_non_finite(&rec) {
        return Err(unusable(format!(
            "it holds NaN or infinite values from t = {t} s"
        )));
    }
    Ok(rec)
}

/// The traces decimated for the browser.
fn plot_data(tr: &Traces) -> Value {
    let stride = (tr.t.len() / PLOT_POINTS).max(1);
    let pick = |v: &[f64]| -> Vec<f64> { v.iter().step_by(stride).copied().collect() };
    let signals: serde_json::Map<String, Value> = tr
        .signals
        .iter()
        .enumerate()
        .map(|(i, s)| {
            (
                s.name().to_string(),
                json!({
                    "recording": pick(&tr.recorded[i]),
                    "nominal": pick(&tr.nominal[i]),
                    "corrected": pick(&tr.corrected[i]),
                }),
            )
        })
        .collect();
    json!({"t": pick(&tr.t), "signals": signals, "held_out_from_s": tr.held_out_from_s})
}
