//! The experiment a job runs, for the simulator and the rig alike: the submission's
//! configuration, gains and reference on the target's model, with the rig's
//! supervisor limits (soft limit on the cart, fall limit upright).

use super::submission::FALL_LIMIT_RAD;
use grading::limits::SOFT_LIMIT_M;
use rt_loop::recording::ControllerSpec;
use rt_loop::reference::Reference;
use rt_loop::sim::{Drive, Experiment};
use rt_loop::{Configuration, RigParams};

/// Build the experiment. Runs start at rest at the configuration's start angle
/// (hanging for gantry and swing-up, upright for inverted).
pub fn build(
    params: &RigParams,
    configuration: Configuration,
    k: [f64; 5],
    reference: Reference,
    duration_s: f64,
) -> Experiment {
    let mut exp = Experiment::state_feedback(
        params.clone(),
        configuration,
        k,
        reference.clone(),
        duration_s,
    );
    if configuration == Configuration::SwingUp {
        exp.drive = Drive::Closed {
            controller: ControllerSpec::SwingUp {
                k,
                params: Default::default(),
            },
            reference,
        };
    }
    exp.soft_limit_m = Some(SOFT_LIMIT_M);
    exp.fall_limit_rad = Some(FALL_LIMIT_RAD);
    exp
}
