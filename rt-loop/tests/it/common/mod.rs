//! Helpers shared by the real-time loop's tests.
#![allow(dead_code)]

use rt_loop::configuration::Configuration;
use rt_loop::reference::Reference;
use rt_loop::rt::{LoopConfig, RigEvent, RigHandle, Sample, StopReason, Telemetry};
use rt_loop::sim::Experiment;
use rt_loop::RigParams;
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::{Duration, Instant};

/// The serial tests run a board emulator thread and a real-time loop thread against
/// a reply deadline of tens of milliseconds; other real-time loops beside them on a
/// 2-core machine make that deadline a matter of luck. So a serial test runs alone
/// (`alone`), while the other loop tests may run beside each other
/// (`beside_other_loops`); tests that run no loop need neither.
static LOOPS: RwLock<()> = RwLock::new(());

/// Hold this while a test's real-time loop must be the only one in the process.
pub fn alone() -> RwLockWriteGuard<'static, ()> {
    LOOPS.write().unwrap_or_else(|e| e.into_inner())
}

/// Hold this while a test runs a real-time loop that may share the machine.
pub fn beside_other_loops() -> RwLockReadGuard<'static, ()> {
    LOOPS.read().unwrap_or_else(|e| e.into_inner())
}

/// The reference rig's inverted-pendulum gains (tests/data/inverted_square_p4.json).
pub const K_INVERTED: [f64; 5] = [-67.25, -38.33, 95.73, 13.07, 60.94];

/// Loop settings for tests: no memory locking of the test process.
pub fn test_loop() -> LoopConfig {
    LoopConfig {
        lock_memory: false,
        zero_dma_latency: false,
        ..Default::default()
    }
}

/// A balancing run of `seconds` on the paper's rig tracking a 5 cm square wave.
pub fn inverted(seconds: f64) -> Experiment {
    Experiment::state_feedback(
        RigParams::default(),
        Configuration::Inverted,
        K_INVERTED,
        Reference::Square {
            amplitude: 0.05,
            period: 1.0,
        },
        seconds,
    )
}

/// How a run ended.
#[derive(Debug)]
pub struct Outcome {
    pub samples: Vec<Sample>,
    pub reason: StopReason,
    pub at_s: f64,
    pub telemetry: Telemetry,
    pub link: rt_loop::daq::LinkStats,
    pub events: Vec<RigEvent>,
}

/// Wait for run `id` to finish, feeding the watchdog (unless `feed` is false) and
/// draining the samples as a server would.
pub fn wait_run(rig: &mut RigHandle, id: u64, feed: bool, timeout: Duration) -> Outcome {
    let t0 = Instant::now();
    let mut samples = Vec::new();
    let mut events = Vec::new();
    loop {
        assert!(
            t0.elapsed() < timeout,
            "run {id} did not finish in {timeout:?}"
        );
        if feed {
            rig.feed_watchdog();
        }
        rig.drain_samples(&mut samples);
        while let Some(e) = rig.poll_event() {
            if let RigEvent::Finished {
                run_id,
                reason,
                at_s,
                telemetry,
                link,
            } = e
            {
                if run_id == id {
                    rig.drain_samples(&mut samples);
                    return Outcome {
                        samples,
                        reason,
                        at_s,
                        telemetry,
                        link,
                        events,
                    };
                }
            }
            events.push(e);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The experiment of a reference-rig recording in tests/data, cut to `seconds`,
/// and the recording itself.
pub fn from_data(name: &str, seconds: f64) -> (Experiment, rt_loop::recording::Recording) {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/data")
        .join(name);
    let rec = rt_loop::recording::Recording::read(&path).expect("recording");
    let mut exp = Experiment::from_recording(&rec, &RigParams::default()).expect("experiment");
    exp.duration_s = seconds;
    (exp, rec)
}

/// The simulated rig with scripted faults and a shifted cart encoder.
pub struct Scripted {
    pub inner: rt_loop::daq::SimDaq,
    reads: u64,
    /// From this read on, reads fail.
    pub fail_from: Option<u64>,
    /// This read returns a non-finite cart position.
    pub nan_at: Option<u64>,
    /// Added to the cart encoder's reading (m): the zero of a real board.
    pub x_shift: f64,
    /// Behave as real hardware: needs homing, not a simulated rig.
    pub hardware: bool,
}

impl Scripted {
    pub fn new(inner: rt_loop::daq::SimDaq) -> Self {
        Self {
            inner,
            reads: 0,
            fail_from: None,
            nan_at: None,
            x_shift: 0.0,
            hardware: false,
        }
    }
}

impl rt_loop::daq::Daq for Scripted {
    fn read(&mut self) -> Result<rt_loop::daq::DaqReading, rt_loop::daq::DaqError> {
        self.reads += 1;
        if self.fail_from.is_some_and(|n| self.reads >= n) {
            return Err(rt_loop::daq::DaqError::Timeout { timeout_us: 1000 });
        }
        let mut r = self.inner.read()?;
        r.measurement.x += self.x_shift;
        if self.nan_at == Some(self.reads) {
            r.measurement.x = f64::NAN;
        }
        Ok(r)
    }
    fn write_volts(&mut self, v: f64) -> Result<(), rt_loop::daq::DaqError> {
        self.inner.write_volts(v)
    }
    fn go_safe(&mut self) {
        self.inner.go_safe()
    }
    fn arm(&mut self) -> Result<(), rt_loop::daq::DaqError> {
        self.inner.arm()
    }
    fn prepare(
        &mut self,
        setup: &mut rt_loop::daq::RunSetup,
    ) -> Result<(), rt_loop::daq::DaqError> {
        self.reads = 0;
        self.inner.prepare(setup)
    }
    fn name(&self) -> &'static str {
        "scripted"
    }
    fn needs_homing(&self) -> bool {
        self.hardware
    }
    fn sim_effects(&self) -> Option<rt_loop::effects::Effects> {
        if self.hardware {
            None
        } else {
            self.inner.sim_effects()
        }
    }
}

/// Home the rig at 0.1 m/s, wait for the homing run to complete, and return it with
/// the offset (m) its `Homed` event reports.
pub fn home_completed(rig: &mut RigHandle, timeout: Duration) -> (Outcome, f64) {
    let cfg = rt_loop::rt::HomingConfig {
        speed_m_s: 0.1,
        ..Default::default()
    };
    let id = rig
        .home(cfg, rt_loop::rt::SupervisorConfig::default())
        .unwrap();
    let out = wait_run(rig, id, true, timeout);
    assert_eq!(out.reason, StopReason::Completed, "{:?}", out.reason);
    let offset = out
        .events
        .iter()
        .find_map(|e| match e {
            RigEvent::Homed { x_offset_m } => Some(*x_offset_m),
            _ => None,
        })
        .expect("Homed event");
    (out, offset)
}
