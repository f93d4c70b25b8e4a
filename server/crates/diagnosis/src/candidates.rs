//! The candidate physics: every effect of the vocabulary (recording-format.md,
//! `rt_loop::effects::VOCABULARY`) with its parameters' bounds, starting guesses and
//! physical meaning, and which experiments can show it at all.

use super::data::{Data, TOLERANCES};
use super::replay::Model;
use rt_loop::effects::NamedEffect;
use rt_loop::{Configuration, RigParams};

/// How a parameter is searched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    Linear,
    /// Searched in log space (stiffnesses: orders of magnitude matter).
    Log,
}

/// One parameter of a candidate effect.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// The vocabulary's name (`delay_s`, `angle_rad`...).
    pub name: &'static str,
    pub lo: f64,
    pub hi: f64,
    /// Where the search starts when the parameter is not scanned.
    pub init: f64,
    /// The value at which the effect vanishes.
    pub neutral: f64,
    /// A typical magnitude of the deviation from `neutral` on a real rig: the prior
    /// that ranks effects the data cannot tell apart (a 0.03 rad encoder offset is
    /// ordinary, a 0.03 rad track tilt is not).
    pub typical: f64,
    pub scale: Scale,
    /// Points of the coarse scan that picks the start of the fit (0: no scan).
    pub scan: usize,
    pub meaning: &'static str,
}

/// One candidate effect.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub effect: &'static str,
    pub params: Vec<Param>,
    pub meaning: &'static str,
}

impl Candidate {
    /// The effect with the given parameter values, in the report's form.
    pub fn named(&self, values: &[f64]) -> NamedEffect {
        NamedEffect {
            effect: self.effect.to_string(),
            parameters: self
                .params
                .iter()
                .zip(values)
                .map(|(p, v)| (p.name.to_string(), *v))
                .collect(),
        }
    }

    /// Prior implausibility: the largest deviation from neutral in typical units.
    pub fn implausibility(&self, values: &[f64]) -> f64 {
        self.params
            .iter()
            .zip(values)
            .map(|(p, v)| ((v - p.neutral) / p.typical).abs())
            .fold(0.0, f64::max)
    }

    /// Starting values (not scanned).
    pub fn init(&self) -> Vec<f64> {
        self.params.iter().map(|p| p.init).collect()
    }
}

/// A model with effects added to `base`. Effects the plant refuses (never for
/// values within the bounds) are left out.
pub fn apply(base: &Model, effects: &[(&Candidate, &[f64])]) -> Model {
    let mut m = base.clone();
    for (c, v) in effects {
        let _ = m.effects.add(&c.named(v));
    }
    m
}

#[allow(clippy::too_many_arguments)]
fn param(
    name: &'static str,
    lo: f64,
    hi: f64,
    init: f64,
    neutral: f64,
    typical: f64,
    scale: Scale,
    scan: usize,
    meaning: &'static str,
) -> Param {
    Param {
        name,
        lo,
        hi,
        init,
        neutral,
        typical,
        scale,
        scan,
        meaning,
    }
}

/// The candidates this recording can show, with bounds scaled to its rig.
pub fn vocabulary(data: &Data) -> Vec<Candidate> {
    use Scale::*;
    let p = &data.params;
    let rod = data.configuration != Configuration::CartOnly && data.has_angle;
    let forced = data.u.iter().any(|u| u.abs() > 1e-9);
    let mc = p.mc();
    let mp = p.mp.max(0.01);
    let (xmin, xmax) = data
        .x
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let span = (xmax - xmin).max(1e-3);
    let fl = p.force_limit_n;
    let mut v = Vec::new();
    let mut add = |effect: &'static str, meaning: &'static str, params: Vec<Param>| {
        v.push(Candidate {
            effect,
            params,
            meaning,
        })
    };
    if forced {
        add(
            "actuator_delay",
            "transport delay between command and force",
            vec![param(
                "delay_s",
                0.0,
                0.05,
                0.005,
                0.0,
                0.005,
                Linear,
                6,
                "seconds between the command leaving the DAC and the force on the cart",
            )],
        );
        add(
            "actuator_lag",
            "first-order lag of the force (current loop, amplifier)",
            vec![param(
                "tau_s",
                0.0,
                0.08,
                0.005,
                0.0,
                0.005,
                Linear,
                6,
                "time constant of the force's first-order response to the command",
            )],
        );
        add(
            "force_gain_error",
            "applied force = gain x commanded",
            vec![param(
                "gain",
                0.3,
                2.0,
                1.0,
                1.0,
                0.1,
                Linear,
                6,
                "ratio of the force applied to the force commanded (amplifier gain, Kt)",
            )],
        );
        add(
            "actuator_deadzone",
            "no force below width_n, shifted above",
            vec![param(
                "width_n",
                0.0,
                0.3 * fl,
                0.3,
                0.0,
                0.5,
                Linear,
                6,
                "commands below this magnitude (N) give no force",
            )],
        );
    }
    add(
        "force_offset",
        "a constant force added to the command (amplifier or DAC offset)",
        vec![param(
            "offset_n",
            -0.2 * fl,
            0.2 * fl,
            0.0,
            0.0,
            0.3,
            Linear,
            7,
            "constant force (N) added to every command",
        )],
    );
    add(
        "track_tilt",
        "track rises toward +x; gravity acts on cart and rod",
        vec![param(
            "angle_rad",
            -0.2,
            0.2,
            0.0,
            0.0,
            0.01,
            Linear,
            7,
            "angle (rad) of the track above horizontal toward +x",
        )],
    );
    if forced {
        add(
            "cable_compliance",
            "elastic cable between motor (where x is measured) and cart",
            vec![
                param(
                    "stiffness_n_per_m",
                    300.0,
                    3e5,
                    5e3,
                    3e5,
                    2e4,
                    Log,
                    6,
                    "stiffness (N/m) of the cable between the motor and the cart",
                ),
                param(
                    "damping_ns_per_m",
                    0.0,
                    50.0,
                    2.0,
                    0.0,
                    5.0,
                    Linear,
                    0,
                    "damping (N s/m) of the cable's stretch",
                ),
            ],
        );
    }
    if rod {
        add(
            "angle_sensor_offset",
            "measured angle = true angle + offset",
            vec![param(
                "offset_rad",
                -0.3,
                0.3,
                0.0,
                0.0,
                0.05,
                Linear,
                7,
                "angle (rad) the encoder reads with the rod at its true angle zero",
            )],
        );
    }
    add(
        "cart_coulomb_friction",
        "Coulomb/Stribeck cart friction missing from the declared model",
        vec![
            param(
                "coulomb_n",
                0.0,
                0.4 * fl,
                0.5,
                0.0,
                1.0,
                Linear,
                6,
                "Coulomb friction force (N) on the cart not in the declared model",
            ),
            param(
                "stribeck_n",
                0.0,
                0.4 * fl,
                0.0,
                0.0,
                1.0,
                Linear,
                0,
                "extra breakaway force (N) at rest, decaying with speed (Stribeck, \
                 100 s/m)",
            ),
        ],
    );
    // Twelve points over the box, not six: in a closed loop a mass error's
    // training cost can have valleys closer than six points' spacing of 0.43 mc
    // (the generator's inverted rod with a 0.59 kg cart, 31 % light, and its
    // nuisance: valleys at 0.53 and 0.66 kg; the six-point grid's 0.53 kg found the
    // one that scores worse than the declared model held out, and a force gain was
    // named first). Six more replays a recording.
    add(
        "cart_mass_error",
        "effective cart mass differs (eq. 7)",
        vec![param(
            "mass_kg",
            0.4 * mc,
            3.0 * mc,
            mc,
            mc,
            0.2 * mc,
            Linear,
            12,
            "the true effective cart mass (kg), eq. 7",
        )],
    );
    if rod {
        add(
            "pendulum_tip_mass",
            "a point mass at the rod's tip",
            vec![param(
                "mass_kg",
                0.0,
                2.0 * mp,
                0.01,
                0.0,
                0.3 * mp,
                Linear,
                6,
                "point mass (kg) at the rod's free end, 2 l from the pivot",
            )],
        );
    }
    add(
        "position_dependent_friction",
        "a rough spot on the track",
        vec![
            param(
                "center_m",
                0.5 * (xmin + xmax) - 0.5 * span,
                0.5 * (xmin + xmax) + 0.5 * span,
                0.5 * (xmin + xmax),
                0.0,
                0.1,
                Linear,
                7,
                "centre (m) of the rough spot",
            ),
            param(
                "width_m",
                0.002,
                span.max(0.01),
                0.2 * span,
                0.0,
                0.05,
                Linear,
                3,
                "length (m) of track the rough spot covers",
            ),
            param(
                "force_n",
                0.0,
                0.4 * fl,
                1.0,
                0.0,
                1.0,
                Linear,
                5,
                "extra Coulomb friction (N) over the spot",
            ),
        ],
    );
    if rod {
        add(
            "pendulum_air_drag",
            "torque -c thd abs(thd) on the rod",
            vec![param(
                "coefficient",
                0.0,
                0.02,
                2e-4,
                0.0,
                5e-4,
                Linear,
                6,
                "quadratic drag coefficient c (N m s^2/rad^2) of the rod",
            )],
        );
    }
    v
}

/// Effects this kind of experiment cannot tell apart by their physics, whatever the
/// fit says: in a free decay the cart is held by its stiction, so a tilt only moves
/// the rod's equilibrium, as an encoder offset does (the model's regularised
/// stiction lets the cart creep a little, a real cart does not); with the rod
/// removed a tilt is a constant force, as an amplifier offset is.
pub fn structural_look_alike(a: &str, b: &str, data: &Data) -> bool {
    let pair = |x: &str, y: &str| (a == x && b == y) || (a == y && b == x);
    let unforced = !data.u.iter().any(|u| u.abs() > 1e-9);
    // A delay and a first-order lag of the same time act alike within a closed
    // loop's bandwidth (exp(-s tau) = 1 / (1 + s tau) to first order in s tau).
    (data.controller.is_some() && pair("actuator_delay", "actuator_lag"))
        // Within a closed loop that holds the cart near rest, the command and the
        // cart's velocity share their sign most of the time, so a dead zone that
        // takes `w sgn(u)` off the command and a Coulomb friction `Fc sgn(v)` take
        // nearly the same force off the cart (both also hold it at rest below their
        // threshold); a coast-down separates them (see `separating_experiment`).
        || (data.controller.is_some() && pair("actuator_deadzone", "cart_coulomb_friction"))
        || (unforced && data.has_angle && pair("angle_sensor_offset", "track_tilt"))
        || (data.configuration == Configuration::CartOnly && pair("force_offset", "track_tilt"))
}

/// Effects that a pair found makes alike: with the rod on and a force offset found
/// beside it, an encoder offset `o` and a track tilt `-o` differ by a force on the
/// cart alone (`tilt_for_offsets` in the crate root), which the force offset takes.
pub fn alike_beside(a: &str, b: &str, found: &[&str], data: &Data) -> bool {
    let pair = |x: &str, y: &str| (a == x && b == y) || (a == y && b == x);
    data.has_angle
        && data.configuration != Configuration::CartOnly
        && pair("angle_sensor_offset", "track_tilt")
        && found.contains(&"force_offset")
}

/// The experiment that separates a track tilt from an encoder offset together with
/// a force offset: what scales with the cart's mass.
pub const TILT_BESIDE_OFFSETS: &str =
    "a run with a known mass added to the cart (or a spirit level on the track): a tilt \
     pulls the cart with M g sin(angle), which grows with the mass, an amplifier's force \
     offset does not, and an encoder offset moves the angle reading only";

/// How far the declared parameters, each anywhere within its tolerance
/// ([`TOLERANCES`]), can move parameter `param` of an effect of this form from
/// neutral; `None` for one they cannot make. While the cart moves, a force offset
/// `F` is the two directions' Coulomb levels apart by `2 F`, and a track tilt `a`
/// an offset of `M g sin(a)` (seed eq. 1 with the tilt, `rt_loop::plant`); a
/// Coulomb friction added is the declared one higher (its Stribeck excess the
/// breakaway force higher), and a dead zone `w` takes `w` off the command as a
/// Coulomb level `w` takes it off the cart; a gain error `g` scales the force as a
/// cart mass `m / g` scales its effect (seed eq. 7). With the rod mounted a tilt
/// also turns the rod's equilibrium by `a` (seed eq. 2's gravity torque at
/// `theta + a`, as `rt_loop::plant` has it), which no declared parameter makes:
/// there it passes for the tolerances only within half a count of the angle
/// encoder, where the reading's zero is not known better.
pub fn tolerance_equivalent(effect: &str, param: &str, declared: &RigParams) -> Option<f64> {
    let (t, p) = (TOLERANCES, declared);
    let level = |f: fn(&rt_loop::params::FrictionParams) -> f64| {
        t.friction * 0.5 * (f(&p.cart_friction_pos) + f(&p.cart_friction_neg))
    };
    let coulomb = level(|f| f.coulomb);
    match (effect, param) {
        ("cart_coulomb_friction", "stribeck_n") => Some(level(|f| f.breakaway - f.coulomb)),
        ("force_offset" | "cart_coulomb_friction" | "actuator_deadzone", _) => Some(coulomb),
        ("track_tilt", _) => {
            let pull = (coulomb / ((p.mc() + p.mp) * p.g)).min(1.0).asin();
            let half_count = 0.5 * rt_loop::sensors::Encoders::new(p).theta_resolution();
            Some(if p.mp > 0.0 {
                pull.min(half_count)
            } else {
                pull
            })
        }
        ("cart_mass_error", _) => Some(t.mass * p.mc()),
        ("force_gain_error", _) => Some(t.mass),
        _ => None,
    }
}

/// Whether a fitted effect is no larger than the declared parameters within their
/// tolerances can make it: every parameter within its [`tolerance_equivalent`].
pub fn within_tolerances(c: &Candidate, values: &[f64], declared: &RigParams) -> bool {
    c.params.iter().zip(values).all(|(p, v)| {
        tolerance_equivalent(c.effect, p.name, declared)
            .is_some_and(|limit| limit > 0.0 && (v - p.neutral).abs() <= limit)
    })
}

/// Pairs of effects that some experiments cannot tell apart, with the experiment
/// that separates them.
pub fn separating_experiment(a: &str, b: &str, data: &Data) -> Option<String> {
    let pair = |x: &str, y: &str| (a == x && b == y) || (a == y && b == x);
    if pair("angle_sensor_offset", "track_tilt") {
        return Some(
            "a closed-loop run with the cart moving (or the rod removed and a cart \
             position step under integral control): a tilt pulls the cart with \
             M g sin(angle) and the integrator settles at that holding force, an \
             encoder offset moves the angle reading only"
                .into(),
        );
    }
    if pair("force_offset", "track_tilt") {
        return Some(
            "an experiment with the rod mounted (gantry free decay or closed loop): a \
             tilt also moves the pendulum's equilibrium, a force offset does not"
                .into(),
        );
    }
    if pair("actuator_delay", "actuator_lag") || pair("actuator_lag", "cable_compliance") {
        return Some(
            "open-loop force steps or a chirp with the rod removed: a delay shifts the \
             response without changing its shape, a lag rounds it, a cable rings"
                .into(),
        );
    }
    if pair("force_gain_error", "cart_mass_error") {
        return Some(
            "slow sinusoidal forcing with the rod removed (fig. 5): at low frequency \
             friction dominates and a gain error still scales the motion, a mass error \
             does not"
                .into(),
        );
    }
    if pair("cart_coulomb_friction", "actuator_deadzone")
        || pair("cart_coulomb_friction", "position_dependent_friction")
    {
        let _ = data;
        return Some(
            "slow constant-velocity moves over the whole track in both directions: a \
             Coulomb friction opposes motion everywhere, a rough spot at one place, a \
             dead zone acts on small commands even while the cart moves; or a \
             coast-down (the cart pushed, then the command held at zero): a Coulomb \
             friction brakes it at Fc / M, a dead zone adds no braking"
                .into(),
        );
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(effect: &'static str, name: &'static str, neutral: f64) -> Candidate {
        Candidate {
            effect,
            params: vec![param(
                name,
                -1e3,
                1e3,
                neutral,
                neutral,
                1.0,
                Scale::Linear,
                6,
                "",
            )],
            meaning: "",
        }
    }

    /// The declared rig's Coulomb level of 1.8 N held to 8 % can make a force
    /// offset of 0.144 N, its mass held to 2 % a mass error of 2 %; nothing
    /// declared makes a delay.
    #[test]
    fn an_effect_is_within_the_tolerances_only_up_to_what_they_can_make() {
        let p = RigParams::default();
        let offset = one("force_offset", "offset_n", 0.0);
        assert!(within_tolerances(&offset, &[0.1], &p));
        assert!(!within_tolerances(&offset, &[-0.2], &p));
        let mc = p.mc();
        let mass = one("cart_mass_error", "mass_kg", mc);
        assert!(within_tolerances(&mass, &[1.01 * mc], &p));
        assert!(!within_tolerances(&mass, &[1.05 * mc], &p));
        let delay = one("actuator_delay", "delay_s", 0.0);
        assert!(!within_tolerances(&delay, &[1e-6], &p));
        // With the rod on a tilt also turns the rod's equilibrium, which no
        // tolerance makes: only within half a count of the 4096-count encoder.
        let with_rod = tolerance_equivalent("track_tilt", "angle_rad", &p).unwrap_or(0.0);
        assert!(
            (with_rod - std::f64::consts::PI / 4096.0).abs() < 1e-12,
            "{with_rod}"
        );
        let p = p.without_rod();
        let tilt = tolerance_equivalent("track_tilt", "angle_rad", &p).unwrap_or(0.0);
        let force = p.mc() * p.g * tilt.sin();
        let coulomb = 0.5 * (p.cart_friction_pos.coulomb + p.cart_friction_neg.coulomb);
        assert!(
            (force - TOLERANCES.friction * coulomb).abs() < 1e-9,
            "{force}"
        );
    }
}
