//! `cartpole-lab grade` as a user runs it.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cartpole-lab"))
}

fn repo(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join(p)
}

fn json_of(out: std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn grade_a_recording_with_and_without_an_assignment() {
    let rec = repo("tests/data/gantry_square_p6.csv");
    let v = json_of(
        bin()
            .args(["grade"])
            .arg(&rec)
            .arg("--json")
            .output()
            .unwrap(),
    );
    let obj = v.as_object().unwrap();
    assert_eq!(obj.keys().collect::<Vec<_>>(), vec!["metrics"]);
    assert_eq!(v["metrics"]["steps"].as_array().unwrap().len(), 4);
    assert!(v["metrics"]["pendulum_max_dev_rad"].as_f64().unwrap() < 0.05);

    let a = repo("docs/assignments/gantry_square.toml");
    let v = json_of(
        bin()
            .args(["grade"])
            .arg(&rec)
            .arg("--assignment")
            .arg(&a)
            .arg("--json")
            .output()
            .unwrap(),
    );
    let total = v["score"]["total"].as_f64().unwrap();
    assert!((0.0..=100.0).contains(&total));
    assert_eq!(v["score"]["criteria"].as_array().unwrap().len(), 5);

    // The wrong configuration is refused, saying why.
    let inv = repo("tests/data/inverted_square_p4.csv");
    let out = bin()
        .args(["grade"])
        .arg(&inv)
        .arg("--assignment")
        .arg(&a)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("inverted") && err.contains("gantry"), "{err}");
}

#[test]
fn grade_a_folder_of_submissions() {
    let dir = tempfile::tempdir().unwrap();
    let w = |n: &str, s: &str| std::fs::write(dir.path().join(n), s).unwrap();
    w(
        "alice.json",
        r#"{"gains": [134.67, 45.15, -55.60, 4.09, -146.18]}"#,
    );
    w("bob.json", r#"{"gains": [40, 20, -10, 1, -30]}"#);
    w("carol.json", r#"{"gains": [1, 2]}"#);
    let a = repo("docs/assignments/gantry_square.toml");
    let v = json_of(
        bin()
            .args(["grade", "--batch"])
            .arg(dir.path())
            .arg("--assignment")
            .arg(&a)
            .arg("--json")
            .output()
            .unwrap(),
    );
    let rows = v.as_array().unwrap();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["submission"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["alice", "bob", "carol"]);
    let alice = rows[0]["total"].as_f64().unwrap();
    let bob = rows[1]["total"].as_f64().unwrap();
    assert!(alice > bob, "alice {alice} bob {bob}");
    assert!(rows[2]["total"].is_null());
    assert!(rows[2]["error"].as_str().unwrap().contains("gains"));
    // The CSV table holds the same totals.
    let csv = std::fs::read_to_string(dir.path().join("results.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("submission,total,settling_time_s,"));
    assert!(
        lines[1].starts_with(&format!("alice,{alice:.2},")),
        "{}",
        lines[1]
    );
    assert!(
        lines[2].starts_with(&format!("bob,{bob:.2},")),
        "{}",
        lines[2]
    );
}
