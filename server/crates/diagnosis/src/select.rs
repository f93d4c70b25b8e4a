//! Model selection: every candidate fitted on the training part, compared on the
//! held-out part with a penalty for extra parameters; effects added greedily while
//! the held-out error keeps falling significantly; look-alikes (candidates the
//! held-out data cannot tell from the best) reported with the experiment that would
//! separate them.

use super::candidates::{apply, structural_look_alike, Candidate, Param};
use super::data::{Data, Signal};
use super::fit::{fit, Budget, Grid, EXTRA_STARTS};
use super::horizons::{all_segments, predict_sharing, Donor, Horizon};
use super::noise::rms_error;
use super::replay::{predict, predict_segments, Method, Model, Opts, Prediction};
use super::report::round_sig;
use rayon::prelude::*;
use std::ops::Range;

/// Held-out score multiplier per fitted parameter: a candidate must buy each extra
/// parameter with this fraction of error.
pub const PARAMETER_PENALTY: f64 = 0.03;
/// Fractional drop of the held-out score an added effect must bring.
pub const SIGNIFICANT_DROP: f64 = 0.25;
/// Fractional drop below the greedy search's final held-out score that a search
/// from the first round's runner-up must bring, with more effects, to replace it
/// ([`search`]): at least two fifths of what the greedy search left. Two effects
/// can together mimic one of the vocabulary, or share a cable's error, to within a
/// third of it (the generator's inverted loop with a track tilt: an angle offset
/// and a force offset, 30 % below the tilt alone); a look-alike first effect that
/// took part of a second one's error leaves more (45-84 % on the generator's
/// pairs; the least, its inverted loop with a 0.83 force gain and 2.4 N of Coulomb
/// friction and its nuisance: the friction alone at 3.3 N, the pair 45 % below it).
pub const BRANCH_DROP: f64 = 0.4;
/// Candidates within this fraction of the best penalised score are look-alikes.
pub const LOOK_ALIKE: f64 = 0.10;

/// Held-out score (floors) below which the search stops: the model is down at
/// the noise, and nothing is left to explain. One floor, not more: a small effect
/// beside a large one can leave the first alone at 1.1 floors (a free decay's air
/// drag of 1.9e-4 N m s^2/rad^2 beside a 30 mrad tilt, 0.72 with both).
pub const AT_FLOOR: f64 = 1.0;
/// Candidates of a later round on a whole-run replay refitted jointly with the
/// effects already chosen: all of them (more than the vocabulary holds). Ranked by their lone fits on top of
/// the chosen effects, the right second effect can rank low: a gain error behind a
/// Coulomb friction whose Stribeck excess took part of it (an independent
/// simulator's cart run, tests/data/edge/cart_gain_coulomb_e14) explained little
/// alone and most jointly.
pub const BEAM: usize = 16;
/// Candidates of a later round on refined horizons fitted jointly with the effects
/// already chosen, the best of the screen (one step each from its first-round
/// values, after a scan where [`Problem::screen`] needs one): enough for the chosen
/// one and its look-alikes.
pub const SCREENED: usize = 4;
/// Fraction of the training cost that the best of a later round's screen must
/// take off the effects already chosen for the round to go on to its joint fits.
/// Below it no candidate's step even starts down, and nothing has come of such a
/// round: on the edge set and the generator's cases, the rounds that added an
/// effect had screens taking 13-55 % off, the others from 13 % down to none (the
/// screen's best can be a weak start: a joint fit turned a 13 % screen into an
/// 86 % held-out drop), and a third round on inverted_lag_offset_e08, a quarter of
/// its time, screened 5 % worse than the two effects alone.
pub const SCREEN_GAIN: f64 = 0.02;
/// Levenberg-Marquardt iterations of a joint fit of a later round.
pub const JOINT_ITERATIONS: usize = 6;
/// Factor by which a joint fit first widens the robust loss's scale
/// ([`Problem::fit_joint`]).
pub const GRADUATION: f64 = 10.0;
/// Candidates within this fraction of the best are a tie the prior breaks.
pub const TIE: f64 = 0.02;

/// RMS error per signal (m, rad).
pub type SignalErrors = Vec<(Signal, f64)>;

/// The fitting problem: data, nominal model, replay method, floors and the split.
pub struct Problem<'a> {
    pub data: &'a Data,
    pub nominal: Model,
    pub method: Method,
    /// Noise floor of each compared signal (m, rad).
    pub floors: Vec<(Signal, f64)>,
    pub train: Range<usize>,
    pub held: Range<usize>,
    pub opts: Opts,
    /// Residuals are taken every `stride` samples.
    pub stride: usize,
    /// Scale (noise-floor units) of the Cauchy loss that makes the fit robust, or `None` for plain least squares. Short predictions of a
    /// loop with stiction now and then miss a stick-slip event by a few
    /// milliseconds, whatever the model; such samples must not steer the fit.
    pub robust: Option<f64>,
    /// The horizons the fits and comparisons use, start states and declared
    /// parameters refined on each ([`Horizon`]); empty for a whole-run replay.
    pub horizons: Vec<Horizon>,
}

/// Cauchy's loss `c^2 ln(1 + (z/c)^2)`: `z^2` for small residuals, logarithmic for
/// outliers.
#[inline]
pub fn cauchy(z: f64, c: f64) -> f64 {
    c * c * (z / c).powi(2).ln_1p()
}

/// One effect with fitted values.
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    pub candidate: usize,
    pub values: Vec<f64>,
}

/// A model (nominal plus terms) evaluated on the held-out part.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    pub terms: Vec<Term>,
    /// RMS error per signal on the held-out part (m, rad).
    pub held: Vec<(Signal, f64)>,
    /// Held-out RMS in noise-floor units, signals combined.
    pub score: f64,
    /// Training cost (sum of squared normalised residuals).
    pub train_cost: f64,
    pub evaluations: usize,
    /// Held-out RMS per signal on each of the problem's horizons (m, rad).
    pub per_horizon: Vec<Vec<(Signal, f64)>>,
}

impl Evaluated {
    pub fn n_params(&self, cands: &[Candidate]) -> usize {
        self.terms
            .iter()
            .map(|t| cands[t.candidate].params.len())
            .sum()
    }

    pub fn penalised(&self, cands: &[Candidate]) -> f64 {
        self.score * (1.0 + PARAMETER_PENALTY * self.n_params(cands) as f64)
    }
}

impl Problem<'_> {
    /// How this problem replays the experiment, in the report's words: its method,
    /// or the refined horizons it fits and compares on and what drives each.
    pub fn describe(&self) -> String {
        if self.horizons.is_empty() {
            return self.method.describe(self.data.dt);
        }
        let dt = self.data.dt;
        let lengths = |closed: bool| -> Option<String> {
            let s: Vec<String> = self
                .horizons
                .iter()
                .filter(|h| h.closed() == closed)
                .map(|h| round_sig(h.samples as f64 * dt).to_string())
                .collect();
            match s.as_slice() {
                [] => None,
                [one] => Some(one.clone()),
                [rest @ .., last] => Some(format!("{} and {last}", rest.join(", "))),
            }
        };
        let drives: Vec<String> = [
            lengths(true).map(|l| format!("{l} s with the declared controller in the loop")),
            lengths(false).map(|l| format!("{l} s driven by the recorded command")),
        ]
        .into_iter()
        .flatten()
        .collect();
        format!(
            "multiple shooting from start states refined on the recording: predictions over {}",
            drives.join(", and over ")
        )
    }

    /// The descent budget of a candidate's fit. The many valleys that
    /// [`EXTRA_STARTS`] answers come from phase accumulated over a whole-run
    /// replay of an oscillating rod; a refined horizon's segments restart from
    /// fitted states every fraction of a second and accumulate none, so there the
    /// scan's best valley is descended alone, from the vertex of parabolic steps
    /// along its profile.
    pub fn budget(&self) -> Budget {
        let one_valley = !self.horizons.is_empty();
        Budget {
            extra_starts: if one_valley { 0 } else { EXTRA_STARTS },
            parabolic: one_valley,
            ..Budget::default()
        }
    }

    /// The model with `terms` added.
    pub fn model(&self, cands: &[Candidate], terms: &[Term]) -> Model {
        let list: Vec<(&Candidate, &[f64])> = terms
            .iter()
            .map(|t| (&cands[t.candidate], t.values.as_slice()))
            .collect();
        apply(&self.nominal, &list)
    }

    /// Normalised residuals on the training part, every `stride` samples.
    pub fn residuals(&self, model: &Model) -> Vec<f64> {
        self.residuals_with(model, self.robust)
    }

    /// As [`Problem::residuals`], with the Cauchy scale `robust`.
    fn residuals_with(&self, model: &Model, robust: Option<f64>) -> Vec<f64> {
        if !self.horizons.is_empty() {
            return self.horizons_residuals(model, robust);
        }
        let p = predict(self.data, model, self.method, self.train.clone(), self.opts);
        let mut r = Vec::with_capacity(2 * p.x.len() / self.stride + 2);
        for &(s, floor) in &self.floors {
            let (rec, pred) = (self.data.signal(s), p.signal(s));
            let rows = self
                .data
                .recorded(p.start..p.start + pred.len(), self.stride);
            for (q, y) in rows.map(|k| (pred[k - p.start], rec[k])) {
                let v = (q - y) / floor;
                let v = match robust {
                    Some(c) => cauchy(v, c).sqrt().copysign(v),
                    None => v,
                };
                r.push(if v.is_finite() {
                    v.clamp(-1e6, 1e6)
                } else {
                    1e6
                });
            }
        }
        r
    }

    /// Normalised refined residuals of `model` on the training part of horizon `h`.
    pub fn horizon_residuals(&self, h: &Horizon, model: &Model) -> Vec<f64> {
        let idx = h.fit_segments(self.train.clone());
        let numbers = h.replay_numbers(&idx);
        let keep = |i: usize| numbers.binary_search(&i).is_ok();
        let p = predict_segments(
            self.data,
            model,
            h.method,
            self.train.clone(),
            self.opts,
            &keep,
        );
        h.residuals_on(self.data, &p, &idx, self.robust)
    }

    /// The training residuals on every horizon of the problem, one after the other.
    /// A segment of a shorter horizon that starts where a replayed segment of a
    /// longer one with the same drive starts is that segment's beginning (the same
    /// start state, model and input), so it is copied rather than replayed again.
    fn horizons_residuals(&self, model: &Model, robust: Option<f64>) -> Vec<f64> {
        let train = self.train.clone();
        let mut order: Vec<usize> = (0..self.horizons.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(self.horizons[i].samples));
        type Done = (Vec<usize>, Vec<usize>, Prediction);
        let mut done: Vec<Option<Done>> = vec![None; self.horizons.len()];
        for &i in &order {
            let h = &self.horizons[i];
            let idx = h.fit_segments(train.clone());
            let numbers = h.replay_numbers(&idx);
            let replayed: Vec<_> = done
                .iter()
                .enumerate()
                .filter_map(|(j, d)| d.as_ref().map(|(_, gn, q)| (&self.horizons[j], gn, q)))
                .map(|(g, gn, q)| (g, q, move |seg: usize| gn.binary_search(&seg).is_ok()))
                .collect();
            let donors: Vec<Donor> = replayed
                .iter()
                .map(|(g, q, r)| Donor {
                    samples: g.samples,
                    closed: g.closed(),
                    replay: q,
                    replayed: r,
                })
                .collect();
            let keep = |seg: usize| numbers.binary_search(&seg).is_ok();
            let drive = (h.samples, h.closed());
            let p = predict_sharing(
                self.data,
                model,
                drive,
                (train.clone(), self.opts),
                &keep,
                &donors,
            );
            done[i] = Some((idx, numbers, p));
        }
        self.horizons
            .iter()
            .zip(done)
            .flat_map(|(h, d)| match d {
                Some((idx, _, p)) => h.residuals_on(self.data, &p, &idx, robust),
                None => Vec::new(),
            })
            .collect()
    }

    /// Held-out RMS per signal on each horizon, the nuisance fitted on the training
    /// part: the declared parameters are parameters, the start states are states
    /// (refined on every segment, held out or not).
    fn held_out_horizons(&self, model: &Model) -> Vec<Vec<(Signal, f64)>> {
        self.held_on_all(&self.horizons, model)
    }

    /// Held-out RMS per signal (m, rad) of `model` on each of `horizons`, the
    /// nuisance fitted on the training part.
    pub fn held_on_all(&self, horizons: &[Horizon], model: &Model) -> Vec<Vec<(Signal, f64)>> {
        self.held_from(horizons, &self.predict_on(horizons, model))
    }

    /// As [`Problem::held_on_all`], from the replays `preds` ([`Problem::predict_on`]).
    pub fn held_from(&self, horizons: &[Horizon], preds: &[Prediction]) -> Vec<Vec<(Signal, f64)>> {
        horizons
            .iter()
            .zip(preds)
            .map(|(h, p)| self.held_with(h, p))
            .collect()
    }

    /// `model`'s replays of samples `0..held.end` on each of `horizons`. A segment
    /// that starts where one of a longer horizon with the same drive starts is
    /// copied from that one's replay.
    pub fn predict_on(&self, horizons: &[Horizon], model: &Model) -> Vec<Prediction> {
        let mut order: Vec<usize> = (0..horizons.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(horizons[i].samples));
        let mut preds: Vec<Option<Prediction>> = vec![None; horizons.len()];
        for &i in &order {
            let h = &horizons[i];
            let donors: Vec<Donor> = horizons
                .iter()
                .zip(&preds)
                .filter_map(|(g, q)| Some(Donor::whole(g.samples, g.closed(), q.as_ref()?)))
                .collect();
            let drive = (h.samples, h.closed());
            let range = (0..self.held.end, self.opts);
            let p = predict_sharing(self.data, model, drive, range, &all_segments, &donors);
            preds[i] = Some(p);
        }
        preds.into_iter().flatten().collect()
    }

    /// Held-out RMS per signal (m, rad) of `model` on horizon `h`, the nuisance
    /// fitted on the training part.
    pub fn held_on(&self, h: &Horizon, model: &Model) -> Vec<(Signal, f64)> {
        let p = predict(self.data, model, h.method, 0..self.held.end, self.opts);
        self.held_with(h, &p)
    }

    /// As [`Problem::held_on`], from the replay `p` of samples `0..held.end`.
    fn held_with(&self, h: &Horizon, p: &Prediction) -> Vec<(Signal, f64)> {
        let nu = h.nuisance(self.data, p, self.train.clone());
        let e = h.rms_with(self.data, p, self.held.clone(), &nu);
        self.floors.iter().map(|(s, _)| *s).zip(e).collect()
    }

    /// Held-out RMS per signal (on horizons: their quadratic mean), the combined
    /// score in floor units, and the per-horizon errors.
    pub fn held_out(&self, model: &Model) -> (SignalErrors, f64, Vec<SignalErrors>) {
        if !self.horizons.is_empty() {
            let per = self.held_out_horizons(model);
            let k = per.len().max(1) as f64;
            let score = horizons_score(&per, &self.horizons);
            let held = self
                .floors
                .iter()
                .enumerate()
                .map(|(si, (s, _))| {
                    let ss: f64 = per.iter().map(|e| e[si].1.powi(2)).sum();
                    (*s, (ss / k).sqrt())
                })
                .collect();
            return (held, score, per);
        }
        let range = match self.method {
            // A whole-run replay must run through the training part to get there.
            Method::ClosedLoop => 0..self.held.end,
            Method::Shooting { .. } => self.held.clone(),
        };
        let mut p = predict(self.data, model, self.method, range, self.opts);
        let skip = self.held.start - p.start;
        p.x.drain(..skip);
        p.theta.drain(..skip);
        p.u.drain(..skip);
        p.start = self.held.start;
        let held: Vec<(Signal, f64)> = self
            .floors
            .iter()
            .map(|&(s, _)| (s, rms_error(self.data, &p, s)))
            .collect();
        // The comparison stays plain RMS: a model must reproduce every sample, the
        // robust loss only keeps rare stick-slip misses from steering the fit.
        let score = self.score(&held);
        (held, score, Vec::new())
    }

    /// Combined score: RMS over signals of each signal's RMS in floor units.
    pub fn score(&self, held: &[(Signal, f64)]) -> f64 {
        combined_score(held, &self.floors)
    }

    /// The nominal model, evaluated.
    pub fn evaluate_nominal(&self) -> Evaluated {
        let (held, score, per_horizon) = self.held_out(&self.nominal);
        let r = self.residuals(&self.nominal);
        Evaluated {
            terms: vec![],
            held,
            score,
            train_cost: r.iter().map(|v| v * v).sum(),
            evaluations: 2,
            per_horizon,
        }
    }

    /// Fit `new` (a candidate) on top of the fixed `base` terms, and evaluate.
    pub fn fit_added(
        &self,
        cands: &[Candidate],
        base: &[Term],
        new: usize,
        budget: Budget,
    ) -> Evaluated {
        let c = &cands[new];
        let resid = |v: &[f64]| self.residuals(&self.model(cands, &added(base, new, v)));
        let f = fit(&c.params, &c.init(), budget, &resid);
        let terms = added(base, new, &f.values);
        self.evaluate(cands, terms, f.cost, f.evaluations + 1)
    }

    /// Fit `new` (a candidate) jointly with the `base` terms, every parameter free,
    /// from the base's values and `start` for the new one (no scan), and evaluate.
    pub fn fit_joint(
        &self,
        cands: &[Candidate],
        base: &[Term],
        new: usize,
        start: &[f64],
    ) -> Evaluated {
        let terms = added(base, new, start);
        let (params, split) = joint_params(cands, &terms);
        let values: Vec<f64> = terms.iter().flat_map(|t| t.values.clone()).collect();
        let budget = Budget {
            max_iterations: JOINT_ITERATIONS,
            scan: false,
            ..Budget::default()
        };
        // Graduated non-convexity (Blake and Zisserman 1987, Black and Rangarajan
        // 1996): the robust loss's valley is only as wide as its scale, and where
        // the floor is fine that is narrower than the joint effects' distance from
        // their lone fits (the generator's heavy axis with a 17 N offset and a
        // 17 % heavier mass, no quantisation: the Cauchy scale 3 um, the mass's
        // joint descent from the offset's residual stalled at 96 kg of 111). The
        // joint fit descends with the scale widened first, then with its own.
        let wide = self.robust.map(|c| c * GRADUATION);
        let mut evaluations = 1;
        let values = match wide {
            Some(w) => {
                let resid = |v: &[f64]| self.residuals_with(&self.model(cands, &split(v)), Some(w));
                let f = fit(&params, &values, budget, &resid);
                evaluations += f.evaluations;
                f.values
            }
            None => values,
        };
        let resid = |v: &[f64]| self.residuals(&self.model(cands, &split(v)));
        let f = fit(&params, &values, budget, &resid);
        let terms = split(&f.values);
        self.evaluate(cands, terms, f.cost, f.evaluations + evaluations)
    }

    /// [`Problem::fit_joint`] from `start` and, where the screen gave one, from
    /// `other` too: the fit with the lower training cost (the first on a tie), the
    /// replays of both counted.
    pub fn fit_joint_from(
        &self,
        cands: &[Candidate],
        base: &[Term],
        new: usize,
        start: &[f64],
        other: Option<&[f64]>,
    ) -> Evaluated {
        let f = self.fit_joint(cands, base, new, start);
        let Some(other) = other else {
            return f;
        };
        let g = self.fit_joint(cands, base, new, other);
        let evaluations = f.evaluations + g.evaluations;
        let best = if g.train_cost < f.train_cost { g } else { f };
        Evaluated {
            evaluations,
            ..best
        }
    }

    /// The screen of a later round: `new` (a candidate) on top of the fixed `base`
    /// terms, whose training cost is `base_cost`, after one Levenberg-Marquardt step
    /// from `start` (a one-parameter effect scanned near neutral first; one of
    /// several whose lone fit `stood_in` for the base, scanned over its box when the
    /// step explains nothing on top of it): its training cost, the values the joint
    /// fit starts from, the step's values as a second start where the box's scan
    /// screened lower, and the replays spent.
    pub fn screen(
        &self,
        cands: &[Candidate],
        base: &[Term],
        new: usize,
        start: &[f64],
        base_cost: f64,
        stood_in: bool,
    ) -> (f64, Vec<f64>, Option<Vec<f64>>, usize) {
        let resid = |v: &[f64]| self.residuals(&self.model(cands, &added(base, new, v)));
        // An effect that a larger one hid was fitted in the first round to the larger
        // one's residual, and its values there can lie outside its own valley. A
        // one-parameter effect is scanned near neutral before its step.
        let one = cands[new].params.len() == 1;
        let budget = Budget {
            max_iterations: 1,
            scan: one,
            extra_starts: 0,
            parabolic: one,
            grid: Grid::Near,
        };
        let f = fit(&cands[new].params, start, budget, &resid);
        if one || !stood_in || f.cost < base_cost {
            return (f.cost, f.values, None, f.evaluations);
        }
        // The first-round values of an effect of several parameters can be wrong in
        // kind as well as in size: a rough spot fitted alone stands in for a Coulomb
        // friction missing everywhere (the generator's heavy axis with 22 N of
        // friction and a 40 N spot at -26 mm: the spot's lone fit sat at +100 mm, and
        // a step from there on top of the friction raised the training cost). An
        // effect whose lone fit took a share of the training cost (`stood_in`) and
        // whose step explains nothing on top of the base took the base's share: it
        // is scanned over its box.
        let again = fit(
            &cands[new].params,
            start,
            Budget {
                scan: true,
                grid: Grid::Box,
                ..budget
            },
            &resid,
        );
        let evaluations = f.evaluations + again.evaluations;
        if again.cost < f.cost {
            // The scan's cost is at the base's values, and the joint fit moves them:
            // on the generator's inverted loop with a 0.83 gain and 2.4 N of Coulomb
            // friction, behind a 0.55 gain that had taken the friction's share, the
            // box's 0.5 N screened lower than the lone fit's 3.3 N, but only the joint
            // fit from 3.3 N reached the pair. Both go on to the joint fit.
            (again.cost, again.values, Some(f.values), evaluations)
        } else {
            (f.cost, f.values, None, evaluations)
        }
    }

    /// `terms` evaluated on the held-out part, with their training cost and the
    /// replays their fit spent.
    fn evaluate(
        &self,
        cands: &[Candidate],
        terms: Vec<Term>,
        train_cost: f64,
        evaluations: usize,
    ) -> Evaluated {
        let (held, score, per_horizon) = self.held_out(&self.model(cands, &terms));
        Evaluated {
            terms,
            held,
            score,
            train_cost,
            evaluations,
            per_horizon,
        }
    }

    /// Refit all terms' parameters jointly, from their current values.
    pub fn polish(&self, cands: &[Candidate], e: &Evaluated) -> Evaluated {
        let (params, split) = joint_params(cands, &e.terms);
        let start: Vec<f64> = e.terms.iter().flat_map(|t| t.values.clone()).collect();
        let resid = |v: &[f64]| self.residuals(&self.model(cands, &split(v)));
        let f = fit(
            &params,
            &start,
            Budget {
                max_iterations: 6,
                scan: false,
                ..Budget::default()
            },
            &resid,
        );
        if f.cost >= e.train_cost {
            return e.clone();
        }
        let terms = split(&f.values);
        let (held, score, per_horizon) = self.held_out(&self.model(cands, &terms));
        if score > e.score {
            return e.clone();
        }
        Evaluated {
            terms,
            held,
            score,
            train_cost: f.cost,
            evaluations: e.evaluations + f.evaluations + 1,
            per_horizon,
        }
    }
}

/// One accepted step of the greedy search.
#[derive(Debug, Clone)]
pub struct Step {
    /// The model after this step (all terms so far).
    pub model: Evaluated,
    /// Held-out score before the step.
    pub score_before: f64,
    /// Candidates of this round the held-out data cannot tell from the chosen one,
    /// each evaluated alone on top of the previous steps.
    pub alternatives: Vec<Evaluated>,
}

/// A candidate screened in a later round ([`Problem::screen`]).
struct Screened {
    /// Its training cost's root with the parameter penalty: the screen's ranking.
    penalised: f64,
    candidate: usize,
    /// The values its joint fit starts from, and a second start where the screen
    /// gave one.
    start: Vec<f64>,
    other: Option<Vec<f64>>,
    evaluations: usize,
    cost: f64,
}

/// The outcome of the search.
#[derive(Debug, Clone)]
pub struct Selection {
    pub nominal: Evaluated,
    /// The first round: every candidate alone, best (penalised) first.
    pub singles: Vec<Evaluated>,
    pub steps: Vec<Step>,
    pub evaluations: usize,
}

/// Run the search, reporting progress as (done, total) candidate fits: greedy, and
/// again from the first round's runner-up ([`runner_up`]) where that can matter,
/// the branch kept if it ends [`BRANCH_DROP`] lower with more effects. A
/// first effect that is a look-alike of the right one can take a share of a second
/// effect's error too, and no second effect then adds enough to it (an open-loop
/// cart with a 0.63 kg mass and 2.1 N of Coulomb friction: a 2.1 N dead zone
/// first, 6.9 floors, and with the mass 6.5; the friction first, 10.9, and with
/// the mass near the noise).
pub fn search(
    prob: &Problem,
    cands: &[Candidate],
    max_effects: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Selection {
    let greedy = search_from(prob, cands, max_effects, progress, None);
    let Some(taken) = runner_up(&greedy, max_effects) else {
        return greedy;
    };
    let seed = (greedy.nominal.clone(), greedy.singles.clone(), taken);
    let mut branch = search_from(prob, cands, max_effects, &|_, _| {}, Some(seed));
    let end = |s: &Selection| s.steps.last().map_or(s.nominal.score, |st| st.model.score);
    let better = branch.steps.len() > greedy.steps.len().max(1)
        && end(&branch) <= end(&greedy) * (1.0 - BRANCH_DROP);
    if better {
        branch.evaluations += greedy.evaluations;
        branch
    } else {
        Selection {
            evaluations: greedy.evaluations + branch.evaluations,
            ..greedy
        }
    }
}

/// Whether a search from the first round's runner-up could end better than the
/// greedy one: the greedy search took a first effect and is not down at the
/// noise, a second effect may be added, and a candidate beside the first effect
/// and its look-alikes takes a significant share of the error alone. If so, the
/// candidates the branch leaves out of its first round (that effect and its
/// look-alikes).
fn runner_up(greedy: &Selection, max_effects: usize) -> Option<Vec<usize>> {
    let first = greedy.steps.first()?;
    let last = greedy.steps.last()?;
    if max_effects < 2 || last.model.score < AT_FLOOR {
        return None;
    }
    let taken: Vec<usize> = first
        .model
        .terms
        .iter()
        .chain(first.alternatives.iter().flat_map(|a| a.terms.last()))
        .map(|t| t.candidate)
        .collect();
    let nominal = &greedy.nominal;
    greedy
        .singles
        .iter()
        .filter(|e| e.train_cost < nominal.train_cost)
        .filter(|e| e.score <= nominal.score * (1.0 - SIGNIFICANT_DROP))
        .filter_map(|e| e.terms.last().map(|t| t.candidate))
        .any(|c| !taken.contains(&c))
        .then_some(taken)
}

/// The search; with `seed` (the nominal, the first round's fits, candidates to
/// leave out) the first round is not fitted again and chooses among the others.
fn search_from(
    prob: &Problem,
    cands: &[Candidate],
    max_effects: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
    seed: Option<(Evaluated, Vec<Evaluated>, Vec<usize>)>,
) -> Selection {
    let seeded = seed.is_some();
    let (nominal, mut singles, left_out) =
        seed.unwrap_or_else(|| (prob.evaluate_nominal(), Vec::new(), Vec::new()));
    let mut evaluations = if seeded { 0 } else { nominal.evaluations };
    let mut steps: Vec<Step> = Vec::new();
    let mut current = nominal.clone();
    let mut excluded: Vec<usize> = Vec::new();
    let total = cands.len() * max_effects.max(1);
    let done = std::sync::atomic::AtomicUsize::new(0);
    for round in 0..max_effects {
        let base = current.terms.clone();
        let todo: Vec<usize> = (0..cands.len())
            .filter(|i| !excluded.contains(i) && !base.iter().any(|t| t.candidate == *i))
            .collect();
        if todo.is_empty() {
            break;
        }
        // On refined horizons every segment restarts from fitted states, so a
        // candidate's cost has the one valley the first round's scan found (see
        // `Problem::budget`): a later round screens each candidate by one
        // Levenberg-Marquardt step from its first-round values on top of the effects
        // already chosen (after a scan where `Problem::screen` needs one), and fits
        // the [`SCREENED`] best jointly with them.
        let joint = round > 0 && !prob.horizons.is_empty();
        let tick = || {
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(d, total);
        };
        // Candidate `i`'s lone fit in the first round.
        let lone = |i: usize| {
            singles
                .iter()
                .find(|s: &&Evaluated| s.terms.last().is_some_and(|t| t.candidate == i))
        };
        let first_values = |i: usize| {
            lone(i)
                .and_then(|s| s.terms.last())
                .map(|t| t.values.clone())
        };
        // Whether candidate `i` alone took at least the screen's gain off the
        // declared model's training cost in the first round.
        let stood_in = |i: usize| {
            lone(i).is_some_and(|s| s.train_cost < nominal.train_cost * (1.0 - SCREEN_GAIN))
        };
        // A seeded first round reuses the seed's fits, but those left out.
        let reused = round == 0 && seeded;
        let mut fits: Vec<Evaluated> = if reused {
            singles
                .iter()
                .filter(|e| {
                    e.terms
                        .last()
                        .is_some_and(|t| !left_out.contains(&t.candidate))
                })
                .cloned()
                .collect()
        } else if joint {
            let mut screened: Vec<Screened> = todo
                .par_iter()
                .map(|&i| {
                    let start = first_values(i).unwrap_or_else(|| cands[i].init());
                    let (cost, start, other, evaluations) =
                        prob.screen(cands, &base, i, &start, current.train_cost, stood_in(i));
                    tick();
                    let penalised =
                        cost.sqrt() * (1.0 + PARAMETER_PENALTY * cands[i].params.len() as f64);
                    Screened {
                        penalised,
                        candidate: i,
                        start,
                        other,
                        evaluations,
                        cost,
                    }
                })
                .collect();
            evaluations += screened.iter().map(|s| s.evaluations).sum::<usize>();
            let lowest = screened
                .iter()
                .map(|s| s.cost)
                .fold(f64::INFINITY, f64::min);
            // (A NaN cost, from a diverged replay, is no gain either.)
            let gains = lowest < current.train_cost * (1.0 - SCREEN_GAIN);
            if !gains {
                break;
            }
            screened.sort_by(|a, b| a.penalised.total_cmp(&b.penalised));
            let rest = screened.split_off(SCREENED.min(screened.len()));
            let mut joint_fits: Vec<Evaluated> = screened
                .par_iter()
                .map(|s| {
                    prob.fit_joint_from(cands, &base, s.candidate, &s.start, s.other.as_deref())
                })
                .collect();
            // One step from a lone fit ranks two look-alikes by where they started
            // more than by what they explain (the generator's inverted loop with a
            // 0.83 gain and 2.4 N of Coulomb friction: on top of the gain a dead
            // zone screened in, the friction out). A look-alike by physics of the
            // best joint fit that the screen left out is fitted jointly too, so the
            // choice between them, and the report's alternatives, rest on the same
            // fit.
            let best = joint_fits
                .iter()
                .min_by(|a, b| a.penalised(cands).total_cmp(&b.penalised(cands)))
                .and_then(|f| f.terms.last())
                .map(|t| cands[t.candidate].effect);
            if let Some(a) = best {
                let alike: Vec<Evaluated> = rest
                    .par_iter()
                    .filter(|s| structural_look_alike(a, cands[s.candidate].effect, prob.data))
                    .map(|s| {
                        prob.fit_joint_from(cands, &base, s.candidate, &s.start, s.other.as_deref())
                    })
                    .collect();
                joint_fits.extend(alike);
            }
            joint_fits
        } else {
            todo.par_iter()
                .map(|&i| {
                    let e = prob.fit_added(cands, &base, i, prob.budget());
                    tick();
                    e
                })
                .collect()
        };
        if !reused {
            evaluations += fits.iter().map(|f| f.evaluations).sum::<usize>();
            fits.sort_by(|a, b| a.penalised(cands).total_cmp(&b.penalised(cands)));
        }
        // Beyond the first effect, every candidate is refitted jointly with the effects
        // already chosen: an effect fitted alone absorbs part of another's error (a
        // Stribeck excess takes some of a gain error), and only the joint fit shows
        // what the pair explains.
        if round > 0 && !joint {
            let k = BEAM.min(fits.len());
            let joint: Vec<Evaluated> = fits[..k]
                .par_iter()
                .map(|f| prob.polish(cands, f))
                .collect();
            evaluations += joint.iter().map(|f| f.evaluations).sum::<usize>();
            for (f, j) in fits.iter_mut().zip(joint) {
                *f = j;
            }
            fits.sort_by(|a, b| a.penalised(cands).total_cmp(&b.penalised(cands)));
        }
        if round == 0 && !reused {
            singles = fits.clone();
            // Later rounds refit every candidate, not only those that explained
            // something alone: one effect can hide another (a whole-run replay
            // of a rod with air drag drifts in phase, and an encoder offset
            // fitted alone then looks useless).
        }
        // The fits are made on the training part, the held-out part only judges
        // them: a candidate whose fit does not lower the training cost below the
        // current model's explains nothing there (its descent stalled away from
        // neutral, where the current model is), and whatever it does on the held-out
        // part is chance (an independent simulator's inverted run with an 8 ms lag,
        // tests/data/edge/inverted_lag_e04: Coulomb friction descended from 0.5 N
        // stalled at 0.18 N, 9 % above the declared model's training cost, and took
        // 43 % of the held-out error, more than the lag's 18 %).
        fits.retain(|f| f.train_cost < current.train_cost);
        let Some(best) = fits.first().cloned() else {
            break;
        };
        let drop = 1.0 - best.score / current.score.max(1e-12);
        // (NaN, from a diverged replay, is no drop either.)
        if drop.is_nan() || drop < SIGNIFICANT_DROP {
            break;
        }
        // Look-alikes: as good as the best within the margin on held-out data.
        let limit = best.penalised(cands) * (1.0 + LOOK_ALIKE);
        let mut group: Vec<Evaluated> = fits
            .iter()
            .filter(|f| f.penalised(cands) <= limit)
            .cloned()
            .collect();
        // The held-out data ranks them (fits is sorted). Where it cannot choose (within
        // TIE of the best), the training fit, on more data, does; where neither can,
        // the prior: the smaller deviation from the nominal rig in typical magnitudes.
        let tie = best.penalised(cands) * (1.0 + TIE);
        let tied: Vec<usize> = (0..group.len())
            .filter(|&k| group[k].penalised(cands) <= tie)
            .collect();
        let best_train = tied
            .iter()
            .map(|&k| group[k].train_cost)
            .fold(f64::INFINITY, f64::min);
        if let Some(k) = tied
            .into_iter()
            .filter(|&k| group[k].train_cost <= best_train * (1.0 + TIE))
            .min_by(|&a, &b| {
                last_implausibility(cands, &group[a])
                    .total_cmp(&last_implausibility(cands, &group[b]))
            })
        {
            let g = group.remove(k);
            group.insert(0, g);
        }
        // Look-alikes by physics (candidates::structural_look_alike) join the group
        // when they explain much on their own, whatever their margin.
        let first = group[0].terms.last().map(|t| cands[t.candidate].effect);
        for f in &fits {
            let (Some(a), Some(t)) = (first, f.terms.last()) else {
                continue;
            };
            let b = cands[t.candidate].effect;
            let drop_f = 1.0 - f.score / current.score.max(1e-12);
            if !group.contains(f)
                && structural_look_alike(a, b, prob.data)
                && drop_f >= SIGNIFICANT_DROP
            {
                group.push(f.clone());
            }
        }
        let chosen = if joint {
            group[0].clone()
        } else {
            let c = prob.polish(cands, &group[0]);
            evaluations += c.evaluations;
            c
        };
        let alternatives: Vec<Evaluated> = group[1..].to_vec();
        for a in &alternatives {
            if let Some(t) = a.terms.last() {
                excluded.push(t.candidate);
            }
        }
        let score_before = current.score;
        current = chosen.clone();
        steps.push(Step {
            model: chosen,
            score_before,
            alternatives,
        });
        // Down at the noise: nothing left to explain.
        if current.score < AT_FLOOR {
            break;
        }
    }
    progress(total, total);
    Selection {
        nominal,
        singles,
        steps,
        evaluations,
    }
}

/// The `base` terms with candidate `new` at `values` added.
fn added(base: &[Term], new: usize, values: &[f64]) -> Vec<Term> {
    let mut terms = base.to_vec();
    terms.push(Term {
        candidate: new,
        values: values.to_vec(),
    });
    terms
}

/// The parameters of `terms` one after the other, and the map from a vector of
/// their values back to terms.
fn joint_params<'t>(
    cands: &[Candidate],
    terms: &'t [Term],
) -> (Vec<Param>, impl Fn(&[f64]) -> Vec<Term> + Sync + 't) {
    let params = terms
        .iter()
        .flat_map(|t| cands[t.candidate].params.clone())
        .collect();
    let split = move |v: &[f64]| -> Vec<Term> {
        let mut i = 0;
        terms
            .iter()
            .map(|t| {
                let k = t.values.len();
                let out = Term {
                    candidate: t.candidate,
                    values: v[i..i + k].to_vec(),
                };
                i += k;
                out
            })
            .collect()
    };
    (params, split)
}

fn last_implausibility(cands: &[Candidate], e: &Evaluated) -> f64 {
    e.terms
        .last()
        .map(|t| cands[t.candidate].implausibility(&t.values))
        .unwrap_or(0.0)
}

/// The combined score over horizons: the quadratic mean of each horizon's
/// [`combined_score`] of its errors `per` in its own floors.
pub fn horizons_score(per: &[Vec<(Signal, f64)>], horizons: &[Horizon]) -> f64 {
    let ss: f64 = per
        .iter()
        .zip(horizons)
        .map(|(e, h)| combined_score(e, &h.floors).powi(2))
        .sum();
    (ss / per.len().max(1) as f64).sqrt()
}

/// RMS over signals of each signal's held-out RMS error in units of its floor
/// (floors in the same signal order as `held`).
pub fn combined_score(held: &[(Signal, f64)], floors: &[(Signal, f64)]) -> f64 {
    let ss: f64 = held
        .iter()
        .zip(floors)
        .map(|((_, e), (_, f))| (e / f).powi(2))
        .sum();
    (ss / held.len().max(1) as f64).sqrt()
}
