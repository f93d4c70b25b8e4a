//! Virtual jobs: computed by the rt-loop's simulator on the bounded blocking pool
//! (they never wait for a rig), stored, then replayed to live viewers in real time.

use super::store::{self, Outcome, Stopped};
use super::{experiment, frames, metrics, JobStatus};
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::live::Frame;
use crate::lab::Lab;
use rt_loop::sim::simulate;
use rt_loop::{Configuration, RigParams};
use std::time::{Duration, Instant};

/// The virtual target's model: the seed paper's rig (Tables I-III).
pub fn virtual_params() -> RigParams {
    RigParams::default()
}

/// Run a queued virtual job in the background.
pub fn spawn_virtual(lab: Lab, id: i64) {
    tokio::spawn(async move {
        if let Err(e) = run_virtual(&lab, id).await {
            tracing::error!("virtual job {id}: {e}");
            let _ = super::finish(
                &lab,
                id,
                Outcome {
                    error: Some(e.reason.clone()),
                    ..Outcome::new(JobStatus::Failed)
                },
            )
            .await;
            lab.live.close(id);
        }
    });
}

async fn run_virtual(lab: &Lab, id: i64) -> ApiResult<()> {
    let permit = lab
        .virtual_pool
        .clone()
        .acquire_owned()
        .await
        .map_err(ApiError::internal)?;
    if !store::mark_running(&lab.db, id).await? {
        return Ok(()); // cancelled while queued
    }
    let live = lab.live.open(id);
    let job = store::get(&lab.db, id)
        .await?
        .ok_or_else(|| ApiError::internal("job vanished"))?;
    let req = job.request()?;
    let configuration: Configuration = job.configuration.parse().map_err(ApiError::internal)?;
    let reference = serde_json::from_value(req["reference"].clone()).map_err(ApiError::internal)?;
    let params = virtual_params();
    let mut exp = experiment::build(
        &params,
        configuration,
        job.gains()?,
        reference,
        job.duration_s,
    );
    if let Some(d) = req.get("disturbances").filter(|d| !d.is_null()) {
        exp.disturbances = serde_json::from_value(d.clone()).map_err(ApiError::internal)?;
    }
    let t0 = Instant::now();
    let res = tokio::task::spawn_blocking(move || simulate(&exp))
        .await
        .map_err(ApiError::internal)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let rec = res.recording;
    let m = metrics::compute(&rec, configuration, params.force_limit_n, res.stop_hits);
    let telemetry = serde_json::json!({
        "backend": "virtual", "wall_s": wall_s,
        "realtime_factor": if wall_s > 0.0 { rec.duration() / wall_s } else { 0.0 },
    });
    super::finish(
        lab,
        id,
        Outcome {
            status: JobStatus::Done,
            stopped: res.stopped.map(|(t, reason)| Stopped::new(t, &reason)),
            metrics: Some(m),
            telemetry: Some(telemetry),
            error: None,
            recording: Some(&rec),
        },
    )
    .await?;
    // The permit bounds the runs that hold a whole recording, while computed and
    // while stored: the worker count, not the queue, sets the memory.
    drop(permit);
    // The recording is stored: only its 100 Hz frames stay for the replay (40
    // bytes a frame, against about 60 a sample at 2 kHz: 0.24 MB for a 60 s run
    // instead of 7.4 MB).
    let replay: Vec<[f64; 5]> = frames::indices(&rec)
        .map(|i| {
            let r = rec.r.as_ref().map_or(0.0, |r| r[i]);
            [rec.t[i], rec.x[i], rec.theta[i], rec.u[i], r]
        })
        .collect();
    drop(rec);
    // Replay at 100 Hz in real time for the viewers, from the run's start.
    let start = tokio::time::Instant::now();
    for [t, x, theta, u, r] in replay {
        tokio::time::sleep_until(start + Duration::from_secs_f64(t)).await;
        live.publish(Frame::new(t, x, theta, u, r));
    }
    lab.live.close(id);
    Ok(())
}

/// After a restart: queued virtual jobs run again, oldest first.
pub async fn resume_virtual(lab: &Lab) -> ApiResult<()> {
    for id in store::virtual_queued(&lab.db).await? {
        spawn_virtual(lab.clone(), id);
    }
    Ok(())
}
