//! The lab's domain: accounts, courses, jobs, rigs and their slots, the live
//! streams and grading. Plain structs and functions over the database pool; nothing
//! here knows about HTTP (the `http` layer calls in, never the other way).

pub mod accounts;
pub mod courses;
pub mod error;
pub mod events;
pub mod grading;
pub mod job_status;
pub mod jobs;
pub mod limits;
pub mod live;
pub mod lti;
pub mod rigs;

use live::LiveRegistry;
use rigs::Rigs;
use sqlx::SqlitePool;
use std::path::PathBuf;
use std::sync::Arc;
use tokio::sync::Semaphore;

/// Server settings (from `cartpole-lab serve`'s flags).
#[derive(Debug, Clone)]
pub struct Config {
    /// Most jobs one student may have queued on one rig.
    pub queued_limit_rig: i64,
    /// Most jobs one student may have queued on the virtual target.
    pub queued_limit_virtual: i64,
    /// Virtual runs computed at once (the other cores; the rt-loop keeps one).
    pub virtual_workers: usize,
    /// The web UI's built files.
    pub web_dir: PathBuf,
    /// `--public-url`'s origin (`https://lab.example.edu`): the origin a browser's
    /// state-changing requests must come from, and `Secure` cookies when https.
    pub public_origin: Option<String>,
    /// API token lifetimes (`--token-days`, `--token-max-days`).
    pub tokens: accounts::tokens::TokenPolicy,
    /// Take the client's address from `X-Forwarded-For` (behind a reverse proxy).
    pub forwarded_for: bool,
}

impl Config {
    /// Whether cookies get `Secure`: the public URL is https.
    pub fn secure_cookies(&self) -> bool {
        self.public_origin
            .as_deref()
            .is_some_and(|o| o.starts_with("https://"))
    }
}

impl Default for Config {
    fn default() -> Self {
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(2);
        Self {
            queued_limit_rig: 5,
            queued_limit_virtual: 50,
            virtual_workers: cores.saturating_sub(1).max(1),
            web_dir: PathBuf::from("web/dist"),
            public_origin: None,
            tokens: Default::default(),
            forwarded_for: false,
        }
    }
}

/// The lab at run time: the database, the configuration, the live streams, the
/// rigs and the virtual-run pool. Cheap to clone (handles only).
#[derive(Clone)]
pub struct Lab {
    pub db: SqlitePool,
    pub config: Arc<Config>,
    pub live: LiveRegistry,
    pub rigs: Arc<Rigs>,
    /// Bounds the virtual runs computed at once on the blocking pool.
    pub virtual_pool: Arc<Semaphore>,
    /// Job ends, for the grader and for whoever waits on a job.
    pub events: events::Events,
}

impl Lab {
    pub fn new(db: SqlitePool, config: Config, rigs: Rigs) -> Self {
        let workers = config.virtual_workers.max(1);
        Self {
            db,
            config: Arc::new(config),
            live: LiveRegistry::default(),
            rigs: Arc::new(rigs),
            virtual_pool: Arc::new(Semaphore::new(workers)),
            events: events::Events::default(),
        }
    }
}
