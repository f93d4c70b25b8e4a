//! The agent's recordings on disk, kept until the server acknowledges them: per
//! run, `run-RUN.samples` (the samples as they come, 56 bytes each, the wire's
//! layout) and, once the run is over, `run-RUN.end.json` (how it ended). A run
//! without its end file was cut by the agent's own stop (a crash, `kill -9`).

use crate::lab::rigs::agent_protocol::{decode_sample, encode_sample, RunEnd, SAMPLE_BYTES};
use crate::lab::rigs::driver::Sample;
use anyhow::Context;
use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// A run read back at start-up.
pub struct Held {
    pub run: u64,
    pub samples: Vec<Sample>,
    pub end: RunEnd,
}

#[derive(Clone)]
pub struct Store {
    dir: PathBuf,
}

impl Store {
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
        })
    }

    fn samples_path(&self, run: u64) -> PathBuf {
        self.dir.join(format!("run-{run}.samples"))
    }

    fn end_path(&self, run: u64) -> PathBuf {
        self.dir.join(format!("run-{run}.end.json"))
    }

    /// A new run's sample file.
    pub fn begin(&self, run: u64) -> anyhow::Result<RunFile> {
        let path = self.samples_path(run);
        let f = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(&path)
            .with_context(|| format!("creating {}", path.display()))?;
        Ok(RunFile {
            w: BufWriter::with_capacity(64 * 1024, f),
        })
    }

    /// The run is over: its end, written whole (a temporary file renamed).
    pub fn finish(&self, run: u64, file: RunFile, end: &RunEnd) -> anyhow::Result<()> {
        let f = file.w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        let tmp = self.dir.join(format!("run-{run}.end.tmp"));
        fs::write(&tmp, serde_json::to_vec(end)?)?;
        File::open(&tmp)?.sync_all()?;
        fs::rename(&tmp, self.end_path(run))?;
        Ok(())
    }

    /// The server has the run (or gave it up): forget it.
    pub fn remove(&self, run: u64) {
        let _ = fs::remove_file(self.samples_path(run));
        let _ = fs::remove_file(self.end_path(run));
    }

    /// Every run still held, oldest file name first. A run cut by the agent's stop
    /// ends with a fault at its last whole sample.
    pub fn load(&self) -> anyhow::Result<Vec<Held>> {
        let mut out = Vec::new();
        let mut names: Vec<String> = fs::read_dir(&self.dir)?
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().into_string().ok())
            .collect();
        names.sort();
        for name in names {
            let Some(run) = name
                .strip_prefix("run-")
                .and_then(|n| n.strip_suffix(".samples"))
                .and_then(|n| n.parse::<u64>().ok())
            else {
                continue;
            };
            let mut bytes = Vec::new();
            File::open(self.samples_path(run))?.read_to_end(&mut bytes)?;
            let samples: Vec<Sample> = bytes
                .chunks_exact(SAMPLE_BYTES)
                .map(decode_sample)
                .collect();
            let end = match fs::read(self.end_path(run)) {
                Ok(b) => serde_json::from_slice::<RunEnd>(&b).ok(),
                Err(_) => None,
            };
            let end = end.unwrap_or_else(|| RunEnd {
                samples: samples.len() as u64,
                stopped: None,
                aborted: false,
                fault: Some(format!(
                    "the rig agent stopped during the run (its recording ends at t = {:.3} s)",
                    samples.last().map_or(0.0, |s| s.t)
                )),
                telemetry: serde_json::Value::Null,
            });
            out.push(Held { run, samples, end });
        }
        Ok(out)
    }
}

/// The open sample file of the run in progress.
pub struct RunFile {
    w: BufWriter<File>,
}

impl RunFile {
    /// Append samples (to the OS at once: a crash of the agent keeps them).
    pub fn append(&mut self, samples: &[Sample]) -> std::io::Result<()> {
        for s in samples {
            self.w.write_all(&encode_sample(s))?;
        }
        self.w.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_run_is_read_back_with_a_fault_and_a_finished_one_with_its_end() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let s = |t: f64| Sample {
            t,
            x: 0.1,
            ..Sample::default()
        };
        let mut cut = store.begin(1).unwrap();
        cut.append(&[s(0.0), s(0.0005)]).unwrap();
        drop(cut);
        let mut done = store.begin(2).unwrap();
        done.append(&[s(0.0)]).unwrap();
        let end = RunEnd {
            samples: 1,
            stopped: None,
            aborted: false,
            fault: None,
            telemetry: serde_json::json!({"overruns": 0}),
        };
        store.finish(2, done, &end).unwrap();
        let held = store.load().unwrap();
        assert_eq!(held.len(), 2);
        assert_eq!(held[0].run, 1);
        assert_eq!(held[0].samples.len(), 2);
        assert!(held[0].end.fault.as_deref().unwrap().contains("0.001 s"));
        assert_eq!(held[1].end, end);
        store.remove(1);
        store.remove(2);
        assert!(store.load().unwrap().is_empty());
    }
}
