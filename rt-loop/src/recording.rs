//! Recordings in the interchange format of recording-format.md: `NAME.csv` (one row
//! per control sample: t, x, theta, u and optional columns) plus the `NAME.json`
//! sidecar that says what experiment it was.

use crate::configuration::Configuration;
use crate::params::RigParams;
use crate::reference::{Input, Reference};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Kind of experiment a recording holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExperimentKind {
    ClosedLoop,
    OpenLoop,
    FreeDecay,
}

/// The controller a closed-loop recording ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ControllerSpec {
    /// `u = -K [x, xd, theta or phi, thd, w]`.
    StateFeedback {
        #[serde(rename = "K")]
        k: [f64; 5],
    },
    /// Energy-shaping swing-up, then the upright state feedback `K`.
    SwingUp {
        #[serde(rename = "K")]
        k: [f64; 5],
        #[serde(default)]
        params: crate::design::swingup::SwingUpParams,
    },
}

/// The sidecar `NAME.json`. Keys it does not model are kept in `extra`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    pub experiment: ExperimentKind,
    pub configuration: Configuration,
    #[serde(default = "default_rate")]
    pub sample_rate_hz: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Reference>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<Input>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<serde_json::Map<String, serde_json::Value>>,
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

fn default_rate() -> f64 {
    2000.0
}

impl Sidecar {
    /// The declared model: `base` with this sidecar's `model` overrides, and the rod
    /// removed for a cart-only recording.
    pub fn declared_params(&self, base: &RigParams) -> Result<RigParams, RecordingError> {
        let mut p = base.clone();
        p.sample_rate_hz = self.sample_rate_hz;
        if let Some(m) = &self.model {
            p.apply_overrides(m)
                .map_err(|e| RecordingError::sidecar(format!("{e}")))?;
        }
        if self.configuration == Configuration::CartOnly {
            p = p.without_rod();
        }
        Ok(p)
    }
}

/// A problem reading or writing a recording: where, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordingError {
    #[error("{file}: line {line}: {reason}")]
    Csv {
        file: String,
        line: usize,
        reason: String,
    },
    #[error("sidecar: {0}")]
    Sidecar(String),
    #[error("{0}")]
    Io(String),
}

impl RecordingError {
    fn sidecar(msg: impl Into<String>) -> Self {
        Self::Sidecar(msg.into())
    }
}

/// A recording: the sidecar plus the sampled columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub meta: Sidecar,
    /// Time since the start (s).
    pub t: Vec<f64>,
    /// Measured cart position (m).
    pub x: Vec<f64>,
    /// Measured rod angle (rad), 0 hanging down.
    pub theta: Vec<f64>,
    /// Force commanded (N), after saturation and DAC rounding.
    pub u: Vec<f64>,
    /// Reference cart position (m).
    pub r: Option<Vec<f64>>,
    /// Estimated cart velocity (m/s).
    pub xd: Option<Vec<f64>>,
    /// Estimated rod angular velocity (rad/s).
    pub thd: Option<Vec<f64>>,
    /// Other columns, kept as they were.
    pub extra: Vec<(String, Vec<f64>)>,
}

/// The sidecar path that goes with a CSV path (`NAME.csv` or `NAME.csv.gz` ->
/// `NAME.json`).
pub fn sidecar_path(csv: &Path) -> PathBuf {
    if is_gzip(csv) {
        csv.with_extension("").with_extension("json")
    } else {
        csv.with_extension("json")
    }
}

/// The CSV path that goes with a sidecar path: `NAME.csv`, or `NAME.csv.gz` when
/// only that exists.
pub fn csv_path(json: &Path) -> PathBuf {
    let plain = json.with_extension("csv");
    let gz = json.with_extension("csv.gz");
    if !plain.exists() && gz.exists() {
        gz
    } else {
        plain
    }
}

/// Whether a path names a gzip-compressed CSV (`.gz`).
fn is_gzip(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

impl Recording {
    /// An empty recording with room for `n` samples.
    pub fn with_capacity(meta: Sidecar, n: usize, with_velocities: bool) -> Self {
        Self {
            meta,
            t: Vec::with_capacity(n),
            x: Vec::with_capacity(n),
            theta: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            r: Some(Vec::with_capacity(n)),
            xd: with_velocities.then(|| Vec::with_capacity(n)),
            thd: with_velocities.then(|| Vec::with_capacity(n)),
            extra: Vec::new(),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The first `n` rows (all of them if there are fewer), every column cut alike.
    pub fn head(&self, n: usize) -> Recording {
        let cut = |v: &Vec<f64>| v[..n.min(v.len())].to_vec();
        Recording {
            meta: self.meta.clone(),
            t: cut(&self.t),
            x: cut(&self.x),
            theta: cut(&self.theta),
            u: cut(&self.u),
            r: self.r.as_ref().map(cut),
            xd: self.xd.as_ref().map(cut),
            thd: self.thd.as_ref().map(cut),
            extra: self
                .extra
                .iter()
                .map(|(k, v)| (k.clone(), cut(v)))
                .collect(),
        }
    }

    /// Duration (s): last sample time minus first.
    pub fn duration(&self) -> f64 {
        match (self.t.first(), self.t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// Read `NAME.csv` (or gzip-compressed `NAME.csv.gz`) and the `NAME.json` beside
    /// it (either path may be given).
    pub fn read(path: &Path) -> Result<Self, RecordingError> {
        let (csv, json) = if path.extension().is_some_and(|e| e == "json") {
            (csv_path(path), path.to_path_buf())
        } else {
            (path.to_path_buf(), sidecar_path(path))
        };
        let side = std::fs::read_to_string(&json)
            .map_err(|e| RecordingError::Io(format!("{}: {e}", json.display())))?;
        let file = std::fs::File::open(&csv)
            .map_err(|e| RecordingError::Io(format!("{}: {e}", csv.display())))?;
        let name = csv.display().to_string();
        let file = std::io::BufReader::new(file);
        if is_gzip(&csv) {
            // A corrupt stream surfaces as a read error of the CSV, naming the file.
            Self::from_reader(&side, flate2::bufread::MultiGzDecoder::new(file), &name)
        } else {
            Self::from_reader(&side, file, &name)
        }
    }

    /// Parse a sidecar text and a CSV stream; `name` labels errors.
    pub fn from_reader(
        sidecar_json: &str,
        csv: impl std::io::Read,
        name: &str,
    ) -> Result<Self, RecordingError> {
        let meta: Sidecar = serde_json::from_str(sidecar_json)
            .map_err(|e| RecordingError::sidecar(e.to_string()))?;
        if !(meta.sample_rate_hz.is_finite() && meta.sample_rate_hz > 0.0) {
            return Err(RecordingError::sidecar("sample_rate_hz must be positive"));
        }
        // Refuse unknown model overrides now, naming them.
        meta.declared_params(&RigParams::default())?;
        Self::parse_csv(meta, csv, name)
    }

    fn parse_csv(
        meta: Sidecar,
        csv: impl std::io::Read,
        name: &str,
    ) -> Result<Self, RecordingError> {
        let err = |line: usize, reason: String| RecordingError::Csv {
            file: name.to_string(),
            line,
            reason,
        };
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .flexible(false)
            .from_reader(csv);
        let headers = rdr
            .headers()
            .map_err(|e| err(1, format!("cannot read the header: {e}")))?
            .clone();
        let col = |n: &str| headers.iter().position(|h| h == n);
        let need = |n: &str| col(n).ok_or_else(|| err(1, format!("missing required column `{n}`")));
        // A cart-only axis may have no angle sensor at all: its angle reads 0.
        let ith = match (col("theta"), meta.configuration) {
            (None, Configuration::CartOnly) => None,
            (None, _) => {
                return Err(err(
                    1,
                    "missing required column `theta` (only a cart_only recording, with the \
                     rod removed, may leave it out)"
                        .into(),
                ))
            }
            (Some(i), _) => Some(i),
        };
        let (it, ix, iu) = (need("t")?, need("x")?, need("u")?);
        let (ir, ixd, ithd) = (col("r"), col("xd"), col("thd"));
        let known = ["t", "x", "theta", "u", "r", "xd", "thd"];
        let extra_idx: Vec<usize> = (0..headers.len())
            .filter(|&i| !known.contains(&&headers[i]))
            .collect();
        let mut rec = Recording::with_capacity(meta, 1024, ixd.is_some() && ithd.is_some());
        if ir.is_none() {
            rec.r = None;
        }
        rec.extra = extra_idx
            .iter()
            .map(|&i| (headers[i].to_string(), Vec::new()))
            .collect();
        let mut row = csv::StringRecord::new();
        let mut line = 1;
        loop {
            line += 1;
            match rdr.read_record(&mut row) {
                Ok(false) => break,
                Ok(true) => {}
                Err(e) => return Err(err(line, format!("malformed row: {e}"))),
            }
            let cell = |i: usize| -> Result<f64, RecordingError> {
                let s = &row[i];
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        err(
                            line,
                            format!("column `{}`: `{s}` is not a finite number", &headers[i]),
                        )
                    })
            };
            let t = cell(it)?;
            if let Some(&prev) = rec.t.last() {
                if t <= prev {
                    return Err(err(
                        line,
                        format!("time is not increasing: t = {t} after t = {prev}"),
                    ));
                }
            }
            rec.t.push(t);
            rec.x.push(cell(ix)?);
            rec.theta.push(match ith {
                Some(i) => cell(i)?,
                None => 0.0,
            });
            rec.u.push(cell(iu)?);
            if let (Some(i), Some(v)) = (ir, rec.r.as_mut()) {
                v.push(cell(i)?);
            }
            if let (Some(i), Some(v)) = (ixd, rec.xd.as_mut()) {
                v.push(cell(i)?);
            }
            if let (Some(i), Some(v)) = (ithd, rec.thd.as_mut()) {
                v.push(cell(i)?);
            }
            for (k, &i) in extra_idx.iter().enumerate() {
                let v = cell(i)?;
                rec.extra[k].1.push(v);
            }
        }
        if rec.t.is_empty() {
            return Err(err(line, "the recording has no samples".into()));
        }
        Ok(rec)
    }

    /// Write the CSV to `csv` and the sidecar beside it.
    pub fn write(&self, csv: &Path) -> Result<(), RecordingError> {
        let io = |e: std::io::Error| RecordingError::Io(format!("{}: {e}", csv.display()));
        let f = std::fs::File::create(csv).map_err(io)?;
        let mut w = std::io::BufWriter::new(f);
        self.write_csv(&mut w).map_err(io)?;
        let side = sidecar_path(csv);
        std::fs::write(&side, self.sidecar_json())
            .map_err(|e| RecordingError::Io(format!("{}: {e}", side.display())))
    }

    /// The sidecar as pretty JSON.
    pub fn sidecar_json(&self) -> String {
        serde_json::to_string_pretty(&self.meta).unwrap_or_else(|_| "{}".into())
    }

    /// The CSV as text.
    pub fn csv_string(&self) -> String {
        let mut v = Vec::with_capacity(self.len() * 48);
        // Writing to a Vec cannot fail.
        let _ = self.write_csv(&mut v);
        String::from_utf8(v).unwrap_or_default()
    }

    /// Write the CSV rows (fixed decimals: 0.1 um, 0.1 urad, 10 uN).
    pub fn write_csv(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        let mut header = String::from("t,x,theta,u");
        if self.r.is_some() {
            header.push_str(",r");
        }
        if self.xd.is_some() {
            header.push_str(",xd");
        }
        if self.thd.is_some() {
            header.push_str(",thd");
        }
        for (n, _) in &self.extra {
            header.push(',');
            header.push_str(n);
        }
        writeln!(w, "{header}")?;
        for i in 0..self.len() {
            write!(
                w,
                "{:.6},{:.7},{:.7},{:.5}",
                self.t[i], self.x[i], self.theta[i], self.u[i]
            )?;
            if let Some(r) = &self.r {
                write!(w, ",{:.6}", r[i])?;
            }
            if let Some(v) = &self.xd {
                write!(w, ",{:.5}", v[i])?;
            }
            if let Some(v) = &self.thd {
                write!(w, ",{:.5}", v[i])?;
            }
            for (_, v) in &self.extra {
                write!(w, ",{}", v.get(i).copied().unwrap_or(f64::NAN))?;
            }
            writeln!(w)?;
        }
        Ok(())
    }

    /// Initial state: the first sample's x and theta, at rest (recording-format.md).
    pub fn initial(&self) -> (f64, f64) {
        (
            self.x.first().copied().unwrap_or(0.0),
            self.theta.first().copied().unwrap_or(0.0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIDE: &str = r#"{"experiment": "free_decay", "configuration": "gantry",
        "input": {"kind": "zero"}, "sample_rate_hz": 2000, "columns": {"t": "s"}}"#;

    #[test]
    fn reads_and_keeps_unknown_keys_and_columns() {
        let csv = "t,x,theta,u,r,extra\n0,0,0.1,0,0,7\n0.0005,0,0.1,0,0,8\n";
        let rec = Recording::from_reader(SIDE, csv.as_bytes(), "a.csv").unwrap();
        assert_eq!(rec.len(), 2);
        assert_eq!(rec.extra[0].0, "extra");
        assert!(rec.meta.extra.contains_key("columns"));
        let again =
            Recording::from_reader(&rec.sidecar_json(), rec.csv_string().as_bytes(), "b").unwrap();
        assert_eq!(again.theta, rec.theta);
        assert_eq!(again.extra, rec.extra);
    }

    #[test]
    fn reads_gzip_csv_with_its_sidecar_beside_it() {
        use std::io::Write;
        let dir = std::env::temp_dir().join(format!("rec-gz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("run.csv.gz");
        let mut gz = flate2::write::GzEncoder::new(
            std::fs::File::create(&csv).unwrap(),
            flate2::Compression::default(),
        );
        gz.write_all(b"t,x,theta,u\n0,0.001,0.1,0\n0.0005,0.002,0.1,0.5\n")
            .unwrap();
        gz.finish().unwrap();
        assert_eq!(sidecar_path(&csv), dir.join("run.json"));
        std::fs::write(dir.join("run.json"), SIDE).unwrap();
        // Either path finds the other.
        for p in [csv.clone(), dir.join("run.json")] {
            let rec = Recording::read(&p).unwrap();
            assert_eq!(rec.x, [0.001, 0.002]);
            assert_eq!(rec.u, [0.0, 0.5]);
        }
        // A file that is not gzip says which file and that it cannot be read.
        std::fs::write(&csv, "t,x,theta,u\n0,0,0,0\n").unwrap();
        let e = Recording::read(&csv).unwrap_err().to_string();
        assert!(e.contains("run.csv.gz"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_cart_only_axis_may_have_no_angle_column() {
        let side = r#"{"experiment": "open_loop", "configuration": "cart_only",
            "sample_rate_hz": 1000}"#;
        let rec =
            Recording::from_reader(side, "t,x,u\n0,0,0\n0.001,0,1\n".as_bytes(), "a").unwrap();
        assert_eq!(rec.theta, [0.0, 0.0]);
    }

    #[test]
    fn errors_say_where_and_why() {
        let e = Recording::from_reader(SIDE, "t,x,u\n0,0,0\n".as_bytes(), "a.csv").unwrap_err();
        assert!(
            e.to_string().contains("line 1") && e.to_string().contains("theta"),
            "{e}"
        );
        let e = Recording::from_reader(
            SIDE,
            "t,x,theta,u\n0,0,0,0\n0.1,0,zz,0\n".as_bytes(),
            "a.csv",
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("line 3") && e.to_string().contains("zz"),
            "{e}"
        );
        let e = Recording::from_reader(SIDE, "t,x,theta,u\n0.1,0,0,0\n0.1,0,0,0\n".as_bytes(), "a")
            .unwrap_err();
        assert!(
            e.to_string().contains("line 3") && e.to_string().contains("increasing"),
            "{e}"
        );
        let side =
            r#"{"experiment": "free_decay", "configuration": "gantry", "model": {"warp": 1}}"#;
        let e = Recording::from_reader(side, "t,x,theta,u\n0,0,0,0\n".as_bytes(), "a").unwrap_err();
        assert!(e.to_string().contains("model.warp"), "{e}");
    }
}
