//! Password guessing is slowed two ways, both kept in memory (a restart forgets
//! them, which costs an attacker a restart of the lab, not a free run):
//! - per account name *and* client address: after [`FREE_FAILURES`] wrong passwords
//!   in a row, that address's attempts on that name pause for a time that doubles
//!   with each further failure, from [`FIRST_PAUSE`] up to [`MAX_PAUSE`]; a right
//!   password clears it. Someone else's guessing from another address therefore
//!   cannot lock the account's owner out. An admin may lift a name's pauses.
//! - per client address across names: each wrong password fills a bucket that
//!   drains one failure per [`ADDRESS_DRAIN`]; at [`ADDRESS_FAILURES`] the address
//!   is refused until it has drained one, so spraying many names is limited too.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Wrong passwords in a row for one name from one address that cost nothing.
pub const FREE_FAILURES: u32 = 5;
/// The first pause after them.
pub const FIRST_PAUSE: Duration = Duration::from_secs(2);
/// The longest pause.
pub const MAX_PAUSE: Duration = Duration::from_secs(300);
/// Wrong passwords (any names) an address may have in its bucket.
pub const ADDRESS_FAILURES: f64 = 30.0;
/// The bucket drains one failure per this (6 a minute).
pub const ADDRESS_DRAIN: Duration = Duration::from_secs(10);
/// Entries remembered at most per table (oldest forgotten first): a flood of
/// made-up names or addresses must not grow them without bound.
const MAX_ENTRIES: usize = 10_000;

/// Why a login is refused for now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pause {
    /// This name from this address.
    Name(Duration),
    /// This address, whatever the name.
    Address(Duration),
}

#[derive(Debug, Default)]
pub struct LoginThrottle {
    /// (name, address) -> (failures in a row, last failure).
    pairs: Mutex<HashMap<(String, IpAddr), (u32, Instant)>>,
    /// address -> (bucket level, when it was last updated).
    addresses: Mutex<HashMap<IpAddr, (f64, Instant)>>,
}

fn evict_oldest<K: Clone + Eq + std::hash::Hash, V>(
    map: &mut HashMap<K, V>,
    key: &K,
    at: impl Fn(&V) -> Instant,
) {
    if map.len() >= MAX_ENTRIES && !map.contains_key(key) {
        if let Some(oldest) = map
            .iter()
            .min_by_key(|(_, v)| at(v))
            .map(|(k, _)| k.clone())
        {
            map.remove(&oldest);
        }
    }
}

/// The bucket level at `now` after draining since `then`.
fn drained(level: f64, then: Instant, now: Instant) -> f64 {
    let gone = now.saturating_duration_since(then).as_secs_f64() / ADDRESS_DRAIN.as_secs_f64();
    (level - gone).max(0.0)
}

impl LoginThrottle {
    /// `Err(pause)` while `name` from `addr` may not try.
    pub fn check(&self, name: &str, addr: IpAddr, now: Instant) -> Result<(), Pause> {
        {
            let a = self.addresses.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(&(level, then)) = a.get(&addr) {
                let level = drained(level, then, now);
                if level + 1.0 > ADDRESS_FAILURES {
                    let wait = (level + 1.0 - ADDRESS_FAILURES) * ADDRESS_DRAIN.as_secs_f64();
                    return Err(Pause::Address(Duration::from_secs_f64(wait)));
                }
            }
        }
        let map = self.pairs.lock().unwrap_or_else(|e| e.into_inner());
        match map.get(&(name.to_string(), addr)) {
            Some(&(n, last)) if n >= FREE_FAILURES => {
                let until = last + pause(n);
                if now < until {
                    Err(Pause::Name(until - now))
                } else {
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }

    pub fn failed(&self, name: &str, addr: IpAddr, now: Instant) {
        {
            let mut a = self.addresses.lock().unwrap_or_else(|e| e.into_inner());
            evict_oldest(&mut a, &addr, |v| v.1);
            let e = a.entry(addr).or_insert((0.0, now));
            *e = (drained(e.0, e.1, now) + 1.0, now);
        }
        let key = (name.to_string(), addr);
        let mut map = self.pairs.lock().unwrap_or_else(|e| e.into_inner());
        evict_oldest(&mut map, &key, |v| v.1);
        let e = map.entry(key).or_insert((0, now));
        *e = (e.0.saturating_add(1), now);
    }

    /// A right password clears the name's count from that address (not the
    /// address's bucket: logging into one's own account must not reset spraying).
    pub fn succeeded(&self, name: &str, addr: IpAddr) {
        self.pairs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&(name.to_string(), addr));
    }

    /// Lift every pause on `name` (an admin's decision); returns how many.
    pub fn lift(&self, name: &str) -> usize {
        let mut map = self.pairs.lock().unwrap_or_else(|e| e.into_inner());
        let before = map.len();
        map.retain(|(n, _), _| n != name);
        before - map.len()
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

    const A: IpAddr = IpAddr::V4(std::net::Ipv4Addr::new(10, 0, 0, 1));
    const B: IpAddr = IpAddr::V4(std::net::Ipv4Addr::new(10, 0, 0, 2));

    #[test]
    fn pauses_after_the_free_failures_and_doubles() {
        let t = LoginThrottle::default();
        let t0 = Instant::now();
        for _ in 0..FREE_FAILURES {
            assert!(t.check("bob", A, t0).is_ok());
            t.failed("bob", A, t0);
        }
        assert_eq!(t.check("bob", A, t0), Err(Pause::Name(FIRST_PAUSE)));
        // Another name, and the same name from another address, are not affected.
        assert!(t.check("alice", A, t0).is_ok());
        assert!(t.check("bob", B, t0).is_ok());
        // After the pause one more try; failing it doubles the pause.
        let t1 = t0 + FIRST_PAUSE;
        assert!(t.check("bob", A, t1).is_ok());
        t.failed("bob", A, t1);
        assert_eq!(t.check("bob", A, t1), Err(Pause::Name(2 * FIRST_PAUSE)));
        t.succeeded("bob", A);
        assert!(t.check("bob", A, t1).is_ok());
        for _ in 0..FREE_FAILURES {
            t.failed("bob", B, t1);
        }
        assert!(t.check("bob", B, t1).is_err());
        assert_eq!(t.lift("bob"), 1);
        assert!(t.check("bob", B, t1).is_ok());
    }

    #[test]
    fn spraying_names_fills_the_address_bucket() {
        let t = LoginThrottle::default();
        let t0 = Instant::now();
        for i in 0..ADDRESS_FAILURES as usize {
            assert!(t.check(&format!("u{i}"), A, t0).is_ok(), "{i}");
            t.failed(&format!("u{i}"), A, t0);
        }
        let Err(Pause::Address(wait)) = t.check("fresh", A, t0) else {
            panic!("not paused")
        };
        assert_eq!(wait, ADDRESS_DRAIN);
        assert!(t.check("fresh", B, t0).is_ok());
        assert!(t.check("fresh", A, t0 + ADDRESS_DRAIN).is_ok());
    }

    #[test]
    fn the_pause_is_bounded() {
        assert_eq!(pause(FREE_FAILURES + 40), MAX_PAUSE);
    }
}
