//! Locate: the nominal replay's residuals turned into time windows per signal,
//! scored against the noise floor, each with the regime it falls in (after
//! reversals, near zero velocity, at high acceleration, in saturation, at one place
//! on the track, at large angles...), and what the residual correlates with.

use super::data::{centred_slope, Data, Signal};
use super::replay::Prediction;
use serde::{Deserialize, Serialize};

/// A located mismatch window, as in the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Window {
    pub t_start: f64,
    pub t_end: f64,
    pub signal: String,
    /// RMS of the residual over the window, in noise-floor units.
    pub score: f64,
    pub note: String,
}

/// Threshold (noise-floor units) of the moving RMS that opens a window.
pub const WINDOW_THRESHOLD: f64 = 3.0;

/// Residual in noise-floor units, sample by sample (0 where the sample was filled
/// in: no evidence).
pub fn normalised_residual(data: &Data, p: &Prediction, s: Signal, floor: f64) -> Vec<f64> {
    let rec = &data.signal(s)[p.start..p.start + p.x.len()];
    rec.iter()
        .zip(p.signal(s))
        .enumerate()
        .map(|(i, (r, q))| {
            let v = (q - r) / floor;
            if data.is_filled(p.start + i) {
                0.0
            } else if v.is_finite() {
                v
            } else {
                1e6
            }
        })
        .collect()
}

/// Centred moving RMS over `half` samples each side (prefix sums: O(n)).
fn moving_rms(e: &[f64], half: usize) -> Vec<f64> {
    let n = e.len();
    let mut cum = vec![0.0; n + 1];
    for i in 0..n {
        cum[i + 1] = cum[i] + e[i] * e[i];
    }
    (0..n)
        .map(|k| {
            let a = k.saturating_sub(half);
            let b = (k + half + 1).min(n);
            ((cum[b] - cum[a]) / (b - a) as f64).sqrt()
        })
        .collect()
}

/// Sample features that describe a regime, each a yes/no per sample.
struct Regimes {
    names: Vec<String>,
    flags: Vec<Vec<bool>>,
}

fn regimes(data: &Data) -> Regimes {
    let n = data.len();
    let dt = data.dt;
    let xdd = centred_slope(&data.xd, dt, ((0.01 / dt) as usize).max(2));
    let vmax = data.xd.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-6);
    let amax = xdd.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-6);
    let lim = data.params.force_limit_n;
    let eq = data.configuration.theta_equilibrium();
    // A reversal: the cart's velocity changes sign between clear motions.
    let thr_v = (0.05 * vmax).max(0.005);
    let mut after_rev = vec![false; n];
    let mut last_sign = 0.0;
    let mut last_rev: Option<usize> = None;
    let hold = (0.3 / dt) as usize;
    for (k, (&v, flag)) in data.xd.iter().zip(after_rev.iter_mut()).enumerate() {
        if v.abs() > thr_v {
            let s = v.signum();
            if last_sign != 0.0 && s != last_sign {
                last_rev = Some(k);
            }
            last_sign = s;
        }
        if let Some(r) = last_rev {
            *flag = k - r <= hold;
        }
    }
    // A reference step: within 0.5 s after r jumps.
    let mut after_step = vec![false; n];
    let mut last_step: Option<usize> = None;
    for (k, flag) in after_step.iter_mut().enumerate().skip(1) {
        if (data.r[k] - data.r[k - 1]).abs() > 1e-4 {
            last_step = Some(k);
        }
        if let Some(s) = last_step {
            *flag = (k - s) as f64 * dt <= 0.5;
        }
    }
    let mut names = vec![
        "after reversals of the cart".to_string(),
        "near zero cart velocity".to_string(),
        "at high cart acceleration".to_string(),
        "at high cart speed".to_string(),
        "with the force in saturation".to_string(),
        "just after steps of the reference".to_string(),
    ];
    let mut flags = vec![
        after_rev,
        data.xd.iter().map(|v| v.abs() < thr_v).collect(),
        xdd.iter().map(|a| a.abs() > 0.4 * amax).collect(),
        data.xd.iter().map(|v| v.abs() > 0.5 * vmax).collect(),
        data.u.iter().map(|u| u.abs() >= 0.98 * lim).collect(),
        after_step,
    ];
    if data.has_angle {
        let dev: Vec<f64> = data
            .theta
            .iter()
            .map(|t| rt_loop::controller::wrap_pi(t - eq).abs())
            .collect();
        let dmax = dev.iter().fold(0.0f64, |a, &v| a.max(v)).max(1e-6);
        let wmax = data
            .thd
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()))
            .max(1e-6);
        names.push("at large angles".into());
        flags.push(dev.iter().map(|d| *d > 0.5 * dmax && *d > 0.1).collect());
        names.push("at high angular speed of the rod".into());
        flags.push(data.thd.iter().map(|w| w.abs() > 0.5 * wmax).collect());
        names.push("with the rod nearly still".into());
        flags.push(data.thd.iter().map(|w| w.abs() < 0.05 * wmax).collect());
    }
    Regimes { names, flags }
}

/// What sets the samples `a..b` apart from the whole recording.
fn describe(data: &Data, reg: &Regimes, a: usize, b: usize) -> String {
    let n = data.len() as f64;
    let mut hits: Vec<(f64, &str)> = Vec::new();
    for (name, f) in reg.names.iter().zip(&reg.flags) {
        let inside = f[a..b].iter().filter(|&&v| v).count() as f64 / (b - a).max(1) as f64;
        let all = f.iter().filter(|&&v| v).count() as f64 / n;
        if inside > 0.4 && inside > 1.3 * all {
            hits.push((inside / all.max(1e-3), name));
        }
    }
    hits.sort_by(|p, q| q.0.total_cmp(&p.0));
    let mut parts: Vec<String> = hits.iter().take(2).map(|h| h.1.to_string()).collect();
    // One place on the track: the cart stays within a fifth of its travel.
    let (lo, hi) = data.x[a..b]
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    let (glo, ghi) = data
        .x
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    if ghi - glo > 0.01 && hi - lo < 0.2 * (ghi - glo) {
        parts.push(format!("with the cart near x = {:.3} m", 0.5 * (lo + hi)));
    }
    if parts.is_empty() {
        "throughout the motion, in no particular regime".into()
    } else {
        parts.join(", ")
    }
}

/// Windows of each signal where the nominal replay misses by more than the floor.
pub fn windows(
    data: &Data,
    nominal: &Prediction,
    floors: &[(Signal, f64)],
    max_per_signal: usize,
) -> Vec<Window> {
    let dt = data.dt;
    let reg = regimes(data);
    let half = ((0.05 / dt) as usize).max(1);
    let gap = (0.25 / dt) as usize;
    let min_len = (0.05 / dt) as usize;
    let mut out = Vec::new();
    for &(s, floor) in floors {
        let e = normalised_residual(data, nominal, s, floor);
        let m = moving_rms(&e, half);
        let mut spans: Vec<(usize, usize)> = Vec::new();
        let mut k = 0;
        while k < m.len() {
            if m[k] > WINDOW_THRESHOLD {
                let a = k;
                while k < m.len() && m[k] > WINDOW_THRESHOLD {
                    k += 1;
                }
                match spans.last_mut() {
                    Some(last) if a - last.1 <= gap => last.1 = k,
                    _ => spans.push((a, k)),
                }
            }
            k += 1;
        }
        let mut scored: Vec<(usize, usize, f64)> = spans
            .into_iter()
            .filter(|(a, b)| b - a >= min_len)
            .map(|(a, b)| {
                let ss: f64 = e[a..b].iter().map(|v| v * v).sum();
                (a, b, (ss / (b - a) as f64).sqrt())
            })
            .collect();
        scored.sort_by(|p, q| q.2.total_cmp(&p.2));
        scored.truncate(max_per_signal);
        scored.sort_by_key(|w| w.0);
        for (a, b, score) in scored {
            let (ia, ib) = (a + nominal.start, b + nominal.start);
            out.push(Window {
                t_start: round3(ia as f64 * dt),
                t_end: round3(ib as f64 * dt),
                signal: s.name().into(),
                score: (score * 10.0).round() / 10.0,
                note: describe(data, &reg, ia, ib.min(data.len())),
            });
        }
    }
    out
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// What the residual of a signal correlates with (for an unexplained mismatch):
/// the two recorded quantities with the largest |Pearson correlation|.
pub fn correlates(data: &Data, nominal: &Prediction, s: Signal) -> Vec<(String, f64)> {
    let a = nominal.start;
    let b = a + nominal.x.len();
    let e: Vec<f64> = data.signal(s)[a..b]
        .iter()
        .zip(nominal.signal(s))
        .map(|(r, q)| r - q)
        .collect();
    let dt = data.dt;
    let xdd = centred_slope(&data.xd, dt, ((0.01 / dt) as usize).max(2));
    let eq = data.configuration.theta_equilibrium();
    let sign: Vec<f64> = data.xd.iter().map(|v| (v / 0.01).tanh()).collect();
    let mut cands: Vec<(String, Vec<f64>)> = vec![
        ("the commanded force u".into(), data.u[a..b].to_vec()),
        ("the cart position x".into(), data.x[a..b].to_vec()),
        ("the cart velocity".into(), data.xd[a..b].to_vec()),
        (
            "the direction of motion sgn(xd)".into(),
            sign[a..b].to_vec(),
        ),
        ("the cart acceleration".into(), xdd[a..b].to_vec()),
    ];
    if data.has_angle {
        cands.push((
            "the rod angle".into(),
            data.theta[a..b].iter().map(|t| t - eq).collect(),
        ));
        cands.push(("the rod's angular velocity".into(), data.thd[a..b].to_vec()));
    }
    let mut out: Vec<(String, f64)> = cands
        .into_iter()
        .map(|(name, v)| (name, pearson(&e, &v)))
        .filter(|(_, c)| c.is_finite())
        .collect();
    out.sort_by(|p, q| q.1.abs().total_cmp(&p.1.abs()));
    out.truncate(2);
    out
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len()) as f64;
    if n < 2.0 {
        return f64::NAN;
    }
    let ma = a.iter().sum::<f64>() / n;
    let mb = b.iter().sum::<f64>() / n;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    sab / (saa * sbb).sqrt()
}
