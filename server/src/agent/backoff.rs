//! Reconnection delays: exponential from [`FIRST`] to [`LONGEST`], each drawn at
//! random from its upper half ("equal jitter", AWS Architecture Blog, "Exponential
//! Backoff And Jitter", 2015), so that agents cut off together do not return in
//! step, and a refused agent never retries in a tight loop.

use rand::Rng;
use std::time::Duration;

/// The first delay's upper bound.
pub const FIRST: Duration = Duration::from_millis(500);
/// The longest delay.
pub const LONGEST: Duration = Duration::from_secs(30);

#[derive(Debug, Default)]
pub struct Backoff {
    failures: u32,
}

impl Backoff {
    /// The delay before the next attempt (each call doubles the bound).
    pub fn next_delay(&mut self) -> Duration {
        let bound = FIRST
            .saturating_mul(1u32 << self.failures.min(16))
            .min(LONGEST);
        self.failures = self.failures.saturating_add(1);
        let half = bound / 2;
        half + half.mul_f64(rand::thread_rng().gen::<f64>())
    }

    /// The link was healthy: start again from the shortest delay.
    pub fn reset(&mut self) {
        self.failures = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_double_up_to_the_cap_and_stay_in_their_upper_half() {
        let mut b = Backoff::default();
        let mut bound = FIRST;
        for _ in 0..12 {
            let d = b.next_delay();
            assert!(d >= bound / 2 && d <= bound, "{d:?} for bound {bound:?}");
            bound = (bound * 2).min(LONGEST);
        }
        b.reset();
        assert!(b.next_delay() <= FIRST);
    }

    #[test]
    fn jitter_spreads_agents_that_failed_together() {
        let delays: Vec<Duration> = (0..20)
            .map(|_| {
                let mut b = Backoff::default();
                b.next_delay();
                b.next_delay()
            })
            .collect();
        let (lo, hi) = (delays.iter().min().unwrap(), delays.iter().max().unwrap());
        assert!(*hi - *lo > Duration::from_millis(100), "{lo:?}..{hi:?}");
    }
}
