//! Assignments: the examples parse, bad ones are refused naming the field, the
//! scores follow the rules, and grading on the virtual model ranks controllers as
//! a person would.

use grading::assignment::{Assignment, Rule, RunsOn};
use grading::metrics::MetricName;
use grading::score::rule_score;
use server::lab::grading::batch::{grade_submission, parse_submission, ControllerSubmission};
use std::path::PathBuf;

fn docs(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/assignments")
        .join(name)
}

const GANTRY: &str = r#"
title = "Gantry"
configuration = "gantry"
duration_s = 16
deadline = 2026-12-20T23:59:00Z
[reference]
kind = "square"
amplitude = 0.05
period = 8.0
[metrics]
settling_band = 0.05
[[criteria]]
metric = "settling_time_s"
weight = 2
full = 2.5
zero = 5.0
[[criteria]]
metric = "supervisor_stopped"
equals = false
"#;

#[test]
fn every_example_assignment_is_valid() {
    let dir = docs("");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            Assignment::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 3, "examples in {}", dir.display());
}

#[test]
fn toml_and_json_forms_agree() {
    let a = Assignment::from_toml(GANTRY).unwrap();
    assert_eq!(a.runs_on, RunsOn::Virtual);
    assert_eq!(a.criteria[1].weight, 1.0);
    assert_eq!(
        a.criteria[0].rule().unwrap(),
        Rule::Band {
            full: 2.5,
            zero: 5.0
        }
    );
    assert_eq!(a.deadline.unwrap().unix_timestamp(), 1_797_811_140);
    let json = serde_json::to_string(&a).unwrap();
    assert_eq!(Assignment::from_json(&json).unwrap(), a);
}

fn refused(text: &str) -> String {
    Assignment::from_toml(text).unwrap_err().to_string()
}

#[test]
fn bad_assignments_name_the_field() {
    let cases: &[(&str, &str, &str)] = &[
        ("duration_s = 16", "duration_s = 600", "duration_s"),
        ("duration_s = 16", "", "duration_s"),
        ("settling_time_s", "setling_time", "criteria[0].metric"),
        (
            "settling_band = 0.05",
            "settling_band = 5",
            "metrics.settling_band",
        ),
        ("period = 8.0", "period = -1.0", "reference.period"),
        ("amplitude = 0.05", "amplitude = 0.2", "reference.amplitude"),
        ("zero = 5.0", "zero = 5.0\nat_most = 3.0", "criteria[0]"),
        ("zero = 5.0", "zero = 2.5", "criteria[0].zero"),
        ("equals = false", "at_most = 0.0", "criteria[1].metric"),
        (
            "metric = \"settling_time_s\"",
            "metric = \"recovery_time_s\"",
            "criteria[0].metric",
        ),
        (
            "deadline = 2026-12-20T23:59:00Z",
            "deadline = \"next friday\"",
            "deadline",
        ),
        (
            "title = \"Gantry\"",
            "title = \"Gantry\"\ncolour = 3",
            "colour",
        ),
        ("weight = 2", "weight = -2", "criteria[0].weight"),
    ];
    for (from, to, field) in cases {
        assert!(GANTRY.contains(from), "{from}");
        let e = refused(&GANTRY.replacen(from, to, 1));
        assert!(e.contains(field), "`{to}` gave `{e}`, not naming {field}");
    }
    // A step metric needs steps; the swing-up metrics need a swing-up.
    let e = refused(&GANTRY.replace("kind = \"square\"", "kind = \"sine\""));
    assert!(
        e.contains("criteria[0].metric") && e.contains("steps"),
        "{e}"
    );
    let e = refused(&GANTRY.replace("\"supervisor_stopped\"", "\"stayed_balanced\""));
    assert!(e.contains("swing_up"), "{e}");
    // Disturbance inside the run.
    let with_tap = GANTRY.replace(
        "[metrics]",
        "[disturbance]\nkind = \"rod_tap\"\nat = 30.0\nduration_s = 0.05\ntorque_nm = 0.2\n[metrics]",
    );
    assert!(refused(&with_tap).contains("disturbance.at"));
}

#[test]
fn rules_score_as_documented() {
    assert_eq!(rule_score(Rule::AtMost(2.0), 2.0), 1.0);
    assert_eq!(rule_score(Rule::AtMost(2.0), 2.01), 0.0);
    assert_eq!(rule_score(Rule::AtLeast(0.5), 0.4), 0.0);
    assert_eq!(rule_score(Rule::Equals(false), 0.0), 1.0);
    assert_eq!(rule_score(Rule::Equals(false), 1.0), 0.0);
    let lower_better = Rule::Band {
        full: 2.0,
        zero: 4.0,
    };
    assert_eq!(rule_score(lower_better, 1.0), 1.0);
    assert!((rule_score(lower_better, 3.5) - 0.25).abs() < 1e-12);
    assert_eq!(rule_score(lower_better, 9.0), 0.0);
    let higher_better = Rule::Band {
        full: 1.0,
        zero: 0.0,
    };
    assert!((rule_score(higher_better, 0.8) - 0.8).abs() < 1e-12);
}

#[test]
fn paper_gains_outscore_a_sluggish_controller() {
    let a = Assignment::load(&docs("gantry_square.toml")).unwrap();
    let p = rt_loop::RigParams::default();
    let good = grade_submission(
        &a,
        &p,
        &ControllerSubmission::Gains([134.67, 45.15, -55.60, 4.09, -146.18]),
    )
    .unwrap();
    let poor = grade_submission(
        &a,
        &p,
        &parse_submission(r#"{"gains": [40, 20, -10, 1, -30]}"#).unwrap(),
    )
    .unwrap();
    eprintln!("good {:.1}, poor {:.1}", good.score.total, poor.score.total);
    assert!(good.score.total > poor.score.total + 20.0);
    // Weighted total: 100 sum(w s) / sum(w), the points add up.
    let pts: f64 = good.score.criteria.iter().map(|c| c.points).sum();
    assert!((pts - good.score.total).abs() < 1e-9);
    let settle = &poor.score.criteria[0];
    assert_eq!(settle.metric, MetricName::SettlingTimeS);
    // An unstable controller (the integral's sign flipped): stopped by the virtual supervisor, and scored so.
    let bad = grade_submission(
        &a,
        &p,
        &ControllerSubmission::Gains([134.67, 45.15, -55.60, 4.09, 146.18]),
    )
    .unwrap();
    assert!(
        bad.metrics.supervisor_stopped,
        "{:?}",
        bad.metrics.stop_reason
    );
    assert!(bad.score.total < poor.score.total);
    // Bad submissions: the error names the field.
    let e = parse_submission(r#"{"gains": [1, 2, 3]}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("gains"), "{e}");
}

#[test]
fn a_tap_on_the_rod_is_recovered_from_or_stops_the_run() {
    let p = rt_loop::RigParams::default();
    let k = ControllerSubmission::Gains([-67.25, -38.33, 95.73, 13.07, 60.94]);
    let mut a = Assignment::load(&docs("inverted_tap.toml")).unwrap();
    let g = grade_submission(&a, &p, &k).unwrap();
    let rec = g.metrics.recovery_time_s.unwrap();
    eprintln!("recovery {rec} s, score {}", g.score.total);
    // Back inside the 0.08 rad band 0.56 s after the tap.
    assert!((0.45..0.7).contains(&rec), "recovery {rec} s");
    assert!(!g.metrics.supervisor_stopped);
    // A tap three times as hard throws the rod and the cart out: the supervisor
    // stops the run, and the metrics describe the run up to the stop, not the
    // rod falling afterwards with the force off.
    if let Some(rt_loop::sim::Disturbance::RodTap { torque_nm, .. }) = &mut a.disturbance {
        *torque_nm = 0.3;
    }
    let g = grade_submission(&a, &p, &k).unwrap();
    assert!(g.metrics.supervisor_stopped);
    let ts = g.metrics.stop_time_s.unwrap();
    // The tap is at 5 s: stopped 0.18 s later.
    assert!((5.05..5.5).contains(&ts), "stopped at {ts} s");
    assert!(g.metrics.pendulum_max_dev_rad.unwrap() < 1.0);
    assert_eq!(g.metrics.recovery_time_s, None);
    // Only the deviation criterion (weight 1 of 6) can earn anything.
    assert!(g.score.total < 100.0 / 6.0 + 1e-9, "{}", g.score.total);
}

#[test]
fn poles_and_lqr_submissions_are_designed_on_the_model() {
    let p = rt_loop::RigParams::default();
    let gantry = Assignment::load(&docs("gantry_square.toml")).unwrap();
    let sub =
        parse_submission(r#"{"poles": [[-6, 0], [-13, 0], [-14, 0], [-2, 1.6], [-2, -1.6]]}"#)
            .unwrap();
    let g = grade_submission(&gantry, &p, &sub).unwrap();
    // paper-reference.md: an independent computation gives K = [135.10, 45.34, -55.78, 4.149, -146.35].
    let want = [135.10, 45.34, -55.78, 4.149, -146.35];
    for (k, w) in g.gains.iter().zip(want) {
        assert!((k - w).abs() / w.abs() < 0.01, "{:?}", g.gains);
    }
    assert!(g.score.total > 90.0, "{}", g.score.total);
    let inverted = Assignment::load(&docs("inverted_lqr.toml")).unwrap();
    let sub = parse_submission(r#"{"lqr": {"q": [200, 0, 500, 0, 1300], "r": 0.35}}"#).unwrap();
    let g = grade_submission(&inverted, &p, &sub).unwrap();
    let want = [-67.28, -38.36, 95.88, 13.12, 60.94];
    for (k, w) in g.gains.iter().zip(want) {
        assert!((k - w).abs() / w.abs() < 0.01, "{:?}", g.gains);
    }
    assert!(!g.metrics.supervisor_stopped);
    // An impossible design says which field and why.
    let sub = parse_submission(r#"{"poles": [[-1, 0], [-2, 0]]}"#).unwrap();
    let e = grade_submission(&gantry, &p, &sub).unwrap_err().to_string();
    assert!(e.starts_with("poles"), "{e}");
    let sub = parse_submission(r#"{"lqr": {"q": [1, 2, 3], "r": 0.35}}"#).unwrap();
    let e = grade_submission(&gantry, &p, &sub).unwrap_err().to_string();
    assert!(e.contains("lqr.q"), "{e}");
}
