//! The rig's configurations (seed section IV): which equilibrium the controller
//! regulates, and whether the rod is mounted at all.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Configuration {
    /// Rod hanging down: the gantry crane (eq. 10).
    Gantry,
    /// Rod upright: the inverted pendulum (eq. 11), angle `phi = theta - pi`.
    Inverted,
    /// Rod removed (`mp = 0`): the cart alone, as in the friction identification.
    CartOnly,
    /// From hanging down to balanced upright by energy shaping, then LQR.
    #[serde(alias = "swing-up")]
    SwingUp,
}

impl Configuration {
    /// The angle (rad) about which the state feedback regulates `theta`.
    pub fn theta_equilibrium(self) -> f64 {
        match self {
            Configuration::Inverted => PI,
            _ => 0.0,
        }
    }

    /// The angle (rad) at which a run starts when nothing else is said.
    pub fn theta_start(self) -> f64 {
        self.theta_equilibrium()
    }

    /// Name as in the interchange format.
    pub fn name(self) -> &'static str {
        match self {
            Configuration::Gantry => "gantry",
            Configuration::Inverted => "inverted",
            Configuration::CartOnly => "cart_only",
            Configuration::SwingUp => "swing_up",
        }
    }
}

/// A configuration name that is none of the four.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown configuration `{0}` (gantry, inverted, cart_only, swing_up)")]
pub struct UnknownConfiguration(pub String);

impl std::str::FromStr for Configuration {
    type Err = UnknownConfiguration;
    fn from_str(s: &str) -> Result<Self, UnknownConfiguration> {
        match s {
            "gantry" => Ok(Self::Gantry),
            "inverted" => Ok(Self::Inverted),
            "cart_only" | "cart-only" => Ok(Self::CartOnly),
            "swing_up" | "swing-up" | "swingup" => Ok(Self::SwingUp),
            _ => Err(UnknownConfiguration(s.to_string())),
        }
    }
}
