//! The simulator against the reference rig's recordings with no effect concealed
//! (tests/data, copied from shared/recordings).

use rt_loop::recording::Recording;
use rt_loop::sim::{simulate, Experiment};
use rt_loop::RigParams;
use std::path::PathBuf;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/data")
        .join(name)
}

fn rms(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    (a.iter()
        .zip(b)
        .take(n)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt()
}

fn replay(name: &str) -> (Recording, Recording) {
    let rec = Recording::read(&data(name)).expect("recording");
    let exp = Experiment::from_recording(&rec, &RigParams::default()).expect("experiment");
    let sim = simulate(&exp).recording;
    assert_eq!(sim.len(), rec.len());
    (rec, sim)
}

#[test]
fn gantry_square_matches_the_reference_rig() {
    let (rec, sim) = replay("gantry_square_p6.json");
    let ex = rms(&rec.x, &sim.x);
    let eth = rms(&rec.theta, &sim.theta);
    eprintln!("gantry: x rms {ex:.6} m, theta rms {eth:.6} rad");
    assert!(ex < 1e-3, "x RMS {ex} m");
    assert!(eth < 3e-3, "theta RMS {eth} rad");
}

#[test]
fn inverted_square_matches_the_reference_rig() {
    let (rec, sim) = replay("inverted_square_p4.json");
    let n6 = (6.0 * 2000.0) as usize;
    let ex = rms(&rec.x[..n6], &sim.x[..n6]);
    let eth = rms(&rec.theta[..n6], &sim.theta[..n6]);
    let p2p = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    let (a, b) = (p2p(&rec.x), p2p(&sim.x));
    eprintln!("inverted: first 6 s x rms {ex:.6} m, theta rms {eth:.6}; p2p rec {a:.4} sim {b:.4}");
    assert!(ex < 1e-3, "x RMS {ex} m");
    assert!(eth < 3e-3, "theta RMS {eth} rad");
    assert!((a - b).abs() / a < 0.2, "peak-to-peak {a} vs {b}");
}
