//! Live streams over WebSocket: the state of a running job at 100 Hz and its status
//! events. A run publishes each frame once into a `broadcast` channel; every viewer
//! has its own receiver, so a slow viewer only loses frames (it is told how many)
//! and never slows the loop or the other viewers.

use crate::http::state::AppState;
use crate::http::ws_limits;
use crate::lab::accounts::CurrentUser;
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::jobs::{access, view, JobStatus};
use crate::lab::live::{Frame, LiveJob};
use crate::lab::rigs::queue;
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::response::Response;
use serde::Deserialize;
use std::time::Duration;
use tokio::sync::broadcast;

#[derive(Deserialize)]
pub struct LiveQuery {
    /// Replay the frames from this run time (s) first.
    pub since: Option<f64>,
}

/// `GET /api/jobs/{id}/live`
pub async fn job_live(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    Query(q): Query<LiveQuery>,
    ws: WebSocketUpgrade,
) -> ApiResult<Response> {
    access::visible_job(&st.db, &user, id).await?;
    if let Some(s) = q.since {
        if !s.is_finite() || s < 0.0 {
            return Err(ApiError::validation("since", "must be a run time >= 0 s"));
        }
    }
    let slot = st.live_connections.acquire(user.id);
    Ok(ws_limits::limit(ws).on_upgrade(move |socket| async move {
        let mut socket = socket;
        let stop = match slot {
            Ok(_slot) => follow_job(&st, &mut socket, id, q.since).await,
            Err(frame) => Err(Some(frame)),
        };
        let _ = socket.send(Message::Close(stop.err().flatten())).await;
    }))
}

/// Why a stream ends early: the viewer left (`None`), or broke a limit and is
/// closed with this frame.
type Stop = Option<CloseFrame>;

async fn send_json(socket: &mut WebSocket, v: serde_json::Value) -> Result<(), Stop> {
    socket
        .send(Message::Text(v.to_string().into()))
        .await
        .map_err(|_| None)
}

/// Send one frame's JSON text.
async fn send_frame(socket: &mut WebSocket, f: Frame) -> Result<(), Stop> {
    let text = Utf8Bytes::try_from(f.json).map_err(|_| None)?;
    socket.send(Message::Text(text)).await.map_err(|_| None)
}

/// Stream one job from wherever it is until its end.
async fn follow_job(
    st: &AppState,
    socket: &mut WebSocket,
    id: i64,
    since: Option<f64>,
) -> Result<(), Stop> {
    let mut last_queued: Option<serde_json::Value> = None;
    loop {
        if let Some(live) = st.live.get(id) {
            let started = view::job_value(&st.lab, id).await.ok().flatten();
            let started_at = started.as_ref().and_then(|j| j.get("started_at").cloned());
            send_json(socket, serde_json::json!({"type": "status", "status": JobStatus::Running, "started_at": started_at})).await?;
            // A viewer who waited in the queue sees the run from its first frame.
            let since = if last_queued.is_some() {
                Some(0.0)
            } else {
                since
            };
            forward_frames(socket, &live, since).await?;
            break;
        }
        let job = view::job_value(&st.lab, id)
            .await
            .map_err(|_| None)?
            .ok_or(None)?;
        let status = job.get("status").and_then(|s| s.as_str());
        match status.and_then(|s| s.parse::<JobStatus>().ok()) {
            Some(JobStatus::Queued) => {
                let msg = serde_json::json!({"type": "status", "status": JobStatus::Queued,
                    "position": job["position"], "estimated_start": job["estimated_start"]});
                if last_queued.as_ref() != Some(&msg) {
                    send_json(socket, msg.clone()).await?;
                    last_queued = Some(msg);
                }
                wait_or_closed(socket, Duration::from_millis(200)).await?;
            }
            // Running but its stream not open yet (a few ms at the start).
            Some(JobStatus::Running) => wait_or_closed(socket, Duration::from_millis(20)).await?,
            _ => break,
        }
    }
    let job = view::job_value(&st.lab, id)
        .await
        .map_err(|_| None)?
        .ok_or(None)?;
    let status = job["status"].clone();
    send_json(
        socket,
        serde_json::json!({"type": "status", "status": status, "job": job}),
    )
    .await
}

/// Sleep, but notice a viewer that leaves.
async fn wait_or_closed(socket: &mut WebSocket, d: Duration) -> Result<(), Stop> {
    tokio::select! {
        _ = tokio::time::sleep(d) => Ok(()),
        msg = socket.recv() => ws_limits::from_viewer(msg),
    }
}

/// Send the frames of a running job until its end.
async fn forward_frames(
    socket: &mut WebSocket,
    live: &LiveJob,
    since: Option<f64>,
) -> Result<(), Stop> {
    // Subscribe first, then replay: nothing falls between the two.
    let (mut rx, mut ended) = live.subscribe();
    let mut last_t = f64::NEG_INFINITY;
    if let Some(since) = since {
        for f in live.history_since(since) {
            last_t = f.t;
            send_frame(socket, f).await?;
        }
    }
    loop {
        if *ended.borrow() {
            // Drain what was published before the end.
            while let Ok(f) = rx.try_recv() {
                if f.t > last_t {
                    send_frame(socket, f).await?;
                }
            }
            return Ok(());
        }
        tokio::select! {
            r = rx.recv() => match r {
                Ok(f) => {
                    if f.t > last_t {
                        last_t = f.t;
                        send_frame(socket, f).await?;
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    send_json(socket, serde_json::json!({"type": "lagged", "missed": n})).await?;
                }
                Err(broadcast::error::RecvError::Closed) => return Ok(()),
            },
            _ = ended.changed() => {}
            msg = socket.recv() => ws_limits::from_viewer(msg)?,
        }
    }
}

/// `GET /api/rigs/{name}/live`: spectators of a rig.
pub async fn rig_live(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(name): Path<String>,
    ws: WebSocketUpgrade,
) -> ApiResult<Response> {
    let rig = st
        .rigs
        .get(&name)
        .ok_or_else(|| ApiError::not_found("rig"))?;
    let mut status = rig.status.subscribe();
    let slot = st.live_connections.acquire(user.id);
    Ok(ws_limits::limit(ws).on_upgrade(move |socket| async move {
        let mut socket = socket;
        let stop: Result<(), Stop> = async {
            let _slot = slot.map_err(Some)?;
            loop {
                let now = status.borrow_and_update().clone();
                let queued = queue::queued_count(&st.db, &name).await.unwrap_or(0);
                let visible = match now.job {
                    Some(id) => access::visible_job(&st.db, &user, id).await.is_ok(),
                    None => false,
                };
                send_json(&mut socket, serde_json::json!({"type": "rig", "status": now.status,
                    "job": if visible { now.job } else { None }, "queued": queued})).await?;
                if let (Some(id), true) = (now.job, visible) {
                    if let Some(live) = st.live.get(id) {
                        send_json(&mut socket, serde_json::json!({"type": "status", "status": JobStatus::Running, "job_id": id})).await?;
                        forward_frames(&mut socket, &live, None).await?;
                        if let Ok(Some(job)) = view::job_value(&st.lab, id).await {
                            send_json(&mut socket, serde_json::json!({"type": "status", "status": job["status"], "job": job})).await?;
                        }
                    }
                }
                tokio::select! {
                    r = status.changed() => if r.is_err() { return Err(None) },
                    _ = tokio::time::sleep(Duration::from_secs(2)) => {},
                    msg = socket.recv() => ws_limits::from_viewer(msg)?,
                }
            }
        }
        .await;
        let _ = socket.send(Message::Close(stop.err().flatten())).await;
    }))
}
