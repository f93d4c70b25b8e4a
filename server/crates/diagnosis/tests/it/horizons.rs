//! A horizon widened to the split friction basis (`Horizon::widened`, which replays
//! only the added nuisance moves) is the horizon built with that basis from the
//! start: the same floors and the same declared model's held-out error.

use diagnosis::data::Data;
use diagnosis::horizons::{Basis, Horizon};
use diagnosis::nominal_model;
use diagnosis::replay::Opts;
use rt_loop::recording::Recording;
use rt_loop::RigParams;
use std::path::PathBuf;

fn close(what: &str, a: f64, b: f64) {
    assert!(
        (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-12),
        "{what}: widened {a}, built {b}"
    );
}

#[test]
fn a_widened_horizon_is_the_one_built_with_the_wider_basis() {
    // An independent simulator's gantry (tests/data/README.md), closed loop.
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../tests/data/gantry_square_p1.csv");
    let rec = Recording::read(&path).expect("recording");
    let data = Data::new(&rec, &RigParams::default()).expect("data");
    let nominal = nominal_model(&data);
    let o = Opts::default();
    let (samples, stride) = ((0.5 / data.dt).round() as usize, 8);
    let split = (data.len() * 2 / 3) / samples * samples;
    for closed in [true, false] {
        let spec = (samples, split, stride);
        let declared = Horizon::with_basis(&data, &nominal, spec, o, closed, Basis::Declared);
        let built = Horizon::with_basis(&data, &nominal, spec, o, closed, Basis::SplitFriction);
        let widened = declared.widened(&data, &nominal, o, Basis::SplitFriction);
        for ((s, a), (_, b)) in widened.floors.iter().zip(&built.floors) {
            close(&format!("{} floor", s.name()), *a, *b);
        }
        for (a, b) in widened.nominal_held.iter().zip(&built.nominal_held) {
            close("held-out error", *a, *b);
        }
        close("training score", widened.nominal_train, built.nominal_train);
        // The wider basis is a different nuisance: the check is not vacuous.
        assert_ne!(
            declared.nominal_held, built.nominal_held,
            "the split basis changed nothing"
        );
    }
}
