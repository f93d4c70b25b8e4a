//! A recording prepared for diagnosis: the declared model, the experiment, the
//! sampled signals on a uniform grid, and what the rig's controller knew at each
//! sample (velocity estimates, error integral), so that a replay can start anywhere.

use rt_loop::recording::{ControllerSpec, ExperimentKind, Recording};
use rt_loop::reference::Reference;
use rt_loop::sim::{Drive, Experiment};
use rt_loop::{Configuration, RigParams};

/// Why a recording cannot be diagnosed.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("recording: {0}")]
    Recording(#[from] rt_loop::recording::RecordingError),
    #[error("recording: {field}: {reason}")]
    Field { field: String, reason: String },
}

/// The recording and its declared experiment, ready for replays.
#[derive(Debug, Clone)]
pub struct Data {
    /// The declared model: the base rig plus the sidecar's `model` overrides.
    pub params: RigParams,
    pub configuration: Configuration,
    pub experiment: ExperimentKind,
    /// The declared controller (closed loop only).
    pub controller: Option<ControllerSpec>,
    /// The declared reference (closed loop), or the recorded `r` column.
    pub reference: Reference,
    /// Sample period (s).
    pub dt: f64,
    /// Time since the first sample (s).
    pub t: Vec<f64>,
    /// Measured cart position (m).
    pub x: Vec<f64>,
    /// Measured angle (rad).
    pub theta: Vec<f64>,
    /// Commanded force (N).
    pub u: Vec<f64>,
    /// Reference at each sample (m).
    pub r: Vec<f64>,
    /// Centred least-squares velocity estimates (m/s, rad/s), +-10 ms.
    pub xd: Vec<f64>,
    pub thd: Vec<f64>,
    /// Error integral `w = int (r - x) dt` before each sample (m s), as the
    /// controller of eq. 12 held it.
    pub w: Vec<f64>,
    /// Whether the angle is a signal at all (rod mounted and the sensor moving).
    pub has_angle: bool,
    /// Half window (samples) of the local fit that estimates a state.
    pub state_half: usize,
    /// Standard error of the local fit's velocity (m/s, rad/s) for white noise of
    /// the encoders' quantisation.
    pub velocity_sigma: [f64; 2],
    /// Standard deviation of a position reading's error, quantisation and white
    /// noise together (m, rad).
    pub position_sigma: [f64; 2],
    /// How each position signal's quantisation step is known (x, theta).
    pub quantisation: [Quantisation; 2],
    /// Declared values the recording contradicts and what was used instead, one
    /// sentence each (for the report's reader).
    pub adjustments: Vec<String>,
    /// The samples the recording lacks (rows a logger dropped), filled in so that
    /// the grid stays whole: a replay runs through them, no residual compares
    /// them. Empty when none is missing.
    pub filled: Vec<bool>,
}

/// Relative tolerance (one bound) of each declared parameter, for the noise floor
/// of a replay and for the benchmark's truth (drawn uniformly within it):
/// masses and lengths are weighed and measured, the friction coefficients and the
/// rod's inertia come from fits of the paper's identification experiments
/// (section III: the free decay and the sinusoidal forcing), which hold them to a
/// few per cent.
pub const TOLERANCES: Tolerances = Tolerances {
    mass: 0.02,
    length: 0.01,
    inertia: 0.04,
    friction: 0.08,
};

/// See [`TOLERANCES`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    pub mass: f64,
    pub length: f64,
    pub inertia: f64,
    pub friction: f64,
}

/// The declared parameters with each identified one moved by the relative amount
/// `by(tolerance)` (a draw within +-tolerance for the benchmark's truth; +-tolerance
/// itself for a noise floor's probe of the parameters).
pub fn moved_within_tolerance(p: &RigParams, mut by: impl FnMut(f64) -> f64) -> RigParams {
    let t = TOLERANCES;
    let mut f = |v: f64, tol: f64| v * (1.0 + by(tol));
    let mut q = p.clone();
    q.mc = Some(f(p.mc(), t.mass));
    q.mp = f(p.mp, t.mass);
    q.l = f(p.l, t.length);
    q.ip = f(p.ip, t.inertia);
    q.b = f(p.b, t.friction);
    for fr in [&mut q.cart_friction_pos, &mut q.cart_friction_neg] {
        fr.coulomb = f(fr.coulomb, t.friction);
        fr.breakaway = f(fr.breakaway, t.friction);
        fr.viscous = f(fr.viscous, t.friction);
    }
    let pf = &mut q.pendulum_friction_params;
    pf.coulomb = f(pf.coulomb, t.friction);
    pf.viscous = f(pf.viscous, t.friction);
    q.k = f(p.k, t.friction);
    q
}

/// Sample rates (Hz) a recording may have.
pub const SAMPLE_RATE_RANGE_HZ: std::ops::RangeInclusive<f64> = 50.0..=10_000.0;

/// How a signal's quantisation step is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Quantisation {
    /// Declared in the sidecar's `model` (m or rad per count).
    Declared(f64),
    /// Not declared: the rig's value, and the recorded values sit on its grid.
    Inherited(f64),
    /// Not declared, and the recorded values sit on another grid: its step.
    Found(f64),
    /// Not declared and no grid in the values (an analogue or interpolated
    /// sensor): no quantisation, the floor is the measured white noise.
    Continuous,
}

impl Quantisation {
    /// The step (m or rad per count); 0 for a continuous signal.
    pub fn step(self) -> f64 {
        match self {
            Quantisation::Declared(q) | Quantisation::Inherited(q) | Quantisation::Found(q) => q,
            Quantisation::Continuous => 0.0,
        }
    }
}

/// Half width (s) of the local cubic fit that estimates the state at a sample.
pub const STATE_WINDOW_S: f64 = 0.04;

impl Data {
    /// Prepare a recording against the rig `base` (the sidecar's overrides applied).
    pub fn new(rec: &Recording, base: &RigParams) -> Result<Self, DataError> {
        let rate = rec.meta.sample_rate_hz;
        if !SAMPLE_RATE_RANGE_HZ.contains(&rate) {
            return Err(DataError::Field {
                field: "sample_rate_hz".into(),
                reason: format!(
                    "{rate} Hz is outside the {}-{} Hz the diagnosis accepts",
                    SAMPLE_RATE_RANGE_HZ.start(),
                    SAMPLE_RATE_RANGE_HZ.end()
                ),
            });
        }
        let n = rec.len();
        if n < MIN_SAMPLES {
            return Err(DataError::Field {
                field: "rows".into(),
                reason: format!(
                    "{n} samples are too few to diagnose (need at least {MIN_SAMPLES})"
                ),
            });
        }
        let mut exp = Experiment::from_recording(rec, base)?;
        let dt = exp.params.dt();
        let t0 = rec.t[0];
        let t: Vec<f64> = rec.t.iter().map(|v| v - t0).collect();
        let gaps = missing_samples(&t, dt)?;
        let mut adjustments = Vec::new();
        let whole;
        let (rec, mut t, mut filled) = if gaps.is_empty() {
            (rec, t, Vec::new())
        } else {
            adjustments.push(missing_note(&t, &gaps));
            let (r, f) = filled_in(rec, &gaps);
            whole = r;
            let t = whole.t.iter().map(|v| v - t0).collect();
            (&whole, t, f)
        };
        let declared = |key: &str| rec.meta.model.as_ref().is_some_and(|m| m.contains_key(key));
        let has_rod = exp.configuration != Configuration::CartOnly && exp.params.mp > 0.0;
        let theta_step = rt_loop::sensors::Encoders::new(&exp.params).theta_resolution();
        let quantisation = [
            resolve_quantisation(
                &rec.x,
                declared("x_resolution_m").then_some(exp.params.x_resolution_m),
                exp.params.x_resolution_m,
            ),
            resolve_quantisation(
                &rec.theta,
                declared("theta_counts_per_rev").then_some(theta_step),
                if has_rod { theta_step } else { 0.0 },
            ),
        ];
        apply_quantisation(&mut exp.params, quantisation, &mut adjustments);
        fit_limits(&mut exp.params, rec, &declared, &mut adjustments);
        let cut;
        let rec = match held_at_stop(&rec.x, &exp.params) {
            Some(end) => {
                adjustments.push(format!(
                    "the cart reaches an end stop at {:.3} s and stays there to the end: the \
                     diagnosis uses the run before it (a cart held at the stop tells nothing \
                     of the rig's physics)",
                    t[end]
                ));
                cut = rec.head(end);
                t.truncate(end);
                filled.truncate(end);
                &cut
            }
            None => rec,
        };
        let n = rec.len();
        let (controller, reference) = match &exp.drive {
            Drive::Closed {
                controller,
                reference,
            } => {
                let reference = match (reference, &rec.r) {
                    (Reference::Zero, Some(r)) if rec.meta.reference.is_none() => {
                        Reference::Samples {
                            dt,
                            values: r.clone(),
                        }
                    }
                    (r, _) => r.clone(),
                };
                (Some(controller.clone()), reference)
            }
            Drive::OpenLoop(_) => (None, Reference::Zero),
        };
        let r: Vec<f64> = (0..n).map(|k| reference.at(k as f64 * dt)).collect();
        let mut w = Vec::with_capacity(n);
        let mut acc = 0.0;
        for (rk, xk) in r.iter().zip(&rec.x) {
            w.push(acc);
            acc += (rk - xk) * dt;
        }
        let half = ((0.01 / dt).round() as usize).max(2);
        let xd = centred_slope(&rec.x, dt, half);
        let thd = centred_slope(&rec.theta, dt, half);
        let state_half = ((STATE_WINDOW_S / dt).round() as usize).max(3);
        let spread = rec.theta.iter().fold(f64::MIN, |a, &b| a.max(b))
            - rec.theta.iter().fold(f64::MAX, |a, &b| a.min(b));
        Ok(Self {
            params: exp.params,
            configuration: exp.configuration,
            experiment: rec.meta.experiment,
            controller,
            reference,
            dt,
            t,
            x: rec.x.clone(),
            theta: rec.theta.clone(),
            u: rec.u.clone(),
            r,
            xd,
            thd,
            w,
            has_angle: has_rod && spread > 0.0,
            state_half,
            velocity_sigma: [0.0; 2],
            position_sigma: [0.0; 2],
            quantisation,
            adjustments,
            filled,
        }
        .with_velocity_sigma())
    }

    /// Whether sample `k` was filled in rather than recorded ([`Data::filled`]).
    pub fn is_filled(&self, k: usize) -> bool {
        self.filled.get(k).copied().unwrap_or(false)
    }

    /// The samples of `range`, every `stride`, that were recorded (not filled in).
    pub fn recorded(
        &self,
        range: std::ops::Range<usize>,
        stride: usize,
    ) -> impl Iterator<Item = usize> + '_ {
        range
            .step_by(stride.max(1))
            .filter(move |&k| !self.is_filled(k))
    }

    fn with_velocity_sigma(mut self) -> Self {
        let k = cubic_slope_sigma(self.state_half, self.dt);
        let sx = self.measurement_sigma(Signal::X);
        let st = self.measurement_sigma(Signal::Theta);
        self.velocity_sigma = [k * sx, k * st];
        self.position_sigma = [sx, st];
        self
    }

    /// Standard deviation (m, rad) of one reading's error: the quantisation's
    /// `q / sqrt(12)` and, when it exceeds a count, the white noise measured in the
    /// data, in quadrature. This is the recording's own floor whether or not it declares its
    /// quantisation.
    pub fn measurement_sigma(&self, s: Signal) -> f64 {
        let q = self.encoder_step(s);
        let white = super::noise::white_noise(self.signal(s));
        // A moving quantised signal's second differences are a count now and then:
        // below a count the spread is its rounding, already counted.
        if q > 0.0 && white <= q {
            q / 12f64.sqrt()
        } else {
            ((q * q) / 12.0 + white * white).sqrt()
        }
    }

    /// The encoder step of a signal: found in the data (the smallest gap between
    /// recorded values), or, when the signal never moved by a count (a cart held by
    /// its stiction through a free decay), the step resolved for it (declared, or the
    /// rig's); a reading that stays on one count still carries that count's
    /// uncertainty. 0 for a continuous signal.
    pub fn encoder_step(&self, s: Signal) -> f64 {
        let resolved = match s {
            Signal::X => self.quantisation[0],
            Signal::Theta => self.quantisation[1],
        };
        if resolved == Quantisation::Continuous {
            return 0.0;
        }
        let found = super::noise::quantisation_step(self.signal(s));
        if found > 0.0 {
            return found;
        }
        resolved.step()
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Duration (s).
    pub fn duration(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// The signals compared: `x`, and `theta` when the rod is there.
    pub fn signals(&self) -> Vec<Signal> {
        if self.has_angle {
            vec![Signal::X, Signal::Theta]
        } else {
            vec![Signal::X]
        }
    }

    /// Position and velocity of `y` at sample `k` from a least-squares cubic over
    /// +-`state_half` samples (one-sided near the ends): a quantised encoder's
    /// state, with the quantisation averaged out, for a prediction to start from.
    pub fn local_state(&self, y: &[f64], k: usize) -> (f64, f64) {
        local_cubic(y, k, self.state_half, self.dt)
    }

    /// The recorded values of a signal.
    pub fn signal(&self, s: Signal) -> &[f64] {
        match s {
            Signal::X => &self.x,
            Signal::Theta => &self.theta,
        }
    }
}

/// How far from the track's centre (m) a recorded cart is still clear of its end
/// stops: two encoder steps (`step`, m) and a millimetre inside
/// `track_half_length_m` (a cart at the stop reads up to a count beyond it, and a
/// noisy encoder flickers one more).
pub fn clear_of_stops_within(track_half_length_m: f64, step: f64) -> f64 {
    track_half_length_m - (2.0 * step + 1e-3)
}

/// Where the recorded cart reaches an end stop for good: the first sample of the
/// final stretch in which it is not clear of them ([`clear_of_stops_within`], as
/// `horizons` counts a segment at the stop), if that stretch is at least
/// [`HELD_AT_STOP_S`] long and at least [`MIN_SAMPLES`] come before it. A closed
/// loop that lost its rod, or a cart pushed into the stop, ends there (a real rig's
/// supervisor would have stopped the run).
fn held_at_stop(x: &[f64], p: &RigParams) -> Option<usize> {
    let lim = clear_of_stops_within(p.track_half_length_m, p.x_resolution_m);
    let end = x.iter().rposition(|v| v.abs() < lim).map_or(0, |k| k + 1);
    let held = (x.len() - end) as f64 * p.dt();
    (end < x.len() && end >= MIN_SAMPLES && held >= HELD_AT_STOP_S).then_some(end)
}

/// Shortest final stretch at an end stop (s) that [`held_at_stop`] cuts off.
pub const HELD_AT_STOP_S: f64 = 0.5;

/// Fewest samples a recording may have.
pub const MIN_SAMPLES: usize = 200;

/// Most samples missing in a row that the diagnosis fills in: a logger that
/// dropped a few rows, not a hole in the run (a replay across a longer one would
/// be driven by made-up inputs).
pub const MAX_MISSING_RUN: usize = 5;

/// Most samples missing in all, as a fraction of the run's samples.
pub const MAX_MISSING_FRACTION: f64 = 0.01;

/// The rows must follow the sample grid `k dt`: jitter within half a period is a
/// clock's, a gap of `m` periods `m - 1` missing samples, a wrong mean spacing a
/// wrong rate. The gaps, as (the row after the gap, samples missing before it);
/// an error where rows repeat, or more are missing than [`MAX_MISSING_RUN`] in a
/// row or [`MAX_MISSING_FRACTION`] in all.
fn missing_samples(t: &[f64], dt: f64) -> Result<Vec<(usize, usize)>, DataError> {
    let n = t.len();
    // The format says one row per control sample; a wildly different spacing means
    // a wrong sample rate in the sidecar.
    let mean_dt = t[n - 1] / (n - 1) as f64;
    if (mean_dt - dt).abs() > 0.05 * dt {
        return Err(DataError::Field {
            field: "sample_rate_hz".into(),
            reason: format!("the rows are {mean_dt:.6} s apart but the sidecar says {dt:.6} s"),
        });
    }
    let field = |k: usize, what: String| DataError::Field {
        field: "t".into(),
        reason: format!(
            "line {} (t = {} s) comes {:.6} s after the row before, {:.2} sample periods \
             of {dt} s: {what}",
            k + 2,
            t[k],
            t[k] - t[k - 1],
            (t[k] - t[k - 1]) / dt
        ),
    };
    let mut gaps = Vec::new();
    for k in 1..n {
        let periods = (t[k] - t[k - 1]) / dt;
        if periods < 0.5 {
            return Err(field(
                k,
                "rows must be one per sample, none repeated".into(),
            ));
        }
        let missing = periods.round() as usize - 1;
        if missing > MAX_MISSING_RUN {
            return Err(field(
                k,
                format!(
                    "{missing} samples are missing there; at most {MAX_MISSING_RUN} in a row \
                     are filled in"
                ),
            ));
        }
        if missing > 0 {
            gaps.push((k, missing));
        }
    }
    let total: usize = gaps.iter().map(|g| g.1).sum();
    if total as f64 > MAX_MISSING_FRACTION * (n + total) as f64 {
        return Err(DataError::Field {
            field: "t".into(),
            reason: format!(
                "{total} of the run's {} samples are missing (in {} gaps); at most {} % \
                 are filled in",
                n + total,
                gaps.len(),
                100.0 * MAX_MISSING_FRACTION
            ),
        });
    }
    Ok(gaps)
}

/// The report's sentence on the samples filled in.
fn missing_note(t: &[f64], gaps: &[(usize, usize)]) -> String {
    let total: usize = gaps.iter().map(|g| g.1).sum();
    let at: Vec<String> = gaps
        .iter()
        .take(5)
        .map(|&(k, m)| format!("{m} after {:.4} s", t[k - 1]))
        .collect();
    let more = if gaps.len() > at.len() { ", ..." } else { "" };
    format!(
        "{total} samples are missing from the recording ({}{more}): they are filled in \
         so that replays run through them, and no residual compares them",
        at.join(", ")
    )
}

/// `rec` with the samples `gaps` lacks filled in, and which rows are filled.
/// Positions take the nearer recorded reading, so that they stay on the encoders'
/// grid; the other columns are interpolated.
fn filled_in(rec: &Recording, gaps: &[(usize, usize)]) -> (Recording, Vec<bool>) {
    let fill = |v: &[f64], nearest: bool| -> Vec<f64> {
        let mut out = Vec::with_capacity(v.len() + gaps.len());
        let mut next = gaps.iter().peekable();
        for (k, &y) in v.iter().enumerate() {
            if let Some(&(_, m)) = next.next_if(|g| g.0 == k) {
                let a = v[k - 1];
                for j in 1..=m {
                    let f = j as f64 / (m + 1) as f64;
                    out.push(match (nearest, f < 0.5) {
                        (true, true) => a,
                        (true, false) => y,
                        (false, _) => a + f * (y - a),
                    });
                }
            }
            out.push(y);
        }
        out
    };
    let mut filled = Vec::with_capacity(rec.t.len() + gaps.len());
    let mut next = gaps.iter().peekable();
    for k in 0..rec.t.len() {
        if let Some(&(_, m)) = next.next_if(|g| g.0 == k) {
            filled.extend(std::iter::repeat_n(true, m));
        }
        filled.push(false);
    }
    let r = Recording {
        meta: rec.meta.clone(),
        // Between rows a period of jitter apart at most, interpolated times stay
        // within it of the grid.
        t: fill(&rec.t, false),
        x: fill(&rec.x, true),
        theta: fill(&rec.theta, true),
        u: fill(&rec.u, false),
        r: rec.r.as_deref().map(|v| fill(v, false)),
        xd: rec.xd.as_deref().map(|v| fill(v, false)),
        thd: rec.thd.as_deref().map(|v| fill(v, false)),
        extra: rec
            .extra
            .iter()
            .map(|(k, v)| (k.clone(), fill(v, false)))
            .collect(),
    };
    (r, filled)
}

/// Share of readings that must sit on a grid for the signal to be on it.
const ON_GRID_SHARE: f64 = 0.95;

/// Whether the readings `y` sit on a grid of step `q` through `y[0]` (each within
/// a tenth of a step, allowing for the CSV's last digit).
pub fn on_grid(y: &[f64], q: f64) -> bool {
    if q <= 0.0 || y.is_empty() {
        return false;
    }
    let y0 = y[0];
    let hits = y
        .iter()
        .filter(|v| {
            let c = (*v - y0) / q;
            (c - c.round()).abs() < 0.1
        })
        .count();
    hits as f64 >= ON_GRID_SHARE * y.len() as f64
}

/// How a position signal's quantisation is known: `declared` in the sidecar wins;
/// otherwise the rig's `inherited` step if the readings sit on its grid, else the
/// grid the readings sit on (its step refined over the whole range), else none.
pub fn resolve_quantisation(y: &[f64], declared: Option<f64>, inherited: f64) -> Quantisation {
    if let Some(q) = declared {
        return Quantisation::Declared(q);
    }
    let moved = y.iter().any(|v| *v != y[0]);
    if !moved || on_grid(y, inherited) {
        // A signal that never moved shows no grid of its own.
        return if inherited > 0.0 {
            Quantisation::Inherited(inherited)
        } else {
            Quantisation::Continuous
        };
    }
    let q0 = super::noise::quantisation_step(y);
    if q0 <= 0.0 || !on_grid(y, q0) {
        return Quantisation::Continuous;
    }
    // The smallest gap carries the CSV's rounding; the range over its count of
    // steps does not.
    let (lo, hi) = y
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let steps = ((hi - lo) / q0).round().max(1.0);
    Quantisation::Found((hi - lo) / steps)
}

/// The replay quantises as the recording does.
fn apply_quantisation(p: &mut RigParams, q: [Quantisation; 2], notes: &mut Vec<String>) {
    match q[0] {
        Quantisation::Found(step) => {
            notes.push(format!(
                "x_resolution_m not declared and the positions are not on the rig's {:.3e} m \
                 grid: the {step:.3e} m grid found in them is used",
                p.x_resolution_m
            ));
            p.x_resolution_m = step;
        }
        Quantisation::Continuous if p.x_resolution_m > 0.0 => {
            notes.push(
                "x_resolution_m not declared and the positions sit on no grid: no \
                 quantisation, the floor is their measured noise"
                    .into(),
            );
            p.x_resolution_m = 0.0;
        }
        _ => {}
    }
    match q[1] {
        Quantisation::Found(step) => {
            let counts = (2.0 * std::f64::consts::PI / step).round();
            notes.push(format!(
                "theta_counts_per_rev not declared and the angles are not on the rig's grid: \
                 {counts} counts per turn found in them are used"
            ));
            p.theta_counts_per_rev = counts.min(u32::MAX as f64) as u32;
        }
        Quantisation::Continuous if p.theta_counts_per_rev > 0 => {
            p.theta_counts_per_rev = 0;
        }
        _ => {}
    }
}

/// Limits the recording shows to be wider than the rig's, when the sidecar does not
/// declare them: another axis's force (the recorded command is already after its
/// saturation and DAC) and travel. A replay must not clip what the rig did.
fn fit_limits(
    p: &mut RigParams,
    rec: &Recording,
    declared: &dyn Fn(&str) -> bool,
    notes: &mut Vec<String>,
) {
    let u_max = rec.u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let dac_max = p.dac_range_v * p.force_per_volt();
    if !declared("force_limit_n") && u_max > p.force_limit_n.min(dac_max) * 1.001 {
        notes.push(format!(
            "force_limit_n not declared and the recorded command reaches {u_max:.4} N, above \
             the rig's {:.4} N: no saturation and no DAC rounding in the replay",
            p.force_limit_n
        ));
        p.force_limit_n = u_max * 1.001;
        p.dac_range_v = p.force_limit_n / p.force_per_volt().max(1e-12);
        if !declared("dac_bits") {
            p.dac_bits = 0;
        }
    }
    let x_max = rec.x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    // A cart at its stop reads the stop rounded to the nearest count, up to half a
    // count beyond (0.15 m is 2851.7 counts of 52.6 um, read as 0.1500152 m), and
    // a noisy encoder flickers one more count: only a reading beyond that says the
    // stops are elsewhere (two counts, of at least 50 um: a sensor with no count,
    // resolution 0, still reads its stop to its noise).
    let reading_margin = 2.0 * p.x_resolution_m.max(5e-5);
    if !declared("track_half_length_m") && x_max > p.track_half_length_m + reading_margin {
        notes.push(format!(
            "track_half_length_m not declared and the cart reaches {x_max:.4} m, beyond the \
             rig's {:.4} m: the replay's end stops are moved out",
            p.track_half_length_m
        ));
        p.track_half_length_m = 1.05 * x_max + 0.01;
    }
}

/// A compared signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Signal {
    X,
    Theta,
}

impl Signal {
    pub fn name(self) -> &'static str {
        match self {
            Signal::X => "x",
            Signal::Theta => "theta",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Signal::X => "m",
            Signal::Theta => "rad",
        }
    }
}

/// Least-squares slope over `[k - half, k + half]` (one-sided at the ends): a
/// centred derivative with no lag, unbiased for quadratics, and `half` samples
/// average the quantisation noise down.
pub fn centred_slope(y: &[f64], dt: f64, half: usize) -> Vec<f64> {
    let n = y.len();
    (0..n)
        .map(|k| {
            let a = k.saturating_sub(half);
            let b = (k + half).min(n - 1);
            let m = (b - a + 1) as f64;
            let tbar = (a + b) as f64 / 2.0;
            let ybar: f64 = y[a..=b].iter().sum::<f64>() / m;
            let (mut num, mut den) = (0.0, 0.0);
            for (j, &v) in y.iter().enumerate().take(b + 1).skip(a) {
                let d = j as f64 - tbar;
                num += d * (v - ybar);
                den += d * d;
            }
            if den > 0.0 {
                num / (den * dt)
            } else {
                0.0
            }
        })
        .collect()
}

/// Value and slope at `k` of the least-squares cubic through `y[k-half..=k+half]`.
pub fn local_cubic(y: &[f64], k: usize, half: usize, dt: f64) -> (f64, f64) {
    let n = y.len();
    let a = k.saturating_sub(half);
    let b = (k + half).min(n - 1);
    if b - a < 4 {
        return (y[k], 0.0);
    }
    // Normal equations in tau = (j - k) / half, well conditioned on [-1, 1].
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    let mut aty = nalgebra::Vector4::<f64>::zeros();
    for (j, &v) in y.iter().enumerate().take(b + 1).skip(a) {
        let tau = (j as f64 - k as f64) / half as f64;
        let row = nalgebra::Vector4::new(1.0, tau, tau * tau, tau * tau * tau);
        ata += row * row.transpose();
        aty += row * (v - y[k]);
    }
    match ata.lu().solve(&aty) {
        Some(c) => (y[k] + c[0], c[1] / (half as f64 * dt)),
        None => (y[k], 0.0),
    }
}

/// Standard error of the local cubic's slope per unit of white noise on the samples.
pub fn cubic_slope_sigma(half: usize, dt: f64) -> f64 {
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    for j in -(half as i64)..=(half as i64) {
        let tau = j as f64 / half as f64;
        let row = nalgebra::Vector4::new(1.0, tau, tau * tau, tau * tau * tau);
        ata += row * row.transpose();
    }
    match ata.try_inverse() {
        Some(inv) => inv[(1, 1)].sqrt() / (half as f64 * dt),
        None => 0.0,
    }
}
