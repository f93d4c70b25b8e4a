//! Test generator: recordings with a concealed effect (or two, or none, or physics
//! outside the vocabulary) of random magnitude, in each experiment type (gantry,
//! inverted, cart only, free decay, open-loop forcing, another lab's heavy axis),
//! quantised by the simulated encoders and DAC and written through the CSV format,
//! so that the diagnosis sees only what a rig's recording would hold.
//!
//! Without nuisance a case is the project's own simulator, the very model the
//! diagnosis replays; with it ([`truth`]) the truth differs from the declared model
//! as a real rig does. The benchmark (`diagnose --generated N`) scores both.

pub mod truth;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rt_loop::effects::{Effects, NamedEffect};
use rt_loop::params::FrictionLaw;
use rt_loop::recording::{ExperimentKind, Recording, Sidecar};
use rt_loop::reference::{Input, Reference};
use rt_loop::sim::{simulate, Drive, Experiment};
use rt_loop::{Configuration, RigParams};
use truth::{Extra, Pid};
pub use truth::{Nuisance, Part};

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
    /// Another lab's axis: 95 kg, 1 kHz, a 1 um encoder, moved by its own PID
    /// position loop; the recording declares only its mass and viscous friction,
    /// and the force as recorded (an open-loop recording: the tool does not know
    /// the controller).
    HeavyAxis,
}

impl Kind {
    /// The experiment types on the project's rig.
    pub const RIG: [Kind; 5] = [
        Kind::Gantry,
        Kind::Inverted,
        Kind::CartOnly,
        Kind::FreeDecay,
        Kind::CartForcing,
    ];

    /// Every experiment type.
    pub const ALL: [Kind; 6] = [
        Kind::Gantry,
        Kind::Inverted,
        Kind::CartOnly,
        Kind::FreeDecay,
        Kind::CartForcing,
        Kind::HeavyAxis,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Gantry => "gantry",
            Kind::Inverted => "inverted",
            Kind::CartOnly => "cart_only",
            Kind::FreeDecay => "free_decay",
            Kind::CartForcing => "cart_forcing",
            Kind::HeavyAxis => "heavy_axis",
        }
    }

    /// Whether physics outside the vocabulary can show in this experiment (the
    /// cart must travel: a free decay holds it by its stiction).
    pub fn shows_extra(self) -> bool {
        self != Kind::FreeDecay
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
            // The recorded force through the model: what acts on the force or the
            // cart's motion.
            Kind::HeavyAxis => &[
                "actuator_delay",
                "actuator_lag",
                "force_gain_error",
                "force_offset",
                "cart_coulomb_friction",
                "cart_mass_error",
                "position_dependent_friction",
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
        Kind::CartOnly | Kind::CartForcing | Kind::HeavyAxis => pair("force_offset", "track_tilt"),
        _ => false,
    }
}

/// A generated recording and what it conceals.
#[derive(Debug, Clone)]
pub struct Case {
    pub seed: u64,
    pub kind: Kind,
    pub effects: Vec<NamedEffect>,
    /// Physics outside the vocabulary the truth has.
    pub extras: Vec<Extra>,
    /// Whether the truth had any nuisance.
    pub nuisance: bool,
    pub recording: Recording,
}

/// What a case conceals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spec {
    /// Effects of the vocabulary (0, 1 or 2).
    pub effects: usize,
    /// One physics outside the vocabulary instead of the effects.
    pub extra: bool,
    /// How the truth differs from the declared model beside its effects
    /// ([`Nuisance::NONE`]: not at all, [`Nuisance::TYPICAL`]: as a real rig does).
    pub nuisance: Nuisance,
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
    random_effect_scaled(rng, effect, p, travel, 1.0)
}

/// [`random_effect`] with forces scaled by `force` (an axis of another size).
pub fn random_effect_scaled(
    rng: &mut StdRng,
    effect: &str,
    p: &RigParams,
    travel: (f64, f64),
    force: f64,
) -> NamedEffect {
    let e = |name: &str, v: f64| NamedEffect::new(effect, &[(name, v)]);
    match effect {
        "actuator_delay" => e("delay_s", rng.gen_range(0.003..0.015)),
        "actuator_lag" => e("tau_s", rng.gen_range(0.005..0.025)),
        "force_gain_error" => e("gain", 1.0 + signed(rng, 0.12, 0.3)),
        "actuator_deadzone" => e("width_n", force * rng.gen_range(0.4..1.5)),
        "force_offset" => e("offset_n", force * signed(rng, 0.4, 1.5)),
        "track_tilt" => e("angle_rad", signed(rng, 0.01, 0.05)),
        "cable_compliance" => NamedEffect::new(
            effect,
            &[
                ("stiffness_n_per_m", rng.gen_range(800.0..4000.0)),
                ("damping_ns_per_m", rng.gen_range(1.0..5.0)),
            ],
        ),
        "angle_sensor_offset" => e("offset_rad", signed(rng, 0.01, 0.05)),
        "cart_coulomb_friction" => e("coulomb_n", force * rng.gen_range(0.6..2.5)),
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
                    ("force_n", force * rng.gen_range(1.5..3.5)),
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
            // Cosines: from rest, `A cos(w t)` gives the velocity `A sin(w t) / (M w)`,
            // of zero mean, and the cart swings over `2 A / (M w^2)` (11 cm at 9 N,
            // 2 Hz); a sine's velocity `A (1 - cos(w t)) / (M w)` has the mean
            // `A / (M w)` and walked every clean run into an end stop.
            let cos = std::f64::consts::FRAC_PI_2;
            exp.drive = Drive::OpenLoop(Input::Sines {
                components: vec![
                    [rng.gen_range(7.0..9.0), rng.gen_range(2.0..3.0), cos],
                    [rng.gen_range(1.5..3.0), rng.gen_range(4.0..6.0), cos],
                ],
            });
            (exp, None)
        }
        // Driven by its own loop (see [`heavy_pid`]), recorded as open loop.
        Kind::HeavyAxis => {
            let exp = Experiment::new(
                heavy_axis(),
                Configuration::CartOnly,
                Drive::OpenLoop(Input::Zero),
                10.0,
                0.0,
                0.0,
            );
            (exp, serde_json::from_str(HEAVY_MODEL).ok())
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

/// Generate case `seed` of `kind` concealing `n_effects` (0, 1 or 2) effects, on
/// the replay model itself (no nuisance).
pub fn generate(seed: u64, kind: Kind, n_effects: usize) -> Case {
    generate_with(
        seed,
        kind,
        Spec {
            effects: n_effects,
            extra: false,
            nuisance: Nuisance::NONE,
        },
    )
}

/// The heavy axis as it is (before nuisance): 95 kg, viscous friction 250 N s/m,
/// a 1 um encoder, 1 kHz, a 3 kN drive, 1.2 m of travel.
pub fn heavy_axis() -> RigParams {
    RigParams {
        mc: Some(95.0),
        cart_friction: FrictionLaw::Linear,
        b: 250.0,
        x_resolution_m: 1e-6,
        sample_rate_hz: 1000.0,
        force_limit_n: 3000.0,
        dac_bits: 0,
        dac_range_v: 3000.0 / RigParams::default().force_per_volt(),
        track_half_length_m: 0.6,
        ..RigParams::default()
    }
    .without_rod()
}

/// What the heavy axis's recording declares: its mass and viscous friction only.
const HEAVY_MODEL: &str = r#"{"mc": 95.0, "cart_friction": "linear", "b": 250.0}"#;

/// Forces on the heavy axis are this many times the paper rig's (its Coulomb
/// friction is about 20 N where the paper's is 1.8 N).
const HEAVY_FORCE_SCALE: f64 = 12.0;

/// The heavy axis's position loop: about 25 rad/s bandwidth on 95 kg, a sine of
/// 0.1-0.25 m.
fn heavy_pid(rng: &mut StdRng) -> Pid {
    let w: f64 = rng.gen_range(20.0..30.0);
    let m = 95.0;
    Pid {
        kp: m * w * w,
        ki: m * w * w * w / 8.0,
        kd: 2.0 * 0.8 * m * w,
        tau_d_s: 0.003,
        reference: Reference::Sine {
            amplitude: rng.gen_range(0.1..0.25),
            period: rng.gen_range(2.0..4.0),
        },
    }
}

/// A physics outside the vocabulary, large enough to matter (as the edge set's
/// cogging run, which leaves millimetres unexplained): a cogging force of 0.4-1 N
/// (paper rig) with a 4-12 mm pitch, or a return spring pulling 0.6-1.5 N at the
/// ends of the travel.
fn random_extra(rng: &mut StdRng, force: f64, travel: (f64, f64)) -> Extra {
    if rng.gen_bool(0.6) {
        Extra::Cogging {
            amplitude_n: force * rng.gen_range(0.4..1.0),
            pitch_m: rng.gen_range(0.004..0.012) * if force > 1.0 { 3.0 } else { 1.0 },
            phase_rad: rng.gen_range(0.0..std::f64::consts::TAU),
        }
    } else {
        let span = (travel.1 - travel.0).max(0.01);
        Extra::ReturnSpring {
            stiffness_n_per_m: force * rng.gen_range(1.2..3.0) / span,
            center_m: 0.5 * (travel.0 + travel.1) + rng.gen_range(-0.2..0.2) * span,
        }
    }
}

/// Generate a case: `seed` and `kind` fix the experiment and the effects as
/// [`generate`] does, so that the same case with and without nuisance, or clean
/// and with an extra physics, differ by that alone.
pub fn generate_with(seed: u64, kind: Kind, spec: Spec) -> Case {
    let n_effects = if spec.extra { 0 } else { spec.effects.min(2) };
    let mut rng = StdRng::seed_from_u64(seed ^ ((kind as u64) << 40) ^ ((n_effects as u64) << 48));
    // The nuisance and the extra physics draw from their own stream.
    let mut other = StdRng::seed_from_u64(seed ^ ((kind as u64) << 40) ^ 0x6e75_6973_616e_6365);
    let heavy = kind == Kind::HeavyAxis;
    let (mut exp, model) = experiment(&mut rng, kind);
    let pid = heavy.then(|| heavy_pid(&mut rng));
    // The cart's travel in the nominal run, for a rough spot it will cross.
    let travel = {
        let r = if heavy {
            truth::run(
                &exp,
                &exp.params,
                &Nuisance::NONE,
                &[],
                pid.clone(),
                &mut other,
            )
        } else {
            simulate(&exp).recording
        };
        r.x.iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)))
    };
    let force = if heavy { HEAVY_FORCE_SCALE } else { 1.0 };
    let pool = kind.effects();
    let mut chosen: Vec<NamedEffect> = Vec::new();
    while chosen.len() < n_effects {
        let name = pool[rng.gen_range(0..pool.len())];
        if chosen
            .iter()
            .any(|c| c.effect == name || look_alike(kind, &c.effect, name))
        {
            continue;
        }
        chosen.push(random_effect_scaled(
            &mut rng,
            name,
            &exp.params,
            travel,
            force,
        ));
    }
    exp.effects = Effects::from_named(&chosen).unwrap_or_default();
    let extras: Vec<Extra> = if spec.extra && kind.shows_extra() {
        vec![random_extra(&mut other, force, travel)]
    } else {
        Vec::new()
    };
    let nuisance = spec.nuisance;
    // With an offset the encoder reads theta0 + offset at rest: the sidecar's initial
    // state is what the recording shows, so the true start is the same rod angle.
    let mut rec = if nuisance.is_none() && extras.is_empty() && pid.is_none() {
        simulate(&exp).recording
    } else {
        let params = if nuisance.parameters {
            truth::perturb(&exp.params, &mut other)
        } else {
            exp.params.clone()
        };
        truth::run(&exp, &params, &nuisance, &extras, pid, &mut other)
    };
    if heavy {
        // The tool sees a recorded force and no controller.
        rec.meta = Sidecar {
            experiment: ExperimentKind::OpenLoop,
            configuration: Configuration::CartOnly,
            sample_rate_hz: exp.params.sample_rate_hz,
            controller: None,
            reference: None,
            input: None,
            model: None,
            extra: serde_json::Map::new(),
        };
        rec.r = None;
    }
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
        extras,
        nuisance: !spec.nuisance.is_none(),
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
    /// The truth had physics outside the vocabulary.
    pub extra: bool,
    /// The verdict, as the report's JSON spells it.
    pub verdict: String,
    /// Relative error of each concealed effect's first parameter, when named:
    /// |fitted - true| / |true - neutral|.
    pub param_error: Vec<f64>,
    /// Fractional drop of the combined held-out error (RMS over signals, in
    /// floor units).
    pub improvement: f64,
    pub seconds: f64,
    /// Whether the held-out data show every concealed effect ([`shown`]), when
    /// measured.
    pub shown: Option<bool>,
}

impl CaseScore {
    /// Right by the benchmark's criterion for the case: a pair has both effects
    /// named, anything else its first effect named first (or the verdict it asks).
    pub fn right(&self) -> bool {
        if self.truth.len() == 2 {
            self.all_found
        } else {
            self.top1
        }
    }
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
    // A finding stands for a concealed effect it lists among its alternatives when
    // the experiment cannot tell the two apart: by this kind's design (`look_alike`)
    // or by the physics the report itself goes by
    // (`candidates::structural_look_alike`, a delay and a lag within a closed loop;
    // `candidates::alike_beside`, an encoder offset and a tilt beside a force offset).
    let data = super::data::Data::new(&case.recording, &RigParams::default()).ok();
    let found_here: Vec<&str> = found.iter().map(String::as_str).collect();
    let alike = |a: &str, b: &str| {
        look_alike(case.kind, a, b)
            || data.as_ref().is_some_and(|d| {
                super::candidates::structural_look_alike(a, b, d)
                    || super::candidates::alike_beside(a, b, &found_here, d)
            })
    };
    let stands_for = |d: &super::report::Finding, name: &str| {
        d.effect == name
            || (alike(&d.effect, name) && d.alternatives.iter().any(|a| a.effect == name))
    };
    let named = |name: &str| -> Option<&super::report::Finding> {
        rep.diagnosis.iter().find(|d| stands_for(d, name))
    };
    let verdict = serde_json::to_value(rep.verdict)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    let extra = !case.extras.is_empty();
    let top1 = match case.effects.first() {
        // Physics outside the vocabulary is right when called unexplained.
        None if extra => rep.verdict == super::report::Verdict::Unexplained,
        None => rep.verdict == super::report::Verdict::NoSignificantMismatch,
        Some(e) => rep.diagnosis.first().is_some_and(|d| {
            stands_for(d, &e.effect) || case.effects.iter().any(|o| o.effect == d.effect)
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
        extra,
        verdict,
        param_error,
        improvement: if before > 0.0 {
            1.0 - after / before
        } else {
            0.0
        },
        seconds,
        shown: None,
    }
}

/// Whether the held-out data show each of a case's concealed effects by the
/// search's own margin: the true effects, on the declared parameters (what the
/// search can fit), score at least [`crate::select::SIGNIFICANT_DROP`] below the
/// same model without any one of them (the declared model, for a single effect),
/// on the problem the diagnosis scores with `opts`. Nuisance can hide an effect
/// entirely (a 6 ms lag in a loop of the cart alone: 1.32 floors held out against
/// the declared model's 1.42), and a search that must find a step of that margin
/// cannot name what its data do not show. `None` without concealed effects.
pub fn shown(case: &Case, opts: &super::Options) -> Option<bool> {
    if case.effects.is_empty() {
        return None;
    }
    let data = super::data::Data::new(&case.recording, &RigParams::default()).ok()?;
    let setup = super::Setup::new(&data, opts);
    let prob = setup.problem(&data);
    let score = |effects: &[NamedEffect]| -> Option<f64> {
        let mut model = prob.nominal.clone();
        model.effects = Effects::from_named(effects).ok()?;
        Some(prob.held_out(&model).1)
    };
    let all = score(&case.effects)?;
    let without_each: Option<Vec<f64>> = each_left_out(&case.effects)
        .iter()
        .map(|rest| score(rest))
        .collect();
    let keep = 1.0 - super::select::SIGNIFICANT_DROP;
    Some(without_each?.iter().all(|w| all <= keep * w))
}

/// `effects` without each of them in turn, in their order.
pub fn each_left_out(effects: &[NamedEffect]) -> Vec<Vec<NamedEffect>> {
    (0..effects.len())
        .map(|i| {
            let mut rest = effects.to_vec();
            rest.remove(i);
            rest
        })
        .collect()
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
    /// Fraction of cases with physics outside the vocabulary reported as
    /// `unexplained`.
    pub extra_unexplained: f64,
    /// Median relative parameter error of the named concealed effects.
    pub median_param_error: f64,
    /// Fraction of named concealed effects whose parameter is within 25 %.
    pub params_within_25: f64,
    /// Median held-out improvement over the cases with an effect.
    pub median_improvement: f64,
    pub mean_seconds: f64,
    /// [`Summary::top1_single`] and [`Summary::both_found`] over the cases whose
    /// held-out data show their effects ([`shown`]), and how many those are.
    pub top1_single_shown: f64,
    pub both_found_shown: f64,
    pub singles_shown: usize,
    pub pairs_shown: usize,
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
        .filter(|s| s.truth.is_empty() && !s.extra)
        .map(|s| s.top1)
        .collect();
    let extra: Vec<bool> = scores.iter().filter(|s| s.extra).map(|s| s.top1).collect();
    let shown_of = |k: usize| -> Vec<bool> {
        scores
            .iter()
            .filter(|s| s.truth.len() == k && s.shown == Some(true))
            .map(CaseScore::right)
            .collect()
    };
    let (singles_shown, pairs_shown) = (shown_of(1), shown_of(2));
    let perr: Vec<f64> = scores.iter().flat_map(|s| s.param_error.clone()).collect();
    let within: Vec<bool> = perr.iter().map(|e| *e <= 0.25).collect();
    Summary {
        cases: scores.len(),
        top1_single: frac(single),
        both_found: frac(both),
        clean_correct: frac(clean),
        extra_unexplained: frac(extra),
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
        singles_shown: singles_shown.len(),
        pairs_shown: pairs_shown.len(),
        top1_single_shown: frac(singles_shown),
        both_found_shown: frac(pairs_shown),
    }
}
