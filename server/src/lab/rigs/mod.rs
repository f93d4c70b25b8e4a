//! Rigs: one row each (name, backend, parameters, status) and, in memory, its
//! driver, its worker's wake-up and its live status (docs/api.md, "Rigs").

pub mod driver;
pub mod queue;
pub mod rt_rig;
pub mod slots;

use crate::lab::error::{ApiError, ApiResult};
use crate::lab::job_status::JobStatus;
use driver::RigDriver;
use rt_loop::RigParams;
use serde::Serialize;
use sqlx::SqlitePool;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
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
}

/// A rig at run time.
pub struct RigRuntime {
    pub name: String,
    pub params: RigParams,
    pub(crate) wake: Notify,
    pub status: watch::Sender<RigStatus>,
    driver: Mutex<Option<Box<dyn RigDriver>>>,
    current: Mutex<Option<(i64, Arc<AtomicBool>, String)>>,
}

impl RigRuntime {
    pub fn is_offline(&self) -> bool {
        self.status.borrow().status == "offline"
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
        if let Err(e) = sqlx::query("UPDATE rigs SET status = ? WHERE name = ?")
            .bind(status)
            .bind(&self.name)
            .execute(db)
            .await
        {
            tracing::error!("rig {}: status: {e}", self.name);
        }
    }
}

/// All rigs of this server.
#[derive(Default)]
pub struct Rigs {
    map: BTreeMap<String, Arc<RigRuntime>>,
}

impl Rigs {
    pub fn get(&self, name: &str) -> Option<Arc<RigRuntime>> {
        self.map.get(name).cloned()
    }

    pub fn names(&self) -> Vec<String> {
        self.map.keys().cloned().collect()
    }

    pub fn all(&self) -> Vec<Arc<RigRuntime>> {
        self.map.values().cloned().collect()
    }

    /// Tell a rig's worker that its queue changed.
    pub fn wake(&self, name: &str) {
        if let Some(r) = self.map.get(name) {
            r.wake.notify_one();
        }
    }

    /// Register the rigs in the database (rows kept across restarts, their
    /// `open_queue` choice too) and build their run-time state. Every rig starts
    /// idle with its force at zero: a run cut by a restart does not resume.
    pub async fn register(db: &SqlitePool, specs: Vec<RigSpec>) -> anyhow::Result<Self> {
        let mut map = BTreeMap::new();
        for s in specs {
            let status = if s.driver.is_some() {
                "idle"
            } else {
                "offline"
            };
            sqlx::query(
                "INSERT INTO rigs (name, backend, device, params_file, params_json, status) VALUES (?, ?, ?, ?, ?, ?)
                 ON CONFLICT(name) DO UPDATE SET backend = excluded.backend, device = excluded.device,
                    params_file = excluded.params_file, params_json = excluded.params_json, status = excluded.status",
            )
            .bind(&s.name)
            .bind(s.backend)
            .bind(&s.device)
            .bind(&s.params_file)
            .bind(serde_json::to_string(&s.params)?)
            .bind(status)
            .execute(db)
            .await?;
            let rt = RigRuntime {
                name: s.name.clone(),
                params: s.params,
                wake: Notify::new(),
                status: watch::channel(RigStatus { status, job: None }).0,
                driver: Mutex::new(s.driver),
                current: Mutex::new(None),
            };
            map.insert(s.name, Arc::new(rt));
        }
        Ok(Self { map })
    }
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
}

/// A rig's row with its queue, running job and current slot.
pub async fn view(db: &SqlitePool, name: &str) -> ApiResult<RigView> {
    type Row = (String, String, Option<String>, Option<String>, String, bool);
    let row: Option<Row> = sqlx::query_as(
        "SELECT name, backend, device, params_file, status, open_queue FROM rigs WHERE name = ?",
    )
    .bind(name)
    .fetch_optional(db)
    .await?;
    let (name, backend, device, params_file, status, open_queue) =
        row.ok_or_else(|| ApiError::not_found("rig"))?;
    let running_job = sqlx::query_scalar("SELECT id FROM jobs WHERE target = ? AND status = ?")
        .bind(&name)
        .bind(JobStatus::Running)
        .fetch_optional(db)
        .await?;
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
    })
}

/// Set whether a rig's queue is open to everyone (else only a slot's holder runs).
pub async fn set_open_queue(db: &SqlitePool, name: &str, open: bool) -> ApiResult<()> {
    sqlx::query("UPDATE rigs SET open_queue = ? WHERE name = ?")
        .bind(open)
        .bind(name)
        .execute(db)
        .await?;
    Ok(())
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
    rig.set_status(db, "idle", None).await;
    Ok(())
}
