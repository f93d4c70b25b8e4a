//! A rig served by a rig agent on another machine (docs/agent-protocol.md). The
//! [`AgentLink`] is the server's end of the agent's connection: the HTTP layer feeds
//! it the agent's messages and sends what it queues. [`RemoteRig`] is the rig's
//! [`RigDriver`] over that link, so the queue, slots, precheck, live view, grading and
//! diagnosis treat the rig as they treat a local one.
//!
//! A run survives a dropped link: the agent finishes it (its supervisor keeps the rig
//! safe) and keeps the recording; when it reconnects the server asks for the samples
//! it misses. The job is `interrupted` only when the agent comes back without the run
//! (it restarted) or does not come back within [`RESUME_GRACE`] of the run's planned
//! end (or of the link's loss, if later).

use super::agent_protocol::{
    self as proto, AgentMsg, Capabilities, Hello, JobSpec, ProtocolError, RunEnd, ServerMsg,
};
use super::driver::{DriverError, DriverEvent, RigDriver, Sample};
use crate::lab::limits::MAX_DURATION_S;
use rt_loop::sim::Experiment;
use serde::Serialize;
use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// What is wrong with a link or with a message on it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkError {
    #[error("the link was replaced")]
    Replaced,
    #[error("nothing heard from the agent for {0} s")]
    Silent(u64),
    #[error("hello was already said on this link")]
    HelloAgain,
    #[error("`end.samples`: more samples than any run holds")]
    TooManySamples,
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
}

/// How long the server waits for the agent to come back to a run it was running.
pub const RESUME_GRACE: Duration = Duration::from_secs(10);
/// How long the agent has to start a job it was sent.
pub const START_TIMEOUT: Duration = Duration::from_secs(5);
/// Messages queued for one agent before the link is declared stuck.
const OUTBOX: usize = 1024;
/// Finished runs remembered for an agent that was away when they were stored.
const SETTLED: usize = 64;

/// What the HTTP layer sends on the agent's socket.
#[derive(Debug)]
pub enum Outbound {
    Text(String),
    /// Send this refusal, then close.
    Close(String),
}

/// Why a link was refused: the message to send, then close.
#[derive(Debug)]
pub struct Refusal {
    pub code: &'static str,
    pub reason: String,
}

impl Refusal {
    pub fn message(&self) -> String {
        proto::text(&ServerMsg::Refused {
            code: self.code.into(),
            reason: self.reason.clone(),
        })
    }
}

/// A rig's link as the rigs listing shows it.
#[derive(Debug, Clone, Default, Serialize, utoipa::ToSchema)]
pub struct LinkView {
    /// `connected`, `disconnected` or `never_connected`.
    pub state: &'static str,
    /// The agent's address as the server sees it (the proxy's, behind one).
    pub peer: Option<String>,
    pub connected_at: Option<String>,
    pub disconnected_at: Option<String>,
    pub last_heartbeat_at: Option<String>,
    /// Seconds since the last heartbeat answer.
    pub last_heartbeat_age_s: Option<f64>,
    /// The last ping's round-trip time (ms).
    pub rtt_ms: Option<f64>,
    pub capabilities: Option<Capabilities>,
    /// The last link error (the agent's or ours).
    pub last_error: Option<String>,
}

struct Conn {
    id: u64,
    token_id: i64,
    tx: mpsc::Sender<Outbound>,
    last_heard: Instant,
}

struct Run {
    run: u64,
    /// Samples received so far, contiguous from index 0.
    have: u64,
    /// Received and not yet drained by the worker.
    fresh: Vec<Sample>,
    started: bool,
    refused: Option<String>,
    end: Option<RunEnd>,
    planned_end: Instant,
    lost_at: Option<Instant>,
    abort: bool,
}

#[derive(Default)]
struct State {
    conn: Option<Conn>,
    view: LinkView,
    last_heartbeat: Option<Instant>,
    ping: Option<(u64, Instant)>,
    next_id: u64,
    run: Option<Run>,
    /// The run the worker was last given the end of (acknowledged once stored).
    ended: Option<u64>,
    /// Runs stored or given up while the agent was away: acknowledged on its return.
    settled: VecDeque<u64>,
    /// A run the agent is still running that this server does not know (it began
    /// before a restart): the rig is busy until the agent says it is over.
    foreign: Option<u64>,
    scratch: Vec<Sample>,
}

/// The server's end of one rig's agent connection (at most one at a time).
pub struct AgentLink {
    pub rig: String,
    state: Mutex<State>,
    changed: Condvar,
}

impl AgentLink {
    pub fn new(rig: &str) -> Arc<Self> {
        let mut st = State::default();
        st.view.state = "never_connected";
        Arc::new(Self {
            rig: rig.to_string(),
            state: Mutex::new(st),
            changed: Condvar::new(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock is a bug elsewhere; the state stays usable.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn is_connected(&self) -> bool {
        self.lock().conn.is_some()
    }

    /// The connected agent's address, if one is connected.
    pub fn peer(&self) -> Option<String> {
        let st = self.lock();
        st.conn.as_ref().and(st.view.peer.clone())
    }

    pub fn view(&self) -> LinkView {
        let st = self.lock();
        let mut v = st.view.clone();
        v.last_heartbeat_age_s = st
            .last_heartbeat
            .map(|t| (t.elapsed().as_secs_f64() * 10.0).round() / 10.0);
        v
    }

    /// Take the link for an agent that said `hello` with token `token_id`: the
    /// connection's id and the queue of what to send it. Refused when another agent
    /// holds the rig.
    pub fn claim(
        &self,
        token_id: i64,
        peer: &str,
        hello: &Hello,
    ) -> Result<(u64, mpsc::Receiver<Outbound>), Refusal> {
        let mut st = self.lock();
        if st.conn.is_some() {
            return Err(Refusal {
                code: "taken",
                reason: format!(
                    "rig `{}` is already served by an agent at {}",
                    self.rig,
                    st.view.peer.as_deref().unwrap_or("another address")
                ),
            });
        }
        let (tx, rx) = mpsc::channel(OUTBOX);
        st.next_id += 1;
        let id = st.next_id;
        let send = |m: &ServerMsg| {
            let _ = tx.try_send(Outbound::Text(proto::text(m)));
        };
        send(&ServerMsg::Welcome {
            version: proto::VERSION,
            heartbeat_ms: proto::HEARTBEAT.as_millis() as u64,
            link_timeout_ms: proto::LINK_TIMEOUT.as_millis() as u64,
        });
        let now = Instant::now();
        let current = st.run.as_ref().map(|r| r.run);
        let mut holds_current = false;
        st.foreign = None;
        for p in &hello.pending {
            if Some(p.run) != current && p.end.is_none() {
                st.foreign = Some(p.run);
            }
            if Some(p.run) == current {
                holds_current = true;
                if let Some(r) = st.run.as_mut() {
                    r.lost_at = None;
                    r.started = true;
                    if p.end.is_some() {
                        r.end = p.end.clone();
                    }
                    send(&ServerMsg::Resume {
                        run: r.run,
                        from: r.have,
                    });
                    if r.abort && r.end.is_none() {
                        send(&ServerMsg::Abort { run: r.run });
                    }
                }
            } else if st.settled.contains(&p.run) {
                send(&ServerMsg::Ack { run: p.run });
            } else {
                send(&ServerMsg::Forget { run: p.run });
            }
        }
        st.settled.clear();
        if let (Some(r), false) = (st.run.as_mut(), holds_current) {
            if r.started && r.end.is_none() {
                // The agent restarted (or never got the job): the run is lost.
                r.end = Some(RunEnd {
                    samples: r.have,
                    stopped: None,
                    aborted: false,
                    fault: Some("the rig agent came back without the run (it restarted)".into()),
                    telemetry: serde_json::Value::Null,
                });
            }
        }
        st.conn = Some(Conn {
            id,
            token_id,
            tx,
            last_heard: now,
        });
        st.ping = None;
        st.last_heartbeat = Some(now);
        st.view = LinkView {
            state: "connected",
            peer: Some(peer.to_string()),
            connected_at: Some(crate::db::now()),
            disconnected_at: None,
            last_heartbeat_at: Some(crate::db::now()),
            last_heartbeat_age_s: None,
            rtt_ms: None,
            capabilities: Some(hello.capabilities.clone()),
            last_error: st.view.last_error.clone(),
        };
        self.changed.notify_all();
        Ok((id, rx))
    }

    /// The connection `conn` is gone (closed, failed or timed out).
    pub fn release(&self, conn: u64, why: &str) {
        let mut st = self.lock();
        if st.conn.as_ref().map(|c| c.id) != Some(conn) {
            return;
        }
        st.conn = None;
        st.view.state = "disconnected";
        st.view.disconnected_at = Some(crate::db::now());
        st.view.last_error = Some(why.to_string());
        if let Some(r) = st.run.as_mut() {
            r.lost_at.get_or_insert_with(Instant::now);
        }
        self.changed.notify_all();
    }

    /// Close the link if it runs on token `token_id` (the token was revoked).
    pub fn kick_token(&self, token_id: i64) {
        let st = self.lock();
        if let Some(c) = st.conn.as_ref().filter(|c| c.token_id == token_id) {
            let _ = c.tx.try_send(Outbound::Close(
                Refusal {
                    code: "revoked",
                    reason: "this rig token was revoked".into(),
                }
                .message(),
            ));
        }
    }

    /// The token the connection `conn` runs on.
    pub fn token_of(&self, conn: u64) -> Option<i64> {
        let st = self.lock();
        st.conn
            .as_ref()
            .filter(|c| c.id == conn)
            .map(|c| c.token_id)
    }

    fn send(st: &State, m: &ServerMsg) {
        if let Some(c) = &st.conn {
            let _ = c.tx.try_send(Outbound::Text(proto::text(m)));
        }
    }

    /// The heartbeat, every [`proto::HEARTBEAT`]: ping the agent, or give up on a
    /// link that has been silent too long.
    pub fn tick(&self, conn: u64) -> Result<(), LinkError> {
        let mut st = self.lock();
        let Some(c) = st.conn.as_ref().filter(|c| c.id == conn) else {
            return Err(LinkError::Replaced);
        };
        if c.last_heard.elapsed() > proto::LINK_TIMEOUT {
            return Err(LinkError::Silent(proto::LINK_TIMEOUT.as_secs()));
        }
        let seq = st.ping.map_or(1, |(s, _)| s + 1);
        st.ping = Some((seq, Instant::now()));
        Self::send(&st, &ServerMsg::Ping { seq });
        Ok(())
    }

    /// A text frame from the agent on connection `conn`; `Err` names what is wrong
    /// with it (the link stays up).
    pub fn on_text(&self, conn: u64, text: &str) -> Result<(), LinkError> {
        let msg: AgentMsg = proto::parse(text)?;
        let mut st = self.lock();
        let st = &mut *st;
        match st.conn.as_mut().filter(|c| c.id == conn) {
            Some(c) => c.last_heard = Instant::now(),
            None => return Err(LinkError::Replaced),
        }
        match msg {
            AgentMsg::Hello(_) => return Err(LinkError::HelloAgain),
            AgentMsg::Pong { seq } => {
                if let Some((s, at)) = st.ping.filter(|(s, _)| *s == seq) {
                    st.view.rtt_ms = Some((at.elapsed().as_secs_f64() * 1e5).round() / 100.0);
                    st.ping = Some((s, at));
                }
                st.last_heartbeat = Some(Instant::now());
                st.view.last_heartbeat_at = Some(crate::db::now());
            }
            AgentMsg::Started { run } => {
                if let Some(r) = st.run.as_mut().filter(|r| r.run == run) {
                    r.started = true;
                }
            }
            AgentMsg::Refused { run, reason } => {
                if let Some(r) = st.run.as_mut().filter(|r| r.run == run) {
                    r.refused = Some(reason);
                }
            }
            AgentMsg::Finished { run, end } => {
                if end.samples > (MAX_DURATION_S * 1e4) as u64 {
                    return Err(LinkError::TooManySamples);
                }
                match st.run.as_mut().filter(|r| r.run == run) {
                    Some(r) => {
                        r.started = true;
                        r.end = Some(end);
                    }
                    None => {
                        if st.foreign == Some(run) {
                            st.foreign = None;
                        }
                        Self::send(st, &ServerMsg::Forget { run });
                    }
                }
            }
            AgentMsg::Error { reason } => {
                tracing::warn!("rig {}: the agent reports: {reason}", self.rig);
                st.view.last_error = Some(format!("agent: {}", truncate(&reason, 200)));
            }
        }
        self.changed.notify_all();
        Ok(())
    }

    /// A binary frame (a sample batch) from the agent on connection `conn`.
    pub fn on_binary(&self, conn: u64, bytes: &[u8]) -> Result<(), LinkError> {
        let mut st = self.lock();
        let st = &mut *st;
        match st.conn.as_mut().filter(|c| c.id == conn) {
            Some(c) => c.last_heard = Instant::now(),
            None => return Err(LinkError::Replaced),
        }
        st.scratch.clear();
        let h = proto::decode_batch(bytes, &mut st.scratch)?;
        let Some(r) = st.run.as_mut().filter(|r| r.run == h.run) else {
            return Ok(()); // a run the server gave up on: its samples are not wanted
        };
        let end = h.from + h.count as u64;
        if h.from > r.have {
            let from = r.have;
            Self::send(st, &ServerMsg::Resume { run: h.run, from });
            return Ok(());
        }
        if end > r.have {
            let skip = (r.have - h.from) as usize;
            r.fresh.extend_from_slice(&st.scratch[skip..]);
            r.have = end;
        }
        Ok(())
    }

    /// Note that the recording of the run last handed to the worker is stored: the
    /// agent may delete its copy.
    fn settle(&self) {
        let mut st = self.lock();
        let Some(run) = st.ended.take() else { return };
        if st.conn.is_some() {
            Self::send(&st, &ServerMsg::Ack { run });
        } else {
            if st.settled.len() >= SETTLED {
                st.settled.pop_front();
            }
            st.settled.push_back(run);
        }
    }
}

fn truncate(s: &str, n: usize) -> &str {
    match s.char_indices().nth(n) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

/// The rig's driver: runs go to the agent over the link.
pub struct RemoteRig {
    link: Arc<AgentLink>,
}

impl RemoteRig {
    pub fn new(link: Arc<AgentLink>) -> Self {
        Self { link }
    }
}

impl RigDriver for RemoteRig {
    fn start(&mut self, exp: &Experiment) -> Result<(), DriverError> {
        let job = JobSpec::of(exp, super::rt_rig::supervisor())?;
        let mut st = self.link.lock();
        if st.conn.is_none() {
            return Err(DriverError::NotConnected);
        }
        if st.run.is_some() {
            return Err(DriverError::Busy);
        }
        let run = rand::random::<u64>() >> 11; // exact in a JSON number
        let now = Instant::now();
        st.run = Some(Run {
            run,
            have: 0,
            fresh: Vec::with_capacity(exp.samples()),
            started: false,
            refused: None,
            end: None,
            planned_end: now + START_TIMEOUT + Duration::from_secs_f64(exp.duration_s),
            lost_at: None,
            abort: false,
        });
        AgentLink::send(
            &st,
            &ServerMsg::Job {
                run,
                job: Box::new(job),
            },
        );
        // Wait for the agent's word: started, refused, or the link gone.
        let deadline = now + START_TIMEOUT;
        loop {
            match st.run.as_mut().filter(|r| r.run == run) {
                Some(r) if r.started => {
                    // The agent's clock for the run starts now.
                    r.planned_end = Instant::now() + Duration::from_secs_f64(exp.duration_s);
                    return Ok(());
                }
                Some(Run {
                    refused: Some(why), ..
                }) => {
                    let why = why.clone();
                    st.run = None;
                    return Err(DriverError::Refused(why));
                }
                _ => {}
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if st.conn.is_none() || left.is_zero() {
                let why = if st.conn.is_none() {
                    DriverError::LinkDropped
                } else {
                    DriverError::StartTimeout
                };
                if st.conn.is_some() {
                    AgentLink::send(&st, &ServerMsg::Abort { run });
                }
                st.run = None;
                return Err(why);
            }
            st = self
                .link
                .changed
                .wait_timeout(st, left)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }

    fn abort(&mut self) {
        let mut st = self.link.lock();
        let Some(r) = st.run.as_mut() else { return };
        r.abort = true;
        let run = r.run;
        AgentLink::send(&st, &ServerMsg::Abort { run });
    }

    /// The agent's own loop feeds its watchdog; the link's heartbeat watches the agent.
    fn feed_watchdog(&mut self) {}

    fn drain_samples(&mut self, out: &mut Vec<Sample>) {
        let mut st = self.link.lock();
        if let Some(r) = st.run.as_mut() {
            out.append(&mut r.fresh);
        }
    }

    fn poll_event(&mut self) -> Option<DriverEvent> {
        let mut st = self.link.lock();
        let r = st.run.as_ref()?;
        let complete = r.end.as_ref().is_some_and(|e| r.have >= e.samples);
        let gone = r
            .lost_at
            .is_some_and(|lost| Instant::now() > lost.max(r.planned_end) + RESUME_GRACE);
        if !complete && !gone {
            return None;
        }
        if !r.fresh.is_empty() {
            return None; // the worker drains them first
        }
        let r = st.run.take()?;
        st.ended = Some(r.run);
        Some(match r.end {
            Some(end) if complete => match end.fault {
                Some(f) => DriverEvent::Fault(f),
                None => DriverEvent::Finished {
                    stopped: end.stopped,
                    aborted: end.aborted,
                    telemetry: end.telemetry,
                },
            },
            _ => DriverEvent::Fault(format!(
                "the link to the rig's agent was lost and it did not return with the run within {} s",
                RESUME_GRACE.as_secs()
            )),
        })
    }

    fn silence_limit(&self) -> Duration {
        // The link's own rule ends a run whose agent is away; this only backs it.
        Duration::from_secs_f64(MAX_DURATION_S) + START_TIMEOUT + RESUME_GRACE * 2
    }

    fn is_ready(&self) -> bool {
        let st = self.link.lock();
        st.conn.is_some() && st.run.is_none() && st.foreign.is_none()
    }

    fn stored(&mut self) {
        self.link.settle();
    }
}
