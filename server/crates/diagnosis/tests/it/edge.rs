//! The edge set (tests/data/edge, its README): fifteen recordings of an independent
//! simulator near the limit of detection, scored by the README's rule, the rule
//! `score_diagnosis.py` applies to `diagnose --json` reports.

use diagnosis::report::{Report, Verdict};
use diagnosis::{diagnose, Options};
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use serde_json::Value;
use std::path::PathBuf;

/// The recordings of the set.
const CASES: [&str; 15] = [
    "gantry_delay_e01",
    "inverted_delay_e02",
    "gantry_lag_e03",
    "inverted_lag_e04",
    "inverted_deadzone_e05",
    "gantry_deadzone_e06",
    "gantry_delay_gain_e07",
    "inverted_lag_offset_e08",
    "cart_bump_e09",
    "gantry_cable_e10",
    "inverted_mass_e11",
    "inverted_sine_null_e12",
    "free_decay_tip_drag_e13",
    "cart_gain_coulomb_e14",
    "gantry_cogging_e15",
];

/// Cases right today (the fits on the refined horizons, the default). The goal is 13
/// (the edge README's rule); this guards what is reached so far against
/// regressions and is raised as the diagnosis improves.
const AT_LEAST: usize = 12;

/// Cases right with the fits on the raw 0.25 s shooting (`--raw-shooting`).
const AT_LEAST_RAW: usize = 7;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../tests/data/edge")
}

fn read(name: &str) -> (Recording, Value, Value) {
    let side = std::fs::read_to_string(dir().join(format!("{name}.json"))).expect("sidecar");
    let gz = std::fs::File::open(dir().join(format!("{name}.csv.gz"))).expect("recording");
    let rec = Recording::from_reader(&side, flate2::read::GzDecoder::new(gz), name)
        .expect("recording parses");
    let key = std::fs::read_to_string(dir().join(format!("{name}.answer.json"))).expect("key");
    let key: Value = serde_json::from_str(&key).expect("key json");
    let side: Value = serde_json::from_str(&side).expect("sidecar json");
    (rec, key, side)
}

/// The README's rule: `Ok` or why not.
fn score(report: &Report, key: &Value, side: &Value) -> Result<(), String> {
    let verdict = serde_json::to_value(report.verdict).unwrap_or(Value::Null);
    let want = key["effects"].as_array().cloned().unwrap_or_default();
    if key["verdict"] == "unexplained" || want.is_empty() {
        return if verdict == key["verdict"] {
            Ok(())
        } else {
            Err(format!("verdict {verdict}, wanted {}", key["verdict"]))
        };
    }
    if report.verdict != Verdict::Explained {
        return Err(format!("verdict {verdict}, wanted explained"));
    }
    // The findings in the first places, with the look-alikes each names.
    let mut top: Vec<(String, std::collections::BTreeMap<String, f64>)> = Vec::new();
    for f in report.diagnosis.iter().take(want.len()) {
        top.push((f.effect.clone(), f.parameters.clone()));
        for a in &f.alternatives {
            top.push((a.effect.clone(), a.parameters.clone()));
        }
    }
    for e in &want {
        let mut options = vec![e.clone()];
        options.extend(e["alternatives"].as_array().cloned().unwrap_or_default());
        let found = options.iter().find_map(|o| {
            top.iter()
                .find(|(name, _)| o["effect"] == name.as_str())
                .map(|(_, p)| (o, p))
        });
        let Some((o, got)) = found else {
            return Err(format!("{} not named", e["effect"]));
        };
        for (p, v) in o["parameters"].as_object().into_iter().flatten() {
            let v = v.as_f64().unwrap_or(0.0);
            if p == "damping_ns_per_m" || v == 0.0 {
                continue;
            }
            match got.get(p) {
                Some(g) if (g - v).abs() <= 0.25 * v.abs() => {}
                g => return Err(format!("{}.{p} = {g:?}, wanted {v}", o["effect"])),
            }
        }
    }
    let sig = if side["experiment"] == "free_decay" {
        "theta"
    } else {
        "x"
    };
    match (report.fit.before.get(sig), report.fit.after.get(sig)) {
        (Some(b), Some(a)) if *b > 0.0 && *a <= 0.5 * b => Ok(()),
        (b, a) => Err(format!("held-out {sig} {b:?} -> {a:?}, not halved")),
    }
}

#[test]
fn edge_set_is_diagnosed_by_the_readme_rule() {
    edge_set(&Options::default(), AT_LEAST);
}

/// The same with the fits and comparisons on the raw 0.25 s shooting from the
/// measured states (`Options::refined_horizons` off): faster, and blind to the
/// effects that need a start state fitted. Left out of the test command as the
/// README's benchmark of the option.
#[test]
#[ignore = "benchmark of --raw-shooting: cargo test --release -p diagnosis --test it edge_set_on_raw_shooting -- --ignored"]
fn edge_set_on_raw_shooting() {
    let opts = Options {
        refined_horizons: false,
        ..Options::default()
    };
    edge_set(&opts, AT_LEAST_RAW);
}

fn edge_set(opts: &Options, at_least: usize) {
    let mut right = Vec::new();
    let mut wrong = Vec::new();
    for name in CASES {
        let (rec, key, side) = read(name);
        let out = diagnose(&rec, &RigParams::default(), opts, &|_, _| {}).expect("diagnosis");
        if name == "gantry_cogging_e15" {
            cogging_is_unexplained_with_what_is_left(&out.report);
        }
        if name == "cart_bump_e09" {
            a_rough_spot_is_located_where_the_cart_crosses_it(&rec, &out.report);
        }
        if name == "inverted_lag_e04" && opts.refined_horizons {
            lag_is_explained_on_the_shortest_horizons(&out.report);
        }
        match score(&out.report, &key, &side) {
            Ok(()) => right.push(name),
            Err(why) => wrong.push(format!("{name}: {why}")),
        }
    }
    eprintln!(
        "edge set: {}/{} right\nwrong:\n  {}",
        right.len(),
        CASES.len(),
        wrong.join("\n  ")
    );
    assert!(
        right.len() >= at_least,
        "{}/{} right (at least {at_least} expected); wrong:\n  {}",
        right.len(),
        CASES.len(),
        wrong.join("\n  ")
    );
}

/// The cart's 2 cm rough spot (centred at x = -0.02 m) is located where the cart
/// crosses it, not over the whole run that a whole-run replay departs for: the
/// windows cover under half the run, and all but one (the start's transient) hold a
/// crossing of the spot's centre.
fn a_rough_spot_is_located_where_the_cart_crosses_it(rec: &Recording, r: &Report) {
    let crossings: Vec<f64> = rec
        .x
        .windows(2)
        .zip(&rec.t[1..])
        .filter(|(w, _)| (w[0] + 0.02) * (w[1] + 0.02) <= 0.0 && w[0] != w[1])
        .map(|(_, &t)| t)
        .collect();
    let x: Vec<&diagnosis::locate::Window> =
        r.mismatch.iter().filter(|w| w.signal == "x").collect();
    let covered: f64 = x.iter().map(|w| w.t_end - w.t_start).sum();
    assert!(covered < 0.5 * rec.duration(), "{:?}", r.mismatch);
    let holding = x
        .iter()
        .filter(|w| crossings.iter().any(|c| (w.t_start..=w.t_end).contains(c)))
        .count();
    assert!(
        x.len() >= 2 && holding + 1 >= x.len(),
        "{:?} {crossings:?}",
        r.mismatch
    );
}

/// The cogging run's physics is outside the vocabulary: `unexplained`, with how much
/// is left, well above the floor, and where.
fn cogging_is_unexplained_with_what_is_left(r: &Report) {
    assert_eq!(r.verdict, Verdict::Unexplained, "{}", r.summary());
    let left = r
        .remaining
        .as_ref()
        .expect("an unexplained report says what is left");
    assert!(left.floors > diagnosis::SIGNIFICANCE, "{left:?}");
    assert!(left.removed < 0.9, "{left:?}");
    assert!(!left.windows.is_empty(), "{left:?}");
}

/// The inverted rod's 8 ms lag leaves the declared model 5 floors off on its most
/// telling horizons (0.5 s and 1 s of the loop), where the lag fitted alone takes
/// only a fifth of that: over those horizons the replay drifts apart with the right
/// model too. Searched again on the quarter-second horizons, the lag takes the
/// error down to the noise, and the report shows it there.
fn lag_is_explained_on_the_shortest_horizons(r: &Report) {
    assert_eq!(r.verdict, Verdict::Explained, "{}", r.summary());
    let first = r.diagnosis.first().expect("a finding");
    assert_eq!(first.effect, "actuator_lag", "{}", r.summary());
    let tau = first.parameters.get("tau_s").copied().unwrap_or(f64::NAN);
    assert!((tau - 0.008).abs() <= 0.25 * 0.008, "tau_s {tau}");
    assert_eq!(r.fit.horizon_s, Some(0.25), "{:?}", r.fit);
}
