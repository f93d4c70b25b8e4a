//! `cartpole-lab simulate` end to end: the binary re-runs a reference recording's
//! experiment and writes an interchange-format recording a reader accepts.

use rt_loop::recording::Recording;
use std::path::PathBuf;
use std::process::Command;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/data")
        .join(name)
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cartpole-lab"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cli-sim-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn simulate_like_reproduces_the_gantry_recording() {
    let out = tmp("gantry.csv");
    let st = bin()
        .args(["simulate", "--like"])
        .arg(data("gantry_square_p6.json"))
        .arg("-o")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let sim = Recording::read(&out).unwrap();
    let rec = Recording::read(&data("gantry_square_p6.csv")).unwrap();
    assert_eq!(sim.len(), rec.len());
    let rms = (sim
        .x
        .iter()
        .zip(&rec.x)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / rec.len() as f64)
        .sqrt();
    assert!(rms < 1e-3, "x RMS {rms}");
    assert_eq!(sim.meta.configuration, rec.meta.configuration);
}

#[test]
fn simulate_hand_made_run_and_bad_input() {
    let out = tmp("hand.csv");
    let st = bin()
        .args([
            "simulate",
            "--config",
            "gantry",
            "--gains",
            "134.67,45.15,-55.60,4.09,-146.18",
            "--reference",
            "square:0.05:8",
            "--duration",
            "4",
            "-o",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let rec = Recording::read(&out).unwrap();
    assert_eq!(rec.len(), 8001);
    // The cart has moved toward +5 cm by the end of the first half period.
    assert!(*rec.x.last().unwrap() > 0.04);

    let bad = bin()
        .args(["simulate", "--config", "gantry", "--gains", "1,2,3", "-o"])
        .arg(tmp("bad.csv"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let msg = String::from_utf8_lossy(&bad.stderr);
    assert!(msg.contains("--gains needs 5 values"), "{msg}");

    let bad = bin()
        .args([
            "simulate",
            "--config",
            "gantry",
            "--gains",
            "1,2,3,4,5",
            "--reference",
            "square:x:8",
            "-o",
        ])
        .arg(tmp("bad.csv"))
        .output()
        .unwrap();
    let msg = String::from_utf8_lossy(&bad.stderr);
    assert!(msg.contains("amplitude `x` is not a number"), "{msg}");
}
