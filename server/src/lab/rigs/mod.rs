//! Rigs: one row each (name, backend, parameters, status) and, in memory, its
//! driver, its worker's wake-up and its live status (docs/api.md, "Rigs").

pub mod agent_protocol;
pub mod driver;
pub mod queue;
pub mod remote;
pub mod rt_rig;
pub mod slots;
pub mod store;
pub mod tokens;

use crate::lab::error::{ApiError, ApiResult};
use driver::RigDriver;
use rt_loop::RigParams;
use serde::Serialize;
use sqlx::SqlitePool;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use tokio::sync::{watch, Notify};

/// What spectators see of a rig.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigStatus {
    pub status: &'static str,
    pub job: Option<i64>,
}

/// How a rig is reached.
pub struct RigSpec {
    pub name: String,
    pub backend: &'static str,
    pub device: Option<String>,
    pub params_file: Option<String>,
    pub params: RigParams,
    /// `None`: the rig cannot run (its backend is not available): it stays offline.
    pub driver: Option<Box<dyn RigDriver>>,
    /// A rig served by a rig agent: its link (the driver is a `RemoteRig` on it).
    pub link: Option<Arc<remote::AgentLink>>,
}

impl RigSpec {
    /// A rig served by a rig agent: offline until its agent connects, its model the
    /// last one an agent declared (`params`).
    pub fn remote(name: &str, params: RigParams) -> Self {
        let link = remote::AgentLink::new(name);
        Self {
            name: name.to_string(),
            backend: "serial",
            device: None,
            params_file: None,
            params,
            driver: Some(Box::new(remote::RemoteRig::new(link.clone()))),
            link: Some(link),
        }
    }
}

/// A rig at run time.
pub struct RigRuntime {
    pub name: String,
    params: RwLock<RigParams>,
    pub(crate) wake: Notify,
    pub status: watch::Sender<RigStatus>,
    driver: Mutex<Option<Box<dyn RigDriver>>>,
    current: Mutex<Option<(i64, Arc<AtomicBool>, String)>>,
    /// Set for a rig served by a rig agent.
    pub link: Option<Arc<remote::AgentLink>>,
}

impl RigRuntime {
    pub fn is_offline(&self) -> bool {
        self.status.borrow().status == "offline"
    }

    pub fn is_busy(&self) -> bool {
        self.status.borrow().status == "busy"
    }

    /// The rig's declared model (for a remote rig, the one its agent announced).
    pub fn params(&self) -> RigParams {
        self.params
            .read()
            .map(|p| p.clone())
            .unwrap_or_else(|p| p.into_inner().clone())
    }

    /// A remote rig's agent announced its model, backend and device.
    pub async fn declare(
        &self,
        db: &SqlitePool,
        params: RigParams,
        backend: &str,
        device: Option<&str>,
    ) -> anyhow::Result<()> {
        let json = serde_json::to_string(&params)?;
        if let Ok(mut p) = self.params.write() {
            *p = params;
        }
        store::set_declared(db, &self.name, &json, backend, device).await?;
        Ok(())
    }

    /// Whether the driver can take a run (it is here, and ready); tells a driver
    /// that keeps a copy of the last run's recording that it is stored.
    pub(crate) fn driver_stored(&self) -> bool {
        match self.driver.lock() {
            Ok(mut g) => g.as_mut().is_some_and(|d| {
                d.stored();
                d.is_ready()
            }),
            Err(_) => false,
        }
    }

    /// Whether the driver is here and ready for a run.
    pub fn driver_ready(&self) -> bool {
        match self.driver.lock() {
            Ok(g) => g.as_ref().is_some_and(|d| d.is_ready()),
            Err(_) => false,
        }
    }

    pub(crate) fn take_driver(&self) -> Option<Box<dyn RigDriver>> {
        self.driver.lock().ok()?.take()
    }

    pub(crate) fn put_driver(&self, d: Box<dyn RigDriver>) {
        if let Ok(mut g) = self.driver.lock() {
            *g = Some(d);
        }
    }

    pub(crate) fn begin(&self, job: i64, cancel: Arc<AtomicBool>) {
        if let Ok(mut g) = self.current.lock() {
            *g = Some((job, cancel, String::new()));
        }
    }

    pub(crate) fn end(&self) {
        if let Ok(mut g) = self.current.lock() {
            *g = None;
        }
    }

    /// Ask the worker to abort `job` if it is the one running.
    pub fn cancel(&self, job: i64, by: &str) {
        if let Ok(mut g) = self.current.lock() {
            if let Some((id, flag, who)) = g.as_mut() {
                if *id == job {
                    *who = by.to_string();
                    flag.store(true, Ordering::Release);
                }
            }
        }
    }

    pub(crate) fn cancelled_by(&self) -> String {
        let who = self
            .current
            .lock()
            .ok()
            .and_then(|g| g.as_ref().map(|c| c.2.clone()));
        format!("cancelled by {} during the run", who.unwrap_or_default())
    }

    pub(crate) async fn set_status(&self, db: &SqlitePool, status: &'static str, job: Option<i64>) {
        // `send_replace`: the value changes even with no spectator subscribed.
        self.status.send_replace(RigStatus { status, job });
        if let Err(e) = store::set_status(db, &self.name, status).await {
            tracing::error!("rig {}: status: {e}", self.name);
        }
    }
}

/// All rigs of this server (a rig served by an agent may join while it runs).
#[derive(Default)]
pub struct Rigs {
    map: RwLock<BTreeMap<String, Arc<RigRuntime>>>,
}

impl Rigs {
    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<String, Arc<RigRuntime>>> {
        self.map.read().unwrap_or_else(|p| p.into_inner())
    }

    pub fn get(&self, name: &str) -> Option<Arc<RigRuntime>> {
        self.read().get(name).cloned()
    }

    pub fn names(&self) -> Vec<String> {
        self.read().keys().cloned().collect()
    }

    pub fn all(&self) -> Vec<Arc<RigRuntime>> {
        self.read().values().cloned().collect()
    }

    /// Tell a rig's worker that its queue changed.
    pub fn wake(&self, name: &str) {
        if let Some(r) = self.read().get(name) {
            r.wake.notify_one();
        }
    }

    /// Add a rig served by an agent (its token was made while the server ran); the
    /// caller starts its worker. `None` if a rig of that name exists.
    pub async fn add_remote(
        &self,
        db: &SqlitePool,
        name: &str,
    ) -> anyhow::Result<Option<Arc<RigRuntime>>> {
        if self.get(name).is_some() {
            return Ok(None);
        }
        let params = last_declared(db, name).await?.unwrap_or_default();
        let rt = Arc::new(register_one(db, RigSpec::remote(name, params)).await?);
        let mut map = self.map.write().unwrap_or_else(|p| p.into_inner());
        if map.contains_key(name) {
            return Ok(None);
        }
        map.insert(name.to_string(), rt.clone());
        Ok(Some(rt))
    }

    /// Register the rigs in the database (rows kept across restarts, their
    /// `open_queue` choice too) and build their run-time state. Every rig starts
    /// idle with its force at zero: a run cut by a restart does not resume.
    pub async fn register(db: &SqlitePool, specs: Vec<RigSpec>) -> anyhow::Result<Self> {
        let mut map = BTreeMap::new();
        for s in specs {
            let name = s.name.clone();
            map.insert(name, Arc::new(register_one(db, s).await?));
        }
        Ok(Self {
            map: RwLock::new(map),
        })
    }
}

/// The specs of the rigs served by agents: every name with a live rig token, but
/// those attached here (`local`), each with the model its agent last declared.
pub async fn remote_specs(db: &SqlitePool, local: &[String]) -> anyhow::Result<Vec<RigSpec>> {
    let mut out = Vec::new();
    for name in tokens::rigs_with_tokens(db).await? {
        if local.contains(&name) {
            tracing::warn!("rig {name}: attached here, so its rig token is not used");
            continue;
        }
        let params = last_declared(db, &name).await?.unwrap_or_default();
        out.push(RigSpec::remote(&name, params));
    }
    Ok(out)
}

/// The model last stored for a rig (its agent's declaration), if any.
async fn last_declared(db: &SqlitePool, name: &str) -> anyhow::Result<Option<RigParams>> {
    let json = store::params_json(db, name).await?;
    Ok(json.and_then(|j| serde_json::from_str(&j).ok()))
}

/// Store a rig's row and build its run-time state.
async fn register_one(db: &SqlitePool, s: RigSpec) -> anyhow::Result<RigRuntime> {
    // A remote rig is offline until its agent says hello.
    let status = if s.driver.is_some() && s.link.is_none() {
        "idle"
    } else {
        "offline"
    };
    let attached = if s.link.is_some() { "agent" } else { "local" };
    let params_json = serde_json::to_string(&s.params)?;
    store::upsert(
        db,
        &store::NewRig {
            name: &s.name,
            backend: s.backend,
            device: s.device.as_deref(),
            params_file: s.params_file.as_deref(),
            params_json: &params_json,
            status,
            attached,
        },
    )
    .await?;
    Ok(RigRuntime {
        name: s.name,
        params: RwLock::new(s.params),
        wake: Notify::new(),
        status: watch::channel(RigStatus { status, job: None }).0,
        driver: Mutex::new(s.driver),
        current: Mutex::new(None),
        link: s.link,
    })
}

/// A rig as the API shows it.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RigView {
    pub name: String,
    pub backend: String,
    pub device: Option<String>,
    pub params_file: Option<String>,
    pub status: String,
    pub open_queue: bool,
    pub queued: i64,
    pub running_job: Option<i64>,
    #[schema(value_type = Object)]
    pub current_slot: Option<serde_json::Value>,
    /// `local` (this server drives it) or `agent` (a rig agent on another machine).
    pub attached: String,
    /// A remote rig's link to its agent: state, address, round-trip time, heartbeat.
    pub link: Option<remote::LinkView>,
}

/// A rig's row with its queue, running job, current slot and link.
pub async fn view(db: &SqlitePool, rig: &RigRuntime) -> ApiResult<RigView> {
    let store::RigRow {
        name,
        backend,
        device,
        params_file,
        status,
        open_queue,
        attached,
    } = store::row(db, &rig.name)
        .await?
        .ok_or_else(|| ApiError::not_found("rig"))?;
    let running_job = store::running_job(db, &name).await?;
    Ok(RigView {
        queued: queue::queued_count(db, &name).await?,
        current_slot: slots::current_slot(db, &name).await?,
        name,
        backend,
        device,
        params_file,
        status,
        open_queue,
        running_job,
        attached,
        link: rig.link.as_ref().map(|l| l.view()),
    })
}

/// Set whether a rig's queue is open to everyone (else only a slot's holder runs).
pub async fn set_open_queue(db: &SqlitePool, name: &str, open: bool) -> ApiResult<()> {
    Ok(store::set_open_queue(db, name, open).await?)
}

/// Bring an offline rig back to idle (after someone looked at it); 409 when its
/// backend is not available in this server.
pub async fn bring_online(db: &SqlitePool, rig: &RigRuntime) -> ApiResult<()> {
    if !rig.is_offline() {
        return Ok(());
    }
    if rig.driver.lock().map(|d| d.is_none()).unwrap_or(true) {
        return Err(
            ApiError::conflict("this rig's backend is not available in this server")
                .with_field("online"),
        );
    }
    if !rig.driver_ready() {
        return Err(ApiError::conflict("this rig's agent is not connected").with_field("online"));
    }
    rig.set_status(db, "idle", None).await;
    Ok(())
}
