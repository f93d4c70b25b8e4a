//! Events of the lab that other parts wait for: a job reaching its end. A tokio
//! `broadcast` channel, so any number of waiters each see every event and a
//! publisher never blocks on them; a waiter that falls behind is told so (and
//! then reads the database, which stays the truth).

use crate::lab::job_status::JobStatus;
use tokio::sync::broadcast;

/// Events a waiter may fall behind by before it is told it lagged.
const CAPACITY: usize = 1024;

/// A job ended; its row (status, metrics, recording) is committed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JobEnded {
    pub id: i64,
    pub status: JobStatus,
}

/// An attempt got a grade (its grade row is committed): LTI grade passback waits
/// for these.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AttemptGraded {
    pub attempt_id: i64,
}

/// The lab's event channels.
#[derive(Clone)]
pub struct Events {
    job_ended: broadcast::Sender<JobEnded>,
    attempt_graded: broadcast::Sender<AttemptGraded>,
}

impl Default for Events {
    fn default() -> Self {
        Self {
            job_ended: broadcast::channel(CAPACITY).0,
            attempt_graded: broadcast::channel(CAPACITY).0,
        }
    }
}

impl Events {
    /// Tell every waiter that a job ended (nobody listening is fine).
    pub fn job_ended(&self, e: JobEnded) {
        let _ = self.job_ended.send(e);
    }

    /// Receive the job ends from now on. Subscribe before reading the job's row,
    /// so an end between the two is not missed.
    pub fn subscribe_job_ends(&self) -> broadcast::Receiver<JobEnded> {
        self.job_ended.subscribe()
    }

    /// Tell the listeners that an attempt was graded (nobody listening is fine).
    pub fn attempt_graded(&self, e: AttemptGraded) {
        let _ = self.attempt_graded.send(e);
    }

    /// Receive the gradings from now on.
    pub fn subscribe_attempts_graded(&self) -> broadcast::Receiver<AttemptGraded> {
        self.attempt_graded.subscribe()
    }
}

/// Wait until job `id` ends, at most until `deadline`; true if it did. `rx` must
/// have been subscribed before the caller last saw the job running. A lagged
/// receiver answers `None`: the caller then reads the database.
pub async fn wait_job_end(
    rx: &mut broadcast::Receiver<JobEnded>,
    id: i64,
    deadline: tokio::time::Instant,
) -> Option<bool> {
    loop {
        match tokio::time::timeout_at(deadline, rx.recv()).await {
            Err(_) => return Some(false),
            Ok(Ok(e)) if e.id == id => return Some(true),
            Ok(Ok(_)) => {}
            Ok(Err(broadcast::error::RecvError::Lagged(_))) => return None,
            Ok(Err(broadcast::error::RecvError::Closed)) => return Some(false),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[tokio::test]
    async fn a_waiter_sees_its_job_end_and_not_another() {
        let ev = Events::default();
        let mut rx = ev.subscribe_job_ends();
        let publisher = ev.clone();
        tokio::spawn(async move {
            publisher.job_ended(JobEnded {
                id: 1,
                status: JobStatus::Done,
            });
            publisher.job_ended(JobEnded {
                id: 2,
                status: JobStatus::Cancelled,
            });
        });
        let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
        assert_eq!(wait_job_end(&mut rx, 2, deadline).await, Some(true));
        // Nothing more comes: the wait ends at its deadline, answering false.
        let soon = tokio::time::Instant::now() + Duration::from_millis(50);
        assert_eq!(wait_job_end(&mut rx, 3, soon).await, Some(false));
    }
}
