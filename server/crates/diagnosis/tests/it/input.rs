//! Recordings as users have them: gzip-compressed, at any rate from 50 Hz to
//! 10 kHz, with no quantisation declared, with no angle sensor; bad input refused
//! with the field named.

use crate::cart_axis::{cart_run, run, AXIS};
use diagnosis::data::{Data, DataError, Quantisation, Signal};
use diagnosis::report::Verdict;
use diagnosis::Outcome;
use rt_loop::effects::NamedEffect;
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use std::io::Write;

/// The same axis declaring no quantisation.
const AXIS_NO_Q: &str = r#"{"mc": 1.6, "cart_friction": "linear", "b": 9.0}"#;

fn gain_named(out: &Outcome, gain: f64) {
    let first = out.report.diagnosis.first().expect("a finding");
    assert_eq!(first.effect, "force_gain_error", "{}", out.report.summary());
    let g = first.parameters["gain"];
    assert!((g - gain).abs() < 0.25 * (1.0 - gain).abs(), "gain {g}");
}

fn gain(g: f64) -> Option<NamedEffect> {
    Some(NamedEffect::new("force_gain_error", &[("gain", g)]))
}

#[test]
fn fifty_hertz_and_ten_kilohertz_recordings_are_diagnosed() {
    let slow = cart_run(50.0, 2e-5, 10.0, gain(0.8), AXIS);
    assert_eq!(slow.len(), 501);
    gain_named(&run(&slow), 0.8);
    let fast = cart_run(10_000.0, 2e-5, 3.0, gain(0.8), AXIS);
    gain_named(&run(&fast), 0.8);
    let clean = run(&cart_run(10_000.0, 2e-5, 3.0, None, AXIS));
    assert_eq!(
        clean.report.verdict,
        Verdict::NoSignificantMismatch,
        "{}",
        clean.report.summary()
    );
}

#[test]
fn rates_outside_50_hz_to_10_khz_are_refused_naming_the_field() {
    for rate in [40.0, 20_000.0] {
        let rec = cart_run(rate, 2e-5, 10.0, None, AXIS);
        let e = Data::new(&rec, &RigParams::default()).unwrap_err();
        assert!(
            matches!(&e, DataError::Field { field, .. } if field == "sample_rate_hz"),
            "{rate}: {e}"
        );
    }
}

/// `rec` without its rows `rows` (ascending), as a logger that dropped them.
fn dropped(rec: &Recording, rows: &[usize]) -> Recording {
    let mut out = rec.clone();
    for &k in rows.iter().rev() {
        for v in [&mut out.t, &mut out.x, &mut out.theta, &mut out.u] {
            v.remove(k);
        }
        if let Some(r) = out.r.as_mut() {
            r.remove(k);
        }
    }
    out
}

#[test]
fn a_few_missing_rows_are_filled_and_a_hole_is_refused_naming_t() {
    let rec = cart_run(1000.0, 2e-5, 2.0, None, AXIS);
    let data = Data::new(
        &dropped(&rec, &[700, 1200, 1201, 1202]),
        &RigParams::default(),
    )
    .expect("a few rows missing");
    assert_eq!(data.len(), rec.len(), "the grid made whole");
    let filled: Vec<usize> = (0..data.len()).filter(|&k| data.is_filled(k)).collect();
    assert_eq!(filled, [700, 1200, 1201, 1202]);
    // Filled positions repeat a recorded reading, on the encoder's grid.
    assert!(data.x[700] == rec.x[699] || data.x[700] == rec.x[701]);
    let note = data.adjustments.join(" ");
    assert!(note.contains("4 samples are missing"), "{note}");
    // Six in a row is a hole, not a dropped row.
    let holed = dropped(&rec, &(700..706).collect::<Vec<_>>());
    let e = Data::new(&holed, &RigParams::default()).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(&e, DataError::Field { field, .. } if field == "t") && msg.contains("line 702"),
        "{msg}"
    );
    // More than 1 % missing in all.
    let sparse: Vec<usize> = (100..1900).step_by(80).collect();
    let e = Data::new(&dropped(&rec, &sparse), &RigParams::default()).unwrap_err();
    assert!(e.to_string().contains("are missing"), "{e}");
    // Jitter of a tenth of a period is a clock's, not an error.
    let mut rec = cart_run(1000.0, 2e-5, 2.0, None, AXIS);
    for (k, t) in rec.t.iter_mut().enumerate() {
        *t += 1e-4 * ((k * 7919) % 13) as f64 / 13.0 - 0.5e-4;
    }
    Data::new(&rec, &RigParams::default()).expect("jittered rows");
}

/// An independent simulator's gantry with a 12 ms actuator lag (tests/data), its
/// logger having dropped a row, then four in a row, then another: diagnosed as the
/// whole recording is.
#[test]
fn a_recording_with_dropped_rows_is_diagnosed_as_the_whole_one() {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../tests/data/gantry_square_p1.csv");
    let whole = Recording::read(&path).expect("recording");
    let gappy = dropped(&whole, &[3001, 9000, 9001, 9002, 9003, 15007]);
    let (a, b) = (run(&whole), run(&gappy));
    assert_eq!(a.report.verdict, b.report.verdict, "{}", b.report.summary());
    let first = |o: &Outcome| o.report.diagnosis.first().cloned().expect("a finding");
    let (fa, fb) = (first(&a), first(&b));
    assert_eq!(fb.effect, "actuator_lag", "{}", b.report.summary());
    let (ta, tb) = (fa.parameters["tau_s"], fb.parameters["tau_s"]);
    assert!(
        (ta - tb).abs() <= 0.05 * ta,
        "lag {tb} s against {ta} s whole"
    );
    // The report says so, as the CLI's `Input:` lines do.
    assert!(
        b.report
            .input
            .iter()
            .any(|s| s.contains("6 samples are missing")),
        "{:?}",
        b.report.input
    );
    assert!(a.report.input.is_empty(), "{:?}", a.report.input);
}

#[test]
fn an_undeclared_encoder_is_found_in_the_data_and_the_effect_named() {
    // The rig's own encoder is 52.6 um; this axis's is 20 um and the sidecar says
    // nothing about it.
    let rec = cart_run(1000.0, 2e-5, 8.0, gain(0.8), AXIS_NO_Q);
    let data = Data::new(&rec, &RigParams::default()).expect("data");
    match data.quantisation[0] {
        Quantisation::Found(q) => assert!((q - 2e-5).abs() < 1e-8, "step {q}"),
        other => panic!("x quantisation {other:?}"),
    }
    assert!((data.params.x_resolution_m - 2e-5).abs() < 1e-8);
    assert!(!data.adjustments.is_empty());
    gain_named(&run(&rec), 0.8);
    // The rig's own recordings keep the rig's grid.
    let own = cart_run(
        2000.0,
        RigParams::default().x_resolution_m,
        3.0,
        None,
        AXIS_NO_Q,
    );
    let data = Data::new(&own, &RigParams::default()).expect("data");
    assert_eq!(
        data.quantisation[0],
        Quantisation::Inherited(RigParams::default().x_resolution_m)
    );
}

#[test]
fn an_unquantised_noisy_sensor_has_its_noise_as_floor() {
    // An analogue position sensor: no grid, white noise of 5 um.
    let mut rec = cart_run(1000.0, 0.0, 8.0, None, AXIS_NO_Q);
    let mut s: u64 = 12345;
    for x in rec.x.iter_mut() {
        // Sum of uniforms (Irwin-Hall, 12 terms): unit variance, near-Gaussian.
        let mut g = -6.0;
        for _ in 0..12 {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            g += (s >> 11) as f64 / (1u64 << 53) as f64;
        }
        *x += 5e-6 * g;
    }
    let data = Data::new(&rec, &RigParams::default()).expect("data");
    assert_eq!(data.quantisation[0], Quantisation::Continuous);
    assert_eq!(data.params.x_resolution_m, 0.0);
    let sigma = data.measurement_sigma(Signal::X);
    assert!((sigma - 5e-6).abs() < 1e-6, "floor {sigma}");
    let out = run(&rec);
    assert_eq!(
        out.report.verdict,
        Verdict::NoSignificantMismatch,
        "{}",
        out.report.summary()
    );
}

#[test]
fn a_gzip_recording_without_angle_column_is_diagnosed() {
    let rec = cart_run(1000.0, 2e-5, 8.0, gain(0.8), AXIS);
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("axis.csv.gz");
    let mut text = String::from("t,x,u\n");
    for k in 0..rec.len() {
        text.push_str(&format!(
            "{:.4},{:.7},{:.5}\n",
            rec.t[k], rec.x[k], rec.u[k]
        ));
    }
    let mut gz = flate2::write::GzEncoder::new(
        std::fs::File::create(&csv).expect("create"),
        flate2::Compression::default(),
    );
    gz.write_all(text.as_bytes()).expect("write");
    gz.finish().expect("finish");
    std::fs::write(dir.path().join("axis.json"), rec.sidecar_json()).expect("sidecar");
    let read = Recording::read(&csv).expect("read .csv.gz");
    assert_eq!(read.len(), rec.len());
    let out = run(&read);
    let signals: Vec<&str> = out.floors.iter().map(|(s, _)| s.name()).collect();
    assert_eq!(signals, ["x"]);
    gain_named(&out, 0.8);
}

/// An open-loop cart-only recording whose cart moves on the rig's encoder grid
/// from 0 to `x_end` (m) and rests there.
fn cart_reaching(x_end: f64) -> Recording {
    let q = RigParams::default().x_resolution_m;
    let side = r#"{"experiment": "open_loop", "configuration": "cart_only",
        "sample_rate_hz": 2000, "input": {"kind": "zero"}}"#;
    let mut text = String::from("t,x,u\n");
    for k in 0..4000 {
        let x = (x_end * (k as f64 / 2000.0).min(1.0) / q).round() * q;
        text.push_str(&format!("{:.4},{x:.7},0.0\n", k as f64 * 5e-4));
    }
    Recording::from_reader(side, text.as_bytes(), "stop").expect("recording")
}

#[test]
fn a_cart_read_at_its_end_stop_keeps_the_declared_track() {
    let track = RigParams::default().track_half_length_m;
    let q = RigParams::default().x_resolution_m;
    // 0.15 m is 2851.7 counts: at the stop the encoder reads 2852 counts, past it.
    let at_stop = (track / q).round() * q;
    assert!(at_stop > track);
    let data = Data::new(&cart_reaching(at_stop), &RigParams::default()).expect("data");
    assert_eq!(data.params.track_half_length_m, track);
    assert!(
        !data
            .adjustments
            .iter()
            .any(|a| a.contains("track_half_length_m")),
        "{:?}",
        data.adjustments
    );
    // Well beyond it, the stops are elsewhere and the replay's are moved out.
    let data = Data::new(&cart_reaching(track + 0.05), &RigParams::default()).expect("data");
    assert!(
        data.params.track_half_length_m > track + 0.05,
        "{} {:?}",
        data.params.track_half_length_m,
        data.adjustments
    );
    assert!(data
        .adjustments
        .iter()
        .any(|a| a.contains("track_half_length_m")));
}

#[test]
fn a_cart_held_at_its_end_stop_is_diagnosed_up_to_the_stop() {
    let track = RigParams::default().track_half_length_m;
    let q = RigParams::default().x_resolution_m;
    let at_stop = (track / q).round() * q;
    // At the stop from about 1 s to the end of the 2 s run: the run is cut there.
    let data = Data::new(&cart_reaching(at_stop), &RigParams::default()).expect("data");
    let end = data.duration();
    assert!((0.95..1.0).contains(&end), "cut at {end} s");
    assert!(
        data.adjustments.iter().any(|a| a.contains("end stop")),
        "{:?}",
        data.adjustments
    );
    // Short of the stop, nothing is cut.
    let data = Data::new(&cart_reaching(0.1), &RigParams::default()).expect("data");
    assert_eq!(data.len(), 4000);
    assert!(!data.adjustments.iter().any(|a| a.contains("end stop")));
}

#[test]
fn a_cart_that_touches_its_end_stop_and_leaves_it_is_not_cut() {
    let track = RigParams::default().track_half_length_m;
    let q = RigParams::default().x_resolution_m;
    let side = r#"{"experiment": "open_loop", "configuration": "cart_only",
        "sample_rate_hz": 2000, "input": {"kind": "zero"}}"#;
    let mut text = String::from("t,x,u\n");
    // Out to the stop, held there 0.6 s, and back to the middle.
    for k in 0..6000 {
        let s = k as f64 / 2000.0;
        let x = track * (s.min(1.0) - (s - 1.6).clamp(0.0, 1.0));
        text.push_str(&format!("{:.4},{:.7},0.0\n", s, (x / q).round() * q));
    }
    let rec = Recording::from_reader(side, text.as_bytes(), "touch").expect("recording");
    let data = Data::new(&rec, &RigParams::default()).expect("data");
    assert_eq!(data.len(), 6000);
}
