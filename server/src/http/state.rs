//! What every handler shares: the lab (database, configuration, live streams, rigs,
//! virtual-run pool) and the HTTP layer's own guards. Only the `http` layer sees it.

use crate::http::ws_limits::LiveConnections;
use crate::lab::accounts::login_throttle::LoginThrottle;
use crate::lab::rigs::Rigs;
use crate::lab::{Config, Lab};
use sqlx::SqlitePool;
use std::sync::Arc;

/// The state handlers get through `State<AppState>`; cheap to clone. It derefs to
/// the [`Lab`] so handlers read `st.db`, `st.rigs`, ...
#[derive(Clone)]
pub struct AppState {
    pub lab: Lab,
    /// Wrong passwords per account name and client address, to slow guessing.
    pub login_throttle: Arc<LoginThrottle>,
    /// Open live WebSocket connections per user.
    pub live_connections: Arc<LiveConnections>,
    /// LTI's HTTP client, key-set and token caches, passback wake-up.
    pub lti: Arc<crate::lab::lti::Lti>,
}

impl AppState {
    pub fn new(db: SqlitePool, config: Config, rigs: Rigs) -> Self {
        Self::from_lab(Lab::new(db, config, rigs))
    }

    pub fn from_lab(lab: Lab) -> Self {
        Self {
            lab,
            login_throttle: Arc::default(),
            live_connections: Arc::default(),
            lti: Arc::default(),
        }
    }

    /// The part of the lab that LTI's passback, roster sync and their workers use.
    pub fn lti_service(&self) -> crate::lab::lti::Service {
        crate::lab::lti::Service {
            db: self.lab.db.clone(),
            lti: self.lti.clone(),
            events: self.lab.events.clone(),
        }
    }
}

impl std::ops::Deref for AppState {
    type Target = Lab;
    fn deref(&self) -> &Lab {
        &self.lab
    }
}
