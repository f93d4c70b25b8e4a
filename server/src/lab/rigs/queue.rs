//! The queue of one rig: round-robin between students (each student's jobs in
//! submission order; the student served longest ago goes first), restricted to a
//! booked slot's holder while the slot is in effect.

use super::store::queue as store;
use crate::db;
use crate::lab::error::ApiResult;
use sqlx::SqlitePool;
use std::collections::BTreeMap;

/// Time (s) a job takes beyond its duration: precheck-free start, arming, stop.
pub const OVERHEAD_S: f64 = 1.0;

#[derive(Debug, Clone)]
pub struct QueuedJob {
    pub id: i64,
    pub owner_id: i64,
    pub duration_s: f64,
}

/// Round-robin order of `queued` given each owner's last start on the rig.
pub fn round_robin(queued: &[QueuedJob], last_start: &BTreeMap<i64, String>) -> Vec<QueuedJob> {
    let mut by_owner: BTreeMap<i64, Vec<&QueuedJob>> = BTreeMap::new();
    for j in queued {
        by_owner.entry(j.owner_id).or_default().push(j);
    }
    for v in by_owner.values_mut() {
        v.sort_by_key(|j| j.id);
    }
    // Never served first (""), then served longest ago, ties by who queued first.
    let mut owners: Vec<(String, i64, i64)> = by_owner
        .iter()
        .map(|(o, v)| (last_start.get(o).cloned().unwrap_or_default(), v[0].id, *o))
        .collect();
    owners.sort();
    let rounds = by_owner.values().map(Vec::len).max().unwrap_or(0);
    let mut out = Vec::with_capacity(queued.len());
    for round in 0..rounds {
        for (_, _, o) in &owners {
            if let Some(j) = by_owner[o].get(round) {
                out.push((*j).clone());
            }
        }
    }
    out
}

/// The rig's queued jobs in the order they will start (open queue).
pub async fn ordered(pool: &SqlitePool, rig: &str) -> ApiResult<Vec<QueuedJob>> {
    let queued = store::queued(pool, rig).await?;
    let last = store::last_starts(pool, rig).await?;
    Ok(round_robin(&queued, &last.into_iter().collect()))
}

/// Seconds until the running job on the rig ends (0 if none).
async fn running_remaining_s(pool: &SqlitePool, rig: &str) -> ApiResult<f64> {
    Ok(match store::running_times(pool, rig).await? {
        Some((Some(started), d)) => {
            let elapsed = db::parse_time(&started)
                .map(|s| (time::OffsetDateTime::now_utc() - s).as_seconds_f64())
                .unwrap_or(0.0);
            (d + OVERHEAD_S - elapsed).max(0.0)
        }
        _ => 0.0,
    })
}

/// (position, estimated wait in s) of a queued job.
pub async fn place(pool: &SqlitePool, rig: &str, id: i64) -> ApiResult<Option<(usize, f64)>> {
    let order = ordered(pool, rig).await?;
    let Some(pos) = order.iter().position(|j| j.id == id) else {
        return Ok(None);
    };
    let ahead: f64 = order[..pos].iter().map(|j| j.duration_s + OVERHEAD_S).sum();
    Ok(Some((pos, running_remaining_s(pool, rig).await? + ahead)))
}

pub async fn queued_count(pool: &SqlitePool, rig: &str) -> ApiResult<i64> {
    Ok(store::queued_count(pool, rig).await?)
}

/// The holder of the booked slot in effect on the rig now, if any.
pub async fn slot_holder(pool: &SqlitePool, rig: &str) -> ApiResult<Option<i64>> {
    Ok(store::slot_holder(pool, rig, &db::now()).await?)
}

/// The job that may start on the rig now, if any.
pub async fn next_eligible(pool: &SqlitePool, rig: &str) -> ApiResult<Option<i64>> {
    let order = ordered(pool, rig).await?;
    if order.is_empty() {
        return Ok(None);
    }
    if let Some(holder) = slot_holder(pool, rig).await? {
        return Ok(order.iter().find(|j| j.owner_id == holder).map(|j| j.id));
    }
    let open = super::store::open_queue(pool, rig).await?.unwrap_or(false);
    Ok(if open {
        order.first().map(|j| j.id)
    } else {
        None
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn j(id: i64, owner: i64) -> QueuedJob {
        QueuedJob {
            id,
            owner_id: owner,
            duration_s: 1.0,
        }
    }

    #[test]
    fn interleaves_students_and_serves_the_unserved_first() {
        // Student 1 queued three jobs before students 2 and 3 queued one each.
        let q = [j(1, 1), j(2, 1), j(3, 1), j(4, 2), j(5, 3)];
        let order: Vec<i64> = round_robin(&q, &BTreeMap::new())
            .iter()
            .map(|j| j.id)
            .collect();
        assert_eq!(order, [1, 4, 5, 2, 3]);
        // Student 1 was just served, student 2 long ago, 3 never.
        let last = BTreeMap::from([
            (1, "2026-12-12T09:00:00.000Z".into()),
            (2, "2026-12-12T08:00:00.000Z".into()),
        ]);
        let order: Vec<i64> = round_robin(&q, &last).iter().map(|j| j.id).collect();
        assert_eq!(order, [5, 4, 1, 2, 3]);
    }
}
