//! The `rigs` table's queries, beginning with those outside the registry (the
//! registry's own still sit in `rigs/mod.rs`).

use crate::lab::error::ApiResult;
use sqlx::SqlitePool;

/// Where the rig `name` was last attached (`local` or `agent`), if it is known.
pub async fn attached(pool: &SqlitePool, name: &str) -> ApiResult<Option<String>> {
    Ok(
        sqlx::query_scalar("SELECT attached FROM rigs WHERE name = ?")
            .bind(name)
            .fetch_optional(pool)
            .await?,
    )
}
