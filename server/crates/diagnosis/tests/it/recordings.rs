//! The diagnosis on the reference rig's recordings (tests/data, made by an
//! independent simulator with the effect named in each `NAME.answer.json`): the
//! answer's effect named first, its parameters within 25 %, the held-out error at
//! least halved; the recordings without an effect get `no_significant_mismatch`.

use diagnosis::report::Verdict;
use diagnosis::{diagnose, Options, Outcome};
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use std::path::PathBuf;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../tests/data")
        .join(name)
}

fn run(name: &str) -> (Outcome, serde_json::Value) {
    let rec = Recording::read(&data(&format!("{name}.csv"))).expect("recording");
    let answer: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data(&format!("{name}.answer.json"))).expect("answer"),
    )
    .expect("answer json");
    let out =
        diagnose(&rec, &RigParams::default(), &Options::default(), &|_, _| {}).expect("diagnosis");
    eprintln!("{name}:\n{}", out.report.summary());
    (out, answer)
}

/// Combined held-out error (RMS over signals, each in its noise floor's units).
fn combined(out: &Outcome, m: &std::collections::BTreeMap<String, f64>) -> f64 {
    let ss: f64 = out
        .floors
        .iter()
        .map(|(s, f)| (m[s.name()] / f.total()).powi(2))
        .sum();
    (ss / out.floors.len() as f64).sqrt()
}

fn check_explained(name: &str) {
    let (out, answer) = run(name);
    let rep = &out.report;
    assert_eq!(rep.verdict, Verdict::Explained, "{name}");
    let truth = &answer["effects"][0];
    let first = &rep.diagnosis[0];
    assert_eq!(
        first.effect,
        truth["effect"].as_str().unwrap(),
        "{name}: named first"
    );
    for (k, v) in truth["parameters"].as_object().unwrap() {
        let v = v.as_f64().unwrap();
        let got = first.parameters[k];
        assert!(
            ((got - v) / v).abs() <= 0.25,
            "{name}: {k} = {got}, answer {v}"
        );
    }
    let (before, after) = (
        combined(&out, &rep.fit.before),
        combined(&out, &rep.fit.after),
    );
    assert!(
        after <= 0.5 * before,
        "{name}: held-out {before} -> {after}"
    );
    // The largest signal's RMS error (m or rad) itself is at least halved.
    let (sig, b) = rep
        .fit
        .before
        .iter()
        .max_by(|a, b| {
            let fa = out
                .floors
                .iter()
                .find(|f| f.0.name() == a.0)
                .unwrap()
                .1
                .total();
            let fb = out
                .floors
                .iter()
                .find(|f| f.0.name() == b.0)
                .unwrap()
                .1
                .total();
            (a.1 / fa).total_cmp(&(b.1 / fb))
        })
        .unwrap();
    assert!(
        rep.fit.after[sig] <= 0.5 * b,
        "{name}: {sig} {b} -> {}",
        rep.fit.after[sig]
    );
    assert!(rep.fit.held_out);
    assert!(!rep.mismatch.is_empty(), "{name}: the mismatch is located");
    // The evidence says how the run was replayed, and that names the horizon the
    // fit's errors are measured on.
    assert!(
        rep.diagnosis[0].evidence.contains(&out.replay),
        "{name}: {}",
        rep.diagnosis[0].evidence
    );
    if let Some(h) = rep.fit.horizon_s {
        let lengths: Vec<f64> = out
            .replay
            .split([' ', ','])
            .filter_map(|w| w.parse().ok())
            .collect();
        assert!(
            lengths.iter().any(|l| (l - h).abs() < 1e-9),
            "{name}: the fit's {h} s horizon in {:?}",
            out.replay
        );
    }
}

#[test]
fn cart_force_gain_error_is_named_and_fitted() {
    check_explained("cart_sine_p2");
}

#[test]
fn cart_coulomb_friction_is_named_and_fitted() {
    check_explained("cart_sine_p5");
}

#[test]
fn gantry_actuator_lag_is_named_and_fitted() {
    check_explained("gantry_square_p1");
}

#[test]
fn free_decay_angle_offset_is_named_with_tilt_as_look_alike() {
    check_explained("free_decay_p3");
    let (out, answer) = run("free_decay_p3");
    let first = &out.report.diagnosis[0];
    let alt = &answer["effects"][0]["alternatives"][0];
    let named = first
        .alternatives
        .iter()
        .find(|a| a.effect == alt["effect"].as_str().unwrap())
        .expect("the look-alike is reported");
    let v = alt["parameters"]["angle_rad"].as_f64().unwrap();
    let got = named.parameters["angle_rad"];
    assert!(((got - v) / v).abs() <= 0.25, "tilt {got} vs {v}");
    assert!(first.separating_experiment.is_some());
}

#[test]
fn gantry_without_effect_has_no_significant_mismatch() {
    let (out, _) = run("gantry_square_p6");
    assert_eq!(out.report.verdict, Verdict::NoSignificantMismatch);
    assert!(out.report.diagnosis.is_empty());
}

#[test]
fn inverted_without_effect_has_no_significant_mismatch() {
    let (out, _) = run("inverted_square_p4");
    assert_eq!(out.report.verdict, Verdict::NoSignificantMismatch);
    assert!(out.report.diagnosis.is_empty());
}

#[test]
fn report_json_has_the_format_keys() {
    let (out, _) = run("cart_sine_p2");
    let v = serde_json::to_value(&out.report).unwrap();
    for k in ["verdict", "mismatch", "diagnosis", "fit"] {
        assert!(v.get(k).is_some(), "{k}");
    }
    assert_eq!(v["verdict"], "explained");
    assert!(v["fit"]["before"]["x"].as_f64().unwrap() > 0.0);
    assert_eq!(v["fit"]["held_out"], true);
    let d = &v["diagnosis"][0];
    for k in ["effect", "parameters", "evidence", "improvement"] {
        assert!(d.get(k).is_some(), "diagnosis.{k}");
    }
    let w = &v["mismatch"][0];
    for k in ["t_start", "t_end", "signal", "score", "note"] {
        assert!(w.get(k).is_some(), "mismatch.{k}");
    }
}
