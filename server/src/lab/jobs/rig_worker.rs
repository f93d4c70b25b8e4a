//! One worker per rig: claims the next eligible job (the database refuses a second
//! running job on a rig, whatever happens), runs it through the rig's driver on a
//! blocking thread, streams it live, and records its end.

use super::store::{self, Outcome, Stopped};
use super::{experiment, frames, metrics, JobStatus};
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::live::{Frame, LiveJob};
use crate::lab::rigs::driver::{DriverEvent, RigDriver, Sample};
use crate::lab::rigs::{queue, RigRuntime};
use crate::lab::Lab;
use rt_loop::recording::Recording;
use rt_loop::sim::Experiment;
use rt_loop::Configuration;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often the worker polls the loop.
const POLL: Duration = Duration::from_millis(10);

/// Start the workers of every rig.
pub fn spawn_all(lab: &Lab) {
    for rig in lab.rigs.all() {
        spawn(lab, rig);
    }
}

/// Start the worker of one rig (a rig added while the server runs).
pub fn spawn(lab: &Lab, rig: Arc<RigRuntime>) {
    let lab = lab.clone();
    tokio::spawn(async move { work(lab, rig).await });
}

async fn work(lab: Lab, rig: Arc<RigRuntime>) {
    loop {
        if !rig.is_offline() && rig.driver_ready() {
            match queue::next_eligible(&lab.db, &rig.name).await {
                Ok(Some(id)) => match store::mark_running(&lab.db, id).await {
                    Ok(true) => {
                        if let Err(e) = run_job(&lab, &rig, id).await {
                            tracing::error!("rig {}: job {id}: {e}", rig.name);
                            let out = Outcome {
                                error: Some(e.reason.clone()),
                                ..Outcome::new(JobStatus::Failed)
                            };
                            let _ = super::finish(&lab, id, out).await;
                            lab.live.close(id);
                            rig.set_status(&lab.db, "idle", None).await;
                        }
                        continue;
                    }
                    Ok(false) => continue,
                    Err(e) => tracing::error!("rig {}: claim: {e}", rig.name),
                },
                Ok(None) => {}
                Err(e) => tracing::error!("rig {}: queue: {e}", rig.name),
            }
        }
        // Slots begin and end on the clock: look again at least every second.
        tokio::select! {
            _ = rig.wake.notified() => {},
            _ = tokio::time::sleep(Duration::from_secs(1)) => {},
        }
    }
}

/// How the run went, from the driver's side.
enum RunEnd {
    Finished {
        stopped: Option<Stopped>,
        telemetry: serde_json::Value,
    },
    Cancelled {
        telemetry: serde_json::Value,
    },
    Failed(String),
    Offline(String),
}

async fn run_job(lab: &Lab, rig: &Arc<RigRuntime>, id: i64) -> ApiResult<()> {
    let job = store::get(&lab.db, id)
        .await?
        .ok_or_else(|| ApiError::internal("job vanished"))?;
    let configuration: Configuration = job.configuration.parse().map_err(ApiError::internal)?;
    let reference =
        serde_json::from_value(job.request()?["reference"].clone()).map_err(ApiError::internal)?;
    let params = rig.params();
    let exp = experiment::build(
        &params,
        configuration,
        job.gains()?,
        reference,
        job.duration_s,
    );
    let live = lab.live.open(id);
    let cancel = Arc::new(AtomicBool::new(false));
    rig.begin(id, cancel.clone());
    rig.set_status(&lab.db, "busy", Some(id)).await;
    let driver = rig
        .take_driver()
        .ok_or_else(|| ApiError::internal("the rig's driver is in use"))?;
    let (exp2, live2) = (exp.clone(), live.clone());
    let (driver, samples, end) = tokio::task::spawn_blocking(move || {
        let silence = driver.silence_limit();
        drive(driver, &exp2, &live2, &cancel, silence)
    })
    .await
    .map_err(ApiError::internal)?;
    rig.put_driver(driver);
    let mut rec = Recording::with_capacity(exp.sidecar(), samples.len(), true);
    for s in &samples {
        rec.t.push(s.t);
        rec.x.push(s.x);
        rec.theta.push(s.theta);
        rec.u.push(s.u);
        if let Some(r) = rec.r.as_mut() {
            r.push(s.r);
        }
        if let (Some(a), Some(b)) = (rec.xd.as_mut(), rec.thd.as_mut()) {
            a.push(s.xd);
            b.push(s.thd);
        }
    }
    let has_rec = !rec.is_empty();
    let m = has_rec.then(|| metrics::compute(&rec, configuration, params.force_limit_n, 0));
    let base = serde_json::json!({"backend": "rig", "rig": rig.name});
    let with_loop = |loop_t: &serde_json::Value| {
        let mut t = base.clone();
        if let (Some(a), Some(b)) = (t.as_object_mut(), loop_t.as_object()) {
            a.extend(b.clone());
        }
        t
    };
    let (status, stopped, telemetry, error, offline) = match end {
        RunEnd::Finished { stopped, telemetry } => (
            JobStatus::Done,
            stopped,
            Some(with_loop(&telemetry)),
            None,
            false,
        ),
        RunEnd::Cancelled { telemetry } => (
            JobStatus::Cancelled,
            None,
            Some(with_loop(&telemetry)),
            Some(rig.cancelled_by()),
            false,
        ),
        RunEnd::Failed(e) => (JobStatus::Failed, None, Some(base), Some(e), false),
        RunEnd::Offline(e) => (JobStatus::Interrupted, None, Some(base), Some(e), true),
    };
    let out = Outcome {
        status,
        stopped,
        metrics: m,
        telemetry,
        error,
        recording: has_rec.then_some(&rec),
    };
    super::finish(lab, id, out).await?;
    lab.live.close(id);
    rig.end();
    let ready = rig.driver_stored();
    rig.set_status(
        &lab.db,
        if offline || !ready { "offline" } else { "idle" },
        None,
    )
    .await;
    Ok(())
}

/// The blocking side: poll the loop until the run ends, publishing 100 Hz frames.
/// A loop silent for `silence` is offline (a parameter so that tests need not wait
/// the real limit).
fn drive(
    mut d: Box<dyn RigDriver>,
    exp: &Experiment,
    live: &LiveJob,
    cancel: &AtomicBool,
    silence: Duration,
) -> (Box<dyn RigDriver>, Vec<Sample>, RunEnd) {
    if let Err(e) = d.start(exp) {
        return (
            d,
            Vec::new(),
            RunEnd::Failed(format!("the rig refused the run: {e}")),
        );
    }
    // Wall time of the run's t = 0: a sample at t was taken at wall0 + t.
    let wall0 = crate::lab::live::unix_ms();
    let stride = frames::stride(exp.params.sample_rate_hz);
    let mut samples: Vec<Sample> = Vec::with_capacity(exp.samples());
    let mut buf = Vec::with_capacity(1024);
    let mut last_progress = Instant::now();
    let mut aborting = false;
    let end = loop {
        std::thread::sleep(POLL);
        d.feed_watchdog();
        buf.clear();
        d.drain_samples(&mut buf);
        if !buf.is_empty() {
            last_progress = Instant::now();
        }
        for s in &buf {
            if samples.len().is_multiple_of(stride) {
                live.publish(Frame::at(s.t, s.x, s.theta, s.u, s.r, wall0 + s.t * 1e3));
            }
            samples.push(*s);
        }
        if cancel.load(Ordering::Acquire) && !aborting {
            d.abort();
            aborting = true;
        }
        match d.poll_event() {
            Some(DriverEvent::Finished {
                stopped,
                aborted,
                telemetry,
            }) => {
                buf.clear();
                d.drain_samples(&mut buf);
                samples.extend_from_slice(&buf);
                break if aborted && aborting {
                    RunEnd::Cancelled { telemetry }
                } else {
                    RunEnd::Finished { stopped, telemetry }
                };
            }
            Some(DriverEvent::Fault(e)) => {
                break RunEnd::Offline(format!("the rig's loop failed: {e}"))
            }
            None => {}
        }
        if last_progress.elapsed() > silence {
            d.abort();
            break RunEnd::Offline(format!(
                "the rig's loop stopped reporting for {} s",
                silence.as_secs_f64()
            ));
        }
    };
    (d, samples, end)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lab::rigs::driver::DriverError;

    /// A loop that accepts a run, then never reports again (a hung or unplugged rig).
    struct Silent {
        aborted: Arc<AtomicBool>,
    }

    impl RigDriver for Silent {
        fn start(&mut self, _exp: &Experiment) -> Result<(), DriverError> {
            Ok(())
        }
        fn abort(&mut self) {
            self.aborted.store(true, Ordering::Release);
        }
        fn feed_watchdog(&mut self) {}
        fn drain_samples(&mut self, _out: &mut Vec<Sample>) {}
        fn poll_event(&mut self) -> Option<DriverEvent> {
            None
        }
    }

    #[test]
    fn a_rig_that_stops_reporting_is_offline_and_aborted() {
        let exp = experiment::build(
            &rt_loop::RigParams::default(),
            Configuration::Gantry,
            [0.0; 5],
            rt_loop::reference::Reference::Zero,
            10.0,
        );
        let live = crate::lab::live::LiveRegistry::default().open(1);
        let cancel = AtomicBool::new(false);
        let aborted = Arc::new(AtomicBool::new(false));
        let silence = Duration::from_millis(50);
        let t0 = Instant::now();
        let silent = Box::new(Silent {
            aborted: aborted.clone(),
        });
        let (_, samples, end) = drive(silent, &exp, &live, &cancel, silence);
        assert!(samples.is_empty());
        match end {
            RunEnd::Offline(e) => assert!(e.contains("stopped reporting"), "{e}"),
            _ => panic!("a silent loop must end the run offline"),
        }
        assert!(
            aborted.load(Ordering::Acquire),
            "the silent loop was not aborted"
        );
        // Not before the silence limit: a loop that is merely slow is not offline.
        assert!(t0.elapsed() >= silence, "{:?}", t0.elapsed());
    }
}
