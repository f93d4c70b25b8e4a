//! The agent's run thread: owns the rig's real-time loop (the rt-loop's 2 kHz thread
//! with its supervisor, as a local rig in the server), starts the runs the link
//! hands it, feeds the loop's watchdog, writes each sample to disk and passes it to
//! the link. It does not depend on the link: a run goes to its end (or its
//! supervisor's stop) whether or not the server is reachable.

use super::store::{RunFile, Store};
use crate::lab::rigs::agent_protocol::RunEnd;
use crate::lab::rigs::driver::{DriverEvent, RigDriver, Sample};
use crate::lab::rigs::rt_rig::RtRig;
use rt_loop::rt::SupervisorConfig;
use rt_loop::sim::Experiment;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc::UnboundedSender;

/// How often the thread polls the loop (as the server's rig worker does).
const POLL: Duration = Duration::from_millis(10);
/// A loop that delivers nothing for this long during a run has failed.
const SILENCE_LIMIT: Duration = Duration::from_secs(2);

/// From the link to the thread.
pub enum Command {
    Start {
        run: u64,
        exp: Box<Experiment>,
        supervisor: SupervisorConfig,
    },
    Abort {
        run: u64,
    },
}

/// From the thread to the link.
#[derive(Debug)]
pub enum Event {
    Started { run: u64 },
    Refused { run: u64, reason: String },
    Samples { run: u64, samples: Vec<Sample> },
    Finished { run: u64, end: RunEnd },
}

/// Start the thread; it ends when the command channel closes.
pub fn spawn(
    rig: RtRig,
    store: Store,
    commands: mpsc::Receiver<Command>,
    events: UnboundedSender<Event>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("agent-runner".into())
        .spawn(move || serve(rig, store, commands, events))
}

fn serve(
    mut rig: RtRig,
    store: Store,
    commands: mpsc::Receiver<Command>,
    events: UnboundedSender<Event>,
) {
    loop {
        let cmd = match commands.recv_timeout(Duration::from_millis(200)) {
            Ok(c) => c,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        };
        let Command::Start {
            run,
            exp,
            supervisor,
        } = cmd
        else {
            continue; // an abort for a run that is over
        };
        let file = match store.begin(run) {
            Ok(f) => f,
            Err(e) => {
                let reason = format!("the agent cannot keep the recording: {e:#}");
                let _ = events.send(Event::Refused { run, reason });
                continue;
            }
        };
        if let Err(e) = rig.start_with(&exp, supervisor) {
            store.remove(run);
            let reason = format!("the rig refused the run: {e}");
            let _ = events.send(Event::Refused { run, reason });
            continue;
        }
        let _ = events.send(Event::Started { run });
        let end = drive(&mut rig, run, file, &store, &commands, &events);
        let _ = events.send(Event::Finished { run, end });
    }
}

/// Poll the loop until the run ends; its end (also on disk).
fn drive(
    rig: &mut RtRig,
    run: u64,
    mut file: RunFile,
    store: &Store,
    commands: &mpsc::Receiver<Command>,
    events: &UnboundedSender<Event>,
) -> RunEnd {
    let mut buf: Vec<Sample> = Vec::with_capacity(1024);
    let mut count = 0u64;
    let mut disk_error: Option<String> = None;
    let mut last_progress = Instant::now();
    let mut take = |buf: &mut Vec<Sample>, count: &mut u64| {
        if buf.is_empty() {
            return;
        }
        if let Err(e) = file.append(buf) {
            disk_error.get_or_insert_with(|| format!("writing the recording: {e}"));
        }
        *count += buf.len() as u64;
        let _ = events.send(Event::Samples {
            run,
            samples: std::mem::take(buf),
        });
    };
    let (stopped, aborted, fault, telemetry) = loop {
        std::thread::sleep(POLL);
        rig.feed_watchdog();
        rig.drain_samples(&mut buf);
        if !buf.is_empty() {
            last_progress = Instant::now();
        }
        take(&mut buf, &mut count);
        while let Ok(c) = commands.try_recv() {
            match c {
                Command::Abort { run: r } if r == run => rig.abort(),
                Command::Abort { .. } => {}
                Command::Start { run: other, .. } => {
                    let _ = events.send(Event::Refused {
                        run: other,
                        reason: "a run is in progress on this rig".into(),
                    });
                }
            }
        }
        match rig.poll_event() {
            Some(DriverEvent::Finished {
                stopped,
                aborted,
                telemetry,
            }) => {
                rig.drain_samples(&mut buf);
                take(&mut buf, &mut count);
                break (stopped, aborted, None, telemetry);
            }
            Some(DriverEvent::Fault(e)) => {
                break (
                    None,
                    false,
                    Some(format!("the rig's loop failed: {e}")),
                    serde_json::Value::Null,
                )
            }
            None => {}
        }
        if last_progress.elapsed() > SILENCE_LIMIT {
            rig.abort();
            break (
                None,
                false,
                Some(format!(
                    "the rig's loop stopped reporting for {} s",
                    SILENCE_LIMIT.as_secs()
                )),
                serde_json::Value::Null,
            );
        }
    };
    let end = RunEnd {
        samples: count,
        stopped,
        aborted,
        fault,
        telemetry,
    };
    let end = match disk_error {
        Some(e) => {
            tracing::error!("run {run}: {e}; the recording is only in memory");
            end
        }
        None => end,
    };
    if let Err(e) = store.finish(run, file, &end) {
        tracing::error!("run {run}: keeping its end on disk: {e:#}");
    }
    end
}
