//! The rig agent's protocol (docs/agent-protocol.md), shared by the server's end
//! (`lab::rigs::remote`, `http::agent`) and the agent's (`agent`). Control messages
//! are JSON text frames, tagged by `type`, unknown fields refused; the samples travel
//! as binary frames of a fixed little-endian layout. Every message is bounded.

use super::driver::{Sample, Stopped};
use rt_loop::recording::ControllerSpec;
use rt_loop::reference::Reference;
use rt_loop::rt::SupervisorConfig;
use rt_loop::sim::{Disturbance, Drive, Experiment};
use rt_loop::{Configuration, RigParams};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The protocol's version: both ends must speak the same one.
pub const VERSION: u32 = 1;
/// The header the agent sends its version in, so that a mismatch is refused before
/// the WebSocket opens (the hello repeats it).
pub const VERSION_HEADER: &str = "x-cartpole-agent-protocol";
/// The endpoint the agent dials.
pub const PATH: &str = "/api/agent";
/// Largest JSON text frame either side accepts (bytes).
pub const MAX_TEXT: usize = 64 * 1024;
/// Most samples in one binary batch: half a second at 2 kHz.
pub const MAX_BATCH: usize = 1000;
/// One sample on the wire: t, x, theta, u, r, xd, thd as f64 (bytes).
pub const SAMPLE_BYTES: usize = 7 * 8;
/// A batch's header: kind (u8), run (u64), index of its first sample (u64), count (u16).
pub const BATCH_HEADER: usize = 1 + 8 + 8 + 2;
/// Largest binary frame either side accepts (bytes).
pub const MAX_BINARY: usize = BATCH_HEADER + MAX_BATCH * SAMPLE_BYTES;
/// Largest WebSocket message either side takes: a text over [`MAX_TEXT`] (and
/// under this) is refused with an error, a larger message closes the link.
pub const MAX_MESSAGE: usize = MAX_TEXT + 1024;
const _: () = assert!(MAX_BINARY < MAX_MESSAGE);
/// The binary frame's kind byte for a sample batch.
pub const KIND_SAMPLES: u8 = 1;
/// How often the server pings (and so how often the agent hears from it).
pub const HEARTBEAT: Duration = Duration::from_secs(1);
/// Nothing heard from the other end for this long: the link is dead.
pub const LINK_TIMEOUT: Duration = Duration::from_secs(5);
/// Most finished runs an agent may still hold when it says hello.
pub const MAX_PENDING: usize = 64;

/// What the rig can do, as the agent announces it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Capabilities {
    /// `serial` (the interface board) or `simulated` (the agent's simulated DAQ).
    pub backend: String,
    /// The board's device on the agent's machine (`/dev/ttyACM0`), if any.
    pub device: Option<String>,
    /// The configurations the rig is built for.
    #[schema(value_type = Vec<String>)]
    pub configurations: Vec<Configuration>,
    /// The loop's control rate (Hz).
    pub control_rate_hz: f64,
    /// The agent's software version (`cartpole-lab --version`).
    pub agent_version: String,
}

/// A run the agent still holds: finished (`end`) or cut (the agent restarted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pending {
    pub run: u64,
    /// Samples the agent holds for it.
    pub samples: u64,
    pub end: Option<RunEnd>,
}

/// How a run ended on the agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunEnd {
    /// The recording's length: samples 0..samples.
    pub samples: u64,
    pub stopped: Option<Stopped>,
    pub aborted: bool,
    /// The loop failed (DAQ fault, the agent restarted mid-run): the run is lost
    /// from here on, the rig is safe.
    pub fault: Option<String>,
    /// The loop's timing report (periods, overruns, link counters).
    pub telemetry: serde_json::Value,
}

/// The first message on a link, from the agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hello {
    pub version: u32,
    pub rig: String,
    /// The rig's declared model: the precheck and the diagnosis use it.
    pub params: RigParams,
    pub capabilities: Capabilities,
    pub pending: Vec<Pending>,
}

/// Agent to server.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum AgentMsg {
    Hello(Box<Hello>),
    /// The answer to a ping, at once.
    Pong {
        seq: u64,
    },
    /// The run's loop started.
    Started {
        run: u64,
    },
    /// The run is over on the agent; its samples follow until `end.samples`.
    Finished {
        run: u64,
        end: RunEnd,
    },
    /// The agent will not run this job (busy, or outside what the rig can do).
    Refused {
        run: u64,
        reason: String,
    },
    /// The agent could not understand a message; it stays connected.
    Error {
        reason: String,
    },
}

/// Server to agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ServerMsg {
    /// The hello is accepted.
    Welcome {
        version: u32,
        heartbeat_ms: u64,
        link_timeout_ms: u64,
    },
    /// The link is refused (then closed): `code` is `version`, `rig`, `revoked`,
    /// `taken` or `hello`; the agent backs off and tries again.
    Refused { code: String, reason: String },
    /// Run this job.
    Job { run: u64, job: Box<JobSpec> },
    /// Stop the run now (force to zero).
    Abort { run: u64 },
    /// Answer with a pong at once (the round-trip time).
    Ping { seq: u64 },
    /// Send the run's samples from index `from` on (after a reconnect or a gap).
    Resume { run: u64, from: u64 },
    /// The run's whole recording is stored: the agent may delete its copy.
    Ack { run: u64 },
    /// The server no longer wants this run (its job ended without it).
    Forget { run: u64 },
    /// The server could not understand a message; it stays connected.
    Error { reason: String },
}

/// What the agent needs to run a job: the controller, the reference, the duration
/// and the limits. The model is the agent's own (the one it declared).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    pub configuration: Configuration,
    pub controller: ControllerSpec,
    pub reference: Reference,
    pub duration_s: f64,
    pub x0: f64,
    pub theta0: f64,
    pub disturbances: Vec<Disturbance>,
    pub substeps: u32,
    pub soft_limit_m: Option<f64>,
    pub fall_limit_rad: Option<f64>,
    pub record_velocities: bool,
    /// The supervisor's limits; the agent keeps the stricter of these and its own.
    pub supervisor: SupervisorConfig,
}

impl JobSpec {
    /// The job of an experiment (closed loop only: jobs are never open loop).
    pub fn of(exp: &Experiment, supervisor: SupervisorConfig) -> Result<Self, ProtocolError> {
        let Drive::Closed {
            controller,
            reference,
        } = &exp.drive
        else {
            return Err(ProtocolError::OpenLoop);
        };
        Ok(Self {
            configuration: exp.configuration,
            controller: controller.clone(),
            reference: reference.clone(),
            duration_s: exp.duration_s,
            x0: exp.x0,
            theta0: exp.theta0,
            disturbances: exp.disturbances.clone(),
            substeps: exp.substeps,
            soft_limit_m: exp.soft_limit_m,
            fall_limit_rad: exp.fall_limit_rad,
            record_velocities: exp.record_velocities,
            supervisor,
        })
    }

    /// The experiment on the agent's model (without the rod for cart-only runs, as
    /// `Experiment::state_feedback` builds it).
    pub fn experiment(&self, params: &RigParams) -> Experiment {
        let params = if self.configuration == Configuration::CartOnly {
            params.without_rod()
        } else {
            params.clone()
        };
        Experiment {
            params,
            configuration: self.configuration,
            drive: Drive::Closed {
                controller: self.controller.clone(),
                reference: self.reference.clone(),
            },
            duration_s: self.duration_s,
            x0: self.x0,
            theta0: self.theta0,
            effects: Default::default(),
            disturbances: self.disturbances.clone(),
            substeps: self.substeps,
            soft_limit_m: self.soft_limit_m,
            fall_limit_rad: self.fall_limit_rad,
            record_velocities: self.record_velocities,
        }
    }

    /// Refuse what no rig should run: `Err((field, reason))`.
    pub fn check(&self, max_duration_s: f64) -> Result<(), (String, String)> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0)
            || self.duration_s > max_duration_s
        {
            return Err((
                "duration_s".into(),
                format!("must be in (0, {max_duration_s}] s"),
            ));
        }
        if !(self.x0.is_finite() && self.theta0.is_finite()) {
            return Err(("x0".into(), "must be finite".into()));
        }
        if self.substeps == 0 || self.substeps > 64 {
            return Err(("substeps".into(), "must be 1 to 64".into()));
        }
        if self.disturbances.len() > 64 {
            return Err(("disturbances".into(), "at most 64".into()));
        }
        self.supervisor
            .validate()
            .map_err(|(f, r)| (format!("supervisor.{f}"), r))
    }
}

/// The stricter of two supervisor configurations, limit by limit.
pub fn stricter(a: SupervisorConfig, b: SupervisorConfig) -> SupervisorConfig {
    SupervisorConfig {
        soft_limit_m: a.soft_limit_m.min(b.soft_limit_m),
        force_limit_n: a.force_limit_n.min(b.force_limit_n),
        force_limit_hold_s: a.force_limit_hold_s.min(b.force_limit_hold_s),
        fall_limit_rad: a.fall_limit_rad.min(b.fall_limit_rad),
        max_run_s: a.max_run_s.min(b.max_run_s),
        watchdog_s: a.watchdog_s.min(b.watchdog_s),
    }
}

/// Why a frame of this protocol is refused (the link stays up).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    #[error("a text message of {0} bytes is over the limit of {MAX_TEXT}")]
    TextTooLong(usize),
    #[error("not a message of this protocol: {0}")]
    NotAMessage(String),
    #[error("`{path}`: {reason}")]
    BadField { path: String, reason: String },
    #[error("a binary message of {0} bytes is over the limit of {MAX_BINARY}")]
    BinaryTooLong(usize),
    #[error("a binary message that is not a sample batch")]
    NotABatch,
    #[error("a sample batch of {len} bytes does not hold the {count} samples it announces")]
    BatchSize { len: usize, count: usize },
    #[error("a sample batch with a non-finite value")]
    NotFinite,
    #[error("a rig agent runs closed-loop jobs only")]
    OpenLoop,
}

/// Parse a text frame, refusing oversized ones. The error names the reason.
pub fn parse<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ProtocolError> {
    if text.len() > MAX_TEXT {
        return Err(ProtocolError::TextTooLong(text.len()));
    }
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        if path == "." || path.is_empty() {
            ProtocolError::NotAMessage(e.inner().to_string())
        } else {
            ProtocolError::BadField {
                path,
                reason: e.inner().to_string(),
            }
        }
    })
}

/// Serialise a message (never fails for these types; an error is a bug, named).
pub fn text<T: Serialize>(msg: &T) -> String {
    serde_json::to_string(msg).unwrap_or_else(|e| {
        format!(r#"{{"type":"error","reason":"the sender could not encode a message: {e}"}}"#)
    })
}

/// Append one batch's binary frame to `out` (cleared first). `samples` holds at most
/// [`MAX_BATCH`] samples.
pub fn encode_batch(run: u64, from: u64, samples: &[Sample], out: &mut Vec<u8>) {
    debug_assert!(samples.len() <= MAX_BATCH);
    out.clear();
    out.push(KIND_SAMPLES);
    out.extend_from_slice(&run.to_le_bytes());
    out.extend_from_slice(&from.to_le_bytes());
    out.extend_from_slice(&(samples.len() as u16).to_le_bytes());
    for s in samples {
        out.extend_from_slice(&encode_sample(s));
    }
}

/// One sample's bytes: its seven f64 little-endian, in the batch's order (also
/// the agent's sample file).
pub fn encode_sample(s: &Sample) -> [u8; SAMPLE_BYTES] {
    let mut b = [0u8; SAMPLE_BYTES];
    for (i, v) in [s.t, s.x, s.theta, s.u, s.r, s.xd, s.thd]
        .iter()
        .enumerate()
    {
        b[i * 8..i * 8 + 8].copy_from_slice(&v.to_le_bytes());
    }
    b
}

/// The sample in `b` (at least [`SAMPLE_BYTES`] long), as [`encode_sample`] wrote it.
pub fn decode_sample(b: &[u8]) -> Sample {
    let f = |i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[i * 8..i * 8 + 8]);
        f64::from_le_bytes(a)
    };
    Sample {
        t: f(0),
        x: f(1),
        theta: f(2),
        u: f(3),
        r: f(4),
        xd: f(5),
        thd: f(6),
    }
}

/// A decoded batch's header.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchHeader {
    pub run: u64,
    pub from: u64,
    pub count: usize,
}

/// Decode a binary frame into `out` (appended): its header, or why it is refused.
/// Every value must be finite.
pub fn decode_batch(b: &[u8], out: &mut Vec<Sample>) -> Result<BatchHeader, ProtocolError> {
    if b.len() > MAX_BINARY {
        return Err(ProtocolError::BinaryTooLong(b.len()));
    }
    if b.len() < BATCH_HEADER || b[0] != KIND_SAMPLES {
        return Err(ProtocolError::NotABatch);
    }
    let u64_at = |i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[i..i + 8]);
        u64::from_le_bytes(a)
    };
    let run = u64_at(1);
    let from = u64_at(9);
    let count = u16::from_le_bytes([b[17], b[18]]) as usize;
    if count > MAX_BATCH || b.len() != BATCH_HEADER + count * SAMPLE_BYTES {
        return Err(ProtocolError::BatchSize {
            len: b.len(),
            count,
        });
    }
    let start = out.len();
    for chunk in b[BATCH_HEADER..].chunks_exact(SAMPLE_BYTES) {
        let s = decode_sample(chunk);
        if ![s.t, s.x, s.theta, s.u, s.r, s.xd, s.thd]
            .iter()
            .all(|v| v.is_finite())
        {
            out.truncate(start);
            return Err(ProtocolError::NotFinite);
        }
        out.push(s);
    }
    Ok(BatchHeader { run, from, count })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(i: usize) -> Sample {
        Sample {
            t: i as f64 * 5e-4,
            x: 0.01 * i as f64,
            theta: -0.3,
            u: 1.5,
            r: 0.05,
            xd: 1e-9,
            thd: f64::MIN_POSITIVE,
        }
    }

    #[test]
    fn a_batch_round_trips_bit_for_bit() {
        let samples: Vec<Sample> = (0..MAX_BATCH).map(sample).collect();
        let mut buf = Vec::new();
        encode_batch(7, 4000, &samples, &mut buf);
        assert_eq!(buf.len(), MAX_BINARY);
        let mut back = Vec::new();
        let h = decode_batch(&buf, &mut back).unwrap();
        assert_eq!(
            h,
            BatchHeader {
                run: 7,
                from: 4000,
                count: MAX_BATCH
            }
        );
        assert_eq!(back, samples);
    }

    #[test]
    fn damaged_batches_are_refused_and_leave_nothing() {
        let samples: Vec<Sample> = (0..10).map(sample).collect();
        let mut buf = Vec::new();
        encode_batch(1, 0, &samples, &mut buf);
        let mut out = Vec::new();
        assert!(decode_batch(&buf[..buf.len() - 1], &mut out).is_err());
        let mut wrong_kind = buf.clone();
        wrong_kind[0] = 9;
        assert!(decode_batch(&wrong_kind, &mut out).is_err());
        let mut nan = buf.clone();
        nan[BATCH_HEADER + 8..BATCH_HEADER + 16].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(decode_batch(&nan, &mut out).is_err());
        assert!(decode_batch(&vec![1u8; MAX_BINARY + 1], &mut out).is_err());
        assert!(out.is_empty());
    }

    #[test]
    fn messages_are_tagged_and_unknown_fields_refused() {
        let m = ServerMsg::Ping { seq: 3 };
        assert_eq!(text(&m), r#"{"type":"ping","seq":3}"#);
        assert_eq!(parse::<ServerMsg>(&text(&m)).unwrap(), m);
        let e = parse::<AgentMsg>(r#"{"type":"pong","seq":1,"extra":2}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("extra"), "{e}");
        assert!(parse::<AgentMsg>("not json").is_err());
        let big = format!(r#"{{"type":"error","reason":"{}"}}"#, "a".repeat(MAX_TEXT));
        assert!(parse::<AgentMsg>(&big)
            .unwrap_err()
            .to_string()
            .contains("over the limit"));
    }
}
