//! The mismatch report of recording-format.md, and its human-readable summary.

use super::locate::Window;
use super::resid::{describe, ResidualTest};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The report's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Explained,
    NoSignificantMismatch,
    Unexplained,
}

/// A look-alike of a diagnosed effect: as good on this recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alternative {
    pub effect: String,
    pub parameters: BTreeMap<String, f64>,
    pub improvement: f64,
}

/// One diagnosed effect, ranked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Finding {
    pub effect: String,
    pub parameters: BTreeMap<String, f64>,
    pub evidence: String,
    /// Fractional drop of the held-out error when this effect is added.
    pub improvement: f64,
    /// Effects this recording cannot tell apart from this one, ranked.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alternatives: Vec<Alternative>,
    /// The experiment that would separate this effect from its alternatives.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub separating_experiment: Option<String>,
}

/// RMS error of the model against the recording on held-out data (m, rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub before: BTreeMap<String, f64>,
    pub after: BTreeMap<String, f64>,
    pub held_out: bool,
    /// The prediction horizon (s) the errors are measured on, when the replay is
    /// multiple shooting with refined start states: of the horizons compared, the
    /// one where the correction lowers the training error most.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_s: Option<f64>,
}

/// The mismatch report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub verdict: Verdict,
    pub mismatch: Vec<Window>,
    pub diagnosis: Vec<Finding>,
    pub fit: Fit,
    /// The declared model's residuals tested for whiteness and for correlation
    /// with the input, per signal (`resid`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub residual_analysis: Vec<ResidualTest>,
    /// The ladder of prediction horizons: each horizon's measured noise floor and
    /// the declared model's held-out error on it, start states refined.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub horizons: Vec<HorizonFloor>,
    /// For a mismatch the vocabulary leaves unexplained: how much is left after
    /// the best correction, and where.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remaining: Option<Remaining>,
    /// For `no_significant_mismatch` reached because the best effect is no larger
    /// than the declared parameters within their tolerances can make it: that
    /// effect, and the held-out error with and without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub within_tolerances: Option<Tolerated>,
    /// What the recording showed of itself that its sidecar did not say or said
    /// otherwise, and what the diagnosis used instead (another encoder's grid, a
    /// travel, rows filled in, a run cut at an end stop), one sentence each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub input: Vec<String>,
}

/// An effect the declared parameters' tolerances can make, and what it took.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tolerated {
    pub effect: String,
    pub parameters: BTreeMap<String, f64>,
    /// Held-out error with it, in noise floors (signals combined).
    pub floors: f64,
    /// The declared model's, in the same units.
    pub nominal_floors: f64,
}

/// One horizon of the ladder, as reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HorizonFloor {
    /// Prediction horizon (s).
    pub horizon_s: f64,
    /// Noise floor per signal (m, rad): measurement, start states within their
    /// standard error, parameters within tolerance and integrator, in quadrature.
    pub floor: BTreeMap<String, f64>,
    /// The declared model's held-out RMS error per signal (m, rad).
    pub nominal: BTreeMap<String, f64>,
    /// What drives the segments: `controller` (the declared controller in the
    /// loop) or `recorded_command` (a closed loop's recorded command, open loop).
    #[serde(default = "controller")]
    pub drive: String,
}

fn controller() -> String {
    "controller".into()
}

/// What an unexplained mismatch leaves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Remaining {
    /// Held-out error of the best corrected model, in noise floors (signals
    /// combined; the nominal model's is `nominal_floors`).
    pub floors: f64,
    pub nominal_floors: f64,
    /// Share of the nominal's held-out error the best correction removed.
    pub removed: f64,
    /// Where the corrected model still misses.
    pub windows: Vec<Window>,
}

impl Report {
    /// A few lines a person reads first.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let errs = |m: &BTreeMap<String, f64>| {
            m.iter()
                .map(|(k, v)| match k.as_str() {
                    "x" => format!("x {:.3} mm", v * 1e3),
                    "theta" => format!("theta {:.2} mrad", v * 1e3),
                    _ => format!("{k} {v:.3e}"),
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        match self.verdict {
            Verdict::Explained => s.push_str("Verdict: explained.\n"),
            Verdict::NoSignificantMismatch => s.push_str(
                "Verdict: no significant mismatch: the declared model reproduces the recording \
                 to within its own noise and quantisation.\n",
            ),
            Verdict::Unexplained => s.push_str(
                "Verdict: unexplained: the recording departs from the declared model beyond its \
                 noise, and no effect of the vocabulary accounts for it (the findings below, if \
                 any, account for part of it).\n",
            ),
        }
        for (i, f) in self.diagnosis.iter().enumerate() {
            let params = fmt_params(&f.parameters);
            s.push_str(&format!(
                "{}. {} ({params}): held-out error down {:.0} %.\n   {}\n",
                i + 1,
                f.effect,
                100.0 * f.improvement,
                f.evidence
            ));
            for a in &f.alternatives {
                let p = fmt_params(&a.parameters);
                s.push_str(&format!(
                    "   indistinguishable here: {} ({p}), held-out error down {:.0} %\n",
                    a.effect,
                    100.0 * a.improvement
                ));
            }
            if let Some(e) = &f.separating_experiment {
                s.push_str(&format!("   to tell them apart: {e}\n"));
            }
        }
        if let Some(t) = &self.within_tolerances {
            s.push_str(&format!(
                "Within the declared parameters' tolerances: {} ({}) takes the held-out error \
                 from {:.1} to {:.1} noise floors, no more than the tolerances can.\n",
                t.effect,
                fmt_params(&t.parameters),
                t.nominal_floors,
                t.floors
            ));
        }
        if let Some(r) = &self.remaining {
            s.push_str(&format!(
                "Left unexplained: {:.1} noise floors on the held-out part (the declared model \
                 {:.1}; the best correction removed {:.0} % of the error).\n",
                r.floors,
                r.nominal_floors,
                100.0 * r.removed
            ));
            for w in &r.windows {
                s.push_str(&format!(
                    "  still missing {:>7.3}-{:<7.3} s  {:<5}  score {:>6.1}  {}\n",
                    w.t_start, w.t_end, w.signal, w.score, w.note
                ));
            }
        }
        s.push_str(&format!(
            "Held-out RMS error: before {}; after {}.\n",
            errs(&self.fit.before),
            errs(&self.fit.after)
        ));
        for t in &self.residual_analysis {
            s.push_str(&format!(
                "Residuals of the declared model, {}\n",
                describe(t)
            ));
        }
        if self.mismatch.is_empty() {
            s.push_str("No window of the nominal replay exceeds the noise floor.\n");
        } else {
            s.push_str("Mismatch windows of the nominal model:\n");
            for w in &self.mismatch {
                s.push_str(&format!(
                    "  {:>7.3}-{:<7.3} s  {:<5}  score {:>6.1}  {}\n",
                    w.t_start, w.t_end, w.signal, w.score, w.note
                ));
            }
        }
        s
    }
}

/// Four significant digits, for parameters of any scale.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    if (-3..5).contains(&mag) {
        let dec = (3 - mag).max(0) as usize;
        format!("{v:.dec$}")
    } else {
        format!("{v:.3e}")
    }
}

/// Round to four significant digits (the report's parameters).
pub fn round_sig(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let mag = v.abs().log10().floor();
    let f = 10f64.powf(3.0 - mag);
    (v * f).round() / f
}

/// `name = value, ...` for a summary line.
fn fmt_params<'a>(params: impl IntoIterator<Item = (&'a String, &'a f64)>) -> String {
    params
        .into_iter()
        .map(|(k, v)| format!("{k} = {}", fmt_num(*v)))
        .collect::<Vec<_>>()
        .join(", ")
}
