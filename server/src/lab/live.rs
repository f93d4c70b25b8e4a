//! Live streams: the state of a running job at 100 Hz, published for the WebSocket
//! viewers (`http::live`). A run publishes each frame once into a `broadcast` channel; every viewer
//! has its own receiver, so a slow viewer only loses frames (it is told how many)
//! and never slows the loop or the other viewers.

use bytes::Bytes;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use tokio::sync::{broadcast, watch};

/// Frames a viewer may fall behind before it loses some (2.5 s at 100 Hz).
const CHANNEL_FRAMES: usize = 256;
/// Rate of the live stream (Hz).
pub const FRAME_RATE_HZ: f64 = 100.0;

/// One sample of the stream, as numbers: what a stream keeps for replays (48
/// bytes; its JSON text is made again when a late viewer asks for it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub x: f64,
    pub theta: f64,
    pub u: f64,
    pub r: f64,
    pub wall_ms: f64,
}

impl Sample {
    /// The frame's JSON text.
    pub fn json(&self) -> Bytes {
        let Sample {
            t,
            x,
            theta,
            u,
            r,
            wall_ms,
        } = *self;
        Bytes::from(format!(
            r#"{{"type":"frame","t":{t:.4},"x":{x:.7},"theta":{theta:.7},"u":{u:.5},"r":{r:.6},"wall_ms":{wall_ms:.3}}}"#
        ))
    }
}

/// One published frame: its sample and its JSON text (UTF-8, serialised once for
/// all viewers).
#[derive(Debug, Clone)]
pub struct Frame {
    pub t: f64,
    pub json: Bytes,
    pub sample: Sample,
}

impl Frame {
    /// A frame published now.
    pub fn new(t: f64, x: f64, theta: f64, u: f64, r: f64) -> Self {
        Self::at(t, x, theta, u, r, unix_ms())
    }

    /// A frame of a sample taken at `wall_ms` (Unix ms): what viewers measure their
    /// end-to-end latency from.
    pub fn at(t: f64, x: f64, theta: f64, u: f64, r: f64, wall_ms: f64) -> Self {
        Self::of(Sample {
            t,
            x,
            theta,
            u,
            r,
            wall_ms,
        })
    }

    pub fn of(sample: Sample) -> Self {
        Self {
            t: sample.t,
            json: sample.json(),
            sample,
        }
    }
}

/// Now, in Unix milliseconds.
pub fn unix_ms() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64() * 1e3)
        .unwrap_or(0.0)
}

/// The stream of one running job.
pub struct LiveJob {
    frames: broadcast::Sender<Frame>,
    /// Every frame so far, as numbers, for `?since=` replays and reconnects.
    history: Mutex<Vec<Sample>>,
    ended: watch::Sender<bool>,
}

impl LiveJob {
    fn new() -> Self {
        Self {
            frames: broadcast::channel(CHANNEL_FRAMES).0,
            history: Mutex::new(Vec::new()),
            ended: watch::channel(false).0,
        }
    }

    /// Publish a frame to every viewer (never blocks on them).
    pub fn publish(&self, f: Frame) {
        if let Ok(mut h) = self.history.lock() {
            h.push(f.sample);
        }
        let _ = self.frames.send(f);
    }

    /// The run is over and its end is committed: viewers send the final status.
    pub fn end(&self) {
        let _ = self.ended.send(true);
    }

    /// A viewer's receivers: the frames from now on, and the end flag.
    pub fn subscribe(&self) -> (broadcast::Receiver<Frame>, watch::Receiver<bool>) {
        (self.frames.subscribe(), self.ended.subscribe())
    }

    /// The frames published so far from run time `since` (s) on.
    pub fn history_since(&self, since: f64) -> Vec<Frame> {
        self.history
            .lock()
            .map(|h| {
                h.iter()
                    .filter(|f| f.t >= since - 1e-9)
                    .map(|s| Frame::of(*s))
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// The running jobs' streams, by job id.
#[derive(Clone, Default)]
pub struct LiveRegistry {
    jobs: Arc<Mutex<HashMap<i64, Arc<LiveJob>>>>,
}

impl LiveRegistry {
    /// Open the stream of a job that starts running.
    pub fn open(&self, id: i64) -> Arc<LiveJob> {
        let j = Arc::new(LiveJob::new());
        if let Ok(mut m) = self.jobs.lock() {
            m.insert(id, j.clone());
        }
        j
    }

    pub fn get(&self, id: i64) -> Option<Arc<LiveJob>> {
        self.jobs.lock().ok().and_then(|m| m.get(&id).cloned())
    }

    /// End a job's stream and forget it.
    pub fn close(&self, id: i64) {
        let j = self.jobs.lock().ok().and_then(|mut m| m.remove(&id));
        if let Some(j) = j {
            j.end();
        }
    }
}
