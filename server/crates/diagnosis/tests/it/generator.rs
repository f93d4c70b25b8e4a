//! The diagnosis on recordings with a concealed effect: the project's simulator with
//! a random effect of the vocabulary (or two, or none) of random magnitude, in each
//! experiment type, quantised, handed over as a recording only. Scores top-1 effect,
//! parameter error and held-out improvement, and asserts a floor on each.
//! `DIAG_SEEDS=n` runs n seeds per cell (the benchmark mode is
//! `cartpole-lab diagnose --generated N`).

use diagnosis::generator::{generate, score, summarise, Kind};
use diagnosis::{diagnose, Options};
use rt_loop::RigParams;
use std::time::Instant;

#[test]
fn concealed_effects_are_found_fitted_and_improve_held_out_error() {
    let seeds: u64 = std::env::var("DIAG_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let opts = Options {
        max_effects: 2,
        ..Options::default()
    };
    let mut scores = Vec::new();
    for kind in Kind::RIG {
        for n_effects in 0..=2 {
            for seed in 0..seeds {
                let case = generate(7 + seed, kind, n_effects);
                let t = Instant::now();
                let out = diagnose(&case.recording, &RigParams::default(), &opts, &|_, _| {})
                    .expect("diagnosis");
                let s = score(&case, &out, t.elapsed().as_secs_f64());
                eprintln!(
                    "{:<10} {:?} -> {:?} top1 {} param err {:?} improvement {:.2}",
                    kind.name(),
                    s.truth,
                    s.found,
                    s.top1,
                    s.param_error,
                    s.improvement
                );
                scores.push(s);
            }
        }
    }
    let sum = summarise(&scores);
    eprintln!("{sum:#?}");
    assert!(sum.top1_single >= 0.75, "top-1 {}", sum.top1_single);
    assert!(sum.both_found >= 0.5, "both {}", sum.both_found);
    assert!(sum.clean_correct >= 0.75, "clean {}", sum.clean_correct);
    assert!(
        sum.params_within_25 >= 0.75,
        "within 25 % {}",
        sum.params_within_25
    );
    assert!(
        sum.median_param_error <= 0.25,
        "param {}",
        sum.median_param_error
    );
    assert!(
        sum.median_improvement >= 0.5,
        "improvement {}",
        sum.median_improvement
    );
}

/// A clean simulator run with large reversals (5 cm square, 8 s period): the cart
/// sticks and slips at each hold, and where a short prediction starts within its
/// encoder count decides when it breaks away. The verdict's floor must allow for
/// that: this run was once reported `unexplained`.
#[test]
fn a_clean_run_with_large_reversals_has_no_significant_mismatch() {
    use diagnosis::report::Verdict;
    use rt_loop::recording::Recording;
    use rt_loop::reference::Reference;
    use rt_loop::sim::{simulate, Experiment};
    use rt_loop::Configuration;
    let exp = Experiment::state_feedback(
        RigParams::default(),
        Configuration::Gantry,
        [135.10, 45.34, -55.78, 4.149, -146.36],
        Reference::Square {
            amplitude: 0.05,
            period: 8.0,
        },
        12.0,
    );
    let rec = simulate(&exp).recording;
    let rec = Recording::from_reader(&rec.sidecar_json(), rec.csv_string().as_bytes(), "clean")
        .expect("round trip");
    let out =
        diagnose(&rec, &RigParams::default(), &Options::default(), &|_, _| {}).expect("diagnosis");
    assert_eq!(
        out.report.verdict,
        Verdict::NoSignificantMismatch,
        "{}",
        out.report.summary()
    );
}

/// RMS difference (m) of two recordings' cart positions.
/// The generator's case `seed` of `kind` with `effects` concealed and no nuisance
/// (the replay model itself).
fn exact_case(seed: u64, kind: Kind, effects: usize) -> diagnosis::generator::Case {
    case_of(seed, kind, effects, false)
}

/// The generator's case with its nuisance: the truth's parameters off within
/// their tolerances, a finer integrator, noise, jitter.
fn nuisance_case(seed: u64, kind: Kind, effects: usize) -> diagnosis::generator::Case {
    case_of(seed, kind, effects, true)
}

fn case_of(seed: u64, kind: Kind, effects: usize, nuisance: bool) -> diagnosis::generator::Case {
    use diagnosis::generator::{generate_with, Nuisance, Spec};
    let spec = Spec {
        effects,
        extra: false,
        nuisance: if nuisance {
            Nuisance::TYPICAL
        } else {
            Nuisance::NONE
        },
    };
    generate_with(seed, kind, spec)
}

/// `case` diagnosed with the default options against the default rig.
fn diagnosed(case: &diagnosis::generator::Case) -> diagnosis::Outcome {
    diagnose(
        &case.recording,
        &RigParams::default(),
        &Options::default(),
        &|_, _| {},
    )
    .expect("diagnosis")
}

/// The report of `case`, a single concealed `effect`: `explained`, with a finding.
fn explained_single(case: &diagnosis::generator::Case, effect: &str) -> diagnosis::report::Report {
    assert_eq!(case.effects[0].effect, effect);
    let r = diagnosed(case).report;
    assert_eq!(
        r.verdict,
        diagnosis::report::Verdict::Explained,
        "{}",
        r.summary()
    );
    assert!(!r.diagnosis.is_empty(), "a finding: {}", r.summary());
    r
}

fn x_rms(a: &rt_loop::recording::Recording, b: &rt_loop::recording::Recording) -> f64 {
    let n = a.len().min(b.len());
    let ss: f64 = (0..n).map(|k| (a.x[k] - b.x[k]).powi(2)).sum();
    (ss / n as f64).sqrt()
}

/// The truth with nuisance is not the replay model: the same case drifts from the
/// model's run by more than an encoder count, yet by less than a concealed effect
/// moves it (the nuisance is what a real rig adds, not an effect); the recording
/// still reads back through the format as the declared experiment.
#[test]
fn the_nuisance_moves_the_truth_by_less_than_an_effect() {
    let step = RigParams::default().x_resolution_m;
    for kind in [Kind::Gantry, Kind::CartOnly] {
        let model = exact_case(3, kind, 0);
        let real = nuisance_case(3, kind, 0);
        assert_eq!(real.recording.meta, model.recording.meta, "{}", kind.name());
        let nuisance = x_rms(&model.recording, &real.recording);
        let effect = x_rms(&model.recording, &exact_case(3, kind, 1).recording);
        eprintln!(
            "{}: nuisance {nuisance:.2e} m, one effect {effect:.2e} m",
            kind.name()
        );
        assert!(nuisance > step, "{}: nuisance {nuisance}", kind.name());
        assert!(
            nuisance < 0.5 * effect,
            "{}: {nuisance} vs {effect}",
            kind.name()
        );
    }
}

/// Each part of the nuisance (the benchmark's `--nuisance-parts`) on its own moves
/// the truth off the replay model, and all of them together are the whole nuisance.
#[test]
fn each_part_of_the_nuisance_moves_the_truth_on_its_own() {
    use diagnosis::generator::{generate_with, Nuisance, Part, Spec};
    let spec = |nuisance| Spec {
        effects: 0,
        extra: false,
        nuisance,
    };
    assert_eq!(Nuisance::TYPICAL.only(|_| true), Nuisance::TYPICAL);
    assert!(Nuisance::TYPICAL.only(|_| false).is_none());
    let model = generate_with(3, Kind::Gantry, spec(Nuisance::NONE)).recording;
    for part in Part::ALL {
        let only = Nuisance::TYPICAL.only(|p| p == part);
        assert!(!only.is_none(), "{part:?}");
        let real = generate_with(3, Kind::Gantry, spec(only)).recording;
        let moved = x_rms(&model, &real);
        assert!(
            moved > 0.0,
            "{part:?} alone left the truth the replay model"
        );
    }
}

/// The heavy axis's recording is what another lab hands over: 1 kHz, open loop with
/// the force as recorded, only the mass and the viscous friction declared (its
/// 1 um encoder is found in the data, its 3 kN drive is not clipped to the paper
/// rig's 15 N), no angle.
#[test]
fn the_heavy_axis_recording_declares_only_mass_and_friction() {
    use diagnosis::data::{Data, Quantisation};
    use rt_loop::recording::ExperimentKind;
    let case = generate(2, Kind::HeavyAxis, 1);
    let rec = &case.recording;
    assert_eq!(rec.meta.sample_rate_hz, 1000.0);
    assert_eq!(rec.meta.experiment, ExperimentKind::OpenLoop);
    assert!(rec.meta.controller.is_none() && rec.meta.input.is_none());
    let model = rec.meta.model.as_ref().expect("model");
    let mut keys: Vec<&str> = model.keys().map(|k| k.as_str()).collect();
    keys.sort();
    assert_eq!(keys, ["b", "cart_friction", "mc"]);
    let u_max = rec.u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(u_max > 100.0, "the axis's loop commands {u_max} N");
    let data = Data::new(rec, &RigParams::default()).expect("data");
    match data.quantisation[0] {
        Quantisation::Found(q) => assert!((q - 1e-6).abs() < 1e-9, "step {q}"),
        other => panic!("{other:?}"),
    }
    assert!(data.params.force_limit_n >= u_max);
    assert_eq!(data.signals().len(), 1);
}

/// The generator's inverted rod behind a 24 ms actuator lag: the lag makes the loop
/// less damped, and over the horizons where the declared model misses most (0.5 s
/// and longer) the replay from estimated starts drifts apart with the true lag too,
/// so the first search leaves the mismatch unexplained. On the 0.25 s horizons the
/// lag is found, and judged on those horizons built again about the corrected
/// model (whose replay is more sensitive to its start than the declared one's) it
/// is down at the noise: explained, by the lag, on the 0.25 s horizon.
#[test]
fn a_lag_that_undamps_the_loop_is_explained_on_the_shortest_horizons() {
    let case = exact_case(1000, Kind::Inverted, 1);
    let tau = case.effects[0].parameters["tau_s"];
    assert!(tau > 0.02, "the case is a lag of 20 ms or more: {tau}");
    let r = explained_single(&case, "actuator_lag");
    let first = &r.diagnosis[0];
    assert_eq!(first.effect, "actuator_lag", "{}", r.summary());
    let fitted = first.parameters["tau_s"];
    assert!(
        (fitted - tau).abs() <= 0.25 * tau,
        "tau_s {fitted} against {tau}"
    );
    assert_eq!(r.fit.horizon_s, Some(0.25), "{:?}", r.fit);
}

/// The generator's inverted loop with a weak amplifier (gain 0.83) and a Coulomb
/// friction of 2.4 N loses its rod at 3.7 s: the cart runs into its end stop and
/// stays there for the remaining 16 s while the rod swings. The run is diagnosed up
/// to the stop; scored over all of it, its held-out part (the cart at the stop) held
/// nothing and the run was called clean.
#[test]
fn a_loop_that_ends_at_its_end_stop_is_diagnosed_before_it() {
    use diagnosis::report::Verdict;
    let case = exact_case(1002, Kind::Inverted, 2);
    let truth: Vec<&str> = case.effects.iter().map(|e| e.effect.as_str()).collect();
    assert_eq!(truth, ["force_gain_error", "cart_coulomb_friction"]);
    let data = diagnosis::data::Data::new(&case.recording, &RigParams::default()).expect("data");
    assert!(data.duration() < 4.0, "cut at {} s", data.duration());
    let out = diagnosed(&case);
    let r = &out.report;
    assert_ne!(r.verdict, Verdict::NoSignificantMismatch, "{}", r.summary());
    let first = r.diagnosis.first().expect("a finding");
    assert!(truth.contains(&first.effect.as_str()), "{}", r.summary());
}

/// The generator's inverted rod with a -11 mrad encoder offset and a 23 % heavier
/// cart, its sensors noisy (0.15 counts, nothing else of the nuisance): the declared
/// model misses by 35 floors and a 10.9 mrad track tilt (the offset's look-alike
/// with the rod up) takes it down to 3.3. That tilt was once taken for the
/// tolerances, as a force of `M g sin(a)` that the friction's 8 % could make, and the
/// run called `no_significant_mismatch`; with the rod mounted a tilt also turns the
/// rod's equilibrium, which no tolerance makes beyond half an encoder count.
#[test]
fn a_tilt_with_the_rod_on_is_not_taken_for_the_tolerances() {
    use diagnosis::generator::{generate_with, Nuisance, Part, Spec};
    let spec = Spec {
        effects: 2,
        extra: false,
        nuisance: Nuisance::TYPICAL.only(|p| p == Part::Noise),
    };
    let case = generate_with(1000, Kind::Inverted, spec);
    assert_eq!(case.effects[0].effect, "angle_sensor_offset");
    let r = diagnosed(&case).report;
    assert_ne!(
        r.verdict,
        diagnosis::report::Verdict::NoSignificantMismatch,
        "{}",
        r.summary()
    );
    let first = &r.diagnosis[0];
    let named = |e: &str| first.effect == e || first.alternatives.iter().any(|a| a.effect == e);
    assert!(
        named("angle_sensor_offset") || named("track_tilt"),
        "{}",
        r.summary()
    );
}

/// The generator's open-loop cart forcing with a 1.12 N force offset (no nuisance):
/// the verdict's split-friction check matched it only by moving the friction's two
/// directions apart by 4 tolerances and the cart mass by 3.5, and so called the run
/// `no_significant_mismatch`; such a move does not veto, and the offset is found.
#[test]
fn a_check_that_needs_the_parameters_beyond_their_tolerances_does_not_veto() {
    let case = exact_case(1004, Kind::CartForcing, 1);
    let r = explained_single(&case, "force_offset");
    let first = &r.diagnosis[0];
    assert_eq!(first.effect, "force_offset", "{}", r.summary());
    let (want, got) = (
        case.effects[0].parameters["offset_n"],
        first.parameters["offset_n"],
    );
    assert!(
        (got - want).abs() <= 0.25 * want.abs(),
        "offset {got} N, truth {want} N"
    );
}

/// The generator's open-loop cart forcing with a -0.55 N force offset and its
/// nuisance: the split-friction check matched it (51 floors down to 1.8) with
/// every move of its basis within two tolerances, but one direction's viscous
/// friction moved by the common move and both splits together, 2.9 of its own
/// tolerances. Such a move does not veto: the offset, or the track tilt that
/// looks like it on a level cart, with the other among its alternatives.
#[test]
fn a_check_that_needs_one_coefficient_beyond_its_tolerance_does_not_veto() {
    let case = nuisance_case(1001, Kind::CartForcing, 1);
    let r = explained_single(&case, "force_offset");
    let first = &r.diagnosis[0];
    let named = |e: &str| first.effect == e || first.alternatives.iter().any(|a| a.effect == e);
    assert!(
        named("force_offset") && named("track_tilt"),
        "{}",
        r.summary()
    );
}

/// The generator's clean closed-loop gantry run with its nuisance (seed 1004): the
/// declared model misses by 6 floors where the cart sticks and slips, and a dead
/// zone of 0.12 N (beside the declared Coulomb level of 1.8 N, held to 8 %) takes
/// it down to 1.4. An effect the tolerances can make is no mismatch.
#[test]
fn a_first_effect_within_what_the_tolerances_make_is_no_mismatch() {
    use diagnosis::report::Verdict;
    let case = nuisance_case(1004, Kind::Gantry, 0);
    assert!(case.effects.is_empty() && case.extras.is_empty());
    let r = &diagnosed(&case).report;
    assert_eq!(r.verdict, Verdict::NoSignificantMismatch, "{}", r.summary());
    assert!(r.diagnosis.is_empty(), "{}", r.summary());
    // The report says what the tolerances account for.
    let t = r
        .within_tolerances
        .as_ref()
        .expect("what the tolerances make");
    assert!(t.floors < t.nominal_floors, "{}", r.summary());
    assert!(r
        .summary()
        .contains("Within the declared parameters' tolerances"));
}

/// Parameter `key` of `effect` as the report found it and as the case concealed it;
/// fails, printing the report, if the report does not name the effect.
fn fitted_and_true(
    r: &diagnosis::report::Report,
    case: &diagnosis::generator::Case,
    effect: &str,
    key: &str,
) -> (f64, f64) {
    let found = r
        .diagnosis
        .iter()
        .find(|d| d.effect == effect)
        .unwrap_or_else(|| panic!("{effect} not found: {}", r.summary()));
    let truth = case
        .effects
        .iter()
        .find(|t| t.effect == effect)
        .expect("truth");
    (found.parameters[key], truth.parameters[key])
}

/// The generator's heavy axis with a 17 N force offset and a 17 % heavier mass, no
/// quantisation declared: the floor is 1 um and the robust loss's valley as
/// narrow, and the mass's joint descent from the offset's lone fit stalled at
/// 96 kg of 111. Descending with the loss's scale widened first (graduated
/// non-convexity), the joint fit finds both, each within 5 %.
#[test]
fn a_joint_fit_reaches_a_pair_beyond_the_robust_losss_narrow_valley() {
    use diagnosis::report::Verdict;
    let case = exact_case(1000, Kind::HeavyAxis, 2);
    let r = &diagnosed(&case).report;
    assert_eq!(r.verdict, Verdict::Explained, "{}", r.summary());
    for (e, key) in [("force_offset", "offset_n"), ("cart_mass_error", "mass_kg")] {
        let (v, t) = fitted_and_true(r, &case, e, key);
        assert!((v - t).abs() <= 0.05 * t.abs(), "{e}: {v} against {t}");
    }
}

/// The generator's open-loop cart forcing with a 0.63 kg effective cart mass and
/// 2.1 N of Coulomb friction: a dead zone of 2.1 N explains most of it alone, more
/// than the friction does, and nothing adds enough to it; the search from the
/// first round's runner-up finds the friction and the mass, both within 25 %.
#[test]
fn a_pair_hidden_behind_a_look_alike_first_effect_is_found_from_the_runner_up() {
    use diagnosis::report::Verdict;
    let case = exact_case(1000, Kind::CartForcing, 2);
    let truth: Vec<&str> = case.effects.iter().map(|e| e.effect.as_str()).collect();
    assert_eq!(truth, ["cart_mass_error", "cart_coulomb_friction"]);
    let out = diagnosed(&case);
    let r = &out.report;
    assert_eq!(r.verdict, Verdict::Explained, "{}", r.summary());
    for (e, key) in [
        ("cart_mass_error", "mass_kg"),
        ("cart_coulomb_friction", "coulomb_n"),
    ] {
        let (v, t) = fitted_and_true(r, &case, e, key);
        assert!((v - t).abs() <= 0.25 * t, "{e} {key} {v} against {t}");
    }
}

/// The generator's inverted loop with a 0.83 force gain and 2.4 N of Coulomb
/// friction: on top of the gain, a later round's one-step screen ranks a dead zone,
/// the friction's look-alike in a closed loop, above the friction itself, which was
/// then never fitted jointly; the look-alike of the round's best is fitted too, and
/// the pair is the gain and the friction, both within 25 %.
#[test]
fn a_later_round_fits_the_look_alike_that_its_screen_left_out() {
    gain_and_coulomb_found(&exact_case(1002, Kind::Inverted, 2));
}

/// The same loop and pair with the generator's nuisance: the greedy search takes
/// the friction alone (at 3.3 N it stands in for the gain too), the branch from the
/// runner-up ends on the gain and the friction 45 % lower, and that branch is kept:
/// both within 25 %.
#[test]
fn a_branch_that_ends_well_below_the_greedy_search_is_kept() {
    gain_and_coulomb_found(&nuisance_case(1002, Kind::Inverted, 2));
}

/// `case` conceals a force gain and Coulomb friction, and its report explains it
/// by both, each within 25 % of its deviation from neutral.
fn gain_and_coulomb_found(case: &diagnosis::generator::Case) {
    pair_explained(
        case,
        [
            ("force_gain_error", "gain", 1.0),
            ("cart_coulomb_friction", "coulomb_n", 0.0),
        ],
    );
}

/// `case` conceals the two effects of `pair` (effect, key parameter, its neutral
/// value), in that order, and its report is `explained` by both, each key within
/// 25 % of its deviation from neutral.
fn pair_explained(
    case: &diagnosis::generator::Case,
    pair: [(&str, &str, f64); 2],
) -> diagnosis::report::Report {
    use diagnosis::report::Verdict;
    let truth: Vec<&str> = case.effects.iter().map(|e| e.effect.as_str()).collect();
    assert_eq!(truth, pair.map(|(e, _, _)| e));
    let r = diagnosed(case).report;
    assert_eq!(r.verdict, Verdict::Explained, "{}", r.summary());
    for (e, key, neutral) in pair {
        let (v, t) = fitted_and_true(&r, case, e, key);
        assert!(
            (v - t).abs() <= 0.25 * (t - neutral).abs(),
            "{e} {key} {v} against {t}"
        );
    }
    r
}

/// The generator's inverted loop with a 0.59 kg cart (declared 0.86 kg) and its
/// nuisance: the mass's training cost has two valleys, at 0.53 and 0.66 kg, and the
/// first, which a six-point scan of the box found, scores worse held out than the
/// declared model, so a force gain was named first. The twelve-point scan finds the
/// other: the mass named first, within 30 % of its deviation from the declared
/// mass.
#[test]
fn a_light_cart_in_a_closed_loop_is_named_before_a_gain() {
    let case = nuisance_case(1002, Kind::Inverted, 1);
    let r = explained_single(&case, "cart_mass_error");
    assert_eq!(r.diagnosis[0].effect, "cart_mass_error", "{}", r.summary());
    let declared = RigParams::default().mc();
    let (v, t) = fitted_and_true(&r, &case, "cart_mass_error", "mass_kg");
    assert!(
        (v - t).abs() <= 0.3 * (t - declared).abs(),
        "mass {v} kg against {t} kg (declared {declared} kg)"
    );
}

/// The generator's heavy axis with nuisance, 22 N of Coulomb friction and a 40 N
/// rough spot 3 cm wide at -26 mm: alone, the spot's fit takes the friction missing
/// everywhere and lands at +100 mm, and one step from there on top of the friction
/// raised the training cost, so it was never fitted jointly and the friction stood
/// alone, `unexplained`. A later round's screen scans such an effect (its lone fit
/// took a share of the training cost, a step from it on top of the chosen effects
/// explains nothing) over its box again: the friction and the spot, the spot's
/// centre within 2 mm.
#[test]
fn a_later_round_scans_an_effect_of_several_parameters_again() {
    let case = nuisance_case(1014, Kind::HeavyAxis, 2);
    let r = &pair_explained(
        &case,
        [
            ("cart_coulomb_friction", "coulomb_n", 0.0),
            ("position_dependent_friction", "force_n", 0.0),
        ],
    );
    let (v, t) = fitted_and_true(r, &case, "position_dependent_friction", "center_m");
    assert!((v - t).abs() <= 0.002, "centre {v} m against {t} m");
}

/// The benchmark's scoring: a finding stands for a concealed effect it lists as its
/// alternative only where the experiment cannot tell the two apart. A delay and a lag
/// act alike within a closed loop (the cart alone under its controller), not in an
/// open-loop forcing, where the recorded command shows the lag's phase.
#[test]
fn a_finding_stands_for_its_alternative_only_where_the_physics_makes_them_alike() {
    use diagnosis::generator::score;
    use diagnosis::report::{Alternative, Finding};
    let lag = || rt_loop::effects::NamedEffect {
        effect: "actuator_lag".into(),
        parameters: [("tau_s".to_string(), 0.006)].into_iter().collect(),
    };
    let mut closed = exact_case(1004, Kind::CartOnly, 0);
    closed.effects = vec![lag()];
    let mut open = exact_case(1004, Kind::CartForcing, 0);
    open.effects = vec![lag()];
    let mut out = diagnosed(&closed);
    let delay_beside = |alternatives: Vec<Alternative>| Finding {
        effect: "actuator_delay".into(),
        parameters: [("delay_s".to_string(), 0.006)].into_iter().collect(),
        evidence: String::new(),
        improvement: 0.6,
        alternatives,
        separating_experiment: None,
    };
    let the_lag = Alternative {
        effect: "actuator_lag".into(),
        parameters: [("tau_s".to_string(), 0.0061)].into_iter().collect(),
        improvement: 0.6,
    };
    out.report.verdict = diagnosis::report::Verdict::Explained;
    out.report.diagnosis = vec![delay_beside(vec![the_lag])];
    let s = score(&closed, &out, 0.0);
    assert!(s.right(), "closed loop, lag listed: {s:?}");
    assert!(s.param_error[0] < 0.05, "{:?}", s.param_error);
    assert!(!score(&open, &out, 0.0).right(), "open loop");
    out.report.diagnosis = vec![delay_beside(Vec::new())];
    assert!(!score(&closed, &out, 0.0).right(), "lag not listed");
}

/// A track tilt `a` with the rod on is an encoder offset `-a` beside a force offset
/// `-M g sin a` (seed eq. 1 with the tilt): the two replays of a gantry run agree
/// to a small part of what either moves the replay by.
#[test]
fn a_tilt_is_an_encoder_offset_beside_a_force_offset() {
    use diagnosis::data::Data;
    use diagnosis::replay::{predict, Method, Model, Opts};
    use rt_loop::effects::Effects;
    let case = exact_case(1000, Kind::Gantry, 0);
    let data = Data::new(&case.recording, &RigParams::default()).expect("data");
    let p = &data.params;
    let a = 0.03;
    let model = |effects: Effects| Model {
        params: p.clone(),
        effects,
    };
    let tilted = model(Effects {
        track_tilt_rad: a,
        ..Effects::default()
    });
    let offsets = model(Effects {
        angle_offset_rad: -a,
        force_offset_n: -p.total_mass() * p.g * a.sin(),
        ..Effects::default()
    });
    let method = Method::Shooting {
        horizon: 500,
        closed: true,
    };
    let run = |m: &Model| predict(&data, m, method, 0..data.len(), Opts::default());
    let (t, o, n) = (run(&tilted), run(&offsets), run(&model(Effects::default())));
    let rms = |a: &[f64], b: &[f64]| {
        (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
    };
    let apart = rms(&t.x, &o.x);
    let moved = rms(&t.x, &n.x);
    assert!(
        apart < 0.02 * moved,
        "x: {apart} apart, the tilt moves it {moved}"
    );
    // The encoder reads the same angle in both.
    let apart = rms(&t.theta, &o.theta);
    let moved = rms(&t.theta, &n.theta);
    assert!(
        apart < 0.02 * moved,
        "theta: {apart} apart, the tilt moves it {moved}"
    );
}

/// The generator's gantry with a force offset and a 45 mrad tilt, with nuisance, is
/// diagnosed as an encoder offset beside a force offset: the report lists the tilt
/// that pair is, within 25 %, and the benchmark counts the pair found.
#[test]
fn a_tilt_found_as_an_encoder_offset_beside_a_force_offset_is_listed() {
    use diagnosis::generator::score;
    let case = nuisance_case(1004, Kind::Gantry, 2);
    let out = diagnosed(&case);
    let Some(f) = out
        .report
        .diagnosis
        .iter()
        .find(|f| f.effect == "angle_sensor_offset")
    else {
        // Named as the tilt itself: nothing to list.
        assert!(score(&case, &out, 0.0).right(), "{}", out.report.summary());
        return;
    };
    let tilt = f
        .alternatives
        .iter()
        .find(|a| a.effect == "track_tilt")
        .unwrap_or_else(|| panic!("{}", out.report.summary()));
    let truth = case
        .effects
        .iter()
        .find(|e| e.effect == "track_tilt")
        .map(|e| e.parameters["angle_rad"])
        .expect("the case conceals a tilt");
    let got = tilt.parameters["angle_rad"];
    assert!(
        (got - truth).abs() <= 0.25 * truth.abs(),
        "{got} vs {truth}"
    );
    assert!(score(&case, &out, 0.0).right(), "{}", out.report.summary());
}

/// The generator's cart forcing with a concealed effect and its nuisance pushes the
/// cart into an end stop, and the refined horizons leave the segments there out.
/// A training fit replays only the segments it fits, by their number along the
/// run: its residuals are those of a replay of every segment. Once segments number
/// differently from their place in the horizon's list, a fit that replayed by the
/// list's index left some of its segments unreplayed and scored them as diverged.
#[test]
fn segments_left_out_at_an_end_stop_do_not_shift_the_ones_a_fit_replays() {
    use diagnosis::replay::predict;
    use diagnosis::{Options, Setup};
    let case = nuisance_case(1001, Kind::CartForcing, 1);
    let data = diagnosis::data::Data::new(&case.recording, &RigParams::default()).expect("data");
    let setup = Setup::new(&data, &Options::default());
    let prob = setup.problem(&data);
    let shifted = prob.horizons.iter().any(|h| {
        let fitted = h.fit_segments(prob.train.clone());
        let starts = h.starts();
        fitted.iter().any(|&i| starts[i] != i * h.samples)
    });
    assert!(
        shifted,
        "no fitted segment renumbered: the case tests nothing"
    );
    let whole: Vec<f64> = prob
        .horizons
        .iter()
        .flat_map(|h| {
            let p = predict(&data, &prob.nominal, h.method, 0..data.len(), prob.opts);
            let idx = h.fit_segments(prob.train.clone());
            h.residuals_on(&data, &p, &idx, prob.robust)
        })
        .collect();
    let fitted = prob.residuals(&prob.nominal);
    assert_eq!(fitted.len(), whole.len());
    for (k, (a, b)) in fitted.iter().zip(&whole).enumerate() {
        assert!(
            (a - b).abs() <= 1e-9 * b.abs().max(1.0),
            "row {k}: {a} against {b}"
        );
    }
}

/// The benchmark tells the cases whose held-out data show their effects from those
/// whose nuisance hides them: with its nuisance, the cart alone's 6 ms lag (seed
/// 1004) scores 1.32 floors held out against the declared model's 1.42, under the
/// search's 25 % step, while its 0.6-1.5 N dead zone (seed 1001) stands far out.
/// In a pair, each effect must show beside the other: a gain found alone there
/// leaves a 4 ms delay (seed 1003) a few per cent.
#[test]
fn the_benchmark_tells_what_the_held_out_data_show() {
    use diagnosis::generator::shown;
    let opts = diagnosis::Options::default();
    let single = |seed| nuisance_case(seed, Kind::CartOnly, 1);
    let lag = single(1004);
    assert_eq!(lag.effects[0].effect, "actuator_lag");
    assert_eq!(shown(&lag, &opts), Some(false));
    let deadzone = single(1001);
    assert_eq!(deadzone.effects[0].effect, "actuator_deadzone");
    assert_eq!(shown(&deadzone, &opts), Some(true));
    let pair = nuisance_case(1003, Kind::CartOnly, 2);
    assert_eq!(shown(&pair, &opts), Some(false));
    let clean = nuisance_case(1003, Kind::CartOnly, 0);
    assert_eq!(shown(&clean, &opts), None);
}
