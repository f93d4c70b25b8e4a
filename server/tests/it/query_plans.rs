//! Every list query's plan uses an index: `EXPLAIN QUERY PLAN` of the stores'
//! list statements against a migrated database, failing on a full scan of
//! `jobs`, `attempts`, `grades` or `course_members` (a `SCAN` of the table, with
//! or without an index: both read every row).

use server::lab::jobs::store::{list_sql, Visible};
use sqlx::SqlitePool;
use std::collections::HashMap;

/// Tables that grow with a semester's data.
const GROWING: [&str; 4] = ["jobs", "attempts", "grades", "course_members"];

/// alias -> table, from the `FROM`/`JOIN` clauses of a statement.
fn aliases(sql: &str) -> HashMap<String, String> {
    let words: Vec<String> = sql
        .replace(['(', ')', ','], " ")
        .split_whitespace()
        .map(str::to_string)
        .collect();
    let keyword = |w: &str| {
        matches!(
            w.to_ascii_uppercase().as_str(),
            "WHERE" | "ON" | "JOIN" | "LEFT" | "INNER" | "ORDER" | "GROUP" | "LIMIT" | "AS"
        )
    };
    let mut out = HashMap::new();
    for (i, w) in words.iter().enumerate() {
        if matches!(w.to_ascii_uppercase().as_str(), "FROM" | "JOIN") {
            if let Some(table) = words.get(i + 1) {
                out.insert(table.clone(), table.clone());
                if let Some(alias) = words.get(i + 2).filter(|a| !keyword(a)) {
                    out.insert(alias.clone(), table.clone());
                }
            }
        }
    }
    out
}

/// The plan's lines that scan a growing table.
async fn full_scans(pool: &SqlitePool, sql: &str) -> Vec<String> {
    let rows: Vec<(i64, i64, i64, String)> = sqlx::query_as(&format!("EXPLAIN QUERY PLAN {sql}"))
        .fetch_all(pool)
        .await
        .unwrap_or_else(|e| panic!("EXPLAIN failed ({e}) for\n{sql}"));
    let names = aliases(sql);
    rows.into_iter()
        .map(|(_, _, _, detail)| detail)
        .filter(|d| {
            d.strip_prefix("SCAN ")
                .and_then(|rest| rest.split_whitespace().next())
                .and_then(|alias| names.get(alias))
                .is_some_and(|t| GROWING.contains(&t.as_str()))
        })
        .collect()
}

fn statements() -> Vec<(String, String)> {
    use server::lab::grading::gradebook::Policy::{Best, Last};
    use server::lab::grading::store as g;
    let mut v = Vec::new();
    for (who, vis) in [
        ("admin", Visible::All),
        ("student", Visible::Own(1)),
        ("instructor", Visible::Teaching(1)),
    ] {
        for by_status in [false, true] {
            v.push((
                format!("jobs list, {who}, status filter {by_status}"),
                list_sql(vis, by_status),
            ));
        }
    }
    for one in [false, true] {
        v.push((format!("attempts, one student {one}"), g::attempts_sql(one)));
        for policy in [Best, Last] {
            v.push((
                format!("gradebook {policy:?}, one student {one}"),
                g::gradebook_sql(one, policy),
            ));
        }
    }
    v.push(("attempt of a job".into(), g::attempt_of_job_sql()));
    v.push(("current grades".into(), g::current_grades_sql()));
    v.push(("grade history".into(), g::grade_history_sql()));
    v.push(("students of a course".into(), g::STUDENTS_SQL.into()));
    v.push(("courses of a student".into(), g::COURSES_OF_SQL.into()));
    v.push((
        "users, admin".into(),
        server::lab::accounts::users::LIST_ALL_SQL.into(),
    ));
    v.push((
        "users, instructor".into(),
        server::lab::accounts::users::LIST_TEACHING_SQL.into(),
    ));
    v.push(("courses".into(), server::lab::courses::store::list_sql()));
    v.push((
        "course members".into(),
        server::lab::courses::store::members_sql(),
    ));
    v.push(("teaches".into(), server::lab::courses::store::teaches_sql()));
    v.push((
        "job seen by an instructor".into(),
        server::lab::courses::store::teaches_job_sql(),
    ));
    v
}

#[tokio::test]
async fn every_list_query_uses_an_index() {
    let dir = tempfile::tempdir().unwrap();
    let pool = server::db::open(&dir.path().join("plans.db"))
        .await
        .unwrap();
    // The check itself catches a scan: the job list's former filter read every job.
    let former = "SELECT j.id FROM jobs j WHERE (?1 IS NULL OR j.owner_id = ?1 OR j.owner_id IN (
        SELECT m.user_id FROM course_members m JOIN courses c ON c.id = m.course_id WHERE c.instructor_id = ?1))
        ORDER BY j.id DESC LIMIT ?2";
    assert!(
        !full_scans(&pool, former).await.is_empty(),
        "the plan check missed the former job list's scan"
    );
    let mut bad = Vec::new();
    for (name, sql) in statements() {
        let scans = full_scans(&pool, &sql).await;
        if !scans.is_empty() {
            bad.push(format!("{name}: {scans:?}"));
        }
    }
    assert!(bad.is_empty(), "full scans:\n{}", bad.join("\n"));
}

/// The gradebook reads a whole assignment's attempts: from the covering index
/// alone, never the grade rows (kilobytes each, with metrics and score).
#[tokio::test]
async fn the_gradebook_reads_only_its_covering_index() {
    use server::lab::grading::gradebook::Policy;
    use server::lab::grading::store as g;
    let dir = tempfile::tempdir().unwrap();
    let pool = server::db::open(&dir.path().join("plans.db"))
        .await
        .unwrap();
    for one in [false, true] {
        for policy in [Policy::Best, Policy::Last] {
            let sql = g::gradebook_sql(one, policy);
            let rows: Vec<(i64, i64, i64, String)> =
                sqlx::query_as(&format!("EXPLAIN QUERY PLAN {sql}"))
                    .fetch_all(&pool)
                    .await
                    .unwrap();
            let reads: Vec<&str> = rows
                .iter()
                .map(|r| r.3.as_str())
                .filter(|d| d.starts_with("SEARCH") || d.starts_with("SCAN t"))
                .collect();
            assert!(
                !reads.is_empty()
                    && reads
                        .iter()
                        .all(|d| d.contains("USING COVERING INDEX attempts_gradebook")),
                "{policy:?}, one student {one}: {rows:?}"
            );
        }
    }
}
