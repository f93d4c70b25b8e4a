//! Storage: one SQLite file through sqlx, WAL mode, the schema of `migrations/`
//! embedded in the binary and applied at start.

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::SqlitePool;
use std::path::Path;
use std::str::FromStr;
use std::time::Duration;
use time::format_description::well_known::Rfc3339;
use time::OffsetDateTime;

/// The schema, embedded at compile time.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// Open (creating if needed) the database file and bring its schema up to date.
pub async fn open(path: &Path) -> anyhow::Result<SqlitePool> {
    let url = format!("sqlite://{}", path.display());
    let opts = SqliteConnectOptions::from_str(&url)?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        // WAL + NORMAL: a committed transaction survives a process crash (not a
        // power cut mid-checkpoint), which is the durability the lab needs.
        .synchronous(SqliteSynchronous::Normal)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(10));
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .connect_with(opts)
        .await?;
    MIGRATOR.run(&pool).await?;
    Ok(pool)
}

/// Refresh the query planner's statistics (after a bulk load).
pub async fn analyze(pool: &SqlitePool) -> Result<(), sqlx::Error> {
    sqlx::query!("ANALYZE").execute(pool).await?;
    Ok(())
}

/// Begin a transaction that will write. `BEGIN IMMEDIATE` takes the write lock
/// at once, so a concurrent writer waits on the busy timeout. A deferred `BEGIN`
/// that reads and then writes fails instead with `SQLITE_BUSY_SNAPSHOT` (517) when
/// another connection commits between its read and its write, and the busy
/// timeout cannot help (https://www.sqlite.org/wal.html#busy, "isolation").
pub async fn begin_write(
    pool: &SqlitePool,
) -> Result<sqlx::Transaction<'static, sqlx::Sqlite>, sqlx::Error> {
    pool.begin_with("BEGIN IMMEDIATE").await
}

/// Time as stored: RFC 3339 UTC with milliseconds, fixed width, so text order is
/// time order (`2026-12-12T09:30:00.000Z`).
pub fn fmt_time(t: OffsetDateTime) -> String {
    let t = t.to_offset(time::UtcOffset::UTC);
    format!(
        "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z",
        t.year(),
        u8::from(t.month()),
        t.day(),
        t.hour(),
        t.minute(),
        t.second(),
        t.millisecond()
    )
}

/// Now, as stored.
pub fn now() -> String {
    fmt_time(OffsetDateTime::now_utc())
}

/// Parse an RFC 3339 time given by a client or read back from the database.
pub fn parse_time(s: &str) -> Option<OffsetDateTime> {
    OffsetDateTime::parse(s, &Rfc3339).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A write transaction holds the write lock from its start: another writer
    /// (here one that does not wait) is refused until it commits, so no commit can
    /// fall between the transaction's reads and its writes.
    #[tokio::test]
    async fn a_write_transaction_locks_from_its_start() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lab.db");
        let pool = open(&path).await.unwrap();
        let impatient = SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(
                SqliteConnectOptions::from_str(&format!("sqlite://{}", path.display()))
                    .unwrap()
                    .busy_timeout(Duration::ZERO),
            )
            .await
            .unwrap();
        sqlx::query("CREATE TABLE t (x INTEGER)")
            .execute(&pool)
            .await
            .unwrap();

        let mut tx = begin_write(&pool).await.unwrap();
        let n: i64 = sqlx::query_scalar("SELECT count(*) FROM t")
            .fetch_one(&mut *tx)
            .await
            .unwrap();
        let other = sqlx::query("INSERT INTO t VALUES (1)")
            .execute(&impatient)
            .await;
        assert!(other.is_err(), "another writer got in mid-transaction");
        sqlx::query("INSERT INTO t VALUES (?)")
            .bind(n)
            .execute(&mut *tx)
            .await
            .unwrap();
        tx.commit().await.unwrap();
        sqlx::query("INSERT INTO t VALUES (2)")
            .execute(&impatient)
            .await
            .unwrap();
    }

    #[test]
    fn stored_times_sort_as_text_and_parse_back() {
        let a = parse_time("2026-12-12T09:30:00+01:00").unwrap();
        let b = parse_time("2026-12-12T08:30:00.5Z").unwrap();
        assert_eq!(fmt_time(a), "2026-12-12T08:30:00.000Z");
        assert!(fmt_time(a) < fmt_time(b));
        assert_eq!(parse_time(&fmt_time(b)), Some(b));
    }
}
