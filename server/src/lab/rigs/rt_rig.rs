//! A rig driven by the rt-loop's 2 kHz real-time loop (`rt_loop::rt::RigHandle`)
//! over a DAQ backend: the in-process simulated DAQ (`SimDaq`) or the serial
//! interface board. The supervisor's limits are the lab's (soft limit, fall limit).

use super::driver::Stopped;
use super::driver::{DriverError, DriverEvent, RigDriver, Sample};
use crate::lab::limits::{FALL_LIMIT_RAD, MAX_DURATION_S};
use grading::limits::SOFT_LIMIT_M;
use rt_loop::daq::serial::{SerialConfig, SerialDaq};
use rt_loop::daq::sim::SimDaq;
use rt_loop::daq::Daq;
use rt_loop::effects::Effects;
use rt_loop::rt::{
    HomingConfig, LoopConfig, RigEvent, RigHandle, RunSpec, StopReason, SupervisorConfig,
};
use rt_loop::sim::Experiment;
use rt_loop::RigParams;
use std::time::{Duration, Instant};

/// The lab's supervisor limits for every run on a rig.
pub fn supervisor() -> SupervisorConfig {
    SupervisorConfig {
        soft_limit_m: SOFT_LIMIT_M,
        fall_limit_rad: FALL_LIMIT_RAD,
        max_run_s: MAX_DURATION_S + 5.0,
        ..SupervisorConfig::default()
    }
}

/// The serial link's timing: how long to wait for the board's answer (us) and
/// the board's own watchdog (ms), which must be longer. A real board answers within
/// microseconds (the default 1 ms); an emulated one on a loaded machine may need
/// tens of milliseconds.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct SerialTiming {
    /// How long to wait for the board's answer before asking again (us).
    #[arg(long = "serial-reply-timeout-us", default_value_t = 1000)]
    pub reply_timeout_us: u32,
    /// The board's watchdog (ms): with no valid frame for this long it zeroes the
    /// output.
    #[arg(long = "board-watchdog-ms", default_value_t = 50)]
    pub board_watchdog_ms: u16,
}

impl SerialTiming {
    /// The serial configuration for `device`.
    pub fn config(&self, device: &str) -> Result<SerialConfig, DriverError> {
        if u64::from(self.board_watchdog_ms) * 1000 <= u64::from(self.reply_timeout_us) {
            return Err(DriverError::SerialTiming {
                watchdog_ms: self.board_watchdog_ms,
                reply_timeout_us: self.reply_timeout_us,
            });
        }
        Ok(SerialConfig {
            path: device.to_string(),
            reply_timeout_us: self.reply_timeout_us,
            board_watchdog_ms: self.board_watchdog_ms,
            ..SerialConfig::default()
        })
    }
}

/// The loop's settings in the server process: real-time priority if the system
/// grants it, but no `mlockall` (it would pin the whole server's memory).
pub fn loop_config() -> LoopConfig {
    LoopConfig {
        lock_memory: false,
        ..LoopConfig::default()
    }
}

pub struct RtRig {
    handle: RigHandle,
    buf: Vec<rt_loop::rt::Sample>,
    run: Option<u64>,
}

impl RtRig {
    /// Start the loop on `daq`.
    pub fn spawn(daq: Box<dyn Daq>, params: RigParams) -> Result<Self, DriverError> {
        Self::spawn_with(daq, params, loop_config())
    }

    /// Start the loop on `daq` with these settings.
    pub fn spawn_with(
        daq: Box<dyn Daq>,
        params: RigParams,
        cfg: LoopConfig,
    ) -> Result<Self, DriverError> {
        let handle =
            RigHandle::spawn(daq, params, cfg).map_err(|e| DriverError::Loop(e.to_string()))?;
        Ok(Self {
            handle,
            buf: Vec::with_capacity(4096),
            run: None,
        })
    }

    /// The loop on the simulated DAQ, its plant the model plus `effects`.
    pub fn simulated(
        params: &RigParams,
        effects: Effects,
        cfg: LoopConfig,
    ) -> Result<Self, DriverError> {
        Self::spawn_with(
            Box::new(SimDaq::new(params.clone(), effects)),
            params.clone(),
            cfg,
        )
    }

    /// The loop on the interface board `serial.path`, homed if the board needs it
    /// (blocking, a few seconds).
    pub fn serial(
        serial: SerialConfig,
        params: &RigParams,
        cfg: LoopConfig,
    ) -> Result<Self, DriverError> {
        let daq = SerialDaq::open(serial, params).map_err(|e| DriverError::Loop(e.to_string()))?;
        let mut rig = Self::spawn_with(Box::new(daq), params.clone(), cfg)?;
        rig.home_if_needed()?;
        Ok(rig)
    }

    /// Start a run under the supervisor `sup` (the agent's: the stricter of the
    /// server's limits and its own).
    pub fn start_with(
        &mut self,
        exp: &Experiment,
        sup: SupervisorConfig,
    ) -> Result<(), DriverError> {
        let id = self
            .handle
            .start(RunSpec {
                experiment: exp.clone(),
                supervisor: sup,
            })
            .map_err(|e| DriverError::Loop(e.to_string()))?;
        self.run = Some(id);
        Ok(())
    }

    /// Find the track's zero on the limit switch if the rig needs it (blocking, a
    /// few seconds). Done before the rig takes jobs.
    pub fn home_if_needed(&mut self) -> Result<(), DriverError> {
        if !self.handle.needs_homing() || self.handle.is_homed() {
            return Ok(());
        }
        let cfg = HomingConfig::default();
        let id = self
            .handle
            .home(cfg, SupervisorConfig::default())
            .map_err(|e| DriverError::Loop(e.to_string()))?;
        let deadline = Instant::now() + Duration::from_secs_f64(cfg.timeout_s + 5.0);
        while Instant::now() < deadline {
            self.handle.feed_watchdog();
            self.buf.clear();
            self.handle.drain_samples(&mut self.buf);
            while let Some(ev) = self.handle.poll_event() {
                if let RigEvent::Finished { run_id, reason, .. } = ev {
                    if run_id == id {
                        return match reason {
                            StopReason::Completed if self.handle.is_homed() => Ok(()),
                            other => Err(DriverError::HomingFailed(format!("{other:?}"))),
                        };
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.handle.abort();
        Err(DriverError::HomingTimeout)
    }
}

impl RigDriver for RtRig {
    fn start(&mut self, exp: &Experiment) -> Result<(), DriverError> {
        self.start_with(exp, supervisor())
    }

    fn abort(&mut self) {
        self.handle.abort();
    }

    fn feed_watchdog(&mut self) {
        self.handle.feed_watchdog();
    }

    fn drain_samples(&mut self, out: &mut Vec<Sample>) {
        self.handle.drain_samples(out);
    }

    fn poll_event(&mut self) -> Option<DriverEvent> {
        if !self.handle.is_alive() {
            return Some(DriverEvent::Fault("the real-time loop stopped".into()));
        }
        while let Some(ev) = self.handle.poll_event() {
            let RigEvent::Finished {
                run_id,
                reason,
                at_s,
                telemetry,
                link,
            } = ev
            else {
                continue;
            };
            if Some(run_id) != self.run {
                continue;
            }
            self.run = None;
            let mut tel = serde_json::to_value(telemetry).unwrap_or_default();
            if let Some(o) = tel.as_object_mut() {
                o.insert(
                    "link".into(),
                    serde_json::to_value(link).unwrap_or_default(),
                );
                o.insert("driver".into(), "rt-loop".into());
            }
            let stopped = |why: &StopReason| Some(Stopped::new(at_s, why));
            return Some(match reason {
                StopReason::Completed => DriverEvent::Finished {
                    stopped: None,
                    aborted: false,
                    telemetry: tel,
                },
                StopReason::Aborted => DriverEvent::Finished {
                    stopped: None,
                    aborted: true,
                    telemetry: tel,
                },
                StopReason::DaqFault(e) => DriverEvent::Fault(format!("DAQ fault: {e:?}")),
                StopReason::Shutdown | StopReason::OwnerWatchdog => {
                    DriverEvent::Fault(format!("{reason:?}"))
                }
                other => DriverEvent::Finished {
                    stopped: stopped(&other),
                    aborted: false,
                    telemetry: tel,
                },
            });
        }
        None
    }
}
