//! What the scheduler needs from a rig's real-time loop: start a run, abort it, keep
//! its watchdog fed, take its samples and its end. The rt-loop's `RigHandle` is one
//! implementation; `EmulatedRig` stands in for it in-process.

use rt_loop::sim::{simulate, Experiment, StopReason};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// One control sample as the loop recorded it: the rt-loop's own type.
pub use rt_loop::rt::Sample;

/// Where a run stopped early, and why.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Stopped {
    pub t: f64,
    /// `soft_limit`, `pendulum_fell`, `diverged` (simulator), or the loop's
    /// supervisor's reason (`force_limit`, `max_run_time`, ...).
    pub reason: String,
}

impl Stopped {
    /// From a simulator's or a supervisor's stop reason (their snake_case name).
    pub fn new(t: f64, reason: &impl Serialize) -> Self {
        let reason = match serde_json::to_value(reason) {
            Ok(serde_json::Value::String(s)) => s,
            Ok(other) => other.to_string(),
            Err(_) => "unknown".into(),
        };
        Self { t, reason }
    }
}

/// How a run ended, as the loop reports it.
#[derive(Debug, Clone)]
pub enum DriverEvent {
    /// The run is over (to its end, stopped by the supervisor, or aborted); the force
    /// is zero. `telemetry` is the loop's timing report.
    Finished {
        stopped: Option<Stopped>,
        aborted: bool,
        telemetry: serde_json::Value,
    },
    /// The loop failed (DAQ error, watchdog): the rig is safe but the run is lost.
    Fault(String),
}

/// Why a rig did not start (or could not be set up for) a run.
#[derive(Debug, Clone, thiserror::Error)]
pub enum DriverError {
    #[error("a run is in progress")]
    Busy,
    #[error("the rig's agent is not connected")]
    NotConnected,
    #[error("the link to the rig's agent dropped before the run started")]
    LinkDropped,
    #[error("the rig's agent did not start the run in time")]
    StartTimeout,
    /// The agent refused the run, in its words.
    #[error("{0}")]
    Refused(String),
    #[error(transparent)]
    Protocol(#[from] super::agent_protocol::ProtocolError),
    /// The real-time loop or its DAQ refused, in its words.
    #[error("{0}")]
    Loop(String),
    #[error("--board-watchdog-ms ({watchdog_ms} ms) must be longer than --serial-reply-timeout-us ({reply_timeout_us} us)")]
    SerialTiming {
        watchdog_ms: u16,
        reply_timeout_us: u32,
    },
    #[error("homing failed: {0}")]
    HomingFailed(String),
    #[error("homing did not finish in time")]
    HomingTimeout,
}

/// A rig's real-time loop seen from the scheduler. Calls never block long: the
/// loop itself runs elsewhere (its own thread, at the control rate).
pub trait RigDriver: Send {
    /// Arm and start a run.
    fn start(&mut self, exp: &Experiment) -> Result<(), DriverError>;
    /// Stop the run now: the force goes to zero.
    fn abort(&mut self);
    /// Prove the scheduler is alive; a loop not fed for a while stops the run.
    fn feed_watchdog(&mut self);
    /// Move the samples recorded since the last call into `out`.
    fn drain_samples(&mut self, out: &mut Vec<Sample>);
    fn poll_event(&mut self) -> Option<DriverEvent>;
    /// A loop that delivers nothing for this long during a run is offline (a
    /// remote rig waits longer: its link may come back with the samples).
    fn silence_limit(&self) -> Duration {
        Duration::from_secs(2)
    }
    /// Whether the rig can take a run now (a remote rig: its agent is connected).
    fn is_ready(&self) -> bool {
        true
    }
    /// The last run's recording is stored: a driver that keeps a copy may drop it.
    fn stored(&mut self) {}
}

/// A simulated rig that behaves like a real one in time: the run is computed by the
/// rt-loop's simulator, and its samples are released at the wall-clock rate they
/// would be recorded at.
pub struct EmulatedRig {
    run: Option<Run>,
    watchdog_timeout: Duration,
}

struct Run {
    samples: Vec<Sample>,
    released: usize,
    started: Instant,
    last_fed: Instant,
    stopped: Option<(f64, StopReason)>,
    aborted: bool,
    fault: Option<String>,
    reported: bool,
}

impl Default for EmulatedRig {
    fn default() -> Self {
        Self {
            run: None,
            watchdog_timeout: Duration::from_millis(500),
        }
    }
}

impl RigDriver for EmulatedRig {
    fn start(&mut self, exp: &Experiment) -> Result<(), DriverError> {
        if self.run.as_ref().is_some_and(|r| !r.reported) {
            return Err(DriverError::Busy);
        }
        let res = simulate(exp);
        let rec = &res.recording;
        let samples = (0..rec.len())
            .map(|i| Sample {
                t: rec.t[i],
                x: rec.x[i],
                theta: rec.theta[i],
                u: rec.u[i],
                r: rec.r.as_ref().map_or(0.0, |v| v[i]),
                xd: rec.xd.as_ref().map_or(0.0, |v| v[i]),
                thd: rec.thd.as_ref().map_or(0.0, |v| v[i]),
            })
            .collect();
        let now = Instant::now();
        self.run = Some(Run {
            samples,
            released: 0,
            started: now,
            last_fed: now,
            stopped: res.stopped,
            aborted: false,
            fault: None,
            reported: false,
        });
        Ok(())
    }

    fn abort(&mut self) {
        if let Some(r) = &mut self.run {
            r.aborted = true;
        }
    }

    fn feed_watchdog(&mut self) {
        if let Some(r) = &mut self.run {
            r.last_fed = Instant::now();
        }
    }

    fn drain_samples(&mut self, out: &mut Vec<Sample>) {
        let timeout = self.watchdog_timeout;
        let Some(r) = &mut self.run else { return };
        if r.aborted || r.fault.is_some() {
            return;
        }
        if r.last_fed.elapsed() > timeout {
            r.fault = Some("watchdog: the scheduler stopped feeding the loop".into());
            return;
        }
        let now = r.started.elapsed().as_secs_f64();
        while r.released < r.samples.len() && r.samples[r.released].t <= now {
            out.push(r.samples[r.released]);
            r.released += 1;
        }
    }

    fn poll_event(&mut self) -> Option<DriverEvent> {
        let r = self.run.as_mut()?;
        if r.reported {
            return None;
        }
        if let Some(f) = r.fault.take() {
            r.reported = true;
            return Some(DriverEvent::Fault(f));
        }
        if r.aborted || r.released == r.samples.len() {
            r.reported = true;
            return Some(DriverEvent::Finished {
                stopped: if r.aborted {
                    None
                } else {
                    r.stopped.map(|(t, why)| Stopped::new(t, &why))
                },
                aborted: r.aborted,
                telemetry: serde_json::json!({"driver": "emulated", "periods": r.released, "overruns": 0}),
            });
        }
        None
    }
}
