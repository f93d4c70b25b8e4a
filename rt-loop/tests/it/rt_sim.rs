//! The loop on the simulated DAQ gives the simulator's recording, sample for sample.

use crate::common::*;
use rt_loop::daq::SimDaq;
use rt_loop::effects::Effects;
use rt_loop::rt::{recording, RigHandle, RunSpec, StopReason, SupervisorConfig};
use rt_loop::sim::simulate;
use rt_loop::RigParams;
use std::time::Duration;

#[test]
fn sim_backend_reproduces_simulate_exactly() {
    let _one = beside_other_loops();
    let daq = SimDaq::new(RigParams::default(), Effects::default());
    let mut rig = RigHandle::spawn(Box::new(daq), RigParams::default(), test_loop()).unwrap();
    let (exp, reference_rig) = from_data("gantry_square_p6.json", 1.5);
    let id = rig
        .start(RunSpec {
            experiment: exp.clone(),
            supervisor: SupervisorConfig::default(),
        })
        .unwrap();
    let out = wait_run(&mut rig, id, true, Duration::from_secs(10));
    assert_eq!(out.reason, StopReason::Completed, "{out:?}");
    assert_eq!(out.telemetry.dropped, 0);
    let rt = recording(&exp, &out.samples);
    let sim = simulate(&exp).recording;
    assert_eq!(rt.len(), sim.len());
    assert_eq!(rt.len(), 3001);
    // Bit for bit: same ordering, same controller, same actuator, same plant.
    assert_eq!(rt.t, sim.t);
    assert_eq!(rt.x, sim.x);
    assert_eq!(rt.theta, sim.theta);
    assert_eq!(rt.u, sim.u);
    assert_eq!(rt.r, sim.r);
    assert_eq!(rt.xd, sim.xd);
    // And it is the reference rig's run: the cart moved towards the 3 cm step of
    // the square wave as the recorded one did.
    let xmax = rt.x.iter().cloned().fold(f64::MIN, f64::max);
    assert!(xmax > 0.008, "x max {xmax}");
    let n = rt.len();
    let rms = (rt
        .x
        .iter()
        .zip(&reference_rig.x[..n])
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt();
    assert!(rms < 1e-3, "x RMS against the reference rig {rms} m");
    assert!((out.at_s - 1.5).abs() < 1e-9);
    // Every period before the last one is in the timing figures.
    assert_eq!(out.telemetry.periods, 3000);
    // The recording keeps the run's timing and how it ended.
    let mut rt = rt;
    rt_loop::rt::annotate(&mut rt, out.reason, out.at_s, &out.telemetry);
    let side: serde_json::Value = serde_json::from_str(&rt.sidecar_json()).unwrap();
    assert_eq!(side["stop"]["reason"], "completed");
    assert_eq!(side["rt_telemetry"]["period_us"], 500.0);
    assert!(side["rt_telemetry"]["latency_us"]["p99"].as_f64().unwrap() > 0.0);
    rig.shutdown();
}
