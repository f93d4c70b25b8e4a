//! The serial path end to end: the loop, the serial backend, the protocol over a
//! pseudo-terminal, the emulated board and its plant.

use crate::common::*;
use rt_loop::daq::emulator::{BoardEmulator, EmulatorConfig, Inject};
use rt_loop::daq::protocol::{self, msg, status, Decoder, Frame, SamplePayload, MAX_FRAME};
use rt_loop::daq::serial::{SerialConfig, SerialDaq};
use rt_loop::daq::{Daq, DaqError};
use rt_loop::rt::{recording, RigEvent, RigHandle, RunSpec, StopReason, SupervisorConfig};
use rt_loop::sim::{simulate, Experiment};
use rt_loop::RigParams;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

fn serial_config(emu: &BoardEmulator) -> SerialConfig {
    SerialConfig {
        path: emu.path().to_string_lossy().into_owned(),
        // Generous: the test machine is shared; a late answer must not end the run.
        reply_timeout_us: 50_000,
        board_watchdog_ms: 500,
        zero_known: true,
        ..Default::default()
    }
}

/// The gantry run of the reference recording (1.5 s) started through a board
/// emulated with `cfg`: the board (to damage or inspect), the rig, the experiment
/// and the run's id.
fn gantry_run_through(cfg: EmulatorConfig) -> (BoardEmulator, RigHandle, Experiment, u64) {
    let emu = BoardEmulator::start(cfg).unwrap();
    let daq = SerialDaq::open(serial_config(&emu), &RigParams::default()).unwrap();
    let mut rig = RigHandle::spawn(Box::new(daq), RigParams::default(), test_loop()).unwrap();
    let (exp, _) = from_data("gantry_square_p6.json", 1.5);
    let id = rig
        .start(RunSpec {
            experiment: exp.clone(),
            supervisor: SupervisorConfig::default(),
        })
        .unwrap();
    (emu, rig, exp, id)
}

#[test]
fn closed_loop_through_the_emulator_matches_the_sim_backend() {
    let _one = alone();
    let (emu, mut rig, exp, id) = gantry_run_through(EmulatorConfig::default());
    // Damage three of the board's answers during the run: the host must detect each,
    // count it, never use it, and ask again.
    std::thread::sleep(Duration::from_millis(200));
    emu.inject(Inject::Corrupt);
    std::thread::sleep(Duration::from_millis(100));
    emu.inject(Inject::Truncate);
    std::thread::sleep(Duration::from_millis(100));
    emu.inject(Inject::Stale);
    let out = wait_run(&mut rig, id, true, Duration::from_secs(20));
    assert_eq!(out.reason, StopReason::Completed, "{out:?}");
    let rt = recording(&exp, &out.samples);
    let sim = simulate(&exp).recording;
    assert_eq!(rt.len(), 3001);
    assert_eq!(rt.x, sim.x);
    assert_eq!(rt.theta, sim.theta);
    assert_eq!(rt.u, sim.u);
    assert_eq!(rt.xd, sim.xd);
    let xmax = rt.x.iter().cloned().fold(f64::MIN, f64::max);
    assert!(xmax > 0.008, "the cart moved: x max {xmax}");
    assert!(out.link.bad_frames >= 2, "{:?}", out.link);
    assert!(out.link.out_of_order >= 1, "{:?}", out.link);
    // The board never saw a bad frame from the host.
    assert_eq!(emu.status().bad_frames, 0);
    rig.shutdown();
}

/// A bare host on the pty, writing frames by hand.
struct RawHost {
    port: serialport::TTYPort,
    dec: Decoder,
}

impl RawHost {
    fn open(emu: &BoardEmulator) -> Self {
        let port = serialport::new(emu.path().to_string_lossy(), 921_600)
            .timeout(Duration::from_millis(200))
            .open_native()
            .unwrap();
        Self {
            port,
            dec: Decoder::default(),
        }
    }

    fn frame(ty: u8, seq: u8, payload: &[u8]) -> Vec<u8> {
        let mut b = [0u8; MAX_FRAME];
        let n = Frame::new(ty, seq, payload).encode(&mut b);
        b[..n].to_vec()
    }

    fn send(&mut self, bytes: &[u8]) {
        self.port.write_all(bytes).unwrap();
    }

    fn answer(&mut self) -> Frame {
        let t0 = Instant::now();
        loop {
            if let Some(Ok(f)) = self.dec.next_frame() {
                return f;
            }
            assert!(t0.elapsed() < Duration::from_secs(2), "no answer");
            let mut b = [0u8; 64];
            if let Ok(n) = self.port.read(&mut b) {
                self.dec.push(&b[..n]);
            }
        }
    }

    fn sample(&mut self, seq: u8) -> SamplePayload {
        self.send(&Self::frame(msg::SAMPLE_REQ, seq, &[]));
        let f = self.answer();
        assert_eq!(f.ty, msg::SAMPLE);
        SamplePayload::decode(f.payload()).unwrap()
    }
}

#[test]
fn the_board_discards_corrupted_truncated_and_out_of_order_frames() {
    let _one = alone();
    let emu = BoardEmulator::start(EmulatorConfig::default()).unwrap();
    let mut h = RawHost::open(&emu);
    let lsb = protocol::dac_lsb(12, 10.0);
    h.send(&RawHost::frame(msg::ARM, 1, &1000u16.to_le_bytes()));
    let ack = h.answer();
    assert_eq!((ack.ty, ack.payload()), (msg::ACK, &[1, status::OK][..]));
    h.send(&RawHost::frame(msg::SET_OUTPUT, 2, &400i16.to_le_bytes()));
    let s = h.sample(3);
    assert_eq!(s.echo, 3);
    assert_eq!(s.applied_seq, 2);
    assert!((emu.status().output_v - 400.0 * lsb).abs() < 1e-12);

    // Corrupted: one bit of the code flipped, CRC unchanged.
    let mut bad = RawHost::frame(msg::SET_OUTPUT, 4, &1200i16.to_le_bytes());
    bad[protocol::HEADER] ^= 0x01;
    h.send(&bad);
    // Truncated: the header and half the payload, then a valid request.
    let cut = RawHost::frame(msg::SET_OUTPUT, 5, &(-1500i16).to_le_bytes());
    h.send(&cut[..6]);
    let s = h.sample(6);
    assert_eq!(
        s.echo, 6,
        "the board resynchronised after the truncated frame"
    );
    // Out of order: an older sequence number.
    h.send(&RawHost::frame(
        msg::SET_OUTPUT,
        4,
        &(-900i16).to_le_bytes(),
    ));
    let s = h.sample(7);
    let st = emu.status();
    assert_eq!(st.bad_frames, 2, "{st:?}");
    assert_eq!(st.out_of_order, 1, "{st:?}");
    assert_eq!(
        (s.bad_frames, s.out_of_order),
        (2, 1),
        "the board reports its counts"
    );
    // None of them was applied.
    assert_eq!(s.applied_seq, 2);
    assert!((st.output_v - 400.0 * lsb).abs() < 1e-12, "{st:?}");
    // A valid, newer frame still is.
    h.send(&RawHost::frame(
        msg::SET_OUTPUT,
        8,
        &(-700i16).to_le_bytes(),
    ));
    let s = h.sample(9);
    assert_eq!(s.applied_seq, 8);
    assert!((emu.status().output_v + 700.0 * lsb).abs() < 1e-12);
}

#[test]
fn the_board_zeroes_its_output_within_its_watchdog_time() {
    let _one = alone();
    let emu = BoardEmulator::start(EmulatorConfig::default()).unwrap();
    let cfg = SerialConfig {
        board_watchdog_ms: 50,
        ..serial_config(&emu)
    };
    let mut daq = SerialDaq::open(cfg, &RigParams::default()).unwrap();
    daq.arm().unwrap();
    daq.read().unwrap();
    daq.write_volts(3.0).unwrap();
    daq.read().unwrap();
    assert!(emu.status().armed);
    assert!((emu.status().output_v - 3.0).abs() < 0.01);
    // The host stops sending.
    let t0 = Instant::now();
    while emu.status().armed {
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "the watchdog never fired"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    let st = emu.status();
    assert_eq!(st.output_v, 0.0);
    assert_eq!(st.watchdog_trips, 1);
    let after = st.last_trip_after.unwrap();
    assert!(
        after >= Duration::from_millis(50) && after < Duration::from_millis(100),
        "zeroed {after:?} after the last frame"
    );
    // The host learns it at its next read.
    assert_eq!(daq.read(), Err(DaqError::NotArmed));
}

#[test]
fn a_board_that_stops_answering_ends_the_run_safely() {
    let _one = alone();
    let emu = BoardEmulator::start(EmulatorConfig::default()).unwrap();
    let cfg = SerialConfig {
        reply_timeout_us: 20_000,
        retries: 1,
        ..serial_config(&emu)
    };
    let daq = SerialDaq::open(cfg, &RigParams::default()).unwrap();
    let mut rig = RigHandle::spawn(Box::new(daq), RigParams::default(), test_loop()).unwrap();
    let (exp, _) = from_data("gantry_square_p6.json", 5.0);
    let id = rig
        .start(RunSpec {
            experiment: exp,
            supervisor: SupervisorConfig::default(),
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    emu.stop();
    let out = wait_run(&mut rig, id, true, Duration::from_secs(10));
    assert!(
        matches!(out.reason, StopReason::DaqFault(_)),
        "{:?}",
        out.reason
    );
    assert!(out.at_s < 1.0);
    // The loop goes on, idle, and says the DAQ is faulty.
    let t0 = Instant::now();
    let mut fault = false;
    while t0.elapsed() < Duration::from_secs(2) && !fault {
        while let Some(e) = rig.poll_event() {
            fault |= matches!(e, RigEvent::Fault(_));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(fault);
    assert!(rig.is_alive());
}

#[test]
fn a_board_that_powered_up_off_centre_is_homed_through_the_serial_path() {
    let _one = alone();
    // The counter reads 700 counts (36.8 mm) more than the truth; the cart sits
    // 10 cm left of centre.
    let emu = BoardEmulator::start(EmulatorConfig {
        x_counter_offset: 700,
        x0: -0.10,
        ..Default::default()
    })
    .unwrap();
    let cfg = SerialConfig {
        zero_known: false,
        ..serial_config(&emu)
    };
    let daq = SerialDaq::open(cfg, &RigParams::default()).unwrap();
    let mut rig = RigHandle::spawn(Box::new(daq), RigParams::default(), test_loop()).unwrap();
    assert!(rig.needs_homing() && !rig.is_homed());
    let (_, offset) = home_completed(&mut rig, Duration::from_secs(15));
    let want = 700.0 * RigParams::default().x_resolution_m;
    assert!(
        (offset - want).abs() < 2e-4,
        "offset {offset} m, want {want} m"
    );
    // The emulated cart really is back at the centre.
    assert!(emu.status().x_m.abs() < 5e-3, "{:?}", emu.status());
    assert!(rig.is_homed());
}

#[test]
fn a_board_whose_plant_hides_an_effect_records_that_plant() {
    let _one = alone();
    // The emulated rig's plant has an effect its declared model lacks (the
    // emulator's `--effect`): the serial run is the simulator's run of that plant,
    // and not the declared model's.
    let effects = rt_loop::effects::Effects::from_named(&[rt_loop::effects::NamedEffect::new(
        "force_gain_error",
        &[("gain", 0.8)],
    )])
    .unwrap();
    let (_emu, mut rig, exp, id) = gantry_run_through(EmulatorConfig {
        effects: effects.clone(),
        ..Default::default()
    });
    let out = wait_run(&mut rig, id, true, Duration::from_secs(20));
    assert_eq!(out.reason, StopReason::Completed, "{out:?}");
    let rt = recording(&exp, &out.samples);
    let hidden = simulate(&Experiment {
        effects,
        ..exp.clone()
    })
    .recording;
    assert_eq!(rt.x, hidden.x);
    assert_eq!(rt.theta, hidden.theta);
    assert_ne!(rt.x, simulate(&exp).recording.x);
    rig.shutdown();
}
