//! Grade passback (LTI AGS 2.0, section 3.4 "Score publish service"). When an
//! attempt is graded, the student's counting score under the assignment's rule
//! (best or last, `grading::store::gradebook_tallies`) is written to `lti_scores` for
//! every LMS link of the assignment that has a line item, before anything is
//! sent: a score is never only in memory. A worker posts the due scores to
//! `{lineitem}/scores` with a service token, and on failure tries again after
//! 1 s, 2 s, 4 s, ... up to [`MAX_BACKOFF`], for as long as the LMS stays down.
//! Only an answer that no retry can change (4xx other than 401, 408 and 429)
//! marks a score `failed`, with the LMS's reason; the gradebook shows each
//! score's state. At start, and whenever the worker fell behind the grading
//! events, every linked score is recomputed and queued where it changed.

use super::claims::SCOPE_SCORE;
use super::platforms;
use super::service_token::{self, ServiceError};
use super::{store, Service};
use crate::db;
use crate::lab::error::ApiResult;
use crate::lab::grading::store as gdb;
use serde::Serialize;
use serde_json::json;
use sqlx::SqlitePool;
use std::collections::HashMap;
use std::time::Duration;

/// The longest wait between two tries of one score.
pub const MAX_BACKOFF: Duration = Duration::from_secs(600);
/// Scores sent per round.
const BATCH: i64 = 20;

/// The wait after the `tries`-th failure: 1 s doubling, at most [`MAX_BACKOFF`].
pub fn backoff(tries: i64) -> Duration {
    let doublings = tries.clamp(1, 20) - 1;
    Duration::from_secs(1u64 << doublings).min(MAX_BACKOFF)
}

/// The counting grade of a student in an assignment: (assignment, total, attempt, job).
async fn counting(
    db: &SqlitePool,
    assignment: i64,
    student: i64,
) -> ApiResult<Option<(gdb::AssignmentRow, f64, i64, Option<i64>)>> {
    let Some(a) = gdb::get(db, assignment).await? else {
        return Ok(None);
    };
    let tally = gdb::gradebook_tallies(db, assignment, Some(student), a.policy).await?;
    let Some(t) = tally.into_iter().next() else {
        return Ok(None);
    };
    Ok(match (t.total, t.number) {
        (Some(total), Some(number)) => Some((a, total, number, t.job_id)),
        _ => None,
    })
}

/// Queue the student's counting score on each LMS link of the assignment; true
/// if any score changed.
pub async fn queue(db: &SqlitePool, assignment: i64, student: i64) -> ApiResult<bool> {
    let links = store::score_links(db, assignment, student).await?;
    if links.is_empty() {
        return Ok(false);
    }
    let Some((a, total, number, job)) = counting(db, assignment, student).await? else {
        return Ok(false);
    };
    let mut changed = false;
    for (link, lab_url) in links {
        let run = job
            .map(|j| format!(": {lab_url}/#/jobs/{j}"))
            .unwrap_or_default();
        let comment = format!(
            "{}: {total:.1} / 100, attempt {number} ({} attempt counts){run}",
            a.spec.title,
            a.policy.as_str()
        );
        changed |= store::queue_score(db, link, student, total, &comment).await?;
    }
    Ok(changed)
}

/// Queue the score of a graded attempt.
pub async fn queue_attempt(db: &SqlitePool, attempt_id: i64) -> ApiResult<bool> {
    match store::attempt_of(db, attempt_id).await? {
        Some((a, s)) => queue(db, a, s).await,
        None => Ok(false),
    }
}

/// Every linked student's score in one assignment recomputed and queued where it
/// changed (its counting rule changed); how many changed.
pub async fn queue_assignment(db: &SqlitePool, assignment: i64) -> ApiResult<usize> {
    queue_pairs(db, Some(assignment)).await
}

async fn queue_pairs(db: &SqlitePool, assignment: Option<i64>) -> ApiResult<usize> {
    let pairs = store::linked_pairs(db, assignment).await?;
    let mut n = 0;
    for (a, s) in pairs {
        n += usize::from(queue(db, a, s).await?);
    }
    Ok(n)
}

/// Every linked student's score recomputed and queued where it changed.
pub async fn catch_up(db: &SqlitePool) -> ApiResult<usize> {
    queue_pairs(db, None).await
}

/// A line item URL that is not a URL.
#[derive(Debug, thiserror::Error)]
#[error("the line item URL: {0}")]
pub struct BadLineItem(#[from] url::ParseError);

/// `{lineitem}/scores`, the query kept (AGS 2.0 3.4: the scores URL is the line
/// item's with `/scores` appended to its path).
pub fn scores_url(lineitem: &str) -> Result<String, BadLineItem> {
    let mut u = url::Url::parse(lineitem)?;
    let path = format!("{}/scores", u.path().trim_end_matches('/'));
    u.set_path(&path);
    Ok(u.into())
}

async fn send(lab: &Service, d: &store::Due) -> Result<(), ServiceError> {
    let platform = platforms::get(&lab.db, d.platform_id)
        .await
        .map_err(|e| ServiceError::transient(e.to_string()))?
        .ok_or_else(|| ServiceError::permanent("the LMS is no longer registered"))?;
    let token = service_token::token(&lab.lti, &lab.db, &platform, &[SCOPE_SCORE]).await?;
    let url = scores_url(&d.lineitem_url).map_err(|e| ServiceError::permanent(e.to_string()))?;
    let body = json!({
        "userId": d.sub, "scoreGiven": d.score_given, "scoreMaximum": d.score_maximum,
        "comment": d.comment, "timestamp": d.timestamp,
        "activityProgress": "Completed", "gradingProgress": "FullyGraded",
    });
    let resp = lab
        .lti
        .http
        .post(&url)
        .bearer_auth(token)
        .header("Content-Type", "application/vnd.ims.lis.v1.score+json")
        .body(body.to_string())
        .send()
        .await
        .map_err(|e| ServiceError::transient(format!("posting the score: {e}")))?;
    let status = resp.status();
    if status.is_success() {
        return Ok(());
    }
    if status.as_u16() == 401 {
        lab.lti.tokens.forget(platform.id);
    }
    let text = resp.text().await.unwrap_or_default();
    Err(ServiceError::from_status(
        "posting the score",
        status,
        &text,
    ))
}

/// Send the due scores; the time until the next one is due.
pub async fn run_due(lab: &Service) -> ApiResult<Option<Duration>> {
    let due = store::due_scores(&lab.db, &db::now(), BATCH).await?;
    for d in &due {
        let outcome = send(lab, d).await;
        let err = outcome.as_ref().err().map(|e| e.reason.as_str());
        if let Some(e) = err {
            tracing::warn!("LTI score {}: {e}", d.id);
        }
        match &outcome {
            Ok(()) => store::score_sent(&lab.db, d.id, &d.timestamp, err).await?,
            Err(e) if e.retry => {
                let next = time::OffsetDateTime::now_utc()
                    + time::Duration::try_from(backoff(d.tries + 1))
                        .unwrap_or(time::Duration::MINUTE);
                store::score_retry(&lab.db, d.id, &d.timestamp, err, &db::fmt_time(next)).await?
            }
            Err(_) => store::score_failed(&lab.db, d.id, &d.timestamp, err).await?,
        }
    }
    let next = store::next_due(&lab.db).await?;
    Ok(next.and_then(|t| db::parse_time(&t)).map(|t| {
        let left = t - time::OffsetDateTime::now_utc();
        Duration::try_from(left).unwrap_or(Duration::ZERO)
    }))
}

/// The passback worker and the grading-event listener.
pub fn spawn_worker(lab: Service) {
    let listener = lab.clone();
    let mut graded = lab.events.subscribe_attempts_graded();
    tokio::spawn(async move {
        if let Err(e) = catch_up(&listener.db).await {
            tracing::error!("LTI passback catch-up: {e}");
        }
        listener.lti.passback.notify_one();
        loop {
            use tokio::sync::broadcast::error::RecvError;
            let r = match graded.recv().await {
                Ok(e) => queue_attempt(&listener.db, e.attempt_id).await,
                Err(RecvError::Lagged(_)) => catch_up(&listener.db).await.map(|n| n > 0),
                Err(RecvError::Closed) => return,
            };
            match r {
                Ok(true) => listener.lti.passback.notify_one(),
                Ok(false) => {}
                Err(e) => tracing::error!("LTI passback: queueing a score: {e}"),
            }
        }
    });
    tokio::spawn(async move {
        loop {
            let wait = match run_due(&lab).await {
                Ok(next) => next
                    .unwrap_or(Duration::from_secs(60))
                    .min(Duration::from_secs(60)),
                Err(e) => {
                    tracing::error!("LTI passback: {e}");
                    Duration::from_secs(30)
                }
            };
            tokio::select! {
                _ = lab.lti.passback.notified() => {}
                _ = tokio::time::sleep(wait) => {}
            }
        }
    });
}

/// A score's passback as the gradebook shows it.
#[derive(Debug, Clone, Serialize)]
pub struct Passback {
    #[serde(skip)]
    pub user_id: i64,
    /// `pending` (queued or retrying), `sent`, or `failed` (the LMS refused it).
    pub state: String,
    pub score: f64,
    pub tries: i64,
    pub last_error: Option<String>,
    /// When the next try is due (a pending score only).
    pub next_try_at: Option<String>,
    pub sent_at: Option<String>,
}

/// The passback state of each student's score in an assignment (by student id).
pub async fn states(db: &SqlitePool, assignment: i64) -> ApiResult<HashMap<i64, Passback>> {
    let rows = store::passbacks(db, assignment).await?;
    Ok(rows.into_iter().map(|p| (p.user_id, p)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_its_cap() {
        assert_eq!(backoff(1), Duration::from_secs(1));
        assert_eq!(backoff(4), Duration::from_secs(8));
        assert_eq!(backoff(40), MAX_BACKOFF);
    }

    #[test]
    fn the_scores_url_extends_the_line_items_path() {
        assert_eq!(
            scores_url("https://lms.example/ags/c1/lineitems/7?type=x").unwrap(),
            "https://lms.example/ags/c1/lineitems/7/scores?type=x"
        );
    }
}
