//! Jobs: a submission's parsing and design, its row and recording in the database,
//! the queues, and running it (virtual runs on the blocking pool, rig runs through
//! each rig's worker).

pub mod access;
pub mod design;
pub mod experiment;
pub mod frames;
pub mod metrics;
pub mod precheck;
pub mod recording_codec;
pub mod rig_worker;
pub mod runner;
pub mod store;
pub mod submission;
pub mod view;

use crate::lab::accounts::CurrentUser;
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::Lab;
use store::JobRow;

/// Cancel a job `user` may see: a queued one leaves the queue, a running rig job is
/// aborted (its worker zeroes the force and records the end). A virtual run cannot
/// be cancelled (it ends in a moment), nor a job that has ended.
pub async fn cancel(lab: &Lab, user: &CurrentUser, job: &JobRow) -> ApiResult<()> {
    let id = job.id;
    match job.status.as_str() {
        "queued" => {
            let out = store::Outcome {
                status: "cancelled",
                error: Some(format!("cancelled by {}", user.name)),
                ..Default::default()
            };
            if !store::finish(&lab.db, id, out).await? {
                return Err(ApiError::conflict("the job has already left the queue"));
            }
        }
        "running" if job.target != "virtual" => {
            if let Some(rig) = lab.rigs.get(&job.target) {
                rig.cancel(id, &user.name);
            }
            // The rig's worker zeroes the force and records the end; wait for it.
            for _ in 0..100 {
                match store::get(&lab.db, id).await? {
                    Some(j) if j.is_terminal() => break,
                    _ => tokio::time::sleep(std::time::Duration::from_millis(50)).await,
                }
            }
        }
        "running" => {
            return Err(ApiError::conflict(
                "a virtual run is being computed and ends in a moment",
            ))
        }
        other => return Err(ApiError::conflict(format!("the job is already {other}"))),
    }
    Ok(())
}
