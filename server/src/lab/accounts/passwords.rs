//! Password hashing and checking on a bounded pool.
//!
//! An argon2id check costs its memory parameter (19 MiB) and tens of ms of one core
//! on purpose. Run without a bound, a class logging in at once multiplies that by the
//! number of blocking threads (hundreds), and glibc keeps the freed blocks in its
//! per-thread arenas. So:
//! - at most one check per core runs at a time ([`PasswordPool::workers`]);
//! - a short queue waits behind them (`QUEUE_PER_WORKER` per worker); past it the
//!   caller gets [`Busy`] with a `Retry-After` estimate (the API answers 503);
//! - each check's memory goes back to the system when it ends: allocations of at
//!   least [`MMAP_THRESHOLD_BYTES`] are served by `mmap` and unmapped on free
//!   (glibc's `M_MMAP_THRESHOLD`; setting it also stops glibc from raising the
//!   threshold after the first large free, which is what kept 2 GB resident).
//!
//! Parameters: argon2id, m = 19 MiB, t = 2, p = 1, the first of OWASP's recommended
//! settings (OWASP Password Storage Cheat Sheet, "Argon2id": m=19456 KiB, t=2, p=1)
//! and the `argon2` crate's default. A stored hash carries its own parameters, so
//! checking an older hash uses the parameters it was made with.
//!
//! An unknown account name is checked against a dummy hash with the same
//! parameters, so that a wrong name and a wrong password take the same time.

use argon2::password_hash::{
    rand_core::OsRng, PasswordHash, PasswordHasher, PasswordVerifier, SaltString,
};
use argon2::{Algorithm, Argon2, Params, Version};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Instant;
use tokio::sync::{OnceCell, Semaphore};

/// argon2 memory cost (KiB): OWASP's m = 19 MiB.
pub const M_COST_KIB: u32 = 19 * 1024;
/// argon2 passes: OWASP's t = 2 at 19 MiB.
pub const T_COST: u32 = 2;
/// argon2 lanes.
pub const P_COST: u32 = 1;
/// Callers that may wait per worker before the pool answers [`Busy`].
pub const QUEUE_PER_WORKER: usize = 16;
/// Allocations this large or larger are mapped and unmapped by the kernel (1 MiB:
/// far below an argon2 block array, far above the server's ordinary allocations).
pub const MMAP_THRESHOLD_BYTES: usize = 1 << 20;

/// The pool is full: try again after about `retry_after_s` seconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Busy {
    pub retry_after_s: u64,
}

/// A failure of the pool.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PasswordError {
    #[error("too many password checks at once: try again in {} s", .0.retry_after_s)]
    Busy(Busy),
    #[error("password hashing failed: {0}")]
    Internal(String),
}

/// The bounded pool of password checks.
pub struct PasswordPool {
    permits: Arc<Semaphore>,
    workers: usize,
    queue: usize,
    /// Interactive callers holding or waiting for a permit.
    in_line: AtomicUsize,
    /// Moving mean of one check's duration (us), for `Retry-After`.
    mean_us: AtomicU64,
    dummy: OnceCell<String>,
}

/// The argon2id hasher with the parameters above.
fn argon2() -> Argon2<'static> {
    let params = Params::new(M_COST_KIB, T_COST, P_COST, None)
        .expect("the argon2 parameters are constants within range");
    Argon2::new(Algorithm::Argon2id, Version::V0x13, params)
}

/// Hash a password now, on this thread (argon2id, PHC string).
pub fn hash_blocking(password: &str) -> Result<String, PasswordError> {
    let salt = SaltString::generate(&mut OsRng);
    argon2()
        .hash_password(password.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(|e| PasswordError::Internal(e.to_string()))
}

/// Check a password against a PHC hash now, on this thread; a malformed hash is a
/// mismatch.
pub fn verify_blocking(password: &str, hash: &str) -> bool {
    PasswordHash::new(hash)
        .map(|h| argon2().verify_password(password.as_bytes(), &h).is_ok())
        .unwrap_or(false)
}

/// Make large allocations come from `mmap`, so that a finished check's 19 MiB goes
/// back to the system (glibc only; other allocators return large blocks already).
fn return_large_allocations() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator tuning; any threshold is valid.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES as libc::c_int);
    }
}

impl PasswordPool {
    /// A pool of `workers` concurrent checks and `queue` waiting callers.
    pub fn new(workers: usize, queue: usize) -> Self {
        return_large_allocations();
        let workers = workers.max(1);
        Self {
            permits: Arc::new(Semaphore::new(workers)),
            workers,
            queue,
            in_line: AtomicUsize::new(0),
            mean_us: AtomicU64::new(40_000),
            dummy: OnceCell::new(),
        }
    }

    /// The process's pool: one worker per core.
    pub fn global() -> &'static PasswordPool {
        static POOL: OnceLock<PasswordPool> = OnceLock::new();
        POOL.get_or_init(|| {
            let cores = std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1);
            PasswordPool::new(cores, cores * QUEUE_PER_WORKER)
        })
    }

    pub fn workers(&self) -> usize {
        self.workers
    }

    /// How long a newcomer would wait, rounded up to whole seconds (at least 1).
    fn retry_after(&self) -> Busy {
        let ahead = self.in_line.load(Ordering::Relaxed) as u64 + 1;
        let us = self.mean_us.load(Ordering::Relaxed);
        let s = (ahead * us).div_ceil(self.workers as u64 * 1_000_000);
        Busy {
            retry_after_s: s.max(1),
        }
    }

    /// Run `f` on a blocking thread once a worker is free. `interactive` callers
    /// count against the queue; a batch (the roster import) waits without bound but
    /// keeps at most `workers` of its items in line, so logins interleave with it.
    async fn run<T: Send + 'static>(
        &self,
        interactive: bool,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, PasswordError> {
        struct InLine<'a>(&'a AtomicUsize, bool);
        impl Drop for InLine<'_> {
            fn drop(&mut self) {
                if self.1 {
                    self.0.fetch_sub(1, Ordering::Relaxed);
                }
            }
        }
        let _in_line = if interactive {
            let n = self.in_line.fetch_add(1, Ordering::Relaxed);
            let guard = InLine(&self.in_line, true);
            if n >= self.workers + self.queue {
                let busy = self.retry_after();
                drop(guard);
                return Err(PasswordError::Busy(busy));
            }
            guard
        } else {
            InLine(&self.in_line, false)
        };
        let permit = self
            .permits
            .clone()
            .acquire_owned()
            .await
            .map_err(|e| PasswordError::Internal(e.to_string()))?;
        let t0 = Instant::now();
        let out = tokio::task::spawn_blocking(move || {
            let out = f();
            drop(permit);
            out
        })
        .await
        .map_err(|e| PasswordError::Internal(e.to_string()))?;
        let us = t0.elapsed().as_micros().min(u64::MAX as u128) as u64;
        let old = self.mean_us.load(Ordering::Relaxed);
        self.mean_us.store((old * 7 + us) / 8, Ordering::Relaxed);
        Ok(out)
    }

    /// Hash a new password.
    pub async fn hash(&self, password: String) -> Result<String, PasswordError> {
        self.run(true, move || hash_blocking(&password)).await?
    }

    /// Check `password` against `hash`, or against the dummy hash when the account
    /// does not exist (`None`, always false), in the same time.
    pub async fn verify(
        &self,
        password: String,
        hash: Option<String>,
    ) -> Result<bool, PasswordError> {
        let (hash, real) = match hash {
            Some(h) => (h, true),
            None => (self.dummy_hash().await?, false),
        };
        let ok = self
            .run(true, move || verify_blocking(&password, &hash))
            .await?;
        Ok(ok && real)
    }

    /// Make the dummy hash now (at start-up), so that the first unknown name costs
    /// one check like any other login.
    pub async fn prepare(&self) -> Result<(), PasswordError> {
        self.dummy_hash().await.map(|_| ())
    }

    /// The hash unknown names are checked against (made once, of a random secret).
    async fn dummy_hash(&self) -> Result<String, PasswordError> {
        self.dummy
            .get_or_try_init(|| async {
                let secret = SaltString::generate(&mut OsRng).to_string();
                self.run(false, move || hash_blocking(&secret)).await?
            })
            .await
            .cloned()
    }

    /// Hash many passwords in parallel on the pool's workers, in order. Not refused
    /// when the pool is busy; it waits its turn beside interactive checks.
    pub async fn hash_many(&self, passwords: Vec<String>) -> Result<Vec<String>, PasswordError> {
        use futures_util::stream::{self, StreamExt, TryStreamExt};
        stream::iter(passwords)
            .map(|pw| async move { self.run(false, move || hash_blocking(&pw)).await? })
            .buffered(self.workers)
            .try_collect()
            .await
    }
}

/// A full pool is a 503 with `Retry-After`; anything else is the server's fault.
impl From<PasswordError> for crate::lab::error::ApiError {
    fn from(e: PasswordError) -> Self {
        use crate::lab::error::ApiError;
        match e {
            PasswordError::Busy(b) => {
                ApiError::new(http::StatusCode::SERVICE_UNAVAILABLE, "busy", e.to_string())
                    .with_retry_after(b.retry_after_s)
            }
            PasswordError::Internal(why) => ApiError::internal(why),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn hashes_check_and_the_dummy_never_matches() {
        let pool = PasswordPool::new(2, 4);
        let h = pool.hash("correct horse".into()).await.unwrap();
        assert!(h.starts_with("$argon2id$v=19$m=19456,t=2,p=1$"), "{h}");
        assert!(pool
            .verify("correct horse".into(), Some(h.clone()))
            .await
            .unwrap());
        assert!(!pool.verify("wrong horse".into(), Some(h)).await.unwrap());
        assert!(!pool.verify("anything".into(), None).await.unwrap());
        let many = pool
            .hash_many(vec![
                "aaaaaaaa".into(),
                "bbbbbbbb".into(),
                "cccccccc".into(),
            ])
            .await
            .unwrap();
        assert!(verify_blocking("bbbbbbbb", &many[1]));
        assert!(!verify_blocking("aaaaaaaa", &many[1]));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn past_the_queue_callers_are_told_to_come_back() {
        let pool = Arc::new(PasswordPool::new(1, 1));
        let h = hash_blocking("password1").unwrap();
        // 1 running + 1 waiting fit; the others are refused at once with a wait.
        let tasks: Vec<_> = (0..6)
            .map(|_| {
                let (pool, h) = (pool.clone(), h.clone());
                tokio::spawn(async move { pool.verify("password1".into(), Some(h)).await })
            })
            .collect();
        let mut ok = 0;
        let mut busy = 0;
        for t in tasks {
            match t.await.unwrap() {
                Ok(true) => ok += 1,
                Err(PasswordError::Busy(b)) => {
                    assert!(b.retry_after_s >= 1);
                    busy += 1
                }
                other => panic!("{other:?}"),
            }
        }
        assert!(ok >= 2, "ok {ok}");
        assert!(busy >= 1, "busy {busy}");
        assert_eq!(pool.in_line.load(Ordering::Relaxed), 0);
    }
}
