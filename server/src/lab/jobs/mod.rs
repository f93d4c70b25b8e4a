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
use crate::lab::events::{self, JobEnded};
pub use crate::lab::job_status::JobStatus;
use crate::lab::Lab;
use std::time::Duration;
use store::{JobRow, Outcome};

/// How long a cancel waits for the rig's worker to record the end.
const CANCEL_WAIT: Duration = Duration::from_secs(5);

/// Record a job's end (see `store::finish`) and tell the waiters. False if the job
/// had already ended.
pub async fn finish(lab: &Lab, id: i64, out: Outcome<'_>) -> ApiResult<bool> {
    let status = out.status;
    let ended = store::finish(&lab.db, id, out).await?;
    if ended {
        lab.events.job_ended(JobEnded { id, status });
    }
    Ok(ended)
}

/// Cancel a job `user` may see: a queued one leaves the queue, a running rig job is
/// aborted (its worker zeroes the force and records the end). A virtual run cannot
/// be cancelled (it ends in a moment), nor a job that has ended.
pub async fn cancel(lab: &Lab, user: &CurrentUser, job: &JobRow) -> ApiResult<()> {
    let id = job.id;
    match job.status {
        JobStatus::Queued => {
            let out = store::Outcome {
                error: Some(format!("cancelled by {}", user.name)),
                ..store::Outcome::new(JobStatus::Cancelled)
            };
            if !finish(lab, id, out).await? {
                return Err(ApiError::conflict("the job has already left the queue"));
            }
        }
        JobStatus::Running if job.target != "virtual" => {
            // The rig's worker zeroes the force and records the end; wait for it
            // (subscribed before asking, so the end cannot slip between).
            let mut ends = lab.events.subscribe_job_ends();
            if let Some(rig) = lab.rigs.get(&job.target) {
                rig.cancel(id, &user.name);
            }
            let deadline = tokio::time::Instant::now() + CANCEL_WAIT;
            while events::wait_job_end(&mut ends, id, deadline)
                .await
                .is_none()
            {
                // Lagged: the database says whether it ended meanwhile.
                if store::get(&lab.db, id)
                    .await?
                    .is_some_and(|j| j.is_terminal())
                {
                    break;
                }
            }
        }
        JobStatus::Running => {
            return Err(ApiError::conflict(
                "a virtual run is being computed and ends in a moment",
            ))
        }
        other => return Err(ApiError::conflict(format!("the job is already {other}"))),
    }
    Ok(())
}
