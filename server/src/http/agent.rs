//! The rig agent's endpoint (`GET /api/agent`, a WebSocket the agent dials with its
//! rig token as bearer) and the admins' rig-token routes (docs/agent-protocol.md).
//! A rig token opens this endpoint only; the user routes never read its table.

use crate::http::error::parse_json;
use crate::http::extract::secret_from_headers;
use crate::http::state::AppState;
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::rigs::agent_protocol::{self as proto, AgentMsg, Hello};
use crate::lab::rigs::remote::{AgentLink, Outbound, Refusal};
use crate::lab::rigs::tokens::{self, RigToken};
use crate::lab::rigs::RigRuntime;
use axum::extract::connect_info::ConnectInfo;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use axum::{Extension, Json};
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// How long an agent has to say hello once the socket is open.
const HELLO_TIMEOUT: Duration = Duration::from_secs(10);
/// Bad messages in a row after which the server closes the link.
const MAX_BAD_IN_A_ROW: u32 = 20;

/// The agent's endpoint and the rig-token routes, merged into the server's router
/// and its document by `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(connect))
            .routes(routes!(list_tokens, create_token))
            .routes(routes!(revoke_token)),
    )
}

/// `GET /api/agent`: a rig agent's link. 401 for an unknown or revoked token, 400
/// for another protocol version, 409 when the rig is attached here or another
/// agent serves it.
#[utoipa::path(get, path = "/api/agent",
    responses((status = 101, description = "the agent's WebSocket (docs/agent-protocol.md)"),
              (status = 400), (status = 401), (status = 409)))]
pub async fn connect(
    State(st): State<AppState>,
    headers: HeaderMap,
    peer: Option<Extension<ConnectInfo<SocketAddr>>>,
    ws: WebSocketUpgrade,
) -> ApiResult<Response> {
    let secret = secret_from_headers(&headers)
        .ok_or_else(|| ApiError::unauthorized("a rig token is needed (Authorization: Bearer)"))?;
    let (token_id, rig_name) = tokens::authenticate(&st.db, &secret)
        .await?
        .ok_or_else(|| ApiError::unauthorized("unknown or revoked rig token"))?;
    let version = headers
        .get(proto::VERSION_HEADER)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if version != proto::VERSION.to_string() {
        return Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            "unsupported_version",
            format!(
                "this server speaks agent protocol {}; the agent sent `{version}` in {}",
                proto::VERSION,
                proto::VERSION_HEADER
            ),
        )
        .with_field("version"));
    }
    let rig = rig_for(&st, &rig_name).await?;
    let link = rig.link.clone().ok_or_else(|| {
        ApiError::conflict(format!("rig `{rig_name}` is attached to the server itself"))
    })?;
    if let Some(at) = link.peer() {
        return Err(ApiError::conflict(format!(
            "rig `{rig_name}` is already served by an agent at {at}"
        ))
        .with_field("rig"));
    }
    let peer = forwarded_for(&headers)
        .or_else(|| peer.map(|Extension(ConnectInfo(a))| a.to_string()))
        .unwrap_or_else(|| "unknown".into());
    Ok(ws
        .max_message_size(proto::MAX_MESSAGE)
        .max_frame_size(proto::MAX_MESSAGE)
        .on_upgrade(move |socket| async move {
            serve(st, socket, token_id, rig, link, peer).await;
        }))
}

/// The rig of a token: registered, or added now (its token was made after start).
async fn rig_for(st: &AppState, name: &str) -> ApiResult<Arc<RigRuntime>> {
    if let Some(r) = st.rigs.get(name) {
        return Ok(r);
    }
    match st
        .rigs
        .add_remote(&st.db, name)
        .await
        .map_err(ApiError::internal)?
    {
        Some(r) => {
            crate::lab::jobs::rig_worker::spawn(&st.lab, r.clone());
            Ok(r)
        }
        None => st.rigs.get(name).ok_or_else(|| ApiError::not_found("rig")),
    }
}

/// The client's address a reverse proxy reports (the first hop of X-Forwarded-For).
fn forwarded_for(headers: &HeaderMap) -> Option<String> {
    let v = headers.get("x-forwarded-for")?.to_str().ok()?;
    let first = v.split(',').next()?.trim();
    (!first.is_empty() && first.len() <= 64).then(|| first.to_string())
}

/// Check a hello: the version, the rig its token is for, bounded fields.
fn check_hello(hello: &Hello, rig: &str) -> Result<(), Refusal> {
    let refuse = |code, reason: String| Err(Refusal { code, reason });
    if hello.version != proto::VERSION {
        return refuse(
            "version",
            format!(
                "this server speaks agent protocol {}, the agent {}",
                proto::VERSION,
                hello.version
            ),
        );
    }
    if hello.rig != rig {
        return refuse(
            "rig",
            format!("this token is for rig `{rig}`, not `{}`", hello.rig),
        );
    }
    let c = &hello.capabilities;
    let bad = if hello.pending.len() > proto::MAX_PENDING {
        Some(format!("`pending`: at most {} runs", proto::MAX_PENDING))
    } else if !matches!(c.backend.as_str(), "serial" | "simulated") {
        Some("`capabilities.backend`: `serial` or `simulated`".into())
    } else if c.device.as_ref().is_some_and(|d| d.len() > 256) {
        Some("`capabilities.device`: at most 256 characters".into())
    } else if c.agent_version.len() > 64 {
        Some("`capabilities.agent_version`: at most 64 characters".into())
    } else if c.configurations.is_empty() || c.configurations.len() > 8 {
        Some("`capabilities.configurations`: 1 to 8 of them".into())
    } else if !(c.control_rate_hz.is_finite() && c.control_rate_hz > 0.0) {
        Some("`capabilities.control_rate_hz`: a positive rate".into())
    } else {
        hello
            .params
            .validate()
            .err()
            .map(|e| format!("`params.{}`: {}", e.field, e.reason))
    };
    match bad {
        Some(reason) => refuse("hello", reason),
        None => Ok(()),
    }
}

/// Wait for the hello (text, within [`HELLO_TIMEOUT`]).
async fn read_hello(socket: &mut WebSocket) -> Result<Hello, Refusal> {
    let refuse = |reason: String| Refusal {
        code: "hello",
        reason,
    };
    let msg = tokio::time::timeout(HELLO_TIMEOUT, socket.next())
        .await
        .map_err(|_| refuse(format!("no hello within {} s", HELLO_TIMEOUT.as_secs())))?;
    match msg {
        Some(Ok(Message::Text(t))) => match proto::parse::<AgentMsg>(&t) {
            Ok(AgentMsg::Hello(h)) => Ok(*h),
            Ok(_) => Err(refuse("the first message must be a hello".into())),
            Err(e) => Err(refuse(e.to_string())),
        },
        _ => Err(refuse("the first message must be a hello (text)".into())),
    }
}

/// One agent's link, from its hello to its end.
async fn serve(
    st: AppState,
    mut socket: WebSocket,
    token_id: i64,
    rig: Arc<RigRuntime>,
    link: Arc<AgentLink>,
    peer: String,
) {
    let claimed = match read_hello(&mut socket).await {
        Ok(hello) => check_hello(&hello, &rig.name)
            .and_then(|()| link.claim(token_id, &peer, &hello).map(|c| (c, hello))),
        Err(r) => Err(r),
    };
    let ((conn, mut rx), hello) = match claimed {
        Ok(c) => c,
        Err(refusal) => {
            tracing::warn!(
                "rig {}: agent at {peer} refused: {}",
                rig.name,
                refusal.reason
            );
            let _ = socket.send(Message::Text(refusal.message().into())).await;
            let _ = socket.close().await;
            return;
        }
    };
    let c = &hello.capabilities;
    if let Err(e) = rig
        .declare(
            &st.db,
            hello.params.clone(),
            &c.backend,
            c.device.as_deref(),
        )
        .await
    {
        tracing::error!("rig {}: storing the declared model: {e}", rig.name);
    }
    tracing::info!("rig {}: agent connected from {peer}", rig.name);
    let why = pump(&st, &mut socket, conn, &rig, &link, &mut rx).await;
    tracing::info!("rig {}: agent link from {peer} ended: {why}", rig.name);
    link.release(conn, &why);
    if !rig.is_busy() {
        rig.set_status(&st.db, "offline", None).await;
    }
    let _ = socket.close().await;
}

/// Move messages both ways until the link ends; the reason it ended.
async fn pump(
    st: &AppState,
    socket: &mut WebSocket,
    conn: u64,
    rig: &RigRuntime,
    link: &AgentLink,
    rx: &mut tokio::sync::mpsc::Receiver<Outbound>,
) -> String {
    let mut heartbeat = tokio::time::interval(proto::HEARTBEAT);
    let mut bad_in_a_row = 0u32;
    let mut ticks = 0u64;
    loop {
        tokio::select! {
            out = rx.recv() => match out {
                Some(Outbound::Text(t)) => {
                    if socket.send(Message::Text(t.into())).await.is_err() {
                        return "sending failed".into();
                    }
                }
                Some(Outbound::Close(t)) => {
                    let _ = socket.send(Message::Text(t.into())).await;
                    return "closed by the server".into();
                }
                None => return "the link was replaced".into(),
            },
            msg = socket.next() => {
                let result = match msg {
                    Some(Ok(Message::Text(t))) => link.on_text(conn, &t),
                    Some(Ok(Message::Binary(b))) => link.on_binary(conn, &b),
                    Some(Ok(Message::Ping(_) | Message::Pong(_))) => Ok(()),
                    Some(Ok(Message::Close(_))) | None => return "closed by the agent".into(),
                    Some(Err(e)) => return format!("the socket failed: {e}"),
                };
                match result {
                    Ok(()) => bad_in_a_row = 0,
                    Err(reason) => {
                        bad_in_a_row += 1;
                        tracing::warn!("rig {}: refused a message from its agent: {reason}", rig.name);
                        let m = proto::text(&proto::ServerMsg::Error { reason: reason.to_string() });
                        if bad_in_a_row >= MAX_BAD_IN_A_ROW || socket.send(Message::Text(m.into())).await.is_err() {
                            return format!("{MAX_BAD_IN_A_ROW} bad messages in a row");
                        }
                    }
                }
            }
            _ = heartbeat.tick() => {
                if let Err(e) = link.tick(conn) {
                    return e.to_string();
                }
                ticks += 1;
                // The token's revocation closes the link at once; this is the backstop.
                if ticks.is_multiple_of(10) && !tokens::is_live(&st.db, link.token_of(conn).unwrap_or(-1)).await.unwrap_or(true) {
                    let r = Refusal { code: "revoked", reason: "this rig token was revoked".into() };
                    let _ = socket.send(Message::Text(r.message().into())).await;
                    return "the token was revoked".into();
                }
                // A connected agent with no run in progress makes its rig available.
                if rig.is_offline() && rig.driver_ready() {
                    rig.set_status(&st.db, "idle", None).await;
                    st.rigs.wake(&rig.name);
                }
            }
        }
    }
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RigTokenRequest {
    /// The rig the token serves (a new name adds a rig served by an agent).
    pub rig: String,
}

/// `GET /api/rig-tokens` (admins)
#[utoipa::path(get, path = "/api/rig-tokens", operation_id = "list_rig_tokens", responses((status = 200, body = [RigToken])))]
pub async fn list_tokens(
    State(st): State<AppState>,
    user: CurrentUser,
) -> ApiResult<Json<Vec<RigToken>>> {
    user.require(Role::Admin)?;
    Ok(Json(tokens::list(&st.db).await?))
}

/// `POST /api/rig-tokens` (admins): a token for a rig, shown once.
#[utoipa::path(post, path = "/api/rig-tokens", operation_id = "create_rig_token", request_body = RigTokenRequest,
    responses((status = 201, description = "`{id, rig, token}`")))]
pub async fn create_token(
    State(st): State<AppState>,
    user: CurrentUser,
    body: axum::body::Bytes,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    user.require(Role::Admin)?;
    let req: RigTokenRequest = parse_json(&body)?;
    if let Some(r) = st.rigs.get(&req.rig).filter(|r| r.link.is_none()) {
        return Err(ApiError::conflict(format!(
            "rig `{}` is attached to the server itself",
            r.name
        ))
        .with_field("rig"));
    }
    let (id, token) = tokens::issue(&st.db, &req.rig).await.map_err(|e| {
        if e.field.as_deref() == Some("name") {
            e.with_field("rig")
        } else {
            e
        }
    })?;
    rig_for(&st, &req.rig).await?;
    Ok((
        StatusCode::CREATED,
        Json(serde_json::json!({"id": id, "rig": req.rig, "token": token})),
    ))
}

/// `DELETE /api/rig-tokens/{id}` (admins): revoke; its agent is disconnected.
#[utoipa::path(delete, path = "/api/rig-tokens/{id}", operation_id = "revoke_rig_token", responses((status = 200, body = RigToken)))]
pub async fn revoke_token(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<RigToken>> {
    user.require(Role::Admin)?;
    let t = tokens::revoke(&st.db, id).await?;
    if let Some(link) = st.rigs.get(&t.rig).and_then(|r| r.link.clone()) {
        link.kick_token(id);
    }
    Ok(Json(t))
}
