//! What every handler shares: the database, the configuration, the live streams,
//! the rigs and the virtual-run pool.

use crate::live::LiveRegistry;
use crate::rigs::Rigs;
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
    /// `--public-url`'s origin (`https://lab.example.edu`): the Origin requests must
    /// come from, and `Secure` cookies when it is https.
    pub public_origin: Option<String>,
    /// Token lifetimes.
    pub tokens: crate::tokens::TokenPolicy,
    /// Take the client's address from `X-Forwarded-For` (behind a reverse proxy).
    pub forwarded_for: bool,
}

impl Config {
    /// Whether cookies get `Secure` (the public URL is https).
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

/// The state handlers get through `State<AppState>`; cheap to clone.
#[derive(Clone)]
pub struct AppState {
    pub db: SqlitePool,
    pub config: Arc<Config>,
    pub live: LiveRegistry,
    pub rigs: Arc<Rigs>,
    /// Bounds the virtual runs computed at once on the blocking pool.
    pub virtual_pool: Arc<Semaphore>,
    /// Wrong passwords per account name, to slow guessing.
    pub login_throttle: Arc<crate::login_throttle::LoginThrottle>,
    /// Open live WebSocket connections per user.
    pub live_connections: Arc<crate::ws_limits::LiveConnections>,
}

impl AppState {
    pub fn new(db: SqlitePool, config: Config, rigs: Rigs) -> Self {
        let workers = config.virtual_workers.max(1);
        Self {
            db,
            config: Arc::new(config),
            live: LiveRegistry::default(),
            rigs: Arc::new(rigs),
            virtual_pool: Arc::new(Semaphore::new(workers)),
            login_throttle: Arc::default(),
            live_connections: Arc::default(),
        }
    }
}
