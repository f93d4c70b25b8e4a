//! Password guessing is slowed per account: after [`FREE_FAILURES`] wrong
//! passwords in a row for one name, further attempts on that name are refused (429)
//! for a pause that doubles with each further failure, up to [`MAX_PAUSE`]. A right
//! password clears the count. Kept in memory: a restart forgets it, which costs an
//! attacker a restart of the lab, not a free run.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Wrong passwords in a row that cost nothing.
pub const FREE_FAILURES: u32 = 5;
/// The first pause after them.
pub const FIRST_PAUSE: Duration = Duration::from_secs(2);
/// The longest pause.
pub const MAX_PAUSE: Duration = Duration::from_secs(300);
/// Names remembered at most (oldest forgotten first): a flood of made-up names
/// must not grow the table without bound.
const MAX_NAMES: usize = 10_000;

#[derive(Debug, Default)]
pub struct LoginThrottle {
    failures: Mutex<HashMap<String, (u32, Instant)>>,
}

impl LoginThrottle {
    /// `Err(wait)` while `name` is paused.
    pub fn check(&self, name: &str, now: Instant) -> Result<(), Duration> {
        let map = self.failures.lock().unwrap_or_else(|e| e.into_inner());
        match map.get(name) {
            Some(&(n, last)) if n >= FREE_FAILURES => {
                let until = last + pause(n);
                if now < until {
                    Err(until - now)
                } else {
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }

    pub fn failed(&self, name: &str, now: Instant) {
        let mut map = self.failures.lock().unwrap_or_else(|e| e.into_inner());
        if map.len() >= MAX_NAMES && !map.contains_key(name) {
            if let Some(oldest) = map.iter().min_by_key(|(_, v)| v.1).map(|(k, _)| k.clone()) {
                map.remove(&oldest);
            }
        }
        let e = map.entry(name.to_string()).or_insert((0, now));
        *e = (e.0.saturating_add(1), now);
    }

    pub fn succeeded(&self, name: &str) {
        self.failures
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(name);
    }
}

/// The pause after `n` failures in a row (n >= FREE_FAILURES).
fn pause(n: u32) -> Duration {
    let doublings = n.saturating_sub(FREE_FAILURES).min(16);
    (FIRST_PAUSE * 2u32.pow(doublings)).min(MAX_PAUSE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pauses_after_the_free_failures_and_doubles() {
        let t = LoginThrottle::default();
        let t0 = Instant::now();
        for _ in 0..FREE_FAILURES {
            assert!(t.check("bob", t0).is_ok());
            t.failed("bob", t0);
        }
        let wait = t.check("bob", t0).unwrap_err();
        assert_eq!(wait, FIRST_PAUSE);
        // Another name is not affected.
        assert!(t.check("alice", t0).is_ok());
        // After the pause one more try; failing it doubles the pause.
        let t1 = t0 + FIRST_PAUSE;
        assert!(t.check("bob", t1).is_ok());
        t.failed("bob", t1);
        assert_eq!(t.check("bob", t1).unwrap_err(), 2 * FIRST_PAUSE);
        t.succeeded("bob");
        assert!(t.check("bob", t1).is_ok());
    }

    #[test]
    fn the_pause_is_bounded() {
        assert_eq!(pause(FREE_FAILURES + 40), MAX_PAUSE);
    }
}
