//! Prediction horizons chosen from the data, with segment start states estimated.
//!
//! Every replay is multiple shooting: the recording is cut into segments of one
//! horizon, each predicted from its own start state. The start state is first the
//! local cubic's estimate from the recorded positions (`Data::local_state`, a
//! smoother on the samples around it), then refined: the start state is treated as
//! unknowns of the fit, fitted with a Gaussian prior of the estimate's standard
//! error. Their effect on the prediction is linearised about the declared model
//! (the sensitivity `J` of the segment's samples to the start state), so for any
//! model the start-state refinement is a regularised projection of the segment's
//! residual `r`: `delta = -(s J'J + I)^-1 s J' r`, `r' = r + J delta`, `s` the
//! stride (the data term of every sample counts, not only the rows kept). This is
//! variable projection (Golub and Pereyra, 1973) of the start states in Bock's
//! multiple shooting, without the continuity constraints: neighbouring starts are
//! tied to the same recorded samples instead.
//!
//! The ladder runs from an eighth of a second to four seconds (doubling). On each
//! horizon the noise floor is measured (see [`Horizon::floors`]): how far the
//! declared model's projected replay moves when the start states move by their
//! standard error, when the declared parameters move within their tolerances and
//! when the integrator is refined, with the recording's measurement noise, in
//! quadrature. The fits and comparisons use the horizons on which the declared
//! model misses most, in units of that floor, on the training part: where the
//! mismatch stands out.

use super::data::{Data, Signal};
use super::noise::white_noise;
use super::replay::{predict, Method, Model, Opts, Prediction};
use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// The ladder of horizons (s).
pub const LADDER_S: [f64; 6] = [0.125, 0.25, 0.5, 1.0, 2.0, 4.0];

/// Horizons the fits and comparisons use (the most telling of the ladder).
pub const USED: usize = 2;

/// Width of the start-state prior, in standard errors of the local estimate: the
/// estimate's standard error assumes white quantisation and a cubic path over its
/// window, and fast transients bias it beyond that.
pub const PRIOR_WIDTH: f64 = 2.0;

/// Relative tolerances of the declared parameters the floor allows for: masses
/// weighed to 1 %, friction identified to 3 % (Table II's fits).
pub const MASS_TOLERANCE: f64 = 0.01;
pub const FRICTION_TOLERANCE: f64 = 0.03;

/// Integrator of the floor's reference replay: this many times finer.
pub const FINER: u32 = 4;

/// One segment's linearised start-state refinement.
#[derive(Debug, Clone)]
struct Segment {
    start: usize,
    end: usize,
    /// Sample indices of the residual rows (per signal).
    rows: Vec<usize>,
    /// Sensitivity of the normalised rows (signals stacked) to the start state in
    /// prior units.
    j: DMatrix<f64>,
    /// `(s J'J + I)^-1 s J'`.
    k: DMatrix<f64>,
}

/// One horizon of the ladder.
#[derive(Debug, Clone)]
pub struct Horizon {
    pub method: Method,
    /// Samples per segment.
    pub samples: usize,
    /// Noise floor per signal (m, rad), combined.
    pub floors: Vec<(Signal, f64)>,
    /// The floor's parts per signal: measurement, start state, parameters,
    /// integrator (RMS, m or rad).
    pub parts: Vec<(Signal, [f64; 4])>,
    /// The declared model's training RMS in floor units (signals combined).
    pub nominal_train: f64,
    pub stride: usize,
    segs: Vec<Segment>,
}

/// Start-state components a segment refines, with their prior deviation.
fn state_sigmas(data: &Data) -> Vec<[f64; 4]> {
    let w = PRIOR_WIDTH;
    let mut v = vec![
        [w * data.position_sigma[0], 0.0, 0.0, 0.0],
        [0.0, w * data.velocity_sigma[0].max(1e-6), 0.0, 0.0],
    ];
    if data.has_angle {
        v.push([0.0, 0.0, w * data.position_sigma[1], 0.0]);
        v.push([0.0, 0.0, 0.0, w * data.velocity_sigma[1].max(1e-6)]);
    }
    v
}

impl Horizon {
    /// Build horizon of `samples` per segment: sensitivities and floors on the
    /// declared model. `split` (a multiple of `samples`) ends the training part.
    pub fn new(
        data: &Data,
        nominal: &Model,
        samples: usize,
        split: usize,
        stride: usize,
        o: Opts,
    ) -> Self {
        let n = data.len();
        let method = Method::Shooting {
            horizon: samples,
            closed: data.controller.is_some(),
        };
        let signals = data.signals();
        let meas: Vec<f64> = signals
            .iter()
            .map(|&s| {
                let q = data.encoder_step(s);
                (q * q / 12.0 + white_noise(data.signal(s)).powi(2))
                    .sqrt()
                    .max(1e-9)
            })
            .collect();
        let base = predict(data, nominal, method, 0..n, o);
        let sig = state_sigmas(data);
        let perturbed: Vec<Prediction> = sig
            .iter()
            .map(|d| {
                predict(
                    data,
                    nominal,
                    method,
                    0..n,
                    Opts {
                        start_delta: *d,
                        ..o
                    },
                )
            })
            .collect();
        let mut segs = Vec::new();
        let mut s = 0;
        while s < n {
            let end = (s + samples).min(n).min(if s < split { split } else { n });
            let rows: Vec<usize> = (s..end).step_by(stride.max(1)).collect();
            let m = rows.len() * signals.len();
            let mut j = DMatrix::<f64>::zeros(m, sig.len());
            for (c, p) in perturbed.iter().enumerate() {
                for (si, &sg) in signals.iter().enumerate() {
                    let (a, b) = (base.signal(sg), p.signal(sg));
                    for (ri, &k) in rows.iter().enumerate() {
                        let d = (b[k] - a[k]) / meas[si];
                        j[(si * rows.len() + ri, c)] = if d.is_finite() { d } else { 0.0 };
                    }
                }
            }
            let sc = stride.max(1) as f64;
            let mut a = j.transpose() * &j * sc;
            for i in 0..sig.len() {
                a[(i, i)] += 1.0;
            }
            let k = match a.try_inverse() {
                Some(inv) => inv * j.transpose() * sc,
                None => DMatrix::zeros(sig.len(), m),
            };
            segs.push(Segment {
                start: s,
                end,
                rows,
                j,
                k,
            });
            s = end;
        }
        let mut h = Self {
            method,
            samples,
            floors: signals.iter().zip(&meas).map(|(s, m)| (*s, *m)).collect(),
            parts: Vec::new(),
            nominal_train: 0.0,
            stride,
            segs,
        };
        h.measure_floors(data, nominal, &base, &meas, o);
        let r = h.residuals(data, &base, 0..split, None);
        h.nominal_train = rms(&r);
        h
    }

    /// The floor: measurement noise, and how far the projected replay of the
    /// declared model moves with the start states one standard error off (all
    /// components at once, alternating in sign from segment to segment as the
    /// replay's probe does), with the declared masses and friction at their
    /// tolerance, and with a finer integrator.
    fn measure_floors(
        &mut self,
        data: &Data,
        nominal: &Model,
        base: &Prediction,
        meas: &[f64],
        o: Opts,
    ) {
        let n = data.len();
        let probe = |m: &Model, po: Opts| predict(data, m, self.method, 0..n, po);
        let start = probe(
            nominal,
            Opts {
                state_perturbation: 1.0,
                position_perturbation: 1.0,
                ..o
            },
        );
        let mut mass = nominal.clone();
        mass.params.m0 *= 1.0 + MASS_TOLERANCE;
        mass.params.mp *= 1.0 + MASS_TOLERANCE;
        if let Some(mc) = mass.params.mc.as_mut() {
            *mc *= 1.0 + MASS_TOLERANCE;
        }
        let mut fric = nominal.clone();
        for f in [
            &mut fric.params.cart_friction_pos,
            &mut fric.params.cart_friction_neg,
        ] {
            f.coulomb *= 1.0 + FRICTION_TOLERANCE;
            f.breakaway *= 1.0 + FRICTION_TOLERANCE;
            f.viscous *= 1.0 + FRICTION_TOLERANCE;
        }
        fric.params.b *= 1.0 + FRICTION_TOLERANCE;
        let mass_p = probe(&mass, o);
        let fric_p = probe(&fric, o);
        let fine = probe(
            nominal,
            Opts {
                substeps: o.substeps * FINER,
                ..o
            },
        );
        let signals = data.signals();
        let diff = |p: &Prediction| -> Vec<f64> {
            // The projected difference, per signal, in measurement units.
            let d = self.projected_difference(data, base, p, meas);
            signals
                .iter()
                .enumerate()
                .map(|(si, _)| d[si] * meas[si])
                .collect()
        };
        let ds = diff(&start);
        let dm = diff(&mass_p);
        let df = diff(&fric_p);
        let di = diff(&fine);
        self.parts = signals
            .iter()
            .enumerate()
            .map(|(si, &s)| {
                let par = (dm[si].powi(2) + df[si].powi(2)).sqrt();
                (s, [meas[si], ds[si], par, di[si]])
            })
            .collect();
        self.floors = self
            .parts
            .iter()
            .map(|(s, p)| (*s, p.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12)))
            .collect();
    }

    /// RMS per signal (measurement units) of the projected difference of two
    /// predictions over the whole run.
    fn projected_difference(
        &self,
        data: &Data,
        a: &Prediction,
        b: &Prediction,
        meas: &[f64],
    ) -> Vec<f64> {
        let signals = data.signals();
        let mut ss = vec![0.0; signals.len()];
        let mut cnt = 0usize;
        for seg in &self.segs {
            let m = seg.rows.len();
            let mut r = DVector::<f64>::zeros(m * signals.len());
            for (si, &sg) in signals.iter().enumerate() {
                for (ri, &k) in seg.rows.iter().enumerate() {
                    let d = (b.signal(sg)[k - b.start] - a.signal(sg)[k - a.start]) / meas[si];
                    r[si * m + ri] = if d.is_finite() { d } else { 1e6 };
                }
            }
            let r = project(seg, r);
            for (si, v) in ss.iter_mut().enumerate() {
                *v += r.rows(si * m, m).norm_squared();
            }
            cnt += m;
        }
        ss.iter().map(|v| (v / cnt.max(1) as f64).sqrt()).collect()
    }

    /// Normalised projected residuals (floor units) of a prediction on the
    /// segments inside `range`, signals of a segment one after the other; with
    /// `robust` the Cauchy loss's square root.
    pub fn residuals(
        &self,
        data: &Data,
        p: &Prediction,
        range: Range<usize>,
        robust: Option<f64>,
    ) -> Vec<f64> {
        let mut out = Vec::new();
        for seg in self
            .segs
            .iter()
            .filter(|s| s.start >= range.start && s.end <= range.end)
        {
            let r = self.segment_residual(data, p, seg);
            for v in r.iter() {
                let v = match robust {
                    Some(c) => super::select::cauchy(*v, c).sqrt().copysign(*v),
                    None => *v,
                };
                out.push(if v.is_finite() {
                    v.clamp(-1e6, 1e6)
                } else {
                    1e6
                });
            }
        }
        out
    }

    /// RMS per signal (m, rad) of the projected residual on the segments inside
    /// `range`.
    pub fn rms_per_signal(&self, data: &Data, p: &Prediction, range: Range<usize>) -> Vec<f64> {
        let signals = data.signals();
        let mut ss = vec![0.0; signals.len()];
        let mut cnt = 0usize;
        for seg in self
            .segs
            .iter()
            .filter(|s| s.start >= range.start && s.end <= range.end)
        {
            let m = seg.rows.len();
            let r = self.segment_residual(data, p, seg);
            for (si, s) in ss.iter_mut().enumerate() {
                *s += r.rows(si * m, m).norm_squared();
            }
            cnt += m;
        }
        ss.iter()
            .zip(&self.floors)
            .map(|(v, (_, f))| {
                let e = (v / cnt.max(1) as f64).sqrt() * f;
                if e.is_finite() {
                    e
                } else {
                    f64::INFINITY
                }
            })
            .collect()
    }

    /// The refined residual of one segment, in floor units.
    fn segment_residual(&self, data: &Data, p: &Prediction, seg: &Segment) -> DVector<f64> {
        let signals = data.signals();
        let m = seg.rows.len();
        let mut r = DVector::<f64>::zeros(m * signals.len());
        // The sensitivity is in measurement units; the residual is projected there
        // and then expressed in floors.
        let meas: Vec<f64> = self
            .parts
            .iter()
            .map(|(_, p)| p[0])
            .chain(std::iter::repeat(1.0))
            .take(signals.len())
            .collect();
        for (si, &sg) in signals.iter().enumerate() {
            let rec = data.signal(sg);
            let pred = p.signal(sg);
            for (ri, &k) in seg.rows.iter().enumerate() {
                let v = match pred.get(k.wrapping_sub(p.start)) {
                    Some(q) if k >= p.start => (q - rec[k]) / meas[si],
                    _ => 0.0,
                };
                r[si * m + ri] = if v.is_finite() { v } else { 1e6 };
            }
        }
        let mut r = project(seg, r);
        for (si, (_, f)) in self.floors.iter().enumerate() {
            let scale = meas[si] / f;
            r.rows_mut(si * m, m).scale_mut(scale);
        }
        r
    }

    /// Segment starts (samples).
    pub fn starts(&self) -> Vec<usize> {
        self.segs.iter().map(|s| s.start).collect()
    }

    /// The refined prediction over the whole run, for the figure: each segment's
    /// prediction moved by its fitted start-state correction.
    pub fn refined(&self, data: &Data, p: &Prediction) -> Vec<Vec<f64>> {
        let signals = data.signals();
        let mut out: Vec<Vec<f64>> = signals.iter().map(|s| p.signal(*s).to_vec()).collect();
        let meas: Vec<f64> = self.parts.iter().map(|(_, p)| p[0]).collect();
        for seg in &self.segs {
            let m = seg.rows.len();
            let mut r = DVector::<f64>::zeros(m * signals.len());
            for (si, &sg) in signals.iter().enumerate() {
                for (ri, &k) in seg.rows.iter().enumerate() {
                    if k >= p.start && k - p.start < p.x.len() {
                        r[si * m + ri] = (p.signal(sg)[k - p.start] - data.signal(sg)[k])
                            / meas.get(si).copied().unwrap_or(1.0);
                    }
                }
            }
            let delta = -(&seg.k * r);
            let corr = &seg.j * delta;
            // Interpolate the correction between rows.
            for (si, o) in out.iter_mut().enumerate() {
                for (ri, &k) in seg.rows.iter().enumerate() {
                    let c = corr[si * m + ri] * meas.get(si).copied().unwrap_or(1.0);
                    let next = seg.rows.get(ri + 1).copied().unwrap_or(seg.end);
                    for kk in k..next {
                        if kk >= p.start && kk - p.start < o.len() {
                            o[kk - p.start] += c;
                        }
                    }
                }
            }
        }
        out
    }
}

fn project(seg: &Segment, r: DVector<f64>) -> DVector<f64> {
    let delta = -(&seg.k * &r);
    r + &seg.j * delta
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The ladder for a recording: horizons (samples) that fit at least twice into the
/// held-out part, and the training split, a multiple of the longest.
pub fn ladder(data: &Data, train_fraction: f64) -> (Vec<usize>, usize) {
    let n = data.len();
    let dt = data.dt;
    let base = ((LADDER_S[0] / dt).round() as usize).max(5);
    let mut hs: Vec<usize> = Vec::new();
    for (i, _) in LADDER_S.iter().enumerate() {
        let h = base << i;
        let held = ((1.0 - train_fraction) * n as f64) as usize;
        if 2 * h <= held.max(2 * base) {
            hs.push(h);
        }
    }
    let hmax = *hs.last().unwrap_or(&base);
    let split = ((train_fraction * n as f64 / hmax as f64).round() as usize).max(1) * hmax;
    let split = split.clamp(hmax.min(n / 2), n.saturating_sub(hmax).max(1));
    let split = (split / hmax).max(1) * hmax;
    (hs, split)
}
