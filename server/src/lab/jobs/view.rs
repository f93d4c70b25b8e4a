//! A job as the API shows it (docs/api.md, `GET /api/jobs/{id}`).

use super::store::{self, JobRow};
use super::JobStatus;
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::Lab;
use serde_json::{json, Value};

fn parse_opt(s: &Option<String>) -> Value {
    s.as_deref()
        .and_then(|s| serde_json::from_str(s).ok())
        .unwrap_or(Value::Null)
}

/// Position in its queue (0 = next) and estimated start, while queued.
async fn queue_place(lab: &Lab, job: &JobRow) -> ApiResult<(Value, Value)> {
    if job.status != JobStatus::Queued {
        return Ok((Value::Null, Value::Null));
    }
    let place = if job.target == "virtual" {
        let ahead = store::virtual_queued_before(&lab.db, job.id).await?;
        // Virtual runs take well under their duration; the pool runs several at once.
        let workers = lab.config.virtual_workers.max(1) as f64;
        Some((ahead as usize, ahead as f64 * 0.5 / workers))
    } else {
        crate::lab::rigs::queue::place(&lab.db, &job.target, job.id).await?
    };
    Ok(match place {
        Some((pos, wait_s)) => {
            let at = time::OffsetDateTime::now_utc() + time::Duration::seconds_f64(wait_s);
            (json!(pos), json!(crate::db::fmt_time(at)))
        }
        None => (Value::Null, Value::Null),
    })
}

pub async fn job_json(lab: &Lab, job: &JobRow) -> ApiResult<Value> {
    let req = job.request()?;
    let (position, estimated_start) = queue_place(lab, job).await?;
    let id = job.id;
    Ok(json!({
        "id": id,
        "owner": {"id": job.owner_id, "name": job.owner_name},
        "target": job.target,
        "configuration": job.configuration,
        "controller": req.get("controller"),
        "gains": serde_json::from_str::<Value>(&job.gains_json).map_err(ApiError::internal)?,
        "closed_loop_poles": parse_opt(&job.poles_json),
        "reference": req.get("reference"),
        "duration_s": job.duration_s,
        "status": job.status,
        "position": position,
        "estimated_start": estimated_start,
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
        "stopped": parse_opt(&job.stopped_json),
        "metrics": parse_opt(&job.metrics_json),
        "telemetry": parse_opt(&job.telemetry_json),
        "error": job.error,
        "links": {
            "self": format!("/api/jobs/{id}"),
            "live": format!("/api/jobs/{id}/live"),
            "csv": format!("/api/jobs/{id}/recording.csv"),
            "json": format!("/api/jobs/{id}/recording.json"),
        },
    }))
}

/// Reads of a job that a start can overtake before one of them is consistent.
const CONSISTENT_READS: usize = 3;

/// The job's view by id (no access check: callers have done it).
pub async fn job_value(lab: &Lab, id: i64) -> ApiResult<Option<Value>> {
    let mut view = None;
    for _ in 0..CONSISTENT_READS {
        let Some(job) = store::get(&lab.db, id).await? else {
            return Ok(None);
        };
        let v = job_json(lab, &job).await?;
        // The row and the queue are two reads: a job that started between them
        // reads as queued with no place in the queue. Its row has moved on; read
        // it again rather than show a queued job that is nowhere in the queue.
        let overtaken = job.status == JobStatus::Queued && v["position"].is_null();
        view = Some(v);
        if !overtaken {
            break;
        }
    }
    Ok(view)
}
