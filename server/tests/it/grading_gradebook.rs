//! The gradebook's choice of the attempt that counts, made in SQL on a migrated
//! database: the best (the earlier one on a tie) or the last graded, attempts
//! that could not be graded counted but never chosen.

use server::lab::grading::gradebook::{Policy, Tally};
use server::lab::grading::store::gradebook_tallies;
use sqlx::SqlitePool;

/// A course with an instructor, students 2.. and one assignment (id 1).
async fn course(pool: &SqlitePool, students: &[&str]) {
    let now = "2026-01-01T00:00:00Z";
    sqlx::query("INSERT INTO users (id, name, role, password_hash, created_at) VALUES (1, 'carol', 'instructor', '-', ?)")
        .bind(now)
        .execute(pool)
        .await
        .unwrap();
    for (i, s) in students.iter().enumerate() {
        sqlx::query("INSERT INTO users (id, name, role, password_hash, created_at) VALUES (?, ?, 'student', '-', ?)")
            .bind(i as i64 + 2)
            .bind(s)
            .bind(now)
            .execute(pool)
            .await
            .unwrap();
    }
    sqlx::query("INSERT INTO courses (id, name, instructor_id, created_at) VALUES (1, 'c', 1, ?)")
        .bind(now)
        .execute(pool)
        .await
        .unwrap();
    sqlx::query(
        "INSERT INTO assignments (id, course_id, created_by, created_at) VALUES (1, 1, 1, ?)",
    )
    .bind(now)
    .execute(pool)
    .await
    .unwrap();
}

/// Attempt `number` of `student` with its current grade's total (`None`: graded,
/// but the run could not be scored; `ungraded`: no grade yet).
async fn attempt(pool: &SqlitePool, student: i64, number: i64, total: Option<f64>, ungraded: bool) {
    let (version, at) = if ungraded {
        (None, None)
    } else {
        (Some(1), Some(format!("2026-01-0{number}T00:00:00Z")))
    };
    sqlx::query(
        "INSERT INTO attempts (assignment_id, student_id, number, submitted_at, total, grade_version, graded_at)
         VALUES (1, ?, ?, '2026-01-01T00:00:00Z', ?, ?, ?)",
    )
    .bind(student)
    .bind(number)
    .bind(total)
    .bind(version)
    .bind(at)
    .execute(pool)
    .await
    .unwrap();
}

fn counted(t: &[Tally], student: i64) -> (i64, Option<i64>, Option<f64>) {
    let r = t.iter().find(|r| r.student_id == student).unwrap();
    (r.attempts, r.number, r.total)
}

#[tokio::test]
async fn best_or_last_graded_attempt_counts() {
    let dir = tempfile::tempdir().unwrap();
    let pool = server::db::open(&dir.path().join("g.db")).await.unwrap();
    course(&pool, &["ann", "ben", "cy", "dee"]).await;
    let (ann, ben, cy, dee) = (2, 3, 4, 5);
    // ann: 90, 40, 90 again (a tie: the first 90 is the best).
    attempt(&pool, ann, 1, Some(90.0), false).await;
    attempt(&pool, ann, 2, Some(40.0), false).await;
    attempt(&pool, ann, 3, Some(90.0), false).await;
    // ben: 60, then a run that could not be scored, then one not graded yet.
    attempt(&pool, ben, 1, Some(60.0), false).await;
    attempt(&pool, ben, 2, None, false).await;
    attempt(&pool, ben, 3, None, true).await;
    // cy: one attempt, not graded yet. dee: none.
    attempt(&pool, cy, 1, None, true).await;

    let best = gradebook_tallies(&pool, 1, None, Policy::Best)
        .await
        .unwrap();
    assert_eq!(best.len(), 3, "one row per student who tried: {best:?}");
    assert_eq!(counted(&best, ann), (3, Some(1), Some(90.0)));
    assert_eq!(counted(&best, ben), (3, Some(1), Some(60.0)));
    assert_eq!(counted(&best, cy), (1, None, None));
    assert!(best.iter().all(|r| r.student_id != dee));

    let last = gradebook_tallies(&pool, 1, None, Policy::Last)
        .await
        .unwrap();
    assert_eq!(counted(&last, ann), (3, Some(3), Some(90.0)));
    assert_eq!(counted(&last, ben), (3, Some(1), Some(60.0)));
    assert_eq!(counted(&last, cy), (1, None, None));
    let c = last.iter().find(|r| r.student_id == cy).unwrap();
    assert_eq!(
        (c.job_id, c.version, c.graded_at.as_deref()),
        (None, None, None)
    );

    // One student's tally, as their grades page reads it.
    let mine = gradebook_tallies(&pool, 1, Some(ann), Policy::Last)
        .await
        .unwrap();
    assert_eq!(mine.len(), 1);
    assert_eq!(
        (mine[0].number, mine[0].graded_at.as_deref()),
        (Some(3), Some("2026-01-03T00:00:00Z"))
    );
}
