//! Who may see a job: its owner, an instructor within the courses they teach
//! (`courses::INSTRUCTOR_SEES_JOB`), an admin. Everyone else gets 404, as if the job did not exist.

use super::store::{self, JobRow};
use crate::auth::{CurrentUser, Role};
use crate::error::{ApiError, ApiResult};
use sqlx::SqlitePool;

pub async fn can_see(db: &SqlitePool, user: &CurrentUser, job: &JobRow) -> ApiResult<bool> {
    Ok(match user.role {
        Role::Admin => true,
        _ if job.owner_id == user.id => true,
        Role::Instructor => crate::courses::teaches_job(db, user.id, job.id).await?,
        Role::Student => false,
    })
}

/// The job, if `user` may see it; 404 otherwise.
pub async fn visible_job(db: &SqlitePool, user: &CurrentUser, id: i64) -> ApiResult<JobRow> {
    match store::get(db, id).await? {
        Some(job) if can_see(db, user, &job).await? => Ok(job),
        _ => Err(ApiError::not_found("job")),
    }
}
