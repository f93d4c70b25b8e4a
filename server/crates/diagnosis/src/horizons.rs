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
//! Each segment's rows are weighted by its own floor: the measurement noise and
//! how far the replay departs from linear in what the refinement treats as linear.
//! The cart's start velocity is moved by its standard error both ways, and on an
//! open-loop horizon its friction by its tolerance both ways too (with the
//! controller in the loop the friction probe took an independent simulator's
//! gantry with a 12 ms actuator lag, tests/data/gantry_square_p1, below its floor:
//! the feedback re-centres a cart whose breakaway the model times differently);
//! where the replay is linear in them the two differences
//! cancel (`(p+ + p-) / 2 - p0 = 0`), where the cart sticks or breaks away within
//! the segment they do not, and the segment weighs less by that remainder in
//! quadrature (weighted least squares with each segment's variance; Ljung,
//! *System Identification*, 2nd ed., sec. 7.3, the weights of a prediction-error
//! criterion). Whether a cart sticks is decided by the friction's breakaway force
//! at rest within its tolerance: a segment where it does carries little about the
//! other physics.
//!
//! The ladder runs from an eighth of a second to four seconds (doubling). On each
//! horizon the noise floor is measured (see [`Horizon::floors`]): how far the
//! declared model's projected replay moves when the start states move by their
//! standard error, when the declared parameters move within their tolerances and
//! when the integrator is refined, with the recording's measurement noise, in
//! quadrature. The fits and comparisons use the horizons on which the declared
//! model misses most, in units of that floor, on the training part: where the
//! mismatch stands out. With a closed loop the 0.25 s and 0.5 s horizons are also
//! run on the recorded command, open loop ([`LONGEST_OPEN_S`]): the controller
//! answers an actuator's mismatch and hides much of it, the recorded command
//! through the plant does not.

use super::data::{clear_of_stops_within, Data, Signal, TOLERANCES};
use super::noise::white_noise;
use super::replay::{predict, predict_segments, Method, Model, Opts, Prediction};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use rt_loop::RigParams;
use std::ops::Range;

/// The weighted sensitivity of the segment's `rows` to each move: one column per
/// moved replay, `w (moved - base) / meas` per signal and row (0 where not finite).
fn sensitivities(
    base: &Prediction,
    moved: &[Prediction],
    signals: &[Signal],
    rows: &[usize],
    w: &[f64],
    meas: &[f64],
) -> DMatrix<f64> {
    let mut j = DMatrix::<f64>::zeros(rows.len() * signals.len(), moved.len());
    for (c, p) in moved.iter().enumerate() {
        j.set_column(c, &weighted_rows(base, p, signals, rows, w, meas, 0.0));
    }
    j
}

/// What a probe's row becomes where its replay is not finite: large, so that a
/// probe that diverged shows in the floor.
const DIVERGED: f64 = 1e6;

/// `w (moved - base) / meas` on the segment's `rows`, signals one after the other
/// (weighted, measurement units, as a raw residual is), `fill` where not finite.
fn weighted_rows(
    base: &Prediction,
    moved: &Prediction,
    signals: &[Signal],
    rows: &[usize],
    w: &[f64],
    meas: &[f64],
    fill: f64,
) -> DVector<f64> {
    let m = rows.len();
    let mut r = DVector::<f64>::zeros(m * signals.len());
    for (si, &sg) in signals.iter().enumerate() {
        let (a, b) = (base.signal(sg), moved.signal(sg));
        for (ri, &k) in rows.iter().enumerate() {
            let d = w[si * m + ri] * (b[k - moved.start] - a[k - base.start]) / meas[si];
            r[si * m + ri] = if d.is_finite() { d } else { fill };
        }
    }
    r
}

/// The declared model's replays a horizon is built from: `T` is a model with its
/// replay options before the replay and the prediction after it.
#[derive(Debug, Clone)]
struct Replays<T> {
    base: T,
    /// The start state moved by its prior deviation, a component each
    /// ([`state_sigmas`]).
    starts: Vec<T>,
    /// The cart's start velocity moved the other way.
    back_velocity: T,
    /// Each nuisance move of the basis ([`nuisance_models`]).
    nuisance: Vec<T>,
    /// Open loop: the friction moved up and down by its tolerance.
    friction: Option<(FrictionUp<T>, T)>,
    /// The floor's probes beside the nuisance moves: the start states one standard
    /// error off, and the integrator [`FINER`] times finer.
    start: T,
    fine: T,
}

/// The friction moved up by its tolerance: a nuisance move already, or its own
/// replay.
#[derive(Debug, Clone)]
enum FrictionUp<T> {
    Nuisance(usize),
    Own(T),
}

impl Replays<(Model, Opts)> {
    fn of(data: &Data, nominal: &Model, o: Opts, closed: bool, basis: Basis) -> Self {
        let sig = state_sigmas(data);
        let with = |po: Opts| (nominal.clone(), po);
        let nuis = nuisance_models(data, nominal, basis);
        let friction = (!closed).then(|| {
            let up = friction_moved(nominal, TOLERANCES.friction);
            let up = match nuis.iter().position(|m| *m == up) {
                Some(i) => FrictionUp::Nuisance(i),
                None => FrictionUp::Own((up, o)),
            };
            (up, (friction_moved(nominal, -TOLERANCES.friction), o))
        });
        Self {
            base: with(o),
            starts: sig
                .iter()
                .map(|d| {
                    with(Opts {
                        start_delta: *d,
                        ..o
                    })
                })
                .collect(),
            back_velocity: with(Opts {
                start_delta: sig[1].map(|v| -v),
                ..o
            }),
            nuisance: nuis.into_iter().map(|m| (m, o)).collect(),
            friction,
            start: with(Opts {
                state_perturbation: 1.0,
                position_perturbation: 1.0,
                ..o
            }),
            fine: with(Opts {
                substeps: o.substeps * FINER,
                ..o
            }),
        }
    }
}

impl<T: Sync> Replays<T> {
    /// Every item, in a fixed order.
    fn items(&self) -> Vec<&T> {
        let mut v = vec![&self.base];
        v.extend(&self.starts);
        v.push(&self.back_velocity);
        v.extend(&self.nuisance);
        if let Some((up, down)) = &self.friction {
            if let FrictionUp::Own(u) = up {
                v.push(u);
            }
            v.push(down);
        }
        v.push(&self.start);
        v.push(&self.fine);
        v
    }

    /// The same shape filled from `items` (in [`Replays::items`]'s order).
    fn refill<U>(&self, items: Vec<U>) -> Replays<U> {
        let mut it = items.into_iter();
        let mut next = || it.next().expect("one item per replay");
        let base = next();
        let starts = self.starts.iter().map(|_| next()).collect();
        let back_velocity = next();
        let nuisance = self.nuisance.iter().map(|_| next()).collect();
        let friction = self.friction.as_ref().map(|(up, _)| {
            let up = match up {
                FrictionUp::Nuisance(i) => FrictionUp::Nuisance(*i),
                FrictionUp::Own(_) => FrictionUp::Own(next()),
            };
            (up, next())
        });
        Replays {
            base,
            starts,
            back_velocity,
            nuisance,
            friction,
            start: next(),
            fine: next(),
        }
    }

    /// `f` of every item, in parallel.
    fn par_map<U: Send>(&self, f: impl Fn(&T) -> U + Sync) -> Replays<U> {
        self.refill(self.items().into_par_iter().map(&f).collect())
    }

    /// `f` of every item and the same item of `other` (the same shape), in parallel.
    fn zip_par_map<V: Sync, U: Send>(
        &self,
        other: &Replays<V>,
        f: impl Fn(&T, &V) -> U + Sync,
    ) -> Replays<U> {
        let pairs: Vec<(&T, &V)> = self.items().into_iter().zip(other.items()).collect();
        self.refill(pairs.into_par_iter().map(|(a, b)| f(a, b)).collect())
    }
}

/// A longer horizon's replay, whose segments begin those of a shorter horizon
/// with the same drive that start where they start.
pub(crate) struct Donor<'a> {
    /// Its horizon (samples).
    pub samples: usize,
    /// Its drive: the declared controller in the loop, or the recorded command.
    pub closed: bool,
    pub replay: &'a Prediction,
    /// Which of its segments were replayed (the others are not-a-number).
    pub replayed: &'a (dyn Fn(usize) -> bool + Sync),
}

impl<'a> Donor<'a> {
    /// A replay of every segment on horizons of `samples` (drive `closed`).
    pub fn whole(samples: usize, closed: bool, replay: &'a Prediction) -> Self {
        Self {
            samples,
            closed,
            replay,
            replayed: &all_segments,
        }
    }

    /// Whether it holds samples `part` of the segment of a horizon of `h` samples
    /// (drive `closed`) that starts at sample `start`: one of its own replayed
    /// segments starts there and covers them.
    fn holds(&self, (h, closed): (usize, bool), start: usize, part: &Range<usize>) -> bool {
        let g = self.samples.max(1);
        let q = self.replay;
        g > h
            && self.closed == closed
            && start.is_multiple_of(g)
            && (self.replayed)(start / g)
            && q.start <= part.start
            && part.end <= q.start + q.x.len()
    }
}

/// Every segment replayed.
pub(crate) fn all_segments(_: usize) -> bool {
    true
}

/// `model`'s multiple-shooting replay of samples `range` on horizons of `samples`
/// (`closed` or on the recorded command), of the segments `keep` keeps (the others
/// not-a-number). A segment that starts where a replayed segment of one of the
/// `donors` starts is that segment's beginning (the same start state, model,
/// options and input), so it is copied from the donor rather than replayed again.
pub(crate) fn predict_sharing(
    data: &Data,
    model: &Model,
    (samples, closed): (usize, bool),
    (range, o): (Range<usize>, Opts),
    keep: &(dyn Fn(usize) -> bool + Sync),
    donors: &[Donor],
) -> Prediction {
    let range = range.start.min(data.len())..range.end.min(data.len());
    let h = samples.max(1);
    let part = |seg: usize| range.start.max(seg * h)..range.end.min((seg + 1) * h);
    let donor = |seg: usize| {
        donors
            .iter()
            .find(|d| d.holds((h, closed), seg * h, &part(seg)))
    };
    let method = Method::Shooting { horizon: h, closed };
    let replayed = |seg: usize| keep(seg) && donor(seg).is_none();
    let mut p = predict_segments(data, model, method, range.clone(), o, &replayed);
    for seg in range.start / h..range.end.div_ceil(h) {
        let Some(d) = donor(seg).filter(|_| keep(seg)) else {
            continue;
        };
        let (part, q) = (part(seg), d.replay);
        let (a, b) = (part.start - p.start, part.start - q.start);
        let len = part.len();
        for (dst, src) in [(&mut p.x, &q.x), (&mut p.theta, &q.theta), (&mut p.u, &q.u)] {
            dst[a..a + len].copy_from_slice(&src[b..b + len]);
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        p.finite &= finite(&q.x[b..b + len]) && finite(&q.theta[b..b + len]);
    }
    p
}

/// The ladder of horizons (s).
pub const LADDER_S: [f64; 6] = [0.125, 0.25, 0.5, 1.0, 2.0, 4.0];

/// Horizons the fits and comparisons use (the most telling of the ladder).
pub const USED: usize = 2;

/// What the start-state refinement may leave of a one-standard-error start error
/// (measurement floors) on a horizon the fits use.
pub const PREDICTABLE: f64 = 2.0;

/// Shortest horizon the fits use (s): below it an actuator's few milliseconds or a
/// cable's stretch have not yet moved the cart by an encoder step.
pub const SHORTEST_USED_S: f64 = 0.25;

/// Longest horizon (s) on which a closed loop's recorded command is replayed open
/// loop: without the feedback that re-centres it, a replay drifts from its start
/// error and, wherever the cart sticks, from when it breaks away, by more than an
/// actuator's milliseconds move it over seconds.
pub const LONGEST_OPEN_S: f64 = 0.5;

/// Width of the start-state prior, in standard errors of the local estimate: the
/// estimate's standard error assumes white quantisation and a cubic path over its
/// window, and fast transients bias it beyond that.
pub const PRIOR_WIDTH: f64 = 2.0;

/// Training segments from which a fit replays only every other one.
pub const SPARSE_FROM: usize = 16;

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
    /// Sensitivity of the normalised rows to the declared parameters, one column
    /// per nuisance parameter in units of its tolerance.
    g: DMatrix<f64>,
    /// `M G`, `M = s (I - J K)` the information left in the rows once the start
    /// state is fitted (the reduced normal matrix of the segment).
    mg: DMatrix<f64>,
    /// Weight of the segment's rows per signal: the measurement noise over the
    /// segment's own floor, its replay's departure from linearity added (see the
    /// module's text).
    w: Vec<f64>,
    /// The floor's probes on the rows, as the raw residuals are (weighted, in
    /// measurement units; 1e6 where not finite): the start states one standard
    /// error off, the finer integrator, then each nuisance move.
    probes: Vec<DVector<f64>>,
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
    /// The declared model's held-out RMS per signal (m, rad), the nuisance fitted
    /// on the training part.
    pub nominal_held: Vec<f64>,
    pub stride: usize,
    /// End of the training part (sample index).
    split: usize,
    /// Measurement noise per signal (m, rad): the unit of the raw residuals.
    meas: Vec<f64>,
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
        Self::with_loop(
            data,
            nominal,
            samples,
            split,
            stride,
            o,
            data.controller.is_some(),
        )
    }

    /// As [`Horizon::new`], the segments run `closed` (the declared controller in
    /// the loop) or on the recorded command.
    pub fn with_loop(
        data: &Data,
        nominal: &Model,
        samples: usize,
        split: usize,
        stride: usize,
        o: Opts,
        closed: bool,
    ) -> Self {
        Self::with_basis(
            data,
            nominal,
            (samples, split, stride),
            o,
            closed,
            Basis::Declared,
        )
    }

    /// This horizon built again about `model` rather than the model it was built
    /// about: its start-state sensitivities, weights and floor are `model`'s.
    pub fn about(&self, data: &Data, model: &Model, o: Opts) -> Self {
        Self::with_loop(
            data,
            model,
            self.samples,
            self.split,
            self.stride,
            o,
            self.closed(),
        )
    }

    /// As [`Horizon::with_loop`] (`(samples, split, stride)`), with the nuisance
    /// `basis`.
    pub fn with_basis(
        data: &Data,
        nominal: &Model,
        (samples, split, stride): (usize, usize, usize),
        o: Opts,
        closed: bool,
        basis: Basis,
    ) -> Self {
        let method = Method::Shooting {
            horizon: samples,
            closed,
        };
        let replays = Replays::of(data, nominal, o, closed, basis)
            .par_map(|(m, po)| predict(data, m, method, 0..data.len(), *po));
        Self::from_replays(data, (samples, split, stride), closed, &replays)
    }

    /// The rungs `samples` (each a multiple of the next, longest first or not) of
    /// one drive, built as [`Horizon::with_loop`] builds each. A segment of a
    /// shorter rung that starts where one of the next longer rung starts is that
    /// segment's beginning (the same start state, model, options and input), so it
    /// is copied from the longer rung's replay rather than replayed again: a
    /// doubling ladder replays the run once for its longest rung and half of it for
    /// each of the others.
    pub fn rungs(
        data: &Data,
        nominal: &Model,
        samples: &[usize],
        (split, stride): (usize, usize),
        o: Opts,
        closed: bool,
    ) -> Vec<Self> {
        let specs = Replays::of(data, nominal, o, closed, Basis::Declared);
        let mut order: Vec<usize> = (0..samples.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(samples[i]));
        let mut built: Vec<Option<Self>> = vec![None; samples.len()];
        let mut longer: Option<(usize, Replays<Prediction>)> = None;
        for i in order {
            let h = samples[i].max(1);
            // The next longer rung's replay of the same variant is the donor.
            let replay = |(m, po): &(Model, Opts), donor: Option<Donor>| {
                let o = (0..data.len(), *po);
                predict_sharing(data, m, (h, closed), o, &all_segments, donor.as_slice())
            };
            let replays = match &longer {
                Some((g, preds)) => {
                    specs.zip_par_map(preds, |s, q| replay(s, Some(Donor::whole(*g, closed, q))))
                }
                None => specs.par_map(|s| replay(s, None)),
            };
            built[i] = Some(Self::from_replays(
                data,
                (h, split, stride),
                closed,
                &replays,
            ));
            longer = Some((h, replays));
        }
        built.into_iter().flatten().collect()
    }

    /// The horizon from the declared model's replays on it.
    fn from_replays(
        data: &Data,
        (samples, split, stride): (usize, usize, usize),
        closed: bool,
        replays: &Replays<Prediction>,
    ) -> Self {
        let n = data.len();
        let method = Method::Shooting {
            horizon: samples,
            closed,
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
        let Replays {
            base,
            starts: perturbed,
            back_velocity: minus_v,
            nuisance: nuis,
            friction,
            start,
            fine,
        } = replays;
        let sig_len = perturbed.len();
        // The same moves the other way (the module's text): where the replay is
        // linear in them the two differences cancel, where the cart sticks or
        // breaks away they do not. Open loop, the friction moved up by its
        // tolerance is the nuisance move that moves all of it, when there is one.
        let mut back: Vec<(&Prediction, &Prediction)> = vec![(&perturbed[1], minus_v)];
        if let Some((up, down)) = friction {
            let up = match up {
                FrictionUp::Nuisance(i) => &nuis[*i],
                FrictionUp::Own(p) => p,
            };
            back.push((up, down));
        }
        let mut segs = Vec::new();
        for (s, end) in clear_of_end_stops(data, segment_bounds(n, samples, split)) {
            let rows: Vec<usize> = data.recorded(s..end, stride).collect();
            let m = rows.len() * signals.len();
            // Per signal: `meas / sqrt(meas^2 + c^2)`, `c` the RMS over the
            // segment's rows of `(p+ + p-) / 2 - p0`, both moves in quadrature.
            let mut w = vec![1.0; m];
            for (si, &sg) in signals.iter().enumerate() {
                let a = base.signal(sg);
                let mut ss = 0.0;
                for (plus, minus) in &back {
                    for &k in &rows {
                        let c = 0.5 * (plus.signal(sg)[k] + minus.signal(sg)[k]) - a[k];
                        if c.is_finite() {
                            ss += c * c;
                        }
                    }
                }
                let c2 = ss / rows.len().max(1) as f64;
                let wi = meas[si] / (meas[si] * meas[si] + c2).sqrt();
                w[si * rows.len()..(si + 1) * rows.len()].fill(wi);
            }
            let j = sensitivities(base, perturbed, &signals, &rows, &w, &meas);
            let sc = stride.max(1) as f64;
            let mut a = j.transpose() * &j * sc;
            for i in 0..sig_len {
                a[(i, i)] += 1.0;
            }
            let k = match a.try_inverse() {
                Some(inv) => inv * j.transpose() * sc,
                None => DMatrix::zeros(sig_len, m),
            };
            let g = sensitivities(base, nuis, &signals, &rows, &w, &meas);
            let pg = &g - &j * (&k * &g);
            let mg = pg * sc;
            let probes = [start, fine]
                .into_iter()
                .chain(nuis)
                .map(|p| weighted_rows(base, p, &signals, &rows, &w, &meas, DIVERGED))
                .collect();
            segs.push(Segment {
                start: s,
                end,
                rows,
                j,
                k,
                g,
                mg,
                w,
                probes,
            });
        }
        let mut h = Self {
            method,
            samples,
            floors: signals.iter().zip(&meas).map(|(s, m)| (*s, *m)).collect(),
            parts: Vec::new(),
            nominal_train: 0.0,
            nominal_held: Vec::new(),
            stride,
            split,
            meas,
            segs,
        };
        h.measure_floors(data);
        h.measure_nominal(data, base);
        h
    }

    /// This horizon with the nuisance widened to `basis`, whose first moves are the
    /// ones it was built with: only the added moves are replayed (and the declared
    /// model once more), the start-state refinement, the weights and the floor's
    /// other probes are this horizon's. The same as [`Horizon::with_basis`] with
    /// `basis`, for a sixth of its replays.
    pub fn widened(&self, data: &Data, nominal: &Model, o: Opts, basis: Basis) -> Self {
        let n = data.len();
        let signals = data.signals();
        let have = self.segs.first().map_or(0, |s| s.g.ncols());
        let base = predict(data, nominal, self.method, 0..n, o);
        let added: Vec<Prediction> = nuisance_models(data, nominal, basis)
            .iter()
            .skip(have)
            .map(|m| predict(data, m, self.method, 0..n, o))
            .collect();
        let mut h = self.clone();
        let sc = self.stride.max(1) as f64;
        for seg in &mut h.segs {
            let more = sensitivities(&base, &added, &signals, &seg.rows, &seg.w, &h.meas);
            let mut g = DMatrix::<f64>::zeros(seg.g.nrows(), have + added.len());
            g.columns_mut(0, have).copy_from(&seg.g);
            g.columns_mut(have, added.len()).copy_from(&more);
            seg.mg = (&g - &seg.j * (&seg.k * &g)) * sc;
            seg.g = g;
            for p in &added {
                let probe = weighted_rows(&base, p, &signals, &seg.rows, &seg.w, &h.meas, DIVERGED);
                seg.probes.push(probe);
            }
        }
        h.measure_floors(data);
        h.measure_nominal(data, &base);
        h
    }

    /// The declared model's training and held-out scores (the nuisance fitted on
    /// the training part), from its replay `base`.
    fn measure_nominal(&mut self, data: &Data, base: &Prediction) {
        let (split, n) = (self.split, data.len());
        let r = self.residuals(data, base, 0..split, None);
        self.nominal_train = rms(&r);
        let nu = self.nuisance(data, base, 0..split);
        self.nominal_held = self.rms_with(data, base, split..n, &nu);
    }

    /// The floor: measurement noise, and how far the refined replay of the
    /// declared model moves with the start states one standard error off (all
    /// components at once, alternating in sign from segment to segment as the
    /// replay's probe does), with each declared parameter at its tolerance (what the
    /// nuisance fit leaves of it, in quadrature over the parameters), and with a
    /// finer integrator (the segments' `probes`).
    fn measure_floors(&mut self, data: &Data) {
        let signals = data.signals();
        let probes = self.segs.first().map_or(0, |s| s.probes.len());
        let diff = |i: usize| -> Vec<f64> {
            let d = self.projected_difference(signals.len(), i);
            d.iter().zip(&self.meas).map(|(d, m)| d * m).collect()
        };
        let ds = diff(0);
        let di = diff(1);
        let mut par = vec![0.0; signals.len()];
        for i in 2..probes {
            for (acc, d) in par.iter_mut().zip(diff(i)) {
                *acc += d * d;
            }
        }
        self.parts = signals
            .iter()
            .enumerate()
            .map(|(si, &s)| (s, [self.meas[si], ds[si], par[si].sqrt(), di[si]]))
            .collect();
        self.floors = self
            .parts
            .iter()
            .map(|(s, p)| (*s, p.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12)))
            .collect();
    }

    /// RMS per signal (measurement units) of the segments' probe `i` over the whole
    /// run, start states and nuisance fitted to it.
    fn projected_difference(&self, signals: usize, i: usize) -> Vec<f64> {
        let raws: Vec<DVector<f64>> = self.segs.iter().map(|seg| seg.probes[i].clone()).collect();
        let all: Vec<usize> = (0..self.segs.len()).collect();
        let nu = self.nuisance_of(&all, &raws);
        let mut ss = vec![0.0; signals];
        let mut cnt = 0usize;
        for (seg, r) in self.segs.iter().zip(raws) {
            let m = seg.rows.len();
            let r = refine(seg, r, &nu);
            for (si, v) in ss.iter_mut().enumerate() {
                *v += r.rows(si * m, m).norm_squared();
            }
            cnt += m;
        }
        ss.iter().map(|v| (v / cnt.max(1) as f64).sqrt()).collect()
    }

    /// Indices of the segments inside `range`.
    fn inside(&self, range: &Range<usize>) -> Vec<usize> {
        (0..self.segs.len())
            .filter(|&i| self.segs[i].start >= range.start && self.segs[i].end <= range.end)
            .collect()
    }

    /// The nuisance (declared parameters, in tolerance units) that best explains the
    /// raw residuals `raws` of the segments `idx` once each segment's start state is
    /// fitted, with a unit Gaussian prior (the tolerance):
    /// `b = -(sum G'MG + I)^-1 sum (MG)' r`.
    fn nuisance_of(&self, idx: &[usize], raws: &[DVector<f64>]) -> DVector<f64> {
        let g = self.segs.first().map_or(0, |s| s.g.ncols());
        let mut a = DMatrix::<f64>::identity(g, g);
        let mut v = DVector::<f64>::zeros(g);
        for (&i, r) in idx.iter().zip(raws) {
            let seg = &self.segs[i];
            a += seg.g.transpose() * &seg.mg;
            v += seg.mg.transpose() * r;
        }
        match a.try_inverse() {
            Some(inv) => -(inv * v),
            None => DVector::zeros(g),
        }
    }

    /// The fitted nuisance (tolerance units) for prediction `p` on the segments
    /// inside `range`.
    pub fn nuisance(&self, data: &Data, p: &Prediction, range: Range<usize>) -> DVector<f64> {
        let idx = self.inside(&range);
        let raws: Vec<DVector<f64>> = idx
            .iter()
            .map(|&i| self.raw(data, p, &self.segs[i]))
            .collect();
        self.nuisance_of(&idx, &raws)
    }

    /// Normalised refined residuals (floor units) of a prediction on the segments
    /// inside `range`, start states and nuisance fitted to them, signals of a
    /// segment one after the other; with `robust` the Cauchy loss's square root.
    pub fn residuals(
        &self,
        data: &Data,
        p: &Prediction,
        range: Range<usize>,
        robust: Option<f64>,
    ) -> Vec<f64> {
        self.residuals_on(data, p, &self.inside(&range), robust)
    }

    /// The segments inside `range` a fit replays: every other one where there are
    /// at least [`SPARSE_FROM`] (half the replays; the start states of the others
    /// would be fitted anyway and add only their own noise's share of information),
    /// else all.
    pub fn fit_segments(&self, range: Range<usize>) -> Vec<usize> {
        let idx = self.inside(&range);
        if idx.len() < SPARSE_FROM {
            return idx;
        }
        idx.into_iter().filter(|i| i % 2 == 0).collect()
    }

    /// The replays' numbers (start over [`Horizon::samples`], what a replay's
    /// `keep` is asked) of the segments `idx`: not their indices where a segment
    /// at an end stop was left out before them.
    pub fn replay_numbers(&self, idx: &[usize]) -> Vec<usize> {
        let h = self.samples.max(1);
        idx.iter().map(|&i| self.segs[i].start / h).collect()
    }

    /// As [`Horizon::residuals`], on the segments `idx`.
    pub fn residuals_on(
        &self,
        data: &Data,
        p: &Prediction,
        idx: &[usize],
        robust: Option<f64>,
    ) -> Vec<f64> {
        let raws: Vec<DVector<f64>> = idx
            .iter()
            .map(|&i| self.raw(data, p, &self.segs[i]))
            .collect();
        let nu = self.nuisance_of(idx, &raws);
        let mut out = Vec::new();
        for (&i, r) in idx.iter().zip(raws) {
            let r = self.in_floors(&self.segs[i], refine(&self.segs[i], r, &nu));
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

    /// RMS per signal (m, rad) of the refined residual on the segments inside
    /// `range`, the nuisance fitted on the whole of `range`.
    pub fn rms_per_signal(&self, data: &Data, p: &Prediction, range: Range<usize>) -> Vec<f64> {
        let nu = self.nuisance(data, p, range.clone());
        self.rms_with(data, p, range, &nu)
    }

    /// RMS per signal (m, rad) of the refined residual on the segments inside
    /// `range`, with the nuisance `nu` (fitted elsewhere: on the training part,
    /// for a held-out score).
    pub fn rms_with(
        &self,
        data: &Data,
        p: &Prediction,
        range: Range<usize>,
        nu: &DVector<f64>,
    ) -> Vec<f64> {
        let signals = data.signals();
        let mut ss = vec![0.0; signals.len()];
        let mut cnt = 0usize;
        for i in self.inside(&range) {
            let seg = &self.segs[i];
            let m = seg.rows.len();
            let r = self.in_floors(seg, refine(seg, self.raw(data, p, seg), nu));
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

    /// A segment's raw residual, prediction minus recording, in measurement units.
    fn raw(&self, data: &Data, p: &Prediction, seg: &Segment) -> DVector<f64> {
        let signals = data.signals();
        let m = seg.rows.len();
        let mut r = DVector::<f64>::zeros(m * signals.len());
        for (si, &sg) in signals.iter().enumerate() {
            let rec = data.signal(sg);
            let pred = p.signal(sg);
            for (ri, &k) in seg.rows.iter().enumerate() {
                let v = match pred.get(k.wrapping_sub(p.start)) {
                    Some(q) if k >= p.start => seg.w[si * m + ri] * (q - rec[k]) / self.meas[si],
                    _ => 0.0,
                };
                r[si * m + ri] = if v.is_finite() { v } else { 1e6 };
            }
        }
        r
    }

    /// A refined residual (measurement units) expressed in floors.
    fn in_floors(&self, seg: &Segment, mut r: DVector<f64>) -> DVector<f64> {
        let m = seg.rows.len();
        for (si, (_, f)) in self.floors.iter().enumerate() {
            let scale = self.meas[si] / f;
            r.rows_mut(si * m, m).scale_mut(scale);
        }
        r
    }

    /// Whether the refined replay is still linear in its start state on this
    /// horizon: what the start-state refinement leaves of a one-standard-error start
    /// error stays within [`PREDICTABLE`] measurement floors (RMS over signals).
    /// Beyond that the loop amplifies its start error faster than the linearised
    /// refinement follows (an unstable or friction-chaotic loop over seconds), and
    /// the horizon's fits are rough, not informative.
    pub fn predictable(&self) -> bool {
        let k = self.parts.len().max(1) as f64;
        let ratio = (self
            .parts
            .iter()
            .map(|(_, p)| (p[1] / p[0].max(1e-12)).powi(2))
            .sum::<f64>()
            / k)
            .sqrt();
        ratio <= PREDICTABLE
    }

    /// Whether the segments run the declared controller (else the recorded command).
    pub fn closed(&self) -> bool {
        matches!(self.method, Method::Shooting { closed: true, .. })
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
        let meas = self.meas.clone();
        let nu = self.nuisance(data, p, 0..data.len());
        for seg in &self.segs {
            let m = seg.rows.len();
            let r = self.raw(data, p, seg) + &seg.g * &nu;
            let delta = -(&seg.k * &r);
            let corr = &seg.g * &nu + &seg.j * delta;
            // Interpolate the correction between rows.
            for (si, o) in out.iter_mut().enumerate() {
                for (ri, &k) in seg.rows.iter().enumerate() {
                    let c = corr[si * m + ri] * meas.get(si).copied().unwrap_or(1.0)
                        / seg.w.get(si * m + ri).copied().unwrap_or(1.0).max(1e-12);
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

/// A segment's residual with the nuisance `nu` applied and its start state fitted:
/// `P (r + G nu)`, `P = I - J K`.
fn refine(seg: &Segment, r: DVector<f64>, nu: &DVector<f64>) -> DVector<f64> {
    let r = if nu.is_empty() { r } else { r + &seg.g * nu };
    let delta = -(&seg.k * &r);
    r + &seg.j * delta
}

/// The declared model with the cart's friction (every coefficient, both
/// directions) moved by the relative amount `by`.
fn friction_moved(nominal: &Model, by: f64) -> Model {
    let mut m = nominal.clone();
    let q = &mut m.params;
    for fr in [&mut q.cart_friction_pos, &mut q.cart_friction_neg] {
        fr.coulomb *= 1.0 + by;
        fr.breakaway *= 1.0 + by;
        fr.viscous *= 1.0 + by;
    }
    q.b *= 1.0 + by;
    m
}

/// The segments `[start, end)` of `samples` each over `n` samples, none across
/// `split`.
fn segment_bounds(n: usize, samples: usize, split: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut s = 0;
    while s < n {
        let end = (s + samples).min(n).min(if s < split { split } else { n });
        out.push((s, end));
        s = end;
    }
    out
}

/// The segments in which the recorded cart stays clear of the end stops
/// ([`clear_of_stops_within`]), or all of them if none does. The stop is
/// inelastic (`rt_loop`'s plant): a segment that strikes it has a kink that the
/// linearised start-state refinement cannot follow, and it tells nothing about the
/// vocabulary's effects.
fn clear_of_end_stops(data: &Data, bounds: Vec<(usize, usize)>) -> Vec<(usize, usize)> {
    let lim = clear_of_stops_within(
        data.params.track_half_length_m,
        data.encoder_step(Signal::X),
    );
    let clear: Vec<(usize, usize)> = bounds
        .iter()
        .copied()
        .filter(|&(a, b)| !data.x[a..b].iter().any(|x| x.abs() >= lim))
        .collect();
    if clear.is_empty() {
        bounds
    } else {
        clear
    }
}

/// The declared parameters the nuisance moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Basis {
    /// One move per declared parameter ([`nuisance_models`]).
    Declared,
    /// Those, and the cart friction's two directions apart and its Coulomb level
    /// apart from its viscous slope: the tolerances move each coefficient of each
    /// direction on its own, and what a common move leaves is, to first order,
    /// these two (the first a constant force while the cart moves, the way a force
    /// offset acts). Fitting with them takes up marginal effects too (the edge set
    /// drops from 11 to 8 of 15), so they serve the verdict only (`lib.rs`).
    SplitFriction,
}

/// The declared model with each nuisance parameter moved by its tolerance
/// ([`TOLERANCES`]), one model per parameter: the cart's effective mass, its
/// friction (every coefficient, both directions), and with a rod its mass, length,
/// inertia and pivot friction; with [`Basis::SplitFriction`] the friction's two
/// splits after them.
pub fn nuisance_models(data: &Data, nominal: &Model, basis: Basis) -> Vec<Model> {
    let t = TOLERANCES;
    let p = &nominal.params;
    let with = |f: &dyn Fn(&mut RigParams)| {
        let mut m = nominal.clone();
        f(&mut m.params);
        m
    };
    let mut out = vec![
        with(&|q| q.mc = Some(p.mc() * (1.0 + t.mass))),
        friction_moved(nominal, t.friction),
    ];
    if data.has_angle {
        out.push(with(&|q| q.mp *= 1.0 + t.mass));
        out.push(with(&|q| q.l *= 1.0 + t.length));
        out.push(with(&|q| q.ip *= 1.0 + t.inertia));
        out.push(with(&|q| {
            q.pendulum_friction_params.coulomb *= 1.0 + t.friction;
            q.pendulum_friction_params.viscous *= 1.0 + t.friction;
            q.k *= 1.0 + t.friction;
        }));
    }
    if basis == Basis::SplitFriction {
        out.push(with(&|q| {
            for (fr, k) in [
                (&mut q.cart_friction_pos, 1.0),
                (&mut q.cart_friction_neg, -1.0),
            ] {
                fr.coulomb *= 1.0 + k * t.friction;
                fr.breakaway *= 1.0 + k * t.friction;
                fr.viscous *= 1.0 + k * t.friction;
            }
        }));
        out.push(with(&|q| {
            for fr in [&mut q.cart_friction_pos, &mut q.cart_friction_neg] {
                fr.coulomb *= 1.0 + t.friction;
                fr.breakaway *= 1.0 + t.friction;
                fr.viscous *= 1.0 - t.friction;
            }
            q.b *= 1.0 - t.friction;
        }));
    }
    out
}

/// Each declared parameter's move (tolerance units) that the nuisance `nu` of
/// `basis` ([`nuisance_models`], in its order) makes, to first order. With
/// [`Basis::SplitFriction`] a cart friction coefficient of one direction is moved
/// by the common friction move and both splits together: a split of 1.9
/// tolerances on top of a common move of 0.4 moves one direction's viscous
/// friction by 2.9 of its own tolerances.
pub fn parameter_moves(nu: &DVector<f64>, basis: Basis) -> Vec<f64> {
    let v = nu.as_slice();
    if basis == Basis::Declared || v.len() < 4 {
        return v.to_vec();
    }
    let (own, splits) = v.split_at(v.len() - 2);
    let (f, s1, s2) = (own[1], splits[0], splits[1]);
    let mut out: Vec<f64> = own
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != 1)
        .map(|(_, m)| *m)
        .collect();
    // Coulomb and breakaway of each direction, viscous of each, and `b`.
    out.extend([f + s1 + s2, f - s1 + s2, f + s1 - s2, f - s1 - s2, f - s2]);
    out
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

/// The horizons of a ladder the fits and comparisons use: the [`USED`] on which the
/// declared model misses most on the training part, in units of each horizon's
/// floor, among those of at least [`SHORTEST_USED_S`].
pub fn used(ladder: &[Horizon], dt: f64) -> Vec<usize> {
    pick(ladder, dt, |a, b| {
        b.nominal_train.total_cmp(&a.nominal_train)
    })
}

/// The shortest horizons the fits may use, the declared loop's before the recorded
/// command's: where a replay has least time to drift, whatever the model. An
/// effect that makes the closed loop less damped (an inverted rod behind an
/// actuator lag) also makes the longer horizons' replays from estimated starts
/// drift, with the right model too (the generator's inverted run with a 24 ms lag:
/// 17.7 floors held out on the most telling horizons, the declared model 22.2),
/// where over a quarter of a second it cannot.
pub fn shortest(ladder: &[Horizon], dt: f64) -> Vec<usize> {
    pick(ladder, dt, |a, b| {
        a.samples.cmp(&b.samples).then(b.closed().cmp(&a.closed()))
    })
}

/// [`USED`] horizons of the ladder that the fits may use, the first in `order`.
fn pick(
    ladder: &[Horizon],
    dt: f64,
    order: impl Fn(&Horizon, &Horizon) -> std::cmp::Ordering,
) -> Vec<usize> {
    // A replay of the recorded command runs open loop: on an unstable plant (the
    // inverted rod) its start error grows until the linearised refinement no longer
    // follows it, and such a horizon is rough, not telling.
    let mut idx: Vec<usize> = (0..ladder.len())
        .filter(|&i| ladder[i].samples as f64 * dt >= SHORTEST_USED_S - 1e-9)
        .filter(|&i| ladder[i].closed() || ladder[i].predictable())
        .collect();
    if idx.is_empty() {
        idx = (0..ladder.len()).take(1).collect();
    }
    idx.sort_by(|&a, &b| order(&ladder[a], &ladder[b]));
    idx.truncate(USED);
    idx.sort_unstable();
    idx
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A split of the friction moves each direction's coefficients by the common
    /// move plus or minus it: what the plausibility of a nuisance is judged on.
    #[test]
    fn a_friction_split_moves_each_direction_by_the_sum_of_the_moves() {
        let nu = DVector::from_vec(vec![0.2, 0.4, 1.9, -0.7]);
        let declared = parameter_moves(&nu, Basis::Declared);
        assert_eq!(declared, nu.as_slice());
        let split = parameter_moves(&nu, Basis::SplitFriction);
        let want = [
            0.2,
            0.4 + 1.9 - 0.7,
            0.4 - 1.9 - 0.7,
            0.4 + 1.9 + 0.7,
            0.4 - 1.9 + 0.7,
            0.4 + 0.7,
        ];
        assert_eq!(split.len(), want.len());
        for (g, w) in split.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{split:?}");
        }
    }
}
