//! The rig agent (`cartpole-lab rig-agent`): one process per rig machine. It runs
//! the rig's loop and supervisor here ([`runner`]), keeps every run's recording on
//! disk until the server acknowledges it ([`store`]), and dials out to the lab
//! server over WebSocket (docs/agent-protocol.md), reconnecting with exponential
//! backoff and jitter whenever the link fails or is refused.

pub mod backoff;
pub mod runner;
pub mod store;

use crate::lab::limits::MAX_DURATION_S;
use crate::lab::rigs::agent_protocol::{
    self as proto, AgentMsg, Capabilities, Hello, Pending, RunEnd, ServerMsg,
};
use crate::lab::rigs::driver::Sample;
use crate::lab::rigs::rt_rig;
use anyhow::Context;
use backoff::Backoff;
use futures_util::{SinkExt, StreamExt};
use rt_loop::RigParams;
use runner::{Command, Event};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use tokio::sync::mpsc::UnboundedReceiver;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::Message;

/// How long connecting (TCP, TLS, the WebSocket handshake) and the server's answer
/// to the hello may take.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// A link that stayed up this long was healthy: the next failure backs off from
/// the shortest delay again.
const HEALTHY: Duration = Duration::from_secs(10);
/// Bad messages in a row after which the agent drops the link (and reconnects).
const MAX_BAD_IN_A_ROW: u32 = 20;

/// What the agent serves and where.
pub struct Config {
    /// The server's base URL (`wss://lab.example.edu`, `ws://127.0.0.1:8080`, or
    /// the same with http/https).
    pub server: String,
    pub token: String,
    pub rig: String,
    pub params: RigParams,
    pub capabilities: Capabilities,
}

/// A run the agent holds: its samples, how far the server has them, its end.
struct HeldRun {
    samples: Vec<Sample>,
    /// Samples sent on this link (`None`: the server has not said where to resume).
    sent: Option<usize>,
    end: Option<RunEnd>,
    end_sent: bool,
    /// The server let go of it while it ran: dropped once over.
    forgotten: bool,
}

/// The agent's state across links.
pub struct Agent {
    cfg: Config,
    store: store::Store,
    commands: std::sync::mpsc::Sender<Command>,
    events: UnboundedReceiver<Event>,
    held: BTreeMap<u64, HeldRun>,
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Why a link ended.
enum LinkEnd {
    /// The link failed or closed: try again.
    Lost(String),
    /// The server refused the agent (token, version, rig taken): try again later.
    Refused(String),
}

impl Agent {
    /// The agent on a started loop; the runs left on disk by a previous process are
    /// offered to the server on the first link.
    pub fn new(cfg: Config, rig: rt_rig::RtRig, store: store::Store) -> anyhow::Result<Self> {
        let (commands, command_rx) = std::sync::mpsc::channel();
        let (event_tx, events) = tokio::sync::mpsc::unbounded_channel();
        runner::spawn(rig, store.clone(), command_rx, event_tx)
            .context("starting the run thread")?;
        let mut held = BTreeMap::new();
        for h in store.load()? {
            tracing::info!(
                "run {}: {} samples kept on disk, offered to the server",
                h.run,
                h.samples.len()
            );
            held.insert(
                h.run,
                HeldRun {
                    samples: h.samples,
                    sent: None,
                    end: Some(h.end),
                    end_sent: false,
                    forgotten: false,
                },
            );
        }
        Ok(Self {
            cfg,
            store,
            commands,
            events,
            held,
        })
    }

    /// Serve forever: connect, serve the link, back off, connect again.
    pub async fn run(mut self) -> anyhow::Result<()> {
        let mut backoff = Backoff::default();
        loop {
            let t0 = Instant::now();
            let end = self.link().await;
            if t0.elapsed() >= HEALTHY {
                backoff.reset();
            }
            let wait = backoff.next_delay();
            match &end {
                LinkEnd::Lost(why) => {
                    tracing::warn!(
                        "link to {}: {why}; reconnecting in {:.1} s",
                        self.cfg.server,
                        wait.as_secs_f64()
                    )
                }
                LinkEnd::Refused(why) => {
                    tracing::error!(
                        "the server refused this agent: {why}; trying again in {:.1} s",
                        wait.as_secs_f64()
                    )
                }
            }
            // Runs go on meanwhile: keep taking their samples.
            let until = tokio::time::Instant::now() + wait;
            loop {
                tokio::select! {
                    _ = tokio::time::sleep_until(until) => break,
                    ev = self.events.recv() => match ev {
                        Some(ev) => self.absorb(ev, None).await,
                        None => anyhow::bail!("the run thread stopped"),
                    },
                }
            }
        }
    }

    /// The WebSocket URL of the agent endpoint.
    fn url(&self) -> String {
        let base = self.cfg.server.trim_end_matches('/');
        let base = if let Some(rest) = base.strip_prefix("https://") {
            format!("wss://{rest}")
        } else if let Some(rest) = base.strip_prefix("http://") {
            format!("ws://{rest}")
        } else {
            base.to_string()
        };
        format!("{base}{}", proto::PATH)
    }

    async fn connect(&self) -> Result<Socket, LinkEnd> {
        let mut req = self
            .url()
            .into_client_request()
            .map_err(|e| LinkEnd::Refused(format!("--server: {e}")))?;
        let h = req.headers_mut();
        let bearer = format!("Bearer {}", self.cfg.token)
            .parse()
            .map_err(|_| LinkEnd::Refused("--token: not a valid header value".into()))?;
        h.insert("authorization", bearer);
        h.insert(
            proto::VERSION_HEADER,
            proto::VERSION.to_string().parse().expect("digits"),
        );
        let mut config = WebSocketConfig::default();
        config.max_message_size = Some(proto::MAX_MESSAGE);
        config.max_frame_size = Some(proto::MAX_MESSAGE);
        let fut = tokio_tungstenite::connect_async_with_config(req, Some(config), true);
        match tokio::time::timeout(CONNECT_TIMEOUT, fut).await {
            Err(_) => Err(LinkEnd::Lost("connecting timed out".into())),
            Ok(Ok((ws, _))) => Ok(ws),
            Ok(Err(tokio_tungstenite::tungstenite::Error::Http(resp))) => {
                let body = resp
                    .body()
                    .as_ref()
                    .map(|b| String::from_utf8_lossy(b).into_owned())
                    .unwrap_or_default();
                let reason = serde_json::from_str::<serde_json::Value>(&body)
                    .ok()
                    .and_then(|v| v["reason"].as_str().map(str::to_string))
                    .unwrap_or(body);
                Err(LinkEnd::Refused(format!(
                    "HTTP {}: {reason}",
                    resp.status()
                )))
            }
            Ok(Err(e)) => Err(LinkEnd::Lost(format!("connecting failed: {e}"))),
        }
    }

    /// One link, from connecting to its end.
    async fn link(&mut self) -> LinkEnd {
        let mut ws = match self.connect().await {
            Ok(ws) => ws,
            Err(e) => return e,
        };
        for h in self.held.values_mut() {
            h.sent = None;
            h.end_sent = false;
        }
        let hello = AgentMsg::Hello(Box::new(Hello {
            version: proto::VERSION,
            rig: self.cfg.rig.clone(),
            params: self.cfg.params.clone(),
            capabilities: self.cfg.capabilities.clone(),
            pending: self
                .held
                .iter()
                .take(proto::MAX_PENDING)
                .map(|(run, h)| Pending {
                    run: *run,
                    samples: h.samples.len() as u64,
                    end: h.end.clone(),
                })
                .collect(),
        }));
        if let Err(e) = ws.send(Message::Text(proto::text(&hello).into())).await {
            return LinkEnd::Lost(format!("sending the hello: {e}"));
        }
        match tokio::time::timeout(CONNECT_TIMEOUT, ws.next()).await {
            Ok(Some(Ok(Message::Text(t)))) => match proto::parse::<ServerMsg>(&t) {
                Ok(ServerMsg::Welcome { .. }) => {}
                Ok(ServerMsg::Refused { code, reason }) => {
                    return LinkEnd::Refused(format!("{code}: {reason}"))
                }
                Ok(other) => return LinkEnd::Lost(format!("expected a welcome, got {other:?}")),
                Err(e) => return LinkEnd::Lost(format!("expected a welcome: {e}")),
            },
            Ok(_) => return LinkEnd::Lost("the server closed the link before its welcome".into()),
            Err(_) => return LinkEnd::Lost("no welcome from the server".into()),
        }
        tracing::info!("connected to {} as rig {}", self.cfg.server, self.cfg.rig);
        let end = self.serve_link(&mut ws).await;
        let _ = ws.close(None).await;
        end
    }

    async fn serve_link(&mut self, ws: &mut Socket) -> LinkEnd {
        let mut last_heard = Instant::now();
        let mut watch = tokio::time::interval(Duration::from_millis(500));
        let mut bad_in_a_row = 0u32;
        loop {
            tokio::select! {
                msg = ws.next() => {
                    let reply = match msg {
                        Some(Ok(Message::Text(t))) => {
                            last_heard = Instant::now();
                            match proto::parse::<ServerMsg>(&t) {
                                Ok(ServerMsg::Refused { code, reason }) => {
                                    return LinkEnd::Refused(format!("{code}: {reason}"))
                                }
                                Ok(m) => { bad_in_a_row = 0; self.on_message(m).await }
                                Err(e) => { bad_in_a_row += 1; Some(AgentMsg::Error { reason: e.to_string() }) }
                            }
                        }
                        Some(Ok(Message::Binary(_))) => {
                            last_heard = Instant::now();
                            bad_in_a_row += 1;
                            Some(AgentMsg::Error { reason: "the server sends no binary messages in this protocol".into() })
                        }
                        Some(Ok(Message::Close(_))) | None => return LinkEnd::Lost("the server closed the link".into()),
                        Some(Ok(_)) => { last_heard = Instant::now(); None }
                        Some(Err(e)) => return LinkEnd::Lost(format!("the link failed: {e}")),
                    };
                    if bad_in_a_row >= MAX_BAD_IN_A_ROW {
                        return LinkEnd::Lost(format!("{MAX_BAD_IN_A_ROW} bad messages in a row from the server"));
                    }
                    if let Some(r) = reply {
                        if let AgentMsg::Error { reason } = &r {
                            tracing::warn!("refused a message from the server: {reason}");
                        }
                        if let Err(e) = ws.send(Message::Text(proto::text(&r).into())).await {
                            return LinkEnd::Lost(format!("sending failed: {e}"));
                        }
                    }
                }
                ev = self.events.recv() => {
                    let Some(ev) = ev else { return LinkEnd::Lost("the run thread stopped".into()) };
                    self.absorb(ev, Some(ws)).await;
                }
                _ = watch.tick() => {
                    if last_heard.elapsed() > proto::LINK_TIMEOUT {
                        return LinkEnd::Lost(format!("nothing heard from the server for {} s", proto::LINK_TIMEOUT.as_secs()));
                    }
                }
            }
            if let Err(e) = self.flush(ws).await {
                return LinkEnd::Lost(format!("sending failed: {e}"));
            }
        }
    }

    /// Act on a server message; the answer to send, if any.
    async fn on_message(&mut self, m: ServerMsg) -> Option<AgentMsg> {
        match m {
            ServerMsg::Ping { seq } => Some(AgentMsg::Pong { seq }),
            ServerMsg::Job { run, job } => {
                let refuse = |reason: String| Some(AgentMsg::Refused { run, reason });
                if let Err((field, reason)) = job.check(MAX_DURATION_S) {
                    return refuse(format!("`{field}`: {reason}"));
                }
                if !self
                    .cfg
                    .capabilities
                    .configurations
                    .contains(&job.configuration)
                {
                    return refuse(format!("this rig is not built for {:?}", job.configuration));
                }
                if self.held.values().any(|h| h.end.is_none()) || self.held.contains_key(&run) {
                    return refuse("a run is in progress on this rig".into());
                }
                let exp = job.experiment(&self.cfg.params);
                let supervisor = proto::stricter(job.supervisor, rt_rig::supervisor());
                self.held.insert(
                    run,
                    HeldRun {
                        samples: Vec::with_capacity(exp.samples()),
                        sent: Some(0),
                        end: None,
                        end_sent: false,
                        forgotten: false,
                    },
                );
                let cmd = Command::Start {
                    run,
                    exp: Box::new(exp),
                    supervisor,
                };
                if self.commands.send(cmd).is_err() {
                    self.held.remove(&run);
                    return refuse("the agent's run thread stopped".into());
                }
                None
            }
            ServerMsg::Abort { run } => {
                let _ = self.commands.send(Command::Abort { run });
                None
            }
            ServerMsg::Resume { run, from } => {
                if let Some(h) = self.held.get_mut(&run) {
                    h.sent = Some((from as usize).min(h.samples.len()));
                    h.end_sent = false;
                }
                None
            }
            ServerMsg::Ack { run } | ServerMsg::Forget { run } => {
                if let Some(h) = self.held.get_mut(&run) {
                    if h.end.is_none() {
                        // The server gave up on a run still going: stop it, and
                        // tell the server when it is over (the rig is free then).
                        h.forgotten = true;
                        let _ = self.commands.send(Command::Abort { run });
                        return None;
                    }
                    self.held.remove(&run);
                    self.store.remove(run);
                }
                None
            }
            ServerMsg::Error { reason } => {
                tracing::warn!("the server refused a message: {reason}");
                None
            }
            ServerMsg::Welcome { .. } => None,
            ServerMsg::Refused { .. } => None, // handled by the caller
        }
    }

    /// Take an event of the run thread; tell the server at once what it must know.
    async fn absorb(&mut self, ev: Event, ws: Option<&mut Socket>) {
        let msg = match ev {
            Event::Started { run } => Some(AgentMsg::Started { run }),
            Event::Refused { run, reason } => {
                self.held.remove(&run);
                Some(AgentMsg::Refused { run, reason })
            }
            Event::Samples { run, samples } => {
                if let Some(h) = self.held.get_mut(&run) {
                    h.samples.extend_from_slice(&samples);
                }
                None
            }
            Event::Finished { run, end } => match self.held.get_mut(&run) {
                Some(h) if h.forgotten => {
                    self.held.remove(&run);
                    self.store.remove(run);
                    Some(AgentMsg::Finished { run, end })
                }
                Some(h) => {
                    h.end = Some(end);
                    None
                }
                None => None,
            },
        };
        if let (Some(m), Some(ws)) = (msg, ws) {
            let _ = ws.send(Message::Text(proto::text(&m).into())).await;
        }
    }

    /// Send what the server does not have yet: samples, then the run's end.
    async fn flush(
        &mut self,
        ws: &mut Socket,
    ) -> Result<(), tokio_tungstenite::tungstenite::Error> {
        let mut buf = Vec::new();
        for (run, h) in self.held.iter_mut() {
            let Some(sent) = h.sent.as_mut() else {
                continue;
            };
            while *sent < h.samples.len() {
                let n = (h.samples.len() - *sent).min(proto::MAX_BATCH);
                proto::encode_batch(*run, *sent as u64, &h.samples[*sent..*sent + n], &mut buf);
                ws.send(Message::Binary(std::mem::take(&mut buf).into()))
                    .await?;
                *sent += n;
            }
            if let (Some(end), false) = (&h.end, h.end_sent) {
                let m = AgentMsg::Finished {
                    run: *run,
                    end: end.clone(),
                };
                ws.send(Message::Text(proto::text(&m).into())).await?;
                h.end_sent = true;
            }
        }
        Ok(())
    }
}
