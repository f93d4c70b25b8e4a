//! Who may see a job: its owner, an instructor within the courses they teach
//! (`courses::instructor_sees_job`), an admin. Everyone else gets 404, as if the
//! job did not exist.

use super::store::{self, JobRow};
use crate::lab::accounts::CurrentUser;
use crate::lab::error::{ApiError, ApiResult};
use sqlx::SqlitePool;

pub async fn can_see(db: &SqlitePool, user: &CurrentUser, job: &JobRow) -> ApiResult<bool> {
    crate::lab::courses::may_see_job(db, user, job.id, job.owner_id).await
}

/// The job, if `user` may see it; 404 otherwise.
pub async fn visible_job(db: &SqlitePool, user: &CurrentUser, id: i64) -> ApiResult<JobRow> {
    match store::get(db, id).await? {
        Some(job) if can_see(db, user, &job).await? => Ok(job),
        _ => Err(ApiError::not_found("job")),
    }
}
