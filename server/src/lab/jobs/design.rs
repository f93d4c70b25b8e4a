//! From what the student gave (gains, poles or LQR weights) to the gains K the rig
//! runs, designed on the target's model by the rt-loop's design code (seed
//! section IV). A design failure is the student's: 422 naming the controller field.

use super::submission::{q_matrix, ControllerInput};
use crate::lab::error::{ApiError, ApiResult};
use rt_loop::design::{design, linearise, Complex, Design, DesignError, DesignSpec};
use rt_loop::{Configuration, RigParams};
use serde::Serialize;

/// The gains and, when the design computed them, the closed-loop poles.
#[derive(Debug, Clone, Serialize)]
pub struct Designed {
    pub k: [f64; 5],
    pub closed_loop_poles: Option<Vec<Pole>>,
}

#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize, PartialEq)]
pub struct Pole {
    pub re: f64,
    pub im: f64,
}

/// The configuration a design is made for: the swing-up's catch is the upright design.
fn design_configuration(c: Configuration) -> Configuration {
    match c {
        Configuration::SwingUp => Configuration::Inverted,
        other => other,
    }
}

/// Resolve the controller to gains on `params`.
pub fn resolve(
    params: &RigParams,
    configuration: Configuration,
    c: &ControllerInput,
) -> ApiResult<Designed> {
    let config = design_configuration(configuration);
    match c {
        ControllerInput::Gains(k) => {
            let k: [f64; 5] = k
                .as_slice()
                .try_into()
                .map_err(|_| ApiError::validation("controller.gains", "must hold 5 gains"))?;
            Ok(Designed {
                k,
                closed_loop_poles: closed_loop_poles(params, config, &k),
            })
        }
        ControllerInput::Poles(p) => place(params, config, p),
        ControllerInput::Lqr(l) => {
            let q = q_matrix(&l.q)?;
            lqr(params, config, &q, l.r)
        }
    }
}

/// Closed-loop eigenvalues of `A1 - B1 K` on the augmented linear model (seed
/// eq. 15), or `None` for the cart alone (no rod, no linearisation of the rod).
pub fn closed_loop_poles(
    params: &RigParams,
    config: Configuration,
    k: &[f64; 5],
) -> Option<Vec<Pole>> {
    let aug = linearise::augmented_for(params, config)?;
    let kk = nalgebra::RowDVector::from_row_slice(k);
    let acl = &aug.a - &aug.b * kk;
    if acl.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut poles: Vec<Pole> = acl
        .complex_eigenvalues()
        .iter()
        .map(|c| Pole { re: c.re, im: c.im })
        .collect();
    poles.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    Some(poles)
}

/// A design error, named in the submission's terms.
fn design_error(e: DesignError, base: &str) -> ApiError {
    let field = match e.field.as_str() {
        "configuration" => "configuration".to_string(),
        "q" | "r" => format!("{base}.{}", e.field),
        f if f.starts_with("poles") => format!("controller.{f}"),
        f if f.starts_with("q[") || f.starts_with("q.") => format!("{base}.{f}"),
        _ => base.to_string(),
    };
    ApiError::validation(field, e.reason)
}

fn designed(d: Design) -> Designed {
    let mut poles: Vec<Pole> = d
        .eigenvalues
        .iter()
        .map(|c| Pole { re: c.re, im: c.im })
        .collect();
    poles.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    Designed {
        k: d.k,
        closed_loop_poles: Some(poles),
    }
}

fn place(params: &RigParams, config: Configuration, poles: &[[f64; 2]]) -> ApiResult<Designed> {
    let spec = DesignSpec::Poles(poles.iter().map(|p| Complex::new(p[0], p[1])).collect());
    design(params, config, &spec)
        .map(designed)
        .map_err(|e| design_error(e, "controller.poles"))
}

fn lqr(
    params: &RigParams,
    config: Configuration,
    q: &[[f64; 5]; 5],
    r: f64,
) -> ApiResult<Designed> {
    let entries: Vec<f64> = q.iter().flatten().copied().collect();
    let spec =
        DesignSpec::lqr_from_entries(&entries, r).map_err(|e| design_error(e, "controller.lqr"))?;
    design(params, config, &spec)
        .map(designed)
        .map_err(|e| design_error(e, "controller.lqr"))
}
