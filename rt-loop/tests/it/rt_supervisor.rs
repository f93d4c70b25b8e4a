//! Every rule of the safety supervisor trips, in the loop, on the simulated rig:
//! the run ends with the rule's reason and the force is zero from that sample on.

use crate::common::*;
use rt_loop::configuration::Configuration;
use rt_loop::daq::{DaqError, SimDaq};
use rt_loop::effects::Effects;
use rt_loop::recording::ControllerSpec;
use rt_loop::reference::{Input, Reference};
use rt_loop::rt::{RigEvent, RigHandle, RunSpec, Sample, StopReason, SupervisorConfig};
use rt_loop::sim::{simulate, Drive, Experiment};
use rt_loop::RigParams;
use std::time::Duration;

fn rig_with(daq: Scripted) -> RigHandle {
    RigHandle::spawn(Box::new(daq), RigParams::default(), test_loop()).unwrap()
}

fn rig() -> RigHandle {
    rig_with(Scripted::new(SimDaq::new(
        RigParams::default(),
        Effects::default(),
    )))
}

fn run(rig: &mut RigHandle, exp: &Experiment, sup: SupervisorConfig, feed: bool) -> Outcome {
    let id = rig
        .start(RunSpec {
            experiment: exp.clone(),
            supervisor: sup,
        })
        .unwrap();
    wait_run(rig, id, feed, Duration::from_secs(10))
}

/// The tripped sample is the last one, its force is zero, the ones before are not
/// all zero, and the run ended at its time.
fn assert_stopped_at_last_sample(out: &Outcome) -> Sample {
    let last = *out.samples.last().expect("samples");
    assert_eq!(last.u, 0.0, "force zero from the tripping sample on");
    assert!((last.t - out.at_s).abs() < 1e-12);
    assert_eq!(out.telemetry.dropped, 0);
    last
}

#[test]
fn a_destabilising_controller_is_stopped_before_the_end_stop() {
    let _one = beside_other_loops();
    let mut rig = rig();
    // Positive feedback on the cart position, u = +150 x - 60 xd, from 4 cm off
    // centre: it drives the cart away from the centre.
    let mut exp = Experiment::state_feedback(
        RigParams::default(),
        Configuration::Gantry,
        [-150.0, 60.0, 0.0, 0.0, 0.0],
        Reference::Zero,
        3.0,
    );
    exp.x0 = 0.04;
    let out = run(&mut rig, &exp, SupervisorConfig::default(), true);
    assert_eq!(out.reason, StopReason::SoftLimit);
    let last = assert_stopped_at_last_sample(&out);
    assert!(last.x.abs() > 0.13);
    let before = &out.samples[..out.samples.len() - 1];
    assert!(before.iter().all(|s| s.x.abs() <= 0.13));
    assert!(before.last().unwrap().u > 2.0, "it was pushing outwards");
    // The simulator with the same soft limit stops at the same sample, and the rig
    // left coasting with zero force never reaches the end stop.
    exp.soft_limit_m = Some(0.13);
    let sim = simulate(&exp);
    let (t_stop, _) = sim.stopped.unwrap();
    assert!((t_stop - out.at_s).abs() < 1e-12);
    assert_eq!(sim.stop_hits, 0, "the cart hit the end stop");
    let n = out.samples.len();
    assert_eq!(
        &sim.recording.x[..n],
        &out.samples.iter().map(|s| s.x).collect::<Vec<_>>()[..]
    );
    assert!(sim.recording.u[n - 1..].iter().all(|&u| u == 0.0));
}

#[test]
fn the_force_limit_stops_a_saturating_command() {
    let _one = beside_other_loops();
    let mut rig = rig();
    // 20 N, beyond a 12 N limit, held 50 ms.
    let mut exp = inverted(2.0);
    exp.configuration = Configuration::Gantry;
    exp.theta0 = 0.0;
    exp.drive = Drive::OpenLoop(Input::Sines {
        components: vec![[20.0, 0.2, std::f64::consts::FRAC_PI_2]],
    });
    let sup = SupervisorConfig {
        force_limit_n: 12.0,
        force_limit_hold_s: 0.05,
        ..Default::default()
    };
    let out = run(&mut rig, &exp, sup, true);
    assert_eq!(out.reason, StopReason::ForceLimit);
    assert_stopped_at_last_sample(&out);
    assert!((out.at_s - 0.05).abs() < 1e-9, "at {}", out.at_s);
    // The amplifier limited what was applied before the trip: 15 N.
    assert_eq!(out.samples[0].u, 15.0);
}

#[test]
fn a_falling_pendulum_is_detected() {
    let _one = beside_other_loops();
    let mut rig = rig();
    // No control at all, the rod released 0.05 rad from upright.
    let mut exp = inverted(3.0);
    exp.drive = Drive::Closed {
        controller: ControllerSpec::StateFeedback { k: [0.0; 5] },
        reference: Reference::Zero,
    };
    exp.theta0 = std::f64::consts::PI + 0.05;
    let out = run(&mut rig, &exp, SupervisorConfig::default(), true);
    assert_eq!(out.reason, StopReason::PendulumFell);
    let last = assert_stopped_at_last_sample(&out);
    assert!((last.theta - std::f64::consts::PI).abs() > 0.5);
    assert!(out.at_s > 0.3 && out.at_s < 2.0, "fell at {}", out.at_s);
}

#[test]
fn the_maximum_run_time_ends_a_run() {
    let _one = beside_other_loops();
    let mut rig = rig();
    let (exp, _) = from_data("gantry_square_p6.json", 2.0);
    let sup = SupervisorConfig {
        max_run_s: 0.25,
        ..Default::default()
    };
    let out = run(&mut rig, &exp, sup, true);
    assert_eq!(out.reason, StopReason::MaxRunTime);
    assert_stopped_at_last_sample(&out);
    assert!((out.at_s - 0.25).abs() < 1e-9);
    assert_eq!(out.samples.len(), 501);
}

#[test]
fn a_silent_owner_makes_the_rig_go_safe() {
    let _one = beside_other_loops();
    let mut rig = rig();
    let (exp, _) = from_data("gantry_square_p6.json", 2.0);
    let sup = SupervisorConfig {
        watchdog_s: 0.1,
        ..Default::default()
    };
    let out = run(&mut rig, &exp, sup, false);
    assert_eq!(out.reason, StopReason::OwnerWatchdog);
    assert_stopped_at_last_sample(&out);
    // 0.1 s of wall-clock silence; the run's clock counts periods, and a loop
    // delayed by the machine skips some, so it may read a little less.
    assert!(out.at_s > 0.02 && out.at_s < 0.5, "at {}", out.at_s);
}

#[test]
fn abort_stops_at_the_next_sample_and_the_rig_takes_a_new_run() {
    let _one = beside_other_loops();
    let mut rig = rig();
    let (exp, _) = from_data("gantry_square_p6.json", 2.0);
    let id = rig
        .start(RunSpec {
            experiment: exp.clone(),
            supervisor: SupervisorConfig::default(),
        })
        .unwrap();
    assert_eq!(
        rig.start(RunSpec {
            experiment: exp.clone(),
            supervisor: SupervisorConfig::default(),
        }),
        Err(rt_loop::rt::RtError::Busy)
    );
    std::thread::sleep(Duration::from_millis(150));
    rig.abort();
    let out = wait_run(&mut rig, id, true, Duration::from_secs(5));
    assert_eq!(out.reason, StopReason::Aborted);
    assert_stopped_at_last_sample(&out);
    assert!(out.at_s < 1.0);
    let out = run(
        &mut rig,
        &exp,
        SupervisorConfig {
            max_run_s: 0.1,
            ..Default::default()
        },
        true,
    );
    assert_eq!(out.reason, StopReason::MaxRunTime);
}

#[test]
fn a_new_reference_applies_mid_run() {
    let _one = beside_other_loops();
    let mut rig = rig();
    let (mut exp, _) = from_data("gantry_square_p6.json", 0.5);
    exp.drive = Drive::Closed {
        controller: ControllerSpec::StateFeedback {
            k: [134.67, 45.15, -55.6, -1.0, -150.0],
        },
        reference: Reference::Zero,
    };
    let id = rig
        .start(RunSpec {
            experiment: exp,
            supervisor: SupervisorConfig::default(),
        })
        .unwrap();
    // Once 200 samples are out, a new reference.
    let mut early = Vec::new();
    while early.len() < 200 {
        rig.feed_watchdog();
        rig.drain_samples(&mut early);
        std::thread::sleep(Duration::from_millis(2));
    }
    rig.set_reference(Reference::Step {
        amplitude: 0.04,
        at: 0.0,
    })
    .unwrap();
    let mut out = wait_run(&mut rig, id, true, Duration::from_secs(5));
    early.append(&mut out.samples);
    out.samples = early;
    assert_eq!(out.samples.len(), 1001);
    assert_eq!(out.reason, StopReason::Completed);
    let first = out
        .samples
        .iter()
        .position(|s| s.r == 0.04)
        .expect("new reference");
    assert!(out.samples[..first].iter().all(|s| s.r == 0.0));
    assert!(out.samples[first..].iter().all(|s| s.r == 0.04));
    assert!(first >= 200, "applied mid-run, at sample {first}");
    assert_eq!(
        rig.set_reference(Reference::Zero),
        Err(rt_loop::rt::RtError::NotRunning)
    );
}

#[test]
fn daq_faults_and_non_finite_readings_stop_the_run() {
    let _one = beside_other_loops();
    let (exp, _) = from_data("gantry_square_p6.json", 2.0);
    let mut d = Scripted::new(SimDaq::new(RigParams::default(), Effects::default()));
    d.nan_at = Some(100);
    let mut rig = rig_with(d);
    let out = run(&mut rig, &exp, SupervisorConfig::default(), true);
    assert_eq!(out.reason, StopReason::NonFinite);
    assert_stopped_at_last_sample(&out);
    assert_eq!(out.samples.len(), 100);
    rig.shutdown();

    let mut d = Scripted::new(SimDaq::new(RigParams::default(), Effects::default()));
    d.fail_from = Some(200);
    let mut rig = rig_with(d);
    let out = run(&mut rig, &exp, SupervisorConfig::default(), true);
    assert_eq!(
        out.reason,
        StopReason::DaqFault(DaqError::Timeout { timeout_us: 1000 })
    );
    // No measurement, no sample: the run ends with the last good one.
    assert_eq!(out.samples.len(), 199);
}

#[test]
fn homing_finds_the_track_zero_on_the_limit_switch() {
    let _one = beside_other_loops();
    let params = RigParams::default();
    let mut sim = SimDaq::new(params.clone(), Effects::default());
    // The cart sits 10 cm left of centre; the board's counter reads 37.1 mm more.
    let mut setup = rt_loop::daq::RunSetup {
        plant: Some(Box::new(rt_loop::plant::Plant::new(
            params.clone(),
            Effects::default(),
            -0.10,
            0.0,
        ))),
        has_rod: true,
        ..Default::default()
    };
    rt_loop::daq::Daq::prepare(&mut sim, &mut setup).unwrap();
    let mut d = Scripted::new(sim);
    d.x_shift = 0.0371;
    d.hardware = true;
    let mut rig = rig_with(d);
    assert!(!rig.is_homed());
    let (exp, _) = from_data("gantry_square_p6.json", 1.0);
    assert!(rig
        .start(RunSpec {
            experiment: exp.clone(),
            supervisor: SupervisorConfig::default(),
        })
        .is_err());
    let (out, offset) = home_completed(&mut rig, Duration::from_secs(10));
    assert!((offset - 0.0371).abs() < 2e-4, "offset {offset}");
    // It went to the switch and came back to the centre (the samples of the homing
    // run are the raw counter's).
    let xmin = out.samples.iter().map(|s| s.x).fold(f64::MAX, f64::min);
    assert!(xmin - offset < -0.14, "reached {xmin}");
    assert!((out.samples.last().unwrap().x - offset).abs() < 5e-3);
    assert!(rig.is_homed());
    // From now on the loop reads corrected positions: the cart is at the centre.
    let t0 = std::time::Instant::now();
    let x = loop {
        assert!(t0.elapsed() < Duration::from_secs(3), "no heartbeat");
        if let Some(RigEvent::Heartbeat { x, homed: true, .. }) = rig.poll_event() {
            break x;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(x.abs() < 5e-3, "heartbeat x {x}");
    assert!(rig
        .start(RunSpec {
            experiment: exp,
            supervisor: SupervisorConfig::default(),
        })
        .is_ok());
}
