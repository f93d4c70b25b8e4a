//! Residual analysis as system identification does it (Ljung, *System
//! Identification*, 2nd ed., sec. 16.6; MATLAB's `resid`): the declared model's
//! residuals tested for whiteness (their autocorrelation over lags) and for
//! independence of the input (their cross-correlation with the commanded force
//! over negative and positive lags), each against the 99 % band `2.58 / sqrt(N)` of
//! a white residual. A cross-correlation peak outside the band at a positive lag
//! says the residual follows the input that many seconds later: the signature of a
//! transport delay or lag the model lacks.
//!
//! The replay's residual is an accumulated (simulation) error, not a one-step
//! prediction error; its increments over one grid step are the innovations the
//! tests apply to. The grid is coarser than the control period (a few ms) so that
//! the lags reach a quarter of a second with few products.

use super::data::{Data, Signal};
use super::replay::Prediction;
use serde::{Deserialize, Serialize};

/// Grid step (s) of the analysis.
pub const GRID_S: f64 = 0.005;
/// Largest lag (s) tested.
pub const MAX_LAG_S: f64 = 0.25;
/// The 99 % quantile of the standard normal: the band of a white residual.
pub const Z99: f64 = 2.58;

/// One signal's residual tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualTest {
    pub signal: String,
    /// Grid step (s) of the tested increments.
    pub grid_s: f64,
    /// The 99 % band of a white residual, `2.58 / sqrt(N)`.
    pub band: f64,
    /// Largest |autocorrelation| at lags 1..max (grid steps), and its lag (s).
    pub autocorrelation_peak: f64,
    pub autocorrelation_lag_s: f64,
    /// Whether the residual passes the whiteness test (every lag within the band).
    pub white: bool,
    /// Largest |cross-correlation| with the commanded force over lags -max..max and
    /// its lag (s): positive when the residual follows the input.
    pub input_correlation_peak: f64,
    pub input_correlation_lag_s: f64,
    /// Whether the residual is correlated with the input beyond the band.
    pub input_correlated: bool,
    /// Cross-correlation with the input at each lag (the figure's panel), from
    /// `-max` to `max` in grid steps.
    pub input_correlation: Vec<f64>,
}

fn normalised_xcorr(a: &[f64], b: &[f64], lag: i64) -> f64 {
    // r_ab(lag) = sum a[k] b[k - lag] / (N sa sb): b leads a by `lag`.
    let n = a.len() as i64;
    let mut s = 0.0;
    for k in 0..n {
        let j = k - lag;
        if (0..n).contains(&j) {
            s += a[k as usize] * b[j as usize];
        }
    }
    s / n as f64
}

fn standardise(v: &mut [f64]) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt();
    for x in v.iter_mut() {
        *x = if sd > 0.0 { (*x - m) / sd } else { 0.0 };
    }
}

/// The tests for every compared signal of `nominal` (a prediction over the whole
/// run or any part).
pub fn analyse(data: &Data, nominal: &Prediction) -> Vec<ResidualTest> {
    let step = ((GRID_S / data.dt).round() as usize).max(1);
    let grid = step as f64 * data.dt;
    let lags = ((MAX_LAG_S / grid).round() as i64).max(1);
    let a = nominal.start;
    let len = nominal.x.len();
    let idx: Vec<usize> = (0..len).step_by(step).collect();
    if idx.len() < 4 * lags as usize {
        return Vec::new();
    }
    // Input increments: the force's change over each grid step drives the
    // increments of an accumulated error.
    let mut du: Vec<f64> = idx
        .windows(2)
        .map(|w| data.u[a + w[1]] - data.u[a + w[0]])
        .collect();
    standardise(&mut du);
    data.signals()
        .into_iter()
        .map(|s| test_signal(data, nominal, s, &idx, &du, lags, grid))
        .collect()
}

fn test_signal(
    data: &Data,
    nominal: &Prediction,
    s: Signal,
    idx: &[usize],
    du: &[f64],
    lags: i64,
    grid: f64,
) -> ResidualTest {
    let rec = data.signal(s);
    let pred = nominal.signal(s);
    let a = nominal.start;
    let e: Vec<f64> = idx.iter().map(|&k| rec[a + k] - pred[k]).collect();
    let mut de: Vec<f64> = e.windows(2).map(|w| w[1] - w[0]).collect();
    standardise(&mut de);
    let n = de.len() as f64;
    let band = Z99 / n.sqrt();
    let (mut ap, mut al) = (0.0f64, 0);
    for lag in 1..=lags {
        let r = normalised_xcorr(&de, &de, lag);
        if r.abs() > ap.abs() {
            ap = r;
            al = lag;
        }
    }
    let xc: Vec<f64> = (-lags..=lags)
        .map(|lag| normalised_xcorr(&de, du, lag))
        .collect();
    let (mut cp, mut cl) = (0.0f64, 0i64);
    for (i, &r) in xc.iter().enumerate() {
        if r.abs() > cp.abs() {
            cp = r;
            cl = i as i64 - lags;
        }
    }
    let r3 = |v: f64| (v * 1000.0).round() / 1000.0;
    ResidualTest {
        signal: s.name().into(),
        grid_s: grid,
        band: r3(band),
        autocorrelation_peak: r3(ap),
        autocorrelation_lag_s: r3(al as f64 * grid),
        white: ap.abs() <= band,
        input_correlation_peak: r3(cp),
        input_correlation_lag_s: r3(cl as f64 * grid),
        input_correlated: cp.abs() > band,
        input_correlation: xc.into_iter().map(r3).collect(),
    }
}

/// One line per signal for the summary.
pub fn describe(t: &ResidualTest) -> String {
    let white = if t.white {
        "white".to_string()
    } else {
        format!(
            "not white (autocorrelation {:.2} at {:.3} s, band {:.3})",
            t.autocorrelation_peak, t.autocorrelation_lag_s, t.band
        )
    };
    let input = if t.input_correlated {
        format!(
            "correlated with the input: {:.2} at lag {:+.3} s{}",
            t.input_correlation_peak,
            t.input_correlation_lag_s,
            if t.input_correlation_lag_s > 0.0 {
                " (the residual follows the input: a delay or lag)"
            } else {
                ""
            }
        )
    } else {
        "independent of the input".to_string()
    };
    format!("{}: {white}; {input}", t.signal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lagged_copy_peaks_at_its_lag() {
        // b leads a by 3 steps: a[k] = b[k - 3].
        let mut state = 12345u64;
        let mut noise = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let b: Vec<f64> = (0..2000).map(|_| noise()).collect();
        let a: Vec<f64> = (0..2000)
            .map(|k| if k >= 3 { b[k - 3] } else { 0.0 })
            .collect();
        let mut a = a;
        let mut b = b;
        standardise(&mut a);
        standardise(&mut b);
        let best = (-10..=10)
            .max_by(|&p, &q| normalised_xcorr(&a, &b, p).total_cmp(&normalised_xcorr(&a, &b, q)))
            .unwrap_or(0);
        assert_eq!(best, 3);
        assert!(normalised_xcorr(&a, &b, 3) > 0.95);
        // White noise against itself shifted: inside the 99 % band.
        let band = Z99 / (2000f64).sqrt();
        assert!(normalised_xcorr(&b, &b, 5).abs() < band);
    }
}
