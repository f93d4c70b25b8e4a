//! Test generator: recordings made by the project's simulator with a concealed
//! effect (or two, or none) of random magnitude, in each experiment type (gantry,
//! inverted, cart only, free decay), quantised by the simulated encoders and DAC and
//! written through the CSV format, so that the diagnosis sees only what a rig's
//! recording would hold.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rt_loop::effects::{Effects, NamedEffect};
use rt_loop::params::FrictionLaw;
use rt_loop::recording::Recording;
use rt_loop::reference::{Input, Reference};
use rt_loop::sim::{simulate, Drive, Experiment};
use rt_loop::{Configuration, RigParams};

/// The experiment types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Gantry,
    Inverted,
    CartOnly,
    FreeDecay,
    /// Open-loop sinusoidal forcing with the rod removed (the paper's fig. 5
    /// identification experiment).
    CartForcing,
}

impl Kind {
    pub const ALL: [Kind; 5] = [
        Kind::Gantry,
        Kind::Inverted,
        Kind::CartOnly,
        Kind::FreeDecay,
        Kind::CartForcing,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Gantry => "gantry",
            Kind::Inverted => "inverted",
            Kind::CartOnly => "cart_only",
            Kind::FreeDecay => "free_decay",
            Kind::CartForcing => "cart_forcing",
        }
    }

    /// Effects this experiment can show (a free decay applies no force, so actuator
    /// effects are invisible in it; with the rod removed, rod effects are).
    pub fn effects(self) -> &'static [&'static str] {
        match self {
            Kind::Gantry => &[
                "actuator_delay",
                "actuator_lag",
                "force_gain_error",
                "actuator_deadzone",
                "force_offset",
                "track_tilt",
                "cable_compliance",
                "angle_sensor_offset",
                "cart_coulomb_friction",
                "cart_mass_error",
                "pendulum_tip_mass",
                "position_dependent_friction",
            ],
            Kind::Inverted => &[
                "actuator_delay",
                "actuator_lag",
                "force_gain_error",
                "actuator_deadzone",
                "force_offset",
                "track_tilt",
                "angle_sensor_offset",
                "cart_coulomb_friction",
                "cart_mass_error",
                "pendulum_tip_mass",
            ],
            // Under the integral action of the cart's controller a constant force
            // (an offset, or a tilt, its look-alike here) shows only in the first
            // transient, which the held-out part never sees: not concealed here.
            Kind::CartOnly => &[
                "actuator_delay",
                "actuator_lag",
                "force_gain_error",
                "actuator_deadzone",
                "cable_compliance",
                "cart_coulomb_friction",
                "cart_mass_error",
                "position_dependent_friction",
            ],
            // Open loop, nothing holds the cart: a constant force shows as drift.
            Kind::CartForcing => &[
                "actuator_delay",
                "actuator_lag",
                "force_gain_error",
                "actuator_deadzone",
                "force_offset",
                "cable_compliance",
                "cart_coulomb_friction",
                "cart_mass_error",
                "position_dependent_friction",
            ],
            Kind::FreeDecay => &[
                "angle_sensor_offset",
                "track_tilt",
                "pendulum_tip_mass",
                "pendulum_air_drag",
            ],
        }
    }
}

/// Effects a given experiment cannot tell apart: a pair is never concealed together,
/// and naming either counts as right.
pub fn look_alike(kind: Kind, a: &str, b: &str) -> bool {
    let pair = |x: &str, y: &str| (a == x && b == y) || (a == y && b == x);
    match kind {
        Kind::FreeDecay => pair("angle_sensor_offset", "track_tilt"),
        Kind::CartOnly | Kind::CartForcing => pair("force_offset", "track_tilt"),
        _ => false,
    }
}

/// A generated recording and what it conceals.
#[derive(Debug, Clone)]
pub struct Case {
    pub seed: u64,
    pub kind: Kind,
    pub effects: Vec<NamedEffect>,
    pub recording: Recording,
}

fn signed(rng: &mut StdRng, lo: f64, hi: f64) -> f64 {
    let v = rng.gen_range(lo..hi);
    if rng.gen_bool(0.5) {
        v
    } else {
        -v
    }
}

/// A random magnitude of an effect, large enough to matter on this rig and within
/// what a real rig shows.
pub fn random_effect(
    rng: &mut StdRng,
    effect: &str,
    p: &RigParams,
    travel: (f64, f64),
) -> NamedEffect {
    let e = |name: &str, v: f64| NamedEffect::new(effect, &[(name, v)]);
    match effect {
        "actuator_delay" => e("delay_s", rng.gen_range(0.003..0.015)),
        "actuator_lag" => e("tau_s", rng.gen_range(0.005..0.025)),
        "force_gain_error" => e("gain", 1.0 + signed(rng, 0.12, 0.3)),
        "actuator_deadzone" => e("width_n", rng.gen_range(0.4..1.5)),
        "force_offset" => e("offset_n", signed(rng, 0.4, 1.5)),
        "track_tilt" => e("angle_rad", signed(rng, 0.01, 0.05)),
        "cable_compliance" => NamedEffect::new(
            effect,
            &[
                ("stiffness_n_per_m", rng.gen_range(800.0..4000.0)),
                ("damping_ns_per_m", rng.gen_range(1.0..5.0)),
            ],
        ),
        "angle_sensor_offset" => e("offset_rad", signed(rng, 0.01, 0.05)),
        "cart_coulomb_friction" => e("coulomb_n", rng.gen_range(0.6..2.5)),
        "cart_mass_error" => e("mass_kg", p.mc() * (1.0 + signed(rng, 0.15, 0.4))),
        "pendulum_tip_mass" => e("mass_kg", rng.gen_range(0.02..0.08)),
        "position_dependent_friction" => {
            let (lo, hi) = travel;
            NamedEffect::new(
                effect,
                &[
                    (
                        "center_m",
                        rng.gen_range(lo + 0.25 * (hi - lo)..hi - 0.25 * (hi - lo)),
                    ),
                    ("width_m", rng.gen_range(0.015..0.04)),
                    ("force_n", rng.gen_range(1.5..3.5)),
                ],
            )
        }
        "pendulum_air_drag" => e("coefficient", rng.gen_range(1.5e-4..6e-4)),
        _ => NamedEffect::new(effect, &[]),
    }
}

/// The experiment of a kind, with random settings, on the nominal rig.
fn experiment(
    rng: &mut StdRng,
    kind: Kind,
) -> (
    Experiment,
    Option<serde_json::Map<String, serde_json::Value>>,
) {
    let p = RigParams::default();
    match kind {
        Kind::Gantry => {
            let exp = Experiment::state_feedback(
                p,
                Configuration::Gantry,
                [134.67, 45.15, -55.6, 4.09, -146.18],
                Reference::Square {
                    amplitude: rng.gen_range(0.025..0.05),
                    period: rng.gen_range(4.0..7.0),
                },
                10.0,
            );
            (exp, None)
        }
        Kind::Inverted => {
            let exp = Experiment::state_feedback(
                p,
                Configuration::Inverted,
                [-67.25, -38.33, 95.73, 13.07, 60.94],
                Reference::Square {
                    amplitude: rng.gen_range(0.03..0.05),
                    period: rng.gen_range(6.0..10.0),
                },
                10.0,
            );
            // Caught a few milliradians off upright, as a rod raised by hand is: a
            // simulated rod released exactly upright over a cart held by its
            // stiction could stay there, which no rig does.
            let mut exp = exp;
            exp.theta0 += signed(rng, 0.002, 0.01);
            (exp, None)
        }
        Kind::CartOnly => {
            // Half the cases declare the linearised friction, as other rigs may.
            let linear = rng.gen_bool(0.5);
            let params = if linear {
                RigParams {
                    cart_friction: FrictionLaw::Linear,
                    ..p
                }
            } else {
                p
            };
            let exp = Experiment::state_feedback(
                params,
                Configuration::CartOnly,
                [253.94, 19.83, 0.0, 0.0, -823.58],
                Reference::Sine {
                    amplitude: rng.gen_range(0.03..0.06),
                    period: rng.gen_range(1.5..3.0),
                },
                6.0,
            );
            let model = linear.then(|| {
                serde_json::from_str(r#"{"cart_friction": "linear", "b": 5.91}"#)
                    .unwrap_or_default()
            });
            (exp, model)
        }
        Kind::CartForcing => {
            let mut exp = Experiment::state_feedback(
                p,
                Configuration::CartOnly,
                [0.0; 5],
                Reference::Zero,
                6.0,
            );
            // Above the breakaway force, fast enough to stay clear of the end stops.
            exp.drive = Drive::OpenLoop(Input::Sines {
                components: vec![
                    [rng.gen_range(7.0..9.0), rng.gen_range(2.0..3.0), 0.0],
                    [rng.gen_range(1.5..3.0), rng.gen_range(4.0..6.0), 0.0],
                ],
            });
            (exp, None)
        }
        Kind::FreeDecay => {
            let mut exp = Experiment::state_feedback(
                p,
                Configuration::Gantry,
                [0.0; 5],
                Reference::Zero,
                10.0,
            );
            exp.drive = Drive::OpenLoop(Input::Zero);
            exp.theta0 = signed(rng, 0.3, 0.8);
            (exp, None)
        }
    }
}

/// Generate case `seed` of `kind` concealing `n_effects` (0, 1 or 2) effects.
pub fn generate(seed: u64, kind: Kind, n_effects: usize) -> Case {
    let mut rng = StdRng::seed_from_u64(seed ^ ((kind as u64) << 40) ^ ((n_effects as u64) << 48));
    let (mut exp, model) = experiment(&mut rng, kind);
    // The cart's travel in the nominal run, for a rough spot it will cross.
    let travel = {
        let r = simulate(&exp).recording;
        r.x.iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)))
    };
    let pool = kind.effects();
    let mut chosen: Vec<NamedEffect> = Vec::new();
    while chosen.len() < n_effects.min(2) {
        let name = pool[rng.gen_range(0..pool.len())];
        if chosen
            .iter()
            .any(|c| c.effect == name || look_alike(kind, &c.effect, name))
        {
            continue;
        }
        chosen.push(random_effect(&mut rng, name, &exp.params, travel));
    }
    exp.effects = Effects::from_named(&chosen).unwrap_or_default();
    // With an offset the encoder reads theta0 + offset at rest: the sidecar's initial
    // state is what the recording shows, so the true start is the same rod angle.
    let mut rec = simulate(&exp).recording;
    rec.meta.model = model;
    // Only the recording goes to the diagnosis: drop what the simulator knows.
    rec.meta.extra.remove("simulated_effects");
    rec.xd = None;
    rec.thd = None;
    let recording = Recording::from_reader(
        &rec.sidecar_json(),
        rec.csv_string().as_bytes(),
        "generated",
    )
    .unwrap_or(rec);
    Case {
        seed,
        kind,
        effects: chosen,
        recording,
    }
}

/// How a diagnosis did on one generated case.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseScore {
    pub seed: u64,
    pub kind: Kind,
    /// The concealed effects' names.
    pub truth: Vec<String>,
    /// The diagnosed effects' names, ranked.
    pub found: Vec<String>,
    /// The first concealed effect named first (or a look-alike of it named first,
    /// with it among the alternatives); for no effect, `no_significant_mismatch`.
    pub top1: bool,
    /// Every concealed effect named (for two effects).
    pub all_found: bool,
    /// Relative error of each concealed effect's first parameter, when named:
    /// |fitted - true| / |true - neutral|.
    pub param_error: Vec<f64>,
    /// Fractional drop of the combined held-out error (RMS over signals, in
    /// floor units).
    pub improvement: f64,
    pub seconds: f64,
}

fn neutral(effect: &str, p: &RigParams) -> f64 {
    match effect {
        "force_gain_error" => 1.0,
        "cart_mass_error" => p.mc(),
        _ => 0.0,
    }
}

/// Score an outcome against the case it came from.
pub fn score(case: &Case, outcome: &super::Outcome, seconds: f64) -> CaseScore {
    let rep = &outcome.report;
    let found: Vec<String> = rep.diagnosis.iter().map(|d| d.effect.clone()).collect();
    let truth: Vec<String> = case.effects.iter().map(|e| e.effect.clone()).collect();
    let named = |name: &str| -> Option<&super::report::Finding> {
        rep.diagnosis.iter().find(|d| {
            d.effect == name
                || (look_alike(case.kind, &d.effect, name)
                    && d.alternatives.iter().any(|a| a.effect == name))
        })
    };
    let top1 = match case.effects.first() {
        None => rep.verdict == super::report::Verdict::NoSignificantMismatch,
        Some(e) => rep.diagnosis.first().is_some_and(|d| {
            d.effect == e.effect
                || (look_alike(case.kind, &d.effect, &e.effect)
                    && d.alternatives.iter().any(|a| a.effect == e.effect))
                || case.effects.iter().any(|o| o.effect == d.effect)
        }),
    };
    let all_found = case.effects.iter().all(|e| named(&e.effect).is_some());
    let p = RigParams::default();
    let param_error = case
        .effects
        .iter()
        .filter_map(|e| {
            let d = named(&e.effect)?;
            let (k, v) = e.parameters.iter().next()?;
            let fitted = if d.effect == e.effect {
                d.parameters.get(k).copied()
            } else {
                d.alternatives
                    .iter()
                    .find(|a| a.effect == e.effect)
                    .and_then(|a| a.parameters.get(k).copied())
            }?;
            let key_param = match e.effect.as_str() {
                // The rough spot's strength is its force; centre and width trade off.
                "position_dependent_friction" => e.parameters.get("force_n").copied(),
                "cable_compliance" => e.parameters.get("stiffness_n_per_m").copied(),
                _ => Some(*v),
            }?;
            let fitted = match e.effect.as_str() {
                "position_dependent_friction" => d.parameters.get("force_n").copied()?,
                "cable_compliance" => d.parameters.get("stiffness_n_per_m").copied()?,
                _ => fitted,
            };
            let n = neutral(&e.effect, &p);
            Some(((fitted - key_param) / (key_param - n)).abs())
        })
        .collect();
    let combined = |m: &std::collections::BTreeMap<String, f64>| -> f64 {
        let floors: Vec<(String, f64)> = outcome
            .floors
            .iter()
            .map(|(s, f)| (s.name().to_string(), f.total()))
            .collect();
        let ss: f64 = floors
            .iter()
            .map(|(k, f)| (m.get(k).copied().unwrap_or(0.0) / f).powi(2))
            .sum();
        (ss / floors.len().max(1) as f64).sqrt()
    };
    let before = combined(&rep.fit.before);
    let after = combined(&rep.fit.after);
    CaseScore {
        seed: case.seed,
        kind: case.kind,
        truth,
        found,
        top1,
        all_found,
        param_error,
        improvement: if before > 0.0 {
            1.0 - after / before
        } else {
            0.0
        },
        seconds,
    }
}

/// Scores over many cases.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub cases: usize,
    /// Fraction of one-effect cases whose effect is named first.
    pub top1_single: f64,
    /// Fraction of two-effect cases with both effects named.
    pub both_found: f64,
    /// Fraction of no-effect cases reported as `no_significant_mismatch`.
    pub clean_correct: f64,
    /// Median relative parameter error of the named concealed effects.
    pub median_param_error: f64,
    /// Fraction of named concealed effects whose parameter is within 25 %.
    pub params_within_25: f64,
    /// Median held-out improvement over the cases with an effect.
    pub median_improvement: f64,
    pub mean_seconds: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn summarise(scores: &[CaseScore]) -> Summary {
    let frac = |it: Vec<bool>| {
        if it.is_empty() {
            f64::NAN
        } else {
            it.iter().filter(|&&b| b).count() as f64 / it.len() as f64
        }
    };
    let single: Vec<bool> = scores
        .iter()
        .filter(|s| s.truth.len() == 1)
        .map(|s| s.top1)
        .collect();
    let both: Vec<bool> = scores
        .iter()
        .filter(|s| s.truth.len() == 2)
        .map(|s| s.all_found)
        .collect();
    let clean: Vec<bool> = scores
        .iter()
        .filter(|s| s.truth.is_empty())
        .map(|s| s.top1)
        .collect();
    let perr: Vec<f64> = scores.iter().flat_map(|s| s.param_error.clone()).collect();
    let within: Vec<bool> = perr.iter().map(|e| *e <= 0.25).collect();
    Summary {
        cases: scores.len(),
        top1_single: frac(single),
        both_found: frac(both),
        clean_correct: frac(clean),
        median_param_error: median(perr),
        params_within_25: frac(within),
        median_improvement: median(
            scores
                .iter()
                .filter(|s| !s.truth.is_empty())
                .map(|s| s.improvement)
                .collect(),
        ),
        mean_seconds: scores.iter().map(|s| s.seconds).sum::<f64>() / scores.len().max(1) as f64,
    }
}
