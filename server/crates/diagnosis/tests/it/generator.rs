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
    for kind in Kind::ALL {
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
