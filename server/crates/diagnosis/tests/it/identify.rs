//! `identify` on the paper's identification experiments run on a virtual rig whose
//! parameters differ from the paper's: the written rig file recovers them.

use diagnosis::identify;
use rt_loop::params::FrictionLaw;
use rt_loop::RigParams;

fn close(name: &str, got: f64, want: f64, tol: f64) {
    assert!(
        ((got - want) / want).abs() <= tol,
        "{name}: identified {got}, true {want}"
    );
}

#[test]
fn identifies_cart_mass_friction_and_rod_inertia() {
    let mut truth = RigParams {
        mc: Some(0.95),
        ip: 1.35e-3,
        ..RigParams::default()
    };
    for f in [&mut truth.cart_friction_pos, &mut truth.cart_friction_neg] {
        f.coulomb = 2.2;
        f.viscous = 5.0;
    }
    truth.pendulum_friction_params.viscous = 5e-4;
    let (cart, decay) = identify::experiments(&truth, 15.0, 0.5);
    let start = RigParams::default();
    let c = identify::cart(&cart, &start).unwrap();
    eprintln!("{:?} {} -> {}", c.estimates, c.rms_before, c.rms_after);
    assert!(
        c.rms_after < 0.2 * c.rms_before,
        "{} -> {}",
        c.rms_before,
        c.rms_after
    );
    close("mc", c.params.mc(), 0.95, 0.03);
    close("Fc+", c.params.cart_friction_pos.coulomb, 2.2, 0.1);
    close("fv+", c.params.cart_friction_pos.viscous, 5.0, 0.1);
    close("Fc-", c.params.cart_friction_neg.coulomb, 2.2, 0.1);
    close("fv-", c.params.cart_friction_neg.viscous, 5.0, 0.1);
    assert_eq!(c.params.cart_friction, FrictionLaw::Paper);
    close("b", c.params.b, 5.0, 0.1);
    let p = identify::pendulum(&decay, &c.params).unwrap();
    eprintln!("{:?} {} -> {}", p.estimates, p.rms_before, p.rms_after);
    assert!(
        p.rms_after < 0.2 * p.rms_before,
        "{} -> {}",
        p.rms_before,
        p.rms_after
    );
    close("Ip", p.params.ip, 1.35e-3, 0.03);
    close("fv_p", p.params.pendulum_friction_params.viscous, 5e-4, 0.2);
    // The file round-trips as a rig parameter file.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    p.params.save(&path).unwrap();
    assert_eq!(RigParams::load(&path).unwrap(), p.params);
}
