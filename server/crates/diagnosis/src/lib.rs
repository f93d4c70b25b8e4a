//! Mismatch diagnosis: locate where a recording and the declared model
//! differ, name the physics the model left out, fit it, and show the fit improve on
//! data the fit did not see.
//!
//! The pipeline, one module per step:
//! 1. [`data`]: the recording and its declared experiment, on a uniform grid;
//! 2. [`replay`]: the experiment replayed on a model (closed loop, recorded input or
//!    multiple shooting, whichever the recording's dynamics allow);
//! 3. [`noise`]: the recording's own noise floor;
//! 4. [`locate`]: the nominal replay's residuals as scored time windows with their
//!    regime;
//! 5. [`candidates`] and [`fit`]: every effect of the vocabulary fitted by bounded
//!    Levenberg-Marquardt on the first part of the recording;
//! 6. [`select`]: held-out comparison, greedy addition, look-alikes;
//! 7. [`report`] (and [`plot`]): the mismatch report and its figure.

pub mod candidates;
pub mod data;
pub mod fit;
#[cfg(feature = "generator")]
pub mod generator;
pub mod horizons;
pub mod identify;
pub mod locate;
pub mod noise;
pub mod plot;
pub mod replay;
pub mod report;
pub mod resid;
pub mod select;

use candidates::{separating_experiment, Candidate};
use data::{Data, DataError, Signal};
use horizons::Horizon;
use locate::Window;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use replay::{predict, Method, Model, Opts, Prediction};
use report::{round_sig, Alternative, Finding, Fit, Report, Verdict};
use rt_loop::effects::Effects;
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use select::{Problem, Selection};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Knobs of a diagnosis.
#[derive(Debug, Clone)]
pub struct Options {
    /// Fraction of the recording (from its start) the fits use; the rest is held out.
    pub train_fraction: f64,
    /// Most effects the greedy search adds.
    pub max_effects: usize,
    /// RK4 substeps per control period in the replays.
    pub substeps: u32,
    /// Residual points per signal the fits use (the replay itself runs every sample).
    pub points_per_signal: usize,
    /// Horizon of the multiple-shooting predictions (s).
    pub shooting_horizon_s: f64,
    /// Held-out nominal error (noise-floor units) above which a mismatch counts.
    pub significance: f64,
    /// With multiple shooting, fit and compare on the ladder's refined horizons
    /// (start states and declared parameters fitted as nuisance, `horizons`) rather
    /// than on the raw 0.25 s shooting; with a closed loop the ladder also replays
    /// the recorded command open loop. On by default: on the edge set it names more
    /// effects near the detection limit (see the README); off is the raw 0.25 s
    /// shooting (`--raw-shooting`).
    pub refined_horizons: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            train_fraction: 0.6,
            max_effects: 3,
            substeps: 2,
            points_per_signal: 1500,
            shooting_horizon_s: 0.25,
            significance: SIGNIFICANCE,
            refined_horizons: true,
        }
    }
}

/// Cauchy scale (noise floors) of the robust loss used with multiple shooting.
pub const ROBUST_SCALE: f64 = 3.0;

/// A nominal error above this many noise floors (combined held-out RMS) is a
/// mismatch, explained or not.
pub const SIGNIFICANCE: f64 = 4.0;

/// The most, in tolerances of any declared parameter, that the verdict's
/// split-friction check may move the declared model of an open-loop recording and
/// still veto: the tolerances are bounds, and under the unit Gaussian prior two of
/// them are already rare.
pub const PLAUSIBLE_NUISANCE: f64 = 2.0;

/// A nominal error above this many noise floors is a mismatch when an effect
/// explains it on the held-out part (the floor is an estimate: a perfect model's
/// replay scores about 1-2.5 of them).
pub const EXPLAINABLE: f64 = 1.2;

/// The most a right model's replay misses by, in the floors measured about it: a
/// perfect model's replay scores about 1-2.5 of them (the generator's clean gantry
/// with its nuisance, every parameter and effect the truth's: 2.44).
pub const AT_NOISE: f64 = 2.5;

/// Share of an effect's error a fitted correction may leave and still explain it: a
/// fit whose parameters are within a quarter of the truth leaves up to a quarter of
/// the effect's error. A remainder above both this and the significance is a
/// mismatch the vocabulary does not hold (a cogging force that Coulomb friction
/// only halves).
pub const FIT_RESOLUTION: f64 = 0.25;

/// Signals over the whole run, for the figure.
#[derive(Debug, Clone)]
pub struct Traces {
    pub t: Vec<f64>,
    pub signals: Vec<Signal>,
    pub recorded: Vec<Vec<f64>>,
    pub nominal: Vec<Vec<f64>>,
    pub corrected: Vec<Vec<f64>>,
    /// Start of the held-out part (s).
    pub held_out_from_s: f64,
}

/// Everything a diagnosis produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub report: Report,
    pub traces: Traces,
    pub method: Method,
    /// How the experiment was replayed for the findings (`Problem::describe`).
    pub replay: String,
    /// Noise floor per signal (m, rad) of the replay method.
    pub floors: Vec<(Signal, noise::Floor)>,
    /// Noise floor per signal (m, rad) of the errors in the report's `fit`: the
    /// floor of the horizon they are measured on, else the replay method's.
    pub fit_floor: Vec<(Signal, f64)>,
    /// Replays run.
    pub evaluations: usize,
    /// The corrected model's effects.
    pub corrected: Effects,
    /// Every candidate fitted alone: effect, parameters, held-out score (noise-floor
    /// units), best first; the nominal score first of all.
    pub ranking: Vec<(String, BTreeMap<String, f64>, f64)>,
}

/// Diagnose a recording against the rig `base` (plus the sidecar's overrides);
/// `progress(done, total)` is called as candidate fits finish.
pub fn diagnose(
    rec: &Recording,
    base: &RigParams,
    opts: &Options,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Outcome, DataError> {
    let data = Data::new(rec, base)?;
    let setup = Setup::new(&data, opts);
    let prob = setup.problem(&data);
    let (method, floors, split, n) = (setup.method, setup.floors.clone(), setup.split, data.len());
    let nominal = prob.nominal.clone();
    let ropts = prob.opts;
    let floor_values = prob.floors.clone();
    let cands = candidates::vocabulary(&data);
    let nominal_full = predict(&data, &nominal, method, 0..n, ropts);
    let local = Local::new(&data, &nominal, method, opts, ropts, &floor_values);
    let nominal_local = local.predict(&data, &nominal, &nominal_full, ropts);
    let mut windows = locate::windows(&data, &nominal_local, &local.floors, 8);
    // The candidate fits of the first search, so that a second one (on the shortest
    // horizons, below) counts on from them.
    let fitted = AtomicUsize::new(0);
    let sel = select::search(&prob, &cands, opts.max_effects, &|done, total| {
        fitted.store(total, Ordering::Relaxed);
        progress(done, total)
    });
    // Significant: the nominal model misses by more than the noise allows, or it
    // misses by less but an effect fitted on the training part removes a
    // significant share of the error on the held-out part, which noise cannot do.
    let explains = sel
        .steps
        .first()
        .is_some_and(|s| s.model.score < s.score_before)
        && sel.nominal.score > EXPLAINABLE;
    let (moves, spread) = if prob.horizons.is_empty() {
        let moves = tolerance_moves(&data, &nominal, method, ropts);
        let spread = tolerance_spread(&data, &nominal_full, &moves);
        (moves, spread)
    } else {
        (Vec::new(), Vec::new())
    };
    let verdict_floors: Vec<(Signal, f64)> = noise::verdict_floors(&data, &nominal, method, ropts)
        .iter()
        .enumerate()
        .map(|(i, (s, f))| (*s, f.total().hypot(spread.get(i).copied().unwrap_or(0.0))))
        .collect();
    // On refined horizons the floor already holds the start states' and declared
    // parameters' uncertainty; a whole-run or raw-shooting replay has its own, the
    // declared parameters' spread within their tolerances added (`tolerance_spread`).
    let beyond_noise = if prob.horizons.is_empty() {
        select::combined_score(&sel.nominal.held, &verdict_floors) > opts.significance
    } else {
        sel.nominal.score > opts.significance
    };
    let tolerated = tolerated(&sel, &cands, &nominal.params, opts.significance);
    let within_tolerances = tolerated.is_some();
    let (beyond_noise, explains) = (
        beyond_noise && !within_tolerances,
        explains && !within_tolerances,
    );
    // On refined horizons the declared parameters are also moved apart within their
    // tolerances, as a real rig's are: the declared model's miss is beyond the noise
    // only if it still is with them (a clean run whose positive-direction Coulomb
    // friction is 8 % high, its tolerance, misses by 9.5 floors with the search's
    // nuisance and by 0.5 with them), and below the significance an effect counts
    // only if it takes [`select::SIGNIFICANT_DROP`] of the held-out error with them.
    //
    // Without a controller the check's nuisance is well conditioned, and a fit that
    // needs the declared parameters beyond their tolerances to match is no
    // evidence that they explain the miss: then the check does not veto (the
    // generator's open-loop cart forcing with a 1.12 N force offset, which the
    // check took up by moving the friction's two directions apart by 4 tolerances
    // and the cart mass by 3.5). Each coefficient counts on its own: a split of 1.9
    // tolerances on top of a common move of 0.4 moves one direction's viscous
    // friction by 2.9 (the generator's cart forcing with a -0.55 N force offset and
    // its nuisance, 51 floors brought down to 1.8 so). With the controller in the
    // loop the linearised nuisance is ill-conditioned (14-94 tolerances on clean
    // generated runs), so there the check always counts.
    let moved_apart = (!prob.horizons.is_empty() && (beyond_noise || explains))
        .then(|| {
            let hs = split_horizons(&data, &setup, &prob.nominal);
            let preds = prob.predict_on(&hs, &prob.nominal);
            let counts = data.controller.is_some()
                || hs.iter().zip(&preds).all(|(h, p)| {
                    let nu = h.nuisance(&data, p, prob.train.clone());
                    horizons::parameter_moves(&nu, horizons::Basis::SplitFriction)
                        .iter()
                        .all(|m| m.abs() <= PLAUSIBLE_NUISANCE)
                });
            let before = select::horizons_score(&prob.held_from(&hs, &preds), &hs);
            counts.then_some((hs, before))
        })
        .flatten();
    let beyond_noise = beyond_noise
        && moved_apart
            .as_ref()
            .is_none_or(|(_, s)| *s > opts.significance);
    // With them at the noise there is nothing left to explain: an effect's share of
    // a miss below the floor is a share of noise (that clean run's force offset of
    // -0.11 N took 43 % of the 0.5 floors).
    let explains = explains && moved_apart.as_ref().is_none_or(|(_, s)| *s > EXPLAINABLE);
    // A whole-run or raw-shooting replay fits no nuisance: there the declared
    // parameters are fitted within their tolerances for the check (a clean cart
    // alone whose mass is 1.6 % off, within its 2 %, was taken for a mass error).
    let explains = explains
        && (beyond_noise
            || sel.steps.first().is_some_and(|first| {
                let model = prob.model(&cands, &first.model.terms);
                let (before, after) = match &moved_apart {
                    Some((hs, before)) => (*before, score_on(&prob, hs, &model)),
                    // Refined horizons whose check did not count: the search's own
                    // held-out scores.
                    None if !prob.horizons.is_empty() => (sel.nominal.score, first.model.score),
                    None => {
                        let p = predict(&data, &model, method, 0..n, ropts);
                        let within = WithinTolerances::new(&prob, &nominal_full, &moves);
                        (within.score(&nominal_full), within.score(&p))
                    }
                };
                after <= before * (1.0 - select::SIGNIFICANT_DROP)
            }));
    let significant = beyond_noise || explains;
    // Explained only when the corrected model is down near the floor, or leaves no
    // more than a fit's own resolution of the error: a larger remainder is a
    // mismatch the vocabulary leaves, whatever share a candidate removed.
    let verdict = match sel.steps.last() {
        _ if !significant => Verdict::NoSignificantMismatch,
        Some(s)
            if s.model.score <= opts.significance
                || s.model.score <= FIT_RESOLUTION * sel.nominal.score =>
        {
            Verdict::Explained
        }
        _ => Verdict::Unexplained,
    };
    let mut evaluations = sel.evaluations;
    let again = (verdict == Verdict::Unexplained)
        .then(|| {
            let before = fitted.load(Ordering::Relaxed);
            search_shortest(&data, &setup, &cands, opts, &|done, total| {
                progress(before + done, before + total)
            })
        })
        .flatten();
    let (prob, sel, verdict) = match again {
        Some((short, again, explained)) => {
            evaluations += again.evaluations;
            if explained {
                (short, again, Verdict::Explained)
            } else {
                (prob, sel, verdict)
            }
        }
        None => (prob, sel, verdict),
    };
    if verdict == Verdict::Unexplained {
        annotate_correlates(&data, &nominal_local, &mut windows);
    }
    let findings = if significant {
        let mut f = findings(&prob, &cands, &sel, &windows);
        tilt_for_offsets(&prob, &cands, &sel, &mut f);
        f
    } else {
        Vec::new()
    };
    let final_model = match (significant, sel.steps.last()) {
        (true, Some(s)) => s.model.clone(),
        _ => sel.nominal.clone(),
    };
    let corrected_model = prob.model(&cands, &final_model.terms);
    let replay = prob.describe();
    let corrected_full = predict(&data, &corrected_model, method, 0..n, ropts);
    let shown = shown_horizon(&prob, &corrected_model);
    let (before, after) = match shown {
        Some(h) => (
            named_errors(&prob.held_on(h, &prob.nominal)),
            named_errors(&prob.held_on(h, &corrected_model)),
        ),
        None => (
            named_errors(&sel.nominal.held),
            named_errors(&final_model.held),
        ),
    };
    let fit_floor: Vec<(Signal, f64)> = match shown {
        Some(h) => h.floors.clone(),
        None => floors.iter().map(|(s, f)| (*s, f.total())).collect(),
    };
    let fit = Fit {
        before,
        after,
        held_out: true,
        horizon_s: shown.map(|h| round_sig(h.samples as f64 * data.dt)),
    };
    let remaining = (verdict == Verdict::Unexplained).then(|| report::Remaining {
        floors: round_sig(final_model.score),
        nominal_floors: round_sig(sel.nominal.score),
        removed: round_sig(
            (1.0 - final_model.score / sel.nominal.score.max(1e-12)).clamp(0.0, 1.0),
        ),
        windows: {
            let c = local.predict(&data, &corrected_model, &corrected_full, ropts);
            let mut w = locate::windows(&data, &c, &local.floors, 4);
            annotate_correlates(&data, &c, &mut w);
            w
        },
    });
    let report = Report {
        verdict,
        mismatch: if significant { windows } else { Vec::new() },
        diagnosis: findings,
        fit,
        residual_analysis: resid::analyse(&data, &nominal_full),
        horizons: horizon_ladder(&data, &nominal, &setup, opts),
        remaining,
        // (Such an effect leaves nothing significant: the verdict is then always
        // `no_significant_mismatch`.)
        within_tolerances: tolerated,
        input: data.adjustments.clone(),
    };
    let traces = traces(&data, &nominal_full, &corrected_full, split);
    let mut ranking = vec![("nominal".to_string(), BTreeMap::new(), sel.nominal.score)];
    for e in &sel.singles {
        if let Some(t) = e.terms.last() {
            let c = &cands[t.candidate];
            ranking.push((c.effect.to_string(), named(c, &t.values), e.score));
        }
    }
    Ok(Outcome {
        report,
        traces,
        method,
        replay,
        floors,
        fit_floor,
        evaluations: evaluations + 4,
        corrected: corrected_model.effects,
        ranking,
    })
}

/// The first effect, when it is no larger than the declared parameters within
/// their tolerances could make it (a force offset of 0.08 N beside a Coulomb
/// level of 1.8 N held to 8 %) and leaves no miss beyond the `significance`: it
/// shows the miss to be those tolerances, what the linearised moves of the floor
/// and of the split check leave of them where the cart sticks and slips (the
/// generator's clean runs with nuisance: a closed-loop gantry's 6 floors down to
/// 1.4 by a 0.12 N dead zone, an inverted rod's 2.0 down to 1.0 by a 0.08 N
/// offset).
fn tolerated(
    sel: &Selection,
    cands: &[Candidate],
    declared: &RigParams,
    significance: f64,
) -> Option<report::Tolerated> {
    let first = sel.steps.first()?;
    let t = first.model.terms.last()?;
    let c = &cands[t.candidate];
    (first.model.score <= significance && candidates::within_tolerances(c, &t.values, declared))
        .then(|| report::Tolerated {
            effect: c.effect.to_string(),
            parameters: named(c, &t.values),
            floors: round_sig(first.model.score),
            nominal_floors: round_sig(sel.nominal.score),
        })
}

/// The search again on the ladder's shortest horizons, where they are not the ones
/// already searched: its problem, its selection and whether it explains the mismatch
/// ([`explained_on_short`]).
fn search_shortest<'a>(
    data: &'a Data,
    setup: &Setup,
    cands: &[Candidate],
    opts: &Options,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Option<(Problem<'a>, Selection, bool)> {
    if setup.short.is_empty() || setup.short == setup.used {
        return None;
    }
    let short = setup.problem_on(data, &setup.short);
    let again = select::search(&short, cands, opts.max_effects, progress);
    let explained = explained_on_short(data, setup, &short, cands, &again);
    Some((short, again, explained))
}

/// Whether a search on the shortest horizons explains what the most telling ones
/// left: the declared model misses there beyond the noise a perfect model's replay
/// shows ([`EXPLAINABLE`]), and the corrected model is down at the noise of its own
/// replay ([`AT_NOISE`]): the horizons built again about it, their floors measured
/// with it. An effect that makes the loop less damped makes its replay more
/// sensitive to the start states than the declared model's, and the declared
/// model's floor too narrow for it (the generator's inverted rod with a 24 ms lag:
/// the true lag 2.3 floors on the 0.25 s horizons, 1.8 on its own). The noise, not
/// merely the significance: on a quarter of a second a mismatch has had little time
/// to grow, and physics outside the vocabulary must not pass for an effect by a
/// short horizon's smaller miss.
fn explained_on_short(
    data: &Data,
    setup: &Setup,
    prob: &Problem,
    cands: &[Candidate],
    sel: &Selection,
) -> bool {
    let Some(last) = sel.steps.last() else {
        return false;
    };
    if sel.nominal.score <= EXPLAINABLE {
        return false;
    }
    let model = prob.model(cands, &last.model.terms);
    let own: Vec<Horizon> = prob
        .horizons
        .par_iter()
        .map(|h| h.about(data, &model, setup.opts))
        .collect();
    score_on(prob, &own, &model) <= AT_NOISE
}

/// The replay method, noise floors and train/held-out split of a recording.
#[derive(Debug, Clone)]
pub struct Setup {
    pub method: Method,
    pub floors: Vec<(Signal, noise::Floor)>,
    /// First held-out sample.
    pub split: usize,
    pub opts: Opts,
    pub stride: usize,
    /// With multiple shooting: the ladder of horizons, start states and declared
    /// parameters refined on each (empty for a whole-run replay).
    pub ladder: Vec<Horizon>,
    /// The ladder's horizons the fits and comparisons use (indices).
    pub used: Vec<usize>,
    /// The ladder's shortest horizons the fits may use (indices), where a search
    /// that leaves a mismatch on `used` looks again ([`horizons::shortest`]).
    pub short: Vec<usize>,
    /// The ladder's horizon lengths (samples) and its training split, a multiple
    /// of the longest (`horizons::ladder`), whether the ladder is built or not.
    pub rungs: (Vec<usize>, usize),
}

impl Setup {
    pub fn new(data: &Data, opts: &Options) -> Self {
        let nominal = nominal_model(data);
        let ropts = Opts {
            substeps: opts.substeps.max(1),
            ..Opts::default()
        };
        let (method, floors) = choose_method(data, &nominal, opts, ropts);
        let n = data.len();
        let horizon = match method {
            Method::Shooting { horizon, .. } => horizon,
            _ => 1,
        };
        let fraction = opts.train_fraction.clamp(0.2, 0.9);
        let split = (((fraction * n as f64) as usize) / horizon) * horizon;
        let split = split.clamp(horizon.min(n / 2), n - 1);
        let mut setup = Self {
            method,
            floors,
            split,
            opts: ropts,
            stride: (split / opts.points_per_signal.max(1)).max(1),
            ladder: Vec::new(),
            used: Vec::new(),
            short: Vec::new(),
            rungs: horizons::ladder(data, fraction),
        };
        if opts.refined_horizons && matches!(method, Method::Shooting { .. }) {
            let (hs, split) = setup.rungs.clone();
            let stride = (split / opts.points_per_signal.max(1)).max(1);
            // In a closed loop the controller answers a plant's mismatch and hides
            // much of it; the recorded command replayed open loop over the same
            // segments shows the plant's input-output relation directly (the direct
            // approach to closed-loop identification, Ljung, System Identification,
            // 2nd ed., sec. 13.4).
            let closed = data.controller.is_some();
            let open: Vec<usize> = hs
                .iter()
                .copied()
                .filter(|&h| {
                    let s = h as f64 * data.dt;
                    closed
                        && (horizons::SHORTEST_USED_S - 1e-9..=horizons::LONGEST_OPEN_S + 1e-9)
                            .contains(&s)
                })
                .collect();
            let rungs = |samples: &[usize], c: bool| {
                Horizon::rungs(data, &nominal, samples, (split, stride), ropts, c)
            };
            let (mut ladder, open) = rayon::join(|| rungs(&hs, closed), || rungs(&open, false));
            ladder.extend(open);
            setup.ladder = ladder;
            setup.used = horizons::used(&setup.ladder, data.dt);
            setup.short = horizons::shortest(&setup.ladder, data.dt);
        }
        setup
    }

    /// The fitting problem on `data`.
    pub fn problem<'a>(&self, data: &'a Data) -> Problem<'a> {
        self.problem_on(data, &self.used)
    }

    /// The fitting problem on `data`, compared on the ladder's horizons `used`.
    pub fn problem_on<'a>(&self, data: &'a Data, used: &[usize]) -> Problem<'a> {
        Problem {
            data,
            nominal: nominal_model(data),
            method: self.method,
            floors: self.floors.iter().map(|(s, f)| (*s, f.total())).collect(),
            train: 0..self.split,
            held: self.split..data.len(),
            opts: self.opts,
            stride: self.stride,
            robust: matches!(self.method, Method::Shooting { .. }).then_some(ROBUST_SCALE),
            horizons: used.iter().map(|&i| self.ladder[i].clone()).collect(),
        }
    }
}

/// The declared model, no effect.
pub fn nominal_model(data: &Data) -> Model {
    Model {
        params: data.params.clone(),
        effects: Effects::default(),
    }
}

/// Replay method: the whole-run replay of a closed loop unless the nominal model's
/// replay is itself too sensitive to quantisation (an unstable or chaotic loop),
/// and multiple shooting for those and for every open-loop recording.
fn choose_method(
    data: &Data,
    nominal: &Model,
    opts: &Options,
    ropts: Opts,
) -> (Method, Vec<(Signal, noise::Floor)>) {
    let closed = data.controller.is_some();
    // Nothing pulls an open-loop replay back to the recording, as a stable loop's
    // feedback does: replayed over the whole run, a cart integrates its force twice,
    // so a start-velocity error grows linearly and every stick or breakaway the
    // model times differently shifts the rest of the run (an independent axis
    // drifted 0.16 m); a swinging rod's phase drifts with its inertia and length
    // off within their tolerances. From estimated states, with the declared
    // parameters fitted within their tolerances (`horizons`), each segment carries
    // only its own.
    if closed {
        let floors = noise::floors(data, nominal, Method::ClosedLoop, ropts);
        let chaotic = floors
            .iter()
            .any(|(_, f)| f.sensitivity().is_nan() || f.sensitivity() > noise::CHAOTIC);
        if !chaotic {
            return (Method::ClosedLoop, floors);
        }
    }
    let method = Method::Shooting {
        horizon: shooting_samples(data, opts),
        closed,
    };
    (method, noise::floors(data, nominal, method, ropts))
}

/// With the rod on, a track tilt `a` is an encoder offset `-a` together with a force
/// offset `-M g sin a` on the cart (seed eq. 1 with the tilt, `rt_loop::plant`: the
/// rod's gravity torque acts on `theta + a`, the cart feels `-M g sin a`; the two
/// differ only in the coupling's `cos theta`, by `a theta`). Both offsets found are
/// then also a tilt beside another force offset: the tilt joins the encoder offset's
/// alternatives, with the pair's improvement, when that pair replays the held-out
/// part as well (within [`select::LOOK_ALIKE`]).
fn tilt_for_offsets(
    prob: &Problem,
    cands: &[Candidate],
    sel: &Selection,
    findings: &mut [Finding],
) {
    let Some((tilt, a, beside)) = sel
        .steps
        .last()
        .and_then(|l| equivalent_tilt(prob, cands, l))
    else {
        return;
    };
    let Some(f) = findings
        .iter_mut()
        .find(|f| f.effect == "angle_sensor_offset")
    else {
        return;
    };
    f.evidence.push_str(&format!(
        " With the force offset found beside it, this encoder offset is also a track tilt \
         of {} rad beside a force offset of {} N: a tilt both turns the rod's rest angle \
         from the track's normal and pulls the cart with M g sin(angle).",
        report::fmt_num(a),
        report::fmt_num(beside)
    ));
    // A tilt fitted alone as the encoder offset's look-alike gives way to the pair's
    // equivalent, and so does the experiment that would separate the two alone.
    f.alternatives.retain(|x| x.effect != "track_tilt");
    f.alternatives.push(Alternative {
        effect: "track_tilt".into(),
        parameters: named(&cands[tilt], &[a]),
        improvement: f.improvement,
    });
    let alone = separating_experiment("angle_sensor_offset", "track_tilt", prob.data);
    let mut texts: Vec<String> = f
        .separating_experiment
        .take()
        .map(|e| e.split(" | ").map(str::to_string).collect())
        .unwrap_or_default();
    texts.retain(|e| Some(e) != alone.as_ref());
    texts.push(candidates::TILT_BESIDE_OFFSETS.to_string());
    f.separating_experiment = Some(texts.join(" | "));
}

/// The tilt (its candidate, angle (rad) and the force offset (N) beside it) that
/// the final model's encoder and force offsets are, if that pair replays the
/// held-out part as well as they do.
fn equivalent_tilt(
    prob: &Problem,
    cands: &[Candidate],
    last: &select::Step,
) -> Option<(usize, f64, f64)> {
    let found: Vec<&str> = last
        .model
        .terms
        .iter()
        .map(|t| cands[t.candidate].effect)
        .collect();
    // (A tilt found as well leaves no pair to read as one.)
    if found.contains(&"track_tilt")
        || !candidates::alike_beside("angle_sensor_offset", "track_tilt", &found, prob.data)
    {
        return None;
    }
    let tilt = cands.iter().position(|c| c.effect == "track_tilt")?;
    let offset = found.iter().position(|e| *e == "angle_sensor_offset")?;
    let force = found.iter().position(|e| *e == "force_offset")?;
    let p = &prob.data.params;
    let a = -last.model.terms[offset].values[0];
    let mut terms = last.model.terms.clone();
    terms[offset] = select::Term {
        candidate: tilt,
        values: vec![a],
    };
    terms[force].values[0] += p.total_mass() * p.g * a.sin();
    let in_box = |t: &select::Term| {
        cands[t.candidate]
            .params
            .iter()
            .zip(&t.values)
            .all(|(q, x)| (q.lo..=q.hi).contains(x))
    };
    if !terms.iter().all(in_box) {
        return None;
    }
    let (_, score, _) = prob.held_out(&prob.model(cands, &terms));
    // (A diverged replay's NaN score is no match either.)
    let matches = score <= last.model.score * (1.0 + select::LOOK_ALIKE);
    matches.then(|| (tilt, a, terms[force].values[0]))
}

/// The base horizon of multiple shooting (samples).
fn shooting_samples(data: &Data, opts: &Options) -> usize {
    ((opts.shooting_horizon_s / data.dt).round() as usize).max(10)
}

/// The replay the mismatch is located on: short predictions from the measured
/// states. A whole-run replay that departs at a rough spot stays off for the rest of
/// the run, and its windows would cover all of it (an independent simulator's cart
/// with a 2 cm bump, `tests/data/edge/cart_bump_e09`: one window, 97 % of the run);
/// a short prediction misses only where the model does.
struct Local {
    /// Its own method, where the replay method is not already local.
    own: Option<Method>,
    /// Noise floor per signal (m, rad) of that replay.
    floors: Vec<(Signal, f64)>,
}

impl Local {
    fn new(
        data: &Data,
        nominal: &Model,
        method: Method,
        opts: &Options,
        ropts: Opts,
        floors: &[(Signal, f64)],
    ) -> Self {
        match method {
            Method::ClosedLoop => {
                let own = Method::Shooting {
                    horizon: shooting_samples(data, opts),
                    closed: true,
                };
                let floors = noise::floors(data, nominal, own, ropts)
                    .iter()
                    .map(|(s, f)| (*s, f.total()))
                    .collect();
                Local {
                    own: Some(own),
                    floors,
                }
            }
            _ => Local {
                own: None,
                floors: floors.to_vec(),
            },
        }
    }

    /// `model`'s local replay: `full`, its replay by the replay method, where that
    /// is already local.
    fn predict<'a>(
        &self,
        data: &Data,
        model: &Model,
        full: &'a Prediction,
        ropts: Opts,
    ) -> Cow<'a, Prediction> {
        match self.own {
            Some(m) => Cow::Owned(predict(data, model, m, 0..data.len(), ropts)),
            None => Cow::Borrowed(full),
        }
    }
}

fn named_errors(held: &[(Signal, f64)]) -> BTreeMap<String, f64> {
    held.iter()
        .map(|(s, v)| (s.name().to_string(), round_sig(*v)))
        .collect()
}

/// The declared model's replays over the run with each declared parameter moved
/// by its tolerance on its own (and the cart friction's split moves,
/// [`horizons::Basis::SplitFriction`]).
fn tolerance_moves(data: &Data, nominal: &Model, method: Method, o: Opts) -> Vec<Prediction> {
    let n = data.len();
    horizons::nuisance_models(data, nominal, horizons::Basis::SplitFriction)
        .par_iter()
        .map(|m| predict(data, m, method, 0..n, o))
        .collect()
}

/// How far the whole-run replay `base` moves, per signal (RMS, m or rad), with the
/// declared parameters moved within their tolerances (`moved`, from
/// [`tolerance_moves`]), in quadrature: what a rig whose parameters sit anywhere
/// within them may miss by. The refined horizons fit that nuisance; a whole-run
/// replay does not, so its verdict counts it in the floor.
fn tolerance_spread(data: &Data, base: &Prediction, moved: &[Prediction]) -> Vec<f64> {
    data.signals()
        .into_iter()
        .map(|s| {
            let ss: f64 = moved
                .iter()
                .map(|p| noise::rms_difference(base, p, s).powi(2))
                .filter(|v| v.is_finite())
                .sum();
            ss.sqrt()
        })
        .collect()
}

/// The declared parameters fitted within their tolerances on the training part of
/// a whole-run replay: each move of [`tolerance_moves`] linearised about the
/// declared replay `base` (`p + sum_i nu_i (moved_i - base)`), `nu` the
/// least-squares fit over the training samples inside the box `|nu_i| <= 1`
/// ([`fit::in_unit_box`]; the tolerance is a bound, not a deviation: a rig's
/// parameters lie anywhere within it). The normal matrix depends on the moves
/// alone, so it is built once for every replay scored.
struct WithinTolerances<'a> {
    prob: &'a Problem<'a>,
    base: &'a Prediction,
    moved: &'a [Prediction],
    normal: DMatrix<f64>,
}

impl<'a> WithinTolerances<'a> {
    fn new(prob: &'a Problem<'a>, base: &'a Prediction, moved: &'a [Prediction]) -> Self {
        let mut normal = DMatrix::<f64>::zeros(moved.len(), moved.len());
        let mut c = DVector::<f64>::zeros(moved.len());
        for &(s, f) in &prob.floors {
            for k in prob.data.recorded(prob.train.clone(), prob.stride) {
                if Self::moves_at(base, moved, k, s, f, &mut c) {
                    normal += &c * c.transpose();
                }
            }
        }
        Self {
            prob,
            base,
            moved,
            normal,
        }
    }

    /// See [`WithinTolerances::moves_at`].
    fn columns(&self, k: usize, s: Signal, f: f64, c: &mut DVector<f64>) -> bool {
        Self::moves_at(self.base, self.moved, k, s, f, c)
    }

    /// The differences `moved - base` at sample `k` of signal `s`, in units of `f`,
    /// into `c`; false where any is not finite.
    fn moves_at(
        base: &Prediction,
        moved: &[Prediction],
        k: usize,
        s: Signal,
        f: f64,
        c: &mut DVector<f64>,
    ) -> bool {
        let Some(&b) = base.signal(s).get(k) else {
            return false;
        };
        for (ci, m) in c.iter_mut().zip(moved) {
            match m.signal(s).get(k) {
                Some(&v) if (v - b).is_finite() => *ci = (v - b) / f,
                _ => return false,
            }
        }
        true
    }

    /// The held-out score (floors) of the replay `p` with the tolerances fitted.
    fn score(&self, p: &Prediction) -> f64 {
        let prob = self.prob;
        let data = prob.data;
        let mut c = DVector::<f64>::zeros(self.moved.len());
        let residual = |k: usize, s: Signal, f: f64| -> Option<f64> {
            let r = (p.signal(s).get(k)? - data.signal(s)[k]) / f;
            r.is_finite().then_some(r)
        };
        let mut b = DVector::<f64>::zeros(self.moved.len());
        for &(s, f) in &prob.floors {
            for k in prob.data.recorded(prob.train.clone(), prob.stride) {
                if let Some(r) = residual(k, s, f) {
                    if self.columns(k, s, f, &mut c) {
                        b += &c * r;
                    }
                }
            }
        }
        let nu = fit::in_unit_box(&self.normal, &b);
        let held: Vec<(Signal, f64)> = prob
            .floors
            .iter()
            .map(|&(s, f)| {
                let (mut ss, mut cnt) = (0.0, 0usize);
                for k in prob.data.recorded(prob.held.clone(), 1) {
                    match residual(k, s, f) {
                        Some(r) if self.columns(k, s, f, &mut c) => {
                            let e = r + c.dot(&nu);
                            ss += e * e;
                            cnt += 1;
                        }
                        _ => ss = f64::INFINITY,
                    }
                }
                (s, (ss / cnt.max(1) as f64).sqrt() * f)
            })
            .collect();
        prob.score(&held)
    }
}

/// The search's used horizons again, the nuisance also moving the cart friction's
/// directions and parts apart ([`horizons::Basis::SplitFriction`]). The search's
/// own nuisance moves each friction coefficient with the others, while a rig's
/// tolerances move each on its own: a clean run's friction off within its
/// tolerance then passes for a force offset, a gain or a Coulomb friction (the
/// generator's clean runs with nuisance: 1 in 6 called clean with the search's
/// nuisance).
fn split_horizons(data: &Data, setup: &Setup, nominal: &Model) -> Vec<Horizon> {
    setup
        .used
        .par_iter()
        .map(|&i| {
            setup.ladder[i].widened(data, nominal, setup.opts, horizons::Basis::SplitFriction)
        })
        .collect()
}

/// A model's held-out score (floors, RMS over the horizons) on `horizons`.
fn score_on(prob: &Problem, horizons: &[Horizon], model: &Model) -> f64 {
    let per = prob.held_on_all(horizons, model);
    select::horizons_score(&per, horizons)
}

/// The horizon the report's errors are shown on: of the horizons the fits compared,
/// the one on which the corrected model lowers the training error most (where the
/// effect stands out), chosen on the training part so that the held-out figures
/// stay honest.
fn shown_horizon<'a>(prob: &'a Problem, model: &Model) -> Option<&'a Horizon> {
    let cost = |h: &Horizon, m: &Model| -> f64 {
        prob.horizon_residuals(h, m).iter().map(|v| v * v).sum()
    };
    prob.horizons
        .par_iter()
        .map(|h| (h, cost(h, model) / cost(h, &prob.nominal).max(1e-12)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(h, _)| h)
}

fn named(c: &Candidate, v: &[f64]) -> BTreeMap<String, f64> {
    c.named(v)
        .parameters
        .into_iter()
        .map(|(k, v)| (k, round_sig(v)))
        .collect()
}

/// The report's ranked findings, one per accepted step of the greedy search.
fn findings(
    prob: &Problem,
    cands: &[Candidate],
    sel: &Selection,
    windows: &[Window],
) -> Vec<Finding> {
    let dt = prob.data.dt;
    let (t_split, t_end) = (prob.held.start as f64 * dt, prob.data.duration());
    let replay = prob.describe();
    let mut out = Vec::new();
    for (i, step) in sel.steps.iter().enumerate() {
        let Some(term) = step.model.terms.last() else {
            continue;
        };
        // The values of the final joint fit: a later effect refitted with this one
        // corrects what this one absorbed of it when fitted alone.
        let term = sel
            .steps
            .last()
            .and_then(|s| s.model.terms.iter().find(|t| t.candidate == term.candidate))
            .unwrap_or(term);
        let c = &cands[term.candidate];
        let improvement = (1.0 - step.model.score / step.score_before.max(1e-12)).clamp(0.0, 1.0);
        let before = if i == 0 {
            &sel.nominal
        } else {
            &sel.steps[i - 1].model
        };
        let held = before
            .held
            .iter()
            .zip(&step.model.held)
            .map(|((s, a), (_, b))| match s {
                Signal::X => format!("x {:.3} -> {:.3} mm", a * 1e3, b * 1e3),
                Signal::Theta => format!("theta {:.2} -> {:.2} mrad", a * 1e3, b * 1e3),
            })
            .collect::<Vec<_>>()
            .join(", ");
        let meanings = c
            .params
            .iter()
            .zip(&term.values)
            .map(|(p, v)| format!("{} = {} ({})", p.name, report::fmt_num(*v), p.meaning))
            .collect::<Vec<_>>()
            .join("; ");
        let mut notes: Vec<&str> = windows.iter().map(|w| w.note.as_str()).collect();
        notes.sort();
        notes.dedup();
        let located = if windows.is_empty() {
            String::new()
        } else {
            format!(
                " The nominal model misses in {} window(s): {}.",
                windows.len(),
                notes.join("; ")
            )
        };
        let evidence = format!(
            "{}: {meanings}. Fitted by Levenberg-Marquardt on 0-{t_split:.1} s; on the held-out \
             {t_split:.1}-{t_end:.1} s: {held} ({replay}).{located}",
            c.meaning,
        );
        let alternatives: Vec<Alternative> = step
            .alternatives
            .iter()
            .filter_map(|a| {
                let t = a.terms.last()?;
                let ac = &cands[t.candidate];
                Some(Alternative {
                    effect: ac.effect.to_string(),
                    parameters: named(ac, &t.values),
                    improvement: round_sig(
                        (1.0 - a.score / step.score_before.max(1e-12)).clamp(0.0, 1.0),
                    ),
                })
            })
            .collect();
        let separating = if alternatives.is_empty() {
            None
        } else {
            let list: Vec<String> = alternatives
                .iter()
                .map(|a| {
                    separating_experiment(c.effect, &a.effect, prob.data).unwrap_or_else(|| {
                        format!(
                            "{} vs {}: an experiment of another kind (open-loop forcing, free \
                             decay, or a closed loop with the rod removed) on the same rig",
                            c.effect, a.effect
                        )
                    })
                })
                .collect();
            // One text per distinct experiment: look-alikes that the same experiment
            // separates share it.
            let mut seen: Vec<String> = Vec::new();
            for e in list {
                if !seen.contains(&e) {
                    seen.push(e);
                }
            }
            Some(seen.join(" | "))
        };
        out.push(Finding {
            effect: c.effect.to_string(),
            parameters: named(c, &term.values),
            evidence,
            improvement: round_sig(improvement),
            alternatives,
            separating_experiment: separating,
        });
    }
    out
}

/// For an unexplained mismatch: what each signal's residual correlates with.
fn annotate_correlates(data: &Data, nominal: &Prediction, windows: &mut [Window]) {
    for s in data.signals() {
        let c = locate::correlates(data, nominal, s);
        let text = c
            .iter()
            .map(|(name, r)| format!("{name} (r = {r:.2})"))
            .collect::<Vec<_>>()
            .join(", ");
        for w in windows.iter_mut().filter(|w| w.signal == s.name()) {
            w.note = format!("{}; the residual correlates with {text}", w.note);
        }
    }
}

fn traces(data: &Data, nominal: &Prediction, corrected: &Prediction, split: usize) -> Traces {
    let signals = data.signals();
    Traces {
        t: data.t.clone(),
        recorded: signals.iter().map(|s| data.signal(*s).to_vec()).collect(),
        nominal: signals
            .iter()
            .map(|s| nominal.signal(*s).to_vec())
            .collect(),
        corrected: signals
            .iter()
            .map(|s| corrected.signal(*s).to_vec())
            .collect(),
        signals,
        held_out_from_s: split as f64 * data.dt,
    }
}

/// The ladder of horizons with their measured floors and the declared model's
/// held-out error on each (the report's `horizons`).
fn horizon_ladder(
    data: &Data,
    nominal: &Model,
    setup: &Setup,
    opts: &Options,
) -> Vec<report::HorizonFloor> {
    let (hs, split) = &setup.rungs;
    let stride = (split / opts.points_per_signal.max(1)).max(1);
    let built: Vec<Horizon> = if setup.ladder.is_empty() {
        hs.par_iter()
            .map(|&h| Horizon::new(data, nominal, h, *split, stride, setup.opts))
            .collect()
    } else {
        setup.ladder.clone()
    };
    built
        .par_iter()
        .map(|hz| {
            let e = &hz.nominal_held;
            report::HorizonFloor {
                horizon_s: round_sig(hz.samples as f64 * data.dt),
                floor: hz
                    .floors
                    .iter()
                    .map(|(s, f)| (s.name().to_string(), round_sig(*f)))
                    .collect(),
                nominal: data
                    .signals()
                    .iter()
                    .zip(e)
                    .map(|(s, v)| (s.name().to_string(), round_sig(*v)))
                    .collect(),
                drive: if hz.closed() {
                    "controller"
                } else {
                    "recorded_command"
                }
                .into(),
            }
        })
        .collect()
}
